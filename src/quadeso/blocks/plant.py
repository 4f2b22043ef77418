"""Plant block: the paper's rigid body, eqs. (1)-(7), with thrust and torques as inputs.

State (12, earth frame F_e with z up; Euler angles of the body frame F_b)::

    x, x', y, y', z, z', phi, phi', theta, theta', psi, psi'

Input ``u`` (4): thrust zeta [N] along the body z axis, torques tau_phi, tau_theta, tau_psi
[N m].  Disturbance inputs: ``force`` (3) [N] in the earth frame and ``torque`` (3) [N m] about
the body axes.  As in the paper, eqs. (4)-(6) take the Euler-angle accelerations to be the body
angular accelerations (gyroscopic coupling through the Euler rates, no Euler-rate kinematics).

The derivative is a pure function of (x, u, force, torque, p); the integrator is elsewhere.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from quadeso._jit import jit_inline
from quadeso.params import QuadrotorParams
from quadeso.signal_names import SignalInfo
from quadeso.status import DIVERGED, FLIPPED, OK, POSITION_LIMIT, RATE_LIMIT

KIND = "plant"
NAME = "paper"


class X(IntEnum):
    """Index of each plant state."""

    X = 0  #: position x [m], earth frame
    VX = 1  #: velocity dx/dt [m/s]
    Y = 2  #: position y [m]
    VY = 3  #: velocity dy/dt [m/s]
    Z = 4  #: position z [m], up
    VZ = 5  #: velocity dz/dt [m/s]
    PHI = 6  #: roll phi [rad]
    DPHI = 7  #: roll rate [rad/s]
    THETA = 8  #: pitch theta [rad]
    DTHETA = 9  #: pitch rate [rad/s]
    PSI = 10  #: yaw psi [rad]
    DPSI = 11  #: yaw rate [rad/s]


STATE: tuple[SignalInfo, ...] = (
    SignalInfo("x", "m", "position x, earth frame"),
    SignalInfo("vx", "m/s", "velocity dx/dt"),
    SignalInfo("y", "m", "position y, earth frame"),
    SignalInfo("vy", "m/s", "velocity dy/dt"),
    SignalInfo("z", "m", "position z (up), earth frame"),
    SignalInfo("vz", "m/s", "velocity dz/dt"),
    SignalInfo("phi", "rad", "roll angle"),
    SignalInfo("dphi", "rad/s", "roll rate dphi/dt"),
    SignalInfo("theta", "rad", "pitch angle"),
    SignalInfo("dtheta", "rad/s", "pitch rate dtheta/dt"),
    SignalInfo("psi", "rad", "yaw angle"),
    SignalInfo("dpsi", "rad/s", "yaw rate dpsi/dt"),
)
N_STATE = len(STATE)

INPUT: tuple[SignalInfo, ...] = (
    SignalInfo("thrust", "N", "total thrust zeta along body z"),
    SignalInfo("tau_phi", "N m", "roll torque"),
    SignalInfo("tau_theta", "N m", "pitch torque"),
    SignalInfo("tau_psi", "N m", "yaw torque"),
)

OUTPUT_INDEX = (int(X.X), int(X.Y), int(X.Z), int(X.PSI))
"""State that is the controlled output of each axis x, y, z, psi."""

PARAMS_DTYPE = np.dtype([
    ("mass", "f8"),     # m [kg]
    ("ixx", "f8"),      # I_x [kg m^2]
    ("iyy", "f8"),      # I_y [kg m^2]
    ("izz", "f8"),      # I_z [kg m^2]
    ("gravity", "f8"),  # a_g [m/s^2]
    ("payload", "f8"),  # mass added at payload_time [kg] (0: none)
    ("payload_time", "f8"),  # [s]
])


def pack(params: QuadrotorParams, payload: float = 0.0, payload_time: float = 0.0) -> np.ndarray:
    """The 0-d parameter record of ``params``, with ``payload`` [kg] added at ``payload_time``."""
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    for name in ("mass", "ixx", "iyy", "izz", "gravity"):
        rec[name] = getattr(params, name)
    rec["payload"] = payload
    rec["payload_time"] = payload_time
    return rec


@jit_inline
def mass_at(t: float, p) -> float:
    """Mass of the plant at time ``t`` [kg]: m, plus the payload from its time on."""
    return p["mass"] + p["payload"] if t >= p["payload_time"] else p["mass"]


def initial_state(position: tuple[float, float, float], yaw: float) -> np.ndarray:
    """Plant state at rest at ``position`` [m] with heading ``yaw`` [rad]."""
    x0 = np.zeros(N_STATE)
    x0[X.X], x0[X.Y], x0[X.Z] = position
    x0[X.PSI] = yaw
    return x0


N_ATTITUDE = 6
"""Length of the attitude record: sin and cos of phi, theta, psi."""


@jit_inline
def attitude(x: np.ndarray, att: np.ndarray) -> None:
    """Write the attitude of ``x``: sin and cos of phi, theta and psi, into ``att`` (6,).

    The order is (sin phi, cos phi, sin theta, cos theta, sin psi, cos psi).  The loop
    computes it once per evaluation; :func:`derivative` and an ideal sensor read it.
    """
    att[0] = math.sin(x[X.PHI])
    att[1] = math.cos(x[X.PHI])
    att[2] = math.sin(x[X.THETA])
    att[3] = math.cos(x[X.THETA])
    att[4] = math.sin(x[X.PSI])
    att[5] = math.cos(x[X.PSI])


@jit_inline
def tilt(att: np.ndarray) -> float:
    """Tilt of the attitude record ``att`` [rad]: the angle between body z and earth z.

    With ZYX Euler angles the body z axis has earth-z component cos phi cos theta.
    """
    return math.acos(max(-1.0, min(1.0, att[1] * att[3])))


@jit_inline
def weight(t: float, p) -> float:
    """Weight of the plant at time ``t`` [N]: the thrust that holds a hover."""
    return mass_at(t, p) * p["gravity"]


@jit_inline
def derivative(t: float, x: np.ndarray, att: np.ndarray, u: np.ndarray, force: np.ndarray,
               torque: np.ndarray, p, dx: np.ndarray) -> None:
    """Write dx/dt of eqs. (1)-(6) at time ``t`` into ``dx`` (12,).

    Parameters
    ----------
    t : float
        Time [s] (the mass changes at a payload step).
    x : ndarray (12,)
        State, indexed by :class:`X`.
    att : ndarray (6,)
        Its attitude from :func:`attitude`.
    u : ndarray (4,)
        Applied thrust [N] and torques [N m].
    force : ndarray (3,)
        External force [N], earth frame.
    torque : ndarray (3,)
        External torque [N m], body axes.
    p : record of PARAMS_DTYPE
    dx : ndarray (12,)
        Overwritten.
    """
    sf, cf, st, ct, sp, cp = att[0], att[1], att[2], att[3], att[4], att[5]
    alpha = cf * st * cp + sf * sp
    beta = cf * st * sp - sf * cp
    gamma = cf * ct
    m = mass_at(t, p)
    ix, iy, iz = p["ixx"], p["iyy"], p["izz"]
    rp, rt, rs = x[X.DPHI], x[X.DTHETA], x[X.DPSI]
    zeta = u[0]
    dx[X.X] = x[X.VX]
    dx[X.VX] = (alpha * zeta + force[0]) / m
    dx[X.Y] = x[X.VY]
    dx[X.VY] = (beta * zeta + force[1]) / m
    dx[X.Z] = x[X.VZ]
    dx[X.VZ] = -p["gravity"] + (gamma * zeta + force[2]) / m
    dx[X.PHI] = rp
    dx[X.DPHI] = rt * rs * (iy - iz) / ix + (u[1] + torque[0]) / ix
    dx[X.THETA] = rt
    dx[X.DTHETA] = rp * rs * (iz - ix) / iy + (u[2] + torque[1]) / iy
    dx[X.PSI] = rs
    dx[X.DPSI] = rp * rt * (ix - iy) / iz + (u[3] + torque[2]) / iz


@jit_inline
def outputs(x: np.ndarray, y: np.ndarray) -> None:
    """Write the controlled outputs [x, y, z, psi] of state ``x`` into ``y`` (4,)."""
    y[0] = x[X.X]
    y[1] = x[X.Y]
    y[2] = x[X.Z]
    y[3] = x[X.PSI]


@jit_inline
def divergence(x: np.ndarray) -> int:
    """Status of the plant state ``x`` at a time step: OK, DIVERGED or FLIPPED.

    DIVERGED when a position or an attitude rate is beyond its limit; FLIPPED when roll or
    pitch is beyond +-90 degrees (cos < 0): the loop starts level, so it has turned over.
    """
    for i in (X.X, X.Y, X.Z):
        if abs(x[i]) > POSITION_LIMIT:
            return DIVERGED
    for i in (X.DPHI, X.DTHETA, X.DPSI):
        if abs(x[i]) > RATE_LIMIT:
            return DIVERGED
    if math.cos(x[X.PHI]) < 0.0 or math.cos(x[X.THETA]) < 0.0:
        return FLIPPED
    return OK
