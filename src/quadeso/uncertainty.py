"""How each controller holds up when the vehicle differs from its model: uncertainty studies.

An uncertainty study (``studies/uncertainty_ideal.toml``, ``studies/uncertainty_realistic.toml``)
flies every controller on the same random vehicles: the plant (mass, inertia, the rotors' lag
and thrust coefficient) is drawn while each controller keeps the nominal model.  This module
reads one study dataset per flight condition and gives, per controller and condition:

* the probability of flying (the run reached its final time: status ``ok``) with a confidence
  interval of the binomial proportion (Wilson's, or the exact Clopper-Pearson one);
* the median and 5-95 % quantiles of IAE x + y + z and of each axis's IAE over the runs that
  flew;
* the runs that failed, counted by how they failed (never dropped);
* every registered controller the dataset does not hold: *not applicable* with the reason
  when it cannot run under the condition (the LDO needs the true state), else *not run*.

The draws of a study are the same for every controller (the controllers are one axis, the
random draws another, and scenario i of every controller is draw i), so the comparison is
paired.  Figures (one per controller, every condition in it) are in :func:`controller_figure`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadeso.errors import ConfigError
from quadeso.scenario import Scenario
from quadeso.summary import QUANTILES, Dataset, load_dataset
from quadeso.validation import check_int, show

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CONFIDENCE = 0.95
"""Confidence level of the probability-of-flying interval."""

INTERVALS = {"wilson": "Wilson", "exact": "Clopper-Pearson"}
"""Methods of the interval (``scipy.stats.binomtest(...).proportion_ci``) and their names."""

AXES = ("x", "y", "z")
"""Axes whose IAE is summed (yaw is reported by ``quadeso summarize``, not here)."""

TOTAL = "x+y+z"
"""Key of the summed IAE in :attr:`ControllerRow.iae`."""

SAMPLE_KEYS = ("controller", "estimator", "seed")
"""Varied keys besides the random draws that an uncertainty summary accepts: the controller
(and its observer), which its rows are grouped by, and the seeds, which are samples too."""

NOT_APPLICABLE = "not applicable"
NOT_RUN = "not run"


@dataclass(frozen=True)
class Interval:
    """A proportion and its confidence interval.

    Attributes
    ----------
    estimate : float
        successes / trials.
    low, high : float
        The interval's bounds, within [0, 1].
    confidence : float
        Its confidence level.
    method : str
        A key of :data:`INTERVALS`.
    """

    estimate: float
    low: float
    high: float
    confidence: float = CONFIDENCE
    method: str = "wilson"


def flight_probability(flew: int, n: int, confidence: float = CONFIDENCE,
                       method: str = "wilson") -> Interval:
    """The probability of flying, ``flew`` runs of ``n``, with its confidence interval.

    Parameters
    ----------
    flew : int
        Runs that reached their final time, 0 <= flew <= n.
    n : int
        Runs, >= 1.
    confidence : float
        Confidence level, 0 < confidence < 1.
    method : str
        ``wilson`` (Wilson's score interval) or ``exact`` (Clopper-Pearson), as
        ``scipy.stats.binomtest(flew, n).proportion_ci`` computes them.

    Raises
    ------
    ConfigError
        For counts or a level out of range, or an unknown method.
    """
    from scipy.stats import binomtest

    n = check_int("runs", n, 1)
    flew = check_int("runs that flew", flew, 0, n)
    if isinstance(confidence, bool) or not isinstance(confidence, int | float) or \
            not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence level must be a number in (0, 1), got {show(confidence)}")
    if method not in INTERVALS:
        raise ConfigError(f"interval method must be one of {', '.join(INTERVALS)}, got "
                          f"{show(method)}")
    ci = binomtest(flew, n).proportion_ci(confidence_level=float(confidence), method=method)
    return Interval(flew / n, float(ci.low), float(ci.high), float(confidence), method)


@dataclass(frozen=True)
class Quantiles:
    """The 5 %, 50 % and 95 % quantiles of a sample (numpy's linear interpolation)."""

    p5: float
    median: float
    p95: float

    @classmethod
    def of(cls, values: np.ndarray) -> Quantiles | None:
        """The quantiles of the finite ``values``; None when there are none."""
        values = np.asarray(values, dtype=float)
        values = values[np.isfinite(values)]
        if not values.size:
            return None
        p5, p50, p95 = np.percentile(values, QUANTILES)
        return cls(float(p5), float(p50), float(p95))


@dataclass(frozen=True)
class ControllerRow:
    """One controller under one condition: how often it flew and how well.

    Attributes
    ----------
    conditions : str
        The condition's name (``ideal``, ``realistic``, ...).
    controller : str
        The registered controller's name (``sf-eso``, ...), or the label of one that is not
        registered.
    label : str
        Its label in the dataset (``SF-ESO``, ...).
    n : int
        Runs (random draws times seeds); 0 when not applicable or not run.
    flew : int
        Runs that reached their final time.
    probability : Interval or None
        Of flying (None when n is 0).
    iae : dict
        ``x+y+z``, ``x``, ``y``, ``z`` -> :class:`Quantiles` of the IAE over the runs that
        flew (None when none did).
    failures : dict
        Status (``flipped``, ``diverged``, ...) -> number of runs that ended so.
    t_fail : tuple of float or None
        Earliest and latest time [s] at which a failed run stopped.
    status : str
        ``""`` for a controller the dataset holds, else ``not applicable`` or ``not run``.
    reason : str
        Why a controller is not applicable (its refusal), or not run.
    samples : dict
        ``x+y+z``, ``x``, ``y``, ``z`` -> IAE of every run, in the order of the draws (NaN
        for a run that failed): the paired sample, for figures.
    """

    conditions: str
    controller: str
    label: str
    n: int
    flew: int
    probability: Interval | None
    iae: dict[str, Quantiles | None]
    failures: dict[str, int]
    t_fail: tuple[float, float] | None = None
    status: str = ""
    reason: str = ""
    samples: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    @property
    def failed(self) -> int:
        """Runs that did not reach their final time."""
        return self.n - self.flew

    @property
    def applicable(self) -> bool:
        """Whether the controller ran under the condition."""
        return not self.status

    def to_dict(self) -> dict[str, Any]:
        """The row as plain data (no samples)."""
        p = self.probability
        return {"conditions": self.conditions, "controller": self.controller,
                "label": self.label, "status": self.status or "run", "reason": self.reason,
                "n": self.n, "flew": self.flew, "failed": self.failed,
                "probability": None if p is None else
                {"estimate": p.estimate, "low": p.low, "high": p.high,
                 "confidence": p.confidence, "method": p.method},
                "iae": {k: None if q is None else {"p5": q.p5, "median": q.median,
                                                   "p95": q.p95}
                        for k, q in self.iae.items()},
                "failures": dict(self.failures),
                "t_fail": None if self.t_fail is None else list(self.t_fail)}


def base_scenario(data: Dataset) -> Scenario:
    """The base scenario the dataset's study varied."""
    from quadeso.scenario_file import loads_scenario

    return loads_scenario(data.manifest["base_scenario"], f"{data.folder}: base scenario")


def conditions_of(base: Scenario) -> str | None:
    """``ideal``, ``realistic`` (the preset of :mod:`quadeso.conditions`), or None.

    ``ideal`` is the paper's plant and conditions (:attr:`Scenario.ideal`); ``realistic`` has
    the realistic preset's execution, rotors, sensors and wind (the base's nominal values).
    """
    from quadeso.conditions import realistic_settings

    if base.ideal:
        return "ideal"
    preset = realistic_settings()
    same = (base.execution == preset["execution"] and base.control_rate == preset["control_rate"]
            and base.rotors == preset["rotors"] and base.sensors == preset["sensors"]
            and base.wind == preset["wind"])
    return "realistic" if same else None


def condition_name(data: Dataset) -> str:
    """The name of a dataset's condition: :func:`conditions_of` its base, else its folder's."""
    return conditions_of(base_scenario(data)) or data.folder.name


def _random_keys(data: Dataset) -> list[str]:
    return [k for axis in data.manifest["study"]["axes"] if axis["kind"] == "random"
            for k in axis["keys"]]


def check_uncertainty(data: Dataset) -> None:
    """ConfigError unless ``data`` varies only random draws, seeds and the controller.

    Any other varied key (a grid of bandwidths, say) would be mixed into one controller's
    sample; such a study is summarized per key by ``quadeso summarize``.
    """
    random = set(_random_keys(data))
    other = [k for k in data.keys if k not in random and k not in SAMPLE_KEYS]
    if other:
        raise ConfigError(f"{data.folder}: the study varies {', '.join(map(repr, other))}, "
                          f"which is neither a random draw nor the controller; an "
                          f"uncertainty summary pools every run of a controller, so summarize "
                          f"this study with 'quadeso summarize'")
    for k in ("controller", "estimator"):
        if k not in data.columns:
            continue
        configs: dict[str, set[str]] = {}
        for label, value in zip(data.columns["label"], data.columns[k], strict=True):
            configs.setdefault(label, set()).add(str(value))
        twice = [label for label, values in configs.items() if len(values) > 1]
        if twice:
            raise ConfigError(f"{data.folder}: {twice[0]} runs with {len(configs[twice[0]])} "
                              f"different {k} tables; an uncertainty summary needs one "
                              f"configuration per controller (summarize it with 'quadeso "
                              f"summarize --by {k}')")


def registered_labels() -> dict[str, str]:
    """Label of each registered controller at its defaults -> its name (``SF-ESO``: sf-eso)."""
    from quadeso.blocks.control import CONTROLLERS, make_controller

    out = {}
    for name in CONTROLLERS:
        ctrl, est = make_controller(name)
        out.setdefault(ctrl.label_for(est), name)
    return out


def refusal(base: Scenario, controller: str) -> str | None:
    """Why ``controller`` cannot run on ``base``'s conditions, or None if it can.

    The controller at its defaults replaces the base's (feedback linearization acting on the
    estimates when the outputs are measured, as ``quadeso compare`` builds it on a scenario
    file); the refusal is the scenario's own.
    """
    from quadeso.blocks.control import CONTROLLERS, make_controller

    options = {}
    if not base.ideal and "feedback" in CONTROLLERS[controller].options:
        options["feedback"] = "estimated"
    try:
        ctrl, est = make_controller(controller, **options)
        replace(base, controller=ctrl, estimator=est)
    except ConfigError as err:
        return str(err)
    return None


def iae(data: Dataset) -> dict[str, np.ndarray]:
    """IAE of every row: ``x``, ``y``, ``z`` and their sum ``x+y+z`` (NaN where a run failed)."""
    ok = data.ok
    out = {a: np.where(ok, np.asarray(data.column(f"iae_{a}"), dtype=float), np.nan)
           for a in AXES}
    out[TOTAL] = sum(out[a] for a in AXES)
    return {TOTAL: out[TOTAL], **{a: out[a] for a in AXES}}


def condition_rows(data: Dataset, conditions: str | None = None,
                   confidence: float = CONFIDENCE, method: str = "wilson",
                   controllers: Sequence[str] | None = None) -> list[ControllerRow]:
    """One row per controller of one condition's dataset, in the order of the registry.

    Parameters
    ----------
    data : Dataset
        An uncertainty study's dataset (see :func:`check_uncertainty`).
    conditions : str, optional
        The condition's name (default :func:`condition_name`).
    confidence, method
        Of the probability-of-flying interval (:func:`flight_probability`).
    controllers : sequence of str, optional
        Registered controllers to list when the dataset does not hold them (default: every
        registered one); each is *not applicable* with the reason when it cannot run under
        the dataset's conditions, else *not run*.
    """
    from quadeso.blocks.control import CONTROLLERS

    check_uncertainty(data)
    name = condition_name(data) if conditions is None else conditions
    names = registered_labels()
    expected = list(CONTROLLERS) if controllers is None else list(controllers)
    values = iae(data)
    status = np.asarray(data.column("status"), dtype=object)
    t_fail = np.array([np.nan if t is None else t for t in data.column("t_fail")], dtype=float)
    labels = np.asarray(data.column("label"), dtype=object)
    held = list(dict.fromkeys(labels))
    order = {c: i for i, c in enumerate(CONTROLLERS)}
    rows = []
    for label in held:
        idx = np.flatnonzero(labels == label)
        ok = status[idx] == "ok"
        failed = idx[~ok]
        times = t_fail[failed]
        times = times[np.isfinite(times)]
        rows.append(ControllerRow(
            conditions=name, controller=names.get(label, label), label=label,
            n=int(idx.size), flew=int(ok.sum()),
            probability=flight_probability(int(ok.sum()), int(idx.size), confidence, method),
            iae={k: Quantiles.of(v[idx[ok]]) for k, v in values.items()},
            failures=dict(sorted(Counter(str(s) for s in status[failed]).items())),
            t_fail=(float(times.min()), float(times.max())) if times.size else None,
            samples={k: v[idx] for k, v in values.items()}))
    present = {r.controller for r in rows}
    base = base_scenario(data) if any(c not in present for c in expected) else None
    for c in expected:
        if c in present:
            continue
        if c not in CONTROLLERS:
            raise ConfigError(f"unknown controller {show(c)}; known: {', '.join(CONTROLLERS)}")
        reason = refusal(base, c)
        label = next(k for k, v in names.items() if v == c)
        rows.append(ControllerRow(
            conditions=name, controller=c, label=label, n=0, flew=0, probability=None,
            iae=dict.fromkeys((TOTAL, *AXES)), failures={},
            status=NOT_RUN if reason is None else NOT_APPLICABLE,
            reason="the study does not fly it" if reason is None else reason))
    rows.sort(key=lambda r: order.get(r.controller, len(order)))
    return rows


def uncertainty_rows(datasets: Mapping[str, Dataset] | Sequence[Dataset],
                     confidence: float = CONFIDENCE,
                     method: str = "wilson") -> list[ControllerRow]:
    """The rows of :func:`condition_rows` of every condition, condition by condition.

    ``datasets``: condition name -> dataset, or datasets named by :func:`condition_name`.
    Two datasets of the same name are refused.
    """
    named = datasets.items() if isinstance(datasets, Mapping) else \
        [(condition_name(d), d) for d in datasets]
    rows: list[ControllerRow] = []
    seen: dict[str, Path] = {}
    for name, data in named:
        if name in seen:
            raise ConfigError(f"two datasets of conditions {name!r} ({seen[name]}, "
                              f"{data.folder}); name them NAME=DIR")
        seen[name] = data.folder
        rows += condition_rows(data, name, confidence, method)
    return rows


def load_conditions(specs: Sequence[str | Path], complete: bool = True) -> dict[str, Dataset]:
    """Datasets by condition from ``DIR`` or ``NAME=DIR`` specifications.

    A bare ``DIR`` (or an existing folder whose name holds ``=``) is named by
    :func:`condition_name`.  ConfigError for a folder that is not a study's dataset, an empty
    name or a name given twice.
    """
    if isinstance(specs, str | bytes | Path):
        raise ConfigError(f"datasets must be a list of DIR or NAME=DIR, got {show(specs)}")
    out: dict[str, Dataset] = {}
    for spec in specs:
        text = str(spec)
        name, sep, folder = text.partition("=")
        if not sep or Path(text).is_dir():  # a folder whose name holds '=' is a folder
            name, sep, folder = "", "", text
        if sep and not name.strip():
            raise ConfigError(f"{text!r}: the condition's name before '=' is empty")
        data = load_dataset(folder, complete=complete)
        name = name.strip() or condition_name(data)
        if name in out:
            raise ConfigError(f"two datasets of conditions {name!r} ({out[name].folder}, "
                              f"{data.folder}); name them NAME=DIR")
        out[name] = data
    if not out:
        raise ConfigError("give at least one study dataset")
    return out


def _range(q: Quantiles | None) -> str:
    return "-" if q is None else f"{q.median:.4g} [{q.p5:.4g}, {q.p95:.4g}]"


def _failures(row: ControllerRow) -> str:
    if not row.failed:
        return "0"
    parts = ", ".join(f"{k} {v}" for k, v in row.failures.items())
    when = "" if row.t_fail is None else \
        f", at t = {row.t_fail[0]:.3g} s" if row.t_fail[0] == row.t_fail[1] else \
        f", at t = {row.t_fail[0]:.3g}-{row.t_fail[1]:.3g} s"
    return f"{row.failed} ({parts}{when})"


def format_uncertainty(rows: Sequence[ControllerRow]) -> str:
    """The rows as a markdown table, with why a controller did not run below it."""
    if not rows:
        return "(no controllers)"
    p = next((r.probability for r in rows if r.probability is not None), None)
    level = "" if p is None else f" [{100 * p.confidence:g} % {INTERVALS[p.method]}]"
    head = ["conditions", "controller", "flew", f"P(flying){level}",
            "IAE x+y+z median [5 %, 95 %]", *(f"IAE {a}" for a in AXES), "failed (how)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    notes = []
    for r in rows:
        if not r.applicable:
            lines.append(f"| {r.conditions} | {r.label} | {r.status} | - | - | - | - | - | - |")
            notes.append(f"* {r.label} ({r.conditions}), {r.status}: {r.reason}")
            continue
        q = r.probability
        lines.append(f"| {r.conditions} | {r.label} | {r.flew}/{r.n} | {q.estimate:.3f} "
                     f"[{q.low:.3f}, {q.high:.3f}] | {_range(r.iae[TOTAL])} | "
                     + " | ".join(_range(r.iae[a]) for a in AXES) + f" | {_failures(r)} |")
    return "\n".join(lines + (["", *notes] if notes else []))


def _ecdf(ax: Any, values: np.ndarray, n: int, **style: Any) -> None:
    """The share of all ``n`` runs whose value is <= x: it ends at the share that flew."""
    v = np.sort(values[np.isfinite(values)])
    if not v.size:
        return
    y = np.arange(1, v.size + 1) / n
    ax.step(np.concatenate([[v[0]], v]), np.concatenate([[0.0], y]), where="post", **style)


def controller_figure(rows: Sequence[ControllerRow]) -> Figure:
    """The IAE distribution of one controller over the draws, one line per condition.

    Left: the empirical distribution of IAE x + y + z as a share of *every* run, so each
    curve ends at the probability of flying and the failed runs are the gap up to 1 (their
    number and how they failed in the legend).  Right: median and 5-95 % of each axis's IAE.
    A condition where the controller did not run says why.
    """
    from quadeso import plots

    plt = plots.plt
    if not rows or len({r.controller for r in rows}) != 1:
        raise ConfigError("a controller's figure needs the rows of exactly one controller")
    fig, (ax, axes_ax) = plt.subplots(1, 2, figsize=(10.0, 4.2),
                                      gridspec_kw={"width_ratios": (3, 2)})
    colors = {"ideal": "tab:blue", "realistic": "tab:red"}
    ran = [r for r in rows if r.applicable and r.n]
    ends: list[tuple[float, str, str]] = []
    for n, r in enumerate(rows):
        color = colors.get(r.conditions, plots.CYCLE[n % len(plots.CYCLE)])
        if not r.applicable:
            ax.plot([], [], " ", label=_shorten(f"{r.conditions}: {r.status}: {r.reason}"))
            continue
        how = ", ".join(f"{v} {k}" for k, v in r.failures.items())
        label = f"{r.conditions}: {r.flew}/{r.n} flew" + (f", {how}" if how else "")
        _ecdf(ax, r.samples[TOTAL], r.n, color=color, lw=1.4, label=label)
        if not r.flew:
            ax.plot([], [], color=color, lw=1.4, label=label)
        if r.failed:
            ends.append((r.flew / r.n, f"{r.failed} failed", color))
        for j, a in enumerate(AXES):
            q = r.iae[a]
            if q is None:
                continue
            x = j + (n - (len(rows) - 1) / 2) * 0.25
            axes_ax.errorbar([x], [q.median], yerr=[[q.median - q.p5], [q.p95 - q.median]],
                             fmt="o", color=color, capsize=3, ms=4)
    shown = np.concatenate([r.samples[TOTAL] for r in ran]) if ran else np.array([])
    shown = shown[np.isfinite(shown)]
    if shown.size and np.all(shown > 0) and shown.max() / shown.min() > 20.0:
        ax.set_xscale("log")
    for a in (ax, axes_ax):
        a.grid(True, alpha=0.3)
    ax.axhline(1.0, color="0.4", lw=0.8, ls=":")
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlabel("IAE x + y + z")
    ax.set_ylabel("share of the draws (failed runs: the gap to 1)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", loc="center right")
    for y, text, color in ends:  # the gap between a curve's end and 1: the failed runs
        ax.annotate(text, xy=(1.0, y), xycoords=("axes fraction", "data"), xytext=(-4, 3),
                    textcoords="offset points", ha="right", va="bottom", fontsize=8,
                    color=color)
    axes_ax.set_xticks(range(len(AXES)), [f"IAE {a}" for a in AXES])
    axes_ax.set_ylabel("median, 5-95 % (runs that flew)")
    if shown.size and np.all(shown > 0):
        per_axis = np.concatenate([r.samples[a] for r in ran for a in AXES])
        per_axis = per_axis[np.isfinite(per_axis)]
        if per_axis.size and per_axis.min() > 0 and per_axis.max() / per_axis.min() > 20.0:
            axes_ax.set_yscale("log")
    draws = max((r.n for r in rows), default=0)
    fig.suptitle(f"{rows[0].label} ({rows[0].controller}): IAE over {draws} random vehicles "
                 f"(controller keeps the nominal model)", fontsize="medium")
    fig.tight_layout()
    return fig


def _shorten(text: str, width: int = 70) -> str:
    """``text`` cut at a word boundary to ``width`` characters."""
    if len(text) <= width:
        return text
    return text[:width].rsplit(" ", 1)[0] + " ..."


def figure_name(controller: str) -> str:
    """File name of a controller's figure."""
    return f"uncertainty_{controller}.png"


def uncertainty_figures(rows: Sequence[ControllerRow], out: str | Path) -> list[Path]:
    """One figure per controller (:func:`controller_figure`) in ``out``; the files written."""
    from quadeso import plots

    by: dict[str, list[ControllerRow]] = {}
    for r in rows:
        by.setdefault(r.controller, []).append(r)
    return [plots.save(controller_figure(rs), Path(out) / figure_name(c)) for c, rs in
            by.items() if any(r.applicable and r.n for r in rs)]


def paired(data: Dataset) -> bool:
    """Whether every controller of ``data`` ran the same draws in the same order."""
    keys = [k for k in [*_random_keys(data), "seed"] if k in data.columns]
    labels = np.asarray(data.column("label"), dtype=object)
    draws = None
    for label in dict.fromkeys(labels):
        idx = np.flatnonzero(labels == label)
        these = [tuple(data.columns[k][i] for k in keys) for i in idx]
        if draws is None:
            draws = these
        elif these != draws:
            return False
    return True

