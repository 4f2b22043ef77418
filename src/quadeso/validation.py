"""Checks of single values shared by every parameter record (one message per kind of error)."""

from __future__ import annotations

import math
import numbers
from enum import Enum
from typing import TypeVar

from quadeso.errors import ConfigError

E = TypeVar("E", bound=Enum)


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    try:
        out = float(value)
    except (OverflowError, ValueError):
        raise ConfigError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(out):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return out


def check_finite(name: str, value: object) -> float:
    """``value`` as a float; ConfigError unless it is a finite real number."""
    return _real(name, value)


def check_positive(name: str, value: object, unit: str = "") -> float:
    """``value`` as a float; ConfigError unless it is a finite number > 0."""
    out = _real(name, value)
    if out <= 0:
        suffix = f" [{unit}]" if unit else ""
        raise ConfigError(f"{name} must be > 0{suffix}, got {value!r}")
    return out


def check_nonnegative(name: str, value: object, unit: str = "") -> float:
    """``value`` as a float; ConfigError unless it is a finite number >= 0."""
    out = _real(name, value)
    if out < 0:
        suffix = f" [{unit}]" if unit else ""
        raise ConfigError(f"{name} must be >= 0{suffix}, got {value!r}")
    return out


def check_enum(name: str, value: object, enum: type[E]) -> E:
    """``value`` as a member of ``enum`` (a member or its value); ConfigError listing choices."""
    try:
        return enum(value)
    except ValueError:
        raise ConfigError(f"{name} must be one of {[e.value for e in enum]}, got "
                          f"{value!r}") from None


def check_int(name: str, value: object, minimum: int | None = None) -> int:
    """``value`` as an int; ConfigError unless it is a whole number (>= ``minimum``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(f"{name} must be a whole number, got {value!r}")
    out = int(value)
    if minimum is not None and out < minimum:
        raise ConfigError(f"{name} must be >= {minimum}, got {out}")
    return out
