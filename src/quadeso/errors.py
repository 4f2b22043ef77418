"""Typed errors of quadeso."""

from __future__ import annotations


class QuadesoError(Exception):
    """Base class of every error quadeso raises on purpose."""


class ConfigError(QuadesoError, ValueError):
    """A configuration, parameter or option is invalid; raised before anything runs."""
