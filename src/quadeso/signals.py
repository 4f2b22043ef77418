"""Sums of sinusoids: the parametric family of the paper's disturbances and references.

A signal with C channels is ``s_c(t) = offset_c + sum_k A_ck sin(W_ck t + P_ck)``; its n-th time
derivative is ``sum_k A_ck W_ck^n sin(W_ck t + P_ck + n pi/2)`` (plus the offset when n = 0), so
every derivative a controller or a true-state computation needs is exact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quadeso._jit import jit
from quadeso.errors import ConfigError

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
        for name in ("amplitude", "frequency", "phase"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"sine {name} must be a finite number, got {value!r}")
        if self.frequency < 0:
            raise ConfigError(f"sine frequency must be >= 0 rad/s, got {self.frequency}")


@dataclass(frozen=True, slots=True)
class Channel:
    """One scalar signal: a constant offset plus a sum of sines."""

    offset: float = 0.0
    terms: tuple[Sine, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not isinstance(self.offset, int | float) or not math.isfinite(self.offset):
            raise ConfigError(f"signal offset must be a finite number, got {self.offset!r}")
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
def eval_sines(amp: np.ndarray, freq: np.ndarray, phase: np.ndarray, offset: np.ndarray,
               t: float, order: int) -> np.ndarray:
    """``order``-th derivative of every packed channel at time ``t`` (numerical core)."""
    n = amp.shape[0]
    out = np.empty(n)
    shift = order * (math.pi / 2.0)
    for c in range(n):
        acc = offset[c] if order == 0 else 0.0
        for k in range(amp.shape[1]):
            a = amp[c, k]
            if a != 0.0:
                w = freq[c, k]
                acc += a * w**order * math.sin(w * t + phase[c, k] + shift)
        out[c] = acc
    return out
