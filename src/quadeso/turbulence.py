"""Dryden gust turbulence at low altitude (MIL-HDBK-1797), sampled exactly for the simulator.

Model
-----
The gust velocity is three independent, zero-mean Gaussian processes (u, v, w) [m/s], each
unit white noise through a linear forming filter whose squared gain is the Dryden spectrum of
MIL-HDBK-1797 (1997).  Only the handbook's low-altitude forms are implemented, which hold
below 1000 ft = 304.8 m above ground; that covers a hovering or slowly flying quadrotor.  With
h the height above ground in feet (clamped to at least 10 ft, the lowest height the handbook
recommends using the formulas at) and W20 the mean wind speed at 20 ft = 6.1 m:

    L_u = 2 L_v = h / (0.177 + 0.000823 h)^1.2,    2 L_w = h                       [ft]
    sigma_w = 0.1 W20,   sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4     [m/s]

(lengths converted to metres; the intensities are linear in W20, so its unit carries through).
The spectra are given in space, over the spatial frequency Omega [rad/m].  The field is
frozen and carried past the craft at the airspeed V (Taylor's hypothesis), so the temporal
frequency is omega = V Omega [rad/s] and the forming filters are

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
    H_v(s) = sigma_v sqrt(2 L_v / (pi V)) (1 + 2 sqrt(3) (L_v / V) s) / (1 + 2 (L_v / V) s)^2
    H_w(s) = the same as H_v with L_w, sigma_w.

Which form
----------
MIL-F-8785C writes the same spectra with L_v = L_u, L_w = h and without the factors 2 in the
lateral and vertical filters (H_v = sigma_v sqrt(L_v/(pi V)) (1 + sqrt(3) L_v/V s)/(1 + L_v/V
s)^2).  Substituting 2 L_v -> L_v and 2 L_w -> L_w shows the two give identical spectra, hence
identical variances: they differ only in what L means.  This module uses the MIL-HDBK-1797
form because there every L is the integral scale of its own component, L_i = int_0^inf
rho_i(x) dx with rho_i the spatial autocorrelation, so an explicit ``length`` override means
the same thing on all three axes.  (Checked against the MathWorks page "Dryden Wind Turbulence
Model (Continuous)", which tabulates both forms side by side, and the Dryden Wind Turbulence
Model article that lists the MIL-HDBK-1797 spectra.)

PSD convention
--------------
Phi_i(omega) = |H_i(j omega)|^2 is the one-sided spectral density in [(m/s)^2 / (rad/s)] over
omega in [0, inf), normalised so that int_0^inf Phi_i d omega = sigma_i^2 (the handbook's
convention; spatially Phi(Omega) = V Phi(omega)).  With that normalisation the filters are
driven by white noise of one-sided density 1 per rad/s, i.e. two-sided intensity pi:
E[eta(t) eta(t + tau)] = pi delta(tau).  The per-hertz one-sided density that
:func:`scipy.signal.welch` estimates is G(f) = 2 pi Phi(2 pi f).  See :func:`spectrum`.

Airspeed
--------
A hovering craft's airspeed is the mean wind speed at its height, so the caller passes that
(or, for a moving craft, its speed relative to the mean wind) to :func:`discretize`.  Below
``airspeed_min`` the frozen-field picture breaks down (the correlation time L / V grows without
bound), so V = max(airspeed, airspeed_min).

Frame
-----
(u, v, w) is right-handed: u horizontal along the mean wind (positive downwind), w vertical,
positive up (along quadeso's earth z axis), and v = w x u horizontal, 90 degrees
anticlockwise from u seen from above.  The handbook resolves w positive down; the processes
are symmetric, so only the naming differs.  Rotating into the earth frame by the wind
heading is the caller's job.

Sampling
--------
Each filter is realised in state space (u: one state, the gust itself; v, w: two states, the
first being the gust) and discretised exactly at the sample period: x_{k+1} = Ad x_k + w_k
with Ad = e^{A h} and w_k Gaussian of covariance Qd = int_0^h e^{A s} B B^T e^{A^T s} ds (Van
Loan's matrix exponential), drawn as chol(Qd) times standard normal numbers.  A run starts from
a draw of the stationary covariance P (A P + P A^T + B B^T = 0), so the series is stationary
from its first sample, and its samples are exact samples of the continuous process at any
sample period.  The per-step functions keep the state flat, 2 numbers per axis (state i of
axis a at index 2 a + i); the u axis pads its single state with an identically zero second
one.

Range
-----
The exact discretization is computed in floating point, which bounds where it is right:
intensities up to :data:`SIGMA_MAX`, scale lengths in :data:`LENGTH_RANGE`, at most
:data:`STEPS_PER_LENGTH_MAX` scale lengths carried past per sample (V h / L) and a
correlation time L / V of at most :data:`CORRELATION_TIME_MAX`.  Inside these the sampled
covariances are right to 1e-8 relative; outside them :class:`Dryden` and :func:`discretize`
refuse the value with a message naming it and the range, rather than hand scipy's factor a
matrix of infinities (or, worse, return a variance off by orders of magnitude).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from quadeso._jit import jit_inline
from quadeso.errors import ConfigError
from quadeso.validation import check_int, check_nonnegative, check_positive, show

FOOT = 0.3048
"""One foot [m]."""
LOW_ALTITUDE_MAX = 1000.0 * FOOT
"""Upper end of the handbook's low-altitude range [m] (1000 ft)."""
ALTITUDE_MIN_FT = 10.0
"""Lowest height [ft] put into the low-altitude formulas; lower altitudes are clamped to it."""
N_AXES = 3
"""Gust components u, v, w."""
N_STATES = 2
"""States per axis in the padded arrays (the u axis uses only the first)."""
AXIS_STATES = (1, 2, 2)
"""Real states of the u, v, w forming filters."""
AXES = "uvw"
"""Names of the gust components, in array order."""
SIGMA_MAX = 100.0
"""Largest intensity sigma [m/s] quadeso discretizes (the handbook's severe low-altitude
turbulence, W20 = 45 kt, has sigma_u = 4.5 m/s at 10 ft).

Van Loan's matrix exponential loses accuracy as sigma grows (sigma enters its off-diagonal
block squared): at 100 m/s the sampled covariance is still right to 1e-8, at 1e4 m/s only
to 1e-3, and from about 1e50 m/s the matrices overflow."""
LENGTH_RANGE = (1e-3, 1e6)
"""Range of the scale lengths L [m] quadeso accepts (the handbook's low-altitude lengths are
1.5 to 305 m); where L meets the airspeed and the sample period see :data:`STEPS_PER_LENGTH_MAX`
and :data:`CORRELATION_TIME_MAX`."""
WIND_SPEED_20FT_MAX = 500.0
"""Largest W20 [m/s]: it gives sigma_u of at most 0.1 W20 / 0.18523^0.4 = 0.196 W20, so that
every derived intensity stays below :data:`SIGMA_MAX`."""
STEPS_PER_LENGTH_MAX = 10.0
"""Largest V h / L quadeso discretizes: the distance the frozen field moves in one sample over
the scale length.  Van Loan's method subtracts numbers of size e^(V h / L): the sampled
covariance is right to 1e-8 at V h / L = 10, to 1e-6 at 20, and wrong from about 30 on (a
variance off by orders of magnitude), before the exponentials overflow."""
CORRELATION_TIME_MAX = 1e8
"""Largest L / V [s] quadeso discretizes: beyond it the stationary covariance (a Lyapunov
equation with entries 1 and (V / L)^2) loses accuracy, and at 1e11 s comes out zero."""


