"""quadeso: disturbance-rejection control of quadrotors.

Dynamic feedback linearization, state feedback and extended state observers on a nonlinear
6-DOF quadrotor, with a compiled, batched simulator.  Start with :func:`simulate` and
:class:`SimulationConfig`, or :func:`quadeso.experiments.experiment_config` for the paper's runs.
"""

from quadeso.batch import BatchResult, VariedBatch, replicate, run_batch
from quadeso.config import (
    Controller,
    DisturbanceEntry,
    EsoInit,
    EsoSettings,
    Feedback,
    InitialCondition,
    SimulationConfig,
)
from quadeso.design import PAPER_GAINS, StateFeedbackGains, eso_gains
from quadeso.disturbances import (
    Disturbance,
    constant_disturbance,
    no_disturbance,
    paper_disturbance,
)
from quadeso.errors import ConfigError, QuadesoError
from quadeso.experiments import Experiment, experiment_config
from quadeso.observers import DiscreteESO, LinearESO
from quadeso.params import PAPER_QUADROTOR, QuadrotorParams
from quadeso.references import Reference, circle_reference, hover_reference
from quadeso.result import Metrics, SimulationResult, Status
from quadeso.simulate import Engine, simulate

__version__ = "0.1.0"

__all__ = [
    "PAPER_GAINS",
    "PAPER_QUADROTOR",
    "BatchResult",
    "ConfigError",
    "Controller",
    "DiscreteESO",
    "Disturbance",
    "DisturbanceEntry",
    "Engine",
    "EsoInit",
    "EsoSettings",
    "Experiment",
    "Feedback",
    "InitialCondition",
    "LinearESO",
    "Metrics",
    "QuadesoError",
    "QuadrotorParams",
    "Reference",
    "SimulationConfig",
    "SimulationResult",
    "StateFeedbackGains",
    "Status",
    "VariedBatch",
    "circle_reference",
    "constant_disturbance",
    "eso_gains",
    "experiment_config",
    "hover_reference",
    "no_disturbance",
    "paper_disturbance",
    "replicate",
    "run_batch",
    "simulate",
]
