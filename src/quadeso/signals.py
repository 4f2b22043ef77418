"""Sums of sinusoids: the parametric family of the paper's disturbances and references.

A signal with C channels is ``s_c(t) = offset_c + sum_k A_ck sin(W_ck t + P_ck)``; its n-th time
derivative is ``sum_k A_ck W_ck^n sin(W_ck t + P_ck + n pi/2)`` (plus the offset when n = 0), so
every derivative a controller or a true-state computation needs is exact.

The compiled core evaluates packed channels in two steps that write into a caller's buffers and
allocate nothing: :func:`sine_table_into` computes the sine and cosine of each distinct term once
per time (the terms are listed by :func:`plan_sines` when a run starts), and
:func:`eval_planned_sines_into` combines them into any derivative order.
:func:`eval_sines_into` and :func:`eval_sines` are the allocating forms.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quadeso._jit import jit, jit_inline
from quadeso.errors import ConfigError
from quadeso.validation import check_finite, check_nonnegative, show

MAX_TERMS = 8
"""Most sinusoidal terms per channel that the packed (compiled) representation holds."""


@dataclass(frozen=True, slots=True)
class Sine:
    """One term ``amplitude * sin(frequency * t + phase)``.

    Attributes
    ----------
    amplitude : float
        In the channel's unit (N, N m, m or rad).
    frequency : float
        Angular frequency [rad/s], >= 0.
    phase : float
        [rad].
    """

    amplitude: float
    frequency: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        # Stored as Python floats (numpy scalars are welcome; bool, str, arrays are not).
        for name in ("amplitude", "phase"):
            object.__setattr__(self, name, check_finite(f"sine {name}", getattr(self, name)))
        object.__setattr__(self, "frequency", check_nonnegative("sine frequency",
                                                                self.frequency, unit="rad/s"))


@dataclass(frozen=True, slots=True)
class Channel:
    """One scalar signal: a constant offset plus a sum of sines."""

    offset: float = 0.0
    terms: tuple[Sine, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", check_finite("signal offset", self.offset))
        if isinstance(self.terms, Sine | str | bytes) or not hasattr(self.terms, "__iter__"):
            raise ConfigError(f"signal terms must be a sequence of quadeso.signals.Sine, got "
                              f"{show(self.terms)}")
        object.__setattr__(self, "terms", tuple(self.terms))
        for term in self.terms:
            if not isinstance(term, Sine):
                raise ConfigError(f"signal terms must be quadeso.signals.Sine terms, got "
                                  f"{show(term)}")
        if len(self.terms) > MAX_TERMS:
            raise ConfigError(f"a signal channel holds at most {MAX_TERMS} sine terms, "
                              f"got {len(self.terms)}")

    def __call__(self, t: float | np.ndarray, order: int = 0) -> float | np.ndarray:
        """Evaluate the ``order``-th time derivative at ``t``."""
        t = np.asarray(t, dtype=float)
        out = np.full_like(t, self.offset if order == 0 else 0.0)
        for s in self.terms:
            out = out + s.amplitude * s.frequency**order * np.sin(
                s.frequency * t + s.phase + order * np.pi / 2)
        return out if out.ndim else float(out)


class ChannelSet:
    """Mixin of a record of named channels: evaluation and packing of all of them at once."""

    __slots__ = ()

    @property
    def channels(self) -> tuple[Channel, ...]:
        """The channels in their fixed order (defined by each record)."""
        raise NotImplementedError

    def __call__(self, t: float | np.ndarray, order: int = 0) -> np.ndarray:
        """Values (or ``order``-th derivatives) of every channel at ``t``; shape (C, ...)."""
        return np.array([ch(t, order) for ch in self.channels])

    def pack(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Arrays (amplitude, frequency, phase, offset) for the numerical core."""
        return pack_channels(self.channels)


