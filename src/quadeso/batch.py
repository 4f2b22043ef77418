"""Many scenarios at once: a base scenario plus the named fields that vary, run on all cores.

A :class:`Batch` holds one validated :class:`quadeso.scenario.Scenario` and, for each varied
field, an array whose first axis is the scenario index.  Fields are named as in the scenario
(:data:`VARYING` lists them with their shapes, units and checks).  Every value is checked with
the rule the single path applies, before anything runs, and an error names the scenario index
and the field.  Records are packed a chunk at a time, so memory grows with the varied fields,
not with whole records.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from quadeso import status as st
from quadeso.blocks import estimation, plant
from quadeso.blocks.control.dfl import Feedback, FeedbackLinearization
from quadeso.blocks.estimation import (
    EULER_STABILITY_LIMIT,
    RK4_REAL_STABILITY_LIMIT,
    Discretization,
    EsoInit,
    EsoSettings,
)
from quadeso.blocks.metrics import metric_values
from quadeso.compose import BLOCK_KINDS, composition, estimation_module, pack
from quadeso.design import rk4_amplification
from quadeso.disturbances import DisturbanceEntry
from quadeso.errors import ConfigError, Interrupted
from quadeso.kernel.build import kernel_for
from quadeso.result import Metrics, metrics_from_quadrature
from quadeso.scenario import MAX_STEPS, Scenario
from quadeso.signals import MAX_TERMS
from quadeso.status import Status, status_message, status_of
from quadeso.watch import (
    ProgressBar,
    ProgressOption,
    check_progress_option,
    new_control,
    run_watched,
)


class Rule(StrEnum):
    """The check a varied value must pass (the same as its single-scenario check)."""

    FINITE = "finite"
    POSITIVE = "positive"
    NONNEGATIVE = "nonnegative"
    SEED = "seed"


@dataclass(frozen=True, slots=True)
class VaryingField:
    """One field of the scenario that a batch may vary.

    Attributes
    ----------
    name : str
        Dotted name in the scenario (``plant.mass``, ``estimator.omega_q``, ...).
    shape : tuple of int
        Shape of one scenario's value.
    unit : str
    rule : Rule or None
        Elementwise check; None for fields with a list of allowed values (``choices``).
    choices : tuple of str
        Allowed values of an enum field.
    description : str
    """

    name: str
    shape: tuple[int, ...]
    unit: str
    rule: Rule | None
    description: str
    choices: tuple[str, ...] = ()


_PLANT = tuple(VaryingField(f"plant.{n}", (), u, Rule.POSITIVE, d) for n, u, d in (
    ("mass", "kg", "true mass"), ("ixx", "kg m^2", "true I_x"), ("iyy", "kg m^2", "true I_y"),
    ("izz", "kg m^2", "true I_z"), ("gravity", "m/s^2", "gravitational acceleration")))
_SIGNAL = ("amplitude", "frequency", "phase", "offset")

VARYING: dict[str, VaryingField] = {f.name: f for f in (
    *_PLANT,
    VaryingField("controller.model", (5,), "kg, kg m^2, m/s^2", Rule.POSITIVE,
                 "feedback linearization: model [mass, ixx, iyy, izz, gravity] (without it, "
                 "the model follows a varied plant as in a single run)"),
    VaryingField("controller.k", (4, 4), "", Rule.FINITE,
                 "feedback linearization: K_j per row (x, y, z: 4 entries; psi: first 2)"),
    VaryingField("controller.g", (4,), "", Rule.FINITE, "feedback linearization: G_j"),
    VaryingField("controller.feedback", (), "", None, "feedback linearization: feedback "
                 "source", tuple(e.value for e in Feedback)),
    VaryingField("estimator.omega_q", (), "rad/s", Rule.POSITIVE, "translational ESO bandwidth"),
    VaryingField("estimator.omega_psi", (), "rad/s", Rule.POSITIVE,
                 "yaw ESO bandwidth (needs a yaw ESO in the base)"),
    VaryingField("disturbance.amplitude", (6, MAX_TERMS), "N, N m", Rule.FINITE,
                 "amplitude of each sine term of each channel"),
    VaryingField("disturbance.frequency", (6, MAX_TERMS), "rad/s", Rule.NONNEGATIVE,
                 "frequency of each sine term"),
    VaryingField("disturbance.phase", (6, MAX_TERMS), "rad", Rule.FINITE, "phase of each term"),
    VaryingField("disturbance.offset", (6,), "N, N m", Rule.FINITE, "constant of each channel"),
    VaryingField("disturbance.entry", (), "", None, "where the disturbance enters",
                 tuple(e.value for e in DisturbanceEntry)),
    VaryingField("reference.amplitude", (4, MAX_TERMS), "m, rad", Rule.FINITE,
                 "amplitude of each sine term of each axis"),
    VaryingField("reference.frequency", (4, MAX_TERMS), "rad/s", Rule.NONNEGATIVE,
                 "frequency of each sine term"),
    VaryingField("reference.phase", (4, MAX_TERMS), "rad", Rule.FINITE, "phase of each term"),
    VaryingField("reference.offset", (4,), "m, rad", Rule.FINITE, "constant of each axis"),
    VaryingField("initial.position", (3,), "m", Rule.FINITE, "position at t = 0"),
    VaryingField("initial.yaw", (), "rad", Rule.FINITE, "heading at t = 0"),
    VaryingField("initial.thrust", (), "N", Rule.NONNEGATIVE,
                 "thrust zeta(0) (feedback linearization)"),
    VaryingField("dt", (), "s", Rule.POSITIVE, "RK4 step; the duration stays the base's"),
    VaryingField("duration", (), "s", Rule.POSITIVE, "simulated time"),
    VaryingField("seed", (), "", Rule.SEED, "seed of the run's sensor noise and turbulence"),
)}
"""Every field a batch may vary, by its name in the scenario."""

DEFAULT_CHUNK = 8192
BATCH_THREADS = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
    os.cpu_count() or 1)
"""Worker threads of a batch: the cores this process may run on."""


def _fail(index: int, name: str, message: str) -> ConfigError:
    return ConfigError(f"scenario {index}: {name} {message}")


def _has_bool(raw: Any) -> bool:
    """Whether ``raw`` (an array or nested sequences) holds booleans."""
    arr = np.asarray(raw, dtype=object)
    if arr.dtype == bool:
        return True
    return any(isinstance(v, bool | np.bool_) for v in arr.ravel()[:1_000_000])


def _check_rule(name: str, rule: Rule, values: np.ndarray, offset: int) -> None:
    flat = values.reshape(values.shape[0], -1)
    bad = ~np.isfinite(flat).all(axis=1)
    what = "must be finite"
    if rule is Rule.POSITIVE:
        bad |= (flat <= 0).any(axis=1)
        what = "must be a finite number > 0"
    elif rule is Rule.NONNEGATIVE:
        bad |= (flat < 0).any(axis=1)
        what = "must be a finite number >= 0"
    elif rule is Rule.SEED:
        with np.errstate(invalid="ignore"):
            bad |= ((flat < 0) | (flat >= 2.0**63) | (flat != np.round(flat))).any(axis=1)
        what = "must be a whole number in 0..2^63-1"
    if bad.any():
        i = int(np.argmax(bad))
        raise _fail(i + offset, name, f"{what}, got {values[i].tolist()}")


@dataclass(frozen=True)
class Batch:
    """N scenarios: one base scenario and the named fields that vary.

    Attributes
    ----------
    base : Scenario
    vary : mapping
        Field name (a key of :data:`VARYING`) -> values, first axis the scenario index, then
        the field's shape; enum fields take their string values.
    """

    base: Scenario
    vary: Mapping[str, Any]
    _values: dict[str, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.base, Scenario):
            raise ConfigError(f"a batch's base must be a quadeso Scenario, got "
                              f"{type(self.base).__name__}")
        if not isinstance(self.vary, Mapping) or not self.vary:
            raise ConfigError("a batch needs at least one varied field: {name: values}; "
                              f"fields: {', '.join(VARYING)}")
        values: dict[str, np.ndarray] = {}
        for name, raw in self.vary.items():
            spec = VARYING.get(name)
            if spec is None:
                hint = ""
                if name in ("n_steps", "feedback", "entry", "eso_order", "k", "dt_steps"):
                    hint = " (batches vary scenario fields by name, e.g. 'duration', " \
                           "'controller.feedback', 'disturbance.entry', 'controller.k')"
                raise ConfigError(f"unknown batch field {name!r}{hint}; fields that can vary: "
                                  f"{', '.join(VARYING)}")
            if not spec.choices and _has_bool(raw):
                raise ConfigError(f"batch field {name!r} must be an array of numbers, not of "
                                  f"True/False")
            try:
                arr = np.asarray(raw, dtype=object if spec.choices else float)
            except (TypeError, ValueError, OverflowError):
                raise ConfigError(f"batch field {name!r} must be an array of numbers") from None
            if arr.ndim != 1 + len(spec.shape) or arr.shape[1:] != spec.shape:
                want = ", ".join(["N", *map(str, spec.shape)])
                raise ConfigError(f"batch field {name!r} needs shape ({want}) for N "
                                  f"scenarios, got {arr.shape}")
            values[name] = arr
        lengths = {n: a.shape[0] for n, a in values.items()}
        if len(set(lengths.values())) != 1:
            raise ConfigError(f"varied fields have different numbers of scenarios: {lengths}")
        if next(iter(lengths.values())) == 0:
            raise ConfigError("the batch is empty (varied fields have 0 scenarios)")
        self._check_base_compatibility(values)
        for name, arr in values.items():  # elementwise rules now; the rest before running
            spec = VARYING[name]
            if spec.rule is not None:
                _check_rule(name, spec.rule, arr, 0)
        object.__setattr__(self, "_values", values)

    def _check_base_compatibility(self, values: dict[str, np.ndarray]) -> None:
        base = self.base
        dfl = isinstance(base.controller, FeedbackLinearization)
        for name in values:
            if name.startswith("controller.") or name == "initial.thrust":
                if not dfl:
                    raise ConfigError(f"batch field {name!r} belongs to feedback "
                                      f"linearization; the base controller is {base.label}")
            if name.startswith("estimator.") and base.estimator is None:
                raise ConfigError(f"batch field {name!r} needs an estimator in the base")
            if name == "estimator.omega_psi" and base.estimator.omega_psi is None:
                raise ConfigError("batch field 'estimator.omega_psi' needs a yaw observer in the "
                                  "base (EsoSettings(omega_psi=...))")
        if "dt" in values and base.wind is not None and base.wind.turbulence is not None:
            raise ConfigError("batch field 'dt' cannot vary with turbulence in the base: the "
                              "turbulence filter is made for the base's step")
        if isinstance(base.estimator, EsoSettings) and base.estimator.init is EsoInit.TRUE:
            raise ConfigError("a batch cannot start the ESO at the true state (ESO init "
                              "'true' depends on every varied field); use ESO init 'zero' or "
                              "run those scenarios one by one")

    @classmethod
    def replicate(cls, base: Scenario, n: int) -> Batch:
        """``n`` copies of ``base`` (vary them afterwards, or use to time the kernel)."""
        if not isinstance(base, Scenario):
            raise ConfigError(f"a batch's base must be a quadeso Scenario, got "
                              f"{type(base).__name__}")
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ConfigError(f"a batch needs a whole number >= 1 of scenarios, got {n!r}")
        return cls(base, {"dt": np.full(int(n), base.dt)})

    def __len__(self) -> int:
        return next(iter(self._values.values())).shape[0]

    def chunk(self, start: int, stop: int) -> Chunk:
        """Validated, packed scenarios start..stop-1."""
        return _pack_chunk(self.base, {n: v[start:stop] for n, v in self._values.items()},
                           start)


@dataclass(frozen=True)
class Chunk:
    """Packed arrays of consecutive scenarios of a batch, in kernel argument order."""

    params: dict[str, np.ndarray]
    z0: np.ndarray
    s0: np.ndarray
    dt: np.ndarray
    n_steps: np.ndarray
    n_sub: np.ndarray
    delay: np.ndarray
    seed: np.ndarray


def _pack_chunk(base: Scenario, values: dict[str, np.ndarray], offset: int) -> Chunk:
    """Apply the varied values to the base's records, checking each as the single path does."""
    n = next(iter(values.values())).shape[0]
    kernel = kernel_for(composition(base))
    packed = pack(base, kernel)
    params = {k: np.repeat(packed.params[k][None], n, axis=0) for k in BLOCK_KINDS}
    z0 = np.repeat(packed.z0[None], n, axis=0)
    s0 = np.repeat(packed.s0[None], n, axis=0)
    dt = np.full(n, base.dt)
    duration = np.full(n, base.duration)

    for name, arr in values.items():
        spec = VARYING[name]
        if spec.rule is not None:
            _check_rule(name, spec.rule, arr, offset)
        kind, _, leaf = name.partition(".")
        if name == "dt":
            dt = arr.astype(float)
        elif name == "duration":
            duration = arr.astype(float)
        elif kind == "plant":
            params["plant"][leaf] = arr
        elif name == "controller.feedback":
            params["disturbance"]["rate"] = 1  # the true feedback reads it
            params["estimation"]["estimates"] = 1  # and the estimated one these
            params["control"]["feedback"] = _choices(name, arr, Feedback, {
                Feedback.TRUE: 0, Feedback.NOMINAL: 1, Feedback.ESTIMATED: 2}, offset)
        elif kind == "controller":
            params["control"][leaf] = arr
        elif name == "disturbance.entry":
            params["disturbance"]["entry"] = _choices(name, arr, DisturbanceEntry, {
                DisturbanceEntry.FORCE: 0, DisturbanceEntry.LINEARIZED_INPUT: 1}, offset)
        elif kind in ("disturbance", "reference"):
            params[kind][leaf] = arr
        elif name == "initial.position":
            z0[:, [plant.X.X, plant.X.Y, plant.X.Z]] = arr
        elif name == "initial.yaw":
            z0[:, plant.X.PSI] = arr
        elif name == "initial.thrust":
            (s0 if base.sampled else z0)[:, kernel.OC] = arr

    if any(name.startswith("plant.") for name in values):
        # What the single path derives from the plant follows it: the controller's model when
        # it has none of its own, and the hover thrust when no initial thrust is given.
        if "controller.model" not in values:
            base.controller.follow_plant(params["control"], params["plant"])
        if (isinstance(base.controller, FeedbackLinearization) and base.initial.thrust is None
                and "initial.thrust" not in values):
            thrust = params["plant"]["mass"] * params["plant"]["gravity"]
            (s0 if base.sampled else z0)[:, kernel.OC] = thrust
    _check_steps(base, dt, duration, offset)
    params["disturbance"]["step"] = dt
    params["reference"]["step"] = dt
    n_steps = np.rint(duration / dt).astype(np.int64)
    _check_disturbance_entry(params["disturbance"], offset)
    if base.estimator is not None:
        _apply_estimator(base, values, params["estimation"], dt, offset)
    if isinstance(base.controller, FeedbackLinearization):
        _check_state_feedback(base, params["control"], dt, values, offset)
    sub = base.steps_per_sample
    n_sub = np.full(n, sub, dtype=np.int64)
    if base.sampled:
        period = 1.0 / base.control_rate
        ratio = period / dt
        bad = np.abs(ratio - np.rint(ratio)) > 1e-9 * np.maximum(1.0, ratio)
        if bad.any():
            i = int(np.argmax(bad))
            raise _fail(i + offset, "dt", f"= {dt[i]:g} s does not divide the control period "
                                          f"{period:g} s")
        n_sub = np.rint(ratio).astype(np.int64)
    delay = np.full(n, base.measurement_delay, dtype=np.int64)
    seed = (values["seed"].astype(np.int64) if "seed" in values
            else np.full(n, base.seed, dtype=np.int64))
    return Chunk(params, z0, s0, dt, n_steps, n_sub, delay, seed)


