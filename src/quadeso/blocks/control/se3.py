"""Control block: geometric tracking control on SE(3) (Lee, Leok and McClamroch, 2010).

Frames.  The earth frame has z up and the thrust acts along the body +z axis (as in
:mod:`quadeso.blocks.plant`), so m x'' = f R e3 - m g e3; the paper's frames have z down and
the thrust along -b3, so its force terms change sign here and its attitude terms do not.  R
is the rotation body -> earth of the ZYX Euler angles, R = Rz(psi) Ry(theta) Rx(phi) (its third
column is (alpha, beta, gamma) of eq. (7)), and the body rates are Omega = W(eta) eta' with
W of :mod:`quadeso.blocks.plant_rigid`.

Law (the paper's (15)-(16) in these frames), with e_x = x - x_d, e_v = x' - x_d' and
J = diag(I_x, I_y, I_z)::

    F   = -k_x e_x - k_v e_v + m g e3 + m x_d''          (desired force) [N]
    f   = F . R e3                                        (thrust) [N]
    b3d = F / |F|,   b1d = y_c x b3d / |y_c x b3d|,   y_c = (-sin psi_d, cos psi_d, 0),
    R_d = [b1d, b3d x b1d, b3d]
    e_R = vee(R_d^T R - R^T R_d) / 2,   e_Omega = Omega - R^T R_d Omega_d
    M   = -k_R e_R - k_Omega e_Omega + Omega x J Omega
          - J (hat(Omega) R^T R_d Omega_d - R^T R_d Omega_d')   [N m]

with psi_d the reference's yaw.  The paper takes a desired direction b1d of the first body
axis and projects it, R_d = [b2d x b3d, b2d, b3d] with b2d = b3d x b1d / |b3d x b1d|; with
b1d = (cos psi_d, sin psi_d, 0) the ZYX yaw of that R_d differs from psi_d when b3d is tilted
away from the heading.  The b1d above is already normal to b3d (the projection leaves it as it
is) and has the horizontal heading psi_d, so the ZYX yaw of R_d is psi_d, the yaw the reference
asks for.  Here Omega_d = Omega_d' = 0, the usual simplification: R_d's
own rotation is not fed forward (the paper computes it from x_d''' and x_d'''' and the rates of
the errors), so e_Omega = Omega and the last term drops.  Then, for a constant R_d, the error
function Psi = tr(I - R_d^T R) / 2 and V = e_Omega . J e_Omega / 2 + k_R Psi satisfy
V' = -k_Omega |e_Omega|^2 <= 0 on the rigid body (Psi' = e_R . e_Omega).

Torques.  M is the torque about the body axes that the rigid body needs: J Omega' =
M - Omega x J Omega, i.e. Omega'_d = J^-1 (-k_R e_R - k_Omega e_Omega).  ``torque_model`` says
what the plant takes:

* ``rigid-body``: the torques about the body axes of :mod:`quadeso.blocks.plant_rigid`: the
  command is M.
* ``paper`` (the default, for the paper plant of :mod:`quadeso.blocks.plant`, which takes
  eta'' = drift(eta') + tau / J): the Euler-angle accelerations that give the body angular
  acceleration Omega'_d, eta''_d = W^-1 (Omega'_d - W' eta'), and then
  tau = J (eta''_d - drift(eta')), with drift the gyroscopic terms of eqs. (4)-(6).  On the
  paper plant this gives the attitude motion the rigid body has under M.

Gains.  The paper's (Section V) are k_x = 16 m, k_v = 5.6 m, k_R = 8.81 N m, k_Omega = 2.54 N m s
for m = 4.34 kg and J = diag(0.0820, 0.0845, 0.1377) kg m^2.  The position gains keep its loop
per unit mass: k_x = 16 m = 9.6 N/m and k_v = 5.6 m = 3.36 N s/m on 0.6 kg (m s^2 + k_v s +
k_x: poles at -2.8 +- 2.86 j rad/s, natural frequency 4 rad/s).  Its attitude gains scaled by
the inertia (I_x / 0.0820 kg m^2) would give the roll loop I_x s^2 + k_Omega s + k_R poles at
-4.0 and -27.0 rad/s; with Omega_d = 0 the slow one sits on the position loop's 4 rad/s and a
1 cm hover step then oscillates without decay (about 4.3 rad/s, 0.6 cm amplitude).  So the
attitude gains are set by a separation rule instead: the roll and pitch loops critically damped
at omega_a = 20 rad/s, five times the position loop's natural frequency, k_R = I_x omega_a^2 =
2.318 N m and k_Omega = 2 I_x omega_a = 0.2318 N m s (the yaw loop, with I_z, then has natural
frequency 15 rad/s and damping 0.75).

Limits.  Away from the paper's assumptions (bounded errors), the desired force is kept pointing
up and within ``max_tilt`` of the vertical: F_z >= :data:`MIN_VERTICAL_FRACTION` m g and the
horizontal part scaled down to F_z tan(max_tilt) (default 1.2 rad, as the PID: the paper's
disturbance needs about 60 deg of tilt, and its hover step of 2 m up would otherwise ask for a
downward force while braking the climb); the thrust is not commanded below zero.

The controller has no state of its own and reads no estimator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso import status as st
from quadeso._jit import jit_inline
from quadeso.blocks.control import common
from quadeso.blocks.control.base import ControllerParams
from quadeso.design import rk4_amplification
from quadeso.errors import ConfigError
from quadeso.params import PAPER_QUADROTOR, QuadrotorParams
from quadeso.signal_names import SignalInfo
from quadeso.tunable import Tunable
from quadeso.validation import check_enum, check_positive

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

KIND = "control"
NAME = "se3"

STATE: tuple[SignalInfo, ...] = ()
N_STATE = 0

AUX: tuple[SignalInfo, ...] = (
    SignalInfo("att_error", "1", "attitude error function Psi = tr(I - R_d^T R) / 2"),
    SignalInfo("e_R_1", "1", "attitude error e_R, body x"),
    SignalInfo("e_R_2", "1", "attitude error e_R, body y"),
    SignalInfo("e_R_3", "1", "attitude error e_R, body z"),
    SignalInfo("e_Omega_1", "rad/s", "angular velocity error e_Omega, body x"),
    SignalInfo("e_Omega_2", "rad/s", "angular velocity error e_Omega, body y"),
    SignalInfo("e_Omega_3", "rad/s", "angular velocity error e_Omega, body z"),
)
N_AUX = len(AUX)

V_UNITS = ("m/s^2", "m/s^2", "m/s^2", "rad/s^2")
"""Unit of v: the desired acceleration F / m - g e3, and Omega'_d about body z."""