def _triple(name: str, value: object, unit: str, positive: bool) -> tuple[float, float, float]:
    """``value`` as three floats (u, v, w), each checked >= 0 (or > 0 if ``positive``)."""
    if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__iter__"):
        raise ConfigError(f"Dryden '{name}' [{unit}] must be 3 numbers (u, v, w), got "
                          f"{show(value)}")
    items = tuple(value)  # type: ignore[arg-type]
    if len(items) != N_AXES:
        raise ConfigError(f"Dryden '{name}' [{unit}] must be 3 numbers (u, v, w), got "
                          f"{len(items)}: {show(value)}")
    check = check_positive if positive else check_nonnegative
    out = tuple(check(f"Dryden '{name}' {axis} [{unit}]", v) for axis, v in zip(AXES, items,
                                                                                  strict=True))
    return out  # type: ignore[return-value]


@dataclass(frozen=True, slots=True)
class Dryden:
    """Parameters of low-altitude Dryden turbulence (MIL-HDBK-1797).

    Parameters
    ----------
    altitude : float
        Height above ground [m], 0 to 304.8 (1000 ft, the end of the low-altitude range).
        Heights below 10 ft (3.048 m) are treated as 10 ft by :func:`scales`.
    wind_speed_20ft : float
        Mean wind speed at 20 ft = 6.1 m above ground, W20 [m/s], >= 0.  Sets the intensities
        (sigma_w = 0.1 W20); the default 0 gives no turbulence unless ``sigma`` is given.
    sigma : tuple of 3 floats or None
        Explicit intensities (sigma_u, sigma_v, sigma_w) [m/s], each >= 0, replacing the ones
        derived from ``wind_speed_20ft``.
    length : tuple of 3 floats or None
        Explicit scale lengths (L_u, L_v, L_w) [m] in the MIL-HDBK-1797 sense (each the
        integral scale of its component), each > 0, replacing the ones derived from
        ``altitude``.
    airspeed_min : float
        Floor on the airspeed V [m/s] used to turn the spatial spectra into temporal ones,
        > 0.

    Raises
    ------
    ConfigError
        For a value that is not a finite number of the allowed range; the message names the
        field, its unit and the range.  The ranges (``sigma`` <= :data:`SIGMA_MAX`,
        ``length`` in :data:`LENGTH_RANGE`, ``wind_speed_20ft`` <=
        :data:`WIND_SPEED_20FT_MAX`) are those over which :func:`discretize` is accurate;
        it checks what depends on the airspeed and the sample period too.
    """

    altitude: float = 2.0
    wind_speed_20ft: float = 0.0
    sigma: tuple[float, float, float] | None = None
    length: tuple[float, float, float] | None = None
    airspeed_min: float = 1.0

    def __post_init__(self) -> None:
        altitude = check_nonnegative("Dryden 'altitude' [m]", self.altitude)
        if altitude > LOW_ALTITUDE_MAX:
            raise ConfigError(f"Dryden 'altitude' [m] must be <= {LOW_ALTITUDE_MAX:g} m: the "
                              f"low-altitude Dryden forms hold below 1000 ft, got "
                              f"{show(self.altitude)}")
        object.__setattr__(self, "altitude", altitude)
        w20 = check_nonnegative("Dryden 'wind_speed_20ft' [m/s]", self.wind_speed_20ft)
        if w20 > WIND_SPEED_20FT_MAX:
            raise ConfigError(f"Dryden 'wind_speed_20ft' [m/s] must be <= "
                              f"{WIND_SPEED_20FT_MAX:g} m/s (it sets sigma up to 0.196 W20, "
                              f"and quadeso discretizes sigma up to {SIGMA_MAX:g} m/s), got "
                              f"{show(self.wind_speed_20ft)}")
        object.__setattr__(self, "wind_speed_20ft", w20)
        if self.sigma is not None:
            sigma = _triple("sigma", self.sigma, "m/s", False)
            for axis, v in zip(AXES, sigma, strict=True):
                if v > SIGMA_MAX:
                    raise ConfigError(f"Dryden 'sigma' {axis} [m/s] must be between 0 and "
                                      f"{SIGMA_MAX:g} m/s, the range quadeso discretizes "
                                      f"accurately (severe turbulence has about 4.5 "
                                      f"m/s), got {show(v)}")
            object.__setattr__(self, "sigma", sigma)
        if self.length is not None:
            length = _triple("length", self.length, "m", True)
            low, high = LENGTH_RANGE
            for axis, v in zip(AXES, length, strict=True):
                if not low <= v <= high:
                    raise ConfigError(f"Dryden 'length' {axis} [m] must be between {low:g} "
                                      f"and {high:g} m, the range quadeso discretizes (the "
                                      f"handbook's low-altitude lengths are 1.5 to 305 m), "
                                      f"got {show(v)}")
            object.__setattr__(self, "length", length)
        object.__setattr__(self, "airspeed_min", check_positive("Dryden 'airspeed_min' [m/s]",
                                                                self.airspeed_min))


