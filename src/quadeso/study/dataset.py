"""Study datasets: one Parquet file per chunk and the folder's ``_study.json``.

The rows, their columns and their metadata are described in :mod:`quadeso.study`.
"""

from __future__ import annotations

import json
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

MANIFEST = "_study.json"
"""Name of the file describing the dataset inside its folder."""

PART = "part-{:06d}.parquet"
"""Name of the Parquet file of chunk k."""

METADATA_KEY = b"quadeso"
"""Key of the Parquet schema metadata holding version, base scenario and study."""

def _column_kind(values: Sequence[Any]) -> str:
    """How a column of varied values is stored: bool, int, float, str, list or json."""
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


def provenance(study: Study) -> dict[str, Any]:
    """What every chunk and the manifest record: the version, the base scenario, the study."""
    from quadeso import __version__

    return {"quadeso_version": __version__, "base_scenario": dump_scenario(study.base),
            "study": study.spec()}


def manifest(study: Study) -> dict[str, Any]:
    """The content of the folder's ``_study.json``."""
    return {**provenance(study), "chunk": study.chunk, "n_chunks": study.n_chunks,
            "keys": list(study.keys), "part": PART}


def chunk_path(folder: str | Path, k: int) -> Path:
    """The Parquet file of chunk ``k`` in the dataset ``folder``."""
    return Path(folder) / PART.format(k)


def write_chunk(atomic_write: Callable, path: Path, table: Any) -> None:
    """Write a chunk's table to ``path`` with ``atomic_write`` (temporary file, then rename)."""
    import pyarrow.parquet as pq

    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def failures_in(folder: Path, chunks: Sequence[int]) -> int:
    """Rows of the given chunks of ``folder`` whose run did not reach its final time."""
    import pyarrow.parquet as pq

    total = 0
    for k in chunks:
        status = pq.read_table(chunk_path(folder, k), columns=["status"]).column("status")
        total += sum(1 for s in status.to_pylist() if s != "ok")
    return total


def read_study(folder: str | Path, complete: bool = True):
    """The dataset of a study folder as one pyarrow Table, rows in scenario order.

    With ``complete`` (default), a folder missing chunks is refused (ConfigError naming
    them); otherwise the chunks present are read.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{folder}: no study dataset (no {MANIFEST})") from None
    n = int(manifest["n_chunks"])
    missing = [k for k in range(n) if not chunk_path(folder, k).is_file()]
    if missing and complete:
        raise ConfigError(f"{folder}: {len(missing)} of {n} chunks missing (first: "
                          f"{PART.format(missing[0])}); run the study again with --resume")
    tables = [pq.read_table(chunk_path(folder, k)) for k in range(n) if k not in missing]
    if not tables:
        raise ConfigError(f"{folder}: holds no chunk yet")
    return pa.concat_tables(tables)


def study_metadata(path: str | Path) -> dict[str, Any]:
    """The ``quadeso`` metadata of a Parquet file of a study (version, base, study, rows)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    if METADATA_KEY not in meta:
        raise ConfigError(f"{path}: not a quadeso study file (no '{METADATA_KEY.decode()}' "
                          f"metadata)")
    return json.loads(meta[METADATA_KEY])


def row_scenario(path: str | Path, index: int) -> Scenario:
    """The scenario of row ``index`` of a study's dataset, from the dataset alone.

    ``path`` is the dataset folder or one of its Parquet files (whose metadata holds the
    study).  Running the scenario gives the row's numbers again.
    """
    path = Path(path)
    if path.is_dir():
        try:
            meta = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{path}: no study dataset (no {MANIFEST})") from None
    else:
        meta = study_metadata(path)
    study = study_from_spec(meta["study"], str(path))
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(study):
        raise ConfigError(f"{path}: no row {show(index)}; the study has rows 0 to "
                          f"{len(study) - 1}")
    return study.scenario(index)
