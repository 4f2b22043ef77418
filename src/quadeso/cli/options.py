"""The options that define a scenario, and the one place where they become one.

``simulate`` and ``reproduce`` share these options (``analyze --controller`` some of them, with
:func:`scenario_namespace`).  :func:`scenario_of` turns them into a
:class:`quadeso.scenario.Scenario` through :func:`quadeso.experiments.experiment_config`: the
presets (reading, conditions, execution) as its settings, the observer flags as changes to
whichever estimator the run has (the ESO's or the LDO's fields of the same name).
"""

from __future__ import annotations

import argparse
from collections.abc import Collection

from quadeso.blocks.control.dfl import Feedback
from quadeso.blocks.estimation import Discretization, EsoInit, EsoSettings
from quadeso.cli.common import number, numbers
from quadeso.conditions import Conditions
from quadeso.disturbances import DisturbanceEntry
from quadeso.errors import ConfigError, EstimatorChangeError
from quadeso.experiments import DEFAULT_READING, READINGS, experiment_config
from quadeso.scenario import (
    DEFAULT_DT,
    DEFAULT_DURATION,
    Execution,
    InitialCondition,
    PlantModel,
    Scenario,
)
from quadeso.simulate import Engine

ESTIMATOR_FLAGS = {"omega_q": "--omega-q", "init": "--eso-init",
                   "discretization": "--eso-discretization"}
"""The estimator's field each observer flag sets."""


def torque_step(text: str):
    """``TIME:TPHI,TTHETA,TPSI[:DURATION]`` as a torque step."""
    from quadeso.blocks.source_torque_step import TorqueStep

    fields = text.split(":")
    if len(fields) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected TIME:TPHI,TTHETA,TPSI[:DURATION] [s, N m, "
                                         f"s], got {text!r}")
    time = number("non-negative")(fields[0])
    torque = numbers(fields[1], 3, "torque [N m]")
    duration = number("positive")(fields[2]) if len(fields) == 3 else None
    try:
        return TorqueStep(torque=torque, time=time, duration=duration)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def sensor_bias(text: str):
    """``X,Y,Z[:PHI,THETA,PSI]`` as a sensor bias."""
    from quadeso.blocks.sensor_bias import SensorBias

    fields = text.split(":")
    if len(fields) not in (1, 2):
        raise argparse.ArgumentTypeError(f"expected X,Y,Z[:PHI,THETA,PSI] [m, rad], got "
                                         f"{text!r}")
    position = numbers(fields[0], 3, "position bias [m]")
    attitude = numbers(fields[1], 3, "attitude bias [rad]") if len(fields) == 2 else (
        0.0, 0.0, 0.0)
    return SensorBias(position=position, attitude=attitude)


torque_step.__name__ = "torque step"
sensor_bias.__name__ = "sensor bias"


def add_scenario_options(p: argparse.ArgumentParser,
                         names: Collection[str] | None = None) -> None:
    """The options of a scenario of the paper's experiments (``simulate``, ``reproduce``).

    ``names``: the options to add, by destination (``"control_rate"`` for
    ``--control-rate``); by default every one.  A command that takes some of them builds its
    scenario with :func:`scenario_namespace` and :func:`scenario_of`.
    """
    added: set[str] = set()

    def add(flag: str, **kwargs) -> None:
        dest = flag.lstrip("-").replace("-", "_")
        if names is None or dest in names:
            p.add_argument(flag, **kwargs)
            added.add(dest)

    add("--reading", choices=list(READINGS), default=None,
        help=f"preset of the paper's open choices (default: {DEFAULT_READING})")
    add("--feedback", choices=[e.value for e in Feedback], default=None,
        help="states the SF acts on: the true states w of (26), the same computed "
             "with the nominal model, or the ESO's estimates (default: from "
             "--reading)")
    add("--entry", choices=[e.value for e in DisturbanceEntry], default=None,
        help="where the disturbance enters: as a force, or added to the "
             "linearized input (default: from --reading)")
    add("--eso-init", choices=[e.value for e in EsoInit], default=None,
        help="initial ESO state: zero or the true state (default: from --reading)")
    add("--torque-step", type=torque_step, action="append", default=None,
        metavar="T:TPHI,TTHETA,TPSI[:DUR]",
        help="add a body torque [N m] from time T [s] (for DUR s; repeatable)")
    add("--sensor-bias", type=sensor_bias, action="append", default=None,
        metavar="X,Y,Z[:PHI,THETA,PSI]",
        help="add a constant bias [m, rad] to the measured position and attitude "
             "(repeatable)")
    add("--dt", type=number("positive"), default=None, metavar="S",
        help=f"RK4 step [s] (default {DEFAULT_DT}; with --execution sampled the "
             f"largest step <= {DEFAULT_DT} that divides the control period)")
    add("--duration", type=number("positive"), default=None, metavar="S",
        help=f"simulated time [s] (default {DEFAULT_DURATION:g})")
    add("--omega-q", type=number("positive"), default=None, metavar="RAD_S",
        help=f"translational ESO bandwidth (the LDO's lambda with sf-ldo) [rad/s] "
             f"(default {EsoSettings().omega_q:g})")
    add("--initial-thrust", type=number("any"), default=None, metavar="N",
        help="zeta(0) [N] (default m g; 0 is the paper's literal, singular value)")
    add("--engine", choices=[e.value for e in Engine], default=Engine.COMPILED.value,
        help="integrator: compiled RK4, the same RK4 interpreted, or scipy solve_ivp "
             "(default: %(default)s)")
    add("--execution", choices=[e.value for e in Execution], default=None,
        help="controller and observer inside every RK4 stage, or sampled at "
             "--control-rate with zero-order hold (default: continuous; sampled "
             "under --conditions realistic)")
    add("--conditions", choices=[c.value for c in Conditions],
        default=Conditions.IDEAL.value,
        help="the paper's ideal loop, or the realistic preset: 500 Hz sampled "
             "control, rotors with limits and 30 ms lag, 100 Hz mocap, wind with "
             "turbulence (default: %(default)s)")
    add("--plant", choices=[m.value for m in PlantModel], default=None,
        help="plant model: the paper's eqs. (1)-(6) or the Newton-Euler rigid body "
             "(default: paper)")
    add("--seed", type=int, default=None, metavar="N",
        help="seed of sensor noise and turbulence (default 0)")
    add("--control-rate", type=number("positive"), default=None, metavar="HZ",
        help="control and observer rate [Hz] for --execution sampled (required "
             "there)")
    add("--measurement-delay", type=int, default=0, metavar="K",
        help="samples by which measurements arrive late (sampled; default 0)")
    add("--eso-discretization", choices=[e.value for e in Discretization],
        default=None,
        help="sampled ESO (or LDO): exact zero-order hold or forward Euler "
             f"(default: {EsoSettings().discretization.value})")
    unknown = sorted(set(names or ()) - added)
    if unknown:
        raise ValueError(f"no scenario option {', '.join(unknown)}")