def scales(d: Dryden) -> tuple[np.ndarray, np.ndarray]:
    """Scale lengths and intensities of the low-altitude model of MIL-HDBK-1797.

    The height enters the formulas in feet, clamped to at least 10 ft (3.048 m) as the
    handbook recommends, so a craft nearer the ground gets the 10 ft scales:
    L_u = 2 L_v = h / (0.177 + 0.000823 h)^1.2, L_w = h / 2, sigma_w = 0.1 W20,
    sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4.  Explicit ``length`` or ``sigma``
    of ``d`` replace the derived values.

    Parameters
    ----------
    d : Dryden
        The turbulence parameters.

    Returns
    -------
    length : ndarray, shape (3,)
        (L_u, L_v, L_w) [m].
    sigma : ndarray, shape (3,)
        (sigma_u, sigma_v, sigma_w) [m/s].
    """
    h_ft = max(d.altitude / FOOT, ALTITUDE_MIN_FT)
    base = 0.177 + 0.000823 * h_ft
    if d.length is None:
        l_u = h_ft / base**1.2 * FOOT
        length = np.array([l_u, 0.5 * l_u, 0.5 * h_ft * FOOT])
    else:
        length = np.array(d.length, dtype=float)
    if d.sigma is None:
        sigma_w = 0.1 * d.wind_speed_20ft
        sigma_uv = sigma_w / base**0.4
        sigma = np.array([sigma_uv, sigma_uv, sigma_w])
    else:
        sigma = np.array(d.sigma, dtype=float)
    return length, sigma


