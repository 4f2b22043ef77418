"""The geometric SE(3) controller against its theory: the attitude errors, the torque map to the
paper plant, the Lyapunov function on the rigid body, and flights."""

import dataclasses
import importlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadeso.blocks import plant, plant_rigid
from quadeso.blocks.control import CONTROLLERS, se3
from quadeso.blocks.control.se3 import GeometricSE3, TorqueModel
from quadeso.compose import composition, pack, signal_layout
from quadeso.disturbances import no_disturbance
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.kernel.build import kernel_for
from quadeso.params import PAPER_QUADROTOR
from quadeso.references import hover_reference
from quadeso.result import signal_table
from quadeso.scenario import InitialCondition
from quadeso.scenario_file import dump_scenario, loads_scenario
from quadeso.simulate import simulate
from quadeso.watch import new_control

P = PAPER_QUADROTOR


def _rotation(phi, theta, psi):
    r = np.zeros((3, 3))
    se3.rotation_into(np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), np.sin(psi),
                      np.cos(psi), r)
    return r


def _desired(force, psi_d):
    rd = np.zeros((3, 3))
    assert se3.desired_rotation_into(np.asarray(force, float), psi_d, rd)
    return rd


def test_rotation_is_zyx_and_its_third_column_is_the_plants_thrust_direction(rng):
    for _ in range(20):
        phi, theta, psi = rng.uniform(-1.4, 1.4, 3)
        r = _rotation(phi, theta, psi)
        np.testing.assert_allclose(
            r, Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix(), atol=1e-15)
        x = np.zeros(12)
        x[[6, 8, 10]] = phi, theta, psi
        att = np.zeros(6)
        plant.attitude(x, att)
        dx = np.zeros(12)
        plant.derivative(0.0, x, att, np.array([P.mass, 0, 0, 0]), np.zeros(3), np.zeros(3),
                         plant.pack(P).reshape(1)[0], dx)
        np.testing.assert_allclose(r[:, 2], dx[[1, 3, 5]] + [0, 0, P.gravity], atol=1e-14)


def test_desired_rotation_has_the_force_direction_and_the_reference_yaw(rng):
    for _ in range(20):
        force = rng.normal(size=3) + np.array([0, 0, 3.0])
        psi_d = rng.uniform(-3, 3)
        rd = _desired(force, psi_d)
        np.testing.assert_allclose(rd.T @ rd, np.eye(3), atol=1e-14)
        assert np.linalg.det(rd) == pytest.approx(1.0)
        np.testing.assert_allclose(rd[:, 2], force / np.linalg.norm(force), atol=1e-15)
        yaw = Rotation.from_matrix(rd).as_euler("ZYX")[0]
        assert np.angle(np.exp(1j * (yaw - psi_d))) == pytest.approx(0.0, abs=1e-12)


def test_attitude_errors_vanish_at_the_desired_attitude(rng):
    """At R = R_d and at rest: e_R = 0, e_Omega = 0, Psi = 0 (through the block's output)."""
    ctrl = GeometricSE3()
    p = ctrl.pack(P, (False,) * 4).reshape(1)[0]
    work = np.zeros(1, dtype=se3.WORK_DTYPE)[0]
    for _ in range(10):
        ref = np.zeros((4, 5))
        ref[:3, 0] = rng.normal(size=3)
        ref[:3, 2] = rng.normal(size=3)  # the desired acceleration tilts R_d
        ref[3, 0] = rng.uniform(-3, 3)
        force = P.mass * (ref[:3, 2] + np.array([0, 0, P.gravity]))
        psi, theta, phi = Rotation.from_matrix(_desired(force, ref[3, 0])).as_euler("ZYX")
        xm = np.zeros(12)
        xm[[0, 2, 4]] = ref[:3, 0]
        xm[[6, 8, 10]] = phi, theta, psi
        att = np.zeros(6)
        plant.attitude(xm, att)
        cmd, v, aux = np.zeros(4), np.zeros(4), np.zeros(se3.N_AUX)
        code = se3.output(0.0, np.zeros(0), xm, att, np.zeros(8), np.zeros((4, 4)), np.zeros(4),
                          np.zeros(4), ref, np.zeros(4), p, work, cmd, v, aux)
        assert code == 0
        np.testing.assert_allclose(aux, 0.0, atol=1e-13)  # Psi, e_R, e_Omega
        assert cmd[0] == pytest.approx(np.linalg.norm(force), rel=1e-13)  # f = |F|
        np.testing.assert_allclose(cmd[1:], 0.0, atol=1e-13)


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, -2, 0.5)])
def test_attitude_error_of_a_rotation_about_one_axis(axis, rng):
    """R = R_d exp(a hat(n)): e_R = sin(a) n and Psi = 1 - cos(a), for a in (0, pi)."""
    n = np.array(axis, float) / np.linalg.norm(axis)
    for a in (0.1, 0.7, 1.5, 2.5, 3.1):
        rd = _desired(rng.normal(size=3) + np.array([0, 0, 2.0]), rng.uniform(-3, 3))
        r = rd @ Rotation.from_rotvec(a * n).as_matrix()
        e_r = np.zeros(3)
        psi_err = se3.attitude_error_into(r, rd, e_r)
        np.testing.assert_allclose(e_r, np.sin(a) * n, atol=1e-14)
        assert np.linalg.norm(e_r) == pytest.approx(np.sin(a), abs=1e-14)
        assert psi_err == pytest.approx(1.0 - np.cos(a), abs=1e-14)


