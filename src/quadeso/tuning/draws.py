"""The cases a tuning trains on and a judgement holds out: cases times random draws.

A draw changes what a controller cannot know in advance: the phase of every sine of the
disturbance, the seed of the sensors' noise and of the turbulence, and the plant's mismatch
with the model the controller was designed on (mass, inertia, the rotors' thrust coefficient;
the controller keeps the nominal model).  Draw ``i`` of a role (training or held-out) is fixed
by its run seed alone, and the two roles' seeds are disjoint by construction: a controller is
never judged on a draw it was tuned on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from quadeso.changes import keys_of
from quadeso.errors import ConfigError
from quadeso.scenario import Scenario
from quadeso.validation import check_int, check_nonnegative

MAX_DRAWS = 2**32
"""Most draws of one role (draw i's seed keeps i in its low 32 bits)."""


class Role(IntEnum):
    """Whose draws: a tuning's or a judgement's.  Their run seeds never meet."""

    TRAINING = 0
    HELD_OUT = 1


@dataclass(frozen=True)
class Draws:
    """How the draws of a set of cases are made.

    Attributes
    ----------
    n : int
        Draws per case.
    seed : int
        The stream, 0 <= seed < 2^30: with the role and the draw's number it gives each
        draw's run seed (:meth:`run_seed`).
    mass, inertia, thrust_coefficient : float
        Relative half-width of the uniform mismatch of the plant's mass, of each principal
        moment of inertia and of the rotors' thrust coefficient (0.1: +-10 %).
    phases : bool
        Whether every sine of the disturbance gets a uniform random phase.
    """

    n: int = 4
    seed: int = 0
    mass: float = 0.1
    inertia: float = 0.2
    thrust_coefficient: float = 0.1
    phases: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", check_int("draws", self.n, 1, MAX_DRAWS))
        object.__setattr__(self, "seed", check_int("draw seed", self.seed, 0, 2**30 - 1))
        for name in ("mass", "inertia", "thrust_coefficient"):
            value = check_nonnegative(f"{name} mismatch", getattr(self, name))
            if value >= 1.0:
                raise ConfigError(f"{name} mismatch must be < 1 (a relative half-width), got "
                                  f"{value:g}")
            object.__setattr__(self, name, value)

    def run_seed(self, role: Role, i: int) -> int:
        """The run seed of draw ``i`` of ``role``: stream, role and i in disjoint bits."""
        return ((self.seed << 1 | int(role)) << 32) | i

    def seeds(self, role: Role) -> list[int]:
        """The run seeds of every draw of ``role``."""
        return [self.run_seed(role, i) for i in range(self.n)]

    def changes(self, scenario: Scenario, role: Role) -> dict[str, list[Any]]:
        """Batch changes of ``scenario`` (see :class:`quadeso.batch.Batch`), one per draw.

        The controller's model must be fixed (not following the plant) for the mismatch to
        be one: :func:`with_nominal_model` makes it so.
        """
        seeds = self.seeds(role)
        rngs = [np.random.default_rng(s) for s in seeds]
        out: dict[str, list[Any]] = {"seed": seeds}
        phases = [k for k in keys_of(scenario) if k.startswith("disturbance.")
                  and k.endswith(".phase")] if self.phases else []
        for key in phases:
            out[key] = []
        p = scenario.plant
        for name in ("mass", "ixx", "iyy", "izz"):
            out[f"plant.{name}"] = []
        if scenario.rotors is not None:
            out["rotors.thrust_coefficient"] = []
        for rng in rngs:  # each draw from its own seed: the same draw for any n
            for key in phases:
                out[key].append(float(rng.uniform(0.0, 2.0 * np.pi)))
            out["plant.mass"].append(p.mass * (1.0 + rng.uniform(-self.mass, self.mass)))
            for name in ("ixx", "iyy", "izz"):
                out[f"plant.{name}"].append(
                    getattr(p, name) * (1.0 + rng.uniform(-self.inertia, self.inertia)))
            if scenario.rotors is not None:
                k = scenario.rotors.thrust_coefficient
                out["rotors.thrust_coefficient"].append(
                    k * (1.0 + rng.uniform(-self.thrust_coefficient, self.thrust_coefficient)))
        return out


def with_nominal_model(scenario: Scenario) -> Scenario:
    """``scenario`` whose controller keeps the nominal plant as its model.

    A model left to follow the plant would follow every drawn mismatch too.
    """
    from dataclasses import replace

    ctrl = scenario.controller
    if getattr(ctrl, "model", "absent") is None:
        ctrl = replace(ctrl, model=scenario.plant)
    return replace(scenario, controller=ctrl)


def disjoint(draws: Draws, other: Draws | None = None) -> bool:
    """Whether no run seed is both a training draw of ``draws`` and a held-out one of ``other``.

    ``other`` defaults to ``draws`` itself.
    """
    other = draws if other is None else other
    return not set(draws.seeds(Role.TRAINING)) & set(other.seeds(Role.HELD_OUT))


def case_scenarios(case_names: Sequence[str], controller: str) -> list[tuple[str, Scenario]]:
    """(case name, scenario of ``controller`` there, with the nominal model kept)."""
    from quadeso.compare import cases_of

    return [(case.name, with_nominal_model(case.build(controller)))
            for case in cases_of(list(case_names))]
