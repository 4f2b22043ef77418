"""Reproduce Tables I and II and Figures 2 and 3 of the paper, and compare readings."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from quadeso import __version__
from quadeso.blocks.control.dfl import Feedback
from quadeso.blocks.estimation import EsoInit, EsoSettings
from quadeso.disturbances import DisturbanceEntry
from quadeso.errors import ConfigError, Interrupted
from quadeso.experiments import (
    PAPER_CONTROLLERS,
    PAPER_REDUCTIONS,
    PAPER_TABLES,
    Experiment,
    experiment_config,
)
from quadeso.result import SimulationResult
from quadeso.scenario import InitialCondition, Scenario
from quadeso.scenario_file import scenario_to_dict
from quadeso.simulate import Engine, simulate
from quadeso.states import AXES

TABLE_NAMES = {Experiment.HOVER: "Table I (hover)", Experiment.CIRCLE: "Table II (circle)"}

CELL = 28
"""Width of one axis column of :meth:`Reproduction.format_tables`."""
MIN_CSV_SAMPLES = 2
"""Fewest recorded samples for which :func:`write_outputs` writes a run's CSV."""


def failure_note(result: SimulationResult) -> str:
    """Short note of how a run that stopped early ended, e.g. ``singular-thrust at t = 0 s``."""
    return f"{result.status.value} at t = {result.t_stop:.6g} s"


