"""The command line: outputs, JSON, and one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest

from quadeso.cli import main
from quadeso.errors import ConfigError
from quadeso.export import csv_table_lines


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "quadeso", *args], capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize("args,needle", [
    (["--omega-q", "-1"], "--omega-q"),
    (["--omega-q", "0"], "--omega-q"),
    (["--dt", "0"], "--dt"),
    (["--dt", "0.05"], "dt = 0.05 s is too large"),
    (["--duration", "-1"], "--duration"),
    (["--controller", "nope"], "--controller"),
    (["--feedback", "oracle"], "--feedback"),
    (["--duration", "10", "--dt", "0.003"], "does not divide"),
    (["--execution", "sampled"], "needs a control_rate"),
    (["--execution", "sampled", "--control-rate", "300", "--dt", "0.001"],
     "not a whole number of plant steps"),
    (["--control-rate", "500"], "control_rate is for sampled execution"),
    (["--controller", "pid", "--feedback", "true"], "no option 'feedback'"),
    (["--execution", "sampled", "--control-rate", "500", "--measurement-delay", "-1"],
     "measurement_delay must be >= 0"),
])
def test_bad_arguments_give_one_line_and_exit_2(args, needle):
    p = run_cli("simulate", *args)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert needle in lines[0]
    assert "Traceback" not in p.stderr


def test_simulate_json_last_line(capsys):
    code = main(["simulate", "--experiment", "hover", "--controller", "sf", "--json",
                 "--duration", "5"])
    assert code == 0
    out = capsys.readouterr().out.strip().splitlines()
    data = json.loads(out[-1])
    assert set(data["iae"]) == {"x", "y", "z", "psi"}
    assert data["status"] == "ok"


def test_simulate_singular_thrust_exits_non_zero(capsys):
    code = main(["simulate", "--initial-thrust", "0", "--json"])
    assert code == 3
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["status"] == "singular-thrust" and "t = 0" in data["message"]


def test_reproduce_writes_tables_and_figures(tmp_path, capsys):
    code = main(["reproduce", "--out", str(tmp_path)])
    assert code == 0
    text = capsys.readouterr().out
    assert "Table I" in text and "Table II" in text and "Reduction" in text
    tables = json.loads((tmp_path / "tables.json").read_text())
    for exp in ("hover", "circle"):
        for c in ("SF", "SF-ESO"):
            assert set(tables[exp][c]) == {"x", "y", "z", "psi"}
            assert all(isinstance(v, float) for v in tables[exp][c].values())
    for name in ("fig2_hover.png", "fig3_circle.png", "eso_disturbance_hover.png",
                 "hover_sf-eso.csv", "circle_sf.csv"):
        assert (tmp_path / name).stat().st_size > 1000
    header = csv_table_lines((tmp_path / "hover_sf.csv").read_text())[0]
    assert header.startswith("t [s],plant.x [m],plant.vx [m/s]")
    assert "analysis.d_true_x" in header and "estimation.d_hat_z" in header


def test_simulate_out_writes_series_and_figures(tmp_path, capsys):
    code = main(["simulate", "--experiment", "circle", "--controller", "sf-eso", "--duration",
                 "2", "--out", str(tmp_path)])
    assert code == 0
    rows = csv_table_lines((tmp_path / "circle_sf-eso.csv").read_text())
    assert len(rows) == 1 + 2 / 0.005 + 1  # header + every grid point from 0 to 2 s
    assert (tmp_path / "circle_sf-eso_time.png").stat().st_size > 1000
    assert (tmp_path / "circle_sf-eso_eso.png").stat().st_size > 1000


@pytest.mark.parametrize("experiment", ["hover", "circle"])
@pytest.mark.parametrize("extra", [[], ["--execution", "sampled", "--control-rate", "500"]])
@pytest.mark.parametrize("controller", ["pid", "sf-eso"])
def test_every_controller_runs_continuous_and_sampled(experiment, extra, controller, capsys):
    code = main(["simulate", "--experiment", experiment, "--controller", controller,
                 "--duration", "4", "--json", *extra])
    assert code == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["status"] == "ok"
    assert all(v > 0 for v in data["iae"].values())


def test_interpretation_table_covers_every_reading_and_the_singular_one():
    from quadeso.reproduce import format_interpretation_markdown, interpretation_table

    rows = interpretation_table(duration=2.0)
    assert len(rows) == 3 * 2 * 2 + 1
    assert all(len(r["cells"]) == 16 for r in rows[:-1])
    assert "singular" in rows[-1]["message"]
    text = format_interpretation_markdown(rows)
    assert text.count("\n") == len(rows) + 1


def _options(*argv):
    from quadeso.cli import build_parser

    return build_parser().parse_args(["simulate", *argv])


def test_observer_flags_set_the_one_observer_each_run_has():
    from quadeso.blocks.estimation import EsoInit
    from quadeso.blocks.estimation_ldo import LdoSettings
    from quadeso.cli.options import scenario_of

    args = _options("--omega-q", "40", "--dt", "0.02")
    # The bandwidth is in place before the scenario is checked: 70 rad/s at dt = 0.02 s is
    # beyond RK4's limit, 40 rad/s is not.
    eso = scenario_of(args, "hover", "sf-eso").estimator
    assert eso.omega_q == 40.0
    ldo = scenario_of(args, "hover", "sf-ldo").estimator
    assert isinstance(ldo, LdoSettings) and ldo.omega_q == 40.0
    # A command that runs several controllers (reproduce) applies them where they fit.
    assert scenario_of(args, "hover", "sf", strict=False).estimator is None
    with pytest.raises(ConfigError, match="--omega-q sets the observer, and this run of sf"):
        scenario_of(args, "hover", "sf")
    init = _options("--eso-init", "true")
    assert scenario_of(init, "circle", "sf-eso").estimator.init is EsoInit.TRUE
    with pytest.raises(ConfigError, match="--eso-init sets an option of the ESO, and sf-ldo"):
        scenario_of(init, "hover", "sf-ldo")


def test_reproduce_runs_the_scenarios_the_options_describe(monkeypatch, tmp_path, capsys):
    import quadeso.reproduce

    seen = {}
    real = quadeso.reproduce.simulate

    def record(scenario, engine):
        seen[scenario.label] = scenario
        return real(scenario.with_(duration=0.1), engine)

    monkeypatch.setattr(quadeso.reproduce, "simulate", record)
    assert main(["reproduce", "--omega-q", "40", "--no-figures", "--no-csv",
                 "--out", str(tmp_path)]) == 0
    assert seen["SF"].estimator is None and seen["SF-ESO"].estimator.omega_q == 40.0


def test_estimator_changes_name_what_the_run_cannot_take():
    from quadeso.errors import EstimatorChangeError
    from quadeso.experiments import experiment_config

    sc = experiment_config("hover", "sf-eso", estimator_changes={"omega_q": 30.0})
    assert sc.estimator.omega_q == 30.0
    with pytest.raises(EstimatorChangeError, match="this run of PID has none") as none:
        experiment_config("hover", "pid", estimator_changes={"omega_q": 30.0})
    assert none.value.fields == ("omega_q",) and none.value.estimator is None
    with pytest.raises(EstimatorChangeError, match="the LDO has no field 'init'") as lacks:
        experiment_config("hover", "sf-ldo", estimator_changes={"init": "true"})
    assert lacks.value.fields == ("init",) and lacks.value.estimator == "LDO"
    with pytest.raises(ConfigError, match="omega_q"):  # the record's own check
        experiment_config("hover", "sf-eso", estimator_changes={"omega_q": -1.0})


# quadeso analyze: every input is checked before anything is printed or written, a prediction
# that is not finite is refused (never a suggestion from NaNs), and --json is the last line.

@pytest.mark.parametrize("args,needle", [
    (["--band", "1", "1e300"], "--band 1 1e+300 spans more than"),  # NaNs, then a suggestion
    (["--band", "1e200", "1e201"], "--band 1e+200 1e+201"),  # within the ratio, overflows
    (["--band", "3", "1"], "lo <= hi"),
    (["--noise", "1e308"], "--noise 1e+308"),
    (["--omega-q", "1e300"], "--omega-q 1e+300"),  # the table printed, then the refusal
    (["--omega-q", "10", "2e5"], "--omega-q 200000"),
])
def test_analyze_refuses_what_it_cannot_compute_before_any_output(args, needle, tmp_path):
    out = tmp_path / "new" / "deeper"
    p = run_cli("analyze", *args, "--out", str(out))
    assert p.returncode == 2, p.stderr
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, p.stderr  # and no RuntimeWarning of numpy
    assert lines[0].startswith("quadeso analyze: error: ") and needle in lines[0], p.stderr
    assert p.stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_analyze_json_is_the_last_line_with_out(tmp_path, capsys):
    assert main(["analyze", "--out", str(tmp_path), "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    data = json.loads(lines[-1])
    assert data["suggested_omega_q"] == json.loads(
        (tmp_path / "analysis.json").read_text())["suggested_omega_q"]
    assert any(line.startswith("wrote analysis.md") for line in lines[:-1])
    for name in ("bode.png", "tradeoff.png", "analysis.md"):
        assert (tmp_path / name).stat().st_size > 100
