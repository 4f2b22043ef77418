"""Control block: the paper's dynamic feedback linearization with state feedback (SF) or SF-ESO.

The thrust is delayed by a double integrator, eq. (8): the controller's own state is the
*dynamic extension* (zeta, xi) = (thrust [N], thrust rate [N/s]), and the thrust it commands is
zeta.  With the extended state (plant state, zeta, xi), the outputs x, y, z have relative
degree 4 and psi 2, and the inner loop (10), u_bar = Delta^-1 (v - b), turns them into chains
of integrators driven by the linearized input v.  The outer loop is the state feedback (27),
v_j = G_j R_j - K_j w_j, where w_j = [q, q', q'', q'''] (or [psi, psi']) comes from
:class:`Feedback`; SF-ESO (29) also subtracts the ESO's estimate d_hat_j of the lumped
disturbance.  Delta and b use the controller's *model* parameters.

Execution: continuous, u_bar drives (zeta, xi) through ``derivative``; sampled at period h,
``advance`` integrates the double integrator exactly over the sample with u1_bar held
(zeta += h xi + h^2 u1_bar / 2, xi += h u1_bar) and the thrust command zeta_k is held with the
torques until the next sample.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso import status as st
from quadeso._jit import jit_inline
from quadeso.blocks.control.base import ControllerParams
from quadeso.design import PAPER_GAINS, StateFeedbackGains, closed_loop_poles, rk4_amplification
from quadeso.dynamics import (
    linearizing_input_into,
    singularity,
    thrust_direction_trig_into,
    translational_derivatives_into,
)
from quadeso.errors import ConfigError
from quadeso.params import QuadrotorParams
from quadeso.signal_names import SignalInfo
from quadeso.states import S
from quadeso.tunable import Tunable, check_names
from quadeso.validation import check_enum

if TYPE_CHECKING:
    from quadeso.blocks.context import Context
    from quadeso.blocks.estimation_base import EstimatorSettings

KIND = "control"
NAME = "dfl"

STATE: tuple[SignalInfo, ...] = (
    SignalInfo("zeta", "N", "thrust command, state of the dynamic extension (8)"),
    SignalInfo("xi", "N/s", "thrust rate, state of the dynamic extension (8)"),
)
N_STATE = 2

AUX: tuple[SignalInfo, ...] = (
    SignalInfo("u1_ddot", "N/s^2", "input of the dynamic extension, zeta''"),
    SignalInfo("tau_phi", "N m", "roll torque of the inner loop (10)"),
    SignalInfo("tau_theta", "N m", "pitch torque of the inner loop (10)"),
    SignalInfo("tau_psi", "N m", "yaw torque of the inner loop (10)"),
)
N_AUX = len(AUX)

V_UNITS = ("m/s^4", "m/s^4", "m/s^4", "rad/s^2")
"""Unit of the linearized input v of each axis (the outputs' highest derivatives)."""

RELATIVE_DEGREE = (4, 4, 4, 2)


class Feedback(StrEnum):
    """Source of the states [q, q', q'', q'''] and [psi, psi'] that the state feedback uses.

    The paper does not say.  ``NOMINAL`` computes q'' and q''' from the measured plant state
    (attitude, rates) and the dynamic extension with the undisturbed model, as a real
    implementation must; ``TRUE`` uses the true q'' and q''' including the disturbance force
    (an oracle: q'' is what an ideal accelerometer would give, q''' is not measurable);
    ``ESTIMATED`` uses the ESO's estimates (axes without an ESO use NOMINAL).
    """

    TRUE = "true"
    NOMINAL = "nominal"
    ESTIMATED = "estimated"


FEEDBACK_TRUE = 0
FEEDBACK_NOMINAL = 1
FEEDBACK_ESTIMATED = 2
_FEEDBACK_CODE = {Feedback.TRUE: FEEDBACK_TRUE, Feedback.NOMINAL: FEEDBACK_NOMINAL,
                  Feedback.ESTIMATED: FEEDBACK_ESTIMATED}


@dataclass(frozen=True, slots=True)
class FeedbackLinearization(ControllerParams):
    """Parameters of the dynamic-feedback-linearization controller.

    Attributes
    ----------
    compensate : bool
        False: SF (27).  True: SF-ESO (29), subtract the ESO's d_hat on every axis that has
        an ESO.
    gains : StateFeedbackGains
        K_j and G_j of (27).
    feedback : Feedback
        States the state feedback acts on.
    reference_feedforward : bool
        False: (27) as written, v = -K w + G R.  True: v = R^(r) + K (w_R - w), which removes
        the tracking lag (not in the paper).
    model : QuadrotorParams or None
        Parameters Delta and b use; None means the plant's (exact model).
    """

    MODULE: ClassVar[str] = __name__
    TUNABLE: ClassVar[tuple[Tunable, ...]] = (
        Tunable("position_pole", 0.5, 12.0, "rad/s",
                description="closed-loop pole p of x, y, z: K from (s + p)^4, G = p^4"),)

    compensate: bool = True
    gains: StateFeedbackGains = PAPER_GAINS
    feedback: Feedback = Feedback.TRUE
    reference_feedforward: bool = False
    model: QuadrotorParams | None = None

    def __post_init__(self) -> None:
        for name in ("compensate", "reference_feedforward"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ConfigError(f"controller {name} must be True or False, got "
                                  f"{getattr(self, name)!r}")
        if not isinstance(self.gains, StateFeedbackGains):
            raise ConfigError(f"controller gains must be a StateFeedbackGains, got "
                              f"{self.gains!r}")
        self.check_model("controller")
        object.__setattr__(self, "feedback", check_enum("feedback", self.feedback, Feedback))

    def tuned(self, values: Mapping[str, float]) -> FeedbackLinearization:
        """With ``position_pole`` p: K_x = K_y = K_z from (s + p)^4, G = p^4 (yaw kept)."""
        check_names(self, values)
        if not values:
            return self
        p = float(values["position_pole"])
        row = (p**4, 4.0 * p**3, 6.0 * p**2, 4.0 * p)
        gains = StateFeedbackGains((row, row, row, self.gains.k[3]),
                                   (p**4, p**4, p**4, self.gains.g[3]))
        return dataclasses.replace(self, gains=gains)

    def tuning(self) -> dict[str, float]:
        """``position_pole``: p with p^4 = K_x[0] (the pole of (s + p)^4 with that gain)."""
        return {"position_pole": float(self.gains.k[0][0]) ** 0.25}

    @property
    def label(self) -> str:
        """Name in tables and figures: "SF" or "SF-ESO", "+FF" with reference feed-forward."""
        return ("SF-ESO" if self.compensate else "SF") + (
            "+FF" if self.reference_feedforward else "")

    def label_for(self, estimator: EstimatorSettings | None) -> str:
        """SF-ESO, or SF-LDO with a disturbance observer, the estimator's own label."""
        if not self.compensate or estimator is None:
            return self.label
        return f"SF-{estimator.LABEL}" + ("+FF" if self.reference_feedforward else "")

    @property
    def provides_chain(self) -> bool:
        """``chain`` writes the true linearized state (for a disturbance observer)."""
        return True

    @property
    def needs_estimator(self) -> bool:
        """Whether this controller reads an ESO (it compensates or feeds back estimates)."""
        return self.compensate or self.feedback is Feedback.ESTIMATED

    @property
    def has_linearized_input(self) -> bool:
        """The lumped disturbance d = y^(r) - v is defined for this controller."""
        return True

    @property
    def reference_order(self) -> int:
        """R^(4) with reference feed-forward, else only R."""
        return 4 if self.reference_feedforward else 0

    @property
    def reads_estimates(self) -> bool:
        """``Feedback.ESTIMATED`` feeds back the ESO's estimates."""
        return self.feedback is Feedback.ESTIMATED

    @property
    def needs_disturbance_rate(self) -> bool:
        """The true third derivative that ``Feedback.TRUE`` feeds back contains the force's rate."""
        return self.feedback is Feedback.TRUE

    def pack(self, plant: QuadrotorParams, estimator_axes: tuple[bool, ...]) -> np.ndarray:
        """The 0-d parameter record (see :func:`pack`)."""
        return pack(self, plant, estimator_axes)

    def initial_state(self, context: Context) -> np.ndarray:
        """(zeta, xi) at t = 0: the scenario's initial thrust, at rest."""
        return initial_state(context.thrust)


    def check(self, context: Context) -> None:
        """Refuse an oracle no real system has, and RK4 steps that destabilize (26)-(27).

        The true feedback is refused with noisy sensors or wind drag, and in continuous
        execution an RK4 step at which a state-feedback loop is unstable.
        """
        if self.feedback is Feedback.TRUE and (not context.exact_state
                                               or not context.still_air):
            raise ConfigError("feedback 'true' feeds back the true second and third "
                              "derivatives, from the exact state, force and force rate (an "
                              "oracle), which noisy sensors and wind drag do not provide; use "
                              "feedback 'estimated' or 'nominal'")
        if context.sampled:
            return
        for j, kj in enumerate(self.gains.k):
            poles = closed_loop_poles(kj)
            if np.max(rk4_amplification(poles * context.dt)) >= 1.0:
                raise ConfigError(f"dt = {context.dt} s is too large for the state-feedback "
                                  f"poles {np.round(poles, 3).tolist()} of axis {j}: RK4 is "
                                  f"unstable")


PARAMS_DTYPE = np.dtype([
    ("model", "f8", (5,)),          # QuadrotorParams.to_array() of the model
    ("k", "f8", (4, 4)),            # K_j on [q, q', q'', q'''] / [psi, psi']
    ("g", "f8", (4,)),              # G_j
    ("feedforward", "i8"),          # 1: reference feed-forward
    ("compensate", "i8", (4,)),     # 1: subtract d_hat on this axis
    ("feedback", "i8"),             # FEEDBACK_*
])

WORK_DTYPE = np.dtype([
    ("x", "f8", (14,)),             # extended state of eq. (9): plant state, zeta, xi
    ("r3", "f8", (3,)),
    ("jac", "f8", (3, 3)),
    ("hess", "f8", (3, 3, 3)),
    ("w", "f8", (4, 4)),
    ("v_in", "f8", (4,)),
    ("u_bar", "f8", (4,)),
    ("delta", "f8", (4, 4)),
    ("b", "f8", (4,)),
    ("truth", "f8", (5,)),
    ("zero", "f8", (3,)),
    ("thrust_excess", "f8"),        # commanded minus achievable thrust [N] (0: within limits)
])


def pack(ctrl: FeedbackLinearization, plant: QuadrotorParams,
         estimator_axes: tuple[bool, ...]) -> np.ndarray:
    """The 0-d parameter record; ``estimator_axes`` says which axes have an ESO."""
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["model"] = (plant if ctrl.model is None else ctrl.model).to_array()
    for j, (kj, gj) in enumerate(zip(ctrl.gains.k, ctrl.gains.g, strict=True)):
        rec["k"][j, :len(kj)] = kj
        rec["g"][j] = gj
    rec["feedforward"] = int(ctrl.reference_feedforward)
    rec["compensate"] = [int(ctrl.compensate and has) for has in estimator_axes]
    rec["feedback"] = _FEEDBACK_CODE[ctrl.feedback]
    return rec


def initial_state(thrust: float) -> np.ndarray:
    """(zeta, xi) at t = 0: the given thrust [N], at rest."""
    return np.array([thrust, 0.0])


@jit_inline
def init_work(p, w) -> None:
    """Prepare the zeroed scratch record ``w`` of WORK_DTYPE for a run (nothing to do)."""


@jit_inline
def extended_state(xc: np.ndarray, xm: np.ndarray, att: np.ndarray, work) -> None:
    """The extended state (9) into ``work["x"]``, R e3 and its Jacobians into ``work``."""
    x = work["x"]
    for i in range(6):
        x[i] = xm[i]
    x[S.ZETA] = xc[0]
    x[S.XI] = xc[1]
    for i in range(6):
        x[S.PHI + i] = xm[6 + i]
    thrust_direction_trig_into(att[0], att[1], att[2], att[3], att[4], att[5], work["r3"],
                               work["jac"], work["hess"])


@jit_inline
def true_chain(oracle: np.ndarray, work, w: np.ndarray) -> None:
    """The true [q, q', q'', q'''] (x, y, z) and [psi, psi'] into ``w`` (4, 4).

    From the extended state of :func:`extended_state` and the oracle's force, force rate, mass
    and gravity: q'' and q''' contain the external force and its rate.
    """
    truth = work["truth"]
    truth[0] = oracle[6]
    truth[4] = oracle[7]
    x = work["x"]
    translational_derivatives_into(x, oracle[0:3], oracle[3:6], truth, work["r3"], work["jac"],
                                   w)
    w[3, :] = 0.0
    w[3, 0] = x[S.PSI]
    w[3, 1] = x[S.DPSI]


@jit_inline
def chain(t: float, xc: np.ndarray, xm: np.ndarray, att: np.ndarray, oracle: np.ndarray, p,
          work, w: np.ndarray) -> None:
    """The full state of the linearized chains, [q, q', q'', q'''] and [psi, psi'], into ``w``.

    The true state (with the oracle's force and force rate, see :func:`true_chain`), which a
    disturbance observer on the linearized system reads; arguments as in :func:`output`.
    """
    extended_state(xc, xm, att, work)
    true_chain(oracle, work, w)


@jit_inline
def output(t: float, xc: np.ndarray, xm: np.ndarray, att: np.ndarray, oracle: np.ndarray,
           w_hat: np.ndarray, d_hat: np.ndarray, has: np.ndarray, ref: np.ndarray,
           v_dist: np.ndarray, p, work, cmd: np.ndarray, v: np.ndarray, aux: np.ndarray) -> int:
    """Outer loop (27)/(29) and inner loop (10) at time ``t``.

    Parameters
    ----------
    xc : ndarray (2,)
        (zeta, xi).
    xm : ndarray (12,)
        Measured plant state (:class:`quadeso.blocks.plant.X`).
    att : ndarray (6,)
        Measured attitude: sin and cos of phi, theta, psi.
    oracle : ndarray (8,)
        Force, force rate, true mass and gravity (read by ``Feedback.TRUE`` only).
    w_hat, d_hat, has
        Estimator output (see :func:`quadeso.blocks.estimation.output`).
    ref : ndarray (4, 5)
        R_j^(k).
    v_dist : ndarray (4,)
        Disturbance added to the linearized input (entry ``linearized-input``).
    cmd : ndarray (4,)
        Overwritten: thrust zeta [N] and torques [N m].
    v : ndarray (4,)
        Overwritten: linearized input of the outer loop.
    aux : ndarray (4,)
        Overwritten: u_bar = (zeta'', torques).

    Returns
    -------
    int
        ``status.OK``, or the singularity that stopped the inner loop.
    """
    x = work["x"]
    extended_state(xc, xm, att, work)
    model = p["model"]
    feedback = p["feedback"]
    r3, jac, hess = work["r3"], work["jac"], work["hess"]
    w = work["w"]
    if feedback == FEEDBACK_TRUE:
        true_chain(oracle, work, w)
    else:
        zero = work["zero"]
        translational_derivatives_into(x, zero, zero, model, r3, jac, w)
        w[3, :] = 0.0
        w[3, 0] = x[S.PSI]
        w[3, 1] = x[S.DPSI]
    if feedback == FEEDBACK_ESTIMATED:
        for j in range(4):
            if has[j] != 0.0:
                for i in range(RELATIVE_DEGREE[j]):
                    w[j, i] = w_hat[j, i]

    k = p["k"]
    g = p["g"]
    compensate = p["compensate"]
    ff = p["feedforward"]
    v_in = work["v_in"]
    for j in range(4):
        r = RELATIVE_DEGREE[j]
        vj = g[j] * ref[j, 0]
        for i in range(r):
            vj -= k[j, i] * w[j, i]
        if ff:
            vj += ref[j, r]
            for i in range(1, r):
                vj += k[j, i] * ref[j, i]
        if compensate[j]:
            vj -= d_hat[j]
        v[j] = vj
        v_in[j] = vj + v_dist[j]

    u_bar = work["u_bar"]
    status = singularity(x, model)
    if status != st.OK:
        u_bar[:] = 0.0
    else:
        linearizing_input_into(x, v_in, model, r3, jac, hess, work["delta"], work["b"], u_bar)
    cmd[0] = xc[0]
    for i in range(1, 4):
        cmd[i] = u_bar[i]
    for i in range(4):
        aux[i] = u_bar[i]
    return status


@jit_inline
def applied(xc: np.ndarray, cmd: np.ndarray, u_lim: np.ndarray, v: np.ndarray, p, work,
            v_app: np.ndarray) -> None:
    """The linearized input that the command after the actuators' limits gives, into ``v_app``.

    Torques the limits took away change y^(r) through Delta's torque columns: v_app = v +
    Delta[:, 1:] (tau_lim - tau).  A thrust beyond its limit is left to the dynamic extension
    (see :func:`derivative`), whose zeta is the thrust command.  Within the limits v_app = v.
    """
    delta = work["delta"]
    for j in range(4):
        acc = v[j]
        for k in range(1, 4):
            acc += delta[j, k] * (u_lim[k] - cmd[k])
        v_app[j] = acc
    work["thrust_excess"] = cmd[0] - u_lim[0]


@jit_inline
def derivative(xc: np.ndarray, p, work, dxc: np.ndarray) -> None:
    """d(zeta, xi)/dt = (xi, u1_bar), with u1_bar from the last :func:`output`.

    While the thrust command is beyond the actuators' limit, zeta stops moving further out
    and xi stops growing outward (conditional integration), so the extension follows the
    thrust that is applied rather than winding up.
    """
    u1 = work["u_bar"][0]
    excess = work["thrust_excess"]
    dxc[0] = xc[1]
    dxc[1] = u1
    if excess * xc[1] > 0.0:
        dxc[0] = 0.0
    if excess * u1 > 0.0:
        dxc[1] = 0.0


@jit_inline
def advance(xc: np.ndarray, p, work, h: float) -> None:
    """(zeta, xi) one sample period ``h`` later, u1_bar held: exact for the double integrator.

    While the thrust command is beyond the actuators' limit, zeta is set to the limit and an
    outward xi to zero, so the extension follows the thrust that is applied.
    """
    u1 = work["u_bar"][0]
    excess = work["thrust_excess"]
    if excess != 0.0:
        xc[0] -= excess
        if excess * xc[1] > 0.0:
            xc[1] = 0.0
        if excess * u1 > 0.0:
            u1 = 0.0
    xc[0] += h * xc[1] + 0.5 * h * h * u1
    xc[1] += h * u1