def _sampled(args: argparse.Namespace) -> bool:
    return (args.execution == Execution.SAMPLED.value
            or (args.execution is None and args.conditions == Conditions.REALISTIC.value))


def scenario_namespace(args: argparse.Namespace, **values) -> argparse.Namespace:
    """Every option of :func:`add_scenario_options`, for :func:`scenario_of`.

    Those ``args`` holds keep their value, ``values`` set others (or replace them), and the
    rest are at their defaults: a command that takes some of the options
    (``add_scenario_options(p, names)``) builds its scenario as ``simulate`` does.
    """
    every = argparse.ArgumentParser(add_help=False)
    add_scenario_options(every)
    out = every.parse_args([])
    for key in vars(out):
        if hasattr(args, key):
            setattr(out, key, getattr(args, key))
    for key, value in values.items():
        if not hasattr(out, key):
            raise ValueError(f"no scenario option {key}")
        setattr(out, key, value)
    return out


def scenario_settings(args: argparse.Namespace) -> dict:
    """Keyword arguments of :func:`experiment_config` from the options (not the observer's)."""
    settings: dict = {"reading": args.reading or DEFAULT_READING,
                      "conditions": Conditions(args.conditions)}
    if args.plant is not None:
        settings["plant_model"] = PlantModel(args.plant)
    if args.seed is not None:
        settings["seed"] = args.seed
    for key, enum in (("feedback", Feedback), ("entry", DisturbanceEntry)):
        value = getattr(args, key)
        if value is not None:
            settings[key] = enum(value)
    for key in ("dt", "duration", "control_rate"):
        if getattr(args, key) is not None:
            settings[key] = getattr(args, key)
    if args.initial_thrust is not None:
        settings["initial"] = InitialCondition(thrust=args.initial_thrust)
    if args.execution is not None:
        settings["execution"] = Execution(args.execution)
    if args.measurement_delay:
        settings["measurement_delay"] = args.measurement_delay
    if args.torque_step:
        settings["sources"] = tuple(args.torque_step)
    if args.sensor_bias:
        settings["sensor_errors"] = tuple(args.sensor_bias)
    return settings


def estimator_changes(args: argparse.Namespace) -> dict:
    """The estimator's fields the observer flags set (``omega_q``, ``init``, ...)."""
    if args.eso_discretization is not None and not _sampled(args):
        raise ConfigError("--eso-discretization chooses how the sampled ESO is discretized; "
                          "continuous execution integrates the ESO with the plant (add "
                          "--execution sampled --control-rate HZ)")
    changes: dict = {}
    if args.omega_q is not None:
        changes["omega_q"] = args.omega_q
    if args.eso_init is not None:
        changes["init"] = EsoInit(args.eso_init)
    if args.eso_discretization is not None:
        changes["discretization"] = Discretization(args.eso_discretization)
    return changes


def scenario_of(args: argparse.Namespace, experiment: str, controller: str,
                extra: dict | None = None, *, strict: bool = True) -> Scenario:
    """The scenario the options describe for one experiment and controller.

    ``extra`` adds settings of the command (a disturbance preset, recording).  With ``strict``
    (a single run) observer flags are refused for a run without an observer; otherwise (a
    command that runs several controllers) they apply to the runs that have one.
    """
    settings = {**scenario_settings(args), **(extra or {})}
    changes = estimator_changes(args)
    try:
        return experiment_config(experiment, controller, estimator_changes=changes, **settings)
    except EstimatorChangeError as err:
        flags = ", ".join(ESTIMATOR_FLAGS[f] for f in err.fields)
        verb = "sets" if len(err.fields) == 1 else "set"
        if err.estimator is not None:
            raise ConfigError(f"{flags} {verb} an option of the ESO, and {controller} runs an "
                              f"{err.estimator}") from None
        if strict:
            raise ConfigError(f"{flags} {verb} the observer, and this run of {controller} has "
                              f"none (SF-ESO, SF-LDO, or SF with --feedback estimated, runs "
                              f"one)") from None
        return experiment_config(experiment, controller, **settings)
