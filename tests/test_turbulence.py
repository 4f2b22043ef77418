"""Dryden turbulence (MIL-HDBK-1797 low altitude): scales, spectra, exact sampling, checks."""

import math

import numpy as np
import pytest
import scipy.signal

from quadeso.errors import ConfigError
from quadeso.turbulence import (
    Dryden,
    discretize,
    dryden_advance,
    dryden_output,
    dryden_start,
    realize,
    scales,
    spectrum,
    state_space,
)

FT = 0.3048
# The long-run scenario: hovering at 10 m in a 5 m/s mean wind (W20 = 5 m/s), sampled at 100 Hz.
ALT, W20, V = 10.0, 5.0, 5.0
CASE = Dryden(altitude=ALT, wind_speed_20ft=W20)
N_LONG = 400_000


def handbook(h_ft, w20):
    """(L [m], sigma [m/s]) from the MIL-HDBK-1797 low-altitude formulas, h in feet."""
    base = 0.177 + 0.000823 * h_ft
    l_u_ft = h_ft / base**1.2
    sigma_w = 0.1 * w20
    sigma_u = sigma_w / base**0.4
    return (np.array([l_u_ft, l_u_ft / 2.0, h_ft / 2.0]) * FT,
            np.array([sigma_u, sigma_u, sigma_w]))


def handbook_phi(length, sigma, v, omega):
    """One-sided Phi(omega) [(m/s)^2/(rad/s)] of MIL-HDBK-1797, written out per axis."""
    lu, lv, lw = length
    su, sv, sw = sigma
    phi_u = su**2 * 2 * lu / (math.pi * v) / (1 + (lu * omega / v) ** 2)
    phi_v = (sv**2 * 2 * lv / (math.pi * v) * (1 + 12 * (lv * omega / v) ** 2)
             / (1 + 4 * (lv * omega / v) ** 2) ** 2)
    phi_w = (sw**2 * 2 * lw / (math.pi * v) * (1 + 12 * (lw * omega / v) ** 2)
             / (1 + 4 * (lw * omega / v) ** 2) ** 2)
    return np.stack([phi_u, phi_v, phi_w], axis=-1)


_SERIES = {}


def long_series(h):
    """A seeded stationary series of N_LONG samples at period h (computed once per h)."""
    if h not in _SERIES:
        _SERIES[h] = realize(discretize(CASE, V, h), N_LONG, np.random.default_rng(20240611))
    return _SERIES[h]


def compiled_series(filt, n, rng):
    """The series of the compiled per-step functions called from Python."""
    state, tmp, out = np.zeros(6), np.zeros(6), np.zeros(3)
    series = np.empty((n, 3))
    dryden_start(filt.p0chol, rng.standard_normal(6), state)
    dryden_output(filt.c, state, out)
    series[0] = out
    for k in range(1, n):
        dryden_advance(filt.ad, filt.chol, rng.standard_normal(6), state, tmp)
        assert state[1] == 0.0  # the padded state of the u axis stays identically zero
        dryden_output(filt.c, state, out)
        series[k] = out
    return series


# --- scales ---------------------------------------------------------------------------------


def test_scales_at_20ft_match_hand_computed_handbook_values():
    length, sigma = scales(Dryden(altitude=20 * FT, wind_speed_20ft=10.0))
    # By hand: 0.177 + 0.000823 * 20 = 0.19346; 20 / 0.19346^1.2 = 143.589 ft; 0.19346^-0.4
    # = 1.92914.
    np.testing.assert_allclose(length, [143.589 * FT, 71.794 * FT, 10.0 * FT], rtol=1e-4)
    np.testing.assert_allclose(sigma, [1.92914, 1.92914, 1.0], rtol=1e-5)


@pytest.mark.parametrize("h_ft", [10.0, 20.0, 100.0, 500.0, 999.0])
def test_scales_follow_the_low_altitude_formulas(h_ft):
    length, sigma = scales(Dryden(altitude=h_ft * FT, wind_speed_20ft=7.0))
    want_l, want_s = handbook(h_ft, 7.0)
    np.testing.assert_allclose(length, want_l, rtol=1e-12)
    np.testing.assert_allclose(sigma, want_s, rtol=1e-12)
    assert length[0] == pytest.approx(2 * length[1], rel=1e-14)  # L_u = 2 L_v
    assert 2 * length[2] == pytest.approx(h_ft * FT, rel=1e-12)  # 2 L_w = h


