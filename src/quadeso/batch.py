"""Many scenarios at once: a base scenario plus named changes to any field, run on all cores.

A :class:`Batch` is a base :class:`quadeso.scenario.Scenario` and, for each changed key, one
value per scenario.  Keys are the dotted field paths of scenario and study files
(``plant.mass``, ``controller.position_bandwidth``, ``rotors.time_constant``,
``sensors.position_noise``, ``disturbance.tx.terms[0].phase``, a whole ``controller`` table,
...; see :mod:`quadeso.changes`).  Scenario ``i`` is :meth:`Batch.scenario`, the base with
the i-th values applied by the records' own constructors: it is checked, and its derived
values (rotor hover speeds, initial thrust, a model that follows the plant, ESO gains) are
made, by the very code a single run uses, and packed by the same ``pack``.  A batch keeps no
rule of its own.

Every scenario is built and packed before any runs, and an error names the scenario index and
the key.  Scenarios whose blocks differ run on the loop of their own composition.  Blocks'
checks and packed records are remembered for equal records and contexts, so a batch that
changes one block re-checks and re-packs that block only.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadeso import status as st
from quadeso.blocks import metrics as metrics_block
from quadeso.blocks.metrics import metric_values
from quadeso.changes import ChangePlan
from quadeso.compose import BLOCK_KINDS, composition, pack
from quadeso.errors import ConfigError, Interrupted
from quadeso.kernel.build import Composition, compile_lock, kernel_for
from quadeso.result import Metrics, metrics_from_quadrature
from quadeso.scenario import Scenario
from quadeso.status import Status, status_of
from quadeso.validation import show
from quadeso.watch import (
    ProgressBar,
    ProgressOption,
    check_progress_option,
    new_control,
    run_watched,
)

DEFAULT_CHUNK = 8192
BATCH_THREADS = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
    os.cpu_count() or 1)
"""Worker threads of a batch: the cores this process may run on."""

RESULT_BYTES = 512
"""Memory a batch keeps per scenario for its results [bytes]: status, time, metrics and
label, about 400 bytes whatever the loop's state, rounded up."""

PACKED_SHARE = 4
"""A batch keeps the packed records of all its scenarios for the run when they need at most
1/PACKED_SHARE of :func:`memory_budget`; a larger batch is checked first and packed again a
chunk at a time."""

PACK_PROCESSES_FROM = 16_384
"""Scenarios from which a batch that changes something is built, checked and packed in
worker processes, one per core, a chunk per task (on Linux, where they are forked from the
calling process; elsewhere, and below this, in the calling process)."""

MAX_SCENARIOS = 2**62
"""Most scenarios a batch may hold (its indices are 64-bit integers)."""


def memory_budget() -> int:
    """Bytes a batch may hold: half of this machine's physical memory (4 GiB if unknown).

    ``QUADESO_BATCH_MEMORY`` (bytes) overrides it.
    """
    env = os.environ.get("QUADESO_BATCH_MEMORY")
    if env:
        try:
            value = int(float(env))
        except ValueError:
            raise ConfigError(f"QUADESO_BATCH_MEMORY must be a number of bytes, got "
                              f"{env!r}") from None
        if value <= 0:
            raise ConfigError(f"QUADESO_BATCH_MEMORY must be > 0 bytes, got {env!r}")
        return value
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (AttributeError, OSError, ValueError):
        return 4 * 2**30


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_size(n: int, per_scenario: int = RESULT_BYTES) -> None:
    """Refuse ``n`` scenarios whose results would not fit in :func:`memory_budget`.

    Checked before anything is allocated; the message says how many fit.
    """
    budget = memory_budget()
    need = n * per_scenario
    if n > MAX_SCENARIOS or need > budget:
        fit = budget // per_scenario
        raise ConfigError(f"a batch of {n:.3g} scenarios needs about {_gib(need)} for its "
                          f"results, more than the {_gib(budget)} a batch may use (half of "
                          f"this machine's memory; QUADESO_BATCH_MEMORY sets it): at most "
                          f"{fit:,} scenarios fit; split the work into batches or run it as a "
                          f"study, which keeps one chunk at a time")


def _is_values(raw: Any) -> bool:
    return isinstance(raw, Sequence | np.ndarray | range) and not isinstance(raw, str | bytes)


