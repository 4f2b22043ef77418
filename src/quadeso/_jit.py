"""The one place that decides how the numerical core is compiled.

Every function of the core is written in the subset of Python that numba compiles and decorated
with :func:`jit`.  Setting the environment variable ``NUMBA_DISABLE_JIT=1`` before importing
quadeso runs the very same functions as plain Python (slow, but steppable in a debugger); the
test suite uses this to check that the compiled and the interpreted core agree.
"""

from __future__ import annotations

import numba

jit = numba.njit(cache=True, fastmath=False, error_model="numpy")
"""Decorator for scalar-loop functions of the core (cached to disk after the first compile)."""

jit_parallel = numba.njit(cache=True, parallel=True, fastmath=False, error_model="numpy")
"""Decorator for the batch driver, whose outer loop runs on all cores with ``numba.prange``."""

prange = numba.prange
