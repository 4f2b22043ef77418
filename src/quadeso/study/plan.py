"""Study plans: a study file read into a base scenario and the axes its keys vary along.

See :mod:`quadeso.study` for the file format.  Nothing here runs or writes anything.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.changes import ChangePlan, check_key
from quadeso.errors import ConfigError
from quadeso.scenario import Scenario
from quadeso.scenario_file import (
    Source,
    key_lines,
    load_scenario,
    parse_toml,
    read_text,
    scenario_from_dict,
    scenario_to_dict,
)
from quadeso.validation import MAX_INT, check_int, show

DEFAULT_CHUNK = 1024
"""Scenarios per chunk when the study file gives none."""

MAX_SCENARIOS = 10**8
"""Most scenarios one study may hold.

Every scenario is built and checked before any runs (50-130 µs each here), and a random
axis holds its draws in memory (8 bytes per value): 10^8 scenarios are hours of checking and
far longer of running, so a larger study is refused at once, to be split into several."""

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
    values : tuple of sequences
        ``values[j]`` are the values of ``keys[j]``, one per point of the axis (a ``range``
        for a number of seeds, float arrays for random draws).
    """

    kind: str
    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    definition: Any = None
    """What the study file wrote, when it is shorter than the values (random draws: the
    number of draws, the seed and the distributions)."""

    def __len__(self) -> int:
        return len(self.values[0])

    def value(self, j: int, p: int) -> Any:
        """Value ``p`` of key ``keys[j]`` as a TOML value (a Python number, not numpy's)."""
        v = self.values[j][p]
        return v.item() if isinstance(v, np.generic) else v

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Axis):
            return NotImplemented
        return (self.kind, self.keys, self.definition) == \
            (other.kind, other.keys, other.definition) and len(self.values) == \
            len(other.values) and all(_same_values(a, b) for a, b in
                                      zip(self.values, other.values, strict=True))

    __hash__ = None  # type: ignore[assignment]


def _same_values(a: Sequence[Any], b: Sequence[Any]) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    return tuple(a) == tuple(b)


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
        object.__setattr__(self, "chunk", check_int(f"{self.name}: chunk", self.chunk, 1))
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
                try:
                    check_key(self.base, k)
                except ConfigError as err:
                    raise self._source(axis, k).error(k, _without_key(str(err), k)) from None
        check_size(self.name, [(len(a), f"{a.kind} {', '.join(a.keys)}") for a in self.axes])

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
        """Varied values of scenario ``i`` (TOML values, by key), 0 <= i < len(study)."""
        i = check_int(f"{self.name}: scenario index", i, 0)
        if i >= len(self):
            raise ConfigError(f"{self.name}: no scenario {i}; the study has scenarios 0 to "
                              f"{len(self) - 1}")
        index = []
        for n in reversed(self.shape):  # the last axis varies fastest
            i, p = divmod(i, n)
            index.append(p)
        return {k: axis.value(j, p) for axis, p in zip(self.axes, reversed(index), strict=True)
                for j, k in enumerate(axis.keys)}

    def scenario(self, i: int) -> Scenario:
        """Scenario ``i``, built and checked as a scenario file with the varied values.

        An error names the study file, the line of the varied key it is about and the
        scenario's index and varied values.
        """
        point = self.point(i)
        try:
            return ChangePlan(self.base, list(point)).apply(list(point.values()))
        except ConfigError as err:
            values = ", ".join(f"{k} = {show(v)}" for k, v in point.items())
            message = str(err)
            key = message.split(":")[0]
            if key in point:
                err = self._varied_source().error(key, message[len(key) + 2:])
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


def _without_key(message: str, key: str) -> str:
    """A :func:`quadeso.changes.check_key` message without the key it starts with."""
    for head in (f"no such key {key!r}: ", f"key {key!r}: "):
        if message.startswith(head):
            return ("no such key: " if head.startswith("no") else "") + message[len(head):]
    return message


