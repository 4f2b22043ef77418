"""The typed scenario: which blocks, their parameters, and how the loop executes.

A :class:`Scenario` is the only way into a simulation, for a single run
(:func:`quadeso.simulate.simulate`) and for a batch (:class:`quadeso.batch.Batch`, a base
scenario plus the fields that vary).  Every mode is an enum, every default is defined here or in
the block's own parameter record, and every check runs when the scenario is built, before
anything is compiled or integrated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from enum import StrEnum
from typing import Any

import numpy as np

from quadeso.actuators import Rotors, check_feasible_hover
from quadeso.blocks.context import Context, checked
from quadeso.blocks.control.base import ControllerParams
from quadeso.blocks.control.dfl import FeedbackLinearization
from quadeso.blocks.estimation import EsoSettings
from quadeso.blocks.estimation_base import EstimatorSettings
from quadeso.blocks.slots import (
    MAX_SENSOR_ERRORS,
    MAX_SOURCES,
    DisturbanceSource,
    SensorError,
)
from quadeso.disturbances import Disturbance, paper_disturbance
from quadeso.errors import ConfigError
from quadeso.params import PAPER_QUADROTOR, QuadrotorParams
from quadeso.references import Reference, TableReference, hover_reference
from quadeso.sensors import Sensors
from quadeso.turbulence import check_discretizable
from quadeso.validation import (
    check_enum,
    check_finite,
    check_int,
    check_nonnegative,
    check_positive,
    decimal_float,
    show,
)
from quadeso.wind import Wind


class PlantModel(StrEnum):
    """Which rigid-body model the plant block integrates (the controller keeps the paper's)."""

    PAPER = "paper"
    """Eqs. (1)-(6): Euler-angle accelerations taken as body torques over inertia."""
    RIGID_BODY = "rigid-body"
    """Newton-Euler rigid body: body rates, gyroscopic coupling omega x J omega and the
    Euler-rate kinematics (:mod:`quadeso.blocks.plant_rigid`)."""


@dataclass(frozen=True, slots=True)
class Payload:
    """A payload picked up in flight: the plant's mass steps, the controller's model does not.

    Attributes
    ----------
    mass : float
        Mass added [kg].
    time : float
        When it is added [s].
    """

    mass: float
    time: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", check_positive("payload mass", self.mass, unit="kg"))
        object.__setattr__(self, "time", check_nonnegative("payload time", self.time,
                                                           unit="s"))


class Execution(StrEnum):
    """How controller and observer run against the plant."""

    CONTINUOUS = "continuous"
    """Inside every RK4 stage, as continuous-time systems (the paper's idealization)."""
    SAMPLED = "sampled"
    """At their own rate with zero-order hold of the command; the plant is integrated by RK4
    between samples."""


@dataclass(frozen=True, slots=True)
class InitialCondition:
    """Initial plant state; everything not named here starts at zero (Section IV).

    Attributes
    ----------
    position : (float, float, float)
        [x, y, z] at t = 0 [m] (paper: on the ground at the origin).
    yaw : float
        psi(0) [rad] (paper: pi/2).
    thrust : float or None
        Initial thrust zeta(0) [N] of a controller with a dynamic extension.  None means the
        plant's hover thrust m a_g.  The paper's literal "other states were set to zero" gives
        zeta(0) = 0, where Delta is singular: such a run stops at t = 0 and says so.
    """

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = math.pi / 2
    thrust: float | None = None

    def __post_init__(self) -> None:
        try:
            position = tuple(self.position)
        except TypeError:
            raise ConfigError(f"initial position must be 3 numbers [m], got "
                              f"{self.position!r}") from None
        if len(position) != 3:
            raise ConfigError(f"initial position must be 3 numbers [m], got {self.position!r}")
        object.__setattr__(self, "position", tuple(
            check_finite(f"initial position {a}", v) for a, v in zip("xyz", position,
                                                                     strict=True)))
        object.__setattr__(self, "yaw", check_finite("initial yaw", self.yaw))
        if self.thrust is not None:
            object.__setattr__(self, "thrust", check_nonnegative("initial thrust", self.thrust,
                                                                 unit="N"))


DEFAULT_DT = 0.005
"""Default RK4 step [s]: omega_q dt = 0.35 at the paper's bandwidth; IAE converged to ~1e-7."""
DEFAULT_DURATION = 50.0
"""Default duration [s]: Table II's T = 50 s, used for the hover run too (see the README)."""

def default_dt(control_rate: float | None = None) -> float:
    """The RK4 step used when none is given [s].

    DEFAULT_DT in continuous execution; in sampled execution the largest step of at most
    DEFAULT_DT that divides the control period 1 / ``control_rate``.
    """
    if control_rate is None:
        return DEFAULT_DT
    period = 1.0 / check_positive("control_rate", control_rate, unit="Hz")
    return period / max(1, math.ceil(period / DEFAULT_DT - 1e-9))


MAX_STEPS = 10**12
"""Most RK4 steps one run may take (about a week of compiled loop on one core)."""


def _exact(x: float) -> str:
    """``x`` as ``:g`` writes it when that is ``x``, else with every digit it needs."""
    short = f"{x:g}"
    return short if float(short) == x else repr(float(x))


def whole_steps(duration: float, dt: float, what: str = "duration") -> int:
    """Duration / dt as an int; ConfigError unless it is a whole number in 1..MAX_STEPS.

    Messages write dt, the duration and the number of steps with all the digits that tell
    them apart, so a step a little off a divisor is not shown as the divisor itself.
    """
    n = duration / dt
    if math.isfinite(n) and n > MAX_STEPS:
        raise ConfigError(f"{what} = {duration:g} s at dt = {dt:g} s is {n:.3g} steps, more than "
                          f"the {MAX_STEPS:.0e} one run may take; shorten the {what} or enlarge "
                          f"dt")
    if math.isfinite(n) and round(n) < 1:
        raise ConfigError(f"{what} = {duration:g} s is shorter than one step dt = {dt:g} s; "
                          f"a run needs at least one step")
    if not math.isfinite(n):
        raise ConfigError(f"{what} = {duration:g} s at dt = {dt:g} s is not a finite number "
                          f"of steps")
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ConfigError(
            f"dt = {_exact(dt)} s does not divide {what} = {_exact(duration)} s "
            f"({n:.12g} steps); a partial last step would add error of its own. Use e.g. "
            f"dt = {duration / max(1, round(n)):.10g} s")
    return round(n)


@dataclass(frozen=True, slots=True)
class Scenario:
    """Everything that defines one closed-loop simulation.

    Attributes
    ----------
    controller : ControllerParams
        The control block and its parameters (see :data:`quadeso.blocks.control.CONTROLLERS`).
    estimator : EstimatorSettings or None
        The estimation block and its settings: the linear ESO (:class:`EsoSettings`, the
        default), the linear disturbance observer
        (:class:`quadeso.blocks.estimation_ldo.LdoSettings`), or None for no estimator.
    plant : QuadrotorParams
        True physical parameters of the plant block.
    reference : Reference or TableReference
        Reference block: sums of sines, or samples through a spline (a logged set point).
    disturbance, initial
        Disturbance block, initial condition.
    duration : float
        Simulated time T [s]; a whole number of steps ``dt``.
    dt : float
        RK4 step [s] (also the grid on which time series are stored).
    record_every : int
        Store every k-th grid point of the time series.
    record : bool
        False keeps the metrics, the status and the final state only, in memory that does not
        grow with the duration (for long runs); the time series are then empty.
    execution : Execution
    control_rate : float or None
        Rate of controller and observer [Hz] in sampled execution (required there, refused in
        continuous execution); its period must be a whole number of steps dt.
    measurement_delay : int
        Samples by which the measurement reaches controller and observer late (sampled only).
    plant_model : PlantModel
        Rigid-body model of the plant block.
    rotors : Rotors or None
        Rotor actuation (mixer, limits, motor lag); None: the paper's ideal actuation.
    sensors : Sensors or None
        Noisy measurements at their own rates (sampled execution); None: exact state.
    wind : Wind or None
        Steady wind, turbulence and gusts acting through drag; None: still air.
    payload : Payload or None
        A mass step of the plant; None: none.
    sources : tuple of DisturbanceSource
        Further disturbance sources, added to the disturbance block's force and torque (at
        most :data:`quadeso.blocks.slots.MAX_SOURCES`; e.g. a torque step).
    sensor_errors : tuple of SensorError
        Errors applied to the measurement after the sensing block (at most
        :data:`quadeso.blocks.slots.MAX_SENSOR_ERRORS`; e.g. a constant bias).
    seed : int
        Seed of the run's random numbers (sensor noise, turbulence), >= 0.
    """

    controller: ControllerParams = field(default_factory=FeedbackLinearization)
    estimator: EstimatorSettings | None = field(default_factory=EsoSettings)
    plant: QuadrotorParams = PAPER_QUADROTOR
    reference: Reference | TableReference = field(default_factory=hover_reference)
    disturbance: Disturbance = field(default_factory=paper_disturbance)
    initial: InitialCondition = field(default_factory=InitialCondition)
    duration: float = DEFAULT_DURATION
    dt: float = DEFAULT_DT
    record_every: int = 1
    record: bool = True
    execution: Execution = Execution.CONTINUOUS
    control_rate: float | None = None
    measurement_delay: int = 0
    plant_model: PlantModel = PlantModel.PAPER
    rotors: Rotors | None = None
    sensors: Sensors | None = None
    wind: Wind | None = None
    payload: Payload | None = None
    sources: tuple[DisturbanceSource, ...] = ()
    sensor_errors: tuple[SensorError, ...] = ()
    seed: int = 0
    _context: Context | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, kind in (("plant", QuadrotorParams),
                           ("reference", Reference | TableReference),
                           ("disturbance", Disturbance), ("initial", InitialCondition),
                           ("controller", ControllerParams)):
            if not isinstance(getattr(self, name), kind):
                what = " or ".join(k.__name__ for k in getattr(kind, "__args__", (kind,)))
                raise ConfigError(f"scenario {name} must be a {what}, got "
                                  f"{show(getattr(self, name))}")
        if self.estimator is not None and not isinstance(self.estimator, EstimatorSettings):
            raise ConfigError(f"scenario estimator must be an EstimatorSettings (EsoSettings, "
                              f"LdoSettings) or None, got {self.estimator!r}")
        for name, kind in (("rotors", Rotors), ("sensors", Sensors), ("wind", Wind),
                           ("payload", Payload)):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), kind):
                raise ConfigError(f"scenario {name} must be a {kind.__name__} or None, got "
                                  f"{getattr(self, name)!r}")
        for name, kind, most in (("sources", DisturbanceSource, MAX_SOURCES),
                                 ("sensor_errors", SensorError, MAX_SENSOR_ERRORS)):
            items = getattr(self, name)
            if not isinstance(items, tuple | list) or not all(isinstance(v, kind)
                                                              for v in items):
                raise ConfigError(f"scenario {name} must be a tuple of {kind.__name__} "
                                  f"records, got {items!r}")
            if len(items) > most:
                raise ConfigError(f"scenario {name}: at most {most} may be given, got "
                                  f"{len(items)}")
            object.__setattr__(self, name, tuple(items))
        object.__setattr__(self, "execution", check_enum("execution", self.execution, Execution))
        object.__setattr__(self, "plant_model", check_enum("plant_model", self.plant_model,
                                                           PlantModel))
        self.validate()

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps, duration / dt."""
        return round(self.duration / self.dt)

    @property
    def sampled(self) -> bool:
        """Whether controller and observer run at their own rate."""
        return self.execution is Execution.SAMPLED

    @property
    def sample_period(self) -> float | None:
        """Control period [s] in sampled execution, else None."""
        return 1.0 / self.control_rate if self.sampled else None

    @property
    def measurement_every(self) -> tuple[int, int]:
        """Control samples per new measurement of position and of attitude.

        (1, 1) unless sensors are slower than the control rate.
        """
        if self.sensors is None:
            return (1, 1)
        every = self.sensors.samples_per_update(self.control_rate)
        return (every[0], every[1])

    @property
    def steps_per_sample(self) -> int:
        """Plant steps per control period (1 in continuous execution)."""
        return round(self.sample_period / self.dt) if self.sampled else 1

    @property
    def label(self) -> str:
        """Name of the controller (with its estimator) in tables and figures."""
        return self.controller.label_for(self.estimator)

    def with_(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated again)."""
        unknown = sorted(set(changes) - set(SCENARIO_FIELDS))
        if unknown:
            raise ConfigError(f"Scenario has no field {unknown[0]!r}; fields: "
                              f"{', '.join(SCENARIO_FIELDS)}")
        return replace(self, **changes)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first problem found."""
        # Numbers are stored as Python floats and ints (numpy scalars are welcome).
        # A float32 or float16 step, duration or rate stands for its shortest decimal (the
        # value numpy prints, at the caller's precision), so np.float32(0.005) divides 50 s.
        object.__setattr__(self, "duration", check_positive("duration",
                                                            decimal_float(self.duration),
                                                            unit="s"))
        object.__setattr__(self, "dt", check_positive("dt", decimal_float(self.dt), unit="s"))
        whole_steps(self.duration, self.dt)
        object.__setattr__(self, "record_every", check_int("record_every", self.record_every,
                                                           minimum=1))
        if not isinstance(self.record, bool | np.bool_):
            raise ConfigError(f"record must be True or False, got {self.record!r}")
        object.__setattr__(self, "record", bool(self.record))
        object.__setattr__(self, "measurement_delay", check_int(
            "measurement_delay", self.measurement_delay, minimum=0))
        if self.sampled:
            if self.control_rate is None:
                raise ConfigError("sampled execution needs a control_rate [Hz]")
            object.__setattr__(self, "control_rate", check_positive(
                "control_rate", decimal_float(self.control_rate), unit="Hz"))
            period = 1.0 / self.control_rate
            n = period / self.dt
            if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
                raise ConfigError(
                    f"control period 1/{_exact(self.control_rate)} Hz = {_exact(period)} s is "
                    f"not a whole number of plant steps dt = {_exact(self.dt)} s ({n:.12g}); "
                    f"choose dt = period/k")
            samples = self.n_steps // round(n)
            if self.measurement_delay > samples:
                raise ConfigError(f"measurement_delay = {self.measurement_delay} samples is "
                                  f"longer than the run ({samples} samples of {period:g} s)")
        else:
            if self.control_rate is not None:
                raise ConfigError("control_rate is for sampled execution; continuous "
                                  "execution runs controller and observer at every RK4 stage")
            if self.measurement_delay:
                raise ConfigError("measurement_delay (in samples) needs sampled execution")
        object.__setattr__(self, "seed", check_int("seed", self.seed, minimum=0))
        if self.wind is not None and self.wind.turbulence is not None:
            # The turbulence is discretized at the RK4 step: refuse now what it cannot take.
            check_discretizable(self.wind.turbulence, self.wind.speed, self.dt)
        if self.sensors is not None:
            if not self.sampled:
                raise ConfigError("sensors sample the plant at the control rate: they need "
                                  "sampled execution (give a control_rate)")
            self.sensors.samples_per_update(self.control_rate)
        if self.rotors is not None:
            mass = self.plant.mass + (self.payload.mass if self.payload else 0.0)
            check_feasible_hover(self.rotors, mass, self.plant.gravity)
        if self.controller.needs_estimator and self.estimator is None:
            raise ConfigError(f"controller {self.controller.label} reads an estimator (it "
                              f"compensates the disturbance or feeds back estimates); give an "
                              f"estimator")
        context = self._make_context()
        object.__setattr__(self, "_context", context)
        if self.estimator is not None:
            checked(self.estimator, context)
        checked(self.controller, context)
        checked(self.reference, context)
        for block in (*self.sources, *self.sensor_errors):
            checked(block, context)

    @property
    def context(self) -> Context:
        """What the blocks may know of this run (:class:`quadeso.blocks.context.Context`)."""
        return self._context

    def _make_context(self) -> Context:
        ctrl = self.controller
        return Context(
            dt=self.dt, sample_period=self.sample_period, plant=self.plant,
            plant_model=self.plant_model.value, initial_position=self.initial.position,
            initial_yaw=self.initial.yaw, initial_thrust=self.initial.thrust,
            measurement_every=self.measurement_every, estimator_axes=self.estimator_axes(),
            ideal=self.ideal, exact_state=self.sensors is None and not self.sensor_errors,
            still_air=self.wind is None,
            ideal_actuation=self.rotors is None, controller_label=ctrl.label,
            controller_provides_chain=ctrl.provides_chain,
            controller_reads_estimates=ctrl.reads_estimates,
            reference_order=ctrl.reference_order)

    @property
    def ideal(self) -> bool:
        """Whether the plant is the paper's model under the paper's ideal conditions."""
        return (self.plant_model is PlantModel.PAPER and self.rotors is None
                and self.sensors is None and self.wind is None and self.payload is None
                and not self.sources and not self.sensor_errors)

    @property
    def random(self) -> bool:
        """Whether the run draws random numbers (sensor noise or turbulence)."""
        return bool((self.sensors and self.sensors.random) or (self.wind and self.wind.random))

    def estimator_axes(self) -> tuple[bool, ...]:
        """Which axes x, y, z, psi have an estimator."""
        if self.estimator is None:
            return (False,) * 4
        return tuple(self.estimator.axis(j)[0] > 0 for j in range(4))


SCENARIO_FIELDS = tuple(f.name for f in fields(Scenario) if f.init)
