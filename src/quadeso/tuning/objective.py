"""What a tuning minimises: one metric over the training runs, under shared constraints.

Every controller is scored by the same rule on the same runs.  The cost of a run that
reached its final time is the sum over x, y and z of the chosen metric, plus
``effort_weight`` times the sum of the per-axis effort, plus a penalty for each shared
constraint it broke:

* ``saturation_weight`` per second beyond ``max_saturated_s`` that a rotor spent at a limit;
* ``tilt_weight`` per degree of largest tilt beyond ``max_tilt_deg``;
* ``thrust_weight`` per unit of RMS thrust deviation from hover (a fraction of the weight,
  :attr:`quadeso.result.Metrics.thrust_rms`) beyond ``max_thrust_rms``.

The three constraints read the vehicle, not the controller, so they are in the same units for
every controller.  A fourth is off by default: with ``min_disk_margin`` > 0, a candidate whose
loop at hover (:func:`quadeso.linearize.linearize`, the nominal vehicle) has a disk margin at
the plant input, all four channels at once, below it costs ``margin_weight`` per unit short
on every run (an unstable or untrimmable loop counts as margin 0).  A run that failed (flipped,
diverged, singular) costs ``failure_cost`` times 2 - t_stop / duration: more than any run
that flew, and less the longer it flew, so that a search can climb out of failing regions.
The objective is the mean cost over the runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from quadeso.errors import ConfigError
from quadeso.validation import check_enum, check_nonnegative, check_positive


class Metric(StrEnum):
    """The metric an objective sums over x, y and z (see :class:`quadeso.result.Metrics`)."""

    IAE = "iae"
    ISE = "ise"
    ITAE = "itae"
    RMS = "rms"


@dataclass(frozen=True)
class Objective:
    """The cost of each run of a tuning, and what it is constrained by.

    Attributes
    ----------
    metric : Metric
        Summed over x, y, z (default IAE).
    max_saturated_s : float
        Time a rotor may spend at a limit in one run before it costs [s].
    saturation_weight : float
        Cost per second beyond ``max_saturated_s``.
    max_tilt_deg : float
        Largest tilt (body z from vertical) a run may reach before it costs [deg].
    tilt_weight : float
        Cost per degree beyond ``max_tilt_deg``.
    max_thrust_rms : float
        RMS deviation of the applied thrust from the weight, as a fraction of the weight, a
        run may reach before it costs.
    thrust_weight : float
        Cost per unit (per 100 % of the weight) beyond ``max_thrust_rms``.
    min_disk_margin : float
        Disk margin (alpha, cut at the plant input in all channels) a candidate needs before
        it costs (0: the constraint is off).
    margin_weight : float
        Cost per unit of disk margin short of ``min_disk_margin``.
    effort_weight : float
        Weight of the controller's per-axis effort int v^2 (0: none; its units differ
        between controllers, so it serves a tuning of one controller, not a comparison).
    failure_cost : float
        Cost scale of a run that failed (see the module's text).
    """

    metric: Metric = Metric.IAE
    max_saturated_s: float = 1.0
    saturation_weight: float = 10.0
    max_tilt_deg: float = 80.0
    tilt_weight: float = 1.0
    max_thrust_rms: float = 1.0
    thrust_weight: float = 100.0
    min_disk_margin: float = 0.0
    margin_weight: float = 100.0
    effort_weight: float = 0.0
    failure_cost: float = 1000.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "metric", check_enum("objective metric", self.metric, Metric))
        for name in ("max_saturated_s", "saturation_weight", "tilt_weight", "max_thrust_rms",
                     "thrust_weight", "min_disk_margin", "margin_weight", "effort_weight"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name)))
        tilt = check_positive("max_tilt_deg", self.max_tilt_deg, unit="deg")
        if tilt >= 180.0:
            raise ConfigError(f"max_tilt_deg must be below 180 deg (upside down), got {tilt!r}")
        object.__setattr__(self, "max_tilt_deg", tilt)
        object.__setattr__(self, "failure_cost", check_positive("failure_cost",
                                                                self.failure_cost))

    def costs(self, result: Any, duration: np.ndarray) -> np.ndarray:
        """The cost of each run of a :class:`quadeso.batch.BatchResult` (see the module)."""
        value = np.sum(getattr(result, self.metric.value)[:, :3], axis=1)
        if self.effort_weight:
            value = value + self.effort_weight * np.sum(result.effort[:, :3], axis=1)
        over = np.nan_to_num(result.saturated_s, nan=0.0) - self.max_saturated_s
        value = value + self.saturation_weight * np.maximum(over, 0.0)
        tilt = np.degrees(result.max_tilt) - self.max_tilt_deg
        value = value + self.tilt_weight * np.maximum(tilt, 0.0)
        thrust = result.thrust_rms - self.max_thrust_rms
        value = value + self.thrust_weight * np.maximum(thrust, 0.0)
        failed = self.failure_cost * (2.0 - np.minimum(result.t_stop / duration, 1.0))
        ok = result.ok & np.isfinite(value)
        return np.where(ok, value, failed)

    def margin_penalty(self, scenario: Any) -> float:
        """The margin constraint's cost of ``scenario``'s controller (0 when it is off)."""
        if not self.min_disk_margin:
            return 0.0
        from quadeso.margins import input_disk_margin

        alpha = input_disk_margin(scenario)
        return self.margin_weight * max(0.0, self.min_disk_margin - alpha)

    def spec(self) -> dict[str, Any]:
        """As plain data (what a tuning's record holds)."""
        return {"metric": self.metric.value, "max_saturated_s": self.max_saturated_s,
                "saturation_weight": self.saturation_weight,
                "max_tilt_deg": self.max_tilt_deg, "tilt_weight": self.tilt_weight,
                "max_thrust_rms": self.max_thrust_rms, "thrust_weight": self.thrust_weight,
                "min_disk_margin": self.min_disk_margin, "margin_weight": self.margin_weight,
                "effort_weight": self.effort_weight, "failure_cost": self.failure_cost}
