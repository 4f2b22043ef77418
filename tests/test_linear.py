"""The linear model of one translational axis against mathematics and the nonlinear loop.

With exact feedback linearization each translational axis is y'''' = v + d, so the closed loop
of state feedback, ESO and cancellation is linear: its transfer functions are checked against
their closed forms, the separation principle, numerical integration, and the compiled
nonlinear loop (paper hover, continuous execution).
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from quadeso import linear
from quadeso.actuators import reference_rotors
from quadeso.cli import main
from quadeso.disturbances import Disturbance, DisturbanceEntry
from quadeso.experiments import experiment_config
from quadeso.linear import AxisDesign, axis_matrices, gain_at, h2_norm
from quadeso.params import PAPER_QUADROTOR
from quadeso.signals import Channel, Sine
from quadeso.simulate import simulate
from quadeso.status import Status

OMEGA = 70.0
DESIGNS = [AxisDesign(omega=None, compensate=False), AxisDesign(),
           AxisDesign(estimated=True), AxisDesign(estimated=True, compensate=False)]


def test_sf_error_is_minus_one_over_s_plus_3_to_the_fourth():
    w = np.geomspace(0.01, 100.0, 50)
    got = gain_at(AxisDesign(omega=None, compensate=False), "d", "e", w)
    np.testing.assert_allclose(got, 1.0 / np.abs(1j * w + 3.0) ** 4, rtol=1e-10)
    # a force enters as d = F''/m: |E/(F/m)| = w^2 |E/D|
    got_a = gain_at(AxisDesign(omega=None, compensate=False), "a", "e", w)
    np.testing.assert_allclose(got_a, w**2 / np.abs(1j * w + 3.0) ** 4, rtol=1e-10)


@pytest.mark.parametrize("design", DESIGNS[1:], ids=lambda d: d.label)
def test_separation_principle_poles_are_controller_and_observer(design):
    # (s + 3)^4 of the state feedback times (s + omega)^5 of the ESO's error dynamics,
    # whether the SF acts on the true states or on the estimates.
    a, *_ = axis_matrices(design)
    want = np.polymul(np.poly([-3.0] * 4), np.poly([-OMEGA] * 5))
    np.testing.assert_allclose(np.poly(np.linalg.eigvals(a)), want, rtol=1e-8)


def test_eso_cancels_a_constant_and_a_ramp_disturbance_at_dc():
    # With the cancellation the error's response to d vanishes at low frequency like w^order
    # (the order-5 ESO estimates d exactly for a constant d); without it it is 1/81.
    w = np.array([1e-3, 2e-3])
    sf = gain_at(AxisDesign(omega=None, compensate=False), "d", "e", w)
    eso = gain_at(AxisDesign(), "d", "e", w)
    np.testing.assert_allclose(sf, 1.0 / 81.0, rtol=1e-5)
    assert eso[0] < 1e-3 * sf[0]
    assert eso[1] / eso[0] == pytest.approx(2.0, rel=1e-3)  # first order in w


@pytest.mark.parametrize("design", DESIGNS[1:], ids=lambda d: d.label)
def test_h2_norm_equals_the_integral_of_the_squared_gain(design):
    w = np.geomspace(1e-4, 1e5, 40001)
    for out in ("e", "v"):
        g2 = gain_at(design, "n", out, w) ** 2
        integral = np.trapezoid(g2 * w, np.log(w)) / math.pi  # (1/2 pi) int over R
        assert h2_norm(design, "n", out) == pytest.approx(math.sqrt(integral), rel=1e-3)


def test_transfer_function_object_matches_the_frequency_response():
    design = AxisDesign()
    g = linear.transfer(design, "a", "e")
    w = np.array([0.3, 3.0, 30.0])
    mag = np.abs(np.array([complex(g(1j * x)) for x in w]))
    np.testing.assert_allclose(mag, gain_at(design, "a", "e", w), rtol=1e-6)


# -- against the nonlinear loop ----------------------------------------------------------------

AMP, FREQ = 5.0, 2.0  # d = 5 sin 2t [m/s^4], added to v_x (entry 'linearized-input')


def sine_on_x() -> Disturbance:
    return Disturbance(tx=Channel(terms=(Sine(AMP, FREQ),)))


def hover(controller: str, duration: float):
    return simulate(experiment_config("hover", controller, disturbance=sine_on_x(),
                                      entry=DisturbanceEntry.LINEARIZED_INPUT,
                                      duration=duration))


@pytest.mark.parametrize(("controller", "design"), [
    ("sf", AxisDesign(omega=None, compensate=False)), ("sf-eso", AxisDesign())])
def test_predicted_sinusoid_iae_matches_the_simulation(controller, design):
    r = hover(controller, 40.0)
    assert r.status is Status.OK
    e = r.signals["reference.x"] - r.signals["plant.x"]
    # From t = 20 s (the step's transient has decayed by exp(-60)) over 12 half periods, where
    # the mean of |sin| is exactly 2/pi.
    window = 12 * math.pi / FREQ
    late = (r.t >= 20.0) & (r.t <= 20.0 + window)
    amplitude = gain_at(design, "d", "e", [FREQ])[0] * AMP
    assert np.max(np.abs(e[late])) == pytest.approx(amplitude, rel=1e-4)
    iae = np.trapezoid(np.abs(e[late]), r.t[late])
    assert iae == pytest.approx(linear.sinusoid_iae(design, AMP, FREQ, window), rel=2e-3)


def test_linear_model_reproduces_the_hover_step_of_the_nonlinear_loop():
    import control

    design = AxisDesign()
    r = hover("sf-eso", 10.0)
    ref = r.signals["reference.x"][0]
    # States relative to the set point: the chain from y = 0 at rest, the ESO from zero.
    x0 = np.zeros(9)
    x0[0] = -ref
    x0[4] = -ref
    sys = linear.axis_system(design)
    u = np.vstack([AMP * np.sin(FREQ * r.t), np.zeros_like(r.t)])
    resp = control.forced_response(sys, r.t, u, X0=x0)
    e_lin = resp.outputs[0]
    e_sim = r.signals["reference.x"] - r.signals["plant.x"]
    assert np.max(np.abs(e_sim - e_lin)) < 1e-4 * np.max(np.abs(e_sim))


# -- bandwidth suggestion ------------------------------------------------------------------


def test_rotor_authority_of_the_plus_frame_in_closed_form():
    rotors = reference_rotors()
    f_min, f_max = rotors.thrust_limits
    p = PAPER_QUADROTOR
    hover = p.mass * p.gravity / 4
    tau = 2 * rotors.arm_length * min(f_max - hover, hover - f_min)
    assert linear.rotor_authority() == pytest.approx(p.gravity * tau / p.ixx, rel=1e-12)


def test_suggestion_is_the_best_feasible_bandwidth_and_noise_lowers_it():
    quiet = linear.tradeoff(1e-4, 100.0)
    noisy = linear.tradeoff(1e-2, 100.0)
    for rows in (quiet, noisy):
        best = linear.suggest(rows)
        assert best.feasible
        assert all(r.total_rms >= best.total_rms for r in rows if r.feasible)
        # the noise-driven v grows with the bandwidth, so the feasible set is an interval
        v = [r.noise_v_rms for r in rows]
        assert all(b > a for a, b in itertools.pairwise(v))
    assert linear.suggest(noisy).omega < linear.suggest(quiet).omega
    assert linear.suggest(linear.tradeoff(10.0, 100.0)) is None  # 10 m of noise: nothing fits


def test_analyze_command_prints_json_and_refuses_a_reversed_band(capsys):
    assert main(["analyze", "--noise", "0.001", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["suggested_omega_q"] == linear.suggest(linear.tradeoff(1e-3, 100.0)).omega
    assert len(out["rows"]) == len(linear.DEFAULT_BANDWIDTHS)
    assert main(["analyze", "--band", "3", "1"]) == 2
    assert "lo <= hi" in capsys.readouterr().err