def test_scales_upper_limit_1000ft_and_10ft_clamp():
    # At 1000 ft the base 0.177 + 0.823 is 1: L_u = 1000 ft, L_v = L_w = 500 ft, isotropic sigma.
    length, sigma = scales(Dryden(altitude=304.8, wind_speed_20ft=10.0))
    np.testing.assert_allclose(length, [304.8, 152.4, 152.4], rtol=1e-12)
    np.testing.assert_allclose(sigma, [1.0, 1.0, 1.0], rtol=1e-12)
    with pytest.raises(ConfigError, match="1000 ft"):
        Dryden(altitude=304.81)
    # Below 10 ft everything is evaluated at 10 ft; above it the scales change.
    at_10ft = scales(Dryden(altitude=10 * FT, wind_speed_20ft=10.0))
    for low in (0.0, 1.0, 3.0):
        got = scales(Dryden(altitude=low, wind_speed_20ft=10.0))
        np.testing.assert_array_equal(got[0], at_10ft[0])
        np.testing.assert_array_equal(got[1], at_10ft[1])
    assert scales(Dryden(altitude=3.2, wind_speed_20ft=10.0))[0][2] > at_10ft[0][2]


def test_overrides_and_zero_intensity():
    d = Dryden(altitude=50.0, wind_speed_20ft=3.0, sigma=(0.3, 0.2, 0.1), length=(40, 20, 10))
    length, sigma = scales(d)
    np.testing.assert_array_equal(length, [40.0, 20.0, 10.0])
    np.testing.assert_array_equal(sigma, [0.3, 0.2, 0.1])
    # Default W20 = 0: no turbulence, every array zero, a zero series.
    calm = Dryden()
    assert not scales(calm)[1].any()
    f = discretize(calm, 3.0, 0.01)
    for x in (f.ad, f.chol, f.c, f.p0chol):
        assert x.shape[0] == 3 and not x.any()
    assert not realize(f, 50, np.random.default_rng(0)).any()
    # One axis switched off by an explicit zero intensity.
    f = discretize(Dryden(altitude=5.0, sigma=(0.5, 0.0, 0.5)), 3.0, 0.01)
    assert not (f.ad[1].any() or f.chol[1].any() or f.c[1].any() or f.p0chol[1].any())
    y = realize(f, 100, np.random.default_rng(0))
    assert not y[:, 1].any() and y[:, 0].std() > 0 and y[:, 2].std() > 0


# --- the filters ----------------------------------------------------------------------------


def test_state_space_has_the_handbook_spectra():
    """|C (jw - A)^-1 B|^2 / pi is the handbook Phi(omega) (unit white noise, PSD convention)."""
    omega = np.logspace(-3, 2, 60)
    length, sigma = scales(CASE)
    want = handbook_phi(length, sigma, V, omega)
    a, b, c = state_space(CASE, V)
    got = np.empty_like(want)
    for axis in range(3):
        for k, w in enumerate(omega):
            g = c[axis] @ np.linalg.solve(1j * w * np.eye(2) - a[axis], b[axis])
            got[k, axis] = abs(g) ** 2 / math.pi
    np.testing.assert_allclose(got, want, rtol=1e-10)
    np.testing.assert_allclose(spectrum(CASE, V, omega), want, rtol=1e-12)
    # The normalisation of the convention: int_0^inf Phi d omega = sigma^2.
    x = np.logspace(-8, 6, 200_001)
    area = np.trapezoid(spectrum(CASE, V, x), x, axis=0)
    np.testing.assert_allclose(area, sigma**2, rtol=2e-3)
    # Airspeeds below airspeed_min are floored.
    np.testing.assert_array_equal(spectrum(CASE, 0.2, omega), spectrum(CASE, 1.0, omega))


