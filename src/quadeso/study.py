"""Studies: sweeps and Monte Carlo over scenario files, in chunks, to a Parquet dataset.

A study file (TOML) names a base scenario and what varies::

    [study]
    base = "../scenarios/hover_sf-eso.toml"   # a scenario file, relative to this file,
                                              # or an inline [base] table
    chunk = 256                               # scenarios per chunk (default 1024)
    seeds = 4                                 # seed = 0, 1, 2, 3 (or a list of seeds)

    [grid]                                    # one axis per key
    "estimator.omega_q" = [20.0, 40.0, 70.0]

    [[zip]]                                   # keys that vary together: one axis
    "plant.mass" = [0.5, 0.6, 0.7]
    "plant.izz" = [0.0093, 0.0103, 0.0113]

    [random]                                  # one axis of `draws` random draws
    draws = 100
    seed = 1
    [random.vary]
    "plant.ixx" = { distribution = "uniform", low = 0.005, high = 0.0065 }
    "estimator.omega_psi" = { distribution = "log-uniform", low = 5.0, high = 50.0 }
    "sensors.position_noise" = { distribution = "normal", mean = 1e-3, std = 2e-4 }

Keys are the dotted keys of the scenario file (``estimator.omega_q``,
``wind.turbulence.wind_speed_20ft``, ``controller`` with whole tables as values, ...); a value
is written as in a scenario file.  The study's scenarios are every combination of the axes
(the cartesian product, the first axis outermost, the seeds innermost); scenario i is the same
for any chunk size.

Running: the scenarios of a chunk run as one :class:`quadeso.batch.Batch` on all cores, each
built and checked by the single-scenario path (scenarios whose blocks differ run on their own
composition's loop).  Each finished chunk is written at
once, atomically, as one Parquet file of the dataset folder: Ctrl-C or a crash keeps the
chunks written, and :func:`run_study` with ``resume=True`` runs only the missing ones, giving
the same dataset as an uninterrupted run.

The dataset has one row per scenario: ``index``, the varied values (one column per key),
``label``, ``status``, ``message``, ``t_stop``, ``t_fail`` (when a failed run stopped, null
for the others) and every metric per axis (``iae_x``, ..., ``rms_psi``).  The Parquet metadata
(key ``quadeso``) holds the quadeso version, the base scenario (as a scenario file) and the
study; ``_study.json`` in the folder holds the same for the whole dataset.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.errors import ConfigError, Interrupted, OutputError
from quadeso.scenario import Scenario
from quadeso.scenario_file import (
    NONE,
    Source,
    dump_scenario,
    key_lines,
    load_scenario,
    parse_toml,
    read_text,
    scenario_from_dict,
    scenario_to_dict,
)
from quadeso.states import AXES
from quadeso.validation import MAX_INT, show

DEFAULT_CHUNK = 1024
"""Scenarios per chunk when the study file gives none."""

MAX_SCENARIOS = 10**9
"""Most scenarios one study may hold."""

METRICS = ("iae", "ise", "itae", "effort", "max_abs", "rms")
"""Metrics of every row, one column per axis (``iae_x``, ...)."""

MANIFEST = "_study.json"
"""Name of the file describing the dataset inside its folder."""

PART = "part-{:06d}.parquet"
"""Name of the Parquet file of chunk k."""

METADATA_KEY = b"quadeso"
"""Key of the Parquet schema metadata holding version, base scenario and study."""

DISTRIBUTIONS = {
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "log-uniform": ("low", "high"),
}
"""Distributions of random draws and their parameters."""

_STUDY_KEYS = ("base", "chunk", "seeds")
_RANDOM_KEYS = ("draws", "seed", "vary")
_TOP_KEYS = ("study", "base", "grid", "zip", "random")


@dataclass(frozen=True)
class Axis:
    """One axis of a study: keys that take their values together.

    Attributes
    ----------
    kind : str
        ``grid``, ``zip``, ``random`` or ``seeds``.
    keys : tuple of str
        Dotted scenario keys.
    values : tuple of tuple
        ``values[j]`` are the values of ``keys[j]``, one per point of the axis.
    """

    kind: str
    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    definition: Any = None
    """What the study file wrote, when it is shorter than the values (random draws: the
    number of draws, the seed and the distributions)."""

    def __len__(self) -> int:
        return len(self.values[0])


@dataclass(frozen=True)
class Study:
    """A base scenario and the axes its varied keys take values along.

    Attributes
    ----------
    base : Scenario
    axes : tuple of Axis
    chunk : int
        Scenarios per chunk (the rows of one Parquet file).
    name : str
        Where the study came from, for messages.
    lines : mapping
        Line of each key of the study file (for messages).
    """

    base: Scenario
    axes: tuple[Axis, ...]
    chunk: int = DEFAULT_CHUNK
    name: str = "<study>"
    lines: Mapping[str, int] = dataclasses.field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.base, Scenario):
            raise ConfigError(f"a study's base must be a quadeso Scenario, got "
                              f"{type(self.base).__name__}")
        if isinstance(self.chunk, bool) or not isinstance(self.chunk, int) or self.chunk < 1:
            raise ConfigError(f"{self.name}: chunk must be a whole number >= 1, got "
                              f"{show(self.chunk)}")
        keys = [k for axis in self.axes for k in axis.keys]
        for i, k in enumerate(keys):
            for other in keys[:i]:
                if k == other:
                    raise ConfigError(f"{self.name}: key {k!r} varies on two axes; give each "
                                      f"key one axis")
                if k.startswith(other + ".") or other.startswith(k + "."):
                    inner, outer = (k, other) if len(k) > len(other) else (other, k)
                    raise ConfigError(f"{self.name}: key {inner!r} lies inside {outer!r}, "
                                      f"which varies too; give each key one axis")
        for axis in self.axes:
            for k in axis.keys:
                _check_path(self.base, k, self._source(axis, k))
        if len(self) > MAX_SCENARIOS:
            raise ConfigError(f"{self.name}: the study has {len(self):.3g} scenarios, more than "
                              f"{MAX_SCENARIOS:.0e}")

    def _source(self, axis: Axis, key: str) -> Source:
        return Source(self.name, self.lines, prefix=_axis_prefix(axis, key, self.lines))

    @property
    def keys(self) -> tuple[str, ...]:
        """Every varied key, axis by axis."""
        return tuple(k for axis in self.axes for k in axis.keys)

    @property
    def shape(self) -> tuple[int, ...]:
        """Length of each axis."""
        return tuple(len(a) for a in self.axes)

    def __len__(self) -> int:
        return math.prod(self.shape)

    @property
    def n_chunks(self) -> int:
        """Number of chunks."""
        return -(-len(self) // self.chunk)

    def chunk_range(self, k: int) -> tuple[int, int]:
        """Scenario indices start..stop-1 of chunk ``k``."""
        return k * self.chunk, min(len(self), (k + 1) * self.chunk)

    def point(self, i: int) -> dict[str, Any]:
        """Varied values of scenario ``i`` (TOML values, by key)."""
        index = []
        for n in reversed(self.shape):  # the last axis varies fastest
            i, p = divmod(i, n)
            index.append(p)
        return {k: axis.values[j][p] for axis, p in zip(self.axes, reversed(index), strict=True)
                for j, k in enumerate(axis.keys)}

    def scenario(self, i: int) -> Scenario:
        """Scenario ``i``, built and checked as a scenario file with the varied values.

        An error names the study file, the line of the varied key it is about and the
        scenario's index and varied values.
        """
        point = self.point(i)
        try:
            return _apply(self.base, point, self._varied_source())
        except ConfigError as err:
            values = ", ".join(f"{k} = {show(v)}" for k, v in point.items())
            raise ConfigError(f"{err} (scenario {i} of the study: {values})") from None

    def batch_error(self, err: ConfigError, indices: Sequence[int]) -> ConfigError:
        """A batch's error about its scenario j as the study's error about scenario i.

        The batch names its scenario ``j`` (an index into ``indices``) and the field; the
        message names the study file, the line of that key and the study's index.
        """
        message = str(err)
        head, _, rest = message.partition(": ")
        words = head.split()
        if len(words) != 2 or words[0] != "scenario" or not words[1].isdigit():
            return err
        i = indices[int(words[1])]
        key = rest.split()[0].rstrip(":") if rest else ""
        if key in self.keys and rest.startswith(key + ": "):
            rest = rest[len(key) + 2:]
        if key in self.keys:
            return self._varied_source().error(key, f"scenario {i} of the study: {rest}")
        return ConfigError(f"{self.name}: scenario {i} of the study: {rest}")

    def _varied_source(self) -> Source:
        """Messages about scenario keys, with the lines of the study file that vary them."""
        lines = {}
        for axis in self.axes:
            for k in axis.keys:
                line = self._source(axis, k).line(k)
                if line is not None:
                    lines[k] = line
        return Source(self.name, lines)

    def spec(self) -> dict[str, Any]:
        """The study as plain data (what the dataset records; equal for equal studies)."""
        return {"base": scenario_to_dict(self.base),
                "axes": [{"kind": a.kind, "keys": list(a.keys),
                          **({"values": [list(v) for v in a.values]} if a.definition is None
                             else {"definition": a.definition})} for a in self.axes],
                "n_scenarios": len(self)}


def _axis_prefix(axis: Axis, key: str, lines: Mapping[str, int]) -> str:
    """Dotted key of ``key`` in the study file, for messages."""
    for prefix in ("grid", "random.vary", "study"):
        if f"{prefix}.{key}" in lines:
            return prefix
    for name in lines:
        if re.fullmatch(rf"zip\[\d+\]\.{re.escape(key)}", name):
            return name[:-len(key) - 1]
    return {"grid": "grid", "random": "random.vary", "seeds": "study"}.get(axis.kind, axis.kind)


def _check_path(base: Scenario, key: str, src: Source) -> None:
    """Refuse a key that is no field path of the base scenario's records."""
    obj: Any = base
    parts = key.split(".")
    for depth, name in enumerate(parts):
        names = [f.name for f in dataclasses.fields(obj)] if dataclasses.is_dataclass(obj) \
            else []
        if name not in names:
            where = ".".join(parts[:depth]) or "the scenario"
            raise src.error(key, f"no such key: {where} ({type(obj).__name__}) has "
                                 f"{', '.join(names) or 'no keys'}")
        obj = getattr(obj, name)
        if obj is None and depth < len(parts) - 1:
            raise src.error(key, f"{'.'.join(parts[:depth + 1])} is {NONE!r} in the base "
                                 f"scenario, so {key} cannot vary; vary "
                                 f"{'.'.join(parts[:depth + 1])} as a whole table")


