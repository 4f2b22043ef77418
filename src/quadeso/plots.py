"""Figures made from simulation results (never from inside a simulation)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from quadeso.experiments import Experiment
from quadeso.result import SimulationResult
from quadeso.states import AXES, AXIS_UNITS

KNOWN_COLORS = {"SF": "tab:red", "SF-ESO": "tab:blue", "PID": "tab:green"}
"""Fixed colours of the registered controllers, so figures compare at a glance."""
CYCLE = ("tab:purple", "tab:brown", "tab:olive", "tab:cyan", "tab:pink", "tab:gray")


def style(label: str, index: int) -> dict:
    """Line style of the controller ``label``, the ``index``-th in its figure."""
    return {"color": KNOWN_COLORS.get(label, CYCLE[index % len(CYCLE)]), "lw": 1.2}

REF_STYLE = {"color": "k", "ls": "--", "lw": 1.0}
AXIS_LABEL = {"x": "x", "y": "y", "z": "z", "psi": r"$\psi$"}


def time_response(results: Mapping[str, SimulationResult], title: str) -> plt.Figure:
    """Fig. 2 style: x, y, z, psi against time for the reference and each controller."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    first = next(iter(results.values()))
    for j, (ax, name) in enumerate(zip(axes, AXES, strict=True)):
        ax.plot(first.t, first.reference[:, j], label="reference", **REF_STYLE)
        for i, (label, r) in enumerate(results.items()):
            ax.plot(r.t, r.outputs[:, j], label=label, **style(label, i))
        ax.set_ylabel(f"{AXIS_LABEL[name]} [{AXIS_UNITS[j]}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", ncols=3, fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def circle_3d(results: Mapping[str, SimulationResult], title: str) -> plt.Figure:
    """Fig. 3 style: the 3D path of each controller against the reference circle."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    first = next(iter(results.values()))
    ref = first.reference
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], label="reference", **REF_STYLE)
    for i, (label, r) in enumerate(results.items()):
        out = r.outputs
        ax.plot(out[:, 0], out[:, 1], out[:, 2], label=label, **style(label, i))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=9)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def disturbance_estimate(result: SimulationResult, title: str,
                         skip_peaking: float = 1.0) -> plt.Figure:
    """ESO estimate d_hat against the true lumped disturbance d for x, y, z.

    The vertical range is set from t >= ``skip_peaking`` s so that the observer's initial
    peaking (printed in each panel) does not flatten the rest of the curve.
    """
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t = result.t
    late = t >= skip_peaking
    for j, ax in enumerate(axes):
        d, dh = result.d_true[:, j], result.d_hat[:, j]
        ax.plot(t, d, label="true d", color="k", lw=1.4)
        ax.plot(t, dh, label=r"ESO $\hat d$", color="tab:orange", lw=1.0, ls="--")
        if late.any():
            lo = min(d[late].min(), dh[late].min())
            hi = max(d[late].max(), dh[late].max())
            pad = 0.1 * (hi - lo + 1e-12)
            ax.set_ylim(lo - pad, hi + pad)
        peak = np.max(np.abs(dh[~late])) if (~late).any() else 0.0
        ax.text(0.01, 0.05, f"peak |d_hat| before t = {skip_peaking:g} s: {peak:.3g}",
                transform=ax.transAxes, fontsize=8)
        ax.set_ylabel(f"$d_{AXES[j]}$ [m/s$^4$]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig: plt.Figure, path: Path) -> Path:
    """Save a figure as PNG and close it, also when saving fails.

    The file appears complete or not at all (see :func:`quadeso.output.atomic_write`); a
    missing folder is created.
    """
    from quadeso.output import atomic_write, ensure_folder

    try:
        path = Path(path)
        ensure_folder(path.parent)
        return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    finally:
        plt.close(fig)


MIN_PLOT_SAMPLES = 2
"""Fewest recorded samples a run needs to be drawn (one point makes no curve)."""

EXPERIMENT_FIGURES = ("fig2_hover.png", "circle_time.png", "fig3_circle.png",
                      "eso_disturbance_hover.png")
"""Every file name :func:`experiment_figures` may write."""


def experiment_figures(runs: Mapping[tuple[Experiment, str], SimulationResult],
                       out: Path) -> list[Path]:
    """Figures 2 and 3, the circle's time response and the disturbance estimate.

    ``runs`` is keyed by (experiment, controller name) and may hold any controllers; each
    figure shows every controller that reached its final time.  Runs that stopped early are
    left out, and a figure none of whose runs succeeded is not written.

    Returns
    -------
    list of Path
        The figures written (a subset of :data:`EXPERIMENT_FIGURES`).
    """
    out = Path(out)
    good = {k: r for k, r in runs.items() if r.ok and len(r.t) >= MIN_PLOT_SAMPLES}
    hover = {r.label: r for (e, _), r in good.items() if e is Experiment.HOVER}
    circle = {r.label: r for (e, _), r in good.items() if e is Experiment.CIRCLE}
    paths = []
    if hover:
        paths.append(save(time_response(hover, "Fig. 2: hover, time response"),
                          out / "fig2_hover.png"))
    if circle:
        paths.append(save(time_response(circle, "Circle tracking, time response"),
                          out / "circle_time.png"))
        paths.append(save(circle_3d(circle, "Fig. 3: 3D position, circle tracking"),
                          out / "fig3_circle.png"))
    with_eso = [r for r in hover.values() if r.scenario.controller.needs_estimator
                and r.scenario.controller.has_linearized_input]
    if with_eso:
        r = with_eso[0]
        paths.append(save(disturbance_estimate(
            r, f"Hover, {r.label}: lumped disturbance and its ESO estimate"),
            out / "eso_disturbance_hover.png"))
    return paths


def single_run_figures(result: SimulationResult, out: Path, stem: str) -> list[Path]:
    """Time response (and the disturbance estimate if an ESO ran) of one run.

    A run that stopped early is drawn up to where it stopped, which shows how it failed; a
    run with fewer than :data:`MIN_PLOT_SAMPLES` recorded samples gives no figure.

    Returns
    -------
    list of Path
        The figures written: ``{stem}_time.png`` and, with an ESO, ``{stem}_eso.png``.
    """
    if len(result.t) < MIN_PLOT_SAMPLES:
        return []
    out = Path(out)
    paths = [save(time_response({result.label: result}, stem), out / f"{stem}_time.png")]
    ctrl = result.scenario.controller
    if ctrl.needs_estimator and ctrl.has_linearized_input:
        paths.append(save(disturbance_estimate(result, stem), out / f"{stem}_eso.png"))
    return paths
