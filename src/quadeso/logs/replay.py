"""The offline estimate of the external force on a logged flight (``quadeso replay``).

Per translational axis the flight is the double integrator

    y'' = u + f,     u = R e3 (thrust / thrust_per_accel) - g e3,

in quadeso's earth frame (z up): u is the acceleration the logged thrust gives along the body
z axis, less gravity, and f the lumped external force per unit mass [m/s^2] (wind, payload,
ground effect, a thrust model error...).  The estimator replays the log through an observer
of that model:

* ``eso`` (default): a third-order linear ESO per axis, states (y, y', f), gains from the
  bandwidth omega with all three poles at -omega (:func:`quadeso.design.eso_gains`, the same
  parameterization as the ESO of the closed loop), discretized exactly with a zero-order
  hold at the grid's rate (:meth:`quadeso.observers.LinearESO.discretize`).  It reads the
  position only; its output y_hat is a one-step prediction of the position, and in
  continuous time its estimate is f seen through omega^3 / (s + omega)^3.
* ``ldo``: the linear disturbance observer of :mod:`quadeso.blocks.estimation_ldo` on this
  chain, whose top state y' is the logged velocity: f_hat = lambda / (s + lambda) (v' - u) in
  its exact zero-order-hold form, lambda = omega.  (In the closed loop quadeso's LDO needs
  the full linearized state, up to q'''; a log has only position and velocity, so here it is
  the LDO of the second-order chain.)

The observer starts at the first valid sample (position and measured velocity, f_hat = 0)
and restarts after each gap the same way.

Thrust scale.  With thrust in N, thrust_per_accel is the mass.  PX4 logs a normalized thrust
(0 to 1 of the largest), and the scale is then the hover thrust T_h, the normalized thrust
that gives 1 g: given, or estimated as the mean normalized thrust over the hover phases
(over the whole valid flight when the log has none), corrected for tilt and for the mean
vertical acceleration, T_h = g mean(cos phi cos theta T) / (g + mean z''), which is the mean
thrust when the vehicle is level and still.  That takes the mean vertical external force over
those phases to be zero: a constant vertical force goes into T_h, not into f_z.

Consistency.  The innovation (output error) of the observer is the one-step prediction error
of its measurement: y - y_hat [m] for the ESO, v_(k+1) - v_k - h (u_k + f_hat_k) [m/s] for
the LDO.  Its RMS, mean and lag-1 autocorrelation per axis, after the observer has settled
(``settle`` s after each start), measure how well the model explains the data: a white
innovation (autocorrelation near 0) with an RMS at the sensor's noise level means it does; an
autocorrelation near 1 means an unmodelled, slow part (lag, a thrust scale error, dynamics the
model lacks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadeso.errors import ConfigError
from quadeso.logs.flight import GRAVITY, FlightLog, LogError, thrust_direction, valid_runs

AXES = ("x", "y", "z")
ESTIMATORS = ("eso", "ldo")
DEFAULT_OMEGA = 10.0
"""Default observer bandwidth [rad/s]: an ESO settles in about 1 s and follows a force up to
about 1 rad/s."""
SETTLE_BANDWIDTHS = 10.0
"""Default settling time of the statistics, in units of 1 / omega (a triple pole at -omega has
forgotten its initial error to 0.3 % after 10 / omega)."""
HOVER_PHASE = "hover"
INNOVATION_UNITS = {"eso": "m", "ldo": "m/s"}


@dataclass(frozen=True)
class InnovationStats:
    """Statistics of one axis's innovation over the settled samples.

    Attributes
    ----------
    rms, mean : float
        In the innovation's unit (m for the ESO, m/s for the LDO).
    lag1 : float
        Lag-1 autocorrelation (pairs of consecutive settled samples); NaN without spread.
    samples : int
    """

    rms: float
    mean: float
    lag1: float
    samples: int

    def to_dict(self) -> dict:
        """Plain dict, for JSON."""
        return {"rms": self.rms, "mean": self.mean, "lag1": self.lag1, "samples": self.samples}


@dataclass(frozen=True)
class ReplayResult:
    """The offline estimate of the external force per unit mass over a flight.

    Attributes
    ----------
    t, valid : ndarray (n,)
        The flight log's grid [s] and its valid points.
    f_hat : ndarray (n, 3)
        Estimated external force per unit mass on x, y, z [m/s^2], quadeso's earth frame
        (z up); NaN where the log is invalid.
    innovations : ndarray (n, 3)
        The observer's output error, in ``innovation_unit``.
    accel_input : ndarray (n, 3)
        u, the acceleration the thrust gives, less gravity [m/s^2].
    settled : ndarray of bool (n,)
        The points the statistics use: valid and ``settle`` s or more after a start.
    stats : dict
        Axis -> :class:`InnovationStats`.
    estimator : str
    omega, settle, rate, gravity : float
        Bandwidth [rad/s], settling time [s], grid rate [Hz], gravity [m/s^2].
    thrust_unit : str
    hover_thrust : float or None
        Normalized thrust at 1 g (None for thrust in N).
    thrust_scale : float
        Acceleration per unit of thrust [m/s^2 per unit]: g / hover_thrust, or 1 / mass.
    hover_thrust_source : str
        How the scale was found.
    segments, gaps : tuple of (float, float)
        The runs of valid points the observer ran on [s], and the log's gaps.
    phases : tuple of (float, str)
    topics : dict
    missing : tuple of str
    source : str
    """

    t: np.ndarray
    valid: np.ndarray
    f_hat: np.ndarray
    innovations: np.ndarray
    accel_input: np.ndarray
    settled: np.ndarray
    stats: dict[str, InnovationStats]
    estimator: str
    omega: float
    settle: float
    rate: float
    gravity: float
    thrust_unit: str
    hover_thrust: float | None
    thrust_scale: float
    hover_thrust_source: str
    segments: tuple[tuple[float, float], ...]
    gaps: tuple[tuple[float, float], ...]
    phases: tuple[tuple[float, str], ...]
    topics: dict[str, str]
    missing: tuple[str, ...]
    source: str

    @property
    def innovation_unit(self) -> str:
        """Unit of the innovations: m (ESO) or m/s (LDO)."""
        return INNOVATION_UNITS[self.estimator]

    def estimate_stats(self) -> dict[str, dict[str, float]]:
        """Mean and standard deviation of f_hat per axis over the settled points [m/s^2]."""
        out = {}
        for j, axis in enumerate(AXES):
            f = self.f_hat[self.settled, j]
            out[axis] = {"mean": float(f.mean()) if len(f) else math.nan,
                         "std": float(f.std()) if len(f) else math.nan}
        return out

    def summary(self) -> dict:
        """The record of ``replay.json``: the log, the grid, the estimator and the statistics."""
        from quadeso import __version__

        return {"quadeso_version": __version__, "source": self.source,
                "topics": self.topics, "missing": list(self.missing),
                "grid": {"rate_hz": self.rate, "points": len(self.t),
                         "valid_points": int(self.valid.sum()),
                         "start_s": float(self.t[0]) if len(self.t) else None,
                         "stop_s": float(self.t[-1]) if len(self.t) else None},
                "gaps": [list(g) for g in self.gaps],
                "phases": [{"t": t, "phase": p} for t, p in self.phases],
                "estimator": self.estimator, "omega_rad_s": self.omega,
                "settle_s": self.settle, "gravity": self.gravity,
                "thrust_unit": self.thrust_unit, "hover_thrust": self.hover_thrust,
                "thrust_scale": self.thrust_scale,
                "hover_thrust_source": self.hover_thrust_source,
                "segments": [list(s) for s in self.segments],
                "innovation_unit": self.innovation_unit,
                "innovation": {a: s.to_dict() for a, s in self.stats.items()},
                "f_hat": self.estimate_stats()}

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Column names (with units) and the (n, 8) table of ``replay.csv``."""
        unit = self.innovation_unit
        names = (["t [s]", "valid"] + [f"f_hat_{a} [m/s^2]" for a in AXES]
                 + [f"innovation_{a} [{unit}]" for a in AXES])
        return names, np.column_stack([self.t, self.valid.astype(float), self.f_hat,
                                       self.innovations])


