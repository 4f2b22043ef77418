"""Figures: which files are written, and what they show (reference on top, notes, legends)."""

from dataclasses import replace

import numpy as np
import pytest
from matplotlib.transforms import Bbox

from quadeso import plots  # selects matplotlib's Agg backend
from quadeso.experiments import Experiment, experiment_config
from quadeso.simulate import simulate
from quadeso.status import Status

HOVER, CIRCLE = Experiment.HOVER, Experiment.CIRCLE
PSI = 3


@pytest.fixture(scope="module")
def runs():
    """SF and SF-ESO on both experiments for 2 s, keyed as in a Reproduction."""
    return {(e, c): simulate(experiment_config(e, c, duration=2.0))
            for e in (HOVER, CIRCLE) for c in ("sf", "sf-eso")}


@pytest.fixture(scope="module")
def hover_long():
    """SF and SF-ESO on the hover for 11 s: long enough for Fig. 2's zoom column."""
    return {r.label: r for r in (simulate(experiment_config(HOVER, c, duration=11.0))
                                 for c in ("sf", "sf-eso"))}


def by_label(runs, experiment):
    return {r.label: r for (e, _), r in runs.items() if e is experiment}


def truncated(result, keep, status=Status.DIVERGED):
    """``result`` as if it had stopped after ``keep`` samples with ``status``."""
    signals = replace(result.signals, data=result.signals.data[:keep].copy())
    t_stop = float(result.t[keep - 1]) if keep else 0.0
    return replace(result, status=status, t_stop=t_stop, t=result.t[:keep], signals=signals,
                   message=f"stopped at t = {t_stop} s")


@pytest.fixture
def captured(monkeypatch):
    """Suptitles of the figures :func:`plots.save` writes, by file name."""
    titles = {}
    save = plots.save

    def spy(fig, path):
        titles[path.name] = fig.get_suptitle()
        return save(fig, path)

    monkeypatch.setattr(plots, "save", spy)
    return titles


def lines_of(ax):
    ref = [ln for ln in ax.get_lines() if ln.get_label() == "reference"]
    others = [ln for ln in ax.get_lines() if ln.get_label() != "reference"]
    return ref, others


def overlaps(a, b):
    """True when two display-space bounding boxes share an area (touching is not)."""
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


# --- which files ------------------------------------------------------------------------


def test_experiment_figures_writes_exactly_the_known_files(runs, tmp_path):
    paths = plots.experiment_figures(runs, tmp_path)
    assert [p.name for p in paths] == list(plots.EXPERIMENT_FIGURES)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(plots.EXPERIMENT_FIGURES)
    assert all(p.stat().st_size > 1000 for p in paths)


def test_experiment_figures_without_an_eso_or_a_circle_run(runs, tmp_path):
    only_sf = {k: r for k, r in runs.items() if k[1] == "sf"}
    names = [p.name for p in plots.experiment_figures(only_sf, tmp_path / "sf")]
    assert names == ["fig2_hover.png", "circle_time.png", "fig3_circle.png"]
    hover = {k: r for k, r in runs.items() if k[0] is HOVER}
    names = [p.name for p in plots.experiment_figures(hover, tmp_path / "hover")]
    assert names == ["fig2_hover.png", "eso_disturbance_hover.png"]
    assert set(names) <= set(plots.EXPERIMENT_FIGURES)


def test_experiment_figures_leave_out_failed_runs(runs, tmp_path):
    failed = {k: truncated(r, 20) for k, r in runs.items()}
    assert plots.experiment_figures(failed, tmp_path) == []
    assert list(tmp_path.iterdir()) == []


# --- reference on top, coinciding controllers -------------------------------------------


