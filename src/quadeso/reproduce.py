"""Reproduce Tables I and II and Figures 2 and 3 of the paper, and compare readings."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from quadeso.blocks.control.dfl import Feedback
from quadeso.blocks.estimation import EsoInit
from quadeso.disturbances import DisturbanceEntry
from quadeso.experiments import (
    PAPER_CONTROLLERS,
    PAPER_REDUCTIONS,
    PAPER_TABLES,
    Experiment,
    experiment_config,
)
from quadeso.result import SimulationResult
from quadeso.scenario import InitialCondition
from quadeso.simulate import Engine, simulate
from quadeso.states import AXES

TABLE_NAMES = {Experiment.HOVER: "Table I (hover)", Experiment.CIRCLE: "Table II (circle)"}


@dataclass(frozen=True)
class Reproduction:
    """Runs of the paper's experiments, keyed by (experiment, controller name)."""

    runs: dict[tuple[Experiment, str], SimulationResult]

    @property
    def controllers(self) -> list[str]:
        """Controller names that ran, in order."""
        return list(dict.fromkeys(c for _, c in self.runs))

    def labels(self) -> list[str]:
        """Labels of the controllers that ran ("SF", "SF-ESO", "PID", ...)."""
        return list(dict.fromkeys(r.label for r in self.runs.values()))

    def iae(self) -> dict[str, dict[str, dict[str, float]]]:
        """IAE in the layout of ``tables.json``: {experiment: {label: {axis: value}}}."""
        return {e.value: {r.label: dict(r.metrics.iae) for (ee, _), r in self.runs.items()
                          if ee is e} for e in Experiment}

    def reductions(self) -> dict[str, dict[str, float]]:
        """Reduction (%) of IAE from SF to SF-ESO per experiment and axis (if both ran)."""
        iae = self.iae()
        return {e: {a: 100.0 * (1.0 - iae[e]["SF-ESO"][a] / iae[e]["SF"][a]) for a in AXES}
                for e in iae if "SF" in iae[e] and "SF-ESO" in iae[e]}

    def relative_differences(self) -> dict[str, dict[str, dict[str, float]]]:
        """(quadeso - paper) / paper for every cell the paper has."""
        iae = self.iae()
        return {e: {c: {a: iae[e][c][a] / PAPER_TABLES[e][c][a] - 1.0 for a in AXES}
                    for c in iae[e] if c in PAPER_TABLES[e]} for e in iae}

    def tables_json(self) -> dict:
        """Content of ``tables.json``: the IAE layout plus context keys."""
        out: dict = self.iae()
        out["paper"] = PAPER_TABLES
        out["relative_difference"] = self.relative_differences()
        out["reduction_percent"] = self.reductions()
        out["paper_reduction_percent"] = PAPER_REDUCTIONS
        any_run = next(iter(self.runs.values()))
        sc = any_run.scenario
        out["settings"] = {"dt": sc.dt, "duration": sc.duration, "engine": any_run.engine,
                           "execution": sc.execution.value,
                           "entry": sc.disturbance.entry.value}
        for r in self.runs.values():
            ctrl = r.scenario.controller
            if hasattr(ctrl, "feedback"):
                out["settings"]["feedback"] = ctrl.feedback.value
            if r.scenario.estimator is not None:
                out["settings"]["eso_init"] = r.scenario.estimator.init.value
                out["settings"]["omega_q"] = r.scenario.estimator.omega_q
        out["status"] = {f"{e.value}/{r.label}": r.message for (e, _), r in self.runs.items()}
        return out

    def format_tables(self) -> str:
        """Tables I and II as text: paper, quadeso and relative difference in every cell."""
        iae, rel, red = self.iae(), self.relative_differences(), self.reductions()
        lines = []
        for e in Experiment:
            lines.append(f"{TABLE_NAMES[e]}: IAE, paper / quadeso / difference")
            lines.append(f"{'':14s}" + "".join(f"{a:>28s}" for a in AXES))
            for c in iae[e.value]:
                paper = PAPER_TABLES[e.value].get(c)
                cells = []
                for a in AXES:
                    mine = iae[e.value][c][a]
                    if paper is None:
                        cells.append(f"{'-':>8s} {mine:8.4f} {'':>9s}")
                    else:
                        cells.append(f"{paper[a]:8.4f} {mine:8.4f} "
                                     f"{100 * rel[e.value][c][a]:+8.1f}%")
                lines.append(f"{c:14s}" + "".join(f"{s:>28s}" for s in cells))
            if e.value in red:
                cells = [f"{PAPER_REDUCTIONS[e.value][a]:7.2f}% {red[e.value][a]:7.2f}%"
                         for a in AXES]
                lines.append(f"{'Reduction':14s}" + "".join(f"{s:>28s}" for s in cells))
            lines.append("")
        return "\n".join(lines)


