"""What every estimation block's settings record provides to the scenario and the composition."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from quadeso.tunable import Tunable, TunableRecord

if TYPE_CHECKING:
    from quadeso.blocks.context import Context


class EstimatorSettings(TunableRecord):
    """Base of the frozen settings records of estimation blocks.

    A subclass is a frozen dataclass that names its block module in ``MODULE`` (whose compiled
    functions follow the estimation interface of :mod:`quadeso.blocks`, and which has ``pack``,
    ``initial_state``, ``set_axis`` and ``bandwidths`` in Python) and has the fields
    ``omega_q`` (bandwidth of x, y, z [rad/s]) and ``omega_psi`` (of yaw, or None), so that
    sweeps and comparisons can set them for any estimator.
    """

    __slots__ = ()

    MODULE: ClassVar[str]
    """Import path of the block module with the compiled functions."""

    LABEL: ClassVar[str]
    """Short name of the estimator in tables and figures (``ESO``, ``LDO``)."""

    TUNABLE: ClassVar[tuple[Tunable, ...]] = (
        Tunable("omega_q", 5.0, 250.0, "rad/s", description="observer bandwidth of x, y, z"),)
    """Design parameters a tuner may set (see :mod:`quadeso.tunable`): the translational
    bandwidth, which every estimator has."""

    def axis(self, j: int) -> tuple[int, float]:
        """(number of states, bandwidth [rad/s]) of axis j (0..3); (0, 0.0) without one."""
        raise NotImplementedError

    @property
    def estimates_outputs(self) -> bool:
        """Whether it estimates the outputs' derivatives (w_hat), not only the disturbance."""
        return False

    @property
    def starts_at_true_state(self) -> bool:
        """Whether its initial state is computed from the true state at t = 0 when packed."""
        return False

    @property
    def needs_chain(self) -> bool:
        """Whether it reads the controller's chain state (the linearized system's full state)."""
        return False

    def check(self, context: Context) -> None:
        """Raise ConfigError if the estimator cannot run in ``context`` (e.g. its step).

        A pure function of the record and the context, like a controller's check.
        """
