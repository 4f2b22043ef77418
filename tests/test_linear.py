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
    # the transfer function's polynomial coefficients (slycot's conversion from the state
    # space) span many decades with the ESO's gains up to omega^5: a few digits go there
    np.testing.assert_allclose(mag, gain_at(design, "a", "e", w), rtol=1e-5)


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


# -- accuracy at high bandwidths, wide bands, and refusals of what is not finite ---------------


def closed_form_n(w: np.ndarray, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """G_ne(j w), G_nv(j w) of SF-ESO on the estimates, paper gains, order 5, from polynomials.

    The ESO's errors eps = x - xhat obey eps_i' = eps_{i+1} - beta_{i+1} (eps_0 + n), so
    eps_i = -n/p(s) sum_{j > i} beta_j s^(5 + i - j) with p = (s + omega)^5; then
    v = -k x + k eps[:4] + eps_4 and s^4 y = v give (s + 3)^4 y = k eps[:4] + eps_4:
    e = -y = n N/(p (s + 3)^4), N = sum_i k_i sum_{j > i} beta_j s^(5 + i - j) + beta_5 s^4,
    and v = s^4 y.
    """
    s = 1j * np.asarray(w, dtype=float)
    k = (81.0, 108.0, 54.0, 12.0)
    beta = [math.comb(5, i) * omega**i for i in range(1, 6)]
    num = beta[4] * s**4 + sum(k[i] * sum(beta[j - 1] * s ** (5 + i - j) for j in range(i + 1, 6))
                               for i in range(4))
    g_e = num / ((s + omega) ** 5 * (s + 3.0) ** 4)
    return g_e, -g_e * s**4


def closed_form_de(w: np.ndarray, omega: float) -> np.ndarray:
    """G_de(j w) of the same loop: eps from d enters at eps_4' = d', so eps_0 = s d/p and
    eps_i = (s^i + beta_1 s^(i-1) + ... + beta_i) eps_0; (s + 3)^4 y = k eps[:4] + eps_4."""
    s = 1j * np.asarray(w, dtype=float)
    k = (81.0, 108.0, 54.0, 12.0)
    beta = [1.0] + [math.comb(5, i) * omega**i for i in range(1, 6)]

    def chain(i):
        return sum(beta[j] * s ** (i - j) for j in range(i + 1))

    return -s * (sum(k[i] * chain(i) for i in range(4)) + chain(4)) / (
        (s + omega) ** 5 * (s + 3.0) ** 4)


def h2_by_quadrature(gain, omega: float) -> float:
    """sqrt((1/pi) int_0^inf |G(j w)|^2 dw), integrated on log-frequency with scipy's quad."""
    from scipy.integrate import quad

    def integrand(x):
        return abs(complex(gain(np.array([math.exp(x)]))[0])) ** 2 * math.exp(x)

    breaks = sorted({math.log(3.0), math.log(omega)})
    value, _ = quad(integrand, -40.0, 40.0, points=breaks, limit=500, epsabs=0.0, epsrel=1e-12)
    return math.sqrt(value / math.pi)


def test_the_closed_forms_match_the_state_space_model_at_a_moderate_bandwidth():
    w = np.geomspace(1e-2, 300.0, 46)  # above, |G_ne| < 1e-7 and the state space rounds off
    design = AxisDesign(omega=20.0, estimated=True)
    g_e, g_v = closed_form_n(w, 20.0)
    np.testing.assert_allclose(gain_at(design, "n", "e", w), np.abs(g_e), rtol=1e-9)
    np.testing.assert_allclose(gain_at(design, "n", "v", w), np.abs(g_v), rtol=1e-9)
    np.testing.assert_allclose(gain_at(design, "d", "e", w), np.abs(closed_form_de(w, 20.0)),
                               rtol=1e-9)


@pytest.mark.parametrize("omega", [5.0, 20.0, 200.0, 1000.0])
def test_h2_norm_matches_the_integral_of_the_closed_form_to_1e_6(omega):
    # The Lyapunov equation of the loop's own states gave n -> e 2 % high at 200 rad/s and
    # 35 times at 1000 (d -> e 2e-4 low at 1000).
    design = AxisDesign(omega=omega, estimated=True)
    want = {("n", "e"): h2_by_quadrature(lambda w: closed_form_n(w, omega)[0], omega),
            ("n", "v"): h2_by_quadrature(lambda w: closed_form_n(w, omega)[1], omega),
            ("d", "e"): h2_by_quadrature(lambda w: closed_form_de(w, omega), omega)}
    for (inp, out), value in want.items():
        assert h2_norm(design, inp, out) == pytest.approx(value, rel=1e-6), (inp, out)


@pytest.mark.parametrize("design", [AxisDesign(omega=1000.0),
                                    AxisDesign(omega=1000.0, estimated=True),
                                    AxisDesign(omega=1000.0, estimated=True, compensate=False),
                                    AxisDesign(omega=1000.0, estimated=True, order=6)],
                         ids=lambda d: f"{d.label} order {d.order}")
def test_h2_norm_at_1000_rad_s_equals_the_integral_of_the_squared_gain(design):
    # Every variant of the loop (the old Lyapunov solution was off by 10 to 80 times here).
    w = np.geomspace(1e-6, 1e9, 30001)
    for inp in ("n", "d"):
        g2 = gain_at(design, inp, "e", w) ** 2
        integral = math.sqrt(np.trapezoid(g2 * w, np.log(w)) / math.pi)
        assert h2_norm(design, inp, "e") == pytest.approx(integral, rel=1e-5), inp


def test_h2_norm_refuses_an_unstable_loop_and_a_norm_beyond_double_precision():
    from quadeso.errors import ConfigError

    with pytest.raises(ConfigError, match="unstable"):  # s^4 + s^3 + s^2 + s + 1
        h2_norm(AxisDesign(k=(1.0, 1.0, 1.0, 1.0), omega=20.0), "n", "e")
    fast = AxisDesign(omega=1e5, estimated=True)
    with pytest.raises(ConfigError, match="double precision"):  # it came out 90 times too big
        h2_norm(fast, "n", "e")
    want = h2_by_quadrature(lambda w: closed_form_n(w, 1e5)[1], 1e5)
    assert h2_norm(fast, "n", "v") == pytest.approx(want, rel=1e-9)  # no cancellation there


def dense_peak(design: AxisDesign, band: tuple[float, float]) -> float:
    return float(gain_at(design, "a", "e", np.geomspace(*band, 200_001)).max())


@pytest.mark.parametrize("band", [(0.5, 3.0), (0.05, 50.0), (1e-3, 1e3), (1e-2, 1e4)])
def test_worst_frequency_of_the_band_matches_a_dense_grid(band):
    # 64 points over the band missed the peak by 0.04 % on (0.5, 3) and 2 % on 6 decades
    # (the widest the command line takes).
    omegas = (5.0, 23.254, 70.0, 200.0)
    rows = linear.tradeoff(1e-3, band=band, omegas=omegas)
    for omega, row in zip(omegas, rows, strict=True):
        design = AxisDesign(omega=omega, estimated=True)
        dense = dense_peak(design, band)
        assert dense * (1 - 1e-12) <= row.rejection <= dense * (1 + 1e-6), omega
        w, g = linear.peak_gain(design, "a", "e", band)
        assert g == row.rejection and band[0] <= w <= band[1]
        assert gain_at(design, "a", "e", [w])[0] == pytest.approx(g, rel=1e-14)


def test_peak_gain_of_a_single_frequency_and_an_interior_peak():
    design = AxisDesign(omega=None, compensate=False)  # |G_ae| = w^2/(w^2 + 9)^2
    w, g = linear.peak_gain(design, "a", "e", (0.1, 100.0))
    assert w == pytest.approx(3.0, rel=1e-9)  # where d/du u/(u + 9)^2 = (9 - u)/(u + 9)^3 = 0
    assert g == pytest.approx(1.0 / 36.0, rel=1e-15)
    assert linear.peak_gain(design, "a", "e", (2.0, 2.0)) == (2.0, float(
        gain_at(design, "a", "e", [2.0])[0]))


@pytest.mark.parametrize(("kwargs", "quantity", "named"), [
    (dict(noise=1e-3, band=(1e200, 1e201)), "rejection", "band = (1e+200, 1e+201)"),
    (dict(noise=1e308), "noise_v_rms", "noise = 1e+308, rate = 100"),
    (dict(noise=1e308, rate=1.0), "noise_rms", "noise = 1e+308, rate = 1"),
])
def test_tradeoff_refuses_a_quantity_that_is_not_finite(kwargs, quantity, named):
    import warnings

    from quadeso.errors import ConfigError

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refused once, without numpy's warnings
        with pytest.raises(linear.TradeoffOverflowError) as err:
            linear.tradeoff(**kwargs)
    assert isinstance(err.value, ConfigError)
    assert err.value.quantity == quantity and err.value.omega == linear.DEFAULT_BANDWIDTHS[0]
    assert not math.isfinite(err.value.value)
    assert named in str(err.value) and linear.ROW_QUANTITIES[quantity][0] in str(err.value)
    assert err.value.inputs == linear.ROW_QUANTITIES[quantity][1]
    spelled = err.value.describe(lambda name: f"--{name}")
    assert spelled.endswith(", ".join(f"--{n}" for n in err.value.inputs))


def test_suggest_refuses_rows_that_are_not_finite():
    from dataclasses import replace

    from quadeso.errors import ConfigError

    rows = linear.tradeoff(1e-3)
    for field, value in (("total_rms", math.nan), ("noise_v_rms", math.inf)):
        bad = list(rows)
        bad[3] = replace(bad[3], **{field: value})
        with pytest.raises(ConfigError, match=f"{field}.* at omega_q = {bad[3].omega:g}"):
            linear.suggest(bad)
    assert linear.suggest(rows).feasible
