"""The cascaded linear ADRC against its theory: observer poles at -w_o, the separation of one
axis's loop into (s + w_c)^2 (s + w_o)^3, rejection of a constant force with f_hat -> F/m,
observers driven by the limited input, refusals, and flights."""

import dataclasses

import numpy as np
import pytest

from quadeso.blocks.control import CONTROLLERS, adrc
from quadeso.blocks.control.adrc import LOOPS, LinearADRC
from quadeso.disturbances import constant_disturbance
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.params import PAPER_QUADROTOR
from quadeso.scenario_file import dump_scenario, loads_scenario
from quadeso.simulate import simulate

P = PAPER_QUADROTOR
DESIGNS = [LinearADRC(),
           LinearADRC(position_bandwidth=2.0, position_observer_bandwidth=17.0,
                      attitude_bandwidth=12.0, attitude_observer_bandwidth=45.0,
                      actuator_lag=0.05)]


def _packed(ctrl):
    return ctrl.pack(P, (False,) * 4).reshape(1)[0]


def _observer_matrix(gains):
    """Error dynamics of a third-order ESO, e = (y, y', f) - estimates, f' = 0."""
    l1, l2, l3 = gains
    return np.array([[-l1, 1.0, 0.0], [-l2, 0.0, 1.0], [-l3, 0.0, 0.0]])


@pytest.mark.parametrize("ctrl", DESIGNS)
def test_every_observers_error_dynamics_has_its_poles_at_minus_w_o(ctrl):
    p = _packed(ctrl)
    for i, (_, wo) in enumerate(ctrl.bandwidths()):
        a = _observer_matrix(p["l"][i])
        np.testing.assert_allclose(np.poly(a), np.poly([-wo] * 3), rtol=1e-12)
        # A triple eigenvalue is computed to about eps^(1/3) of its size.
        np.testing.assert_allclose(np.linalg.eigvals(a), -wo, rtol=1e-4)
    # The block's own derivative is that matrix on the estimates (y = 0, u = 0): the
    # estimation error of (y, y', f) = 0 is minus the estimates.
    work = np.zeros(1, dtype=adrc.WORK_DTYPE)[0]
    for i in range(len(LOOPS)):
        a = np.zeros((3, 3))
        for k in range(3):
            xc = np.zeros(adrc.N_STATE)
            xc[3 * i + k] = 1.0
            dxc = np.zeros(adrc.N_STATE)
            adrc.derivative(xc, p, work, dxc)
            a[:, k] = dxc[3 * i:3 * i + 3]
            others = np.delete(dxc, range(3 * i, 3 * i + 3))
            assert not others.any()
        np.testing.assert_array_equal(a, _observer_matrix(p["l"][i]))


def _loop_matrix(ctrl, loop, plant_lag=0.0):
    """Linear matrix of one loop of the block at hover, through its output, applied and
    derivative: loop 2 (z, thrust) or 3 (roll, torque).

    State [y, y', (a_a), y_hat, y_hat', f_hat, (u_m)]: the plant y'' = a_a, the acceleration
    of the actuator, a_a' = (a_cmd - a_a) / plant_lag (a_a = a_cmd when plant_lag is 0, and
    then no a_a), with a_cmd = T / m - g or tau_phi / I_x of the block's command; u_m, the
    block's lag model, only when its actuator_lag is > 0.  Affine, so the matrix is the
    difference of evaluations at unit deviations from hover.
    """
    p = _packed(ctrl)
    work = np.zeros(1, dtype=adrc.WORK_DTYPE)[0]
    att = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 1.0])
    model = ctrl.actuator_lag > 0.0
    lagged = plant_lag > 0.0
    n = 5 + lagged + model
    obs = 2 + lagged

    def acceleration(cmd):
        return cmd[0] / P.mass - P.gravity if loop == 2 else cmd[1] / P.ixx

    def rate(s):
        xm = np.zeros(12)
        xm[{2: 4, 3: 6}[loop]], xm[{2: 5, 3: 7}[loop]] = s[0], s[1]
        xc = np.zeros(adrc.N_STATE)
        xc[3 * loop:3 * loop + 3] = s[obs:obs + 3]
        if model:
            xc[adrc.OM + loop] = s[-1]
        cmd, v, aux, v_app = np.zeros(4), np.zeros(4), np.zeros(adrc.N_AUX), np.zeros(4)
        assert adrc.output(0.0, xc, xm, att, np.zeros(8), np.zeros((4, 4)), np.zeros(4),
                           np.zeros(4), np.zeros((4, 5)), np.zeros(4), p, work, cmd, v,
                           aux) == 0
        adrc.applied(xc, cmd, cmd.copy(), v, p, work, v_app)
        dxc = np.zeros(adrc.N_STATE)
        adrc.derivative(xc, p, work, dxc)
        a_cmd = acceleration(cmd)
        out = [s[1], s[2] if lagged else a_cmd]
        if lagged:
            out.append((a_cmd - s[2]) / plant_lag)
        out += list(dxc[3 * loop:3 * loop + 3])
        if model:
            out.append(dxc[adrc.OM + loop])
        return np.array(out)

    base = rate(np.zeros(n))
    np.testing.assert_allclose(base, 0.0, atol=1e-12)  # hover is an equilibrium
    return np.column_stack([rate(col) - base for col in np.eye(n)])


