"""Sensor error ``bias``: a constant offset of the measured position and attitude.

The measured position is the sensing block's plus ``position`` [m] (earth frame), the measured
roll, pitch and yaw its angles plus ``attitude`` [rad]; the measured velocity and rates are
unchanged (a constant offset has no rate).  It applies after the sensing block, ideal or
noisy, and before the measurement delay: a GPS offset, a misaligned or miscalibrated IMU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from quadeso._jit import jit_inline
from quadeso.blocks.slots import EMPTY_DTYPE, SensorError, no_work
from quadeso.validation import check_numbers

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

NULL = False
NAME = "bias"


@dataclass(frozen=True, slots=True)
class SensorBias(SensorError):
    """A constant bias of the measurement.

    Attributes
    ----------
    position : (float, float, float)
        Added to the measured x, y, z [m].
    attitude : (float, float, float)
        Added to the measured roll, pitch, yaw [rad].
    """

    MODULE = "quadeso.blocks.sensor_bias"

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", check_numbers(
            "sensor bias position", self.position, 3, unit="m", labels="xyz"))
        object.__setattr__(self, "attitude", check_numbers(
            "sensor bias attitude", self.attitude, 3, unit="rad",
            labels=("phi", "theta", "psi")))

    def check(self, context: Context) -> None:
        """A bias applies to any sensing."""


PARAMS_DTYPE = np.dtype([
    ("position", "f8", (3,)),   # [m]
    ("attitude", "f8", (3,)),   # [rad]
])
WORK_DTYPE = EMPTY_DTYPE


def pack(record: SensorBias, context: Context | None = None) -> np.ndarray:
    """The 0-d parameter record."""
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["position"] = record.position
    rec["attitude"] = record.attitude
    return rec


init_work = no_work


@jit_inline
def apply(t: float, p, w, xm: np.ndarray, att_m: np.ndarray) -> None:
    """Offset the measured positions xm[0, 2, 4] and angles xm[6, 8, 10] (att_m follows)."""
    for i in range(3):
        xm[2 * i] += p["position"][i]
        b = p["attitude"][i]
        if b != 0.0:
            angle = xm[6 + 2 * i] + b
            xm[6 + 2 * i] = angle
            att_m[2 * i] = math.sin(angle)
            att_m[2 * i + 1] = math.cos(angle)
