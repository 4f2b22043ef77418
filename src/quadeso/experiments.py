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
_ESO_DEFAULT = EsoSettings()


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
    An ESO passed in (``eso=EsoSettings(...)`` or ``estimator=``) keeps its ``init`` and
    ``multirate`` and a disturbance passed in keeps its ``entry`` when they differ from the
    field's default: the reading and the conditions set only the fields left at their
    defaults, and the keyword ``eso_init``, ``eso_multirate`` or ``entry`` given with an object
    that says otherwise is refused (ConfigError).  To have a default value under a preset
    that changes it (e.g. multirate ``hold`` under ``realistic``), pass the keyword.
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
        estimator = replace(
            estimator,
            init=_honoured("eso_init", "the ESO's init", estimator.init, eso_init,
                           "eso_init" in overrides, _ESO_DEFAULT.init),
            multirate=_honoured("eso_multirate", "the ESO's multirate", estimator.multirate,
                                multirate, "eso_multirate" in overrides,
                                _ESO_DEFAULT.multirate))
    elif estimator is not None:
        given = [k for k in ("eso_init", "eso_multirate") if k in overrides]
        if given:
            raise ConfigError(f"{given[0]} is an option of the ESO; {controller} runs an "
                              f"{estimator.LABEL}")
    if estimator_changes:
        changes = dict(estimator_changes)
        if "eso_init" in overrides and "init" in changes and isinstance(estimator, EsoSettings):
            wanted = check_enum("estimator_changes init", changes["init"], EsoInit)
            if wanted is not estimator.init:
                raise ConfigError(f"eso_init = {estimator.init.value!r} and estimator_changes "
                                  f"init = {wanted.value!r} both set the ESO's initial state; "
                                  f"give one of them")
        estimator = _changed_estimator(estimator, changes, ctrl.label)
    settings.setdefault("reference", hover_reference() if experiment is Experiment.HOVER
                        else circle_reference())
    disturbance = settings.pop("disturbance", None)
    if disturbance is None:
        disturbance = paper_disturbance()
    elif not isinstance(disturbance, Disturbance):
        raise ConfigError(f"disturbance must be a Disturbance (e.g. paper_disturbance(), "
                          f"no_disturbance()) or None for the paper's, got {show(disturbance)}")
    settings["disturbance"] = replace(disturbance, entry=_honoured(
        "entry", "the disturbance's entry", disturbance.entry, entry, "entry" in overrides,
        DisturbanceEntry.FORCE))
    return Scenario(controller=ctrl, estimator=estimator, **settings)


def _honoured(keyword: str, what: str, given: Any, value: Any, explicit: bool,
              default: Any) -> Any:
    """The value of a setting that both a passed object and a keyword (or a preset) give.

    ``given`` is the object's own field (an ``EsoSettings``' init, a ``Disturbance``'s entry)
    and ``default`` that field's default; ``value`` is the keyword ``keyword``'s (None: not
    set) and ``explicit`` whether the caller passed that keyword (otherwise it came from the
    reading or the conditions).  A field the caller set away from its default is the caller's:
    a preset does not replace it, and a keyword that says otherwise is refused.  A field at its
    default takes the keyword's or the preset's value (the reading's ESO init for the default
    ESO, the reading's entry for the paper's disturbance).
    """
    if value is None or given == value or given == default:
        return given if value is None else value
    if explicit:
        raise ConfigError(f"{keyword} = {value.value!r} contradicts {what} {given.value!r} "
                          f"of the object passed in; give one of them (or the same value in "
                          f"both)")
    return given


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