def pack_channels(channels: Sequence[Channel]) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                         np.ndarray]:
    """Pack channels into (amplitude, frequency, phase, offset) arrays for the core."""
    n = len(channels)
    amp = np.zeros((n, MAX_TERMS))
    freq = np.zeros((n, MAX_TERMS))
    phase = np.zeros((n, MAX_TERMS))
    offset = np.zeros(n)
    for c, ch in enumerate(channels):
        offset[c] = ch.offset
        for k, s in enumerate(ch.terms):
            amp[c, k], freq[c, k], phase[c, k] = s.amplitude, s.frequency, s.phase
    return amp, freq, phase, offset


@jit
def plan_sines(amp: np.ndarray, freq: np.ndarray, phase: np.ndarray, start: np.ndarray,
               term: np.ndarray, source: np.ndarray) -> None:
    """List the terms that contribute, and which of them share a sine, to evaluate it once.

    Terms of zero amplitude contribute nothing, and terms with equal frequency and phase have
    bit-identical sines at any time and derivative order (the paper's T_x and T_y are the same
    channel, and T_x repeats sin 0.5t).  A term (c, k) has the flat index c * MAX_TERMS + k.

    Parameters
    ----------
    amp, freq, phase : ndarray, shape (C, MAX_TERMS)
        Packed terms (see :func:`pack_channels`).
    start : ndarray of int, shape (C + 1,)
        Overwritten: the terms of nonzero amplitude are listed channel by channel in increasing
        k, those of channel c at positions ``start[c]`` to ``start[c + 1] - 1``.
    term : ndarray of int, shape (C * MAX_TERMS,)
        Overwritten with the index k of each listed term.
    source : ndarray of int, shape (C * MAX_TERMS,)
        Overwritten with the flat index of the first term (in flat order) of nonzero amplitude
        with the same frequency and phase as each listed term; that term computes the sine.
    """
    n_terms = amp.shape[1]
    n = 0
    for c in range(amp.shape[0]):
        start[c] = n
        for k in range(n_terms):
            if amp[c, k] == 0.0:
                continue
            term[n] = k
            source[n] = c * n_terms + k
            for e in range(c * n_terms + k):
                ce, ke = e // n_terms, e % n_terms
                if (amp[ce, ke] != 0.0 and freq[ce, ke] == freq[c, k]
                        and phase[ce, ke] == phase[c, k]):
                    source[n] = e
                    break
            n += 1
    start[amp.shape[0]] = n


@jit_inline
def sine_table_into(freq: np.ndarray, phase: np.ndarray, start: np.ndarray, term: np.ndarray,
                    source: np.ndarray, t: float, sin_out: np.ndarray,
                    cos_out: np.ndarray) -> None:
    """Sine and cosine of every distinct term's argument W t + P at time ``t``.

    Parameters
    ----------
    freq, phase : ndarray, shape (C, MAX_TERMS)
    start, term, source : ndarray of int
        Plan of these terms from :func:`plan_sines`.
    t : float
        Time [s].
    sin_out, cos_out : ndarray, shape (C * MAX_TERMS,)
        Overwritten at the flat index of each term that computes its sine (see ``source``).
    """
    n_terms = freq.shape[1]
    for c in range(freq.shape[0]):
        for i in range(start[c], start[c + 1]):
            k = term[i]
            if source[i] == c * n_terms + k:
                arg = freq[c, k] * t + phase[c, k]
                sin_out[source[i]] = math.sin(arg)
                cos_out[source[i]] = math.cos(arg)


N_STEPPED_TIMES = 2
"""The stage times RK4 asks for after a grid point t: t + h/2 and t + h."""
STAGE_FRACTION = (0.5, 1.0)


