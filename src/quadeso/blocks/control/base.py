"""What every control block's parameter record provides to the composition."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso.errors import ConfigError
from quadeso.params import QuadrotorParams
from quadeso.tunable import TunableRecord

if TYPE_CHECKING:
    from quadeso.blocks.context import Context
    from quadeso.blocks.estimation_base import EstimatorSettings

class ControllerParams(TunableRecord):
    """Base of the frozen parameter records of control blocks.

    A subclass is a frozen dataclass that names its block module in ``MODULE`` (whose compiled
    functions follow the interface of :mod:`quadeso.blocks`) and implements the methods below.
    """

    __slots__ = ()

    MODULE: ClassVar[str]
    """Import path of the block module with the compiled functions."""

    LABEL: ClassVar[str]
    """Name in tables and figures (a record whose name depends on its options overrides
    :attr:`label` instead)."""

    @property
    def label(self) -> str:
        """Name in tables and figures."""
        return self.LABEL


    def check_model(self, who: str) -> None:
        """Refuse a ``model`` field that is neither None nor a QuadrotorParams (ConfigError)."""
        model = getattr(self, "model", None)
        if model is not None and not isinstance(model, QuadrotorParams):
            raise ConfigError(f"{who} model must be a QuadrotorParams or None, got {model!r}")

    @property
    def needs_estimator(self) -> bool:
        """Whether the controller reads the estimator's output."""
        return False

    @property
    def has_linearized_input(self) -> bool:
        """Whether its per-axis command v is a linearized input (so d = y^(r) - v is defined)."""
        return False

    @property
    def reference_order(self) -> int:
        """Highest derivative of the reference the controller reads (0..4)."""
        return 4

    @property
    def reads_estimates(self) -> bool:
        """Whether it reads the estimator's estimates of the outputs' derivatives (w_hat)."""
        return False

    @property
    def provides_chain(self) -> bool:
        """Whether its module's ``chain`` writes the full state of its linearized system."""
        return False

    def label_for(self, estimator: EstimatorSettings | None) -> str:
        """Name in tables and figures when run with ``estimator`` (by default :attr:`label`)."""
        return self.label

    @property
    def needs_disturbance_rate(self) -> bool:
        """Whether it reads the rate of the external force (an oracle signal)."""
        return False

    def pack(self, plant: QuadrotorParams, estimator_axes: tuple[bool, ...]) -> np.ndarray:
        """The 0-d parameter record of the block module."""
        raise NotImplementedError

    def for_context(self, context: Context) -> ControllerParams:
        """The record to pack in ``context``: itself, or with its options resolved.

        An option may follow the run (SE(3)'s torque map follows the plant model).
        """
        return self

    def initial_state(self, context: Context) -> np.ndarray:
        """The controller's own state at t = 0."""
        raise NotImplementedError

    def check(self, context: Context) -> None:
        """Raise ConfigError if the controller cannot run in ``context`` (e.g. its step).

        A pure function of the record and the context: its outcome is remembered for equal
        pairs (:func:`quadeso.blocks.context.checked`).
        """

