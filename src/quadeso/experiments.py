"""The paper's two experiments, its reported numbers, and the readings of its open choices."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from quadeso.config import (
    Controller,
    DisturbanceEntry,
    EsoInit,
    Feedback,
    SimulationConfig,
)
from quadeso.errors import ConfigError
from quadeso.references import circle_reference, hover_reference


class Experiment(StrEnum):
    """Simulation experiments of Section IV."""

    HOVER = "hover"  #: Experiment 1, set point (33)
    CIRCLE = "circle"  #: Experiment 2, circle (34)


PAPER_TABLES: dict[str, dict[str, dict[str, float]]] = {
    "hover": {  # Table I
        "SF": {"x": 7.2145, "y": 7.2064, "z": 7.0082, "psi": 2.3562},
        "SF-ESO": {"x": 3.1051, "y": 3.1027, "z": 2.9901, "psi": 2.3562},
    },
    "circle": {  # Table II
        "SF": {"x": 25.9657, "y": 32.8302, "z": 7.0059, "psi": 2.3562},
        "SF-ESO": {"x": 25.6592, "y": 32.4668, "z": 2.9891, "psi": 2.3563},
    },
}
"""IAE values of Tables I and II, exactly as printed."""

PAPER_REDUCTIONS: dict[str, dict[str, float]] = {
    "hover": {"x": 56.9603, "y": 56.9452, "z": 57.3343, "psi": 0.0},
    "circle": {"x": 1.1804, "y": 1.1069, "z": 57.3345, "psi": 0.0},
}
"""'Reduction (%)' rows of Tables I and II, as printed."""

CONTROLLER_LABEL = {Controller.SF: "SF", Controller.SF_ESO: "SF-ESO"}


@dataclass(frozen=True, slots=True)
class Reading:
    """One reading of the paper's open choices (see the README's interpretation table).

    Attributes
    ----------
    name : str
    feedback, entry, eso_init
        The choices; everything else (m g initial thrust, 50 s, RK4) is shared.
    description : str
    """

    name: str
    feedback: Feedback
    entry: DisturbanceEntry
    eso_init: EsoInit
    description: str

    def settings(self) -> dict:
        """Keyword arguments of :class:`SimulationConfig` this reading fixes."""
        return {"feedback": self.feedback, "entry": self.entry, "eso_init": self.eso_init}


READINGS: dict[str, Reading] = {r.name: r for r in (
    Reading("paper", Feedback.TRUE, DisturbanceEntry.FORCE, EsoInit.ZERO,
            "default: force disturbance as in (1)-(3), SF on the true states w of (26), "
            "ESO starting from zero, hover thrust m g at t = 0"),
    Reading("estimated", Feedback.ESTIMATED, DisturbanceEntry.FORCE, EsoInit.ZERO,
            "as 'paper', but the SF acts on the ESO's estimates (implementable without an "
            "oracle for q'' and q''')"),
    Reading("nominal", Feedback.NOMINAL, DisturbanceEntry.FORCE, EsoInit.ZERO,
            "as 'paper', but q'' and q''' are computed with the undisturbed model"),
    Reading("linearized-input", Feedback.TRUE, DisturbanceEntry.LINEARIZED_INPUT, EsoInit.ZERO,
            "T_q added to v_q, a literal reading of (14) with d_q = T_q (not physical)"),
)}
"""Named readings; 'paper' is the default of every command."""

DEFAULT_READING = "paper"


def reading(name: str) -> Reading:
    """Look up a named reading, with a clear error for an unknown name."""
    try:
        return READINGS[name]
    except KeyError:
        raise ConfigError(f"unknown reading '{name}'; known: {', '.join(READINGS)}") from None


def experiment_config(experiment: Experiment | str, controller: Controller | str,
                      **overrides) -> SimulationConfig:
    """Configuration of one of the paper's experiments, with any field overridden."""
    try:
        experiment = Experiment(experiment)
    except ValueError:
        raise ConfigError(f"experiment must be one of {[e.value for e in Experiment]}, "
                          f"got {experiment!r}") from None
    ref = hover_reference() if experiment is Experiment.HOVER else circle_reference()
    settings = {"reference": ref, "controller": controller}
    settings.update(reading(DEFAULT_READING).settings())
    settings.update(overrides)
    return SimulationConfig(**settings)
