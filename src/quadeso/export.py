"""Writing results to files (CSV time series, JSON); never called inside a simulation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from quadeso.result import SimulationResult
from quadeso.states import AXES, DISTURBANCE_CHANNELS, INPUT_NAMES, STATE_UNITS, S


def timeseries_columns(result: SimulationResult) -> tuple[list[str], np.ndarray]:
    """Column names (with units) and the (n, columns) table of a result's time series."""
    names = ["t [s]"]
    cols = [result.t[:, None]]
    names += [f"{s.name.lower()} [{STATE_UNITS[s]}]" for s in S]
    cols.append(result.states)
    names += [f"ref_{a}" for a in AXES]
    cols.append(result.reference)
    names += [f"err_{a}" for a in AXES]
    cols.append(result.error)
    names += [f"v_{a}" for a in AXES]
    cols.append(result.v)
    names += list(INPUT_NAMES)
    cols.append(result.u_bar)
    names += [f"dhat_{a}" for a in AXES] + [f"dtrue_{a}" for a in AXES]
    cols += [result.d_hat, result.d_true]
    names += list(DISTURBANCE_CHANNELS)
    cols.append(result.disturbance)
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
