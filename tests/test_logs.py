"""PX4 logs: reading ULogs (frames, resampling, gaps, refusals) and the offline estimate.

The logs are quadeso simulations written by quadeso.logs.synthetic under ideal conditions,
so the external force per unit mass is known exactly: the scenario's disturbance force over
the plant mass.

Accuracy stated here (measured values in brackets):

* a constant force, hover thrust estimated from the log: RMS error of f_hat below
  0.01 m/s^2 after the ESO (omega 10 rad/s) has settled, at 50 Hz [0.003] and 250 Hz
  [0.0001]; the LDO likewise [0.002, 0.0004];
* the paper's sines: f_hat equals the true force through the ESO's own transfer function
  omega^3 / (s + omega)^3, delayed by half a sample (the zero-order hold), within an RMS of
  0.005 m/s^2 [0.0008 at 50 Hz, 0.00003 at 250 Hz].
"""

import json
import math
import struct
import warnings
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("pyulog")

from quadeso.analysis import force_derivative
from quadeso.disturbances import constant_disturbance, paper_disturbance
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.logs.flight import LogError
from quadeso.logs.replay import replay
from quadeso.logs.synthetic import body_rates, write_ulog
from quadeso.logs.ulog import TimestampWarning, read_ulog
from quadeso.simulate import simulate

DURATION = 12.0
DT = 0.004  # a divisor of the 50 Hz and 250 Hz periods: topic samples are simulation samples
FORCE = (0.3, -0.2, 0.0)  # [N]; no vertical part: the estimated hover thrust would absorb it
SETTLED = 2.0  # [s] the ESO's settling (10 / omega = 1 s) and the hover's first transient
HOVER_THRUST = 0.5


def _run(disturbance):
    scenario = experiment_config("hover", "sf-eso", conditions="ideal", duration=DURATION,
                                 dt=DT, disturbance=disturbance)
    result = simulate(scenario)
    assert result.ok
    return result


@pytest.fixture(scope="module")
def constant():
    return _run(constant_disturbance(FORCE))


@pytest.fixture(scope="module")
def sines():
    return _run(paper_disturbance())


def _truth(result, t):
    scenario = result.scenario
    return force_derivative(scenario, t, 0) / scenario.plant.mass


def _nearest(result, t):
    return np.searchsorted(result.t, t - 1e-9)


@pytest.mark.parametrize("rate", [50, 250])
@pytest.mark.parametrize("estimator", ["eso", "ldo"])
def test_constant_force_is_recovered(constant, tmp_path, rate, estimator):
    path = write_ulog(constant, tmp_path / "flight.ulg", rates=rate)
    log = read_ulog(path)
    assert log.rate == rate and log.valid.all()
    res = replay(log, estimator, omega=10.0)
    assert res.hover_thrust == pytest.approx(HOVER_THRUST, abs=1e-4)
    assert "hover phase" in res.hover_thrust_source
    use = res.settled & (res.t > SETTLED)
    err = res.f_hat[use] - _truth(constant, res.t[use])
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    assert (rms < 0.01).all(), rms
    assert res.f_hat[use].mean(axis=0) == pytest.approx(np.array(FORCE) / 0.6, abs=0.01)
    for axis in "xyz":
        s = res.stats[axis]
        assert s.samples > 0 and math.isfinite(s.rms) and abs(s.lag1) <= 1.0


@pytest.mark.parametrize("rate", [50, 250])
def test_paper_sines_through_the_observer(sines, tmp_path, rate):
    from scipy import signal

    omega = 10.0
    log = read_ulog(write_ulog(sines, tmp_path / "sines.ulg", rates=rate))
    # The sines' mean vertical force over a short flight would bias the estimated hover
    # thrust, so it is given.
    res = replay(log, omega=omega, hover_thrust=HOVER_THRUST)
    fine = np.arange(0.0, DURATION + 1e-9, 0.0005)
    through = signal.lti([omega ** 3], np.poly([-omega] * 3))
    truth = _truth(sines, fine)
    seen = np.column_stack([signal.lsim(through, truth[:, j], fine)[1] for j in range(3)])
    late = res.t - 0.5 / rate
    want = np.column_stack([np.interp(late, fine, seen[:, j]) for j in range(3)])
    use = res.t > 3.0
    rms = np.sqrt(np.mean((res.f_hat[use] - want[use]) ** 2, axis=0))
    assert (rms < 0.005).all(), rms
    # ... and the lag is what keeps it from the raw truth at this bandwidth.
    raw = np.sqrt(np.mean((res.f_hat[use] - _truth(sines, res.t[use])) ** 2, axis=0))
    assert (raw > 0.5).all()


