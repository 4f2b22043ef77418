"""Scenario files: one TOML file describes one :class:`quadeso.scenario.Scenario`.

The file mirrors the typed records field by field: top-level keys are the scenario's fields,
and each block is a table of its record's fields (``[plant]``, ``[estimator]``,
``[reference.x]``, ``[[disturbance.tx.terms]]``, ...).  The reading and the writing are driven
by the records' own dataclass fields and type hints, and every value is checked by the record
it belongs to, so a field added to a record is read and written without a change here.

* Enums are written by their string value (``execution = "sampled"``).
* ``"none"`` stands for None (TOML has no null): ``estimator = "none"``, ``omega_psi = "none"``.
* The controller names its kind, the ``NAME`` of its block module, among the controllers of
  :data:`quadeso.blocks.control.CONTROLLERS`: ``[controller] kind = "dfl"`` or ``"pid"``.
  The estimator names its kind the same way, among :func:`estimator_kinds`:
  ``[estimator] kind = "linear-eso"`` (the default when ``kind`` is left out) or ``"ldo"``.
* A key left out takes the record's default; an unknown key is an error.  The one exception:
  a file that leaves ``estimator`` out for a controller that reads none (PID, LQR, SE(3),
  ADRC, SF without ``feedback = "estimated"``) has none, as that controller's preset has.
* Nothing a scenario file says may go unused (:func:`unused_setting`): an estimator for a
  controller that reads none, an estimator's ``discretization`` other than its default
  under continuous execution.  The scenario a result file carries is what ran, and is read
  as it is.
* Files are read as UTF-8 (a leading byte order mark is skipped), of at most
  :data:`MAX_FILE_BYTES`, with arrays and tables nested at most :data:`MAX_NESTING` deep.

Every error is a :class:`quadeso.errors.ConfigError` whose message starts with the file, the
line and the dotted key it concerns, e.g.
``hover.toml:14: estimator.omega_q: ESO omega_q must be > 0 [rad/s], got -5``.

Results carry the scenario that produced them (:func:`provenance`, :func:`scenario_comment`),
and :func:`embedded_scenario` reads it back from a CSV, JSON or scenario file.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import operator
import re
import textwrap
import tomllib
import types
import typing
from collections.abc import Mapping
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.blocks.control.base import ControllerParams
from quadeso.blocks.estimation_base import EstimatorSettings
from quadeso.blocks.slots import DisturbanceSource, SensorError
from quadeso.errors import ConfigError
from quadeso.references import Reference, TableReference
from quadeso.scenario import Scenario
from quadeso.validation import show

NONE = "none"
"""How a file writes None."""

KIND_KEY = "kind"
"""Key of a controller or estimator table that names its kind."""

COMMENT_WIDTH = 94
"""Width of the comment lines of the shipped files (without their prefix)."""

COMMENT_PREFIX = "# "
"""Prefix of the lines of a scenario embedded in a CSV file's comment."""

MAX_FILE_BYTES = 4 * 2**20
"""Largest scenario or study file read, and largest scenario comment of a CSV result [bytes].

4 MiB, over a thousand times the shipped scenario files (about 3 kB).  Parsing costs about
2 s and 100 MB of memory per MiB (``tomllib`` and the line scanner), so that a larger file,
which no scenario or study needs, is refused before it is parsed.
"""

MAX_NESTING = 32
"""Deepest nesting of arrays and tables (and parts of a dotted key) that a file may have.

The deepest of a scenario file is 5 (``controller.gains.k``: table, table, array, array) and
a study file adds 3; parsers recurse, so deeper nesting is refused before it is parsed.
"""

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_NESTING",
    "NONE",
    "check_nesting",
    "controller_kinds",
    "dump_scenario",
    "embedded_scenario",
    "estimator_kinds",
    "load_scenario",
    "loads_scenario",
    "parse_json",
    "parse_toml",
    "provenance",
    "read_text",
    "scenario_comment",
    "scenario_from_dict",
    "scenario_to_dict",
    "unused_setting",
    "write_scenario",
]


# ---------------------------------------------------------------------------------------------
# Controller kinds, from the registry of controllers


def _kind_of_class(cls: type) -> str:
    return str(importlib.import_module(cls.MODULE).NAME)


@functools.cache
def controller_kinds() -> dict[str, type[ControllerParams]]:
    """Every controller record class a file may name, by its kind.

    The kinds come from :data:`quadeso.blocks.control.CONTROLLERS`: each registered preset is
    built once with its defaults, and the ``NAME`` of its record's block module is its kind
    (``dfl`` for SF and SF-ESO, ``pid``).
    """
    from quadeso.blocks.control import CONTROLLERS

    out: dict[str, type[ControllerParams]] = {}
    for preset in CONTROLLERS.values():
        ctrl, _ = preset.make()
        out.setdefault(_kind_of_class(type(ctrl)), type(ctrl))
    return out


