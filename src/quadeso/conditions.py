"""Flight conditions: the paper's ideal ones, and a realistic preset of every effect at once.

``ideal`` is the paper's loop: exact state, thrust and torques applied at once and without
limit, controller and observer in continuous time, the disturbance of the experiment.

``realistic`` (:func:`realistic_settings`) changes, with the values stated here and in the
README:

* execution: sampled at :data:`REALISTIC_CONTROL_RATE` (500 Hz), RK4 step 2 ms;
* actuation: :func:`quadeso.actuators.reference_rotors` (plus frame, thrust-to-weight 2.5,
  30 ms motor lag, yaw given up first);
* sensing: :func:`quadeso.sensors.motion_capture` (1 mm position noise at 100 Hz, velocity by
  differencing, 0.1 deg attitude and 0.3 deg/s gyro noise at 500 Hz);
* disturbance: :func:`realistic_wind` (4 m/s steady wind along x, drag, light Dryden
  turbulence) instead of the experiment's sums of sines;
* feedback linearization feeds back the ESO's estimates (the derivatives q', q'', q''' are not
  measured); the ESO starts from the first measurement, predicts at the control rate and
  corrects at each new position (multirate ``predict``; correcting against the held position
  at 500 Hz makes the disturbance estimate ring at about 10^4 m/s^4 at omega_q = 70 rad/s,
  which saturates the rotors and flips the craft even without noise).

Gains are those of the ideal runs: nothing is tuned to the conditions.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum

from quadeso.actuators import reference_rotors
from quadeso.blocks.control.dfl import Feedback
from quadeso.blocks.estimation import EsoInit, MultiRate
from quadeso.disturbances import no_disturbance
from quadeso.scenario import Execution, Scenario, default_dt
from quadeso.sensors import motion_capture
from quadeso.turbulence import Dryden
from quadeso.wind import Wind


class Conditions(StrEnum):
    """Named flight conditions."""

    IDEAL = "ideal"  #: the paper's
    REALISTIC = "realistic"  #: :func:`realistic_settings`


REALISTIC_CONTROL_RATE = 500.0
"""Control and observer rate of the realistic preset [Hz]."""

LIGHT_TURBULENCE_W20 = 15.0 * 0.514444
"""Wind speed at 20 ft of MIL-HDBK-1797's "light" low-altitude turbulence: 15 knots [m/s]."""


def realistic_wind() -> Wind:
    """4 m/s steady wind along +x with light Dryden turbulence, through drag.

    * linear (rotor) drag 0.18 N s/m horizontally and 0.06 N s/m vertically: chosen, about
      0.3 s^-1 times the mass, the order of the rotor-drag coefficients identified on small
      quadrotors;
    * quadratic (frame) drag 0.018 N s^2/m^2 per axis: 0.5 rho C_d A with rho = 1.2 kg/m^3,
      C_d = 1 and A = 0.03 m^2 (chosen);
    * Dryden at 2 m (the handbook's forms are used from 10 ft up, so 10 ft), "light"
      intensity W20 = 15 kt: sigma_w = 0.77 m/s, sigma_u = sigma_v = 1.51 m/s.

    At hover the steady wind alone gives a drag of 0.18 * 4 + 0.018 * 16 = 1.01 N along +x.
    """
    return Wind(mean=(4.0, 0.0, 0.0), drag_linear=(0.18, 0.18, 0.06),
                drag_quadratic=(0.018, 0.018, 0.018),
                turbulence=Dryden(altitude=2.0, wind_speed_20ft=LIGHT_TURBULENCE_W20))


def realistic_settings() -> dict:
    """Keyword arguments of :func:`quadeso.experiments.experiment_config` for ``realistic``.

    Options the caller gives explicitly take precedence (``feedback``, ``eso_init``,
    ``eso_multirate`` and the scenario fields below).
    """
    return {
        "execution": Execution.SAMPLED,
        "control_rate": REALISTIC_CONTROL_RATE,
        "dt": default_dt(REALISTIC_CONTROL_RATE),
        "rotors": reference_rotors(),
        "sensors": motion_capture(),
        "wind": realistic_wind(),
        "disturbance": no_disturbance(),
        "feedback": Feedback.ESTIMATED,
        "eso_init": EsoInit.MEASUREMENT,
        "eso_multirate": MultiRate.PREDICT,
    }


def conditions_settings(conditions: Conditions | str) -> dict:
    """Settings of the named conditions (empty for ``ideal``)."""
    from quadeso.validation import check_enum

    conditions = check_enum("conditions", conditions, Conditions)
    return realistic_settings() if conditions is Conditions.REALISTIC else {}


COMPARED_CONTROLLERS = ("sf", "sf-eso", "pid")
"""Controllers :func:`compare_conditions` runs by default."""

COMPARED_BANDWIDTHS = (70.0, 40.0, 20.0, 10.0)
"""ESO bandwidths omega_q [rad/s] :func:`compare_conditions` runs by default: the paper's
70 rad/s and lower ones (position noise sets how high the bandwidth can go)."""


