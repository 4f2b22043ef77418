"""Writing results to files (CSV time series, JSON); never called inside a simulation."""

from __future__ import annotations

import json
import math
from enum import Enum
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from quadeso.output import atomic_write, atomic_write_text, ensure_folder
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
    """Write every stored signal of ``result`` as CSV with a header row.

    The file starts with comment lines (``#``) that hold the quadeso version and the
    scenario file of the run (see :func:`quadeso.scenario_file.scenario_comment`; read it
    back with :func:`quadeso.scenario_file.embedded_scenario`); then come the header row and
    the data.  Readers skip the comment with e.g. ``numpy.loadtxt(path, delimiter=",",
    skiprows=...)`` or ``pandas.read_csv(path, comment="#")``.

    The file appears complete or not at all (see :func:`quadeso.output.atomic_write`); a
    result without recorded rows gives the comment and the header alone.  A missing folder is
    created.
    """
    from quadeso.scenario_file import scenario_comment

    names, table = timeseries_columns(result)
    header = scenario_comment(result.scenario) + ",".join(names)
    path = Path(path)
    ensure_folder(path.parent)
    return atomic_write(path, lambda tmp: np.savetxt(
        tmp, table, delimiter=",", header=header, comments="", fmt="%.10g"))


def csv_table_lines(text: str) -> list[str]:
    """The header row and data rows of a CSV written by :func:`write_timeseries_csv`."""
    return [line for line in text.splitlines() if not line.startswith("#")]


def result_json(result: SimulationResult, wall_time_s: float | None = None) -> dict:
    """The JSON record of one run: version, scenario, status, message, t_stop and metrics.

    Its ``scenario`` loads back with :func:`quadeso.scenario_file.scenario_from_dict`.
    """
    from quadeso.scenario_file import provenance

    out = {**provenance(result.scenario), "label": result.label, "engine": result.engine,
           "status": result.status.value, "message": result.message,
           "t_stop": result.t_stop, "metrics": result.metrics.as_dict()}
    if wall_time_s is not None:
        out["wall_time_s"] = wall_time_s
    return out


def json_safe(obj: Any) -> Any:
    """``obj`` as plain JSON data, with every non-finite float replaced by None.

    Handles dicts (keys become str, int, float, bool or None), lists, tuples, sets, numpy
    scalars and arrays, enums (by value) and paths (as text), recursively.  NaN and +-inf,
    also inside numpy arrays, become None, so ``json.dumps(json_safe(obj), allow_nan=False)``
    gives strict JSON.  Other objects are returned unchanged.
    """
    if isinstance(obj, bool) or obj is None:
        return obj
    if isinstance(obj, Enum):
        return json_safe(obj.value)
    if isinstance(obj, str):
        return str(obj)
    if isinstance(obj, float):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, dict):
        return {_json_key(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [json_safe(v) for v in obj]
    if isinstance(obj, PurePath):
        return str(obj)
    return obj


def _json_key(key: Any) -> str | int | float | bool | None:
    """A dict key json.dumps accepts, keeping its meaning."""
    key = json_safe(key)
    if key is None or isinstance(key, str | int | float | bool):
        return key
    return str(key)


def write_json(data: Any, path: Path) -> Path:
    """Write ``data`` as indented, strict JSON (non-finite floats become ``null``).

    The file appears complete or not at all (see :func:`quadeso.output.atomic_write`).  A
    missing folder is created.
    """
    text = json.dumps(json_safe(data), indent=2, sort_keys=False, allow_nan=False) + "\n"
    path = Path(path)
    ensure_folder(path.parent)
    return atomic_write_text(path, text)
