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
from collections.abc import Sequence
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


def gain_at(design: AxisDesign, inp: str, out: str, omega: Sequence[float] | np.ndarray
            ) -> np.ndarray:
    """|G(j omega)| of :func:`transfer` at the angular frequencies ``omega`` [rad/s]."""
    a, b, c, _ = axis_matrices(design)
    j_in = 1 if inp == "n" else 0
    j_out = 0 if out == "e" else 1
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    eye = np.eye(a.shape[0])
    g = np.array([c[j_out] @ np.linalg.solve(1j * x * eye - a, b[:, j_in]) for x in w])
    if inp == "a":
        g = g * (1j * w) ** 2
    return np.abs(g)


def h2_norm(design: AxisDesign, inp: str, out: str) -> float:
    """H2 norm of the transfer from ``inp`` to ``out`` (strictly proper here)."""
    from scipy.linalg import solve_continuous_lyapunov

    a, b, c, _ = axis_matrices(design)
    j_in = 1 if inp == "n" else 0
    j_out = 0 if out == "e" else 1
    if inp == "a":
        raise ConfigError("the H2 norm is for the inputs 'd' and 'n'")
    gram = solve_continuous_lyapunov(a, -np.outer(b[:, j_in], b[:, j_in]))
    return float(math.sqrt(max(c[j_out] @ gram @ c[j_out], 0.0)))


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
        frequency of the band.
    omegas : sequence of float
        ESO bandwidths [rad/s] to evaluate.
    estimated : bool
        The SF acts on the ESO's estimates (as it must with measured outputs; default).
    k : 4 floats or None
        State-feedback gains (default: the paper's).
    authority : float or None
        Largest |v| the actuators give [m/s^4] (default: :func:`rotor_authority`).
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
    grid = np.geomspace(lo, hi, 64) if hi > lo else np.array([lo])
    gains = tuple(PAPER_GAINS.k[0]) if k is None else tuple(k)
    authority = rotor_authority() if authority is None else check_positive(
        "authority", authority, unit="m/s^4")
    rows = []
    for omega in omegas:
        design = AxisDesign(k=gains, omega=float(omega), estimated=estimated)
        rejection = float(gain_at(design, "a", "e", grid).max())
        dist = accel * rejection / math.sqrt(2.0)
        scale = noise / math.sqrt(rate)
        n_e = scale * h2_norm(design, "n", "e")
        n_v = scale * h2_norm(design, "n", "v")
        rows.append(TradeoffRow(float(omega), rejection, dist, n_e, math.hypot(dist, n_e),
                                n_v, AUTHORITY_SIGMAS * n_v <= authority))
    return rows


def suggest(rows: Sequence[TradeoffRow]) -> TradeoffRow | None:
    """The feasible row of :func:`tradeoff` with the smallest predicted total RMS error.

    None when no bandwidth is feasible (the noise alone saturates the actuators).
    """
    if not rows:
        raise ConfigError("no bandwidths to choose from")
    feasible = [r for r in rows if r.feasible]
    return min(feasible, key=lambda r: r.total_rms) if feasible else None


__all__ = ["AxisDesign", "TradeoffRow", "axis_matrices", "axis_system", "gain_at", "h2_norm",
           "rotor_authority", "sinusoid_iae", "suggest", "tradeoff", "transfer"]
