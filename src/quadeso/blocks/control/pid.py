"""Control block: a cascaded PID of the kind flight stacks fly.

Position loop (x, y, z): PID on the position error with velocity damping and feed-forward of
the reference acceleration gives the desired acceleration a_j = R_j'' + K_p e_j + K_i int e_j
+ K_d e_j'.  Thrust and attitude targets then realize it: the thrust is tilt-compensated,
T = m (a_z + g) / (cos phi cos theta), and the attitude targets point the body z axis along
f = a + g e_3 at the current heading psi (for R = Rz(psi) Ry(theta) Rx(phi)):

    phi_des   = asin(f_hat . (sin psi, -cos psi, 0)),
    theta_des = atan2(f_hat . (cos psi, sin psi, 0), f_hat_z),

each limited to +-``max_tilt`` (for small angles, theta_des ~ (a_x cos psi + a_y sin psi) / g
and phi_des ~ (a_x sin psi - a_y cos psi) / g).  Attitude loop: PD on the torques,
tau = I (K_pa (eta_des - eta) - K_da eta'), and yaw PD with the reference's rate and
acceleration fed forward.

Tuning by bandwidth: the position loop's poles all at -omega_p (K_d = 3 omega_p,
K_p = 3 omega_p^2, K_i = omega_p^3, so with a fast attitude loop e''' + K_d e'' + K_p e' +
K_i e = 0 has characteristic polynomial (s + omega_p)^3), the attitude and yaw loops critically
damped at -omega_a and -omega_psi (K_p = omega^2, K_d = 2 omega).  On the paper's plant the z and
psi loops are exactly these linear loops; x and y are so only while the attitude loop is much
faster than the position loop and the tilt stays small.

State: the three integrals of the position error [m s]; those of x and y stop while a tilt
target is at its limit (conditional integration, against windup).  Continuous execution
integrates them with the plant; sampled execution advances them by forward Euler, as flight
code does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso import status as st
from quadeso._jit import jit_inline
from quadeso.blocks.control import common
from quadeso.blocks.control.base import ControllerParams
from quadeso.blocks.control.common import clip as _clip
from quadeso.blocks.estimation import RK4_REAL_STABILITY_LIMIT
from quadeso.errors import ConfigError
from quadeso.params import QuadrotorParams
from quadeso.signal_names import SignalInfo
from quadeso.tunable import Tunable
from quadeso.validation import check_positive

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

KIND = "control"
NAME = "pid"

STATE: tuple[SignalInfo, ...] = (
    SignalInfo("int_ex", "m s", "integral of the x position error"),
    SignalInfo("int_ey", "m s", "integral of the y position error"),
    SignalInfo("int_ez", "m s", "integral of the z position error"),
)
N_STATE = 3

AUX: tuple[SignalInfo, ...] = (
    SignalInfo("phi_des", "rad", "roll target of the attitude loop"),
    SignalInfo("theta_des", "rad", "pitch target of the attitude loop"),
)
N_AUX = len(AUX)

V_UNITS = ("m/s^2", "m/s^2", "m/s^2", "rad/s^2")
"""Unit of the per-axis command v: desired accelerations (the effort metric integrates v^2)."""

MAX_BANDWIDTH = 1e100
"""Largest bandwidth [rad/s] whose gains (up to omega^3) are finite numbers."""


@dataclass(frozen=True, slots=True)
class CascadedPID(ControllerParams):
    """Parameters of the cascaded PID.

    Attributes
    ----------
    position_bandwidth : float
        omega_p [rad/s]: the position loop's three poles at -omega_p.
    attitude_bandwidth : float
        omega_a [rad/s]: roll and pitch loops critically damped at -omega_a (keep it several
        times omega_p).
    yaw_bandwidth : float
        omega_psi [rad/s].

    The default bandwidths, 2, 14 and 3.5 rad/s, are the realistic tuning of
    ``tuned/realistic/pid.toml`` (2.08, 14.1, 3.73) rounded: they fly the realistic hover and
    circle, where the earlier hand-picked 3, 20 and 3 rad/s flip over in the hover.
    max_tilt : float
        Limit of the roll and pitch targets [rad].  The paper's disturbance (31) needs about
        50 degrees of tilt to be balanced on 0.6 kg, hence the default of 1.2 rad.
    feedforward : bool
        Feed the reference's acceleration (and yaw rate and acceleration) forward.
    model : QuadrotorParams or None
        Mass and inertia the controller uses; None means the plant's.
    """

    MODULE: ClassVar[str] = __name__
    LABEL: ClassVar[str] = "PID"
    TUNABLE: ClassVar[tuple[Tunable, ...]] = (
        Tunable("position_bandwidth", 0.3, 12.0, "rad/s", description="x, y, z loops"),
        Tunable("attitude_bandwidth", 4.0, 80.0, "rad/s", description="roll and pitch loops"),
        Tunable("yaw_bandwidth", 0.3, 12.0, "rad/s", description="yaw loop"))

    position_bandwidth: float = 2.0
    attitude_bandwidth: float = 14.0
    yaw_bandwidth: float = 3.5
    max_tilt: float = 1.2
    feedforward: bool = True
    model: QuadrotorParams | None = None

    def __post_init__(self) -> None:
        # Numbers are stored as Python floats (numpy scalars are welcome).
        for name in ("position_bandwidth", "attitude_bandwidth", "yaw_bandwidth"):
            omega = check_positive(f"PID {name}", getattr(self, name), unit="rad/s")
            if omega > MAX_BANDWIDTH:
                raise ConfigError(f"PID {name} = {omega:g} rad/s is too large: its gains (up "
                                  f"to omega^3) overflow; use at most {MAX_BANDWIDTH:g} rad/s")
            object.__setattr__(self, name, omega)
        tilt = check_positive("PID max_tilt", self.max_tilt, unit="rad")
        if tilt >= math.pi / 2:
            raise ConfigError(f"PID max_tilt must be below pi/2 rad, got {self.max_tilt!r}")
        object.__setattr__(self, "max_tilt", tilt)
        if not isinstance(self.feedforward, bool | np.bool_):
            raise ConfigError(f"PID feedforward must be True or False, got "
                              f"{self.feedforward!r}")
        self.check_model("PID")

    @property
    def reference_order(self) -> int:
        """R'' (and psi's rate and acceleration) with feed-forward, R and R' without."""
        return 2 if self.feedforward else 1

    def gains(self) -> dict[str, float]:
        """The gains that the bandwidths give (see the module)."""
        wp, wa, wy = self.position_bandwidth, self.attitude_bandwidth, self.yaw_bandwidth
        return {"kp": 3 * wp**2, "ki": wp**3, "kd": 3 * wp, "kp_att": wa**2, "kd_att": 2 * wa,
                "kp_yaw": wy**2, "kd_yaw": 2 * wy}

    def pack(self, plant: QuadrotorParams, estimator_axes: tuple[bool, ...]) -> np.ndarray:
        """The 0-d parameter record."""
        rec = np.zeros((), dtype=PARAMS_DTYPE)
        for name, value in self.gains().items():
            rec[name] = value
        model = plant if self.model is None else self.model
        rec["mass"], rec["ixx"], rec["iyy"], rec["izz"], rec["gravity"] = (
            model.mass, model.ixx, model.iyy, model.izz, model.gravity)
        rec["max_tilt"] = self.max_tilt
        rec["feedforward"] = int(self.feedforward)
        return rec


    def initial_state(self, context: Context) -> np.ndarray:
        """Integrators start at zero."""
        return np.zeros(N_STATE)

    def check(self, context: Context) -> None:
        """Refuse what the PID cannot run with.

        An initial thrust (the PID has no dynamic extension to start with it), and an RK4 step
        at which a loop's poles (all at -omega) make RK4 unstable.
        """
        if context.initial_thrust is not None:
            raise ConfigError(f"initial thrust = {context.initial_thrust:g} N is the state of "
                              f"feedback linearization's dynamic extension; the PID has none "
                              f"(it commands the thrust directly); leave the initial thrust "
                              f"None")
        if context.sampled:
            return
        for name in ("position_bandwidth", "attitude_bandwidth", "yaw_bandwidth"):
            omega = getattr(self, name)
            if omega * context.dt >= RK4_REAL_STABILITY_LIMIT:
                raise ConfigError(
                    f"dt = {context.dt:g} s is too large for the PID {name} = {omega:g} "
                    f"rad/s: omega*dt = {omega * context.dt:.4g}, and RK4 is unstable on a "
                    f"loop with its poles at -omega beyond omega*dt = "
                    f"{RK4_REAL_STABILITY_LIMIT:.4f}; use dt < "
                    f"{RK4_REAL_STABILITY_LIMIT / omega:.4g} s")


PARAMS_DTYPE = np.dtype([
    ("kp", "f8"), ("ki", "f8"), ("kd", "f8"),        # position loop [1/s^2], [1/s^3], [1/s]
    ("kp_att", "f8"), ("kd_att", "f8"),              # attitude loop [1/s^2], [1/s]
    ("kp_yaw", "f8"), ("kd_yaw", "f8"),              # yaw loop [1/s^2], [1/s]
    ("mass", "f8"), ("ixx", "f8"), ("iyy", "f8"), ("izz", "f8"), ("gravity", "f8"),
    ("max_tilt", "f8"),                              # [rad]
    ("feedforward", "i8"),
])

WORK_DTYPE = np.dtype([("error", "f8", (3,))])


@jit_inline
def output(t: float, xc: np.ndarray, xm: np.ndarray, att: np.ndarray, oracle: np.ndarray,
           w_hat: np.ndarray, d_hat: np.ndarray, has: np.ndarray, ref: np.ndarray,
           v_dist: np.ndarray, p, work, cmd: np.ndarray, v: np.ndarray, aux: np.ndarray) -> int:
    """Position PID, thrust and attitude targets, attitude PD (same interface as ``dfl``)."""
    ff = p["feedforward"]
    err = work["error"]
    for j in range(3):
        e = ref[j, 0] - xm[2 * j]
        de = ref[j, 1] - xm[2 * j + 1]
        err[j] = e
        a = p["kp"] * e + p["ki"] * xc[j] + p["kd"] * de
        if ff:
            a += ref[j, 2]
        v[j] = a
    phi, theta, psi = xm[6], xm[8], xm[10]
    cmd[0], phi_raw, theta_raw = common.thrust_and_tilt(v[0], v[1], v[2], att, p["mass"],
                                                        p["gravity"])
    theta_des = _clip(theta_raw, p["max_tilt"])
    phi_des = _clip(phi_raw, p["max_tilt"])
    if theta_des != theta_raw or phi_des != phi_raw:
        # Conditional integration: no windup of x, y while the tilt limit holds.
        err[0] = 0.0
        err[1] = 0.0
    aux[0] = phi_des
    aux[1] = theta_des
    cmd[1] = p["ixx"] * (p["kp_att"] * (phi_des - phi) - p["kd_att"] * xm[7])
    cmd[2] = p["iyy"] * (p["kp_att"] * (theta_des - theta) - p["kd_att"] * xm[9])
    yaw_acc = p["kp_yaw"] * (ref[3, 0] - psi)
    if ff:
        yaw_acc += p["kd_yaw"] * (ref[3, 1] - xm[11]) + ref[3, 2]
    else:
        yaw_acc -= p["kd_yaw"] * xm[11]
    v[3] = yaw_acc
    cmd[3] = p["izz"] * yaw_acc
    return st.OK


@jit_inline
def derivative(xc: np.ndarray, p, work, dxc: np.ndarray) -> None:
    """Rates of the integrators: the position errors of the last :func:`output`."""
    err = work["error"]
    for j in range(3):
        dxc[j] = err[j]


@jit_inline
def advance(xc: np.ndarray, p, work, h: float) -> None:
    """Integrators one sample period ``h`` later (forward Euler)."""
    err = work["error"]
    for j in range(3):
        xc[j] += h * err[j]


# Interface functions this controller shares with others (the loop calls them by name).
init_work = common.init_nothing
applied = common.applied_as_commanded
chain = common.no_chain
