"""What a tuning searches: the design parameters each block declares, mapped to a unit cube.

A controller record declares its tunable parameters in ``TUNABLE`` (a tuple of
:class:`quadeso.tunable.Tunable`: name, bounds, unit, scale), and so does the
estimator's, where the controller runs one.  :class:`Space` collects them for one scenario, as
keys ``controller.NAME`` and ``estimator.NAME``, and maps a point of [0, 1]^d to values
(logarithmically for ``log`` parameters) and to the records that carry them.  Nothing here is
specific to a controller: one a user registers is tuned from its own declaration.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from quadeso.errors import ConfigError
from quadeso.scenario import Scenario
from quadeso.tunable import Tunable
from quadeso.validation import show


@dataclass(frozen=True)
class Parameter:
    """One dimension of a search: the block it belongs to and its declaration."""

    block: str
    """``controller`` or ``estimator``."""
    tunable: Tunable

    @property
    def key(self) -> str:
        """Its dotted key, as scenario and study files write it."""
        return f"{self.block}.{self.tunable.name}"

    def value(self, u: float) -> float:
        """The value at ``u`` in [0, 1] (clipped there)."""
        t, u = self.tunable, min(1.0, max(0.0, float(u)))
        if t.log:
            return math.exp(math.log(t.low) + u * (math.log(t.high) - math.log(t.low)))
        return t.low + u * (t.high - t.low)

    def unit_of(self, value: float) -> float:
        """Where ``value`` sits in [0, 1] (clipped there)."""
        t = self.tunable
        if t.log:
            u = (math.log(value) - math.log(t.low)) / (math.log(t.high) - math.log(t.low))
        else:
            u = (value - t.low) / (t.high - t.low)
        return min(1.0, max(0.0, u))


@dataclass(frozen=True)
class Space:
    """The tunable parameters of one scenario's controller and estimator."""

    parameters: tuple[Parameter, ...]

    @classmethod
    def of(cls, scenario: Scenario) -> Space:
        """The parameters ``scenario``'s controller and estimator declare.

        ConfigError when they declare none (nothing to tune).
        """
        params = [Parameter("controller", t) for t in scenario.controller.TUNABLE]
        if scenario.estimator is not None and scenario.controller.needs_estimator:
            params += [Parameter("estimator", t) for t in scenario.estimator.TUNABLE]
        if not params:
            raise ConfigError(f"{scenario.label} declares no tunable parameter (TUNABLE of "
                              f"{type(scenario.controller).__name__})")
        return cls(tuple(params))

    def __len__(self) -> int:
        return len(self.parameters)

    @property
    def keys(self) -> tuple[str, ...]:
        """The dotted key of each parameter."""
        return tuple(p.key for p in self.parameters)

    def values(self, u: Sequence[float]) -> dict[str, float]:
        """{key: value} at the point ``u`` of the unit cube."""
        u = np.asarray(u, dtype=float)
        if u.shape != (len(self),):
            raise ConfigError(f"a point of this space has {len(self)} coordinates, got shape "
                              f"{u.shape}")
        return {p.key: p.value(x) for p, x in zip(self.parameters, u, strict=True)}

    def point(self, scenario: Scenario) -> np.ndarray:
        """Where ``scenario``'s own values sit in the unit cube (a tuning's start)."""
        current = {**_prefixed("controller", scenario.controller.tuning()),
                   **(_prefixed("estimator", scenario.estimator.tuning())
                      if scenario.estimator is not None else {})}
        return np.array([p.unit_of(current[p.key]) for p in self.parameters])

    def records(self, scenario: Scenario, values: Mapping[str, float]) -> tuple[Any, Any]:
        """(controller, estimator) of ``scenario`` with ``values`` set by their records."""
        unknown = sorted(set(values) - set(self.keys))
        if unknown:
            raise ConfigError(f"no tunable parameter {show(unknown[0])}; this space has "
                              f"{', '.join(self.keys)}")
        ctrl = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("controller.")}
        est = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("estimator.")}
        controller = scenario.controller.tuned(ctrl) if ctrl else scenario.controller
        estimator = scenario.estimator.tuned(est) if est else scenario.estimator
        return controller, estimator

    def apply(self, scenario: Scenario, values: Mapping[str, float]) -> Scenario:
        """``scenario`` with ``values`` set (checked as any scenario is)."""
        controller, estimator = self.records(scenario, values)
        return replace(scenario, controller=controller, estimator=estimator)


def _prefixed(block: str, values: Mapping[str, float]) -> dict[str, float]:
    return {f"{block}.{k}": v for k, v in values.items()}
