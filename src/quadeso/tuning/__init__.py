"""Tuning controllers by one rule and judging them on draws they were not tuned on.

* :mod:`~quadeso.tuning.space`: the design parameters each controller and estimator declares
  (``TUNABLE`` in its record), as one search space.
* :mod:`~quadeso.tuning.draws`: training and held-out draws of disturbance phases, noise
  seeds and plant mismatch, disjoint by construction.
* :mod:`~quadeso.tuning.objective`: the cost of a run and the shared constraints.
* :mod:`~quadeso.tuning.run`: :func:`tune`, CMA-ES with a population per batch, resumable.
* :mod:`~quadeso.tuning.files`: the tuned fragment, its record and its figure.
* :mod:`~quadeso.tuning.judge`: held-out judgement with intervals and paired tests.
"""

from quadeso.tuning.draws import Draws, Role, disjoint, with_nominal_model
from quadeso.tuning.files import apply_fragment, fragment, load_fragment, write_tuning
from quadeso.tuning.judge import (
    format_judgement,
    interval,
    judge,
    load_fragments,
    paired_p,
    trained_cases,
)
from quadeso.tuning.objective import Metric, Objective
from quadeso.tuning.run import Generation, Search, Training, TuneResult, evaluate, tune
from quadeso.tuning.space import Parameter, Space

__all__ = ["Draws", "Generation", "Metric", "Objective", "Parameter", "Role", "Search",
           "Space", "Training", "TuneResult", "apply_fragment", "disjoint", "evaluate",
           "format_judgement", "fragment", "interval", "judge", "load_fragment",
           "load_fragments", "paired_p", "trained_cases", "tune", "with_nominal_model",
           "write_tuning"]
