"""What a block may know of the run it sits in: the context its ``check`` and ``pack`` receive.

A block never sees the scenario.  The scenario derives one :class:`Context` when it is built
and hands it to every block's ``check`` (and to the controller's ``initial_state`` and
``for_context``), so a block's rules are a pure function of its own record and the context.
Equal contexts and equal records give equal answers, which is what lets a batch of thousands
of scenarios check each one by the single-scenario path and still reuse the checks that do
not change (see :func:`checked`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from quadeso.params import QuadrotorParams


@dataclass(frozen=True, slots=True)
class Context:
    """The run as the blocks see it.

    Attributes
    ----------
    dt : float
        RK4 step of the plant [s].
    sample_period : float or None
        Control period [s] in sampled execution; None in continuous execution.
    plant : QuadrotorParams
        True physical parameters of the plant (without a payload).
    plant_model : str
        The plant block's registered name (``"paper"``, ``"rigid-body"``).
    initial_position : (float, float, float)
        Position at t = 0 [m].
    initial_yaw : float
        Heading at t = 0 [rad].
    initial_thrust : float or None
        Initial thrust the scenario gives [N]; None: the plant's hover thrust.
    measurement_every : (int, int)
        Control samples per new measurement of position and of attitude ((1, 1) unless the
        sensors are slower than the control rate).
    estimator_axes : (bool, bool, bool, bool)
        Which of x, y, z, psi have an estimator.
    ideal : bool
        The paper's plant under ideal actuation and sensing, in still air, without payload.
    exact_state : bool
        The controller's measurement is the exact plant state (no noise, bias or delay from
        the sensing block).
    still_air : bool
        No wind drag acts on the plant (the disturbance force is known to the oracle).
    ideal_actuation : bool
        The commanded thrust and torques are applied as they are (no rotor model).
    controller_label : str
        The controller's name (for the estimator's messages).
    controller_provides_chain : bool
        Whether the controller writes the full state of its linearized system.
    controller_reads_estimates : bool
        Whether the controller feeds back the estimator's estimates of the outputs.
    reference_order : int
        Highest derivative of the reference the controller reads (0: the value only).
    """

    dt: float
    sample_period: float | None
    plant: QuadrotorParams
    plant_model: str
    initial_position: tuple[float, float, float]
    initial_yaw: float
    initial_thrust: float | None
    measurement_every: tuple[int, int]
    estimator_axes: tuple[bool, ...]
    ideal: bool
    exact_state: bool
    still_air: bool
    ideal_actuation: bool
    controller_label: str
    controller_provides_chain: bool
    controller_reads_estimates: bool
    reference_order: int

    @property
    def sampled(self) -> bool:
        """Whether controller and estimator run at their own rate."""
        return self.sample_period is not None

    @property
    def thrust(self) -> float:
        """zeta(0) [N]: the initial thrust given, else the plant's hover thrust."""
        return self.plant.hover_thrust if self.initial_thrust is None else self.initial_thrust


CHECK_CACHE = 4096
"""Distinct (block record, context) pairs whose check outcome is remembered."""


@functools.lru_cache(maxsize=CHECK_CACHE)
def _checked(record: Any, context: Context) -> str | None:
    from quadeso.errors import ConfigError

    try:
        record.check(context)
    except ConfigError as err:
        return str(err)
    return None


def checked(record: Any, context: Context) -> None:
    """``record.check(context)``, remembered for equal records and contexts.

    A block's check is a pure function of its record and the context, so a batch whose
    scenarios share them checks once.  Raises the block's ConfigError (the same message).
    """
    from quadeso.errors import ConfigError

    try:
        message = _checked(record, context)
    except TypeError:  # an unhashable record (a user's block): check it every time
        record.check(context)
        return
    if message is not None:
        raise ConfigError(message)
