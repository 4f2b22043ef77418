"""Reference trajectories R_x, R_y, R_z [m] and R_psi [rad], with exact derivatives."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from quadeso.errors import ConfigError
from quadeso.signals import Channel, ChannelSet, Sine
from quadeso.validation import check_finite, check_nonnegative, check_numbers, show


def _zero() -> Channel:
    return Channel()


@dataclass(frozen=True, slots=True)
class Reference(ChannelSet):
    """Desired outputs, one :class:`quadeso.signals.Channel` per axis (x, y, z, psi)."""

    x: Channel = field(default_factory=_zero)
    y: Channel = field(default_factory=_zero)
    z: Channel = field(default_factory=_zero)
    psi: Channel = field(default_factory=_zero)

    def __post_init__(self) -> None:
        for name in ("x", "y", "z", "psi"):
            if not isinstance(getattr(self, name), Channel):
                raise ConfigError(f"reference channel '{name}' must be a "
                                  f"quadeso.signals.Channel, got {show(getattr(self, name))}")

    @property
    def channels(self) -> tuple[Channel, ...]:
        """The four channels in the order of :data:`quadeso.states.AXES`."""
        return (self.x, self.y, self.z, self.psi)


def hover_reference(position: tuple[float, float, float] = (1.0, -1.0, 2.0),
                    yaw: float = 0.0) -> Reference:
    """Set point (33): [R_x, R_y, R_z] = [1, -1, 2] m.

    Eq. (33) writes "psi(0) = pi/2", the same as the initial heading; a yaw reference of pi/2
    would make the yaw error zero, yet Table I reports psi IAE 2.3562 = 1.5 pi/2, the IAE of the
    yaw loop going from pi/2 to 0.  So the yaw set point is 0, as in the circle experiment (34).
    """
    x, y, z = check_numbers("hover reference position", position, 3, unit="m", labels="xyz")
    return Reference(Channel(x), Channel(y), Channel(z),
                     Channel(check_finite("hover reference yaw", yaw)))


PAPER_CIRCLE_FREQUENCY = 0.1257
"""Angular rate of the circle (34) [rad/s], 2 pi / 50 s rounded as in the paper."""


def circle_reference(radius: float = 5.0, frequency: float = PAPER_CIRCLE_FREQUENCY,
                     height: float = 2.0, yaw: float = 0.0) -> Reference:
    """Circle (34): R_x = r sin(w t), R_y = r sin(w t + pi/2), R_z = height, R_psi = yaw."""
    radius = check_finite("circle radius", radius)
    frequency = check_nonnegative("circle frequency", frequency, unit="rad/s")
    height = check_finite("circle height", height)
    yaw = check_finite("circle yaw", yaw)
    return Reference(Channel(terms=(Sine(radius, frequency),)),
                     Channel(terms=(Sine(radius, frequency, math.pi / 2),)),
                     Channel(height), Channel(yaw))
