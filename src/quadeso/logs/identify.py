"""Identify the vehicle from a flight: thrust scale, motor lag and linear drag.

The model is the translational part of quadeso's plant, in the earth frame (z up)::

    a = R(eta) e3 T(t) / m - g e3 - D (v - w) / m,        T' = (c u(t) - T) / tau

with ``u`` the logged collective thrust command, ``R(eta) e3`` the thrust direction of the ZYX
Euler angles eta (alpha, beta, gamma of :mod:`quadeso.blocks.plant`), ``tau`` the motor lag
[s], ``D = diag(d_x, d_y, d_z)`` linear drag [N s/m], ``g`` gravity and ``w`` a steady
horizontal wind [m/s], zero unless asked for (``wind=True``: the drag then acts on the air
speed, as quadeso's :class:`quadeso.wind.Wind` makes it act).

What the data determine depends on the command's unit:

* ``normalized`` (0 to 1 of the largest thrust, as PX4 logs it): only ``c / m`` is seen, never
  ``c`` and ``m`` apart (the same accelerations come from twice the mass with twice the
  thrust).  The fit gives the thrust per unit mass ``k = c / m`` [m/s^2 at full command], so
  the hover command ``g / k``, the drag per unit mass ``D / m`` [1/s] and ``tau``; with the
  mass given it also reports ``c = k m`` [N at full command] and ``D`` [N s/m].
* ``N``: the thrust itself is commanded, so the fit gives the mass ``m`` [kg], ``D`` [N s/m]
  and ``tau``.

Method.

* Target: the derivative of the logged velocity by a Savitzky-Golay filter
  (:func:`scipy.signal.savgol_filter`, cubic, a window of :data:`DERIVATIVE_WINDOW` s by
  default), within each run of valid samples only (never across a gap); half a window at the
  end of each run, and :data:`LAG_SETTLE` s at its start, are left out
  (:func:`logged_acceleration`).
* Prediction: the motor lag is the exact discretization of the first-order lag for a command
  linear between samples (:func:`lagged`), started at the command at the start of each run.
  The predicted acceleration passes through the same filter as the logged one (integrated,
  then differentiated by the same Savitzky-Golay filter: :func:`smooth_as_logged`), so that
  the filter's smoothing is not read as motor lag.
* Fit: :func:`scipy.optimize.least_squares` of the acceleration errors of the three axes on
  the fit segment, from the best of a grid of ``tau`` (:data:`TAU_GRID`) with the other
  parameters, which enter linearly, solved exactly.  Standard errors from the Jacobian at the
  solution: the covariance ``(J^T J)^-1 s^2`` with ``s^2`` the residual variance.  The
  residuals are correlated over the filter's window and hold the model's own error, so
  these are the usual least-squares errors, not confidence intervals (the README compares
  them with the spread over repeated flights).
* A parameter whose relative standard error exceeds ``max_relative_error`` (default
  :data:`MAX_RELATIVE_ERROR`) is not determined by the segment: it is reported as
  unidentified (with its fitted value and error for information), fixed at zero (no lag, no
  drag or wind on that axis) and the others fitted again, the worst first, until every one
  left is determined.  A thrust scale the segment does not determine is refused.
* Validation: RMSE and R^2 per axis of the predicted against the logged acceleration, on the
  validation segment and on the fit segment.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.logs.flight import GRAVITY, FlightLog, LogError, thrust_direction, valid_runs

DERIVATIVE_WINDOW = 0.2
"""Default window of the Savitzky-Golay derivative of the logged velocity [s].

The prediction is filtered alike, so the window trades noise for nothing but the fastest
changes: on simulated flights the parameters move by a fraction of a percent from 0.1 to
0.3 s, while 0.05 s at a velocity noise of 3 cm/s leaves the vertical drag unidentified.
The R^2 grows with the window (both sides smoother): compare R^2 at one window."""

DERIVATIVE_ORDER = 3
"""Polynomial order of the Savitzky-Golay derivative."""

FIT_FRACTION = 0.6
"""Default fit segment: this fraction of the usable samples, from the start; validation on the
rest."""

MAX_RELATIVE_ERROR = 0.1
"""Largest relative standard error of an identified parameter (10 %)."""

LAG_SETTLE = 0.3
"""Time at the start of each run of valid samples left out of the fit [s]: the lagged thrust
starts there at the command, and the motor's true state is unknown until the lag has settled
(10 time constants of 30 ms)."""

MIN_SAMPLES = 100
"""Fewest usable samples a segment needs."""

TAU_MAX = 1.0
"""Largest motor lag searched [s]."""

TAU_GRID = (0.0, 0.005, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 0.35, 0.6, 1.0)
"""Motor lags [s] tried for the starting point of the fit."""


AXES = ("x", "y", "z")

__all__ = [
    "DERIVATIVE_WINDOW",
    "MAX_RELATIVE_ERROR",
    "Identification",
    "Parameter",
    "Segment",
    "flight_from_result",
    "identification_figure",
    "identify",
]


# ---------------------------------------------------------------------------------------------
# Records


@dataclass(frozen=True)
class Parameter:
    """One parameter of the identified model.

    Attributes
    ----------
    name : str
        ``thrust_per_mass``, ``mass``, ``time_constant``, ``drag_x`` ... (see
        :attr:`Identification.parameters`).
    unit : str
    value : float or None
        The identified value; None when the data do not determine it.
    stderr : float or None
        Its standard error (None with ``value``).
    identified : bool
        Whether the relative standard error is within the bound.
    fitted, fitted_stderr : float
        Value and standard error of the fit in which it was last free (for an unidentified
        parameter: before it was fixed); NaN for a parameter derived from others.
    note : str
        Why it is unidentified, or how it is derived.
    """

    name: str
    unit: str
    value: float | None
    stderr: float | None
    identified: bool
    fitted: float = math.nan
    fitted_stderr: float = math.nan
    note: str = ""

    @property
    def relative_error(self) -> float:
        """The standard error over |value| (of the last fit when unidentified); inf at 0."""
        value = self.value if self.identified else self.fitted
        err = self.stderr if self.identified else self.fitted_stderr
        if value is None or err is None or not math.isfinite(err):
            return math.inf
        return err / abs(value) if value != 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON)."""
        return {"unit": self.unit, "value": self.value, "stderr": self.stderr,
                "identified": self.identified, "relative_error": self.relative_error,
                "fitted": self.fitted, "fitted_stderr": self.fitted_stderr, "note": self.note}


