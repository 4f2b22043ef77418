"""Simulation against flight: a scenario that flies a log's set point, and the two compared.

:func:`flight_scenario` turns a scenario (for example the one ``quadeso identify`` writes)
into one that flies the logged set point over a stretch of the flight: its reference is a
:class:`~quadeso.references.TableReference` of the set point, its clock starts at the
stretch's start (the table's ``origin``), its initial position and heading are the logged
ones there.  :func:`compare_flight` puts the simulated and the logged trajectories on one
grid, the log's, and scores both with the same definitions as quadeso's metrics, by the
trapezoidal rule on that grid; :func:`overlay_figure` draws them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.logs.flight import FlightLog, LogError
from quadeso.result import Metrics
from quadeso.states import AXES, AXIS_UNITS

START_SPEED = 0.2
"""Logged speed at the start [m/s] above which a note says the simulation starts at rest."""


def _stretch(log: FlightLog, start: float | None, stop: float | None) -> tuple[float, float]:
    t0 = float(log.t[0]) if start is None else float(start)
    t1 = float(log.t[-1]) if stop is None else float(stop)
    if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0:
        raise LogError(f"{log.source or 'flight'}: the stretch [{t0:g}, {t1:g}] s is empty")
    if t0 < log.t[0] - 1e-9 or t1 > log.t[-1] + 1e-9:
        raise LogError(f"{log.source or 'flight'}: the stretch [{t0:g}, {t1:g}] s is not "
                       f"inside the flight [{log.t[0]:g}, {log.t[-1]:g}] s")
    return t0, t1


def logged_reference(log: FlightLog, start: float | None = None, stop: float | None = None,
                     degree: int = 5) -> tuple[Any, list[str]]:
    """The :class:`TableReference` of the log's set point over [start, stop] [s], and notes.

    Time 0 of the table is ``start`` (its ``origin``).  Where the log has no set point (no
    set point topic, or an axis PX4 did not control by position), the logged position and
    heading stand in for it, and a note says on how much of the stretch.  Samples in gaps are
    left out.
    """
    from quadeso.references import MAX_TABLE_SAMPLES, TableReference

    t0, t1 = _stretch(log, start, stop)
    rows = (log.t >= t0 - 1e-9) & (log.t <= t1 + 1e-9) & log.valid
    if rows.sum() < degree + 1:
        raise LogError(f"{log.source or 'flight'}: [{t0:g}, {t1:g}] s has {int(rows.sum())} "
                       f"valid samples; a reference of degree {degree} needs {degree + 1}")
    flown = np.column_stack([log.position[rows], np.unwrap(log.attitude[rows, 2])])
    notes = []
    if log.setpoint is None:
        values = flown
        notes.append("reference: the log has no set point topic, so the flown path (logged "
                     "position and heading) is the reference")
    else:
        values = log.setpoint[rows].copy()
        for j, axis in enumerate(AXES):
            lacking = ~np.isfinite(values[:, j])
            if lacking.any():
                values[lacking, j] = flown[lacking, j]
                notes.append(f"reference {axis}: no logged set point on "
                             f"{100 * lacking.mean():.0f} % of the stretch; the flown "
                             f"{axis} stands in there")
    t = log.t[rows] - t0
    if len(t) > MAX_TABLE_SAMPLES:
        notes.append(f"reference: {len(t)} samples thinned to {MAX_TABLE_SAMPLES} on an even "
                     f"grid ({(MAX_TABLE_SAMPLES - 1) / (t[-1] - t[0]):.3g} Hz)")
    table = TableReference.from_samples(t, values[:, :3], values[:, 3], degree=degree,
                                        origin=t0)
    return table, notes


def flight_scenario(scenario: Any, log: FlightLog, start: float | None = None,
                    stop: float | None = None, degree: int = 5) -> tuple[Any, list[str]]:
    """``scenario`` flying the log's set point over [start, stop] [s], and notes.

    The reference is :func:`logged_reference`; the duration the stretch's, cut to a whole
    number of steps ``dt`` (and of control periods in sampled execution); the initial
    position and heading the logged ones at ``start``.  The simulation starts at rest with
    the hover thrust; a note says when the vehicle was moving faster than
    :data:`START_SPEED` there.
    """
    from quadeso.scenario import InitialCondition

    table, notes = logged_reference(log, start, stop, degree)
    step = scenario.dt * scenario.steps_per_sample
    duration = math.floor((table.time[-1] + 1e-9) / step) * step
    if duration <= 0.0:
        raise LogError(f"{log.source or 'flight'}: the stretch is shorter than one step of "
                       f"{step:g} s")
    i = int(np.searchsorted(log.t, table.origin - 1e-9))
    while i < len(log.t) and not log.valid[i]:
        i += 1
    speed = float(np.linalg.norm(log.velocity[i]))
    if speed > START_SPEED:
        notes.append(f"start: the vehicle moved at {speed:.2f} m/s at t = {log.t[i]:g} s of "
                     f"the log; the simulation starts at rest")
    initial = InitialCondition(position=tuple(float(v) for v in log.position[i]),
                               yaw=float(table.psi[0]), thrust=scenario.initial.thrust)
    return scenario.with_(reference=table, duration=duration, initial=initial), notes


def sampled_metrics(t: np.ndarray, error: np.ndarray, tilt: np.ndarray,
                    thrust_ratio: np.ndarray | None) -> Metrics:
    """The metrics of quadeso computed from samples, by the trapezoidal rule over ``t`` (from t[0]).

    ``error`` (n, 4) is R - output per axis, ``tilt`` (n,) [rad], ``thrust_ratio`` (n,) the
    thrust over the weight (None: unknown, NaN).  ITAE weighs by t - t[0]; ``effort`` (the
    controller's command) is not known of a flight and is NaN.
    """
    from scipy.integrate import trapezoid

    span = float(t[-1] - t[0])
    tau = t - t[0]

    def per_axis(values: np.ndarray) -> dict[str, float]:
        return {a: float(values[j]) for j, a in enumerate(AXES)}

    iae = trapezoid(np.abs(error), t, axis=0)
    ise = trapezoid(error**2, t, axis=0)
    itae = trapezoid(tau[:, None] * np.abs(error), t, axis=0)
    rms = np.sqrt(ise / span) if span > 0 else np.full(4, np.nan)
    if thrust_ratio is None:
        thrust_rms = math.nan
    else:
        thrust_rms = float(np.sqrt(trapezoid((thrust_ratio - 1.0) ** 2, t) / span))
    return Metrics(iae=per_axis(iae), ise=per_axis(ise), itae=per_axis(itae),
                   rms=per_axis(rms), max_abs=per_axis(np.abs(error).max(axis=0)),
                   effort=per_axis(np.full(4, np.nan)), max_tilt=float(tilt.max()),
                   thrust_rms=thrust_rms)


def _tilt(attitude: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(np.cos(attitude[:, 0]) * np.cos(attitude[:, 1]), -1.0, 1.0))


@dataclass(frozen=True)
class FlightComparison:
    """A simulated and a logged flight on one grid (the log's), with metrics of both.

    Attributes
    ----------
    t : ndarray (n,)
        Time of the scenario's clock [s] (log time minus ``origin``).
    origin : float
        Log time at t = 0 [s].
    reference, simulated, logged : ndarray (n, 4)
        x, y, z [m] and psi [rad] (headings unwrapped).
    simulated_metrics, logged_metrics : Metrics
        :func:`sampled_metrics` of each against ``reference``.
    deviation : dict
        RMS and largest |simulated - logged| per axis.
    notes : list of str
        What could not be compared, and why.
    """

    t: np.ndarray
    origin: float
    reference: np.ndarray
    simulated: np.ndarray
    logged: np.ndarray
    simulated_metrics: Metrics
    logged_metrics: Metrics
    deviation: dict[str, dict[str, float]]
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON (without the time series)."""
        return {"origin": self.origin, "samples": len(self.t),
                "span": [float(self.t[0]), float(self.t[-1])],
                "simulated": self.simulated_metrics.as_dict(),
                "logged": self.logged_metrics.as_dict(), "deviation": self.deviation,
                "notes": list(self.notes)}

    def format(self) -> str:
        """The metrics of both, side by side, and the deviation."""
        sim, log = self.simulated_metrics, self.logged_metrics
        lines = [f"simulation against flight, t = {self.t[0]:.3f} .. {self.t[-1]:.3f} s "
                 f"(log time {self.origin + self.t[0]:.3f} .. {self.origin + self.t[-1]:.3f} "
                 f"s, {len(self.t)} samples of the log)",
                 f"{'':10}{'IAE sim':>11}{'IAE log':>11}{'RMS sim':>11}{'RMS log':>11}"
                 f"{'RMS sim-log':>13}{'max |sim-log|':>15}"]
        for a in AXES:
            dev = self.deviation[a]
            lines.append(f"{a:10}{sim.iae[a]:11.4g}{log.iae[a]:11.4g}{sim.rms[a]:11.4g}"
                         f"{log.rms[a]:11.4g}{dev['rms']:13.4g}{dev['max_abs']:15.4g}")
        lines.append(f"{'max tilt':10}{math.degrees(sim.max_tilt):10.2f}°"
                     f"{math.degrees(log.max_tilt):10.2f}°")
        lines.append(f"{'thrust RMS':10}{sim.thrust_rms:11.4g}{log.thrust_rms:11.4g}  "
                     f"(of the weight)")
        lines += [f"  {n}" for n in self.notes]
        return "\n".join(lines)


def _logged_thrust_ratio(log: FlightLog, rows: np.ndarray, scenario: Any
                         ) -> tuple[np.ndarray | None, str | None]:
    weight = scenario.plant.mass * scenario.plant.gravity
    if log.thrust_unit == "N":
        return log.thrust[rows] / weight, None
    if scenario.rotors is not None:
        return log.thrust[rows] * scenario.rotors.max_thrust / weight, None
    return None, ("thrust RMS of the log: its thrust is normalized and the scenario has no "
                  "rotors to say what full thrust is")


def compare_flight(result: Any, log: FlightLog, origin: float | None = None
                   ) -> FlightComparison:
    """The run ``result`` against the flight ``log``, on the log's grid.

    ``origin`` is the log time at t = 0 of the run (default: the ``origin`` of a table
    reference, else the log's first time).  Only valid log samples within the run count.
    """
    from quadeso.references import TableReference

    sc = result.scenario
    notes: list[str] = []
    if origin is None:
        origin = sc.reference.origin if isinstance(sc.reference, TableReference) else float(
            log.t[0])
    t_run = np.asarray(result.t, dtype=float)
    if len(t_run) < 2:
        raise LogError("the run recorded no time series to compare (record = false)")
    t_log = log.t - origin
    rows = (t_log >= t_run[0] - 1e-9) & (t_log <= t_run[-1] + 1e-9) & log.valid
    if rows.sum() < 2:
        raise LogError(f"the flight has {int(rows.sum())} valid samples in the run's time "
                       f"(log time {origin + t_run[0]:g} .. {origin + t_run[-1]:g} s)")
    if not result.ok:
        notes.append(f"the run stopped early: {result.message}")
    t = t_log[rows]
    sig = result.signals

    def at(values: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t, t_run, values[:, j])
                                for j in range(values.shape[1])])

    reference = at(np.asarray(result.reference, dtype=float))
    simulated = at(np.asarray(result.outputs, dtype=float))
    euler = at(sig.columns(["plant.phi", "plant.theta", "plant.psi"]))
    thrust_sim = at(sig["actuation.thrust"][:, None])[:, 0]
    logged = np.column_stack([log.position[rows], np.unwrap(log.attitude[rows, 2])])
    # Headings compared on the branch of the reference's.
    turns = np.round((logged[:, 3] - reference[:, 3]) / (2 * math.pi))
    logged[:, 3] -= 2 * math.pi * turns
    weight = sc.plant.mass * sc.plant.gravity
    ratio, why = _logged_thrust_ratio(log, rows, sc)
    if why:
        notes.append(why)
    sim_m = sampled_metrics(t, reference - simulated, _tilt(euler), thrust_sim / weight)
    log_m = sampled_metrics(t, reference - logged, _tilt(log.attitude[rows]), ratio)
    diff = simulated - logged
    deviation = {a: {"rms": float(np.sqrt(np.mean(diff[:, j] ** 2))),
                     "max_abs": float(np.abs(diff[:, j]).max())} for j, a in enumerate(AXES)}
    return FlightComparison(t=t, origin=float(origin), reference=reference,
                            simulated=simulated, logged=logged, simulated_metrics=sim_m,
                            logged_metrics=log_m, deviation=deviation, notes=notes)


