"""Figures made from simulation results (never from inside a simulation)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

try:
    import matplotlib
except ImportError:  # figures are an optional part of quadeso
    raise ImportError("quadeso's figures need matplotlib: pip install 'quadeso[figures]'") from None

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from quadeso.experiments import Experiment
from quadeso.result import SimulationResult
from quadeso.states import AXES, AXIS_UNITS, RELATIVE_DEGREE

KNOWN_COLORS = {"SF": "tab:red", "SF-ESO": "tab:blue", "PID": "tab:green"}
"""Fixed colours of the registered controllers, so figures compare at a glance."""
CYCLE = ("tab:purple", "tab:brown", "tab:olive", "tab:cyan", "tab:pink", "tab:gray")

LINE_ZORDER = 2.0
"""Controller lines are drawn at this zorder (plus a small step per controller) ..."""
REF_ZORDER = 10.0
"""... and the reference above every one of them, so it stays visible where they track it."""
COINCIDE_DASHES = (0, (5, 4))
"""Dash pattern of a controller whose series equals an earlier one's (the earlier shows
through the gaps)."""
ZOOM_SECONDS = 5.0
"""Length of the zoom on the first seconds of the hover (Fig. 2's right column) [s]."""


def style(label: str, index: int) -> dict:
    """Line style of the controller ``label``, the ``index``-th in its figure."""
    return {"color": KNOWN_COLORS.get(label, CYCLE[index % len(CYCLE)]), "lw": 1.2,
            "zorder": LINE_ZORDER + 0.01 * index}


REF_STYLE = {"color": "k", "ls": "--", "lw": 0.9, "zorder": REF_ZORDER}
AXIS_LABEL = {"x": "x", "y": "y", "z": "z", "psi": r"$\psi$"}
DISTURBANCE_UNITS = tuple(f"{u}/s$^{r}$" for u, r in zip(AXIS_UNITS, RELATIVE_DEGREE,
                                                         strict=True))
"""Unit of the lumped disturbance d_j = y_j^(r_j) - v_j: m/s^4 for x, y, z, rad/s^2 for psi."""
EXPERIMENT_TITLES = {Experiment.HOVER: "Hover", Experiment.CIRCLE: "Circle tracking"}


def _finite(a: np.ndarray) -> np.ndarray:
    """``a`` with inf replaced by NaN, which matplotlib leaves out of lines and limits."""
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, np.nan)


def series_equal(a: SimulationResult, b: SimulationResult, j: int) -> bool:
    """True when output ``j`` of ``a`` and ``b`` is the same series on the same time grid.

    Equal means within 1e-9 of the series' magnitude (bit-identical in practice, e.g. the
    yaw loop of SF and SF-ESO, which has no ESO).
    """
    if a.t.shape != b.t.shape or not np.array_equal(a.t, b.t):
        return False
    ya, yb = a.outputs[:, j], b.outputs[:, j]
    if not (np.all(np.isfinite(ya)) and np.all(np.isfinite(yb))):
        return False
    scale = max(1.0, float(np.max(np.abs(ya), initial=0.0)))
    return bool(np.max(np.abs(ya - yb), initial=0.0) <= 1e-9 * scale)


def coinciding(results: Mapping[str, SimulationResult], j: int) -> list[tuple[str, str]]:
    """Pairs (earlier, later) of controllers whose output ``j`` coincide, in drawing order.

    Each later controller is paired with the first earlier one it equals.
    """
    items = list(results.items())
    pairs = []
    for k, (label, r) in enumerate(items):
        for earlier, e in items[:k]:
            if series_equal(e, r, j):
                pairs.append((earlier, label))
                break
    return pairs


def _has_eso(result: SimulationResult, j: int) -> bool:
    est = result.scenario.estimator
    return est is not None and est.axis(j)[0] > 0


def coincidence_note(results: Mapping[str, SimulationResult], j: int) -> str | None:
    """'SF and SF-ESO coincide (no psi ESO)' for the panel of output ``j``, or None.

    The reason is added when none of the coinciding controllers has an ESO on that axis.
    """
    pairs = coinciding(results, j)
    if not pairs:
        return None
    notes = []
    for a, b in pairs:
        note = f"{a} and {b} coincide"
        if not (_has_eso(results[a], j) or _has_eso(results[b], j)):
            note += f" (no {AXIS_LABEL[AXES[j]]} ESO)"
        notes.append(note)
    return "; ".join(notes)


