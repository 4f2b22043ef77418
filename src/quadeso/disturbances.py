"""External disturbances: forces on the centre of mass and torques about the body axes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from quadeso.errors import ConfigError
from quadeso.signals import Channel, ChannelSet, Sine
from quadeso.states import DISTURBANCE_CHANNELS
from quadeso.validation import check_enum, check_numbers


class DisturbanceEntry(StrEnum):
    """Where the disturbance enters the loop."""

    FORCE = "force"  #: as the forces T_q of eqs. (1)-(3) (physical)
    LINEARIZED_INPUT = "linearized-input"
    """T_q added to the linearized input, q'''' = v_q + T_q: a literal reading of (14) with
    d_q = T_q (not physical: a force in N taken as a snap in m/s^4)."""


def _zero() -> Channel:
    return Channel()


@dataclass(frozen=True, slots=True)
class Disturbance(ChannelSet):
    """Disturbance forces T_x, T_y, T_z [N] (earth frame, eqs. (1)-(3)) and torques [N m].

    Each channel is a constant plus a sum of sines (:class:`quadeso.signals.Channel`);
    ``entry`` says where they act (:class:`DisturbanceEntry`).
    """

    tx: Channel = field(default_factory=_zero)
    ty: Channel = field(default_factory=_zero)
    tz: Channel = field(default_factory=_zero)
    tphi: Channel = field(default_factory=_zero)
    ttheta: Channel = field(default_factory=_zero)
    tpsi: Channel = field(default_factory=_zero)
    entry: DisturbanceEntry = DisturbanceEntry.FORCE

    def __post_init__(self) -> None:
        for name in ("tx", "ty", "tz", "tphi", "ttheta", "tpsi"):
            if not isinstance(getattr(self, name), Channel):
                raise ConfigError(f"disturbance channel '{name}' must be a "
                                  f"quadeso.signals.Channel, got {getattr(self, name)!r}")
        object.__setattr__(self, "entry", check_enum("disturbance entry", self.entry,
                                                     DisturbanceEntry))
        if self.entry is DisturbanceEntry.LINEARIZED_INPUT and self.has_roll_pitch_torque:
            raise ConfigError("entry 'linearized-input' has no channel for roll or pitch torque "
                              "disturbances; use entry 'force'")

    @property
    def channels(self) -> tuple[Channel, ...]:
        """The six channels in the order of :data:`quadeso.states.DISTURBANCE_CHANNELS`."""
        return (self.tx, self.ty, self.tz, self.tphi, self.ttheta, self.tpsi)

    @property
    def has_roll_pitch_torque(self) -> bool:
        """Whether a roll or pitch torque is present (it has no linearized-input counterpart)."""
        return any(ch.offset != 0 or ch.terms for ch in (self.tphi, self.ttheta))


def no_disturbance() -> Disturbance:
    """Zero force and torque."""
    return Disturbance()


def paper_disturbance() -> Disturbance:
    """Eq. (31) of the paper, taken literally.

    T_x = T_y = 5 sin 0.5t + 2 sin 0.5t + 2 sin(2t + pi/2) + sin(3t - pi/3) and
    T_z = 3 sin 1.5t + 2 sin 0.5t + 0.2 sin(t + pi/2) [N].  The first two terms of T_x are the
    same sinusoid, so T_x holds 7 sin 0.5t; both are kept as written.
    """
    txy = Channel(terms=(Sine(5.0, 0.5), Sine(2.0, 0.5), Sine(2.0, 2.0, math.pi / 2),
                         Sine(1.0, 3.0, -math.pi / 3)))
    tz = Channel(terms=(Sine(3.0, 1.5), Sine(2.0, 0.5), Sine(0.2, 1.0, math.pi / 2)))
    return Disturbance(tx=txy, ty=txy, tz=tz)


def constant_disturbance(force: tuple[float, float, float] = (0.0, 0.0, 0.0),
                         torque: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Disturbance:
    """A constant force [N] and torque [N m]."""
    values = (*check_numbers("constant disturbance force", force, 3, unit="N", labels="xyz"),
              *check_numbers("constant disturbance torque", torque, 3, unit="N m",
                             labels=("phi", "theta", "psi")))
    return Disturbance(*(Channel(offset=v) for v in values))


def com_offset_disturbance(offset: tuple[float, float, float], mass: float,
                           gravity: float = 9.81) -> Disturbance:
    """Torque of a centre of mass displaced by ``offset`` [m] (body frame) from the rotors' centre.

    The thrust (0, 0, T) acts at the rotors' centre, at -offset from the centre of mass, so the
    torque about it is (-offset) x (0, 0, T) = (-r_y T, r_x T, 0) [N m] about the body axes.
    T is taken as the hover thrust ``mass`` [kg] times ``gravity`` [m/s^2]: a constant
    torque, exact at hover (the true torque scales with the thrust).  A centre of mass ahead
    (r_x > 0) pitches the nose down (theta grows).
    """
    rx, ry, _ = check_numbers("centre-of-mass offset", offset, 3, unit="m", labels="xyz")
    if not (math.isfinite(mass) and mass > 0):
        raise ConfigError(f"centre-of-mass offset: mass must be a positive number [kg], "
                          f"got {mass!r}")
    thrust = mass * gravity
    return constant_disturbance(torque=(-ry * thrust, rx * thrust, 0.0))


DISTURBANCE_PRESETS = {
    "paper": paper_disturbance,
    "none": no_disturbance,
}
"""Named disturbances the CLI and scenario files accept."""

__all__ = ["DISTURBANCE_CHANNELS", "DISTURBANCE_PRESETS", "Disturbance", "DisturbanceEntry",
           "com_offset_disturbance", "constant_disturbance",
           "no_disturbance", "paper_disturbance"]
