"""quadeso's input contract: every invalid input gets one clear line, never a traceback.

Two tables.  The first holds bad ``quadeso`` command lines: each must end with its exit code,
exactly one non-empty line on stderr that names what is wrong, nothing on stdout and no new
file or folder.  The second holds bad calls of the Python API: each must raise its exception
(ConfigError unless said otherwise) with a one-line message naming the field.  A few valid
calls with numpy scalars close the file.

Every refused invocation fails before any simulation runs.
"""

import importlib
import math
from pathlib import Path

import numpy as np
import pytest

import quadeso as q
from quadeso.blocks.control.pid import CascadedPID
from quadeso.cli import main
from quadeso.errors import ConfigError, EvaluationBudgetError
from quadeso.signals import Channel, Sine
from quadeso.simulate import check_run

# --------------------------------------------------------------------------------------------
# The command line
# --------------------------------------------------------------------------------------------

SHORT = ["--duration", "0.05"]
"""Added where an invocation would otherwise run a long simulation."""
SAMPLED = ["--execution", "sampled", "--control-rate", "500"]


def cli(argv, code, needle, marks=(), id=None):
    return pytest.param(argv, code, needle, marks=marks, id=id or " ".join(argv)[:100])


CLI_CASES = [
    # subcommands and options argparse refuses
    cli([], 2, "command", id="no subcommand"),
    cli(["frobnicate"], 2, "frobnicate"),
    cli(["Simulate"], 2, "invalid choice"),
    cli(["simulate", "--bogus"], 2, "--bogus"),
    cli(["reproduce", "--no-such-option"], 2, "--no-such-option"),
    cli(["bench", "--quick=yes"], 2, "--quick"),
    cli(["simulate", "extra"], 2, "extra"),
    cli(["simulate", "--dt"], 2, "--dt"),
    cli(["simulate", "--json", "--out"], 2, "--out"),
    # numbers that are not numbers
    cli(["simulate", "--dt", "abc"], 2, "--dt"),
    cli(["simulate", "--dt", ""], 2, "--dt"),
    cli(["simulate", "--dt", "0x10"], 2, "--dt"),
    cli(["simulate", "--duration", "ten"], 2, "--duration"),
    cli(["simulate", "--omega-q", "seventy"], 2, "--omega-q"),
    cli(["simulate", "--initial-thrust", "5N"], 2, "--initial-thrust"),
    cli(["simulate", *SAMPLED[:2], "--control-rate", "fast"], 2, "--control-rate"),
    cli(["simulate", *SAMPLED, "--measurement-delay", "two"], 2, "--measurement-delay"),
    cli(["simulate", *SAMPLED, "--measurement-delay", "1.5"], 2, "--measurement-delay"),
    cli(["simulate", "--record-every", "x"], 2, "--record-every"),
    cli(["simulate", "--record-every", "2.5"], 2, "--record-every"),
    cli(["simulate", "--memory-budget", "2G"], 2, "--memory-budget"),
    cli(["interpretations", "--dt", "abc"], 2, "--dt"),
    cli(["bench", "--dt", "fast"], 2, "--dt"),
    # nan and inf
    cli(["simulate", "--dt", "nan"], 2, "--dt"),
    cli(["simulate", "--dt", "inf"], 2, "--dt"),
    cli(["simulate", "--duration", "-inf"], 2, "--duration"),
    cli(["simulate", "--duration", "NaN"], 2, "--duration"),
    cli(["simulate", "--omega-q", "inf"], 2, "--omega-q"),
    cli(["simulate", "--initial-thrust", "nan"], 2, "--initial-thrust"),
    cli(["simulate", "--initial-thrust", "Infinity"], 2, "--initial-thrust"),
    cli(["simulate", *SAMPLED[:2], "--control-rate", "nan"], 2, "--control-rate"),
    cli(["simulate", "--memory-budget", "nan"], 2, "--memory-budget"),
    cli(["bench", "--dt", "nan"], 2, "--dt"),
    # negative and zero
    cli(["simulate", "--dt", "-0.005"], 2, "--dt"),
    cli(["simulate", "--dt", "0"], 2, "--dt"),
    cli(["simulate", "--duration", "0"], 2, "--duration"),
    cli(["simulate", "--duration", "-1"], 2, "--duration"),
    cli(["simulate", "--omega-q", "0"], 2, "--omega-q"),
    cli(["simulate", "--omega-q", "-70"], 2, "--omega-q"),
    cli(["simulate", "--initial-thrust", "-1"], 2, "initial thrust"),
    cli(["reproduce", "--initial-thrust", "-5.886"], 2, "initial thrust"),
    cli(["simulate", *SAMPLED[:2], "--control-rate", "0"], 2, "--control-rate"),
    cli(["simulate", *SAMPLED[:2], "--control-rate", "-500"], 2, "--control-rate"),
    cli(["simulate", *SAMPLED, "--measurement-delay", "-1"], 2, "measurement_delay"),
    cli(["simulate", "--record-every", "0"], 2, "record_every"),
    cli(["simulate", "--record-every", "-1"], 2, "record_every"),
    cli(["simulate", "--memory-budget", "0"], 2, "--memory-budget"),
    cli(["simulate", "--memory-budget", "-1"], 2, "--memory-budget"),
    cli(["interpretations", "--dt", "0"], 2, "--dt"),
    cli(["bench", "--dt", "-1"], 2, "--dt"),
    # huge and tiny
    cli(["simulate", "--dt", "1e308"], 2, "shorter than one step"),
    cli(["simulate", "--dt", "1e-9"], 2, "memory budget"),
    cli(["reproduce", "--dt", "1e-9"], 2, "memory budget"),
    cli(["simulate", "--duration", "1e9"], 2, "memory budget"),
    cli(["reproduce", "--duration", "1e9", "--no-figures", "--no-csv"], 2, "memory budget"),
    cli(["simulate", "--duration", "1e300", "--metrics-only"], 2, "more than"),
    cli(["simulate", "--duration", "1e-300"], 2, "shorter than one step"),
    cli(["simulate", "--dt", "0.005", "--duration", "0.0025"], 2, "shorter than one step"),
    cli(["simulate", "--duration", "10", "--dt", "0.003"], 2, "does not divide"),
    cli(["simulate", "--omega-q", "1000"], 2, "omega_q"),
    cli(["simulate", "--omega-q", "1e300"], 2, "omega_q"),
    cli(["simulate", *SAMPLED, "--eso-discretization", "zoh", "--omega-q", "1e300"], 2,
        "omega_q"),
    cli(["simulate", "--record-every", "99999999999999999999999", *SHORT], 2, "record_every"),
    cli(["simulate", *SAMPLED, "--measurement-delay", "99999999999999999999999", *SHORT], 2,
        "measurement_delay"),
    cli(["simulate", "--memory-budget", "1e-300"], 2, "memory budget"),
    cli(["simulate", "--memory-budget", "1e308", *SHORT], 2, "memory_budget"),
    cli(["simulate", "--duration", "1e308"], 2, "duration"),
    cli(["simulate", *SAMPLED[:2], "--control-rate", "1e308"], 2, "finite number of steps"),
    cli(["simulate", *SAMPLED, "--measurement-delay", "1000000000", *SHORT], 2,
        "measurement_delay"),
    # choices
    cli(["simulate", "--experiment", "moon"], 2, "--experiment"),
    cli(["simulate", "--controller", "mpc"], 2, "--controller"),
    cli(["simulate", "--controller", "SF"], 2, "--controller"),
    cli(["simulate", "--disturbance", "wind"], 2, "--disturbance"),
    cli(["simulate", "--reading", "literal"], 2, "--reading"),
    cli(["reproduce", "--reading", ""], 2, "--reading"),
    cli(["simulate", "--feedback", "oracle"], 2, "--feedback"),
    cli(["simulate", "--entry", "torque"], 2, "--entry"),
    cli(["simulate", "--eso-init", "random"], 2, "--eso-init"),
    cli(["simulate", "--engine", "euler"], 2, "--engine"),
    cli(["reproduce", "--engine", "rk45"], 2, "--engine"),
    cli(["simulate", "--execution", "discrete"], 2, "--execution"),
    cli(["simulate", "--eso-discretization", "tustin"], 2, "--eso-discretization"),
    # options that do not go together
    cli(["simulate", "--execution", "sampled"], 2, "control_rate"),
    cli(["reproduce", "--execution", "sampled"], 2, "control_rate"),
    cli(["simulate", "--control-rate", "500"], 2, "control_rate"),
    cli(["simulate", "--measurement-delay", "2"], 2, "measurement_delay"),
    cli(["simulate", *SAMPLED, "--dt", "0.003", "--duration", "0.3"], 2,
        "not a whole number of plant steps"),
    cli(["simulate", *SAMPLED[:2], "--control-rate", "300", "--dt", "0.001"], 2,
        "not a whole number of plant steps"),
    cli(["simulate", *SAMPLED[:2], "--control-rate", "10"], 2, "forward-Euler ESO"),
    cli(["simulate", "--engine", "solve_ivp", *SAMPLED], 2, "solve_ivp"),
    cli(["simulate", "--controller", "pid", "--feedback", "true"], 2, "feedback"),
    cli(["simulate", "--controller", "pid", "--initial-thrust", "5", *SHORT], 2,
        "initial thrust"),
    cli(["simulate", "--metrics-only", "--out", "{tmp}/new"], 2, "--metrics-only"),
    cli(["simulate", "--controller", "pid", "--omega-q", "40", *SHORT], 2, "omega"),
    cli(["simulate", "--controller", "sf", "--omega-q", "40", *SHORT], 2, "omega"),
    cli(["simulate", "--controller", "pid", "--eso-init", "true", *SHORT], 2, "eso"),
    cli(["simulate", "--eso-discretization", "zoh", *SHORT], 2, "discretization"),
    # output folders
    cli(["simulate", "--out", "{tmp}/file.txt"], 2, "file.txt"),
    cli(["simulate", "--out", "/dev/null"], 2, "/dev/null"),
    cli(["simulate", "--out", "{tmp}/file.txt/sub"], 2, "Not a directory"),
    cli(["simulate", "--out", "{tmp}/" + "a" * 300], 2, "--out"),
    cli(["simulate", "--out", "{tmp}/csv_taken"], 2, "hover_sf-eso.csv"),
    cli(["simulate", "--controller", "pid", "--out", "{tmp}/png_taken"], 2,
        "hover_pid_time.png"),
    cli(["reproduce", "--out", "{tmp}/fig_taken"], 2, "fig2_hover.png"),
    cli(["reproduce", "--out", "{tmp}/json_taken"], 2, "tables.json"),
    cli(["reproduce", "--out", "{tmp}/file.txt"], 2, "file.txt"),
    cli(["interpretations", "--out", "{tmp}/file.txt"], 2, "file.txt"),
    cli(["interpretations", "--out", "{tmp}/md_taken"], 2, "interpretations.md"),
    cli(["simulate", "--out", "{tmp}/new/deeper", "--dt", "1e-9"], 2, "memory budget"),
    # studies and tuning: nothing is written before the checks
    cli(["study", "{tmp}/study.toml", "--scheduler", "garbage", "--out", "{tmp}/s"], 2,
        "scheduler must be the address of a Dask scheduler"),
    cli(["study", "{tmp}/study.toml", "--scheduler", "", "--out", "{tmp}/s"], 2,
        "scheduler must be the address"),
    cli(["study", "{tmp}/study.toml", "--rerun-bad", "--out", "{tmp}/s"], 2, "add --resume"),
    cli(["study", "{tmp}/study_big.toml", "--out", "{tmp}/s"], 2, "a study holds at most"),
    cli(["study", "{tmp}/study_bad.toml", "--out", "{tmp}/s"], 2, "plant.mass"),
    cli(["study", "{tmp}/study.toml", "--connect-timeout", "0", "--out", "{tmp}/s"], 2,
        "--connect-timeout"),
    cli(["summarize", "{tmp}/file.txt"], 2, "is not a folder"),
    cli(["summarize", "{tmp}/dataset"], 2, "not a quadeso study manifest"),
    cli(["summarize", "{tmp}/nowhere"], 2, "no study dataset"),
    cli(["tune", "--controller", "pid"], 2, "needs --out"),
    cli(["tune", "--controller", "pid", "--popsize", "1", "--out", "{tmp}/t"], 2, "popsize"),
    cli(["tune", "--controller", "sf-ldo", "--cases", "hover:realistic", "--out", "{tmp}/t"],
        2, "LDO"),
    cli(["compare", "--held-out", "4"], 2, "add --tuned"),
    cli(["simulate", "--out", "{tmp}/new", "--engine", "solve_ivp", *SAMPLED], 2,
        "solve_ivp"),
    # analysis and comparison
    cli(["analyze", "--band", "1", "1e300", "--out", "{tmp}/new"], 2, "--band 1 1e+300"),
    cli(["analyze", "--band", "1e200", "1e201", "--out", "{tmp}/new"], 2, "--band 1e+200"),
    cli(["analyze", "--band", "3", "1", "--out", "{tmp}/new"], 2, "lo <= hi"),
    cli(["analyze", "--noise", "1e308", "--out", "{tmp}/new"], 2, "--noise 1e+308"),
    cli(["analyze", "--omega-q", "1e300", "--out", "{tmp}/new/deeper"], 2, "--omega-q 1e+300"),
    cli(["analyze", "--out", "{tmp}/file.txt"], 2, "file.txt"),
    cli(["compare", "--controllers", "sf-ldo", "--cases", "hover:realistic", "--out",
         "{tmp}/new"], 2, "LDO needs the true full state"),
    cli(["compare", "--cases", "hover", "--omega-q", "1000", "--out", "{tmp}/new/deeper"], 2,
        "omega_q = 1000 rad/s is refused for sf-eso on hover"),
    cli(["compare", "--metric", "speed", "--out", "{tmp}/new"], 2, "unknown metric 'speed'"),
    cli(["compare", "--cases", "hover:windy", "--out", "{tmp}/new"], 2, "windy"),
    cli(["compare", "--cases", "nowhere.toml", "--out", "{tmp}/new"], 2, "does not exist"),
    cli(["compare", "--controllers", "mpc"], 2, "--controllers"),
    # python api
    cli(["simulate", "--duration", "1", "--dt", "0.00499999"], 2,
        "dt = 0.00499999 s does not divide duration = 1 s (200.000400001 steps)"),
    # scenario files and reports
    cli(["run", "/dev/zero", "--out", "{tmp}/new"], 2,
        "/dev/zero: the scenario file is larger than 4 MiB"),
    cli(["study", "/dev/zero", "--out", "{tmp}/new"], 2,
        "/dev/zero: the study file is larger than 4 MiB"),
]