def check_size(name: str, sizes: Sequence[tuple[int, str]]) -> int:
    """The number of scenarios of axes of the given ``(length, what)`` sizes.

    ConfigError when it exceeds :data:`MAX_SCENARIOS`, saying what each axis contributes
    and what fits.
    """
    n = math.prod(size for size, _ in sizes)
    if n > MAX_SCENARIOS:
        parts_text = " x ".join(f"{size:,} ({what})" for size, what in sizes)
        size, largest = max(sizes)
        parts = -(-n // MAX_SCENARIOS)
        hint = f"{largest} in {parts} parts" if parts <= size else "fewer axes"
        raise ConfigError(f"{name}: the study has {n:,} scenarios ({parts_text}); a study holds "
                          f"at most {MAX_SCENARIOS:,}: vary fewer values, or split it into "
                          f"{parts} or more studies (for example {hint})")
    return n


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
    sizes = [(len(a), f"{a.kind} {', '.join(a.keys)}") for a in axes]
    if "random" in data:
        sizes.append((_draws(data["random"], src), "random draws"))
    if "seeds" in head:
        sizes.append((_seed_count(head["seeds"], src), "seeds"))
    check_size(name, sizes)  # before any draw or seed is made
    if "random" in data:
        axes.append(_random_axis(data["random"], src))
    if "seeds" in head:
        axes.append(_seeds(head["seeds"], src))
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


def _seed_count(value: Any, src: Source) -> int:
    """How many seeds ``study.seeds`` gives (a number of seeds or a list of them)."""
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise src.error("study.seeds", f"must be >= 1 (the number of seeds), got {value}")
        return value
    if isinstance(value, list) and value and all(
            isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_INT
            for v in value):
        return len(value)
    raise src.error("study.seeds", f"must be a number of seeds or a list of seeds (whole "
                                   f"numbers >= 0), got {show(value)}")


def _seeds(value: Any, src: Source) -> Axis:
    """The seeds axis: seeds 0..n-1 for a number n (kept as a range), else the list."""
    _seed_count(value, src)
    if isinstance(value, int):
        return Axis("seeds", ("seed",), (range(value),), {"count": value})
    return Axis("seeds", ("seed",), (tuple(value),))


def _draws(table: Any, src: Source) -> int:
    """The number of draws of a ``[random]`` table."""
    if not isinstance(table, dict):
        raise src.error("random", f"must be a table ({', '.join(_RANDOM_KEYS)})")
    draws = table.get("draws")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise src.error("random.draws" if "draws" in table else "random",
                        f"needs draws = a whole number >= 1, got {show(draws)}")
    return draws


def _random_axis(table: Any, src: Source) -> Axis:
    draws = _draws(table, src)
    for k in table:
        if k not in _RANDOM_KEYS:
            raise src.error(f"random.{k}", f"unknown key; [random] has "
                                           f"{', '.join(_RANDOM_KEYS)} (keys to draw go in "
                                           f"[random.vary])")
    seed = table.get("seed", 0)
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
        drawn = np.asarray(_draw(rng, spec, draws, f"random.vary.{key}", src), dtype=float)
        drawn.flags.writeable = False
        values.append(drawn)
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


def study_from_spec(spec: Mapping[str, Any], name: str = "<study>") -> Study:
    """The :class:`Study` that a dataset records (the ``study`` of its metadata).

    Random draws are drawn again from their recorded seed and distributions.
    """
    src = Source(name)
    try:
        base = scenario_from_dict(spec["base"], Source(name, prefix="study.base"))
        axes = tuple(_recorded_axis(a, src) for a in spec["axes"])
    except (KeyError, TypeError, AttributeError):
        raise ConfigError(f"{name}: the recorded study is incomplete") from None
    return Study(base, axes, name=name)


def _recorded_axis(axis: Mapping[str, Any], src: Source) -> Axis:
    if "definition" not in axis:
        return Axis(axis["kind"], tuple(axis["keys"]), tuple(tuple(v) for v in axis["values"]))
    if axis["kind"] == "seeds":
        return _seeds(axis["definition"]["count"], src)
    return _random_axis(axis["definition"], src)


def default_folder(study_path: str | Path) -> Path:
    """Dataset folder of a study file when none is given: ``results/<stem>``."""
    return Path("results") / Path(study_path).stem
