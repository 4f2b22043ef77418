"""Summaries of a study's dataset: statistics per group of scenarios, as a table.

A group is the scenarios that share the values of some varied keys (by default every varied
key but ``seed``, and the controller's label): the seeds and random draws inside a group are
its samples.  Statistics of a metric are taken over the scenarios that reached their final
time; the failure rate counts the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.errors import ConfigError
from quadeso.validation import show

DEFAULT_METRICS = ("iae_x", "iae_y", "iae_z", "iae_psi")
"""Metrics a summary shows when none are named."""

QUANTILES = (5.0, 50.0, 95.0)
"""Percentiles of each metric in a summary."""

AGGREGATED_KEYS = ("seed",)
"""Varied keys that are samples of a group, not groups, by default."""


@dataclass(frozen=True)
class Dataset:
    """The rows of a study dataset as columns, with what the study varied.

    Attributes
    ----------
    columns : dict
        Column name -> list of values (Python objects).
    keys : tuple of str
        The varied keys, in the study's order.
    manifest : dict
        The dataset's ``_study.json`` (version, base scenario, study).
    folder : Path
    """

    columns: dict[str, list[Any]]
    keys: tuple[str, ...]
    manifest: dict[str, Any]
    folder: Path

    def __len__(self) -> int:
        return len(self.columns["index"])

    def column(self, name: str) -> list[Any]:
        """One column; ConfigError naming the known ones if there is none such."""
        try:
            return self.columns[name]
        except KeyError:
            raise ConfigError(f"{self.folder}: no column {name!r}; columns: "
                              f"{', '.join(self.columns)}") from None

    @property
    def metrics(self) -> list[str]:
        """Names of the metric columns (``iae_x``, ..., ``max_tilt``, ...)."""
        from quadeso.study import METRICS, VEHICLE_METRICS

        return [c for c in self.columns
                if c.rsplit("_", 1)[0] in METRICS or c in VEHICLE_METRICS]

    @property
    def ok(self) -> np.ndarray:
        """Which rows reached their final time."""
        return np.array([s == "ok" for s in self.columns["status"]])

    def numeric(self, key: str) -> bool:
        """Whether every value of ``key`` is a number (a key to plot along an axis)."""
        return all(isinstance(v, int | float) and not isinstance(v, bool)
                   for v in self.column(key))


def load_dataset(folder: str | Path, complete: bool = True) -> Dataset:
    """The dataset of a study folder (see :func:`quadeso.study.read_study`)."""
    from quadeso.study import read_manifest, read_study

    folder = Path(folder)
    manifest = read_manifest(folder)
    table = read_study(folder, complete=complete, manifest=manifest)
    return Dataset(table.to_pydict(), tuple(manifest["keys"]), manifest, folder)


def default_by(data: Dataset) -> list[str]:
    """The keys a summary groups by: the varied keys but the seeds, and ``label`` if it varies.

    The keys of random draws are left out too: the draws are the samples of each group.
    """
    random_keys = {k for axis in data.manifest["study"]["axes"] if axis["kind"] == "random"
                   for k in axis["keys"]}
    by = [k for k in data.keys if k not in AGGREGATED_KEYS and k not in random_keys]
    if len(set(data.column("label"))) > 1:
        by.append("label")
    return by


def _key(value: Any) -> Any:
    """A sortable, hashable form of a column value."""
    if isinstance(value, list):
        return tuple(value)
    return value


def groups(data: Dataset, by: Sequence[str]) -> list[tuple[tuple[Any, ...], np.ndarray]]:
    """(values of ``by``, row indices) of every group, in order of the values."""
    for k in by:
        data.column(k)
    out: dict[tuple[Any, ...], list[int]] = {}
    for i in range(len(data)):
        out.setdefault(tuple(_key(data.columns[k][i]) for k in by), []).append(i)

    def order(item: tuple[tuple[Any, ...], list[int]]) -> tuple:
        return tuple((0, v) if isinstance(v, int | float) and not isinstance(v, bool)
                     else (1, str(v)) for v in item[0])

    return [(values, np.array(rows)) for values, rows in sorted(out.items(), key=order)]


def summarize(data: Dataset, by: Sequence[str] | None = None,
              metrics: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Statistics of each group: n, failures, failure rate, percentiles of each metric.

    Each row has the values of ``by``, ``n``, ``failed``, ``failure_rate`` and, for each
    metric, ``{metric: {"p5", "median", "p95"}}`` over the group's scenarios that reached
    their final time (None when none did).
    """
    by = default_by(data) if by is None else list(by)
    metrics = list(DEFAULT_METRICS if metrics is None else metrics)
    for m in metrics:
        if m not in data.metrics:
            raise ConfigError(f"no metric {show(m)}; metrics: {', '.join(data.metrics)}")
    ok = data.ok
    rows = []
    for values, idx in groups(data, by):
        good = idx[ok[idx]]
        row: dict[str, Any] = dict(zip(by, values, strict=True))
        row.update(n=int(idx.size), failed=int(idx.size - good.size),
                   failure_rate=float(1.0 - good.size / idx.size))
        for m in metrics:
            v = np.asarray(data.columns[m], dtype=float)[good]
            v = v[np.isfinite(v)]
            if v.size:
                p5, p50, p95 = np.percentile(v, QUANTILES)
                row[m] = {"p5": float(p5), "median": float(p50), "p95": float(p95)}
            else:
                row[m] = None
        rows.append(row)
    return rows


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else "-"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_cell(v) for v in value) + "]"
    return str(value)


def format_summary(rows: list[dict[str, Any]], metrics: Sequence[str] | None = None) -> str:
    """The rows of :func:`summarize` as a markdown table (median [5 %, 95 %] per metric)."""
    if not rows:
        return "(no scenarios)"
    metrics = [m for m in (metrics or DEFAULT_METRICS) if m in rows[0]]
    keys = [k for k in rows[0] if k not in ("n", "failed", "failure_rate", *metrics)]
    head = [*keys, "n", "failed"] + [f"{m} median [5 %, 95 %]" for m in metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [_cell(row[k]) for k in keys] + [str(row["n"]), f"{row['failed']} "
                                                 f"({100 * row['failure_rate']:.0f} %)"]
        for m in metrics:
            s = row[m]
            cells.append("-" if s is None else f"{s['median']:.4g} [{s['p5']:.4g}, "
                                               f"{s['p95']:.4g}]")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
