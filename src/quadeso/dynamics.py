"""Nonlinear 6-DOF quadrotor model and its dynamic feedback linearization (numerical core).

Everything here is a pure function of numbers and arrays, compiled by numba (see ``_jit``).

Notation: eta = (phi, theta, psi) are the Euler angles, r3 = (alpha, beta, gamma) of eq. (7) is
the thrust direction (third column of the rotation matrix R = Rz(psi) Ry(theta) Rx(phi)), and for
the translational output q in {x, y, z} with direction component a in {alpha, beta, gamma}

    q''   = (a zeta + T_q) / m - a_g [q = z]
    q'''  = (a' zeta + a xi + T_q') / m,                    a' = J_a . eta'
    q'''' = (a'' zeta + 2 a' xi + a u1_bar + T_q'') / m,    a'' = J_a . eta'' + eta'^T H_a eta'

with J_a, H_a the gradient and Hessian of a with respect to eta.  Since eta'' is affine in the
torques, q'''' = Delta_q . u_bar + b_q + T_q''/m: that is the decoupling matrix of eq. (11) and the
drift b of eq. (12).  Its determinant is zeta^2 cos(phi) / (m^3 Ix Iy Iz), so it is singular only
at zero thrust or at roll = +-pi/2 (the model (4)-(6) has no pitch singularity).

Every function that returns arrays comes in two forms.  ``name_into(..., out)`` writes into the
caller's buffers and takes the thrust direction (r3, J, H) of the state as computed once by
:func:`thrust_direction_into`; it allocates nothing, and it is what the closed loop's hot path
calls.  ``name(...)`` keeps the plain signature, allocates its results and calls ``name_into``,
so both forms run the very same arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso import status
from quadeso._jit import jit, jit_inline
from quadeso.params import GRAVITY, IXX, IYY, IZZ, MASS
from quadeso.states import N_AXES, N_STATES, N_TRANSLATIONAL, S

N_EULER = 3
"""Number of Euler angles (phi, theta, psi): the length of r3 and of each derivative axis."""
N_TRANSLATIONAL_DERIVATIVES = 4
"""Derivatives [q, q', q'', q'''] of a translational output that the state feedback uses."""


@jit_inline
def thrust_direction_into(phi: float, theta: float, psi: float, r3: np.ndarray, jac: np.ndarray,
                          hess: np.ndarray) -> None:
    """Write the thrust direction r3 of eq. (7), its Jacobian and Hessian in (phi, theta, psi).

    Parameters
    ----------
    phi, theta, psi : float
        Euler angles [rad].
    r3 : ndarray, shape (3,)
        Overwritten with (alpha, beta, gamma).
    jac : ndarray, shape (3, 3)
        Overwritten with ``jac[a, i] = d r3[a] / d eta_i``.
    hess : ndarray, shape (3, 3, 3)
        Overwritten with ``hess[a, i, j] = d^2 r3[a] / d eta_i d eta_j`` (symmetric in i, j).
    """
    thrust_direction_trig_into(math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta),
                               math.sin(psi), math.cos(psi), r3, jac, hess)


@jit_inline
def thrust_direction_trig_into(sf: float, cf: float, st: float, ct: float, sp: float,
                               cp: float, r3: np.ndarray, jac: np.ndarray,
                               hess: np.ndarray) -> None:
    """Same as :func:`thrust_direction_into`, from the sines and cosines of the angles.

    (sf, cf), (st, ct), (sp, cp) are sin and cos of phi, theta and psi.
    """
    alpha = cf * st * cp + sf * sp
    beta = cf * st * sp - sf * cp
    gamma = cf * ct
    r3[0] = alpha
    r3[1] = beta
    r3[2] = gamma
    # d/dphi: -r2 (minus the second column of R); d/dtheta: cos(phi) r1; d/dpsi: e3 x r3.
    jac[0, 0] = -sf * st * cp + cf * sp
    jac[1, 0] = -sf * st * sp - cf * cp
    jac[2, 0] = -sf * ct
    jac[0, 1] = cf * ct * cp
    jac[1, 1] = cf * ct * sp
    jac[2, 1] = -cf * st
    jac[0, 2] = -beta
    jac[1, 2] = alpha
    jac[2, 2] = 0.0
    # alpha
    hess[0, 0, 0] = -alpha
    hess[0, 1, 1] = -cf * st * cp
    hess[0, 2, 2] = -alpha
    hess[0, 0, 1] = -sf * ct * cp
    hess[0, 0, 2] = sf * st * sp + cf * cp
    hess[0, 1, 2] = -cf * ct * sp
    # beta
    hess[1, 0, 0] = -beta
    hess[1, 1, 1] = -cf * st * sp
    hess[1, 2, 2] = -beta
    hess[1, 0, 1] = -sf * ct * sp
    hess[1, 0, 2] = -sf * st * cp + cf * sp
    hess[1, 1, 2] = cf * ct * cp
    # gamma
    hess[2, 0, 0] = -gamma
    hess[2, 1, 1] = -gamma
    hess[2, 2, 2] = 0.0
    hess[2, 0, 1] = sf * st
    hess[2, 0, 2] = 0.0
    hess[2, 1, 2] = 0.0
    for a in range(N_EULER):
        hess[a, 1, 0] = hess[a, 0, 1]
        hess[a, 2, 0] = hess[a, 0, 2]
        hess[a, 2, 1] = hess[a, 1, 2]


@jit
def thrust_direction(phi: float, theta: float, psi: float) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray]:
    """Thrust direction r3 = (alpha, beta, gamma), its Jacobian and Hessian in (phi, theta, psi).

    Allocating form of :func:`thrust_direction_into`.

    Returns
    -------
    r3 : ndarray, shape (3,)
        eq. (7).
    jac : ndarray, shape (3, 3)
        ``jac[a, i] = d r3[a] / d eta_i``.
    hess : ndarray, shape (3, 3, 3)
        ``hess[a, i, j] = d^2 r3[a] / d eta_i d eta_j`` (symmetric in i, j).
    """
    r3 = np.empty(N_EULER)
    jac = np.empty((N_EULER, N_EULER))
    hess = np.empty((N_EULER, N_EULER, N_EULER))
    thrust_direction_into(phi, theta, psi, r3, jac, hess)
    return r3, jac, hess


@jit_inline
def euler_rates(x: np.ndarray) -> tuple[float, float, float]:
    """Euler-angle rates eta' = (phi', theta', psi') of the plant state ``x`` [rad/s]."""
    return x[S.DPHI], x[S.DTHETA], x[S.DPSI]


@jit_inline
def euler_drift(rates, p: np.ndarray) -> tuple[float, float, float]:
    """Gyroscopic part of eqs. (4)-(6): eta'' with zero torque [rad/s^2].

    Parameters
    ----------
    rates : sequence of 3 floats
        (phi', theta', psi') [rad/s], e.g. from :func:`euler_rates`.
    p : ndarray, shape (5,)
        Packed :class:`quadeso.params.QuadrotorParams`.

    Returns
    -------
    tuple of 3 floats
        (phi'', theta'', psi'') (a tuple, so that nothing is allocated).
    """
    ix, iy, iz = p[IXX], p[IYY], p[IZZ]
    return (rates[1] * rates[2] * (iy - iz) / ix,
            rates[0] * rates[2] * (iz - ix) / iy,
            rates[0] * rates[1] * (ix - iy) / iz)


@jit_inline
def plant_derivative_into(x: np.ndarray, u_bar: np.ndarray, force: np.ndarray,
                          torque: np.ndarray, p: np.ndarray, r3: np.ndarray,
                          dx: np.ndarray) -> None:
    """Write the right-hand side of the extended plant (8)-(9) into ``dx`` (shape (14,)).

    Same as :func:`plant_derivative`, with ``r3`` the thrust direction of ``x`` (from
    :func:`thrust_direction_into`).
    """
    m = p[MASS]
    acc = euler_drift(euler_rates(x), p)
    zeta = x[S.ZETA]
    dx[S.X] = x[S.VX]
    dx[S.VX] = (r3[0] * zeta + force[0]) / m
    dx[S.Y] = x[S.VY]
    dx[S.VY] = (r3[1] * zeta + force[1]) / m
    dx[S.Z] = x[S.VZ]
    dx[S.VZ] = -p[GRAVITY] + (r3[2] * zeta + force[2]) / m
    dx[S.ZETA] = x[S.XI]
    dx[S.XI] = u_bar[0]
    dx[S.PHI] = x[S.DPHI]
    dx[S.DPHI] = acc[0] + (u_bar[1] + torque[0]) / p[IXX]
    dx[S.THETA] = x[S.DTHETA]
    dx[S.DTHETA] = acc[1] + (u_bar[2] + torque[1]) / p[IYY]
    dx[S.PSI] = x[S.DPSI]
    dx[S.DPSI] = acc[2] + (u_bar[3] + torque[2]) / p[IZZ]


@jit
def plant_derivative(x: np.ndarray, u_bar: np.ndarray, force: np.ndarray, torque: np.ndarray,
                     p: np.ndarray) -> np.ndarray:
    """Right-hand side of the extended plant (8)-(9) with external forces and torques.

    Parameters
    ----------
    x : ndarray, shape (14,)
        Extended state, indexed by :class:`quadeso.states.S`.
    u_bar : ndarray, shape (4,)
        [d^2 zeta/dt^2 [N/s^2], tau_phi, tau_theta, tau_psi [N m]].
    force : ndarray, shape (3,)
        External force (T_x, T_y, T_z) [N] in the earth frame, eqs. (1)-(3).
    torque : ndarray, shape (3,)
        External torque about the body axes [N m] (zero in the paper).
    p : ndarray, shape (5,)
        Packed :class:`quadeso.params.QuadrotorParams`.

    Returns
    -------
    ndarray, shape (14,)
        dx/dt.
    """
    r3, _, _ = thrust_direction(x[S.PHI], x[S.THETA], x[S.PSI])
    dx = np.empty(N_STATES)
    plant_derivative_into(x, u_bar, force, torque, p, r3, dx)
    return dx


@jit_inline
def decoupling_into(x: np.ndarray, p: np.ndarray, r3: np.ndarray, jac: np.ndarray,
                    hess: np.ndarray, delta: np.ndarray, b: np.ndarray) -> None:
    """Write Delta(x) of eq. (11) into ``delta`` (4, 4) and b(x) of eq. (12) into ``b`` (4,).

    Same as :func:`decoupling`, with (r3, jac, hess) the thrust direction of ``x`` and its
    derivatives (from :func:`thrust_direction_into`).
    """
    m = p[MASS]
    inertia = (p[IXX], p[IYY], p[IZZ])
    rates = euler_rates(x)
    drift = euler_drift(rates, p)
    zeta, xi = x[S.ZETA], x[S.XI]
    for a in range(N_TRANSLATIONAL):
        delta[a, 0] = r3[a] / m
        a_dot = 0.0
        a_ddot = 0.0
        for i in range(N_EULER):
            delta[a, 1 + i] = zeta * jac[a, i] / (m * inertia[i])
            a_dot += jac[a, i] * rates[i]
            a_ddot += jac[a, i] * drift[i]
            for j in range(N_EULER):
                a_ddot += hess[a, i, j] * rates[i] * rates[j]
        b[a] = (zeta * a_ddot + 2.0 * a_dot * xi) / m
    # Yaw row: psi'' = tau_psi / Iz + gyroscopic drift.
    delta[3, 0] = 0.0
    delta[3, 1] = 0.0
    delta[3, 2] = 0.0
    delta[3, 3] = 1.0 / p[IZZ]
    b[3] = drift[2]


@jit
def decoupling(x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Decoupling matrix Delta(x) of eq. (11) and drift b(x) of eq. (12), undisturbed model.

    The outputs' highest derivatives satisfy [x'''', y'''', z'''', psi''] = Delta u_bar + b.
    """
    r3, jac, hess = thrust_direction(x[S.PHI], x[S.THETA], x[S.PSI])
    delta = np.empty((N_AXES, N_AXES))
    b = np.empty(N_AXES)
    decoupling_into(x, p, r3, jac, hess, delta, b)
    return delta, b


@jit
def decoupling_det(x: np.ndarray, p: np.ndarray) -> float:
    """Determinant of Delta(x): zeta^2 cos(phi) / (m^3 Ix Iy Iz)."""
    return (x[S.ZETA] ** 2 * math.cos(x[S.PHI])
            / (p[MASS] ** 3 * p[IXX] * p[IYY] * p[IZZ]))


@jit_inline
def linearizing_input_into(x: np.ndarray, v: np.ndarray, p: np.ndarray, r3: np.ndarray,
                           jac: np.ndarray, hess: np.ndarray, delta: np.ndarray, b: np.ndarray,
                           u: np.ndarray) -> None:
    """Write the inner loop (10), u_bar = Delta(x)^-1 (v - b(x)), into ``u`` (4,).

    Same as :func:`linearizing_input`, with (r3, jac, hess) the thrust direction of ``x`` and
    its derivatives; ``delta`` (4, 4) and ``b`` (4,) are overwritten with Delta(x) and b(x).
    """
    decoupling_into(x, p, r3, jac, hess, delta, b)
    u[3] = p[IZZ] * (v[3] - b[3])
    rhs = (v[0] - b[0] - delta[0, 3] * u[3],
           v[1] - b[1] - delta[1, 3] * u[3],
           v[2] - b[2] - delta[2, 3] * u[3])
    # Column k of the top-left 3x3 block is c_k * e_k with orthonormal e_k; u_k = e_k.rhs / c_k.
    for k in range(N_TRANSLATIONAL):
        norm2 = delta[0, k] ** 2 + delta[1, k] ** 2 + delta[2, k] ** 2
        u[k] = (delta[0, k] * rhs[0] + delta[1, k] * rhs[1] + delta[2, k] * rhs[2]) / norm2


@jit
def linearizing_input(x: np.ndarray, v: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Inner loop (10): u_bar = Delta(x)^-1 (v - b(x)).

    Uses the structure of Delta: its first three columns are r3/m, -zeta r2/(m Ix) and
    zeta cos(phi) r1/(m Iy), mutually orthogonal because r1, r2, r3 are the columns of a
    rotation matrix, so the solve is three dot products.  The caller must check
    :func:`singularity` first; here a singular Delta gives inf/nan.
    """
    r3, jac, hess = thrust_direction(x[S.PHI], x[S.THETA], x[S.PSI])
    delta = np.empty((N_AXES, N_AXES))
    b = np.empty(N_AXES)
    u = np.empty(N_AXES)
    linearizing_input_into(x, v, p, r3, jac, hess, delta, b, u)
    return u


# Reasons the inner loop cannot be evaluated (codes of quadeso.status).
STATUS_OK = status.OK
STATUS_SINGULAR_THRUST = status.SINGULAR_THRUST
STATUS_SINGULAR_ROLL = status.SINGULAR_ROLL

SINGULAR_THRUST_FRACTION = 1e-6
"""Delta is declared singular when |zeta| < this fraction of the model's hover thrust m g."""
SINGULAR_COS_ROLL = 1e-6
"""Delta is declared singular when |cos(phi)| < this value."""


@jit_inline
def singularity(x: np.ndarray, p: np.ndarray) -> int:
    """Return STATUS_OK, or the reason Delta(x) cannot be inverted safely."""
    if abs(x[S.ZETA]) < SINGULAR_THRUST_FRACTION * p[MASS] * p[GRAVITY]:
        return STATUS_SINGULAR_THRUST
    if abs(math.cos(x[S.PHI])) < SINGULAR_COS_ROLL:
        return STATUS_SINGULAR_ROLL
    return STATUS_OK


@jit_inline
def translational_derivatives_into(x: np.ndarray, force: np.ndarray, force_dot: np.ndarray,
                                   p: np.ndarray, r3: np.ndarray, jac: np.ndarray,
                                   w: np.ndarray) -> None:
    """Write [q, q', q'', q'''] for q = x, y, z into rows 0..2, columns 0..3 of ``w``.

    Same as :func:`translational_derivatives`, with (r3, jac) the thrust direction of ``x``
    and its Jacobian (from :func:`thrust_direction_into`); other entries of ``w`` are left as
    they are.
    """
    m = p[MASS]
    rates = euler_rates(x)
    zeta, xi = x[S.ZETA], x[S.XI]
    for a in range(N_TRANSLATIONAL):
        a_dot = jac[a, 0] * rates[0] + jac[a, 1] * rates[1] + jac[a, 2] * rates[2]
        w[a, 0] = x[2 * a]
        w[a, 1] = x[2 * a + 1]
        w[a, 2] = (r3[a] * zeta + force[a]) / m
        w[a, 3] = (a_dot * zeta + r3[a] * xi + force_dot[a]) / m
    w[2, 2] -= p[GRAVITY]


@jit
def translational_derivatives(x: np.ndarray, force: np.ndarray, force_dot: np.ndarray,
                              p: np.ndarray) -> np.ndarray:
    """[q, q', q'', q'''] for q = x, y, z (rows), given the force and its rate.

    With zero force this is the state of the linear model (26) as the undisturbed model computes
    it from the plant state; with the true force it is the true one.
    """
    r3, jac, _ = thrust_direction(x[S.PHI], x[S.THETA], x[S.PSI])
    w = np.empty((N_TRANSLATIONAL, N_TRANSLATIONAL_DERIVATIVES))
    translational_derivatives_into(x, force, force_dot, p, r3, jac, w)
    return w


@jit
def output_highest_derivatives_into(x: np.ndarray, dx: np.ndarray, force_ddot: np.ndarray,
                                    p: np.ndarray, r3: np.ndarray, jac: np.ndarray,
                                    hess: np.ndarray, out: np.ndarray) -> None:
    """Write the true [x'''', y'''', z'''', psi''] of the plant into ``out`` (4,).

    Same as :func:`output_highest_derivatives`, with (r3, jac, hess) the thrust direction of
    ``x`` and its derivatives (from :func:`thrust_direction_into`).
    """
    m = p[MASS]
    rates = euler_rates(x)
    acc = (dx[S.DPHI], dx[S.DTHETA], dx[S.DPSI])
    zeta, xi = x[S.ZETA], x[S.XI]
    for a in range(N_TRANSLATIONAL):
        a_dot = 0.0
        a_ddot = 0.0
        for i in range(N_EULER):
            a_dot += jac[a, i] * rates[i]
            a_ddot += jac[a, i] * acc[i]
            for j in range(N_EULER):
                a_ddot += hess[a, i, j] * rates[i] * rates[j]
        out[a] = (a_ddot * zeta + 2.0 * a_dot * xi + r3[a] * dx[S.XI] + force_ddot[a]) / m
    out[3] = dx[S.DPSI]


@jit
def output_highest_derivatives(x: np.ndarray, dx: np.ndarray, force_ddot: np.ndarray,
                               p: np.ndarray) -> np.ndarray:
    """True [x'''', y'''', z'''', psi''] of the plant, from its state and state derivative."""
    r3, jac, hess = thrust_direction(x[S.PHI], x[S.THETA], x[S.PSI])
    out = np.empty(N_AXES)
    output_highest_derivatives_into(x, dx, force_ddot, p, r3, jac, hess, out)
    return out
