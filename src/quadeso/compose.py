"""Compose a scenario's blocks into the compiled loop: pack parameters, initial states, kernel.

This is the one place that maps a :class:`quadeso.scenario.Scenario` onto block modules and
packed numbers; the kernel (:mod:`quadeso.kernel`) never reads a scenario, and a scenario never
packs or runs anything itself.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from quadeso.blocks import registry
from quadeso.blocks.registry import module
from quadeso.blocks.slots import MAX_SENSOR_ERRORS, MAX_SOURCES, NO_SENSOR_ERROR, NO_SOURCE
from quadeso.errors import ConfigError
from quadeso.kernel.build import Composition, kernel_for
from quadeso.scenario import Scenario
from quadeso.signal_names import SignalInfo
from quadeso.states import AXES

BLOCK_KINDS = ("plant", "actuation", "sensing", "disturbance", "reference", "estimation",
               "control")
"""Order of the blocks' parameter records in every kernel call."""

METRICS = "quadeso.blocks.metrics"
NO_ESTIMATOR = "quadeso.blocks.estimation"
"""The block of a scenario without estimator: the ESO module with no axis."""


def block_names(scenario: Scenario) -> dict[str, str]:
    """The registered name of each block kind the scenario runs."""
    return {
        "plant": scenario.plant_model.value,
        "actuation": "ideal" if scenario.rotors is None else "rotors",
        "sensing": "ideal" if scenario.sensors is None else "sensors",
        "disturbance": "sines" if scenario.wind is None else "sines-wind",
        "reference": scenario.reference.BLOCK,
    }


def estimation_module(scenario: Scenario) -> ModuleType:
    """The estimation block of the scenario (the ESO module, with no axis, when it has none)."""
    if scenario.estimator is None:
        return importlib.import_module(NO_ESTIMATOR)
    return importlib.import_module(scenario.estimator.MODULE)


def composition(scenario: Scenario) -> Composition:
    """Which block modules and which execution the scenario's loop uses (none imported)."""
    names = block_names(scenario)
    sources = [s.MODULE for s in scenario.sources]
    sources += [NO_SOURCE] * (MAX_SOURCES - len(sources))
    errors = [e.MODULE for e in scenario.sensor_errors]
    errors += [NO_SENSOR_ERROR] * (MAX_SENSOR_ERRORS - len(errors))
    return Composition(
        plant=registry.PLANTS[names["plant"]], actuation=registry.ACTUATION[names["actuation"]],
        sensing=registry.SENSING[names["sensing"]],
        disturbance=registry.DISTURBANCES[names["disturbance"]],
        reference=registry.REFERENCES[names["reference"]],
        estimation=(NO_ESTIMATOR if scenario.estimator is None else scenario.estimator.MODULE),
        control=scenario.controller.MODULE, metrics=METRICS, sampled=scenario.sampled,
        source0=sources[0], source1=sources[1], error0=errors[0], error1=errors[1])


@dataclass(frozen=True)
class Packed:
    """Packed numbers of one scenario, as the kernel takes them.

    Attributes
    ----------
    params : dict
        Block kind -> 0-d parameter record.
    z0 : ndarray
        Continuous state at t = 0.
    s0 : ndarray
        Discrete state at t = 0 (empty in continuous execution).
    """

    params: dict[str, np.ndarray]
    z0: np.ndarray
    s0: np.ndarray

    def args(self) -> tuple[np.ndarray, ...]:
        """Parameter records in kernel order, each as a (1,)-array (see ``kernel.integrate``)."""
        return tuple(self.params[k].reshape(1) for k in BLOCK_KINDS)


PACK_CACHE = 4096
"""Packed records remembered per block (a batch packs equal records once)."""

_PACKED: dict[tuple, np.ndarray] = {}
_PACKED_BY_ID: dict[tuple, tuple[tuple, np.ndarray]] = {}


def _packed(fn, *args) -> np.ndarray:
    """``fn(*args)``, a block's ``pack`` (a pure function of its arguments), remembered.

    The remembered record itself is returned: callers copy it before changing it.
    Unhashable arguments (a user's record with a list field) are packed every time.
    """
    # The very same records (a batch's unchanged blocks) are found by identity first, which
    # spares hashing them; the entry holds them, so their ids stay theirs.
    ids = (fn, *map(id, args))
    hit = _PACKED_BY_ID.get(ids)
    if hit is not None and all(a is b for a, b in zip(hit[0], args, strict=True)):
        return hit[1]
    key = (fn, *args)
    try:
        rec = _PACKED.get(key)
    except TypeError:
        return fn(*args)
    if rec is None:
        rec = fn(*args)
        if len(_PACKED) >= PACK_CACHE:
            _PACKED.clear()
        _PACKED[key] = rec
    if len(_PACKED_BY_ID) >= PACK_CACHE:
        _PACKED_BY_ID.clear()
    _PACKED_BY_ID[ids] = (args, rec)
    return rec


