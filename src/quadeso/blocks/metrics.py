"""Metrics block: integrals of the tracking error and of the control effort, as RK4 states.

With e_j = R_j - y_j as in (32): IAE = int |e|, ISE = int e^2, ITAE = int t |e|, the effort
int v_j^2 of the controller's per-axis command v (the linearized input for feedback
linearization), and int ((zeta - W) / W)^2 [s] of the applied thrust zeta about the weight W,
the thrust's deviation from hover in the same units for every controller and vehicle.  They
are states of the same integration as the plant, so every engine computes them the same way
and a batch needs no time series.  The largest |e| and the largest tilt are taken on the grid
of integration steps by the loop (see :mod:`quadeso.kernel`).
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
THRUST_ISE = len(KINDS) * N_AXES
"""Index of int ((zeta - W) / W)^2 [s]."""
STATE: tuple[SignalInfo, ...] = (*(
    SignalInfo(f"{k}_{a}", "", f"{k.upper()} of axis {a} so far") for k in KINDS for a in AXES),
    SignalInfo("thrust_ise", "s", "int ((zeta - W) / W)^2 of the applied thrust so far"))
N_STATE = len(STATE)


@jit_inline
def derivative(t: float, y: np.ndarray, ref: np.ndarray, v: np.ndarray, thrust: float,
               weight: float, dq: np.ndarray) -> None:
    """Write the integrands at time ``t``.

    Outputs ``y`` (4,), reference ``ref`` (4, >=1), the controller's per-axis command ``v``
    (4,), the applied thrust ``thrust`` [N] and the plant's weight ``weight`` [N].
    """
    for j in range(N_AXES):
        e = ref[j, 0] - y[j]
        dq[IAE * N_AXES + j] = abs(e)
        dq[ISE * N_AXES + j] = e * e
        dq[ITAE * N_AXES + j] = t * abs(e)
        dq[EFFORT * N_AXES + j] = v[j] * v[j]
    r = (thrust - weight) / weight
    dq[THRUST_ISE] = r * r


def metric_values(q: np.ndarray) -> dict[str, np.ndarray]:
    """{"iae": (..., 4), ..., "thrust_ise": (...)} from quadrature states (..., N_STATE)."""
    q = np.asarray(q)
    out = {k: q[..., i * N_AXES:(i + 1) * N_AXES] for i, k in enumerate(KINDS)}
    out["thrust_ise"] = q[..., THRUST_ISE]
    return out
