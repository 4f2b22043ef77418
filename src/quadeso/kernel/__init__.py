"""The compiled loop: generated once per composition of blocks, compiled and cached on disk.

:func:`build.kernel_for` returns the module of the loop for a :class:`build.Composition` (which
block modules, which execution).  Its source is :data:`template.SOURCE` with the block modules
filled in; it is written to the kernel cache folder under a name that hashes the source of
quadeso's compiled code, so an edited block never meets a stale compiled loop.  numba caches the
compiled functions of that file beside it, so the loop of a composition compiles once per
installation, and only when a scenario first uses it.
"""
