"""Control block: cascaded linear ADRC (Han 2009; Gao 2003's bandwidth parameterization).

Each of the six loops, the position axes x, y, z and the attitude angles phi, theta, psi, is
taken as a second-order plant with one input, y'' = b0 u + f, where f lumps everything the
model leaves out (external forces and torques, gyroscopic coupling, model error).  Each has
its own third-order linear extended state observer (ESO) with the states
(y_hat, y_hat', f_hat)::

    e       = y - y_hat
    y_hat'  = y_hat' + 3 w_o e              (observer gains 3 w_o, 3 w_o^2, w_o^3: the
    y_hat'' = f_hat + b0 u + 3 w_o^2 e       error dynamics have all three poles at -w_o)
    f_hat'  = w_o^3 e

and the control law (a PD on the estimates with the disturbance estimate cancelled)::

    u = (k_p (r - y_hat) + k_d (r' - y_hat') + r'' - f_hat) / b0,   k_p = w_c^2, k_d = 2 w_c,

which with f_hat = f leaves e_r'' + 2 w_c e_r' + w_c^2 e_r = 0: by the separation of observer
and feedback the linear loop of one axis has the characteristic polynomial
(s + w_c)^2 (s + w_o)^3.

Outer (position) loop, axis j in x, y, z: u_j is the earth-frame force [N] beyond the model's
weight, b0 = 1/m (m: the model's mass), f_j [m/s^2] the external force per unit mass (and
model error).  The law gives the desired accelerations a_j = b0 u_j, which the thrust and the
attitude targets realize as in :mod:`quadeso.blocks.control.pid`: tilt-compensated thrust
T = m (a_z + g) / (cos phi cos theta), and roll and pitch targets that point the body z axis
along a + g e3 at the measured heading, each limited to +-``max_tilt``.

Inner (attitude) loop, angle i in phi, theta, psi: u_i is the torque [N m], b0 = 1/I_i (the
paper plant's Euler-angle accelerations are the torques over the inertia, plus the gyroscopic
terms, which f lumps; see :mod:`quadeso.blocks.plant`).  The roll and pitch references are the
outer loop's targets with zero rate and acceleration; yaw follows the reference's psi, psi'
and psi''.

ESO input.  Each observer is driven by b0 u of the command after the actuators' limits
(:func:`applied`): the position observers by the acceleration that the limited thrust gives
along the measured thrust direction, (R e3) T_lim / m - g e3, the attitude observers by the
limited torques over the inertia; an input the actuators cut off is then not mistaken for a
disturbance, and f_hat does not wind up while the thrust or a torque is at its limit.  That
input passes through a first-order model of the motors' lag, u_m' = (b0 u - u_m) /
``actuator_lag``, before it enters the observers (u_m = b0 u at once when the lag is 0).  The
model matters: with an unmodelled first-order lag tau in the plant's input, the observer takes
the lag's effect b0 (u_applied - u) for a disturbance and cancels it, and the linear attitude
loop (w_c = 20, w_o = 100 rad/s) with tau = 30 ms is unstable (poles at 3.7 +- 37 j rad/s);
with the lag modelled, its slowest damping is 0.32, and 0.28 when the plant has no lag at all
(the model's lag then is the mismatch).  A test computes these.

Defaults, and the rule of each:

* ``position_bandwidth`` w_c = 3 rad/s: the paper's outer loop speed (its state feedback puts
  all poles at -3, (s + 3)^4);
* ``attitude_bandwidth`` = 20 rad/s: the separation rule of SE(3), the attitude loop several
  times faster than the position loop;
* ``position_observer_bandwidth`` and ``attitude_observer_bandwidth``: 5 times the loop's w_c
  (15 and 100 rad/s), the usual rule of the bandwidth parameterization (observer 3 to 10
  times faster than the feedback);
* b0 from the model's mass and inertia (the plant's when ``model`` is None);
* ``max_tilt`` = 1.2 rad, as the PID and SE(3) (the paper's disturbance needs 50-70 degrees
  of tilt to be balanced);
* ``actuator_lag`` = 0.03 s: the motor time constant of quadeso's reference rotors
  (:func:`quadeso.actuators.reference_rotors`, the realistic conditions' actuators).

Execution: continuous, the observers and the lag model are integrated with the plant by RK4
(``derivative``); sampled at period h, ``advance`` steps the observers by forward Euler with
the measurement and the lag model's output of the sample, as flight code does (stable for
w_o h < 2, refused otherwise), and the lag model exactly with b0 u held,
u_m += (1 - exp(-h / lag)) (b0 u - u_m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso import status as st
from quadeso._jit import jit_inline
from quadeso.actuators import reference_rotors
from quadeso.blocks.control import common
from quadeso.blocks.control.base import ControllerParams
from quadeso.blocks.control.common import clip as _clip
from quadeso.blocks.estimation import RK4_REAL_STABILITY_LIMIT
from quadeso.design import rk4_amplification
from quadeso.errors import ConfigError
from quadeso.params import QuadrotorParams
from quadeso.signal_names import SignalInfo
from quadeso.tunable import Tunable
from quadeso.validation import check_nonnegative, check_positive

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

KIND = "control"
NAME = "adrc"

LOOPS = ("x", "y", "z", "phi", "theta", "psi")
"""The six loops, in the order of the state and of the packed gains."""
N_LOOPS = len(LOOPS)
_LOOP_UNITS = (("m", "m/s", "m/s^2"),) * 3 + (("rad", "rad/s", "rad/s^2"),) * 3

STATE: tuple[SignalInfo, ...] = tuple(
    info for name, (u0, u1, u2) in zip(LOOPS, _LOOP_UNITS, strict=True) for info in (
        SignalInfo(f"{name}_hat", u0, f"ESO estimate of {name}"),
        SignalInfo(f"{name}_rate_hat", u1, f"ESO estimate of the rate of {name}"),
        SignalInfo(f"f_{name}_hat", u2, f"ESO estimate of the lumped disturbance f of {name}"),
    )) + tuple(
    SignalInfo(f"u_{name}_model", units[2], f"b0 u of {name} through the actuator lag model, "
               f"the observer's input (unused when the lag is 0)")
    for name, units in zip(LOOPS, _LOOP_UNITS, strict=True))
N_STATE = 4 * N_LOOPS
OM = 3 * N_LOOPS
"""Offset of the lag model's states u_m in the state."""

