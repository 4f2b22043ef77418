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
            for axis, value in per_axis.items():
                assert row["metrics"][name][axis] == pytest.approx(value, rel=1e-12)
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
