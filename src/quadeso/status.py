"""How a run ends: the status codes the compiled loop returns, and their meaning."""

from __future__ import annotations

from enum import StrEnum

OK = 0
SINGULAR_THRUST = 1
SINGULAR_ROLL = 2
DIVERGED = 3
NONFINITE = 4
INTERRUPTED = 5
FLIPPED = 6
NOT_RUN = -1
"""Code a batch reports for a scenario that an interruption left undone."""

POSITION_LIMIT = 1.0e4
"""A run is declared diverged when |x|, |y| or |z| exceeds this [m]."""
RATE_LIMIT = 1.0e4
"""... or when an Euler-angle rate exceeds this [rad/s]."""


class Status(StrEnum):
    """How a run ended."""

    OK = "ok"
    SINGULAR_THRUST = "singular-thrust"
    SINGULAR_ROLL = "singular-roll"
    DIVERGED = "diverged"
    NONFINITE = "non-finite"
    INTERRUPTED = "interrupted"
    FLIPPED = "flipped"

    @property
    def ok(self) -> bool:
        """True when the run reached its final time."""
        return self is Status.OK


_STATUS_OF_CODE = {
    OK: Status.OK,
    SINGULAR_THRUST: Status.SINGULAR_THRUST,
    SINGULAR_ROLL: Status.SINGULAR_ROLL,
    DIVERGED: Status.DIVERGED,
    NONFINITE: Status.NONFINITE,
    INTERRUPTED: Status.INTERRUPTED,
    FLIPPED: Status.FLIPPED,
}

_REASON = {
    Status.SINGULAR_THRUST: ("the decoupling matrix Delta is singular: thrust zeta is "
                             "(numerically) zero, so the inner loop (10) cannot be inverted"),
    Status.SINGULAR_ROLL: ("the decoupling matrix Delta is singular: roll phi reached +-pi/2 "
                           "(det Delta = zeta^2 cos(phi) / (m^3 Ix Iy Iz))"),
    Status.DIVERGED: (f"the closed loop diverged: a position exceeded {POSITION_LIMIT:g} m or "
                      f"an attitude rate {RATE_LIMIT:g} rad/s"),
    Status.NONFINITE: "the closed loop diverged: the state became inf or NaN",
    Status.INTERRUPTED: "interrupted (Ctrl-C); the result covers the time before",
    Status.FLIPPED: ("the craft flipped over: roll or pitch passed +-90 degrees, where the "
                     "thrust no longer holds it up (and at roll +-90 degrees feedback "
                     "linearization is singular)"),
}


def status_of(code: int) -> Status:
    """The :class:`Status` of a status code of the compiled loop."""
    return _STATUS_OF_CODE[int(code)]


def status_message(status: Status, t_stop: float, dt: float | None) -> str:
    """Human-readable explanation of how a run ended."""
    if status.ok:
        return f"completed at t = {t_stop:.6g} s"
    if status is Status.INTERRUPTED:
        return f"stopped at t = {t_stop:.6g} s: {_REASON[status]}"
    during = "" if dt is None else f" (in the step from t = {t_stop:.6g} s to {t_stop + dt:.6g} s)"
    return f"stopped at t = {t_stop:.6g} s{during}: {_REASON[status]}"
