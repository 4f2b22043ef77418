"""Running a study: its chunks as batches, here on all cores or on a Dask cluster.

Each chunk is checked before anything runs and written as soon as it finishes; a resume runs
only the chunks missing from the folder.
"""

from __future__ import annotations

import dataclasses
import json
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadeso.errors import ConfigError, Interrupted, OutputError
from quadeso.study.dataset import (
    MANIFEST,
    METRICS,
    Rows,
    chunk_path,
    chunk_table,
    failures_in,
    manifest,
    write_chunk,
)
from quadeso.study.plan import Study
from quadeso.validation import show


def chunk_batch(study: Study, k: int):
    """The :class:`quadeso.batch.Batch` of chunk ``k``: the base and the chunk's varied values.

    Each of its scenarios is built by the batch through the single-scenario path; an error
    names the study file, the line of the key and the study's index of the scenario.
    """
    from quadeso.batch import Batch

    start, stop = study.chunk_range(k)
    points = [study.point(i) for i in range(start, stop)]
    vary = {key: [p[key] for p in points] for key in points[0]}
    try:
        return Batch(study.base, vary) if vary else Batch.replicate(study.base, stop - start)
    except ConfigError as err:
        raise study.batch_error(err, range(start, stop)) from None


def check_chunk(study: Study, k: int, pack: bool = False) -> None:
    """Build and check every scenario of chunk ``k`` without running it.

    Each scenario is built from the base and its varied values by the records' own
    constructors, with every check of a single run; with ``pack`` it is also packed (the
    checks made while packing, e.g. an ESO's gains that overflow), which running a chunk
    always does before it runs.
    """
    from quadeso.batch import _pack_range

    batch = chunk_batch(study, k)
    start, _ = study.chunk_range(k)
    try:
        if pack:
            _pack_range(batch, 0, len(batch))
        else:
            for j in range(len(batch)):
                batch.scenario(j)
    except ConfigError as err:
        raise study.batch_error(err, range(start, start + len(batch))) from None


def run_chunk(study: Study, k: int, progress: Callable[[int], None] | None = None):
    """The results of chunk ``k`` as a pyarrow Table (one row per scenario).

    ``progress(done)`` is told how many of the chunk's scenarios have finished.
    """
    from quadeso.batch import run_batch
    from quadeso.status import Status

    start, stop = study.chunk_range(k)
    batch = chunk_batch(study, k)
    try:
        res = run_batch(batch, chunk=len(batch), progress=(
            (lambda done, _: progress(done)) if progress is not None else False))
    except ConfigError as err:
        raise study.batch_error(err, range(start, stop)) from None
    rows = Rows(stop - start)
    for j in range(stop - start):
        status = Status(res.status[j])
        rows.label[j] = res.label[j]
        rows.status[j] = status.value
        rows.message[j] = status.message(float(res.t_stop[j]), float(res.dt[j]))
        rows.t_stop[j] = res.t_stop[j]
        for m in METRICS:
            rows.metrics[m][j] = getattr(res, m)[j]
    return chunk_table(study, k, list(range(start, stop)),
                  [study.point(i) for i in range(start, stop)], rows)



@dataclass(frozen=True)
class StudyRun:
    """What :func:`run_study` did.

    Attributes
    ----------
    folder : Path
        The dataset folder.
    n_chunks : int
    written : tuple of int
        Chunks this call computed and wrote.
    kept : tuple of int
        Chunks that were already there (``resume``).
    scenarios : int
        Scenarios in the chunks written or kept.
    failures : int
        Of those, the scenarios that did not reach their final time.
    """

    folder: Path
    n_chunks: int
    written: tuple[int, ...]
    kept: tuple[int, ...]
    scenarios: int
    failures: int

    @property
    def complete(self) -> bool:
        """Whether every chunk is in the folder."""
        return len(self.written) + len(self.kept) == self.n_chunks


