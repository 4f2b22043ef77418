"""Reference block: desired outputs R_x, R_y, R_z [m] and R_psi [rad] with exact derivatives.

Each axis is a constant plus a sum of sines (:class:`quadeso.references.Reference`);
``evaluate`` writes R_j^(k) for k = 0..4, the orders any controller may feed forward; those
above the parameter ``max_order`` (what the scenario's controller reads) are written as zero.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso._jit import jit_inline
from quadeso.references import Reference
from quadeso.signal_names import SignalInfo
from quadeso.signals import MAX_TERMS, eval_planned_sines_into, plan_sines, sine_table_into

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
])

WORK_DTYPE = np.dtype([
    ("time", "f8"),
    ("start", "i8", (N_AXES + 1,)),
    ("term", "i8", (N_AXES * MAX_TERMS,)),
    ("source", "i8", (N_AXES * MAX_TERMS,)),
    ("sin", "f8", (N_AXES * MAX_TERMS,)),
    ("cos", "f8", (N_AXES * MAX_TERMS,)),
    ("value", "f8", (N_AXES, MAX_ORDER + 1)),
])

OUTPUT: tuple[SignalInfo, ...] = (
    SignalInfo("x", "m"), SignalInfo("y", "m"), SignalInfo("z", "m"), SignalInfo("psi", "rad"))


def pack(reference: Reference, max_order: int = MAX_ORDER) -> np.ndarray:
    """The 0-d parameter record of ``reference``; orders above ``max_order`` are not needed."""
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["amplitude"], rec["frequency"], rec["phase"], rec["offset"] = reference.pack()
    rec["max_order"] = max_order
    return rec


@jit_inline
def init_work(p, w) -> None:
    """Prepare the zeroed scratch record ``w`` for a run: sine plan of ``p``, empty cache."""
    w["time"] = math.nan
    plan_sines(p["amplitude"], p["frequency"], p["phase"], w["start"], w["term"], w["source"])


@jit_inline
def evaluate(t: float, p, w, ref: np.ndarray) -> None:
    """Write R_j^(k) at time ``t`` into ``ref`` (4, MAX_ORDER + 1) for k <= ``max_order``.

    Higher orders of ``ref`` are left as they are (zero in a fresh bus).  Nothing is written
    when ``t`` is the time of the last call: the loop gives ``ref`` to this block alone.
    """
    if w["time"] == t:
        return
    sine_table_into(p["frequency"], p["phase"], w["start"], w["term"], w["source"], t,
                    w["sin"], w["cos"])
    value = w["value"]
    for k in range(p["max_order"] + 1):
        eval_planned_sines_into(p["amplitude"], p["frequency"], p["offset"], w["start"],
                                w["term"], w["source"], k, w["sin"], w["cos"], value[:, k])
    w["time"] = t
    for j in range(N_AXES):
        for k in range(p["max_order"] + 1):
            ref[j, k] = value[j, k]
