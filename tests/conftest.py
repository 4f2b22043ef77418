import numpy as np
import pytest

from quadeso.scenario import Scenario


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_state(rng, thrust=5.0):
    """A plant state away from singularities, with non-trivial rates."""
    from quadeso.states import S

    x = rng.normal(size=14)
    x[S.ZETA] = thrust + rng.uniform(0.0, 2.0)
    x[S.PHI] = rng.uniform(-0.8, 0.8)
    x[S.THETA] = rng.uniform(-0.8, 0.8)
    x[S.PSI] = rng.uniform(-3.0, 3.0)
    return x


@pytest.fixture
def short_config():
    return Scenario(duration=2.0)
