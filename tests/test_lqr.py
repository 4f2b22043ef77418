"""The hover LQR against its theory: python-control's design, the Riccati equation, the plant's
linearization, and the compiled loop against the linear closed loop."""

import control
import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_are

from quadeso.blocks import plant
from quadeso.blocks.control import CONTROLLERS
from quadeso.blocks.control.lqr import (
    DEFAULT_INPUT_WEIGHTS,
    DEFAULT_STATE_WEIGHTS,
    MAX_INPUT,
    MAX_STATE_ERROR,
    HoverLQR,
    hover_model,
)
from quadeso.disturbances import no_disturbance
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.params import PAPER_QUADROTOR
from quadeso.references import hover_reference
from quadeso.scenario import InitialCondition
from quadeso.scenario_file import dump_scenario, loads_scenario
from quadeso.simulate import simulate

P = PAPER_QUADROTOR


def test_default_weights_are_brysons_rule():
    np.testing.assert_allclose(np.array(DEFAULT_STATE_WEIGHTS) * np.array(MAX_STATE_ERROR)**2,
                               1.0, rtol=1e-15)
    np.testing.assert_allclose(np.array(DEFAULT_INPUT_WEIGHTS) * np.array(MAX_INPUT)**2, 1.0,
                               rtol=1e-15)


def test_model_is_the_paper_plants_linearization_at_hover():
    """Central differences of the plant's derivative at hover (thrust m g) give A and B."""
    a, b = hover_model(P)
    p = plant.pack(P).reshape(1)[0]
    u0 = np.array([P.mass * P.gravity, 0.0, 0.0, 0.0])
    zero3 = np.zeros(3)

    def f(x, u):
        att = np.zeros(plant.N_ATTITUDE)
        plant.attitude(x, att)
        dx = np.zeros(plant.N_STATE)
        plant.derivative(0.0, x, att, u, zero3, zero3, p, dx)
        return dx

    h = 1e-6
    jx = np.column_stack([(f(h * e, u0) - f(-h * e, u0)) / (2 * h) for e in np.eye(12)])
    ju = np.column_stack([(f(np.zeros(12), u0 + h * e) - f(np.zeros(12), u0 - h * e)) / (2 * h)
                          for e in np.eye(4)])
    np.testing.assert_allclose(jx, a, atol=1e-7)
    np.testing.assert_allclose(ju, b, rtol=1e-7, atol=1e-9)


def test_closed_loop_poles_are_python_controls_and_stable():
    d = HoverLQR().design(P)
    eig = np.linalg.eigvals(d.a - d.b @ d.gain)
    assert eig.size == d.poles.size == 12
    for lam in eig:
        # x and y are the same loop: every pole is double, and a double eigenvalue moves by
        # about the square root of the rounding (2e-7 here with slycot's Riccati solver)
        assert np.min(np.abs(d.poles - lam)) < 1e-6 * np.abs(lam)
    assert np.max(eig.real) < -1.0


def test_gain_solves_the_continuous_algebraic_riccati_equation():
    d = HoverLQR().design(P)
    s = solve_continuous_are(d.a, d.b, d.q, d.r)
    k = np.linalg.solve(d.r, d.b.T @ s)
    scale = np.max(np.abs(k))
    np.testing.assert_allclose(d.gain, k, rtol=0, atol=1e-9 * scale)
    residual = (d.a.T @ d.riccati + d.riccati @ d.a
                - d.riccati @ d.b @ np.linalg.solve(d.r, d.b.T @ d.riccati) + d.q)
    assert np.max(np.abs(residual)) < 1e-9 * np.max(np.abs(d.q))


def test_the_gain_splits_into_the_four_subsystems_of_the_model():
    """Diagonal weights on the decoupled model: x-theta, y-phi, z and psi gains only."""
    k = HoverLQR().design(P).gain
    mask = np.zeros((4, 12), bool)
    mask[0, [4, 5]] = True
    mask[1, [2, 3, 6, 7]] = True
    mask[2, [0, 1, 8, 9]] = True
    mask[3, [10, 11]] = True
    assert np.max(np.abs(k[~mask])) < 1e-9 * np.max(np.abs(k))
    assert np.all(np.abs(k[mask]) > 1e-3)


@pytest.mark.parametrize("options,words", [
    ({"state_weights": (-1.0, *DEFAULT_STATE_WEIGHTS[1:])}, "must be >= 0"),
    ({"state_weights": DEFAULT_STATE_WEIGHTS[:11]}, "must be 12 numbers"),
    ({"input_weights": (1.0, 1.0, 1.0)}, "must be 4 numbers"),
    ({"input_weights": (0.0, 1.0, 1.0, 1.0)}, "must be > 0"),
    ({"state_weights": (float("nan"), *DEFAULT_STATE_WEIGHTS[1:])}, "finite"),
    ({"max_tilt": 1.6}, "below pi/2"),
    ({"feedforward": "yes"}, "True or False"),
    # x not weighted: its mode at s = 0 stays undetectable, so no stabilizing gain
    ({"state_weights": (0.0, *DEFAULT_STATE_WEIGHTS[1:]), "model": P}, "stabiliz|stable"),
])
def test_bad_options_are_refused(options, words):
    with pytest.raises(ConfigError, match=words):
        HoverLQR(**options)


def test_undetectable_weights_are_refused_when_the_scenario_is_built():
    with pytest.raises(ConfigError, match=r"stabiliz|stable"):
        experiment_config("hover", "lqr", state_weights=(0.0, *DEFAULT_STATE_WEIGHTS[1:]))


