"""Compile the loops a piece of work needs before it starts, on several cores at once.

numba compiles one composition's loop in one thread (16-45 s on a laptop core), and a first
``quadeso compare`` needs a loop per controller and execution.  :func:`warm_loops` compiles
the loops that are not in the cache yet in child processes, one per core, each writing numba's
cache; this process then loads them from it.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

from quadeso.kernel.build import Composition, cache_dir, kernel_name

WORKERS_ENV = "QUADESO_COMPILE_WORKERS"
"""Environment variable: most child processes that compile loops (default: one per core)."""


def is_cached(comp: Composition) -> bool:
    """Whether numba's cache holds the loop of ``comp`` (its ``integrate``)."""
    folder = cache_dir() / "__pycache__"
    return folder.is_dir() and any(folder.glob(f"{kernel_name(comp)}.integrate-*.nbi"))


def compile_workers() -> int:
    """Child processes for compiling: $QUADESO_COMPILE_WORKERS, else the usable cores."""
    env = os.environ.get(WORKERS_ENV)
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            from quadeso.errors import ConfigError

            raise ConfigError(f"{WORKERS_ENV} must be a whole number >= 1, got {env!r}")
        return n
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _load(scenario) -> None:
    """Run ``scenario`` for one control period: compiles its loop, or loads it from the cache.

    The measurement delay is a run-time argument of the same compiled loop; it is set to 0
    here, where a delay of more than the one period would be refused as longer than the run.
    """
    from quadeso.simulate import simulate

    simulate(scenario.with_(duration=scenario.dt * scenario.steps_per_sample, record_every=1,
                            measurement_delay=0))


def warm_loops(scenarios: Sequence, on_loop: Callable[[int], None] | None = None) -> int:
    """Compile (or load) the loop of every distinct composition of ``scenarios``.

    Loops missing from the cache are compiled in child processes, as many at once as
    :func:`compile_workers` allows, when there are two or more of them; then every loop is
    loaded here.  ``on_loop(done)`` is told how many loops are ready.  Returns the number of
    distinct loops.
    """
    from quadeso.compose import composition

    firsts: dict = {}
    for sc in scenarios:
        firsts.setdefault(composition(sc), sc)
    missing = [sc for comp, sc in firsts.items() if not is_cached(comp)]
    workers = min(compile_workers(), len(missing))
    done = 0
    if workers >= 2:
        # "spawn": a child starts clean (no numba state, no threads of this process copied).
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = [pool.submit(_load, sc) for sc in missing]
            try:
                for future in as_completed(futures):
                    future.result()
                    done += 1
                    if on_loop is not None:
                        on_loop(done)
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    for i, sc in enumerate(firsts.values()):
        _load(sc)
        if on_loop is not None:
            on_loop(max(done, i + 1))
    return len(firsts)
