"""Typed errors of quadeso."""

from __future__ import annotations


class QuadesoError(Exception):
    """Base class of every error quadeso raises on purpose."""


class ConfigError(QuadesoError, ValueError):
    """A configuration, parameter or option is invalid; raised before anything runs."""


class EstimatorChangeError(ConfigError):
    """Changes to an estimator's fields that the run cannot take.

    ``fields`` names the changed fields the run's estimator lacks; ``estimator`` is that
    estimator's label, None when the run has no estimator.
    """

    def __init__(self, message: str, fields: tuple[str, ...], estimator: str | None) -> None:
        super().__init__(message)
        self.fields = fields
        self.estimator = estimator


class OutputError(QuadesoError, OSError):
    """An output folder or file cannot be used or written; the message names the path."""


class EvaluationBudgetError(QuadesoError, RuntimeError):
    """solve_ivp used its budget of right-hand-side evaluations before the end of the run.

    The message says how far it got, the budget and the alternatives (the compiled engine,
    a larger ``max_evaluations``); :attr:`partial` is the result up to there (its status is
    ``interrupted``, its message the budget's), :attr:`evaluations` the count made.
    """

    def __init__(self, message: str, partial: object, evaluations: int) -> None:
        super().__init__(message)
        self.partial = partial
        self.evaluations = evaluations


class Interrupted(KeyboardInterrupt):
    """Ctrl-C stopped a simulation, a batch or a table of runs.

    A KeyboardInterrupt, so that an uncaught one ends a script as Ctrl-C always does; the
    work that finished before is in :attr:`partial` (a result whose status is
    ``interrupted``, a batch result with the scenarios that ran, ...).
    """

    def __init__(self, message: str, partial: object) -> None:
        super().__init__(message)
        self.partial = partial