def test_scenarios_with_the_lqr_round_trip_through_a_file():
    weights = tuple(2.0 * w for w in DEFAULT_STATE_WEIGHTS)
    for sc in (experiment_config("circle", "lqr", state_weights=weights, max_tilt=0.9),
               experiment_config("hover", "lqr", conditions="realistic")):
        assert loads_scenario(dump_scenario(sc)) == sc
    assert "lqr" in CONTROLLERS


@pytest.mark.parametrize("step,yaw0", [((0.001, -0.001, 0.001), 0.0), ((0.0, 0.0, 0.0), 0.01)])
def test_small_hover_step_follows_the_linear_closed_loop(step, yaw0):
    """1 mm steps in x, y, z, or 0.01 rad of yaw, no disturbance: e(t) = exp((A - BK) t) e(0).

    The nonlinear terms are products of two small quantities (tilt and thrust deviation, roll
    and yaw), so relative to the response they grow with the step (4e-4 at 1 mm, 2e-3 at
    5 mm, whatever the RK4 step), and the yaw step is taken alone.
    """
    step = np.array(step)
    sc = experiment_config("hover", "lqr", disturbance=no_disturbance(),
                           reference=hover_reference(position=tuple(step), yaw=0.0),
                           initial=InitialCondition(yaw=yaw0), duration=4.0)
    r = simulate(sc)
    assert r.ok
    d = sc.controller.design(P)
    e0 = np.zeros(12)
    e0[[0, 2, 4]] = -step
    e0[10] = yaw0
    sys = control.ss(d.a - d.b @ d.gain, np.zeros((12, 1)), np.eye(12), np.zeros((12, 1)))
    linear = control.forced_response(sys, T=r.t, U=np.zeros_like(r.t), X0=e0).states.T
    e_sim = r.states.copy()
    e_sim[:, [0, 2, 4]] -= step
    scale = np.max(np.abs(linear))
    moved = np.max(np.abs(linear), axis=0) > 1e-3 * scale
    assert moved.sum() >= (10 if yaw0 == 0 else 2)
    for i in np.flatnonzero(moved):
        peak = np.max(np.abs(linear[:, i]))
        assert np.max(np.abs(e_sim[:, i] - linear[:, i])) <= 1e-3 * peak, plant.STATE[i].name
    assert np.max(np.abs(e_sim[:, ~moved])) <= 1e-3 * scale
    assert np.max(np.abs(e_sim[-1])) < 0.02 * scale  # and it settles


@pytest.mark.parametrize("experiment", ["hover", "circle"])
def test_flies_the_papers_runs_within_its_tilt_limit(experiment):
    r = simulate(experiment_config(experiment, "lqr"))
    assert r.ok, r.message
    for name in ("control.phi_des", "control.theta_des"):
        assert np.max(np.abs(r.signals[name])) <= 1.2 + 1e-12
    # the disturbance (31) asks for more than the linear region: the limit is reached
    assert np.max(np.abs(r.signals["control.theta_des"])) == pytest.approx(1.2)


def test_realistic_preset_builds_and_its_sampled_linear_loop_is_stable():
    """The realistic preset's 500 Hz: the zero-order-hold loop of the design is stable there
    (the flight itself is in the README's table; the SE3 test flies the preset, which costs a
    compile of its own per controller)."""
    sc = experiment_config("hover", "lqr", conditions="realistic")
    assert sc.sampled and sc.rotors is not None
    d = sc.controller.design(P)
    h = sc.sample_period
    big = np.zeros((16, 16))
    big[:12, :12], big[:12, 12:] = d.a, d.b
    phi = expm(big * h)
    radius = np.max(np.abs(np.linalg.eigvals(phi[:12, :12] - phi[:12, 12:] @ d.gain)))
    assert radius < 1.0
    # the same check refuses a control rate at which the sampled loop is unstable
    with pytest.raises(ConfigError, match="too long for the LQR poles"):
        experiment_config("hover", "lqr", execution="sampled", control_rate=2.0, dt=0.005)


@pytest.mark.parametrize("measured", [False, True])
def test_heading_frame_is_the_reference_yaw_or_the_measured_one(measured):
    """At psi = pi/2 with x 1 cm beyond its reference: x'' = g phi there, so the linearization at
    the measured heading answers with roll (negative), the one at the reference's yaw 0 with
    pitch (negative), each as the heading-frame gain of K."""
    from quadeso.blocks.control import lqr

    ctrl = HoverLQR(measured_heading=measured)
    p = ctrl.pack(P, (False,) * 4).reshape(1)[0]
    work = np.zeros(1, dtype=lqr.WORK_DTYPE)[0]
    xm = np.zeros(12)
    xm[0], xm[10] = 0.01, np.pi / 2
    ref = np.zeros((4, 5))  # at rest at the origin, yaw 0
    att = np.zeros(6)
    plant.attitude(xm, att)
    cmd, v, aux = np.zeros(4), np.zeros(4), np.zeros(lqr.N_AUX)
    lqr.output(0.0, np.zeros(0), xm, att, np.zeros(8), np.zeros((4, 4)), np.zeros(4),
               np.zeros(4), ref, np.zeros(4), p, work, cmd, v, aux)
    k = ctrl.design(P).gain
    yaw_part = -k[:, 10] * xm[10]
    if measured:  # the x error is the heading frame's -y error: the roll row's y gain
        np.testing.assert_allclose(cmd[1:], np.array([-k[1, 2] * -0.01, 0.0, 0.0]) + yaw_part[1:],
                                   atol=1e-15)
        assert cmd[1] < 0
    else:
        np.testing.assert_allclose(cmd[1:], np.array([0.0, -k[2, 0] * 0.01, 0.0]) + yaw_part[1:],
                                   atol=1e-15)
        assert cmd[2] < 0