def _slowest_damping(a):
    poles = np.linalg.eigvals(a)
    return np.min(-poles.real / np.abs(poles))


def _closed_loop_x(ctrl):
    """One horizontal axis with an ideal inner loop: x'' = a_x, a_x the law of the packed gains."""
    p = _packed(ctrl)
    kp, kd, (l1, l2, l3) = p["kp"][0], p["kd"][0], p["l"][0]
    # state [x, x', x_hat, x_hat', f_hat]; a_x = -kp x_hat - kd x_hat' - f_hat (r = 0)
    a = np.array([0.0, 0.0, -kp, -kd, -1.0])
    return np.array([[0.0, 1.0, 0.0, 0.0, 0.0],
                     a,
                     [l1, 0.0, -l1, 1.0, 0.0],
                     np.array([l2, 0.0, -l2, 0.0, 1.0]) + a,
                     [l3, 0.0, -l3, 0.0, 0.0]])


@pytest.mark.parametrize("ctrl", DESIGNS)
def test_one_position_axis_closes_with_feedback_and_observer_poles_apart(ctrl):
    """Separation: the linear loop's characteristic polynomial is (s + w_c)^2 (s + w_o)^3.

    For z through the block's own functions (at level attitude the thrust realizes a_z at
    once) and for x with an ideal inner loop (x'' = a_x of the packed gains).
    """
    ctrl = dataclasses.replace(ctrl, actuator_lag=0.0)
    wc, wo = ctrl.position_bandwidth, ctrl.position_observer_bandwidth
    expected = np.poly([-wc, -wc, -wo, -wo, -wo])
    for a in (_loop_matrix(ctrl, 2), _closed_loop_x(ctrl)):
        np.testing.assert_allclose(np.poly(a), expected, rtol=1e-9)
    wc, wo = ctrl.attitude_bandwidth, ctrl.attitude_observer_bandwidth
    np.testing.assert_allclose(np.poly(_loop_matrix(ctrl, 3)),
                               np.poly([-wc, -wc, -wo, -wo, -wo]), rtol=1e-9)


@pytest.mark.parametrize("ctrl", DESIGNS)
def test_with_the_lag_modelled_the_observer_separates_from_the_lagged_loop(ctrl):
    """Plant input lag tau equal to the block's model: the estimation error is autonomous, so
    the poles are (s + w_o)^3, s = -1/tau (model minus actuator) and those of the lagged PD
    loop with exact estimates, tau s^3 + s^2 + k_d s + k_p."""
    tau = ctrl.actuator_lag
    for loop, (wc, wo) in ((2, ctrl.bandwidths()[2]), (3, ctrl.bandwidths()[3])):
        expected = np.polymul(np.poly([-wo, -wo, -wo, -1.0 / tau]),
                              [1.0, 1.0 / tau, 2 * wc / tau, wc * wc / tau])
        np.testing.assert_allclose(np.poly(_loop_matrix(ctrl, loop, tau)), expected,
                                   rtol=1e-8)


def test_an_unmodelled_motor_lag_destabilizes_the_attitude_loop_and_the_model_restores_it():
    """Roll at the defaults (w_c = 20, w_o = 100 rad/s) with the reference rotors' 30 ms lag.

    Without the model the observer cancels the lag's effect as a disturbance: poles at
    3.7 +- 37 j rad/s.  With it the slowest damping is 0.32, and 0.28 on a plant without lag
    (the model is then the mismatch); the position loop (w_c = 3, w_o = 15 rad/s) is stable
    either way.
    """
    ctrl = LinearADRC()
    tau = ctrl.actuator_lag
    assert tau == 0.03
    unmodelled = np.linalg.eigvals(_loop_matrix(dataclasses.replace(ctrl, actuator_lag=0.0),
                                                3, tau))
    assert np.max(unmodelled.real) == pytest.approx(3.69, abs=0.01)
    assert _slowest_damping(_loop_matrix(ctrl, 3, tau)) == pytest.approx(0.32, abs=0.005)
    assert _slowest_damping(_loop_matrix(ctrl, 3)) == pytest.approx(0.28, abs=0.005)
    for lag in (0.0, tau):
        for plant_lag in (0.0, tau):
            a = _loop_matrix(dataclasses.replace(ctrl, actuator_lag=lag), 2, plant_lag)
            assert np.max(np.linalg.eigvals(a).real) < -1.0