def estimator_kinds() -> dict[str, type[EstimatorSettings]]:
    """Every estimator record class a file may name, by its kind (its module's ``NAME``).

    From :data:`quadeso.blocks.estimators.ESTIMATORS`; the first is the default of a table
    without ``kind`` (the linear ESO).
    """
    from quadeso.blocks.estimators import ESTIMATORS  # imported here: it loads numba

    return ESTIMATORS


def _kind_of(ctrl: ControllerParams) -> str:
    kind = _kind_of_class(type(ctrl))
    if controller_kinds().get(kind) is not type(ctrl):
        raise ConfigError(f"controller {type(ctrl).__name__} is not registered in "
                          f"quadeso.blocks.control.CONTROLLERS, so no file can name it")
    return kind


# ---------------------------------------------------------------------------------------------
# Lines of the keys of a TOML document (tomllib gives no positions)

_BARE = re.compile(r"[A-Za-z0-9_\-+.:]+")


def _tokens(text: str) -> list[tuple[str, str, int, int]]:
    """(kind, text, line, offset) of every token of a valid TOML document.

    Kinds: ``nl``, ``str`` (its value), ``word`` (a bare key or a scalar), and the punctuation
    ``[ ] { } = ,``.  Comments are skipped.
    """
    out: list[tuple[str, str, int, int]] = []
    i, line, n = 0, 1, len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            out.append(("nl", c, line, i))
            line += 1
            i += 1
        elif c in " \t\r":
            i += 1
        elif c == "#":
            while i < n and text[i] != "\n":
                i += 1
        elif c in "[]{}=,":
            out.append((c, c, line, i))
            i += 1
        elif c in "\"'":
            start, start_line = i, line
            triple = text.startswith(c * 3, i)
            quote = c * 3 if triple else c
            i += len(quote)
            chars = []
            while i < n and not text.startswith(quote, i):
                if c == '"' and text[i] == "\\":
                    chars.append(text[i:i + 2])
                    i += 2
                    continue
                if text[i] == "\n":
                    line += 1
                chars.append(text[i])
                i += 1
            i += len(quote)
            while triple and i < n and text[i] == c:  # up to two quotes end the content
                chars.append(c)
                i += 1
            value = "".join(chars)
            if c == '"':
                try:
                    value = json.loads('"' + value.replace("\n", "\\n") + '"')
                except ValueError:
                    pass
            out.append(("str", value, start_line, start))
        else:
            m = _BARE.match(text, i)
            if m is None:  # something the document's own parser accepted: skip it
                i += 1
                continue
            out.append(("word", m.group(), line, i))
            i = m.end()
    return out


def key_lines(text: str) -> dict[str, int]:
    """Line (from 1) of every key of a TOML document, by dotted key.

    Keys of tables are joined with dots, elements of arrays (of tables or of values) take
    ``[i]``: ``estimator.omega_q``, ``disturbance.tx.terms[1].amplitude``.  A table header
    gives the line of its table.  ``text`` must be valid TOML (parse it with tomllib first).
    """
    toks = _tokens(text)
    lines: dict[str, int] = {}
    counts: dict[str, int] = {}
    pos = 0

    def peek(k: int = 0) -> tuple[str, str, int, int] | None:
        return toks[pos + k] if pos + k < len(toks) else None

    def join(prefix: str, parts: list[str]) -> str:
        return ".".join(p for p in ([prefix] if prefix else []) + parts)

    def key_parts(stop: str) -> list[str]:
        nonlocal pos
        parts: list[str] = []
        while (t := peek()) is not None and t[0] != stop:
            if t[0] == "word":
                parts += [p for p in t[1].split(".") if p]
            elif t[0] == "str":
                parts.append(t[1])
            pos += 1
        return parts

    def skip_newlines() -> None:
        nonlocal pos
        while (t := peek()) is not None and t[0] == "nl":
            pos += 1

    def value(path: str) -> None:
        nonlocal pos
        t = peek()
        if t is None:
            return
        if t[0] == "[":
            pos += 1
            index = 0
            while True:
                skip_newlines()
                t = peek()
                if t is None or t[0] == "]":
                    pos += 1
                    return
                if t[0] == ",":
                    pos += 1
                    continue
                lines.setdefault(f"{path}[{index}]", t[2])
                value(f"{path}[{index}]")
                index += 1
        elif t[0] == "{":
            pos += 1
            while True:
                t = peek()
                if t is None or t[0] == "}":
                    pos += 1
                    return
                if t[0] == ",":
                    pos += 1
                    continue
                assignment(path)
        else:
            pos += 1

    def assignment(prefix: str) -> None:
        nonlocal pos
        line = peek()[2]  # type: ignore[index]
        parts = key_parts("=")
        pos += 1  # "="
        path = join(prefix, parts)
        for k in range(1, len(parts) + 1):
            lines.setdefault(join(prefix, parts[:k]), line)
        value(path)

    table = ""
    while (t := peek()) is not None:
        if t[0] == "nl":
            pos += 1
        elif t[0] == "[":
            nxt = peek(1)
            array = nxt is not None and nxt[0] == "[" and nxt[3] == t[3] + 1
            pos += 2 if array else 1
            parts = key_parts("]")
            pos += 2 if array else 1
            for k in range(1, len(parts)):
                lines.setdefault(_resolve_arrays(parts[:k], counts), t[2])
            name = _resolve_arrays(parts, counts)
            lines.setdefault(name, t[2])
            if array:
                index = counts.get(name, 0)
                counts[name] = index + 1
                name = f"{name}[{index}]"
                lines.setdefault(name, t[2])
            table = name
        else:
            assignment(table)
    return lines