@dataclass(frozen=True)
class Batch:
    """N scenarios: one base scenario and, per changed key, one value per scenario.

    Attributes
    ----------
    base : Scenario
    vary : mapping
        Dotted key (see :mod:`quadeso.changes`) -> a sequence of N values, the i-th for
        scenario i (a list, a tuple, a range or an array whose first axis is the scenario):
        numbers, strings, lists and tables as a scenario file writes them, or typed values
        (enums, records).  Values are kept as given: integers stay integers (seeds keep all
        64 bits).
    n : int or None
        Number of scenarios when nothing varies (:meth:`replicate`); else None (the length
        of the values).
    """

    base: Scenario
    vary: Mapping[str, Any] = field(default_factory=dict)
    n: int | None = None
    _size: int = field(init=False, repr=False, compare=False, default=0)
    _plan: Any = field(init=False, repr=False, compare=False, default=None)
    _columns: tuple = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self) -> None:
        if not isinstance(self.base, Scenario):
            raise ConfigError(f"a batch's base must be a quadeso Scenario, got "
                              f"{type(self.base).__name__}")
        if not isinstance(self.vary, Mapping):
            raise ConfigError(f"a batch's changes must be a mapping {{key: values}}, e.g. "
                              f"{{'plant.mass': [0.5, 0.6]}}, got {show(self.vary)}")
        if not self.vary and self.n is None:
            raise ConfigError("a batch needs at least one changed key {key: values}, or n "
                              "copies of its base (Batch.replicate)")
        lengths: dict[str, int] = {}
        plan = ChangePlan(self.base, list(self.vary))
        for key, raw in self.vary.items():
            if not _is_values(raw):
                raise ConfigError(f"batch key {key!r} needs a sequence of values, one per "
                                  f"scenario (a list or an array whose first axis is the "
                                  f"scenario), got {show(raw)}")
            lengths[key] = len(raw)
        if len(set(lengths.values())) > 1:
            raise ConfigError(f"changed keys have different numbers of scenarios: {lengths}")
        if self.n is not None:
            if isinstance(self.n, bool) or not isinstance(self.n, int | np.integer) \
                    or self.n < 1:
                raise ConfigError(f"a batch needs a whole number >= 1 of scenarios, got "
                                  f"{self.n!r}")
            if lengths and next(iter(lengths.values())) != self.n:
                raise ConfigError(f"n = {self.n} but the changed keys have "
                                  f"{next(iter(lengths.values()))} values")
        size = int(self.n) if self.n is not None else next(iter(lengths.values()))
        if size == 0:
            raise ConfigError("the batch is empty (the changed keys have 0 values)")
        check_size(size)
        object.__setattr__(self, "_size", size)
        object.__setattr__(self, "_plan", plan)
        object.__setattr__(self, "_columns", tuple(self.vary.values()))

    @classmethod
    def replicate(cls, base: Scenario, n: int) -> Batch:
        """``n`` copies of ``base`` (to time the kernel, or with seeds varied afterwards)."""
        if not isinstance(base, Scenario):
            raise ConfigError(f"a batch's base must be a quadeso Scenario, got "
                              f"{type(base).__name__}")
        return cls(base, {}, n=n)

    def __len__(self) -> int:
        return self._size

    def scenario(self, i: int) -> Scenario:
        """Scenario ``i``: the base with its changes, built and checked as a single run.

        ConfigError names the index, the key and the record's reason.
        """
        if not 0 <= i < len(self):
            raise IndexError(f"scenario {i} of a batch of {len(self)}")
        if not self.vary:
            return self.base
        try:
            return self._plan.apply([values[i] for values in self._columns])
        except ConfigError as err:
            raise ConfigError(f"scenario {i}: {err}") from None


