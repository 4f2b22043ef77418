"""Named changes to a scenario: any field of any block, by the key a scenario file uses.

A key is the dotted path of a field in the scenario's records, as scenario and study files
write it: ``plant.mass``, ``controller.position_bandwidth``, ``estimator.omega_q``,
``rotors.time_constant``, ``sensors.position_noise``, ``wind.mean``,
``disturbance.tx.terms[0].phase`` (an index into a tuple of records), or a whole record
(``controller`` with a table ``{kind = "pid"}``, or a record object).

:func:`apply_changes` builds the changed scenario by the records' own constructors, from the
changed leaf up to the :class:`quadeso.scenario.Scenario`, so every record along the way and
the scenario itself check the result exactly as they check a scenario built by hand or read
from a file.  A value may be what a scenario file holds (numbers, strings, lists, tables) or
the typed value itself (an enum, a record); numpy scalars and arrays are taken as numbers and
lists.  Nothing here knows a rule of any block.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from collections.abc import Mapping, Sequence
from enum import Enum
from typing import Any

import numpy as np

from quadeso.errors import ConfigError
from quadeso.scenario import Scenario
from quadeso.scenario_file import Source, _build, _hints
from quadeso.validation import show

Part = str | int
"""One step of a key: a field name or an index into a tuple."""

_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def parse_key(key: str) -> tuple[Part, ...]:
    """The steps of a dotted key (``disturbance.tx.terms[0].phase``); ConfigError if malformed."""
    if not isinstance(key, str) or not key:
        raise ConfigError(f"a changed key must be a non-empty dotted name such as "
                          f"'plant.mass', got {show(key)}")
    parts: list[Part] = []
    pos = 0
    while pos < len(key):
        if parts and key[pos] == ".":
            pos += 1
        m = _PART.match(key, pos)
        if m is None or (m.group(2) is not None and not parts):
            raise ConfigError(f"malformed key {key!r}: write fields with dots and tuple "
                              f"entries as [i], e.g. 'disturbance.tx.terms[0].phase'")
        parts.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    return tuple(parts)


def _fields(obj: Any) -> list[str]:
    return [f.name for f in dataclasses.fields(obj) if f.init]


def check_key(base: Scenario, key: str) -> tuple[Part, ...]:
    """The steps of ``key`` if it names a field of ``base``'s records; ConfigError if not."""
    parts = parse_key(key)
    obj: Any = base
    for depth, part in enumerate(parts):
        where = _key(parts[:depth]) or "the scenario"
        if isinstance(part, int):
            if not isinstance(obj, tuple):
                raise ConfigError(f"no such key {key!r}: {where} is not a list")
            if part >= len(obj):
                raise ConfigError(f"no such key {key!r}: {where} has {len(obj)} entries")
            obj = obj[part]
        else:
            names = _fields(obj) if dataclasses.is_dataclass(obj) else []
            if part not in names:
                kind = type(obj).__name__
                raise ConfigError(f"no such key {key!r}: {where} ({kind}) has "
                                  f"{', '.join(names) or 'no fields'}")
            obj = getattr(obj, part)
        if obj is None and depth < len(parts) - 1:
            head = _key(parts[:depth + 1])
            raise ConfigError(f"key {key!r}: {head} is None in the base scenario, so {key} "
                              f"cannot change alone; change {head} as a whole table")
    return parts


def _key(parts: tuple[Part, ...]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple) and not dataclasses.is_dataclass(value):
        return type(value)(plain(v) for v in value) if isinstance(value, list) else \
            tuple(plain(v) for v in value)
    return value


def _typed(hint: Any, value: Any, key: str, src: Source) -> Any:
    """The field value of type ``hint`` for ``value``: kept if it is one, else built from data."""
    if value is None:
        return None
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return value
    if isinstance(value, Enum):
        return value
    value = plain(value)
    if isinstance(value, tuple):
        value = list(value)
    return _build(hint, value, key, src)


_PLAIN_HINTS = (float, int, str, bool)


@functools.cache
def _init_fields(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls) if f.init)


def _leaf_hint(parent: Any, part: Part) -> Any:
    if isinstance(part, int):
        return type(parent[part])
    return _hints(type(parent))[part]


class _Node:
    """A record (or tuple) on the way to changed leaves, with its children by step."""

    __slots__ = ("children", "fast", "hint", "key", "leaf", "order", "slot")

    def __init__(self, key: str) -> None:
        self.key = key
        self.children: dict[Part, _Node] = {}
        self.leaf = False
        self.slot = -1
        self.hint: Any = None
        self.fast = False
        self.order: tuple[tuple[Part, _Node], ...] = ()


def _culprit(node: _Node, message: str) -> str:
    """The changed key a record's refusal is about.

    The one changed field the message names, else the only changed field, else the record.
    """
    names = [name for name in node.children if isinstance(name, str)
             and re.search(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])", message)]
    if len(names) == 1:
        return node.children[names[0]].key
    if len(node.children) == 1:
        return next(iter(node.children.values())).key
    return node.key