def _phase_mask(log: FlightLog, name: str) -> np.ndarray:
    """True at the grid points inside a phase called ``name``."""
    mask = np.zeros(len(log.t), dtype=bool)
    for i, (start, phase) in enumerate(log.phases):
        if phase == name:
            stop = log.phases[i + 1][0] if i + 1 < len(log.phases) else math.inf
            mask |= (log.t >= start) & (log.t < stop)
    return mask


def hover_thrust_estimate(log: FlightLog, b3: np.ndarray, gravity: float = GRAVITY
                          ) -> tuple[float, str]:
    """The normalized thrust that gives 1 g, and how it was found.

    T_h = g mean(b3_z T) / (g + mean z'') over the valid points of the hover phases (over the
    whole valid flight when there are none), with b3_z = cos phi cos theta and mean z'' the
    change of vertical velocity over each run of those points over the runs' total length.

    Raises
    ------
    LogError
        When the mean vertical thrust is not positive (a vehicle on the ground).
    """
    window = log.valid & _phase_mask(log, HOVER_PHASE)
    where = "over the hover phase"
    if window.sum() < 2:
        window = log.valid.copy()
        where = ("over the whole valid flight (the log has no hover phase)" if log.phases
                 else "over the whole valid flight (the log has no phases)")
    if window.sum() < 2:
        raise LogError(f"{log.source}: too few valid points to estimate the hover thrust")
    dv = span = 0.0
    for a, b in valid_runs(window):
        dv += log.velocity[b - 1, 2] - log.velocity[a, 2]
        span += log.t[b - 1] - log.t[a]
    accel = dv / span if span > 0 else 0.0
    vertical = float(np.mean(b3[window, 2] * log.thrust[window]))
    if not (vertical > 0 and gravity + accel > 0):
        raise LogError(f"{log.source}: cannot estimate the hover thrust {where}: the mean "
                       f"vertical thrust is {vertical:.4g}; give it (hover_thrust=, "
                       f"--hover-thrust)")
    value = gravity * vertical / (gravity + accel)
    seconds = float(window.sum()) / log.rate
    return value, (f"estimated: mean normalized thrust {where} ({seconds:.1f} s), corrected "
                   f"for tilt and a mean vertical acceleration of {accel:.3g} m/s^2")


