"""Figures of a study's dataset: a metric along a swept key, heat maps, distributions, failures.

Every figure reads a :class:`quadeso.summary.Dataset` only.  Statistics of a metric are over
the scenarios that reached their final time; a group where none did is drawn as failed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from quadeso import plots
from quadeso.errors import ConfigError
from quadeso.summary import Dataset, default_by, groups

plt = plots.plt

FIGURES = ("summary_sweep.png", "summary_heatmap.png", "summary_failures.png",
           "summary_distribution.png")
"""Every file name :func:`summary_figures` may write."""

LOG_RATIO = 20.0
"""A positive numeric axis spanning more than this ratio is drawn on a log scale."""


def _log(values: np.ndarray) -> bool:
    return bool(values.size and np.all(values > 0) and values.max() / values.min() > LOG_RATIO)


def _stats(data: Dataset, idx: np.ndarray, metric: str) -> tuple[float, float, float, float]:
    """(5 %, median, 95 %, failure rate) of ``metric`` over rows ``idx``."""
    ok = data.ok[idx]
    v = np.asarray(data.columns[metric], dtype=float)[idx[ok]]
    v = v[np.isfinite(v)]
    rate = 1.0 - ok.sum() / idx.size
    if not v.size:
        return np.nan, np.nan, np.nan, rate
    p5, p50, p95 = np.percentile(v, (5, 50, 95))
    return p5, p50, p95, rate


def _label(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _check_numeric(data: Dataset, key: str) -> None:
    if not data.numeric(key):
        raise ConfigError(f"{key!r} is not a numeric key; it cannot be an axis of a figure")


def sweep(data: Dataset, x: str, metric: str, lines: str | None = None) -> plt.Figure:
    """Median of ``metric`` against ``x`` with its 5-95 % band, one line per value of ``lines``.

    Points where every scenario failed are left out; the lower panel gives the failure rate
    at every point.
    """
    _check_numeric(data, x)
    fig, (ax, fail_ax) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True,
                                      gridspec_kw={"height_ratios": (3, 1)})
    series = groups(data, [lines]) if lines else [((None,), np.arange(len(data)))]
    for n, (value, rows) in enumerate(series):
        sub = Dataset({k: [v[i] for i in rows] for k, v in data.columns.items()}, data.keys,
                      data.manifest, data.folder)
        pts = [(vals[0], _stats(sub, idx, metric)) for vals, idx in groups(sub, [x])]
        xs = np.array([p[0] for p in pts], dtype=float)
        lo, med, hi, rate = (np.array([p[1][j] for p in pts]) for j in range(4))
        name = None if lines is None else f"{lines} = {_label(value[0])}"
        color = plots.style(str(value[0]), n)["color"] if lines == "label" else f"C{n % 10}"
        ax.plot(xs, med, "o-", color=color, label=name, ms=3)
        ax.fill_between(xs, lo, hi, color=color, alpha=0.2, lw=0)
        fail_ax.plot(xs, 100 * rate, "o-", color=color, ms=3)
    for a in (ax, fail_ax):
        if _log(np.asarray(data.columns[x], dtype=float)):
            a.set_xscale("log")
        a.grid(True, alpha=0.3)
    drawn = np.asarray(data.columns[metric], dtype=float)[data.ok]
    if _log(drawn[np.isfinite(drawn)]):
        ax.set_yscale("log")
    ax.set_ylabel(f"{metric} (median, 5-95 %)")
    if lines is not None:
        ax.legend(fontsize="small", loc="best")
    fail_ax.set_ylabel("failed [%]")
    fail_ax.set_xlabel(x)
    fail_ax.set_ylim(-5, 105)
    ax.set_title(f"{metric} against {x}")
    fig.tight_layout()
    return fig


def _grid(data: Dataset, x: str, y: str, value) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xs = sorted({v for v in data.column(x)})
    ys = sorted({v for v in data.column(y)})
    z = np.full((len(ys), len(xs)), np.nan)
    for (vx, vy), idx in groups(data, [x, y]):
        z[ys.index(vy), xs.index(vx)] = value(idx)
    return np.array(xs), np.array(ys), z


def heatmap(data: Dataset, x: str, y: str, metric: str) -> plt.Figure:
    """Median of ``metric`` over the values of ``x`` and ``y``; cells where all failed in grey."""
    xs, ys, z = _grid(data, x, y, lambda idx: _stats(data, idx, metric)[1])
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    ax.set_facecolor("0.8")
    shown = np.ma.masked_invalid(z)
    norm = None
    if shown.count() and np.all(shown.compressed() > 0) and \
            shown.max() / shown.min() > LOG_RATIO:
        from matplotlib.colors import LogNorm

        norm = LogNorm()
    im = ax.imshow(shown, origin="lower", aspect="auto", norm=norm, cmap="viridis")
    fig.colorbar(im, ax=ax, label=f"{metric} (median)")
    for (r, c), v in np.ndenumerate(z):
        if np.isnan(v):
            ax.text(c, r, "failed", ha="center", va="center", fontsize=6, color="0.3")
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=45, fontsize="small")
    ax.set_yticks(range(len(ys)), [_label(v) for v in ys], fontsize="small")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{metric} over {x} and {y}")
    fig.tight_layout()
    return fig


def failures(data: Dataset, x: str, y: str | None = None) -> plt.Figure:
    """Failure rate over ``x`` (and ``y``): a curve, or a map."""
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    ok = data.ok
    if y is None:
        pts = [(v[0], 1.0 - ok[idx].mean()) for v, idx in groups(data, [x])]
        if data.numeric(x):
            ax.plot([p[0] for p in pts], [100 * p[1] for p in pts], "o-")
            if _log(np.asarray(data.column(x), dtype=float)):
                ax.set_xscale("log")
        else:
            ax.bar([_label(p[0]) for p in pts], [100 * p[1] for p in pts])
        ax.set_xlabel(x)
        ax.set_ylabel("failed [%]")
        ax.set_ylim(-5, 105)
    else:
        xs, ys, z = _grid(data, x, y, lambda idx: 100 * (1.0 - ok[idx].mean()))
        im = ax.imshow(z, origin="lower", aspect="auto", vmin=0, vmax=100, cmap="Reds")
        fig.colorbar(im, ax=ax, label="failed [%]")
        ax.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=45, fontsize="small")
        ax.set_yticks(range(len(ys)), [_label(v) for v in ys], fontsize="small")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
    ax.set_title("scenarios that did not reach their final time")
    fig.tight_layout()
    return fig


def distribution(data: Dataset, metric: str, by: str = "label") -> plt.Figure:
    """Histogram of ``metric`` per value of ``by`` (the controller by default)."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    values = np.asarray(data.columns[metric], dtype=float)
    ok = data.ok & np.isfinite(values)
    shown = values[ok]
    log = shown.size and np.all(shown > 0) and shown.max() / shown.min() > LOG_RATIO
    bins = (np.geomspace(shown.min(), shown.max(), 40) if log
            else np.linspace(shown.min(), shown.max(), 40)) if shown.size else 10
    for n, (value, idx) in enumerate(groups(data, [by])):
        v = values[idx[ok[idx]]]
        rate = 100 * (1.0 - ok[idx].mean())
        color = plots.style(str(value[0]), n)["color"] if by == "label" else f"C{n % 10}"
        ax.hist(v, bins=bins, histtype="step", lw=1.5, color=color,
                label=f"{_label(value[0])}: {v.size} finished, {rate:.0f} % failed")
    if log:
        ax.set_xscale("log")
    ax.set_xlabel(metric)
    ax.set_ylabel("scenarios")
    ax.legend(fontsize="small")
    ax.set_title(f"distribution of {metric} per {by}")
    fig.tight_layout()
    return fig


