"""Linear design: ESO error dynamics, ESO gains (24)-(25), SF gains from poles."""

import math

import numpy as np
import pytest

from quadeso.design import (
    PAPER_GAINS,
    StateFeedbackGains,
    closed_loop_poles,
    eso_error_matrix,
    eso_gains,
)
from quadeso.errors import ConfigError


@pytest.mark.parametrize("order", [2, 3, 5, 6, 8])
@pytest.mark.parametrize("omega", [1.0, 10.0, 70.0])
def test_eso_error_dynamics_have_all_poles_at_minus_omega(order, omega):
    """Characteristic polynomial of (20)-(21) is (s + omega)^n (coefficients, not eigenvalues)."""
    a = eso_error_matrix(eso_gains(order, omega))
    coeffs = np.poly(a)  # det(sI - A), computed from the matrix
    expected = [math.comb(order, k) * omega**k for k in range(order + 1)]
    np.testing.assert_allclose(coeffs, expected, rtol=1e-9)


def test_eso_gains_equal_eqs_24_25():
    w = 70.0
    np.testing.assert_allclose(eso_gains(5, w), [5 * w, 10 * w**2, 10 * w**3, 5 * w**4, w**5])
    w = 7.0
    np.testing.assert_allclose(eso_gains(3, w), [3 * w, 3 * w**2, w**3])


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_eso_gains_reject_bad_bandwidth(bad):
    with pytest.raises(ConfigError, match="omega"):
        eso_gains(5, bad)


def test_paper_gains_place_the_poles_the_paper_says():
    np.testing.assert_allclose(np.sort(closed_loop_poles(PAPER_GAINS.k[0]).real), [-3] * 4,
                               atol=1e-3)  # a 4-fold pole: eigenvalues are sensitive
    assert PAPER_GAINS.g == (81.0, 81.0, 81.0, 6.0)


def test_gains_from_poles_reproduce_the_paper():
    yaw_poles = np.roots([1.0, 9.0, 6.0])
    gains = StateFeedbackGains.from_poles([-3.0] * 4, yaw_poles)
    for got, want in zip(gains.k, PAPER_GAINS.k, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-9)
    np.testing.assert_allclose(gains.g, PAPER_GAINS.g, rtol=1e-9)


def test_distinct_poles_use_place():
    gains = StateFeedbackGains.from_poles([-1.0, -2.0, -3.0, -4.0], [-1.0, -2.0])
    np.testing.assert_allclose(gains.k[0], [24.0, 50.0, 35.0, 10.0], rtol=1e-9)
    np.testing.assert_allclose(gains.k[3], [2.0, 3.0], rtol=1e-9)


def test_unstable_gain_is_refused_with_its_poles():
    with pytest.raises(ConfigError, match="unstable"):
        StateFeedbackGains.from_k([[81, 108, 54, -12]] * 3 + [[6, 9]])
    with pytest.raises(ConfigError, match="needs 2 entries"):
        StateFeedbackGains.from_k([[81, 108, 54, 12]] * 3 + [[6, 9, 1]])
    with pytest.raises(ConfigError, match="left half-plane"):
        StateFeedbackGains.from_poles([1.0, -1.0, -2.0, -3.0], [-1.0, -2.0])
