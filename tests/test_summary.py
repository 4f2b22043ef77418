"""Summaries of a study's dataset: groups, statistics, failure rates, figures, the command."""

import json

import numpy as np
import pytest
import tomli_w

from quadeso.cli import main
from quadeso.experiments import experiment_config
from quadeso.scenario_file import scenario_to_dict
from quadeso.study import read_study, run_study, study_from_text
from quadeso.summary import default_by, format_summary, load_dataset, summarize

BASE = experiment_config("hover", "sf-eso", duration=2.0)
STUDY = tomli_w.dumps({
    "study": {"chunk": 8, "seeds": 2},
    "base": scenario_to_dict(BASE),
    "grid": {"controller": [{"kind": "dfl", "compensate": False}, {"kind": "dfl"}],
             "estimator.omega_q": [20.0, 40.0, 70.0],
             "initial.thrust": [6.0, 0.0]},  # 0: singular at t = 0, a failure
    "random": {"draws": 3, "seed": 2, "vary": {
        "plant.mass": {"distribution": "uniform", "low": 0.55, "high": 0.65}}},
})


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    folder = tmp_path_factory.mktemp("summary") / "data"
    run_study(study_from_text(STUDY), folder)
    return folder


def test_groups_leave_seeds_and_draws_as_samples(dataset):
    data = load_dataset(dataset)
    assert len(data) == 2 * 3 * 2 * 3 * 2
    assert default_by(data) == ["controller", "estimator.omega_q", "initial.thrust", "label"]
    rows = summarize(data)
    assert len(rows) == 2 * 3 * 2
    assert all(r["n"] == 6 for r in rows)
    for r in rows:
        assert r["failed"] == (6 if r["initial.thrust"] == 0.0 else 0)
        assert r["failure_rate"] == (1.0 if r["initial.thrust"] == 0.0 else 0.0)
        assert (r["iae_x"] is None) == (r["initial.thrust"] == 0.0)
    assert [r["estimator.omega_q"] for r in rows[:4]] == [20.0, 20.0, 40.0, 40.0]


def test_statistics_are_those_of_the_groups_rows(dataset):
    data = load_dataset(dataset)
    table = read_study(dataset).to_pydict()
    rows = summarize(data, by=["label", "estimator.omega_q"], metrics=["iae_z", "rms_x"])
    assert [(r["label"], r["estimator.omega_q"]) for r in rows] == [
        (label, w) for label in ("SF", "SF-ESO") for w in (20.0, 40.0, 70.0)]
    for r in rows:
        pick = [i for i in range(len(data)) if table["label"][i] == r["label"]
                and table["estimator.omega_q"][i] == r["estimator.omega_q"]
                and table["status"][i] == "ok"]
        assert r["n"] == 12 and r["failed"] == 6 and len(pick) == 6
        values = np.array(table["iae_z"])[pick]
        assert r["iae_z"]["median"] == pytest.approx(np.median(values))
        assert r["iae_z"]["p5"] == pytest.approx(np.percentile(values, 5))
        assert r["iae_z"]["p95"] == pytest.approx(np.percentile(values, 95))
        assert r["iae_z"]["p5"] <= r["iae_z"]["median"] <= r["iae_z"]["p95"]
    text = format_summary(rows, ["iae_z", "rms_x"])
    assert text.count("\n") == len(rows) + 1 and "6 (50 %)" in text


def test_summarize_command_prints_and_writes_table_json_and_figures(dataset, tmp_path,
                                                                   capsys):
    out = tmp_path / "sum"
    assert main(["summarize", str(dataset), "--out", str(out), "--metric", "iae_z"]) == 0
    printed = capsys.readouterr().out
    assert "| controller | estimator.omega_q | initial.thrust | label | n | failed |" in printed
    data = json.loads((out / "summary.json").read_text())
    assert data["quadeso_version"] and len(data["rows"]) == 12
    assert "duration = 2.0" in data["base_scenario"]
    for name in ("summary_sweep.png", "summary_heatmap.png", "summary_failures.png",
                 "summary_distribution.png"):
        assert (out / name).stat().st_size > 1000, name
    assert main(["summarize", str(dataset), "--metric", "iae_q"]) == 2
    assert "no metric 'iae_q'" in capsys.readouterr().err
    assert main(["summarize", str(tmp_path)]) == 2
    assert "no study dataset" in capsys.readouterr().err