class _Group:
    """Packed scenarios of one composition, in kernel argument order.

    Records are written into arrays made for ``capacity`` scenarios (stacking thousands of
    0-d records afterwards costs about as much as building them).
    """

    def __init__(self, comp: Composition, kernel: Any, first: Any, capacity: int) -> None:
        self.comp = comp
        self.kernel = kernel
        self.index: list[int] = []
        self.params = {k: np.empty(capacity, dtype=first.params[k].dtype) for k in BLOCK_KINDS}
        self.z0 = np.empty((capacity, first.z0.shape[0]))
        self.s0 = np.empty((capacity, first.s0.shape[0]))
        self.dt: list[float] = []
        self.n_steps: list[int] = []
        self.n_sub: list[int] = []
        self.delay: list[int] = []
        self.label: list[str] = []

    def add(self, i: int, sc: Scenario, packed: Any) -> None:
        """Scenario ``i`` with its packed records."""
        j = len(self.index)
        self.index.append(i)
        for k in BLOCK_KINDS:
            self.params[k][j] = packed.params[k]
        self.z0[j] = packed.z0
        self.s0[j] = packed.s0
        self.dt.append(sc.dt)
        self.n_steps.append(sc.n_steps)
        self.n_sub.append(sc.steps_per_sample)
        self.delay.append(sc.measurement_delay)
        self.label.append(sc.label)

    def fill(self, sc: Scenario, packed: Any, indices: range) -> None:
        """The scenarios ``indices``, all equal to ``sc``."""
        m = len(indices)
        self.index = list(indices)
        for k in BLOCK_KINDS:
            self.params[k][:m] = packed.params[k]
        self.z0[:m] = packed.z0
        self.s0[:m] = packed.s0
        self.dt, self.n_steps = [sc.dt] * m, [sc.n_steps] * m
        self.n_sub, self.delay = [sc.steps_per_sample] * m, [sc.measurement_delay] * m
        self.label = [sc.label] * m

    @property
    def nbytes(self) -> int:
        """Memory of the packed records."""
        return sum(v.nbytes for v in self.params.values()) + self.z0.nbytes + self.s0.nbytes

    def arrays(self) -> tuple:
        """(params by kind, z0, s0, dt, n_steps, n_sub, delay) of the scenarios added."""
        m = len(self.index)
        return ({k: v[:m] for k, v in self.params.items()}, self.z0[:m], self.s0[:m],
                np.array(self.dt), np.array(self.n_steps, dtype=np.int64),
                np.array(self.n_sub, dtype=np.int64), np.array(self.delay, dtype=np.int64))


def _pack_range(batch: Batch, start: int, stop: int,
                on_scenario: Callable[[int], None] | None = None) -> list[_Group]:
    """Scenarios start..stop-1 built, checked and packed, grouped by composition.

    ``on_scenario(k)`` is told after each k scenarios are done.
    """
    groups: dict[Composition, _Group] = {}
    if not batch.vary:  # n copies of the base: built and packed once
        sc = batch.base
        comp = composition(sc)
        kernel = kernel_for(comp)
        packed = pack(sc, kernel, copy=False, comp=comp)
        group = _Group(comp, kernel, packed, stop - start)
        group.fill(sc, packed, range(start, stop))
        if on_scenario is not None:
            on_scenario(stop - start)
        return [group]
    for i in range(start, stop):
        sc = batch.scenario(i)
        comp = composition(sc)
        group = groups.get(comp)
        kernel = kernel_for(comp) if group is None else group.kernel
        try:
            packed = pack(sc, kernel, copy=False, comp=comp)
        except ConfigError as err:
            raise ConfigError(f"scenario {i}: {err}") from None
        if group is None:
            group = groups[comp] = _Group(comp, kernel, packed, stop - start)
        group.add(i, sc, packed)
        if on_scenario is not None:
            on_scenario(1)
    return list(groups.values())


def _checked_chunks(batch: Batch, starts: range, chunk: int,
                    advance: Callable[[int], None]) -> Iterator[list[_Group]]:
    """The packed groups of each chunk of ``batch``, in order (``advance(k)``: k more done).

    Building, checking and packing is Python, one core's work; a large batch that changes
    something spreads its chunks over one forked process per core.  A chunk's ConfigError
    (which names its scenario) is raised when its turn comes, so the first refused scenario
    is the one reported, as in one process.
    """
    n = len(batch)
    # A daemonic process (a Dask or multiprocessing worker running a study's chunk) may not
    # start processes of its own.
    procs = BATCH_THREADS if (batch.vary and n >= PACK_PROCESSES_FROM and BATCH_THREADS > 1
                              and sys.platform.startswith("linux")
                              and not multiprocessing.current_process().daemon) else 0
    if not procs:
        for s in starts:
            yield _pack_range(batch, s, min(n, s + chunk), advance)
        return
    pool = multiprocessing.get_context("fork").Pool(procs, _pack_worker_init, (batch,))
    try:
        for groups in pool.imap(_pack_worker, [(s, min(n, s + chunk)) for s in starts]):
            for g in groups:
                g.kernel = kernel_for(g.comp)
            advance(sum(len(g.index) for g in groups))
            yield groups
        pool.close()
    finally:
        pool.terminate()  # at once on an error or Ctrl-C; after close(), once all is done
        pool.join()