AUX: tuple[SignalInfo, ...] = (
    SignalInfo("phi_des", "rad", "roll target of the attitude loop"),
    SignalInfo("theta_des", "rad", "pitch target of the attitude loop"),
)
N_AUX = len(AUX)

V_UNITS = ("m/s^2", "m/s^2", "m/s^2", "rad/s^2")
"""Unit of v: the outer loop's desired accelerations b0 u, and the yaw loop's."""

OBSERVER_FACTOR = 5.0
"""Default observer bandwidth over the loop's feedback bandwidth."""
EULER_STABILITY_LIMIT = 2.0
"""Forward Euler on an ESO's error dynamics (all poles at -w_o) is stable for w_o h < 2."""
MAX_BANDWIDTH = 1e100
"""Largest bandwidth [rad/s] whose gains (up to w^3) are finite numbers."""

DEFAULT_POSITION_BANDWIDTH = 3.0
DEFAULT_ATTITUDE_BANDWIDTH = 20.0
DEFAULT_ACTUATOR_LAG = reference_rotors().time_constant
"""0.03 s: the motor time constant of the reference rotors."""


@dataclass(frozen=True, slots=True)
class LinearADRC(ControllerParams):
    """Parameters of the cascaded linear ADRC (see the module for the law and the defaults).

    Attributes
    ----------
    position_bandwidth : float
        w_c of the x, y and z loops [rad/s]: k_p = w_c^2, k_d = 2 w_c (default 3, the
        paper's outer loop speed).
    position_observer_bandwidth : float
        w_o of the x, y and z observers [rad/s] (default 15: 5 w_c).
    attitude_bandwidth : float
        w_c of the roll, pitch and yaw loops [rad/s] (default 20, as the PID and SE(3)).
    attitude_observer_bandwidth : float
        w_o of the roll, pitch and yaw observers [rad/s] (default 100: 5 w_c).
    max_tilt : float
        Limit of the roll and pitch targets [rad], in (0, pi/2) (default 1.2).
    actuator_lag : float
        Time constant [s] of the first-order model of the actuators' lag that the observers'
        input passes through, >= 0 (default 0.03, the reference rotors'; 0: no model).
    model : QuadrotorParams or None
        Mass, inertia and gravity that give b0 = 1/m and 1/I and the weight; None means the
        plant's.
    """

    MODULE: ClassVar[str] = __name__
    LABEL: ClassVar[str] = "ADRC"
    TUNABLE: ClassVar[tuple[Tunable, ...]] = (
        Tunable("position_bandwidth", 0.3, 12.0, "rad/s", description="x, y, z loops"),
        Tunable("position_observer_bandwidth", 1.0, 120.0, "rad/s",
                description="x, y, z observers"),
        Tunable("attitude_bandwidth", 4.0, 80.0, "rad/s", description="attitude loops"),
        Tunable("attitude_observer_bandwidth", 10.0, 400.0, "rad/s",
                description="attitude observers"))

    position_bandwidth: float = DEFAULT_POSITION_BANDWIDTH
    position_observer_bandwidth: float = OBSERVER_FACTOR * DEFAULT_POSITION_BANDWIDTH
    attitude_bandwidth: float = DEFAULT_ATTITUDE_BANDWIDTH
    attitude_observer_bandwidth: float = OBSERVER_FACTOR * DEFAULT_ATTITUDE_BANDWIDTH
    max_tilt: float = 1.2
    actuator_lag: float = DEFAULT_ACTUATOR_LAG
    model: QuadrotorParams | None = None

    def __post_init__(self) -> None:
        for name in ("position_bandwidth", "position_observer_bandwidth", "attitude_bandwidth",
                     "attitude_observer_bandwidth"):
            omega = check_positive(f"ADRC {name}", getattr(self, name), unit="rad/s")
            if omega > MAX_BANDWIDTH:
                raise ConfigError(f"ADRC {name} = {omega:g} rad/s is too large: its gains (up "
                                  f"to omega^3) overflow; use at most {MAX_BANDWIDTH:g} rad/s")
            object.__setattr__(self, name, omega)
        tilt = check_positive("ADRC max_tilt", self.max_tilt, unit="rad")
        if tilt >= math.pi / 2:
            raise ConfigError(f"ADRC max_tilt must be below pi/2 rad, got {self.max_tilt!r}")
        object.__setattr__(self, "max_tilt", tilt)
        object.__setattr__(self, "actuator_lag", check_nonnegative(
            "ADRC actuator_lag", self.actuator_lag, unit="s"))
        self.check_model("ADRC")

    @property
    def reference_order(self) -> int:
        """r, r' and r'' of every axis."""
        return 2

    def bandwidths(self) -> tuple[tuple[float, float], ...]:
        """(w_c, w_o) [rad/s] of each loop of :data:`LOOPS`."""
        pos = (self.position_bandwidth, self.position_observer_bandwidth)
        att = (self.attitude_bandwidth, self.attitude_observer_bandwidth)
        return (pos,) * 3 + (att,) * 3

    def pack(self, plant: QuadrotorParams, estimator_axes: tuple[bool, ...]) -> np.ndarray:
        """The 0-d parameter record."""
        rec = np.zeros((), dtype=PARAMS_DTYPE)
        for i, (wc, wo) in enumerate(self.bandwidths()):
            rec["kp"][i] = wc * wc
            rec["kd"][i] = 2.0 * wc
            rec["l"][i] = (3.0 * wo, 3.0 * wo * wo, wo**3)
        model = plant if self.model is None else self.model
        rec["mass"], rec["ixx"], rec["iyy"], rec["izz"], rec["gravity"] = (
            model.mass, model.ixx, model.iyy, model.izz, model.gravity)
        rec["max_tilt"] = self.max_tilt
        rec["lag"] = self.actuator_lag
        return rec


    def initial_state(self, context: Context) -> np.ndarray:
        """The state at t = 0: level and at rest at the initial position and yaw.

        Each y_hat at the initial position and yaw; rates, f_hat and the lag model (b0 u at
        hover: zero) zero.
        """
        x0 = np.zeros(N_STATE)
        for j, value in enumerate(context.initial_position):
            x0[3 * j] = value
        x0[3 * 5] = context.initial_yaw
        return x0

    def linear_poles(self) -> np.ndarray:
        """Poles of the six linear loops, (s + w_c)^2 (s + w_o)^3 each [rad/s]."""
        return np.array([p for wc, wo in self.bandwidths() for p in (-wc,) * 2 + (-wo,) * 3])

    def check(self, context: Context) -> None:
        """Refuse an initial thrust and steps at which the loops' discretization is unstable.

        Continuous: an RK4 step at which a pole of :meth:`linear_poles` or the lag model's
        -1/lag is unstable.  Sampled: a control period h with w_o h >= 2, where the
        forward-Euler observer is unstable (the lag model's exact step is always stable).
        """
        if context.initial_thrust is not None:
            raise ConfigError(f"initial thrust = {context.initial_thrust:g} N is the state of "
                              f"feedback linearization's dynamic extension; the ADRC has none "
                              f"(it commands the thrust directly); leave the initial thrust "
                              f"None")
        h = context.sample_period
        if h is None:
            poles = self.linear_poles()
            if np.max(rk4_amplification(poles * context.dt)) >= 1.0:
                raise ConfigError(f"dt = {context.dt:g} s is too large for the ADRC loop "
                                  f"poles {sorted(set(poles.tolist()))} rad/s: RK4 is "
                                  f"unstable on them")
            lag = self.actuator_lag
            if lag > 0.0 and rk4_amplification(np.array([-context.dt / lag]))[0] >= 1.0:
                raise ConfigError(f"dt = {context.dt:g} s is too large for the ADRC "
                                  f"actuator_lag = {lag:g} s: RK4 is unstable on its pole "
                                  f"-1/lag beyond dt = {RK4_REAL_STABILITY_LIMIT:.4f} lag; "
                                  f"use dt < {RK4_REAL_STABILITY_LIMIT * lag:.4g} s")
            return
        for name in ("position_observer_bandwidth", "attitude_observer_bandwidth"):
            omega = getattr(self, name)
            if omega * h >= EULER_STABILITY_LIMIT:
                raise ConfigError(
                    f"control period {h:g} s is too long for the forward-Euler ADRC observer "
                    f"with {name} = {omega:g} rad/s: w_o*h = {omega * h:.4g}, and Euler is "
                    f"unstable on the observer's error dynamics from w_o*h = "
                    f"{EULER_STABILITY_LIMIT:g}; use a control rate above "
                    f"{omega / EULER_STABILITY_LIMIT:.4g} Hz or a smaller {name}")


