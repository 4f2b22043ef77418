"""Runs that stop early are reported as failed in the paper's tables, never as results."""

import json
import re
from dataclasses import replace

import pytest

from quadeso.experiments import PAPER_TABLES, Experiment, experiment_config
from quadeso.export import csv_table_lines, json_safe, write_timeseries_csv
from quadeso.reproduce import (
    Reproduction,
    format_interpretation_markdown,
    interpretation_table,
    output_names,
    run_paper,
    write_outputs,
)
from quadeso.scenario import InitialCondition
from quadeso.simulate import simulate
from quadeso.states import AXES
from quadeso.status import Status

HOVER, CIRCLE = Experiment.HOVER, Experiment.CIRCLE
NUMBER = re.compile(r"[-+]?\d+\.\d+")


def _strict(name):
    raise ValueError(f"non-standard JSON constant {name}")


@pytest.fixture(scope="module")
def singular():
    """Both experiments with zeta(0) = 0: every run stops at t = 0."""
    return run_paper(initial=InitialCondition(thrust=0.0), duration=1.0)


@pytest.fixture(scope="module")
def hover_ok():
    """SF and SF-ESO on the hover experiment for 1 s (both reach their final time)."""
    return {c: simulate(experiment_config(HOVER, c, duration=1.0)) for c in ("sf", "sf-eso")}


def diverged(result, t_stop=0.07):
    """``result`` as if it had diverged at ``t_stop`` (keeps its samples up to then)."""
    keep = round(t_stop / result.scenario.dt)
    signals = replace(result.signals, data=result.signals.data[:keep])
    return replace(result, status=Status.DIVERGED, t_stop=t_stop, t=result.t[:keep],
                   signals=signals, message=f"stopped at t = {t_stop} s: the loop diverged")


@pytest.fixture(scope="module")
def mixed(hover_ok):
    """Hover only: SF succeeded, SF-ESO diverged at 0.07 s."""
    return Reproduction({(HOVER, "sf"): hover_ok["sf"],
                         (HOVER, "sf-eso"): diverged(hover_ok["sf-eso"])})


def table_rows(text, label):
    return [line for line in text.splitlines() if line.split()[:1] == [label]]


def test_every_singular_run_is_failed(singular):
    assert len(singular.runs) == 4
    assert singular.failed == list(singular.runs)
    assert not singular.ok
    assert all(r.status is Status.SINGULAR_THRUST for r in singular.runs.values())


def test_format_tables_shows_failed_cells_and_no_truncated_numbers(singular):
    text = singular.format_tables()
    for label in ("SF", "SF-ESO"):
        rows = table_rows(text, label)
        assert len(rows) == 2  # one in each table
        for row, e in zip(rows, ("hover", "circle"), strict=True):
            assert row.count("failed") == 1 + len(AXES)
            assert "singular-thrust at t = 0 s" in row
            assert "%" not in row
            paper = [f"{PAPER_TABLES[e][label][a]:.4f}" for a in AXES]
            assert NUMBER.findall(row.split("failed:")[0]) == paper  # only the paper's values
    for row in table_rows(text, "Reduction"):
        assert "-" in row.split()
        assert len(NUMBER.findall(row)) == len(AXES)  # the paper's reductions only
    widths = {len(line.split("  failed:")[0]) for line in text.splitlines() if line.strip()
              and not line.startswith("Table")}
    assert len(widths) == 1  # the columns stay aligned


def test_tables_json_has_null_cells_and_the_status_of_each_run(singular):
    data = singular.tables_json()
    text = json.dumps(json_safe(data), allow_nan=False)
    data = json.loads(text, parse_constant=_strict)
    for e in ("hover", "circle"):
        for label in ("SF", "SF-ESO"):
            assert data[e][label] == dict.fromkeys(AXES)
            assert data["relative_difference"][e][label] == dict.fromkeys(AXES)
            run = data["runs"][e][label]
            assert run["status"] == "singular-thrust" and run["ok"] is False
            assert run["t_stop"] == 0.0 and "singular" in run["message"]
            assert "singular" in data["status"][f"{e}/{label}"]
        assert data["reduction_percent"][e] == dict.fromkeys(AXES)
    assert sorted(data["failed"]) == ["circle/SF", "circle/SF-ESO", "hover/SF", "hover/SF-ESO"]
    assert data["paper"] == PAPER_TABLES


