"""The loop linearized at hover and its margins, against closed forms and the nonlinear loop."""

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from quadeso.blocks.control import CONTROLLERS
from quadeso.blocks.estimation import EsoSettings
from quadeso.experiments import experiment_config
from quadeso.linearize import COMMAND, UnstableLoopError, delay_line, linearize
from quadeso.margins import frequency_grid, loop_margins, margins, one_channel

PAPER_K = (81.0, 108.0, 54.0, 12.0)


def thrust_loop(model):
    return one_channel(model.loop_at_input(), COMMAND.index("thrust"))


def closed_form_margins(num, den):
    """Gain and phase margins, crossovers and delay margin of num/den by root finding."""
    def at(w):
        s = 1j * w
        return np.polyval(num, s) / np.polyval(den, s)

    w = np.geomspace(1e-3, 1e3, 200001)
    l_jw = at(w)
    imag = l_jw.imag
    phase_x = [brentq(lambda x: at(x).imag, w[i], w[i + 1])
               for i in np.flatnonzero(np.sign(imag[:-1]) != np.sign(imag[1:]))
               if l_jw.real[i] < 0]
    gains = [1.0 / abs(at(x)) for x in phase_x]
    mag = np.abs(l_jw) - 1.0
    gain_x = [brentq(lambda x: abs(at(x)) - 1.0, w[i], w[i + 1])
              for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))]
    pm = [math.degrees((np.angle(at(x)) + math.pi) % (2 * math.pi)) for x in gain_x]
    delay = min(math.radians(p) / x for p, x in zip(pm, gain_x, strict=True))
    ms = float(np.max(np.abs(1.0 / (1.0 + l_jw))))
    return gains, min(pm), delay, ms


# ------------------------------------------------------------------------------------------
# Closed forms


def test_the_sf_thrust_loop_is_the_closed_form_of_the_double_integrator_extension():
    # At hover z'' = dT / m; SF with the dynamic extension sends zeta with
    # zeta'' = -m (k0 z + k1 z') - k2 (zeta - m g) - k3 zeta', so cut at the thrust
    # L(s) = (k1 s + k0) / (s^2 (s^2 + k3 s + k2)), and 1 + L = (s + 3)^4 with the paper's K.
    model = linearize(experiment_config("hover", "sf"))
    assert model.stable() and model.mismatch < 1e-6
    k0, k1, k2, k3 = PAPER_K
    num, den = [k1, k0], [1.0, k3, k2, 0.0, 0.0]
    w = np.geomspace(0.05, 50.0, 40)
    got = thrust_loop(model).frequency_response(w).complex
    want = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    np.testing.assert_allclose(got, want, rtol=1e-5)
    m = loop_margins(thrust_loop(model), "input thrust")
    gains, pm, delay, ms = closed_form_margins(num, den)
    assert gains == [pytest.approx(5.0, rel=1e-9)]  # |L| = 1/5 at w^2 = 45
    assert m.gain_margin == pytest.approx(5.0, rel=1e-5)
    assert m.gain_margin_low == 0.0
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-5)
    assert m.delay_margin_s == pytest.approx(delay, rel=1e-3)
    assert m.ms == pytest.approx(ms, rel=1e-3)


def test_the_pid_altitude_loop_is_a_pid_on_a_double_integrator():
    # T = m (g + K_p e + K_i int e + K_d e'), z'' = dT / m: L = (K_d s^2 + K_p s + K_i) / s^3,
    # conditionally stable: both an upper and a lower gain margin.
    sc = experiment_config("hover", "pid")
    wp = sc.controller.position_bandwidth
    kd, kp, ki = 3 * wp, 3 * wp**2, wp**3
    model = linearize(sc)
    num, den = [kd, kp, ki], [1.0, 0.0, 0.0, 0.0]
    w = np.geomspace(0.05, 50.0, 40)
    got = thrust_loop(model).frequency_response(w).complex
    np.testing.assert_allclose(got, np.polyval(num, 1j * w) / np.polyval(den, 1j * w),
                               rtol=1e-5)
    m = loop_margins(thrust_loop(model), "input thrust")
    gains, pm, delay, _ = closed_form_margins(num, den)
    assert math.isinf(m.gain_margin) and not any(g > 1 for g in gains)
    assert m.gain_margin_low == pytest.approx(max(g for g in gains if g < 1), rel=1e-5)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-5)
    assert m.delay_margin_s == pytest.approx(delay, rel=1e-3)


