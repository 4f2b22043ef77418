"""Scenario files: round trips, refusals that name file, line and key, shipped files, `run`."""

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import quadeso
from quadeso.actuators import Frame, reference_rotors
from quadeso.blocks.control import CONTROLLERS, ControllerPreset
from quadeso.blocks.control.base import ControllerParams
from quadeso.blocks.control.dfl import Feedback, FeedbackLinearization
from quadeso.blocks.control.pid import CascadedPID
from quadeso.blocks.estimation import Discretization, EsoInit, EsoSettings
from quadeso.cli import main
from quadeso.design import StateFeedbackGains
from quadeso.disturbances import Disturbance, DisturbanceEntry
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.params import QuadrotorParams
from quadeso.references import Reference
from quadeso.scenario import Execution, InitialCondition, Payload, PlantModel, Scenario
from quadeso.scenario_file import (
    MAX_FILE_BYTES,
    MAX_NESTING,
    controller_kinds,
    dump_scenario,
    embedded_scenario,
    key_lines,
    load_scenario,
    loads_scenario,
    parse_json,
    parse_toml,
    preset_files,
    provenance,
    read_text,
    scenario_comment,
    scenario_from_dict,
    scenario_to_dict,
    unused_setting,
    write_scenario,
)
from quadeso.sensors import Sensors
from quadeso.signals import Channel, Sine
from quadeso.study import load_study
from quadeso.turbulence import Dryden
from quadeso.wind import Gust, Wind

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

# ------------------------------------------------------------------------------------------
# Round trips


PAPER_RUNS = [(e, c) for e in ("hover", "circle") for c in ("sf", "sf-eso")]
REALISTIC_RUNS = [(e, c) for e in ("hover", "circle") for c in ("sf", "sf-eso", "pid")]


@pytest.mark.parametrize("experiment,controller", PAPER_RUNS)
def test_paper_runs_round_trip_through_a_file(experiment, controller, tmp_path):
    sc = experiment_config(experiment, controller)
    path = write_scenario(sc, tmp_path / "run.toml", "a comment\nof two lines")
    assert path.read_text().startswith("# a comment\n# of two lines\n")
    assert load_scenario(path) == sc


@pytest.mark.parametrize("experiment,controller", REALISTIC_RUNS)
def test_realistic_preset_round_trips(experiment, controller):
    sc = experiment_config(experiment, controller, conditions="realistic")
    assert sc.rotors is not None and sc.sensors is not None and sc.wind.turbulence is not None
    assert loads_scenario(dump_scenario(sc)) == sc


def _channel(rng, n_max=3):
    terms = tuple(Sine(rng.normal(), rng.uniform(0, 5), rng.uniform(-3, 3))
                  for _ in range(rng.integers(0, n_max + 1)))
    return Channel(offset=float(rng.normal()), terms=terms)


def _maybe(rng, value):
    return value if rng.random() < 0.5 else None