def _reference_source(results: Mapping[str, SimulationResult]) -> SimulationResult:
    """The run with the most samples: its reference covers every other run's time span."""
    return max(results.values(), key=lambda r: len(r.t))


def _mark_empty(ax: plt.Axes, lines: list) -> None:
    """Say so in a panel none of whose series has a finite value."""
    if not any(np.isfinite(np.asarray(ln.get_ydata(), dtype=float)).any() for ln in lines):
        ax.text(0.5, 0.5, "no finite values", transform=ax.transAxes, ha="center",
                va="center", color="0.4")


def time_response(results: Mapping[str, SimulationResult], title: str,
                  zoom: float | None = None) -> plt.Figure:
    """Fig. 2 style: x, y, z, psi against time for the reference and each controller.

    The reference (thin black dashes) is drawn above the controllers.  A controller whose
    series equals an earlier one's is drawn dashed over it and the panel says so.  With
    ``zoom`` [s], a right-hand column repeats the panels for t <= zoom (left out when the runs
    are no longer than twice that, where the full view already shows it).
    """
    ref_run = _reference_source(results)
    t_end = float(ref_run.t[-1]) if len(ref_run.t) else 0.0
    zoom = zoom if zoom is not None and t_end > 2 * zoom else None
    ncols = 2 if zoom else 1
    fig, axes = plt.subplots(4, ncols, figsize=(12.5 if zoom else 8.5, 9.5), sharex="col",
                             squeeze=False, layout="constrained",
                             gridspec_kw={"width_ratios": (2.2, 1)} if zoom else None)
    for j, name in enumerate(AXES):
        dashed = {b for _, b in coinciding(results, j)}
        for c in range(ncols):
            ax = axes[j, c]

            def window(r: SimulationResult, c: int = c) -> slice | np.ndarray:
                return slice(None) if c == 0 else r.t <= zoom

            w = window(ref_run)
            lines = [ax.plot(ref_run.t[w], _finite(ref_run.reference[w, j]), label="reference",
                             **REF_STYLE)[0]]
            for i, (label, r) in enumerate(results.items()):
                w = window(r)
                st = style(label, i)
                if label in dashed:
                    st["ls"] = COINCIDE_DASHES
                lines += ax.plot(r.t[w], _finite(r.outputs[w, j]), label=label, **st)
            _mark_empty(ax, lines)
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(f"{AXIS_LABEL[name]} [{AXIS_UNITS[j]}]")
        note = coincidence_note(results, j)
        if note:
            axes[j, 0].set_title(note, loc="right", fontsize=9, color="0.25")
    for c in range(ncols):
        axes[-1, c].set_xlabel("t [s]")
    if zoom:
        axes[0, 1].set_title(f"zoom: first {zoom:g} s", fontsize=10)
        for ax in axes[:, 1]:
            ax.set_xlim(0.0, zoom)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=9,
               frameon=False)
    fig.suptitle(title)
    return fig


def circle_3d(results: Mapping[str, SimulationResult], title: str) -> plt.Figure:
    """Fig. 3 style: the 3D path of each controller against the reference circle.

    The reference is drawn above the controllers (depth sorting is off so zorder holds).  x
    and y share one scale; the z axis is stretched to a fixed share of the box so the climb
    to the circle stays visible, and a note under the plot gives the stretch.
    """
    fig = plt.figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ref_run = _reference_source(results)
    ref = _finite(ref_run.reference)
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], label="reference", **REF_STYLE)
    for i, (label, r) in enumerate(results.items()):
        out = _finite(r.outputs)
        ax.plot(out[:, 0], out[:, 1], out[:, 2], label=label, **style(label, i))
    pts = np.vstack([ref[:, :3], *(_finite(r.outputs)[:, :3] for r in results.values())])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    z_share = 0.75
    if len(pts):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        half = 0.55 * max(hi[0] - lo[0], hi[1] - lo[1], 1e-6)
        mid = 0.5 * (lo + hi)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        zlo, zhi = min(lo[2], 0.0), max(hi[2], 0.0)
        zpad = 0.05 * max(zhi - zlo, 1e-6)
        ax.set_zlim(zlo - zpad, zhi + zpad)
        ax.set_box_aspect((1.0, 1.0, z_share), zoom=1.1)
        stretch = z_share * 2 * half / (zhi - zlo + 2 * zpad)
        if abs(stretch - 1.0) > 0.05:
            ax.set_title(f"z axis stretched {stretch:.2g}x relative to x and y", fontsize=9,
                         color="0.3")
    ax.view_init(elev=20, azim=-60)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    fig.legend(loc="outside lower center", ncols=len(results) + 1, fontsize=9, frameon=False)
    fig.suptitle(title)
    return fig


