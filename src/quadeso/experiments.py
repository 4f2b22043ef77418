"""The paper's two experiments, its reported numbers, and the readings of its open choices."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from enum import StrEnum
from typing import Any

from quadeso.blocks.control import CONTROLLERS, make_controller
from quadeso.blocks.control.dfl import Feedback
from quadeso.blocks.estimation import EsoInit, EsoSettings, MultiRate
from quadeso.blocks.estimation_base import EstimatorSettings
from quadeso.conditions import Conditions, conditions_settings
from quadeso.disturbances import Disturbance, DisturbanceEntry, paper_disturbance
from quadeso.errors import ConfigError, EstimatorChangeError
from quadeso.references import circle_reference, hover_reference
from quadeso.scenario import SCENARIO_FIELDS, Scenario, default_dt
from quadeso.validation import check_enum, show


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

PAPER_CONTROLLERS = ("sf", "sf-eso")
"""The two controllers the paper compares, by their registered names."""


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
        """Keyword arguments of :func:`experiment_config` this reading fixes."""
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


def reading_of(name: str) -> Reading:
    """Look up a named reading, with a clear error for an unknown name."""
    try:
        return READINGS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown reading {show(name)}; known: {', '.join(READINGS)}"
                          ) from None


def experiment_config(experiment: Experiment | str, controller: str = "sf-eso", *,
                      reading: str = DEFAULT_READING, conditions: Conditions | str = "ideal",
                      estimator_changes: Mapping[str, Any] | None = None,
                      **overrides) -> Scenario:
    """Scenario of one of the paper's experiments with a registered controller.

    ``reading`` names the preset of the paper's open choices (:data:`READINGS`); it sets the
    state feedback's source (for the controllers that have one), the disturbance entry and the
    ESO's initial state.  ``conditions`` names the flight conditions
    (:mod:`quadeso.conditions`): ``realistic`` adds rotors, sensors, wind and sampled control,
    and its choices replace the reading's.  ``overrides`` are the controller's options (see
    :data:`quadeso.blocks.control.CONTROLLERS`), ``feedback``, ``entry``, ``eso_init``,
    ``eso_multirate`` (:class:`quadeso.blocks.estimation.MultiRate`), or fields of
    :class:`quadeso.scenario.Scenario`; they take precedence over both presets.
    ``estimator_changes`` sets fields of whichever estimator the run has (``omega_q`` and
    ``discretization`` of the ESO or the LDO, ``init`` of the ESO), before the scenario is
    checked; a run without an estimator, or whose estimator lacks such a field, raises
    :class:`quadeso.errors.EstimatorChangeError`.
    """
    try:
        experiment = Experiment(experiment)
    except ValueError:
        raise ConfigError(f"experiment must be one of {[e.value for e in Experiment]}, "
                          f"got {experiment!r}") from None
    if not isinstance(controller, str) or controller not in CONTROLLERS:
        raise ConfigError(f"unknown controller {show(controller)}; known: "
                          f"{', '.join(CONTROLLERS)}")
    preset = CONTROLLERS[controller]
    base = {**reading_of(reading).settings(), **conditions_settings(conditions)}
    if "feedback" not in preset.options:
        base.pop("feedback")
    settings = {**base, **overrides}
    entry = check_enum("entry", settings.pop("entry"), DisturbanceEntry)
    eso_init = check_enum("eso_init", settings.pop("eso_init"), EsoInit)
    multirate = settings.pop("eso_multirate", None)
    if multirate is not None:
        multirate = check_enum("eso_multirate", multirate, MultiRate)
    options = {k: settings.pop(k) for k in list(settings) if k in preset.options}
    unknown = sorted(set(settings) - set(SCENARIO_FIELDS))
    if unknown:
        raise ConfigError(f"controller {controller!r} has no option "
                          f"{', '.join(map(repr, unknown))} (its options: "
                          f"{', '.join(preset.options)}; scenario fields: "
                          f"{', '.join(SCENARIO_FIELDS)})")
    if "dt" not in settings and settings.get("control_rate") is not None:
        settings["dt"] = default_dt(settings["control_rate"])
    ctrl, estimator = make_controller(controller, **options)
    if "estimator" in settings:
        estimator = settings.pop("estimator")
        if estimator is not None and not isinstance(estimator, EstimatorSettings):
            raise ConfigError(f"estimator must be an EstimatorSettings (EsoSettings, "
                              f"LdoSettings) or None, got {show(estimator)}")
    if isinstance(estimator, EsoSettings):
        estimator = replace(estimator, init=eso_init)
        if multirate is not None:
            estimator = replace(estimator, multirate=multirate)
    elif estimator is not None:
        given = [k for k in ("eso_init", "eso_multirate") if k in overrides]
        if given:
            raise ConfigError(f"{given[0]} is an option of the ESO; {controller} runs an "
                              f"{estimator.LABEL}")
    if estimator_changes:
        estimator = _changed_estimator(estimator, dict(estimator_changes), ctrl.label)
    settings.setdefault("reference", hover_reference() if experiment is Experiment.HOVER
                        else circle_reference())
    disturbance = settings.pop("disturbance", None)
    if disturbance is None:
        disturbance = paper_disturbance()
    elif not isinstance(disturbance, Disturbance):
        raise ConfigError(f"disturbance must be a Disturbance (e.g. paper_disturbance(), "
                          f"no_disturbance()) or None for the paper's, got {show(disturbance)}")
    settings["disturbance"] = replace(disturbance, entry=entry)
    return Scenario(controller=ctrl, estimator=estimator, **settings)


def _changed_estimator(estimator: EstimatorSettings | None, changes: dict[str, Any],
                       label: str) -> EstimatorSettings:
    """``estimator`` with ``changes`` to its fields, checked by its own constructor."""
    if estimator is None:
        verb = "sets" if len(changes) == 1 else "set"
        raise EstimatorChangeError(f"{', '.join(changes)} {verb} the estimator, and this run "
                                   f"of {label} has none", tuple(changes), None)
    names = [f.name for f in fields(estimator) if f.init]
    unknown = [k for k in changes if k not in names]
    if unknown:
        raise EstimatorChangeError(f"the {estimator.LABEL} has no field "
                                   f"{', '.join(map(repr, unknown))} (its fields: "
                                   f"{', '.join(names)})", tuple(unknown), estimator.LABEL)
    return replace(estimator, **changes)
