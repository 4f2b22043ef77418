"""Identifying the vehicle from a flight: simulated flights of known vehicles, recovered.

Every flight here is a quadeso simulation whose vehicle is known: the realistic PID hover's
loop (500 Hz sampled control, the reference rotors) with a heavier plant, rotors of another
thrust coefficient and time constant, and linear drag through quadeso's wind block, flying a
reference of sums of sines.  The flights are 15 s long, at the simulation's 500 Hz.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from quadeso.cli import main
from quadeso.experiments import experiment_config
from quadeso.logs.flight import FlightLog, LogError
from quadeso.logs.identify import (
    MAX_RELATIVE_ERROR,
    flight_from_result,
    identify,
    lagged,
    logged_acceleration,
    smooth_as_logged,
    thrust_direction,
)
from quadeso.logs.store import load_flight, save_flight
from quadeso.references import Reference
from quadeso.scenario_file import load_scenario, write_scenario
from quadeso.sensors import motion_capture
from quadeso.signals import Channel, Sine
from quadeso.simulate import simulate
from quadeso.wind import Wind

MASS = 0.75
"""Plant mass of the flights [kg] (the preset's is 0.6)."""
TAU = 0.04
"""Rotor time constant [s] (the preset's is 0.03)."""
K_F = 1.1 * 8.54858e-6
"""Rotor thrust coefficient [N/(rad/s)^2] (1.1 x the preset's)."""
DRAG = (0.18, 0.18, 0.06)
"""Linear drag [N s/m]."""
DURATION = 15.0

# Stated accuracies on a flight of the true model class (exact sensing, linear drag):
THRUST_TOL = 0.01  # thrust per unit mass, relative
TAU_TOL = 0.10  # motor lag, relative
DRAG_XY_TOL = 0.03  # horizontal drag, relative
DRAG_Z_TOL = 0.25  # vertical drag, relative: the least determined (see the README)


def excited_reference() -> Reference:
    """Sums of sines on x, y and z about (0, 0, 2) m: speeds to 1.5 m/s, tilts to 20 deg."""
    return Reference(Channel(0.0, (Sine(1.0, 1.3), Sine(1 / 3, 3.1))),
                     Channel(0.0, (Sine(1.0, 1.0, 1.0), Sine(0.25, 2.7))),
                     Channel(2.0, (Sine(1.0, 0.7), Sine(0.5, 1.9, 0.5))), Channel(0.0))


def known_vehicle(**changes):
    """The realistic PID hover with the known vehicle, exact sensing and linear drag."""
    base = experiment_config("hover", "pid", conditions="realistic")
    rotors = replace(base.rotors, thrust_coefficient=K_F, drag_coefficient=0.016 * K_F,
                     time_constant=TAU)
    sc = replace(base, duration=DURATION, plant=replace(base.plant, mass=MASS), rotors=rotors,
                 sensors=None, wind=Wind(drag_linear=DRAG), reference=excited_reference(),
                 initial=replace(base.initial, position=(0.0, 0.0, 2.0), yaw=0.0))
    return replace(sc, **changes)


def thrust_per_mass(sc) -> float:
    """c / m of a scenario: full command is 4 rotors at speed_max."""
    return sc.rotors.max_thrust / sc.plant.mass


def rel(a: float, b: float) -> float:
    return abs(a / b - 1.0)


@pytest.fixture(scope="module")
def excited():
    sc = known_vehicle()
    r = simulate(sc)
    assert r.ok, r.message
    return sc, r


@pytest.fixture(scope="module")
def excited_log(excited):
    return flight_from_result(excited[1], "normalized", velocity_noise=0.01)


@pytest.fixture(scope="module")
def excited_ident(excited_log):
    return identify(excited_log, mass=MASS)


# ---------------------------------------------------------------------------------------------
# The pieces


def test_lag_is_exact_for_a_ramp_and_a_constant():
    dt, tau = 0.01, 0.05
    t = np.arange(500) * dt
    y = lagged(t.copy(), tau, dt, [(0, 500)])
    # started at u: the error decays as exp(-t/tau) to the ramp's lag of tau
    expected = t - tau * (1.0 - np.exp(-t / tau))
    assert np.max(np.abs(y - expected)) < 1e-12
    assert np.allclose(lagged(np.full(50, 0.4), tau, dt, [(0, 50)]), 0.4)
    assert np.allclose(lagged(t, 0.0, dt, [(0, 500)]), t)  # no lag


def test_lag_and_derivative_stop_at_gaps():
    n, rate = 1000, 100.0
    t = np.arange(n) / rate
    vel = np.column_stack([np.sin(t), np.zeros(n), np.zeros(n)])
    valid = np.ones(n, bool)
    valid[400:450] = False
    vel[~valid] = np.nan
    log = FlightLog(t=t, rate=rate, position=np.zeros((n, 3)), velocity=vel,
                    attitude=np.zeros((n, 3)), rates=np.zeros((n, 3)), thrust=np.full(n, 0.5),
                    valid=valid, gaps=((4.0, 4.5),))
    acc, usable = logged_acceleration(log, 0.1)
    assert not usable[395:455].any()  # half a window either side of the gap, and the settle
    assert usable[600] and usable[300]
    assert np.allclose(acc[usable, 0], np.cos(t[usable]), atol=1e-4)
    y = lagged(np.where(valid, 1.0, np.nan), 0.05, 0.01, [(0, 400), (450, n)])
    assert np.all(np.isnan(y[400:450])) and np.allclose(y[450:], 1.0)


def test_thrust_direction_is_the_plants():
    from quadeso.dynamics import thrust_direction_into

    att = np.array([[0.3, -0.2, 1.1], [-0.5, 0.4, -2.0]])
    r3, jac, hess = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3, 3))
    for row, out in zip(att, thrust_direction(att), strict=True):
        thrust_direction_into(*row, r3, jac, hess)
        assert np.allclose(out, r3)