def test_a_failed_sf_eso_run_gives_no_reduction(mixed, hover_ok):
    assert mixed.failed == [(HOVER, "sf-eso")]
    assert mixed.reductions() == {}
    iae = mixed.iae()["hover"]
    assert iae["SF"] == hover_ok["sf"].metrics.iae
    assert iae["SF-ESO"] == dict.fromkeys(AXES)
    rel = mixed.relative_differences()["hover"]
    assert all(isinstance(v, float) for v in rel["SF"].values())
    assert rel["SF-ESO"] == dict.fromkeys(AXES)
    data = mixed.tables_json()
    assert data["reduction_percent"] == {"hover": dict.fromkeys(AXES)}
    assert data["runs"]["hover"]["SF-ESO"] == {
        "status": "diverged", "ok": False, "t_stop": 0.07,
        "message": "stopped at t = 0.07 s: the loop diverged"}
    assert data["runs"]["hover"]["SF"]["status"] == "ok"


def test_format_tables_of_a_mixed_run(mixed, hover_ok):
    text = mixed.format_tables()
    (sf,) = table_rows(text, "SF")
    (eso,) = table_rows(text, "SF-ESO")
    (red,) = table_rows(text, "Reduction")
    assert "failed" not in sf and sf.count("%") == len(AXES)
    assert f"{hover_ok['sf'].metrics.iae['x']:8.4f}" in sf
    assert "failed: diverged at t = 0.07 s" in eso
    hidden = diverged(hover_ok["sf-eso"]).metrics.iae  # the failed run's IAE: never printed
    assert not any(f"{hidden[a]:.4f}" in eso for a in AXES)
    assert red.split().count("-") == len(AXES)


def test_both_succeeding_still_gives_the_reduction(hover_ok):
    rep = Reproduction({(HOVER, "sf"): hover_ok["sf"], (HOVER, "sf-eso"): hover_ok["sf-eso"]})
    assert rep.ok and rep.failed == []
    red = rep.reductions()["hover"]
    sf, eso = hover_ok["sf"].metrics.iae, hover_ok["sf-eso"].metrics.iae
    assert red["x"] == pytest.approx(100 * (1 - eso["x"] / sf["x"]))
    assert "-" not in table_rows(rep.format_tables(), "Reduction")[0].split()


def test_write_outputs_of_failed_runs_writes_only_the_tables(singular, tmp_path):
    paths = write_outputs(singular, tmp_path)
    assert paths == [tmp_path / "tables.json", tmp_path / "tables.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tables.json", "tables.md"]
    data = json.loads((tmp_path / "tables.json").read_text(), parse_constant=_strict)
    assert data["hover"]["SF"]["x"] is None


def test_write_outputs_leaves_failed_runs_out_of_the_figures(mixed, tmp_path):
    paths = write_outputs(mixed, tmp_path)
    names = sorted(p.name for p in paths)
    # the diverged run recorded 14 samples: its CSV shows how it failed; it is in no figure,
    # so the ESO figure (SF-ESO only) is not written, and there was no circle run
    assert names == ["fig2_hover.png", "hover_sf-eso.csv", "hover_sf.csv", "tables.json",
                     "tables.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == names
    rows = csv_table_lines((tmp_path / "hover_sf-eso.csv").read_text())
    assert len(rows) == 1 + 14
    assert set(names) <= set(output_names())


def test_a_csv_of_a_run_without_samples_is_only_a_header(singular, tmp_path):
    result = singular.runs[HOVER, "sf-eso"]
    assert len(result.t) == 0
    lines = csv_table_lines(write_timeseries_csv(result, tmp_path / "x.csv").read_text())
    assert len(lines) == 1 and lines[0].startswith("t [s],plant.x [m]")


def test_interpretation_rows_mark_failed_cells(mixed, hover_ok, monkeypatch):
    import quadeso.reproduce as reproduce

    both = dict(mixed.runs)
    both[CIRCLE, "sf"] = hover_ok["sf"]
    both[CIRCLE, "sf-eso"] = hover_ok["sf-eso"]
    rep = Reproduction(both)
    monkeypatch.setattr(reproduce, "run_paper", lambda *a, **k: rep)
    rows = interpretation_table()
    row = rows[0]
    assert row["cells"][:4] == [rep.relative_differences()["hover"]["SF"][a] for a in AXES]
    assert row["cells"][4:8] == [None] * 4
    assert all(isinstance(v, float) for v in row["cells"][8:])
    assert row["mean_abs"] is None
    assert row["failed"] == ["hover/SF-ESO: diverged at t = 0.07 s"]
    text = format_interpretation_markdown(rows)
    first = text.splitlines()[2]
    assert first.count("failed") == 4 and first.rstrip(" |").endswith("-")
    json.dumps(json_safe(rows), allow_nan=False)
