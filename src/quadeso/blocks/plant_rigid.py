"""Plant block: the full Newton-Euler rigid body, in the state layout of the paper plant.

State, inputs, parameters, attitude record, outputs and translational dynamics are those of
:mod:`quadeso.blocks.plant` (imported from there, not repeated), so sensing and controllers
work unchanged: the state keeps the ZYX Euler angles eta = (phi, theta, psi) and their rates
eta' = (phi', theta', psi'); R = Rz(psi) Ry(theta) Rx(phi) maps body to earth axes.

What differs is the rotational part.  The paper's eqs. (4)-(6) take the Euler-angle
accelerations to be the body torques over the inertias plus a gyroscopic-like product of two
Euler rates.  That drops two things a rigid body has:

* the Euler-rate kinematics: the body angular velocity omega is not eta' but W(eta) eta', so
  torques about the body axes do not accelerate the Euler angles one by one (a yaw torque on a
  pitched body also changes roll, and so on), and W changes with the attitude (the term
  W' eta' below);
* the gyroscopic term omega x (J omega) of Euler's equations, which is a product of the body
  rates, not of the Euler rates.

Here the body rates are (ZYX)::

    omega = W(eta) eta',      W = [[1,     0,           -s_theta],
                                   [0,  c_phi,   s_phi c_theta],
                                   [0, -s_phi,   c_phi c_theta]]

i.e. p = phi' - psi' s_theta, q = theta' c_phi + psi' s_phi c_theta,
r = -theta' s_phi + psi' c_phi c_theta, and Euler's equations about the body axes, with
J = diag(ixx, iyy, izz), tau_u the torques of ``u`` and tau_ext the disturbance torque, are::

    J omega' = tau_u + tau_ext - omega x (J omega)
    p' = (iyy - izz) q r / ixx + tau_p / ixx
    q' = (izz - ixx) r p / iyy + tau_q / iyy
    r' = (ixx - iyy) p q / izz + tau_r / izz

Differentiating omega = W eta' gives omega' = W eta'' + W' eta', where W' = dW/dt along the
motion; by the chain rule (with s_, c_ for sin, cos)::

    W' eta' = [ -c_theta theta' psi',
                -s_phi phi' theta' + c_phi c_theta phi' psi' - s_phi s_theta theta' psi',
                -c_phi phi' theta' - s_phi c_theta phi' psi' - c_phi s_theta theta' psi' ]

so that, with a = omega' - W' eta' and det W = c_theta::

    eta'' = W^-1 a,     W^-1 = [[1, s_phi t_theta,     c_phi t_theta   ],
                                [0, c_phi,             -s_phi          ],
                                [0, s_phi / c_theta,   c_phi / c_theta ]]
    psi''   = (s_phi a_2 + c_phi a_3) / c_theta
    theta'' = c_phi a_2 - s_phi a_3
    phi''   = a_1 + s_theta psi''

W is singular at cos theta = 0 (theta = +-pi/2, "gimbal lock"): the Euler angles cannot
represent the attitude there and psi'' grows without bound near it.  :func:`derivative` divides
by c_theta as it stands (no clamping); :func:`divergence` stops a run with
:data:`quadeso.status.DIVERGED` when |cos theta| < :data:`GIMBAL_LOCK_COS`.

At hover with small angles and rates the two plants coincide to first order: W = I + O(eta),
W' eta' and both gyroscopic terms are products of small quantities, so both give
eta'' = J^-1 (tau_u + tau_ext) plus terms of second order in (eta, eta', tau); their
linearizations about hover are the same.  They coincide exactly when phi = theta = 0 and only
psi' is non-zero (then W = I, W' eta' = 0 and omega x J omega = 0), for any torque.  With large
torques at a tilted attitude they differ already at first order in the angles (the W^-1
factor: at phi = 0, phi'' gains t_theta tau_r / izz).

The derivative is a pure function of (t, x, u, force, torque, p); the integrator is elsewhere.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso._jit import jit_inline
from quadeso.blocks import plant as _paper
from quadeso.blocks.plant import (
    INPUT,
    N_ATTITUDE,
    N_STATE,
    OUTPUT_INDEX,
    PARAMS_DTYPE,
    STATE,
    X,
    attitude,
    initial_state,
    mass_at,
    outputs,
    pack,
    tilt,
    weight,
)
from quadeso.status import DIVERGED, OK

__all__ = [
    "GIMBAL_LOCK_COS",
    "INPUT",
    "KIND",
    "NAME",
    "N_ATTITUDE",
    "N_STATE",
    "OUTPUT_INDEX",
    "PARAMS_DTYPE",
    "STATE",
    "X",
    "attitude",
    "derivative",
    "divergence",
    "initial_state",
    "mass_at",
    "outputs",
    "pack",
    "tilt",
    "weight",
]

KIND = "plant"
NAME = "rigid-body"

GIMBAL_LOCK_COS = 1.0e-6
""":func:`divergence` reports DIVERGED when |cos theta| is below this (W(eta) singular)."""

@jit_inline
def derivative(t: float, x: np.ndarray, att: np.ndarray, u: np.ndarray, force: np.ndarray,
               torque: np.ndarray, p, dx: np.ndarray) -> None:
    """Write dx/dt of the Newton-Euler rigid body at time ``t`` into ``dx`` (12,).

    The translational part is that of :func:`quadeso.blocks.plant.derivative` (computed by it);
    the rotational
    part is eta'' = W^-1 (J^-1 (tau - omega x J omega) - W' eta') with omega = W eta' (see the
    module docstring).  No clamping: at cos theta = 0 the result is inf or NaN.

    Parameters
    ----------
    t : float
        Time [s] (the mass changes at a payload step).
    x : ndarray (12,)
        State, indexed by :class:`X`.
    att : ndarray (6,)
        Its attitude from :func:`attitude`.
    u : ndarray (4,)
        Applied thrust [N] and torques about the body axes [N m].
    force : ndarray (3,)
        External force [N], earth frame.
    torque : ndarray (3,)
        External torque [N m], body axes.
    p : record of PARAMS_DTYPE
    dx : ndarray (12,)
        Overwritten.
    """
    # Translational part, and phi' theta' psi': those of the paper plant, whose angular
    # accelerations are then overwritten.
    _paper.derivative(t, x, att, u, force, torque, p, dx)
    sf, cf, st, ct = att[0], att[1], att[2], att[3]
    # Rotational part.
    ix, iy, iz = p["ixx"], p["iyy"], p["izz"]
    rp, rt, rs = x[X.DPHI], x[X.DTHETA], x[X.DPSI]
    # Body rates omega = W eta'.
    wp = rp - st * rs
    wq = cf * rt + sf * ct * rs
    wr = -sf * rt + cf * ct * rs
    # Euler's equations: omega' = J^-1 (tau - omega x J omega).
    dwp = wq * wr * (iy - iz) / ix + (u[1] + torque[0]) / ix
    dwq = wr * wp * (iz - ix) / iy + (u[2] + torque[1]) / iy
    dwr = wp * wq * (ix - iy) / iz + (u[3] + torque[2]) / iz
    # a = omega' - W' eta'.
    a1 = dwp + ct * rt * rs
    a2 = dwq - (-sf * rp * rt + cf * ct * rp * rs - sf * st * rt * rs)
    a3 = dwr - (-cf * rp * rt - sf * ct * rp * rs - cf * st * rt * rs)
    # eta'' = W^-1 a.
    ddpsi = (sf * a2 + cf * a3) / ct
    dx[X.DPHI] = a1 + st * ddpsi
    dx[X.DTHETA] = cf * a2 - sf * a3
    dx[X.DPSI] = ddpsi


@jit_inline
def divergence(x: np.ndarray) -> int:
    """Status at a time step: that of the paper plant, or DIVERGED at gimbal lock, else OK.

    Besides the position and Euler-rate limits and the flip of
    :func:`quadeso.blocks.plant.divergence`,
    a run is declared diverged when |cos theta| < :data:`GIMBAL_LOCK_COS`: there W(eta) is
    singular and the Euler-angle kinematics of :func:`derivative` break down (gimbal lock).
    The status code is :data:`quadeso.status.DIVERGED`.
    """
    code = _paper.divergence(x)
    if code != OK:
        return code
    if abs(math.cos(x[X.THETA])) < GIMBAL_LOCK_COS:
        return DIVERGED
    return OK