def random_scenario(rng) -> Scenario:
    """A valid scenario with non-default values in every block."""
    plant = QuadrotorParams(*rng.uniform(0.3, 1.5, 1), *rng.uniform(0.004, 0.02, 3),
                            gravity=float(rng.uniform(9.7, 9.9)))
    sampled = rng.random() < 0.5
    if rng.random() < 0.5:
        k = [tuple(float(v) for v in np.poly(-rng.uniform(1, 5, r))[1:][::-1])
             for r in (4, 4, 4, 2)]
        ctrl = FeedbackLinearization(
            compensate=bool(rng.random() < 0.5),
            gains=StateFeedbackGains.from_k(k),
            feedback=Feedback.ESTIMATED if sampled else rng.choice(list(Feedback)),
            reference_feedforward=bool(rng.random() < 0.5),
            model=_maybe(rng, QuadrotorParams(*rng.uniform(0.004, 1.0, 4))))
    else:
        ctrl = CascadedPID(position_bandwidth=float(rng.uniform(1, 4)),
                           attitude_bandwidth=float(rng.uniform(10, 30)),
                           yaw_bandwidth=float(rng.uniform(1, 4)),
                           max_tilt=float(rng.uniform(0.2, 1.4)),
                           feedforward=bool(rng.random() < 0.5),
                           model=_maybe(rng, QuadrotorParams(*rng.uniform(0.004, 1.0, 4))))
    estimator = EsoSettings(
        omega_q=float(rng.uniform(5, 60)), order_q=int(rng.integers(5, 8)),
        omega_psi=_maybe(rng, float(rng.uniform(5, 60))), order_psi=int(rng.integers(3, 6)),
        init=EsoInit.MEASUREMENT if sampled else rng.choice([EsoInit.ZERO,
                                                             EsoInit.MEASUREMENT]),
        # a file may choose the discretization only where it acts: sampled execution
        discretization=(rng.choice(list(Discretization)) if sampled
                        else Discretization.EULER),
        ramp_time=float(rng.uniform(0, 1)), ramp_start=float(rng.uniform(0.05, 1)),
        d_limit=_maybe(rng, float(rng.uniform(1, 100))))
    if not ctrl.needs_estimator:  # a file may not hold an estimator its controller ignores
        estimator = None
    fields = {}
    if sampled:
        rate = float(rng.choice([200.0, 250.0, 500.0]))
        fields.update(execution=Execution.SAMPLED, control_rate=rate, dt=1.0 / rate / 2,
                      measurement_delay=int(rng.integers(0, 3)))
        fields["sensors"] = Sensors(
            position_noise=float(rng.uniform(0, 0.01)), position_rate=_maybe(rng, rate / 2),
            attitude_noise=float(rng.uniform(0, 0.01)), attitude_rate=_maybe(rng, rate),
            gyro_noise=float(rng.uniform(0, 0.01)),
            gyro_bias=tuple(float(v) for v in rng.normal(0, 0.01, 3)), gyro_rate=None)
        fields["wind"] = Wind(
            mean=tuple(float(v) for v in rng.normal(0, 3, 3)),
            drag_linear=tuple(float(v) for v in rng.uniform(0, 0.3, 3)),
            drag_quadratic=tuple(float(v) for v in rng.uniform(0, 0.03, 3)),
            turbulence=_maybe(rng, Dryden(altitude=float(rng.uniform(0, 100)),
                                          wind_speed_20ft=float(rng.uniform(0, 10)),
                                          sigma=_maybe(rng, (0.1, 0.2, 0.3)),
                                          length=_maybe(rng, (10.0, 20.0, 30.0)))),
            gusts=tuple(Gust(float(rng.uniform(0, 5)), float(rng.uniform(0.1, 2)),
                             tuple(float(v) for v in rng.normal(0, 2, 3)))
                        for _ in range(rng.integers(0, 3))))
        fields["rotors"] = dataclasses.replace(
            reference_rotors(), frame=rng.choice(list(Frame)),
            arm_length=float(rng.uniform(0.1, 0.3)), speed_max=2000.0,
            time_constant=float(rng.uniform(0, 0.05)))
        fields["payload"] = _maybe(rng, Payload(float(rng.uniform(0.01, 0.2)),
                                                float(rng.uniform(0, 5))))
    else:
        fields["dt"] = 0.002
    duration = fields["dt"] * int(rng.integers(100, 1000)) * 4
    return Scenario(
        controller=ctrl, estimator=estimator, plant=plant,
        reference=Reference(*(_channel(rng) for _ in range(4))),
        disturbance=Disturbance(*(_channel(rng) for _ in range(3)), Channel(), Channel(),
                                _channel(rng), entry=DisturbanceEntry.FORCE),
        initial=InitialCondition(tuple(float(v) for v in rng.normal(size=3)),
                                 float(rng.normal()), _maybe(rng, float(rng.uniform(1, 10)))),
        duration=duration, record_every=int(rng.integers(1, 5)),
        record=bool(rng.random() < 0.5), plant_model=rng.choice(list(PlantModel)),
        seed=int(rng.integers(0, 2**62)), **fields)


def test_random_scenarios_round_trip():
    rng = np.random.default_rng(2026)
    made = 0
    kinds = set()
    while made < 60:
        try:
            sc = random_scenario(rng)
        except ConfigError:  # a draw the scenario refuses (e.g. an unstable ESO step)
            continue
        made += 1
        kinds.add((type(sc.controller).__name__, sc.execution, sc.rotors is not None))
        text = dump_scenario(sc)
        back = loads_scenario(text)
        assert back == sc
        assert dump_scenario(back) == text
        assert scenario_from_dict(scenario_to_dict(sc)) == sc
    assert len(kinds) >= 3


def test_left_out_keys_take_the_records_defaults():
    sc = loads_scenario('estimator = "none"\n[controller]\nkind = "pid"\n'
                        '[plant]\nmass = 0.7\nixx = 0.01\niyy = 0.01\nizz = 0.02\n')
    assert sc == Scenario(controller=CascadedPID(), estimator=None,
                          plant=QuadrotorParams(0.7, 0.01, 0.01, 0.02))
    assert loads_scenario("") == Scenario()
    assert loads_scenario("[estimator]\nomega_q = 50\n").estimator == EsoSettings(omega_q=50.0)


