"""Compiled pieces several controllers share: no-op interface functions and small helpers.

A controller module takes what it needs by name, e.g. ``from quadeso.blocks.control.common
import applied_as_commanded as applied``: the loop calls the module's ``applied``, whatever
function it names.
"""

from __future__ import annotations

import math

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
def no_chain(t: float, xc: np.ndarray, xm: np.ndarray, att: np.ndarray, oracle: np.ndarray, p,
             work, w: np.ndarray) -> None:
    """A controller without a linearized system: ``w`` is left as it is.

    It stays zero; no estimator that reads it can be composed with such a controller.
    """


@jit_inline
def clip(value: float, limit: float) -> float:
    """``value`` limited to [-limit, limit]."""
    return max(-limit, min(limit, value))





MIN_TILT_COSINE = 0.2
"""The thrust's tilt compensation 1 / (cos phi cos theta) is limited to 1 / this."""
MIN_VERTICAL_FRACTION = 0.1
"""a_z + g is kept >= this fraction of g when it sets the attitude targets."""


@jit_inline
def thrust_and_tilt(a_x: float, a_y: float, a_z: float, att: np.ndarray, mass: float,
                    gravity: float) -> tuple[float, float, float]:
    """(thrust [N], roll target [rad], pitch target [rad]) for the desired accelerations.

    The thrust m (a_z + g) / (cos phi cos theta) is tilt-compensated (the cosine product at
    least :data:`MIN_TILT_COSINE`); the targets point the thrust along (a_x, a_y, f_z) with
    f_z = max(a_z + g, :data:`MIN_VERTICAL_FRACTION` g) in the heading frame of the measured
    yaw (``att``: sin, cos of roll, pitch, yaw), not yet limited.
    """
    thrust = mass * (a_z + gravity) / max(att[1] * att[3], MIN_TILT_COSINE)
    fz = max(a_z + gravity, MIN_VERTICAL_FRACTION * gravity)
    norm = math.sqrt(a_x * a_x + a_y * a_y + fz * fz)
    sp, cp = att[4], att[5]
    theta = math.atan2(a_x * cp + a_y * sp, fz)
    phi = math.asin((a_x * sp - a_y * cp) / norm)
    return thrust, phi, theta


__all__ = ["MIN_TILT_COSINE", "MIN_VERTICAL_FRACTION", "applied_as_commanded", "clip",
           "init_nothing", "no_chain", "no_state_advance", "no_state_derivative", "thrust_and_tilt"]