def _apply(base: Scenario | dict, point: Mapping[str, Any], src: Source) -> Scenario:
    """``base`` with the values of ``point`` at their keys, checked as a scenario file."""
    data = scenario_to_dict(base) if isinstance(base, Scenario) else json.loads(json.dumps(base))
    for key, value in point.items():
        node = data
        parts = key.split(".")
        for name in parts[:-1]:
            node = node[name]
        node[parts[-1]] = value
    return scenario_from_dict(data, src)


# ---------------------------------------------------------------------------------------------
# Reading a study file


def load_study(path: str | Path) -> Study:
    """The :class:`Study` of the study file ``path``.

    Raises
    ------
    ConfigError
        Naming the file, the line and the key of the first problem.
    """
    path = Path(path)
    text = read_text(path, "study file")
    return study_from_text(text, str(path), path.parent)


def study_from_text(text: str, name: str = "<study>", folder: Path | None = None) -> Study:
    """The :class:`Study` of the TOML ``text``; a base path is relative to ``folder``."""
    data = parse_toml(text, name)
    lines = key_lines(text)
    src = Source(name, lines)
    for k in data:
        if k not in _TOP_KEYS:
            raise src.error(k, f"unknown key; a study file has {', '.join(_TOP_KEYS)}")
    head = data.get("study", {})
    if not isinstance(head, dict):
        raise src.error("study", f"must be a table ({', '.join(_STUDY_KEYS)})")
    for k in head:
        if k not in _STUDY_KEYS:
            raise src.error(f"study.{k}", f"unknown key; [study] has {', '.join(_STUDY_KEYS)}")
    base = _base(data, head, src, folder or Path("."))
    chunk = head.get("chunk", DEFAULT_CHUNK)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or not 1 <= chunk <= MAX_INT:
        raise src.error("study.chunk", f"must be a whole number >= 1, got {show(chunk)}")
    axes: list[Axis] = []
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise src.error("grid", "must be a table of keys and their lists of values")
    for key, values in _leaves(grid, src, "grid", _is_values):
        axes.append(Axis("grid", (key,), (_values(values, f"grid.{key}", src),)))
    zips = data.get("zip", [])
    if not isinstance(zips, list) or not all(isinstance(z, dict) for z in zips):
        raise src.error("zip", "must be an array of tables ([[zip]]), each of keys and their "
                               "lists of values")
    for j, table in enumerate(zips):
        pairs = list(_leaves(table, src, f"zip[{j}]", _is_values))
        if not pairs:
            raise src.error(f"zip[{j}]", "names no key")
        values = tuple(_values(v, f"zip[{j}].{k}", src) for k, v in pairs)
        if len({len(v) for v in values}) != 1:
            sizes = ", ".join(f"{k}: {len(v)}" for (k, _), v in zip(pairs, values, strict=True))
            raise src.error(f"zip[{j}]", f"keys varied together need as many values each; "
                                         f"got {sizes}")
        axes.append(Axis("zip", tuple(k for k, _ in pairs), values))
    if "random" in data:
        axes.append(_random_axis(data["random"], src))
    if "seeds" in head:
        axes.append(Axis("seeds", ("seed",), (_seeds(head["seeds"], src),)))
    if not axes:
        raise src.error("", "varies nothing: give [grid], [[zip]], [random] or study.seeds")
    return Study(base, tuple(axes), chunk, name, lines)


