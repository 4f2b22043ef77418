"""Actuation block: what the plant receives for the controller's command.

``ideal`` is the paper's actuation: the commanded thrust [N] and torques [N m] act at once and
without limit, so it has no state.  The interface admits a rotor model with its own state
(motor lag) and saturation: ``output`` gives the input actually applied, which is what the
controller and the observer must be told, and ``derivative`` the rate of the block's state;
``limited`` gives the command after the limits (what the actuators are driven towards).
"""

from __future__ import annotations

import numpy as np

from quadeso._jit import jit_inline
from quadeso.signal_names import SignalInfo

KIND = "actuation"
NAME = "ideal"

STATE: tuple[SignalInfo, ...] = ()
N_STATE = 0

PARAMS_DTYPE = np.dtype([("unused", "f8")])
"""The ideal actuation has no parameters (numpy records need one field)."""


def pack() -> np.ndarray:
    """The 0-d parameter record."""
    return np.zeros((), dtype=PARAMS_DTYPE)


def initial_state() -> np.ndarray:
    """Initial actuation state (none)."""
    return np.zeros(N_STATE)


WORK_DTYPE = np.dtype([("unused", "f8")])
"""Scratch of one run (none needed; numpy records need one field)."""


@jit_inline
def init_work(p, w) -> None:
    """Prepare the scratch record ``w`` of WORK_DTYPE for a run (nothing to do)."""


@jit_inline
def limited(cmd: np.ndarray, p, w, u_lim: np.ndarray) -> None:
    """Write the command after the actuators' limits into ``u_lim`` (4,): the command itself."""
    for i in range(4):
        u_lim[i] = cmd[i]


@jit_inline
def output(xa: np.ndarray, cmd: np.ndarray, p, w, u: np.ndarray) -> None:
    """Write the applied thrust and torques into ``u`` (4,): the command itself."""
    for i in range(4):
        u[i] = cmd[i]


@jit_inline
def derivative(xa: np.ndarray, cmd: np.ndarray, p, w, dxa: np.ndarray) -> None:
    """Rate of the actuation state (nothing to write)."""