def test_torque_maps_give_both_plants_the_body_acceleration_of_the_law(rng):
    """Omega' = W eta'' + W' eta' = J^-1 (-k_R e_R - k_Omega Omega) on the plant each map is for."""
    J = np.diag([P.ixx, P.iyy, P.izz])
    pp = plant.pack(P).reshape(1)[0]
    for model, block in ((TorqueModel.PAPER, plant), (TorqueModel.RIGID_BODY, plant_rigid)):
        ctrl = GeometricSE3(torque_model=model)
        p = ctrl.pack(P, (False,) * 4).reshape(1)[0]
        work = np.zeros(1, dtype=se3.WORK_DTYPE)[0]
        for _ in range(10):
            x = rng.normal(size=12) * 0.6
            ref = np.zeros((4, 5))
            ref[:, 0] = rng.normal(size=4)
            att = np.zeros(6)
            plant.attitude(x, att)
            cmd, v, aux = np.zeros(4), np.zeros(4), np.zeros(se3.N_AUX)
            se3.output(0.0, np.zeros(0), x, att, np.zeros(8), np.zeros((4, 4)), np.zeros(4),
                       np.zeros(4), ref, np.zeros(4), p, work, cmd, v, aux)
            dx = np.zeros(12)
            block.derivative(0.0, x, att, cmd, np.zeros(3), np.zeros(3), pp, dx)
            sf, cf, st, ct = att[:4]
            dphi, dtheta, dpsi = x[7], x[9], x[11]
            w = np.array([[1, 0, -st], [0, cf, sf * ct], [0, -sf, cf * ct]])
            omega = w @ [dphi, dtheta, dpsi]
            # W' eta' by central differences of W along the motion
            h = 1e-6
            eta, rates = x[[6, 8, 10]], np.array([dphi, dtheta, dpsi])

            def w_of(e):
                return np.array([[1, 0, -np.sin(e[1])],
                                 [0, np.cos(e[0]), np.sin(e[0]) * np.cos(e[1])],
                                 [0, -np.sin(e[0]), np.cos(e[0]) * np.cos(e[1])]])
            w_dot = (w_of(eta + h * rates) - w_of(eta - h * rates)) / (2 * h)
            omega_dot = w @ dx[[7, 9, 11]] + w_dot @ rates
            law = np.linalg.solve(J, -ctrl.attitude_gain * aux[1:4] - ctrl.rate_gain * omega)
            np.testing.assert_allclose(aux[4:7], omega, atol=1e-14)
            np.testing.assert_allclose(omega_dot, law, rtol=1e-7, atol=1e-6)


def _run_from_attitude(sc, phi, theta):
    """Run ``sc`` from rest with the plant at roll ``phi`` and pitch ``theta`` [rad]."""
    kernel = kernel_for(composition(sc))
    packed = pack(sc, kernel)
    z0 = packed.z0.copy()
    z0[6], z0[8] = phi, theta
    n = sc.n_steps
    rec = np.zeros((n + 1, kernel.N_REC))
    code, steps, *_ = kernel.integrate(*packed.args(), z0, packed.s0, sc.dt, n, 1, 0,
                                      1, rec, new_control(1), 0)
    assert code == 0 and steps == n
    layout = signal_layout(kernel, importlib.import_module(sc.controller.MODULE))
    return signal_table(layout, rec)