PARAMS_DTYPE = np.dtype([
    ("kp", "f8", (N_LOOPS,)),        # w_c^2 [1/s^2]
    ("kd", "f8", (N_LOOPS,)),        # 2 w_c [1/s]
    ("l", "f8", (N_LOOPS, 3)),       # ESO gains 3 w_o [1/s], 3 w_o^2 [1/s^2], w_o^3 [1/s^3]
    ("mass", "f8"), ("ixx", "f8"), ("iyy", "f8"), ("izz", "f8"), ("gravity", "f8"),
    ("max_tilt", "f8"),              # [rad]
    ("lag", "f8"),                   # actuator lag model [s]
])

WORK_DTYPE = np.dtype([
    ("y", "f8", (N_LOOPS,)),         # measured outputs of the last output()
    ("r3", "f8", (3,)),              # measured thrust direction R e3
    ("b0u", "f8", (N_LOOPS,)),       # b0 times the applied input, from applied()
    ("deriv", "f8", (N_STATE,)),     # scratch of advance()
])


@jit_inline
def _law(xc: np.ndarray, i: int, r: float, dr: float, ddr: float, p) -> float:
    """b0 u of loop ``i``: k_p (r - y_hat) + k_d (r' - y_hat') + r'' - f_hat."""
    b = 3 * i
    return p["kp"][i] * (r - xc[b]) + p["kd"][i] * (dr - xc[b + 1]) + ddr - xc[b + 2]