@jit_inline
def rotation_table_into(freq: np.ndarray, start: np.ndarray, term: np.ndarray,
                        source: np.ndarray, h: float, sin_rot: np.ndarray,
                        cos_rot: np.ndarray) -> None:
    """Sines and cosines of W * f h for each distinct term and f in :data:`STAGE_FRACTION`.

    ``sin_rot``, ``cos_rot`` have shape (2, C * MAX_TERMS) and are written at the flat index of
    each term that computes its sine (see :func:`plan_sines`).
    """
    n_terms = freq.shape[1]
    for c in range(freq.shape[0]):
        for i in range(start[c], start[c + 1]):
            k = term[i]
            if source[i] == c * n_terms + k:
                for s in range(N_STEPPED_TIMES):
                    angle = freq[c, k] * (STAGE_FRACTION[s] * h)
                    sin_rot[s, source[i]] = math.sin(angle)
                    cos_rot[s, source[i]] = math.cos(angle)


@jit_inline
def anchor_sine_table_into(freq: np.ndarray, phase: np.ndarray, start: np.ndarray,
                           term: np.ndarray, source: np.ndarray, t: float, h: float,
                           w) -> None:
    """Exact sine table at the grid point ``t``, kept as the anchor of the step to t + h.

    ``w`` is a work record with the fields of :func:`stepped_fields`.
    """
    sine_table_into(freq, phase, start, term, source, t, w["anchor_sin"], w["anchor_cos"])
    w["anchor_time"][0] = t
    for s in range(N_STEPPED_TIMES):
        w["stage_times"][s] = t + STAGE_FRACTION[s] * h


@jit_inline
def stepped_sine_table_into(freq: np.ndarray, phase: np.ndarray, start: np.ndarray,
                            term: np.ndarray, source: np.ndarray, t: float, w) -> None:
    """Sine table at ``t`` into ``w["sin"]``, ``w["cos"]``, from the anchor where it can be.

    RK4 asks for the signals at a grid point t_n, then at t_n + h/2 and t_n + h, computed as
    ``t_n + 0.5 * h`` and ``t_n + 1.0 * h``.  With the exact table at t_n as the anchor
    (:func:`anchor_sine_table_into`, called by the loop at each grid point), the table at those
    two times is the anchor's rotated by W h/2 and W h (sin(a + b) = sin a cos b + cos a sin b),
    which costs no sine; any other time is computed directly.  The rotated values agree with the
    direct ones to rounding, and every grid point is exact, so nothing accumulates.
    """
    sin_out, cos_out = w["sin"], w["cos"]
    anchor_sin, anchor_cos = w["anchor_sin"], w["anchor_cos"]
    n_terms = freq.shape[1]
    if t == w["anchor_time"][0]:
        for c in range(freq.shape[0]):
            for i in range(start[c], start[c + 1]):
                j = source[i]
                if j == c * n_terms + term[i]:
                    sin_out[j] = anchor_sin[j]
                    cos_out[j] = anchor_cos[j]
        return
    stage = -1
    if t == w["stage_times"][0]:
        stage = 0
    elif t == w["stage_times"][1]:
        stage = 1
    if stage < 0:
        sine_table_into(freq, phase, start, term, source, t, sin_out, cos_out)
        return
    sin_rot, cos_rot = w["sin_rot"][stage], w["cos_rot"][stage]
    for c in range(freq.shape[0]):
        for i in range(start[c], start[c + 1]):
            j = source[i]
            if j == c * n_terms + term[i]:
                sa, ca = anchor_sin[j], anchor_cos[j]
                sin_out[j] = sa * cos_rot[j] + ca * sin_rot[j]
                cos_out[j] = ca * cos_rot[j] - sa * sin_rot[j]


@jit_inline
def init_stepped_work(amp: np.ndarray, freq: np.ndarray, phase: np.ndarray, h: float,
                      w) -> None:
    """Prepare a zeroed work record for the terms (amp, freq, phase) and the RK4 step ``h``.

    The record has the fields of :func:`stepped_fields`, ``time`` and the plan fields
    ``start``, ``term``, ``source``.
    """
    w["time"] = math.nan
    w["stage_times"][:] = math.nan
    w["anchor_time"][0] = math.nan
    plan_sines(amp, freq, phase, w["start"], w["term"], w["source"])
    rotation_table_into(freq, w["start"], w["term"], w["source"], h, w["sin_rot"], w["cos_rot"])