def _propagate(ad: np.ndarray, x0: np.ndarray, drive: np.ndarray) -> np.ndarray:
    """States x_k, k = 0..m-1, of x_(k+1) = Ad x_k + drive_k from x_0, for several axes.

    ``x0`` is (axes, s), ``drive`` (m, axes, s).  The recursion x_k = sum_(j<=k) Ad^(k-j) e_j
    (e_0 = x_0, e_j = drive_(j-1)) is summed by recursive doubling: at each level every x_k
    adds Ad^(2^i) times x_(k - 2^i), so m samples take log2(m) vectorized steps; it stops once
    Ad^(2^i) is below 1e-18, when older terms no longer change a double.
    """
    m = len(drive)
    x = np.empty_like(drive)
    x[0] = x0
    x[1:] = drive[:-1]
    power = ad.copy()
    shift = 1
    while shift < m:
        x[shift:] += x[:-shift] @ power.T
        power = power @ power
        shift *= 2
        if np.abs(power).max() < 1e-18:
            break
    return x


def _eso(log: FlightLog, u: np.ndarray, runs: list[tuple[int, int]], omega: float
         ) -> tuple[np.ndarray, np.ndarray]:
    from quadeso.observers import LinearESO

    step = LinearESO(order=3, relative_degree=2, omega=omega).discretize(1.0 / log.rate)
    f_hat = np.full((len(log.t), 3), np.nan)
    innovations = np.full((len(log.t), 3), np.nan)
    for a, b in runs:
        y0 = log.position[a]
        y = log.position[a:b] - y0  # the observer is shift-invariant in y
        x0 = np.column_stack([np.zeros(3), log.velocity[a], np.zeros(3)])
        drive = y[:, :, None] * step.bd[:, 0] + u[a:b, :, None] * step.bd[:, 1]
        x = _propagate(step.ad, x0, drive)
        f_hat[a:b] = x[:, :, 2]
        innovations[a:b] = y - x[:, :, 0]
    return f_hat, innovations


