"""Judging tuned controllers on held-out draws: means, 95 % intervals, paired tests.

Every controller runs the same held-out draws of each case (new seeds, phases and plant
mismatches, never a training draw: see :mod:`quadeso.tuning.draws`), N per case.  Each run
is scored by the tuning's objective (:class:`~quadeso.tuning.objective.Objective`: failed runs
are costed, never dropped), the controllers are ranked by their mean cost, and each is
compared with the next in the ranking by a paired t-test over the same draws: the two means
differ significantly when p < 0.05.  The 95 % intervals are Student-t intervals of the mean.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.errors import ConfigError
from quadeso.tuning.draws import Draws, Role, with_nominal_model
from quadeso.tuning.objective import Objective

SIGNIFICANCE = 0.05
"""Level of the paired test between neighbours of a ranking."""

DEFAULT_HELD_OUT = Draws(n=32)
"""Held-out draws per case of a judgement."""


def interval(samples: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """(mean, half-width of the Student-t interval at ``level``) of ``samples``.

    One sample: an infinite half-width; no sample: (nan, nan).
    """
    from scipy import stats

    x = np.asarray(samples, dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1:
        return float(x[0]), math.inf
    half = stats.t.ppf(0.5 + level / 2.0, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(half)


def paired_p(a: Sequence[float], b: Sequence[float]) -> float:
    """p-value of a paired t-test that ``a`` and ``b`` (the same draws) have equal means."""
    from scipy import stats

    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if d.size < 2 or not np.all(np.isfinite(d)):
        return math.nan
    if np.all(d == d[0]):
        return 1.0 if d[0] == 0 else 0.0
    return float(stats.ttest_rel(a, b).pvalue)


@dataclass
class Judged:
    """One controller on one case over the held-out draws."""

    case: str
    controller: str
    label: str
    tuned: bool
    costs: np.ndarray
    metric: np.ndarray
    status: list[str]

    @property
    def failures(self) -> int:
        """Runs that did not reach their final time."""
        return sum(s != "ok" for s in self.status)

    def row(self) -> dict[str, Any]:
        """As plain data."""
        cost, cost_ci = interval(self.costs)
        flown = self.metric[np.array([s == "ok" for s in self.status], dtype=bool)]
        metric, metric_ci = interval(flown)
        return {"case": self.case, "controller": self.controller, "label": self.label,
                "tuned": self.tuned, "n": len(self.costs), "failures": self.failures,
                "cost": cost, "cost_ci95": cost_ci, "metric": metric, "metric_ci95": metric_ci,
                "failed_status": sorted({s for s in self.status if s != "ok"})}


def judge(controllers: Sequence[str], cases: Sequence[str],
          fragments: Mapping[str, Mapping[str, Any]] | None = None,
          draws: Draws = DEFAULT_HELD_OUT, objective: Objective | None = None,
          duration: float | None = None, skip_refused: bool = False) -> list[dict[str, Any]]:
    """Every controller on the held-out draws of every case, ranked per case.

    ``fragments``: controller name -> the tables of its tuned fragment (see
    :func:`quadeso.tuning.files.load_fragment`); a controller without one runs its defaults
    and is marked untuned.  A controller that cannot run a case is refused (ConfigError),
    or with ``skip_refused`` listed last with ``rank`` None and its reason.  Returns one row
    per (case, controller), ranked within each case,
    with ``rank``, the mean cost and its 95 % interval, the mean metric over the runs that
    flew and its interval, the failures, and ``p_next``: the paired test against the next
    controller in the ranking.
    """
    from quadeso.batch import Batch, run_batch
    from quadeso.compare import cases_of, check_controllers
    from quadeso.tuning.files import apply_fragment

    objective = Objective() if objective is None else objective
    fragments = dict(fragments or {})
    check_controllers(controllers)
    unknown = sorted(set(fragments) - set(controllers))
    if unknown:
        raise ConfigError(f"a tuned fragment for {unknown[0]!r}, which is not compared")
    built = []
    refused: dict[str, list[dict[str, Any]]] = {}
    for case in cases_of(list(cases)):  # every scenario is built before any runs
        for name in controllers:
            try:
                sc = with_nominal_model(case.build(name))
            except ConfigError as err:
                if not skip_refused:
                    raise
                refused.setdefault(case.name, []).append(
                    {"case": case.name, "controller": name, "rank": None,
                     "reason": str(err), "tuned": name in fragments})
                continue
            if name in fragments:
                sc = apply_fragment(sc, fragments[name], f"{name} (tuned)")
            if duration is not None:
                sc = sc.with_(duration=duration)
            built.append((case.name, name, sc))
    if not built:
        raise ConfigError("no controller can run these cases: "
                          + "; ".join(r["reason"] for rows in refused.values() for r in rows))
    rows = []
    by_case: dict[str, list[Judged]] = {}
    for case, name, sc in built:
        result = run_batch(Batch(sc, draws.changes(sc, Role.HELD_OUT)), progress=False)
        costs = objective.costs(result, np.full(draws.n, sc.duration)) + \
            objective.margin_penalty(sc)
        metric = np.sum(getattr(result, objective.metric.value)[:, :3], axis=1)
        by_case.setdefault(case, []).append(
            Judged(case, name, sc.label, name in fragments, costs, metric,
                   [str(s) for s in result.status]))
    for judged in by_case.values():
        judged.sort(key=lambda j: float(np.mean(j.costs)))
        for rank, j in enumerate(judged, 1):
            row = j.row()
            row["rank"] = rank
            nxt = judged[rank] if rank < len(judged) else None
            row["p_next"] = paired_p(j.costs, nxt.costs) if nxt is not None else None
            rows.append(row)
        rows += refused.get(judged[0].case, [])
    return rows


def format_judgement(rows: Sequence[dict[str, Any]], metric: str = "iae") -> str:
    """Markdown tables of :func:`judge`'s rows, one per case."""
    out = []
    for case in dict.fromkeys(r["case"] for r in rows):
        n = next(r["n"] for r in rows if r["rank"] is not None)
        out += [f"**{case}** (held-out draws: {n} per controller)", "",
                f"| rank | controller | tuned | cost (mean +- 95 %) | {metric} x+y+z of the "
                f"runs that flew | failed | vs next |", "|---|---|---|---|---|---|---|"]
        for r in (r for r in rows if r["case"] == case):
            if r["rank"] is None:
                out.append(f"| - | {r['controller']} | - | not applicable | - | - | - |")
                continue
            p = r["p_next"]
            vs = "-" if p is None or math.isnan(p) else (
                f"differs (p = {p:.2g})" if p < SIGNIFICANCE else f"not significant "
                                                                    f"(p = {p:.2g})")
            metric_text = "-" if math.isnan(r["metric"]) else \
                f"{r['metric']:.4g} +- {r['metric_ci95']:.2g}"
            out.append(f"| {r['rank']} | {r['label']} | {'yes' if r['tuned'] else 'no'} | "
                       f"{r['cost']:.4g} +- {r['cost_ci95']:.2g} | {metric_text} | "
                       f"{r['failures']}/{r['n']} | {vs} |")
        out.append("")
    return "\n".join(out).rstrip()