def _choices(name: str, arr: np.ndarray, enum: type[StrEnum], codes: dict,
             offset: int) -> np.ndarray:
    out = np.empty(arr.shape[0], dtype=np.int64)
    for i, value in enumerate(arr):
        try:
            out[i] = codes[enum(value)]
        except (ValueError, TypeError):
            raise _fail(i + offset, name, f"must be one of {[e.value for e in enum]}, got "
                                          f"{value!r}") from None
    return out


def _check_steps(base: Scenario, dt: np.ndarray, duration: np.ndarray, offset: int) -> None:
    ratio = duration / dt
    bad = ~np.isfinite(ratio) | (np.abs(ratio - np.rint(ratio)) > 1e-9 * np.maximum(1.0, ratio))
    bad |= np.rint(ratio) < 1
    if bad.any():
        i = int(np.argmax(bad))
        raise _fail(i + offset, "dt", f"= {dt[i]:g} s does not divide duration = "
                                      f"{duration[i]:g} s into a whole number >= 1 of steps "
                                      f"({ratio[i]:.6g} steps)")
    too_long = ratio > MAX_STEPS
    if too_long.any():
        i = int(np.argmax(too_long))
        raise _fail(i + offset, "duration", f"= {duration[i]:g} s at dt = {dt[i]:g} s is "
                                            f"{ratio[i]:.3g} steps, more than the "
                                            f"{MAX_STEPS:.0e} one run may take")