def test_thrust_in_newton_with_mass(constant, tmp_path):
    log = read_ulog(write_ulog(constant, tmp_path / "f.ulg", rates=50))
    weight = 0.6 * 9.81
    in_n = replace(log, thrust=log.thrust / HOVER_THRUST * weight, thrust_unit="N")
    with pytest.raises(ConfigError, match="mass"):
        replay(in_n)
    res = replay(in_n, mass=0.6)
    use = res.settled & (res.t > SETTLED)
    err = res.f_hat[use] - _truth(constant, res.t[use])
    assert np.sqrt(np.mean(err ** 2)) < 0.01
    with pytest.raises(ConfigError, match="normalized"):
        replay(log, mass=0.6)
    with pytest.raises(ConfigError, match="unknown estimator"):
        replay(log, "kalman")


def test_frames_round_trip(constant, tmp_path):
    path = write_ulog(constant, tmp_path / "frames.ulg", rates=250)
    log = read_ulog(path)
    k = _nearest(constant, log.t)
    sig = constant.signals
    assert np.allclose(log.t, constant.t[k], atol=1e-9)
    pos = sig.columns(["plant.x", "plant.y", "plant.z"])[k]
    vel = sig.columns(["plant.vx", "plant.vy", "plant.vz"])[k]
    euler = sig.columns(["plant.phi", "plant.theta", "plant.psi"])[k]
    rates = body_rates(euler, sig.columns(["plant.dphi", "plant.dtheta", "plant.dpsi"])[k])
    assert np.abs(log.position - pos).max() < 1e-6
    assert np.abs(log.velocity - vel).max() < 1e-6
    assert np.abs(np.angle(np.exp(1j * (log.attitude - euler)))).max() < 1e-6
    assert np.abs(log.rates - rates).max() < 1e-6
    thrust = sig["actuation.thrust"][k] / (0.6 * 9.81) * HOVER_THRUST
    assert np.abs(log.thrust - thrust).max() < 1e-6


