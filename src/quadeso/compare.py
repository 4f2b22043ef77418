"""Controllers side by side: every registered controller on the same scenarios and metrics.

A comparison runs each controller on each named case (an experiment of the paper under named
flight conditions, or a scenario file whose plant, disturbance and conditions are kept while
the controller is swapped) and ranks the controllers per case and metric.

Ranking: by the sum over x, y and z of a metric (yaw is reported, not ranked: the paper's yaw
loop is the same for SF and SF-ESO), lower first; a run that failed ranks after every run that
finished.  Effort is measured on what the actuators applied, so it compares across
controllers: the integral of (thrust - m g)^2 [N^2 s] and of |torque|^2 [N^2 m^2 s].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from quadeso.errors import ConfigError, Interrupted
from quadeso.scenario import Scenario
from quadeso.validation import check_positive

RANKED_METRICS = ("iae", "ise", "itae", "rms", "max_abs")
"""Metrics of :class:`quadeso.result.Metrics` the comparison ranks (summed over x, y, z)."""

EXTRA_METRICS = ("thrust_effort", "torque_effort", "thrust_rms", "max_tilt_deg", "saturated_s")
"""Metrics of the vehicle: from the applied input, the largest tilt [deg] and the rotors'
saturated time."""

BUILTIN_CASES = ("hover", "circle", "hover:realistic", "circle:realistic")
"""Named cases: an experiment, optionally with ':' and named flight conditions."""

DEFAULT_CONTROLLERS: tuple[str, ...] | None = None
"""None: every registered controller."""


@dataclass(frozen=True, slots=True)
class Case:
    """One scenario the controllers are compared on: a name and how to build each run.

    ``base`` and ``omega_q``: for a case made by :func:`with_bandwidth`, the case before the
    bandwidth was set and that bandwidth [rad/s] (so that :func:`plan` tells a refusal of
    the case itself from a refusal of the bandwidth).
    """

    name: str
    build: Callable[[str], Scenario]
    base: Case | None = None
    omega_q: float | None = None


def _experiment_case(name: str) -> Case:
    from quadeso.experiments import experiment_config

    experiment, _, conditions = name.partition(":")
    conditions = conditions or "ideal"
    experiment_config(experiment, "sf-eso", conditions=conditions)  # refuse a bad name now
    return Case(name, lambda c: experiment_config(experiment, c, conditions=conditions))


def _file_case(path: Path) -> Case:
    from quadeso.blocks.control import CONTROLLERS, make_controller
    from quadeso.scenario_file import load_scenario

    base = load_scenario(path)

    def build(controller: str) -> Scenario:
        options = {}
        # Measured outputs: feedback linearization must act on the ESO's estimates.
        if not base.ideal and "feedback" in CONTROLLERS[controller].options:
            options["feedback"] = "estimated"
        ctrl, eso = make_controller(controller, **options)
        if eso is not None and type(base.estimator) is type(eso):
            eso = base.estimator  # keep the file's observer settings (same kind only)
        return replace(base, controller=ctrl, estimator=eso)

    return Case(path.stem, build)


def with_bandwidth(case: Case, omega_q: float) -> Case:
    """``case`` with observer bandwidth ``omega_q`` [rad/s] for every controller that runs one.

    The ESO's omega_q or the LDO's lambda: the translational bandwidth is set, and the yaw
    observer, if any, keeps its own.  ``omega_q`` must be a finite number > 0.
    """
    omega_q = check_positive("omega_q", omega_q, unit="rad/s")

    def build(controller: str) -> Scenario:
        sc = case.build(controller)
        if sc.estimator is None:
            return sc
        return replace(sc, estimator=replace(sc.estimator, omega_q=omega_q))

    return Case(case.name, build, base=case, omega_q=omega_q)


def cases_of(names: Sequence[str], omega_q: float | None = None) -> list[Case]:
    """Cases from names (:data:`BUILTIN_CASES` style) or paths of scenario files (.toml).

    ``omega_q`` [rad/s]: the ESO bandwidth of every controller that runs one (default: each
    case's own; else a finite number > 0).
    """
    if omega_q is not None:
        omega_q = check_positive("omega_q", omega_q, unit="rad/s")
    if isinstance(names, str | bytes):
        raise ConfigError(f"cases must be a list of names or paths, got {names!r}")
    cases = []
    for name in names:
        if str(name).endswith(".toml"):
            path = Path(name)
            if not path.is_file():
                raise ConfigError(f"scenario file {str(path)!r} does not exist")
            cases.append(_file_case(path))
        else:
            cases.append(_experiment_case(str(name)))
    return cases if omega_q is None else [with_bandwidth(c, omega_q) for c in cases]


def _extra(result) -> dict[str, float | None]:
    sc = result.scenario
    t = result.t
    out: dict[str, float | None] = dict.fromkeys(EXTRA_METRICS)
    if len(t) < 2:
        return out
    out["thrust_rms"] = result.metrics.thrust_rms
    out["max_tilt_deg"] = math.degrees(result.metrics.max_tilt)
    s = result.signals
    hover = sc.plant.mass * sc.plant.gravity
    thrust = s["actuation.thrust"] - hover
    torque2 = sum(s[f"actuation.{n}"] ** 2 for n in ("tau_phi", "tau_theta", "tau_psi"))
    out["thrust_effort"] = float(np.trapezoid(thrust**2, t))
    out["torque_effort"] = float(np.trapezoid(torque2, t))
    if sc.rotors is not None:
        out["saturated_s"] = float(max(s[f"actuation.sat_{i}"][-1] for i in range(1, 5)))
    return out


NOT_APPLICABLE = "not-applicable"
"""Status of a row whose controller cannot run its case (see :func:`plan`)."""


@dataclass(frozen=True, slots=True)
class Planned:
    """One run of a comparison: case, controller, and its scenario or why there is none."""

    case: str
    controller: str
    scenario: Scenario | None
    reason: str = ""


def plan(controllers: Sequence[str], cases: Sequence[Case],
         skip_refused: bool = False) -> list[Planned]:
    """Every (case, controller) scenario, built and checked before any run.

    A scenario that is refused raises its ConfigError, unless ``skip_refused``: then it is
    planned without a scenario, with the refusal as its reason (a controller that cannot run
    under a case's conditions, such as the LDO, which needs the true state, under noisy
    sensors).  If nothing can run at all, the first refusal is raised.

    Always raised, before any scenario is built: an unknown controller name.  Always raised
    too: a refusal caused by the bandwidth of :func:`with_bandwidth` (a run the case itself
    can build, which its ``omega_q`` makes invalid): that is a bad input, not a controller
    that cannot run the case.
    """
    check_controllers(controllers)
    out = []
    first: ConfigError | None = None
    for case in cases:
        for c in controllers:
            try:
                out.append(Planned(case.name, c, case.build(c)))
            except ConfigError as err:
                bandwidth = _bandwidth_refusal(case, c, err)
                if bandwidth is not None:
                    raise bandwidth from err
                if not skip_refused:
                    raise
                first = first or err
                out.append(Planned(case.name, c, None, str(err)))
    if first is not None and all(p.scenario is None for p in out):
        raise first
    return out


def check_controllers(controllers: Sequence[str]) -> None:
    """ConfigError naming every unknown controller and the registered ones."""
    from quadeso.blocks.control import CONTROLLERS

    if isinstance(controllers, str | bytes):
        raise ConfigError(f"controllers must be a list of names, got {controllers!r}")
    unknown = [c for c in controllers if not isinstance(c, str) or c not in CONTROLLERS]
    if unknown:
        raise ConfigError(f"unknown controller {', '.join(map(repr, unknown))}; known: "
                          f"{', '.join(CONTROLLERS)}")


def _bandwidth_refusal(case: Case, controller: str, err: ConfigError) -> ConfigError | None:
    """The error to raise when ``err`` comes from a bandwidth of :func:`with_bandwidth`.

    None when the case without any bandwidth refuses the run too (the case's own refusal).
    """
    if case.base is None:
        return None
    root = case
    while root.base is not None:
        root = root.base
    try:
        root.build(controller)
    except ConfigError:
        return None
    return ConfigError(f"observer bandwidth omega_q = {case.omega_q:g} rad/s is refused for "
                       f"{controller} on {case.name}: {err}")


def _not_applicable_row(p: Planned) -> dict:
    from quadeso.blocks.control import make_controller

    ctrl, est = make_controller(p.controller)
    return {"case": p.case, "controller": p.controller, "label": ctrl.label_for(est),
            "status": NOT_APPLICABLE, "message": p.reason, "t_stop": None, "metrics": None,
            **dict.fromkeys(EXTRA_METRICS)}


def run_comparison(planned: Sequence[Planned], on_run: Callable[[dict], None] | None = None,
                   keep: Callable[[str, str, object], None] | None = None) -> list[dict]:
    """One row per planned run: labels, status, message, t_stop and every metric.

    ``planned`` comes from :func:`plan`; a run without a scenario gives a row of status
    :data:`NOT_APPLICABLE` with its reason as the message.  ``on_run(row)`` is called after
    each run, ``keep(case, controller, result)`` with each result (for figures).  Ctrl-C
    raises :class:`quadeso.errors.Interrupted` with the rows of the runs that finished.
    """
    from quadeso.simulate import simulate

    # Every name is checked, and every row without a run made, before the first run.
    check_controllers([p.controller for p in planned])
    not_applicable = {id(p): _not_applicable_row(p) for p in planned if p.scenario is None}
    rows = []
    for p in planned:
        if p.scenario is None:
            rows.append(not_applicable[id(p)])
            continue
        case, controller = p.case, p.controller
        try:
            r = simulate(p.scenario)
        except Interrupted:
            # Ctrl-C: the rows of the runs that finished, for the caller to print and write.
            raise Interrupted(f"interrupted during {case}/{controller}", rows) from None
        row = {"case": case, "controller": controller, "label": r.label,
               "status": r.status.value, "message": r.message, "t_stop": r.t_stop,
               "metrics": r.metrics.as_dict(), **_extra(r)}
        rows.append(row)
        if keep is not None:
            keep(case, controller, r)
        if on_run is not None:
            on_run(row)
    return rows


def check_metrics(metrics: Sequence[str]) -> None:
    """ConfigError unless ``metrics`` is a non-empty list of known metric names."""
    known = RANKED_METRICS + EXTRA_METRICS
    if isinstance(metrics, str | bytes):
        raise ConfigError(f"metrics must be a list of names, got {metrics!r}; known: "
                          f"{', '.join(known)}")
    if len(metrics) == 0:
        raise ConfigError(f"need at least one metric; known: {', '.join(known)}")
    unknown = [m for m in metrics if not isinstance(m, str) or m not in known]
    if unknown:
        raise ConfigError(f"unknown metric {', '.join(map(repr, unknown))}; known: "
                          f"{', '.join(known)}")


def score(row: dict, metric: str) -> float:
    """The ranked value of ``metric`` for a row: the x + y + z sum, or an extra metric."""
    check_metrics([metric])
    if row["status"] != "ok":
        return math.inf
    if metric in EXTRA_METRICS:
        value = row[metric]
        return math.inf if value is None else value
    return sum(row["metrics"][metric][a] for a in ("x", "y", "z"))


def ranking(rows: Sequence[dict], case: str, metric: str) -> list[tuple[int, dict]]:
    """(rank, row) of one case, best first; failed runs last, all with the same rank.

    Rows of controllers that cannot run the case come after them (and count in no rank).
    ``metric``: one of :data:`RANKED_METRICS` and :data:`EXTRA_METRICS` (else ConfigError);
    ``case``: the case of at least one row (else ConfigError).
    """
    check_metrics([metric])
    cases = list(dict.fromkeys(r["case"] for r in rows))
    if case not in cases:
        raise ConfigError(f"no row of case {case!r}; the rows' cases: "
                          f"{', '.join(map(str, cases)) or 'none'}")
    mine = sorted((r for r in rows if r["case"] == case),
                  key=lambda r: (r["status"] == NOT_APPLICABLE, score(r, metric)))
    runs = sum(r["status"] != NOT_APPLICABLE for r in mine)
    ranked = []
    for i, row in enumerate(mine):
        ranked.append((i + 1 if math.isfinite(score(row, metric)) else runs, row))
    return ranked


def format_ranking(rows: Sequence[dict], metrics: Sequence[str] = ("iae",)) -> str:
    """Markdown: per case, the controllers ranked by the first metric, with the others."""
    check_metrics(metrics)
    lines = []
    for case in dict.fromkeys(r["case"] for r in rows):
        head = " | ".join(f"{m} (x+y+z)" if m in RANKED_METRICS else m for m in metrics)
        lines += [f"\n**{case}**\n", f"| rank | controller | {head} | psi IAE | status |",
                  "|---|---|" + "---|" * len(metrics) + "---|---|"]
        reasons = []
        for rank, row in ranking(rows, case, metrics[0]):
            if row["status"] == NOT_APPLICABLE:
                reasons.append(f"- {row['label']} cannot run this case: {row['message']}")
                lines.append(f"| - | {row['label']} | " + " | ".join("-" for _ in metrics)
                             + " | - | not applicable |")
                continue
            cells = []
            for m in metrics:
                v = score(row, m)
                cells.append("-" if not math.isfinite(v) else f"{v:.4g}")
            psi = row["metrics"]["iae"]["psi"] if row["status"] == "ok" else math.nan
            status = ("ok" if row["status"] == "ok"
                      else f"{row['status']} at t = {row['t_stop']:.2f} s")
            lines.append(f"| {rank} | {row['label']} | " + " | ".join(cells)
                         + f" | {psi:.4g} | {status} |")
        if reasons:
            lines += ["", *reasons]
    return "\n".join(lines).strip()


def flat_rows(rows: Sequence[dict]) -> tuple[list[str], list[list]]:
    """(header, rows) for CSV: one column per metric and axis."""
    header = ["case", "controller", "label", "status", "t_stop"]
    metric_cols = [(m, a) for m in (*RANKED_METRICS, "effort") for a in ("x", "y", "z", "psi")]
    header += [f"{m}_{a}" for m, a in metric_cols] + list(EXTRA_METRICS)
    table = []
    for r in rows:
        table.append([r["case"], r["controller"], r["label"], r["status"], r["t_stop"]]
                     + [None if r["metrics"] is None else r["metrics"][m][a]
                        for m, a in metric_cols]
                     + [r[m] for m in EXTRA_METRICS])
    return header, table


__all__ = ["BUILTIN_CASES", "NOT_APPLICABLE", "RANKED_METRICS", "Case", "Planned", "cases_of",
           "check_controllers", "check_metrics", "flat_rows", "format_ranking", "plan",
           "ranking", "run_comparison", "score", "with_bandwidth"]