def _check_disturbance_entry(p: np.ndarray, offset: int) -> None:
    linearized = p["entry"] == 1
    torque = (p["amplitude"][:, 3:5] != 0).any(axis=(1, 2)) | (p["offset"][:, 3:5] != 0).any(
        axis=1)
    bad = linearized & torque
    if bad.any():
        i = int(np.argmax(bad))
        raise _fail(i + offset, "disturbance.entry", "'linearized-input' has no channel for "
                                                     "roll or pitch torque disturbances")


def _apply_estimator(base: Scenario, values: dict[str, np.ndarray], p: np.ndarray,
                     dt: np.ndarray, offset: int) -> None:
    """Gains from the varied bandwidths, and the step check of the single path."""
    eso = base.estimator
    module = estimation_module(base)
    for name, axes in (("estimator.omega_q", (0, 1, 2)), ("estimator.omega_psi", (3,))):
        if name not in values:
            continue
        omega = values[name].astype(float)
        every = base.measurement_every
        for i in range(len(omega)):
            for j in axes:
                try:
                    module.set_axis(p[i], eso, j, float(omega[i]), every[0 if j < 3 else 1])
                except ConfigError:
                    raise _fail(i + offset, name, f"= {omega[i]:g} rad/s overflows the ESO "
                                                  f"gains C(n, i) omega^i") from None
    omega = module.bandwidths(p)
    if base.sampled:
        if eso.discretization is Discretization.EULER:
            h = omega / base.control_rate
            bad = (h >= EULER_STABILITY_LIMIT).any(axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                raise _fail(i + offset, "estimator", f"bandwidth {omega[i].max():g} rad/s is "
                                                     f"too high for the forward-Euler "
                                                     f"{eso.LABEL} at "
                                                     f"{base.control_rate:g} Hz (omega h >= 2)")
        return
    h = omega * dt[:, None]
    bad = (h >= RK4_REAL_STABILITY_LIMIT).any(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        j = int(np.argmax(h[i]))
        message = estimation.observer_step_error(float(dt[i]), float(omega[i, j]),
                                                 "omega_q" if j < 3 else "omega_psi", eso.LABEL)
        raise ConfigError(f"scenario {i + offset}: {message}")


def _check_state_feedback(base: Scenario, p: np.ndarray, dt: np.ndarray,
                          values: dict[str, np.ndarray], offset: int) -> None:
    """Stable loops (26)-(27) for varied gains, and RK4 stable on them at each dt."""
    k = p["k"]
    rows = []
    for j, r in enumerate((4, 4, 4, 2)):
        # The poles of each distinct gain row once (a batch usually shares one).
        distinct, inverse = np.unique(k[:, j, :r], axis=0, return_inverse=True)
        comp = np.zeros((distinct.shape[0], r, r))
        comp[:, np.arange(r - 1), np.arange(1, r)] = 1.0
        comp[:, r - 1, :] = -distinct
        rows.append((j, np.linalg.eigvals(comp)[inverse.ravel()]))
    for j, poles in rows:
        unstable = (poles.real >= 0).any(axis=1)
        if "controller.k" in values and unstable.any():
            i = int(np.argmax(unstable))
            raise _fail(i + offset, "controller.k", f"row {j} = {k[i, j].tolist()} makes the "
                                                    f"loop unstable: closed-loop poles "
                                                    f"{np.round(poles[i], 4).tolist()}")
        if not base.sampled:
            amp = rk4_amplification(poles * dt[:, None]).max(axis=1)
            bad = amp >= 1.0
            if bad.any():
                i = int(np.argmax(bad))
                raise _fail(i + offset, "dt", f"= {dt[i]:g} s is too large for the "
                                              f"state-feedback poles "
                                              f"{np.round(poles[i], 3).tolist()} of axis {j}: "
                                              f"RK4 is unstable")


@dataclass(frozen=True)
class BatchResult:
    """End results of a batch (no time series).

    Attributes
    ----------
    status : ndarray of str (N,)
        :class:`quadeso.status.Status` value of each scenario; ``"not-run"`` for scenarios an
        interruption left undone.
    t_stop : ndarray (N,)
        Time each scenario reached [s].
    iae, ise, itae, effort, max_abs, rms : ndarray (N, 4)
        Metrics per scenario and axis (x, y, z, psi), over [0, t_stop].
    dt : ndarray (N,)
        RK4 step of each scenario [s].
    completed : int
        Number of scenarios that ran to their end, whether they succeeded or failed (all of
        them unless interrupted).
    """

    status: np.ndarray
    t_stop: np.ndarray
    iae: np.ndarray
    ise: np.ndarray
    itae: np.ndarray
    effort: np.ndarray
    max_abs: np.ndarray
    rms: np.ndarray
    dt: np.ndarray
    completed: int

    @property
    def ok(self) -> np.ndarray:
        """Boolean mask of scenarios that reached their final time."""
        return self.status == Status.OK.value

    def metrics(self, i: int) -> Metrics:
        """Metrics of scenario ``i`` in the form a single run reports."""
        q = np.concatenate([self.iae[i], self.ise[i], self.itae[i], self.effort[i]])
        return metrics_from_quadrature(q, self.max_abs[i], float(self.t_stop[i]))

    def failures(self) -> list[str]:
        """One message per failed scenario, naming its index, time and reason."""
        out = []
        undone = (self.status == "not-run") | (self.status == Status.INTERRUPTED.value)
        for i in np.flatnonzero((~self.ok) & ~undone):
            msg = status_message(Status(self.status[i]), float(self.t_stop[i]),
                                 float(self.dt[i]))
            out.append(f"scenario {i}: {msg}")
        return out


def run_batch(batch: Batch, *, chunk: int = DEFAULT_CHUNK,
              progress: ProgressOption | Callable[[int, int], None] = None) -> BatchResult:
    """Validate every scenario of ``batch``, then run them all on all cores.

    Memory does not grow with the number of steps: only end results are kept.  Scenarios run
    in chunks of ``chunk``.  ``progress`` is None (a bar when stderr is a terminal and the
    batch takes more than two seconds), True, False, or a callable ``progress(done, total)``
    called after each chunk.  Ctrl-C stops the running scenarios within about a millisecond
    and raises :class:`quadeso.errors.Interrupted`; its ``partial`` is the BatchResult with
    what finished (``completed`` < N), the scenarios it cut short (status ``interrupted``,
    metrics up to ``t_stop``) and the rest (``not-run``).
    """
    if not isinstance(batch, Batch):
        raise ConfigError(f"run_batch needs a quadeso Batch, got {type(batch).__name__}")
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise ConfigError(f"chunk must be a whole number >= 1, got {chunk!r}")
    callback = progress if callable(progress) else None
    option = None if callback is not None else check_progress_option(
        progress, "progress (None, True, False or a callable (done, total))")
    n = len(batch)
    starts = range(0, n, chunk)
    chunks = [batch.chunk(s, min(n, s + chunk)) for s in starts[:1]]
    for s in starts[1:]:  # every check before any run (packing the rest again when running)
        batch.chunk(s, min(n, s + chunk))
    kernel = kernel_for(composition(batch.base))
    status = np.full(n, st.NOT_RUN, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    z_final = np.zeros((n, kernel.NZ))
    s_final = np.zeros((n, kernel.NS))
    max_err = np.zeros((n, 4))
    dt = np.zeros(n)
    bar = ProgressBar(n, "batch", "scenario", option)
    interrupted = False
    try:
        for s in starts:
            stop = min(n, s + chunk)
            c = chunks.pop() if chunks else batch.chunk(s, stop)
            dt[s:stop] = c.dt
            interrupted = _run_chunk(kernel, c, s, stop, status, steps, z_final, s_final,
                                     max_err, bar)
            if interrupted:
                break
            if callback is not None:
                callback(stop, n)
    except KeyboardInterrupt:  # between chunks or in the callback
        interrupted = True
    finally:
        bar.close()
    # A scenario the stop request met before its first step did not run.
    status[(status == st.INTERRUPTED) & (steps == 0)] = st.NOT_RUN
    t_stop = steps * dt
    names = np.array(["not-run" if s == st.NOT_RUN else status_of(s).value for s in status],
                     dtype=object)
    q = metric_values(z_final[:, kernel.OQ:kernel.OQ + kernel.NQ])
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(q["ise"] / t_stop[:, None])
    done = int(np.count_nonzero((status != st.NOT_RUN) & (status != st.INTERRUPTED)))
    result = BatchResult(status=names, t_stop=t_stop, iae=q["iae"].copy(), ise=q["ise"].copy(),
                         itae=q["itae"].copy(), effort=q["effort"].copy(), max_abs=max_err,
                         rms=rms, dt=dt, completed=done)
    if interrupted:
        raise Interrupted(f"batch interrupted after {done} of {n} scenarios", result)
    return result


def _run_chunk(kernel, c: Chunk, start: int, stop: int, status: np.ndarray, steps: np.ndarray,
               z_final: np.ndarray, s_final: np.ndarray, max_err: np.ndarray,
               bar: ProgressBar) -> bool:
    """Run scenarios start..stop-1 on all cores; True when Ctrl-C stopped them.

    Worker threads take scenarios one at a time and run each with the compiled ``integrate``
    of single runs, which releases the GIL: a batch compiles nothing of its own.
    """
    params = tuple(c.params[k] for k in BLOCK_KINDS)
    m = stop - start
    control = new_control(m)
    no_record = (np.zeros((0, kernel.NZ)), np.zeros((0, kernel.NS)),
                 np.zeros((0, kernel.N_SIG)))

    def run_one(i: int, n_steps: int, ctl: np.ndarray) -> None:
        code, done, _, zf, sf, err = kernel.integrate(
            *(p[i:i + 1] for p in params), c.z0[i], c.s0[i], float(c.dt[i]), n_steps,
            int(c.n_sub[i]), int(c.delay[i]), int(c.seed[i]), 0, *no_record, ctl, i)
        status[start + i], steps[start + i] = code, done
        z_final[start + i], s_final[start + i], max_err[start + i] = zf, sf, err

    if not getattr(kernel.integrate, "signatures", True):
        # Compile (or load from the cache) here, where Ctrl-C is received, with zero steps.
        run_one(0, 0, new_control(m))
    following = iter(range(m))
    lock = threading.Lock()
    errors: list[BaseException] = []

    def worker() -> None:
        try:
            while not control[0]:
                with lock:
                    i = next(following, None)
                if i is None:
                    return
                run_one(i, int(c.n_steps[i]), control)
        except BaseException as err:  # stop the others, and raise it in the caller
            control[0] = 1
            errors.append(err)

    def work() -> None:
        threads = [threading.Thread(target=worker, name=f"quadeso-batch-{j}", daemon=True)
                   for j in range(min(m, BATCH_THREADS))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            raise errors[0]

    total_steps = np.maximum(c.n_steps, 1).astype(float)
    _, interrupted = run_watched(
        work, control, lambda: bar.update_to(start + float(np.sum(control[1:] / total_steps))))
    bar.update_to(stop)
    return interrupted