def test_the_disk_margin_guarantees_what_it_says():
    model = linearize(experiment_config("hover", "sf"))
    m = loop_margins(thrust_loop(model), "input thrust")
    # inside the disk's gain range the loop is stable, and it lies inside the classical one
    assert 1.0 < m.disk_gain < m.gain_margin
    assert 0.0 < m.disk_phase_deg < m.phase_margin_deg
    a = m.disk_margin
    assert m.disk_gain == pytest.approx((1 + a / 2) / (1 - a / 2))
    # the disk margin is 1 / max |S - T| / 2 ... as python-control's balanced sensitivity
    loop = thrust_loop(model)
    w = frequency_grid(loop)
    l_jw = loop.frequency_response(w).complex
    assert a == pytest.approx(1.0 / np.max(np.abs((1 - l_jw) / (1 + l_jw) / 2)), rel=1e-3)


# ------------------------------------------------------------------------------------------
# Every controller, with no code of its own


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_linearizes_and_its_split_gives_the_loop_back(name):
    model = linearize(experiment_config("hover", name))
    assert model.mismatch < 1e-6 and model.trim_residual < 1e-6
    assert model.stable()
    rows = margins(model)
    assert [r.cut for r in rows][:5] == [f"input {c}" for c in COMMAND] + ["input all"]
    for r in rows:
        assert r.gain_margin > 1.0 and r.gain_margin_low < 1.0, r
        assert r.ms >= 1.0 - 1e-4 and r.delay_margin_s > 0.0, r  # |S| -> 1 at high w
        # a cut in all channels at once guarantees no more than any one channel
    at_once = next(r for r in rows if r.cut == "input all")
    assert at_once.disk_margin <= min(r.disk_margin for r in rows[:4]) * (1 + 1e-3)


def test_an_unstable_loop_is_linearized_but_has_no_margins():
    # 0.5 s of measurement delay: far beyond the attitude loops' delay margin (about 0.1 s);
    # the still hover rests at its (unstable) equilibrium, which the model's poles show
    sc = experiment_config("hover", "sf", execution="sampled", control_rate=100.0, dt=0.002,
                           measurement_delay=50)
    model = linearize(sc)
    assert not model.stable()
    assert np.max(np.abs(model.closed_loop_poles())) > 1.0
    with pytest.raises(UnstableLoopError, match=r"unstable at hover.*no margins"):
        margins(model)


# ------------------------------------------------------------------------------------------
# Observers: the separation principle and what it does not promise


def test_the_observer_keeps_the_closed_loop_poles_but_not_the_margins():
    true = linearize(experiment_config("hover", "sf"))
    est = linearize(experiment_config("hover", "sf", feedback="estimated"))
    # separation: the closed loop's poles are the state feedback's and the observer's
    p_true = true.closed_loop_poles()
    p_est = est.closed_loop_poles()
    for p in p_true:
        assert np.min(np.abs(p_est - p)) < 2e-2 * max(1.0, abs(p))
    observer = est.controller.nstates - true.controller.nstates
    assert len(p_est) == len(p_true) + observer
    # cut at the plant input the observer sees the controller's own command, not the plant's
    # input, so the loop is not the state feedback's: its gain and delay margins shrink
    m_true = loop_margins(thrust_loop(true), "input thrust")
    m_est = loop_margins(thrust_loop(est), "input thrust")
    assert m_est.gain_margin < m_true.gain_margin
    assert m_est.delay_margin_s < m_true.delay_margin_s


# ------------------------------------------------------------------------------------------
# Sampled execution