LEE_MASS = 4.34
"""Mass of the quadrotor of Lee et al. (2010), Section V [kg]."""
LEE_IXX = 0.0820
"""Its I_x [kg m^2]."""
LEE_GAINS = (16.0 * LEE_MASS, 5.6 * LEE_MASS, 8.81, 2.54)
"""Its k_x [N/m], k_v [N s/m], k_R [N m], k_Omega [N m s]."""

DEFAULT_POSITION_GAIN = 16.0 * PAPER_QUADROTOR.mass
"""k_x [N/m]: the paper's 16 per kg."""
DEFAULT_VELOCITY_GAIN = 5.6 * PAPER_QUADROTOR.mass
"""k_v [N s/m]: the paper's 5.6 per kg."""
ATTITUDE_BANDWIDTH = 20.0
"""omega_a [rad/s] of the default attitude gains (critically damped roll and pitch loops)."""
DEFAULT_ATTITUDE_GAIN = PAPER_QUADROTOR.ixx * ATTITUDE_BANDWIDTH**2
"""k_R [N m]: I_x omega_a^2."""
DEFAULT_RATE_GAIN = 2.0 * PAPER_QUADROTOR.ixx * ATTITUDE_BANDWIDTH
"""k_Omega [N m s]: 2 I_x omega_a."""