def test_prediction_is_smoothed_as_the_logged_acceleration(excited_log):
    """A log made by the model itself is fitted exactly: prediction and target filtered alike."""
    from quadeso.logs.identify import DERIVATIVE_WINDOW, valid_runs, window_samples

    log = excited_log
    k, d = 19.0, np.array([0.2, 0.3, 0.1])
    tau = 0.05
    runs = valid_runs(log.valid)
    thrust = lagged(log.thrust, tau, 1.0 / log.rate, runs)
    acc = thrust_direction(log.attitude) * (k * thrust)[:, None] - d * log.velocity
    acc[:, 2] -= 9.81
    # velocity whose trapezoid derivative is acc: the model's own flight
    from scipy.integrate import cumulative_trapezoid

    vel = log.velocity[0] + cumulative_trapezoid(acc, dx=1.0 / log.rate, axis=0, initial=0.0)
    # the drag acts on the velocity: iterate to a fixed point of acc(vel)
    for _ in range(30):
        acc = thrust_direction(log.attitude) * (k * thrust)[:, None] - d * vel
        acc[:, 2] -= 9.81
        vel = log.velocity[0] + cumulative_trapezoid(acc, dx=1.0 / log.rate, axis=0,
                                                     initial=0.0)
    own = replace(log, velocity=vel)
    ident = identify(own)
    assert rel(ident.value("thrust_per_mass"), k) < 1e-4
    assert rel(ident.value("time_constant"), tau) < 1e-3
    for j, a in enumerate("xyz"):
        assert rel(ident.value(f"drag_{a}_per_mass"), d[j]) < 1e-3
    target, usable = logged_acceleration(own, DERIVATIVE_WINDOW)
    smoothed = smooth_as_logged(acc, 1.0 / own.rate, window_samples(DERIVATIVE_WINDOW,
                                                                     own.rate), runs)
    assert np.allclose(target[usable], smoothed[usable], atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Known vehicles recovered


def test_recovers_thrust_scale_lag_and_drag(excited, excited_ident):
    sc, _ = excited
    ident = excited_ident
    assert rel(ident.value("thrust_per_mass"), thrust_per_mass(sc)) < THRUST_TOL
    assert rel(ident.value("thrust_scale"), sc.rotors.max_thrust) < THRUST_TOL
    assert rel(ident.value("hover_command"), sc.plant.hover_thrust / sc.rotors.max_thrust) \
        < THRUST_TOL
    assert rel(ident.value("time_constant"), TAU) < TAU_TOL
    for j, a in enumerate("xy"):
        assert rel(ident.value(f"drag_{a}"), DRAG[j]) < DRAG_XY_TOL
        assert rel(ident.value(f"drag_{a}_per_mass"), DRAG[j] / MASS) < DRAG_XY_TOL
    assert rel(ident.value("drag_z"), DRAG[2]) < DRAG_Z_TOL
    for seg in ("validate", "fit"):
        for a in "xyz":
            assert ident.metrics[seg][a]["r2"] > 0.95, (seg, a, ident.metrics)
    # standard errors: finite, within the bound, from (J^T J)^-1 s^2
    for p in ident.parameters.values():
        assert p.identified and 0 < p.stderr < MAX_RELATIVE_ERROR * abs(p.value)
    # the default segments: 60 % of the usable samples, then the rest
    assert ident.fit.samples / (ident.fit.samples + ident.validate.samples) == \
        pytest.approx(0.6, abs=0.01)
    assert ident.fit.stop == ident.validate.start
    assert ident.seconds < 10.0


def test_thrust_in_newtons_gives_the_mass(excited):
    log = flight_from_result(excited[1], "N", velocity_noise=0.01)
    ident = identify(log)
    assert rel(ident.value("mass"), MASS) < THRUST_TOL
    assert rel(ident.value("time_constant"), TAU) < TAU_TOL
    for j, a in enumerate("xy"):
        assert rel(ident.value(f"drag_{a}"), DRAG[j]) < DRAG_XY_TOL
    assert ident.mass == ident.value("mass")
    with pytest.raises(LogError, match="mass is for a normalized thrust command"):
        identify(log, mass=0.75)


def test_without_the_mass_only_per_unit_mass(excited_log, excited):
    ident = identify(excited_log)
    assert "thrust_scale" not in ident.parameters and "drag_x" not in ident.parameters
    assert ident.mass is None and ident.drag is None
    assert rel(ident.value("thrust_per_mass"), thrust_per_mass(excited[0])) < THRUST_TOL


def test_noisy_sensing_measured(excited):
    """Motion-capture noise in the loop: noisy torques, whose per-rotor lag loses thrust.

    The collective thrust of four rotors lagging in speed is then not a first-order lag of
    the collective command (model error, not noise): about 1 % less thrust, a few % on tau.
    """
    sc = known_vehicle(sensors=motion_capture())
    r = simulate(sc)
    assert r.ok, r.message
    ident = identify(flight_from_result(r, "normalized", velocity_noise=0.01), mass=MASS)
    assert rel(ident.value("thrust_per_mass"), thrust_per_mass(sc)) < 0.02
    assert rel(ident.value("time_constant"), TAU) < 0.15
    for j, a in enumerate("xy"):
        assert rel(ident.value(f"drag_{a}"), DRAG[j]) < 0.05
    assert all(ident.metrics["validate"][a]["r2"] > 0.95 for a in "xyz")


def test_steady_wind_is_fitted_when_asked():
    sc = known_vehicle(wind=Wind(mean=(3.0, -1.0, 0.0), drag_linear=DRAG))
    r = simulate(sc)
    log = flight_from_result(r, "normalized", velocity_noise=0.01)
    ident = identify(log, mass=MASS, wind=True)
    assert ident.value("wind_x") == pytest.approx(3.0, abs=0.1)
    assert ident.value("wind_y") == pytest.approx(-1.0, abs=0.1)
    for j, a in enumerate("xy"):
        assert rel(ident.value(f"drag_{a}"), DRAG[j]) < DRAG_XY_TOL
    assert all(ident.metrics["validate"][a]["r2"] > 0.95 for a in "xyz")
    scenario = ident.scenario()
    assert scenario.wind.mean[:2] == pytest.approx((3.0, -1.0), abs=0.1)
    # without the wind, its force on x reads as drag and the model misses a_x
    calm = identify(log, mass=MASS)
    assert calm.metrics["validate"]["x"]["rmse"] > 3 * ident.metrics["validate"]["x"]["rmse"]


def test_no_excitation_marks_the_lag_unidentified():
    """A settled hover: the thrust command barely moves, so the data cannot tell the lag."""
    base = experiment_config("hover", "pid", conditions="realistic")
    sc = replace(base, duration=16.0, sensors=None, wind=None,
                 plant=replace(base.plant, mass=MASS),
                 rotors=replace(base.rotors, time_constant=TAU))
    r = simulate(sc)
    log = flight_from_result(r, "normalized", velocity_noise=0.01)
    ident = identify(log, fit=(8.0, 12.0), validate=(12.0, 16.0), mass=MASS)
    tau = ident.parameters["time_constant"]
    assert not tau.identified and tau.value is None and tau.stderr is None
    assert tau.relative_error > MAX_RELATIVE_ERROR
    assert "relative error" in tau.note and "fixed at 0" in tau.note
    assert "unidentified" in ident.format()
    for a in "xyz":  # no speed: no drag either
        assert not ident.parameters[f"drag_{a}_per_mass"].identified
    assert rel(ident.value("thrust_per_mass"), thrust_per_mass(sc)) < THRUST_TOL
    # the scenario keeps the base's time constant, and says so
    changes, notes = ident.scenario_changes()
    assert changes["rotors"].time_constant == 0.03
    assert any("does not determine the motor lag" in n for n in notes)


# ---------------------------------------------------------------------------------------------
# Segments refused


def with_gap(log: FlightLog, start: float, stop: float) -> FlightLog:
    gap = (log.t >= start) & (log.t < stop)
    nan = np.where(gap[:, None], np.nan, 1.0)
    return replace(log, valid=log.valid & ~gap, velocity=log.velocity * nan,
                   position=log.position * nan, attitude=log.attitude * nan,
                   thrust=np.where(gap, np.nan, log.thrust), gaps=((start, stop),))


@pytest.mark.parametrize("fit,validate,needle", [
    ((-5.0, 5.0), None, "lies outside the flight"),
    ((2.0, 40.0), None, "lies outside the flight"),
    ((5.0, 5.0), None, "is empty"),
    ((6.0, 4.0), None, "is empty"),
    ((6.0, 7.0), None, "lies in gaps of the log"),
    ((5.9, 7.1), None, "derivative windows of gaps"),
    ((1.0, 6.0), (4.0, 14.0), "overlaps the fit segment"),
    ((float("nan"), 3.0), None, "must be finite"),
    ((0.4, 14.9), None, "no validate segment is left"),
])
def test_bad_segments_are_refused_in_one_line(excited_log, fit, validate, needle):
    log = with_gap(excited_log, 6.0, 7.0)
    with pytest.raises(LogError, match=needle) as err:
        identify(log, fit=fit, validate=validate)
    assert "\n" not in str(err.value)


def test_one_segment_given_the_other_is_the_longer_rest(excited_log):
    ident = identify(excited_log, fit=(2.0, 6.0))
    assert (ident.validate.start, ident.fit.stop) == (6.0, 6.0)  # after: 9 s, before: 1.7 s
    ident = identify(excited_log, validate=(9.0, 15.0))
    assert ident.fit.stop == 9.0 and ident.fit.start == pytest.approx(0.3)


def test_a_gap_is_not_crossed(excited_log, excited):
    log = with_gap(excited_log, 6.0, 7.0)
    ident = identify(log, mass=MASS)
    assert rel(ident.value("thrust_per_mass"), thrust_per_mass(excited[0])) < THRUST_TOL
    assert rel(ident.value("time_constant"), TAU) < TAU_TOL
    assert not np.any((ident.t >= 6.0) & (ident.t < 7.0))


def test_a_short_or_flat_log_is_refused(excited_log):
    with pytest.raises(LogError, match="usable samples"):
        identify(excited_log.segment(0.0, 0.5))
    flat = replace(excited_log, thrust=np.zeros_like(excited_log.thrust))
    with pytest.raises(LogError, match="does not determine the thrust scale"):
        identify(flat)


# ---------------------------------------------------------------------------------------------
# The scenario of the identified vehicle


def test_scenario_holds_the_identified_vehicle(excited_ident, tmp_path):
    ident = excited_ident
    sc = ident.scenario()
    c = ident.value("thrust_scale")
    assert sc.plant.mass == MASS
    assert 4 * sc.rotors.thrust_coefficient * sc.rotors.speed_max ** 2 == pytest.approx(c)
    assert sc.rotors.moment_arm == pytest.approx(0.016)
    assert sc.rotors.time_constant == ident.value("time_constant")
    assert sc.wind.drag_linear == pytest.approx([ident.value(f"drag_{a}") for a in "xyz"])
    assert sc.wind.drag_quadratic == (0.0, 0.0, 0.0)
    assert sc.wind.mean == (4.0, 0.0, 0.0)  # the base's conditions: no wind was fitted
    path = write_scenario(replace(sc, duration=2.0), tmp_path / "identified.toml")
    loaded = load_scenario(path)
    assert loaded.rotors == sc.rotors and loaded.plant == sc.plant
    r = simulate(loaded)
    assert r.ok, r.message


def test_scenario_without_mass_uses_the_bases(excited_log):
    ident = identify(excited_log)
    changes, notes = ident.scenario_changes()
    assert changes["plant"].mass == 0.6
    assert any("determines only c/m" in n for n in notes)
    sc = ident.scenario()
    # the same accelerations: c / m and D / m as identified
    assert sc.rotors.max_thrust / sc.plant.mass == pytest.approx(ident.value("thrust_per_mass"))
    assert sc.wind.drag_linear[0] / sc.plant.mass == pytest.approx(
        ident.value("drag_x_per_mass"))


# ---------------------------------------------------------------------------------------------
# Files and the command


def test_save_and_load_flight(excited_log, tmp_path):
    log = replace(excited_log, gaps=((1.0, 2.0),), phases=((0.0, "hover"),),
                  missing=("sensor_combined",))
    path = save_flight(log, tmp_path / "flight.npz")
    back = load_flight(path)
    for name in ("t", "position", "velocity", "attitude", "rates", "thrust", "valid"):
        assert np.array_equal(getattr(back, name), getattr(log, name))
    assert (back.rate, back.thrust_unit, back.gaps, back.phases, back.missing, back.topics) == \
        (log.rate, log.thrust_unit, log.gaps, log.phases, log.missing, log.topics)
    with pytest.raises(LogError, match="no such flight log"):
        load_flight(tmp_path / "none.npz")
    (tmp_path / "x.csv").write_text("t\n")
    with pytest.raises(LogError, match="not a flight log quadeso reads"):
        load_flight(tmp_path / "x.csv")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(LogError, match="not a flight log saved by quadeso"):
        load_flight(tmp_path / "other.npz")


@pytest.fixture(scope="module")
def saved_flight(excited_log, tmp_path_factory):
    return save_flight(excited_log, tmp_path_factory.mktemp("flight") / "flight.npz")


def test_cli_writes_scenario_json_and_figure(saved_flight, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    base = experiment_config("hover", "pid", conditions="realistic")
    base_file = write_scenario(replace(base, duration=3.0), tmp_path / "base.toml")
    out = tmp_path / "out"
    code = main(["identify", str(saved_flight), "--mass", str(MASS), "--out", str(out),
                 "--base", str(base_file)])
    assert code == 0
    text = capsys.readouterr().out
    assert "thrust_per_mass" in text and "R^2" in text and "validate" in text
    for name in ("identified.toml", "identification.json", "identification.png"):
        assert (out / name).is_file()
    data = json.loads((out / "identification.json").read_text())
    assert data["quadeso_version"] and data["thrust_unit"] == "normalized"
    assert set(data["segments"]) == {"fit", "validate"}
    assert data["metrics"]["validate"]["z"]["r2"] > 0.95
    tau = data["parameters"]["time_constant"]
    assert tau["identified"] and rel(tau["value"], TAU) < TAU_TOL and tau["stderr"] > 0
    # the scenario file runs
    assert main(["run", str(out / "identified.toml")]) == 0
    assert load_scenario(out / "identified.toml").plant.mass == MASS


def test_cli_identified_scenario_runs_with_the_default_base(saved_flight, tmp_path):
    out = tmp_path / "out"
    assert main(["identify", str(saved_flight), "--out", str(out), "--no-figures",
                 "--fit", "0", "9", "--validate", "9", "15"]) == 0
    assert not (out / "identification.png").exists()
    assert main(["run", str(out / "identified.toml")]) == 0
    data = json.loads((out / "identification.json").read_text())
    assert data["segments"]["fit"]["start"] == 0 and data["segments"]["validate"]["stop"] == 15


def test_cli_without_matplotlib_says_so(saved_flight, tmp_path, capsys, monkeypatch):
    import quadeso.cli.common as common

    monkeypatch.setattr(common, "figures_installed", lambda: False)
    assert main(["identify", str(saved_flight), "--out", str(tmp_path / "o")]) == 0
    assert "needs matplotlib" in capsys.readouterr().err
    assert not (tmp_path / "o" / "identification.png").exists()


@pytest.mark.parametrize("args,needle", [
    (["--fit", "20", "30"], "lies outside the flight"),
    (["--fit", "3", "3"], "is empty"),
    (["--fit", "0", "9", "--validate", "8", "15"], "overlaps the fit segment"),
    (["--fit", "0", "0.2"], "fewer than the 100 needed"),
])
def test_cli_refusals_are_one_line_exit_2(saved_flight, args, needle, capsys):
    assert main(["identify", str(saved_flight), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and err[0].startswith("quadeso identify: error")


def test_cli_bad_option_and_file_exit_2(saved_flight, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["identify", str(saved_flight), "--mass", "-1"])
    assert stop.value.code == 2 and "--mass" in capsys.readouterr().err
    assert main(["identify", str(tmp_path / "none.npz")]) == 2
    assert "no such flight log" in capsys.readouterr().err


def test_cli_reads_a_ulog(excited_log, tmp_path, capsys):
    pytest.importorskip("pyulog")
    from quadeso.logs.synthetic import write_ulog

    path = write_ulog(excited_log, tmp_path / "flight.ulg", rates=100.0)
    out = tmp_path / "out"
    assert main(["identify", str(path), "--mass", str(MASS), "--out", str(out),
                 "--no-figures"]) == 0
    data = json.loads((out / "identification.json").read_text())
    k = data["parameters"]["thrust_per_mass"]["value"]
    assert rel(k, K_F * 4 * 656.0 ** 2 / MASS) < 0.02
    assert data["derivative"]["rate_hz"] == 100.0
    assert not math.isnan(data["metrics"]["validate"]["x"]["r2"])