def test_discrete_margins_agree_with_a_direct_frequency_sweep():
    sc = experiment_config("hover", "sf", execution="sampled", control_rate=50.0, dt=0.002)
    model = linearize(sc)
    assert model.dt == pytest.approx(0.02)
    loop = thrust_loop(model)
    m = loop_margins(loop, "input thrust")
    a, b, c, d = (np.asarray(x) for x in control.ssdata(loop))
    h = model.dt

    def at(w):
        z = np.exp(1j * w * h)
        return complex((c @ np.linalg.solve(z * np.eye(len(a)) - a, b) + d)[0, 0])

    w = np.linspace(1e-3, math.pi / h * 0.999, 20001)
    vals = np.array([at(x) for x in w])
    mag = np.abs(vals) - 1.0
    i = np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]
    wgc = brentq(lambda x: abs(at(x)) - 1.0, w[i], w[i + 1])
    pm = math.degrees((np.angle(at(wgc)) + math.pi) % (2 * math.pi))
    j = next(k for k in np.flatnonzero(np.sign(vals.imag[:-1]) != np.sign(vals.imag[1:]))
             if vals.real[k] < 0)
    wpc = brentq(lambda x: at(x).imag, w[j], w[j + 1])
    assert m.gain_margin == pytest.approx(1.0 / abs(at(wpc)), rel=1e-4)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-4)
    assert m.delay_margin_s == pytest.approx(math.radians(pm) / wgc, rel=1e-3)
    # sampling at 50 Hz costs margin against the continuous loop; at 1 kHz almost none
    cont = loop_margins(thrust_loop(linearize(experiment_config("hover", "sf"))), "c")
    fast = loop_margins(thrust_loop(linearize(experiment_config(
        "hover", "sf", execution="sampled", control_rate=1000.0, dt=0.001))), "f")
    assert m.phase_margin_deg < fast.phase_margin_deg
    assert fast.phase_margin_deg == pytest.approx(cont.phase_margin_deg, rel=0.01)


def test_a_measurement_delay_is_a_delay_line_in_the_model():
    sc = experiment_config("hover", "sf", execution="sampled", control_rate=100.0, dt=0.002)
    plain = linearize(sc)
    delayed = linearize(sc.with_(measurement_delay=3))
    assert delayed.delay == 3
    w = np.geomspace(0.1, 100.0, 20)
    a = thrust_loop(plain).frequency_response(w).complex
    b = thrust_loop(delayed).frequency_response(w).complex
    np.testing.assert_allclose(b, a * np.exp(-1j * w * 3 * plain.dt), rtol=1e-6, atol=1e-9)
    line = delay_line(2, 3, 0.01)
    np.testing.assert_allclose(control.forced_response(
        line, U=np.array([[1.0, 0, 0, 0, 0], [0, 2.0, 0, 0, 0]])).outputs,
        [[0, 0, 0, 1.0, 0], [0, 0, 0, 0, 2.0]])


# ------------------------------------------------------------------------------------------
# Against the nonlinear loop


# ------------------------------------------------------------------------------------------
# Against the nonlinear loop


@pytest.mark.parametrize("name", ["sf", "pid", "sf-eso"])
def test_the_simulated_loop_fails_at_the_delay_the_linear_loop_predicts(name):
    from quadeso.robustness import linear_delay_limit, nonlinear_delay_limit

    rate = 200.0
    sc = experiment_config("hover", name, execution="sampled", control_rate=rate, dt=0.005)
    d = linear_delay_limit(linearize(sc))
    assert 3 <= d <= 100
    assert nonlinear_delay_limit(sc, max(d - 8, 0), d + 8) == pytest.approx(d, abs=1)
    # the continuous loop's common delay margin, in samples, within a sample and the hold's
    cont = next(r for r in margins(linearize(experiment_config("hover", name)))
                if r.cut == "input all")
    assert cont.delay_margin_s * rate == pytest.approx(d, abs=1.5)


def test_the_common_gain_limits_of_the_linear_loop_are_its_gain_margins():
    from quadeso.robustness import linear_gain_limits

    model = linearize(experiment_config("hover", "sf"))
    low, high = linear_gain_limits(model)
    # the thrust loop's gain margin 5 bounds from above, the attitude loops' 0.2 from below
    assert high == pytest.approx(5.0, rel=1e-5) and low == pytest.approx(0.2, rel=1e-5)


def test_the_lqr_loop_is_k_times_its_model_and_keeps_kalmans_margins():
    # u = u_hover - K x at hover: cut at the plant input the loop is K (sI - A)^-1 B of the
    # model it was designed on, and the return difference inequality of LQR (diagonal R)
    # guarantees each channel a gain margin of [1/2, inf) and a phase margin of 60 deg
    sc = experiment_config("hover", "lqr")
    design = sc.controller.design(sc.plant)
    model = linearize(sc)
    want = control.ss(design.a, design.b, design.gain, np.zeros((4, 4)))
    w = np.geomspace(0.05, 100.0, 30)
    np.testing.assert_allclose(model.loop_at_input().frequency_response(w).complex,
                               want.frequency_response(w).complex, rtol=1e-5, atol=1e-4)
    for r in margins(model)[:4]:
        assert math.isinf(r.gain_margin) and r.gain_margin_low <= 0.5 + 1e-9, r
        assert r.phase_margin_deg >= 60.0 - 1e-6, r


