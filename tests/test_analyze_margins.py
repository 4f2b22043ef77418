"""``quadeso analyze --controller``: the margins of any controller's loop, printed and written.

The numbers are those of :func:`quadeso.margins.margins` (tested in test_margins.py); here:
the command builds the scenario the options say, prints and writes what it computed, refuses
the options of the other analysis, ends an unstable loop or a failed trim with one line, and
the Nyquist figures draw the disk of each loop's disk margin.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from quadeso.cli import main
from quadeso.experiments import experiment_config
from quadeso.export import json_safe
from quadeso.linearize import linearize
from quadeso.margin_analysis import (
    MARGIN_FIGURES,
    ExclusionDisk,
    disk_boundary,
    format_margins,
    single_channel_loops,
)
from quadeso.margins import frequency_grid, margins
from quadeso.report import build_report
from quadeso.scenario_file import embedded_scenario

CUTS = ["input thrust", "input tau_phi", "input tau_theta", "input tau_psi", "input all",
        "output x", "output y", "output z", "output psi", "output all"]
V_CUTS = ["v x", "v y", "v z"]  # the feedback linearizations' cuts at the linearized input


def cuts(controller: str) -> list[str]:
    """The cuts ``quadeso analyze --controller`` prints for ``controller``."""
    return CUTS + (V_CUTS if controller.startswith("sf") else [])

SAMPLED_PID = ["--controller", "pid", "--execution", "sampled", "--control-rate", "200",
               "--measurement-delay", "1"]


SAMPLED = (("execution", "sampled"), ("control_rate", 200.0), ("measurement_delay", 1))


@functools.cache
def loop(controller: str, settings: tuple = ()) -> tuple:
    """(model, margins) of the hover of ``controller`` with ``settings`` (key, value) pairs."""
    model = linearize(experiment_config("hover", controller, **dict(settings)))
    return model, margins(model)


def same_numbers(got, want, rel=1e-9):
    """``got`` (parsed JSON) equals ``want`` (json_safe data), floats to ``rel``."""
    if isinstance(want, dict):
        assert set(got) == set(want)
        for key in want:
            same_numbers(got[key], want[key], rel)
    elif isinstance(want, list):
        assert len(got) == len(want)
        for a, b in zip(got, want, strict=True):
            same_numbers(a, b, rel)
    elif isinstance(want, float) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=rel, abs=1e-300)
    else:
        assert got == want


def last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def sf_folder(tmp_path_factory):
    """``analyze --controller sf --out DIR --json``: (folder, stdout)."""
    folder = tmp_path_factory.mktemp("margins") / "sf"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["analyze", "--controller", "sf", "--out", str(folder), "--json"]) == 0
    return folder, out.getvalue()


# ------------------------------------------------------------------------------------------
# What the command prints


@pytest.mark.parametrize("args,controller,settings,line", [
    (["--controller", "sf"], "sf", (), "continuous execution"),
    (SAMPLED_PID, "pid", SAMPLED,
     "sampled at 200 Hz (period 5 ms), measurement delay 1 sample (5 ms)"),
])
def test_the_table_and_the_json_are_the_margins_of_the_scenario(args, controller, settings,
                                                                 line, capsys, request):
    if controller == "sf":  # the run of the fixture, which also writes the folder
        printed = request.getfixturevalue("sf_folder")[1]
    else:
        assert main(["analyze", *args, "--json"]) == 0
        printed = capsys.readouterr().out
    lines = printed.strip().splitlines()
    assert line in lines[0] and "closed loop stable" in lines[0]
    head = next(i for i, text in enumerate(lines) if text.startswith("cut "))
    table = lines[head:head + 1 + len(cuts(controller))]
    assert [row.split("  ")[0].strip() for row in table[1:]] == cuts(controller)
    assert len({len(row) for row in table}) == 1  # fixed width, numbers right-aligned
    for name in ("GM [dB]", "GM low", "PM [deg]", "DM [ms]", "alpha", "disk GM",
                 "disk PM [deg]", "Ms", "Mt"):
        assert name in table[0]

    model, rows = loop(controller, settings)
    data = last_json(printed)
    assert data["label"] == model.scenario.label
    assert data["execution"] == model.scenario.execution.value
    assert data["control_period_s"] == model.dt
    assert data["measurement_delay"] == model.delay == dict(settings).get("measurement_delay", 0)
    assert data["stable"] is True
    same_numbers(data["rows"], json_safe([r.as_dict() for r in rows]))
    assert table[1:] == format_margins(rows).splitlines()[1:]


def test_non_finite_margins_are_null_in_the_json(sf_folder):
    _, printed = sf_folder
    text = printed.strip().splitlines()[-1]
    assert "Infinity" not in text and "NaN" not in text
    rows = {r["cut"]: r for r in json.loads(text)["rows"]}
    assert rows["input tau_psi"]["gain_margin"] is None  # inf: no increase destabilizes


# ------------------------------------------------------------------------------------------
# What it writes


def test_out_writes_the_table_the_data_and_the_figures(sf_folder):
    folder, printed = sf_folder
    data = last_json(printed)
    assert "wrote margins.md, margins.json, margins.csv" in printed
    stored = json.loads((folder / "margins.json").read_text())
    assert stored.pop("quadeso_version") and stored.pop("scenario")
    assert stored == data
    table = (folder / "margins.md").read_text()
    assert table.count("\n| input ") == 5 and table.count("\n| output ") == 5
    rows = list(csv.DictReader(line for line in (folder / "margins.csv").read_text()
                               .splitlines() if not line.startswith("#")))
    assert [r["cut"] for r in rows] == cuts("sf")
    assert float(rows[0]["gain_margin"]) == pytest.approx(data["rows"][0]["gain_margin"])
    assert rows[3]["gain_margin"] == "inf"
    assert embedded_scenario(folder / "margins.csv") == experiment_config("hover", "sf")
    if _figures():
        for name in MARGIN_FIGURES:
            assert (folder / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def _figures() -> bool:
    from quadeso.cli.common import figures_installed

    return figures_installed()


def test_without_matplotlib_the_figures_are_skipped_saying_so(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("quadeso.cli.common.figures_installed", lambda: False)
    assert main(["analyze", "--controller", "sf", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "need matplotlib" in captured.err and len(captured.err.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["margins.csv", "margins.json",
                                                         "margins.md"]


# ------------------------------------------------------------------------------------------
# The disk of the Nyquist figures


def excluded(values: np.ndarray, alpha: float) -> np.ndarray:
    """Whether some gain f of the balanced disk of ``alpha`` makes 1 + f L = 0.

    f = (1 + delta/2) / (1 - delta/2) with |delta| < alpha; 1 + f L = 0 at f = -1/L.
    """
    f = -1.0 / values
    delta = 2.0 * (f - 1.0) / (f + 1.0)
    return np.abs(delta) < alpha


@pytest.mark.parametrize("alpha", [0.3, 0.726, 1.5, 2.0, 3.0])
def test_the_disk_is_the_set_of_loops_the_disk_margin_rules_out(alpha):
    disk = ExclusionDisk(alpha)
    low, high = disk.gains
    assert low == pytest.approx((1 - alpha / 2) / (1 + alpha / 2))
    assert high == pytest.approx(1 / low) if low else math.isinf(high)
    if alpha < 2.0:  # the circle through -1/g_lo and -1/g_hi, centred on the real axis
        assert disk.center - disk.radius == pytest.approx(-1.0 / low)
        assert disk.center + disk.radius == pytest.approx(-1.0 / high)
    rng = np.random.default_rng(0)
    values = rng.uniform(-6, 4, 20000) + 1j * rng.uniform(-5, 5, 20000)
    gap = disk.clearance(values)
    clear = np.abs(gap) > 1e-9
    np.testing.assert_array_equal((gap < 0)[clear], excluded(values, alpha)[clear])
    assert disk.clearance(np.array([-1.0 + 0j]))[0] < 0  # the critical point is ruled out
    np.testing.assert_allclose(disk.clearance(disk_boundary(disk)), 0.0, atol=1e-9)


@pytest.mark.parametrize("controller,settings,side", [
    ("sf", (), "input"),
    ("pid", SAMPLED, "output"),
])
def test_the_nyquist_curve_touches_the_disk_of_its_disk_margin(controller, settings, side):
    model, rows = loop(controller, settings)
    rows = {r.cut: r for r in rows}
    for name, single in single_channel_loops(model, side).items():
        alpha = rows[name].disk_margin
        disk = ExclusionDisk(alpha)
        w = frequency_grid(single)
        values = single.frequency_response(w).complex.reshape(-1)
        scale = np.abs(1.0 + values)
        gap = disk.clearance(values)
        assert np.min(gap / scale) >= -1e-9, name  # the curve stays out of the disk
        worst = int(np.argmin(2.0 * np.abs(1.0 + values) / np.abs(1.0 - values)))
        assert abs(gap[worst]) <= 1e-9 * scale[worst], name  # and touches it there
        # between the grid's points it enters the disk by no more than the grid allows
        fine = np.geomspace(w[max(worst - 1, 0)], w[min(worst + 1, len(w) - 1)], 201)
        inner = disk.clearance(single.frequency_response(fine).complex.reshape(-1))
        step = np.max(np.abs(np.diff(values[max(worst - 1, 0):worst + 2])))
        assert np.min(inner) >= -step, name
        # a larger disk is crossed: the disk margin's is the largest the curve avoids
        assert np.min(ExclusionDisk(1.05 * alpha).clearance(values)) < 0, name


def test_the_nyquist_figure_draws_that_disk():
    pytest.importorskip("matplotlib")
    from matplotlib.patches import Circle

    from quadeso.margin_plots import nyquist_figure, plt

    model, rows = loop("sf")
    rows = {r.cut: r for r in rows}
    fig = nyquist_figure(single_channel_loops(model, "input"), rows, "t")
    try:
        for ax in fig.axes[:4]:
            disk = ExclusionDisk(rows[ax.get_title().splitlines()[0]].disk_margin)
            circles = [p for p in ax.patches if isinstance(p, Circle)]
            assert circles
            for c in circles:
                assert c.center == pytest.approx((disk.center, 0.0))
                assert c.radius == pytest.approx(disk.radius)
    finally:
        plt.close(fig)


# ------------------------------------------------------------------------------------------
# Refusals


@pytest.fixture
def scenario_file(tmp_path):
    from quadeso.scenario_file import dump_scenario

    path = tmp_path / "hover.toml"
    path.write_text(dump_scenario(experiment_config("hover", "sf")))
    return path


@pytest.mark.parametrize("args,needle", [
    (["--controller", "sf", "--noise", "0.01"], "--noise: for the one-axis linear analysis"),
    (["--controller", "sf", "--band", "1", "2", "--rate", "50"], "--rate, --band: for the one"),
    (["--execution", "sampled", "--control-rate", "200"],
     "--execution, --control-rate: for the margins of a controller's loop"),
    (["--conditions", "realistic"], "--conditions: for the margins"),
    (["--measurement-delay", "1"], "--measurement-delay: for the margins"),
    (["--feedback", "nominal"], "--feedback nominal"),
    (["--controller", "sf-eso", "--omega-q", "10", "20"], "--omega-q 10 20"),
    (["--controller", "pid", "--omega-q", "20"], "pid has none"),
    (["--scenario", "{file}", "--execution", "sampled"], "sets the scenario; drop it"),
    (["--scenario", "{file}", "--controller", "sf"], "give one of them"),
])
def test_options_of_the_other_analysis_are_refused_in_one_line(args, needle, scenario_file,
                                                               tmp_path, capsys):
    out = tmp_path / "new"
    args = [a.replace("{file}", str(scenario_file)) for a in args]
    assert main(["analyze", *args, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadeso analyze: error: ")
    assert needle in lines[0], lines[0]
    assert captured.out == "" and not out.exists()


def test_a_scenario_file_is_analysed_as_its_controller(scenario_file, capsys):
    assert main(["analyze", "--scenario", str(scenario_file), "--json"]) == 0
    data = last_json(capsys.readouterr().out)
    assert data["label"] == "SF" and len(data["rows"]) == len(cuts("sf"))


def test_an_unstable_loop_ends_with_one_line_and_exit_2(tmp_path):
    # 10 samples of 10 ms: beyond the attitude loops' delay margin (about 0.1 s)
    out = tmp_path / "new"
    p = subprocess.run([sys.executable, "-m", "quadeso", "analyze", "--controller", "sf",
                        "--execution", "sampled", "--control-rate", "100",
                        "--measurement-delay", "10", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    lines = [line for line in p.stderr.splitlines() if not line.startswith("quadeso: compil")]
    assert len(lines) == 1 and "Traceback" not in p.stderr
    assert "unstable at hover" in lines[0] and "no margins" in lines[0]
    assert p.stdout == "" and not out.exists()


def test_a_trim_that_fails_ends_with_one_line(tmp_path, capsys):
    from quadeso.scenario import InitialCondition
    from quadeso.scenario_file import dump_scenario

    path = tmp_path / "singular.toml"
    path.write_text(dump_scenario(experiment_config(
        "hover", "sf", initial=InitialCondition(thrust=0.0))))
    assert main(["analyze", "--scenario", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no trim to linearize at" in err[0]


# ------------------------------------------------------------------------------------------
# The report


def test_the_report_shows_a_margins_section(sf_folder, tmp_path):
    folder, _ = sf_folder
    page = build_report([folder])
    start = page.index('<section class="margins"><h3>Margins</h3>')
    section = page[start:page.index("</section>", start)]
    assert "<th>disk GM</th>" in section and "<td>input thrust</td>" in section
    assert "settings and version in margins.json" in section
    if _figures():
        for name in MARGIN_FIGURES:
            assert f'alt="{name}"' in section
            assert page.count(f'alt="{name}"') == 1
    # without the table, the section shows it from the JSON
    copy = tmp_path / "json_only"
    copy.mkdir()
    shutil.copy(folder / "margins.json", copy / "margins.json")
    page = build_report([copy])
    assert "<h3>Margins</h3>" in page and "<td>output all</td>" in page
