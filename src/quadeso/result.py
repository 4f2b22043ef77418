"""Result of a simulation: time series with names, the integrated metrics, and a status."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from quadeso import closed_loop as cl
from quadeso import dynamics as dyn
from quadeso.config import SimulationConfig
from quadeso.states import AXES, N_AXES, N_STATES, OUTPUT_STATE, RELATIVE_DEGREE


class Status(StrEnum):
    """How a run ended."""

    OK = "ok"
    SINGULAR_THRUST = "singular-thrust"
    SINGULAR_ROLL = "singular-roll"
    DIVERGED = "diverged"
    NONFINITE = "non-finite"

    @property
    def ok(self) -> bool:
        """True when the run reached its final time."""
        return self is Status.OK


_STATUS_OF_CODE = {
    dyn.STATUS_OK: Status.OK,
    dyn.STATUS_SINGULAR_THRUST: Status.SINGULAR_THRUST,
    dyn.STATUS_SINGULAR_ROLL: Status.SINGULAR_ROLL,
    dyn.STATUS_DIVERGED: Status.DIVERGED,
    dyn.STATUS_NONFINITE: Status.NONFINITE,
}

_REASON = {
    Status.SINGULAR_THRUST: ("the decoupling matrix Delta is singular: thrust zeta is "
                             "(numerically) zero, so the inner loop (10) cannot be inverted"),
    Status.SINGULAR_ROLL: ("the decoupling matrix Delta is singular: roll phi reached +-pi/2 "
                           "(det Delta = zeta^2 cos(phi) / (m^3 Ix Iy Iz))"),
    Status.DIVERGED: (f"the closed loop diverged: a position exceeded {cl.POSITION_LIMIT:g} m or "
                      f"an attitude rate {cl.RATE_LIMIT:g} rad/s"),
    Status.NONFINITE: "the closed loop diverged: the state became inf or NaN",
}


def status_of(code: int) -> Status:
    """The :class:`Status` of a status code of the numerical core."""
    return _STATUS_OF_CODE[int(code)]


def status_message(status: Status, t_stop: float, dt: float | None) -> str:
    """Human-readable explanation of how a run ended."""
    if status.ok:
        return f"completed at t = {t_stop:.6g} s"
    during = "" if dt is None else f" (in the step from t = {t_stop:.6g} s to {t_stop + dt:.6g} s)"
    return f"stopped at t = {t_stop:.6g} s{during}: {_REASON[status]}"


@dataclass(frozen=True)
class Metrics:
    """Performance indices per axis (keys of :data:`quadeso.states.AXES`), over [0, t_stop].

    Attributes
    ----------
    iae, ise, itae : dict
        Integral of |e|, e^2 and t |e| with e = R - output (eq. (32) for IAE).
    rms : dict
        sqrt(ISE / t_stop).
    max_abs : dict
        Largest |e| on the time grid.
    effort : dict
        Integral of v_j^2, the energy of the outer loop's linearized input.
    """

    iae: dict[str, float]
    ise: dict[str, float]
    itae: dict[str, float]
    rms: dict[str, float]
    max_abs: dict[str, float]
    effort: dict[str, float]

    def as_dict(self) -> dict[str, dict[str, float]]:
        """Plain nested dict, for JSON."""
        return {k: dict(getattr(self, k)) for k in
                ("iae", "ise", "itae", "rms", "max_abs", "effort")}


def metrics_from_quadrature(z_end: np.ndarray, max_abs: np.ndarray, t_stop: float) -> Metrics:
    """Metrics from the integrated quadrature states of z and the grid maximum of |e|."""
    def q(kind: int) -> dict[str, float]:
        return {a: float(z_end[cl.Z_QUAD + kind * N_AXES + j]) for j, a in enumerate(AXES)}
    ise = q(cl.QUAD_ISE)
    rms = {a: float(np.sqrt(v / t_stop)) if t_stop > 0 else float("nan") for a, v in ise.items()}
    return Metrics(iae=q(cl.QUAD_IAE), ise=ise, itae=q(cl.QUAD_ITAE), rms=rms,
                   max_abs={a: float(max_abs[j]) for j, a in enumerate(AXES)},
                   effort=q(cl.QUAD_EFFORT))


@dataclass(frozen=True)
class SimulationResult:
    """What one simulation produced.  Plots, tables and files are made from this object only.

    Attributes
    ----------
    config : SimulationConfig
    engine : str
    t : ndarray (n,)
        Stored times [s].
    z : ndarray (n, N_Z)
        Closed-loop state at those times (use the named properties below).
    signals : ndarray (n, N_SIG)
        Signals at those times (use the named properties below).
    metrics : Metrics
    status : Status
    t_stop : float
        Time reached; equals the duration when ``status`` is OK.
    message : str
    """

    config: SimulationConfig
    engine: str
    t: np.ndarray
    z: np.ndarray
    signals: np.ndarray
    metrics: Metrics
    status: Status
    t_stop: float
    message: str

    @property
    def ok(self) -> bool:
        """True when the run reached its final time."""
        return self.status.ok

    @property
    def states(self) -> np.ndarray:
        """Plant states (n, 14), columns indexed by :class:`quadeso.states.S`."""
        return self.z[:, cl.Z_PLANT:cl.Z_PLANT + N_STATES]

    @property
    def outputs(self) -> np.ndarray:
        """Outputs [x, y, z, psi] (n, 4)."""
        return self.states[:, list(OUTPUT_STATE)]

    @property
    def reference(self) -> np.ndarray:
        """Reference [R_x, R_y, R_z, R_psi] (n, 4)."""
        return self.signals[:, cl.SIG_REF:cl.SIG_REF + N_AXES]

    @property
    def error(self) -> np.ndarray:
        """Tracking error E = R - output (n, 4), as in eq. (32)."""
        return self.reference - self.outputs

    @property
    def v(self) -> np.ndarray:
        """Linearized input applied (n, 4) [m/s^4, m/s^4, m/s^4, rad/s^2]."""
        return self.signals[:, cl.SIG_V:cl.SIG_V + N_AXES]

    @property
    def u_bar(self) -> np.ndarray:
        """Plant input (n, 4): [zeta'' N/s^2, tau_phi, tau_theta, tau_psi N m]."""
        return self.signals[:, cl.SIG_UBAR:cl.SIG_UBAR + 4]

    @property
    def d_hat(self) -> np.ndarray:
        """ESO estimate of the lumped disturbance (n, 4); zero on axes without an ESO."""
        return self.signals[:, cl.SIG_DHAT:cl.SIG_DHAT + N_AXES]

    @property
    def d_true(self) -> np.ndarray:
        """True lumped disturbance d of (14): highest output derivative minus v (n, 4)."""
        return self.signals[:, cl.SIG_DTRUE:cl.SIG_DTRUE + N_AXES]

    @property
    def disturbance(self) -> np.ndarray:
        """External disturbance channels (n, 6) [N, N, N, N m, N m, N m]."""
        return self.signals[:, cl.SIG_DIST:cl.SIG_DIST + 6]

    def eso_states(self, axis: int) -> np.ndarray:
        """ESO state of one axis (n, order): estimates of [q, q', ..., d, d', ...]."""
        order = self.config.eso.axis(axis)[0] if self.config.uses_eso else 0
        base = cl.Z_ESO + axis * cl.MAX_ESO_ORDER
        return self.z[:, base:base + order]

    def eso_output_estimates(self, axis: int) -> np.ndarray:
        """ESO estimates of the axis's output and its derivatives (n, relative degree)."""
        return self.eso_states(axis)[:, :RELATIVE_DEGREE[axis]]
