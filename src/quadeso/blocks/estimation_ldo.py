"""Estimation block: the linear disturbance observer (LDO) on the feedback-linearized axes.

The observer the paper sets its ESO against: a disturbance observer of the linearized
system, which needs that system's full state.  Each axis of relative degree r is the chain
y^(r) = v + d with state w = [y, y', ..., y^(r-1)].  Knowing w, the disturbance is the
mismatch between how fast the chain's top state w_r = y^(r-1) moves and what v alone would
make it do, d = w_r' - v, and the observer low-passes it with bandwidth lambda::

    d_hat' = lambda (d - d_hat),    i.e.  d_hat = lambda / (s + lambda) d.

w_r' is not measured, so the observer is written with the auxiliary state
p = d_hat - lambda w_r (the usual form of a nonlinear disturbance observer with a linear
gain)::

    p' = -lambda p - lambda (v + lambda w_r),    d_hat = p + lambda w_r,

which gives d_hat' = p' + lambda w_r' = lambda (w_r' - v - d_hat) exactly.  Unlike the ESO it
estimates nothing but d, and it needs w_r: q''' for x, y, z (the derivative of the
acceleration, which contains the rate of the external force) and psi' for yaw.  quadeso reads
it from the controller's ``chain`` (the true linearized state), so the LDO runs where that
state is known: the paper plant or the rigid body with ideal actuation and sensing and no
wind.  That is the paper's argument for the ESO, which needs only the measured outputs.

Execution:

* continuous: ``derivative`` is integrated with the plant by RK4;
* sampled at period h (v held, w_r measured at the samples): the same low-pass of the
  disturbance's sample mean, d_k = (w_r,k+1 - w_r,k) / h - v_k,
  d_hat_k+1 = a d_hat_k + (1 - a) d_k, with a = exp(-lambda h) (``zoh``: exact for a
  disturbance constant over the sample) or a = 1 - lambda h (``euler``: forward Euler of the
  continuous observer, stable for lambda h < 2).  In the auxiliary state p = d_hat - c w_r
  with c = (1 - a) / h: p_k+1 = a p_k - (1 - a) (v_k + c w_r,k).

The observer starts at d_hat = 0 (p = -c w_r at the first measurement).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso._jit import jit_inline
from quadeso.blocks.estimation import Discretization, check_step
from quadeso.blocks.estimation_base import EstimatorSettings
from quadeso.errors import ConfigError
from quadeso.signal_names import SignalInfo
from quadeso.validation import check_enum, check_positive

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

KIND = "estimation"
NAME = "ldo"

NEEDS_CHAIN = True
"""The LDO reads the top state of every chain from the controller."""

N_AXES = 4
AXES = ("x", "y", "z", "psi")
RELATIVE_DEGREE = (4, 4, 4, 2)
N_STATE = N_AXES

STATE: tuple[SignalInfo, ...] = tuple(
    SignalInfo(f"p_{a}", u, f"LDO auxiliary state of axis {a}: d_hat - c w_r")
    for a, u in zip(AXES, ("m/s^4", "m/s^4", "m/s^4", "rad/s^2"), strict=True))


@dataclass(frozen=True, slots=True)
class LdoSettings(EstimatorSettings):
    """Linear disturbance observer d_hat = lambda / (s + lambda) d on each linearized axis.

    Attributes
    ----------
    omega_q : float
        Bandwidth lambda of the observer of each translational axis [rad/s] (default 70, the
        paper's ESO bandwidth, so that the two compare at the same number).
    omega_psi : float or None
        Bandwidth of the yaw observer [rad/s]; None: no yaw observer (as the paper's ESO).
    discretization : Discretization
        Sampled execution only: ``euler`` (default, a = 1 - lambda h) or ``zoh``
        (a = exp(-lambda h)); see the module.
    """

    MODULE: ClassVar[str] = __name__
    LABEL: ClassVar[str] = "LDO"

    omega_q: float = 70.0
    omega_psi: float | None = None
    discretization: Discretization = Discretization.EULER

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega_q", check_positive("LDO omega_q", self.omega_q,
                                                           unit="rad/s"))
        if self.omega_psi is not None:
            object.__setattr__(self, "omega_psi", check_positive("LDO omega_psi",
                                                                 self.omega_psi, unit="rad/s"))
        object.__setattr__(self, "discretization", check_enum(
            "LDO discretization", self.discretization, Discretization))

    def axis(self, j: int) -> tuple[int, float]:
        """(1, lambda) of axis j; (0, 0.0) when the axis has no observer."""
        if j < 3:
            return 1, self.omega_q
        return (0, 0.0) if self.omega_psi is None else (1, self.omega_psi)

    @property
    def needs_chain(self) -> bool:
        """The LDO reads the linearized system's full state from the controller."""
        return True

    def check(self, context: Context) -> None:
        """Refuse what does not give the full linearized state, and an unstable step.

        The controller must provide its chain state, the conditions the true state (no noisy
        sensors, wind or rotors), and the step must keep the discretization stable.
        """
        if not context.controller_provides_chain:
            raise ConfigError(f"the LDO reads the full state of the feedback-linearized system "
                              f"(q, q', q'', q''' per axis), which controller "
                              f"{context.controller_label} does not have; use it with sf-ldo "
                              f"(feedback linearization) or use an ESO")
        missing = [what for what, present in (
            ("noisy sensors", not context.exact_state),
            ("wind drag", not context.still_air),
            ("rotors", not context.ideal_actuation)) if present]
        if missing:
            what = " and ".join([", ".join(missing[:-1]), missing[-1]] if len(missing) > 1
                                else missing)
            raise ConfigError(f"the LDO needs the true full state of the linearized system, "
                              f"which {what} do not give (q''' holds the rate of the external "
                              f"force, and with rotors the applied thrust and its rate are the "
                              f"rotors' state); use an ESO, which needs only the measured "
                              f"outputs")
        if context.controller_reads_estimates:
            raise ConfigError("the LDO estimates only the disturbance, not the states that "
                              "feedback 'estimated' feeds back; use feedback 'true' or "
                              "'nominal', or an ESO")
        check_step(self, context.dt, context.sample_period)


PARAMS_DTYPE = np.dtype([
    ("on", "i8", (N_AXES,)),      # 1: an observer on this axis
    ("lam", "f8", (N_AXES,)),     # bandwidth lambda [rad/s]
    ("a", "f8", (N_AXES,)),       # sampled: pole of the discrete observer
    ("c", "f8", (N_AXES,)),       # gain on w_r: lambda (continuous), (1 - a) / h (sampled)
    ("h", "f8"),                  # sample period [s] (0: continuous)
    ("zoh", "i8"),                # 1: a = exp(-lambda h), 0: a = 1 - lambda h
])

WORK_DTYPE = np.dtype([("unused", "f8")])
"""Scratch of one run (none needed; numpy records need one field)."""


def pack(settings: LdoSettings, sample_period: float | None = None, estimates: bool = False,
         every: tuple[int, int] = (1, 1)) -> np.ndarray:
    """The 0-d parameter record.

    ``estimates`` and ``every`` are not used: the LDO estimates no output and runs at the
    control rate.
    """
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["h"] = 0.0 if sample_period is None else sample_period
    rec["zoh"] = int(settings.discretization is Discretization.ZOH)
    for j in range(N_AXES):
        order, omega = settings.axis(j)
        if order:
            set_axis(rec, settings, j, omega)
    return rec


def set_axis(rec: np.ndarray, settings: LdoSettings, j: int, omega: float,
             every: int = 1) -> None:
    """Write the observer of axis ``j`` at bandwidth ``omega`` [rad/s] into ``rec``."""
    rec["on"][j] = 1
    rec["lam"][j] = omega
    h = float(rec["h"])
    if not h:
        rec["a"][j] = 0.0
        rec["c"][j] = omega
        return
    a = math.exp(-omega * h) if rec["zoh"] else 1.0 - omega * h
    rec["a"][j] = a
    rec["c"][j] = (1.0 - a) / h


def bandwidths(p: np.ndarray) -> np.ndarray:
    """Lambda of each axis (..., 4) from packed records; 0 without an observer."""
    return np.where(p["on"] > 0, p["lam"], 0.0)


def initial_state(values: np.ndarray | None = None) -> np.ndarray:
    """Initial state (zero; :func:`start` sets it from the first measurement)."""
    return np.zeros(N_STATE)


@jit_inline
def init_work(p, w) -> None:
    """Prepare the zeroed scratch record ``w`` of WORK_DTYPE for a run (nothing to do)."""


@jit_inline
def start(xe: np.ndarray, y: np.ndarray, chain: np.ndarray, p) -> None:
    """At the first measurement: p = -c w_r, so that d_hat = 0."""
    for j in range(N_AXES):
        if p["on"][j]:
            xe[j] = -p["c"][j] * chain[j, RELATIVE_DEGREE[j] - 1]


@jit_inline
def output(xe: np.ndarray, chain: np.ndarray, p, w_hat: np.ndarray, d_hat: np.ndarray,
           has: np.ndarray) -> None:
    """Write d_hat = p + c w_r (4,) and has (4,) 1.0 or 0.0; w_hat is left at zero."""
    for j in range(N_AXES):
        if p["on"][j]:
            has[j] = 1.0
            d_hat[j] = xe[j] + p["c"][j] * chain[j, RELATIVE_DEGREE[j] - 1]
        else:
            has[j] = 0.0
            d_hat[j] = 0.0


@jit_inline
def derivative(t: float, xe: np.ndarray, y: np.ndarray, chain: np.ndarray, v: np.ndarray,
               fresh: np.ndarray, p, dxe: np.ndarray) -> None:
    """Write p' = -lambda p - lambda (v + lambda w_r) into ``dxe`` (``y``, ``fresh`` unread)."""
    for j in range(N_AXES):
        dxe[j] = 0.0
        if p["on"][j]:
            lam = p["lam"][j]
            dxe[j] = -lam * xe[j] - lam * (v[j] + lam * chain[j, RELATIVE_DEGREE[j] - 1])


@jit_inline
def advance(t: float, xe: np.ndarray, y: np.ndarray, chain: np.ndarray, v: np.ndarray,
            fresh: np.ndarray, p, w) -> None:
    """p_k+1 = a p_k - (1 - a) (v_k + c w_r,k) over one sample (see the module)."""
    for j in range(N_AXES):
        if p["on"][j]:
            a = p["a"][j]
            xe[j] = a * xe[j] - (1.0 - a) * (v[j] + p["c"][j] * chain[j, RELATIVE_DEGREE[j] - 1])


__all__ = ["LdoSettings"]