def test_the_file_is_in_px4_frames(tmp_path):
    """What is in the file is NED / FRD: checked against pyulog's reading, not quadeso's."""
    from pyulog import ULog
    from scipy.spatial.transform import Rotation

    t = np.linspace(0.0, 1.0, 51)
    phi, theta, psi = 0.1, 0.2, 0.3
    arrays = {"t": t, "position": np.tile([1.0, 2.0, 3.0], (51, 1)),
              "velocity": np.tile([0.1, 0.2, 0.3], (51, 1)),
              "attitude": np.tile([phi, theta, psi], (51, 1)), "thrust": np.full(51, 0.4),
              "rates": np.tile([0.01, 0.02, 0.03], (51, 1))}
    path = write_ulog(arrays, tmp_path / "px4.ulg", rates=50)
    ulog = ULog(str(path))
    lp = ulog.get_dataset("vehicle_local_position").data
    assert (lp["x"][0], lp["y"][0], lp["z"][0]) == pytest.approx((1.0, -2.0, -3.0))
    assert (lp["vx"][0], lp["vy"][0], lp["vz"][0]) == pytest.approx((0.1, -0.2, -0.3))
    att = ulog.get_dataset("vehicle_attitude").data
    q = np.array([att[f"q[{i}]"][0] for i in range(4)])
    ned = Rotation.from_quat(q[[1, 2, 3, 0]])
    assert ned.as_euler("ZYX") == pytest.approx([-psi, -theta, phi], abs=1e-6)
    # Thrust direction: body up (FLU z) in NWU is minus body FRD z in NED, mapped to NWU ...
    up_nwu = -(ned.apply([0.0, 0.0, 1.0]) * [1.0, -1.0, -1.0])
    # ... and equals quadeso's R e3 = (alpha, beta, gamma) of eq. (7).
    sf, cf, st, ct, sp, cp = (math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta),
                              math.sin(psi), math.cos(psi))
    assert up_nwu == pytest.approx([cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
                                   abs=1e-6)
    rates = ulog.get_dataset("vehicle_angular_velocity").data
    assert [rates[f"xyz[{i}]"][0] for i in range(3)] == pytest.approx([0.01, -0.02, -0.03])
    thrust = ulog.get_dataset("vehicle_thrust_setpoint").data
    assert thrust["xyz[2]"][0] == pytest.approx(-0.4)
    log = read_ulog(path)
    assert log.attitude[0] == pytest.approx([phi, theta, psi], abs=1e-6)
    assert log.position[0] == pytest.approx([1.0, 2.0, 3.0])


@pytest.mark.parametrize("logged", [True, False], ids=["dropout", "silent"])
def test_dropout_gives_a_gap_not_interpolation(constant, tmp_path, logged):
    path = write_ulog(constant, tmp_path / "drop.ulg", rates=50, dropout=(5.0, 5.5),
                      dropout_logged=logged)
    log = read_ulog(path)
    inside = (log.t > 5.0) & (log.t < 5.5)
    assert inside.sum() == 24
    assert not log.valid[inside].any()
    assert log.valid[~inside].all()
    for name in ("position", "velocity", "attitude", "rates"):
        assert np.isnan(getattr(log, name)[inside]).all()
    assert np.isnan(log.thrust[inside]).all()
    assert len(log.gaps) == 1
    lo, hi = log.gaps[0]
    assert lo <= 5.0 + 1e-9 and hi >= 5.5 - 1e-9 and hi - lo < 0.6
    res = replay(log)
    assert len(res.segments) == 2
    assert np.isnan(res.f_hat[inside]).all()
    # Restarted after the gap from the first valid sample: it settles again.
    after = res.settled & (res.t > 5.5) & (res.t < 6.5 - 1e-9)
    assert after.sum() == 0
    use = res.settled & (res.t > SETTLED)
    err = res.f_hat[use] - _truth(constant, res.t[use])
    assert np.sqrt(np.mean(err ** 2)) < 0.01


def test_short_topic_gap_without_dropout(constant, tmp_path):
    """A stretch of one topic longer than GAP_FACTOR times its interval is a gap too."""
    from quadeso.logs.ulog import GAP_FACTOR

    # Samples strictly inside (start, stop) are left out, without a dropout message.
    path = write_ulog(constant, tmp_path / "g.ulg", rates=50, dropout=(4.0, 4.0 + 0.02 * 3),
                      dropout_logged=False)
    assert 3 < GAP_FACTOR  # 2 samples lost, 3 intervals between samples: interpolated over
    assert read_ulog(path).valid.all()
    path = write_ulog(constant, tmp_path / "h.ulg", rates=50, dropout=(4.0, 4.0 + 0.02 * 6),
                      dropout_logged=False)
    log = read_ulog(path)  # 5 samples lost, 6 intervals: a gap
    assert (~log.valid).sum() == 5 and len(log.gaps) == 1


@pytest.mark.parametrize(("topic", "what"), [("vehicle_thrust_setpoint", "thrust"),
                                             ("vehicle_local_position", "position"),
                                             ("vehicle_attitude", "attitude")])
def test_missing_needed_topic_is_refused(constant, tmp_path, topic, what):
    path = write_ulog(constant, tmp_path / "m.ulg", rates=50, missing=(topic,))
    with pytest.raises(LogError, match=topic) as err:
        read_ulog(path)
    message = str(err.value)
    assert what in message and str(path) in message and "\n" not in message


def test_fallback_topics(constant, tmp_path):
    path = write_ulog(constant, tmp_path / "fb.ulg", rates=50,
                      topics=("vehicle_local_position", "vehicle_attitude", "actuator_motors",
                              "sensor_combined"))
    log = read_ulog(path)
    assert "actuator_motors" in log.topics["thrust"]
    assert "sensor_combined" in log.topics["rates"]
    assert set(log.missing) == {"vehicle_thrust_setpoint", "vehicle_angular_velocity",
                                "vehicle_status", "trajectory_setpoint",
                                "vehicle_local_position_setpoint"}
    assert log.phases == () and log.setpoint is None
    reference = read_ulog(write_ulog(constant, tmp_path / "ref.ulg", rates=50))
    assert np.abs(log.thrust - reference.thrust).max() < 1e-6
    assert np.abs(log.rates - reference.rates).max() < 1e-6
    res = replay(log)
    assert "no phases" in res.hover_thrust_source


def test_phases_from_nav_state(constant, tmp_path):
    path = write_ulog(constant, tmp_path / "ph.ulg", rates=50,
                      phases=[(0.0, "takeoff"), (3.0, "hover"), (3.5, 4), (9.0, 99),
                              (10.0, "landing")])
    log = read_ulog(path)
    assert log.phases == ((0.0, "takeoff"), (3.0, "hover"), (9.0, "nav_state 99"),
                          (10.0, "landing"))
    res = replay(log)
    assert "over the hover phase (6.0 s)" in res.hover_thrust_source


def test_backwards_timestamps_are_repaired_with_a_warning(constant, tmp_path):
    path = write_ulog(constant, tmp_path / "back.ulg", rates=50, backwards=True)
    with pytest.warns(TimestampWarning) as caught:
        log = read_ulog(path)
    messages = [str(w.message) for w in caught]
    for topic in ("vehicle_local_position", "vehicle_attitude", "vehicle_thrust_setpoint"):
        assert any(topic in m and "dropped 3 samples" in m for m in messages), messages
    assert np.all(np.diff(log.t) > 0) and log.valid.all()
    k = _nearest(constant, log.t)
    pos = constant.signals.columns(["plant.x", "plant.y", "plant.z"])[k]
    assert np.abs(log.position - pos).max() < 1e-3


def _one_line_refusal(path, match):
    with pytest.raises(LogError, match=match) as err:
        read_ulog(path)
    message = str(err.value)
    assert str(path) in message and "\n" not in message
    return message


def _boundaries(data):
    """Offsets where a ULog message ends."""
    out, pos = set(), 16
    while pos + 3 <= len(data):
        pos += 3 + struct.unpack_from("<H", data, pos)[0]
        out.add(pos)
    return out


@pytest.mark.parametrize("cut", [1, 7, 1000, 50_000])
def test_truncated_file_is_refused(constant, tmp_path, cut):
    path = write_ulog(constant, tmp_path / "full.ulg", rates=50)
    data = path.read_bytes()
    ends = _boundaries(data)
    while len(data) - cut in ends:  # a cut inside a message
        cut += 1
    short = tmp_path / "cut.ulg"
    short.write_bytes(data[:len(data) - cut])
    _one_line_refusal(short, "truncated or corrupt")


def test_cut_between_messages_is_a_shorter_flight(constant, tmp_path):
    """A ULog has no end marker: cut exactly after a message, it is a complete, shorter log."""
    path = write_ulog(constant, tmp_path / "full.ulg", rates=50)
    data = path.read_bytes()
    end = max(e for e in _boundaries(data) if e <= len(data) // 2)
    short = tmp_path / "half.ulg"
    short.write_bytes(data[:end])
    log = read_ulog(short)
    assert 4.0 < log.duration < 8.0 and log.valid.all()


def test_garbage_is_refused(tmp_path):
    rng = np.random.default_rng(0)
    garbage = tmp_path / "garbage.ulg"
    garbage.write_bytes(rng.bytes(5000))
    _one_line_refusal(garbage, "not a ULog")
    empty = tmp_path / "empty.ulg"
    empty.write_bytes(b"")
    _one_line_refusal(empty, "not a ULog")
    header = tmp_path / "header.ulg"
    header.write_bytes(b"\x55\x4c\x6f\x67\x01\x12\x35\x01" + struct.pack("<Q", 0)
                       + rng.bytes(5000))
    _one_line_refusal(header, "truncated|corrupt|not a readable|has no")
    # Message sizes that chain to the end of the file, but nothing pyulog knows in them.
    chained = tmp_path / "chained.ulg"
    chained.write_bytes(b"\x55\x4c\x6f\x67\x01\x12\x35\x01" + struct.pack("<Q", 0)
                        + b"".join(struct.pack("<HB", 5, 0) + rng.bytes(5) for _ in range(500)))
    _one_line_refusal(chained, "corrupt|not a readable")
    with pytest.raises(LogError, match="cannot read"):
        read_ulog(tmp_path / "none.ulg")


def test_pyulog_missing_is_one_line(monkeypatch, tmp_path):
    import sys

    monkeypatch.setitem(sys.modules, "pyulog", None)
    needs = r"reading ULogs needs pyulog: pip install 'quadeso\[logs\]'"
    with pytest.raises(LogError, match=needs):
        read_ulog(tmp_path / "x.ulg")


def test_grid_rate_option(constant, tmp_path):
    path = write_ulog(constant, tmp_path / "r.ulg", rates=250)
    log = read_ulog(path, rate=100)
    assert log.rate == 100 and np.allclose(np.diff(log.t), 0.01)
    with pytest.raises(LogError, match="rate"):
        read_ulog(path, rate=-1)


def test_cli_writes_its_files(constant, tmp_path, capsys):
    from quadeso.cli import main

    path = write_ulog(constant, tmp_path / "cli.ulg", rates=50, dropout=(5.0, 5.5))
    out = tmp_path / "out"
    assert main(["replay", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "vehicle_local_position" in printed and "vehicle_thrust_setpoint" in printed
    assert "hover thrust: 0.5000" in printed and "5.000-5.500 s" in printed
    for name in ("replay.csv", "replay.json", "replay.png"):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "replay.json").read_text())
    assert summary["gaps"] == [[5.0, 5.5]] and summary["missing"] == []
    assert set(summary["innovation"]) == {"x", "y", "z"}
    table = np.genfromtxt(out / "replay.csv", delimiter=",", skip_header=2)
    assert table.shape == (601, 8)
    assert np.isnan(table[table[:, 1] == 0, 2:]).all()
    assert main(["replay", str(path), "--estimator", "ldo", "--omega-q", "5"]) == 0
    assert "estimator: ldo, omega 5 rad/s" in capsys.readouterr().out


def test_cli_refuses_in_one_line(tmp_path, capsys):
    from quadeso.cli import main

    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"not a log")
    assert main(["replay", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bad) in err
    assert not (tmp_path / "o").exists()


def test_backwards_warning_in_cli(constant, tmp_path, capsys):
    from quadeso.cli import main

    path = write_ulog(constant, tmp_path / "b.ulg", rates=50, backwards=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["replay", str(path)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "dropped 2 samples" in err


def _set_point_flight(n: int = 1001):
    """Arrays of a 10 s flight whose set point circles and turns through +-pi."""
    t = np.linspace(0.0, 10.0, n)
    zero = np.zeros((n, 3))
    setpoint = np.column_stack([np.sin(t), np.cos(t), 2.0 + 0 * t, 0.8 * t])
    return {"t": t, "position": setpoint[:, :3], "velocity": zero, "attitude": zero,
            "thrust": 0.5 + 0 * t, "setpoint": setpoint}


@pytest.mark.parametrize("topic", ["trajectory_setpoint", "vehicle_local_position_setpoint"])
def test_set_point_is_read_in_quadeso_frames(tmp_path, topic):
    from quadeso.logs.synthetic import DEFAULT_TOPICS
    from quadeso.logs.ulog import OLD_SETPOINT, SETPOINT

    src = _set_point_flight()
    topics = [x for x in DEFAULT_TOPICS if x != SETPOINT] + [topic]
    log = read_ulog(write_ulog(src, tmp_path / "f.ulg", rates={topic: 25.0}, topics=topics))
    assert topic in log.topics["setpoint"]
    assert (SETPOINT in log.missing) == (topic == OLD_SETPOINT)
    sp = log.setpoint
    truth = np.column_stack([np.interp(log.t, src["t"], src["setpoint"][:, j])
                             for j in range(4)])
    # linear interpolation of the 25 Hz samples: (0.04 s)^2 / 8 of the unit circle
    np.testing.assert_allclose(sp[:, :3], truth[:, :3], atol=3e-4)
    # the heading unwrapped through +-pi, back to quadeso's sign
    np.testing.assert_allclose(sp[:, 3], truth[:, 3], atol=1e-5)


def test_set_point_axes_without_values_stay_nan(tmp_path):
    src = _set_point_flight()
    src["setpoint"][:500, 2] = np.nan  # z under velocity control for the first 5 s
    log = read_ulog(write_ulog(src, tmp_path / "f.ulg", rates={"trajectory_setpoint": 25.0}))
    z = log.setpoint[:, 2]
    assert np.isnan(z[log.t < 4.9]).all() and np.isfinite(z[log.t > 5.1]).all()
    assert np.isfinite(log.setpoint[:, :2]).all()


def test_no_set_point_topic_is_none_and_named_missing(constant, tmp_path):
    log = read_ulog(write_ulog(constant, tmp_path / "f.ulg", missing=["trajectory_setpoint"]))
    assert log.setpoint is None
    assert {"trajectory_setpoint", "vehicle_local_position_setpoint"} <= set(log.missing)


def test_saved_flight_keeps_its_set_point(constant, tmp_path):
    from quadeso.logs.store import load_flight, save_flight

    log = read_ulog(write_ulog(constant, tmp_path / "f.ulg"))
    back = load_flight(save_flight(log, tmp_path / "f.npz"))
    np.testing.assert_array_equal(back.setpoint, log.setpoint)
    np.testing.assert_allclose(log.setpoint[:, :3], np.tile([1.0, -1.0, 2.0], (len(log.t), 1)),
                               atol=1e-6)