def load_fragments(folder: str | Path) -> dict[str, dict[str, Any]]:
    """Controller name -> tables of every ``NAME.toml`` fragment of a tuning folder."""
    from quadeso.blocks.control import CONTROLLERS
    from quadeso.tuning.files import load_fragment

    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: not a folder of tuned fragments (quadeso tune --out)")
    out = {p.stem: load_fragment(p) for p in sorted(folder.glob("*.toml"))
           if p.stem in CONTROLLERS}
    if not out:
        raise ConfigError(f"{folder}: holds no tuned fragment (NAME.toml for a controller "
                          f"NAME of {', '.join(CONTROLLERS)})")
    return out


def trained_cases(folder: str | Path, names: Sequence[str]) -> list[str]:
    """The training cases that the tunings ``names`` of ``folder`` record, in order.

    Read from each ``NAME.json``: the cases a judgement holds out draws of when none are named.
    """
    from quadeso.tuning.files import read_record

    cases: dict[str, None] = {}
    for name in names:
        path = Path(folder) / f"{name}.json"
        if path.is_file():
            record = read_record(path)
            try:
                cases.update(dict.fromkeys(record["training"]["cases"]))
            except (KeyError, TypeError):
                raise ConfigError(f"{path}: a tuning record without its training cases") \
                    from None
    return list(cases)
