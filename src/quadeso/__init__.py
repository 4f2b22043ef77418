"""quadeso: disturbance-rejection control of quadrotors.

Dynamic feedback linearization, state feedback and extended state observers on a nonlinear
6-DOF quadrotor, composed from blocks into a compiled, batched simulator.  Start with
:func:`experiment_config` (the paper's runs) or :class:`Scenario`, then :func:`simulate`;
many scenarios at once with :class:`Batch` and :func:`run_batch`.

The names below load on first use, so ``import quadeso`` is quick and loads neither the
compiler (numba, which imports scipy) nor matplotlib until they are needed.
"""

from __future__ import annotations

import importlib
import sys
import types

__version__ = "0.2.0"

_SOURCES: dict[str, tuple[str, ...]] = {
    "quadeso.batch": ("Batch", "BatchResult", "run_batch"),
    "quadeso.changes": ("apply_changes", "keys_of"),
    "quadeso.blocks.control": ("CONTROLLERS", "make_controller"),
    "quadeso.blocks.control.dfl": ("Feedback", "FeedbackLinearization"),
    "quadeso.blocks.control.pid": ("CascadedPID",),
    "quadeso.blocks.estimation": ("Discretization", "EsoInit", "EsoSettings"),
    "quadeso.blocks.estimation_ldo": ("LdoSettings",),
    "quadeso.design": ("PAPER_GAINS", "StateFeedbackGains", "eso_gains"),
    "quadeso.disturbances": ("Disturbance", "DisturbanceEntry", "constant_disturbance",
                             "no_disturbance", "paper_disturbance"),
    "quadeso.errors": ("ConfigError", "Interrupted", "OutputError", "QuadesoError"),
    "quadeso.experiments": ("Experiment", "experiment_config"),
    "quadeso.observers": ("DiscreteESO", "LinearESO"),
    "quadeso.params": ("PAPER_QUADROTOR", "QuadrotorParams"),
    "quadeso.references": ("Reference", "circle_reference", "hover_reference"),
    "quadeso.result": ("Metrics", "SignalTable", "SimulationResult"),
    "quadeso.scenario": ("Execution", "InitialCondition", "Scenario"),
    "quadeso.scenario_file": ("dump_scenario", "load_scenario", "write_scenario"),
    "quadeso.study": ("Study", "load_study", "read_study", "run_study"),
    "quadeso.simulate": ("Engine", "simulate"),
    "quadeso.status": ("Status",),
}
_WHERE = {name: module for module, names in _SOURCES.items() for name in names}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> object:
    """Load a public name from its module on first use."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'quadeso' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, loaded or not."""
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package module, keeping public names from being replaced by same-named submodules.

    Importing the submodule ``quadeso.simulate`` binds the attribute ``simulate`` of the
    package to that module; the public ``quadeso.simulate`` is the function.
    """

    def __setattr__(self, name: str, value: object) -> None:
        if isinstance(value, types.ModuleType) and name in _WHERE:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