@pytest.mark.parametrize("controller", list(CONTROLLERS))
@pytest.mark.parametrize("conditions", ["ideal", "realistic"])
def test_every_registered_controller_round_trips(controller, conditions):
    if controller == "sf-ldo" and conditions == "realistic":
        # the one pair refused by design: the LDO needs the true state
        with pytest.raises(ConfigError, match="LDO needs the true full state"):
            experiment_config("circle", controller, conditions=conditions)
        return
    sc = experiment_config("circle", controller, conditions=conditions)
    assert loads_scenario(dump_scenario(sc)) == sc


def test_enums_are_written_by_value_and_none_as_the_string_none():
    text = dump_scenario(experiment_config("hover", "sf"))
    assert 'execution = "continuous"' in text and 'feedback = "true"' in text
    assert 'estimator = "none"' in text and 'thrust = "none"' in text


# ------------------------------------------------------------------------------------------
# Controllers come from the registry


def test_controller_kinds_are_the_registered_controllers():
    kinds = controller_kinds()
    assert kinds["dfl"] is FeedbackLinearization and kinds["pid"] is CascadedPID
    made = {type(preset.make()[0]) for preset in CONTROLLERS.values()}
    assert set(kinds.values()) == made


NAME = "test-gain"  # the block "module" of the controller below


@dataclasses.dataclass(frozen=True, slots=True)
class GainController(ControllerParams):
    MODULE: ClassVar[str] = __name__
    gain: float = 1.0
    axes: tuple[int, ...] = (0, 1)

    def __post_init__(self):
        if self.gain <= 0:
            raise ConfigError(f"gain must be > 0, got {self.gain}")

    @property
    def label(self):
        return "GAIN"


def test_a_newly_registered_controller_is_read_and_written_without_other_changes(monkeypatch):
    preset = ControllerPreset("gain", "test", lambda **o: (GainController(**o), None), ())
    monkeypatch.setitem(CONTROLLERS, "gain", preset)
    controller_kinds.cache_clear()
    try:
        sc = Scenario(controller=GainController(gain=2.5, axes=(3,)), estimator=None)
        text = dump_scenario(sc)
        assert 'kind = "test-gain"' in text
        assert loads_scenario(text) == sc
        with pytest.raises(ConfigError, match=r"^f\.toml:\d+: controller\.gain: gain must be"):
            loads_scenario(text.replace("gain = 2.5", "gain = -1.0"), "f.toml")
    finally:
        monkeypatch.undo()
        controller_kinds.cache_clear()
    with pytest.raises(ConfigError, match=r"controller\.kind: must be one of"):
        loads_scenario(text)


# ------------------------------------------------------------------------------------------
# Refusals: file, line, dotted key


def _line_of(text: str, needle: str) -> int:
    index = text.index(needle)
    return text.count("\n", 0, index) + 1


SF_ESO = dump_scenario(experiment_config("hover", "sf-eso"))
REALISTIC = dump_scenario(experiment_config("hover", "sf-eso", conditions="realistic"))
BASES = {"sf-eso": SF_ESO, "realistic": REALISTIC}