MIN_VERTICAL_FRACTION = common.MIN_VERTICAL_FRACTION
"""The desired force's vertical component is kept >= this fraction of m g (shared)."""
MIN_CROSS = 1e-9
"""|y_c x b3d| below this (the desired force along y_c) stops a run as singular."""


class TorqueModel(StrEnum):
    """What the plant takes as torques (see the module)."""

    PAPER = "paper"  #: Euler-angle accelerations times inertia, eqs. (4)-(6)
    RIGID_BODY = "rigid-body"  #: torques about the body axes (Euler's equations)


TORQUE_PAPER = 0
TORQUE_RIGID_BODY = 1


@dataclass(frozen=True, slots=True)
class GeometricSE3(ControllerParams):
    """Parameters of the geometric SE(3) tracking controller.

    Attributes
    ----------
    position_gain : float
        k_x [N/m] (default 16 per kg of the paper's 0.6 kg).
    velocity_gain : float
        k_v [N s/m] (default 5.6 per kg).
    attitude_gain : float
        k_R [N m] (per unit of e_R; default I_x omega_a^2 with omega_a = 20 rad/s).
    rate_gain : float
        k_Omega [N m s] (default 2 I_x omega_a).
    max_tilt : float
        Largest angle of the desired force from the vertical [rad], in (0, pi/2).
    torque_model : TorqueModel or None
        ``paper`` for the paper plant, ``rigid-body`` for the rigid-body plant (the torques
        M themselves); None (default): the one of the scenario's plant model.  Naming the
        other one runs the law with the wrong torque map, a model error of its own.
    model : QuadrotorParams or None
        Mass, inertia and gravity the law uses; None means the plant's.
    """

    MODULE: ClassVar[str] = __name__
    LABEL: ClassVar[str] = "SE3"
    TUNABLE: ClassVar[tuple[Tunable, ...]] = (
        Tunable("position_gain", 0.1, 100.0, "N/m", description="k_x"),
        Tunable("velocity_gain", 0.05, 50.0, "N s/m", description="k_v"),
        Tunable("attitude_gain", 0.05, 20.0, "N m/rad", description="k_R"),
        Tunable("rate_gain", 0.005, 2.0, "N m s/rad", description="k_Omega"))

    position_gain: float = DEFAULT_POSITION_GAIN
    velocity_gain: float = DEFAULT_VELOCITY_GAIN
    attitude_gain: float = DEFAULT_ATTITUDE_GAIN
    rate_gain: float = DEFAULT_RATE_GAIN
    max_tilt: float = 1.2
    torque_model: TorqueModel | None = None
    model: QuadrotorParams | None = None

    def __post_init__(self) -> None:
        units = {"position_gain": "N/m", "velocity_gain": "N s/m", "attitude_gain": "N m",
                 "rate_gain": "N m s"}
        for name, unit in units.items():
            object.__setattr__(self, name, check_positive(f"SE3 {name}", getattr(self, name),
                                                          unit=unit))
        tilt = check_positive("SE3 max_tilt", self.max_tilt, unit="rad")
        if tilt >= math.pi / 2:
            raise ConfigError(f"SE3 max_tilt must be below pi/2 rad, got {self.max_tilt!r}")
        object.__setattr__(self, "max_tilt", tilt)
        if self.torque_model is not None:
            object.__setattr__(self, "torque_model", check_enum(
                "SE3 torque_model", self.torque_model, TorqueModel))
        self.check_model("SE3")

    @property
    def reference_order(self) -> int:
        """x_d, x_d' and x_d'' (and the yaw)."""
        return 2

    def for_context(self, context: Context) -> GeometricSE3:
        """With ``torque_model`` None, the torque map of the run's plant model."""
        if self.torque_model is not None:
            return self
        rigid = context.plant_model == "rigid-body"
        return replace(self, torque_model=TorqueModel.RIGID_BODY if rigid else TorqueModel.PAPER)

    def pack(self, plant: QuadrotorParams, estimator_axes: tuple[bool, ...]) -> np.ndarray:
        """The 0-d parameter record (``torque_model`` None packs the paper plant's map)."""
        rec = np.zeros((), dtype=PARAMS_DTYPE)
        rec["kx"], rec["kv"], rec["kr"], rec["kw"] = (
            self.position_gain, self.velocity_gain, self.attitude_gain, self.rate_gain)
        model = plant if self.model is None else self.model
        rec["mass"], rec["ixx"], rec["iyy"], rec["izz"], rec["gravity"] = (
            model.mass, model.ixx, model.iyy, model.izz, model.gravity)
        rec["tan_max_tilt"] = math.tan(self.max_tilt)
        rec["torque_model"] = (TORQUE_RIGID_BODY if self.torque_model is TorqueModel.RIGID_BODY
                               else TORQUE_PAPER)
        return rec


    def initial_state(self, context: Context) -> np.ndarray:
        """No state."""
        return np.zeros(N_STATE)

    def linear_poles(self, plant: QuadrotorParams) -> np.ndarray:
        """Poles of the position loop and of the three attitude loops at hover [rad/s].

        Near hover, e_R is the rotation vector of the error and e_Omega the body rate, so
        each axis is I s^2 + k_Omega s + k_R (I = I_x, I_y, I_z) and the position loop
        m s^2 + k_v s + k_x (with the attitude following at once).
        """
        m = plant if self.model is None else self.model
        polys = [(m.mass, self.velocity_gain, self.position_gain)]
        polys += [(i, self.rate_gain, self.attitude_gain) for i in (m.ixx, m.iyy, m.izz)]
        return np.concatenate([np.roots(c) for c in polys])

    def check(self, context: Context) -> None:
        """Refuse an initial thrust (no dynamic extension) and RK4-unstable steps.

        In continuous execution, a step at which RK4 is unstable on a pole of
        :meth:`linear_poles`.
        """
        if context.initial_thrust is not None:
            raise ConfigError(f"initial thrust = {context.initial_thrust:g} N is the state of "
                              f"feedback linearization's dynamic extension; the SE3 controller "
                              f"has none (it commands the thrust directly); leave the initial "
                              f"thrust None")
        if context.sampled:
            return
        poles = self.linear_poles(context.plant)
        if np.max(rk4_amplification(poles * context.dt)) >= 1.0:
            raise ConfigError(f"dt = {context.dt:g} s is too large for the SE3 loop poles "
                              f"{np.round(poles, 3).tolist()}: RK4 is unstable on them")


