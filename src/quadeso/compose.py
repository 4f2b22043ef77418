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

from quadeso.blocks import (
    actuation,
    disturbance,
    disturbance_wind,
    estimation,
    metrics,
    plant,
    plant_rigid,
    reference,
    rotors,
    sensing,
    sensing_noisy,
)
from quadeso.blocks.estimation import EsoInit, EsoSettings
from quadeso.errors import ConfigError
from quadeso.kernel.build import Composition, kernel_for
from quadeso.scenario import PlantModel, Scenario

BLOCK_KINDS = ("plant", "actuation", "sensing", "disturbance", "reference", "estimation",
               "control")
"""Order of the blocks' parameter records in every kernel call."""


def estimation_module(scenario: Scenario) -> ModuleType:
    """The estimation block of the scenario (the ESO module, with no axis, when it has none)."""
    if scenario.estimator is None:
        return estimation
    return importlib.import_module(scenario.estimator.MODULE)


def composition(scenario: Scenario) -> Composition:
    """Which block modules and which execution the scenario's loop uses."""
    return Composition(
        plant=(plant_rigid if scenario.plant_model is PlantModel.RIGID_BODY else plant).__name__,
        actuation=(actuation if scenario.rotors is None else rotors).__name__,
        sensing=(sensing if scenario.sensors is None else sensing_noisy).__name__,
        disturbance=(disturbance if scenario.wind is None else disturbance_wind).__name__,
        reference=reference.__name__, estimation=estimation_module(scenario).__name__,
        control=scenario.controller.MODULE, metrics=metrics.__name__,
        sampled=scenario.sampled)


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


def pack_params(scenario: Scenario, copy: bool = True) -> dict[str, np.ndarray]:
    """Block kind -> 0-d parameter record (remembered ones when ``copy`` is False: read only)."""
    payload = scenario.payload
    rate = scenario.controller.needs_disturbance_rate or (
        scenario.estimator is not None and scenario.estimator.needs_chain)
    ctrl = scenario.controller.for_context(scenario.context)
    params = {
        "plant": _packed(plant.pack, scenario.plant,
                         *((payload.mass, payload.time) if payload else ())),
        "actuation": (_packed(actuation.pack) if scenario.rotors is None
                      else _packed(rotors.pack, scenario.rotors)),
        "sensing": (_packed(sensing.pack) if scenario.sensors is None
                    else _packed(sensing_noisy.pack, scenario.sensors, scenario.control_rate,
                            scenario.seed)),
        "disturbance": (
            _packed(disturbance.pack, scenario.disturbance, rate, scenario.dt)
            if scenario.wind is None
            else _packed(disturbance_wind.pack, scenario.disturbance, scenario.wind, rate,
                         scenario.dt, scenario.seed)),
        "reference": _packed(reference.pack, scenario.reference,
                             scenario.controller.reference_order, scenario.dt),
        "estimation": _packed(estimation_module(scenario).pack, scenario.estimator,
                              scenario.sample_period, scenario.controller.reads_estimates,
                              scenario.measurement_every),
        "control": _packed(type(ctrl).pack, ctrl, scenario.plant, scenario.estimator_axes()),
    }
    return {k: v.copy() for k, v in params.items()} if copy else params


def initial_states(scenario: Scenario,
                   eso0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(z0, s0) of the scenario, with ESO initial state ``eso0`` (zero if None)."""
    x0 = plant.initial_state(scenario.initial.position, scenario.initial.yaw)
    xa0 = (actuation.initial_state() if scenario.rotors is None else
           rotors.initial_state(scenario.rotors, scenario.initial.thrust_for(scenario.plant)))
    xc0 = scenario.controller.initial_state(scenario.context)
    xe0 = estimation_module(scenario).initial_state(eso0)
    xq0 = np.zeros(metrics.N_STATE)
    if scenario.sampled:
        return np.concatenate([x0, xa0, xq0]), np.concatenate([xc0, xe0])
    return np.concatenate([x0, xa0, xc0, xe0, xq0]), np.zeros(0)


def pack(scenario: Scenario, kernel: ModuleType | None = None, copy: bool = True) -> Packed:
    """Packed parameters and initial states of ``scenario``.

    ``copy`` False shares the remembered parameter records (for callers that only read them).
    """
    kernel = kernel or kernel_for(composition(scenario))
    params = pack_params(scenario, copy)
    eso0 = None
    # ESO init 'measurement' needs nothing here: the loop starts every estimator from its
    # first measurement (``start`` of the estimation block).
    if isinstance(scenario.estimator, EsoSettings) and scenario.estimator.init is EsoInit.TRUE:
        eso0 = _true_eso_state(scenario, kernel, params)
    z0, s0 = initial_states(scenario, eso0)
    return Packed(params, z0, s0)


def _true_eso_state(scenario: Scenario, kernel: ModuleType,
                    params: dict[str, np.ndarray]) -> np.ndarray:
    """ESO state at the true output derivatives and true lumped disturbance at t = 0.

    The lumped disturbance depends on the applied v, which depends on the estimate when the
    ESO compensates; a few fixed-point passes settle it (one suffices with an exact model).
    """
    from quadeso.analysis import lumped_disturbance_at, true_output_derivatives_at

    if not scenario.controller.has_linearized_input:
        raise ConfigError(f"ESO init 'true' starts the ESO at the true lumped disturbance "
                          f"d = y^(r) - v, which controller {scenario.label} does not define; "
                          f"use ESO init 'zero'")
    eso0 = np.zeros((estimation.N_AXES, estimation.MAX_ORDER))
    axes = scenario.estimator_axes()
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
