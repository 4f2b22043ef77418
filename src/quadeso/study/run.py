"""Running a study: its chunks as batches, here on all cores or on a Dask cluster.

Each chunk is checked before anything runs and written as soon as it finishes; a resume runs
only the chunks missing from the folder.
"""

from __future__ import annotations

import dataclasses
import json
import re
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from quadeso.errors import ConfigError, Interrupted, OutputError
from quadeso.study.dataset import (
    MANIFEST,
    METRICS,
    VEHICLE_METRICS,
    BadChunk,
    Rows,
    canonical,
    chunk_files,
    chunk_path,
    chunk_table,
    error_line,
    failures,
    identity,
    manifest,
    read_chunk,
    read_manifest,
    write_chunk,
)
from quadeso.study.plan import Study
from quadeso.validation import check_enum, check_positive, show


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
        for m in VEHICLE_METRICS:
            rows.vehicle[m][j] = getattr(res, m)[j]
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


class BadChunks(StrEnum):
    """What a resume does with a chunk file that fails verification (:func:`read_chunk`)."""

    REFUSE = "refuse"  #: stop, naming the file; nothing is run or written
    RERUN = "rerun"  #: move it into the folder's ``_set_aside`` and run its chunk again


SET_ASIDE = "_set_aside"
"""Folder inside a dataset that bad chunks are moved into with ``BadChunks.RERUN``."""

CONNECT_TIMEOUT = 5.0
"""Seconds a Dask scheduler has to answer before the study is refused."""


def run_study(study: Study, folder: str | Path, *, resume: bool = False,
              progress: bool | None = None, check_all: bool = False,
              scheduler: Any = None, connect_timeout: float = CONNECT_TIMEOUT,
              bad_chunks: BadChunks | str = BadChunks.REFUSE,
              on_chunk: Callable[[int, int], None] | None = None) -> StudyRun:
    """Run ``study`` chunk by chunk into the Parquet dataset ``folder``.

    Nothing is written before the whole study is checked: every chunk's scenarios are built
    and checked (:func:`check_chunk`; with ``check_all`` also packed, which adds the checks
    of varied step sizes, bandwidths and gains at the cost of packing every scenario twice;
    without it those run as each chunk is packed, and a refusal there stops the study with
    the chunks before it kept).  The folder's ``_study.json`` is written with the first
    chunk, and each chunk as soon as it finishes (atomically: a temporary file renamed onto
    ``part-NNNNNN.parquet``).  Every chunk records the study's identity (:func:`identity`).

    A folder that already holds a dataset is refused unless ``resume``, which checks that it
    holds the same study (same identity; a difference is refused naming the first one; the
    chunk size is the folder's), verifies every chunk in it (:func:`read_chunk`) and runs
    only the chunks that are missing: the dataset is then the same as that of an
    uninterrupted run.  A chunk that fails verification (damaged, of another study, other
    rows) is refused naming its file; with ``bad_chunks="rerun"`` it is moved into
    ``_set_aside/`` and run again.  ``progress``: a bar of scenarios done, rate, time left and
    failures (None: when stderr is a terminal).  ``on_chunk(k, written)`` is called after
    chunk ``k`` is written (``written`` chunks so far).

    ``scheduler``: the address of a Dask distributed scheduler (``tcp://HOST:PORT``) or a
    ``distributed.Client``; the chunks then run on its workers, and are written here as they
    finish (in any order: each is its own file, so the dataset is the same).  The scheduler
    must answer within ``connect_timeout`` seconds.

    Ctrl-C stops within a moment and raises :class:`quadeso.errors.Interrupted` whose
    ``partial`` is the :class:`StudyRun` of the chunks kept; the chunk that was running is
    not written.
    """
    from quadeso.output import atomic_write, atomic_write_text, prepare_output_dir
    from quadeso.watch import ProgressBar, check_progress_option

    if not isinstance(study, Study):
        raise ConfigError(f"run_study needs a quadeso Study, got {type(study).__name__}")
    progress = check_progress_option(progress)
    bad_chunks = check_enum("bad_chunks", bad_chunks, BadChunks)
    connect_timeout = check_positive("connect_timeout", connect_timeout, "s")
    address = check_scheduler(scheduler)
    folder = Path(folder)
    study, kept, bad = _existing(study, folder, resume, bad_chunks)
    out = prepare_output_dir(folder, [MANIFEST], what="the study's output folder")
    todo = [k for k in range(study.n_chunks) if k not in kept]
    check = ProgressBar(len(todo), "checking the study", "chunk", progress)
    try:
        for n, k in enumerate(todo):  # the checks that need no packing, before any run
            check_chunk(study, k, pack=check_all)
            check.update_to(n + 1)
    except BaseException:
        out.discard_if_empty()
        raise
    finally:
        check.close()
    _set_aside(folder, bad)
    n_kept = sum(study.chunk_range(k)[1] - study.chunk_range(k)[0] for k in kept)
    bar = ProgressBar(len(study), "study", "scenario", progress)
    bar.update_to(n_kept)
    written: list[int] = []
    done = [n_kept, sum(kept.values())]
    text = json.dumps(manifest(study), indent=1) + "\n"

    def result() -> StudyRun:
        return StudyRun(out.path, study.n_chunks, tuple(written), tuple(sorted(kept)),
                        done[0], done[1])

    try:
        if address is None:
            tables = _local_chunks(study, todo, lambda d: bar.update_to(done[0] + d))
        else:
            tables = _cluster_chunks(study, todo, scheduler, connect_timeout)
        try:
            for k, table in tables:
                start, stop = study.chunk_range(k)
                if not (folder / MANIFEST).is_file():
                    atomic_write_text(folder / MANIFEST, text)
                write_chunk(atomic_write, chunk_path(folder, k), table)
                written.append(k)
                done[0] += stop - start
                done[1] += failures(table)
                bar.update_to(done[0])
                bar.note(f"failures {done[1]}")
                if on_chunk is not None:
                    on_chunk(k, len(written) + len(kept))
        finally:
            tables.close()
    except KeyboardInterrupt:  # Interrupted from a batch or a run, or Ctrl-C in between
        out.discard_if_empty()
        raise Interrupted(_stopped(study, folder, written, kept), result()) from None
    except BaseException:
        out.discard_if_empty()
        raise
    finally:
        bar.close()
    return result()