def plan_conditions(controllers: tuple[str, ...] = COMPARED_CONTROLLERS,
                    conditions: tuple[str, ...] = ("ideal", "realistic"),
                    omega_q: tuple[float, ...] = COMPARED_BANDWIDTHS,
                    **overrides) -> list[tuple[dict, Scenario]]:
    """The runs of :func:`compare_conditions`: (row labels, scenario) pairs, built and checked.

    One run per (conditions, experiment, controller, ESO bandwidth); a controller without an
    ESO under the given conditions runs once (``omega_q`` None in its labels).
    """
    from dataclasses import replace

    from quadeso.experiments import Experiment, experiment_config

    runs = []
    for cond in conditions:
        for exp in Experiment:
            for name in controllers:
                base = experiment_config(exp, name, conditions=cond, **overrides)
                for omega in ((None,) if base.estimator is None else omega_q):
                    sc = base if omega is None else replace(
                        base, estimator=replace(base.estimator, omega_q=omega))
                    runs.append(({"conditions": cond, "experiment": exp.value,
                                  "controller": name, "omega_q": omega}, sc))
    return runs


def compare_conditions(runs: list[tuple[dict, Scenario]] | None = None,
                       on_row: Callable[[dict], None] | None = None) -> list[dict]:
    """IAE of each run of ``runs`` (default: :func:`plan_conditions` with its defaults).

    Returns one row per run: its labels, ``iae`` (per axis, None for a run that failed),
    ``status``, ``message``, ``t_stop`` [s] and the largest time any rotor spent saturated
    (``saturated_s``, None without rotors).  ``on_row(row)`` is called after each run.
    """
    from quadeso.simulate import simulate

    rows = []
    for labels, sc in (plan_conditions() if runs is None else runs):
        r = simulate(sc)
        sat = None
        if sc.rotors is not None and len(r.t):
            cols = [f"actuation.sat_{i}" for i in range(1, 5)]
            sat = float(r.signals.columns(cols)[-1].max())
        row = {**labels, "controller": r.label, "status": r.status.value,
               "message": r.message, "t_stop": r.t_stop,
               "iae": dict(r.metrics.iae) if r.ok else None, "saturated_s": sat}
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def format_comparison(rows: list[dict]) -> str:
    """The rows of :func:`compare_conditions` as a markdown table."""
    lines = ["| conditions | experiment | controller | omega_q [rad/s] | IAE x | IAE y | "
             "IAE z | IAE psi | max rotor time saturated [s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        if row["iae"] is None:
            cells = [f"{row['status']} at t = {row['t_stop']:.2f} s", "", "", ""]
        else:
            cells = [f"{row['iae'][a]:.4f}" for a in ("x", "y", "z", "psi")]
        sat = "-" if row["saturated_s"] is None else f"{row['saturated_s']:.3f}"
        omega = "-" if row["omega_q"] is None else f"{row['omega_q']:g}"
        lines.append(f"| {row['conditions']} | {row['experiment']} | {row['controller']} | "
                     f"{omega} | " + " | ".join(cells) + f" | {sat} |")
    return "\n".join(lines)


OFFSET_START = (0.5, 0.0, 0.0)
"""Initial position [m] off the origin, where an ESO started from zero has an output error."""

STARTUP_REMEDIES: dict[str, dict] = {
    "zero (paper)": {},
    "measurement": {"init": EsoInit.MEASUREMENT},
    "ramp 0.5 s from 10 %": {"ramp_time": 0.5, "ramp_start": 0.1},
    "d_limit 50 m/s^4": {"d_limit": 50.0},
    "Han's fal, delta 1 cm": {"correction": "fal", "fal_delta": 0.01},
}
"""ESO start-up remedies :func:`startup_remedies` compares (options of EsoSettings)."""


def startup_remedies(experiment: str = "hover", **overrides) -> list[dict]:
    """Peak of the disturbance estimate and IAE of SF-ESO with each start-up remedy.

    Ideal conditions, paper reading; ``overrides`` go to
    :func:`quadeso.experiments.experiment_config`.  Each row has the remedy, the largest
    |d_hat| of the translational axes [m/s^4] over the first second, the time it occurs [s],
    the status, the time it stopped [s] and the IAE per axis (None for a run that failed).
    """
    from dataclasses import replace

    import numpy as np

    from quadeso.experiments import experiment_config
    from quadeso.simulate import simulate

    rows = []
    for name, options in STARTUP_REMEDIES.items():
        base = experiment_config(experiment, "sf-eso", **overrides)
        init = options.get("init", base.estimator.init)
        sc = replace(base, estimator=replace(base.estimator, **{**options, "init": init}))
        r = simulate(sc)
        early = r.t <= 1.0
        d = np.abs(r.signals.columns([f"estimation.d_hat_{a}" for a in "xyz"])[early])
        k = int(np.argmax(d.max(axis=1)))
        rows.append({"remedy": name, "peak": float(d.max()), "peak_time": float(r.t[early][k]),
                     "status": r.status.value, "t_stop": r.t_stop,
                     "iae": dict(r.metrics.iae) if r.ok else None})
    return rows


def format_startup(rows: list[dict]) -> str:
    """The rows of :func:`startup_remedies` as a markdown table."""
    lines = ["| ESO start-up | peak \\|d_hat\\| in the first second [m/s^4] | at t [s] | IAE x | "
             "IAE y | IAE z |", "|---|---|---|---|---|---|"]
    for row in rows:
        cells = ([f"{row['status']} at t = {row['t_stop']:.2f} s", "", ""] if row["iae"] is None
                 else [f"{row['iae'][a]:.4f}" for a in "xyz"])
        lines.append(f"| {row['remedy']} | {row['peak']:.4g} | {row['peak_time']:.3f} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)
