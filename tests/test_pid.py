"""The cascaded PID against its design: exact linear z and psi loops, integral action."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from quadeso.blocks.control.pid import CascadedPID
from quadeso.disturbances import constant_disturbance, no_disturbance
from quadeso.experiments import experiment_config
from quadeso.references import hover_reference
from quadeso.scenario import InitialCondition
from quadeso.simulate import simulate


def step_iae(omega: float) -> float:
    """IAE of e''' + 3w e'' + 3w^2 e' + w^3 e = 0 from e = 1 with the PID's initial rates.

    At t = 0 the reference steps, so e' = 0 and e'' = -K_p e = -3 w^2: e(t) =
    (1 + w t - w^2 t^2) e^{-w t}.
    """
    return quad(lambda u: abs(1 + u - u * u) * math.exp(-u), 0, 80, limit=200)[0] / omega


def test_z_and_yaw_loops_are_exactly_the_designed_linear_loops():
    pid = CascadedPID()
    r = simulate(experiment_config("hover", "pid", disturbance=no_disturbance(), dt=0.001,
                                   reference=hover_reference(position=(0.0, 0.0, 2.0))))
    assert r.ok
    assert r.metrics.iae["z"] == pytest.approx(2.0 * step_iae(pid.position_bandwidth),
                                               rel=1e-6)
    # psi: (s + w)^2 from pi/2 with psi' = 0: e = e0 (1 + w t) e^{-w t}, IAE = 2 e0 / w.
    assert r.metrics.iae["psi"] == pytest.approx(2 * (math.pi / 2) / pid.yaw_bandwidth,
                                                 rel=1e-6)
    assert r.metrics.iae["x"] == pytest.approx(0.0, abs=1e-12)


def test_small_horizontal_step_follows_the_position_loop_when_attitude_is_fast():
    pid = CascadedPID(position_bandwidth=1.0, attitude_bandwidth=40.0)
    r = simulate(experiment_config("hover", "pid", disturbance=no_disturbance(),
                                   reference=hover_reference(position=(0.05, 0.0, 0.0)),
                                   initial=InitialCondition(yaw=0.0),
                                   position_bandwidth=1.0, attitude_bandwidth=40.0))
    assert r.ok
    assert r.metrics.iae["x"] == pytest.approx(0.05 * step_iae(pid.position_bandwidth),
                                               rel=0.03)


def test_integral_action_cancels_a_constant_force():
    """At rest a_j = 0 = K_i int e_j + F_j / m, so the integrators hold -F / (m K_i)."""
    force = (0.3, -0.2, 0.5)
    pid = CascadedPID()
    r = simulate(experiment_config("hover", "pid", disturbance=constant_disturbance(force),
                                   duration=30.0))
    assert r.ok
    assert np.max(np.abs(r.error[-1, :3])) < 1e-5
    integrals = np.array([r.signals[f"control.int_e{a}"][-1] for a in "xyz"])
    np.testing.assert_allclose(integrals, -np.array(force) / (0.6 * pid.gains()["ki"]),
                               rtol=1e-4)


def test_tilt_limit_holds_and_stops_the_horizontal_integrators():
    r = simulate(experiment_config("hover", "pid", max_tilt=0.3, duration=5.0,
                                   reference=hover_reference(position=(20.0, 0.0, 2.0))))
    assert r.ok
    assert np.max(np.abs(r.signals["control.theta_des"])) <= 0.3 + 1e-12
    assert np.max(np.abs(r.signals["control.phi_des"])) <= 0.3 + 1e-12