def _base(data: dict, head: dict, src: Source, folder: Path) -> Scenario:
    if ("base" in head) == ("base" in data):
        raise src.error("study.base" if "base" in head else "study",
                        "give the base scenario once: study.base = \"FILE.toml\" or a [base] "
                        "table")
    if "base" in data:
        return scenario_from_dict(data["base"], Source(src.name, src.lines, prefix="base")) \
            if isinstance(data["base"], dict) else _refuse_base(data["base"], src)
    path = head["base"]
    if not isinstance(path, str):
        raise src.error("study.base", f"must be the path of a scenario file, got {show(path)}")
    target = Path(path) if Path(path).is_absolute() else folder / path
    try:
        return load_scenario(target)
    except ConfigError as err:
        if str(err).startswith(f"{target}: no such"):
            raise src.error("study.base", f"no such scenario file {target}") from None
        raise


def _refuse_base(value: Any, src: Source) -> Scenario:
    raise src.error("base", f"must be a table (the scenario), got {show(value)}")


def _is_values(value: Any) -> bool:
    return isinstance(value, list)


def _is_draw(value: Any) -> bool:
    return isinstance(value, dict) and "distribution" in value


def _leaves(table: dict, src: Source, where: str,
            is_leaf: Callable[[Any], bool]) -> Iterator[tuple[str, Any]]:
    """(dotted key, value) of the leaves of ``table`` (nested tables are dotted keys)."""
    for k, v in table.items():
        if is_leaf(v):
            yield k, v
        elif isinstance(v, dict):
            for kk, vv in _leaves(v, src, f"{where}.{k}", is_leaf):
                yield f"{k}.{kk}", vv
        else:
            what = "a list of values" if is_leaf is _is_values else \
                "a table with distribution = one of " + str(list(DISTRIBUTIONS))
            raise src.error(f"{where}.{k}", f"must be {what}, got {show(v)}")


