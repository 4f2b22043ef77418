"""The compiled loop: one module, generated once per composition of blocks, compiled and cached.

:mod:`quadeso.kernel.loop` is the loop (a module like any other, run on the paper's
composition as it stands).  :func:`build.kernel_for` returns the module of the loop for a
:class:`build.Composition` (which block modules, which execution): the loop's source with its
composition header (:mod:`quadeso.kernel.template`) naming those blocks, written to the kernel
cache folder under a name that says the composition and hashes the source of quadeso's
compiled code, so an edited block never meets a stale compiled loop.  numba caches the
compiled functions of that file beside it, so the loop of a composition compiles once per
installation, and only when a scenario first uses it.
"""