_WORKER_BATCH: list[Batch] = []


def _pack_worker_init(batch: Batch) -> None:
    """In a packing process: the batch is this process's; Ctrl-C is the caller's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER_BATCH[:] = [batch]


def _pack_worker(span: tuple[int, int]) -> list[_Group]:
    """In a packing process: the groups of scenarios span[0]..span[1]-1, ready to send."""
    groups = _pack_range(_WORKER_BATCH[0], *span)
    for g in groups:
        m = len(g.index)
        g.kernel = None  # a module: the caller loads it again (already loaded there)
        g.params = {k: v[:m] for k, v in g.params.items()}  # only the rows in use travel
        g.z0, g.s0 = g.z0[:m], g.s0[:m]
    return groups


@dataclass(frozen=True)
class BatchResult:
    """End results of a batch (no time series).

    Attributes
    ----------
    status : ndarray of str (N,)
        :class:`quadeso.status.Status` value of each scenario; ``"not-run"`` for scenarios an
        interruption left undone (their metrics are NaN).
    t_stop : ndarray (N,)
        Time each scenario reached [s].
    iae, ise, itae, effort, max_abs, rms : ndarray (N, 4)
        Metrics per scenario and axis (x, y, z, psi), over [0, t_stop].
    dt : ndarray (N,)
        RK4 step of each scenario [s].
    completed : int
        Number of scenarios that ran to their end, whether they succeeded or failed (all of
        them unless interrupted).
    label : ndarray of str (N,)
        Name of each scenario's controller (with its estimator).
    saturated_s : ndarray (N,)
        Largest time one rotor spent at a limit [s] (the rotors' ``sat_i`` states at
        ``t_stop``); NaN for scenarios without rotors.
    max_tilt : ndarray (N,)
        Largest tilt on the grid of integration steps [rad].
    thrust_rms : ndarray (N,)
        RMS deviation of the applied thrust from the weight, as a fraction of the weight.
    """

    status: np.ndarray
    t_stop: np.ndarray
    iae: np.ndarray
    ise: np.ndarray
    itae: np.ndarray
    effort: np.ndarray
    max_abs: np.ndarray
    rms: np.ndarray
    dt: np.ndarray
    completed: int
    label: np.ndarray
    saturated_s: np.ndarray
    max_tilt: np.ndarray
    thrust_rms: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Boolean mask of scenarios that reached their final time."""
        return self.status == Status.OK.value

    def metrics(self, i: int) -> Metrics:
        """Metrics of scenario ``i`` in the form a single run reports."""
        q = np.concatenate([self.iae[i], self.ise[i], self.itae[i], self.effort[i],
                            [self.thrust_rms[i] ** 2 * self.t_stop[i]]])
        return metrics_from_quadrature(q, self.max_abs[i], float(self.t_stop[i]),
                                       float(self.max_tilt[i]))

    def failures(self) -> list[str]:
        """One message per failed scenario, naming its index, time and reason."""
        out = []
        undone = (self.status == "not-run") | (self.status == Status.INTERRUPTED.value)
        for i in np.flatnonzero((~self.ok) & ~undone):
            msg = Status(self.status[i]).message(float(self.t_stop[i]), float(self.dt[i]))
            out.append(f"scenario {i}: {msg}")
        return out


