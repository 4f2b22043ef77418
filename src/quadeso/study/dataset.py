"""Study datasets: one Parquet file per chunk and the folder's ``_study.json``.

The rows, their columns and their metadata are described in :mod:`quadeso.study`.
"""

from __future__ import annotations

import hashlib
import json
import numbers
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.errors import ConfigError
from quadeso.scenario import Scenario
from quadeso.scenario_file import dump_scenario
from quadeso.states import AXES
from quadeso.study.plan import Study, study_from_spec
from quadeso.validation import show

METRICS = ("iae", "ise", "itae", "effort", "max_abs", "rms")
"""Metrics of every row, one column per axis (``iae_x``, ...)."""
VEHICLE_METRICS = ("max_tilt", "thrust_rms", "saturated_s")
"""Metrics of every row, one column each: largest tilt [rad], RMS thrust deviation from the
weight (a fraction of it), largest time a rotor spent at a limit [s] (empty without rotors);
see :class:`quadeso.batch.BatchResult`."""

MANIFEST = "_study.json"
"""Name of the file describing the dataset inside its folder."""

PART = "part-{:06d}.parquet"
"""Name of the Parquet file of chunk k."""

METADATA_KEY = b"quadeso"
"""Key of the Parquet schema metadata holding version, base scenario and study."""

def _column_kind(values: Sequence[Any]) -> str:
    """How a column of varied values is stored: bool, int, float, str, list or json."""
    if isinstance(values, range):
        return "int"
    if isinstance(values, np.ndarray):
        return "float"
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return "float"
    if all(isinstance(v, str) for v in values):
        return "str"
    if all(isinstance(v, list) and all(isinstance(x, int | float) and not isinstance(x, bool)
                                       for x in v) for v in values):
        return "list"
    return "json"


@dataclass
class Rows:
    """Results of the scenarios of one chunk, filled group by group."""

    n: int

    def __post_init__(self) -> None:
        self.label = [""] * self.n
        self.status = [""] * self.n
        self.message = [""] * self.n
        self.t_stop = np.zeros(self.n)
        self.metrics = {m: np.full((self.n, 4), np.nan) for m in METRICS}
        self.vehicle = {m: np.full(self.n, np.nan) for m in VEHICLE_METRICS}


def chunk_table(study: Study, k: int, indices: list[int], points: list[dict], rows: Rows):
    """The Parquet table of chunk ``k``: index, varied values, status and metrics per row."""
    import pyarrow as pa

    columns: dict[str, Any] = {"index": pa.array(indices, pa.int64())}
    for key, kind in _key_kinds(study).items():
        values = [p[key] for p in points]
        if kind == "json":
            columns[key] = pa.array([json.dumps(v) for v in values], pa.string())
        else:
            columns[key] = pa.array(values, _arrow_type(kind))
    columns["label"] = pa.array(rows.label, pa.string())
    columns["status"] = pa.array(rows.status, pa.string())
    columns["message"] = pa.array(rows.message, pa.string())
    columns["t_stop"] = pa.array(rows.t_stop, pa.float64())
    failed = np.array([s != "ok" for s in rows.status])
    columns["t_fail"] = pa.array(rows.t_stop, pa.float64(), mask=~failed)
    for m in METRICS:
        for j, a in enumerate(AXES):
            columns[f"{m}_{a}"] = pa.array(rows.metrics[m][:, j], pa.float64())
    for m in VEHICLE_METRICS:
        values = rows.vehicle[m]
        columns[m] = pa.array(values, pa.float64(), mask=np.isnan(values))
    table = pa.table(columns)
    start, stop = study.chunk_range(k)
    meta = {**provenance(study), "chunk": k, "rows": [start, stop]}
    return table.replace_schema_metadata({METADATA_KEY: json.dumps(meta).encode()})


def _arrow_type(kind: str) -> Any:
    import pyarrow as pa

    return {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string(),
            "list": pa.list_(pa.float64())}[kind]


def _key_kinds(study: Study) -> dict[str, str]:
    return {k: _column_kind(axis.values[j]) for axis in study.axes
            for j, k in enumerate(axis.keys)}