def _order(node: _Node, obj: Any) -> None:
    """Give ``node`` and the nodes below it their children in field (or index) order."""
    if node.leaf:
        return
    if isinstance(obj, tuple):
        node.order = tuple((i, node.children[i]) for i in sorted(node.children))
        items = [obj[i] for i in sorted(node.children)]
    else:
        names = [n for n in _init_fields(type(obj)) if n in node.children]
        node.order = tuple((n, node.children[n]) for n in names)
        items = [getattr(obj, n) for n in names]
    for (_, child), item in zip(node.order, items, strict=True):
        _order(child, item)


class ChangePlan:
    """The keys of a set of changes to ``base``, checked and parsed once.

    :meth:`apply` then builds the changed scenario from one value per key, in the order of
    ``keys``: what :func:`apply_changes` does, without parsing the keys again (a batch
    applies the same keys to thousands of values).
    """

    def __init__(self, base: Scenario, keys: Sequence[str]) -> None:
        if not isinstance(base, Scenario):
            raise ConfigError(f"changes apply to a quadeso Scenario, got "
                              f"{type(base).__name__}")
        self.base = base
        self.keys = tuple(keys)
        self.root = _Node("")
        for slot, key in enumerate(self.keys):
            parts = check_key(base, key)
            node, obj = self.root, base
            for depth, part in enumerate(parts):
                if node.leaf:
                    raise ConfigError(f"key {key!r} is inside {node.key}, which is changed "
                                      f"as a whole")
                child = node.children.get(part)
                if child is None:
                    child = node.children[part] = _Node(_key(parts[:depth + 1]))
                    child.hint = _leaf_hint(obj, part)
                node, obj = child, (obj[part] if isinstance(part, int) else
                                    getattr(obj, part))
            if node.leaf or node.children:
                raise ConfigError(f"key {key!r} is given twice, or with a key inside it")
            node.leaf = True
            node.slot = slot
            node.fast = node.hint in _PLAIN_HINTS
        _order(self.root, base)
        self._src = Source("<changes>")

    def apply(self, values: Sequence[Any]) -> Scenario:
        """The base with ``values[i]`` at ``keys[i]``, built and checked by its records."""
        if not self.keys:
            return self.base
        return self._rebuild(self.base, self.root, values)

    def _rebuild(self, obj: Any, node: _Node, values: Sequence[Any]) -> Any:
        if isinstance(obj, tuple):
            items = list(obj)
            for idx, child in node.order:
                items[idx] = self._child(items[idx], child, values)
            return tuple(items)
        cls = type(obj)
        kwargs = {name: getattr(obj, name) for name in _init_fields(cls)}
        for name, child in node.order:  # in the record's field order, as a file is read
            kwargs[name] = self._child(kwargs[name], child, values)
        try:
            return cls(**kwargs)
        except ConfigError as err:
            if not node.key:
                raise
            raise ConfigError(f"{_culprit(node, str(err))}: {err}") from None
        except TypeError as err:
            raise ConfigError(f"{node.key or 'scenario'}: {err}") from None

    def _child(self, current: Any, node: _Node, values: Sequence[Any]) -> Any:
        if not node.leaf:
            return self._rebuild(current, node, values)
        value = values[node.slot]
        if node.fast:  # a number, bool or string field: its record checks the value
            if type(value) in _PLAIN_HINTS:
                return value
            if isinstance(value, np.generic):
                return value.item()
        try:
            return _typed(node.hint, value, node.key, self._src)
        except ConfigError as err:
            message = str(err)
            head = f"{self._src.name}: "
            if message.startswith(head):
                message = message[len(head):]
            raise ConfigError(message if message.startswith(node.key)
                              else f"{node.key}: {message}") from None


def apply_changes(base: Scenario, changes: Mapping[str, Any]) -> Scenario:
    """``base`` with the value of each key of ``changes`` at its field, checked as built.

    Keys are dotted field paths (see the module); a key and a key below it cannot both be
    given.  Raises ConfigError naming the key for an unknown key or a refused value.
    """
    plan = ChangePlan(base, list(changes))
    return plan.apply(list(changes.values()))


def keys_of(base: Scenario) -> list[str]:
    """Every key a change to ``base`` may name: each field of each record, to the leaves.

    Records are listed with their fields (``plant.mass``, ``estimator.omega_q``, ...), tuples
    of records entry by entry (``disturbance.tx.terms[0].phase``); a record that is None in
    the base is listed as a whole (``rotors``), since only a whole table can replace it.
    """
    if not isinstance(base, Scenario):
        raise ConfigError(f"keys_of needs a quadeso Scenario, got {type(base).__name__}")
    out: list[str] = []

    def walk(obj: Any, prefix: tuple[Part, ...]) -> None:
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            if prefix:
                out.append(_key(prefix))
            for name in _init_fields(type(obj)):
                walk(getattr(obj, name), (*prefix, name))
        elif isinstance(obj, tuple) and obj and all(
                dataclasses.is_dataclass(v) for v in obj):
            out.append(_key(prefix))
            for i, v in enumerate(obj):
                walk(v, (*prefix, i))
        else:
            out.append(_key(prefix))

    walk(base, ())
    return out