@dataclass(frozen=True)
class Reproduction:
    """Runs of the paper's experiments, keyed by (experiment, controller name).

    A run that did not reach its final time (any status but ``ok``) counts as failed: its
    truncated IAE is never reported as a result.  Its cells are None in :meth:`iae` and
    :meth:`relative_differences`, ``null`` in :meth:`tables_json` and "failed" in
    :meth:`format_tables`, and an experiment with a failed SF or SF-ESO run has no reduction.
    """

    runs: dict[tuple[Experiment, str], SimulationResult]

    @property
    def controllers(self) -> list[str]:
        """Controller names that ran, in order."""
        return list(dict.fromkeys(c for _, c in self.runs))

    @property
    def failed(self) -> list[tuple[Experiment, str]]:
        """Keys of :attr:`runs` that stopped before their final time, in run order."""
        return [k for k, r in self.runs.items() if not r.ok]

    @property
    def ok(self) -> bool:
        """True when every run reached its final time."""
        return not self.failed

    def labels(self) -> list[str]:
        """Labels of the controllers that ran ("SF", "SF-ESO", "PID", ...)."""
        return list(dict.fromkeys(r.label for r in self.runs.values()))

    def _by_label(self, e: Experiment) -> dict[str, SimulationResult]:
        return {r.label: r for (ee, _), r in self.runs.items() if ee is e}

    def iae(self) -> dict[str, dict[str, dict[str, float | None]]]:
        """IAE in the layout of ``tables.json``: {experiment: {label: {axis: value}}}.

        Every value of a failed run is None.
        """
        return {e.value: {label: {a: float(r.metrics.iae[a]) if r.ok else None for a in AXES}
                          for label, r in self._by_label(e).items()} for e in Experiment}

    def reductions(self) -> dict[str, dict[str, float | None]]:
        """Reduction (%) of IAE from SF to SF-ESO per experiment and axis.

        Only for the experiments where both SF and SF-ESO ran and reached their final time;
        an axis where SF's IAE is zero has None.
        """
        out = {}
        for e in Experiment:
            runs = self._by_label(e)
            sf, eso = runs.get("SF"), runs.get("SF-ESO")
            if sf is None or eso is None or not (sf.ok and eso.ok):
                continue
            out[e.value] = {a: _percent_change(eso.metrics.iae[a], sf.metrics.iae[a])
                            for a in AXES}
        return out

    def relative_differences(self) -> dict[str, dict[str, dict[str, float | None]]]:
        """(quadeso - paper) / paper for every cell the paper has; None for a failed run."""
        iae = self.iae()
        return {e: {c: {a: None if iae[e][c][a] is None
                        else iae[e][c][a] / PAPER_TABLES[e][c][a] - 1.0 for a in AXES}
                    for c in iae[e] if c in PAPER_TABLES[e]} for e in iae}

    def _reduction_cells(self) -> dict[str, dict[str, float | None]]:
        """:meth:`reductions`, plus all-None rows for experiments whose SF or SF-ESO failed."""
        red = self.reductions()
        out = {}
        for e in Experiment:
            labels = self._by_label(e)
            if "SF" in labels and "SF-ESO" in labels:
                out[e.value] = red.get(e.value, dict.fromkeys(AXES))
        return out

    def tables_json(self) -> dict:
        """Content of ``tables.json``: the IAE layout plus context keys.

        Keys: one per experiment ({label: {axis: IAE or None}}), ``paper``,
        ``relative_difference`` (None for failed runs), ``reduction_percent`` (axes None when
        SF or SF-ESO failed), ``paper_reduction_percent``, ``settings``, ``status`` (the
        message of every run by "experiment/label"), ``runs`` ({experiment: {label:
        {"status", "ok", "t_stop", "message"}}}), ``failed`` (the "experiment/label" of
        every failed run), ``quadeso_version`` and ``scenarios`` (the scenario of every run by
        "experiment_controller", as :func:`quadeso.scenario_file.scenario_to_dict` gives it).
        """
        out: dict = self.iae()
        out["paper"] = PAPER_TABLES
        out["relative_difference"] = self.relative_differences()
        out["reduction_percent"] = self._reduction_cells()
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
            est = r.scenario.estimator
            if est is not None:
                out["settings"]["omega_q"] = est.omega_q
                if isinstance(est, EsoSettings):
                    out["settings"]["eso_init"] = est.init.value
        out["status"] = {f"{e.value}/{r.label}": r.message for (e, _), r in self.runs.items()}
        out["runs"] = {e.value: {label: {"status": r.status.value, "ok": r.ok,
                                         "t_stop": float(r.t_stop), "message": r.message}
                                 for label, r in self._by_label(e).items()}
                       for e in Experiment}
        out["failed"] = [f"{e.value}/{self.runs[e, c].label}" for e, c in self.failed]
        out["quadeso_version"] = __version__
        out["scenarios"] = _scenarios(self)
        return out

    def format_tables(self) -> str:
        """Tables I and II as text: paper, quadeso and relative difference in every cell.

        A failed run shows ``failed`` in place of its IAE and difference, and its row ends
        with the status and the time it stopped (``singular-thrust at t = 0 s``); the
        reduction of an experiment with a failed SF or SF-ESO run shows ``-``.
        """
        iae, rel = self.iae(), self.relative_differences()
        red = self._reduction_cells()
        lines = []
        for e in Experiment:
            runs = self._by_label(e)
            lines.append(f"{TABLE_NAMES[e]}: IAE, paper / quadeso / difference")
            lines.append(f"{'':14s}" + "".join(f"{a:>{CELL}s}" for a in AXES))
            for c, r in runs.items():
                paper = PAPER_TABLES[e.value].get(c)
                cells = []
                for a in AXES:
                    mine = iae[e.value][c][a]
                    ref = f"{'-':>8s}" if paper is None else f"{paper[a]:8.4f}"
                    if mine is None:
                        cells.append(f"{ref} {'failed':>8s} {'':>9s}")
                    elif paper is None:
                        cells.append(f"{ref} {mine:8.4f} {'':>9s}")
                    else:
                        cells.append(f"{ref} {mine:8.4f} {100 * rel[e.value][c][a]:+8.1f}%")
                note = "" if r.ok else f"  failed: {failure_note(r)}"
                lines.append(f"{c:14s}" + "".join(f"{s:>{CELL}s}" for s in cells) + note)
            if e.value in red:
                cells = [f"{PAPER_REDUCTIONS[e.value][a]:7.2f}% {_fmt_percent(v):>8s}"
                         for a, v in red[e.value].items()]
                lines.append(f"{'Reduction':14s}" + "".join(f"{s:>{CELL}s}" for s in cells))
            lines.append("")
        return "\n".join(lines)