def _local_chunks(study: Study, todo: Sequence[int],
                  progress: Callable[[int], None]) -> Iterator[tuple[int, Any]]:
    """(k, table) of each chunk of ``todo``, run here, in order."""
    for k in todo:
        yield k, run_chunk(study, k, progress)


_INPROC = re.compile(r"inproc://[^\s/]+/\d+/\d+")
"""The address of a scheduler in this process (a LocalCluster without processes)."""
_ADDRESS = re.compile(r"(?:(tcp|tls|ws|wss|ucx)://)?(\[[0-9a-fA-F:.]+\]|[^\s:/\[\]]+)"
                      r":(\d{1,5})")


def check_scheduler(scheduler: Any) -> str | None:
    """The address of ``scheduler``, or None for none.

    ``scheduler`` is a Dask scheduler's ``[PROTOCOL://]HOST:PORT`` or a
    ``distributed.Client``; anything else, or an address when Dask distributed is not
    installed, is a ConfigError.  Only the form is checked here; whether a scheduler answers
    is found when connecting.
    """
    if scheduler is None:
        return None
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("a scheduler needs Dask distributed: pip install "
                          "'quadeso[cluster]' (or distributed)") from None
    if isinstance(scheduler, str):
        if _INPROC.fullmatch(scheduler):
            return scheduler
        match = _ADDRESS.fullmatch(scheduler)
        if match is None or not 1 <= int(match.group(3)) <= 65535:
            raise ConfigError(f"scheduler must be the address of a Dask scheduler, "
                              f"[PROTOCOL://]HOST:PORT (e.g. tcp://10.0.0.5:8786, a port "
                              f"1-65535), got {show(scheduler)}")
        return scheduler
    try:
        from distributed import Client
    except ImportError:
        Client = None
    if Client is not None and isinstance(scheduler, Client):
        return str(scheduler.scheduler.address) if scheduler.scheduler else "<client>"
    raise ConfigError(f"scheduler must be a Dask scheduler's address or a distributed.Client, "
                      f"got {type(scheduler).__name__}")