def test_stationary_start_solves_lyapunov_and_stays_stationary():
    h = 0.01
    f = discretize(CASE, V, h)
    a, b, c = state_space(CASE, V)
    _, sigma = scales(CASE)
    for axis in range(3):
        p = f.p0chol[axis] @ f.p0chol[axis].T
        bb = np.outer(b[axis], b[axis])
        residual = a[axis] @ p + p @ a[axis].T + bb
        assert np.abs(residual).max() <= 1e-12 * np.abs(bb).max()
        assert c[axis] @ p @ c[axis] == pytest.approx(sigma[axis] ** 2, rel=1e-10)
        q = f.chol[axis] @ f.chol[axis].T  # one exact step keeps the covariance P
        np.testing.assert_allclose(f.ad[axis] @ p @ f.ad[axis].T + q, p, rtol=1e-9,
                                   atol=1e-12 * np.abs(p).max())
    # The compiled start draws from P: sample covariance of 20000 starts within 5 standard
    # errors, sqrt((P_ii P_jj + P_ij^2) / N), of every element.
    n = 20_000
    rng = np.random.default_rng(5)
    states = np.empty((n, 6))
    for k in range(n):
        dryden_start(f.p0chol, rng.standard_normal(6), states[k])
    assert not states[:, 1].any()
    for axis, m in enumerate((1, 2, 2)):
        p = (f.p0chol[axis] @ f.p0chol[axis].T)[:m, :m]
        x = states[:, 2 * axis:2 * axis + m]
        got = x.T @ x / n
        se = np.sqrt((np.outer(np.diag(p), np.diag(p)) + p**2) / n)
        assert np.all(np.abs(got - p) <= 5 * se), (axis, got, p)


def effective_samples(f, n):
    """N / sum_k rho_k^2 over all lags k: the number of independent samples that estimate the
    variance as well as n samples of the series (exact, from the discrete filter)."""
    n_eff = []
    for axis in range(3):
        ad, c = f.ad[axis], f.c[axis]
        p = f.p0chol[axis] @ f.p0chol[axis].T
        r = p @ c / (c @ p @ c)  # rho_k = c Ad^k r
        kron = np.kron(ad, ad)
        s = np.kron(c, c) @ np.linalg.solve(np.eye(4) - kron, np.kron(r, r))  # sum over k >= 0
        n_eff.append(n / (2 * s - 1))
    return np.array(n_eff)


@pytest.mark.parametrize("h", [0.01, 0.1])
def test_long_run_variance_is_sigma_squared(h):
    """Per-axis mean square within 4 standard errors of sigma^2.

    For a zero-mean Gaussian series the mean square has relative standard error
    sqrt(2 / N_eff), N_eff = N / sum_k rho_k^2 over all lags: N_eff = N h / tau_e with the
    correlation time tau_e = h sum_k rho_k^2, here 13.5 s (u, = L_u / V), 8.4 s (v) and 1.25 s
    (w).  At h = 0.01 s the 4000 s record holds only ~300 independent samples of u, a 4-sigma
    band of +-33 % (v +-26 %, w +-10 %); at h = 0.1 s (40000 s) the bands are +-10 %, +-8 %
    and +-3 %.  A factor-2 error in a variance (e.g. the 8785C lengths in the 1797 filters)
    fails both.
    """
    f = discretize(CASE, V, h)
    y = long_series(h)
    _, sigma = scales(CASE)
    tol = 4 * np.sqrt(2 / effective_samples(f, N_LONG))
    assert tol[0] < (0.35 if h == 0.01 else 0.11) and tol[2] < (0.11 if h == 0.01 else 0.04)
    ratio = np.mean(y**2, axis=0) / sigma**2
    assert np.all(np.abs(ratio - 1) < tol), (ratio, tol)


def test_psd_matches_handbook_spectrum():
    """Welch estimate over three frequency bands, median ratio to 2 pi Phi(2 pi f) within 25 %."""
    h = 0.01
    y = long_series(h)
    freq, g = scipy.signal.welch(y, fs=1 / h, nperseg=2**14, axis=0)  # per Hz, one-sided
    length, sigma = scales(CASE)
    want = 2 * math.pi * handbook_phi(length, sigma, V, 2 * math.pi * freq)
    for lo, hi in ((0.03, 0.1), (0.1, 0.5), (0.5, 3.0)):
        band = (freq >= lo) & (freq < hi)
        ratio = np.median(g[band] / want[band], axis=0)
        assert np.all(np.abs(ratio - 1) < 0.25), (lo, hi, ratio)


# --- the compiled per-step functions --------------------------------------------------------


def test_compiled_steps_equal_realize_bit_for_bit_and_seeds():
    f = discretize(CASE, V, 0.02)
    n = 2000
    ref = realize(f, n, np.random.default_rng(42))
    np.testing.assert_array_equal(compiled_series(f, n, np.random.default_rng(42)), ref)
    np.testing.assert_array_equal(realize(f, n, np.random.default_rng(42)), ref)
    other = realize(f, n, np.random.default_rng(43))
    assert np.abs(other - ref).max() > 0.1
    assert ref.shape == (n, 3) and np.all(ref.std(axis=0) > 0)