PARAMS_DTYPE = np.dtype([
    ("kx", "f8"), ("kv", "f8"), ("kr", "f8"), ("kw", "f8"),   # [N/m], [N s/m], [N m], [N m s]
    ("mass", "f8"), ("ixx", "f8"), ("iyy", "f8"), ("izz", "f8"), ("gravity", "f8"),
    ("torque_model", "i8"),                                    # TORQUE_*
    ("tan_max_tilt", "f8"),
])

WORK_DTYPE = np.dtype([
    ("r", "f8", (3, 3)),
    ("rd", "f8", (3, 3)),
    ("e_r", "f8", (3,)),
    ("omega", "f8", (3,)),
    ("force", "f8", (3,)),
])


@jit_inline
def rotation_into(sf: float, cf: float, st_: float, ct: float, sp: float, cp: float,
                  r: np.ndarray) -> None:
    """Write R = Rz(psi) Ry(theta) Rx(phi) (body -> earth) into ``r`` (3, 3).

    (sf, cf), (st_, ct), (sp, cp) are sin and cos of phi, theta and psi.
    """
    r[0, 0] = cp * ct
    r[0, 1] = cp * st_ * sf - sp * cf
    r[0, 2] = cp * st_ * cf + sp * sf
    r[1, 0] = sp * ct
    r[1, 1] = sp * st_ * sf + cp * cf
    r[1, 2] = sp * st_ * cf - cp * sf
    r[2, 0] = -st_
    r[2, 1] = ct * sf
    r[2, 2] = ct * cf