def _ldo(log: FlightLog, u: np.ndarray, runs: list[tuple[int, int]], omega: float
         ) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import lfilter

    h = 1.0 / log.rate
    a = math.exp(-omega * h)
    f_hat = np.full((len(log.t), 3), np.nan)
    innovations = np.full((len(log.t), 3), np.nan)
    for start, stop in runs:
        v = log.velocity[start:stop]
        d = np.zeros_like(v)
        d[:-1] = np.diff(v, axis=0) / h - u[start:stop - 1]
        # d_hat_(k+1) = a d_hat_k + (1 - a) d_k, from d_hat_0 = 0.
        est = lfilter([0.0, 1.0 - a], [1.0, -a], d, axis=0, zi=np.zeros((1, 3)))[0]
        f_hat[start:stop] = est
        innovations[start:stop - 1] = h * (d[:-1] - est[:-1])
    return f_hat, innovations


def _stats(innovations: np.ndarray, settled: np.ndarray) -> dict[str, InnovationStats]:
    out = {}
    pair = settled[:-1] & settled[1:]
    for j, axis in enumerate(AXES):
        e = innovations[:, j]
        use = settled & np.isfinite(e)
        if not use.any():
            out[axis] = InnovationStats(math.nan, math.nan, math.nan, 0)
            continue
        mean = float(e[use].mean())
        rms = float(np.sqrt(np.mean(e[use] ** 2)))
        dev = e - mean
        both = pair & np.isfinite(e[:-1]) & np.isfinite(e[1:])
        var = float(np.sum(dev[use] ** 2))
        lag1 = float(np.sum(dev[:-1][both] * dev[1:][both]) / var) if var > 0 else math.nan
        out[axis] = InnovationStats(rms, mean, lag1, int(use.sum()))
    return out