def run_batch(batch: Batch, *, chunk: int = DEFAULT_CHUNK,
              progress: ProgressOption | Callable[[int, int], None] = None) -> BatchResult:
    """Build and check every scenario of ``batch``, then run them all on all cores.

    Memory does not grow with the number of steps: only end results are kept.  Scenarios run
    in chunks of ``chunk``.  ``progress`` is None (a bar when stderr is a terminal and the
    batch takes more than two seconds), True, False, or a callable ``progress(done, total)``
    called after each chunk.  Ctrl-C stops the running scenarios within about a millisecond
    and raises :class:`quadeso.errors.Interrupted`; its ``partial`` is the BatchResult with
    what finished (``completed`` < N), the scenarios it cut short (status ``interrupted``,
    metrics up to ``t_stop``) and the rest (``not-run``).
    """
    if not isinstance(batch, Batch):
        raise ConfigError(f"run_batch needs a quadeso Batch, got {type(batch).__name__}")
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise ConfigError(f"chunk must be a whole number >= 1, got {chunk!r}")
    callback = progress if callable(progress) else None
    option = None if callback is not None else check_progress_option(
        progress, "progress (None, True, False or a callable (done, total))")
    n = len(batch)
    starts = range(0, n, chunk)
    ends = _Ends.empty(n, batch.base.label)
    interrupted = False
    # Every scenario is built and packed before any runs.  The packed chunks are kept when
    # they fit in a share of the memory budget; else they are packed again as each chunk runs.
    checking = ProgressBar(n, "checking", "scenario", option)
    kept: list[list[_Group]] = []
    keep = True
    try:
        for groups in _checked_chunks(batch, starts, chunk, checking.advance):
            if keep:
                kept.append(groups)
                size = sum(g.nbytes for g in groups) * max(1, len(starts))
                keep = size <= memory_budget() // PACKED_SHARE
                if not keep:
                    kept.clear()
    except KeyboardInterrupt:
        checking.close()
        raise Interrupted(f"batch interrupted while checking its {n} scenarios; none ran",
                          _result(ends)) from None
    finally:
        checking.close()
    bar = ProgressBar(n, "batch", "scenario", option)
    try:
        for c, s in enumerate(starts):
            stop = min(n, s + chunk)
            groups = kept[c] if kept else _pack_range(batch, s, stop)
            done_before = s
            for g in groups:
                idx = np.asarray(g.index)
                ends.dt[idx] = g.dt
                ends.labels[idx] = g.label
                interrupted = _run_group(g, idx, ends, bar, done_before)
                done_before += len(idx)
                if interrupted:
                    break
            if kept:
                kept[c] = []
            if interrupted:
                break
            if callback is not None:
                callback(stop, n)
    except KeyboardInterrupt:  # between chunks or in the callback
        interrupted = True
    finally:
        bar.close()
    result = _result(ends)
    if interrupted:
        raise Interrupted(f"batch interrupted after {result.completed} of {n} scenarios",
                          result)
    return result


@dataclass
class _Ends:
    """What each scenario of a running batch ended with, filled as they finish."""

    status: np.ndarray      # status code (int64)
    steps: np.ndarray       # steps done (int64)
    q_final: np.ndarray     # final metrics states (N, metrics N_STATE)
    max_err: np.ndarray     # largest |R - y| per axis on the grid (N, 4)
    max_tilt: np.ndarray    # largest tilt on the grid [rad]
    saturated: np.ndarray   # largest time at a rotor limit [s], NaN without rotors
    dt: np.ndarray          # RK4 step [s]
    labels: np.ndarray      # controller labels

    @classmethod
    def empty(cls, n: int, label: str) -> _Ends:
        return cls(status=np.full(n, st.NOT_RUN, dtype=np.int64),
                   steps=np.zeros(n, dtype=np.int64),
                   q_final=np.zeros((n, metrics_block.N_STATE)), max_err=np.zeros((n, 4)),
                   max_tilt=np.zeros(n), saturated=np.full(n, np.nan), dt=np.zeros(n),
                   labels=np.full(n, label, dtype=object))