@jit_inline
def desired_rotation_into(force: np.ndarray, psi_d: float, rd: np.ndarray) -> bool:
    """Write R_d = [b1d, b3d x b1d, b3d] of the desired force and heading into ``rd`` (3, 3).

    b3d = F / |F| and b1d = y_c x b3d / |y_c x b3d| with y_c = (-sin psi_d, cos psi_d, 0): the
    unit vector normal to b3d whose horizontal heading is psi_d, so that the ZYX yaw of R_d
    is psi_d.  Returns False (``rd`` untouched) when F is zero or along y_c, where R_d is not
    defined.
    """
    norm = math.sqrt(force[0] ** 2 + force[1] ** 2 + force[2] ** 2)
    if norm == 0.0:
        return False
    b3x, b3y, b3z = force[0] / norm, force[1] / norm, force[2] / norm
    sp, cp = math.sin(psi_d), math.cos(psi_d)
    cx = cp * b3z
    cy = sp * b3z
    cz = -(sp * b3y + cp * b3x)
    cn = math.sqrt(cx * cx + cy * cy + cz * cz)
    if cn < MIN_CROSS:
        return False
    b1x, b1y, b1z = cx / cn, cy / cn, cz / cn
    rd[0, 0] = b1x
    rd[1, 0] = b1y
    rd[2, 0] = b1z
    rd[0, 1] = b3y * b1z - b3z * b1y
    rd[1, 1] = b3z * b1x - b3x * b1z
    rd[2, 1] = b3x * b1y - b3y * b1x
    rd[0, 2] = b3x
    rd[1, 2] = b3y
    rd[2, 2] = b3z
    return True


@jit_inline
def attitude_error_into(r: np.ndarray, rd: np.ndarray, e_r: np.ndarray) -> float:
    """Write e_R = vee(R_d^T R - R^T R_d) / 2 into ``e_r`` (3); return Psi = tr(I - R_d^T R) / 2.

    With E = R_d^T R, R^T R_d = E^T, so e_R = vee(E - E^T) / 2 =
    (E_32 - E_23, E_13 - E_31, E_21 - E_12) / 2.
    """
    # Entries of E = R_d^T R that e_R and the trace need.
    tr = 0.0
    for i in range(3):
        s = 0.0
        for k in range(3):
            s += rd[k, i] * r[k, i]
        tr += s
    e32 = rd[0, 2] * r[0, 1] + rd[1, 2] * r[1, 1] + rd[2, 2] * r[2, 1]
    e23 = rd[0, 1] * r[0, 2] + rd[1, 1] * r[1, 2] + rd[2, 1] * r[2, 2]
    e13 = rd[0, 0] * r[0, 2] + rd[1, 0] * r[1, 2] + rd[2, 0] * r[2, 2]
    e31 = rd[0, 2] * r[0, 0] + rd[1, 2] * r[1, 0] + rd[2, 2] * r[2, 0]
    e21 = rd[0, 1] * r[0, 0] + rd[1, 1] * r[1, 0] + rd[2, 1] * r[2, 0]
    e12 = rd[0, 0] * r[0, 1] + rd[1, 0] * r[1, 1] + rd[2, 0] * r[2, 1]
    e_r[0] = 0.5 * (e32 - e23)
    e_r[1] = 0.5 * (e13 - e31)
    e_r[2] = 0.5 * (e21 - e12)
    return 0.5 * (3.0 - tr)


