"""Sampled execution: converges to the continuous loop, agrees with its linear model."""

import numpy as np
import pytest
from scipy.linalg import expm

from quadeso.blocks import estimation
from quadeso.blocks.control import dfl
from quadeso.blocks.estimation import EsoSettings
from quadeso.experiments import experiment_config
from quadeso.simulate import simulate

PLANT_DT = 1 / 8000


def sampled(controller, rate, discretization="euler", **kw):
    if controller != "pid":
        kw["eso"] = EsoSettings(discretization=discretization)
    return simulate(experiment_config(
        "hover", controller, duration=5.0, dt=PLANT_DT, execution="sampled", control_rate=rate,
        **kw))


@pytest.mark.parametrize("controller", ["sf-eso", "pid"])
def test_sampled_iae_converges_to_the_continuous_one_at_first_order(controller):
    cont = simulate(experiment_config("hover", controller, duration=5.0, dt=PLANT_DT)).metrics
    errors = []
    for rate in (1000, 2000, 4000):
        r = sampled(controller, rate)
        assert r.ok
        errors.append(max(abs(r.metrics.iae[a] / cont.iae[a] - 1) for a in "xyz"))
    # Halving the sample period about halves the error (4x over two halvings).
    assert errors[0] > errors[1] > errors[2], errors
    assert 2.5 < errors[0] / errors[2] < 6.0, errors
    assert errors[-1] < 2e-3


def _sampled_linear_loop(method: str, h: float) -> np.ndarray:
    """Transition matrix of the linear SF-ESO loop of one axis sampled at period h.

    Plant y'''' = v (exact with v held), ESO of order 5 (ZOH or Euler), v = -K w - d_hat.
    """
    k = np.array([81.0, 108.0, 54.0, 12.0])
    a = np.diag(np.ones(3), 1)
    b = np.zeros((4, 1))
    b[3, 0] = 1.0
    block = np.zeros((5, 5))
    block[:4, :4], block[:4, 4:] = a * h, b * h
    phi = expm(block)
    pd, pb = phi[:4, :4], phi[:4, 4:]
    if method == "zoh":
        ad, bd = estimation.zoh_matrices(5, 4, 70.0, h)
    else:
        ae, be = estimation.continuous_matrices(5, 4, 70.0)
        ad, bd = np.eye(5) + h * ae, h * be
    v = np.zeros(9)
    v[:4], v[8] = -k, -1.0
    t = np.zeros((9, 9))
    t[:4, :4] = pd
    t[:4] += pb @ v[None]
    t[4:, 4:] = ad
    t[4:, 0] += bd[:, 0]
    t[4:] += bd[:, 1:2] @ v[None]
    return t


@pytest.mark.parametrize("method", ["zoh", "euler"])
def test_sampled_eso_stability_is_what_the_linear_model_predicts(method):
    """At 500 Hz the exact-ZOH ESO makes the loop unstable, forward Euler does not."""
    radius = np.max(np.abs(np.linalg.eigvals(_sampled_linear_loop(method, 1 / 500))))
    r = simulate(experiment_config("hover", "sf-eso", execution="sampled", control_rate=500.0,
                                   duration=10.0, eso=EsoSettings(discretization=method)))
    if method == "zoh":
        assert radius > 1.0
        assert not r.ok and r.t_stop < 10.0
    else:
        assert radius < 1.0
        assert r.ok


def test_dynamic_extension_is_integrated_exactly_over_a_sample():
    xc = np.array([5.0, 0.4])
    work = np.zeros(1, dtype=dfl.WORK_DTYPE)[0]
    work["u_bar"][0] = 3.0
    h = 0.01
    dfl.advance(xc, None, work, h)
    assert xc[0] == pytest.approx(5.0 + 0.4 * h + 0.5 * 3.0 * h * h, rel=1e-15)
    assert xc[1] == pytest.approx(0.4 + 3.0 * h, rel=1e-15)


def test_a_measurement_delay_acts_as_a_dead_time():
    """d samples of delay at rate R cost what a dead time of d / R costs: the IAE grows with
    d, and d samples at 2R match d/2 samples at R to first order in the sample period."""
    iae = {d: sampled("sf", 1000, measurement_delay=d).metrics.iae["z"] for d in (0, 2, 4)}
    assert iae[0] < iae[2] < iae[4]
    fine = sampled("sf", 2000, measurement_delay=4).metrics.iae["z"]
    assert fine == pytest.approx(iae[2], rel=2e-3)


def test_continuous_only_engine_refuses_sampled_execution():
    from quadeso.errors import ConfigError

    sc = experiment_config("hover", "sf-eso", execution="sampled", control_rate=500.0)
    with pytest.raises(ConfigError, match="continuous execution only"):
        simulate(sc, "solve_ivp")


def test_sampled_reference_engine_equals_compiled():
    sc = experiment_config("circle", "sf-eso", duration=0.2, execution="sampled",
                           control_rate=500.0, measurement_delay=1)
    a, b = simulate(sc), simulate(sc, "reference")
    np.testing.assert_allclose(a.signals.data, b.signals.data, rtol=1e-9, atol=1e-9)