# --- refusals -------------------------------------------------------------------------------


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"altitude": -1.0}, ["altitude", "[m]", ">= 0"]),
    ({"altitude": float("nan")}, ["altitude", "[m]", "finite"]),
    ({"altitude": 400.0}, ["altitude", "[m]", "1000 ft"]),
    ({"altitude": "high"}, ["altitude", "number"]),
    ({"wind_speed_20ft": -2.0}, ["wind_speed_20ft", "[m/s]"]),
    ({"wind_speed_20ft": float("inf")}, ["wind_speed_20ft", "[m/s]", "finite"]),
    ({"sigma": (1.0, -1.0, 1.0)}, ["sigma", "v", "[m/s]", ">= 0"]),
    ({"sigma": (1.0, float("nan"), 1.0)}, ["sigma", "[m/s]", "finite"]),
    ({"sigma": (1.0, 1.0)}, ["sigma", "3 numbers", "[m/s]"]),
    ({"sigma": 1.0}, ["sigma", "3 numbers"]),
    ({"length": (10.0, 0.0, 1.0)}, ["length", "v", "[m]", "> 0"]),
    ({"airspeed_min": 0.0}, ["airspeed_min", "[m/s]", "> 0"]),
])
def test_bad_values_raise_config_error_naming_the_field(kwargs, words):
    with pytest.raises(ConfigError) as err:
        Dryden(**kwargs)
    for word in words:
        assert word in str(err.value)


def test_bad_discretization_arguments():
    with pytest.raises(ConfigError, match=r"airspeed \[m/s\]"):
        discretize(CASE, -1.0, 0.01)
    with pytest.raises(ConfigError, match=r"sample period h \[s\]"):
        discretize(CASE, 5.0, 0.0)
    with pytest.raises(ConfigError, match="number of samples"):
        realize(discretize(CASE, 5.0, 0.01), 0, np.random.default_rng(0))


# --- the range where the discretization is right ----------------------------------------------


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"length": (1e-300, 1.0, 1.0)}, ["'length' u [m]", "1e-300", "0.001", "1e+06"]),
    ({"length": (1.0, 1e300, 1.0)}, ["'length' v [m]", "1e+300", "0.001", "1e+06"]),
    ({"sigma": (1e200, 1.0, 1.0)}, ["'sigma' u [m/s]", "1e+200", "between 0 and 100"]),
    ({"sigma": (1.0, 1.0, 100.5)}, ["'sigma' w [m/s]", "100.5", "between 0 and 100"]),
    ({"wind_speed_20ft": 1e200}, ["'wind_speed_20ft' [m/s]", "1e+200", "<= 500"]),
])
def test_values_beyond_the_accurate_range_are_refused_with_the_range(kwargs, words):
    with pytest.raises(ConfigError) as err:
        Dryden(**kwargs)
    for word in words:
        assert word in str(err.value), str(err.value)


def test_a_length_too_short_for_the_step_is_refused_before_the_factor():
    # V h / L = 5 * 0.005 / 0.001 = 25 scale lengths per sample: Van Loan's subtraction of
    # e^25-sized numbers left a variance off by orders of magnitude (e^500: infinities).
    d = Dryden(sigma=(1.0, 1.0, 1.0), length=(1e-3, 10.0, 10.0))
    with pytest.raises(ConfigError) as err:
        discretize(d, 5.0, 0.005)
    message = str(err.value)
    for word in ("'length' u [m] = 0.001", "V = 5 m/s", "h = 0.005 s", "25", "L >= 0.0025 m"):
        assert word in message, message
    assert "\n" not in message
    discretize(d, 5.0, 0.002)  # V h / L = 10: accepted
    # An axis without intensity is not discretized, so its length does not matter.
    discretize(Dryden(sigma=(0.0, 1.0, 1.0), length=(1e-3, 10.0, 10.0)), 5.0, 0.005)
    # Lengths derived from the altitude are named as such.
    with pytest.raises(ConfigError, match=r"scale length L_w = 1\.524 m \(from 'altitude'"):
        discretize(Dryden(wind_speed_20ft=5.0), 100.0, 1.0)


