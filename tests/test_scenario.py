"""Scenarios are validated when they are built, with specific messages."""

import math

import numpy as np
import pytest

from quadeso.blocks.control.dfl import FeedbackLinearization
from quadeso.blocks.control.pid import CascadedPID
from quadeso.blocks.estimation import EsoSettings
from quadeso.design import StateFeedbackGains
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.params import PAPER_QUADROTOR, QuadrotorParams
from quadeso.scenario import InitialCondition, Scenario, default_dt


@pytest.mark.parametrize("field", ["mass", "ixx", "iyy", "izz", "gravity"])
@pytest.mark.parametrize("value", [-0.6, 0.0, math.nan])
def test_bad_physical_parameters(field, value):
    values = {"mass": 0.6, "ixx": 1.0, "iyy": 1.0, "izz": 1.0, "gravity": 9.81, field: value}
    with pytest.raises(ConfigError, match=field):
        QuadrotorParams(**values)


def test_unknown_parameter_in_scaling():
    with pytest.raises(ConfigError, match="unknown quadrotor parameter 'mas'"):
        PAPER_QUADROTOR.scaled(mas=1.1)


def test_step_too_large_for_observer_names_the_limit():
    with pytest.raises(ConfigError, match=r"omega_q = 70.*omega\*dt = 3\.5.*use dt < 0\.039"):
        Scenario(dt=0.05)


def test_step_too_large_is_fine_without_an_eso():
    Scenario(controller=FeedbackLinearization(compensate=False), estimator=None, dt=0.05)


def test_compensation_needs_an_estimator():
    with pytest.raises(ConfigError, match="reads an estimator"):
        Scenario(controller=FeedbackLinearization(compensate=True), estimator=None)


def test_step_must_divide_duration():
    with pytest.raises(ConfigError, match="does not divide"):
        Scenario(duration=50.0, dt=0.003)


@pytest.mark.parametrize("name,value", [("duration", -1.0), ("duration", 0.0), ("dt", 0.0),
                                        ("dt", math.inf), ("dt", "0.1"), ("record_every", 0),
                                        ("record_every", 1.5)])
def test_bad_times_name_the_field(name, value):
    with pytest.raises(ConfigError, match=name):
        Scenario(**{name: value})


def test_numpy_scalars_are_numbers():
    sc = Scenario(dt=np.float64(0.005), duration=np.int64(5), record_every=np.int64(2),
                  plant=QuadrotorParams(np.float32(0.6), 0.005796, 0.005796, 0.010296))
    assert sc.n_steps == 1000 and type(sc.duration) is float and type(sc.record_every) is int
    assert type(sc.plant.mass) is float


def test_unknown_mode_names_the_choices():
    with pytest.raises(ConfigError, match=r"feedback must be one of \['true', 'nominal'"):
        FeedbackLinearization(feedback="oracle")
    with pytest.raises(ConfigError, match=r"execution must be one of"):
        Scenario(execution="discrete")


def test_eso_order_range():
    with pytest.raises(ConfigError, match="order_q must be between 5"):
        EsoSettings(order_q=4)
    with pytest.raises(ConfigError, match="omega"):
        EsoSettings(omega_q=-70.0)
    with pytest.raises(ConfigError, match="omega_q"):
        EsoSettings(omega_q=1e308 * 10)


def test_wrong_types_are_refused_when_built():
    with pytest.raises(ConfigError, match="gains"):
        FeedbackLinearization(gains=None)
    with pytest.raises(ConfigError, match="plant"):
        Scenario(plant=None)
    with pytest.raises(ConfigError, match="estimator"):
        Scenario(estimator={"omega_q": 70})
    with pytest.raises(ConfigError, match="initial thrust must be >= 0"):
        InitialCondition(thrust=-1.0)


def test_unstable_gains_list_the_poles():
    with pytest.raises(ConfigError, match=r"K_x = \[81.0, -108.0.*unstable.*poles"):
        StateFeedbackGains.from_k([[81, -108, 54, 12], [81, 108, 54, 12], [81, 108, 54, 12],
                                   [6, 9]])


def test_sampled_execution_is_checked_at_build_time():
    with pytest.raises(ConfigError, match="needs a control_rate"):
        Scenario(execution="sampled")
    with pytest.raises(ConfigError, match="not a whole number of plant steps"):
        Scenario(execution="sampled", control_rate=300.0, dt=0.001)
    with pytest.raises(ConfigError, match="control_rate is for sampled execution"):
        Scenario(control_rate=500.0)
    with pytest.raises(ConfigError, match="measurement_delay"):
        Scenario(measurement_delay=2)
    with pytest.raises(ConfigError, match="forward-Euler ESO"):
        Scenario(execution="sampled", control_rate=30.0, dt=1 / 300,
                 estimator=EsoSettings(discretization="euler"))


def test_default_step_divides_the_control_period():
    assert default_dt() == 0.005
    assert default_dt(500.0) == pytest.approx(0.002)
    assert default_dt(150.0) == pytest.approx(1 / 150 / 2)
    sc = experiment_config("hover", "sf-eso", execution="sampled", control_rate=500.0)
    assert sc.steps_per_sample == 1 and sc.dt == pytest.approx(0.002)


def test_experiment_options_are_checked():
    with pytest.raises(ConfigError, match="no option 'feedback'"):
        experiment_config("hover", "pid", feedback="true")
    with pytest.raises(ConfigError, match="controller 'sf' has no option 'speed'"):
        experiment_config("hover", "sf", speed=3)
    with pytest.raises(ConfigError, match="unknown controller 'mpc'"):
        experiment_config("hover", "mpc")
    with pytest.raises(ConfigError, match="max_tilt"):
        CascadedPID(max_tilt=2.0)


