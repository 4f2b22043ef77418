"""The one place that decides how the numerical core is compiled.

Every function of the core is written in the subset of Python that numba compiles and decorated
with :func:`jit`.  Setting the environment variable ``NUMBA_DISABLE_JIT=1`` before importing
quadeso runs the very same functions as plain Python (slow, but steppable in a debugger); the
test suite uses this to check that the compiled and the interpreted core agree.
"""

from __future__ import annotations

import numba

jit = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
"""Decorator for scalar-loop functions of the core (cached to disk after the first compile)."""

jit_inline = numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
"""Decorator for the functions of the per-step hot path, which numba inlines into their callers.

Inlining at numba's level removes the calls, with the reference counting of array arguments
they cost, and lets LLVM optimize a whole right-hand side at once.  The operations and their
order are the same as with :data:`jit`, so are the results; called from Python, such a function
runs on its own like any other.
"""