def test_a_correlation_time_too_long_is_refused():
    d = Dryden(sigma=(1.0, 1.0, 1.0), length=(1e6, 1.0, 1.0), airspeed_min=1e-3)
    with pytest.raises(ConfigError, match=r"L / V = 1e\+09 s .* L <= 1e\+05 m"):
        discretize(d, 0.0, 0.005)
    discretize(d, 0.01, 0.005)  # L / V = 1e8 s: accepted


def test_a_scenario_refuses_turbulence_its_step_cannot_discretize():
    from quadeso.experiments import experiment_config
    from quadeso.wind import Wind

    wind = Wind(mean=(40.0, 0.0, 0.0),
                turbulence=Dryden(sigma=(1.0, 1.0, 1.0), length=(5e-3, 10.0, 10.0)))
    with pytest.raises(ConfigError, match=r"'length' u \[m\] = 0\.005 is too short"):
        experiment_config("hover", "sf-eso", conditions="realistic", wind=wind)  # dt 2 ms


def _reference_covariances(a, b, h):
    """(e^{A h}, Qd, P) in 60-digit arithmetic: Van Loan's exponential and the Lyapunov
    equation solved as a linear system."""
    import mpmath as mp

    with mp.workdps(60):
        n = len(b)
        am = mp.matrix(a.tolist())
        bb = mp.matrix(b.tolist()) * mp.matrix(b.tolist()).T
        big = mp.zeros(2 * n, 2 * n)
        for i in range(n):
            for j in range(n):
                big[i, j] = -am[i, j] * h
                big[i, n + j] = bb[i, j] * h
                big[n + i, n + j] = am[j, i] * h
        e = mp.expm(big)
        phi = mp.matrix([[e[n + j, n + i] for j in range(n)] for i in range(n)])
        q = phi * mp.matrix([[e[i, n + j] for j in range(n)] for i in range(n)])
        kron = mp.zeros(n * n, n * n)
        rhs = mp.matrix(n * n, 1)
        for i in range(n):
            for j in range(n):
                rhs[i * n + j] = -bb[i, j]
                for k in range(n):
                    kron[i * n + j, k * n + j] += am[i, k]
                    kron[i * n + j, i * n + k] += am[j, k]
        p = mp.lu_solve(kron, rhs)
        p = mp.matrix([[p[i * n + j] for j in range(n)] for i in range(n)])
        return tuple(np.array(m.tolist(), dtype=float) for m in (phi, q, p))


@pytest.mark.parametrize(("length", "airspeed", "h"), [
    (1e-3, 1.0, 1e-2),    # shortest length, V h / L = 10
    (1e-3, 1e3, 1e-5),    # correlation time 1 us, V h / L = 10
    (10.0, 10.0, 10.0),   # V h / L = 10 at a long step
    (1e6, 1e-2, 1e-3),    # correlation time 1e8 s, V h / L = 1e-11
    (1e6, 1e-2, 1e7),     # correlation time 1e8 s, V h / L = 0.1
])
def test_the_accepted_range_is_discretized_accurately(length, airspeed, h):
    """At the edges of the accepted range (and at sigma = SIGMA_MAX) every covariance agrees
    with a 60-digit computation to 1e-7 of its scale."""
    from quadeso.turbulence import SIGMA_MAX

    d = Dryden(sigma=(SIGMA_MAX,) * 3, length=(length,) * 3, airspeed_min=1e-3)
    f = discretize(d, airspeed, h)
    a, b, _ = state_space(d, airspeed)
    for axis, n in enumerate((1, 2, 2)):
        phi, q, p = _reference_covariances(a[axis, :n, :n], b[axis, :n], h)
        got_q = (f.chol[axis] @ f.chol[axis].T)[:n, :n]
        got_p = (f.p0chol[axis] @ f.p0chol[axis].T)[:n, :n]
        for got, want in ((got_q, q), (got_p, p)):
            scale = np.sqrt(np.outer(np.diag(want), np.diag(want)))
            assert np.all(np.abs(got - want) <= 1e-7 * scale), (axis, got, want)
        np.testing.assert_allclose(f.ad[axis, :n, :n], phi, rtol=0,
                                   atol=1e-7 * np.abs(phi).max())
        assert got_p[0, 0] == pytest.approx(SIGMA_MAX**2, rel=1e-7)  # the gust's variance