@pytest.fixture
def layout(tmp_path: Path) -> Path:
    """A folder with a file and with planned output names taken by folders."""
    (tmp_path / "file.txt").write_text("not a folder\n")
    study = '[base]\nduration = 0.05\n[grid]\n"plant.mass" = [0.6, 0.65]\n'
    (tmp_path / "study.toml").write_text(study)
    (tmp_path / "study_big.toml").write_text(study + "[study]\nseeds = 1000000000\n")
    (tmp_path / "study_bad.toml").write_text(study.replace("0.65", "-1.0"))
    (tmp_path / "dataset").mkdir()
    (tmp_path / "dataset" / "_study.json").write_text("[]")
    for folder, name in (("csv_taken", "hover_sf-eso.csv"), ("png_taken", "hover_pid_time.png"),
                         ("fig_taken", "fig2_hover.png"), ("json_taken", "tables.json"),
                         ("md_taken", "interpretations.md")):
        (tmp_path / folder / name).mkdir(parents=True)
    return tmp_path


def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def runs(monkeypatch) -> list:
    """Every simulation that runs (a call of simulate that check_run does not refuse)."""
    # quadeso.simulate is the function; the module is reached through importlib.
    engine = importlib.import_module("quadeso.simulate")
    reproduce = importlib.import_module("quadeso.reproduce")
    ran = []
    original = engine.simulate

    def recording(scenario, *args, **kwargs):
        result = original(scenario, *args, **kwargs)  # a ConfigError here ran nothing
        ran.append(scenario)
        return result

    monkeypatch.setattr(engine, "simulate", recording)
    monkeypatch.setattr(reproduce, "simulate", recording)
    return ran


