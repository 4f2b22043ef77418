"""quadeso: disturbance-rejection control of quadrotors.

Dynamic feedback linearization, state feedback and extended state observers on a nonlinear
6-DOF quadrotor, composed from blocks into a compiled, batched simulator.  Start with
:func:`experiment_config` (the paper's runs) or :class:`Scenario`, then :func:`simulate`;
many scenarios at once with :class:`Batch` and :func:`run_batch`.
"""

__version__ = "0.2.0"

from quadeso.batch import VARYING, Batch, BatchResult, run_batch
from quadeso.blocks.control import CONTROLLERS, make_controller
from quadeso.blocks.control.dfl import Feedback, FeedbackLinearization
from quadeso.blocks.control.pid import CascadedPID
from quadeso.blocks.estimation import Discretization, EsoInit, EsoSettings
from quadeso.design import PAPER_GAINS, StateFeedbackGains, eso_gains
from quadeso.disturbances import (
    Disturbance,
    DisturbanceEntry,
    constant_disturbance,
    no_disturbance,
    paper_disturbance,
)
from quadeso.errors import ConfigError, QuadesoError
from quadeso.experiments import Experiment, experiment_config
from quadeso.observers import DiscreteESO, LinearESO
from quadeso.params import PAPER_QUADROTOR, QuadrotorParams
from quadeso.references import Reference, circle_reference, hover_reference
from quadeso.result import Metrics, SignalTable, SimulationResult
from quadeso.scenario import Execution, InitialCondition, Scenario
from quadeso.simulate import Engine, simulate
from quadeso.status import Status

__all__ = [
    "CONTROLLERS",
    "PAPER_GAINS",
    "PAPER_QUADROTOR",
    "VARYING",
    "Batch",
    "BatchResult",
    "CascadedPID",
    "ConfigError",
    "DiscreteESO",
    "Discretization",
    "Disturbance",
    "DisturbanceEntry",
    "Engine",
    "EsoInit",
    "EsoSettings",
    "Execution",
    "Experiment",
    "Feedback",
    "FeedbackLinearization",
    "InitialCondition",
    "LinearESO",
    "Metrics",
    "QuadesoError",
    "QuadrotorParams",
    "Reference",
    "Scenario",
    "SignalTable",
    "SimulationResult",
    "StateFeedbackGains",
    "Status",
    "circle_reference",
    "constant_disturbance",
    "eso_gains",
    "experiment_config",
    "hover_reference",
    "make_controller",
    "no_disturbance",
    "paper_disturbance",
    "run_batch",
    "simulate",
]
