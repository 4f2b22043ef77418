"""The model and its feedback linearization against eq. (11) and numerical Lie derivatives."""

import math

import numpy as np
import pytest

from conftest import random_state
from quadeso import dynamics as dyn
from quadeso.params import PAPER_QUADROTOR
from quadeso.states import S

P = PAPER_QUADROTOR.to_array()
M, IX, IY, IZ = (PAPER_QUADROTOR.mass, PAPER_QUADROTOR.ixx, PAPER_QUADROTOR.iyy,
                 PAPER_QUADROTOR.izz)


def paper_delta(x):
    """Eq. (11) typed in from the paper, with Gamma and Lambda as defined below it."""
    f, t, p, z = x[S.PHI], x[S.THETA], x[S.PSI], x[S.ZETA]
    sf, cf, st, ct, sp, cp = (math.sin(f), math.cos(f), math.sin(t), math.cos(t), math.sin(p),
                              math.cos(p))
    alpha = cf * st * cp + sf * sp
    beta = cf * st * sp - sf * cp
    gamma = cf * ct
    big_gamma = cf * sp - sf * st * cp
    big_lambda = cf * cp + sf * st * sp
    return np.array([
        [alpha / M, z * big_gamma / (M * IX), z * gamma * cp / (M * IY), -z * beta / (M * IZ)],
        [beta / M, -z * big_lambda / (M * IX), z * gamma * sp / (M * IY), z * alpha / (M * IZ)],
        [gamma / M, -z * sf * ct / (M * IX), -z * cf * st / (M * IY), 0.0],
        [0.0, 0.0, 0.0, 1.0 / IZ],
    ])


def test_decoupling_matrix_equals_eq_11(rng):
    for _ in range(20):
        x = random_state(rng)
        delta, _ = dyn.decoupling(x, P)
        np.testing.assert_allclose(delta, paper_delta(x), rtol=1e-13, atol=1e-13)


def third_derivatives(x):
    """[x''', y''', z''', psi'] of the undisturbed model as a function of the state."""
    w = dyn.translational_derivatives(x, np.zeros(3), np.zeros(3), P)
    return np.array([w[0, 3], w[1, 3], w[2, 3], x[S.DPSI]])


def test_delta_and_b_are_the_lie_derivatives(rng):
    """[q'''', psi''] = grad(h^(r-1)) . (f + g u) taken numerically equals Delta u + b."""
    h = 1e-6
    for _ in range(10):
        x = random_state(rng)
        u = rng.normal(size=4) * np.array([5.0, 0.01, 0.01, 0.01])
        xdot = dyn.plant_derivative(x, u, np.zeros(3), np.zeros(3), P)
        grad = np.zeros((4, 14))
        for i in range(14):
            e = np.zeros(14)
            e[i] = h
            grad[:, i] = (third_derivatives(x + e) - third_derivatives(x - e)) / (2 * h)
        numeric = grad @ xdot
        delta, b = dyn.decoupling(x, P)
        np.testing.assert_allclose(delta @ u + b, numeric, rtol=1e-6, atol=1e-6)


def test_lower_derivatives_are_lie_derivatives(rng):
    """q'' and q''' of translational_derivatives are d/dt of q' and q'' along the model."""
    h = 1e-6
    x = random_state(rng)
    xdot = dyn.plant_derivative(x, np.zeros(4), np.zeros(3), np.zeros(3), P)
    w = dyn.translational_derivatives(x, np.zeros(3), np.zeros(3), P)
    for k in (1, 2):
        grad = np.zeros((3, 14))
        for i in range(14):
            e = np.zeros(14)
            e[i] = h
            wp = dyn.translational_derivatives(x + e, np.zeros(3), np.zeros(3), P)
            wm = dyn.translational_derivatives(x - e, np.zeros(3), np.zeros(3), P)
            grad[:, i] = (wp[:, k] - wm[:, k]) / (2 * h)
        np.testing.assert_allclose(grad @ xdot, w[:, k + 1], rtol=1e-6, atol=1e-7)


def test_thrust_direction_hessian_matches_finite_differences(rng):
    h = 1e-5
    eta = rng.uniform(-1, 1, size=3)
    _, _, hess = dyn.thrust_direction(*eta)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        _, jp, _ = dyn.thrust_direction(*(eta + e))
        _, jm, _ = dyn.thrust_direction(*(eta - e))
        np.testing.assert_allclose((jp - jm) / (2 * h), hess[:, :, i], atol=1e-8)


def test_determinant_formula(rng):
    for _ in range(10):
        x = random_state(rng)
        delta, _ = dyn.decoupling(x, P)
        assert np.linalg.det(delta) == pytest.approx(dyn.decoupling_det(x, P), rel=1e-10)


def test_linearizing_input_solves_the_system(rng):
    for _ in range(20):
        x = random_state(rng)
        v = rng.normal(size=4) * 10
        delta, b = dyn.decoupling(x, P)
        np.testing.assert_allclose(dyn.linearizing_input(x, v, P), np.linalg.solve(delta, v - b),
                                   rtol=1e-10, atol=1e-10)


def test_singularity_detection():
    x = np.zeros(14)
    assert dyn.singularity(x, P) == dyn.STATUS_SINGULAR_THRUST
    x[S.ZETA] = M * 9.81
    assert dyn.singularity(x, P) == dyn.STATUS_OK
    x[S.PHI] = math.pi / 2
    assert dyn.singularity(x, P) == dyn.STATUS_SINGULAR_ROLL
    x[S.PHI] = 0.0
    x[S.THETA] = math.pi / 2 - 1e-9  # the model (4)-(6) has no pitch singularity
    assert dyn.singularity(x, P) == dyn.STATUS_OK


def test_plant_hover_equilibrium():
    x = np.zeros(14)
    x[S.ZETA] = M * 9.81
    dx = dyn.plant_derivative(x, np.zeros(4), np.zeros(3), np.zeros(3), P)
    np.testing.assert_allclose(dx, 0.0, atol=1e-12)


def test_force_enters_as_in_eqs_1_to_3():
    x = np.zeros(14)
    x[S.ZETA] = M * 9.81
    force = np.array([1.2, -0.6, 0.3])
    dx = dyn.plant_derivative(x, np.zeros(4), force, np.zeros(3), P)
    np.testing.assert_allclose(dx[[S.VX, S.VY, S.VZ]], force / M, atol=1e-12)
