"""Control block: LQR on the hover linearization of the paper's plant.

Linear model.  About hover (phi = theta = 0, all rates zero, thrust m g) at the heading psi_0,
the plant of :mod:`quadeso.blocks.plant` has to first order, with the state
x = (x, x', y, y', z, z', phi, phi', theta, theta', psi, psi') and the input
u = (zeta - m g, tau_phi, tau_theta, tau_psi)::

    [x'', y''] = g Rz(psi_0) [theta, -phi],   z'' = (zeta - m g) / m,
    phi'' = tau_phi / I_x,   theta'' = tau_theta / I_y,   psi'' = tau_psi / I_z,

(the thrust direction (alpha, beta) of eq. (7) is (theta cos psi + phi sin psi,
theta sin psi - phi cos psi) to first order; the gyroscopic terms of (4)-(6) are products of
rates and drop out).  :func:`hover_model` gives A, B at psi_0 = 0; at any other heading the
model is the same in the frame turned by psi_0 about z (the heading frame).

Design.  K minimizes the integral of x^T Q x + u^T R u over the model at psi_0 = 0
(python-control ``control.lqr``, at build time), with diagonal Q and R.  The defaults follow
Bryson's rule, Q_ii = 1 / x_i,max^2 and R_jj = 1 / u_j,max^2, with the largest acceptable
state errors :data:`MAX_STATE_ERROR` and inputs :data:`MAX_INPUT`.

Law.  With e the error of the measured state from the reference state, its horizontal
position and velocity errors turned into the heading frame of the reference yaw psi_r (or of
the measured yaw, ``measured_heading``),

    u = u_ref - K e,     zeta = m g + u_1,

so that the gain is the LQR gain of the linearization at that heading (for equal x and y
weights exactly; otherwise the x and y weights are those of the heading frame).  The
reference state is R and R' for x, y, z and psi; with ``feedforward`` it also holds the
attitude and input that make the linear model follow R exactly (its flat inversion at the
reference heading, with the heading-frame accelerations a_h = Rz(-psi_r) [R_x'', R_y'']):
theta_r = a_h,x / g, phi_r = -a_h,y / g, their rates from the jerk, u_ref = (m R_z'',
-I_x s_h,y / g, I_y s_h,x / g, I_z R_psi'') from the snap s_h.  The turn of the heading frame
is taken at the reference yaw without its rates: exact for a constant yaw reference (both of
the paper's experiments).  On the linear model the error then obeys e' = (A - B K) e.

Limits, outside the linear model only.  With diagonal weights the model splits into the
subsystems (x, x', theta, theta'; tau_theta), (y, y', phi, phi'; tau_phi), (z, z'; zeta) and
(psi, psi'; tau_psi), and K with it (python-control's cross terms are rounding, ~1e-15).  So
the roll and pitch rows read tau = -k_a (angle - angle_t) - k_r (rate - rate_ref) with the
attitude target angle_t = angle_ref - (the row's other terms) / k_a, which is the LQR law
exactly; the target is limited to +-``max_tilt`` (the paper's disturbance needs about 60 deg
of tilt, and the hover's 1.4 m and the circle's 5 m initial horizontal errors would ask for
more than 90 deg).  The thrust is not commanded below zero (rotors do not pull), and tilt
compensation (default on) divides it by cos phi cos theta (at least :data:`MIN_TILT_COSINE`),
as flight code does; both act only away from hover (the compensation at second order in the
angles), so the linearization and its LQR are unchanged.

The controller has no state of its own and reads no estimator.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso import status as st
from quadeso._jit import jit_inline
from quadeso.blocks.control import common
from quadeso.blocks.control.base import ControllerParams
from quadeso.blocks.control.common import clip as _clip
from quadeso.design import rk4_amplification
from quadeso.errors import ConfigError
from quadeso.params import QuadrotorParams
from quadeso.signal_names import SignalInfo
from quadeso.tunable import Tunable, check_names
from quadeso.validation import check_numbers, check_positive

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

KIND = "control"
NAME = "lqr"

N_X = 12
"""States of the linear model (those of the plant, in its order)."""
N_U = 4
"""Inputs of the linear model: thrust deviation from m g and the three torques."""

STATE: tuple[SignalInfo, ...] = ()
N_STATE = 0

AUX: tuple[SignalInfo, ...] = (
    SignalInfo("phi_des", "rad", "roll target of the LQR's roll row, limited to max_tilt"),
    SignalInfo("theta_des", "rad", "pitch target of the LQR's pitch row, limited to max_tilt"),
)
N_AUX = len(AUX)

V_UNITS = ("m/s^4", "m/s^4", "m/s^2", "rad/s^2")
"""Unit of v: the inputs of the linear model's integrator chains (snap of x and y that the
torques give, z'' of the thrust deviation, psi'' of the yaw torque)."""

STATE_UNITS = ("m", "m/s", "m", "m/s", "m", "m/s", "rad", "rad/s", "rad", "rad/s", "rad",
               "rad/s")
INPUT_UNITS = ("N", "N m", "N m", "N m")

MAX_STATE_ERROR = (0.1, 0.5, 0.1, 0.5, 0.1, 0.5, 0.3, 2.0, 0.3, 2.0, 0.1, 1.0)
"""Largest acceptable errors of Bryson's rule, in the state's order and units (STATE_UNITS).