@jit_inline
def output(t: float, xc: np.ndarray, xm: np.ndarray, att: np.ndarray, oracle: np.ndarray,
           w_hat: np.ndarray, d_hat: np.ndarray, has: np.ndarray, ref: np.ndarray,
           v_dist: np.ndarray, p, work, cmd: np.ndarray, v: np.ndarray, aux: np.ndarray) -> int:
    """Position ADRC, thrust and attitude targets, attitude ADRC (same interface as ``dfl``).

    Parameters
    ----------
    xc : ndarray (18,)
        The six observers' (y_hat, y_hat', f_hat), in the order of :data:`LOOPS`.
    xm : ndarray (12,)
        Measured plant state; only the positions and angles are read.
    att : ndarray (6,)
        sin and cos of the measured phi, theta, psi.
    ref : ndarray (4, 5)
        R_j^(k), k = 0, 1, 2 read.
    cmd : ndarray (4,)
        Overwritten: thrust [N] and torques [N m].
    v : ndarray (4,)
        Overwritten: desired accelerations of x, y, z [m/s^2] and of psi [rad/s^2].
    aux : ndarray (2,)
        Overwritten: roll and pitch targets [rad].
    """
    y = work["y"]
    for j in range(3):
        y[j] = xm[2 * j]
    y[3], y[4], y[5] = xm[6], xm[8], xm[10]
    sf, cf, st_, ct, sp, cp = att[0], att[1], att[2], att[3], att[4], att[5]
    r3 = work["r3"]
    r3[0] = cf * st_ * cp + sf * sp
    r3[1] = cf * st_ * sp - sf * cp
    r3[2] = cf * ct
    for j in range(3):
        v[j] = _law(xc, j, ref[j, 0], ref[j, 1], ref[j, 2], p)
    cmd[0], phi_raw, theta_raw = common.thrust_and_tilt(v[0], v[1], v[2], att, p["mass"],
                                                        p["gravity"])
    theta_des = _clip(theta_raw, p["max_tilt"])
    phi_des = _clip(phi_raw, p["max_tilt"])
    aux[0] = phi_des
    aux[1] = theta_des
    cmd[1] = p["ixx"] * _law(xc, 3, phi_des, 0.0, 0.0, p)
    cmd[2] = p["iyy"] * _law(xc, 4, theta_des, 0.0, 0.0, p)
    v[3] = _law(xc, 5, ref[3, 0], ref[3, 1], ref[3, 2], p)
    cmd[3] = p["izz"] * v[3]
    return st.OK


