"""Flight logs on disk: a :class:`FlightLog` saved as ``.npz``, and reading any log quadeso reads.

:func:`save_flight` writes every field of a :class:`FlightLog` into one numpy ``.npz`` file
(arrays as arrays, the rest as text), and :func:`load_flight` reads it back, or reads a PX4
ULog (``.ulg``) through :func:`quadeso.logs.ulog.read_ulog`.  The ``.npz`` file holds no
pickled objects and is read without them.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from quadeso.logs.flight import FlightLog, LogError

FORMAT = "quadeso-flight-log-1"
"""The ``format`` entry of a saved flight log."""

_ARRAYS = ("t", "position", "velocity", "attitude", "rates", "thrust", "valid")
"""Arrays every saved flight holds; ``setpoint`` is saved when the flight has one."""

__all__ = ["FORMAT", "load_flight", "save_flight"]


def save_flight(log: FlightLog, path: str | Path) -> Path:
    """Write ``log`` to ``path`` (``.npz``; the file appears complete or not at all)."""
    from quadeso.output import atomic_write, ensure_folder

    if not isinstance(log, FlightLog):
        raise LogError(f"save_flight needs a quadeso.logs.FlightLog, got {type(log).__name__}")
    path = Path(path)
    if path.suffix.lower() != ".npz":
        raise LogError(f"{path}: a flight log is saved as .npz")
    meta = {"format": FORMAT, "rate": float(log.rate), "thrust_unit": log.thrust_unit,
            "gaps": [[float(a), float(b)] for a, b in log.gaps],
            "phases": [[float(t), str(name)] for t, name in log.phases],
            "topics": {str(k): str(v) for k, v in log.topics.items()},
            "missing": [str(m) for m in log.missing], "source": str(log.source)}
    arrays = {name: np.asarray(getattr(log, name)) for name in _ARRAYS}
    if log.setpoint is not None:
        arrays["setpoint"] = log.setpoint
    ensure_folder(path.parent)

    def write(tmp: Path) -> None:
        with tmp.open("wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)

    return atomic_write(path, write)


def load_flight(path: str | Path, rate: float | None = None) -> FlightLog:
    """The flight log of ``path``: a ``.npz`` of :func:`save_flight` or a PX4 ``.ulg``.

    ``rate`` [Hz] is the grid a ULog is resampled to (see :func:`quadeso.logs.ulog.read_ulog`;
    refused for a ``.npz``, which has its grid).

    Raises
    ------
    LogError
        For a file that does not exist, cannot be read, is not a saved flight log, or has
        another suffix.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".ulg":
        from quadeso.logs.ulog import read_ulog

        return read_ulog(path, rate=rate)
    if suffix != ".npz":
        raise LogError(f"{path}: not a flight log quadeso reads: a PX4 log (.ulg) or a flight "
                       f"saved by quadeso.logs.store.save_flight (.npz)")
    if rate is not None:
        raise LogError(f"{path}: a saved flight has its own grid; a rate is for a .ulg")
    if not path.is_file():
        raise LogError(f"{path}: no such flight log")
    try:
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise LogError(f"{path}: not a flight log saved by quadeso (no 'meta' entry)")
            meta = json.loads(str(data["meta"]))
            missing = [name for name in _ARRAYS if name not in data.files]
            if meta.get("format") != FORMAT or missing:
                raise LogError(f"{path}: not a flight log of the format {FORMAT!r}"
                               + (f" (missing {', '.join(missing)})" if missing else ""))
            arrays = {name: np.array(data[name]) for name in _ARRAYS}
            if "setpoint" in data.files:
                arrays["setpoint"] = np.array(data["setpoint"])
    except LogError:
        raise
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as err:
        raise LogError(f"{path}: cannot read the flight log: {err}") from None
    try:
        return FlightLog(
            rate=float(meta["rate"]), thrust_unit=str(meta["thrust_unit"]),
            gaps=tuple((float(a), float(b)) for a, b in meta.get("gaps", ())),
            phases=tuple((float(t), str(name)) for t, name in meta.get("phases", ())),
            topics=dict(meta.get("topics", {})), missing=tuple(meta.get("missing", ())),
            source=str(meta.get("source", "")) or str(path), **arrays)
    except (KeyError, TypeError, ValueError) as err:
        raise LogError(f"{path}: a broken flight log: {err}") from None
