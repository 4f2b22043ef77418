"""Typed configuration of one simulation, its validation, and packing for the numerical core.

Every mode is an enum, every default is defined here once, and every check runs when the
configuration is built (:meth:`SimulationConfig.validate`), before anything is integrated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import StrEnum

import numpy as np

from quadeso import closed_loop as cl
from quadeso.design import PAPER_GAINS, StateFeedbackGains, closed_loop_poles, eso_gains
from quadeso.disturbances import Disturbance, paper_disturbance
from quadeso.dynamics import translational_derivatives
from quadeso.errors import ConfigError
from quadeso.params import PAPER_QUADROTOR, QuadrotorParams
from quadeso.references import Reference, hover_reference
from quadeso.signals import eval_sines
from quadeso.states import N_AXES, N_STATES, RELATIVE_DEGREE, S


class Controller(StrEnum):
    """Outer-loop controller."""

    SF = "sf"  #: state feedback (27) only
    SF_ESO = "sf-eso"  #: state feedback with ESO disturbance compensation (29)


class Feedback(StrEnum):
    """Source of the states [q, q', q'', q'''] and [psi, psi'] that the state feedback uses.

    The paper does not say.  ``NOMINAL`` computes q'' and q''' from the measured plant state
    (attitude, rates, thrust and its rate) with the undisturbed model, as a real implementation
    of dynamic feedback linearization must; ``TRUE`` uses the true q'' and q''' including the
    disturbance force (an oracle: q'' is what an ideal accelerometer would give, q''' is not
    measurable); ``ESTIMATED`` uses the ESO's estimates (axes without an ESO use NOMINAL).
    """

    TRUE = "true"
    NOMINAL = "nominal"
    ESTIMATED = "estimated"


class EsoInit(StrEnum):
    """Initial state of the ESO."""

    ZERO = "zero"  #: all estimates zero ("other states were set to zero")
    TRUE = "true"  #: the true output derivatives and the true lumped disturbance at t = 0


class DisturbanceEntry(StrEnum):
    """Where the disturbance enters the plant."""

    FORCE = "force"  #: as the forces T_q of eqs. (1)-(3) (physical)
    LINEARIZED_INPUT = "linearized-input"
    """T_q added to the linearized input, q'''' = v_q + T_q, a literal reading of (14) with
    d_q = T_q (not physical: a force in N taken as a snap in m/s^4)."""


RK4_REAL_STABILITY_LIMIT = 2.785293563405282
"""Classical RK4 is stable for h*lambda on the negative real axis down to -2.7853."""


def observer_step_error(dt: float, omega: float, name: str) -> str:
    """Message refusing an RK4 step ``dt`` at which the ESO of bandwidth ``omega`` is unstable."""
    limit = RK4_REAL_STABILITY_LIMIT
    return (f"dt = {dt:g} s is too large for the ESO bandwidth {name} = {omega:g} rad/s: "
            f"omega*dt = {omega * dt:.4g}, and RK4 is unstable on the observer's error dynamics "
            f"(all poles at -omega) beyond omega*dt = {limit:.4f}; use dt < {limit / omega:.4g} s")


def rk4_amplification(h_lambda: np.ndarray) -> np.ndarray:
    """|R(h lambda)| of classical RK4, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24."""
    z = np.asarray(h_lambda, dtype=complex)
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


@dataclass(frozen=True, slots=True)
class EsoSettings:
    """Linear ESO (17)-(18) with bandwidth-parameterized gains (22)-(25).

    Attributes
    ----------
    omega_q : float
        Bandwidth of the ESO of each translational axis [rad/s] (paper: 70).
    order_q : int
        Order of the translational ESO: 5 as in the paper (4 states + disturbance); higher
        orders add estimates of the disturbance's derivatives (generalized ESO).
    omega_psi : float or None
        Bandwidth of the yaw ESO [rad/s]; None means no yaw ESO, as in the paper.
    order_psi : int
        Order of the yaw ESO (3 as in (18)).
    """

    omega_q: float = 70.0
    order_q: int = 5
    omega_psi: float | None = None
    order_psi: int = 3

    def __post_init__(self) -> None:
        eso_gains(self.order_q, self.omega_q)
        if self.omega_psi is not None:
            eso_gains(self.order_psi, self.omega_psi)
        for name, order, r in (("order_q", self.order_q, 4), ("order_psi", self.order_psi, 2)):
            if not (r + 1 <= order <= cl.MAX_ESO_ORDER):
                raise ConfigError(f"ESO {name} must be between {r + 1} (relative degree + 1) "
                                  f"and {cl.MAX_ESO_ORDER}, got {order}")

    def axis(self, j: int) -> tuple[int, float]:
        """(order, omega) of axis j; order 0 when the axis has no ESO."""
        if j < 3:
            return self.order_q, self.omega_q
        return (0, 0.0) if self.omega_psi is None else (self.order_psi, self.omega_psi)


@dataclass(frozen=True, slots=True)
class InitialCondition:
    """Initial plant state; everything not named here starts at zero (Section IV).

    Attributes
    ----------
    position : (float, float, float)
        [x, y, z] at t = 0 [m] (paper: on the ground at the origin).
    yaw : float
        psi(0) [rad] (paper: pi/2).
    thrust : float or None
        zeta(0) [N].  None means the plant's hover thrust m a_g.  The paper's literal "other
        states were set to zero" gives zeta(0) = 0, where Delta is singular: such a run stops at
        t = 0 and says so.
    """

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = math.pi / 2
    thrust: float | None = None

    def state(self, plant: QuadrotorParams) -> np.ndarray:
        """The 14-element plant state at t = 0."""
        x0 = np.zeros(N_STATES)
        x0[S.X], x0[S.Y], x0[S.Z] = self.position
        x0[S.PSI] = self.yaw
        x0[S.ZETA] = plant.hover_thrust if self.thrust is None else self.thrust
        return x0


DEFAULT_DT = 0.005
"""Default RK4 step [s]: omega_q dt = 0.35 at the paper's bandwidth; IAE converged to ~1e-7."""
DEFAULT_DURATION = 50.0
"""Default duration [s]: Table II's T = 50 s, used for the hover run too (see the README)."""


@dataclass(frozen=True, slots=True)
class SimulationConfig:
    """Everything that defines one closed-loop simulation.

    Attributes
    ----------
    controller : Controller
    feedback : Feedback
        States the state feedback acts on (the paper leaves this open).
    eso : EsoSettings
    eso_init : EsoInit
    entry : DisturbanceEntry
    gains : StateFeedbackGains
    reference_feedforward : bool
        False: (27) as written, v = -K w + G R.  True: also feed the reference's derivatives
        forward, v = R^(r) + K (w_R - w), which removes the tracking lag (not in the paper).
    plant : QuadrotorParams
        True physical parameters.
    model : QuadrotorParams or None
        Parameters the inner loop uses; None means the same as ``plant`` (exact model).
    reference, disturbance, initial
    duration : float
        Simulated time T [s]; it must be a whole number of steps ``dt``.
    dt : float
        RK4 step [s] (also the grid on which time series are stored).
    record_every : int
        Store every k-th grid point of the time series.
    """

    controller: Controller = Controller.SF_ESO
    feedback: Feedback = Feedback.NOMINAL
    eso: EsoSettings = field(default_factory=EsoSettings)
    eso_init: EsoInit = EsoInit.ZERO
    entry: DisturbanceEntry = DisturbanceEntry.FORCE
    gains: StateFeedbackGains = PAPER_GAINS
    reference_feedforward: bool = False
    plant: QuadrotorParams = PAPER_QUADROTOR
    model: QuadrotorParams | None = None
    reference: Reference = field(default_factory=hover_reference)
    disturbance: Disturbance = field(default_factory=paper_disturbance)
    initial: InitialCondition = field(default_factory=InitialCondition)
    duration: float = DEFAULT_DURATION
    dt: float = DEFAULT_DT
    record_every: int = 1

    def __post_init__(self) -> None:
        for name, enum in (("controller", Controller), ("feedback", Feedback),
                           ("eso_init", EsoInit), ("entry", DisturbanceEntry)):
            value = getattr(self, name)
            if not isinstance(value, enum):
                try:
                    object.__setattr__(self, name, enum(value))
                except ValueError:
                    raise ConfigError(f"{name} must be one of {[e.value for e in enum]}, "
                                      f"got {value!r}") from None
        self.validate()

    @property
    def model_params(self) -> QuadrotorParams:
        """Parameters the controller uses."""
        return self.plant if self.model is None else self.model

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps, duration / dt."""
        return round(self.duration / self.dt)

    @property
    def uses_eso(self) -> bool:
        """Whether the ESO runs (it compensates, or the feedback uses its estimates)."""
        return self.controller is Controller.SF_ESO or self.feedback is Feedback.ESTIMATED

    def with_(self, **changes) -> SimulationConfig:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first problem found."""
        for name in ("duration", "dt"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"{name} must be a positive number of seconds, got {value!r}")
        n = self.duration / self.dt
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ConfigError(
                f"dt = {self.dt} s does not divide duration = {self.duration} s "
                f"({n:.6g} steps); a partial last step would add error of its own. Use e.g. "
                f"dt = {self.duration / math.ceil(n):.10g} s")
        if not isinstance(self.record_every, int) or self.record_every < 1:
            raise ConfigError(f"record_every must be a whole number >= 1, got "
                              f"{self.record_every!r}")
        if not isinstance(self.initial.thrust, int | float | None) or (
                self.initial.thrust is not None and not math.isfinite(self.initial.thrust)):
            raise ConfigError(f"initial thrust must be a finite number of newtons, got "
                              f"{self.initial.thrust!r}")
        if (self.entry is DisturbanceEntry.LINEARIZED_INPUT
                and self.disturbance.has_roll_pitch_torque):
            raise ConfigError("entry 'linearized-input' has no channel for roll or pitch torque "
                              "disturbances; use entry 'force'")
        self._check_step()

    def _check_step(self) -> None:
        """Refuse a step at which RK4 is unstable on a linear part of the loop."""
        if self.uses_eso:
            for j in range(N_AXES):
                order, omega = self.eso.axis(j)
                if order and omega * self.dt >= RK4_REAL_STABILITY_LIMIT:
                    name = "omega_q" if j < 3 else "omega_psi"
                    raise ConfigError(observer_step_error(self.dt, omega, name))
        for j, kj in enumerate(self.gains.k):
            poles = closed_loop_poles(kj)
            if np.max(rk4_amplification(poles * self.dt)) >= 1.0:
                raise ConfigError(f"dt = {self.dt} s is too large for the state-feedback poles "
                                  f"{np.round(poles, 3).tolist()} of axis {j}: RK4 is unstable")

    def pack(self) -> np.ndarray:
        """The scenario record (a 0-d structured array) that the numerical core integrates."""
        sc = np.zeros((), dtype=cl.SCENARIO_DTYPE)
        sc["plant"] = self.plant.to_array()
        sc["model"] = self.model_params.to_array()
        for j, (kj, gj) in enumerate(zip(self.gains.k, self.gains.g, strict=True)):
            sc["k"][j, :len(kj)] = kj
            sc["g"][j] = gj
        sc["feedforward"] = int(self.reference_feedforward)
        sc["feedback"] = {Feedback.TRUE: cl.FEEDBACK_TRUE, Feedback.NOMINAL: cl.FEEDBACK_NOMINAL,
                          Feedback.ESTIMATED: cl.FEEDBACK_ESTIMATED}[self.feedback]
        sc["entry"] = {DisturbanceEntry.FORCE: cl.ENTRY_FORCE,
                       DisturbanceEntry.LINEARIZED_INPUT: cl.ENTRY_LINEARIZED}[self.entry]
        if self.uses_eso:
            for j in range(N_AXES):
                order, omega = self.eso.axis(j)
                if order:
                    sc["eso_order"][j] = order
                    sc["eso_beta"][j, :order] = eso_gains(order, omega)
                    sc["compensate"][j] = int(self.controller is Controller.SF_ESO)
        sc["dist_amp"], sc["dist_freq"], sc["dist_phase"], sc["dist_offset"] = (
            self.disturbance.pack())
        sc["ref_amp"], sc["ref_freq"], sc["ref_phase"], sc["ref_offset"] = self.reference.pack()
        sc["x0"] = self.initial.state(self.plant)
        sc["dt"] = self.dt
        sc["n_steps"] = self.n_steps
        if self.eso_init is EsoInit.TRUE:
            _set_true_eso_state(sc)
        return sc


def _set_true_eso_state(sc: np.ndarray) -> None:
    """Start the ESO at the true output derivatives and true lumped disturbance at t = 0.

    The lumped disturbance depends on the applied v, which depends on the estimate when the
    ESO compensates; a few fixed-point passes settle it (one suffices with an exact model).
    """
    z0 = cl.initial_z(sc[()])
    x0 = z0[cl.Z_PLANT:cl.Z_PLANT + N_STATES]
    force = np.zeros(3)
    force_dot = np.zeros(3)
    if sc["entry"] == cl.ENTRY_FORCE:
        args = (sc["dist_amp"], sc["dist_freq"], sc["dist_phase"], sc["dist_offset"], 0.0)
        force = eval_sines(*args, 0)[0:3]
        force_dot = eval_sines(*args, 1)[0:3]
    w = translational_derivatives(x0, force, force_dot, sc["plant"])
    for j in range(N_AXES):
        if sc["eso_order"][j]:
            r = RELATIVE_DEGREE[j]
            sc["eso0"][j, :r] = w[j, :r] if j < 3 else (x0[S.PSI], x0[S.DPSI])
    sig = np.zeros(cl.N_SIG)
    for _ in range(3):
        cl.record_signals(0.0, cl.initial_z(sc[()]), sc[()], sig)
        for j in range(N_AXES):
            if sc["eso_order"][j]:
                sc["eso0"][j, RELATIVE_DEGREE[j]] = sig[cl.SIG_DTRUE + j]
