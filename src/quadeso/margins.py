"""Stability margins of a scenario's loop, cut at the plant input and at the measurement.

The loop is :func:`quadeso.linearize.linearize`'s, continuous or sampled.  Each cut gives a
loop transfer L in the negative-feedback convention (the closed loop is stable when
1 + L has no zero in the right half plane, or outside the unit circle); on it:

* **gain margin** (``gain_margin``, a factor: the loop stays stable when the gain is multiplied
  by less than it) and **lower gain margin** (``gain_margin_low``: by more than it; 0 when no
  reduction destabilizes), at the phase crossovers;
* **phase margin** [deg] at the gain crossover, and the **delay margin** [s]: the smallest
  added time delay that destabilizes, the smallest over every gain crossover w of
  ((arg L(jw) + 180 deg) mod 360 deg) / w;
* the symmetric **disk margin** alpha (python-control's ``disk_margins``, skew 0) and what it
  guarantees: any gain in [(1 - alpha/2) / (1 + alpha/2), (1 + alpha/2) / (1 - alpha/2)] or
  any phase within +-2 atan(alpha/2), applied together;
* the **sensitivity peaks** Ms = max |S| and Mt = max |T| (S = 1 / (1 + L), T = L / (1 + L);
  the largest singular value for a loop cut in all channels at once).

Cuts: at the plant input each channel (thrust, tau_phi, tau_theta, tau_psi) alone with the
others closed, and all four at once; at the measurement each controlled output's measured
state (x, y, z, psi) alone, and the four at once (the measurements of velocities, angles and
rates closed); for feedback linearization, each translational axis at its linearized input
v (:func:`linearized_input_margins`).  For a cut of several channels
at once, gain and phase margins are those of the disk (a simultaneous, independent change in
every channel) and the delay margin is that of one delay common to every channel (from the
eigenvalues of L(jw)).

Gain, phase and delay margins come from the frequency response (python-control's) on
:func:`frequency_grid`, each crossing refined by Brent's method on L: python-control's own
``stability_margins`` misses crossings of sampled loops (it returned no gain crossover for the
realistic PID's thrust loop, whose delay margin is 0.18 s), and one sweep serves both
executions.  The disk margin of one channel is python-control's ``disk_margins`` on the same
grid; of several, slycot's structured singular value through it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from quadeso.linearize import COMMAND, LoopModel, UnstableLoopError, still_hover

if TYPE_CHECKING:
    import control

GRID_POINTS = 4000
"""Frequencies of :func:`frequency_grid`."""

DISK_POINTS = 200
"""Frequencies of the disk margin of a cut in several channels (a structured singular value at
each, slycot's ab13md), refined around the smallest."""

CONTROLLED = ("x", "y", "z", "psi")
"""Measured states of the controlled outputs, each a cut at the measurement."""


@dataclass(frozen=True)
class Margins:
    """The margins of one cut of the loop (see the module).

    Attributes
    ----------
    cut : str
        Where the loop is cut: ``"input thrust"``, ..., ``"input all"``, ``"output x"``, ...,
        ``"output all"``.
    channels : int
        Number of channels cut (1 or 4).
    gain_margin : float
        Factor the loop gain may grow by (inf when no increase destabilizes).
    gain_margin_low : float
        Factor it may shrink to (0 when no reduction destabilizes).
    phase_margin_deg : float
        Phase margin [deg] (inf without a gain crossover).
    delay_margin_s : float
        Smallest destabilizing added delay [s] (inf without a gain crossover).
    crossover : float
        Gain crossover frequency of the delay margin [rad/s] (NaN without one).
    disk_margin : float
        Symmetric disk margin alpha.
    disk_gain : float
        Gain factor the disk guarantees, (1 + alpha/2) / (1 - alpha/2) (inf when alpha >= 2).
    disk_phase_deg : float
        Phase the disk guarantees, 2 atan(alpha / 2) [deg].
    ms : float
        Peak of the sensitivity.
    mt : float
        Peak of the complementary sensitivity.
    """

    cut: str
    channels: int
    gain_margin: float
    gain_margin_low: float
    phase_margin_deg: float
    delay_margin_s: float
    crossover: float
    disk_margin: float
    disk_gain: float
    disk_phase_deg: float
    ms: float
    mt: float

    def as_dict(self) -> dict[str, Any]:
        """As plain data (non-finite numbers stay floats; JSON writers map them)."""
        return asdict(self)


def frequency_grid(loop: control.StateSpace, points: int = GRID_POINTS) -> np.ndarray:
    """Frequencies [rad/s] covering the loop's dynamics: log-spaced, positive.

    From 1e-3 times the smallest non-zero pole or zero magnitude (at most 1e-3 rad/s) to 1e3
    times the largest (continuous), or to just below the Nyquist frequency (discrete).
    """
    dt = loop.dt
    poles = np.asarray(loop.poles())
    if dt:  # discrete: the s-plane magnitudes of the poles
        with np.errstate(divide="ignore"):
            poles = np.log(poles[np.abs(poles) > 0].astype(complex)) / dt
    mags = np.abs(poles)
    mags = mags[mags > 1e-9]
    low = min(1e-3, 1e-3 * float(mags.min())) if mags.size else 1e-3
    if dt:
        high = math.pi / dt * (1.0 - 1e-6)
    else:
        high = 1e3 * float(mags.max()) if mags.size else 1e3
    return np.geomspace(low, max(high, 10.0 * low), points)


def _response(loop: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    """L at the frequencies, (len(omega), n_out, n_in)."""
    resp = loop.frequency_response(omega, squeeze=False)
    return np.moveaxis(np.asarray(resp.complex), -1, 0)


def _peaks(l_jw: np.ndarray) -> tuple[float, float]:
    eye = np.eye(l_jw.shape[1])
    s = np.linalg.inv(eye + l_jw)
    t = l_jw @ s
    ms = float(np.max(np.linalg.svd(s, compute_uv=False)[:, 0]))
    mt = float(np.max(np.linalg.svd(t, compute_uv=False)[:, 0]))
    return ms, mt


def _tracks(l_jw: np.ndarray) -> np.ndarray:
    """Eigenvalues of L(jw) along the grid, (n_w, n), each column one continuous branch."""
    from scipy.optimize import linear_sum_assignment

    eig = np.linalg.eigvals(l_jw)
    for i in range(1, len(eig)):
        cost = np.abs(eig[i - 1][:, None] - eig[i][None, :])
        _, order = linear_sum_assignment(cost)
        eig[i] = eig[i][order]
    return eig


def _delay_margin(l_jw: np.ndarray, omega: np.ndarray) -> tuple[float, float]:
    """(delay margin [s], its crossover [rad/s]) of one delay common to every channel.

    At a frequency w where an eigenvalue lambda of L(jw) has modulus 1, a delay tau turns it
    by -w tau; the loop reaches -1 when the turn is (arg lambda + pi) mod 2 pi.  Crossings are
    interpolated linearly in log w between grid points, on tracked branches.
    """
    eig = _tracks(l_jw)
    best, where = math.inf, math.nan
    log_w = np.log(omega)
    for k in range(eig.shape[1]):
        branch = eig[:, k]
        excess = np.abs(branch) - 1.0
        angle = np.unwrap(np.angle(branch))
        for i in np.flatnonzero(np.sign(excess[:-1]) * np.sign(excess[1:]) < 0):
            f = excess[i] / (excess[i] - excess[i + 1])
            w = math.exp(log_w[i] + f * (log_w[i + 1] - log_w[i]))
            phi = angle[i] + f * (angle[i + 1] - angle[i])
            lag = (phi + math.pi) % (2.0 * math.pi)
            if lag / w < best:
                best, where = lag / w, w
    return best, where


def _siso_margins(loop: control.StateSpace, omega: np.ndarray,
                  l_jw: np.ndarray) -> tuple[float, float, float, float, float]:
    """(gain margin, lower gain margin, phase margin [deg], delay margin [s], its crossover).

    Crossings of the grid are refined by Brent's method on L itself.
    """
    from scipy.optimize import brentq

    def at(w: float) -> complex:
        return complex(_response(loop, np.array([w]))[0, 0, 0])

    up, down = math.inf, 0.0
    imag = l_jw.imag
    for i in np.flatnonzero(np.sign(imag[:-1]) * np.sign(imag[1:]) < 0):
        w = brentq(lambda x: at(x).imag, omega[i], omega[i + 1], xtol=1e-14, rtol=1e-12)
        value = at(w)
        if value.real < 0.0:
            g = 1.0 / abs(value)
            if g > 1.0:
                up = min(up, g)
            else:
                down = max(down, g)
    phase, delay, where = math.inf, math.inf, math.nan
    excess = np.abs(l_jw) - 1.0
    for i in np.flatnonzero(np.sign(excess[:-1]) * np.sign(excess[1:]) < 0):
        w = brentq(lambda x: abs(at(x)) - 1.0, omega[i], omega[i + 1], xtol=1e-14,
                   rtol=1e-12)
        lag = (np.angle(at(w)) + math.pi) % (2.0 * math.pi)
        phase = min(phase, math.degrees(min(lag, 2.0 * math.pi - lag)))
        if lag / w < delay:
            delay, where = lag / w, w
    return up, down, phase, delay, where


def _disk_margin(loop: control.StateSpace, omega: np.ndarray) -> float:
    """The symmetric disk margin: on ``omega`` (SISO), or on a coarse grid then refined."""
    import control

    if loop.ninputs == 1:
        return float(np.asarray(control.disk_margins(loop, omega, skew=0.0)[0]))
    coarse = np.geomspace(omega[0], omega[-1], DISK_POINTS)
    values = np.asarray(control.disk_margins(loop, coarse, skew=0.0, returnall=True)[0])
    i = int(np.argmin(values))
    fine = np.geomspace(coarse[max(i - 1, 0)], coarse[min(i + 1, len(coarse) - 1)], 41)
    return float(min(values[i], np.min(control.disk_margins(loop, fine, skew=0.0,
                                                              returnall=True)[0])))


def _disk(alpha: float) -> tuple[float, float]:
    if alpha >= 2.0:
        return math.inf, math.degrees(2.0 * math.atan(alpha / 2.0))
    return ((1.0 + alpha / 2.0) / (1.0 - alpha / 2.0),
            math.degrees(2.0 * math.atan(alpha / 2.0)))


def loop_margins(loop: control.StateSpace, cut: str,
                 omega: np.ndarray | None = None) -> Margins:
    """The margins of the loop transfer ``loop`` (negative-feedback convention; see the module)."""
    omega = frequency_grid(loop) if omega is None else np.asarray(omega, dtype=float)
    n = loop.ninputs
    l_jw = _response(loop, omega)
    ms, mt = _peaks(l_jw)
    alpha = _disk_margin(loop, omega)
    disk_gain, disk_phase = _disk(alpha)
    if n == 1:
        gain_up, gain_down, phase, delay, where = _siso_margins(loop, omega, l_jw[:, 0, 0])
    else:
        delay, where = _delay_margin(l_jw, omega)
        gain_up, gain_down, phase = disk_gain, 1.0 / disk_gain, disk_phase
    return Margins(cut=cut, channels=n, gain_margin=gain_up, gain_margin_low=gain_down,
                   phase_margin_deg=phase, delay_margin_s=delay, crossover=where,
                   disk_margin=alpha, disk_gain=disk_gain, disk_phase_deg=disk_phase, ms=ms,
                   mt=mt)


def channels(loop: control.StateSpace, cut: list[int]) -> control.StateSpace:
    """The loop seen at the channels ``cut`` of ``loop`` with every other channel closed."""
    import control

    others = np.eye(loop.ninputs)
    others[cut, cut] = 0.0
    closed = control.feedback(loop, others)
    return closed[cut, cut] if len(cut) > 1 else closed[cut[0], cut[0]]


def one_channel(loop: control.StateSpace, i: int) -> control.StateSpace:
    """The loop seen at channel ``i`` of ``loop`` with every other channel closed."""
    return channels(loop, [i])


def linearized_input_margins(scenario) -> list[Margins]:
    """The cut at each translational axis's linearized input v, for feedback linearization.

    With exact feedback linearization each of x, y, z is the chain y^(4) = v + d, and the loop
    cut at v (the ESO, where there is one, reading the controller's own v) is the one-axis
    model of :mod:`quadeso.linear`: L_v = -G_dv / (1 + G_dv) from its transfer d -> v.  Rows
    ``"v x"``, ``"v y"``, ``"v z"``; none for another controller or for the LDO.
    """
    import control

    from quadeso.blocks.control.dfl import Feedback, FeedbackLinearization
    from quadeso.blocks.estimation import EsoSettings
    from quadeso.linear import AxisDesign, axis_system

    ctrl, est = scenario.controller, scenario.estimator
    if not isinstance(ctrl, FeedbackLinearization):
        return []
    if est is not None and not isinstance(est, EsoSettings):
        return []
    out = []
    for j, axis in enumerate(("x", "y", "z")):
        design = AxisDesign(k=ctrl.gains.k[j][:4], omega=None if est is None else est.omega_q,
                            order=5 if est is None else est.order_q,
                            estimated=ctrl.feedback is Feedback.ESTIMATED,
                            compensate=ctrl.compensate and est is not None)
        g_dv = axis_system(design)["v", "d"]
        out.append(loop_margins(control.feedback(-g_dv, 1, sign=1), f"v {axis}"))
    return out


def input_disk_margin(scenario) -> float:
    """The disk margin of ``scenario``'s loop at hover cut at the plant input, all at once.

    0 when the loop is unstable at hover or has no trim.  Remembered per still hover
    (:func:`quadeso.linearize.still_hover`), so the cases of a tuning that share conditions
    (hover and circle) linearize each candidate once.
    """
    return _input_disk_margin(still_hover(scenario))


@functools.lru_cache(maxsize=1024)
def _input_disk_margin(still) -> float:
    from quadeso.errors import QuadesoError
    from quadeso.linearize import linearize

    try:
        model = linearize(still)
    except QuadesoError:
        return 0.0
    if not model.stable():
        return 0.0
    return loop_margins(model.loop_at_input(), "input all").disk_margin


def margins(model: LoopModel) -> list[Margins]:
    """The margins of every cut of ``model``'s loop (see the module), input cuts first.

    Raises :class:`quadeso.linearize.UnstableLoopError` when the linearized closed loop is
    unstable (margins measure the distance to instability of a stable loop).
    """
    if not model.stable():
        poles = model.closed_loop_poles()
        worst = poles[np.argmax(np.abs(poles) if model.dt else poles.real)]
        where = "|z| = " + f"{abs(worst):.4g}" if model.dt else f"Re s = {worst.real:.4g}"
        raise UnstableLoopError(f"{model.scenario.label}: the loop is unstable at hover (a "
                                f"closed-loop pole at {where}); it has no margins")
    out = []
    at_input = model.loop_at_input()
    for i, name in enumerate(COMMAND):
        out.append(loop_margins(one_channel(at_input, i), f"input {name}"))
    out.append(loop_margins(at_input, "input all"))
    at_output = model.loop_at_output()
    measured = [model.outputs.index(name) for name in CONTROLLED]
    for name, j in zip(CONTROLLED, measured, strict=True):
        out.append(loop_margins(one_channel(at_output, j), f"output {name}"))
    out.append(loop_margins(channels(at_output, measured), "output all"))
    out.extend(linearized_input_margins(model.scenario))
    return out


__all__ = [
    "CONTROLLED",
    "GRID_POINTS",
    "Margins",
    "channels",
    "frequency_grid",
    "input_disk_margin",
    "linearized_input_margins",
    "loop_margins",
    "margins",
    "one_channel",
]