_COMPOSITES: dict[tuple, tuple[tuple, np.ndarray]] = {}


def _composite(dtype: np.dtype, parts: dict[str, np.ndarray]) -> np.ndarray:
    """The record of ``dtype`` whose fields hold ``parts``, remembered for the same parts.

    The parts are packed records, which nobody changes (see :func:`_packed`): the very same
    ones give the remembered record, found by identity; the entry holds them, so their ids
    stay theirs.
    """
    values = tuple(parts.values())
    ids = (dtype, *map(id, values))
    hit = _COMPOSITES.get(ids)
    if hit is not None and all(a is b for a, b in zip(hit[0], values, strict=True)):
        return hit[1]
    rec = np.zeros((), dtype=dtype)
    for name, part in parts.items():
        rec[name] = part
    if len(_COMPOSITES) >= PACK_CACHE:
        _COMPOSITES.clear()
    _COMPOSITES[ids] = (values, rec)
    return rec


def pack_params(scenario: Scenario, kernel: ModuleType, copy: bool = True,
                comp: Composition | None = None) -> dict[str, np.ndarray]:
    """Block kind -> 0-d parameter record (remembered ones when ``copy`` is False: read only).

    The disturbance record holds the disturbance block's and each source slot's
    (``kernel.PD_DTYPE``), the sensing record the sensing block's and each sensor-error
    slot's (``kernel.PS_DTYPE``).
    """
    comp = comp or composition(scenario)
    payload = scenario.payload
    ctx = scenario.context
    rate = scenario.controller.needs_disturbance_rate or (
        scenario.estimator is not None and scenario.estimator.needs_chain)
    ctrl = scenario.controller.for_context(ctx)
    plant = module(comp.plant)
    if scenario.sensors is None:
        sensed = _packed(module(comp.sensing).pack)
    else:
        sensed = _packed(module(comp.sensing).pack, scenario.sensors, scenario.control_rate,
                         scenario.seed)
    if scenario.wind is None:
        disturbed = _packed(module(comp.disturbance).pack, scenario.disturbance, rate,
                            scenario.dt)
    else:
        disturbed = _packed(module(comp.disturbance).pack, scenario.disturbance, scenario.wind,
                            rate, scenario.dt, scenario.seed)
    sources = [_packed(module(s.MODULE).pack, s, ctx) for s in scenario.sources]
    sources += [_packed(module(NO_SOURCE).pack)] * (MAX_SOURCES - len(sources))
    errors = [_packed(module(e.MODULE).pack, e, ctx) for e in scenario.sensor_errors]
    errors += [_packed(module(NO_SENSOR_ERROR).pack)] * (MAX_SENSOR_ERRORS - len(errors))
    params = {
        "plant": _packed(plant.pack, scenario.plant,
                         *((payload.mass, payload.time) if payload else ())),
        "actuation": (_packed(module(comp.actuation).pack) if scenario.rotors is None
                      else _packed(module(comp.actuation).pack, scenario.rotors)),
        "sensing": _composite(kernel.PS_DTYPE, {"base": sensed, "e0": errors[0],
                                                "e1": errors[1]}),
        "disturbance": _composite(kernel.PD_DTYPE, {"base": disturbed, "s0": sources[0],
                                                    "s1": sources[1]}),
        "reference": _packed(module(comp.reference).pack, scenario.reference,
                             scenario.controller.reference_order, scenario.dt),
        "estimation": _packed(estimation_module(scenario).pack, scenario.estimator,
                              scenario.sample_period, scenario.controller.reads_estimates,
                              ctx.measurement_every),
        "control": _packed(type(ctrl).pack, ctrl, scenario.plant, ctx.estimator_axes),
    }
    return {k: v.copy() for k, v in params.items()} if copy else params


