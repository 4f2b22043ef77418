"""The null disturbance source: fills an empty source slot of the loop; adds nothing."""

from __future__ import annotations

import numpy as np

from quadeso._jit import jit_inline
from quadeso.blocks.slots import EMPTY_DTYPE, no_work, pack_nothing

NULL = True
"""An empty slot (the loop compiles nothing for it)."""

PARAMS_DTYPE = EMPTY_DTYPE
WORK_DTYPE = EMPTY_DTYPE
pack = pack_nothing
init_work = no_work


@jit_inline
def add(t: float, x: np.ndarray, p, w, force: np.ndarray, torque: np.ndarray,
        force_dot: np.ndarray) -> None:
    """Add nothing."""
