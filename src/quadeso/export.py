"""Writing results to files (CSV time series, JSON); never called inside a simulation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from quadeso.result import SimulationResult
from quadeso.states import AXES


def timeseries_columns(result: SimulationResult) -> tuple[list[str], np.ndarray]:
    """Column names (with units) and the (n, columns) table of a result's time series.

    Every recorded signal by its ``block.signal`` name, then the tracking error and, for
    controllers with a linearized input, the true lumped disturbance.
    """
    sig = result.signals
    names = ["t [s]"] + [f"{n} [{u}]" if u else n for n, u in zip(sig.names, sig.units,
                                                                   strict=True)]
    cols = [result.t[:, None], sig.data]
    names += [f"error.{a}" for a in AXES]
    cols.append(result.error)
    if result.scenario.controller.has_linearized_input:
        names += [f"analysis.d_true_{a}" for a in AXES]
        cols.append(result.d_true)
    return names, np.hstack(cols)


def write_timeseries_csv(result: SimulationResult, path: Path) -> Path:
    """Write every stored signal of ``result`` as CSV with a header row."""
    names, table = timeseries_columns(result)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    return path


def write_json(data: dict, path: Path) -> Path:
    """Write ``data`` as indented JSON."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    return path