def _result(ends: _Ends) -> BatchResult:
    status, steps, dt = ends.status, ends.steps, ends.dt
    # A scenario the stop request met before its first step did not run.
    status[(status == st.INTERRUPTED) & (steps == 0)] = st.NOT_RUN
    t_stop = steps * dt
    names = np.array(["not-run" if s == st.NOT_RUN else status_of(s).value for s in status],
                     dtype=object)
    q = metric_values(ends.q_final)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(q["ise"] / t_stop[:, None])
        thrust_rms = np.sqrt(q["thrust_ise"] / t_stop)
    done = int(np.count_nonzero((status != st.NOT_RUN) & (status != st.INTERRUPTED)))
    # A scenario that did not run has no metrics: NaN, not the zeros it started from.
    unrun = status == st.NOT_RUN
    per_axis = {k: np.where(unrun[:, None], np.nan, v) for k, v in (
        ("iae", q["iae"]), ("ise", q["ise"]), ("itae", q["itae"]), ("effort", q["effort"]),
        ("max_abs", ends.max_err), ("rms", rms))}
    return BatchResult(status=names, t_stop=t_stop, **per_axis, dt=dt.copy(), completed=done,
                       label=ends.labels.copy(), saturated_s=ends.saturated.copy(),
                       max_tilt=np.where(unrun, np.nan, ends.max_tilt),
                       thrust_rms=np.where(unrun, np.nan, thrust_rms))


def _run_group(g: _Group, idx: np.ndarray, ends: _Ends, bar: ProgressBar,
               done_before: int) -> bool:
    """Run the scenarios of one group on all cores; True when Ctrl-C stopped them.

    One worker thread per core runs its share of the group (scenarios j, j + T, ...) with
    the loop's ``integrate_many``, which runs them one after the other in compiled code
    without the GIL: a batch compiles no loop of its own, and its threads do not wait on
    Python between scenarios.
    """
    kernel = g.kernel
    arrays = g.arrays()
    m = len(idx)
    control = new_control(m)
    out = _Outcome.empty(m, kernel)
    if not getattr(kernel.integrate_many, "signatures", True):
        # Compile (or load from the cache) here, where Ctrl-C is received, running nothing.
        with compile_lock(kernel):
            _run_share(g, m, 1, new_control(0), arrays, out)
    n_threads = min(m, BATCH_THREADS)
    errors: list[BaseException] = []

    def share(first: int) -> None:
        try:
            _run_share(g, first, n_threads, control, arrays, out)
        except BaseException as err:  # stop the others, and raise it in the caller
            control[0] = 1
            errors.append(err)

    def work() -> None:
        threads = [threading.Thread(target=share, args=(j,), name=f"quadeso-batch-{j}",
                                    daemon=True) for j in range(n_threads)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            raise errors[0]

    total_steps = np.maximum(arrays[4], 1).astype(float)
    _, interrupted = run_watched(
        work, control,
        lambda: bar.update_to(done_before + float(np.sum(control[1:] / total_steps))))
    bar.update_to(done_before + m)
    ran = out.status != st.NOT_RUN
    j, oq, nq = idx[ran], kernel.OQ, kernel.NQ
    ends.status[j], ends.steps[j] = out.status[ran], out.steps[ran]
    ends.q_final[j, :nq] = out.z_end[ran, oq:oq + nq]
    ends.max_err[j] = out.max_err[ran]
    ends.max_tilt[j] = out.max_tilt[ran]
    sat = [kernel.OA + k for k, info in enumerate(kernel.A.STATE)
           if info.name.startswith("sat_")]
    if sat and len(j):
        ends.saturated[j] = out.z_end[ran][:, sat].max(axis=1)
    return interrupted


@dataclass
class _Outcome:
    """What the scenarios of one group ended with, in the group's order."""

    status: np.ndarray
    steps: np.ndarray
    z_end: np.ndarray
    max_err: np.ndarray
    max_tilt: np.ndarray

    @classmethod
    def empty(cls, m: int, kernel: Any) -> _Outcome:
        return cls(status=np.full(m, st.NOT_RUN, dtype=np.int64),
                   steps=np.zeros(m, dtype=np.int64), z_end=np.zeros((m, kernel.NZ)),
                   max_err=np.zeros((m, 4)), max_tilt=np.zeros(m))


def _run_share(g: _Group, first: int, step: int, control: np.ndarray, arrays: tuple,
               out: _Outcome) -> None:
    """Scenarios first, first + step, ... of the group's ``arrays`` into ``out``."""
    params_by_kind, z0, s0, dt, n_steps, n_sub, delay = arrays
    g.kernel.integrate_many(*(params_by_kind[k] for k in BLOCK_KINDS), z0, s0, dt, n_steps,
                            n_sub, delay, first, step, control, out.status, out.steps,
                            out.z_end, out.max_err, out.max_tilt)
