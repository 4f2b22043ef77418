"""The null sensor error: fills an empty sensor-error slot of the loop; changes nothing."""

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
def apply(t: float, p, w, xm: np.ndarray, att_m: np.ndarray) -> None:
    """Change nothing."""