def _resolve_arrays(parts: list[str], counts: dict[str, int]) -> str:
    """The dotted key of a header's ``parts``.

    Each array of tables on the way is taken at its current (last) element; the last part is
    left as it is.
    """
    out = ""
    for k, part in enumerate(parts):
        out = f"{out}.{part}" if out else part
        if k < len(parts) - 1 and out in counts:
            out = f"{out}[{counts[out] - 1}]"
    return out


# ---------------------------------------------------------------------------------------------
# Where a value came from, for messages


@dataclasses.dataclass(frozen=True)
class Source:
    """A document being read: its name and the lines of its keys.

    Attributes
    ----------
    name : str
        File name (or a description such as ``<string>``) shown in messages.
    lines : mapping
        Line of each dotted key (see :func:`key_lines`).
    prefix : str
        Dotted key of the document inside its file (``base`` for the base scenario of a study
        file), added in front of every key in messages and line look-ups.
    """

    name: str
    lines: Mapping[str, int] = dataclasses.field(default_factory=dict)
    prefix: str = ""

    def full(self, key: str) -> str:
        """``key`` with the document's prefix."""
        return ".".join(p for p in (self.prefix, key) if p)

    def line(self, key: str) -> int | None:
        """Line of ``key``, or of its nearest ancestor present in the file."""
        key = self.full(key)
        while key:
            if key in self.lines:
                return self.lines[key]
            key = re.sub(r"(\[\d+\]|\.?[^.\[]+)$", "", key)
        return None

    def error(self, key: str, message: str) -> ConfigError:
        """ConfigError naming the file, the line and ``key``."""
        line = self.line(key)
        where = self.name if line is None else f"{self.name}:{line}"
        full = self.full(key)
        return ConfigError(f"{where}: {full}: {message}" if full else f"{where}: {message}")

    def present(self, key: str) -> list[str]:
        """Dotted keys (without prefix) at or below ``key`` that the file holds."""
        root = self.full(key)
        skip = len(self.prefix) + 1 if self.prefix else 0
        return [k[skip:] for k in self.lines
                if not root or k == root or k.startswith(root + ".") or k.startswith(root + "[")]


def _child(key: str, name: str | int) -> str:
    if isinstance(name, int):
        return f"{key}[{name}]"
    return f"{key}.{name}" if key else name


def _culprit(message: str, key: str, names: list[str], src: Source) -> str:
    """The key a record's message is about: the earliest key at or below ``key`` it names.

    ``names`` are the fields given at ``key``; keys deeper in the file count too, and a key
    is preferred to its ancestors (``sensors position_rate ...`` is about
    ``sensors.position_rate``).  When the message names none, ``key`` itself.
    """
    candidates = {_child(key, n) for n in names} | {
        k for k in src.present(key) if k != key and not k.endswith("]")}
    found: list[tuple[int, str]] = []
    for cand in candidates:
        leaf = re.split(r"[.\]]", cand)[-1]
        m = re.search(rf"(?<![A-Za-z0-9_]){re.escape(leaf)}(?![A-Za-z0-9_])", message)
        if m is not None:
            found.append((m.start(), cand))
    keys = {c for _, c in found}
    specific = [(pos, c.count(".") + c.count("["), c) for pos, c in found
                if not any(k.startswith(c + ".") or k.startswith(c + "[") for k in keys)]
    return min(specific)[2] if specific else key