def replay(log: FlightLog, estimator: str = "eso", omega: float = DEFAULT_OMEGA,
           mass: float | None = None, hover_thrust: float | None = None,
           gravity: float = GRAVITY, settle: float | None = None) -> ReplayResult:
    """Estimate the external force per unit mass on x, y, z over a logged flight.

    See the module for the model, the observers, the thrust scale and the innovation
    statistics.

    Parameters
    ----------
    log : FlightLog
        The flight (e.g. from :func:`quadeso.logs.ulog.read_ulog`).
    estimator : {"eso", "ldo"}
    omega : float
        Observer bandwidth [rad/s].
    mass : float, optional
        Vehicle mass [kg]: needed, and used, only when the log's thrust is in N.
    hover_thrust : float, optional
        Normalized thrust at 1 g, for a normalized thrust (default: estimated from the log).
    gravity : float
        [m/s^2].
    settle : float, optional
        Time after each (re)start left out of the statistics [s]; default
        :data:`SETTLE_BANDWIDTHS` / omega.

    Returns
    -------
    ReplayResult

    Raises
    ------
    ConfigError
        For an unknown estimator, a bad number, a mass with a normalized thrust, a missing
        mass with thrust in N, or a hover thrust with thrust in N.
    LogError
        For a log without valid points, or whose hover thrust cannot be estimated.
    """
    from quadeso.validation import check_nonnegative, check_positive

    if estimator not in ESTIMATORS:
        raise ConfigError(f"unknown estimator {estimator!r}; known: {', '.join(ESTIMATORS)}")
    omega = check_positive("observer bandwidth omega", omega, unit="rad/s")
    gravity = check_positive("gravity", gravity, unit="m/s^2")
    settle = (SETTLE_BANDWIDTHS / omega if settle is None
              else check_nonnegative("settle", settle, unit="s"))
    runs = valid_runs(log.valid)
    if not runs:
        raise LogError(f"{log.source or 'the flight log'} has no valid points")
    b3 = np.full((len(log.t), 3), np.nan)
    b3[log.valid] = thrust_direction(log.attitude[log.valid])
    if log.thrust_unit == "N":
        if hover_thrust is not None:
            raise ConfigError("hover_thrust is the normalized thrust at 1 g; this log's "
                              "thrust is in N: give the mass instead")
        if mass is None:
            raise ConfigError("this log's thrust is in N: replay needs the vehicle's mass "
                              "(mass=, --mass KG)")
        mass = check_positive("mass", mass, unit="kg")
        scale, source = 1.0 / mass, f"thrust in N over the mass {mass:g} kg"
    else:
        if mass is not None:
            raise ConfigError("this log's thrust is normalized (0 to 1 of the largest "
                              "thrust), which a mass does not scale: give the hover thrust "
                              "(hover_thrust=, --hover-thrust), or leave both out to "
                              "estimate it")
        if hover_thrust is None:
            hover_thrust, source = hover_thrust_estimate(log, b3, gravity)
        else:
            hover_thrust = check_positive("hover thrust", hover_thrust)
            source = "given"
        scale = gravity / hover_thrust
    u = b3 * (log.thrust * scale)[:, None]
    u[:, 2] -= gravity
    run = _eso if estimator == "eso" else _ldo
    f_hat, innovations = run(log, u, runs, omega)
    settled = np.zeros(len(log.t), dtype=bool)
    for a, b in runs:
        settled[a:b] = log.t[a:b] - log.t[a] >= settle - 1e-9
    return ReplayResult(
        t=log.t, valid=log.valid, f_hat=f_hat, innovations=innovations, accel_input=u,
        settled=settled, stats=_stats(innovations, settled), estimator=estimator,
        omega=omega, settle=settle, rate=log.rate, gravity=gravity,
        thrust_unit=log.thrust_unit, hover_thrust=hover_thrust, thrust_scale=scale,
        hover_thrust_source=source,
        segments=tuple((float(log.t[a]), float(log.t[b - 1])) for a, b in runs),
        gaps=log.gaps, phases=log.phases, topics=dict(log.topics), missing=log.missing,
        source=log.source)


def replay_text(result: ReplayResult) -> str:
    """What ``quadeso replay`` prints: topics, grid, gaps, thrust scale and the statistics."""
    lines = [f"log: {result.source}"]
    lines += [f"  {signal:9s} {topic}" for signal, topic in result.topics.items()]
    lines.append(f"missing topics: {', '.join(result.missing) if result.missing else 'none'}")
    n, valid = len(result.t), int(result.valid.sum())
    lines.append(f"grid: {n} points at {result.rate:g} Hz, {result.t[0]:.3f} to "
                 f"{result.t[-1]:.3f} s, {valid} valid ({100 * valid / n:.1f} %)")
    if result.gaps:
        lines.append(f"gaps: {len(result.gaps)}: " + ", ".join(
            f"{a:.3f}-{b:.3f} s" for a, b in result.gaps[:10])
            + (f", ... ({len(result.gaps) - 10} more)" if len(result.gaps) > 10 else ""))
    else:
        lines.append("gaps: none")
    lines.append("phases: " + (", ".join(f"{p} from {t:.2f} s" for t, p in result.phases)
                               if result.phases else "none"))
    if result.hover_thrust is not None:
        lines.append(f"hover thrust: {result.hover_thrust:.4f} (normalized; "
                     f"{result.hover_thrust_source})")
    else:
        lines.append(f"thrust scale: {result.thrust_scale:.4g} m/s^2 per N "
                     f"({result.hover_thrust_source})")
    lines.append(f"estimator: {result.estimator}, omega {result.omega:g} rad/s, "
                 f"{len(result.segments)} segment{'s' if len(result.segments) != 1 else ''}, "
                 f"statistics after {result.settle:.3g} s of settling in each")
    unit = result.innovation_unit
    lines.append(f"{'axis':6s}{'f_hat mean':>12s}{'f_hat std':>12s}{'innov rms':>12s}"
                 f"{'innov mean':>12s}{'lag-1 corr':>12s}")
    lines.append(f"{'':6s}{'[m/s^2]':>12s}{'[m/s^2]':>12s}{f'[{unit}]':>12s}{f'[{unit}]':>12s}")
    est = result.estimate_stats()
    for axis in AXES:
        s = result.stats[axis]
        lines.append(f"{axis:6s}{est[axis]['mean']:12.4g}{est[axis]['std']:12.4g}"
                     f"{s.rms:12.4g}{s.mean:12.4g}{s.lag1:12.4f}")
    return "\n".join(lines)


