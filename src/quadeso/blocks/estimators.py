"""Estimation blocks and their registry.

Each estimator is one module with a settings record (a subclass of
:class:`quadeso.blocks.estimation_base.EstimatorSettings`) and the compiled functions of the
estimation interface; it becomes available to scenario files by one line of
:data:`ESTIMATORS`, under its module's ``NAME``.
"""

from __future__ import annotations

from quadeso.blocks import estimation, estimation_ldo
from quadeso.blocks.estimation_base import EstimatorSettings

ESTIMATORS: dict[str, type[EstimatorSettings]] = {
    estimation.NAME: estimation.EsoSettings,        # the paper's linear ESO (the default)
    estimation_ldo.NAME: estimation_ldo.LdoSettings,  # the LDO on the full linearized state
}
"""Every estimator a scenario file can name by ``kind``; the first is the default."""

__all__ = ["ESTIMATORS"]
