"""How a run ends: one enum whose members carry their code in the compiled loop and their reason.

The compiled loop returns the integer :attr:`Status.code`; the module constants (``OK``,
``DIVERGED``, ...) are those codes, for the compiled code that cannot hold an enum.
"""

from __future__ import annotations

from enum import StrEnum

POSITION_LIMIT = 1.0e4
"""A run is declared diverged when |x|, |y| or |z| exceeds this [m]."""
RATE_LIMIT = 1.0e4
"""... or when an Euler-angle rate exceeds this [rad/s]."""


class Status(StrEnum):
    """How a run ended: the value names it, ``code`` is the loop's, ``reason`` explains it."""

    code: int
    reason: str

    def __new__(cls, value: str, code: int, reason: str) -> Status:
        """A member named ``value`` with the loop's ``code`` and its ``reason``."""
        member = str.__new__(cls, value)
        member._value_ = value
        member.code = code
        member.reason = reason
        return member

    OK = ("ok", 0, "")
    SINGULAR_THRUST = ("singular-thrust", 1,
                       "the decoupling matrix Delta is singular: thrust zeta is (numerically) "
                       "zero, so the inner loop (10) cannot be inverted")
    SINGULAR_ROLL = ("singular-roll", 2,
                     "the decoupling matrix Delta is singular: roll phi reached +-pi/2 "
                     "(det Delta = zeta^2 cos(phi) / (m^3 Ix Iy Iz))")
    DIVERGED = ("diverged", 3,
                f"the closed loop diverged: a position exceeded {POSITION_LIMIT:g} m or an "
                f"attitude rate {RATE_LIMIT:g} rad/s")
    NONFINITE = ("non-finite", 4, "the closed loop diverged: the state became inf or NaN")
    INTERRUPTED = ("interrupted", 5, "interrupted (Ctrl-C); the result covers the time before")
    FLIPPED = ("flipped", 6,
               "the craft flipped over: roll or pitch passed +-90 degrees, where the thrust no "
               "longer holds it up (and at roll +-90 degrees feedback linearization is "
               "singular)")

    @property
    def ok(self) -> bool:
        """True when the run reached its final time."""
        return self is Status.OK

    def message(self, t_stop: float, dt: float | None = None) -> str:
        """Human-readable explanation of how a run ended at ``t_stop`` (step ``dt``)."""
        if self.ok:
            return f"completed at t = {t_stop:.6g} s"
        if self is Status.INTERRUPTED or dt is None:
            return f"stopped at t = {t_stop:.6g} s: {self.reason}"
        return (f"stopped at t = {t_stop:.6g} s (in the step from t = {t_stop:.6g} s to "
                f"{t_stop + dt:.6g} s): {self.reason}")


OK = Status.OK.code
SINGULAR_THRUST = Status.SINGULAR_THRUST.code
SINGULAR_ROLL = Status.SINGULAR_ROLL.code
DIVERGED = Status.DIVERGED.code
NONFINITE = Status.NONFINITE.code
INTERRUPTED = Status.INTERRUPTED.code
FLIPPED = Status.FLIPPED.code
NOT_RUN = -1
"""Code a batch reports for a scenario that an interruption left undone."""

_BY_CODE = {member.code: member for member in Status}


def status_of(code: int) -> Status:
    """The :class:`Status` of a status code of the compiled loop."""
    return _BY_CODE[int(code)]

