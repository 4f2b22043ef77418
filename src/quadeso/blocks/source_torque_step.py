"""Disturbance source ``torque-step``: a constant torque about the body axes from a given time.

The torque (tau_phi, tau_theta, tau_psi) [N m] acts from ``time`` on, for ``duration`` seconds
or for good: a payload hooked off-centre, a rotor that loses some of its thrust.  It adds to
the torque of the scenario's disturbance block and of the other sources, on any plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from quadeso._jit import jit_inline
from quadeso.blocks.slots import EMPTY_DTYPE, DisturbanceSource, no_work
from quadeso.validation import check_nonnegative, check_numbers, check_positive

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

NULL = False
NAME = "torque-step"


@dataclass(frozen=True, slots=True)
class TorqueStep(DisturbanceSource):
    """A torque step about the body axes.

    Attributes
    ----------
    torque : (float, float, float)
        Torque about the body x, y, z axes [N m] while the step acts.
    time : float
        When it starts [s], >= 0.
    duration : float or None
        How long it acts [s], > 0; None: to the end of the run.
    """

    MODULE = "quadeso.blocks.source_torque_step"

    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time: float = 0.0
    duration: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque", check_numbers(
            "torque step torque", self.torque, 3, unit="N m", labels=("phi", "theta", "psi")))
        object.__setattr__(self, "time", check_nonnegative("torque step time", self.time,
                                                           unit="s"))
        if self.duration is not None:
            object.__setattr__(self, "duration", check_positive(
                "torque step duration", self.duration, unit="s"))

    def check(self, context: Context) -> None:
        """A torque step runs on every plant and in every execution."""


PARAMS_DTYPE = np.dtype([
    ("torque", "f8", (3,)),   # [N m], body axes
    ("start", "f8"),          # [s]
    ("stop", "f8"),           # [s] (inf: never)
])
WORK_DTYPE = EMPTY_DTYPE


def pack(record: TorqueStep, context: Context | None = None) -> np.ndarray:
    """The 0-d parameter record."""
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["torque"] = record.torque
    rec["start"] = record.time
    rec["stop"] = math.inf if record.duration is None else record.time + record.duration
    return rec


init_work = no_work


@jit_inline
def add(t: float, x: np.ndarray, p, w, force: np.ndarray, torque: np.ndarray,
        force_dot: np.ndarray) -> None:
    """Add the torque while p["start"] <= t < p["stop"]."""
    if p["start"] <= t < p["stop"]:
        for i in range(3):
            torque[i] += p["torque"][i]
