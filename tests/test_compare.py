"""The controller comparison: its rows are the single runs' metrics, its ranking is ordered,
failures rank last, and a scenario file keeps its conditions while the controller changes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quadeso.cli import main
from quadeso.compare import (
    cases_of,
    flat_rows,
    format_ranking,
    plan,
    ranking,
    run_comparison,
    score,
)
from quadeso.experiments import experiment_config
from quadeso.simulate import simulate

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def hover_rows():
    kept = {}
    rows = run_comparison(plan(["sf", "sf-eso"], cases_of(["hover"])),
                          keep=lambda case, c, r: kept.setdefault(c, r))
    return rows, kept


def test_rows_are_the_single_runs_metrics(hover_rows):
    rows, kept = hover_rows
    assert [r["controller"] for r in rows] == ["sf", "sf-eso"]
    for row in rows:
        single = simulate(experiment_config("hover", row["controller"]))
        assert row["status"] == "ok"
        for name, per_axis in single.metrics.as_dict().items():
            if name in single.metrics.SCALARS:
                assert row["metrics"][name] == pytest.approx(per_axis, rel=1e-12)
                continue
            for axis, value in per_axis.items():
                assert row["metrics"][name][axis] == pytest.approx(value, rel=1e-12)
        assert row["max_tilt_deg"] == pytest.approx(np.degrees(single.metrics.max_tilt))
        assert row["thrust_rms"] == single.metrics.thrust_rms
        r = kept[row["controller"]]
        thrust = r.signals["actuation.thrust"] - r.scenario.plant.mass * r.scenario.plant.gravity
        assert row["thrust_effort"] == pytest.approx(np.trapezoid(thrust**2, r.t), rel=1e-12)
        assert row["saturated_s"] is None  # no rotors


def test_ranking_orders_by_the_sum_over_xyz_and_puts_failures_last(hover_rows):
    rows, _ = hover_rows
    ranked = ranking(rows, "hover", "iae")
    assert [row["label"] for _, row in ranked] == ["SF-ESO", "SF"]  # Table I: ESO helps
    assert score(ranked[0][1], "iae") == pytest.approx(
        sum(ranked[0][1]["metrics"]["iae"][a] for a in "xyz"))
    failed = {**rows[0], "controller": "x", "label": "X", "status": "flipped", "t_stop": 1.5}
    ranked = ranking([*rows, failed], "hover", "iae")
    assert ranked[-1][1]["label"] == "X" and ranked[-1][0] == 3
    assert math.isinf(score(failed, "iae"))
    text = format_ranking([*rows, failed], ["iae", "thrust_effort"])
    assert "flipped at t = 1.50 s" in text and text.index("SF-ESO") < text.index("| SF |")
    header, table = flat_rows(rows)
    assert len(table) == 2 and len(table[0]) == len(header)
    assert table[1][header.index("iae_x")] == rows[1]["metrics"]["iae"]["x"]


def test_a_scenario_file_keeps_its_settings_and_swaps_the_controller():
    (case,) = cases_of([str(SCENARIOS / "hover_sf-eso.toml")])
    sc = case.build("sf")
    want = experiment_config("hover", "sf")
    assert sc.controller == want.controller and sc.estimator is None
    assert sc.disturbance == want.disturbance and sc.duration == want.duration
    assert case.build("sf-eso") == experiment_config("hover", "sf-eso")
    # the file's ESO settings are kept for an ESO only: sf-ldo keeps its own observer
    assert case.build("sf-ldo") == experiment_config("hover", "sf-ldo")


@pytest.mark.parametrize(("args", "needle"), [
    (["--metric", "speed"], "unknown metric 'speed'"),
    (["--cases", "nowhere.toml"], "does not exist"),
    (["--cases", "hover:windy"], "conditions"),
])
def test_compare_refuses_bad_arguments(args, needle, capsys):
    assert main(["compare", *args]) == 2
    assert needle in capsys.readouterr().err


# Refusals: each names what is wrong, and comes before any run.

def test_an_unknown_metric_is_refused_with_the_known_ones(hover_rows):
    from quadeso.errors import ConfigError

    rows, _ = hover_rows
    for call in (lambda: ranking(rows, "hover", "speed"),
                 lambda: score(rows[0], "speed"),
                 lambda: format_ranking(rows, ["iae", "speed"])):
        with pytest.raises(ConfigError, match=r"unknown metric 'speed'; known: iae, ise") as err:
            call()
        assert "saturated_s" in str(err.value)
    with pytest.raises(ConfigError, match="at least one metric"):
        format_ranking(rows, [])
    with pytest.raises(ConfigError, match="no row of case 'circle'; the rows' cases: hover"):
        ranking(rows, "circle", "iae")


@pytest.fixture
def simulated(monkeypatch):
    """Every scenario quadeso.simulate.simulate runs."""
    import importlib

    engine = importlib.import_module("quadeso.simulate")
    ran = []
    original = engine.simulate

    def recording(scenario, *args, **kwargs):
        ran.append(scenario)
        return original(scenario, *args, **kwargs)

    monkeypatch.setattr(engine, "simulate", recording)
    return ran


def test_a_bad_bandwidth_is_refused_not_listed_as_not_applicable(simulated):
    from quadeso.compare import with_bandwidth
    from quadeso.errors import ConfigError

    for bad in (-1.0, 0.0, math.nan, math.inf):
        with pytest.raises(ConfigError, match=r"omega_q must be > 0 \[rad/s\]|omega_q"):
            cases_of(["hover"], bad)
    with pytest.raises(ConfigError, match="omega_q"):
        with_bandwidth(cases_of(["hover"])[0], -70.0)
    # A bandwidth the case's observer refuses (RK4 at dt = 5 ms) is refused, by name, even
    # when every controller is compared.
    for skip in (True, False):
        with pytest.raises(ConfigError, match=r"omega_q = 1000 rad/s is refused for sf-eso on "
                                              r"hover: dt = 0.005 s is too large"):
            plan(["sf", "sf-eso", "pid"], cases_of(["hover"], 1000.0), skip_refused=skip)
    # What the case itself refuses stays "not applicable" with a bandwidth too.
    planned = plan(["sf", "sf-ldo"], cases_of(["hover:realistic"], 20.0), skip_refused=True)
    assert [p.scenario is None for p in planned] == [False, True]
    assert planned[0].scenario.estimator.omega_q == 20.0
    assert "LDO needs the true full state" in planned[1].reason
    assert simulated == []


def test_an_unknown_controller_is_refused_before_any_run(simulated):
    from quadeso.compare import Planned
    from quadeso.errors import ConfigError

    for skip in (True, False):
        with pytest.raises(ConfigError, match="unknown controller 'nope', 'mpc'; known: sf, "):
            plan(["sf", "nope", "mpc"], cases_of(["hover"]), skip_refused=skip)
    (ok,) = plan(["sf"], cases_of(["hover"]))
    with pytest.raises(ConfigError, match="unknown controller 'nope'"):
        run_comparison([ok, Planned("hover", "nope", None, "made by hand")])
    assert simulated == []


def test_ctrl_c_gives_the_rows_that_finished(monkeypatch):
    import importlib

    from quadeso.errors import Interrupted

    engine = importlib.import_module("quadeso.simulate")
    original = engine.simulate
    calls = []

    def second_interrupted(scenario, *args, **kwargs):
        calls.append(scenario)
        if len(calls) == 2:
            raise Interrupted("interrupted", None)
        return original(scenario.with_(duration=0.5), *args, **kwargs)

    monkeypatch.setattr(engine, "simulate", second_interrupted)
    with pytest.raises(Interrupted) as stop:
        run_comparison(plan(["sf", "sf-eso", "pid"], cases_of(["hover"])))
    assert [r["controller"] for r in stop.value.partial] == ["sf"]
    assert "sf-eso" in str(stop.value)


@pytest.mark.parametrize("args", [
    ["--controllers", "sf-ldo", "--cases", "hover:realistic"],  # plan refuses
    ["--metric", "speed"],
    ["--cases", "hover:windy"],
    ["--cases", "nowhere.toml"],
    ["--cases", "hover", "--omega-q", "1000"],  # the bandwidth, with every controller
])
def test_compare_refusals_leave_no_folder(args, tmp_path, simulated, capsys):
    out = tmp_path / "new" / "deeper"
    assert main(["compare", *args, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert [line for line in captured.err.splitlines() if line.strip()] == \
        captured.err.strip().splitlines() and len(captured.err.strip().splitlines()) == 1
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == []
    assert simulated == []


def test_compare_json_is_the_last_line_with_out(tmp_path, capsys):
    import json

    assert main(["compare", "--controllers", "sf", "--cases", "hover", "--out", str(tmp_path),
                 "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    data = json.loads(lines[-1])
    assert [r["controller"] for r in data["rows"]] == ["sf"]
    assert any(line.startswith("wrote compare.md") for line in lines[:-1])
    assert json.loads((tmp_path / "compare.json").read_text())["rows"][0]["label"] == "SF"
