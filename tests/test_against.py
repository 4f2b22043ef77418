"""Simulation against flight: a scenario flying a log's set point, compared with the log.

The flights are quadeso simulations.  Their vehicle hovers at rest until its set point moves,
so a run started later from the logged position is the same flight shifted in time: the
comparison must find the two equal, up to the log's float32 and the set point's resampling.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from quadeso.cli import main
from quadeso.disturbances import no_disturbance
from quadeso.experiments import experiment_config
from quadeso.logs.against import compare_flight, flight_scenario, sampled_metrics
from quadeso.logs.flight import LogError
from quadeso.logs.identify import flight_from_result
from quadeso.logs.store import save_flight
from quadeso.references import TableReference
from quadeso.scenario import InitialCondition
from quadeso.scenario_file import load_scenario, write_scenario
from quadeso.simulate import simulate

START = (0.0, 0.0, 1.0)


def moving_set_point() -> TableReference:
    """At START until 5 s, then a smooth move to (1, -1, 2) m and a quarter turn by 10 s."""
    t = np.linspace(0.0, 20.0, 201)
    s = np.clip((t - 5.0) / 5.0, 0.0, 1.0)
    blend = s**3 * (10 - 15 * s + 6 * s**2)            # smooth step, 0 to 1
    position = np.column_stack([blend, -blend, 1.0 + blend])
    return TableReference.from_samples(t, position, 0.5 * math.pi * blend)


@pytest.fixture(scope="module")
def flown():
    """The realistic PID loop without noise or wind flying the moving set point, 20 s."""
    base = experiment_config("hover", "pid", conditions="realistic")
    sc = replace(base, duration=20.0, sensors=None, wind=None, reference=moving_set_point(),
                 disturbance=no_disturbance(),
                 initial=InitialCondition(position=START, yaw=0.0))
    r = simulate(sc)
    assert r.ok, r.message
    return sc, r


@pytest.fixture(scope="module")
def log(flown):
    return flight_from_result(flown[1])


def test_a_later_start_from_the_log_is_the_same_flight(flown, log):
    sc, _ = flown
    again, notes = flight_scenario(sc, log, 3.0, 18.0)
    assert again.reference.origin == 3.0 and again.duration == pytest.approx(15.0)
    assert again.initial.position == pytest.approx(START, abs=1e-9)
    assert not any("starts at rest" in n for n in notes)
    c = compare_flight(simulate(again), log)
    assert c.origin == 3.0 and c.t[0] == pytest.approx(0.0) and c.t[-1] == pytest.approx(15.0)
    for axis, dev in c.deviation.items():
        assert dev["max_abs"] < 1e-6, axis
    for name in ("iae", "rms", "max_abs"):
        for axis in ("x", "y", "z", "psi"):
            a = getattr(c.simulated_metrics, name)[axis]
            b = getattr(c.logged_metrics, name)[axis]
            assert a == pytest.approx(b, rel=1e-3, abs=1e-6), (name, axis)
    assert c.simulated_metrics.max_tilt == pytest.approx(c.logged_metrics.max_tilt, rel=1e-4)
    assert c.simulated_metrics.thrust_rms == pytest.approx(c.logged_metrics.thrust_rms,
                                                           rel=0.05)


def test_sampled_metrics_are_the_kernels_on_its_grid(flown):
    _, r = flown
    e = np.asarray(r.reference - r.outputs)
    att = r.signals.columns(["plant.phi", "plant.theta"])
    tilt = np.arccos(np.cos(att[:, 0]) * np.cos(att[:, 1]))
    weight = r.scenario.plant.mass * r.scenario.plant.gravity
    m = sampled_metrics(np.asarray(r.t), e, tilt, r.signals["actuation.thrust"] / weight)
    for axis in ("x", "y", "z", "psi"):
        assert m.iae[axis] == pytest.approx(r.metrics.iae[axis], rel=1e-4)
        assert m.ise[axis] == pytest.approx(r.metrics.ise[axis], rel=1e-4)
        assert m.itae[axis] == pytest.approx(r.metrics.itae[axis], rel=1e-4)
        assert m.max_abs[axis] == pytest.approx(r.metrics.max_abs[axis], rel=1e-9)
    assert m.max_tilt == pytest.approx(r.metrics.max_tilt, rel=1e-9)
    assert m.thrust_rms == pytest.approx(r.metrics.thrust_rms, rel=1e-3)


def test_a_moving_start_is_noted(flown, log):
    _, notes = flight_scenario(flown[0], log, 7.5, 12.0)
    assert any("starts at rest" in n for n in notes)


def test_without_a_set_point_the_flown_path_is_the_reference(flown, log):
    bare = replace(log, setpoint=None)
    again, notes = flight_scenario(flown[0], bare, 3.0, 18.0)
    assert any("no set point topic" in n for n in notes)
    i = int(np.searchsorted(log.t, 10.0))
    assert again.reference(7.0)[:, ] == pytest.approx(
        [*log.position[i], log.attitude[i, 2]], abs=1e-6)
    partly = log.setpoint.copy()
    partly[: len(partly) // 2, 2] = np.nan                  # z not under position control
    _, notes = flight_scenario(flown[0], replace(log, setpoint=partly), 3.0, 18.0)
    assert any(n.startswith("reference z: no logged set point on") for n in notes)


@pytest.mark.parametrize("start, stop, needle", [
    (10.0, 5.0, "is empty"), (-5.0, 5.0, "not inside the flight"),
    (5.0, 5.006, "valid samples; a reference of degree 5 needs 6")])
def test_bad_stretches_are_refused(flown, log, start, stop, needle):
    with pytest.raises(LogError, match=needle):
        flight_scenario(flown[0], log, start, stop)


def test_cli_run_against_the_flight(flown, log, tmp_path, capsys):
    again, _ = flight_scenario(flown[0], log, 3.0, 18.0)
    scenario = write_scenario(again, tmp_path / "again.toml")
    flight = save_flight(log, tmp_path / "flight.npz")
    out = tmp_path / "out"
    assert load_scenario(scenario) == again
    assert main(["run", str(scenario), "--flight", str(flight), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "simulation against flight" in text and "IAE log" in text
    data = json.loads((out / "again_flight.json").read_text())
    assert data["origin"] == 3.0 and set(data) >= {"simulated", "logged", "deviation"}
    assert data["deviation"]["x"]["max_abs"] < 1e-6
    if (out / "again_flight.png").exists() is False:
        pytest.importorskip("matplotlib")
        pytest.fail("the overlay figure was not written")


def test_cli_flight_options_need_a_flight(flown, log, tmp_path, capsys):
    again, _ = flight_scenario(flown[0], log, 3.0, 5.0)
    scenario = write_scenario(again, tmp_path / "again.toml")
    assert main(["run", str(scenario), "--flight-origin", "2"]) == 2
    assert "are for a comparison with --flight LOG" in capsys.readouterr().err
    assert main(["run", str(scenario), "--flight", str(tmp_path / "none.npz")]) == 2
    assert "no such flight log" in capsys.readouterr().err


def test_identify_writes_the_logged_set_point_and_run_compares(flown, log, tmp_path, capsys):
    flight = save_flight(log, tmp_path / "flight.npz")
    out = tmp_path / "out"
    assert main(["identify", str(flight), "--out", str(out), "--no-figures",
                 "--fit", "0", "12", "--validate", "12", "20"]) == 0
    sc = load_scenario(out / "identified.toml")
    assert isinstance(sc.reference, TableReference) and sc.reference.origin == pytest.approx(12)
    assert "--flight" in (out / "identified.toml").read_text().split("\n\n")[0]
    capsys.readouterr()
    assert main(["run", str(out / "identified.toml"), "--flight", str(flight)]) == 0
    assert "simulation against flight" in capsys.readouterr().out
    assert main(["identify", str(flight), "--out", str(tmp_path / "b"), "--no-figures",
                 "--reference", "base"]) == 0
    assert not isinstance(load_scenario(tmp_path / "b" / "identified.toml").reference,
                          TableReference)