def _connect(address: str, timeout: float) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``.

    ConfigError within about ``timeout`` seconds when nothing answers there, or what answers
    is not a Dask scheduler.
    """
    import asyncio

    from distributed import Client
    from distributed.comm import connect

    async def probe() -> None:  # a bounded handshake before the client's own retries
        comm = await connect(address, timeout=timeout)
        try:
            await asyncio.wait_for(comm.write({"op": "identity"}), timeout)
            reply = await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()
        if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
            raise OSError("what answers there is not a Dask scheduler")

    try:
        asyncio.run(asyncio.wait_for(probe(), timeout))
    except TimeoutError:
        raise ConfigError(f"cannot reach the Dask scheduler {address}: no scheduler answered "
                          f"within {timeout:g} s (raise the wait with --connect-timeout)") \
            from None
    except (OSError, ValueError, TypeError) as err:
        raise ConfigError(f"cannot reach the Dask scheduler {address}: {error_line(err)} "
                          f"(is a scheduler running there? raise the wait with "
                          f"--connect-timeout)") from None
    except Exception as err:  # a protocol error from a server that is not a scheduler
        raise ConfigError(f"cannot reach the Dask scheduler {address}: what answers there is "
                          f"not a Dask scheduler ({type(err).__name__})") from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        raise ConfigError(f"cannot reach the Dask scheduler {address}: {err}") from None


def _cluster_chunks(study: Study, todo: Sequence[int], scheduler: Any,
                    timeout: float) -> Iterator[tuple[int, Any]]:
    """(k, table) of each chunk of ``todo``, run on a Dask cluster, as they finish.

    ``scheduler`` is the address of a Dask distributed scheduler or a ``distributed.Client``.
    The study is sent to the workers once; each task runs one chunk with :func:`run_chunk`
    (the compiled batch kernel on the worker's cores).  Closing the iterator (Ctrl-C, an
    error) cancels the chunks not yet finished; a client opened here is closed on every
    path.
    """
    from distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    client = _connect(scheduler, timeout) if own else scheduler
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
        try:
            if futures:
                client.cancel(futures)
        finally:
            if own:
                client.close(timeout=timeout)


def _stopped(study: Study, folder: Path, written: list[int], kept: Any) -> str:
    n = len(written) + len(kept)
    return (f"study interrupted: {n} of {study.n_chunks} chunks are in {folder} (resume with "
            f"--resume)")


def _existing(study: Study, folder: Path, resume: bool,
              bad_chunks: BadChunks) -> tuple[Study, dict[int, int], list[Path]]:
    """What ``folder`` already holds, checked against ``study``.

    Returns the study with the folder's chunk size, the failures of each verified chunk kept
    (by chunk number) and the bad chunk files to set aside.
    """
    if folder.exists() and not folder.is_dir():
        return study, {}, []  # prepare_output_dir refuses it
    files = chunk_files(folder) if folder.is_dir() else {}
    has_manifest = (folder / MANIFEST).exists()
    if not resume:
        if has_manifest or files:
            raise OutputError(f"{folder} already holds a study dataset; resume it with "
                              f"--resume or choose another folder")
        return study, {}, []
    if not has_manifest:
        if files:
            raise OutputError(f"{folder} holds chunks but no {MANIFEST}: it cannot be resumed")
        return study, {}, []
    old = read_manifest(folder)
    if old["identity"] != identity(study):
        where = _readable(first_difference(old["study"], json.loads(canonical(study.spec()))),
                          old["study"])
        raise ConfigError(f"{study.name}: the study differs from the one in {folder} "
                          f"({where}); run it into another folder")
    study = dataclasses.replace(study, chunk=old["chunk"])
    kept: dict[int, int] = {}
    bad: list[Path] = []
    for k, path in files.items():
        try:
            if not 0 <= k < study.n_chunks:
                raise BadChunk(path, f"is not a chunk of this study (which has chunks 0 to "
                                     f"{study.n_chunks - 1})")
            kept[k] = failures(read_chunk(path, old, k))
        except BadChunk as err:
            if bad_chunks is BadChunks.REFUSE:
                raise BadChunk(err.path, f"{err.reason}; remove it, or resume with "
                                         f"--rerun-bad to set it aside and run its chunk "
                                         f"again") from None
            bad.append(path)
    return study, kept, bad


def _set_aside(folder: Path, bad: list[Path]) -> None:
    """Move the bad chunk files into ``folder/_set_aside`` (never over an earlier one)."""
    if not bad:
        return
    aside = folder / SET_ASIDE
    aside.mkdir(exist_ok=True)
    for path in bad:
        target = aside / path.name
        n = 1
        while target.exists():
            target = aside / f"{path.name}.{n}"
            n += 1
        path.rename(target)


def first_difference(old: Any, new: Any, where: str = "") -> str:
    """Where two recorded studies first differ, and how: ``key: A in the folder, B here``."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new)):
            if key not in new or key not in old:
                side = "the folder's" if key in old else "this"
                return f"{_path(where, key)} is only in {side} study"
            if old[key] != new[key] or _types(old[key]) != _types(new[key]):
                return first_difference(old[key], new[key], _path(where, key))
    elif isinstance(old, list) and isinstance(new, list):
        for j, (a, b) in enumerate(zip(old, new, strict=False)):
            if a != b or _types(a) != _types(b):
                return first_difference(a, b, f"{where}[{j}]")
        if len(old) != len(new):
            return f"{where or 'the study'}: {len(old)} entries in the folder, {len(new)} here"
    return f"{where or 'the study'}: {_typed(old)} in the folder, {_typed(new)} here"


def _readable(where: str, spec: dict[str, Any]) -> str:
    """``where`` with an axis's values named by their key (``grid estimator.omega_q[2]``)."""
    match = re.match(r"axes\[(\d+)\]\.values\[(\d+)\](\[\d+\])?", where)
    if match is None:
        return where
    try:
        axis = spec["axes"][int(match.group(1))]
        name = f"{axis['kind']} {axis['keys'][int(match.group(2))]}"
    except (KeyError, IndexError, TypeError):
        return where
    return name + (match.group(3) or "") + where[match.end():].replace(" entries ", " values ")


def _path(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _types(value: Any) -> Any:
    """The shape of ``value`` with the type of every leaf (70 and 70.0 differ)."""
    if isinstance(value, dict):
        return {k: _types(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_types(v) for v in value]
    return type(value).__name__


def _typed(value: Any) -> str:
    kind = {"int": "a whole number", "float": "a float", "str": "a string", "bool": "a bool",
            "list": "a list", "dict": "a table", "NoneType": "null"}.get(
        type(value).__name__, type(value).__name__)
    return f"{show(value)} ({kind})"