def initial_states(scenario: Scenario, eso0: np.ndarray | None = None,
                   comp: Composition | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(z0, s0) of the scenario, with ESO initial state ``eso0`` (zero if None)."""
    comp = comp or composition(scenario)
    x0 = module(comp.plant).initial_state(scenario.initial.position, scenario.initial.yaw)
    actuation = module(comp.actuation)
    xa0 = (actuation.initial_state() if scenario.rotors is None else
           actuation.initial_state(scenario.rotors, scenario.context.thrust))
    xc0 = scenario.controller.initial_state(scenario.context)
    xe0 = estimation_module(scenario).initial_state(eso0)
    xq0 = np.zeros(module(METRICS).N_STATE)
    if scenario.sampled:
        return np.concatenate([x0, xa0, xq0]), np.concatenate([xc0, xe0])
    return np.concatenate([x0, xa0, xc0, xe0, xq0]), np.zeros(0)


def pack(scenario: Scenario, kernel: ModuleType | None = None, copy: bool = True,
         comp: Composition | None = None) -> Packed:
    """Packed parameters and initial states of ``scenario``.

    ``copy`` False shares the remembered parameter records (for callers that only read them);
    ``comp`` is the scenario's composition when the caller has it.
    """
    comp = comp or composition(scenario)
    kernel = kernel or kernel_for(comp)
    params = pack_params(scenario, kernel, copy, comp)
    eso0 = None
    # ESO init 'measurement' needs nothing here: the loop starts every estimator from its
    # first measurement (``start`` of the estimation block).
    if scenario.estimator is not None and scenario.estimator.starts_at_true_state:
        eso0 = _true_eso_state(scenario, kernel, params)
    z0, s0 = initial_states(scenario, eso0, comp)
    return Packed(params, z0, s0)


def _true_eso_state(scenario: Scenario, kernel: ModuleType,
                    params: dict[str, np.ndarray]) -> np.ndarray:
    """ESO state at the true output derivatives and true lumped disturbance at t = 0.

    The lumped disturbance depends on the applied v, which depends on the estimate when the
    ESO compensates; a few fixed-point passes settle it (one suffices with an exact model).
    """
    from quadeso.analysis import lumped_disturbance_at, true_output_derivatives_at
    from quadeso.blocks import estimation

    if not scenario.controller.has_linearized_input:
        raise ConfigError(f"ESO init 'true' starts the ESO at the true lumped disturbance "
                          f"d = y^(r) - v, which controller {scenario.label} does not define; "
                          f"use ESO init 'zero'")
    eso0 = np.zeros((estimation.N_AXES, estimation.MAX_ORDER))
    axes = scenario.context.estimator_axes
    w = true_output_derivatives_at(scenario, 0.0)
    for j in range(estimation.N_AXES):
        if axes[j]:
            r = estimation.RELATIVE_DEGREE[j]
            eso0[j, :r] = w[j, :r]
    args = tuple(params[k].reshape(1) for k in BLOCK_KINDS)
    sig = np.zeros(kernel.N_SIG)
    for _ in range(3):
        z0, s0 = initial_states(scenario, eso0)
        kernel.evaluate(0.0, z0, s0, *args, kernel.scratch(*args[1:]), sig)
        d = lumped_disturbance_at(scenario, 0.0, z0, s0, sig, kernel)
        for j in range(estimation.N_AXES):
            if axes[j]:
                eso0[j, estimation.RELATIVE_DEGREE[j]] = d[j]
    return eso0


def signal_layout(kernel: ModuleType, control_module: ModuleType) -> list[tuple[str, str, int]]:
    """(name, unit, column) of every column of a recorded row [z | s | signals], in order.

    Names and units come from the blocks' own metadata (their STATE, INPUT, OUTPUT, AUX), the
    columns from the loop's layout; results read this, never the kernel's offsets.
    """
    out: list[tuple[str, str, int]] = []

    def add(prefix: str, infos: tuple[SignalInfo, ...], start: int) -> None:
        for i, info in enumerate(infos):
            out.append((f"{prefix}.{info.name}", info.unit, start + i))

    plant = kernel.P
    add("plant", plant.STATE, 0)
    add("actuation", kernel.A.STATE, kernel.OA)
    ctrl = kernel.REC_S if kernel.SAMPLED else 0
    add("control", control_module.STATE, ctrl + kernel.OC)
    add("estimation", kernel.E.STATE, ctrl + kernel.OE)
    add("metrics", kernel.M.STATE, kernel.OQ)
    sig = kernel.REC_SIG
    add("actuation", plant.INPUT, sig + kernel.SIG_U)
    add("control", tuple(SignalInfo(f"cmd_{i.name}", i.unit, f"commanded {i.description}")
                         for i in plant.INPUT), sig + kernel.SIG_CMD)
    add("control", tuple(SignalInfo(f"v_{a}", u, "per-axis command v")
                         for a, u in zip(AXES, control_module.V_UNITS, strict=True)),
        sig + kernel.SIG_V)
    add("control", control_module.AUX, sig + kernel.SIG_AUX)
    add("estimation", tuple(SignalInfo(f"d_hat_{a}", "", "lumped-disturbance estimate")
                            for a in AXES), sig + kernel.SIG_DHAT)
    add("disturbance", kernel.D.OUTPUT, sig + kernel.SIG_FORCE)
    add("reference", kernel.R.OUTPUT, sig + kernel.SIG_REF)
    add("sensing", tuple(SignalInfo(f"y_{a}", u, "measured output, as the observer reads it")
                         for a, u in zip(AXES, ("m", "m", "m", "rad"), strict=True)),
        sig + kernel.SIG_Y)
    add("actuation", tuple(SignalInfo(f"lim_{i.name}", i.unit, f"command after the limits: "
                                      f"{i.description}") for i in plant.INPUT),
        sig + kernel.SIG_ULIM)
    add("disturbance", tuple(SignalInfo(f"wind_{a}", "m/s", f"air velocity, earth {a}")
                             for a in "xyz"), sig + kernel.SIG_WIND)
    out.sort(key=lambda entry: entry[2])
    return out