def disturbance_estimate(result: SimulationResult, title: str,
                         skip_peaking: float = 1.0) -> plt.Figure:
    """The estimator's d_hat (ESO or LDO) against the true lumped disturbance d for x, y, z.

    The vertical range is set from t >= ``skip_peaking`` s so that the observer's initial
    peaking (its largest |d_hat|, with unit, is noted above each panel) does not flatten the
    rest of the curve.  The legend sits above the panels, clear of the data.
    """
    fig, axes = plt.subplots(3, 1, figsize=(8.5, 7.5), sharex=True, layout="constrained")
    t = result.t
    late = t >= skip_peaking
    est = result.scenario.estimator
    observer = "ESO" if est is None else est.LABEL
    for j, ax in enumerate(axes):
        d, dh = _finite(result.d_true[:, j]), _finite(result.d_hat[:, j])
        unit = DISTURBANCE_UNITS[j]
        lines = ax.plot(t, d, label="true d", color="k", lw=1.4)
        lines += ax.plot(t, dh, label=rf"{observer} $\hat d$", color="tab:orange", lw=1.0,
                         ls="--")
        _mark_empty(ax, lines)
        both = np.concatenate([d[late], dh[late]])
        both = both[np.isfinite(both)]
        hi_abs = np.inf
        if both.size:
            lo, hi = both.min(), both.max()
            pad = 0.1 * (hi - lo + 1e-12)
            ax.set_ylim(lo - pad, hi + pad)
            hi_abs = max(abs(lo - pad), abs(hi + pad))
        early = dh[~late]
        early = early[np.isfinite(early)]
        if early.size and late.any():
            peak = float(np.max(np.abs(early)))
            clipped = " (off scale)" if peak > hi_abs else ""
            ax.set_title(rf"initial peaking: max |$\hat d_{AXES[j]}$| = {peak:.3g} {unit} "
                         rf"for t < {skip_peaking:g} s{clipped}", loc="right", fontsize=8,
                         color="0.25")
        ax.set_ylabel(f"$d_{AXES[j]}$ [{unit}]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=9,
               frameon=False)
    fig.suptitle(title)
    return fig


MEASUREMENT_WINDOW_S = 0.1
"""Length of the window in which :func:`flight_conditions` shows measured against true position."""


def _conditions_panels(result: SimulationResult) -> list[str]:
    sc = result.scenario
    panels = ["rotors"] if sc.rotors is not None else []
    panels += ["wind", "drag"] if sc.wind is not None else []
    return panels + (["measured"] if sc.sensors is not None else [])


