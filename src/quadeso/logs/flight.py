"""A flight on one uniform time grid, in quadeso's frames and units.

Frames.  quadeso's earth frame has z up and its body frame z along the thrust (see
:mod:`quadeso.blocks.plant`).  PX4 logs in NED (x north, y east, z down) and FRD (x forward,
y right, z down).  A rotation by pi about the north (forward) axis takes each to quadeso's:
earth NWU (x north, y west, z up) and body FLU (x forward, y left, z up), so that

    x = x_N,  y = -y_E,  z = -z_D;   body: x = x_F, y = -y_R, z = -z_D;

and, for ZYX Euler angles, phi = phi_PX4, theta = -theta_PX4, psi = -psi_PX4.  Readers apply
it once; everything downstream is in quadeso's frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadeso.errors import ConfigError
from quadeso.params import PAPER_QUADROTOR

GRAVITY: float = PAPER_QUADROTOR.gravity
"""Gravity a flight is replayed and identified with by default [m/s^2] (the paper plant's)."""


def valid_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """The runs of consecutive True in ``valid``: (start, stop) index pairs, stop exclusive."""
    v = np.concatenate([[False], np.asarray(valid, bool), [False]])
    edges = np.flatnonzero(v[1:] != v[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def thrust_direction(attitude: np.ndarray) -> np.ndarray:
    """R(eta) e3 (n, 3), the body z axis in the earth frame, of ZYX Euler angles (n, 3)."""
    phi, theta, psi = attitude[:, 0], attitude[:, 1], attitude[:, 2]
    cf, sf, ct, st, cp, sp = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))
    return np.column_stack([cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct])


class LogError(ConfigError):
    """A flight log that cannot be used: unreadable, truncated, or without what is needed."""


@dataclass(frozen=True)
class FlightLog:
    """One flight, resampled to a uniform grid (see the module for the frames).

    Attributes
    ----------
    t : ndarray (n,)
        Time since the log's start [s], uniform at ``rate``.
    rate : float
        Rate of the grid [Hz].
    position : ndarray (n, 3)
        Position [m], earth frame (NWU).
    velocity : ndarray (n, 3)
        Velocity [m/s], earth frame.
    attitude : ndarray (n, 3)
        ZYX Euler angles (phi, theta, psi) [rad] of the body frame (FLU).
    rates : ndarray (n, 3)
        Body angular velocity [rad/s], body frame.
    thrust : ndarray (n,)
        Collective thrust command along body z, in ``thrust_unit``.
    thrust_unit : str
        ``"normalized"`` (0 to 1 of the largest thrust, as PX4's vehicle_thrust_setpoint) or
        ``"N"``.
    valid : ndarray of bool (n,)
        False where the grid point lies in a gap or dropout of a signal it needs: nothing is
        interpolated across a gap; those points hold NaN.
    gaps : tuple of (float, float)
        Intervals [s] with no samples of some needed topic (dropouts included).
    phases : tuple of (float, str)
        Flight phases from the log's mode changes: (time [s], name), e.g. takeoff, hover,
        manoeuvre, landing; empty when the log has none.
    topics : dict
        Signal name -> topic (and field) it came from.
    missing : tuple of str
        Topics the reader looked for and did not find.
    source : str
        Path of the log.
    setpoint : ndarray (n, 4) or None
        The position controller's set point: x, y, z [m] (earth frame) and heading psi [rad],
        unwrapped; NaN where the log has none (an axis not under position control, or a gap);
        None when the log has no set point topic.
    """

    t: np.ndarray
    rate: float
    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray
    rates: np.ndarray
    thrust: np.ndarray
    thrust_unit: str = "normalized"
    valid: np.ndarray | None = None
    gaps: tuple[tuple[float, float], ...] = ()
    phases: tuple[tuple[float, str], ...] = ()
    topics: dict[str, str] = field(default_factory=dict)
    missing: tuple[str, ...] = ()
    source: str = ""
    setpoint: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.t)
        for name, width in (("position", 3), ("velocity", 3), ("attitude", 3), ("rates", 3)):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n, width):
                raise LogError(f"flight log {name} must be ({n}, {width}), got {a.shape}")
            object.__setattr__(self, name, a)
        thrust = np.asarray(self.thrust, dtype=float)
        if thrust.shape != (n,):
            raise LogError(f"flight log thrust must be ({n},), got {thrust.shape}")
        object.__setattr__(self, "thrust", thrust)
        if self.setpoint is not None:
            sp = np.asarray(self.setpoint, dtype=float)
            if sp.shape != (n, 4):
                raise LogError(f"flight log setpoint must be ({n}, 4), got {sp.shape}")
            object.__setattr__(self, "setpoint", sp)
        if self.thrust_unit not in ("normalized", "N"):
            raise LogError(f"thrust_unit must be 'normalized' or 'N', got {self.thrust_unit!r}")
        valid = np.ones(n, dtype=bool) if self.valid is None else np.asarray(self.valid, bool)
        if valid.shape != (n,):
            raise LogError(f"flight log valid must be ({n},), got {valid.shape}")
        object.__setattr__(self, "valid", valid)
        if not self.rate > 0:
            raise LogError(f"flight log rate must be > 0 Hz, got {self.rate!r}")

    @property
    def duration(self) -> float:
        """Length of the grid [s]."""
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def segment(self, start: float, stop: float) -> FlightLog:
        """The part of the flight with start <= t < stop [s]."""
        from dataclasses import replace

        keep = (self.t >= start) & (self.t < stop)
        return replace(self, t=self.t[keep], position=self.position[keep],
                       velocity=self.velocity[keep], attitude=self.attitude[keep],
                       rates=self.rates[keep], thrust=self.thrust[keep],
                       valid=self.valid[keep],
                       setpoint=None if self.setpoint is None else self.setpoint[keep])


__all__ = ["GRAVITY", "FlightLog", "LogError", "thrust_direction", "valid_runs"]