# ---------------------------------------------------------------------------------------------
# Records from data


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _optional(hint: Any) -> tuple[Any, bool]:
    """(the hint without None, whether None is allowed)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        allows_none = len(args) < len(typing.get_args(hint))
        return (args[0] if len(args) == 1 else functools.reduce(operator.or_, args)), allows_none
    return hint, False


def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", str(hint))


def _build(hint: Any, value: Any, key: str, src: Source) -> Any:
    """The value of type ``hint`` that the TOML ``value`` at ``key`` describes."""
    hint, allows_none = _optional(hint)
    if allows_none and isinstance(value, str) and value == NONE:
        return None
    if isinstance(hint, type) and issubclass(hint, ControllerParams):
        return _build_controller(value, key, src, allows_none)
    if isinstance(hint, type) and issubclass(hint, EstimatorSettings):
        return _build_estimator(value, key, src, allows_none)
    if isinstance(hint, type) and issubclass(hint, DisturbanceSource | SensorError):
        return _build_listed(hint, value, key, src)
    if hint == Reference | TableReference:
        return _build_reference(value, key, src)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _build_record(hint, value, key, src, allows_none=allows_none)
    if typing.get_origin(hint) is tuple:
        if not isinstance(value, list):
            raise src.error(key, f"must be an array, got {show(value)}")
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_build(args[0], v, _child(key, i), src) for i, v in enumerate(value))
        if len(args) != len(value):  # the record says how many it needs
            return tuple(value)
        return tuple(_build(a, v, _child(key, i), src)
                     for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if isinstance(hint, type) and issubclass(hint, Enum):
        try:
            return hint(value)
        except (ValueError, TypeError):
            choices = [e.value for e in hint]
            raise src.error(key, f"must be one of {choices}"
                                 f"{' or ' + repr(NONE) if allows_none else ''}, got "
                                 f"{show(value)}") from None
    if allows_none and isinstance(value, str) and hint is not str:
        raise src.error(key, f"must be a {_type_name(hint)} or {NONE!r}, got {show(value)}")
    return value  # a number, bool or string: its record checks it


def _build_controller(value: Any, key: str, src: Source,
                      allows_none: bool = False) -> ControllerParams:
    return _build_kinded(controller_kinds(), value, key, src, allows_none)


def _build_kinded(kinds: dict[str, type], value: Any, key: str, src: Source,
                  allows_none: bool = False) -> Any:
    """The record of a table that names its class by ``kind`` among ``kinds``."""
    if not isinstance(value, dict):
        raise src.error(key, f"must be a table with {KIND_KEY} = one of {list(kinds)}"
                             f"{' or ' + repr(NONE) if allows_none else ''}, got "
                             f"{show(value)}")
    if KIND_KEY not in value:
        raise src.error(key, f"needs {KIND_KEY} = one of {list(kinds)}")
    return _kind_record(kinds, value[KIND_KEY], value, key, src)


def _kind_record(kinds: dict[str, type], kind: Any, value: dict, key: str, src: Source) -> Any:
    """The record of class ``kinds[kind]`` from the other keys of ``value``."""
    if not isinstance(kind, str) or kind not in kinds:
        raise src.error(_child(key, KIND_KEY), f"must be one of {list(kinds)}, got {show(kind)}")
    rest = {k: v for k, v in value.items() if k != KIND_KEY}
    return _build_record(kinds[kind], rest, key, src, extra=(KIND_KEY,))


def _build_estimator(value: Any, key: str, src: Source,
                     allows_none: bool = False) -> EstimatorSettings:
    kinds = estimator_kinds()
    default = next(iter(kinds))
    if not isinstance(value, dict):
        raise src.error(key, f"must be a table of estimator settings ({KIND_KEY} = one of "
                             f"{list(kinds)}, default {default!r})"
                             f"{' or ' + repr(NONE) if allows_none else ''}, got {show(value)}")
    return _kind_record(kinds, value.get(KIND_KEY, default), value, key, src)


REFERENCE_KINDS: dict[str, type] = {Reference.BLOCK: Reference,
                                    TableReference.BLOCK: TableReference}
"""Reference records a file may name by ``kind``; a table without ``kind`` is the first."""


def _build_reference(value: Any, key: str, src: Source) -> Reference | TableReference:
    """The reference of a table: sums of sines, or ``kind = "table"`` samples."""
    if isinstance(value, dict) and KIND_KEY in value:
        return _kind_record(REFERENCE_KINDS, value[KIND_KEY], value, key, src)
    return _build_record(Reference, value, key, src, extra=(KIND_KEY,))


def _listed_registry(cls: type) -> dict[str, str]:
    from quadeso.blocks import registry

    return registry.SOURCES if issubclass(cls, DisturbanceSource) else registry.SENSOR_ERRORS


def _build_listed(base: type, value: Any, key: str, src: Source) -> Any:
    """A source or sensor error from its table, its class named by ``kind``."""
    from quadeso.blocks.registry import record_classes

    return _build_kinded(record_classes(_listed_registry(base)), value, key, src)


def _build_record(cls: type, value: Any, key: str, src: Source,
                  extra: tuple[str, ...] = (), allows_none: bool = False) -> Any:
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    if not isinstance(value, dict):
        raise src.error(key, f"must be a table of {cls.__name__} fields ({', '.join(names)})"
                             f"{' or ' + repr(NONE) if allows_none else ''}, got "
                             f"{show(value)}")
    for k in value:
        if k not in names:
            raise src.error(_child(key, k), f"unknown key; {cls.__name__} has "
                                            f"{', '.join([*extra, *names])}")
    required = [f.name for f in dataclasses.fields(cls) if f.init
                and f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING]
    missing = [n for n in required if n not in value]
    if missing:
        raise src.error(key, f"missing {', '.join(missing)} ({cls.__name__} needs "
                             f"{', '.join(required)})")
    hints = _hints(cls)
    kwargs = {n: _build(hints[n], v, _child(key, n), src) for n, v in value.items()}
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise src.error(_culprit(str(err), key, list(value), src), str(err)) from None


def scenario_from_dict(data: Mapping[str, Any], source: Source | None = None) -> Scenario:
    """The :class:`Scenario` that the parsed TOML ``data`` describes.

    ``source`` names the document in messages (and gives its lines); by default
    ``<scenario>`` without lines.  Data without ``estimator`` whose controller reads none
    (:attr:`~quadeso.blocks.control.base.ControllerParams.needs_estimator`) has none, as the
    presets of :data:`quadeso.blocks.control.CONTROLLERS` give such a controller.
    """
    src = source or Source("<scenario>")
    if not isinstance(data, Mapping):
        raise src.error("", f"a scenario must be a table, got {show(data)}")
    data = dict(data)
    if "estimator" not in data and "controller" in data:
        controller = _build(_hints(Scenario)["controller"], data["controller"], "controller",
                            src)
        if not controller.needs_estimator:
            data["estimator"] = NONE
    return _build_record(Scenario, data, "", src)


def unused_setting(scenario: Scenario) -> tuple[str, str] | None:
    """The first setting of ``scenario`` that its run would ignore: (dotted key, why), or None.

    * An estimator when the controller reads none: the rule by which the presets of
      :data:`quadeso.blocks.control.CONTROLLERS` give such a controller no estimator (its
      :attr:`~quadeso.blocks.control.base.ControllerParams.needs_estimator`), and the CLI
      refuses the observer options for it.  PID, LQR, SE(3) and ADRC (whose observers are
      its own), and SF unless its ``feedback`` is ``estimated``.
    """
    est = scenario.estimator
    if est is None:
        return None
    ctrl = scenario.controller
    if not ctrl.needs_estimator:
        return ("estimator",
                f"controller {ctrl.label} reads no estimator, so this {est.LABEL} would run "
                f"unused; leave the estimator out or write estimator = \"none\" (SF-ESO, "
                f"SF-LDO, or SF with feedback = \"estimated\", reads one)")
    return None


def _refuse_unused(scenario: Scenario, src: Source) -> Scenario:
    """``scenario``, or the ConfigError naming the file, line and key of what it leaves unused."""
    unused = unused_setting(scenario)
    if unused is not None:
        raise src.error(*unused)
    return scenario


def loads_scenario(text: str, name: str = "<string>", *, result: bool = False) -> Scenario:
    """The :class:`Scenario` of the TOML ``text``; ``name`` is shown in messages.

    A setting the run would ignore is refused (:func:`unused_setting`), unless ``result``:
    the scenario a result carries is read as it ran.
    """
    text = text.removeprefix(BOM)
    data = parse_toml(text, name)
    src = Source(name, key_lines(text))
    scenario = scenario_from_dict(data, src)
    return scenario if result else _refuse_unused(scenario, src)


# ---------------------------------------------------------------------------------------------
# Reading files: size, encoding, nesting (every reader of a file passes through here)

BOM = "\ufeff"
"""The byte order mark some editors write at the start of a UTF-8 file; it is skipped."""

_KEY_PART = r"""(?:[A-Za-z0-9_-]++|"(?:[^"\\\n]|\\.)*+"|'[^'\n]*+')"""
_TOML_SCAN = re.compile(  # brackets, and the strings and comments whose brackets do not count
    r'[\[\]{}]|"{3}(?:[^\\]|\\.)*?"{3,5}|' r"'{3}.*?'{3,5}"
    r'|"(?:[^"\\\n]|\\.)*+"' r"|'[^'\n]*+'|#[^\n]*+", re.S)