def test_defaults_agree_between_api_and_experiments():
    """The scenario's defaults are the paper reading's: SF-ESO with true-state feedback."""
    assert Scenario().controller == experiment_config("hover", "sf-eso").controller


# -- settings passed in are honoured or refused, never replaced by a preset -----------------


def test_an_eso_passed_in_keeps_its_init_and_multirate():
    from dataclasses import replace

    from quadeso.blocks.estimation import EsoInit, MultiRate
    from quadeso.blocks.estimation_ldo import LdoSettings

    for key in ("eso", "estimator"):
        sc = experiment_config("hover", "sf-eso", **{key: EsoSettings(init="measurement")})
        assert sc.estimator.init is EsoInit.MEASUREMENT, key
    # The realistic preset's init and multirate apply to fields left at their defaults ...
    sc = experiment_config("hover", "sf-eso", conditions="realistic",
                           eso=EsoSettings(omega_q=40.0))
    assert (sc.estimator.init, sc.estimator.multirate) == (EsoInit.MEASUREMENT,
                                                            MultiRate.PREDICT)
    # ... not to those the caller set, and the keywords set the defaults too.
    sc = experiment_config("hover", "sf-eso", conditions="realistic",
                           eso=EsoSettings(init="zero", multirate="hold"),
                           eso_init="zero", eso_multirate="hold")
    assert (sc.estimator.init, sc.estimator.multirate) == (EsoInit.ZERO, MultiRate.HOLD)
    sc = experiment_config("hover", "sf-eso", eso=EsoSettings(init="measurement"),
                           eso_init="measurement")
    assert sc.estimator.init is EsoInit.MEASUREMENT
    with pytest.raises(ConfigError, match="eso_init = 'true' contradicts the ESO's init "
                                          "'measurement'"):
        experiment_config("hover", "sf-eso", eso=EsoSettings(init="measurement"),
                          eso_init="true")
    with pytest.raises(ConfigError, match="eso_multirate = 'hold' contradicts"):
        experiment_config("hover", "sf-eso", execution="sampled", control_rate=500.0,
                          eso=EsoSettings(multirate="predict"), eso_multirate="hold")
    with pytest.raises(ConfigError, match="both set the ESO's initial state"):
        experiment_config("hover", "sf-eso", eso_init="zero",
                          estimator_changes={"init": "measurement"})
    # An estimator without those fields is left alone.
    ldo = experiment_config("hover", "sf-ldo", ldo=LdoSettings(omega_q=20.0)).estimator
    assert ldo == replace(LdoSettings(), omega_q=20.0)


def test_a_disturbance_passed_in_keeps_its_entry():
    from dataclasses import replace

    from quadeso.disturbances import DisturbanceEntry, no_disturbance, paper_disturbance

    linearized = replace(paper_disturbance(), entry="linearized-input")
    sc = experiment_config("hover", "sf-eso", disturbance=linearized)
    assert sc.disturbance.entry is DisturbanceEntry.LINEARIZED_INPUT
    assert sc.disturbance == linearized
    # A disturbance at the default entry takes the reading's (the CLI's presets rely on it).
    sc = experiment_config("hover", "sf-eso", reading="linearized-input",
                           disturbance=no_disturbance())
    assert sc.disturbance.entry is DisturbanceEntry.LINEARIZED_INPUT
    assert experiment_config("hover", "sf-eso", disturbance=linearized,
                             entry="linearized-input").disturbance == linearized
    with pytest.raises(ConfigError, match="entry = 'force' contradicts the disturbance's "
                                          "entry 'linearized-input'"):
        experiment_config("hover", "sf-eso", disturbance=linearized, entry="force")


# -- numpy floats as steps and durations --------------------------------------------------------


def test_a_float32_step_is_the_decimal_it_prints():
    """np.float32(0.005) is 0.004999999888 as a double, which does not divide 50 s; its
    shortest decimal, 0.005, is the same float32 and does, so it is the step."""
    step = np.float32(0.005)
    assert float(step) != 0.005 and np.float32(0.005) == step
    sc = experiment_config("hover", "sf-eso", dt=step)
    assert type(sc.dt) is float and sc.dt == 0.005 and sc.n_steps == 10_000
    sc = Scenario(dt=np.float32(0.002), duration=np.float32(0.1), execution="sampled",
                  control_rate=np.float32(500.0))
    assert (sc.dt, sc.duration, sc.control_rate, sc.n_steps) == (0.002, 0.1, 500.0, 50)
    assert Scenario(dt=np.float16(0.01), duration=1.0).n_steps == 100
    # A double keeps every digit: the float64 of float32(0.005) does not divide 50 s.
    with pytest.raises(ConfigError) as err:
        Scenario(dt=np.float64(step), duration=50.0)
    message = str(err.value)
    assert "dt = 0.004999999888241291 s" in message and "10000.0002235 steps" in message
    assert "Use e.g. dt = 0.005 s" in message, message


def test_a_step_that_does_not_divide_is_shown_with_the_digits_that_differ():
    with pytest.raises(ConfigError) as err:
        Scenario(dt=0.00499999, duration=1.0)
    message = str(err.value)
    # Not "dt = 0.005 s does not divide ... (200 steps)", which contradicts itself.
    assert "dt = 0.00499999 s does not divide duration = 1 s (200.00040000" in message, message
    assert "Use e.g. dt = 0.005 s" in message
    with pytest.raises(ConfigError, match=r"\(16666\.6666667 steps\).*dt = 0\.002999940001 s"):
        Scenario(dt=0.003, duration=50.0)
