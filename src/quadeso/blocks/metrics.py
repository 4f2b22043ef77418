"""Metrics block: integrals of the tracking error and of the control effort, as RK4 states.

With e_j = R_j - y_j as in (32): IAE = int |e|, ISE = int e^2, ITAE = int t |e|, and the effort
int v_j^2 of the controller's per-axis command v (the linearized input for feedback
linearization).  They are states of the same integration as the plant, so every engine computes
them the same way and a batch needs no time series.  The largest |e| is taken on the grid of
integration steps by the loop (see :mod:`quadeso.kernel`).
"""

from __future__ import annotations

import numpy as np

from quadeso._jit import jit_inline
from quadeso.signal_names import SignalInfo

KIND = "metrics"
NAME = "quadrature"

AXES = ("x", "y", "z", "psi")
N_AXES = 4
IAE, ISE, ITAE, EFFORT = 0, 1, 2, 3
KINDS = ("iae", "ise", "itae", "effort")
STATE: tuple[SignalInfo, ...] = tuple(
    SignalInfo(f"{k}_{a}", "", f"{k.upper()} of axis {a} so far") for k in KINDS for a in AXES)
N_STATE = len(STATE)


@jit_inline
def derivative(t: float, y: np.ndarray, ref: np.ndarray, v: np.ndarray,
               dq: np.ndarray) -> None:
    """Write the integrands at time ``t``: outputs ``y`` (4,), reference ``ref`` (4, >=1)."""
    for j in range(N_AXES):
        e = ref[j, 0] - y[j]
        dq[IAE * N_AXES + j] = abs(e)
        dq[ISE * N_AXES + j] = e * e
        dq[ITAE * N_AXES + j] = t * abs(e)
        dq[EFFORT * N_AXES + j] = v[j] * v[j]


def metric_values(q: np.ndarray) -> dict[str, np.ndarray]:
    """{"iae": (..., 4), ...} from quadrature states (..., 16)."""
    q = np.asarray(q)
    return {k: q[..., i * N_AXES:(i + 1) * N_AXES] for i, k in enumerate(KINDS)}
