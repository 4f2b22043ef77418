"""Checks of single values shared by every parameter record (one message per kind of error)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from enum import Enum
from typing import TypeGuard, TypeVar

from quadeso.errors import ConfigError

E = TypeVar("E", bound=Enum)

MAX_INT = 2**63 - 1
"""Largest whole number a parameter may take: the packed records hold 64-bit integers."""

SHOW_CHARS = 120
"""Longest shown value in a message (longer ones are cut with an ellipsis)."""


def show(value: object) -> str:
    """``repr(value)`` on one line for a message: arrays as lists, cut to SHOW_CHARS."""
    if hasattr(value, "tolist") and hasattr(value, "ndim") and getattr(value, "ndim", 0):
        text = f"array({value.tolist()!r})"  # type: ignore[union-attr]
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= SHOW_CHARS else text[:SHOW_CHARS - 3] + "..."


def _real(name: str, value: object) -> float:
    if type(value) is float and math.isfinite(value):  # the common case, checked first
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a number, got {show(value)}")
    try:
        out = float(value)
    except (OverflowError, ValueError):
        raise ConfigError(f"{name} must be a finite number, got {show(value)}") from None
    if not math.isfinite(out):
        raise ConfigError(f"{name} must be a finite number, got {show(value)}")
    return out


def check_finite(name: str, value: object) -> float:
    """``value`` as a float; ConfigError unless it is a finite real number."""
    return _real(name, value)


def check_positive(name: str, value: object, unit: str = "") -> float:
    """``value`` as a float; ConfigError unless it is a finite number > 0."""
    out = _real(name, value)
    if out <= 0:
        suffix = f" [{unit}]" if unit else ""
        raise ConfigError(f"{name} must be > 0{suffix}, got {show(value)}")
    return out


def check_nonnegative(name: str, value: object, unit: str = "") -> float:
    """``value`` as a float; ConfigError unless it is a finite number >= 0."""
    out = _real(name, value)
    if out < 0:
        suffix = f" [{unit}]" if unit else ""
        raise ConfigError(f"{name} must be >= 0{suffix}, got {show(value)}")
    return out


def check_numbers(name: str, value: object, length: int, unit: str = "",
                  labels: Sequence[str] | None = None) -> tuple[float, ...]:
    """``value`` as a tuple of ``length`` floats; ConfigError unless it is that many finite numbers.

    ``labels`` name the components in messages (e.g. ``"xyz"``); by default their indices.
    """
    suffix = f" [{unit}]" if unit else ""
    if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__iter__"):
        raise ConfigError(f"{name} must be {length} numbers{suffix}, got {show(value)}")
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError:
        raise ConfigError(f"{name} must be {length} numbers{suffix}, got {show(value)}") from None
    if len(items) != length:
        raise ConfigError(f"{name} must be {length} numbers{suffix}, got {len(items)}: "
                          f"{show(value)}")
    labels = [str(i) for i in range(length)] if labels is None else list(labels)
    return tuple(check_finite(f"{name} {label}", v) for label, v in zip(labels, items,
                                                                         strict=True))


def check_enum(name: str, value: object, enum: type[E]) -> E:
    """``value`` as a member of ``enum`` (a member or its value); ConfigError listing choices."""
    try:
        return enum(value)
    except (ValueError, TypeError):
        raise ConfigError(f"{name} must be one of {[e.value for e in enum]}, got "
                          f"{show(value)}") from None


def is_whole(value: object) -> TypeGuard[numbers.Integral]:
    """Whether ``value`` is a whole number: a Python or numpy integer (``np.int64(2)``), not a bool.

    The predicate behind :func:`check_int`, for callers that word their own message (e.g. a
    study's ``chunk`` or a row index); ``isinstance(value, int)`` refuses numpy integers.
    """
    return not isinstance(value, bool) and isinstance(value, numbers.Integral)


def as_int(value: object) -> int | None:
    """``value`` as a Python int if :func:`is_whole` (numpy integers included), else None."""
    return int(value) if is_whole(value) else None


def decimal_float(value: object) -> object:
    """A numpy float of less than double precision as the Python float of its shortest decimal.

    ``np.float32(0.005)`` is the float32 nearest 0.005, 0.004999999888241291 as a double; the
    value the caller wrote, and the one numpy prints, is 0.005, which rounds to that same
    float32.  Where a value must divide another exactly (a step and a duration) that reading
    is the one that does, and it changes nothing at the caller's precision.  Any other value
    (Python numbers, float64, non-numbers) is returned as it is, for the usual checks.
    """
    if type(value).__module__ != "numpy" or not hasattr(value, "dtype"):
        return value
    import numpy as np

    if not isinstance(value, np.floating) or np.finfo(value.dtype).bits >= 64:
        return value
    if not np.isfinite(value):
        return float(value)
    return float(np.format_float_scientific(value, unique=True))


def check_int(name: str, value: object, minimum: int | None = None,
              maximum: int = MAX_INT) -> int:
    """``value`` as an int; ConfigError unless it is a whole number in ``minimum..maximum``.

    The default ``maximum`` is the largest 64-bit integer, which the packed records hold.
    """
    if not is_whole(value):
        raise ConfigError(f"{name} must be a whole number, got {show(value)}")
    out = int(value)
    if minimum is not None and out < minimum:
        raise ConfigError(f"{name} must be >= {minimum}, got {show(out)}")
    if out > maximum:
        raise ConfigError(f"{name} must be <= {maximum}, got {show(out)}")
    return out