def _airspeed(d: Dryden, airspeed: float) -> float:
    """The airspeed V [m/s] the spectra use: ``airspeed`` floored at ``d.airspeed_min``."""
    return max(check_nonnegative("airspeed [m/s]", airspeed), d.airspeed_min)


def spectrum(d: Dryden, airspeed: float, omega: np.ndarray) -> np.ndarray:
    """Handbook spectra Phi_i(omega) = |H_i(j omega)|^2 of the three gust components.

    One-sided in temporal frequency: int_0^inf Phi_i(omega) d omega = sigma_i^2.

    Parameters
    ----------
    d : Dryden
        The turbulence parameters.
    airspeed : float
        Speed of the craft relative to the mean wind [m/s] (for a hovering craft the mean
        wind speed at its height); floored at ``d.airspeed_min``.
    omega : array_like, shape (n,)
        Frequencies [rad/s].

    Returns
    -------
    ndarray, shape (n, 3)
        Phi_u, Phi_v, Phi_w [(m/s)^2 / (rad/s)].
    """
    v = _airspeed(d, airspeed)
    length, sigma = scales(d)
    omega = np.asarray(omega, dtype=float)
    out = np.empty((*omega.shape, N_AXES))
    x = length[0] * omega / v
    out[..., 0] = sigma[0] ** 2 * 2.0 * length[0] / (math.pi * v) / (1.0 + x * x)
    for a in (1, 2):
        x = length[a] * omega / v
        out[..., a] = (sigma[a] ** 2 * 2.0 * length[a] / (math.pi * v)
                       * (1.0 + 12.0 * x * x) / (1.0 + 4.0 * x * x) ** 2)
    return out


