"""The margins of a scenario's loop as ``quadeso analyze --controller`` shows them.

:func:`analyze_margins` linearizes a scenario at hover (:func:`quadeso.linearize.linearize`)
and measures every cut of the loop (:func:`quadeso.margins.margins`); the result is printed
as a fixed-width table (:func:`format_margins`), written as markdown, JSON and CSV
(:func:`write_margins`) and drawn by :mod:`quadeso.margin_plots`.

The Nyquist figures draw, for each single-channel loop, the region of the plane its disk
margin keeps the curve out of (:class:`ExclusionDisk`).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadeso.linearize import COMMAND, LoopModel, linearize
from quadeso.margins import CONTROLLED, Margins, margins, one_channel
from quadeso.scenario import Scenario

if TYPE_CHECKING:
    import control

MARGIN_TABLE = "margins.md"
MARGIN_JSON = "margins.json"
MARGIN_CSV = "margins.csv"
MARGIN_FIGURES = ("bode_input.png", "nyquist_input.png", "bode_output.png",
                  "nyquist_output.png")
"""The figures of :func:`quadeso.margin_plots.margin_figures`, in the order it writes them."""
MARGIN_FILES = (MARGIN_TABLE, MARGIN_JSON, MARGIN_CSV, *MARGIN_FIGURES)
"""Every file ``quadeso analyze --controller NAME --out DIR`` may write."""

SIDES = {"input": "the plant input", "output": "the measurement"}
"""The two places the loop is cut (:func:`single_channel_loops`), and what they are."""


@dataclass(frozen=True)
class MarginAnalysis:
    """The margins of one scenario's loop at hover.

    Attributes
    ----------
    scenario : Scenario
        The scenario as given (the one :attr:`model` linearized is its still hover).
    model : LoopModel
        The loop at hover.
    rows : tuple of Margins
        One row per cut, in the order of :func:`quadeso.margins.margins`.
    stable : bool
        Whether the linearized closed loop is stable (always True: an unstable loop has no
        margins and raises :class:`quadeso.linearize.UnstableLoopError`).
    """

    scenario: Scenario
    model: LoopModel
    rows: tuple[Margins, ...]
    stable: bool

    @property
    def label(self) -> str:
        """The controller's name in tables and figures (the scenario's label)."""
        return self.scenario.label

    def loop_description(self) -> str:
        """How the loop runs: continuous, or sampled at its rate with its measurement delay."""
        return loop_description(self.model)

    def record(self) -> dict[str, Any]:
        """The analysis as plain data (non-finite numbers stay floats; JSON writers map them)."""
        model = self.model
        dt = model.dt
        return {"label": self.label, "execution": model.scenario.execution.value,
                "control_rate_hz": model.scenario.control_rate, "control_period_s": dt,
                "measurement_delay": model.delay,
                "measurement_delay_s": model.delay * dt if dt else 0.0,
                "stable": self.stable, "trim_residual": model.trim_residual,
                "mismatch": model.mismatch, "rows": [r.as_dict() for r in self.rows]}


def analyze_margins(scenario: Scenario) -> MarginAnalysis:
    """The margins of every cut of ``scenario``'s loop, linearized at its still hover.

    Raises :class:`quadeso.linearize.TrimError` when the still hover does not come to rest,
    and :class:`quadeso.linearize.UnstableLoopError` when its linearized loop is unstable.
    """
    model = linearize(scenario)
    rows = tuple(margins(model))
    return MarginAnalysis(scenario=scenario, model=model, rows=rows, stable=model.stable())


def loop_description(model: LoopModel) -> str:
    """'continuous execution', or 'sampled at 200 Hz (period 5 ms), measurement delay ...'."""
    return describe_execution(model.scenario.control_rate if model.dt else None, model.delay)


def describe_execution(control_rate: float | None, delay: int) -> str:
    """:func:`loop_description` from the control rate [Hz] (None: continuous) and delay."""
    if control_rate is None:
        return "continuous execution"
    ms = 1e3 / control_rate
    head = f"sampled at {control_rate:g} Hz (period {ms:g} ms)"
    if not delay:
        return f"{head}, no measurement delay"
    samples = "sample" if delay == 1 else "samples"
    return f"{head}, measurement delay {delay} {samples} ({delay * ms:g} ms)"


# ---------------------------------------------------------------------------------------------
# The table


def _factor(x: float) -> str:
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf"
    if x == 0.0:
        return "0"
    return f"{x:#.3g}".rstrip(".")  # three significant digits, kept: 2.40, 110, 6.13e+05


def _fixed(x: float, digits: int = 1) -> str:
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf"
    return f"{x:.{digits}f}"


def _db(x: float) -> str:
    if math.isnan(x) or x <= 0.0:
        return "-"
    return _fixed(20.0 * math.log10(x))


COLUMNS: tuple[tuple[str, str, Callable[[Margins], str]], ...] = (
    ("cut", "where the loop is cut (input: the command; output: the measurement), 'all': "
            "every channel at once", lambda r: r.cut),
    ("GM", "gain margin: factor the loop gain may grow by", lambda r: _factor(r.gain_margin)),
    ("GM [dB]", "the same in dB", lambda r: _db(r.gain_margin)),
    ("GM low", "lower gain margin: factor it may shrink to (0: any reduction is stable)",
     lambda r: _factor(r.gain_margin_low)),
    ("PM [deg]", "phase margin", lambda r: _fixed(r.phase_margin_deg)),
    ("DM [ms]", "delay margin: smallest added delay that destabilizes",
     lambda r: _fixed(r.delay_margin_s * 1e3)),
    ("alpha", "symmetric disk margin", lambda r: _factor(r.disk_margin)),
    ("disk GM", "gain factor the disk guarantees (down to its inverse)",
     lambda r: _factor(r.disk_gain)),
    ("disk PM [deg]", "phase the disk guarantees, with the gain change at once",
     lambda r: _fixed(r.disk_phase_deg)),
    ("Ms", "peak of the sensitivity |S|", lambda r: _factor(r.ms)),
    ("Mt", "peak of the complementary sensitivity |T|", lambda r: _factor(r.mt)),
)
"""(header, meaning, cell of a row) of each column of the table."""

MULTI_CHANNEL_NOTE = ("cuts of every channel at once ('all'): GM, GM low and PM are those of "
                      "the disk, DM that of one delay common to every channel")


def _cells(rows: Sequence[Margins]) -> list[list[str]]:
    return [[cell(r) for _, _, cell in COLUMNS] for r in rows]


def format_margins(rows: Sequence[Margins]) -> str:
    """The rows as a fixed-width table: the cut left-aligned, the numbers right-aligned."""
    head = [name for name, _, _ in COLUMNS]
    body = _cells(rows)
    widths = [max(len(line[i]) for line in [head, *body]) for i in range(len(head))]

    def line(cells: list[str]) -> str:
        first = cells[0].ljust(widths[0])
        rest = "  ".join(c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True))
        return f"{first}  {rest}".rstrip()

    return "\n".join([line(head), *(line(c) for c in body)])


def legend() -> str:
    """One line naming what each column of the table is."""
    return "; ".join(f"{name}: {meaning}" for name, meaning, _ in COLUMNS[1:])


def margins_text(analysis: MarginAnalysis) -> str:
    """What ``quadeso analyze --controller`` prints: the loop, the table, what it means."""
    return "\n".join([f"Margins of the {analysis.label} loop at hover: "
                      f"{analysis.loop_description()}; closed loop "
                      f"{'stable' if analysis.stable else 'UNSTABLE'}", "",
                      format_margins(analysis.rows), "", MULTI_CHANNEL_NOTE + "."])


def margins_markdown(analysis: MarginAnalysis) -> str:
    """The table as markdown (a pipe table), with the loop and the meaning of each column."""
    return markdown_table(analysis.label, analysis.loop_description(), analysis.stable,
                          analysis.rows)


def markdown_table(label: str, execution: str, stable: bool, rows: Sequence[Margins]) -> str:
    """:func:`margins_markdown` from its parts (``execution``: :func:`describe_execution`)."""
    head = [name for name, _, _ in COLUMNS]
    lines = [f"{label} at hover, {execution}; closed loop "
             f"{'stable' if stable else 'UNSTABLE'}.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(c) + " |" for c in _cells(rows)]
    lines += ["", legend() + ".", "",
              MULTI_CHANNEL_NOTE[0].upper() + MULTI_CHANNEL_NOTE[1:] + "."]
    return "\n".join(lines) + "\n"


def markdown_of_record(record: dict[str, Any]) -> str:
    """:func:`margins_markdown` of the JSON of :func:`write_margins` (a null number: '-')."""
    names = {f.name for f in fields(Margins)}
    rows = [Margins(**{k: math.nan if v is None else v for k, v in row.items() if k in names})
            for row in record["rows"]]
    return markdown_table(record["label"], describe_execution(record["control_rate_hz"],
                                                              record["measurement_delay"]),
                          bool(record["stable"]), rows)


def margins_csv(analysis: MarginAnalysis) -> str:
    """One row per cut, a column per field of :class:`quadeso.margins.Margins`.

    The text starts with the comment lines of :func:`quadeso.scenario_file.scenario_comment`
    (the scenario, read back by :func:`quadeso.scenario_file.embedded_scenario`); non-finite
    numbers are written ``inf``, ``-inf`` or ``nan``.
    """
    from quadeso.scenario_file import scenario_comment

    names = [f.name for f in fields(Margins)]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    for row in analysis.rows:
        data = row.as_dict()
        writer.writerow([data[n] if isinstance(data[n], str | int) else repr(float(data[n]))
                         for n in names])
    return scenario_comment(analysis.scenario) + buf.getvalue()


def write_margins(analysis: MarginAnalysis, folder: Path) -> list[Path]:
    """Write :data:`MARGIN_TABLE`, :data:`MARGIN_JSON` and :data:`MARGIN_CSV` into ``folder``.

    The JSON holds :meth:`MarginAnalysis.record` with the quadeso version and the scenario
    (:func:`quadeso.scenario_file.provenance`).  Each file appears complete or not at all.
    """
    from quadeso.export import write_json
    from quadeso.output import atomic_write_text
    from quadeso.scenario_file import provenance

    folder = Path(folder)
    return [atomic_write_text(folder / MARGIN_TABLE, margins_markdown(analysis)),
            write_json({**provenance(analysis.scenario), **analysis.record()},
                       folder / MARGIN_JSON),
            atomic_write_text(folder / MARGIN_CSV, margins_csv(analysis))]


# ---------------------------------------------------------------------------------------------
# Single-channel loops and the disk of the Nyquist figures


def single_channel_loops(model: LoopModel, side: str) -> dict[str, control.StateSpace]:
    """Each single-channel loop of one side (``"input"`` or ``"output"``), others closed.

    The cuts of :func:`quadeso.margins.margins` named ``"{side} {name}"``: at the plant input
    the four commands, at the measurement the controlled outputs x, y, z and psi.
    """
    if side == "input":
        loop = model.loop_at_input()
        return {f"input {name}": one_channel(loop, i) for i, name in enumerate(COMMAND)}
    if side == "output":
        loop = model.loop_at_output()
        return {f"output {name}": one_channel(loop, model.outputs.index(name))
                for name in CONTROLLED}
    raise ValueError(f"side must be 'input' or 'output', got {side!r}")


@dataclass(frozen=True)
class ExclusionDisk:
    """The values of L(jw) that the symmetric disk margin ``alpha`` of a loop rules out.

    A loop with disk margin alpha stays stable under any complex gain f of the disk of the
    f-plane whose points on the real axis are g_lo = (1 - alpha/2) / (1 + alpha/2) and
    g_hi = 1 / g_lo (the gains :class:`quadeso.margins.Margins` reports).  The loop with f
    fails where 1 + f L(jw) = 0, i.e. L(jw) = -1/f; the disk is closed under f -> 1/f, so
    these L fill the disk centred on the real axis through -1/g_lo and -1/g_hi: centre
    -(g_lo + g_hi)/2 = -(1 + a^2)/(1 - a^2), radius (g_hi - g_lo)/2 = 2a/(1 - a^2) with
    a = alpha/2 (equivalently the L with |1/(1 + L) - 1/2| > 1/alpha).  The Nyquist curve
    keeps out of it and touches it at the frequency where the disk margin is reached.

    For alpha = 2 (g_lo = 0) the region is the half-plane Re L < 0; for alpha > 2 (g_lo < 0)
    it is the outside of the circle through -g_lo and -g_hi (both positive).
    """

    alpha: float

    @property
    def gains(self) -> tuple[float, float]:
        """(g_lo, g_hi): the real gains the disk margin guarantees (g_hi = 1 / g_lo)."""
        a = self.alpha / 2.0
        low = (1.0 - a) / (1.0 + a)
        return low, (1.0 / low if low != 0.0 else math.inf)

    @property
    def center(self) -> float:
        """Centre of the boundary circle on the real axis (inf for alpha = 2)."""
        a = self.alpha / 2.0
        return -(1.0 + a * a) / (1.0 - a * a) if a != 1.0 else -math.inf

    @property
    def radius(self) -> float:
        """Radius of the boundary circle (inf for alpha = 2)."""
        a = self.alpha / 2.0
        return 2.0 * a / abs(1.0 - a * a) if a != 1.0 else math.inf

    @property
    def inside(self) -> bool:
        """Whether the excluded region is the inside of the circle (alpha < 2)."""
        return self.alpha < 2.0

    def clearance(self, values: np.ndarray) -> np.ndarray:
        """Distance of each value of L to the excluded region: negative inside it."""
        values = np.asarray(values, dtype=complex)
        if self.alpha == 2.0:
            return values.real
        gap = np.abs(values - self.center) - self.radius
        return gap if self.inside else -gap


def disk_boundary(disk: ExclusionDisk, points: int = 361) -> np.ndarray:
    """Points of the boundary of ``disk``'s region (for alpha = 2 a stretch of Re L = 0)."""
    if disk.alpha == 2.0:
        return 1j * np.linspace(-1e3, 1e3, points)
    theta = np.linspace(0.0, 2.0 * math.pi, points)
    return disk.center + disk.radius * np.exp(1j * theta)


__all__ = [
    "COLUMNS",
    "MARGIN_CSV",
    "MARGIN_FIGURES",
    "MARGIN_FILES",
    "MARGIN_JSON",
    "MARGIN_TABLE",
    "ExclusionDisk",
    "MarginAnalysis",
    "analyze_margins",
    "describe_execution",
    "disk_boundary",
    "format_margins",
    "legend",
    "loop_description",
    "margins_csv",
    "margins_markdown",
    "margins_text",
    "markdown_of_record",
    "markdown_table",
    "single_channel_loops",
    "write_margins",
]
