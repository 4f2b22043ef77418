"""The null disturbance source: fills an empty source slot of the loop; adds nothing."""

from __future__ import annotations

import numpy as np

from quadeso._jit import jit_inline

NULL = True
"""An empty slot (the loop compiles nothing for it)."""

PARAMS_DTYPE = np.dtype([("unused", "f8")])
WORK_DTYPE = np.dtype([("unused", "f8")])


def pack(record: object = None, context: object = None) -> np.ndarray:
    """The 0-d parameter record (nothing to pack)."""
    return np.zeros((), dtype=PARAMS_DTYPE)


@jit_inline
def init_work(p, w) -> None:
    """Nothing to prepare."""


@jit_inline
def add(t: float, x: np.ndarray, p, w, force: np.ndarray, torque: np.ndarray,
        force_dot: np.ndarray) -> None:
    """Add nothing."""