def canonical(spec: Any) -> str:
    """The canonical JSON text of ``spec``: sorted keys, no spaces, types kept (70 is not 70.0)."""
    return json.dumps(spec, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def identity(study: Study) -> str:
    """The study's identity: the SHA-256 of the canonical JSON of :meth:`Study.spec`.

    Two studies have the same identity exactly when they have the same base scenario and
    the same varied values, with the same types; the chunk size is not part of it.
    """
    return _hash(json.loads(canonical(study.spec())))


def _hash(spec: Any) -> str:
    return hashlib.sha256(canonical(spec).encode()).hexdigest()


def schema(study: Study) -> list[list[str]]:
    """The dataset's columns as ``[name, arrow type]`` pairs, fixed by the study alone."""
    columns = [["index", "int64"]]
    columns += [[key, str(_arrow_type(kind)) if kind != "json" else "string"]
                for key, kind in _key_kinds(study).items()]
    columns += [["label", "string"], ["status", "string"], ["message", "string"],
                ["t_stop", "double"], ["t_fail", "double"]]
    columns += [[f"{m}_{a}", "double"] for m in METRICS for a in AXES]
    columns += [[m, "double"] for m in VEHICLE_METRICS]
    return columns


def provenance(study: Study) -> dict[str, Any]:
    """What every chunk and the manifest record: version, base scenario, study, identity."""
    from quadeso import __version__

    return {"quadeso_version": __version__, "base_scenario": dump_scenario(study.base),
            "study": study.spec(), "identity": identity(study)}


def manifest(study: Study) -> dict[str, Any]:
    """The content of the folder's ``_study.json``."""
    return {**provenance(study), "chunk": study.chunk, "n_chunks": study.n_chunks,
            "n_scenarios": len(study), "keys": list(study.keys), "schema": schema(study),
            "part": PART}


_MANIFEST_FIELDS: dict[str, type | tuple[type, ...]] = {
    "quadeso_version": str, "base_scenario": str, "study": dict, "identity": str,
    "chunk": int, "n_chunks": int, "n_scenarios": int, "keys": list, "schema": list,
    "part": str}


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The checked ``_study.json`` of the dataset ``folder``.

    Raises
    ------
    ConfigError
        Naming the folder or the file: not a folder, no manifest, not JSON, a field missing
        or of the wrong type, or a study whose identity is not the one recorded (an edited
        manifest).
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{folder} is not a folder; a study's dataset is the folder "
                          f"'quadeso study' wrote (holding {MANIFEST})")
    path = folder / MANIFEST
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{folder}: no study dataset (no {MANIFEST})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot be read: {_reason(err)}") from None
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):
        raise ConfigError(f"{path}: not a quadeso study manifest (not JSON)") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a quadeso study manifest (a JSON "
                          f"{type(data).__name__}, not an object)")
    for field, kind in _MANIFEST_FIELDS.items():
        if field not in data:
            raise ConfigError(f"{path}: not a complete quadeso study manifest (no "
                              f"{field!r}; written by another version?)")
        if not isinstance(data[field], kind) or isinstance(data[field], bool):
            raise ConfigError(f"{path}: {field!r} must be a JSON {_json_kind(kind)}, got "
                              f"{show(data[field])}")
    if _hash(data["study"]) != data["identity"]:
        raise ConfigError(f"{path}: the recorded study does not match its identity (the file "
                          f"was edited); the dataset cannot be trusted")
    if data["chunk"] < 1 or data["n_chunks"] != -(-data["n_scenarios"] // data["chunk"]):
        raise ConfigError(f"{path}: chunk {data['chunk']}, n_chunks {data['n_chunks']} and "
                          f"n_scenarios {data['n_scenarios']} do not agree")
    return data


def _json_kind(kind: type | tuple[type, ...]) -> str:
    return {str: "string", dict: "object", int: "whole number", list: "array"}[kind]


def _reason(err: BaseException) -> str:
    return getattr(err, "strerror", None) or str(err)


def chunk_path(folder: str | Path, k: int) -> Path:
    """The Parquet file of chunk ``k`` in the dataset ``folder``."""
    return Path(folder) / PART.format(k)


def chunk_files(folder: str | Path) -> dict[int, Path]:
    """Every ``part-*.parquet`` of ``folder`` by chunk number (-1 for a name not of PART)."""
    out: dict[int, Path] = {}
    for path in sorted(Path(folder).glob("part-*.parquet")):
        match = _PART_NAME.fullmatch(path.name)
        out[int(match.group(1)) if match else -1 - len(out)] = path
    return out


_PART_NAME = re.compile(r"part-(\d{6,})\.parquet")


def read_chunk(path: Path, manifest: dict[str, Any], k: int):
    """Chunk ``k`` of the dataset described by ``manifest``, read from ``path`` and verified.

    Raises
    ------
    BadChunk
        Naming the file and what is wrong with it: unreadable (truncated, empty, not
        Parquet), no quadeso metadata, another study's identity, another chunk's rows, or
        columns other than the study's.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        raise BadChunk(path, f"cannot be read as Parquet ({error_line(err)})") from None
    meta = table.schema.metadata or {}
    try:
        own = json.loads(meta[METADATA_KEY])
        own_identity, own_chunk, own_rows = own["identity"], own["chunk"], own["rows"]
    except (KeyError, TypeError, ValueError):
        raise BadChunk(path, "holds no quadeso study metadata") from None
    if own_identity != manifest["identity"]:
        raise BadChunk(path, "belongs to another study (its identity differs from the "
                             "folder's)")
    n, size = manifest["n_scenarios"], manifest["chunk"]
    rows = [k * size, min(n, (k + 1) * size)]
    if own_chunk != k or own_rows != rows:
        raise BadChunk(path, f"holds chunk {show(own_chunk)} (rows {show(own_rows)}), not "
                             f"chunk {k} (rows {rows})")
    columns = [[f.name, str(f.type)] for f in table.schema]
    if columns != manifest["schema"]:
        first = next((c for c, e in zip(columns, manifest["schema"], strict=False) if c != e), None)
        raise BadChunk(path, f"has the columns of another study (first difference: "
                             f"{show(first)})" if first else "has columns missing or added")
    if table.num_rows != rows[1] - rows[0] or \
            table.column("index").to_pylist() != list(range(*rows)):
        raise BadChunk(path, f"holds {table.num_rows} rows, not rows {rows[0]} to "
                             f"{rows[1] - 1}")
    return table


def error_line(err: BaseException) -> str:
    """The first line of an exception's message (its type's name when it has none)."""
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


class BadChunk(ConfigError):
    """A chunk file of a dataset that fails verification; ``path`` names it."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = path
        self.reason = reason