def run_paper(engine: Engine | str = Engine.COMPILED,
              controllers: Sequence[str] = PAPER_CONTROLLERS, **overrides) -> Reproduction:
    """Run both experiments with each controller; ``overrides`` go to every scenario."""
    runs = {}
    for e, c in itertools.product(Experiment, controllers):
        runs[e, c] = simulate(experiment_config(e, c, **overrides), engine)
    return Reproduction(runs)


def interpretation_table(progress: Callable[[str], None] | None = None, **overrides) -> list[dict]:
    """Relative difference to the paper of all 16 cells for every combination of readings.

    Varies the feedback source, the disturbance entry and the ESO's initial state; a final
    row runs the literal zero initial thrust.
    """
    rows = []
    combos = list(itertools.product(Feedback, DisturbanceEntry, EsoInit))
    for fb, entry, init in combos:
        rep = run_paper(feedback=fb, entry=entry, eso_init=init, **overrides)
        rel = rep.relative_differences()
        cells = [rel[e.value][c][a] for e in Experiment for c in ("SF", "SF-ESO") for a in AXES]
        rows.append({"feedback": fb.value, "entry": entry.value, "eso_init": init.value,
                     "cells": cells, "mean_abs": sum(abs(v) for v in cells) / len(cells),
                     "status": [r.status.value for r in rep.runs.values()]})
        if progress:
            progress(f"{len(rows)}/{len(combos)} {fb.value} {entry.value} {init.value}")
    zero = run_paper(initial=InitialCondition(thrust=0.0), **overrides)
    rows.append({"feedback": "any", "entry": "any", "eso_init": "any", "initial_thrust": 0.0,
                 "cells": None, "mean_abs": None,
                 "message": next(iter(zero.runs.values())).message})
    return rows


def format_interpretation_markdown(rows: list[dict]) -> str:
    """Markdown table of :func:`interpretation_table` (percent differences)."""
    head = ["feedback", "entry", "ESO init"] + [
        f"{t}{c} {a}" for t in ("I ", "II ") for c in ("SF", "ESO") for a in AXES] + ["mean |d|"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["cells"] is None:
            out.append(f"| zeta(0) = 0 | any | any | {r['message']} |" + " |" * (len(head) - 4))
            continue
        cells = [f"{100 * v:+.1f}" for v in r["cells"]]
        out.append("| " + " | ".join([r["feedback"], r["entry"], r["eso_init"], *cells,
                                      f"{100 * r['mean_abs']:.1f}"]) + " |")
    return "\n".join(out)


def write_outputs(rep: Reproduction, out: Path, figures: bool = True,
                  csv: bool = True) -> list[Path]:
    """Write tables.json, one CSV per run and the figures into ``out``."""
    from quadeso.export import write_json, write_timeseries_csv

    paths = [write_json(rep.tables_json(), out / "tables.json")]
    if csv:
        for (e, c), r in rep.runs.items():
            paths.append(write_timeseries_csv(r, out / f"{e.value}_{c}.csv"))
    if figures:
        from quadeso import plots

        paths += plots.experiment_figures(rep.runs, out)
    return paths