@jit_inline
def output(t: float, xc: np.ndarray, xm: np.ndarray, att: np.ndarray, oracle: np.ndarray,
           w_hat: np.ndarray, d_hat: np.ndarray, has: np.ndarray, ref: np.ndarray,
           v_dist: np.ndarray, p, work, cmd: np.ndarray, v: np.ndarray, aux: np.ndarray) -> int:
    """Thrust f and torques of the SE(3) law (same interface as ``dfl``)."""
    m = p["mass"]
    g = p["gravity"]
    ix, iy, iz = p["ixx"], p["iyy"], p["izz"]
    sf, cf, st_, ct, sp, cp = att[0], att[1], att[2], att[3], att[4], att[5]
    r = work["r"]
    rd = work["rd"]
    e_r = work["e_r"]
    om = work["omega"]
    force = work["force"]
    rotation_into(sf, cf, st_, ct, sp, cp, r)
    for j in range(3):
        force[j] = (-p["kx"] * (xm[2 * j] - ref[j, 0]) - p["kv"] * (xm[2 * j + 1] - ref[j, 1])
                    + m * ref[j, 2])
    force[2] += m * g
    # Keep the desired force within max_tilt of the vertical, pointing up.
    force[2] = max(force[2], MIN_VERTICAL_FRACTION * m * g)
    horizontal = math.sqrt(force[0] * force[0] + force[1] * force[1])
    most = force[2] * p["tan_max_tilt"]
    if horizontal > most:
        force[0] *= most / horizontal
        force[1] *= most / horizontal
    for j in range(3):
        v[j] = force[j] / m
    v[2] -= g
    cmd[0] = max(force[0] * r[0, 2] + force[1] * r[1, 2] + force[2] * r[2, 2], 0.0)
    if not desired_rotation_into(force, ref[3, 0], rd):
        return st.SINGULAR_THRUST
    aux[0] = attitude_error_into(r, rd, e_r)
    # Body rates Omega = W(eta) eta'.
    dphi, dtheta, dpsi = xm[7], xm[9], xm[11]
    om[0] = dphi - st_ * dpsi
    om[1] = cf * dtheta + sf * ct * dpsi
    om[2] = -sf * dtheta + cf * ct * dpsi
    for j in range(3):
        aux[1 + j] = e_r[j]
        aux[4 + j] = om[j]
    # Omega'_d = J^-1 (-k_R e_R - k_Omega e_Omega), with e_Omega = Omega (Omega_d = 0).
    a1 = (-p["kr"] * e_r[0] - p["kw"] * om[0]) / ix
    a2 = (-p["kr"] * e_r[1] - p["kw"] * om[1]) / iy
    a3 = (-p["kr"] * e_r[2] - p["kw"] * om[2]) / iz
    v[3] = a3
    if p["torque_model"] == TORQUE_RIGID_BODY:
        # M = J Omega'_d + Omega x J Omega.
        cmd[1] = ix * a1 + (iz - iy) * om[1] * om[2]
        cmd[2] = iy * a2 + (ix - iz) * om[2] * om[0]
        cmd[3] = iz * a3 + (iy - ix) * om[0] * om[1]
        return st.OK
    # Paper plant: eta''_d = W^-1 (Omega'_d - W' eta'), tau = J (eta''_d - drift(eta')).
    b1 = a1 + ct * dtheta * dpsi
    b2 = a2 - (-sf * dphi * dtheta + cf * ct * dphi * dpsi - sf * st_ * dtheta * dpsi)
    b3 = a3 - (-cf * dphi * dtheta - sf * ct * dphi * dpsi - cf * st_ * dtheta * dpsi)
    ddpsi = (sf * b2 + cf * b3) / ct
    ddtheta = cf * b2 - sf * b3
    ddphi = b1 + st_ * ddpsi
    cmd[1] = ix * ddphi - dtheta * dpsi * (iy - iz)
    cmd[2] = iy * ddtheta - dphi * dpsi * (iz - ix)
    cmd[3] = iz * ddpsi - dphi * dtheta * (ix - iy)
    return st.OK


# Interface functions this controller shares with others (the loop calls them by name).
init_work = common.init_nothing
applied = common.applied_as_commanded
derivative = common.no_state_derivative
advance = common.no_state_advance
chain = common.no_chain