def overlay_figure(comparison: FlightComparison, path: str | Path, title: str = "") -> Path:
    """The reference, simulated and logged x, y, z, psi over time, and the path from above."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadeso.output import atomic_write, ensure_folder

    c = comparison
    fig = plt.figure(figsize=(11, 8), layout="constrained")
    grid = fig.add_gridspec(4, 2, width_ratios=(2, 1))
    for j, axis in enumerate(AXES):
        ax = fig.add_subplot(grid[j, 0])
        ax.plot(c.t, c.reference[:, j], "k--", lw=1, label="reference (logged set point)")
        ax.plot(c.t, c.logged[:, j], color="tab:orange", lw=1.2, label="flight log")
        ax.plot(c.t, c.simulated[:, j], color="tab:blue", lw=1.2, label="quadeso")
        ax.set_ylabel(f"{axis} [{AXIS_UNITS[j]}]")
        if j == 0:
            ax.legend(loc="best", fontsize=8)
        if j == 3:
            ax.set_xlabel(f"t [s] (log time - {c.origin:g} s)")
    top = fig.add_subplot(grid[:, 1])
    top.plot(c.reference[:, 1], c.reference[:, 0], "k--", lw=1)
    top.plot(c.logged[:, 1], c.logged[:, 0], color="tab:orange", lw=1.2)
    top.plot(c.simulated[:, 1], c.simulated[:, 0], color="tab:blue", lw=1.2)
    top.set_xlabel("y [m]")
    top.set_ylabel("x [m]")
    top.invert_xaxis()  # y points west: east to the right, as on a map
    top.set_aspect("equal", adjustable="datalim")
    top.set_title("from above")
    fig.suptitle(title or "simulation against flight")
    path = Path(path)
    ensure_folder(path.parent)

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png")

    try:
        return atomic_write(path, write)
    finally:
        plt.close(fig)


__all__ = ["FlightComparison", "compare_flight", "flight_scenario", "logged_reference",
           "overlay_figure", "sampled_metrics"]