_TOML_CHAIN = re.compile(  # a dotted key of more than MAX_NESTING parts
    rf"\.[ \t]*{_KEY_PART}(?:[ \t]*\.[ \t]*{_KEY_PART}){{{MAX_NESTING - 1},}}")
_JSON_SCAN = re.compile(r'[\[\]{}]|"(?:[^"\\]|\\.)*+"')


def _too_deep(name: str, text: str | None = None, offset: int | None = None) -> ConfigError:
    where = name if text is None or offset is None else \
        f"{name}:{text.count(chr(10), 0, offset) + 1}"
    return ConfigError(f"{where}: nested deeper than {MAX_NESTING} levels of arrays, tables or "
                       f"dotted-key parts, the most quadeso reads "
                       f"(quadeso.scenario_file.MAX_NESTING); its files need at most 8")


def check_nesting(text: str, name: str, syntax: str = "toml") -> None:
    """Refuse ``text`` whose brackets (or dotted keys) nest deeper than :data:`MAX_NESTING`.

    ``syntax`` is ``toml`` or ``json``.  Made on the raw text before it is parsed (brackets
    and dots in strings and comments do not count): the parsers recurse (a RecursionError at
    a few hundred levels), and tomllib's time and memory grow with the square of a dotted
    key's length (a key of 100,000 parts takes tens of GB).  About 0.25 s for a file of
    :data:`MAX_FILE_BYTES`.  The ConfigError names ``name`` and the line.
    """
    toml = syntax == "toml"
    chains = [m.start() for m in _TOML_CHAIN.finditer(text)] if toml else []
    depth = 0
    for m in (_TOML_SCAN if toml else _JSON_SCAN).finditer(text):
        c = text[m.start()]
        if c in "[{":
            depth += 1
            if depth > MAX_NESTING:
                raise _too_deep(name, text, m.start())
        elif c in "]}":
            depth = max(depth - 1, 0)
        elif chains:  # a string or a comment
            chains = [p for p in chains if not m.start() <= p < m.end()]
    if chains:
        raise _too_deep(name, text, chains[0])