def state_space(d: Dryden, airspeed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous state-space forming filters, padded to 2 states per axis.

    Axis a obeys x' = A_a x + B_a eta with eta unit two-sided white noise
    (E[eta(t) eta(t + tau)] = delta(tau)) and gust = C_a x, so that
    C_a (s I - A_a)^-1 B_a = sqrt(pi) H_a(s) (the sqrt(pi) is the PSD convention of the module
    docstring).  The u axis is A = -V/L_u, B = sigma_u sqrt(2 V / L_u), C = 1 on its first
    state; v and w are in observable canonical form with T = 2 L / V, whose first state is
    the gust [m/s].  Axes of zero intensity have all-zero matrices.

    Parameters
    ----------
    d : Dryden
        The turbulence parameters.
    airspeed : float
        Speed of the craft relative to the mean wind [m/s]; floored at ``d.airspeed_min``.

    Returns
    -------
    a : ndarray, shape (3, 2, 2)
        State matrices [1/s].
    b : ndarray, shape (3, 2)
        Noise input columns.
    c : ndarray, shape (3, 2)
        Output rows.
    """
    v = _airspeed(d, airspeed)
    length, sigma = scales(d)
    a = np.zeros((N_AXES, N_STATES, N_STATES))
    b = np.zeros((N_AXES, N_STATES))
    c = np.zeros((N_AXES, N_STATES))
    if sigma[0] > 0.0:
        a[0, 0, 0] = -v / length[0]
        b[0, 0] = sigma[0] * math.sqrt(2.0 * v / length[0])
        c[0, 0] = 1.0
    for i in (1, 2):
        if sigma[i] > 0.0:
            t = 2.0 * length[i] / v
            gain = math.sqrt(math.pi) * sigma[i] * math.sqrt(2.0 * length[i] / (math.pi * v))
            a[i] = [[-2.0 / t, 1.0], [-1.0 / (t * t), 0.0]]
            b[i] = [gain * math.sqrt(3.0) / t, gain / (t * t)]
            c[i, 0] = 1.0
    return a, b, c


def _lower_factor(m: np.ndarray) -> np.ndarray:
    """Lower-triangular L with L L^T = m for a symmetric positive semi-definite ``m``.

    The Cholesky factor when ``m`` is positive definite; otherwise (singular, or indefinite by
    rounding) the triangular factor of its eigen-decomposition square root with the negative
    eigenvalues clipped to zero.
    """
    import scipy.linalg  # here: importing quadeso costs no scipy.linalg until it is needed

    m = 0.5 * (m + m.T)
    try:
        return scipy.linalg.cholesky(m, lower=True)
    except np.linalg.LinAlgError:
        pass
    w, q = np.linalg.eigh(m)
    root = q * np.sqrt(np.clip(w, 0.0, None))  # root @ root.T = m
    r = np.linalg.qr(root.T, mode="r")  # root.T = Q R, so m = R^T R
    signs = np.where(np.diag(r) < 0.0, -1.0, 1.0)
    return (signs[:, None] * r).T


@dataclass(frozen=True, slots=True)
class DrydenFilter:
    """Exact discretization of the three forming filters at one sample period.

    All arrays are float64, C-contiguous and read-only, padded to 2 states per axis; for the
    u axis (one state) the padded rows and columns are zero so its second state stays 0.  An
    axis of zero intensity has all-zero arrays.

    Attributes
    ----------
    ad : ndarray, shape (3, 2, 2)
        State transition e^{A h} per axis.
    chol : ndarray, shape (3, 2, 2)
        Lower Cholesky factor of the process-noise covariance Qd per axis (states in
        [m/s] and [m/s^2]).
    c : ndarray, shape (3, 2)
        Output row per axis: gust velocity [m/s] = c[a] @ x[a].
    p0chol : ndarray, shape (3, 2, 2)
        Lower Cholesky factor of the stationary state covariance per axis.
    """

    ad: np.ndarray
    chol: np.ndarray
    c: np.ndarray
    p0chol: np.ndarray


def check_discretizable(d: Dryden, airspeed: float, h: float) -> None:
    """ConfigError unless :func:`discretize` is accurate for ``d`` at ``airspeed`` and ``h``.

    Every axis of nonzero intensity needs V h / L <= :data:`STEPS_PER_LENGTH_MAX` and
    L / V <= :data:`CORRELATION_TIME_MAX` (V the floored airspeed [m/s], h the sample
    period [s], L the axis's scale length [m]); the message names the length (the field
    ``length`` or the value derived from the altitude), V, h and the lengths that work.
    """
    v = _airspeed(d, airspeed)
    h = check_positive("turbulence sample period h [s]", h)
    length, sigma = scales(d)
    for axis, (el, s) in enumerate(zip(length, sigma, strict=True)):
        if s <= 0.0:
            continue
        name = AXES[axis]
        what = (f"Dryden 'length' {name} [m] = {el:g}" if d.length is not None else
                f"Dryden scale length L_{name} = {el:.4g} m (from 'altitude' = "
                f"{d.altitude:g} m)")
        where = f"airspeed V = {v:g} m/s and sample period h = {h:g} s"
        if v * h > STEPS_PER_LENGTH_MAX * el:
            raise ConfigError(
                f"{what} is too short for {where}: the frozen field moves V h / L = "
                f"{v * h / el:.3g} scale lengths per sample, and quadeso's exact "
                f"discretization is accurate up to {STEPS_PER_LENGTH_MAX:g}, i.e. for "
                f"L >= {v * h / STEPS_PER_LENGTH_MAX:.3g} m here (or a shorter step, or a "
                f"lower airspeed)")
        if el > CORRELATION_TIME_MAX * v:
            raise ConfigError(
                f"{what} is too long for {where}: its correlation time L / V = "
                f"{el / v:.3g} s is beyond the {CORRELATION_TIME_MAX:.0e} s quadeso "
                f"discretizes accurately, i.e. L <= {CORRELATION_TIME_MAX * v:.3g} m here "
                f"(or a higher 'airspeed_min')")


def discretize(d: Dryden, airspeed: float, h: float) -> DrydenFilter:
    """Discretize the forming filters exactly at the sample period ``h``.

    Ad = e^{A h}; Qd = int_0^h e^{A s} B B^T e^{A^T s} ds by Van Loan's method (one matrix
    exponential of [[-A, B B^T], [0, A^T]] h); the stationary covariance P solves
    A P + P A^T + B B^T = 0.  Both are factored on each axis's real states only.

    Parameters
    ----------
    d : Dryden
        The turbulence parameters.
    airspeed : float
        Speed of the craft relative to the mean wind [m/s], >= 0: for a hovering craft the
        mean wind speed at its height, the speed at which the frozen field is carried past.
        Floored at ``d.airspeed_min``.
    h : float
        Sample period [s], > 0.

    Returns
    -------
    DrydenFilter
        The arrays the per-step functions take.

    Raises
    ------
    ConfigError
        If ``airspeed`` is negative or ``h`` is not positive, or either is not finite; or if
        an axis of nonzero intensity is outside the range where the discretization is
        accurate: V h / L > :data:`STEPS_PER_LENGTH_MAX` (a scale length too short for the
        step) or L / V > :data:`CORRELATION_TIME_MAX`.  The message names the length, the
        airspeed, the period and the range that works.
    """
    import scipy.linalg
    h = check_positive("turbulence sample period h [s]", h)
    check_discretizable(d, airspeed, h)
    a, b, c = state_space(d, airspeed)
    ad = np.zeros((N_AXES, N_STATES, N_STATES))
    chol = np.zeros_like(ad)
    p0chol = np.zeros_like(ad)
    for axis, n in enumerate(AXIS_STATES):
        if not np.any(b[axis]):
            continue
        aa = a[axis, :n, :n]
        bb = np.outer(b[axis, :n], b[axis, :n])
        van_loan = np.zeros((2 * n, 2 * n))
        van_loan[:n, :n] = -aa
        van_loan[:n, n:] = bb
        van_loan[n:, n:] = aa.T
        e = scipy.linalg.expm(van_loan * h)
        phi = e[n:, n:].T
        ad[axis, :n, :n] = phi
        chol[axis, :n, :n] = _lower_factor(phi @ e[:n, n:])
        p0chol[axis, :n, :n] = _lower_factor(scipy.linalg.solve_continuous_lyapunov(aa, -bb))
    arrays = []
    for x in (ad, chol, c, p0chol):
        x = np.ascontiguousarray(x, dtype=np.float64)
        x.setflags(write=False)
        arrays.append(x)
    return DrydenFilter(*arrays)


@jit_inline
def dryden_start(p0chol: np.ndarray, noise6: np.ndarray, state6: np.ndarray) -> None:
    """Write a draw of the stationary state into ``state6``.

    Parameters
    ----------
    p0chol : ndarray, shape (3, 2, 2)
        :attr:`DrydenFilter.p0chol`.
    noise6 : ndarray, shape (6,)
        Standard normal numbers; axis a uses ``noise6[2 a]`` and ``noise6[2 a + 1]``.
    state6 : ndarray, shape (6,)
        Overwritten with the state (state i of axis a at ``2 a + i``).
    """
    for a in range(3):
        n0 = noise6[2 * a]
        n1 = noise6[2 * a + 1]
        for i in range(2):
            state6[2 * a + i] = p0chol[a, i, 0] * n0 + p0chol[a, i, 1] * n1


@jit_inline
def dryden_advance(ad: np.ndarray, chol: np.ndarray, noise6: np.ndarray, state6: np.ndarray,
                   tmp6: np.ndarray) -> None:
    """Advance the state one sample in place: x <- Ad x + chol n per axis.

    Parameters
    ----------
    ad, chol : ndarray, shape (3, 2, 2)
        :attr:`DrydenFilter.ad` and :attr:`DrydenFilter.chol`.
    noise6 : ndarray, shape (6,)
        Fresh standard normal numbers, laid out as in :func:`dryden_start`.
    state6 : ndarray, shape (6,)
        The state, overwritten with the next one.
    tmp6 : ndarray, shape (6,)
        Scratch space (overwritten).
    """
    for a in range(3):
        x0 = state6[2 * a]
        x1 = state6[2 * a + 1]
        n0 = noise6[2 * a]
        n1 = noise6[2 * a + 1]
        for i in range(2):
            tmp6[2 * a + i] = ((ad[a, i, 0] * x0 + ad[a, i, 1] * x1)
                               + (chol[a, i, 0] * n0 + chol[a, i, 1] * n1))
    for k in range(6):
        state6[k] = tmp6[k]


@jit_inline
def dryden_output(c: np.ndarray, state6: np.ndarray, out3: np.ndarray) -> None:
    """Write the gust velocities (u, v, w) [m/s] of the state into ``out3``.

    Parameters
    ----------
    c : ndarray, shape (3, 2)
        :attr:`DrydenFilter.c`.
    state6 : ndarray, shape (6,)
        The state.
    out3 : ndarray, shape (3,)
        Overwritten with u (along the mean wind), v (lateral), w (vertical, up) [m/s].
    """
    for a in range(3):
        out3[a] = c[a, 0] * state6[2 * a] + c[a, 1] * state6[2 * a + 1]


def realize(filt: DrydenFilter, n: int, rng: np.random.Generator) -> np.ndarray:
    """A gust series of ``n`` samples, by the equations of the compiled per-step functions.

    Draws 6 standard normal numbers for the start and 6 for each of the ``n - 1`` steps, in
    that order, and does the same floating-point operations as :func:`dryden_start`,
    :func:`dryden_advance` and :func:`dryden_output`, so the series is bit-identical to theirs
    fed the same numbers.  A plain-Python reference for tests and analysis.

    Parameters
    ----------
    filt : DrydenFilter
        The discretized filters (their sample period is the series' spacing).
    n : int
        Number of samples, >= 1; sample 0 is the stationary start.
    rng : numpy.random.Generator
        Source of the standard normal numbers.

    Returns
    -------
    ndarray, shape (n, 3)
        Gust velocities (u, v, w) [m/s].
    """
    n = check_int("number of samples", n, minimum=1)
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng must be a numpy.random.Generator, got {show(rng)}")
    noise = rng.standard_normal((n, 2 * N_AXES))
    ad, chol, p0 = filt.ad, filt.chol, filt.p0chol
    out = np.empty((n, N_AXES))
    for a in range(N_AXES):
        n0 = noise[:, 2 * a]
        n1 = noise[:, 2 * a + 1]
        # Noise terms of every step at once; elementwise, so the same roundings as per step.
        w0 = (chol[a, 0, 0] * n0[1:] + chol[a, 0, 1] * n1[1:]).tolist()
        w1 = (chol[a, 1, 0] * n0[1:] + chol[a, 1, 1] * n1[1:]).tolist()
        a00, a01, a10, a11 = (float(v) for v in ad[a].ravel())
        x0 = float(p0[a, 0, 0] * n0[0] + p0[a, 0, 1] * n1[0])
        x1 = float(p0[a, 1, 0] * n0[0] + p0[a, 1, 1] * n1[0])
        s0 = [x0]
        s1 = [x1]
        for k in range(n - 1):
            x0, x1 = (a00 * x0 + a01 * x1) + w0[k], (a10 * x0 + a11 * x1) + w1[k]
            s0.append(x0)
            s1.append(x1)
        out[:, a] = filt.c[a, 0] * np.array(s0) + filt.c[a, 1] * np.array(s1)
    return out


__all__ = [
    "AXES",
    "AXIS_STATES",
    "CORRELATION_TIME_MAX",
    "FOOT",
    "LENGTH_RANGE",
    "LOW_ALTITUDE_MAX",
    "SIGMA_MAX",
    "STEPS_PER_LENGTH_MAX",
    "WIND_SPEED_20FT_MAX",
    "Dryden",
    "DrydenFilter",
    "check_discretizable",
    "discretize",
    "dryden_advance",
    "dryden_output",
    "dryden_start",
    "realize",
    "scales",
    "spectrum",
    "state_space",
]
