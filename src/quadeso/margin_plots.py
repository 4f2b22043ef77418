"""Figures of the margins of a scenario's loop: Bode and Nyquist plots of each cut.

For each side of the loop (the plant input, the measurement), :func:`bode_figure` draws the
magnitude and phase of the four single-channel loops and :func:`nyquist_figure` their
Nyquist curves with the critical point -1 and the region each loop's disk margin keeps the
curve out of (:class:`quadeso.margin_analysis.ExclusionDisk`).  Frequencies are those of
:func:`quadeso.margins.frequency_grid`; a sampled loop's axis ends at its Nyquist frequency.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quadeso.plots import plt, save

if TYPE_CHECKING:
    import control

    from quadeso.margin_analysis import MarginAnalysis
    from quadeso.margins import Margins

CHANNEL_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
"""Colour of the first, second, ... single-channel loop of a figure."""

DISK_FILL = {"facecolor": (0.84, 0.15, 0.16, 0.13), "edgecolor": "none"}
DISK_EDGE = {"edgecolor": "tab:red", "lw": 1.0}
DISK_OUTSIDE = (0.84, 0.15, 0.16, 0.13)
"""Fill and edge of the region a disk margin rules out (the outside of a circle: shaded
background)."""

NYQUIST_VIEW = (2.0, 12.0)
"""Smallest and largest half-width of a Nyquist panel around the critical point."""


def _response(loop: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    return np.asarray(loop.frequency_response(omega).complex).reshape(-1)


def _grid(loop: control.StateSpace) -> np.ndarray:
    from quadeso.margins import frequency_grid

    return frequency_grid(loop)


BODE_DECADES_BELOW = 3.0
"""Decades below the lowest gain crossover a Bode figure shows: further down the loops are
their integrators (and pole-zero pairs that cancel to rounding)."""


def _bode_window(rows: Sequence[Margins | None]) -> float:
    """Lowest frequency a Bode figure shows [rad/s] (0: the whole grid)."""
    crossings = [r.crossover for r in rows if r is not None and math.isfinite(r.crossover)]
    return min(crossings) * 10.0 ** -BODE_DECADES_BELOW if crossings else 0.0


def _phase(values: np.ndarray, w: np.ndarray, crossover: float) -> np.ndarray:
    """Unwrapped phase [deg], shifted by whole turns to lie in [-360, 0) at the crossover.

    Without a gain crossover the first value lies in [-360, 0).
    """
    deg = np.degrees(np.unwrap(np.angle(values)))
    at = deg[int(np.argmin(np.abs(np.log(w / crossover))))] if math.isfinite(crossover) \
        else deg[0]
    return deg - 360.0 * math.floor(at / 360.0 + 1.0)


def bode_figure(loops: Mapping[str, control.StateSpace], rows: Mapping[str, Margins],
                title: str) -> plt.Figure:
    """Magnitude [dB] and phase [deg] of each single-channel loop against frequency.

    Each loop is drawn on its :func:`quadeso.margins.frequency_grid`, from
    :data:`BODE_DECADES_BELOW` decades below the lowest gain crossover of ``rows`` (the
    margins by cut name) up; for a sampled loop the axis ends at the Nyquist frequency
    pi / dt, marked by a dotted line.  Dots mark the gain crossovers (|L| = 1): the phase
    margin is the smallest distance of a loop's dots to a dashed -180 deg line.  The phase is
    unwrapped and shifted by whole turns to lie in [-360, 0) deg at the crossover of the
    loop's delay margin.
    """
    fig, (mag, phase) = plt.subplots(2, 1, figsize=(9.0, 7.0), sharex=True,
                                     layout="constrained")
    start = _bode_window([rows.get(name) for name in loops])
    low, high, nyquist = math.inf, 0.0, None
    for (name, loop), color in zip(loops.items(), CHANNEL_COLORS, strict=False):
        w = _grid(loop)
        w = w[w >= start] if np.any(w >= start) else w
        low, high = min(low, float(w[0])), max(high, float(w[-1]))
        if loop.dt:
            nyquist = math.pi / loop.dt
        values = _response(loop, w)
        row = rows.get(name)
        crossover = row.crossover if row is not None else math.nan
        with np.errstate(divide="ignore"):
            db = 20.0 * np.log10(np.abs(values))
        deg = _phase(values, w, crossover)
        mag.semilogx(w, np.where(np.isfinite(db), db, np.nan), color=color, lw=1.2,
                     label=name)
        phase.semilogx(w, deg, color=color, lw=1.2)
        crossings = np.flatnonzero(np.diff(np.sign(np.abs(values) - 1.0)) != 0)
        mag.plot(w[crossings], np.zeros(len(crossings)), "o", color=color, ms=4)
        phase.plot(w[crossings], deg[crossings], "o", color=color, ms=4)
    mag.axhline(0.0, color="k", lw=0.8)
    lo_deg, hi_deg = phase.get_ylim()
    for k in range(math.floor((lo_deg + 180.0) / 360.0), math.ceil((hi_deg + 180.0) / 360.0)):
        phase.axhline(-180.0 + 360.0 * k, color="k", lw=0.8, ls="--")
    phase.set_ylim(lo_deg, hi_deg)
    if nyquist is not None:
        for ax in (mag, phase):
            ax.axvline(nyquist, color="0.4", lw=0.9, ls=":")
        mag.annotate("Nyquist frequency ", (nyquist, 0.98), xycoords=("data", "axes fraction"),
                     ha="right", va="top", fontsize=8, color="0.3")
    if math.isfinite(low):
        phase.set_xlim(low, high)
    mag.set_ylabel("|L| [dB]")
    phase.set_ylabel("arg L [deg]")
    phase.set_xlabel(r"$\omega$ [rad/s]")
    for ax in (mag, phase):
        ax.grid(alpha=0.3, which="both")
    mag.legend(fontsize=9, loc="best")
    fig.suptitle(title)
    return fig


def _view(disk) -> float:
    """Half-width of a Nyquist panel that shows -1 and the disk."""
    if disk is None or not disk.inside:
        return NYQUIST_VIEW[0]
    reach = max(abs(disk.center - disk.radius), abs(disk.center + disk.radius))
    return float(min(max(NYQUIST_VIEW[0], 1.2 * reach), NYQUIST_VIEW[1]))


def _nyquist_panel(ax: plt.Axes, name: str, loop: control.StateSpace, row: Margins | None,
                   color: str) -> None:
    from matplotlib.patches import Circle, Rectangle

    from quadeso.margin_analysis import ExclusionDisk

    w = _grid(loop)
    values = _response(loop, w)
    disk = (ExclusionDisk(row.disk_margin)
            if row is not None and math.isfinite(row.disk_margin) and row.disk_margin > 0
            else None)
    half = _view(disk)
    shown = np.where(np.abs(values) < 1e3 * half, values, np.nan)  # far points: off the view
    title = name
    if disk is not None:
        if disk.alpha == 2.0:
            ax.add_patch(Rectangle((-1e3 * half, -1e3 * half), 1e3 * half, 2e3 * half,
                                   **DISK_FILL))
            ax.axvline(0.0, color="tab:red", lw=1.0)
        elif disk.inside:
            ax.add_patch(Circle((disk.center, 0.0), disk.radius, **DISK_FILL))
            ax.add_patch(Circle((disk.center, 0.0), disk.radius, fill=False, **DISK_EDGE))
        else:  # the outside of the circle: shade the view, clear the circle
            ax.set_facecolor(DISK_OUTSIDE)
            ax.add_patch(Circle((disk.center, 0.0), disk.radius, facecolor="white",
                                **DISK_EDGE))
        low, high = disk.gains
        title += ("\n" + r"disk margin $\alpha$" + f" = {disk.alpha:.3g}: gains {low:.3g} to "
                  f"{high:.3g} or phase " + r"$\pm$" + f"{row.disk_phase_deg:.1f} deg")
        worst = int(np.argmin(disk.clearance(values)))
        ax.plot(values[worst].real, values[worst].imag, "o", color=color, ms=5)
        ax.annotate(rf" $\omega$ = {w[worst]:.3g} rad/s", (values[worst].real,
                                                            values[worst].imag),
                    fontsize=8, color=color, ha="left", va="top")
    ax.plot(shown.real, shown.imag, color=color, lw=1.3)
    ax.plot(shown.real, -shown.imag, color=color, lw=0.8, ls="--", alpha=0.6)
    ax.plot([-1.0], [0.0], "k+", ms=11, mew=2.0)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.axvline(0.0, color="0.6", lw=0.6)
    ax.set_xlim(-1.0 - half, -1.0 + half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.grid(alpha=0.3)


def _nyquist_legend(fig: plt.Figure) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], color="0.3", lw=1.3, label=r"$L(j\omega)$, $\omega > 0$"),
               Line2D([], [], color="0.3", lw=0.8, ls="--", label=r"$\omega < 0$"),
               Line2D([], [], color="k", marker="+", ls="", ms=11, mew=2.0,
                      label="critical point -1"),
               Patch(label="values the disk margin rules out", **DISK_FILL),
               Line2D([], [], color="0.3", marker="o", ls="", ms=5,
                      label="closest approach (where the disk margin is reached)")]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=9,
               frameon=False)


def nyquist_figure(loops: Mapping[str, control.StateSpace], rows: Mapping[str, Margins],
                   title: str) -> plt.Figure:
    """The Nyquist curve of each single-channel loop, with -1 and its disk margin's disk.

    ``rows`` holds the margins of the loops by cut name; a loop's panel shades the region its
    disk margin rules out (:class:`quadeso.margin_analysis.ExclusionDisk`) and marks the
    frequency where the curve comes closest to it.
    """
    n = len(loops)
    cols = 2 if n > 1 else 1
    fig, axes = plt.subplots(math.ceil(n / cols), cols, figsize=(11.0, 11.0), squeeze=False,
                             layout="constrained")
    for ax, (name, loop), color in zip(axes.flat, loops.items(), CHANNEL_COLORS, strict=False):
        _nyquist_panel(ax, name, loop, rows.get(name), color)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    _nyquist_legend(fig)
    fig.suptitle(title)
    return fig


def margin_figures(analysis: MarginAnalysis, out: Path) -> list[Path]:
    """Write the Bode and Nyquist figures of both sides of the loop into ``out``.

    Returns
    -------
    list of Path
        :data:`quadeso.margin_analysis.MARGIN_FIGURES`, in that order.
    """
    from quadeso.margin_analysis import SIDES, single_channel_loops

    out = Path(out)
    rows = {r.cut: r for r in analysis.rows}
    head = f"{analysis.label} at hover, {analysis.loop_description()}"
    paths = []
    for side, where in SIDES.items():
        loops = single_channel_loops(analysis.model, side)
        with np.errstate(all="ignore"):  # the loops' integrators: |L| = inf at w -> 0
            paths.append(save(bode_figure(loops, rows, f"{head}\nloop cut at {where}, one channel "
                                                 f"at a time"), out / f"bode_{side}.png"))
            paths.append(save(nyquist_figure(loops, rows, f"{head}\nNyquist curves, loop cut "
                                                          f"at {where}, one channel at a "
                                                          f"time"),
                              out / f"nyquist_{side}.png"))
    return paths


__all__ = ["bode_figure", "margin_figures", "nyquist_figure"]