def _data_depth_exceeds(data: Any) -> bool:
    """Whether parsed ``data`` nests tables and arrays deeper than MAX_NESTING (no recursion)."""
    stack = [(data, 0)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_NESTING:
            return True
        for child in (node.values() if isinstance(node, dict) else node):
            if isinstance(child, dict | list):
                stack.append((child, depth + 1))
    return False


def parse_toml(text: str, name: str) -> dict[str, Any]:
    """``text`` parsed by tomllib; ConfigError naming ``name`` and the line if it is not TOML.

    A leading byte order mark is skipped, and nesting deeper than :data:`MAX_NESTING` is
    refused before parsing.
    """
    text = text.removeprefix(BOM)
    check_nesting(text, name)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(err))
        where = f"{name}:{m.group(1)}" if m else name
        reason = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(err))
        raise ConfigError(f"{where}: not valid TOML: {reason}") from None
    except RecursionError:  # not reached after the check above; kept as the last guard
        raise _too_deep(name) from None
    if _data_depth_exceeds(data):  # dotted keys under table headers add up
        raise _too_deep(name)
    return data


def parse_json(text: str, name: str) -> Any:
    """``text`` parsed as JSON; ConfigError naming ``name`` and the line if it is not JSON.

    Nesting deeper than :data:`MAX_NESTING` is refused before parsing.
    """
    text = text.removeprefix(BOM)
    check_nesting(text, name, "json")
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError(f"{name}:{err.lineno}: not valid JSON: {err.msg}") from None
    except RecursionError:  # not reached after the check above; kept as the last guard
        raise _too_deep(name) from None


def _size(n: int) -> str:
    return f"{n // 2**20} MiB ({n} bytes)" if n % 2**20 == 0 else f"{n} bytes"


def _leading_comment(fh: Any, limit: int | None) -> bytes:
    """The lines at the top of the binary file ``fh`` that start with ``#``.

    At most ``limit`` + 1 bytes are read (None: no limit).
    """
    out = bytearray()
    while limit is None or len(out) <= limit:
        line = fh.readline(-1 if limit is None else limit + 1 - len(out))
        if not (line[3:] if not out and line.startswith(BOM.encode()) else line).startswith(
                b"#"):
            break
        out += line
    return bytes(out)


