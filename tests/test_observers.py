"""The stand-alone ESO: same equations as the closed-loop core, exact discretization."""

import math

import control
import numpy as np
import pytest

from quadeso.blocks.plant import X
from quadeso.compose import composition, pack
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.kernel.build import kernel_for
from quadeso.observers import LinearESO


def test_matches_the_estimation_block_in_the_loop(rng):
    cfg = experiment_config("circle", "sf-eso", duration=1.0)
    kernel = kernel_for(composition(cfg))
    p = pack(cfg, kernel)
    eso = LinearESO(5, 4, cfg.estimator.omega_q)
    z = p.z0.copy()
    z[:kernel.NP] += rng.normal(size=kernel.NP) * 0.1
    z[kernel.OE:kernel.OE + 5] = rng.normal(size=5)
    sig = np.zeros(kernel.N_SIG)
    dz, _ = kernel.evaluate(0.3, z, p.s0, *p.args(), kernel.scratch(*p.args()[1:]), sig)
    xhat = z[kernel.OE:kernel.OE + 5]
    expected = eso.derivative(xhat, z[X.X], sig[kernel.SIG_V])
    np.testing.assert_allclose(dz[kernel.OE:kernel.OE + 5], expected, rtol=1e-12)


def test_sampled_block_matches_the_discrete_observers():
    """One sample of the estimation block equals DiscreteESO (ZOH) and an Euler step."""
    from quadeso.blocks import estimation

    h = 0.002
    xe = np.zeros(estimation.N_STATE)
    xe[:5] = [0.3, -0.1, 0.2, 1.5, -4.0]
    y, v = np.array([0.5, 0, 0, 0]), np.array([2.0, 0, 0, 0])
    eso = LinearESO(5, 4, 70.0)
    for method, expected in (("zoh", eso.discretize(h).step(xe[:5], 0.5, 2.0)),
                             ("euler", xe[:5] + h * eso.derivative(xe[:5], 0.5, 2.0))):
        p = estimation.pack(estimation.EsoSettings(discretization=method), h)
        out = xe.copy()
        work = np.zeros(1, dtype=estimation.WORK_DTYPE)[0]
        estimation.advance(0.0, out, y, np.zeros((4, 4)), v, np.ones(4), p[()], work)
        np.testing.assert_allclose(out[:5], expected, rtol=1e-12, atol=1e-12)


def test_discretization_is_exact_for_held_inputs():
    eso = LinearESO(3, 2, 10.0)
    dt = 0.01
    step = eso.discretize(dt)
    np.testing.assert_allclose(step.poles, math.exp(-10.0 * dt), rtol=1e-4)
    state = eso.init(0.5, derivatives=np.array([0.1]), disturbance=-0.2)
    # integrate the continuous observer finely with the same held inputs
    fine = state.copy()
    n = 2000
    for _ in range(n):
        h = dt / n
        k1 = eso.derivative(fine, 1.0, 2.0)
        k2 = eso.derivative(fine + h / 2 * k1, 1.0, 2.0)
        k3 = eso.derivative(fine + h / 2 * k2, 1.0, 2.0)
        k4 = eso.derivative(fine + h * k3, 1.0, 2.0)
        fine = fine + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(step.step(state, 1.0, 2.0), fine, rtol=1e-9, atol=1e-12)


def test_statespace_estimates_a_constant_disturbance():
    """On y'''' = v + d with v = 0 and constant d, y = d t^4 / 24; d_hat settles to d."""
    eso = LinearESO(5, 4, 70.0)
    sys_ = eso.as_statespace()
    assert sys_.ninputs == 2 and sys_.nstates == 5
    np.testing.assert_allclose(np.poly(sys_.A), np.poly([-70.0] * 5), rtol=1e-9)
    d = 3.0
    t = np.linspace(0, 1.0, 20001)
    resp = control.forced_response(sys_, T=t, U=np.vstack([d * t**4 / 24, 0 * t]))
    assert resp.outputs[4, -1] == pytest.approx(d, rel=1e-4)
    assert resp.outputs[3, -1] == pytest.approx(d * t[-1], rel=1e-4)  # y''' = d t


def test_bad_orders_are_refused():
    with pytest.raises(ConfigError, match="order >= relative degree"):
        LinearESO(4, 4, 70.0)
    with pytest.raises(ConfigError, match="dt must be > 0"):
        LinearESO(5, 4, 70.0).discretize(0.0)
