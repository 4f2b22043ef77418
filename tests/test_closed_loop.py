"""The closed loop against mathematics: linear IAE, q'''' = v, RK4 order, engines agree."""

import math

import control
import numpy as np
import pytest

from quadeso import dynamics as dyn
from quadeso import status as st
from quadeso.analysis import extended_state
from quadeso.blocks.estimation import EsoSettings
from quadeso.blocks.plant import X
from quadeso.compose import composition, pack
from quadeso.disturbances import no_disturbance
from quadeso.experiments import experiment_config
from quadeso.kernel.build import kernel_for
from quadeso.references import circle_reference
from quadeso.scenario import InitialCondition
from quadeso.simulate import Engine, simulate
from quadeso.states import AXES
from quadeso.status import Status


@pytest.mark.parametrize("controller", ["sf", "sf-eso"])
def test_undisturbed_hover_iae_is_the_linear_loops(controller):
    """(s+3)^4 gives IAE 108/81 per metre of step; s^2+9s+6 gives 9/6 of the yaw error."""
    r = simulate(experiment_config("hover", controller, disturbance=no_disturbance(),
                                   eso_init="true"))
    expected = {"x": 108 / 81 * 1, "y": 108 / 81 * 1, "z": 108 / 81 * 2, "psi": 1.5 * math.pi / 2}
    for a in AXES:
        assert r.metrics.iae[a] == pytest.approx(expected[a], rel=5e-3)
    assert r.metrics.iae["psi"] == pytest.approx(1.5 * math.pi / 2, rel=1e-6)


def test_feedback_linearized_plant_is_a_chain_of_integrators():
    """With T = 0, q'''' (differentiated numerically from the state) equals v along a circle."""
    cfg = experiment_config("circle", "sf", feedback="nominal",
                            reference=circle_reference(radius=3.0, frequency=0.8),
                            disturbance=no_disturbance(), duration=4.0, dt=1e-3,
                            initial=InitialCondition(yaw=1.0))
    r = simulate(cfg)
    assert r.ok
    p = cfg.plant.to_array()
    x_ext = extended_state(r.states, r.signals["control.zeta"], r.signals["control.xi"])
    third = np.array([dyn.translational_derivatives(x, np.zeros(3), np.zeros(3), p)[:, 3]
                      for x in x_ext])
    snap = (third[2:] - third[:-2]) / (2 * cfg.dt)
    v = r.v[1:-1, :3]
    assert np.max(np.abs(v)) > 1.0  # a non-trivial trajectory
    np.testing.assert_allclose(snap, v, atol=2e-4 * np.max(np.abs(v)))
    psi_acc = (r.states[2:, X.DPSI] - r.states[:-2, X.DPSI]) / (2 * cfg.dt)
    np.testing.assert_allclose(psi_acc, r.v[1:-1, 3], atol=1e-4 * np.max(np.abs(r.v[:, 3])))
    # and the true lumped disturbance the core reports is zero to rounding
    assert np.max(np.abs(r.d_true)) < 1e-8 * np.max(np.abs(r.v))


def test_force_disturbance_is_t_ddot_over_m_at_the_linearized_input():
    cfg = experiment_config("hover", "sf-eso", duration=5.0)
    r = simulate(cfg)
    t_ddot = cfg.disturbance(r.t, 2)[:3].T / cfg.plant.mass
    np.testing.assert_allclose(r.d_true[:, :3], t_ddot, atol=1e-9)


