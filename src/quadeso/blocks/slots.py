"""Blocks that come in lists: disturbance sources the loop sums, and sensor errors it applies.

A scenario's ``sources`` are extra disturbance sources added to its disturbance block's force
and torque (a torque step, a payload's swing, ...), and its ``sensor_errors`` change the
measurement after the sensing block, ideal or noisy (a constant bias, ...).  The loop has
:data:`MAX_SOURCES` and :data:`MAX_SENSOR_ERRORS` slots; a slot left empty holds a null block
that compiles to nothing.

A source or error is one module, holding its frozen record (a subclass of
:class:`DisturbanceSource` or :class:`SensorError` that names the module in ``MODULE``) and
its compiled functions, and one line in :mod:`quadeso.blocks.registry`.

=============  =============================================================================
slot           interface of the module
=============  =============================================================================
source         ``PARAMS_DTYPE``, ``WORK_DTYPE``, ``pack(record, context)``,
               ``init_work(p, w)``, ``add(t, x, p, w, force, torque, force_dot)``: add the
               force [N, earth frame], torque [N m, body axes] and force rate [N/s] at time
               ``t`` and plant state ``x``
sensor error   ``PARAMS_DTYPE``, ``WORK_DTYPE``, ``pack(record, context)``,
               ``init_work(p, w)``, ``apply(t, p, w, xm, att_m)``: change the measured plant
               state ``xm`` and its attitude's sines and cosines ``att_m`` in place
=============  =============================================================================
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso._jit import jit_inline

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

MAX_SOURCES = 2
"""Disturbance sources a scenario may add to its disturbance block."""

MAX_SENSOR_ERRORS = 2
"""Sensor errors a scenario may apply to its measurement."""

NO_SOURCE = "quadeso.blocks.source_none"
"""The block of an empty source slot."""

NO_SENSOR_ERROR = "quadeso.blocks.sensor_error_none"
"""The block of an empty sensor-error slot."""


EMPTY_DTYPE = np.dtype([("unused", "f8")])
"""Record of a block with nothing to store (numpy records need one field)."""


def pack_nothing(record: object = None, context: object = None) -> np.ndarray:
    """The 0-d record of EMPTY_DTYPE: a block with no parameters."""
    return np.zeros((), dtype=EMPTY_DTYPE)


@jit_inline
def no_work(p, w) -> None:
    """``init_work`` of a block with nothing to prepare."""


class _Slotted:
    __slots__ = ()

    MODULE: ClassVar[str]
    """Import path of the block module with the compiled functions."""

    def check(self, context: Context) -> None:
        """Raise ConfigError if the block cannot run in ``context`` (pure, like every check)."""


class DisturbanceSource(_Slotted):
    """Base of the frozen records of disturbance sources (see the module)."""

    __slots__ = ()


class SensorError(_Slotted):
    """Base of the frozen records of sensor errors (see the module)."""

    __slots__ = ()