def test_lyapunov_function_decreases_on_the_rigid_body_from_a_tilted_start():
    """Rigid body, no disturbance, from 57 deg of roll and -46 deg of pitch at rest.

    With the position loop nearly off, R_d is constant and V = e_Omega . J e_Omega / 2 +
    k_R Psi obeys V' = -k_Omega |e_Omega|^2: V never grows and Psi goes to zero.  With the
    default gains R_d turns as the tilted thrust moves the craft and the position loop answers,
    so Psi is non-increasing only within a tolerance: it never rises more than 3 % of its start
    above its running minimum (1.8 % measured), and falls below 1e-6 in 3 s.
    """
    base = dict(disturbance=no_disturbance(), plant_model="rigid-body",
                torque_model="rigid-body", reference=hover_reference(position=(0, 0, 0)),
                initial=InitialCondition(yaw=0.3), duration=3.0, dt=0.002)
    sig = _run_from_attitude(experiment_config("hover", "se3", position_gain=1e-9,
                                               velocity_gain=1e-9, **base), 1.0, -0.8)
    ctrl = GeometricSE3()
    psi_err = sig["control.att_error"]
    omega = np.column_stack([sig[f"control.e_Omega_{i}"] for i in (1, 2, 3)])
    v = 0.5 * (omega**2 @ np.array([P.ixx, P.iyy, P.izz])) + ctrl.attitude_gain * psi_err
    assert psi_err[0] > 0.5
    assert np.max(np.diff(v)) <= 1e-9 * v[0]
    assert v[-1] < 1e-8 * v[0] and psi_err[-1] < 1e-8

    sig = _run_from_attitude(experiment_config("hover", "se3", **base), 1.0, -0.8)
    psi_err = sig["control.att_error"]
    assert psi_err[0] > 0.5
    assert np.max(psi_err - np.minimum.accumulate(psi_err)) <= 0.03 * psi_err[0]
    assert psi_err[-1] < 1e-6


@pytest.mark.parametrize("options,words", [
    ({"position_gain": -1.0}, "must be > 0"),
    ({"rate_gain": 0.0}, "must be > 0"),
    ({"max_tilt": 1.6}, "below pi/2"),
    ({"torque_model": "euler"}, "must be one of"),
    ({"model": "paper"}, "QuadrotorParams"),
])
def test_bad_options_are_refused(options, words):
    with pytest.raises(ConfigError, match=words):
        GeometricSE3(**options)


def test_scenarios_with_the_se3_controller_round_trip_through_a_file():
    for sc in (experiment_config("circle", "se3", position_gain=5.0, plant_model="rigid-body",
                                 torque_model="rigid-body"),
               experiment_config("hover", "se3", conditions="realistic")):
        assert loads_scenario(dump_scenario(sc)) == sc
    assert "se3" in CONTROLLERS


@pytest.mark.parametrize("experiment", ["hover", "circle"])
def test_flies_the_papers_runs(experiment):
    r = simulate(experiment_config(experiment, "se3"))
    assert r.ok, r.message
    assert np.max(np.abs(r.error[-1, :3])) < 3.0


def test_flies_the_realistic_preset():
    sc = experiment_config("hover", "se3", conditions="realistic", duration=10.0)
    r = simulate(dataclasses.replace(sc, record_every=10))
    assert r.ok, r.message
    assert np.max(np.abs(r.error[-1, :3])) < 0.3


def test_without_omega_d_the_papers_attitude_gains_leave_the_position_loop_undamped():
    """A 1 cm step: the paper's k_R, k_Omega scaled by inertia (attitude poles -4.0 and
    -27.0 rad/s, the slow one on the position loop's 4 rad/s) keep oscillating; the default
    gains (attitude critically damped at 20 rad/s) settle."""
    scale = P.ixx / se3.LEE_IXX
    lee = {"attitude_gain": se3.LEE_GAINS[2] * scale, "rate_gain": se3.LEE_GAINS[3] * scale}
    errors = {}
    for name, gains in (("lee", lee), ("default", {})):
        r = simulate(experiment_config("hover", "se3", disturbance=no_disturbance(),
                                       reference=hover_reference(position=(0.01, 0.0, 0.0)),
                                       initial=InitialCondition(yaw=0.0), duration=8.0,
                                       **gains))
        assert r.ok
        last = r.t >= 6.0
        errors[name] = np.max(np.abs(r.error[last, 0]))
    assert errors["lee"] > 0.003
    assert errors["default"] < 1e-5


def test_the_default_torque_map_follows_the_plant_model():
    runs = {}
    for plant_model in ("paper", "rigid-body"):
        for torque_model in (None, "paper", "rigid-body"):
            sc = experiment_config("hover", "se3", plant_model=plant_model,
                                   torque_model=torque_model, duration=2.0)
            runs[plant_model, torque_model] = simulate(sc).metrics.iae
    for plant_model in ("paper", "rigid-body"):
        assert runs[plant_model, None] == runs[plant_model, plant_model]
    # the two maps differ where the plants differ: the wrong one is a model error
    assert runs["rigid-body", None]["x"] != runs["rigid-body", "paper"]["x"]
