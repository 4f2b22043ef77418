"""Reference block: desired outputs R_x, R_y, R_z [m] and R_psi [rad] with exact derivatives.

Each axis is a constant plus a sum of sines (:class:`quadeso.references.Reference`);
``evaluate`` writes R_j^(k) for k = 0..4, the orders any controller may feed forward; those
above the parameter ``max_order`` (what the scenario's controller reads) are written as zero.
"""

from __future__ import annotations

import numpy as np

from quadeso._jit import jit_inline
from quadeso.references import Reference
from quadeso.signal_names import SignalInfo
from quadeso.signals import (
    MAX_TERMS,
    anchor_sine_table_into,
    eval_planned_sines_into,
    init_stepped_work,
    stepped_fields,
    stepped_sine_table_into,
)

KIND = "reference"
NAME = "sines"

STATE: tuple[SignalInfo, ...] = ()
N_STATE = 0
N_AXES = 4
MAX_ORDER = 4
"""Highest derivative written: R^(4), the feed-forward of a relative-degree-4 axis."""

PARAMS_DTYPE = np.dtype([
    ("amplitude", "f8", (N_AXES, MAX_TERMS)),  # [m] or [rad]
    ("frequency", "f8", (N_AXES, MAX_TERMS)),  # [rad/s]
    ("phase", "f8", (N_AXES, MAX_TERMS)),      # [rad]
    ("offset", "f8", (N_AXES,)),               # [m] or [rad]
    ("max_order", "i8"),                       # derivatives above it are written as zero
    ("step", "f8"),                            # RK4 step h of the loop [s] (0: none)
])

WORK_DTYPE = np.dtype([
    ("time", "f8"),
    ("start", "i8", (N_AXES + 1,)),
    ("term", "i8", (N_AXES * MAX_TERMS,)),
    ("source", "i8", (N_AXES * MAX_TERMS,)),
    *stepped_fields(N_AXES * MAX_TERMS),       # sine tables (signals.stepped_...)
    ("value", "f8", (N_AXES, MAX_ORDER + 1)),
])

OUTPUT: tuple[SignalInfo, ...] = (
    SignalInfo("x", "m"), SignalInfo("y", "m"), SignalInfo("z", "m"), SignalInfo("psi", "rad"))


def pack(reference: Reference, max_order: int = MAX_ORDER, step: float = 0.0) -> np.ndarray:
    """The 0-d parameter record of ``reference``.

    Orders above ``max_order`` are not needed; ``step`` is the loop's RK4 step [s] (see
    :func:`quadeso.signals.stepped_sine_table_into`).
    """
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["amplitude"], rec["frequency"], rec["phase"], rec["offset"] = reference.pack()
    rec["max_order"] = max_order
    rec["step"] = step
    return rec


@jit_inline
def init_work(p, w) -> None:
    """Prepare the zeroed scratch record ``w`` for a run: sine plan of ``p``, empty cache."""
    init_stepped_work(p["amplitude"], p["frequency"], p["phase"], p["step"], w)


@jit_inline
def evaluate(t: float, p, w, ref: np.ndarray) -> None:
    """Write R_j^(k) at time ``t`` into ``ref`` (4, MAX_ORDER + 1) for k <= ``max_order``.

    Higher orders of ``ref`` are left as they are (zero in a fresh bus).  Nothing is written
    when ``t`` is the time of the last call: the loop gives ``ref`` to this block alone.
    """
    if w["time"] == t:
        return
    stepped_sine_table_into(p["frequency"], p["phase"], w["start"], w["term"], w["source"], t,
                            w)
    value = w["value"]
    for k in range(p["max_order"] + 1):
        eval_planned_sines_into(p["amplitude"], p["frequency"], p["offset"], w["start"],
                                w["term"], w["source"], k, w["sin"], w["cos"], value[:, k])
    w["time"] = t
    for j in range(N_AXES):
        for k in range(p["max_order"] + 1):
            ref[j, k] = value[j, k]


@jit_inline
def begin_step(t: float, p, w) -> None:
    """The loop is at the grid point ``t``: anchor the sines of the step to t + h there."""
    anchor_sine_table_into(p["frequency"], p["phase"], w["start"], w["term"], w["source"], t,
                           p["step"], w)
