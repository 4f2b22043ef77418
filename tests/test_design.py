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


# Pole placement refuses what it cannot do with a ConfigError naming the poles and the reason
# (python-control's and scipy's own ValueErrors, silently wrong gains and misleading "unstable"
# verdicts were what these inputs gave before).

@pytest.mark.parametrize("poles", [
    [-1 + 1j, -2, -3, -4],  # place: python-control's ValueError
    [-1 + 1j, -1 + 1j, -3, -4],  # acker: gains of the real part, silently
    [-1 + 1j, -1 - 2j, -3, -4],  # a "conjugate" of another pole
    [-1 + 1e-13j, -2, -3, -4],
])
def test_complex_poles_without_their_conjugates_are_refused(poles):
    from quadeso.design import place_chain

    with pytest.raises(ConfigError, match="not closed under conjugation") as err:
        place_chain(poles, 4)
    assert "-1+1" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="conjugate"):
        StateFeedbackGains.from_poles(poles, [-1.0, -2.0])


@pytest.mark.parametrize(("translational", "yaw", "needle"), [
    ([-1e50, -2e50, -3e50, -4e50], [-1, -2], "python-control refuses them"),  # a ValueError
    ([-1e50, -2, -3, -4], [-1, -2], "give back the closed-loop poles"),  # was "unstable"
    ([-1e6, -2e6, -3e6, -4e6], [-1, -2], "differ by"),  # accepted, 0.2 % off
    ([-1e-300, -2, -3, -4], [-1, -2], "differ by"),  # was "unstable"
    ([-1e-300] * 4, [-1, -2], "under- or overflow"),
    ([-1e300] * 4, [-1, -2], "not finite"),
    ([-1, -2, -3, -4], [-1e154, -2e154], "python-control refuses them"),  # a LinAlgError
    ([-1, -2, -3, -4], [-1e50, -2], "give back the closed-loop poles"),
])
def test_poles_double_precision_cannot_place_are_refused(translational, yaw, needle):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no RuntimeWarning of numpy on the way
        with pytest.raises(ConfigError, match="cannot be placed in double precision") as err:
            StateFeedbackGains.from_poles(translational, yaw)
    message = str(err.value)
    assert needle in message and "\n" not in message
    bad = translational if yaw == [-1, -2] else yaw
    assert f"{bad[0]:.4g}" in message  # the poles are named


@pytest.mark.parametrize("poles", [
    [-1e5, -2e5, -3e5, -4e5], [-1e10, -2, -3, -4], [-1 + 1j, -1 - 1j, -1 + 1j, -1 - 1j],
    [-1 + 100j, -1 - 100j, -3, -4], [-1e50] * 4,
])
def test_poles_that_can_be_placed_give_the_coefficients_of_their_polynomial(poles):
    from quadeso.design import place_chain

    k = place_chain(poles, 4)
    np.testing.assert_allclose(k, np.real(np.poly(poles))[:0:-1], rtol=1e-4)


def test_closed_loop_poles_refuses_gains_that_are_not_finite_numbers():
    with pytest.raises(ConfigError, match="finite"):
        closed_loop_poles([81.0, 108.0, 54.0, math.nan])
    with pytest.raises(ConfigError, match="numbers"):
        closed_loop_poles(["a", 1.0])
    with pytest.raises(ConfigError, match="finite"):
        closed_loop_poles([])