def write_chunk(atomic_write: Callable, path: Path, table: Any) -> None:
    """Write a chunk's table to ``path`` with ``atomic_write`` (temporary file, then rename)."""
    import pyarrow.parquet as pq

    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def failures(table: Any) -> int:
    """Rows of a chunk's table whose run did not reach its final time."""
    return sum(1 for s in table.column("status").to_pylist() if s != "ok")


def read_study(folder: str | Path, complete: bool = True,
               manifest: dict[str, Any] | None = None):
    """The dataset of a study folder as one pyarrow Table, rows in scenario order.

    Every chunk is verified (:func:`read_chunk`) against the folder's manifest (``manifest``:
    the one :func:`read_manifest` gave, else it is read here); a bad chunk is refused naming
    its file.  With ``complete`` (default), a folder missing chunks is refused (ConfigError
    naming them); otherwise the chunks present are read.
    """
    import pyarrow as pa

    folder = Path(folder)
    manifest = read_manifest(folder) if manifest is None else manifest
    n = manifest["n_chunks"]
    files = chunk_files(folder)
    foreign = [p for k, p in files.items() if not 0 <= k < n]
    if foreign:
        raise BadChunk(foreign[0], f"is not a chunk of the study in {folder} (which has chunks "
                                   f"0 to {n - 1})")
    missing = [k for k in range(n) if k not in files]
    if missing and complete:
        raise ConfigError(f"{folder}: {len(missing)} of {n} chunks missing (first: "
                          f"{PART.format(missing[0])}); run the study again with --resume")
    tables = [_verified(files[k], manifest, k) for k in range(n) if k in files]
    if not tables:
        raise ConfigError(f"{folder}: holds no chunk yet")
    return pa.concat_tables(tables)


def _verified(path: Path, manifest: dict[str, Any], k: int):
    try:
        return read_chunk(path, manifest, k)
    except BadChunk as err:
        raise BadChunk(err.path, f"{err.reason}; run the study again with --resume "
                                 f"--rerun-bad to set it aside and run it again") from None


def study_metadata(path: str | Path) -> dict[str, Any]:
    """The ``quadeso`` metadata of a Parquet file of a study (version, base, study, rows)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowException) as err:
        raise ConfigError(f"{path}: cannot be read as Parquet ({error_line(err)})") from None
    try:
        data = json.loads(meta[METADATA_KEY])
        if not isinstance(data, dict) or _hash(data["study"]) != data["identity"]:
            raise ValueError
    except KeyError:
        raise ConfigError(f"{path}: not a quadeso study file (no '{METADATA_KEY.decode()}' "
                          f"metadata)") from None
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: its quadeso metadata is damaged") from None
    return data


def row_scenario(path: str | Path, index: int) -> Scenario:
    """The scenario of row ``index`` of a study's dataset, from the dataset alone.

    ``path`` is the dataset folder or one of its Parquet files (whose metadata holds the
    study).  Running the scenario gives the row's numbers again.
    """
    path = Path(path)
    meta = read_manifest(path) if path.is_dir() else study_metadata(path)
    study = study_from_spec(meta["study"], str(path))
    if isinstance(index, bool) or not isinstance(index, numbers.Integral) or \
            not 0 <= index < len(study):
        raise ConfigError(f"{path}: no row {show(index)}; the study has rows 0 to "
                          f"{len(study) - 1}")
    return study.scenario(int(index))