def stepped_fields(n: int) -> list[tuple]:
    """Work-record fields of :func:`stepped_sine_table_into` for ``n`` flat terms."""
    return [("sin", "f8", (n,)), ("cos", "f8", (n,)), ("anchor_sin", "f8", (n,)),
            ("anchor_cos", "f8", (n,)), ("sin_rot", "f8", (N_STEPPED_TIMES, n)),
            ("cos_rot", "f8", (N_STEPPED_TIMES, n)), ("stage_times", "f8", (N_STEPPED_TIMES,)),
            ("anchor_time", "f8", (1,))]


@jit_inline
def eval_planned_sines_into(amp: np.ndarray, freq: np.ndarray, offset: np.ndarray,
                            start: np.ndarray, term: np.ndarray, source: np.ndarray, order: int,
                            sin_tab: np.ndarray, cos_tab: np.ndarray, out: np.ndarray) -> None:
    """Write the ``order``-th derivative of every packed channel into ``out``.

    The time is the one ``sin_tab`` and ``cos_tab`` were made at (:func:`sine_table_into`);
    d^n/dt^n sin(W t + P) = W^n times sin, cos, -sin, -cos of the argument for n mod 4 = 0..3.

    Parameters
    ----------
    amp, freq : ndarray, shape (C, MAX_TERMS)
        Packed terms (see :func:`pack_channels`).
    offset : ndarray, shape (C,)
    start, term, source : ndarray of int
        Plan of these terms from :func:`plan_sines`.
    order : int
        Derivative order n >= 0.
    sin_tab, cos_tab : ndarray, shape (C * MAX_TERMS,)
        From :func:`sine_table_into`.
    out : ndarray, shape (C,)
        Overwritten with the C channel values.
    """
    quadrant = order % 4
    sign = 1.0 if quadrant < 2 else -1.0
    use_cos = quadrant % 2 == 1
    for c in range(amp.shape[0]):
        acc = offset[c] if order == 0 else 0.0
        for i in range(start[c], start[c + 1]):
            k = term[i]
            base = cos_tab[source[i]] if use_cos else sin_tab[source[i]]
            acc += amp[c, k] * freq[c, k]**order * (sign * base)
        out[c] = acc


@jit
def eval_sines_into(amp: np.ndarray, freq: np.ndarray, phase: np.ndarray, offset: np.ndarray,
                    t: float, order: int, out: np.ndarray) -> None:
    """Write the ``order``-th derivative of every packed channel at time ``t`` into ``out``.

    Same as :func:`sine_table_into` and :func:`eval_planned_sines_into` with a plan made on the
    spot (this form allocates the plan; the integrator makes it once per run instead).
    """
    start = np.empty(amp.shape[0] + 1, dtype=np.int64)
    term = np.empty(amp.size, dtype=np.int64)
    source = np.empty(amp.size, dtype=np.int64)
    plan_sines(amp, freq, phase, start, term, source)
    sin_tab = np.empty(amp.size)
    cos_tab = np.empty(amp.size)
    sine_table_into(freq, phase, start, term, source, t, sin_tab, cos_tab)
    eval_planned_sines_into(amp, freq, offset, start, term, source, order, sin_tab, cos_tab, out)


@jit
def eval_sines(amp: np.ndarray, freq: np.ndarray, phase: np.ndarray, offset: np.ndarray,
               t: float, order: int) -> np.ndarray:
    """``order``-th derivative of every packed channel at time ``t``, as a new array.

    Allocating form of :func:`eval_sines_into` (same arguments, minus ``out``).
    """
    out = np.empty(amp.shape[0])
    eval_sines_into(amp, freq, phase, offset, t, order, out)
    return out
