"""Reference trajectories R_x, R_y, R_z [m] and R_psi [rad], with their derivatives.

:class:`Reference` is sums of sines with exact derivatives; :class:`TableReference` is samples
(a logged set point) through an interpolating spline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from quadeso.errors import ConfigError
from quadeso.signals import Channel, ChannelSet, Sine
from quadeso.validation import check_finite, check_nonnegative, check_numbers, show


def _zero() -> Channel:
    return Channel()


@dataclass(frozen=True, slots=True)
class Reference(ChannelSet):
    """Desired outputs, one :class:`quadeso.signals.Channel` per axis (x, y, z, psi)."""

    BLOCK: ClassVar[str] = "sines"
    """Registered name of the reference block that runs this record."""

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

    def check(self, context: Any) -> None:
        """Nothing to refuse: sums of sines have every derivative."""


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


MAX_TABLE_DEGREE = 5
"""Highest degree of a :class:`TableReference`'s spline."""

MAX_TABLE_SAMPLES = 4097
"""Most samples a :class:`TableReference` holds (4096 polynomial pieces per axis)."""

TABLE_DEGREES = (1, 3, 5)
"""Degrees of the interpolating spline a :class:`TableReference` may use."""


def _samples(name: str, value: object) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"table reference {name} must be numbers, got {show(value)}") from None
    if arr.ndim != 1:
        raise ConfigError(f"table reference {name} must be a list of numbers, got shape "
                          f"{arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ConfigError(f"table reference {name}[{bad[0]}] = {arr[bad[0]]} is not finite")
    return tuple(arr.tolist())


@dataclass(frozen=True, slots=True)
class TableReference:
    """Desired outputs given as samples, interpolated by a spline (a logged set point).

    Between samples each axis follows the interpolating spline of ``degree`` through its
    samples (scipy's ``make_interp_spline``, not-a-knot ends), whose derivatives up to
    ``degree - 1`` are continuous; a controller that feeds the reference's derivatives
    forward reads them from the spline.  Before the first and after the last sample the
    reference holds the end value, with zero derivatives.

    Attributes
    ----------
    time : tuple of float
        Sample times [s] of the scenario's clock, strictly increasing.
    x, y, z : tuple of float
        Position set point at those times [m] (earth frame, z up).
    psi : tuple of float
        Heading set point [rad] (unwrapped: no jumps of 2 pi).
    degree : int
        1 (piecewise linear), 3 (cubic) or 5 (quintic, the default: continuous up to the
        fourth derivative, which relative degree 4 feeds forward).
    origin : float
        Time of the source (a flight log's clock) at t = 0 of the scenario [s]; only for
        comparing the run with its source.
    """

    BLOCK: ClassVar[str] = "table"
    """Registered name of the reference block that runs this record."""

    time: tuple[float, ...] = (0.0, 1.0)
    x: tuple[float, ...] = (0.0, 0.0)
    y: tuple[float, ...] = (0.0, 0.0)
    z: tuple[float, ...] = (0.0, 0.0)
    psi: tuple[float, ...] = (0.0, 0.0)
    degree: int = 5
    origin: float = 0.0

    def __post_init__(self) -> None:
        columns = {name: _samples(name, getattr(self, name))
                   for name in ("time", "x", "y", "z", "psi")}
        n = len(columns["time"])
        for name, col in columns.items():
            if len(col) != n:
                raise ConfigError(f"table reference {name} has {len(col)} samples, time has "
                                  f"{n}: every column needs one value per time")
            object.__setattr__(self, name, col)
        if not isinstance(self.degree, int) or isinstance(self.degree, bool) or (
                self.degree not in TABLE_DEGREES):
            raise ConfigError(f"table reference degree must be one of {list(TABLE_DEGREES)}, "
                              f"got {show(self.degree)}")
        if n < self.degree + 1:
            raise ConfigError(f"table reference of degree {self.degree} needs at least "
                              f"{self.degree + 1} samples, got {n}")
        if n > MAX_TABLE_SAMPLES:
            raise ConfigError(f"table reference has {n} samples, at most {MAX_TABLE_SAMPLES} "
                              f"fit the compiled block; resample it (TableReference."
                              f"from_samples(..., max_samples=...))")
        steps = np.diff(columns["time"])
        back = np.flatnonzero(steps <= 0.0)
        if back.size:
            i = int(back[0])
            raise ConfigError(f"table reference time must increase strictly: time[{i + 1}] = "
                              f"{columns['time'][i + 1]} follows time[{i}] = "
                              f"{columns['time'][i]}")
        object.__setattr__(self, "origin", check_finite("table reference origin", self.origin))

    @classmethod
    def from_samples(cls, t: Any, position: Any, yaw: Any, *, degree: int = 5,
                     origin: float = 0.0, max_samples: int = MAX_TABLE_SAMPLES
                     ) -> TableReference:
        """The reference through ``position`` (n, 3) [m] and ``yaw`` (n,) [rad] at times ``t``.

        The yaw is unwrapped.  More than ``max_samples`` samples are thinned to an even grid
        of ``max_samples`` points over the same span (linear interpolation of the samples).
        """
        t = np.asarray(t, dtype=float)
        pos = np.asarray(position, dtype=float).reshape(len(t), 3)
        psi = np.unwrap(np.asarray(yaw, dtype=float).reshape(len(t)))
        if len(t) > max_samples:
            grid = np.linspace(t[0], t[-1], max_samples)
            pos = np.column_stack([np.interp(grid, t, pos[:, i]) for i in range(3)])
            psi = np.interp(grid, t, psi)
            t = grid
        return cls(tuple(t), tuple(pos[:, 0]), tuple(pos[:, 1]), tuple(pos[:, 2]), tuple(psi),
                   degree=degree, origin=origin)

    @property
    def values(self) -> np.ndarray:
        """The samples (n, 4): x, y, z, psi."""
        return np.column_stack([self.x, self.y, self.z, self.psi])

    def spline(self) -> Any:
        """The interpolating spline of the four axes (scipy ``BSpline``, values (n, 4))."""
        from scipy.interpolate import make_interp_spline

        return make_interp_spline(np.asarray(self.time), self.values, k=self.degree)

    def polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """(breaks (m + 1,), coefficients (4, m, 6)): the spline piece by piece.

        On piece i, axis j is sum_k c[j, i, k] (t - breaks[i])^k (ascending powers, padded
        with zeros above ``degree``).
        """
        from scipy.interpolate import PPoly

        spline = self.spline()
        pieces = [PPoly.from_spline((spline.t, spline.c[:, j], spline.k)) for j in range(4)]
        # from_spline repeats the end knots: keep the pieces of positive length.
        x = pieces[0].x
        keep = np.flatnonzero(np.diff(x) > 0.0)
        breaks = np.append(x[keep], x[keep[-1] + 1])
        coef = np.zeros((4, len(keep), MAX_TABLE_DEGREE + 1))
        for j, pp in enumerate(pieces):
            coef[j, :, :self.degree + 1] = pp.c[::-1, keep].T    # ascending powers
        return breaks, coef

    def __call__(self, t: float | np.ndarray, order: int = 0) -> np.ndarray:
        """Values (or ``order``-th derivatives) of the four axes at ``t``; shape (4, ...)."""
        t = np.asarray(t, dtype=float)
        spline = self.spline()
        inside = (t >= self.time[0]) & (t <= self.time[-1])
        clipped = np.clip(t, self.time[0], self.time[-1])
        out = spline(clipped, nu=order) if order <= self.degree else np.zeros(
            (*t.shape, 4))
        if order > 0:
            out = np.where(inside[..., None], out, 0.0)
        return np.moveaxis(np.asarray(out), -1, 0)

    def check(self, context: Any) -> None:
        """Refuse a controller that feeds forward derivatives the spline does not have."""
        order = context.reference_order
        if order > self.degree - 1:
            raise ConfigError(f"the controller feeds the reference's derivatives forward up to "
                              f"order {order}, and a table reference of degree {self.degree} "
                              f"has continuous derivatives up to order {self.degree - 1}: use "
                              f"degree 5")
