"""Compiled pieces several controllers share: no-op interface functions and small helpers.

A controller module takes what it needs by name, e.g. ``from quadeso.blocks.control.common
import applied_as_commanded as applied``: the loop calls the module's ``applied``, whatever
function it names.
"""

from __future__ import annotations

import numpy as np

from quadeso._jit import jit_inline


@jit_inline
def init_nothing(p, w) -> None:
    """Prepare the scratch record ``w`` for a run: nothing to do."""


@jit_inline
def applied_as_commanded(xc: np.ndarray, cmd: np.ndarray, u_lim: np.ndarray, v: np.ndarray,
                         p, work, v_app: np.ndarray) -> None:
    """For a controller with no linearized input: v_app = v (no observer reads it)."""
    for j in range(4):
        v_app[j] = v[j]


@jit_inline
def no_state_derivative(xc: np.ndarray, p, work, dxc: np.ndarray) -> None:
    """A controller without state: nothing to write."""


@jit_inline
def no_state_advance(xc: np.ndarray, p, work, h: float) -> None:
    """A controller without state: nothing to advance."""


@jit_inline
def clip(value: float, limit: float) -> float:
    """``value`` limited to [-limit, limit]."""
    return max(-limit, min(limit, value))


__all__ = ["applied_as_commanded", "clip", "init_nothing", "no_state_advance",
           "no_state_derivative"]