def flight_conditions(result: SimulationResult, title: str,
                      window_start: float | None = None) -> plt.Figure | None:
    """What the realistic blocks did in one run; None when the run had none of them.

    Panels, each when its block is present: rotor speeds against their limits (and the time
    each rotor spent saturated), the wind at the craft, the drag force it gives, and the
    measured against the true x position over :data:`MEASUREMENT_WINDOW_S` from
    ``window_start`` [s] (default: where the craft moves fastest in x, so the sample-and-hold
    and the noise are both visible).
    """
    panels = _conditions_panels(result)
    if not panels:
        return None
    sc, s, t = result.scenario, result.signals, result.t
    fig, axes = plt.subplots(len(panels), 1, figsize=(8.5, 2.3 * len(panels) + 1.0),
                             layout="constrained", squeeze=False)
    for ax, panel in zip(axes[:, 0], panels, strict=True):
        if panel == "rotors":
            for i in range(1, 5):
                sat = float(s[f"actuation.sat_{i}"][-1])
                ax.plot(t, s[f"actuation.omega_{i}"], lw=0.8,
                        label=f"rotor {i} (saturated {sat:.2f} s)")
            for bound, name in ((sc.rotors.speed_min, "min"), (sc.rotors.speed_max, "max")):
                ax.axhline(bound, color="k", ls="--", lw=0.9)
                ax.annotate(f"{name} {bound:g} rad/s", (t[0], bound), fontsize=8,
                            ha="left", va="bottom", color="0.25")
            ax.set_ylim(0.0, 1.35 * sc.rotors.speed_max)  # room for the legend above the limit
            ax.set_ylabel("rotor speed [rad/s]")
            ax.set_title("rotor speeds against their limits", loc="left", fontsize=9)
        elif panel == "wind":
            for a in "xyz":
                ax.plot(t, s[f"disturbance.wind_{a}"], lw=0.8, label=f"wind {a}")
            ax.set_ylabel("wind [m/s]")
            ax.set_title("wind velocity at the craft (steady + turbulence), earth frame",
                         loc="left", fontsize=9)
        elif panel == "drag":
            for a in "xyz":
                ax.plot(t, s[f"disturbance.force_{a}"], lw=0.8, label=f"force {a}")
            ax.set_ylabel("drag force [N]")
            ax.set_title("aerodynamic drag on the air-relative velocity, earth frame",
                         loc="left", fontsize=9)
        else:
            true, meas = s["plant.x"], s["sensing.y_x"]
            if window_start is None:
                speed = np.abs(np.gradient(true, t)) if len(t) > 1 else np.zeros(1)
                window_start = max(0.0, float(t[int(np.argmax(speed))]) - 0.5
                                   * MEASUREMENT_WINDOW_S)
            keep = (t >= window_start) & (t <= window_start + MEASUREMENT_WINDOW_S)
            ax.plot(t[keep], true[keep], color="k", lw=1.2, label="true x")
            ax.step(t[keep], meas[keep], where="post", color="tab:orange", lw=1.0,
                    label="measured x (held between samples)")
            err = (meas - true)[:-1]
            ax.set_ylabel("x [m]")
            ax.set_title(f"measured and true position, t = {window_start:.2f}-"
                         f"{window_start + MEASUREMENT_WINDOW_S:.2f} s (measured - true over "
                         f"the run: std {1e3 * float(np.std(err)):.2f} mm, incl. the hold)",
                         loc="left", fontsize=9)
            ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right", ncols=2, framealpha=0.85)
    if panels[-1] != "measured":
        axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title)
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

    Fig. 2 has a right-hand column zooming on the first :data:`ZOOM_SECONDS` of the hover,
    where the controllers differ most (in the same file, so the file names stay those of
    :data:`EXPERIMENT_FIGURES`).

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
        paths.append(save(time_response(hover, "Fig. 2: hover, time response",
                                        zoom=ZOOM_SECONDS), out / "fig2_hover.png"))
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
            r, f"Hover, {r.label}: lumped disturbance and its {r.scenario.estimator.LABEL} "
               f"estimate"),
            out / "eso_disturbance_hover.png"))
    return paths


def experiment_of_stem(stem: str) -> Experiment | None:
    """The experiment a ``simulate --out`` stem ("{experiment}_{controller}") names, or None."""
    try:
        return Experiment(stem.split("_", 1)[0])
    except ValueError:
        return None


def run_title(result: SimulationResult, what: str,
              experiment: Experiment | str | None = None) -> str:
    """'Hover, SF-ESO: time response', with how and when the run stopped if it failed."""
    head = result.label
    if experiment is not None:
        try:
            name = EXPERIMENT_TITLES[Experiment(experiment)]
        except ValueError:
            name = str(experiment)
        head = f"{name}, {head}"
    title = f"{head}: {what}"
    if not result.ok:
        title += f"\n{result.status.value}: stopped at t = {result.t_stop:.6g} s"
    return title


def single_run_figures(result: SimulationResult, out: Path, stem: str,
                       experiment: Experiment | str | None = None) -> list[Path]:
    """Time response (and the disturbance estimate if an ESO ran) of one run.

    A run that stopped early is drawn up to where it stopped, which shows how it failed, and
    its status is in the titles; a run with fewer than :data:`MIN_PLOT_SAMPLES` recorded
    samples gives no figure.  ``experiment`` names the titles' experiment; by default it is
    read from ``stem`` ("hover_sf-eso" is the hover).

    Returns
    -------
    list of Path
        The figures written: ``{stem}_time.png``, with an ESO ``{stem}_eso.png``, and with
        rotors, sensors or wind ``{stem}_conditions.png`` (:func:`flight_conditions`).
    """
    if len(result.t) < MIN_PLOT_SAMPLES:
        return []
    out = Path(out)
    if experiment is None:
        experiment = experiment_of_stem(stem)
    paths = [save(time_response({result.label: result},
                                run_title(result, "time response", experiment)),
                  out / f"{stem}_time.png")]
    ctrl = result.scenario.controller
    if ctrl.needs_estimator and ctrl.has_linearized_input:
        paths.append(save(disturbance_estimate(
            result, run_title(result, f"lumped disturbance and its "
                                      f"{result.scenario.estimator.LABEL} estimate",
                              experiment)),
            out / f"{stem}_eso.png"))
    fig = flight_conditions(result, run_title(result, "rotors, wind and sensors", experiment))
    if fig is not None:
        paths.append(save(fig, out / f"{stem}_conditions.png"))
    return paths


