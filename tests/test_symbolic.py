"""Delta and b against Lie derivatives taken symbolically with sympy (development check)."""

import numpy as np
import pytest

from conftest import random_state
from quadeso import dynamics as dyn
from quadeso.params import PAPER_QUADROTOR

sp = pytest.importorskip("sympy")


def symbolic_delta_b():
    px, vx, py, vy, pz, vz, zeta, xi, f, df, t, dt, p, dp = sp.symbols(
        "px vx py vy pz vz zeta xi phi dphi theta dtheta psi dpsi", real=True)
    x = sp.Matrix([px, vx, py, vy, pz, vz, zeta, xi, f, df, t, dt, p, dp])
    u = sp.Matrix(sp.symbols("u1:5", real=True))
    m, ix, iy, iz, g = sp.symbols("m Ix Iy Iz g", positive=True)
    alpha = sp.cos(f) * sp.sin(t) * sp.cos(p) + sp.sin(f) * sp.sin(p)
    beta = sp.cos(f) * sp.sin(t) * sp.sin(p) - sp.sin(f) * sp.cos(p)
    gamma = sp.cos(f) * sp.cos(t)
    # eqs. (1)-(6) with (8), undisturbed
    xdot = sp.Matrix([vx, alpha * zeta / m, vy, beta * zeta / m, vz, -g + gamma * zeta / m, xi,
                      u[0], df, dt * dp * (iy - iz) / ix + u[1] / ix, dt,
                      df * dp * (iz - ix) / iy + u[2] / iy, dp,
                      df * dt * (ix - iy) / iz + u[3] / iz])

    def lie(h):
        return (sp.Matrix([h]).jacobian(x) * xdot)[0]

    tops = [lie(lie(lie(lie(h)))) for h in (px, py, pz)] + [lie(lie(p))]
    tops = [sp.expand(e) for e in tops]
    delta = sp.Matrix([[sp.diff(e, ui) for ui in u] for e in tops])
    b = sp.Matrix([e.subs(dict.fromkeys(u, 0)) for e in tops])
    args = (x, (m, ix, iy, iz, g))
    return sp.lambdify(args, delta, "numpy"), sp.lambdify(args, b, "numpy")


def test_delta_and_b_equal_the_symbolic_lie_derivatives(rng):
    delta_fn, b_fn = symbolic_delta_b()
    params = PAPER_QUADROTOR.to_array()
    for _ in range(10):
        x = random_state(rng)
        delta, b = dyn.decoupling(x, params)
        np.testing.assert_allclose(delta, np.array(delta_fn(x, params), dtype=float),
                                   rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(b, np.array(b_fn(x, params), dtype=float).ravel(),
                                   rtol=1e-10, atol=1e-10)
