"""Reference block: desired outputs from samples, through an interpolating spline.

The record is :class:`quadeso.references.TableReference` (a logged set point, for example).
``pack`` stores the spline piece by piece, ascending powers of the time since the piece's
start; ``evaluate`` finds the piece of t (from the last piece used, so a run that moves
forward in time looks at one or two pieces per call) and writes R_j^(k) by differentiating
the piece's polynomial.  Before the first break and after the last the reference holds the
end value with zero derivatives, as a set point that stopped changing does.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso._jit import jit_inline
from quadeso.references import MAX_TABLE_DEGREE, MAX_TABLE_SAMPLES, TableReference
from quadeso.signal_names import SignalInfo

KIND = "reference"
NAME = "table"

STATE: tuple[SignalInfo, ...] = ()
N_STATE = 0
N_AXES = 4
MAX_ORDER = 4
"""Highest derivative written: R^(4), the feed-forward of a relative-degree-4 axis."""
MAX_PIECES = MAX_TABLE_SAMPLES - 1
N_COEF = MAX_TABLE_DEGREE + 1
FALLING = np.array([[math.prod(range(c - k + 1, c + 1)) for c in range(N_COEF)]
                    for k in range(MAX_ORDER + 1)], dtype=float)
"""FALLING[k, c] = c! / (c - k)!, the factor of s^(c - k) in the k-th derivative of s^c."""

PARAMS_DTYPE = np.dtype([
    ("breaks", "f8", (MAX_TABLE_SAMPLES,)),          # piece i is [breaks[i], breaks[i+1]) [s]
    ("coef", "f8", (N_AXES, MAX_PIECES, N_COEF)),    # ascending powers of t - breaks[i]
    ("pieces", "i8"),                                # pieces in use
    ("max_order", "i8"),                             # derivatives above it are written as zero
])

WORK_DTYPE = np.dtype([
    ("time", "f8"),
    ("piece", "i8"),
])

OUTPUT: tuple[SignalInfo, ...] = (
    SignalInfo("x", "m"), SignalInfo("y", "m"), SignalInfo("z", "m"), SignalInfo("psi", "rad"))


def pack(reference: TableReference, max_order: int = MAX_ORDER, step: float = 0.0
         ) -> np.ndarray:
    """The 0-d parameter record of ``reference``; orders above ``max_order`` are not needed.

    ``step`` (the loop's RK4 step) is part of every reference block's interface; a table has
    no use for it.
    """
    breaks, coef = reference.polynomials()
    m = coef.shape[1]
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["breaks"][:m + 1] = breaks
    rec["coef"][:, :m, :] = coef
    rec["pieces"] = m
    rec["max_order"] = max_order
    return rec


@jit_inline
def init_work(p, w) -> None:
    """Prepare the zeroed scratch record ``w`` for a run: no time seen, the first piece."""
    w["time"] = np.nan
    w["piece"] = 0


@jit_inline
def evaluate(t: float, p, w, ref: np.ndarray) -> None:
    """Write R_j^(k) at time ``t`` into ``ref`` (4, MAX_ORDER + 1) for k <= ``max_order``.

    Higher orders of ``ref`` are left as they are (zero in a fresh bus).  Nothing is written
    when ``t`` is the time of the last call: the loop gives ``ref`` to this block alone.
    """
    if w["time"] == t:
        return
    w["time"] = t
    breaks = p["breaks"]
    m = p["pieces"]
    top = p["max_order"]
    coef = p["coef"]
    if t < breaks[0]:
        i, s, orders = 0, 0.0, 0
    elif t >= breaks[m]:
        i, s, orders = m - 1, breaks[m] - breaks[m - 1], 0
    else:
        i = w["piece"]
        while i + 1 < m and t >= breaks[i + 1]:
            i += 1
        while i > 0 and t < breaks[i]:
            i -= 1
        w["piece"] = i
        s, orders = t - breaks[i], top
    for j in range(N_AXES):
        for k in range(orders + 1):
            # d^k/ds^k of sum_c a_c s^c = sum_{c >= k} a_c c!/(c-k)! s^(c-k), by Horner.
            value = 0.0
            for c in range(N_COEF - 1, k - 1, -1):
                value = value * s + FALLING[k, c] * coef[j, i, c]
            ref[j, k] = value
        for k in range(orders + 1, top + 1):  # held outside the samples: no derivatives
            ref[j, k] = 0.0


@jit_inline
def begin_step(t: float, p, w) -> None:
    """The loop is at the grid point ``t`` (nothing to prepare for a table)."""
