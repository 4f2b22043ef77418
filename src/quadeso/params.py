"""Physical parameters of the quadrotor, and the paper's values in one named place."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from quadeso.errors import ConfigError
from quadeso.validation import check_positive

# Positions of the parameters in the packed float array the numerical core uses.
MASS = 0
IXX = 1
IYY = 2
IZZ = 3
GRAVITY = 4
N_PARAMS = 5


@dataclass(frozen=True, slots=True)
class QuadrotorParams:
    """Rigid-body parameters of the quadrotor model, eqs. (1)-(6) of the paper.

    Attributes
    ----------
    mass : float
        Total mass m [kg].
    ixx, iyy, izz : float
        Moments of inertia I_x, I_y, I_z about the body axes [kg m^2].
    gravity : float
        Gravitational acceleration a_g [m s^-2], acting along -z of the earth frame.
    """

    mass: float
    ixx: float
    iyy: float
    izz: float
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_positive(f"quadrotor parameter '{f.name}'",
                                                            getattr(self, f.name)))

    @property
    def hover_thrust(self) -> float:
        """Thrust that balances gravity, m * a_g [N]."""
        return self.mass * self.gravity

    def to_array(self) -> np.ndarray:
        """Pack into the float array layout of the numerical core (see MASS, IXX, ...)."""
        out = np.empty(N_PARAMS)
        out[MASS], out[IXX], out[IYY], out[IZZ], out[GRAVITY] = (
            self.mass, self.ixx, self.iyy, self.izz, self.gravity)
        return out

    def scaled(self, **factors: float) -> QuadrotorParams:
        """Return a copy with some parameters multiplied by factors, e.g. ``scaled(mass=1.2)``."""
        values = asdict(self)
        for name, factor in factors.items():
            if name not in values:
                raise ConfigError(f"unknown quadrotor parameter '{name}'; "
                                  f"known: {', '.join(values)}")
            values[name] *= check_positive(f"scale factor of '{name}'", factor)
        return QuadrotorParams(**values)


PAPER_QUADROTOR = QuadrotorParams(mass=0.6, ixx=0.005796, iyy=0.005796, izz=0.010296, gravity=9.81)
"""Section IV of the paper (values adopted there from its reference [5])."""