def test_reference_is_drawn_above_the_controllers(runs):
    fig = plots.time_response(by_label(runs, HOVER), "t")
    try:
        for ax in fig.axes:
            ref, others = lines_of(ax)
            assert len(ref) == 1 and len(others) == 2
            assert ref[0].get_zorder() > max(ln.get_zorder() for ln in others)
            assert ref[0].get_linestyle() == "--" and ref[0].get_color() == "k"
    finally:
        plots.plt.close(fig)
    fig = plots.circle_3d(by_label(runs, CIRCLE), "c")
    try:
        (ax,) = fig.axes
        assert ax.computed_zorder is False  # else mplot3d re-sorts the lines by depth
        ref, others = lines_of(ax)
        assert ref[0].get_zorder() > max(ln.get_zorder() for ln in others)
        assert ax.get_xlabel() == "x [m]" and ax.get_zlabel() == "z [m]"
        lo, hi = ax.get_zlim()
        assert lo <= 0.0 and hi >= 2.0  # the climb from the ground to the circle's height
        aspect = ax.get_box_aspect()
        assert aspect[2] / aspect[0] >= 0.5  # z is not squashed into a sliver
    finally:
        plots.plt.close(fig)


def test_sf_and_sf_eso_psi_coincide_and_the_panel_says_why(runs):
    hover = by_label(runs, HOVER)
    assert np.array_equal(hover["SF"].outputs[:, PSI], hover["SF-ESO"].outputs[:, PSI])
    assert plots.coinciding(hover, PSI) == [("SF", "SF-ESO")]
    assert all(plots.coinciding(hover, j) == [] for j in range(3))
    fig = plots.time_response(hover, "t")
    try:
        notes = [ax.get_title(loc="right") for ax in fig.axes]
        assert notes[:3] == ["", "", ""]
        assert notes[PSI] == r"SF and SF-ESO coincide (no $\psi$ ESO)"
        _, (sf, eso) = lines_of(fig.axes[PSI])
        assert sf.get_linestyle() == "-" and eso.get_linestyle() == "--"
        assert all(ln.get_linestyle() == "-" for ax in fig.axes[:PSI]
                   for ln in lines_of(ax)[1])
    finally:
        plots.plt.close(fig)


def test_coincidence_is_read_from_the_data(runs):
    hover = by_label(runs, HOVER)
    eso = hover["SF-ESO"]
    # The same run under two names: every panel coincides; x, y, z have an ESO, psi none.
    twin = {"A": eso, "B": eso}
    assert [plots.coincidence_note(twin, j) for j in range(4)] == [
        "A and B coincide"] * 3 + [r"A and B coincide (no $\psi$ ESO)"]
    # A yaw series changed by 1e-6 rad no longer coincides: no note.
    data = eso.signals.data.copy()
    data[:, eso.signals.names.index("plant.psi")] += 1e-6
    nudged = replace(eso, signals=replace(eso.signals, data=data))
    assert plots.coincidence_note({"SF": hover["SF"], "SF-ESO": nudged}, PSI) is None
    # Different time grids never coincide.
    assert plots.coincidence_note({"SF": hover["SF"], "X": truncated(eso, 100)}, PSI) is None


def test_hover_figure_zooms_on_the_first_seconds(hover_long):
    fig = plots.time_response(hover_long, "t", zoom=plots.ZOOM_SECONDS)
    try:
        assert len(fig.axes) == 8
        zoom_axes = fig.axes[1::2]
        for ax in zoom_axes:
            assert ax.get_xlim() == (0.0, plots.ZOOM_SECONDS)
            for ln in ax.get_lines():
                assert np.max(ln.get_xdata()) <= plots.ZOOM_SECONDS
        full = fig.axes[0::2]
        assert all(np.max(ln.get_xdata()) == pytest.approx(11.0) for ln in full[0].get_lines())
        assert fig.axes[2 * PSI].get_title(loc="right").startswith("SF and SF-ESO coincide")
    finally:
        plots.plt.close(fig)
    # Runs no longer than twice the window get no zoom column.
    short = {k: truncated(r, 1001, Status.OK) for k, r in hover_long.items()}
    fig = plots.time_response(short, "t", zoom=plots.ZOOM_SECONDS)
    try:
        assert len(fig.axes) == 4
    finally:
        plots.plt.close(fig)


# --- legends and notes --------------------------------------------------------------------


