"""Random numbers of the compiled loop: one seeded stream per block and run, all 64 bits used.

A block that draws (noisy sensing, turbulence) keeps its generator's state in its own work
record and seeds it in ``init_work`` from the run's seed, packed into its parameters, and a
stream number of its own.  The generator is xoshiro256** (Blackman and Vigna), its state
filled by SplitMix64 from ``seed`` and ``stream``: SplitMix64 is a bijection of 64-bit words,
so two seeds that differ in any bit (5 and 5 + 2^32, 2^53 and 2^53 + 1) start from different
states and draw different numbers.  Normal numbers come from the Box-Muller transform.

The state is a ``uint64`` array of :data:`N_STATE` words; every constant is a ``uint64`` so
that numba keeps the arithmetic in wrapping 64-bit integers.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso._jit import jit_inline

N_STATE = 4
"""Words of a generator's state."""

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_FIVE = np.uint64(5)
_NINE = np.uint64(9)
_S7, _S11, _S17, _S27, _S30, _S31, _S45 = (np.uint64(k) for k in (7, 11, 17, 27, 30, 31, 45))
_S57, _S19 = np.uint64(57), np.uint64(19)
_UNIT = 2.0**-53
_TWO_PI = 2.0 * math.pi


@jit_inline
def seed(state: np.ndarray, seed_value: int, stream: int) -> None:
    """Fill ``state`` (N_STATE,) uint64 from a seed >= 0 (all 64 bits) and a stream number."""
    x = np.uint64(seed_value) ^ (np.uint64(stream) * _MIX2)
    for i in range(N_STATE):
        x = x + _GOLDEN
        z = x
        z = (z ^ (z >> _S30)) * _MIX1
        z = (z ^ (z >> _S27)) * _MIX2
        state[i] = z ^ (z >> _S31)


@jit_inline
def next_word(state: np.ndarray) -> np.uint64:
    """The next 64-bit word of xoshiro256**; advances ``state``."""
    s0, s1, s2, s3 = state[0], state[1], state[2], state[3]
    m = s1 * _FIVE
    result = ((m << _S7) | (m >> _S57)) * _NINE
    t = s1 << _S17
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << _S45) | (s3 >> _S19)
    state[0], state[1], state[2], state[3] = s0, s1, s2, s3
    return result


@jit_inline
def uniform(state: np.ndarray) -> float:
    """A uniform number in [0, 1) with 53 random bits."""
    return float(next_word(state) >> _S11) * _UNIT


@jit_inline
def normal(state: np.ndarray) -> float:
    """A standard normal number (Box-Muller, one of the pair)."""
    u1 = (float(next_word(state) >> _S11) + 1.0) * _UNIT  # in (0, 1]: the log is finite
    u2 = float(next_word(state) >> _S11) * _UNIT
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


__all__ = ["N_STATE", "next_word", "normal", "seed", "uniform"]