@pytest.mark.parametrize("base,old,new,key,words", [
    # bad values, each refused by its own record
    ("sf-eso", "omega_q = 70.0", "omega_q = -5.0", "estimator.omega_q", "must be > 0"),
    ("sf-eso", "mass = 0.6", "mass = 0.0", "plant.mass", "must be > 0"),
    ("sf-eso", "order_q = 5", "order_q = 12", "estimator.order_q", "between 5"),
    ("sf-eso", "thrust = \"none\"", "thrust = -1.0", "initial.thrust", "must be >= 0"),
    ("sf-eso", "dt = 0.005", "dt = 0.0049", "dt", "does not divide"),
    ("sf-eso", "frequency = 0.5, phase", "frequency = -0.5, phase",
     "disturbance.tx.terms[0].frequency", "must be >= 0"),
    ("realistic", "speed_min = 100.0", "speed_min = 900.0", "rotors.speed_min",
     "must be < rotor parameter 'speed_max'"),
    ("realistic", "altitude = 2.0", "altitude = 5000.0", "wind.turbulence.altitude", "<= 304.8"),
    ("realistic", "position_rate = 100.0", "position_rate = 300.0", "sensors.position_rate",
     "must divide the control rate"),
    # wrong types
    ("sf-eso", "omega_q = 70.0", "omega_q = \"fast\"", "estimator.omega_q", "must be a number"),
    ("sf-eso", "record = true", "record = 1", "record", "True or False"),
    ("sf-eso", "record_every = 1", "record_every = 1.5", "record_every", "whole number"),
    ("sf-eso", "compensate = true", "compensate = \"yes\"", "controller.compensate",
     "True or False"),
    ("sf-eso", "yaw = 1.5707963267948966", "yaw = [1.0]", "initial.yaw", "must be a number"),
    ("sf-eso", 'execution = "continuous"', 'execution = "fast"', "execution", "must be one of"),
    ("sf-eso", 'init = "zero"', 'init = "oracle"', "estimator.init", "must be one of"),
    ("sf-eso", 'omega_psi = "none"', 'omega_psi = "nothing"', "estimator.omega_psi",
     "or 'none'"),
    ("sf-eso", 'kind = "dfl"', 'kind = "mpc"', "controller.kind", "must be one of ['dfl', 'pid'"),
    ("sf-eso", 'payload = "none"', "payload = 3", "payload", "must be a table"),
    ("sf-eso", "position = [\n    0.0,\n    0.0,\n    0.0,\n]", "position = 1.0",
     "initial.position", "must be an array"),
    # unknown keys, at every depth
    ("sf-eso", "omega_q = 70.0", "omega_q = 70.0\nomega_qq = 3.0", "estimator.omega_qq",
     "unknown key; EsoSettings has kind, omega_q"),
    ("sf-eso", "duration = 50.0", "duration = 50.0\nbogus = 1", "bogus", "unknown key"),
    ("sf-eso", "[plant]", "[plantt]", "plantt", "unknown key; Scenario has controller"),
    ("sf-eso", "amplitude = 5.0, frequency = 0.5,", "amplitude = 5.0, freq = 0.5,",
     "disturbance.tx.terms[0].freq", "unknown key; Sine has amplitude"),
    ("realistic", "wind_speed_20ft", "wind_speed", "wind.turbulence.wind_speed", "unknown key"),
    # cross-block checks of the scenario name the key they are about
    ("sf-eso", "dt = 0.005", "dt = 0.05", "dt", "too large"),
    ("sf-eso", 'execution = "continuous"', 'execution = "sampled"', "execution",
     "needs a control_rate"),
    ("realistic", 'feedback = "estimated"', 'feedback = "true"', "controller.feedback",
     "oracle"),
])
def test_refusals_name_file_line_and_key(base, old, new, key, words, tmp_path):
    base = BASES[base]
    assert old in base, old
    text = base.replace(old, new, 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    line = _line_of(text, new.splitlines()[-1])
    assert message.startswith(f"{path}:{line}: {key}: "), message
    assert words in message
    assert "\n" not in message


def test_a_missing_required_key_is_named_with_its_table():
    text = "[plant]\nmass = 0.6\nixx = 0.005\n"
    with pytest.raises(ConfigError, match=r"^f\.toml:1: plant: missing iyy, izz"):
        loads_scenario(text, "f.toml")
    with pytest.raises(ConfigError, match=r"^f\.toml:1: controller: needs kind = one of"):
        loads_scenario("[controller]\ncompensate = true\n", "f.toml")


def test_not_toml_and_no_file_are_config_errors(tmp_path):
    bad = tmp_path / "x.toml"
    bad.write_text("duration = 50.0\ndt = = 0.005\n")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(bad))}:2: not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario(tmp_path / "missing.toml")


def test_key_lines_follow_tables_arrays_inline_tables_and_strings():
    text = """# comment [not.a.table]
a = 1
"b.c" = 2
s = '''
[not.a.header]
x = 3'''
d.e = { f = 1, g = [1, 2] }
arr = [
  [1, 2],
  { h = 4 },
]

[t]
k = "v # not a comment"
[[t.list]]
m = 1
[[t.list]]
m = 2
[t.list.sub]
n = 3
"""
    lines = key_lines(text)
    assert lines["a"] == 2 and lines["b.c"] == 3 and lines["s"] == 4
    assert "not" not in lines and "x" not in lines
    assert lines["d.e"] == 7 and lines["d.e.f"] == 7 and lines["d.e.g[1]"] == 7
    assert lines["arr[0]"] == 9 and lines["arr[1].h"] == 10
    assert lines["t"] == 13 and lines["t.k"] == 14
    assert lines["t.list[0].m"] == 16 and lines["t.list[1].m"] == 18
    assert lines["t.list[1].sub.n"] == 20


