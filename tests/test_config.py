"""Configuration is validated when it is built, with specific messages."""

import math

import pytest

from quadeso.config import EsoSettings, SimulationConfig
from quadeso.errors import ConfigError
from quadeso.params import PAPER_QUADROTOR, QuadrotorParams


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
        SimulationConfig(dt=0.05)


def test_step_too_large_is_fine_without_an_eso():
    SimulationConfig(controller="sf", feedback="true", dt=0.05)


def test_step_must_divide_duration():
    with pytest.raises(ConfigError, match="does not divide"):
        SimulationConfig(duration=50.0, dt=0.003)


@pytest.mark.parametrize("name,value", [("duration", -1.0), ("duration", 0.0), ("dt", 0.0),
                                        ("dt", math.inf)])
def test_non_positive_times(name, value):
    with pytest.raises(ConfigError, match=name):
        SimulationConfig(**{name: value})


def test_unknown_mode_names_the_choices():
    with pytest.raises(ConfigError, match=r"feedback must be one of \['true', 'nominal'"):
        SimulationConfig(feedback="oracle")


def test_eso_order_range():
    with pytest.raises(ConfigError, match="order_q must be between 5"):
        EsoSettings(order_q=4)
    with pytest.raises(ConfigError, match="omega"):
        EsoSettings(omega_q=-70.0)
