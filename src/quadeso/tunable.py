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
from typing import Any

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


def tuned_fields(record: Any, values: Mapping[str, float]) -> Any:
    """``record`` with the tunable fields ``values`` set (its constructor checks them)."""
    names = {t.name for t in record.TUNABLE}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(f"{type(record).__name__} has no tunable {unknown[0]!r}; its "
                          f"tunables: {', '.join(sorted(names)) or 'none'}")
    return dataclasses.replace(record, **{k: float(v) for k, v in values.items()})


def field_values(record: Any) -> dict[str, float]:
    """The current value of each tunable field of ``record``."""
    return {t.name: float(getattr(record, t.name)) for t in record.TUNABLE}