def test_rk4_converges_at_order_four():
    """On the disturbed circle with SF (with the ESO, the observer's fast transient keeps the
    error pre-asymptotic until it reaches rounding, so the order is measured without it)."""
    def final(n):
        cfg = experiment_config("circle", "sf", duration=2.0, dt=2.0 / n, record_every=n)
        return simulate(cfg).states[-1]

    ref = final(3200)
    errs = [np.max(np.abs(final(n) - ref)) for n in (50, 100, 200, 400)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


@pytest.mark.parametrize("experiment", ["hover", "circle"])
def test_rk4_and_solve_ivp_agree_on_iae(experiment):
    cfg = experiment_config(experiment, "sf-eso", duration=10.0)
    ma = simulate(cfg, Engine.COMPILED).metrics
    mb = simulate(cfg, Engine.SOLVE_IVP).metrics
    a, b = ma.iae, mb.iae
    for ax in AXES:
        assert a[ax] == pytest.approx(b[ax], rel=1e-4)
    # the thrust's quadrature agrees as closely; the largest tilt is on different grids
    assert ma.thrust_rms == pytest.approx(mb.thrust_rms, rel=1e-4)
    assert ma.max_tilt == pytest.approx(mb.max_tilt, rel=1e-2)


def test_compiled_equals_reference_engine():
    cfg = experiment_config("circle", "sf-eso", duration=1.0, eso=EsoSettings(omega_psi=10.0))
    a = simulate(cfg, Engine.COMPILED)
    b = simulate(cfg, Engine.REFERENCE)
    assert a.signals.names == b.signals.names
    np.testing.assert_allclose(a.signals.data, b.signals.data, rtol=1e-9, atol=1e-9)


def test_sf_eso_beats_sf_on_hover_and_leaves_yaw_alone():
    sf = simulate(experiment_config("hover", "sf")).metrics.iae
    eso = simulate(experiment_config("hover", "sf-eso")).metrics.iae
    for a in "xyz":
        assert eso[a] < sf[a]
    assert eso["psi"] == pytest.approx(sf["psi"], rel=1e-9)


def test_eso_estimate_is_the_true_disturbance_through_omega_n_over_s_plus_omega_n():
    """From the error dynamics (20), d_hat = omega^n / (s + omega)^n d for any trajectory."""
    omega, n = 70.0, 5
    r = simulate(experiment_config("hover", "sf-eso", duration=10.0, dt=0.002))
    filt = control.tf([omega**n], np.poly([-omega] * n))
    late = r.t > 1.0  # after the observer's initial transient (t^4 e^{-70 t})
    for j in range(3):
        expected = control.forced_response(filt, T=r.t, U=r.d_true[:, j]).outputs
        scale = np.max(np.abs(r.d_true[:, j]))
        np.testing.assert_allclose(r.d_hat[late, j], expected[late], atol=2e-3 * scale)


@pytest.mark.parametrize("engine", list(Engine))
def test_zero_initial_thrust_stops_at_t0_with_the_reason(engine):
    r = simulate(experiment_config("hover", "sf", initial=InitialCondition(thrust=0.0)), engine)
    assert r.status is Status.SINGULAR_THRUST
    assert r.t_stop == 0.0
    assert "t = 0" in r.message and "thrust" in r.message
    assert np.all(np.isfinite(r.states))
    assert r.metrics.iae["x"] == 0.0


def test_roll_singularity_is_reported():
    cfg = experiment_config("hover", "sf", duration=1.0)
    kernel = kernel_for(composition(cfg))
    p = pack(cfg, kernel)
    z0 = p.z0.copy()
    z0[X.PHI] = math.pi / 2
    code, steps, *_ = kernel.integrate(*p.args(), z0, p.s0, cfg.dt, cfg.n_steps, 1, 0, 0,
                                       np.zeros((0, kernel.N_REC)), np.zeros(2, np.int64), 0)
    assert code == st.SINGULAR_ROLL and steps == 0


def test_divergence_stops_the_run_and_keeps_what_was_reached():
    # omega*dt = 2.7 is inside RK4's linear stability limit, but the nonlinear loop blows up.
    cfg = experiment_config("hover", "sf-eso", dt=50 / 1296)
    r = simulate(cfg)
    assert not r.ok
    assert r.status in (Status.DIVERGED, Status.NONFINITE, Status.SINGULAR_THRUST,
                        Status.SINGULAR_ROLL)
    assert 0 < r.t_stop < cfg.duration
    assert "stopped at t =" in r.message
    assert len(r.t) >= 1 and np.all(np.isfinite(r.signals.data))
    assert r.t[-1] <= r.t_stop


def test_model_mismatch_changes_the_result_and_the_eso_recovers_it():
    heavy = experiment_config("hover", "sf").plant.scaled(mass=1.2)
    nominal = simulate(experiment_config("hover", "sf-eso")).metrics.iae
    mismatch = simulate(experiment_config("hover", "sf-eso", plant=heavy)).metrics.iae
    sf_mismatch = simulate(experiment_config("hover", "sf", plant=heavy)).metrics.iae
    assert mismatch["z"] != pytest.approx(nominal["z"], rel=1e-3)
    assert mismatch["z"] < sf_mismatch["z"]


def test_no_state_decays_into_the_subnormal_range():
    # The yaw error decays to the subnormal range after about 1000 s without the flush, where
    # every operation on it is many times slower; with it, it becomes exactly zero.
    r = simulate(experiment_config("hover", "sf-eso", duration=1200.0, record_every=4000))
    names, states = r.signals.block("plant")
    assert "plant.psi" in names
    tiny = (states != 0) & (np.abs(states) < np.finfo(float).tiny)
    assert r.ok and not tiny.any()
    assert r.signals["plant.psi"][-1] == 0.0