def run_main(argv):
    try:
        return main(argv)
    except SystemExit as stop:  # argparse
        return stop.code


def test_the_cli_corpus_is_large_enough():
    assert len(CLI_CASES) >= 60


@pytest.mark.parametrize("argv,code,needle", CLI_CASES)
def test_bad_command_line_is_refused_in_one_line(argv, code, needle, layout, runs, capsys):
    argv = [a.replace("{tmp}", str(layout)) for a in argv]
    before = tree(layout)
    assert run_main(argv) == code
    assert runs == [], "a simulation ran before the refusal"
    out, err = capsys.readouterr()
    # The rule: stderr is exactly one non-empty line, "quadeso[ <command>]: error: ...".
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("quadeso") and ": error: " in lines[0], err
    assert needle in lines[0], err
    assert "Traceback" not in err
    assert out == ""
    assert tree(layout) == before


@pytest.mark.parametrize("engine", ["compiled", "solve_ivp"])
def test_an_absurd_thrust_is_run_and_reported_as_diverged(engine, capsys):
    code = main(["simulate", "--engine", engine, "--initial-thrust", "1e100", *SHORT])
    captured = capsys.readouterr()
    assert code == 3
    assert "diverged" in captured.out and "Traceback" not in captured.err
    # nothing on stderr but, on a loop's first use, the notice that it compiles
    notices = [line for line in captured.err.splitlines()
               if line.strip() and not line.startswith("quadeso: compiling the closed loop")]
    assert notices == []


def test_a_run_that_stops_at_once_prints_no_nan(capsys):
    assert main(["simulate", "--initial-thrust", "0", *SHORT]) == 3
    out = capsys.readouterr().out
    table = [line.split() for line in out.splitlines()[2:]]
    assert table and all(cell.lower() != "nan" for row in table for cell in row), out


# --------------------------------------------------------------------------------------------
# The Python API
# --------------------------------------------------------------------------------------------

BASE = q.experiment_config("hover", "sf-eso", duration=0.05)
PID_BASE = q.experiment_config("hover", "pid", duration=0.05)
P = q.PAPER_QUADROTOR
PAPER_K = [[81, 108, 54, 12]] * 3 + [[6, 9]]


def api(call, needle, exc=ConfigError, marks=(), id=None):
    return pytest.param(call, exc, needle, marks=marks, id=id)


