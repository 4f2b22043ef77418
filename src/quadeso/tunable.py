"""Tunable design parameters: what a block declares so that any tuner can set it.

A controller or estimator record lists its design parameters (bandwidths, gains, weights) in
its ``TUNABLE`` class attribute, with the bounds a search may explore and their unit; its
``tuned(values)`` returns the record with them set and ``tuning()`` its current values.  By
default each tunable is a field of the record; a record whose design parameter is not a field
(feedback linearization's closed-loop pole, which sets four gains) overrides both.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from quadeso.errors import ConfigError


@dataclass(frozen=True, slots=True)
class Tunable:
    """One design parameter: its name, the bounds a search explores, its unit.

    Attributes
    ----------
    name : str
        The parameter's name (a field of the record unless the record says otherwise).
    low, high : float
        Bounds of the search, 0 < low < high for a ``log`` parameter.
    unit : str
        Its unit (``rad/s``, ``""`` for none).
    log : bool
        Searched on a logarithmic scale (bandwidths and gains: default) or a linear one.
    description : str
        One line for tables and help.
    """

    name: str
    low: float
    high: float
    unit: str
    log: bool = True
    description: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ConfigError(f"tunable {self.name!r}: needs finite bounds low < high, got "
                              f"{self.low!r}, {self.high!r}")
        if self.log and self.low <= 0:
            raise ConfigError(f"tunable {self.name!r}: a log-scaled parameter needs low > 0, "
                              f"got {self.low!r}")


def check_names(record: Any, values: Mapping[str, float]) -> None:
    """Refuse a name in ``values`` that ``record`` does not declare tunable (ConfigError)."""
    names = {t.name for t in record.TUNABLE}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(f"{type(record).__name__} has no tunable {unknown[0]!r}; its "
                          f"tunables: {', '.join(sorted(names)) or 'none'}")


class TunableRecord:
    """What a parameter record that declares tunables provides (a mixin of the block bases).

    By default each tunable is a field of the record; a record whose design parameter is not
    a field overrides :meth:`tuned` and :meth:`tuning`.
    """

    __slots__ = ()

    TUNABLE: ClassVar[tuple[Tunable, ...]] = ()
    """Design parameters a tuner may set, with their bounds."""

    def tuned(self, values: Mapping[str, float]) -> Any:
        """The record with the tunable parameters ``values`` set, checked by its constructor."""
        check_names(self, values)
        return dataclasses.replace(self, **{k: float(v) for k, v in values.items()})

    def tuning(self) -> dict[str, float]:
        """The current value of each tunable parameter."""
        return {t.name: float(getattr(self, t.name)) for t in self.TUNABLE}