def test_observers_are_driven_by_the_input_after_the_actuators_limits(rng):
    ctrl = LinearADRC(actuator_lag=0.0)
    p = _packed(ctrl)
    work = np.zeros(1, dtype=adrc.WORK_DTYPE)[0]
    phi, theta, psi = 0.3, -0.2, 1.1
    xm = np.zeros(12)
    xm[[0, 2, 4, 6, 8, 10]] = 0.5, -0.4, 1.0, phi, theta, psi
    att = np.array([np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), np.sin(psi),
                    np.cos(psi)])
    ref = np.zeros((4, 5))
    ref[:, 0] = rng.normal(size=4)
    xc = rng.normal(size=adrc.N_STATE)
    cmd, v, aux, v_app = np.zeros(4), np.zeros(4), np.zeros(adrc.N_AUX), np.zeros(4)
    adrc.output(0.0, xc, xm, att, np.zeros(8), np.zeros((4, 4)), np.zeros(4), np.zeros(4),
                ref, np.zeros(4), p, work, cmd, v, aux)
    u_lim = cmd * np.array([0.5, 0.2, -0.1, 0.0])  # what the actuators gave
    adrc.applied(xc, cmd, u_lim, v, p, work, v_app)
    r3 = np.array([np.cos(phi) * np.sin(theta) * np.cos(psi) + np.sin(phi) * np.sin(psi),
                   np.cos(phi) * np.sin(theta) * np.sin(psi) - np.sin(phi) * np.cos(psi),
                   np.cos(phi) * np.cos(theta)])
    expected = np.concatenate([r3 * u_lim[0] / P.mass - [0, 0, P.gravity],
                               u_lim[1:] / [P.ixx, P.iyy, P.izz]])
    np.testing.assert_allclose(work["b0u"], expected, rtol=1e-14, atol=1e-14)
    # and the observers' rates carry exactly that input
    dxc = np.zeros(adrc.N_STATE)
    adrc.derivative(xc, p, work, dxc)
    om = adrc.OM
    e = work["y"] - xc[0:om:3]
    np.testing.assert_allclose(dxc[1:om:3], xc[2:om:3] + expected + p["l"][:, 1] * e,
                               rtol=1e-13)
    # with the lag model the observers read u_m, which moves towards that input
    lagged = LinearADRC()
    pl = _packed(lagged)
    adrc.derivative(xc, pl, work, dxc)
    np.testing.assert_allclose(dxc[1:om:3], xc[2:om:3] + xc[om:] + pl["l"][:, 1] * e,
                               rtol=1e-13)
    np.testing.assert_allclose(dxc[om:], (expected - xc[om:]) / lagged.actuator_lag,
                               rtol=1e-13)
    h = 0.002
    nxt = xc.copy()
    adrc.advance(nxt, pl, work, h)
    np.testing.assert_allclose(nxt[:om], xc[:om] + h * dxc[:om], rtol=1e-14, atol=1e-14)
    step = 1.0 - np.exp(-h / lagged.actuator_lag)
    np.testing.assert_allclose(nxt[om:], xc[om:] + step * (expected - xc[om:]), rtol=1e-14)
    adrc.derivative(xc, p, work, dxc)
    np.testing.assert_allclose(work["y"], xm[[0, 2, 4, 6, 8, 10]])
    # sampled: forward Euler of the same rates
    nxt = xc.copy()
    adrc.advance(nxt, p, work, h)
    np.testing.assert_allclose(nxt, xc + h * dxc, rtol=1e-15, atol=1e-15)


def test_a_constant_force_leaves_no_steady_error_and_f_hat_is_force_over_mass():
    """Hover step (1, -1, 2) m under a constant force: the ESO estimates F / m and the error
    goes to zero; SE(3), with no disturbance estimate or integral, keeps F / k_x."""
    force = (0.6, -0.45, 0.3)
    base = dict(disturbance=constant_disturbance(force=force), duration=15.0)
    r = simulate(experiment_config("hover", "adrc", **base))
    assert r.ok, r.message
    np.testing.assert_allclose(r.error[-1, :3], 0.0, atol=1e-6)
    f_hat = np.array([r.signals[f"control.f_{a}_hat"][-1] for a in "xyz"])
    np.testing.assert_allclose(f_hat, np.array(force) / P.mass, rtol=1e-6)
    # and the angle loops' disturbance estimates carry no torque at rest
    np.testing.assert_allclose([r.signals[f"control.f_{a}_hat"][-1] for a in LOOPS[3:]], 0.0,
                               atol=1e-6)

    r_se3 = simulate(experiment_config("hover", "se3", **base))
    assert r_se3.ok
    kx = CONTROLLERS["se3"].make()[0].position_gain
    np.testing.assert_allclose(-r_se3.error[-1, :3], np.array(force) / kx, rtol=1e-3)
    assert np.min(np.abs(r_se3.error[-1, :3])) > 0.03