API_CASES = [
    # physical parameters
    api(lambda: q.QuadrotorParams(None, 1, 1, 1), "'mass'", id="mass None"),
    api(lambda: q.QuadrotorParams("0.6", 1, 1, 1), "'mass'", id="mass str"),
    api(lambda: q.QuadrotorParams([0.6], 1, 1, 1), "'mass'", id="mass list"),
    api(lambda: q.QuadrotorParams({"kg": 0.6}, 1, 1, 1), "'mass'", id="mass dict"),
    api(lambda: q.QuadrotorParams(np.array([0.6]), 1, 1, 1), "'mass'", id="mass array"),
    api(lambda: q.QuadrotorParams(True, 1, 1, 1), "'mass'", id="mass bool"),
    api(lambda: q.QuadrotorParams(-0.6, 1, 1, 1), "'mass'", id="mass negative"),
    api(lambda: q.QuadrotorParams(0.6, 0.0, 1, 1), "'ixx'", id="ixx zero"),
    api(lambda: q.QuadrotorParams(0.6, 1, math.nan, 1), "'iyy'", id="iyy nan"),
    api(lambda: q.QuadrotorParams(0.6, 1, 1, -math.inf), "'izz'", id="izz -inf"),
    api(lambda: q.QuadrotorParams(0.6, 1, 1, 1, 0), "'gravity'", id="gravity zero"),
    api(lambda: q.QuadrotorParams(10**400, 1, 1, 1), "'mass'", id="mass beyond float"),
    api(lambda: q.QuadrotorParams(0.6, 1, 1, 1, weight=1), "weight", TypeError,
        id="unknown parameter (TypeError, as for any Python call)"),
    api(lambda: P.scaled(weight=2), "weight", id="scaled unknown"),
    api(lambda: P.scaled(mass="2"), "mass", id="scaled by str"),
    api(lambda: P.scaled(mass=[2]), "mass", id="scaled by list"),
    api(lambda: P.scaled(mass=-1), "mass", id="scaled by -1"),
    # signals, references, disturbances
    api(lambda: Sine("1", 1), "amplitude", id="sine amplitude str"),
    api(lambda: Sine(True, 1), "amplitude", id="sine amplitude bool"),
    api(lambda: Sine(1, -1), "frequency", id="sine frequency negative"),
    api(lambda: Sine(1, 1, math.nan), "phase", id="sine phase nan"),
    api(lambda: Channel(None), "offset", id="channel offset None"),
    api(lambda: Channel(0.0, (1, 2)), "Sine", id="channel terms numbers"),
    api(lambda: Channel(0.0, None), "terms", id="channel terms None"),
    api(lambda: Channel(0.0, "abc"), "terms", id="channel terms str"),
    api(lambda: Channel(0.0, (Sine(1, 1),) * 9), "at most", id="channel nine terms"),
    api(lambda: q.Reference(1.0), "'x'", id="reference channel float"),
    api(lambda: q.Reference(psi=None), "'psi'", id="reference channel None"),
    api(lambda: q.hover_reference(position=(1, 2)), "position", id="hover position 2"),
    api(lambda: q.hover_reference(position="abc"), "position", id="hover position str"),
    api(lambda: q.hover_reference(yaw=math.nan), "yaw", id="hover yaw nan"),
    api(lambda: q.circle_reference(radius="5"), "radius", id="circle radius str"),
    api(lambda: q.circle_reference(frequency=-1), "frequency", id="circle frequency -1"),
    api(lambda: q.Disturbance(tx=1.0), "'tx'", id="disturbance channel float"),
    api(lambda: q.Disturbance(entry="wind"), "entry", id="disturbance entry unknown"),
    api(lambda: q.Disturbance(entry=None), "entry", id="disturbance entry None"),
    api(lambda: q.constant_disturbance(force=(1, 2)), "force", id="constant force 2"),
    api(lambda: q.constant_disturbance(force=("a", 2, 3)), "force x", id="constant force str"),
    api(lambda: q.constant_disturbance(force=None), "force", id="constant force None"),
    api(lambda: q.constant_disturbance(torque=1.0), "torque", id="constant torque scalar"),
    api(lambda: q.constant_disturbance(torque=(0, math.inf, 0)), "torque theta",
        id="constant torque inf"),
    # design
    api(lambda: q.StateFeedbackGains.from_k([[1, -1, 1, 1]] * 3 + [[1, 1]]), "poles",
        id="unstable gains list the poles"),
    api(lambda: q.StateFeedbackGains.from_poles([-1, -2, -3, math.nan], [-1, -2]), "finite",
        id="nan pole"),
    api(lambda: q.StateFeedbackGains.from_poles([-1, -2, -3, -math.inf], [-1, -2]),
        "finite", id="inf pole"),
    api(lambda: q.StateFeedbackGains.from_poles([-1, -2, -3, 1], [-1, -2]), "half-plane",
        id="unstable pole"),
    api(lambda: q.StateFeedbackGains.from_poles([-1, -2, -3], [-1, -2]), "4 poles",
        id="three poles"),
    api(lambda: q.StateFeedbackGains.from_poles("abcd", [-1, -2]), "poles", id="poles str"),
    api(lambda: q.StateFeedbackGains.from_poles(None, [-1, -2]), "poles", id="poles None"),
    api(lambda: q.StateFeedbackGains(None, None), "four axes", id="gains None"),
    api(lambda: q.StateFeedbackGains.from_k(PAPER_K[:3]), "four axes", id="gains three axes"),
    api(lambda: q.StateFeedbackGains.from_k([["a", 1, 1, 1]] * 3 + [[1, 1]]), "K_x",
        id="gain str"),
    api(lambda: q.StateFeedbackGains.from_k([[81, 108, 54, math.nan]] * 3 + [[6, 9]]), "K_x",
        id="gain nan"),
    api(lambda: q.StateFeedbackGains.from_k([[81, 108, 54, 12]] * 4), "K_psi",
        id="yaw gain of length 4"),
    api(lambda: q.StateFeedbackGains(k=q.PAPER_GAINS.k, g=("a", 1, 1, 1)), "G", id="G str"),
    api(lambda: q.StateFeedbackGains(k=(1, 2, 3, 4), g=(1, 1, 1, 1)), "K_x",
        id="K flat"),
    api(lambda: q.eso_gains(0, 1.0), "order", id="eso_gains order 0"),
    api(lambda: q.eso_gains(2.5, 1.0), "order", id="eso_gains order 2.5"),
    api(lambda: q.eso_gains(5, True), "omega", id="eso_gains omega bool"),
    api(lambda: q.eso_gains(5, 1e308), "omega", id="eso_gains overflow"),
    # the estimator
    api(lambda: q.EsoSettings(omega_q=0), "omega_q", id="omega_q zero"),
    api(lambda: q.EsoSettings(omega_q="70"), "omega_q", id="omega_q str"),
    api(lambda: q.EsoSettings(omega_q=None), "omega_q", id="omega_q None"),
    api(lambda: q.EsoSettings(omega_q=np.array([70.0])), "omega_q", id="omega_q array"),
    api(lambda: q.EsoSettings(omega_q=1e300), "omega_q", id="omega_q overflows gains"),
    api(lambda: q.EsoSettings(omega_psi=-1), "omega_psi", id="omega_psi negative"),
    api(lambda: q.EsoSettings(order_q=4), "order_q", id="order_q 4"),
    api(lambda: q.EsoSettings(order_q=5.0), "order_q", id="order_q 5.0"),
    api(lambda: q.EsoSettings(init="random"), "init", id="eso init unknown"),
    api(lambda: q.EsoSettings(discretization="tustin"), "discretization",
        id="eso discretization unknown"),
    # controllers
    api(lambda: q.FeedbackLinearization(compensate=1), "compensate", id="compensate 1"),
    api(lambda: q.FeedbackLinearization(feedback="oracle"), "feedback", id="feedback unknown"),
    api(lambda: q.FeedbackLinearization(gains={}), "gains", id="gains dict"),
    api(lambda: q.FeedbackLinearization(model={"mass": 1}), "model", id="model dict"),
    api(lambda: CascadedPID(position_bandwidth=0), "position_bandwidth", id="pid bandwidth 0"),
    api(lambda: CascadedPID(attitude_bandwidth="20"), "attitude_bandwidth",
        id="pid bandwidth str"),
    api(lambda: CascadedPID(position_bandwidth=1e200), "position_bandwidth",
        id="pid gains overflow"),
    api(lambda: CascadedPID(max_tilt=2), "max_tilt", id="pid tilt beyond pi/2"),
    api(lambda: CascadedPID(feedforward=1), "feedforward", id="pid feedforward 1"),
    api(lambda: PID_BASE.with_(controller=CascadedPID(attitude_bandwidth=1e6)),
        "attitude_bandwidth", id="pid bandwidth too fast for dt"),
    api(lambda: PID_BASE.with_(initial=q.InitialCondition(thrust=5.0)), "initial thrust",
        id="pid has no initial thrust"),
    api(lambda: q.make_controller("mpc"), "mpc", id="make_controller unknown"),
    api(lambda: q.make_controller(["pid"]), "pid", id="make_controller list"),
    api(lambda: q.make_controller("pid", gains=1), "gains", id="make_controller option"),
    # initial condition
    api(lambda: q.InitialCondition(position=(1, 2)), "position", id="position 2"),
    api(lambda: q.InitialCondition(position=None), "position", id="position None"),
    api(lambda: q.InitialCondition(position=(0, 0, math.nan)), "position z",
        id="position nan"),
    api(lambda: q.InitialCondition(yaw="0"), "yaw", id="yaw str"),
    api(lambda: q.InitialCondition(thrust=-1), "initial thrust", id="thrust negative"),
    api(lambda: q.InitialCondition(thrust=[5.0]), "initial thrust", id="thrust list"),
    # the scenario
    api(lambda: q.Scenario(dt=0), "dt", id="dt zero"),
    api(lambda: q.Scenario(dt=None), "dt", id="dt None"),
    api(lambda: q.Scenario(dt="0.005"), "dt", id="dt str"),
    api(lambda: q.Scenario(dt=[0.005]), "dt", id="dt list"),
    api(lambda: q.Scenario(dt=np.array([0.005])), "dt", id="dt array"),
    api(lambda: q.Scenario(dt=np.zeros((2, 2))), "dt", id="dt matrix, one line"),
    api(lambda: q.Scenario(duration=-1), "duration", id="duration negative"),
    api(lambda: q.Scenario(duration=math.inf), "duration", id="duration inf"),
    api(lambda: q.Scenario(duration=1e300), "more than", id="duration 1e300"),
    api(lambda: q.Scenario(duration=1e-300), "shorter than one step", id="duration 1e-300"),
    api(lambda: q.Scenario(duration=1e308), "duration", id="duration 1e308"),
    api(lambda: q.Scenario(dt=5e-324, duration=1.0), "dt", id="dt 5e-324"),
    api(lambda: q.Scenario(duration=10, dt=0.003), "does not divide", id="dt not dividing"),
    api(lambda: q.Scenario(dt=0.5, duration=1.0, estimator=None,
                           controller=q.FeedbackLinearization(compensate=False)),
        "state-feedback poles", id="dt too large for the gains"),
    api(lambda: q.Scenario(estimator=q.EsoSettings(omega_q=1000)), "omega_q",
        id="dt too large for the eso bandwidth"),
    api(lambda: q.Scenario(record_every=0), "record_every", id="record_every 0"),
    api(lambda: q.Scenario(record_every=2.0), "record_every", id="record_every 2.0"),
    api(lambda: q.Scenario(record_every=10**30), "record_every", id="record_every 1e30"),
    api(lambda: q.Scenario(record=1), "record", id="record 1"),
    api(lambda: q.Scenario(execution="discrete"), "execution", id="execution unknown"),
    api(lambda: q.Scenario(execution="sampled"), "control_rate", id="sampled without rate"),
    api(lambda: q.Scenario(control_rate=500), "control_rate", id="rate in continuous"),
    api(lambda: q.Scenario(execution="sampled", control_rate=0), "control_rate",
        id="rate zero"),
    api(lambda: q.Scenario(execution="sampled", control_rate=-500), "control_rate",
        id="rate negative"),
    api(lambda: q.Scenario(execution="sampled", control_rate="500"), "control_rate",
        id="rate str"),
    api(lambda: q.Scenario(execution="sampled", control_rate=300), "whole number",
        id="rate period not whole steps"),
    api(lambda: q.Scenario(execution="sampled", control_rate=200, measurement_delay=-1),
        "measurement_delay", id="delay negative"),
    api(lambda: q.Scenario(execution="sampled", control_rate=200, measurement_delay=1.5),
        "measurement_delay", id="delay 1.5"),
    api(lambda: q.Scenario(measurement_delay=1), "measurement_delay", id="delay continuous"),
    api(lambda: q.Scenario(controller="sf"), "controller", id="controller str"),
    api(lambda: q.Scenario(estimator={"omega_q": 70}), "estimator", id="estimator dict"),
    api(lambda: q.Scenario(plant={"mass": 1}), "plant", id="plant dict"),
    api(lambda: q.Scenario(reference=q.hover_reference), "reference", id="reference function"),
    api(lambda: q.Scenario(disturbance=None), "disturbance", id="disturbance None"),
    api(lambda: q.Scenario(initial=(0, 0, 0)), "initial", id="initial tuple"),
    api(lambda: q.Scenario(estimator=None), "ESO", id="sf-eso without estimator"),
    api(lambda: q.Scenario(mass=1), "mass", TypeError,
        id="unknown field (TypeError, as for any Python call)"),
    api(lambda: BASE.with_(mass=1), "mass", id="with_ unknown field"),
    api(lambda: BASE.with_(dt=-1), "dt", id="with_ bad dt"),
    # experiment_config
    api(lambda: q.experiment_config("moon"), "experiment", id="experiment unknown"),
    api(lambda: q.experiment_config(None), "experiment", id="experiment None"),
    api(lambda: q.experiment_config("hover", "mpc"), "mpc", id="controller unknown"),
    api(lambda: q.experiment_config("hover", ["sf"]), "controller", id="controller list"),
    api(lambda: q.experiment_config("hover", "sf", bandwidth=3), "bandwidth",
        id="option unknown"),
    api(lambda: q.experiment_config("hover", "pid", feedback="true"), "feedback",
        id="option of another controller"),
    api(lambda: q.experiment_config("hover", reading="literal"), "reading",
        id="reading unknown"),
    api(lambda: q.experiment_config("hover", reading={}), "reading", id="reading dict"),
    api(lambda: q.experiment_config("hover", entry="wind"), "entry", id="entry unknown"),
    api(lambda: q.experiment_config("hover", eso_init="random"), "eso_init",
        id="eso_init unknown"),
    api(lambda: q.experiment_config("hover", "pid", eso_init="random"), "eso_init",
        id="eso_init unknown without an eso"),
    api(lambda: q.experiment_config("hover", eso={"omega_q": 3}), "eso", id="eso dict"),
    api(lambda: q.experiment_config("hover", "sf", eso=0), "eso", id="eso zero"),
    api(lambda: q.experiment_config("hover", estimator={"omega_q": 3}), "estimator",
        id="estimator dict"),
    api(lambda: q.experiment_config("hover", disturbance="paper"), "disturbance",
        id="disturbance str"),
    api(lambda: q.experiment_config("hover", disturbance=0), "disturbance",
        id="disturbance zero is not the paper's"),
    api(lambda: q.experiment_config("hover", execution="sampled", control_rate=math.nan),
        "control_rate", id="rate nan"),
    api(lambda: q.experiment_config("hover", execution="sampled", control_rate=1e308),
        "finite number of steps", id="rate 1e308"),
    # simulate and check_run
    api(lambda: q.simulate({"dt": 0.005}), "Scenario", id="simulate dict"),
    api(lambda: q.simulate(None), "Scenario", id="simulate None"),
    api(lambda: q.simulate(BASE, "euler"), "engine", id="engine unknown"),
    api(lambda: q.simulate(BASE, None), "engine", id="engine None"),
    api(lambda: q.simulate(BASE, progress=5), "progress", id="progress 5"),
    api(lambda: q.simulate(BASE, progress="yes"), "progress", id="progress yes"),
    api(lambda: q.simulate(BASE, memory_budget=0), "memory_budget", id="budget zero"),
    api(lambda: q.simulate(BASE, memory_budget=-1), "memory_budget", id="budget negative"),
    api(lambda: q.simulate(BASE, memory_budget=math.nan), "memory_budget", id="budget nan"),
    api(lambda: q.simulate(BASE, memory_budget="2G"), "memory_budget", id="budget str"),
    api(lambda: q.simulate(BASE, memory_budget=10), "memory budget", id="budget too small"),
    api(lambda: check_run(BASE.with_(execution="sampled", control_rate=500, dt=0.002),
                          "solve_ivp"),
        "solve_ivp", id="solve_ivp sampled"),
    api(lambda: q.simulate(BASE, "solve_ivp", ivp_method="Euler"), "ivp_method",
        id="ivp method unknown"),
    api(lambda: q.simulate(BASE, "solve_ivp", rtol="x"), "rtol", id="rtol str"),
    api(lambda: q.simulate(BASE, "solve_ivp", rtol=-1), "rtol", id="rtol negative"),
    # batches
    api(lambda: q.Batch(BASE, {"n_steps": [1]}), "n_steps", id="batch field unknown"),
    api(lambda: q.Batch(BASE, {"mass": [1]}), "mass", id="batch field without block"),
    api(lambda: q.Batch(BASE, {}), "at least one", id="batch nothing varies"),
    api(lambda: q.Batch(BASE, None), "mapping", id="batch vary None"),
    api(lambda: q.Batch({}, {"plant.mass": [1]}), "Scenario", id="batch base dict"),
    api(lambda: q.Batch(BASE, {"plant.mass": 0.6}), "sequence of values", id="batch scalar"),
    api(lambda: q.Batch(BASE, {"plant.mass": {"a": 1}}), "sequence of values",
        id="batch dict"),
    api(lambda: q.Batch(BASE, {"disturbance.phase": np.zeros((3, 6))}), "disturbance.phase",
        id="batch packed field"),
    api(lambda: q.Batch(BASE, {"plant.mass": []}), "empty", id="batch empty"),
    api(lambda: q.Batch(BASE, {"plant.mass": [0.6, 0.7], "plant.ixx": [0.005]}),
        "different numbers", id="batch lengths differ"),
    api(lambda: q.Batch(PID_BASE, {"controller.gains.k": [None]}), "controller.gains",
        id="batch gains for the pid"),
    api(lambda: q.Batch(BASE, {"rotors.time_constant": [0.02]}), "rotors is None",
        id="batch field of an absent block"),
    api(lambda: q.Batch.replicate(BASE, 10**15), "scenarios fit", id="batch too large"),
    api(lambda: q.run_batch(q.Batch(BASE, {"plant.mass": [0.6, [[0.6]]]})),
        "scenario 1: plant.mass", id="batch wrong shape"),
    api(lambda: q.run_batch(q.Batch(BASE, {"plant.mass": [0.6, math.nan]})),
        "scenario 1: plant.mass", id="batch nan"),
    api(lambda: q.run_batch(q.Batch(BASE, {"plant.mass": [0.6, -1]})),
        "scenario 1: plant.mass", id="batch negative"),
    api(lambda: q.run_batch(q.Batch(BASE, {"plant.ixx": [0.0]})), "plant.ixx",
        id="batch zero inertia"),
    api(lambda: q.run_batch(q.Batch(BASE, {"disturbance.tx.terms[0].frequency": [-1.0]})),
        "frequency", id="batch negative frequency"),
    api(lambda: q.run_batch(q.Batch(BASE, {"plant.mass": ["a", "b"]})), "plant.mass",
        id="batch str"),
    api(lambda: q.run_batch(q.Batch(BASE, {"initial.position": [[0, 0, 0], [0, 0]]})),
        "initial.position", id="batch ragged"),
    api(lambda: q.run_batch(q.Batch(BASE, {"plant.mass": [True]})), "plant.mass",
        id="batch bool"),
    api(lambda: q.run_batch(q.Batch(BASE, {"controller.feedback": ["true", 7]})),
        "scenario 1: controller.feedback", id="batch feedback 7"),
    api(lambda: q.run_batch(q.Batch(BASE, {"controller.gains.k": [[PAPER_K[0]] * 3
                                                                  + [PAPER_K[0][:2]],
                                                                  [[81, -108, 54, 12]] * 3
                                                                  + [PAPER_K[0][:2]]]})),
        "poles", id="batch unstable gains"),
    api(lambda: q.run_batch(q.Batch(BASE, {"dt": [0.005, 0.003]})), "scenario 1: dt",
        id="batch dt not dividing"),
    api(lambda: q.run_batch(q.Batch(BASE, {"estimator.omega_q": [1e4]})), "omega_q",
        id="batch eso bandwidth too fast"),
    api(lambda: q.run_batch(q.Batch(BASE, {"duration": [1e300]})), "duration",
        id="batch duration 1e300"),
    api(lambda: q.Batch.replicate(BASE, 2.5), "whole number", id="replicate 2.5"),
    api(lambda: q.Batch.replicate(BASE, 0), "whole number", id="replicate 0"),
    api(lambda: q.Batch.replicate(BASE, -1), "whole number", id="replicate -1"),
    api(lambda: q.Batch.replicate(BASE, True), "whole number", id="replicate True"),
    api(lambda: q.Batch.replicate({}, 3), "Scenario", id="replicate a dict"),
    api(lambda: q.run_batch(q.Batch.replicate(BASE, 2), chunk=0), "chunk", id="chunk 0"),
    api(lambda: q.run_batch(q.Batch.replicate(BASE, 2), chunk=-1), "chunk", id="chunk -1"),
    api(lambda: q.run_batch(q.Batch.replicate(BASE, 2), chunk=2.5), "chunk", id="chunk 2.5"),
    api(lambda: q.run_batch(q.Batch.replicate(BASE, 2), chunk=True), "chunk",
        id="chunk True"),
    api(lambda: q.run_batch(q.Batch.replicate(BASE, 2), progress=5), "progress",
        id="batch progress 5"),
    api(lambda: q.run_batch(q.Batch.replicate(BASE, 2), progress="yes"), "progress",
        id="batch progress yes"),
    api(lambda: q.run_batch(BASE), "Batch", id="run_batch a scenario"),
    # analysis and comparison
    api(lambda: importlib.import_module("quadeso.compare").ranking([], "hover", "speed"),
        "unknown metric 'speed'; known: iae", id="ranking unknown metric"),
    api(lambda: importlib.import_module("quadeso.compare").format_ranking([], ["ise", "x"]),
        "unknown metric 'x'", id="format_ranking unknown metric"),
    api(lambda: importlib.import_module("quadeso.compare").cases_of(["hover"], -1.0),
        "omega_q", id="compare negative omega_q"),
    api(lambda: (lambda c: c.plan(["sf", "sf-eso"], c.cases_of(["hover"], 1000.0),
                                  skip_refused=True))(importlib.import_module("quadeso.compare")),
        "omega_q = 1000 rad/s is refused for sf-eso", id="compare bandwidth the ESO refuses"),
    api(lambda: (lambda c: c.plan(["sf", "nope"], c.cases_of(["hover"]), skip_refused=True))(
        importlib.import_module("quadeso.compare")), "unknown controller 'nope'",
        id="compare unknown controller"),
    api(lambda: q.StateFeedbackGains.from_poles([-1 + 1j, -2, -3, -4], [-1, -2]),
        "not closed under conjugation", id="pole without its conjugate"),
    api(lambda: q.StateFeedbackGains.from_poles([-1e50, -2e50, -3e50, -4e50], [-1, -2]),
        "cannot be placed in double precision", id="poles at -1e50"),
    api(lambda: q.StateFeedbackGains.from_poles([-1e50, -2, -3, -4], [-1, -2]),
        "[-1e+50, -2, -3, -4] cannot be placed", id="poles -1e50 with -2"),
    api(lambda: q.StateFeedbackGains.from_poles([-1, -2, -3, -4], [-1e154, -2e154]),
        "cannot be placed", id="yaw poles at -1e154"),
    # python api
    api(lambda: importlib.import_module("quadeso.turbulence").Dryden(length=(1e-300, 1, 1)),
        "'length' u [m] must be between 0.001 and 1e+06 m", id="dryden length 1e-300"),
    api(lambda: importlib.import_module("quadeso.turbulence").Dryden(sigma=(1e200, 1, 1)),
        "'sigma' u [m/s] must be between 0 and 100 m/s", id="dryden sigma 1e200"),
    api(lambda: importlib.import_module("quadeso.turbulence").discretize(
        importlib.import_module("quadeso.turbulence").Dryden(sigma=(1, 1, 1),
                                                             length=(1e-3, 1, 1)), 5.0, 0.005),
        "L >= 0.0025 m", id="dryden length too short for the step"),
    api(lambda: q.experiment_config("hover", eso=q.EsoSettings(init="measurement"),
                                    eso_init="true"),
        "eso_init = 'true' contradicts the ESO's init 'measurement'", id="eso init conflict"),
    api(lambda: q.experiment_config("hover", disturbance=q.Disturbance(
        entry="linearized-input"), entry="force"), "entry = 'force' contradicts",
        id="disturbance entry conflict"),
    api(lambda: q.Scenario(dt=np.float64(np.float32(0.005)), duration=50.0),
        "dt = 0.004999999888241291 s", id="float32 step as a double"),
    api(lambda: q.simulate(BASE).signals.block("bogus"), "no block 'bogus'; the table's "
        "blocks: plant, control", KeyError, id="signals unknown block"),
    api(lambda: q.simulate(BASE).signals[0:10], "signals are looked up by name", TypeError,
        id="signals sliced"),
    api(lambda: q.simulate(BASE).eso_states(4), "axis must be one of 0 (x)",
        id="eso_states axis 4"),
    api(lambda: q.simulate(BASE).eso_states(-1), "axis must be one of 0 (x)",
        id="eso_states axis -1"),
    api(lambda: q.simulate(BASE, "solve_ivp", max_evaluations=0), "max_evaluations",
        id="solve_ivp budget 0"),
    api(lambda: q.simulate(BASE, "solve_ivp", max_evaluations=100),
        "budget of 100 right-hand-side evaluations",
        EvaluationBudgetError,
        id="solve_ivp budget used up"),
    # scenario files and reports
    api(lambda: importlib.import_module("quadeso.scenario_file").loads_scenario(
        '[controller]\nkind = "pid"\n[estimator]\nomega_q = 40.0\n', "f.toml"),
        "f.toml:3: estimator: controller PID reads no estimator", id="file pid with an eso"),
    api(lambda: importlib.import_module("quadeso.scenario_file").loads_scenario(
        'estimator = { omega_q = 40.0 }\n[controller]\nkind = "lqr"\n', "f.toml"),
        "f.toml:1: estimator: controller LQR reads no estimator", id="file lqr with an eso"),
    api(lambda: importlib.import_module("quadeso.scenario_file").loads_scenario(
        '[controller]\nkind = "dfl"\ncompensate = false\n[estimator]\n', "f.toml"),
        "f.toml:4: estimator: controller SF reads no estimator", id="file sf with an eso"),
    api(lambda: importlib.import_module("quadeso.scenario_file").loads_scenario(
        '[estimator]\ndiscretization = "zoh"\n', "f.toml"),
        "f.toml:2: estimator.discretization: ESO discretization 'zoh' is for sampled execution",
        id="file continuous zoh"),
    api(lambda: importlib.import_module("quadeso.scenario_file").loads_scenario(
        "a = " + "[" * 10**5 + "]" * 10**5, "f.toml"),
        "f.toml:1: nested deeper than 32 levels", id="file nested arrays"),
    api(lambda: importlib.import_module("quadeso.scenario_file").loads_scenario(
        "a" + ".a" * 2000 + " = 1\n", "f.toml"),
        "f.toml:1: nested deeper than 32 levels", id="file long dotted key"),
    api(lambda: importlib.import_module("quadeso.scenario_file").parse_json(
        '{"a": ' * 10**5 + "1" + "}" * 10**5, "r.json"),
        "r.json:1: nested deeper than 32 levels", id="json nested objects"),
    api(lambda: q.load_scenario("/dev/zero"), "/dev/zero: the scenario file is larger than "
        "4 MiB", id="file without end"),
]


