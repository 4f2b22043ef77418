"""Named signals: the name, unit and meaning of one column of a result, written once."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SignalInfo:
    """Name, unit and description of one scalar signal.

    Attributes
    ----------
    name : str
        Short name, unique within its block (e.g. ``"x"``, ``"zeta"``).
    unit : str
        SI unit (``"m"``, ``"N"``, ``"rad/s"``, ``"1"`` for dimensionless).
    description : str
        One line, including the frame where it matters.
    """

    name: str
    unit: str
    description: str = ""