def bode_magnitudes(designs: Sequence, title: str,
                    omega: np.ndarray | None = None) -> plt.Figure:
    """Bode magnitudes of one translational axis for each design.

    Force disturbance (per unit mass) to the error; position noise to the error and to the
    linearized input v (what the actuators must follow).  ``designs``:
    :class:`quadeso.linear.AxisDesign` records, one curve each.
    """
    from quadeso.linear import gain_at

    w = np.geomspace(0.01, 1000.0, 600) if omega is None else np.asarray(omega, dtype=float)
    fig, axes = plt.subplots(1, 3, figsize=(15.0, 4.8), layout="constrained")
    panels = (("a", "e", r"$|E / (F/m)|$ [s$^2$]", "force disturbance -> tracking error"),
              ("n", "e", r"$|E / N|$", "position noise -> tracking error"),
              ("n", "v", r"$|V / N|$ [s$^{-4}$]", "position noise -> linearized input v"))
    for ax, (inp, out, ylabel, what) in zip(axes, panels, strict=True):
        shades = plt.cm.viridis(np.linspace(0.0, 0.85, max(len(designs), 2)))
        for i, design in enumerate(designs):
            if inp == "n" and design.omega is None:
                continue  # SF on the true states does not see the measurement
            color = KNOWN_COLORS["SF"] if design.omega is None else shades[i]
            ax.loglog(w, gain_at(design, inp, out, w), label=design.label, color=color,
                      lw=1.3)
        ax.set_xlabel(r"$\omega$ [rad/s]")
        ax.set_ylabel(ylabel)
        ax.set_title(what, fontsize=10)
        ax.grid(alpha=0.3, which="both")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4),
               fontsize=9, frameon=False)
    fig.suptitle(title)
    return fig


def tradeoff_figure(rows: Sequence, authority: float, title: str,
                    chosen: float | None = None) -> plt.Figure:
    """Predicted RMS errors and noise-driven v against the ESO bandwidth.

    ``rows``: the rows of :func:`quadeso.linear.tradeoff`; ``chosen``: the suggested bandwidth.
    """
    omega = np.array([r.omega for r in rows])
    fig, axes = plt.subplots(2, 1, figsize=(8.5, 7.0), sharex=True, layout="constrained")
    ax = axes[0]
    ax.loglog(omega, [r.disturbance_rms for r in rows], label="from the disturbance")
    ax.loglog(omega, [r.noise_rms for r in rows], label="from the position noise")
    ax.loglog(omega, [r.total_rms for r in rows], color="k", lw=1.6, label="total")
    ax.set_ylabel("predicted RMS error [m]")
    ax.legend(fontsize=9)
    ax = axes[1]
    from quadeso.linear import AUTHORITY_SIGMAS

    ax.loglog(omega, [AUTHORITY_SIGMAS * r.noise_v_rms for r in rows], color="tab:red",
              label=f"{AUTHORITY_SIGMAS:g} x RMS of v from the noise")
    ax.axhline(authority, color="k", ls="--", lw=0.9,
               label=f"actuator authority {authority:.0f} m/s$^4$")
    ax.set_ylabel(r"v [m/s$^4$]")
    ax.set_xlabel(r"ESO bandwidth $\omega_q$ [rad/s]")
    ax.legend(fontsize=9)
    for a in axes:
        a.grid(alpha=0.3, which="both")
        if chosen is not None:
            a.axvline(chosen, color="tab:green", lw=1.0)
    if chosen is not None:
        axes[0].annotate(f"suggested {chosen:g} rad/s", (chosen, axes[0].get_ylim()[1]),
                         fontsize=8, color="tab:green", ha="left", va="top")
    fig.suptitle(title)
    return fig