def test_disturbance_legend_covers_no_data_and_the_peak_has_a_unit(runs):
    result = runs[HOVER, "sf-eso"]
    fig = plots.disturbance_estimate(result, "d")
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
        assert len(legends) == 1
        box = legends[0].get_window_extent(renderer)
        for ax in fig.axes:
            # the last 10 % of the time axis, over the panel's full height, in pixels
            x0, x1 = ax.get_xlim()
            y0, y1 = ax.get_ylim()
            corner = ax.transData.transform([(x1 - 0.1 * (x1 - x0), y0), (x1, y1)])
            tail = Bbox(corner)
            assert not overlaps(box, tail)
            assert not overlaps(box, ax.get_window_extent(renderer))
        notes = [ax.get_title(loc="right") for ax in fig.axes]
        assert all("m/s$^4$" in n and "initial peaking" in n for n in notes)
        assert all(ax.get_ylabel().endswith("[m/s$^4$]") for ax in fig.axes)
    finally:
        plots.plt.close(fig)


def test_time_response_legend_is_outside_the_panels(runs):
    fig = plots.time_response(by_label(runs, CIRCLE), "t")
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        assert [ax.get_legend() for ax in fig.axes] == [None] * 4
        (legend,) = fig.legends
        box = legend.get_window_extent(renderer)
        assert not any(overlaps(box, ax.get_window_extent(renderer)) for ax in fig.axes)
        assert all(ax.get_ylabel().endswith(("[m]", "[rad]")) for ax in fig.axes)
        assert fig.axes[-1].get_xlabel() == "t [s]"
    finally:
        plots.plt.close(fig)


# --- single runs (quadeso simulate --out) -------------------------------------------------


def test_single_run_titles_name_the_experiment_and_controller(runs, tmp_path, captured):
    paths = plots.single_run_figures(runs[HOVER, "sf-eso"], tmp_path, "hover_sf-eso")
    assert [p.name for p in paths] == ["hover_sf-eso_time.png", "hover_sf-eso_eso.png"]
    assert captured["hover_sf-eso_time.png"] == "Hover, SF-ESO: time response"
    assert captured["hover_sf-eso_eso.png"].startswith("Hover, SF-ESO: lumped disturbance")
    assert not any("hover_sf-eso" in t for t in captured.values())
    plots.single_run_figures(runs[CIRCLE, "sf"], tmp_path, "circle_sf")
    assert captured["circle_sf_time.png"] == "Circle tracking, SF: time response"
    assert "circle_sf_eso.png" not in captured  # SF has no ESO


def test_a_failed_run_is_drawn_up_to_where_it_stopped(runs, tmp_path, captured):
    failed = truncated(runs[HOVER, "sf-eso"], 121)  # stopped at t = 0.6 s
    paths = plots.single_run_figures(failed, tmp_path, "hover_sf-eso")
    assert [p.name for p in paths] == ["hover_sf-eso_time.png", "hover_sf-eso_eso.png"]
    for title in captured.values():
        assert title.startswith("Hover, SF-ESO: ")
        assert "diverged: stopped at t = 0.6 s" in title
    fig = plots.time_response({failed.label: failed}, "t")
    try:
        for ax in fig.axes:
            _, (line,) = lines_of(ax)
            assert np.max(line.get_xdata()) == pytest.approx(0.6)
            assert np.isfinite(line.get_ydata()).all()
    finally:
        plots.plt.close(fig)


def test_a_run_that_became_non_finite_still_gives_its_figures(runs, tmp_path):
    failed = truncated(runs[HOVER, "sf-eso"], 301, Status.NONFINITE)  # t_stop = 1.5 s
    failed.signals.data[-1, :] = np.inf
    paths = plots.single_run_figures(failed, tmp_path, "hover_sf-eso")
    assert [p.name for p in paths] == ["hover_sf-eso_time.png", "hover_sf-eso_eso.png"]
    fig = plots.disturbance_estimate(failed, "d")
    try:
        for ax in fig.axes:
            assert np.all(np.isfinite(ax.get_ylim()))
    finally:
        plots.plt.close(fig)


@pytest.mark.parametrize("keep", [0, 1])
def test_a_failed_run_below_two_samples_writes_nothing(runs, tmp_path, keep):
    failed = truncated(runs[HOVER, "sf-eso"], keep)
    assert plots.single_run_figures(failed, tmp_path / "out", "hover_sf-eso") == []
    assert not (tmp_path / "out").exists()