def _percent_change(new: float, old: float) -> float | None:
    """100 (1 - new / old), None when ``old`` is zero."""
    return None if old == 0 else 100.0 * (1.0 - new / old)


def _fmt_percent(value: float | None) -> str:
    return "-" if value is None else f"{value:7.2f}%"


def run_paper(engine: Engine | str = Engine.COMPILED,
              controllers: Sequence[str] = PAPER_CONTROLLERS,
              scenarios: Mapping[tuple[Experiment, str], Scenario] | None = None,
              **overrides) -> Reproduction:
    """Run both experiments with each controller; ``overrides`` go to every scenario.

    ``scenarios``, keyed by (experiment, controller), are run as given instead (the command
    line builds them from its options); ``controllers`` and ``overrides`` are then unused.
    Ctrl-C raises :class:`quadeso.errors.Interrupted` with the Reproduction of the runs so
    far (the last one with status ``interrupted``) as its ``partial``.
    """
    if scenarios is None:
        scenarios = {(e, c): experiment_config(e, c, **overrides)
                     for e, c in itertools.product(Experiment, controllers)}
    elif overrides:
        raise ConfigError(f"run_paper takes scenarios or overrides, not both (got "
                          f"{', '.join(overrides)})")
    runs = {}
    for (e, c), scenario in scenarios.items():
        try:
            runs[e, c] = simulate(scenario, engine)
        except Interrupted as stop:
            runs[e, c] = stop.partial
            raise Interrupted(f"interrupted during {e.value}/{c}", Reproduction(runs)) from None
    return Reproduction(runs)


PAPER_ESO_INITS = (EsoInit.ZERO, EsoInit.TRUE)
"""The readings of the ESO's initial state the paper admits ("measurement" is a start-up
remedy, not a reading)."""
INTERPRETATION_ROWS = len(Feedback) * len(DisturbanceEntry) * len(PAPER_ESO_INITS)
"""Rows of :func:`interpretation_table` before its final zero-thrust row."""


def interpretation_table(progress: Callable[[str], None] | None = None, **overrides) -> list[dict]:
    """Relative difference to the paper of all 16 cells for every combination of readings.

    Varies the feedback source, the disturbance entry and the ESO's initial state; a final
    row runs the literal zero initial thrust.

    Each row has ``cells`` (16 relative differences: Table I then II, SF then SF-ESO, axes
    x, y, z, psi), ``status`` (of every run), ``failed`` (notes of the runs that stopped
    early) and ``scenarios`` (the scenario of every run, by "experiment_controller").  A cell
    of a failed run is None, and so is the row's ``mean_abs`` (mean of |difference| over the
    16 cells) when any cell failed: a mean over fewer cells would not compare with the other
    rows.  The final row has ``cells`` and ``mean_abs`` None and the ``message`` of its
    (singular) runs.  Ctrl-C raises :class:`quadeso.errors.Interrupted`
    with the finished rows as its ``partial``.
    """
    rows: list[dict] = []
    try:
        _interpretation_rows(rows, progress, overrides)
    except Interrupted:
        raise Interrupted(f"interrupted after {len(rows)} rows", rows) from None
    return rows


