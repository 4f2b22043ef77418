"""Every block quadeso composes, by kind and name: the one place a new block is registered.

Each entry maps a block's name to its import path; modules are imported only when a run uses
them (:func:`module`).  Controllers and estimators keep their registries beside their records
(:data:`quadeso.blocks.control.CONTROLLERS`, :data:`quadeso.blocks.estimators.ESTIMATORS`).
Sources and sensor errors, which a scenario lists (:mod:`quadeso.blocks.slots`), map their
``kind`` (the name a scenario file writes) to ``module:RecordClass``.
"""

from __future__ import annotations

import functools
import importlib
from types import ModuleType

from quadeso.errors import ConfigError

PLANTS: dict[str, str] = {
    "paper": "quadeso.blocks.plant",              # eqs. (1)-(6) of the paper
    "rigid-body": "quadeso.blocks.plant_rigid",   # Newton-Euler rigid body
}
ACTUATION: dict[str, str] = {
    "ideal": "quadeso.blocks.actuation",          # thrust and torques as commanded
    "rotors": "quadeso.blocks.rotors",            # four rotors: mixer, limits, lag
}
SENSING: dict[str, str] = {
    "ideal": "quadeso.blocks.sensing",            # the exact state
    "sensors": "quadeso.blocks.sensing_noisy",    # noisy measurements at their own rates
}
DISTURBANCES: dict[str, str] = {
    "sines": "quadeso.blocks.disturbance",            # constants and sums of sines, eq. (31)
    "sines-wind": "quadeso.blocks.disturbance_wind",  # the same plus wind, drag, turbulence
}
REFERENCES: dict[str, str] = {
    "sines": "quadeso.blocks.reference",          # sums of sines with exact derivatives
    "table": "quadeso.blocks.reference_table",    # samples through a spline (a logged path)
}
SOURCES: dict[str, str] = {
    "torque-step": "quadeso.blocks.source_torque_step:TorqueStep",
}
"""Disturbance sources a scenario lists in ``sources``, by kind."""
SENSOR_ERRORS: dict[str, str] = {
    "bias": "quadeso.blocks.sensor_bias:SensorBias",
}
"""Sensor errors a scenario lists in ``sensor_errors``, by kind."""


@functools.cache
def module(path: str) -> ModuleType:
    """The block module at import path ``path`` (imported on first use)."""
    return importlib.import_module(path.partition(":")[0])


def record_classes(registry: dict[str, str]) -> dict[str, type]:
    """Kind -> record class of a registry of listed blocks (``module:Class`` entries)."""
    out = {}
    for kind, path in registry.items():
        name, _, cls = path.partition(":")
        out[kind] = getattr(importlib.import_module(name), cls)
    return out


def kind_of(registry: dict[str, str], record: object) -> str:
    """The kind under which ``record``'s class is registered; ConfigError if it is not."""
    for kind, cls in record_classes(registry).items():
        if type(record) is cls:
            return kind
    raise ConfigError(f"{type(record).__name__} is not registered in quadeso.blocks.registry, "
                      f"so no scenario file can name it")


__all__ = ["ACTUATION", "DISTURBANCES", "PLANTS", "REFERENCES", "SENSING", "SENSOR_ERRORS",
           "SOURCES", "kind_of", "module", "record_classes"]