# ------------------------------------------------------------------------------------------
# Shipped files and `quadeso run`


def test_the_shipped_files_are_the_presets_with_a_comment_header():
    presets = preset_files()
    assert {p.stem for p in SCENARIOS.glob("*.toml")} == set(presets)
    assert {"hover_sf", "hover_sf-eso", "circle_sf", "circle_sf-eso",
            "hover_sf-eso_realistic", "circle_sf-eso_realistic"} <= set(presets)
    for stem, (scenario, _) in presets.items():
        path = SCENARIOS / f"{stem}.toml"
        assert path.read_text().startswith(f"# {stem}: Experiment "), stem
        assert load_scenario(path) == scenario, stem
    assert presets["hover_sf-eso"][0] == experiment_config("hover", "sf-eso")
    assert presets["circle_sf_realistic"][0] == experiment_config("circle", "sf",
                                                                  conditions="realistic")


def test_run_of_the_shipped_file_gives_the_iae_of_reproduce(tmp_path, capsys):
    assert main(["reproduce", "--no-figures", "--no-csv", "--out", str(tmp_path)]) == 0
    tables = json.loads((tmp_path / "tables.json").read_text())
    capsys.readouterr()
    assert main(["run", str(SCENARIOS / "hover_sf-eso.toml"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["iae"] == tables["hover"]["SF-ESO"]
    # and tables.json carries every run's scenario and the version
    assert tables["quadeso_version"] == quadeso.__version__
    for e, c in PAPER_RUNS:
        assert embedded_scenario(tmp_path / "tables.json", run=f"{e}_{c}") == \
            experiment_config(e, c)


def test_run_writes_results_that_carry_their_scenario(tmp_path, capsys):
    sc = experiment_config("circle", "sf-eso", duration=2.0, record_every=4)
    path = write_scenario(sc, tmp_path / "short.toml")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0
    assert "wrote short.json, short.csv" in capsys.readouterr().out
    csv_text = (out / "short.csv").read_text()
    assert csv_text.startswith(f"# quadeso {quadeso.__version__}\n")
    assert embedded_scenario(out / "short.csv") == sc
    data = json.loads((out / "short.json").read_text())
    assert data["quadeso_version"] == quadeso.__version__ and data["status"] == "ok"
    assert embedded_scenario(out / "short.json") == sc
    table = np.loadtxt(out / "short.csv", delimiter=",", skiprows=csv_text.count("\n#") + 2)
    assert table.shape[0] == 2 / 0.005 / 4 + 1
    # a result file runs again and gives the same numbers
    assert main(["run", str(out / "short.csv"), "--json"]) == 0
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert again["iae"] == data["metrics"]["iae"]
    assert all(math.isfinite(v) for v in again["iae"].values())


def test_run_without_time_series_writes_json_only(tmp_path, capsys):
    sc = experiment_config("hover", "sf", duration=2.0, record=False)
    path = write_scenario(sc, tmp_path / "m.toml")
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 0
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["m.json"]


def test_run_refuses_a_bad_file_in_one_line_with_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(SF_ESO.replace("omega_q = 70.0", "omega_q = 0.0"))
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    line = _line_of(path.read_text(), "omega_q = 0.0")
    assert err == [f"quadeso run: error: {path}:{line}: estimator.omega_q: ESO omega_q must "
                   f"be > 0 [rad/s], got 0.0"]
    assert main(["run", str(tmp_path / "none.toml")]) == 2
    assert "no such scenario file" in capsys.readouterr().err


def test_interpretations_json_carries_every_runs_scenario(tmp_path, capsys, monkeypatch):
    import quadeso.reproduce as reproduce

    table = reproduce.interpretation_table
    monkeypatch.setattr(reproduce, "interpretation_table",
                        lambda **options: table(**options, duration=2.0))
    assert main(["interpretations", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "interpretations.json").read_text())
    assert data["quadeso_version"] == quadeso.__version__
    first = data["rows"][0]
    sc = scenario_from_dict(first["scenarios"]["hover_sf-eso"])
    assert sc == experiment_config("hover", "sf-eso", feedback=first["feedback"],
                                   entry=first["entry"], eso_init=first["eso_init"],
                                   duration=2.0)
    assert scenario_from_dict(data["rows"][-1]["scenarios"]["circle_sf"]).initial.thrust == 0.0


# ------------------------------------------------------------------------------------------
# Nothing a file says goes unused


def _one_line_refusal(argv, capsys, words, folder=None):
    """``quadeso ARGV`` exits 2 with one line on stderr holding ``words``, nothing else."""
    before = sorted(folder.rglob("*")) if folder is not None else None
    assert main(argv) == 2
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"quadeso {argv[0]}: error: "), err
    assert all(w in lines[0] for w in words), lines[0]
    assert out == "" and "Traceback" not in err
    if folder is not None:
        assert sorted(folder.rglob("*")) == before
    return lines[0]


# Controllers that read no estimator, as their presets (which give them none) and the CLI
# (which refuses --omega-q for them) say.
NO_ESTIMATOR = [
    ('kind = "pid"', "PID"),
    ('kind = "lqr"', "LQR"),
    ('kind = "se3"', "SE3"),
    ('kind = "adrc"', "ADRC"),
    ('kind = "dfl"\ncompensate = false', "SF"),
    ('kind = "dfl"\ncompensate = false\nfeedback = "nominal"', "SF"),
]


@pytest.mark.parametrize("controller,label", NO_ESTIMATOR)
def test_an_estimator_for_a_controller_that_reads_none_is_refused(controller, label, tmp_path):
    text = f"duration = 1.0\n\n[controller]\n{controller}\n\n[estimator]\nomega_q = 30.0\n"
    path = tmp_path / "f.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    line = _line_of(text, "[estimator]")
    assert str(info.value).startswith(
        f"{path}:{line}: estimator: controller {label} reads no estimator, so this ESO "
        f"would run unused; leave the estimator out or write estimator = \"none\""), info.value
    # the same file without the estimator, or with estimator = "none", has none
    for fixed in (text.split("[estimator]")[0], f'estimator = "none"\n{text.split("[")[0]}'
                  f'[controller]\n{controller}\n'):
        assert loads_scenario(fixed).estimator is None
    # an inline table is refused the same way
    inline = f'estimator = {{ omega_q = 30.0 }}\n[controller]\n{controller}\n'
    with pytest.raises(ConfigError, match=r"^g\.toml:1: estimator: "):
        loads_scenario(inline, "g.toml")
    if label == "SF":  # the LDO too (for PID and the others its own check refuses it first)
        with pytest.raises(ConfigError, match="so this LDO would run unused"):
            loads_scenario(inline.replace("omega_q = 30.0", 'kind = "ldo"'))


@pytest.mark.parametrize("controller", ["sf-eso", "sf-eso-ff", "sf-ldo"])
def test_an_estimator_the_controller_reads_is_kept(controller):
    sc = experiment_config("hover", controller)
    assert loads_scenario(dump_scenario(sc)) == sc
    sf = experiment_config("hover", "sf", feedback="estimated")  # SF on the ESO's estimates
    assert sf.estimator is not None and loads_scenario(dump_scenario(sf)) == sf


def test_a_file_and_the_command_line_refuse_an_estimator_for_the_pid_alike(tmp_path, capsys):
    path = tmp_path / "pid.toml"
    path.write_text('duration = 0.05\n[controller]\nkind = "pid"\n[estimator]\nomega_q = 40.0\n')
    flag = _one_line_refusal(["simulate", "--controller", "pid", "--omega-q", "40",
                              "--duration", "0.05"], capsys, ["pid has none"])
    file = _one_line_refusal(["run", str(path), "--out", str(tmp_path / "out")], capsys,
                             [f"{path}:4: estimator: controller PID reads no estimator"],
                             tmp_path)
    assert "SF-ESO, SF-LDO, or SF with" in flag and "SF-ESO, SF-LDO, or SF with" in file


def test_a_result_carries_the_scenario_as_it_ran(tmp_path):
    # From Python a PID may run beside an unused ESO; its results give that scenario back.
    sc = Scenario(controller=CascadedPID(), duration=1.0)
    assert sc.estimator is not None
    assert unused_setting(sc) == ("estimator", unused_setting(sc)[1])
    (tmp_path / "r.json").write_text(json.dumps(provenance(sc)))
    (tmp_path / "r.csv").write_text(scenario_comment(sc) + "t\n0.0\n")
    assert embedded_scenario(tmp_path / "r.json") == sc
    assert embedded_scenario(tmp_path / "r.csv") == sc
    with pytest.raises(ConfigError, match="reads no estimator"):
        loads_scenario(dump_scenario(sc))


@pytest.mark.parametrize("estimator", ['kind = "linear-eso"', 'kind = "ldo"'])
def test_a_discretization_under_continuous_execution_is_refused(estimator, tmp_path):
    label = "LDO" if "ldo" in estimator else "ESO"
    text = f'duration = 1.0\n[estimator]\n{estimator}\ndiscretization = "zoh"\n'
    with pytest.raises(ConfigError) as info:
        loads_scenario(text, "f.toml")
    assert str(info.value) == (
        f"f.toml:4: estimator.discretization: {label} discretization 'zoh' is for sampled "
        f"execution (the observer's own step at the control rate); continuous execution "
        f"integrates the {label} with the plant: leave discretization 'euler' or give a "
        f"control_rate")
    # the default, as every written file has it, and any value in sampled execution are read
    assert loads_scenario(text.replace('"zoh"', '"euler"')).estimator.discretization is \
        Discretization.EULER
    sampled = ('execution = "sampled"\ncontrol_rate = 500.0\ndt = 0.002\n'
               + text.replace("duration = 1.0\n", "duration = 0.1\n"))
    assert loads_scenario(sampled).estimator.discretization is Discretization.ZOH


def test_a_file_and_the_command_line_refuse_a_continuous_discretization_alike(tmp_path,
                                                                               capsys):
    path = tmp_path / "zoh.toml"
    path.write_text('duration = 0.05\n[estimator]\ndiscretization = "zoh"\n')
    _one_line_refusal(["simulate", "--eso-discretization", "zoh", "--duration", "0.05"],
                      capsys, ["--eso-discretization", "continuous execution integrates"])
    _one_line_refusal(["run", str(path), "--out", str(tmp_path / "out")], capsys,
                      [f"{path}:3: estimator.discretization:", "continuous execution integrates"],
                      tmp_path)


def test_unused_setting_names_nothing_for_the_presets():
    for name in CONTROLLERS:
        for conditions in ("ideal", "realistic"):
            if (name, conditions) == ("sf-ldo", "realistic"):
                continue
            assert unused_setting(experiment_config("hover", name,
                                                    conditions=conditions)) is None, name


# ------------------------------------------------------------------------------------------
# What every reader of a file refuses: too deep, too large, not UTF-8 (and a BOM is skipped)

DEEP = 100_000
TOO_DEEP = [
    ("array", "a = " + "[" * DEEP + "]" * DEEP + "\n", 1),
    ("inline table", "a = " + "{ a = " * DEEP + "1" + " }" * DEEP + "\n", 1),
    ("array of tables", "x = 1\n" + "a = [" * (MAX_NESTING + 1) + "]" * (MAX_NESTING + 1), 2),
    # long dotted keys: tomllib's memory grows with the square of their length
    ("dotted key", "x = 1\n\na" + ".a" * 2000 + " = 1\n", 3),
    ("quoted dotted key", 'a' + '."a"' * 2000 + " = 1\n", 1),
    ("table header", "[a" + ".a" * 2000 + "]\n", 1),
]


@pytest.mark.parametrize("text,line", [pytest.param(t, n, id=i) for i, t, n in TOO_DEEP])
def test_deep_nesting_is_refused_before_parsing(text, line, tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    message = (f"nested deeper than {MAX_NESTING} levels of arrays, tables or dotted-key "
               f"parts, the most quadeso reads (quadeso.scenario_file.MAX_NESTING)")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}:{line}: {message}"), info.value
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_study(path)


def test_nesting_adds_up_over_table_headers_and_keys():
    half = MAX_NESTING // 2 + 1
    text = "[a" + ".a" * (half - 1) + "]\n" + "b" + ".b" * (half - 1) + " = 1\n"
    with pytest.raises(ConfigError, match=r"^f\.toml: nested deeper than"):
        parse_toml(text, "f.toml")


def test_nesting_up_to_the_limit_and_brackets_in_strings_and_comments_are_read():
    deepest = "a = " + "[" * MAX_NESTING + "]" * MAX_NESTING + "\n"
    assert parse_toml(deepest, "f")["a"] is not None
    dots = ".x" * 100
    text = (f's = "{"[" * 100}{dots}"\n# {"{" * 100}{dots}\nm = """\n{"[[" * 100}\n"""\n'
            f"l = '{'[' * 100}'\nk = '''{dots}'''\n")
    assert parse_toml(text, "f")["s"].startswith("[[[")
    assert parse_json('{"a": "' + "[" * 100 + '\\"' + "{" * 100 + '"}', "f")["a"][:2] == "[["


def test_deep_json_is_refused(tmp_path):
    for text in ("[" * DEEP + "]" * DEEP, '{"a": ' * DEEP + "1" + "}" * DEEP):
        path = tmp_path / "deep.json"
        path.write_text(f'{{"scenario": {text}}}')
        with pytest.raises(ConfigError, match=rf"^{re.escape(str(path))}:1: nested deeper"):
            embedded_scenario(path)


@pytest.mark.parametrize("name,text", [
    ("deep.toml", "a = " + "[" * DEEP + "]" * DEEP + "\n"),
    ("deep.json", '{"scenario": ' + '{"a": ' * DEEP + "1" + "}" * DEEP + "}"),
])
def test_run_refuses_deep_nesting_in_one_line(name, text, tmp_path, capsys):
    path = tmp_path / name
    path.write_text(text)
    _one_line_refusal(["run", str(path), "--out", str(tmp_path / "out")], capsys,
                      [f"{path}:1: nested deeper than {MAX_NESTING}"], tmp_path)


def test_a_file_larger_than_the_limit_is_refused_before_parsing(tmp_path, capsys):
    assert MAX_FILE_BYTES == 4 * 2**20
    path = tmp_path / "big.toml"
    # valid TOML (a long comment), so that only the size refuses it
    path.write_text("duration = 1.0\n# " + "x" * MAX_FILE_BYTES + "\n")
    words = [f"{path}: the scenario file is larger than 4 MiB (4194304 bytes), the most "
             f"quadeso reads (quadeso.scenario_file.MAX_FILE_BYTES)"]
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(info.value).startswith(words[0])
    _one_line_refusal(["run", str(path), "--out", str(tmp_path / "out")], capsys, words,
                      tmp_path)
    with pytest.raises(ConfigError, match="the study file is larger than 4 MiB"):
        load_study(path)
    # a device that never ends is refused the same way, after reading MAX_FILE_BYTES + 1
    with pytest.raises(ConfigError, match="larger than 4 MiB"):
        load_scenario("/dev/zero")


def test_the_size_limit_counts_bytes(tmp_path):
    path = tmp_path / "f.toml"
    path.write_text("é" * 50)  # 100 bytes
    assert read_text(path, limit=100) == "é" * 50
    with pytest.raises(ConfigError, match=r"larger than 99 bytes"):
        read_text(path, limit=99)


def test_a_long_csv_result_gives_its_scenario_reading_only_its_comment(tmp_path):
    sc = experiment_config("hover", "sf-eso", duration=1.0)
    path = tmp_path / "long.csv"
    rows = "t,x\n" + "0.000000000000000,1.000000000000000\n" * (MAX_FILE_BYTES // 30)
    path.write_text(scenario_comment(sc) + rows)
    assert path.stat().st_size > MAX_FILE_BYTES
    assert embedded_scenario(path) == sc
    # a comment beyond the limit is refused
    huge = tmp_path / "huge.csv"
    huge.write_text(scenario_comment(sc) + ("# " + "x" * 1000 + "\n") * 5000 + rows[:100])
    with pytest.raises(ConfigError, match="the leading comment of the result file is larger"):
        embedded_scenario(huge)


def test_a_file_that_is_not_utf8_is_refused_naming_it(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes("# café\nduration = 1.0\n".encode("latin-1"))
    message = (f"{path}: not UTF-8 text (invalid continuation byte at byte 5); save the "
               f"scenario file as UTF-8")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(info.value) == message
    _one_line_refusal(["run", str(path)], capsys, [message])


def test_a_byte_order_mark_is_skipped(tmp_path):
    sc = experiment_config("hover", "sf-eso", duration=1.0)
    text = dump_scenario(sc, "a comment")
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_scenario(path) == sc
    assert loads_scenario("\ufeff" + text) == sc
    bad = "\ufeff" + text.replace("omega_q = 70.0", "omega_q = -1.0")
    line = _line_of(bad, "omega_q = -1.0")
    with pytest.raises(ConfigError, match=rf"^f\.toml:{line}: estimator\.omega_q"):
        loads_scenario(bad, "f.toml")  # lines are counted as without the mark
    for suffix, body in ((".json", json.dumps(provenance(sc))),
                         (".csv", scenario_comment(sc) + "t\n0.0\n")):
        result = tmp_path / f"bom{suffix}"
        result.write_bytes(b"\xef\xbb\xbf" + body.encode())
        assert embedded_scenario(result) == sc
    study = tmp_path / "s.toml"
    study.write_bytes(b"\xef\xbb\xbf" + b'[study]\nbase = "bom.toml"\nseeds = 2\n')
    assert load_study(study).base == sc