def _interpretation_rows(rows: list[dict], progress: Callable[[str], None] | None,
                         overrides: dict) -> None:
    combos = list(itertools.product(Feedback, DisturbanceEntry, PAPER_ESO_INITS))
    for fb, entry, init in combos:
        rep = run_paper(feedback=fb, entry=entry, eso_init=init, **overrides)
        rel = rep.relative_differences()
        cells = [rel[e.value][c][a] for e in Experiment for c in ("SF", "SF-ESO") for a in AXES]
        mean_abs = (None if any(v is None for v in cells)
                    else sum(abs(v) for v in cells) / len(cells))
        rows.append({"feedback": fb.value, "entry": entry.value, "eso_init": init.value,
                     "cells": cells, "mean_abs": mean_abs,
                     "status": [r.status.value for r in rep.runs.values()],
                     "failed": [f"{e.value}/{rep.runs[e, c].label}: "
                                f"{failure_note(rep.runs[e, c])}" for e, c in rep.failed],
                     "scenarios": _scenarios(rep)})
        if progress:
            progress(f"{len(rows)}/{len(combos)} {fb.value} {entry.value} {init.value}")
    zero = run_paper(initial=InitialCondition(thrust=0.0), **overrides)
    rows.append({"feedback": "any", "entry": "any", "eso_init": "any", "initial_thrust": 0.0,
                 "cells": None, "mean_abs": None,
                 "status": [r.status.value for r in zero.runs.values()],
                 "message": next(iter(zero.runs.values())).message,
                 "scenarios": _scenarios(zero)})


def _scenarios(rep: Reproduction) -> dict[str, dict]:
    """The scenario of every run by "experiment_controller" (scenario-file data)."""
    return {f"{e.value}_{c}": scenario_to_dict(r.scenario) for (e, c), r in rep.runs.items()}


def format_interpretation_markdown(rows: list[dict]) -> str:
    """Markdown table of :func:`interpretation_table` (percent differences).

    A cell of a failed run reads ``failed``, and a row mean that could not be taken ``-``.
    """
    head = ["feedback", "entry", "ESO init"] + [
        f"{t}{c} {a}" for t in ("I ", "II ") for c in ("SF", "ESO") for a in AXES] + ["mean |d|"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["cells"] is None:
            out.append(f"| zeta(0) = 0 | any | any | {r['message']} |" + " |" * (len(head) - 4))
            continue
        cells = ["failed" if v is None else f"{100 * v:+.1f}" for v in r["cells"]]
        mean = "-" if r["mean_abs"] is None else f"{100 * r['mean_abs']:.1f}"
        out.append("| " + " | ".join([r["feedback"], r["entry"], r["eso_init"], *cells, mean])
                   + " |")
    return "\n".join(out)


def output_names(controllers: Sequence[str] = PAPER_CONTROLLERS, figures: bool = True,
                 csv: bool = True) -> list[str]:
    """Every file name :func:`write_outputs` may write.

    Pass them to :func:`quadeso.output.prepare_output_dir` before anything runs.
    """
    names = ["tables.json", "tables.md"]
    if csv:
        names += [f"{e.value}_{c}.csv" for e in Experiment for c in controllers]
    if figures:
        from quadeso.plots import EXPERIMENT_FIGURES

        names += EXPERIMENT_FIGURES
    return names


def write_outputs(rep: Reproduction, out: Path, figures: bool = True,
                  csv: bool = True) -> list[Path]:
    """Write tables.json, tables.md, one CSV per run and the figures into ``out``.

    Every file appears complete or not at all.  ``tables.json`` is always written and marks
    failed runs.  A run with fewer than :data:`MIN_CSV_SAMPLES` recorded samples (one that
    stopped at t = 0) has no CSV; a run that stopped later keeps its CSV up to where it
    stopped.  Failed runs are left out of the figures, and a figure with no successful run is
    not written.

    Returns
    -------
    list of Path
        The files written.
    """
    from quadeso.export import write_json, write_timeseries_csv
    from quadeso.output import atomic_write_text

    out = Path(out)
    paths = [write_json(rep.tables_json(), out / "tables.json"),
             atomic_write_text(out / "tables.md", f"```\n{rep.format_tables()}\n```\n")]
    if csv:
        for (e, c), r in rep.runs.items():
            if len(r.t) >= MIN_CSV_SAMPLES:
                paths.append(write_timeseries_csv(r, out / f"{e.value}_{c}.csv"))
    if figures:
        from quadeso import plots

        paths += plots.experiment_figures(rep.runs, out)
    return paths