def test_the_api_corpus_is_large_enough():
    assert len(API_CASES) >= 60


@pytest.mark.parametrize("call,exc,needle", API_CASES)
def test_bad_api_call_is_refused_with_the_field_named(call, exc, needle):
    try:
        call()
    except Exception as err:  # the exact type is checked below
        error = err
    else:
        pytest.fail("accepted")
    assert type(error) is exc, repr(error)
    message = str(error)
    assert needle in message
    assert message.strip() and "\n" not in message


# --------------------------------------------------------------------------------------------
# Valid calls with numpy scalars
# --------------------------------------------------------------------------------------------

def test_numpy_scalars_are_accepted_and_stored_as_python_numbers():
    plant = q.QuadrotorParams(np.float32(1.2), np.float64(0.01), 0.01, np.float32(0.02),
                              gravity=np.int64(10))
    assert type(plant.mass) is float and plant.mass == pytest.approx(1.2, rel=1e-7)
    assert type(plant.gravity) is float and plant.gravity == 10.0
    eso = q.EsoSettings(omega_q=np.float32(40.0), order_q=np.int64(6),
                        omega_psi=np.float64(5.0))
    assert (type(eso.omega_q), type(eso.order_q), type(eso.omega_psi)) == (float, int, float)
    pid = CascadedPID(position_bandwidth=np.float32(2.5), max_tilt=np.float64(1.0))
    assert type(pid.position_bandwidth) is float and type(pid.max_tilt) is float
    sine = Sine(np.float32(1.5), np.int64(2), np.float64(0.25))
    assert (sine.amplitude, sine.frequency, sine.phase) == (1.5, 2.0, 0.25)
    assert type(Channel(np.float32(0.5)).offset) is float
    np.testing.assert_allclose(q.eso_gains(np.int64(3), np.float32(2.0)), [6.0, 12.0, 8.0])