def read_text(path: str | Path, what: str = "scenario file", *,
              limit: int | None = MAX_FILE_BYTES, comment: bool = False) -> str:
    """The text of ``path``, read as UTF-8; a leading byte order mark is skipped.

    With ``comment``, only the lines at its top that start with ``#`` are read (the
    scenario comment of a CSV result, however long the time series below it).  ConfigError
    naming the file if it cannot be read, holds more than ``limit`` bytes (None: no limit;
    by default :data:`MAX_FILE_BYTES`), or is not UTF-8.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = (_leading_comment(fh, limit) if comment
                    else fh.read(-1 if limit is None else limit + 1))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such {what}") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the {what}: {err.strerror or err}") from None
    if limit is not None and len(data) > limit:
        part = f"the leading comment of the {what}" if comment else f"the {what}"
        raise ConfigError(f"{path}: {part} is larger than {_size(limit)}, the most quadeso "
                          f"reads (quadeso.scenario_file.MAX_FILE_BYTES); no scenario or "
                          f"study needs more than a few kB")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start}); save "
                          f"the {what} as UTF-8") from None
    return text.removeprefix(BOM)


def load_scenario(path: str | Path) -> Scenario:
    """The :class:`Scenario` of the scenario file ``path``.

    Raises
    ------
    ConfigError
        For a file that cannot be read, is larger than :data:`MAX_FILE_BYTES`, is not UTF-8,
        nests deeper than :data:`MAX_NESTING`, is not TOML, has an unknown key, a value its
        record refuses or a setting its run would ignore (:func:`unused_setting`); the message
        names the file, the line and the dotted key.
    """
    return loads_scenario(read_text(path), str(path))


# ---------------------------------------------------------------------------------------------
# Data from records


def _plain(value: Any) -> Any:
    """``value`` as TOML data: records as tables, enums by value, None as ``"none"``."""
    if value is None:
        return NONE
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bool | int | float | str):
        return value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out: dict[str, Any] = {}
        if isinstance(value, ControllerParams):
            out[KIND_KEY] = _kind_of(value)
        elif isinstance(value, EstimatorSettings):
            out[KIND_KEY] = _kind_of_class(type(value))
        elif isinstance(value, TableReference):
            out[KIND_KEY] = value.BLOCK
        elif isinstance(value, DisturbanceSource | SensorError):
            from quadeso.blocks.registry import kind_of

            out[KIND_KEY] = kind_of(_listed_registry(type(value)), value)
        for f in dataclasses.fields(value):
            if f.init:
                out[f.name] = _plain(getattr(value, f.name))
        return out
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    raise ConfigError(f"cannot write {show(value)} ({type(value).__name__}) to a scenario file")


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """Every field of ``scenario`` as TOML data (what :func:`scenario_from_dict` reads)."""
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"expected a quadeso Scenario, got {type(scenario).__name__}")
    return _plain(scenario)


def dump_scenario(scenario: Scenario, comment: str | None = None) -> str:
    """The scenario file of ``scenario``, every field written out.

    ``comment`` (any number of lines) is written at the top as TOML comments.
    """
    import tomli_w

    text = tomli_w.dumps(scenario_to_dict(scenario))
    if comment:
        head = "\n".join(("# " + line).rstrip() for line in comment.splitlines())
        text = head + "\n\n" + text
    return text


def write_scenario(scenario: Scenario, path: str | Path, comment: str | None = None) -> Path:
    """Write the scenario file of ``scenario`` to ``path`` (atomically; folder created)."""
    from quadeso.output import atomic_write_text, ensure_folder

    path = Path(path)
    ensure_folder(path.parent)
    return atomic_write_text(path, dump_scenario(scenario, comment))


# ---------------------------------------------------------------------------------------------
# The scenario inside results


def provenance(scenario: Scenario) -> dict[str, Any]:
    """``{"quadeso_version": ..., "scenario": {...}}``: what a JSON result carries."""
    from quadeso import __version__

    return {"quadeso_version": __version__, "scenario": scenario_to_dict(scenario)}


def scenario_comment(scenario: Scenario) -> str:
    """Comment lines (ending in a newline) with the version and the scenario file's text.

    Removing the prefix ``# `` of the lines after the second gives the scenario file.
    """
    from quadeso import __version__

    body = dump_scenario(scenario).rstrip("\n").splitlines()
    lines = [f"quadeso {__version__}",
             "scenario (TOML; without the leading '# ' a file 'quadeso run' reads):", *body]
    return "".join((COMMENT_PREFIX + line).rstrip() + "\n" for line in lines)


def scenario_from_comment(text: str, name: str = "<comment>") -> Scenario:
    """The scenario of the leading comment lines of ``text`` (see :func:`scenario_comment`)."""
    body = []
    for line in text.splitlines()[2:]:
        if not line.startswith("#"):
            break
        body.append(line[len(COMMENT_PREFIX):] if line.startswith(COMMENT_PREFIX) else "")
    if not text.startswith(COMMENT_PREFIX + "quadeso ") or not body:
        raise ConfigError(f"{name}: holds no scenario (no '# quadeso' comment at its top)")
    return loads_scenario("\n".join(body) + "\n", name, result=True)


def embedded_scenario(path: str | Path, run: str | None = None) -> Scenario:
    """The scenario a result file carries, or that a scenario file describes.

    ``.csv``: the leading comment; ``.json``: its ``scenario`` (or, with ``run``, its
    ``scenarios[run]``, as in ``tables.json``); anything else is read as a scenario file.
    The scenario of a result is read as it ran; a scenario file is held to
    :func:`unused_setting`.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return scenario_from_comment(read_text(path, "result file", comment=True), str(path))
    if suffix == ".json":
        data = parse_json(read_text(path, "result file"), str(path))
        holder = data.get("scenarios", {}) if run is not None and isinstance(data, dict) \
            else data
        key = "scenario" if run is None else run
        if not isinstance(holder, dict) or key not in holder:
            raise ConfigError(f"{path}: holds no scenario"
                              f"{'' if run is None else f' of the run {run!r}'}")
        return scenario_from_dict(holder[key], Source(str(path), prefix=key if run is None
                                                      else f"scenarios.{run}"))
    return load_scenario(path)