0.1 m of position and 0.5 m/s of velocity on each axis; 0.3 rad (17 deg, where sin theta
differs from theta by 1.5 %) of roll and pitch, 2 rad/s of their rates; 0.1 rad of yaw and
1 rad/s of yaw rate."""

MAX_INPUT = (3.0, 0.1, 0.1, 0.02)
"""Largest acceptable inputs of Bryson's rule [N, N m, N m, N m].

Thrust deviation 3 N, about half the hover thrust of the paper's 0.6 kg; roll and pitch torque
0.1 N m and yaw torque 0.02 N m, about a fifth of what the reference rotors
(:func:`quadeso.actuators.reference_rotors`, 0.17 m arms) give about hover while keeping the
thrust (0.47 N m and 0.089 N m).  The closed-loop poles then lie between 4.4 and 7.1 rad/s
(the paper's SF has its at 3 rad/s): faster ones (larger torques) fly the ideal runs but not
the 30 ms motor lag of the realistic preset."""

DEFAULT_STATE_WEIGHTS = tuple(1.0 / e**2 for e in MAX_STATE_ERROR)
"""Diagonal of Q: Bryson's rule, 1 / MAX_STATE_ERROR^2 [1/unit^2]."""
DEFAULT_INPUT_WEIGHTS = tuple(1.0 / u**2 for u in MAX_INPUT)
"""Diagonal of R: Bryson's rule, 1 / MAX_INPUT^2 [1/N^2, 1/(N m)^2]."""

MIN_TILT_COSINE = common.MIN_TILT_COSINE
"""The tilt compensation 1 / (cos phi cos theta) is limited to 1 / this (shared)."""


def hover_model(model: QuadrotorParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the plant linearized about hover at heading 0 (see the module).

    Parameters
    ----------
    model : QuadrotorParams
        Mass [kg], inertias [kg m^2] and gravity [m/s^2].

    Returns
    -------
    A : ndarray (12, 12)
    B : ndarray (12, 4)
        On the input (zeta - m g [N], tau_phi, tau_theta, tau_psi [N m]).
    """
    a = np.zeros((N_X, N_X))
    b = np.zeros((N_X, N_U))
    for i in range(6):
        a[2 * i, 2 * i + 1] = 1.0
    a[1, 8] = model.gravity    # x'' = g theta
    a[3, 6] = -model.gravity   # y'' = -g phi
    b[5, 0] = 1.0 / model.mass
    b[7, 1] = 1.0 / model.ixx
    b[9, 2] = 1.0 / model.iyy
    b[11, 3] = 1.0 / model.izz
    return a, b


@dataclass(frozen=True)
class LqrDesign:
    """An LQR design on the hover model.

    Attributes
    ----------
    a, b : ndarray
        The model of :func:`hover_model`.
    q, r : ndarray
        The weights, (12, 12) and (4, 4).
    gain : ndarray (4, 12)
        K, so that u = -K x.
    riccati : ndarray (12, 12)
        The solution S of the continuous algebraic Riccati equation.
    poles : ndarray (12,)
        Eigenvalues of A - B K [rad/s], as python-control reports them.
    """

    a: np.ndarray
    b: np.ndarray
    q: np.ndarray
    r: np.ndarray
    gain: np.ndarray
    riccati: np.ndarray
    poles: np.ndarray


@functools.lru_cache(maxsize=256)
def _design(q: tuple[float, ...], r: tuple[float, ...], mass: float, ixx: float, iyy: float,
            izz: float, gravity: float) -> LqrDesign:
    import control  # about a second to import: only when a design is needed

    a, b = hover_model(QuadrotorParams(mass, ixx, iyy, izz, gravity))
    qm, rm = np.diag(q), np.diag(r)
    try:
        gain, riccati, poles = control.lqr(a, b, qm, rm)
    except Exception as err:  # python-control or its solver refuse weights they cannot use
        raise ConfigError(f"LQR weights have no stabilizing solution: {err}") from None
    gain = np.asarray(gain, dtype=float)
    poles = np.asarray(poles, dtype=complex)
    if not np.all(np.isfinite(gain)) or np.max(poles.real) >= 0.0:
        raise ConfigError(f"LQR weights give no stable loop (poles "
                          f"{np.round(poles, 4).tolist()}): every state needs a weight > 0 "
                          f"through which it is seen (Q, A detectable)")
    if gain[1, 6] == 0.0 or gain[2, 8] == 0.0:
        raise ConfigError("LQR weights give no roll or pitch feedback (K has a zero gain on "
                          "roll or pitch), so no attitude target can be formed")
    for arr in (a, b, qm, rm, gain, riccati, poles):
        arr.setflags(write=False)
    return LqrDesign(a, b, qm, rm, gain, np.asarray(riccati, dtype=float), poles)


@dataclass(frozen=True, slots=True)
class HoverLQR(ControllerParams):
    """Parameters of the hover LQR.

    Attributes
    ----------
    state_weights : tuple of 12 floats
        Diagonal of Q, >= 0, on (x, x', y, y', z, z', phi, phi', theta, theta', psi, psi')
        [1/m^2, s^2/m^2, ..., 1/rad^2, s^2/rad^2].  Default: Bryson's rule from
        :data:`MAX_STATE_ERROR`.
    input_weights : tuple of 4 floats
        Diagonal of R, > 0, on (zeta - m g, tau_phi, tau_theta, tau_psi) [1/N^2,
        1/(N m)^2].  Default: Bryson's rule from :data:`MAX_INPUT`.
    feedforward : bool
        Track the flat reference state and input of the linear model (R'' to R'''' and
        R_psi''); without it the reference state is R and R' only.
    tilt_compensation : bool
        Divide the thrust by cos phi cos theta (second order at hover; see the module).
    max_tilt : float
        Limit of the roll and pitch targets of the LQR rows [rad], in (0, pi/2); the default
        1.2 rad is the PID's (the paper's disturbance needs about 60 deg of tilt).
    measured_heading : bool
        Turn the horizontal errors by the measured yaw instead of the reference's (the
        linearization at the current heading).
    model : QuadrotorParams or None
        Mass, inertia and gravity of the design; None means the plant's.
    """

    MODULE: ClassVar[str] = __name__
    LABEL: ClassVar[str] = "LQR"
    TUNABLE: ClassVar[tuple[Tunable, ...]] = (
        Tunable("position_weight", 0.01, 1000.0, "",
                description="factor on Q's x, y, z entries and their rates (Bryson's: 1)"),
        Tunable("attitude_weight", 0.01, 1000.0, "",
                description="factor on Q's roll, pitch, yaw entries and their rates"))

    def tuned(self, values: Mapping[str, float]) -> HoverLQR:
        """With ``position_weight`` and ``attitude_weight``: Bryson's Q scaled per block."""
        check_names(self, values)
        scale = self.tuning()
        scale.update({k: float(v) for k, v in values.items()})
        q = tuple(w * scale["position_weight" if i < 6 else "attitude_weight"]
                  for i, w in enumerate(DEFAULT_STATE_WEIGHTS))
        return dataclasses.replace(self, state_weights=q)

    def tuning(self) -> dict[str, float]:
        """Each block's factor over Bryson's Q (the mean ratio of its entries)."""
        ratio = [w / d for w, d in zip(self.state_weights, DEFAULT_STATE_WEIGHTS, strict=True)]
        return {"position_weight": float(np.mean(ratio[:6])),
                "attitude_weight": float(np.mean(ratio[6:]))}

    state_weights: tuple[float, ...] = DEFAULT_STATE_WEIGHTS
    input_weights: tuple[float, ...] = DEFAULT_INPUT_WEIGHTS
    feedforward: bool = True
    tilt_compensation: bool = True
    max_tilt: float = 1.2
    measured_heading: bool = False
    model: QuadrotorParams | None = None

    def __post_init__(self) -> None:
        q = check_numbers("LQR state_weights", self.state_weights, N_X)
        r = check_numbers("LQR input_weights", self.input_weights, N_U)
        for i, w in enumerate(q):
            if w < 0:
                raise ConfigError(f"LQR state_weights must be >= 0, got {w!r} at index {i} "
                                  f"(state {i}, 1/{STATE_UNITS[i]}^2)")
        for j, w in enumerate(r):
            if w <= 0:
                raise ConfigError(f"LQR input_weights must be > 0, got {w!r} at index {j} "
                                  f"(input {j}, 1/({INPUT_UNITS[j]})^2)")
        object.__setattr__(self, "state_weights", q)
        object.__setattr__(self, "input_weights", r)
        for name in ("feedforward", "tilt_compensation", "measured_heading"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ConfigError(f"LQR {name} must be True or False, got "
                                  f"{getattr(self, name)!r}")
            object.__setattr__(self, name, bool(getattr(self, name)))
        tilt = check_positive("LQR max_tilt", self.max_tilt, unit="rad")
        if tilt >= math.pi / 2:
            raise ConfigError(f"LQR max_tilt must be below pi/2 rad, got {self.max_tilt!r}")
        object.__setattr__(self, "max_tilt", tilt)
        self.check_model("LQR")
        if self.model is not None:
            self.design(self.model)  # refuse weights without a stable design now

    @property
    def reference_order(self) -> int:
        """R'''' with feed-forward (the flat input), R and R' without."""
        return 4 if self.feedforward else 1

    def design(self, plant: QuadrotorParams) -> LqrDesign:
        """The LQR design on the model (this record's, else ``plant``); cached."""
        m = plant if self.model is None else self.model
        return _design(self.state_weights, self.input_weights, m.mass, m.ixx, m.iyy, m.izz,
                       m.gravity)

    def pack(self, plant: QuadrotorParams, estimator_axes: tuple[bool, ...]) -> np.ndarray:
        """The 0-d parameter record: the gain of :meth:`design`, the model, the switches."""
        rec = np.zeros((), dtype=PARAMS_DTYPE)
        rec["gain"] = self.design(plant).gain
        model = plant if self.model is None else self.model
        rec["mass"], rec["ixx"], rec["iyy"], rec["izz"], rec["gravity"] = (
            model.mass, model.ixx, model.iyy, model.izz, model.gravity)
        rec["feedforward"] = int(self.feedforward)
        rec["tilt_compensation"] = int(self.tilt_compensation)
        rec["max_tilt"] = self.max_tilt
        rec["measured_heading"] = int(self.measured_heading)
        return rec


    def initial_state(self, context: Context) -> np.ndarray:
        """No state."""
        return np.zeros(N_STATE)

    def check(self, context: Context) -> None:
        """Refuse weights without a stable design, an initial thrust, and unstable steps.

        In continuous execution, an RK4 step unstable on a pole of A - B K; in sampled
        execution, a control period at which the zero-order-hold discretization of the
        linear loop is unstable.
        """
        if context.initial_thrust is not None:
            raise ConfigError(f"initial thrust = {context.initial_thrust:g} N is the state of "
                              f"feedback linearization's dynamic extension; the LQR has none "
                              f"(it commands the thrust directly); leave the initial thrust "
                              f"None")
        d = self.design(context.plant)
        if context.sampled:
            from scipy.linalg import expm

            h = context.sample_period
            n = N_X + N_U
            big = np.zeros((n, n))
            big[:N_X, :N_X] = d.a
            big[:N_X, N_X:] = d.b
            phi = expm(big * h)
            closed = phi[:N_X, :N_X] - phi[:N_X, N_X:] @ d.gain
            radius = float(np.max(np.abs(np.linalg.eigvals(closed))))
            if radius >= 1.0:
                raise ConfigError(f"control period {h:g} s is too long for the LQR poles "
                                  f"{np.round(d.poles, 3).tolist()}: the sampled linear loop "
                                  f"has an eigenvalue of modulus {radius:.4g} >= 1")
            return
        if np.max(rk4_amplification(d.poles * context.dt)) >= 1.0:
            raise ConfigError(f"dt = {context.dt:g} s is too large for the LQR poles "
                              f"{np.round(d.poles, 3).tolist()}: RK4 is unstable on them")


PARAMS_DTYPE = np.dtype([
    ("gain", "f8", (N_U, N_X)),      # K [N/m, N s/m, ...; N m/rad, N m s/rad]
    ("mass", "f8"), ("ixx", "f8"), ("iyy", "f8"), ("izz", "f8"), ("gravity", "f8"),
    ("feedforward", "i8"),
    ("tilt_compensation", "i8"),
    ("max_tilt", "f8"),              # [rad]
    ("measured_heading", "i8"),
])

WORK_DTYPE = np.dtype([("error", "f8", (N_X,)), ("u", "f8", (N_U,))])


@jit_inline
def output(t: float, xc: np.ndarray, xm: np.ndarray, att: np.ndarray, oracle: np.ndarray,
           w_hat: np.ndarray, d_hat: np.ndarray, has: np.ndarray, ref: np.ndarray,
           v_dist: np.ndarray, p, work, cmd: np.ndarray, v: np.ndarray, aux: np.ndarray) -> int:
    """The LQR law u = u_ref - K e with its limits (same interface as ``dfl``)."""
    g = p["gravity"]
    m = p["mass"]
    ix, iy, iz = p["ixx"], p["iyy"], p["izz"]
    psi_r = ref[3, 0]
    e = work["error"]
    u = work["u"]
    if p["measured_heading"]:
        c = att[5]
        s = att[4]
    else:
        c = math.cos(psi_r)
        s = math.sin(psi_r)
    ex = xm[0] - ref[0, 0]
    ey = xm[2] - ref[1, 0]
    evx = xm[1] - ref[0, 1]
    evy = xm[3] - ref[1, 1]
    e[0] = c * ex + s * ey
    e[1] = c * evx + s * evy
    e[2] = -s * ex + c * ey
    e[3] = -s * evx + c * evy
    e[4] = xm[4] - ref[2, 0]
    e[5] = xm[5] - ref[2, 1]
    phi_r = 0.0
    dphi_r = 0.0
    theta_r = 0.0
    dtheta_r = 0.0
    for j in range(N_U):
        u[j] = 0.0
    if p["feedforward"]:
        # Flat inversion of the linear model in the heading frame (module docstring).
        theta_r = (c * ref[0, 2] + s * ref[1, 2]) / g
        phi_r = -(-s * ref[0, 2] + c * ref[1, 2]) / g
        dtheta_r = (c * ref[0, 3] + s * ref[1, 3]) / g
        dphi_r = -(-s * ref[0, 3] + c * ref[1, 3]) / g
        u[0] = m * ref[2, 2]
        u[1] = -ix * (-s * ref[0, 4] + c * ref[1, 4]) / g
        u[2] = iy * (c * ref[0, 4] + s * ref[1, 4]) / g
        u[3] = iz * ref[3, 2]
    e[6] = xm[6] - phi_r
    e[7] = xm[7] - dphi_r
    e[8] = xm[8] - theta_r
    e[9] = xm[9] - dtheta_r
    e[10] = xm[10] - psi_r
    e[11] = xm[11] - ref[3, 1]
    k = p["gain"]
    for j in (0, 3):
        acc = u[j]
        for i in range(N_X):
            acc -= k[j, i] * e[i]
        u[j] = acc
    # Roll and pitch: the attitude that the position and velocity errors ask for, limited.
    lim = p["max_tilt"]
    for j, ia, ref_angle in ((1, 6, phi_r), (2, 8, theta_r)):
        acc = 0.0
        for i in range(N_X):
            if i != ia and i != ia + 1:
                acc += k[j, i] * e[i]
        target = _clip(ref_angle - acc / k[j, ia], lim)
        aux[j - 1] = target
        u[j] += -k[j, ia] * (xm[ia] - target) - k[j, ia + 1] * e[ia + 1]
    thrust = m * g + u[0]
    if p["tilt_compensation"]:
        thrust /= max(att[1] * att[3], MIN_TILT_COSINE)
    cmd[0] = max(thrust, 0.0)
    cmd[1] = u[1]
    cmd[2] = u[2]
    cmd[3] = u[3]
    # Inputs of the model's chains, in the earth frame.
    sx = g * u[2] / iy
    sy = -g * u[1] / ix
    v[0] = c * sx - s * sy
    v[1] = s * sx + c * sy
    v[2] = u[0] / m
    v[3] = u[3] / iz
    return st.OK


# Interface functions this controller shares with others (the loop calls them by name).
init_work = common.init_nothing
applied = common.applied_as_commanded
derivative = common.no_state_derivative
advance = common.no_state_advance
chain = common.no_chain