@jit_inline
def applied(xc: np.ndarray, cmd: np.ndarray, u_lim: np.ndarray, v: np.ndarray, p, work,
            v_app: np.ndarray) -> None:
    """Keep b0 u of the limited command for the observers; v_app = v (no estimator reads it).

    Position: the acceleration (R e3) T_lim / m - g e3 of the limited thrust along the
    measured thrust direction; attitude: the limited torques over the inertia.
    """
    b0u = work["b0u"]
    r3 = work["r3"]
    m = p["mass"]
    for j in range(3):
        b0u[j] = r3[j] * u_lim[0] / m
    b0u[2] -= p["gravity"]
    b0u[3] = u_lim[1] / p["ixx"]
    b0u[4] = u_lim[2] / p["iyy"]
    b0u[5] = u_lim[3] / p["izz"]
    for j in range(4):
        v_app[j] = v[j]


@jit_inline
def derivative(xc: np.ndarray, p, work, dxc: np.ndarray) -> None:
    """Write the six ESOs' rates into ``dxc`` (18,).

    The outputs are those of the last :func:`output`, the inputs those of the last
    :func:`applied`.
    """
    y = work["y"]
    b0u = work["b0u"]
    gain = p["l"]
    lag = p["lag"]
    for i in range(N_LOOPS):
        b = 3 * i
        e = y[i] - xc[b]
        u = xc[OM + i] if lag > 0.0 else b0u[i]
        dxc[b] = xc[b + 1] + gain[i, 0] * e
        dxc[b + 1] = xc[b + 2] + u + gain[i, 1] * e
        dxc[b + 2] = gain[i, 2] * e
        dxc[OM + i] = (b0u[i] - xc[OM + i]) / lag if lag > 0.0 else 0.0


@jit_inline
def advance(xc: np.ndarray, p, work, h: float) -> None:
    """The state one sample period ``h`` later.

    Observers by forward Euler (y and u_m of the sample), the lag model exactly with b0 u
    held.
    """
    deriv = work["deriv"]
    derivative(xc, p, work, deriv)
    for i in range(OM):
        xc[i] += h * deriv[i]
    lag = p["lag"]
    if lag > 0.0:
        step = 1.0 - math.exp(-h / lag)
        b0u = work["b0u"]
        for i in range(N_LOOPS):
            xc[OM + i] += step * (b0u[i] - xc[OM + i])


# Interface functions this controller shares with others (the loop calls them by name).
init_work = common.init_nothing
chain = common.no_chain