def test_numpy_arrays_are_accepted_where_sequences_are_expected():
    gains = q.StateFeedbackGains.from_k([np.array(PAPER_K[0], dtype=float)] * 3
                                        + [np.array([6, 9])])
    assert gains == q.PAPER_GAINS
    initial = q.InitialCondition(position=np.array([1.0, 2.0, 3.0]), yaw=np.float32(0.5))
    assert initial.position == (1.0, 2.0, 3.0) and initial.yaw == 0.5
    assert q.hover_reference(position=np.array([1, -1, 2]))(0.0).tolist() == [1, -1, 2, 0]
    assert q.constant_disturbance(force=np.array([1.0, 0.0, 0.0])).tx.offset == 1.0


def test_a_scenario_of_numpy_scalars_runs():
    sc = q.experiment_config("hover", "sf-eso", dt=np.float64(0.005), duration=np.int64(1),
                             record_every=np.int64(50),
                             plant=q.QuadrotorParams(np.float32(0.6), 0.005796, 0.005796,
                                                     0.010296))
    assert (type(sc.dt), type(sc.duration), type(sc.record_every)) == (float, float, int)
    res = q.simulate(sc)
    assert res.ok and len(res.t) == 200 // 50 + 1
    assert all(math.isfinite(v) for v in res.metrics.iae.values())


def test_an_exactly_representable_float32_step_divides_the_duration():
    sc = q.Scenario(dt=np.float32(0.015625), duration=np.float32(0.0625))
    assert sc.n_steps == 4


def test_numpy_integers_size_batches_and_chunks():
    batch = q.Batch.replicate(BASE, np.int64(3))
    assert len(batch) == 3
    out = q.run_batch(batch, chunk=np.int64(2))
    assert out.status.tolist() == ["ok"] * 3
    assert np.isfinite(out.iae).all()
