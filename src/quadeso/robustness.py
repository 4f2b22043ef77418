"""The linear margins checked against the nonlinear loop: delay and gain at which it fails.

* **Delay.** In sampled execution a measurement delay of d samples delays every channel of
  the loop alike.  :func:`linear_delay_limit` is the smallest d at which the linearized
  sampled loop (:func:`quadeso.linearize.linearize`) with d more samples of delay is unstable;
  :func:`nonlinear_delay_limit` the smallest at which the simulated loop is, found by
  bisection.  The continuous counterpart is the delay margin of the cut "input all".
* **Gain.** :func:`linear_gain_limits` are the smallest and largest gain k on every plant
  input that the linearized loop survives: a gain on the perturbations about a fixed trim.
  :func:`nonlinear_gain_limits` are those of the simulated loop when the vehicle's mass and
  inertias are divided by k while the controller keeps its model (its ``model``): thrust and
  torques then give k times the accelerations the controller expects, but the trim moves with
  k too (the hover thrust command changes, and a feedback linearization divides by its own
  thrust state), so the two limits differ, and say different things: the first how much loop
  gain the design tolerates, the second how wrong the model of the vehicle may be.

A simulated loop counts as unstable when it fails (flips, diverges) or when its error grows:
flown from a small offset ``offset`` [m] from its set point for ``duration`` seconds, the
largest error over the last quarter of the run exceeds that over the first quarter.  Near the
limit the error neither grows nor decays, so the limit is found to within the resolution of
that test, which the bisection reports.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso.errors import ConfigError
from quadeso.linearize import COMMAND, LoopModel, delay_line, still_hover
from quadeso.scenario import Execution, Scenario

DURATION = 20.0
"""Time each simulated loop of a bisection is flown [s]."""

OFFSET = 0.01
"""Offset of the set point from the initial position on each of x, y, z [m]."""


def _closed_stable(loop, dt: float | None) -> bool:
    import control

    poles = control.feedback(loop, np.eye(loop.ninputs)).poles()
    if dt is None:
        return bool(np.all(poles.real < 0.0))
    return bool(np.all(np.abs(poles) < 1.0))


def linear_delay_limit(model: LoopModel, most: int = 2000) -> int:
    """Smallest number of added samples of delay at which the sampled loop is unstable."""
    if model.dt is None:
        raise ConfigError("a delay in samples needs a sampled model (execution = sampled)")

    def stable(d: int) -> bool:
        line = delay_line(model.process.noutputs, d, model.dt)
        return _closed_stable(-(model.controller * line * model.process), model.dt)

    if not stable(0):
        return 0
    lo, hi = 0, 1
    while stable(hi):
        lo, hi = hi, 2 * hi
        if hi > most:
            return most
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return hi


def linear_gain_limits(model: LoopModel, lowest: float = 1e-3,
                       highest: float = 1e3) -> tuple[float, float]:
    """(smallest, largest) gain k on every plant input that the linearized loop survives.

    Bisection in log k to a relative 1e-6; 0 or inf where no gain in [lowest, highest] fails.
    """
    loop = model.loop_at_input()

    def stable(k: float) -> bool:
        return _closed_stable(loop * (k * np.eye(len(COMMAND))), model.dt)

    return (_edge(stable, 1.0, lowest, 1e-6, 0.0), _edge(stable, 1.0, highest, 1e-6, math.inf))


def _edge(stable, good: float, far: float, tol: float, none: float) -> float:
    """The boundary between ``good`` (stable) and ``far`` by bisection in log; ``none``."""
    if stable(far):
        return none
    while abs(math.log(far / good)) > tol:
        mid = math.sqrt(good * far)
        good, far = (mid, far) if stable(mid) else (good, mid)
    return math.sqrt(good * far)


def perturbed_hover(scenario: Scenario, duration: float = DURATION,
                    offset: float = OFFSET) -> Scenario:
    """The still hover (:func:`quadeso.linearize.still_hover`) with its set point moved."""
    from quadeso.references import hover_reference

    sc = still_hover(scenario)
    x, y, z = sc.initial.position
    return sc.with_(duration=duration, record=True, record_every=max(1, round(0.01 / sc.dt)),
                    reference=hover_reference((x + offset, y + offset, z + offset),
                                              sc.initial.yaw))


def grows(scenario: Scenario) -> bool:
    """Whether the simulated ``scenario`` fails or its error grows (see the module)."""
    from quadeso.simulate import simulate

    result = simulate(scenario)
    if not result.ok:
        return True
    s = result.signals
    err = np.stack([s[f"reference.{a}"] - s[f"plant.{a}"] for a in ("x", "y", "z")], axis=1)
    quarter = len(err) // 4
    return bool(np.max(np.abs(err[-quarter:])) > np.max(np.abs(err[:quarter])))


def nonlinear_delay_limit(scenario: Scenario, lo: int, hi: int, duration: float = DURATION,
                          offset: float = OFFSET) -> int:
    """Smallest measurement delay in [lo, hi] samples at which the simulated loop fails.

    ``lo`` must be stable and ``hi`` not (ConfigError otherwise), as a bisection needs.
    """
    if scenario.execution is not Execution.SAMPLED:
        raise ConfigError("a delay in samples needs sampled execution")
    base = perturbed_hover(scenario, duration, offset)

    def bad(d: int) -> bool:
        return grows(base.with_(measurement_delay=scenario.measurement_delay + d))

    if bad(lo) or not bad(hi):
        raise ConfigError(f"the bisection needs a stable delay {lo} and an unstable {hi}")
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if bad(mid) else (mid, hi)
    return hi


def nonlinear_gain_limits(scenario: Scenario, lowest: float, highest: float,
                          tol: float = 1e-3, duration: float = DURATION,
                          offset: float = OFFSET) -> tuple[float, float]:
    """(smallest, largest) gain k the simulated loop survives.

    The vehicle's mass and inertias are divided by k against the controller's model (see the
    module); ``lowest`` and ``highest`` must fail (ConfigError otherwise).
    """
    from quadeso.tuning.draws import with_nominal_model

    base = with_nominal_model(perturbed_hover(scenario, duration, offset))

    def stable(k: float) -> bool:
        return not grows(base.with_(plant=base.plant.scaled(
            mass=1.0 / k, ixx=1.0 / k, iyy=1.0 / k, izz=1.0 / k)))

    if stable(lowest) or stable(highest):
        raise ConfigError(f"the bisection needs failing gains {lowest} and {highest}")
    return (_edge(stable, 1.0, lowest, tol, 0.0), _edge(stable, 1.0, highest, tol, math.inf))


__all__ = ["DURATION", "OFFSET", "grows", "linear_delay_limit", "linear_gain_limits",
           "nonlinear_delay_limit", "nonlinear_gain_limits", "perturbed_hover"]