@dataclass(frozen=True)
class Segment:
    """A time interval of the flight, start <= t < stop [s], and the samples used in it."""

    start: float
    stop: float
    samples: int

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON)."""
        return {"start": self.start, "stop": self.stop, "samples": self.samples}


@dataclass(frozen=True)
class Identification:
    """The vehicle identified from a flight (see the module for the model and method).

    Attributes
    ----------
    thrust_unit : str
        Unit of the log's thrust command: ``normalized`` or ``N``.
    mass_given : float or None
        The mass given to :func:`identify` [kg] (normalized command only).
    gravity : float
        Gravity of the model [m/s^2].
    parameters : dict of str to Parameter
        Normalized command: ``thrust_per_mass`` c/m [m/s^2 at full command],
        ``time_constant`` tau [s], ``drag_x_per_mass`` .. ``drag_z_per_mass`` D/m [1/s], and
        derived: ``hover_command`` g m / c [-]; with the mass given also ``thrust_scale`` c
        [N at full command] and ``drag_x`` .. ``drag_z`` [N s/m].  Command in N: ``mass``
        [kg], ``time_constant`` [s], ``drag_x`` .. ``drag_z`` [N s/m].  With a steady wind
        fitted, also ``wind_x``, ``wind_y`` [m/s].
    fit, validate : Segment
    metrics : dict
        ``{"fit" | "validate": {axis: {"rmse": m/s^2, "r2": -}}}``.
    derivative : dict
        How the target acceleration was made (method, window [s] and samples, order).
    max_relative_error : float
        The bound on the relative standard error of an identified parameter.
    wind_fitted : bool
        Whether a steady horizontal wind was fitted (parameters ``wind_x``, ``wind_y`` [m/s]).
    source : str
        The log's path.
    seconds : float
        Time the identification took [s].
    evaluations : int
        Model evaluations of the least-squares fits.
    t, logged, predicted : ndarray
        Times (n,) and the logged and predicted accelerations (n, 3) [m/s^2] of the
        validation segment's usable samples (for figures; not in :meth:`to_dict`).
    """

    thrust_unit: str
    mass_given: float | None
    gravity: float
    parameters: dict[str, Parameter]
    fit: Segment
    validate: Segment
    metrics: dict[str, dict[str, dict[str, float]]]
    derivative: dict[str, Any]
    max_relative_error: float
    wind_fitted: bool = False
    source: str = ""
    seconds: float = 0.0
    evaluations: int = 0
    t: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    logged: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    predicted: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)

    def value(self, name: str) -> float | None:
        """The identified value of parameter ``name`` (None when unidentified)."""
        return self.parameters[name].value

    @property
    def mass(self) -> float | None:
        """The vehicle's mass [kg]: identified (command in N) or given; else None."""
        if self.thrust_unit == "N":
            return self.value("mass")
        return self.mass_given

    @property
    def drag(self) -> tuple[float | None, float | None, float | None] | None:
        """Linear drag D per axis [N s/m] (None for an unidentified axis); None without mass."""
        if self.mass is None:
            return None
        return tuple(self.value(f"drag_{a}") for a in AXES)  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``identification.json`` (through :func:`quadeso.export.json_safe`)."""
        from quadeso import __version__

        return {"quadeso_version": __version__, "source": self.source,
                "thrust_unit": self.thrust_unit, "mass_given": self.mass_given,
                "gravity": self.gravity, "model": MODEL_TEXT, "wind_fitted": self.wind_fitted,
                "parameters": {k: p.to_dict() for k, p in self.parameters.items()},
                "max_relative_error": self.max_relative_error,
                "segments": {"fit": self.fit.to_dict(), "validate": self.validate.to_dict()},
                "metrics": self.metrics, "derivative": self.derivative,
                "seconds": self.seconds, "evaluations": self.evaluations}

    def format(self) -> str:
        """The parameters with their standard errors and the validation table, as text."""
        lines = [f"model: {MODEL_TEXT}" + ("" if self.wind_fitted else "; no wind fitted"),
                 f"thrust command: {self.thrust_unit}"
                 + ("" if self.mass_given is None else f", mass given {self.mass_given:g} kg"),
                 f"target acceleration: {self.derivative['method']}",
                 f"fit on {_seg(self.fit)}, validated on {_seg(self.validate)}",
                 "",
                 f"{'parameter':<18} {'value':>12} {'std. error':>12} {'rel.':>7}  unit",
                 ]
        for p in self.parameters.values():
            if p.identified:
                rel = p.relative_error
                lines.append(f"{p.name:<18} {p.value:>12.6g} {p.stderr:>12.3g} "
                             f"{_pct(rel):>7}  {p.unit}" + (f"  ({p.note})" if p.note else ""))
            else:
                lines.append(f"{p.name:<18} {'unidentified':>12} {'':>12} {'':>7}  {p.unit}"
                             f"  ({p.note})")
        lines += ["", "acceleration   segment   RMSE [m/s^2]   R^2"]
        for seg in ("validate", "fit"):
            for a in AXES:
                m = self.metrics[seg][a]
                lines.append(f"{'a_' + a:<14} {seg:<9} {m['rmse']:>12.4g}   {m['r2']:>7.4f}")
        lines.append(f"({self.evaluations} model evaluations, {self.seconds:.2f} s)")
        return "\n".join(lines)

    # -----------------------------------------------------------------------------------------
    # The scenario of the identified vehicle

    def scenario_changes(self, base: Any = None) -> tuple[dict[str, Any], list[str]]:
        """The fields of ``base`` the identified vehicle replaces, and notes on each.

        See :meth:`scenario`.
        """
        from quadeso.actuators import Rotors
        from quadeso.wind import Wind

        base = default_base() if base is None else base
        notes: list[str] = []
        changes: dict[str, Any] = {}
        mass = self.mass
        if mass is None:
            mass = base.plant.mass
            notes.append(f"mass {mass:g} kg from the base scenario: a normalized thrust "
                         f"command determines only c/m (give the mass to identify c and D)")
        elif self.thrust_unit == "N":
            notes.append(f"mass {mass:.6g} kg identified")
        else:
            notes.append(f"mass {mass:g} kg given")
        changes["plant"] = replace(base.plant, mass=mass, gravity=self.gravity)

        rotors: Rotors | None = base.rotors
        if rotors is None:
            notes.append("the base scenario has ideal actuation (no rotors): the thrust scale "
                         "and the motor lag are not part of the scenario")
        else:
            rotor_changes: dict[str, float] = {}
            if self.thrust_unit == "normalized":
                c = self.value("thrust_per_mass") * mass
                k_f = c / (4.0 * rotors.speed_max ** 2)
                rotor_changes["thrust_coefficient"] = k_f
                rotor_changes["drag_coefficient"] = rotors.moment_arm * k_f
                notes.append(f"rotors: thrust_coefficient {k_f:.6g} N/(rad/s)^2 so that full "
                             f"command (4 rotors at speed_max {rotors.speed_max:g} rad/s) gives "
                             f"c = {c:.6g} N; drag_coefficient keeps the base's moment arm "
                             f"{rotors.moment_arm:g} m")
            else:
                notes.append("rotors: thrust and drag coefficients of the base scenario (a "
                             "command in N does not tell the largest thrust)")
            tau = self.value("time_constant")
            if tau is None:
                notes.append(f"rotors: time_constant {rotors.time_constant:g} s of the base "
                             f"scenario: the flight does not determine the motor lag")
            else:
                rotor_changes["time_constant"] = tau
                notes.append(f"rotors: time_constant {tau:.6g} s identified")
            changes["rotors"] = replace(rotors, **rotor_changes)

        drag = [self.value(f"drag_{a}") if self.mass is not None else
                (None if self.value(f"drag_{a}_per_mass") is None
                 else self.value(f"drag_{a}_per_mass") * mass) for a in AXES]
        wind = base.wind if base.wind is not None else Wind()
        linear, quadratic = list(wind.drag_linear), list(wind.drag_quadratic)
        for j, a in enumerate(AXES):
            if drag[j] is None:
                notes.append(f"wind: drag_linear {a} {linear[j]:g} N s/m (and drag_quadratic "
                             f"{quadratic[j]:g}) of the base scenario: the flight does not "
                             f"determine the drag on {a}")
                continue
            value = drag[j]
            if value < 0:
                notes.append(f"wind: drag_linear {a} 0 N s/m: the identified {value:.4g} N s/m "
                             f"is negative, which the scenario cannot take")
                value = 0.0
            linear[j], quadratic[j] = value, 0.0
        mean = list(wind.mean)
        if self.wind_fitted:
            for j, a in enumerate(AXES[:2]):
                w = self.value(f"wind_{a}")
                if w is None:
                    notes.append(f"wind: mean {a} {mean[j]:g} m/s of the base scenario: the "
                                 f"flight does not determine the wind along {a}")
                else:
                    mean[j] = w
                    notes.append(f"wind: mean {a} {w:.4g} m/s identified")
        if any(d is not None for d in drag) or mean != list(wind.mean):
            changes["wind"] = replace(wind, mean=tuple(mean), drag_linear=tuple(linear),
                                      drag_quadratic=tuple(quadratic))
            notes.append("wind: the identified drag is linear, so drag_quadratic is 0 on the "
                         "axes it replaces; the base scenario's turbulence and gusts are kept"
                         + ("" if self.wind_fitted else ", and its mean wind"))
        return changes, notes

    def scenario(self, base: Any = None) -> Any:
        """A :class:`quadeso.scenario.Scenario`: ``base`` flown by the identified vehicle.

        ``base`` (default :func:`default_base`: the realistic PID hover) gives everything the
        flight does not: the controller, the reference, the inertia, the rotors' geometry and
        speed limits, sensors and wind.  Replaced: ``plant.mass`` (identified or given; the
        base's for a normalized command without a mass) and ``plant.gravity``; with rotors,
        ``thrust_coefficient`` (normalized command: so that full command, four rotors at
        ``speed_max``, gives c; ``drag_coefficient`` keeps the base's k_m / k_f) and
        ``time_constant`` (when identified); the linear drag of ``wind`` (quadeso's linear
        drag is :attr:`quadeso.wind.Wind.drag_linear`), axis by axis where identified, with
        ``drag_quadratic`` 0 there, and with a steady wind fitted its ``mean`` where
        identified.  :meth:`scenario_changes` gives the notes.

        Raises
        ------
        ConfigError
            When the base's rotors cannot hover the identified vehicle, or another check of
            the scenario fails.
        """
        base = default_base() if base is None else base
        changes, _ = self.scenario_changes(base)
        return replace(base, **changes)


MODEL_TEXT = ("a = R(eta) e3 T / m - g e3 - D (v - w) / m,  T' = (c u - T) / tau  (earth frame "
              "z up, u the thrust command, D = diag(d_x, d_y, d_z) linear drag, w a steady "
              "horizontal wind, 0 unless fitted)")
"""The identified model in one line."""


def default_base() -> Any:
    """The base scenario of :meth:`Identification.scenario`: the realistic PID hover.

    :func:`quadeso.experiments.experiment_config` ``("hover", "pid", conditions="realistic")``,
    the scenario of ``scenarios/hover_pid_realistic.toml``.
    """
    from quadeso.experiments import experiment_config

    return experiment_config("hover", "pid", conditions="realistic")


def _seg(s: Segment) -> str:
    return f"[{s.start:.3f}, {s.stop:.3f}) s ({s.samples} samples)"


def _pct(rel: float) -> str:
    return f"{100 * rel:.2g}%" if math.isfinite(rel) else "inf"


# ---------------------------------------------------------------------------------------------
# Signals


def window_samples(window: float, rate: float) -> int:
    """The odd number of samples of a ``window`` [s] at ``rate`` [Hz] (at least 7)."""
    n = max(2 * DERIVATIVE_ORDER + 1, round(window * rate))
    return n if n % 2 else n + 1


def _needed_finite(log: FlightLog) -> np.ndarray:
    """Samples whose velocity, attitude and thrust are all finite (and marked valid)."""
    ok = log.valid.copy()
    ok &= np.all(np.isfinite(log.velocity), axis=1)
    ok &= np.all(np.isfinite(log.attitude), axis=1)
    ok &= np.isfinite(log.thrust)
    return ok


def logged_acceleration(log: FlightLog, window: float = DERIVATIVE_WINDOW,
                        runs: list[tuple[int, int]] | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The derivative of the logged velocity and the samples where it is usable.

    Savitzky-Golay (:data:`DERIVATIVE_ORDER`, ``window`` seconds rounded to an odd number of
    samples) within each run of valid samples; runs shorter than the window give none, and
    half a window at each end of a run is left out, and :data:`LAG_SETTLE` at its start.
    Returns ``(acceleration (n, 3) [m/s^2], NaN where unusable; usable (n,) bool)``.
    """
    from scipy.signal import savgol_filter

    n_win = window_samples(window, log.rate)
    half = n_win // 2
    acc = np.full((len(log.t), 3), np.nan)
    usable = np.zeros(len(log.t), bool)
    for a, b in (valid_runs(_needed_finite(log)) if runs is None else runs):
        if b - a < n_win:
            continue
        acc[a:b] = savgol_filter(log.velocity[a:b], n_win, DERIVATIVE_ORDER, deriv=1,
                                 delta=1.0 / log.rate, axis=0, mode="interp")
        settle = max(half, math.ceil(LAG_SETTLE * log.rate))
        usable[a + settle:b - half] = True
    return acc, usable


def lagged(u: np.ndarray, tau: float, dt: float, runs: list[tuple[int, int]]) -> np.ndarray:
    """``u`` through the first-order lag ``tau`` [s], within each run of valid samples.

    The exact discretization of ``y' = (u - y) / tau`` for ``u`` linear between samples (a
    log samples a command that changes faster than its rate): ``y[k] = a y[k-1] + b0 u[k] +
    b1 u[k-1]`` with ``a = exp(-dt / tau)``, ``r = tau (1 - a) / dt``, ``b0 = 1 - r``,
    ``b1 = r - a`` (``y = u`` for ``tau`` = 0), started at ``y = u`` at each run's start; NaN
    outside the runs.
    """
    from scipy.signal import lfilter

    y = np.full(len(u), np.nan)
    if tau <= 0:
        for i, j in runs:
            y[i:j] = u[i:j]
        return y
    a = math.exp(-dt / tau)
    r = tau * -math.expm1(-dt / tau) / dt
    b0, b1 = 1.0 - r, r - a
    for i, j in runs:
        seg = u[i:j]
        y[i:j] = lfilter([b0, b1], [1.0, -a], seg, zi=[(1.0 - b0) * seg[0]])[0]
    return y


def smooth_as_logged(acc: np.ndarray, dt: float, window: int,
                     runs: list[tuple[int, int]]) -> np.ndarray:
    """``acc`` (n, k) through the filter that made the logged acceleration from the velocity.

    Within each run of at least ``window`` samples: integrated by the trapezoid rule, then
    differentiated by the Savitzky-Golay filter of :func:`logged_acceleration`; so the
    prediction and the logged acceleration are smoothed alike (the filter's attenuation of
    fast changes would otherwise be read as motor lag).  NaN elsewhere.
    """
    from scipy.integrate import cumulative_trapezoid
    from scipy.signal import savgol_filter

    out = np.full(acc.shape, np.nan)
    for a, b in runs:
        if b - a < window:
            continue
        v = cumulative_trapezoid(acc[a:b], dx=dt, axis=0, initial=0.0)
        out[a:b] = savgol_filter(v, window, DERIVATIVE_ORDER, deriv=1, delta=dt, axis=0,
                                 mode="interp")
    return out


# ---------------------------------------------------------------------------------------------
# Segments


def _check_interval(name: str, seg: Any, log: FlightLog) -> tuple[float, float]:
    try:
        start, stop = (float(v) for v in seg)
    except (TypeError, ValueError):
        raise LogError(f"{name} segment must be two times (T0, T1) [s], got {seg!r}") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise LogError(f"{name} segment must be finite times [s], got ({start:g}, {stop:g})")
    if stop <= start:
        raise LogError(f"{name} segment [{start:g}, {stop:g}) s is empty: T1 must be > T0")
    t0 = float(log.t[0])
    t1 = float(log.t[-1]) + 1.0 / log.rate
    slack = 0.5 / log.rate
    if start < t0 - slack or stop > t1 + slack:
        raise LogError(f"{name} segment [{start:g}, {stop:g}) s lies outside the flight "
                       f"[{t0:g}, {t1:g}) s")
    return start, stop


def _count(log: FlightLog, usable: np.ndarray, start: float, stop: float) -> int:
    return int(np.count_nonzero(usable & (log.t >= start) & (log.t < stop)))


def _refuse_thin(name: str, log: FlightLog, usable: np.ndarray, start: float,
                 stop: float, window: float) -> int:
    n = _count(log, usable, start, stop)
    if n < MIN_SAMPLES:
        inside = (log.t >= start) & (log.t < stop)
        why = ("it holds no valid samples: it lies in gaps of the log" if not
               np.any(log.valid & inside) else
               f"the valid samples it holds lie within {window:g} s derivative windows of "
               f"gaps or of the log's ends")
        raise LogError(f"{name} segment [{start:g}, {stop:g}) s has {n} usable samples, fewer "
                       f"than the {MIN_SAMPLES} needed: {why}")
    return n


def _segments(log: FlightLog, usable: np.ndarray, fit: Any, validate: Any,
              window: float) -> tuple[Segment, Segment]:
    """The fit and validation segments (defaults of :func:`identify`), checked."""
    idx = np.flatnonzero(usable)
    if len(idx) < 2 * MIN_SAMPLES:
        raise LogError(f"the flight has {len(idx)} usable samples (valid, finite and away from "
                       f"gaps by half a {window:g} s derivative window), fewer than the "
                       f"{2 * MIN_SAMPLES} a fit and a validation need")
    first, end = float(log.t[idx[0]]), float(log.t[idx[-1]]) + 1.0 / log.rate
    given = {"fit": fit, "validate": validate}
    checked = {k: (None if v is None else _check_interval(k, v, log)) for k, v in given.items()}
    if checked["fit"] is None and checked["validate"] is None:
        split = float(log.t[idx[int(FIT_FRACTION * len(idx))]])
        checked = {"fit": (first, split), "validate": (split, end)}
    for name, other in (("fit", "validate"), ("validate", "fit")):
        if checked[name] is None:
            start, stop = checked[other]
            before, after = (first, start), (stop, end)
            n_before = _count(log, usable, *before) if before[1] > before[0] else 0
            n_after = _count(log, usable, *after) if after[1] > after[0] else 0
            if max(n_before, n_after) < MIN_SAMPLES:
                raise LogError(f"no {name} segment is left outside the {other} segment "
                               f"[{start:g}, {stop:g}) s: give one ({n_before} usable samples "
                               f"before it, {n_after} after, {MIN_SAMPLES} needed)")
            checked[name] = after if n_after >= n_before else before
    (f0, f1), (v0, v1) = checked["fit"], checked["validate"]
    n_fit = _refuse_thin("fit", log, usable, f0, f1, window)
    n_val = _refuse_thin("validate", log, usable, v0, v1, window)
    if f0 < v1 and v0 < f1:
        raise LogError(f"the validate segment [{v0:g}, {v1:g}) s overlaps the fit segment "
                       f"[{f0:g}, {f1:g}) s: a validation needs samples the fit did not use")
    return Segment(f0, f1, n_fit), Segment(v0, v1, n_val)


# ---------------------------------------------------------------------------------------------
# The fit


N_PARAMS = 7
"""Parameters of the fit, in order: thrust scale (c/m or m), tau, drag x, y, z (D/m or D),
steady wind x, y [m/s]."""

SCALE, TAU, DRAG, WIND = 0, 1, 2, 5
"""Offsets in the parameter vector."""


@dataclass
class _Problem:
    """The data of one identification and the model's prediction from a parameter vector."""

    normalized: bool
    direction: np.ndarray  # R e3 (n, 3)
    velocity: np.ndarray
    command: np.ndarray
    target: np.ndarray  # logged acceleration (n, 3)
    runs: list[tuple[int, int]]
    dt: float
    gravity: float
    window: int
    evaluations: int = 0
    _term_cache: dict[float, np.ndarray] = field(default_factory=dict)
    smooth_velocity: np.ndarray = field(init=False)
    smooth_one: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.smooth_velocity = self.smoothed(self.velocity)
        self.smooth_one = self.smoothed(np.ones((len(self.velocity), 1)))[:, 0]

    def smoothed(self, x: np.ndarray) -> np.ndarray:
        """``x`` (n, k) through the filter of the logged acceleration (:func:`smooth_as_logged`)."""
        return smooth_as_logged(x, self.dt, self.window, self.runs)

    def thrust_term(self, tau: float) -> np.ndarray:
        """R e3 times the lagged command, smoothed (n, 3) (cached per tau)."""
        key = float(tau)
        if key not in self._term_cache:
            if len(self._term_cache) > 64:
                self._term_cache.clear()
            thrust = lagged(self.command, key, self.dt, self.runs)
            self._term_cache[key] = self.smoothed(self.direction * thrust[:, None])
        return self._term_cache[key]

    def predict(self, p: np.ndarray, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """The predicted acceleration (m, 3) at ``rows``, smoothed as the logged one is.

        The model's acceleration is integrated (trapezoid) within each run and differentiated
        by the filter of the logged velocity (:func:`smooth_as_logged`); the filter being
        linear, it is applied to each term once (the thrust's once per tau).
        """
        self.evaluations += 1
        scale, tau, drag = p[SCALE], p[TAU], p[DRAG:DRAG + 3]
        wind = np.array([p[WIND], p[WIND + 1], 0.0])
        gain = scale if self.normalized else 1.0 / scale
        per_mass = drag if self.normalized else drag / scale
        one = self.smooth_one[rows][:, None]
        acc = (gain * self.thrust_term(tau)[rows]
               - per_mass * (self.smooth_velocity[rows] - wind * one))
        acc[:, 2] -= self.gravity * one[:, 0]
        return acc

    def linear_start(self, rows: np.ndarray, free: np.ndarray,
                     tau: float) -> tuple[np.ndarray, float]:
        """Parameters at a given tau, the others solved by linear least squares.

        ``free`` marks the free parameters; the drag and wind of the others are 0.  The
        model is linear in the gain, the drag per unit mass and the force of the wind (drag
        times wind).  Returns (parameters (N_PARAMS,), residual sum of squares).
        """
        ones = self.smooth_one[rows]
        rhs = self.target[rows].copy()
        rhs[:, 2] += self.gravity * ones
        columns = [self.thrust_term(tau)[rows].ravel()]  # the gain
        kinds: list[tuple[str, int]] = []
        for j in range(3):
            if free[DRAG + j]:
                col = np.zeros((len(rows), 3))
                col[:, j] = -self.smooth_velocity[rows, j]
                columns.append(col.ravel())
                kinds.append(("drag", j))
        for j in range(2):
            if free[WIND + j]:
                col = np.zeros((len(rows), 3))
                col[:, j] = ones
                columns.append(col.ravel())
                kinds.append(("force", j))
        a = np.column_stack(columns)
        theta, *_ = np.linalg.lstsq(a, rhs.ravel(), rcond=None)
        r = a @ theta - rhs.ravel()
        gain = max(float(theta[0]), 1e-6)
        per_mass, force = np.zeros(3), np.zeros(2)
        for (kind, j), value in zip(kinds, theta[1:], strict=True):
            (per_mass if kind == "drag" else force)[j] = value
        out = np.zeros(N_PARAMS)
        out[TAU] = tau
        out[SCALE] = gain if self.normalized else 1.0 / gain
        out[DRAG:DRAG + 3] = per_mass if self.normalized else per_mass / gain
        for j in range(2):
            if free[WIND + j] and per_mass[j] != 0:
                out[WIND + j] = force[j] / per_mass[j]
        return out, float(r @ r)


def _covariance(jac: np.ndarray, rss: float, n: int) -> np.ndarray:
    """(J^T J)^-1 s^2 with s^2 = rss / (n - p); inf where J^T J is singular."""
    p = jac.shape[1]
    s2 = rss / max(n - p, 1)
    jtj = jac.T @ jac
    scale = np.sqrt(np.diag(jtj))
    if not np.all(np.isfinite(jtj)) or np.any(scale == 0):
        return np.full((p, p), np.inf)
    inner = jtj / np.outer(scale, scale)
    if np.linalg.cond(inner) > 1e12:
        return np.full((p, p), np.inf)
    return np.linalg.inv(inner) / np.outer(scale, scale) * s2


def _fit(problem: _Problem, rows: np.ndarray,
         free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares fit of the free parameters, the others at 0.

    Returns (parameters (N_PARAMS,), standard errors (N_PARAMS,), 0 for the fixed ones).
    """
    from scipy.optimize import least_squares

    tau_grid = TAU_GRID if free[TAU] else (0.0,)
    starts = [problem.linear_start(rows, free, tau) for tau in tau_grid]
    x0 = min(starts, key=lambda s: s[1])[0]
    index = np.flatnonzero(free)
    target = problem.target[rows].ravel()

    def residual(x: np.ndarray) -> np.ndarray:
        p = x0.copy()
        p[index] = x
        return problem.predict(p, rows).ravel() - target

    lower = np.full(N_PARAMS, -np.inf)
    upper = np.full(N_PARAMS, np.inf)
    lower[SCALE], lower[TAU], upper[TAU] = 1e-9, 0.0, TAU_MAX
    lower, upper = lower[index], upper[index]
    start = np.clip(x0[index], lower, upper)
    sol = least_squares(residual, start, bounds=(lower, upper), x_scale="jac",
                        diff_step=1e-6, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    p = x0.copy()
    p[index] = sol.x
    cov = _covariance(sol.jac, float(2 * sol.cost), len(target))
    err = np.zeros(N_PARAMS)
    err[index] = np.sqrt(np.clip(np.diag(cov), 0, np.inf))
    return p, err


def _metrics(predicted: np.ndarray, logged: np.ndarray) -> dict[str, dict[str, float]]:
    out = {}
    for j, a in enumerate(AXES):
        e = predicted[:, j] - logged[:, j]
        ss_res = float(e @ e)
        dev = logged[:, j] - logged[:, j].mean()
        ss_tot = float(dev @ dev)
        out[a] = {"rmse": math.sqrt(ss_res / len(e)),
                  "r2": 1.0 - ss_res / ss_tot if ss_tot > 0 else math.nan}
    return out


def identify(log: FlightLog, fit: tuple[float, float] | None = None,
             validate: tuple[float, float] | None = None, mass: float | None = None, *,
             wind: bool = False, window: float = DERIVATIVE_WINDOW, gravity: float = GRAVITY,
             max_relative_error: float = MAX_RELATIVE_ERROR) -> Identification:
    """Identify thrust scale, motor lag and linear drag from ``log`` (see the module).

    Parameters
    ----------
    log : FlightLog
        The flight, in quadeso's frames.
    fit, validate : (float, float) or None
        Segments start <= t < stop [s].  Default: the fit on the first
        :data:`FIT_FRACTION` of the usable samples, the validation on the rest; one given
        alone, the other is the longer part of the flight before or after it.
    mass : float or None
        The vehicle's mass [kg], for a normalized command: with it, the thrust scale c [N] and
        the drag D [N s/m] are reported too.  Refused for a command in N (the fit gives m).
    wind : bool
        Also fit a steady horizontal wind (w_x, w_y) [m/s]: the drag then acts on the
        velocity relative to the air, ``-D (v - w) / m`` (a flight outdoors; without it a
        steady wind's force is read as drag).
    window : float
        Window of the velocity's Savitzky-Golay derivative [s].
    gravity : float
        [m/s^2].
    max_relative_error : float
        Largest relative standard error of an identified parameter.

    Raises
    ------
    LogError
        For a segment outside the flight, empty, without enough usable samples (one in gaps
        only), overlapping segments, a log without enough usable samples, or a flight that does
        not determine the thrust scale.
    """
    from quadeso.validation import check_positive

    started = time.perf_counter()
    if not isinstance(log, FlightLog):
        raise LogError(f"identify needs a quadeso.logs.FlightLog, got {type(log).__name__}")
    normalized = log.thrust_unit == "normalized"
    if mass is not None:
        if not normalized:
            raise LogError("mass is for a normalized thrust command: with the thrust in N the "
                           "fit identifies the mass")
        mass = check_positive("mass", mass, "kg")
    window = check_positive("derivative window", window, "s")
    gravity = check_positive("gravity", gravity, "m/s^2")
    max_relative_error = check_positive("max_relative_error", max_relative_error)
    if len(log.t) < 2:
        raise LogError("the flight log holds fewer than 2 samples")

    runs = valid_runs(_needed_finite(log))
    acc, usable = logged_acceleration(log, window, runs)
    fit_seg, val_seg = _segments(log, usable, fit, validate, window)
    rows_fit = np.flatnonzero(usable & (log.t >= fit_seg.start) & (log.t < fit_seg.stop))
    rows_val = np.flatnonzero(usable & (log.t >= val_seg.start) & (log.t < val_seg.stop))

    names, units = parameter_names(normalized)
    problem = _Problem(normalized, thrust_direction(np.nan_to_num(log.attitude)),
                       np.nan_to_num(log.velocity), np.nan_to_num(log.thrust), acc, runs,
                       1.0 / log.rate, gravity, window_samples(window, log.rate))

    free = np.ones(N_PARAMS, bool)
    free[WIND:] = wind
    last: dict[int, tuple[float, float]] = {}
    while True:
        p, err = _fit(problem, rows_fit, free)
        for i in np.flatnonzero(free):
            last[int(i)] = (float(p[i]), float(err[i]))
        rel = np.where(free, err / np.maximum(np.abs(p), 1e-300), 0.0)
        if rel[SCALE] > max_relative_error:
            raise LogError(f"the fit segment [{fit_seg.start:g}, {fit_seg.stop:g}) s does not "
                           f"determine the thrust scale ({names[SCALE]}: relative standard "
                           f"error {_pct(float(rel[SCALE]))} > {_pct(max_relative_error)})")
        worst = int(np.argmax(rel))
        if rel[worst] <= max_relative_error:
            break
        free[worst] = False
        if worst in (DRAG, DRAG + 1):  # no drag on an axis: no wind seen through it
            free[WIND + worst - DRAG] = False

    parameters: dict[str, Parameter] = {}
    for i, (name, unit) in enumerate(zip(names, units, strict=True)):
        if i >= WIND and not wind:
            continue
        fitted, fitted_err = last.get(i, (math.nan, math.nan))
        if free[i]:
            parameters[name] = Parameter(name, unit, float(p[i]), float(err[i]), True,
                                         fitted, fitted_err)
            continue
        what = {TAU: "no lag", WIND: "no wind", WIND + 1: "no wind"}.get(
            i, "no drag on this axis")
        if math.isnan(fitted):
            why = f"the drag on {AXES[i - WIND]} is unidentified"
        else:
            rel_i = fitted_err / abs(fitted) if fitted else math.inf
            why = (f"fit {fitted:.3g} +- {fitted_err:.2g}: relative error {_pct(rel_i)} > "
                   f"{_pct(max_relative_error)}")
        parameters[name] = Parameter(name, unit, None, None, False, fitted, fitted_err,
                                     f"{why}; fixed at 0 ({what}) in the fit of the others")
    parameters.update(_derived(parameters, normalized, mass, gravity))

    pred_fit = problem.predict(p, rows_fit)
    pred_val = problem.predict(p, rows_val)
    metrics = {"validate": _metrics(pred_val, acc[rows_val]),
               "fit": _metrics(pred_fit, acc[rows_fit])}
    n_win = problem.window
    derivative = {"method": f"Savitzky-Golay derivative of the logged velocity (scipy.signal."
                            f"savgol_filter, order {DERIVATIVE_ORDER}, window {n_win} samples "
                            f"= {n_win / log.rate:.4g} s), within valid runs only",
                  "window_s": n_win / log.rate, "window_samples": n_win,
                  "order": DERIVATIVE_ORDER, "rate_hz": log.rate}
    return Identification(
        thrust_unit=log.thrust_unit, mass_given=mass, gravity=gravity, parameters=parameters,
        fit=fit_seg, validate=val_seg, metrics=metrics, derivative=derivative,
        max_relative_error=max_relative_error, wind_fitted=wind, source=log.source,
        seconds=time.perf_counter() - started, evaluations=problem.evaluations,
        t=log.t[rows_val].copy(), logged=acc[rows_val].copy(), predicted=pred_val)


def parameter_names(normalized: bool) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Names and units of the fitted parameters, in the order of :data:`N_PARAMS`."""
    if normalized:
        return (("thrust_per_mass", "time_constant", "drag_x_per_mass", "drag_y_per_mass",
                 "drag_z_per_mass", "wind_x", "wind_y"),
                ("m/s^2", "s", "1/s", "1/s", "1/s", "m/s", "m/s"))
    return (("mass", "time_constant", "drag_x", "drag_y", "drag_z", "wind_x", "wind_y"),
            ("kg", "s", "N s/m", "N s/m", "N s/m", "m/s", "m/s"))


def _derived(params: dict[str, Parameter], normalized: bool, mass: float | None,
             gravity: float) -> dict[str, Parameter]:
    """Parameters derived from the fitted ones (standard errors by first-order propagation)."""
    out: dict[str, Parameter] = {}
    if not normalized:
        return out
    k = params["thrust_per_mass"]
    out["hover_command"] = Parameter("hover_command", "-", gravity / k.value,
                                     gravity * k.stderr / k.value ** 2, True,
                                     note="g / thrust_per_mass")
    if mass is None:
        return out
    out["thrust_scale"] = Parameter("thrust_scale", "N", k.value * mass, k.stderr * mass, True,
                                    note="thrust_per_mass x mass: thrust at full command")
    for a in AXES:
        d = params[f"drag_{a}_per_mass"]
        if d.identified:
            out[f"drag_{a}"] = Parameter(f"drag_{a}", "N s/m", d.value * mass, d.stderr * mass,
                                         True, note=f"drag_{a}_per_mass x mass")
        else:
            out[f"drag_{a}"] = Parameter(f"drag_{a}", "N s/m", None, None, False,
                                         note=f"drag_{a}_per_mass is unidentified")
    return out


# ---------------------------------------------------------------------------------------------
# A flight from a simulation, and the figure


def flight_from_result(result: Any, thrust_unit: str = "normalized", *,
                       thrust_signal: str | None = None, max_thrust: float | None = None,
                       velocity_noise: float = 0.0, seed: int = 0,
                       source: str = "") -> FlightLog:
    """The :class:`FlightLog` of a quadeso simulation, in quadeso's frames.

    Position, velocity and attitude are the plant's states (with Gaussian noise of
    ``velocity_noise`` [m/s] on the velocity, from ``seed``), the body rates ``W(eta) eta'``
    of its Euler rates, the grid that of the recorded series, and the thrust command
    ``thrust_signal``: by default ``actuation.lim_thrust`` (the collective thrust the rotors
    are driven towards, after their limits) with rotors, else ``actuation.thrust``.
    ``normalized`` divides it by ``max_thrust`` [N] (default: the rotors'
    :attr:`~quadeso.actuators.Rotors.max_thrust`).  The set point is the run's reference.
    """
    from quadeso.logs.synthetic import body_rates

    sig = result.signals
    sc = result.scenario
    if thrust_signal is None:
        thrust_signal = "actuation.lim_thrust" if "actuation.lim_thrust" in sig \
            else "actuation.thrust"
    thrust = np.array(sig[thrust_signal], dtype=float)
    if thrust_unit == "normalized":
        if max_thrust is None:
            if sc.rotors is None:
                raise LogError("a normalized thrust needs max_thrust [N] for a scenario without "
                               "rotors")
            max_thrust = sc.rotors.max_thrust
        thrust = thrust / max_thrust
    elif thrust_unit != "N":
        raise LogError(f"thrust_unit must be 'normalized' or 'N', got {thrust_unit!r}")
    t = np.array(result.t, dtype=float)
    position = sig.columns(["plant.x", "plant.y", "plant.z"])
    velocity = sig.columns(["plant.vx", "plant.vy", "plant.vz"]).copy()
    if velocity_noise > 0:
        velocity += np.random.default_rng(seed).normal(0.0, velocity_noise, velocity.shape)
    attitude = sig.columns(["plant.phi", "plant.theta", "plant.psi"])
    # omega = W(eta) eta' (both plant models hold Euler rates)
    rates = body_rates(attitude, sig.columns(["plant.dphi", "plant.dtheta", "plant.dpsi"]))
    rate = 1.0 / (sc.dt * sc.record_every)
    return FlightLog(t=t, rate=rate, position=position, velocity=velocity, attitude=attitude,
                     rates=rates, thrust=thrust, thrust_unit=thrust_unit,
                     topics={"thrust": thrust_signal, "setpoint": "reference"},
                     source=source or "simulation",
                     setpoint=np.array(result.reference, dtype=float))


def identification_figure(ident: Identification, path: str | Path) -> Path:
    """Predicted against logged acceleration per axis on the validation segment (PNG)."""
    from quadeso.plots import plt, save

    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    t = ident.t
    gap = np.flatnonzero(np.diff(t) > 1.5 / ident.derivative["rate_hz"])
    for j, (ax, a) in enumerate(zip(axes, AXES, strict=True)):
        logged = ident.logged[:, j].copy()
        predicted = ident.predicted[:, j].copy()
        if len(gap):  # break the lines at gaps
            tt = np.insert(t, gap + 1, np.nan)
            logged, predicted = np.insert(logged, gap + 1, np.nan), np.insert(predicted,
                                                                              gap + 1, np.nan)
        else:
            tt = t
        m = ident.metrics["validate"][a]
        ax.plot(tt, logged, color="0.4", lw=1.0, label="logged (velocity derivative)")
        ax.plot(tt, predicted, color="tab:blue", lw=1.0, label="identified model")
        ax.set_ylabel(f"a_{a} [m/s^2]")
        ax.set_title(f"{a}: RMSE {m['rmse']:.3g} m/s^2, R^2 {m['r2']:.4f}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Validation [{ident.validate.start:.2f}, {ident.validate.stop:.2f}) s"
                 + (f": {ident.source}" if ident.source else ""), fontsize=10)
    fig.tight_layout()
    return save(fig, Path(path))