def run_study(study: Study, folder: str | Path, *, resume: bool = False,
              progress: bool | None = None, check_all: bool = False,
              scheduler: Any = None,
              on_chunk: Callable[[int, int], None] | None = None) -> StudyRun:
    """Run ``study`` chunk by chunk into the Parquet dataset ``folder``.

    Before anything runs, every chunk is checked (:func:`check_chunk`; with ``check_all``
    also packed, which adds the checks of varied step sizes, bandwidths and gains at the cost
    of packing every scenario twice; without it those run as each chunk is packed, and a
    refusal there stops the study with the chunks before it kept).  Each chunk is written as
    soon as it finishes (atomically: a temporary file renamed onto ``part-NNNNNN.parquet``).
    A folder that already holds a dataset is refused unless ``resume``, which checks that it
    holds the same study (the chunk size is the folder's) and runs only the chunks that are
    missing; the dataset is then the same as that of an uninterrupted run.  ``progress``: a
    bar of scenarios done, rate, time left and failures (None: when stderr is a terminal).
    ``on_chunk(k, written)`` is called after chunk ``k`` is written (``written`` chunks so
    far).

    ``scheduler``: the address of a Dask distributed scheduler (``tcp://HOST:PORT``) or a
    ``distributed.Client``; the chunks then run on its workers, and are written here as they
    finish (in any order: each is its own file, so the dataset is the same).

    Ctrl-C stops within a moment and raises :class:`quadeso.errors.Interrupted` whose
    ``partial`` is the :class:`StudyRun` of the chunks kept; the chunk that was running is
    not written.
    """
    from quadeso.output import atomic_write, atomic_write_text, prepare_output_dir
    from quadeso.watch import ProgressBar, check_progress_option

    if not isinstance(study, Study):
        raise ConfigError(f"run_study needs a quadeso Study, got {type(study).__name__}")
    progress = check_progress_option(progress)
    folder = Path(folder)
    study = _with_folder_chunk(study, folder, resume)
    out = prepare_output_dir(folder, [MANIFEST], what="the study's output folder")
    kept = tuple(k for k in range(study.n_chunks) if chunk_path(folder, k).is_file())
    text = json.dumps(manifest(study), indent=1) + "\n"
    if not (folder / MANIFEST).is_file():
        atomic_write_text(folder / MANIFEST, text)
    todo = [k for k in range(study.n_chunks) if k not in kept]
    check = ProgressBar(len(todo), "checking the study", "chunk", progress)
    try:
        for n, k in enumerate(todo):  # the checks that need no packing, before any run
            check_chunk(study, k, pack=check_all)
            check.update_to(n + 1)
    finally:
        check.close()
    n_kept = sum(study.chunk_range(k)[1] - study.chunk_range(k)[0] for k in kept)
    failures = failures_in(folder, kept)
    bar = ProgressBar(len(study), "study", "scenario", progress)
    bar.update_to(n_kept)
    written: list[int] = []
    done = [n_kept, failures]

    def result() -> StudyRun:
        return StudyRun(out.path, study.n_chunks, tuple(written), kept, done[0], done[1])

    if scheduler is None:
        tables = _local_chunks(study, todo, lambda d: bar.update_to(done[0] + d))
    else:
        tables = _cluster_chunks(study, todo, scheduler)
    try:
        for k, table in tables:
            start, stop = study.chunk_range(k)
            write_chunk(atomic_write, chunk_path(folder, k), table)
            written.append(k)
            done[0] += stop - start
            done[1] += sum(1 for s in table.column("status").to_pylist() if s != "ok")
            bar.update_to(done[0])
            bar.note(f"failures {done[1]}")
            if on_chunk is not None:
                on_chunk(k, len(written) + len(kept))
    except KeyboardInterrupt:  # Interrupted from a batch or a run, or Ctrl-C in between
        raise Interrupted(_stopped(study, folder, written, kept), result()) from None
    finally:
        tables.close()
        bar.close()
    return result()


def _local_chunks(study: Study, todo: Sequence[int],
                  progress: Callable[[int], None]) -> Iterator[tuple[int, Any]]:
    """(k, table) of each chunk of ``todo``, run here, in order."""
    for k in todo:
        yield k, run_chunk(study, k, progress)


def _cluster_chunks(study: Study, todo: Sequence[int],
                    scheduler: Any) -> Iterator[tuple[int, Any]]:
    """(k, table) of each chunk of ``todo``, run on a Dask cluster, as they finish.

    ``scheduler`` is the address of a Dask distributed scheduler (``tcp://HOST:PORT``) or a
    ``distributed.Client``.  The study is sent to the workers once; each task runs one chunk
    with :func:`run_chunk` (the compiled batch kernel on the worker's cores).  Closing the
    iterator (Ctrl-C, an error) cancels the chunks not yet finished.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("a scheduler needs Dask distributed: pip install "
                          "'quadeso[cluster]' (or distributed)") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, set_as_default=False) if own else scheduler
    except (OSError, ValueError, TypeError) as err:
        raise ConfigError(f"cannot reach the Dask scheduler {show(scheduler)}: {err}") from None
    futures = []
    try:
        # A key of its own (not the study's hash): a resume right after an interrupted run
        # would otherwise scatter under the key the interrupted run's cancellation releases.
        shared = client.scatter(study, broadcast=True, hash=False)
        token = uuid.uuid4().hex
        futures = [client.submit(run_chunk, shared, k, key=f"quadeso-chunk-{k}-{token}",
                                 pure=False) for k in todo]
        index = {f.key: k for f, k in zip(futures, todo, strict=True)}
        for future in as_completed(futures, loop=client.loop):
            yield index[future.key], future.result()
    finally:
        if futures:
            client.cancel(futures)
        if own:
            client.close()


def _stopped(study: Study, folder: Path, written: list[int], kept: tuple[int, ...]) -> str:
    n = len(written) + len(kept)
    return (f"study interrupted: {n} of {study.n_chunks} chunks are in {folder} (resume with "
            f"--resume)")


def _with_folder_chunk(study: Study, folder: Path, resume: bool) -> Study:
    """The study with the chunk size of the dataset already in ``folder`` (for a resume)."""
    manifest = folder / MANIFEST
    has_parts = folder.is_dir() and any(folder.glob("part-*.parquet"))
    if not resume:
        if manifest.exists() or has_parts:
            raise OutputError(f"{folder} already holds a study dataset; resume it with "
                              f"--resume or choose another folder")
        return study
    if not manifest.is_file():
        if has_parts:
            raise OutputError(f"{folder} holds chunks but no {MANIFEST}: it cannot be resumed")
        return study
    try:
        old = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise OutputError(f"cannot read {manifest}: {err}") from None
    if old.get("study") != json.loads(json.dumps(study.spec())):
        raise ConfigError(f"{study.name}: the study differs from the one in {folder} (its base "
                          f"scenario or varied values changed); run it into another folder")
    return dataclasses.replace(study, chunk=int(old["chunk"]))
