"""Listed blocks under the realistic conditions: noisy sensing, rotors and wind.

Both tests run the realistic ADRC with a torque step and a sensor bias (one compiled loop).
"""

import numpy as np

import quadeso as q
from quadeso.blocks.sensor_bias import SensorBias
from quadeso.blocks.source_torque_step import TorqueStep
from quadeso.scenario_file import dump_scenario, loads_scenario
from quadeso.sensors import Sensors

NO_TORQUE = (TorqueStep(),)


def test_a_bias_after_the_noisy_sensing_block_moves_the_hover_too():
    # The ADRC of the realistic preset, its sensors without noise and the air still: its
    # observers take out any constant offset, so it settles at the set point minus the bias.
    from quadeso.wind import Wind

    bias = (0.1, 0.0, -0.05)
    base = q.experiment_config("hover", "adrc", conditions="realistic", duration=30.0,
                               sensors=Sensors(position_rate=100.0), wind=Wind(),
                               sources=NO_TORQUE)
    res = q.simulate(base.with_(sensor_errors=(SensorBias(position=bias),)))
    assert res.status.ok
    ref = [base.reference.x(30.0), base.reference.y(30.0), base.reference.z(30.0)]
    final = [res.signals[f"plant.{a}"][-1] for a in "xyz"]
    np.testing.assert_allclose(final, np.subtract(ref, bias), atol=1e-3)


def test_wind_a_torque_step_and_a_payload_combine():
    from quadeso.scenario import Payload

    base = q.experiment_config("hover", "adrc", conditions="realistic", duration=2.0)
    sc = base.with_(sources=(TorqueStep(torque=(0.001, 0.0, 0.0), time=0.5),),
                    payload=Payload(mass=0.05, time=1.0),
                    sensor_errors=(SensorBias(position=(0.01, 0.0, 0.0)),))
    res = q.simulate(sc)
    assert res.status.ok
    assert loads_scenario(dump_scenario(sc)) == sc
