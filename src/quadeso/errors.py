"""Typed errors of quadeso."""

from __future__ import annotations


class QuadesoError(Exception):
    """Base class of every error quadeso raises on purpose."""


class ConfigError(QuadesoError, ValueError):
    """A configuration, parameter or option is invalid; raised before anything runs."""


class OutputError(QuadesoError, OSError):
    """An output folder or file cannot be used or written; the message names the path."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C stopped a simulation, a batch or a table of runs.

    A KeyboardInterrupt, so that an uncaught one ends a script as Ctrl-C always does; the
    work that finished before is in :attr:`partial` (a result whose status is
    ``interrupted``, a batch result with the scenarios that ran, ...).
    """

    def __init__(self, message: str, partial: object) -> None:
        super().__init__(message)
        self.partial = partial