@pytest.mark.parametrize("experiment", ["hover", "circle"])
def test_flies_the_papers_runs(experiment):
    r = simulate(experiment_config(experiment, "adrc", duration=20.0))
    assert r.ok, r.message
    assert np.max(np.abs(r.error[-1, :3])) < 3.0
    # The x observer follows the force: its error transfer from f is
    # s (s^2 + 3 w_o s + 3 w_o^2) / (s + w_o)^3, about 3 s / w_o, so on the paper's
    # disturbance (mostly 7 sin 0.5t N, the rest at 2 and 3 rad/s) the RMS error is a
    # fraction of the force's RMS (0.17 from the linear transfer at w_o = 15 rad/s).
    late = r.t > 5.0
    f_true = r.signals["disturbance.force_x"][late] / P.mass
    err = r.signals["control.f_x_hat"][late] - f_true
    assert np.sqrt(np.mean(err**2)) < 0.25 * np.sqrt(np.mean(f_true**2))


def test_the_yaw_loop_of_the_papers_hover_is_the_linear_loop():
    """On the paper plant (I_x = I_y, no yaw torque) yaw is y'' = u / I_z exactly, so with no
    lag model its IAE from pi/2 is that of (s + w_c)^2: 2 e0 / w_c; the lag model (the plant
    has no lag here) costs 1.3e-4 of it."""
    closed_form = 2 * (np.pi / 2) / LinearADRC().attitude_bandwidth
    for lag, rtol in ((0.0, 1e-12), (0.03, 2e-4)):
        r = simulate(experiment_config("hover", "adrc", actuator_lag=lag, duration=20.0))
        assert r.ok
        assert r.metrics.iae["psi"] == pytest.approx(closed_form, rel=rtol)
    assert r.metrics.iae["psi"] != pytest.approx(closed_form, rel=1e-5)


def test_flies_the_realistic_preset():
    sc = experiment_config("hover", "adrc", conditions="realistic", duration=10.0)
    r = simulate(dataclasses.replace(sc, record_every=10))
    assert r.ok, r.message
    assert np.max(np.abs(r.error[-1, :3])) < 0.3


@pytest.mark.parametrize("options,words", [
    ({"position_bandwidth": 0.0}, "must be > 0"),
    ({"attitude_observer_bandwidth": -5.0}, "must be > 0"),
    ({"position_observer_bandwidth": 1e200}, "overflow"),
    ({"max_tilt": 1.6}, "below pi/2"),
    ({"actuator_lag": -0.01}, "must be >= 0"),
    ({"model": "paper"}, "QuadrotorParams"),
])
def test_bad_options_are_refused(options, words):
    with pytest.raises(ConfigError, match=words):
        LinearADRC(**options)


def test_steps_where_the_discretization_is_unstable_are_refused():
    # sampled at 40 Hz: w_o h = 100 * 0.025 = 2.5 >= 2 for the attitude observers
    with pytest.raises(ConfigError, match=r"attitude_observer_bandwidth = 100.*w_o\*h = 2.5.*"
                                          r"above 50 Hz"):
        experiment_config("hover", "adrc", execution="sampled", control_rate=40.0)
    # 60 Hz: w_o h = 1.67 < 2 is accepted
    experiment_config("hover", "adrc", execution="sampled", control_rate=60.0)
    with pytest.raises(ConfigError, match="RK4 is unstable"):
        experiment_config("hover", "adrc", dt=0.04)
    # the lag model's pole -1/lag: 0.005 s / 0.0015 s = 3.3 > 2.785
    with pytest.raises(ConfigError, match=r"actuator_lag = 0.0015 s.*use dt < 0.004178 s"):
        experiment_config("hover", "adrc", actuator_lag=0.0015)
    experiment_config("hover", "adrc", actuator_lag=0.0015, execution="sampled",
                      control_rate=500.0)
    with pytest.raises(ConfigError, match="initial thrust"):
        experiment_config("hover", "adrc", initial=dataclasses.replace(
            experiment_config("hover", "adrc").initial, thrust=5.0))


def test_scenarios_with_the_adrc_round_trip_through_a_file():
    for sc in (experiment_config("circle", "adrc", position_bandwidth=2.5,
                                 attitude_observer_bandwidth=80.0),
               experiment_config("hover", "adrc", conditions="realistic")):
        assert loads_scenario(dump_scenario(sc)) == sc
