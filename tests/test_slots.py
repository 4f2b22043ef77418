"""Listed blocks: disturbance sources the loop sums and sensor errors it applies."""

import numpy as np
import pytest

import quadeso as q
from quadeso.batch import Batch, run_batch
from quadeso.blocks.sensor_bias import SensorBias
from quadeso.blocks.source_torque_step import TorqueStep
from quadeso.cli import main
from quadeso.disturbances import constant_disturbance
from quadeso.errors import ConfigError
from quadeso.scenario_file import loads_scenario
from quadeso.states import AXES


def same_metrics(a, b, rel=1e-12):
    for axis in AXES:
        for name in ("iae", "ise", "effort"):
            assert getattr(a, name)[axis] == pytest.approx(getattr(b, name)[axis], rel=rel,
                                                           abs=1e-14), (name, axis)


# These tests run the PID with a torque step and a sensor bias, one of them zero where a test
# needs only the other: a zero bias adds 0.0 to the measured position, a zero step 0.0 to the
# torque, so that all of them share one compiled loop with the command-line test.
NO_TORQUE = (TorqueStep(),)
NO_BIAS = (SensorBias(),)


def test_a_torque_step_from_zero_is_the_constant_torque_of_the_disturbance_block():
    torque = (0.002, -0.003, 0.001)
    base = q.experiment_config("hover", "pid", duration=3.0, disturbance=q.no_disturbance())
    by_source = q.simulate(base.with_(sources=(TorqueStep(torque=torque),),
                                      sensor_errors=NO_BIAS))
    by_block = q.simulate(base.with_(disturbance=constant_disturbance(torque=torque)))
    same_metrics(by_source.metrics, by_block.metrics)
    for i, name in enumerate(("phi", "theta", "psi")):
        np.testing.assert_allclose(by_source.signals[f"disturbance.torque_{name}"], torque[i])


def test_a_source_adds_to_the_disturbance_block_while_it_acts():
    base = q.experiment_config("hover", "pid", duration=2.0, sensor_errors=NO_BIAS)
    step = TorqueStep(torque=(0.0, 0.004, 0.0), time=0.5, duration=1.0)
    res = q.simulate(base.with_(sources=(step,)))
    plain = q.simulate(base.with_(sources=NO_TORQUE))
    t = res.t
    extra = res.signals["disturbance.torque_theta"] - plain.signals["disturbance.torque_theta"]
    inside = (t >= 0.5) & (t < 1.5)
    np.testing.assert_allclose(extra[inside], 0.004, atol=1e-15)
    np.testing.assert_allclose(extra[~inside], 0.0, atol=1e-15)
    np.testing.assert_array_equal(res.signals["disturbance.force_x"],
                                  plain.signals["disturbance.force_x"])


def test_zero_sources_and_errors_leave_the_loop_bit_for_bit_as_it_was():
    base = q.experiment_config("hover", "pid", duration=2.0)
    zero = q.simulate(base.with_(sources=NO_TORQUE, sensor_errors=NO_BIAS))
    plain = q.simulate(base)
    same_metrics(zero.metrics, plain.metrics, rel=0)


def test_a_position_bias_moves_the_hover_by_the_bias():
    # The PID drives the measured position to the set point: the craft settles at R - b.
    bias = (0.2, -0.1, 0.05)
    base = q.experiment_config("hover", "pid", duration=30.0, disturbance=q.no_disturbance(),
                               sources=NO_TORQUE)
    res = q.simulate(base.with_(sensor_errors=(SensorBias(position=bias),)))
    assert res.status.ok
    ref = [base.reference.x(30.0), base.reference.y(30.0), base.reference.z(30.0)]
    final = [res.signals[f"plant.{a}"][-1] for a in "xyz"]
    np.testing.assert_allclose(final, np.subtract(ref, bias), atol=1e-4)


def test_a_yaw_bias_turns_the_craft_by_the_bias():
    base = q.experiment_config("hover", "pid", duration=20.0, disturbance=q.no_disturbance(),
                               sources=NO_TORQUE)
    res = q.simulate(base.with_(sensor_errors=(SensorBias(attitude=(0.0, 0.0, 0.1)),)))
    assert res.signals["plant.psi"][-1] == pytest.approx(-0.1, abs=1e-5)


def test_a_sensor_error_is_not_the_exact_state_for_the_oracle():
    with pytest.raises(ConfigError, match="oracle"):
        q.experiment_config("hover", "sf-eso", sensor_errors=(SensorBias(),))


def test_listed_blocks_vary_in_a_batch_as_in_single_runs():
    base = q.experiment_config("hover", "pid", duration=1.0, sensor_errors=NO_BIAS,
                               sources=(TorqueStep(torque=(0.0, 0.002, 0.0)),))
    vary = {"sources[0].time": [0.0, 0.5], "sources[0].torque": [[0.0, 0.002, 0.0],
                                                                 [0.001, 0.0, 0.0]]}
    out = run_batch(Batch(base, vary))
    for i in range(2):
        single = q.simulate(q.apply_changes(base, {k: v[i] for k, v in vary.items()}))
        same_metrics(out.metrics(i), single.metrics, rel=1e-9)


def test_scenario_files_name_listed_blocks_by_kind():
    text = '''estimator = "none"

[controller]
kind = "pid"

[[sources]]
kind = "torque-step"
torque = [0.0, 0.01, 0.0]
time = 2.0

[[sensor_errors]]
kind = "bias"
position = [0.1, 0.0, 0.0]
'''
    sc = loads_scenario(text)
    assert sc.sources == (TorqueStep(torque=(0.0, 0.01, 0.0), time=2.0),)
    assert sc.sensor_errors == (SensorBias(position=(0.1, 0.0, 0.0)),)
    with pytest.raises(ConfigError, match=r"sources\[0\]\.kind: must be one of"):
        loads_scenario('estimator = "none"\n[controller]\nkind = "pid"\n'
                       '[[sources]]\nkind = "gust"\n')
    with pytest.raises(ConfigError, match=r"sources\[0\]\.time"):
        loads_scenario('estimator = "none"\n[controller]\nkind = "pid"\n'
                       '[[sources]]\nkind = "torque-step"\ntime = -1.0\n')


def test_the_command_line_adds_a_torque_step_and_a_sensor_bias(capsys):
    code = main(["simulate", "--controller", "pid", "--duration", "1", "--json",
                 "--torque-step", "0.5:0,0.01,0", "--sensor-bias", "0.05,0,0:0,0,0.01"])
    assert code == 0
    out = capsys.readouterr().out
    assert '"status": "ok"' in out
    for bad in ("0.5:0,0.01", "x:0,0,0", "-1:0,0,0", "0:0,0,0:0", "0:0,0,0:1:2"):
        with pytest.raises(SystemExit) as stop:
            main(["simulate", "--torque-step", bad])
        assert stop.value.code == 2
    with pytest.raises(SystemExit):
        main(["simulate", "--sensor-bias", "1,2"])


def test_too_many_sources_are_refused():
    with pytest.raises(ConfigError, match="at most 2"):
        q.experiment_config("hover", "sf", sources=(TorqueStep(),) * 3)
    with pytest.raises(ConfigError, match="tuple of DisturbanceSource"):
        q.experiment_config("hover", "sf", sources=(SensorBias(),))