def _values(values: list, key: str, src: Source) -> tuple[Any, ...]:
    if not values:
        raise src.error(key, "needs at least one value")
    return tuple(values)


def _seeds(value: Any, src: Source) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise src.error("study.seeds", f"must be >= 1 (the number of seeds), got {value}")
        return tuple(range(value))
    if isinstance(value, list) and value and all(
            isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_INT
            for v in value):
        return tuple(value)
    raise src.error("study.seeds", f"must be a number of seeds or a list of seeds (whole "
                                   f"numbers >= 0), got {show(value)}")


def _random_axis(table: Any, src: Source) -> Axis:
    if not isinstance(table, dict):
        raise src.error("random", f"must be a table ({', '.join(_RANDOM_KEYS)})")
    for k in table:
        if k not in _RANDOM_KEYS:
            raise src.error(f"random.{k}", f"unknown key; [random] has "
                                           f"{', '.join(_RANDOM_KEYS)} (keys to draw go in "
                                           f"[random.vary])")
    draws, seed = table.get("draws"), table.get("seed", 0)
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise src.error("random.draws" if "draws" in table else "random",
                        f"needs draws = a whole number >= 1, got {show(draws)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_INT:
        raise src.error("random.seed", f"must be a whole number >= 0, got {show(seed)}")
    vary = table.get("vary", {})
    if not isinstance(vary, dict):
        raise src.error("random.vary", "must be a table of keys and their distributions")
    pairs = list(_leaves(vary, src, "random.vary", _is_draw))
    if not pairs:
        raise src.error("random.vary" if "vary" in table else "random",
                        "names no key to draw")
    rng = np.random.default_rng(seed)
    values = []
    for key, spec in pairs:
        values.append(tuple(float(v) for v in _draw(rng, spec, draws, f"random.vary.{key}",
                                                      src)))
    return Axis("random", tuple(k for k, _ in pairs), tuple(values),
                {"draws": draws, "seed": seed, "vary": dict(pairs)})


def _draw(rng: np.random.Generator, spec: dict, n: int, key: str, src: Source) -> np.ndarray:
    kind = spec["distribution"]
    if kind not in DISTRIBUTIONS:
        raise src.error(f"{key}.distribution", f"must be one of {list(DISTRIBUTIONS)}, got "
                                               f"{show(kind)}")
    names = DISTRIBUTIONS[kind]
    for k in spec:
        if k != "distribution" and k not in names:
            raise src.error(f"{key}.{k}", f"unknown key; {kind} has {', '.join(names)}")
    params = []
    for k in names:
        v = spec.get(k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise src.error(f"{key}.{k}" if k in spec else key,
                            f"{kind} needs {k} = a finite number, got {show(v)}")
        params.append(float(v))
    a, b = params
    if kind == "normal":
        if b < 0:
            raise src.error(f"{key}.std", f"must be >= 0, got {b:g}")
        return rng.normal(a, b, n)
    if not a < b:
        raise src.error(f"{key}.high", f"must be > low = {a:g}, got {b:g}")
    if kind == "log-uniform":
        if a <= 0:
            raise src.error(f"{key}.low", f"log-uniform needs low > 0, got {a:g}")
        return np.exp(rng.uniform(math.log(a), math.log(b), n))
    return rng.uniform(a, b, n)


# ---------------------------------------------------------------------------------------------
# Running a chunk


def _column_kind(values: Sequence[Any]) -> str:
    """How a column of varied values is stored: bool, int, float, str, list or json."""
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return "float"
    if all(isinstance(v, str) for v in values):
        return "str"
    if all(isinstance(v, list) and all(isinstance(x, int | float) and not isinstance(x, bool)
                                       for x in v) for v in values):
        return "list"
    return "json"


@dataclass
class _Rows:
    """Results of the scenarios of one chunk, filled group by group."""

    n: int

    def __post_init__(self) -> None:
        self.label = [""] * self.n
        self.status = [""] * self.n
        self.message = [""] * self.n
        self.t_stop = np.zeros(self.n)
        self.metrics = {m: np.full((self.n, 4), np.nan) for m in METRICS}


def chunk_batch(study: Study, k: int):
    """The :class:`quadeso.batch.Batch` of chunk ``k``: the base and the chunk's varied values.

    Each of its scenarios is built by the batch through the single-scenario path; an error
    names the study file, the line of the key and the study's index of the scenario.
    """
    from quadeso.batch import Batch

    start, stop = study.chunk_range(k)
    points = [study.point(i) for i in range(start, stop)]
    vary = {key: [p[key] for p in points] for key in points[0]}
    try:
        return Batch(study.base, vary) if vary else Batch.replicate(study.base, stop - start)
    except ConfigError as err:
        raise study.batch_error(err, range(start, stop)) from None


def check_chunk(study: Study, k: int, pack: bool = False) -> None:
    """Build and check every scenario of chunk ``k`` without running it.

    Each scenario is built from the base and its varied values by the records' own
    constructors, with every check of a single run; with ``pack`` it is also packed (the
    checks made while packing, e.g. an ESO's gains that overflow), which running a chunk
    always does before it runs.
    """
    from quadeso.batch import _pack_range

    batch = chunk_batch(study, k)
    start, _ = study.chunk_range(k)
    try:
        if pack:
            _pack_range(batch, 0, len(batch))
        else:
            for j in range(len(batch)):
                batch.scenario(j)
    except ConfigError as err:
        raise study.batch_error(err, range(start, start + len(batch))) from None


def run_chunk(study: Study, k: int, progress: Callable[[int], None] | None = None):
    """The results of chunk ``k`` as a pyarrow Table (one row per scenario).

    ``progress(done)`` is told how many of the chunk's scenarios have finished.
    """
    from quadeso.batch import run_batch
    from quadeso.status import Status

    start, stop = study.chunk_range(k)
    batch = chunk_batch(study, k)
    try:
        res = run_batch(batch, chunk=len(batch), progress=(
            (lambda done, _: progress(done)) if progress is not None else False))
    except ConfigError as err:
        raise study.batch_error(err, range(start, stop)) from None
    rows = _Rows(stop - start)
    for j in range(stop - start):
        status = Status(res.status[j])
        rows.label[j] = res.label[j]
        rows.status[j] = status.value
        rows.message[j] = status.message(float(res.t_stop[j]), float(res.dt[j]))
        rows.t_stop[j] = res.t_stop[j]
        for m in METRICS:
            rows.metrics[m][j] = getattr(res, m)[j]
    return _table(study, k, list(range(start, stop)),
                  [study.point(i) for i in range(start, stop)], rows)


def _table(study: Study, k: int, indices: list[int], points: list[dict], rows: _Rows):
    import pyarrow as pa

    columns: dict[str, Any] = {"index": pa.array(indices, pa.int64())}
    for key, kind in _key_kinds(study).items():
        values = [p[key] for p in points]
        if kind == "json":
            columns[key] = pa.array([json.dumps(v) for v in values], pa.string())
        else:
            columns[key] = pa.array(values, _arrow_type(kind))
    columns["label"] = pa.array(rows.label, pa.string())
    columns["status"] = pa.array(rows.status, pa.string())
    columns["message"] = pa.array(rows.message, pa.string())
    columns["t_stop"] = pa.array(rows.t_stop, pa.float64())
    failed = np.array([s != "ok" for s in rows.status])
    columns["t_fail"] = pa.array(rows.t_stop, pa.float64(), mask=~failed)
    for m in METRICS:
        for j, a in enumerate(AXES):
            columns[f"{m}_{a}"] = pa.array(rows.metrics[m][:, j], pa.float64())
    table = pa.table(columns)
    start, stop = study.chunk_range(k)
    meta = {**_provenance(study), "chunk": k, "rows": [start, stop]}
    return table.replace_schema_metadata({METADATA_KEY: json.dumps(meta).encode()})


def _arrow_type(kind: str) -> Any:
    import pyarrow as pa

    return {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string(),
            "list": pa.list_(pa.float64())}[kind]


def _key_kinds(study: Study) -> dict[str, str]:
    return {k: _column_kind(axis.values[j]) for axis in study.axes
            for j, k in enumerate(axis.keys)}


def _provenance(study: Study) -> dict[str, Any]:
    from quadeso import __version__

    return {"quadeso_version": __version__, "base_scenario": dump_scenario(study.base),
            "study": study.spec()}


# ---------------------------------------------------------------------------------------------
# Running a study into a dataset folder


@dataclass(frozen=True)
class StudyRun:
    """What :func:`run_study` did.

    Attributes
    ----------
    folder : Path
        The dataset folder.
    n_chunks : int
    written : tuple of int
        Chunks this call computed and wrote.
    kept : tuple of int
        Chunks that were already there (``resume``).
    scenarios : int
        Scenarios in the chunks written or kept.
    failures : int
        Of those, the scenarios that did not reach their final time.
    """

    folder: Path
    n_chunks: int
    written: tuple[int, ...]
    kept: tuple[int, ...]
    scenarios: int
    failures: int

    @property
    def complete(self) -> bool:
        """Whether every chunk is in the folder."""
        return len(self.written) + len(self.kept) == self.n_chunks


def _manifest(study: Study) -> dict[str, Any]:
    return {**_provenance(study), "chunk": study.chunk, "n_chunks": study.n_chunks,
            "keys": list(study.keys), "part": PART}


def chunk_path(folder: str | Path, k: int) -> Path:
    """The Parquet file of chunk ``k`` in the dataset ``folder``."""
    return Path(folder) / PART.format(k)


def run_study(study: Study, folder: str | Path, *, resume: bool = False,
              progress: bool | None = None, check_all: bool = False,
              scheduler: Any = None,
              on_chunk: Callable[[int, int], None] | None = None) -> StudyRun:
    """Run ``study`` chunk by chunk into the Parquet dataset ``folder``.

    Before anything runs, every chunk is checked (:func:`check_chunk`; with ``check_all``
    also packed, which adds the checks of varied step sizes, bandwidths and gains at the cost
    of packing every scenario twice; without it those run as each chunk is packed, and a
    refusal there stops the study with the chunks before it kept).  Each chunk is written as
    soon as it finishes (atomically: a temporary file renamed onto ``part-NNNNNN.parquet``).
    A folder that already holds a dataset is refused unless ``resume``, which checks that it
    holds the same study (the chunk size is the folder's) and runs only the chunks that are
    missing; the dataset is then the same as that of an uninterrupted run.  ``progress``: a
    bar of scenarios done, rate, time left and failures (None: when stderr is a terminal).
    ``on_chunk(k, written)`` is called after chunk ``k`` is written (``written`` chunks so
    far).

    ``scheduler``: the address of a Dask distributed scheduler (``tcp://HOST:PORT``) or a
    ``distributed.Client``; the chunks then run on its workers, and are written here as they
    finish (in any order: each is its own file, so the dataset is the same).

    Ctrl-C stops within a moment and raises :class:`quadeso.errors.Interrupted` whose
    ``partial`` is the :class:`StudyRun` of the chunks kept; the chunk that was running is
    not written.
    """
    from quadeso.output import atomic_write, atomic_write_text, prepare_output_dir
    from quadeso.watch import ProgressBar, check_progress_option

    if not isinstance(study, Study):
        raise ConfigError(f"run_study needs a quadeso Study, got {type(study).__name__}")
    progress = check_progress_option(progress)
    folder = Path(folder)
    study = _with_folder_chunk(study, folder, resume)
    out = prepare_output_dir(folder, [MANIFEST], what="the study's output folder")
    kept = tuple(k for k in range(study.n_chunks) if chunk_path(folder, k).is_file())
    manifest = json.dumps(_manifest(study), indent=1) + "\n"
    if not (folder / MANIFEST).is_file():
        atomic_write_text(folder / MANIFEST, manifest)
    todo = [k for k in range(study.n_chunks) if k not in kept]
    check = ProgressBar(len(todo), "checking the study", "chunk", progress)
    try:
        for n, k in enumerate(todo):  # the checks that need no packing, before any run
            check_chunk(study, k, pack=check_all)
            check.update_to(n + 1)
    finally:
        check.close()
    n_kept = sum(study.chunk_range(k)[1] - study.chunk_range(k)[0] for k in kept)
    failures = _failures_in(folder, kept)
    bar = ProgressBar(len(study), "study", "scenario", progress)
    bar.update_to(n_kept)
    written: list[int] = []
    done = [n_kept, failures]

    def result() -> StudyRun:
        return StudyRun(out.path, study.n_chunks, tuple(written), kept, done[0], done[1])

    if scheduler is None:
        tables = _local_chunks(study, todo, lambda d: bar.update_to(done[0] + d))
    else:
        tables = _cluster_chunks(study, todo, scheduler)
    try:
        for k, table in tables:
            start, stop = study.chunk_range(k)
            _write_parquet(atomic_write, chunk_path(folder, k), table)
            written.append(k)
            done[0] += stop - start
            done[1] += sum(1 for s in table.column("status").to_pylist() if s != "ok")
            bar.update_to(done[0])
            bar.note(f"failures {done[1]}")
            if on_chunk is not None:
                on_chunk(k, len(written) + len(kept))
    except KeyboardInterrupt:  # Interrupted from a batch or a run, or Ctrl-C in between
        raise Interrupted(_stopped(study, folder, written, kept), result()) from None
    finally:
        tables.close()
        bar.close()
    return result()


def _local_chunks(study: Study, todo: Sequence[int],
                  progress: Callable[[int], None]) -> Iterator[tuple[int, Any]]:
    """(k, table) of each chunk of ``todo``, run here, in order."""
    for k in todo:
        yield k, run_chunk(study, k, progress)


def _cluster_chunks(study: Study, todo: Sequence[int],
                    scheduler: Any) -> Iterator[tuple[int, Any]]:
    """(k, table) of each chunk of ``todo``, run on a Dask cluster, as they finish.

    ``scheduler`` is the address of a Dask distributed scheduler (``tcp://HOST:PORT``) or a
    ``distributed.Client``.  The study is sent to the workers once; each task runs one chunk
    with :func:`run_chunk` (the compiled batch kernel on the worker's cores).  Closing the
    iterator (Ctrl-C, an error) cancels the chunks not yet finished.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("a scheduler needs Dask distributed: pip install "
                          "'quadeso[cluster]' (or distributed)") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, set_as_default=False) if own else scheduler
    except (OSError, ValueError, TypeError) as err:
        raise ConfigError(f"cannot reach the Dask scheduler {show(scheduler)}: {err}") from None
    futures = []
    try:
        # A key of its own (not the study's hash): a resume right after an interrupted run
        # would otherwise scatter under the key the interrupted run's cancellation releases.
        shared = client.scatter(study, broadcast=True, hash=False)
        token = uuid.uuid4().hex
        futures = [client.submit(run_chunk, shared, k, key=f"quadeso-chunk-{k}-{token}",
                                 pure=False) for k in todo]
        index = {f.key: k for f, k in zip(futures, todo, strict=True)}
        for future in as_completed(futures, loop=client.loop):
            yield index[future.key], future.result()
    finally:
        if futures:
            client.cancel(futures)
        if own:
            client.close()


def _stopped(study: Study, folder: Path, written: list[int], kept: tuple[int, ...]) -> str:
    n = len(written) + len(kept)
    return (f"study interrupted: {n} of {study.n_chunks} chunks are in {folder} (resume with "
            f"--resume)")


def _write_parquet(atomic_write: Callable, path: Path, table: Any) -> None:
    import pyarrow.parquet as pq

    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def _failures_in(folder: Path, chunks: Sequence[int]) -> int:
    import pyarrow.parquet as pq

    total = 0
    for k in chunks:
        status = pq.read_table(chunk_path(folder, k), columns=["status"]).column("status")
        total += sum(1 for s in status.to_pylist() if s != "ok")
    return total


def _with_folder_chunk(study: Study, folder: Path, resume: bool) -> Study:
    """The study with the chunk size of the dataset already in ``folder`` (for a resume)."""
    manifest = folder / MANIFEST
    has_parts = folder.is_dir() and any(folder.glob("part-*.parquet"))
    if not resume:
        if manifest.exists() or has_parts:
            raise OutputError(f"{folder} already holds a study dataset; resume it with "
                              f"--resume or choose another folder")
        return study
    if not manifest.is_file():
        if has_parts:
            raise OutputError(f"{folder} holds chunks but no {MANIFEST}: it cannot be resumed")
        return study
    try:
        old = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise OutputError(f"cannot read {manifest}: {err}") from None
    if old.get("study") != json.loads(json.dumps(study.spec())):
        raise ConfigError(f"{study.name}: the study differs from the one in {folder} (its base "
                          f"scenario or varied values changed); run it into another folder")
    return dataclasses.replace(study, chunk=int(old["chunk"]))


def read_study(folder: str | Path, complete: bool = True):
    """The dataset of a study folder as one pyarrow Table, rows in scenario order.

    With ``complete`` (default), a folder missing chunks is refused (ConfigError naming
    them); otherwise the chunks present are read.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{folder}: no study dataset (no {MANIFEST})") from None
    n = int(manifest["n_chunks"])
    missing = [k for k in range(n) if not chunk_path(folder, k).is_file()]
    if missing and complete:
        raise ConfigError(f"{folder}: {len(missing)} of {n} chunks missing (first: "
                          f"{PART.format(missing[0])}); run the study again with --resume")
    tables = [pq.read_table(chunk_path(folder, k)) for k in range(n) if k not in missing]
    if not tables:
        raise ConfigError(f"{folder}: holds no chunk yet")
    return pa.concat_tables(tables)


def study_metadata(path: str | Path) -> dict[str, Any]:
    """The ``quadeso`` metadata of a Parquet file of a study (version, base, study, rows)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    if METADATA_KEY not in meta:
        raise ConfigError(f"{path}: not a quadeso study file (no '{METADATA_KEY.decode()}' "
                          f"metadata)")
    return json.loads(meta[METADATA_KEY])


def study_from_spec(spec: Mapping[str, Any], name: str = "<study>") -> Study:
    """The :class:`Study` that a dataset records (the ``study`` of its metadata).

    Random draws are drawn again from their recorded seed and distributions.
    """
    src = Source(name)
    try:
        base = scenario_from_dict(spec["base"], Source(name, prefix="study.base"))
        axes = tuple(_random_axis(a["definition"], src) if "definition" in a
                     else Axis(a["kind"], tuple(a["keys"]), tuple(tuple(v) for v in a["values"]))
                     for a in spec["axes"])
    except (KeyError, TypeError):
        raise ConfigError(f"{name}: the recorded study is incomplete") from None
    return Study(base, axes, name=name)


def row_scenario(path: str | Path, index: int) -> Scenario:
    """The scenario of row ``index`` of a study's dataset, from the dataset alone.

    ``path`` is the dataset folder or one of its Parquet files (whose metadata holds the
    study).  Running the scenario gives the row's numbers again.
    """
    path = Path(path)
    if path.is_dir():
        try:
            meta = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{path}: no study dataset (no {MANIFEST})") from None
    else:
        meta = study_metadata(path)
    study = study_from_spec(meta["study"], str(path))
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(study):
        raise ConfigError(f"{path}: no row {show(index)}; the study has rows 0 to "
                          f"{len(study) - 1}")
    return study.scenario(index)


def default_folder(study_path: str | Path) -> Path:
    """Dataset folder of a study file when none is given: ``results/<stem>``."""
    return Path("results") / Path(study_path).stem


__all__ = ["DEFAULT_CHUNK", "Axis", "Study", "StudyRun", "chunk_path", "default_folder",
           "load_study", "read_study", "row_scenario", "run_chunk", "run_study",
           "study_from_spec", "study_from_text", "study_metadata"]
