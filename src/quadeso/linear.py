"""Linear analysis of one translational axis of the feedback-linearized loop.

With exact feedback linearization each translational axis is the chain y'''' = v + d (eq. (14)),
so state feedback, the linear ESO and the cancellation of its disturbance estimate form a
linear loop whose transfer functions follow in closed form.  This module builds that loop as a
python-control state-space system with

* inputs ``d`` (the lumped disturbance at the fourth derivative [m/s^4]) and ``n`` (position
  measurement noise [m]);
* outputs ``e`` (the tracking error R - y [m]) and ``v`` (the linearized input [m/s^4]);
* states: the chain [y, y', y'', y'''] (relative to the set point), then the ESO's.

A force disturbance F enters the chain as d = F''/m, so the response to an acceleration
disturbance a = F/m is s^2 times the response to d.

The models are continuous: they describe quadeso's continuous execution exactly (up to the
integrator's error) and sampled execution only well below the control rate.

Noise is position noise of standard deviation sigma [m] sampled at ``rate`` [Hz]; well below
the sample rate it acts as continuous white noise of two-sided spectral density sigma^2 / rate,
so the RMS of an output it drives through G is sigma * ||G||_2 / sqrt(rate), with ||G||_2 the
H2 norm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from quadeso.design import PAPER_GAINS, eso_gains
from quadeso.errors import ConfigError
from quadeso.validation import check_int, check_positive

R = 4
"""Relative degree of the translational axes."""

DEFAULT_BANDWIDTHS = tuple(float(w) for w in np.round(np.geomspace(5.0, 200.0, 25), 3))
"""ESO bandwidths [rad/s] :func:`tradeoff` scans by default (5 to 200 rad/s)."""


@dataclass(frozen=True, slots=True)
class AxisDesign:
    """The controller of one translational axis.

    Attributes
    ----------
    k : tuple of 4 floats
        State-feedback gains on [e, y', y'', y'''] (paper: 81, 108, 54, 12, poles (s + 3)^4).
    omega : float or None
        ESO bandwidth [rad/s]; None: no ESO (SF on the true states).
    order : int
        ESO order (5: the paper's, four states and the disturbance).
    estimated : bool
        The SF acts on the ESO's estimates of y, y', y'', y''' (what measured outputs need)
        instead of the true states.
    compensate : bool
        The ESO's disturbance estimate is subtracted from v (SF-ESO); False is SF (with an ESO
        only if ``estimated``).
    """

    k: tuple[float, ...] = tuple(PAPER_GAINS.k[0])
    omega: float | None = 70.0
    order: int = 5
    estimated: bool = False
    compensate: bool = True

    def __post_init__(self) -> None:
        k = tuple(float(v) for v in self.k)
        if len(k) != R or not all(math.isfinite(v) for v in k):
            raise ConfigError(f"axis gains k must be {R} finite numbers, got {self.k!r}")
        object.__setattr__(self, "k", k)
        if self.omega is None:
            if self.estimated or self.compensate:
                raise ConfigError("an axis that feeds back estimates or compensates the "
                                  "disturbance needs an ESO (give omega)")
            return
        object.__setattr__(self, "omega", check_positive("ESO omega", self.omega,
                                                         unit="rad/s"))
        order = check_int("ESO order", self.order)
        if order < R + 1:
            raise ConfigError(f"ESO order must be at least {R + 1}, got {order}")
        object.__setattr__(self, "order", order)

    @property
    def label(self) -> str:
        """Short name: SF, SF-ESO, with the bandwidth and '(estimated)' when it applies."""
        name = "SF-ESO" if self.compensate else "SF"
        if self.omega is None:
            return "SF (true states, no ESO)"
        name += f" omega={self.omega:g}"
        return name + (" (estimated)" if self.estimated else "")


def axis_matrices(design: AxisDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the closed loop, inputs [d, n], outputs [e, v] (see the module)."""
    k = np.asarray(design.k)
    chain = np.diag(np.ones(R - 1), 1)
    b = np.zeros(R)
    b[-1] = 1.0
    m = 0 if design.omega is None else design.order
    n = R + m
    # v = -Kp p - Kx xhat
    kp = np.zeros(R) if design.estimated else k
    kx = np.zeros(m)
    if m:
        if design.estimated:
            kx[:R] = k
        if design.compensate:
            kx[R] = 1.0
    a = np.zeros((n, n))
    bb = np.zeros((n, 2))
    a[:R, :R] = chain - np.outer(b, kp)
    a[:R, R:] = -np.outer(b, kx)
    bb[:R, 0] = b
    if m:
        beta = eso_gains(m, design.omega)
        shift = np.diag(np.ones(m - 1), 1)
        bv = np.zeros(m)
        bv[R - 1] = 1.0
        a[R:, 0] = beta  # correction by the measured y (= p_0 + n)
        a[R:, :R] -= np.outer(bv, kp)
        a[R:, R:] = shift - np.outer(beta, np.eye(m)[0]) - np.outer(bv, kx)
        bb[R:, 1] = beta
    c = np.zeros((2, n))
    c[0, 0] = -1.0
    c[1, :R] = -kp
    c[1, R:] = -kx
    return a, bb, c, np.zeros((2, 2))


def axis_system(design: AxisDesign):
    """The closed loop as a python-control StateSpace with named inputs and outputs."""
    import control  # imported here: it takes about 1 s

    a, b, c, d = axis_matrices(design)
    names = [f"y{i}" for i in range(R)] + [f"xhat{i}" for i in range(a.shape[0] - R)]
    return control.ss(a, b, c, d, inputs=["d", "n"], outputs=["e", "v"], states=names,
                      name=design.label)


def transfer(design: AxisDesign, inp: str, out: str):
    """Transfer function from input ``inp`` ('d', 'a' (= F/m) or 'n') to output 'e' or 'v'."""
    import control

    if inp not in ("d", "a", "n") or out not in ("e", "v"):
        raise ConfigError(f"transfer from 'd', 'a' or 'n' to 'e' or 'v', got {inp!r} -> {out!r}")
    sys = axis_system(design)
    g = control.ss2tf(sys[out, "n" if inp == "n" else "d"])
    if inp == "a":
        s = control.tf("s")
        g = control.minreal(g * s**2, verbose=False)
    return g


def _ports(inp: str, out: str) -> tuple[int, int]:
    """Column of B and row of C of :func:`axis_matrices` for ``inp`` -> ``out``."""
    return (1 if inp == "n" else 0), (0 if out == "e" else 1)


_SOLVE_CHUNK = 4096
"""Frequencies :func:`gain_at` solves for at once (bounds its memory)."""


def gain_at(design: AxisDesign, inp: str, out: str, omega: Sequence[float] | np.ndarray
            ) -> np.ndarray:
    """|G(j omega)| of :func:`transfer` at the angular frequencies ``omega`` [rad/s]."""
    a, b, c, _ = axis_matrices(design)
    j_in, j_out = _ports(inp, out)
    w = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
    eye = np.eye(a.shape[0])
    g = np.empty(w.shape, dtype=complex)
    for start in range(0, w.size, _SOLVE_CHUNK):
        part = w[start:start + _SOLVE_CHUNK]
        rhs = np.broadcast_to(b[:, j_in], (part.size, a.shape[0]))[..., None]
        x = np.linalg.solve(1j * part[:, None, None] * eye - a, rhs)[..., 0]
        g[start:start + _SOLVE_CHUNK] = x @ c[j_out]
    if inp == "a":
        g = g * (1j * w) ** 2
    return np.abs(g)


GRID_PER_DECADE = 32
"""Points per decade (64 at least) of the grid on which :func:`peak_gain` looks for maxima."""

_PEAK_CANDIDATES = 8
"""Largest number of the grid's local maxima :func:`peak_gain` refines."""


def peak_gain(design: AxisDesign, inp: str, out: str, band: tuple[float, float]
              ) -> tuple[float, float]:
    """(frequency [rad/s], gain): the largest |G(j w)| of :func:`gain_at` for w in ``band``.

    |G| is evaluated on a grid of the band uniform in log-frequency, :data:`GRID_PER_DECADE`
    points per decade (64 at least, the band's ends included), and each local maximum of the
    grid within 1 % of the largest (at most :data:`_PEAK_CANDIDATES` of them) is refined
    between its neighbours by a bounded scalar search on log-frequency.  A peak narrower than
    the grid's spacing (1/32 decade) can be missed.  When the gain is not finite somewhere on
    the grid, that frequency and gain are returned (nothing is refined).
    """
    from scipy.optimize import minimize_scalar

    lo, hi = (check_positive("band", w, unit="rad/s") for w in band)
    if lo > hi:
        raise ConfigError(f"band must be (lo, hi) with lo <= hi [rad/s], got {band!r}")
    if hi == lo:
        return lo, float(gain_at(design, inp, out, [lo])[0])
    points = max(64, math.ceil(GRID_PER_DECADE * math.log10(hi / lo)) + 1)
    x = np.linspace(math.log(lo), math.log(hi), points)
    w = np.exp(x)
    w[0], w[-1] = lo, hi
    g = gain_at(design, inp, out, w)
    if not np.isfinite(g).all():
        i = int(np.flatnonzero(~np.isfinite(g))[0])
        return float(w[i]), float(g[i])
    best = int(np.argmax(g))
    peak_w, peak = float(w[best]), float(g[best])
    padded = np.concatenate(([-np.inf], g, [-np.inf]))
    local = np.flatnonzero((g >= padded[:-2]) & (g >= padded[2:]) & (g >= 0.99 * peak))
    for i in local[np.argsort(g[local])[::-1]][:_PEAK_CANDIDATES]:
        res = minimize_scalar(lambda t: -float(gain_at(design, inp, out, [math.exp(t)])[0]),
                              bounds=(x[max(i - 1, 0)], x[min(i + 1, points - 1)]),
                              method="bounded", options={"xatol": 1e-10})
        if math.isfinite(res.fun) and -res.fun > peak:
            peak_w, peak = math.exp(float(res.x)), -float(res.fun)
    return peak_w, peak


DECOUPLE_RATIO = 5.0
"""Smallest ratio of the ESO's bandwidth to the fastest pole of the state feedback at which
:func:`h2_norm` decouples the ESO from the state feedback."""

H2_TOLERANCE = 1e-3
"""Largest estimated relative error of a norm :func:`h2_norm` returns (else a ConfigError)."""


def _separated(design: AxisDesign, y_rate: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of :func:`axis_matrices` in the coordinates [y; eps], scaled.

    eps = E y - xhat: the ESO's errors in y, y', y'', y''' and minus its extended states.  The
    ESO is fed the v that is applied, so eps evolves on its own and A is block upper
    triangular, [[A1, A12], [0, A2]]: A1 the state feedback's (the poles of k), A2 the ESO's
    error dynamics ((s + omega)^order), A12 = b kx.  y_i is scaled by y_rate^i and eps_i by
    omega^i, which makes A2 omega times a matrix of binomial coefficients.  The change of
    coordinates, [[I, 0], [E, -I]], is its own inverse and exact in floating point.
    """
    a, b, c, _ = axis_matrices(design)
    n = a.shape[0]
    m = n - R
    t = np.eye(n)
    t[R:, :R] = np.eye(m, R)
    t[R:, R:] = -np.eye(m)
    a, b, c = t @ a @ t, t @ b, c @ t
    if np.any(a[R:, :R]):  # the separation of estimation and control holds exactly
        raise AssertionError("the ESO's errors depend on the plant's states")
    scale = np.concatenate([y_rate ** np.arange(R), float(design.omega) ** np.arange(m)])
    return a * scale / scale[:, None], b / scale[:, None], c * scale


def h2_norm(design: AxisDesign, inp: str, out: str) -> float:
    """H2 norm of the transfer from ``inp`` ('d' or 'n') to ``out`` (strictly proper here).

    From the controllability Gramian.  With the ESO's gains growing like omega^i, the Lyapunov
    equation of the loop's own states is badly conditioned when the ESO is much faster than the
    state feedback (it made the noise -> e norm 2 % high at omega = 200 rad/s and 35 times at
    1000).  When omega is at least :data:`DECOUPLE_RATIO` times the fastest pole of the state
    feedback, the Gramian is computed in the coordinates of :func:`_separated`, where the loop
    is block triangular with well-scaled blocks: the Sylvester equation A1 X - X A2 + A12 = 0
    (the blocks' spectra lie apart) decouples the blocks, and the Gramian of the decoupled loop
    follows from a Lyapunov equation of each block and a Sylvester equation between them.
    Below that ratio (where the decoupling is ill conditioned) and without an ESO, the
    Lyapunov equation of the loop is solved as it is.

    Against a 60-digit solution of the Lyapunov equation, for the paper's gains with ESOs of
    order 5 and 6, the SF on the estimates or on the true states, with and without the
    compensation, and omega from 1 to 1e5 rad/s: d -> e, d -> v and n -> v are within 1e-8
    (relative) up to 1e4 rad/s (1e-6 at 1e5); n -> e within 2e-7 up to 1000 rad/s (2e-10 for
    the loop of :func:`tradeoff`, SF-ESO on the estimates), 1e-5 at 3000 and 4e-4 at 1e4.  In
    n -> e the ESO's zeros nearly cancel the controller's poles, whose small residues are
    differences of large numbers; a ConfigError is raised when the error estimated from those
    cancellations exceeds :data:`H2_TOLERANCE` (for two of the four loops at 1e4 rad/s, all of
    them from 3e4), and when the state feedback leaves the loop unstable (no H2 norm).
    """
    from scipy.linalg import solve_continuous_lyapunov, solve_sylvester

    if inp not in ("d", "n") or out not in ("e", "v"):
        raise ConfigError(f"the H2 norm is from 'd' or 'n' to 'e' or 'v', got {inp!r} -> {out!r}")
    j_in, j_out = _ports(inp, out)
    k = np.asarray(design.k)
    poles = np.roots(np.concatenate(([1.0], k[::-1])))
    if not np.all(poles.real < 0):
        raise ConfigError(f"the state feedback k = {list(design.k)} leaves the loop unstable "
                          f"(poles {', '.join(f'{p:.3g}' for p in poles)}): no H2 norm")
    if design.omega is None or design.omega < DECOUPLE_RATIO * float(np.max(np.abs(poles))):
        a, b, c, _ = axis_matrices(design)
        gram = solve_continuous_lyapunov(a, -np.outer(b[:, j_in], b[:, j_in]))
        return float(math.sqrt(max(c[j_out] @ gram @ c[j_out], 0.0)))
    y_rate = float(k[0]) ** (1.0 / R)  # k[0] > 0 is the product of the controller's poles
    omega = float(design.omega)
    a, b, c = _separated(design, y_rate)
    a1, a2 = a[:R, :R], a[R:, R:]
    # X is solved for with y scaled like eps (rows of X of one size), then rescaled.
    a_w, _, _ = _separated(design, omega)
    x = solve_sylvester(a_w[:R, :R], -a_w[R:, R:], -a_w[:R, R:])
    x *= ((omega / y_rate) ** np.arange(R))[:, None]
    b2 = b[R:, j_in]
    b1 = b[:R, j_in] - x @ b2
    c1 = c[j_out, :R]
    c2 = c1 @ x + c[j_out, R:]
    p11 = solve_continuous_lyapunov(a1, -np.outer(b1, b1))
    p22 = solve_continuous_lyapunov(a2, -np.outer(b2, b2))
    p12 = solve_sylvester(a1, a2.T, -np.outer(b1, b2))
    terms = np.array([c1 @ p11 @ c1, 2.0 * c1 @ p12 @ c2, c2 @ p22 @ c2])
    square = float(terms.sum())
    # Relative error of b1 and of c2 from their cancellations (1 at worst), and of the sum.
    ulp = a.shape[0] * np.finfo(float).eps

    def lost(terms_size: np.ndarray, value: np.ndarray) -> float:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(value != 0, ulp * terms_size / np.abs(value), 0.0)
        return float(min(np.max(ratio, initial=0.0), 1.0))

    e_b = lost(np.abs(b[:R, j_in]) + np.abs(x) @ np.abs(b2), b1)
    e_c = lost(np.abs(c1) @ np.abs(x) + np.abs(c[j_out, R:]), c2)
    t11, t12, t22 = np.abs(terms)
    error = 2 * t11 * e_b + t12 * (e_b + e_c) + 2 * t22 * e_c + ulp * (t11 + t12 + t22)
    relative = error / square / 2 if square > 0 else math.inf  # of the norm, half the square's
    if not (math.isfinite(square) and relative <= H2_TOLERANCE):
        raise ConfigError(f"the H2 norm {inp} -> {out} of {design.label} is beyond double "
                          f"precision (estimated relative error {relative:.2g}): the ESO's "
                          f"bandwidth is too far above the state feedback's")
    return float(math.sqrt(square))


def sinusoid_iae(design: AxisDesign, amplitude: float, omega: float, duration: float) -> float:
    """IAE of the steady-state error over ``duration`` [s] for d = amplitude sin(omega t).

    The error is |G(j omega)| amplitude sin(omega t + phase), whose mean absolute value is
    2/pi of its amplitude.
    """
    return float(2.0 / math.pi * gain_at(design, "d", "e", [omega])[0] * amplitude * duration)


AUTHORITY_SIGMAS = 3.0
"""A bandwidth is feasible when this many standard deviations of the noise-driven v fit in the
actuators' authority."""


def rotor_authority(rotors=None, params=None) -> float:
    """Largest horizontal v [m/s^4] the rotors can give at hover: g tau_max / I.

    Small angles: the fourth derivative of x is g theta'' = g tau / I, so the largest roll or
    pitch torque tau_max the rotors give at hover thrust within their limits (along the
    allocation's torque direction) bounds v.  Defaults: the reference rotors
    (:func:`quadeso.actuators.reference_rotors`) and the paper's quadrotor.
    """
    from quadeso.actuators import reference_rotors
    from quadeso.params import PAPER_QUADROTOR

    rotors = reference_rotors() if rotors is None else rotors
    params = PAPER_QUADROTOR if params is None else params
    f_min, f_max = rotors.thrust_limits
    hover = params.mass * params.gravity / 4.0
    alloc = rotors.allocation()
    tau = math.inf
    for j in (1, 2):  # roll, pitch
        for a in alloc[:, j]:
            if a > 1e-12:
                tau = min(tau, (f_max - hover) / a)
            elif a < -1e-12:
                tau = min(tau, (hover - f_min) / -a)
    return float(params.gravity * tau / max(params.ixx, params.iyy))


@dataclass(frozen=True, slots=True)
class TradeoffRow:
    """One bandwidth of :func:`tradeoff` (RMS values [m] and [m/s^4])."""

    omega: float
    rejection: float  #: worst |G_ae(j w)| over the band [m per m/s^2]
    disturbance_rms: float  #: RMS error from the disturbance of the stated amplitude [m]
    noise_rms: float  #: RMS error from the position noise [m]
    total_rms: float  #: sqrt of the sum of the two squares [m]
    noise_v_rms: float  #: RMS of v driven by the noise [m/s^4]
    feasible: bool  #: AUTHORITY_SIGMAS * noise_v_rms within the authority


ROW_QUANTITIES = {
    "rejection": ("the disturbance's gain", ("band",)),
    "disturbance_rms": ("the RMS error from the disturbance", ("band", "accel")),
    "noise_rms": ("the RMS error from the noise", ("noise", "rate")),
    "total_rms": ("the total RMS error", ("band", "accel", "noise", "rate")),
    "noise_v_rms": ("the RMS of v from the noise", ("noise", "rate")),
}
"""Each computed field of :class:`TradeoffRow`: its description and the inputs of
:func:`tradeoff` it grows with (in the order :func:`tradeoff` checks them)."""


class TradeoffOverflowError(ConfigError):
    """A quantity of :func:`tradeoff` is not finite: the inputs overflow double precision.

    ``quantity`` is the field of :class:`TradeoffRow` (a key of :data:`ROW_QUANTITIES`),
    ``omega`` the ESO bandwidth [rad/s] of the row, ``value`` the quantity and ``inputs`` the
    names of the arguments of :func:`tradeoff` it grows with, whose values are in ``given``.
    :meth:`describe` words the message with the inputs spelled by the caller (e.g. as the
    command line's options).
    """

    def __init__(self, quantity: str, omega: float, value: float,
                 given: Mapping[str, object]) -> None:
        self.quantity = quantity
        self.omega = omega
        self.value = value
        self.inputs = ROW_QUANTITIES[quantity][1]
        self.given = dict(given)
        super().__init__(self.describe(lambda name: f"{name} = {_shown(self.given[name])}"))

    def describe(self, spell: Callable[[str], str]) -> str:
        """The message, each input named by ``spell(name)``."""
        what = ROW_QUANTITIES[self.quantity][0]
        return (f"{what} at omega_q = {self.omega:g} rad/s is {self.value}: the linear model "
                f"overflows double precision with {', '.join(spell(n) for n in self.inputs)}")


def _shown(value: object) -> str:
    """A number or a tuple of numbers as %g."""
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{v:g}" for v in value) + ")"
    return f"{value:g}"


def tradeoff(noise: float, rate: float = 100.0, band: tuple[float, float] = (0.5, 3.0),
             accel: float = 1.0, omegas: Sequence[float] = DEFAULT_BANDWIDTHS,
             estimated: bool = True, k: Sequence[float] | None = None,
             authority: float | None = None) -> list[TradeoffRow]:
    """The noise/rejection trade-off of SF-ESO as a function of the ESO bandwidth.

    Parameters
    ----------
    noise : float
        Standard deviation of the position noise [m] (>= 0).
    rate : float
        Rate of the position samples [Hz].
    band : (float, float)
        Angular frequencies [rad/s] the disturbance occupies (lo <= hi).
    accel : float
        Amplitude of the disturbance force per unit mass F/m [m/s^2], a sinusoid at the worst
        frequency of the band (found by :func:`peak_gain`).
    omegas : sequence of float
        ESO bandwidths [rad/s] to evaluate.
    estimated : bool
        The SF acts on the ESO's estimates (as it must with measured outputs; default).
    k : 4 floats or None
        State-feedback gains (default: the paper's).
    authority : float or None
        Largest |v| the actuators give [m/s^4] (default: :func:`rotor_authority`).

    Raises
    ------
    TradeoffOverflowError
        (a ConfigError) when a quantity of a row is not finite, naming it and the inputs it
        grows with; the rows are checked in order, the quantities in that of
        :data:`ROW_QUANTITIES`.
    ConfigError
        For an invalid input, or a bandwidth whose H2 norms :func:`h2_norm` refuses.
    """
    noise = float(noise)
    if not (math.isfinite(noise) and noise >= 0):
        raise ConfigError(f"noise must be a finite number >= 0 [m], got {noise!r}")
    rate = check_positive("rate", rate, unit="Hz")
    lo, hi = (check_positive("band", w, unit="rad/s") for w in band)
    if lo > hi:
        raise ConfigError(f"band must be (lo, hi) with lo <= hi [rad/s], got {band!r}")
    accel = float(accel)
    if not (math.isfinite(accel) and accel >= 0):
        raise ConfigError(f"accel must be a finite number >= 0 [m/s^2], got {accel!r}")
    gains = tuple(PAPER_GAINS.k[0]) if k is None else tuple(k)
    authority = rotor_authority() if authority is None else check_positive(
        "authority", authority, unit="m/s^4")
    given = {"noise": noise, "rate": rate, "band": (lo, hi), "accel": accel}

    def check(omega: float, **values: float) -> None:
        for quantity, value in values.items():
            if not math.isfinite(value):
                raise TradeoffOverflowError(quantity, omega, value, given)

    rows = []
    scale = noise / math.sqrt(rate)
    # An overflow is reported once, as a TradeoffOverflowError, not also as numpy's warnings.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        for omega in omegas:
            design = AxisDesign(k=gains, omega=float(omega), estimated=estimated)
            omega = design.omega
            rejection = peak_gain(design, "a", "e", (lo, hi))[1]
            dist = accel * rejection / math.sqrt(2.0)
            check(omega, rejection=rejection, disturbance_rms=dist)
            n_e = scale * h2_norm(design, "n", "e")
            check(omega, noise_rms=n_e)
            total = math.hypot(dist, n_e)
            check(omega, total_rms=total)
            n_v = scale * h2_norm(design, "n", "v")
            check(omega, noise_v_rms=n_v)
            rows.append(TradeoffRow(omega, rejection, dist, n_e, total, n_v,
                                    AUTHORITY_SIGMAS * n_v <= authority))
    return rows


def suggest(rows: Sequence[TradeoffRow]) -> TradeoffRow | None:
    """The feasible row of :func:`tradeoff` with the smallest predicted total RMS error.

    None when no bandwidth is feasible (the noise alone saturates the actuators).  A
    ConfigError for no rows, or for a row whose total_rms or noise_v_rms (which decides its
    feasibility) is not finite: nothing is suggested from such a trade-off.
    """
    if not rows:
        raise ConfigError("no bandwidths to choose from")
    for r in rows:
        for quantity in ("total_rms", "noise_v_rms"):
            value = getattr(r, quantity)
            if not math.isfinite(value):
                raise ConfigError(f"{ROW_QUANTITIES[quantity][0]} ({quantity}) at omega_q = "
                                  f"{r.omega:g} rad/s is {value}: no bandwidth is suggested "
                                  f"from a trade-off that is not finite")
    feasible = [r for r in rows if r.feasible]
    return min(feasible, key=lambda r: r.total_rms) if feasible else None


__all__ = ["DECOUPLE_RATIO", "GRID_PER_DECADE", "H2_TOLERANCE", "ROW_QUANTITIES", "AxisDesign",
           "TradeoffOverflowError", "TradeoffRow", "axis_matrices", "axis_system", "gain_at",
           "h2_norm", "peak_gain", "rotor_authority", "sinusoid_iae", "suggest", "tradeoff",
           "transfer"]