# ---------------------------------------------------------------------------------------------
# The scenarios shipped as files

_EXPERIMENT_TEXT = {
    "hover": "Experiment 1 of the paper: set point (33), [1, -1, 2] m and yaw 0 from the "
             "origin at yaw pi/2",
    "circle": "Experiment 2 of the paper: circle (34) of radius 5 m at 2 m height",
}
_CONTROLLER_TEXT = {
    "sf": "SF: dynamic feedback linearization with state feedback (27)",
    "sf-eso": "SF-ESO: dynamic feedback linearization, state feedback and ESO disturbance "
              "compensation (29)",
    "pid": "PID: cascaded position PID and attitude PD",
}


def preset_files() -> dict[str, tuple[Scenario, str]]:
    """The scenarios quadeso's repository ships under ``scenarios/``, with their comments.

    By file stem: the paper's four runs (``hover_sf``, ``hover_sf-eso``, ``circle_sf``,
    ``circle_sf-eso``, as :func:`quadeso.experiments.experiment_config` builds them and
    ``quadeso reproduce`` runs them) and the realistic preset of
    :mod:`quadeso.conditions` on both experiments with SF, SF-ESO and PID
    (``hover_sf-eso_realistic``, ...).
    """
    from quadeso import __version__
    from quadeso.experiments import Experiment, experiment_config

    out: dict[str, tuple[Scenario, str]] = {}
    for conditions in ("ideal", "realistic"):
        controllers = ("sf", "sf-eso") if conditions == "ideal" else ("sf", "sf-eso", "pid")
        for exp in Experiment:
            for ctrl in controllers:
                sc = experiment_config(exp, ctrl, conditions=conditions)
                stem = f"{exp.value}_{ctrl}" + ("" if conditions == "ideal" else "_realistic")
                if conditions == "ideal":
                    what = (f"{_CONTROLLER_TEXT[ctrl]}, under the disturbance (31): the "
                            f"paper's run as 'quadeso reproduce' makes it (reading 'paper', "
                            f"ideal conditions).")
                else:
                    what = (f"{_CONTROLLER_TEXT[ctrl]}, under the realistic conditions of "
                            f"'quadeso conditions': 500 Hz sampled control, rotors with "
                            f"limits and 30 ms lag, 100 Hz motion capture, 4 m/s wind with "
                            f"Dryden turbulence instead of (31).")
                paragraphs = (f"{stem}: {_EXPERIMENT_TEXT[exp.value]}.", what,
                              f"{sc.duration:g} s at dt = {sc.dt:g} s.",
                              f"Run it with: quadeso run scenarios/{stem}.toml",
                              f"Written by quadeso {__version__} "
                              f"(quadeso.scenario_file.preset_files).")
                comment = "\n".join(textwrap.fill(p, COMMENT_WIDTH) for p in paragraphs)
                out[stem] = (sc, comment)
    return out