def test_a_delayed_sampled_run_loads_its_compiled_loop_from_the_command_line(capsys):
    from quadeso.cli import main

    code = main(["simulate", "--controller", "sf", "--execution", "sampled", "--control-rate",
                 "100", "--measurement-delay", "5", "--duration", "1", "--metrics-only"])
    assert code == 0, capsys.readouterr().err


def test_the_se3_thrust_loop_is_a_pd_on_the_mass():
    # f = (-k_x e_x - k_v e_v + m g e3) . R e3: at hover dT = -k_x z - k_v z', z'' = dT / m
    sc = experiment_config("hover", "se3")
    kx, kv, m = sc.controller.position_gain, sc.controller.velocity_gain, sc.plant.mass
    w = np.geomspace(0.05, 50.0, 40)
    got = thrust_loop(linearize(sc)).frequency_response(w).complex
    np.testing.assert_allclose(got, (kv * 1j * w + kx) / (m * (1j * w) ** 2), rtol=1e-5)


def test_the_adrc_altitude_loop_is_its_eso_and_pd_on_a_double_integrator():
    # a_z = -(k_p y_hat + k_d y_hat' + f_hat) from the third-order ESO driven by z and by a_z
    # through the model of the motors' lag, u_m' = (a_z - u_m) / tau; T = m (g + a_z),
    # z'' = dT / m: cut at the thrust, L = -K(s) / s^2
    sc = experiment_config("hover", "adrc")
    c = sc.controller
    wc, wo, tau = c.position_bandwidth, c.position_observer_bandwidth, c.actuator_lag
    f = np.array([[wc**2, 2 * wc, 1.0]])
    l_o = np.array([[3 * wo], [3 * wo**2], [wo**3]])
    a = np.zeros((4, 4))  # [y_hat, y_hat', f_hat, u_m]
    a[0, 1] = a[1, 2] = 1.0
    a[:3, 0] -= l_o[:, 0]
    a[1, 3] = 1.0
    a[3, :3] = -f[0] / tau
    a[3, 3] = -1.0 / tau
    b = np.vstack([l_o, [[0.0]]])
    k = control.ss(a, b, np.hstack([-f, [[0.0]]]), 0)
    w = np.geomspace(0.05, 50.0, 40)
    want = -k.frequency_response(w).complex / (1j * w) ** 2
    got = thrust_loop(linearize(sc)).frequency_response(w).complex
    np.testing.assert_allclose(got, want, rtol=1e-5)


def test_the_loop_at_v_is_the_chain_of_integrators_and_the_torque_cut_is_the_same_loop():
    from quadeso.margins import linearized_input_margins

    sf = experiment_config("hover", "sf")
    rows = {r.cut: r for r in margins(linearize(sf))}
    assert [c for c in rows if c.startswith("v ")] == ["v x", "v y", "v z"]
    # SF on the true states: L_v = (k3 s^3 + k2 s^2 + k1 s + k0) / s^4, 1 + L_v = (s + 3)^4
    k0, k1, k2, k3 = PAPER_K
    gains, pm, delay, _ = closed_form_margins([k3, k2, k1, k0], [1.0, 0, 0, 0, 0])
    assert rows["v x"].phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert rows["v x"].delay_margin_s == pytest.approx(delay, rel=1e-6)
    assert rows["v x"].gain_margin_low == pytest.approx(max(gains), rel=1e-6)
    # at hover the roll torque reaches y'''' through a static, invertible map: cutting at
    # tau_phi (the numerical linearization) is cutting at v_y (the one-axis model)
    for name in ("gain_margin_low", "phase_margin_deg", "delay_margin_s", "disk_margin"):
        assert getattr(rows["input tau_phi"], name) == pytest.approx(
            getattr(rows["v y"], name), rel=1e-4), name
    # an observer in the loop: the margins at v shrink with estimated states, and come back
    # with the observer's bandwidth (loop transfer recovery: the chain has no zeros)
    est = linearized_input_margins(experiment_config("hover", "sf", feedback="estimated"))[0]
    fast = linearized_input_margins(experiment_config(
        "hover", "sf", feedback="estimated", eso=EsoSettings(omega_q=300.0)))[0]
    assert est.phase_margin_deg < fast.phase_margin_deg < rows["v x"].phase_margin_deg
    assert fast.phase_margin_deg == pytest.approx(rows["v x"].phase_margin_deg, rel=0.01)
    assert est.delay_margin_s < fast.delay_margin_s
    assert linearized_input_margins(experiment_config("hover", "pid")) == []