def summary_figures(data: Dataset, out: str | Path, metric: str = "iae_x",
                    by: list[str] | None = None) -> list[Path]:
    """The figures a study needs, chosen from what it varied; returns the files written.

    With one numeric key: the metric against it (a line per value of a second key, or per
    controller) and the failure rate; with two keys: also the heat map and the failure map
    over them; with several controllers: the distribution per controller.
    """
    if metric not in data.metrics:
        raise ConfigError(f"no metric {metric!r}; metrics: {', '.join(data.metrics)}")
    out = Path(out)
    by = default_by(data) if by is None else by
    keys = [k for k in by if k != "label"]
    numeric = [k for k in keys if data.numeric(k)]
    labels = len(set(data.column("label"))) > 1
    paths = []
    if numeric:
        others = [k for k in keys if k != numeric[0]]
        lines = others[0] if others else ("label" if labels else None)
        paths.append(plots.save(sweep(data, numeric[0], metric, lines),
                                out / "summary_sweep.png"))
    if len(keys) >= 2:
        x, y = (numeric[0], next(k for k in keys if k != numeric[0])) if numeric \
            else (keys[0], keys[1])
        paths.append(plots.save(heatmap(data, x, y, metric), out / "summary_heatmap.png"))
        paths.append(plots.save(failures(data, x, y), out / "summary_failures.png"))
    elif keys:
        paths.append(plots.save(failures(data, keys[0]), out / "summary_failures.png"))
    if labels:
        paths.append(plots.save(distribution(data, metric), out / "summary_distribution.png"))
    return paths
