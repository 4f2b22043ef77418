"""Control blocks and their registry.

Each controller is one module with a parameter record (a subclass of
:class:`quadeso.blocks.control.base.ControllerParams`) and the compiled functions of the control
interface; it becomes available by name through one line of :data:`CONTROLLERS`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from quadeso.blocks.control.base import ControllerParams
from quadeso.blocks.estimation_base import EstimatorSettings
from quadeso.errors import ConfigError
from quadeso.validation import show


@dataclass(frozen=True, slots=True)
class ControllerPreset:
    """A named controller: its description and how to build it (and its estimator).

    ``make(**options)`` returns (controller parameters, estimator settings or None); it accepts
    the keyword options named in ``options``.
    """

    name: str
    description: str
    make: Callable[..., tuple[ControllerParams, EstimatorSettings | None]]
    options: tuple[str, ...]


def _record(path: str) -> type:
    """The class at ``module:Class``, imported when a controller is first made."""
    name, _, cls = path.partition(":")
    return getattr(importlib.import_module(name), cls)


def _dfl(compensate: bool, feedforward: bool = False,
         observer_path: str = "quadeso.blocks.estimation:EsoSettings",
         option: str = "eso") -> Callable[..., tuple[ControllerParams, EstimatorSettings | None]]:
    """Feedback linearization with the estimator at ``observer_path``, the option ``option``."""
    def make(**options) -> tuple[ControllerParams, EstimatorSettings | None]:
        observer = _record(observer_path)
        est = options.pop(option, None)
        if est is not None and not isinstance(est, observer):
            raise ConfigError(f"controller option {option} must be an {observer.__name__} or "
                              f"None, got {show(est)}")
        options.setdefault("reference_feedforward", feedforward)
        ctrl = _record("quadeso.blocks.control.dfl:FeedbackLinearization")(
            compensate=compensate, **options)
        return ctrl, ((observer() if est is None else est) if ctrl.needs_estimator else None)
    return make


def _plain(path: str) -> Callable[..., tuple[ControllerParams, None]]:
    """A controller without estimator, its record at ``path`` (``module:Class``)."""
    def make(**options) -> tuple[ControllerParams, None]:
        return _record(path)(**options), None
    return make


_pid = _plain("quadeso.blocks.control.pid:CascadedPID")
_lqr = _plain("quadeso.blocks.control.lqr:HoverLQR")
_se3 = _plain("quadeso.blocks.control.se3:GeometricSE3")
_adrc = _plain("quadeso.blocks.control.adrc:LinearADRC")


_DFL_OPTIONS = ("eso", "gains", "feedback", "reference_feedforward", "model")
_LDO_OPTIONS = ("ldo", "gains", "feedback", "reference_feedforward", "model")
_PID_OPTIONS = ("position_bandwidth", "attitude_bandwidth", "yaw_bandwidth", "max_tilt",
                "feedforward", "model")
_LQR_OPTIONS = ("state_weights", "input_weights", "feedforward", "tilt_compensation",
                "max_tilt", "measured_heading", "model")
_SE3_OPTIONS = ("position_gain", "velocity_gain", "attitude_gain", "rate_gain", "max_tilt",
                "torque_model", "model")
_ADRC_OPTIONS = ("position_bandwidth", "position_observer_bandwidth", "attitude_bandwidth",
                 "attitude_observer_bandwidth", "max_tilt", "actuator_lag", "model")

CONTROLLERS: dict[str, ControllerPreset] = {p.name: p for p in (
    ControllerPreset("sf", "dynamic feedback linearization with state feedback (27)",
                     _dfl(False), _DFL_OPTIONS),
    ControllerPreset("sf-eso", "dynamic feedback linearization, state feedback and ESO "
                     "disturbance compensation (29)", _dfl(True), _DFL_OPTIONS),
    ControllerPreset("sf-eso-ff", "SF-ESO with the flat-output reference feed-forward "
                     "(the reference's derivatives up to the fourth)", _dfl(True, True),
                     _DFL_OPTIONS),
    ControllerPreset("sf-ldo", "dynamic feedback linearization, state feedback and "
                     "compensation by a linear disturbance observer on the full linearized "
                     "state (which it needs: ideal sensing and actuation only)",
                     _dfl(True, observer_path="quadeso.blocks.estimation_ldo:LdoSettings",
                          option="ldo"), _LDO_OPTIONS),
    ControllerPreset("pid", "cascaded PID: position PID -> thrust and attitude targets -> "
                     "attitude PD", _pid, _PID_OPTIONS),
    ControllerPreset("lqr", "LQR on the hover linearization (Bryson's-rule weights), "
                     "flat reference feed-forward", _lqr, _LQR_OPTIONS),
    ControllerPreset("se3", "geometric tracking control on SE(3) (Lee, Leok, McClamroch "
                     "2010)", _se3, _SE3_OPTIONS),
    ControllerPreset("adrc", "cascaded linear ADRC: third-order ESO and PD per position axis "
                     "and attitude angle (bandwidth parameterized)", _adrc, _ADRC_OPTIONS),
)}
"""Every controller quadeso can run, by the name the CLI and scenario files use."""


def make_controller(name: str, **options) -> tuple[ControllerParams,
                                                   EstimatorSettings | None]:
    """Controller (and estimator) of a registered name, with its options."""
    try:
        preset = CONTROLLERS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown controller {show(name)}; known: {', '.join(CONTROLLERS)}"
                          ) from None
    unknown = sorted(set(options) - set(preset.options))
    if unknown:
        raise ConfigError(f"controller {name!r} has no option {', '.join(map(repr, unknown))}; "
                          f"its options: {', '.join(preset.options)}")
    try:
        return preset.make(**options)
    except TypeError as err:
        raise ConfigError(f"controller {name!r}: {err}") from None


__all__ = ["CONTROLLERS", "ControllerParams", "ControllerPreset", "make_controller"]