def write_replay_csv(result: ReplayResult, path: Path) -> Path:
    """Write ``replay.csv``: a comment line, the header row, then one row per grid point."""
    from quadeso import __version__
    from quadeso.output import atomic_write

    names, table = result.columns()
    header = (f"# quadeso {__version__} replay of {result.source}: estimator "
              f"{result.estimator}, omega {result.omega:g} rad/s\n" + ",".join(names))
    return atomic_write(path, lambda tmp: np.savetxt(tmp, table, delimiter=",", header=header,
                                                     comments="", fmt="%.10g"))


PHASE_COLORS = {"takeoff": "tab:green", "hover": "tab:blue", "manoeuvre": "tab:orange",
                "landing": "tab:red", "piloted": "tab:purple", "termination": "k"}


def replay_figure(result: ReplayResult, path: Path) -> Path:
    """Write ``replay.png``: f_hat per axis, the phases shaded, the gaps hatched in grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from quadeso.output import atomic_write

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 7), constrained_layout=True)
    t0, t1 = float(result.t[0]), float(result.t[-1])
    handles, seen = [], set()
    for ax, j, axis in zip(axes, range(3), AXES, strict=True):
        for i, (start, phase) in enumerate(result.phases):
            stop = result.phases[i + 1][0] if i + 1 < len(result.phases) else t1
            lo, hi = max(start, t0), min(stop, t1)
            if hi > lo:
                color = PHASE_COLORS.get(phase, "tab:gray")
                ax.axvspan(lo, hi, color=color, alpha=0.08, lw=0)
                if phase not in seen:
                    seen.add(phase)
                    handles.append(Patch(color=color, alpha=0.25, label=phase))
        for lo, hi in result.gaps:
            ax.axvspan(lo, hi, facecolor="0.85", edgecolor="0.5", hatch="//", lw=0)
        ax.plot(result.t, result.f_hat[:, j], color="tab:blue", lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"$\\hat f_{axis}$ [m/s$^2$]")
        ax.grid(alpha=0.3)
    if result.gaps:
        handles.append(Patch(facecolor="0.85", edgecolor="0.5", hatch="//", label="gap"))
    if handles:
        axes[0].legend(handles=handles, loc="upper right", fontsize=8, ncols=len(handles))
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(t0, t1)
    name = Path(result.source).name or "flight log"
    axes[0].set_title(f"External force per unit mass, {result.estimator.upper()} "
                      f"(omega {result.omega:g} rad/s): {name}")

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=120, format="png")

    try:
        return atomic_write(path, write)
    finally:
        plt.close(fig)


__all__ = ["DEFAULT_OMEGA", "ESTIMATORS", "InnovationStats", "ReplayResult",
           "hover_thrust_estimate", "replay", "replay_figure", "replay_text",
           "write_replay_csv"]
