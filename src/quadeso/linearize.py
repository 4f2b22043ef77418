"""The closed loop of a scenario linearized at hover, from the compiled loop itself.

No controller declares anything for this: the loop any composition of blocks compiles to is
differentiated numerically, so a controller a user adds gets its linearization (and its
margins, :mod:`quadeso.margins`) with no new code.

**Trim.** The loop is linearized where it rests in a still hover: the scenario with its
reference held at its initial position and heading, no disturbance, no wind, no payload step,
no disturbance sources, and exact measurements (no noise, no sensor rates, no sensor errors:
a margin is a property of the loop, not of one noise draw).  Plant, actuation (the rotors'
mixer, limits and lag), controller, observer, execution, control rate and measurement delay
stay the scenario's.  That loop is flown for :data:`TRIM_DURATION` from the scenario's
initial state; the state it reaches is the trim, refused (:class:`TrimError`) unless the
loop flew and came to rest there (every |dz/dt| below :data:`TRIM_TOLERANCE`).

**Split.** The loop is cut into the *process* P (plant and actuation: input the command
``[thrust, tau_phi, tau_theta, tau_psi]`` the controller sends, output the plant's state,
which exact sensing measures) and the *controller* K (controller and observer: input the
measured plant state, output the command).  Every margin is a margin of the loop
``-K P`` (cut at the plant input) or ``-P K`` (cut at the measurement).

**Jacobians** are central differences with the step :data:`STEP` x max(1, |z_i|) on each
state and command:

* continuous execution: K from the loop's right-hand side ``kernel.evaluate`` (the derivative
  of the controller's and observer's states, and the command, against the plant's and their
  own states); P from ``kernel.held_derivative`` (plant and actuation with the command held);
* sampled execution: K from one control sample ``kernel.control_sample`` (the controller's and
  observer's states after the sample, and the command, against the plant's and their states
  before it), a discrete system at the control period h; P is the continuous process
  discretized exactly with zero-order hold over h (the matrix exponential); a measurement delay
  of d samples is a delay line z^-d on the measured state.

**Check.** In continuous execution the loop's own Jacobian is also taken, and P and K closed
on each other must give it back: :attr:`LoopModel.mismatch` is the largest difference
(relative to the largest entry), and a split that does not hold (a process that reads a
controller state other than through the command) is refused.

States that change nothing (a metric's integral, the rotors' time-at-limit counters) are left
out of P and K.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from quadeso.errors import QuadesoError
from quadeso.scenario import Execution, Scenario

if TYPE_CHECKING:
    import control

TRIM_DURATION = 20.0
"""Time the still hover is flown to reach its trim [s]."""

TRIM_TOLERANCE = 1e-6
"""Largest |dz/dt| at a trim (in the units of each state per second)."""

STEP = 1e-6
"""Relative step of the central differences (about the cube root of the float64 epsilon)."""

SPLIT_TOLERANCE = 1e-5
"""Largest relative difference between the loop's Jacobian and P and K closed on each other."""

COMMAND = ("thrust", "tau_phi", "tau_theta", "tau_psi")
"""Names of the command the controller sends: P's inputs, K's outputs."""


class TrimError(QuadesoError):
    """The still hover of a scenario has no trim to linearize at (it fails or drifts)."""


class UnstableLoopError(QuadesoError):
    """The linearized loop is unstable: it has no stability margins."""


@dataclass(frozen=True)
class LoopModel:
    """A scenario's loop at hover: process and controller as python-control systems.

    Attributes
    ----------
    scenario : Scenario
        The still hover that was trimmed (see the module).
    process : control.StateSpace
        P: command (4: :data:`COMMAND`) to measured plant state.  Discrete at the control period
        in sampled execution, with the measurement delay.
    controller : control.StateSpace
        K: measured plant state to command.
    outputs : tuple of str
        Names of the measured plant states (P's outputs, K's inputs).
    dt : float or None
        Control period [s] of the discrete systems; None in continuous execution.
    delay : int
        Measurement delay [samples] inside ``process``.
    trim_residual : float
        Largest |dz/dt| at the trim.
    mismatch : float
        Largest relative difference between the loop's Jacobian and P, K closed (continuous
        execution; NaN in sampled execution).
    """

    scenario: Scenario
    process: control.StateSpace
    controller: control.StateSpace
    outputs: tuple[str, ...]
    dt: float | None
    delay: int
    trim_residual: float
    mismatch: float

    @property
    def inputs(self) -> tuple[str, ...]:
        """Names of the command, P's inputs (:data:`COMMAND`)."""
        return COMMAND

    def loop_at_input(self) -> control.StateSpace:
        """L = -K P, the loop cut at the plant input (negative-feedback convention)."""
        return -(self.controller * self.process)

    def loop_at_output(self) -> control.StateSpace:
        """L = -P K, the loop cut at the measurement."""
        return -(self.process * self.controller)

    def closed_loop_poles(self) -> np.ndarray:
        """Poles of the closed loop (continuous: s-plane; sampled: z-plane)."""
        import control

        return control.feedback(self.loop_at_input(), np.eye(len(COMMAND))).poles()

    def stable(self) -> bool:
        """Whether the linearized closed loop is asymptotically stable."""
        poles = self.closed_loop_poles()
        if self.dt is None:
            return bool(np.all(poles.real < 0.0))
        return bool(np.all(np.abs(poles) < 1.0))


def still_hover(scenario: Scenario) -> Scenario:
    """The scenario's loop in a still hover at its initial position (see the module)."""
    from quadeso.disturbances import no_disturbance
    from quadeso.references import hover_reference

    return scenario.with_(
        reference=hover_reference(scenario.initial.position, scenario.initial.yaw),
        disturbance=no_disturbance(), wind=None, payload=None, sources=(), sensor_errors=(),
        sensors=None, duration=TRIM_DURATION, record=False)


def linearize(scenario: Scenario) -> LoopModel:
    """The loop of ``scenario`` linearized at its still hover (see the module).

    Raises :class:`TrimError` when the still hover does not come to rest, and
    :class:`quadeso.errors.ConfigError` for a scenario that does not build.
    """
    from quadeso.compose import composition, pack
    from quadeso.kernel.build import kernel_for

    sc = still_hover(scenario)
    kernel = kernel_for(composition(sc))
    packed = pack(sc, kernel)
    z, s = _trim(sc, kernel, packed)
    if sc.execution is Execution.SAMPLED:
        return _sampled(sc, kernel, packed, z, s)
    return _continuous(sc, kernel, packed, z)


def _trim(sc: Scenario, kernel, packed) -> tuple[np.ndarray, np.ndarray]:
    from quadeso.status import status_of
    from quadeso.watch import new_control

    code, steps, _, z, s, _, _ = kernel.integrate(
        *packed.args(), packed.z0, packed.s0, sc.dt, sc.n_steps, sc.steps_per_sample,
        sc.measurement_delay, 0, np.zeros((0, kernel.N_REC)), new_control(1), 0)
    status = status_of(code)
    if not status.ok:
        raise TrimError(f"{sc.label}: the still hover at {sc.initial.position} m does not "
                        f"fly: {status.message(steps * sc.dt)}; the loop has no trim to "
                        f"linearize at")
    return z, s


def _step(v: np.ndarray) -> np.ndarray:
    return STEP * np.maximum(1.0, np.abs(v))


def _jacobian(f, x0: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Central differences of the vector function ``f`` at ``x0`` along ``columns``."""
    h = _step(x0[columns])
    cols = []
    for j, hj in zip(columns, h, strict=True):
        up, down = x0.copy(), x0.copy()
        up[j] += hj
        down[j] -= hj
        cols.append((f(up) - f(down)) / (2.0 * hj))
    return np.stack(cols, axis=1)


def _command(sig: np.ndarray, kernel) -> np.ndarray:
    return sig[kernel.SIG_CMD:kernel.SIG_CMD + 4].copy()


def _process(sc: Scenario, kernel, packed, z: np.ndarray,
             cmd0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A_p, B_p): Jacobians of plant and actuation at ``z`` with the command ``cmd0`` held."""
    n_pa = kernel.NP + kernel.NA
    x0 = z[:n_pa].copy()
    held = _held(sc, kernel, packed)

    def f(x: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        zz = z.copy()
        zz[:n_pa] = x
        return held(zz, cmd)

    return (_jacobian(lambda x: f(x, cmd0), x0, np.arange(n_pa)),
            _jacobian(lambda c: f(x0, c), cmd0, np.arange(4)))


def _kept(a: np.ndarray, b: np.ndarray, c: np.ndarray, protect: int) -> np.ndarray:
    """Indices of the states that change something: those read by another state or an output.

    The first ``protect`` states (the plant's, which are measured) are always kept.
    """
    n = a.shape[0]
    keep = np.ones(n, dtype=bool)
    changed = True
    while changed:
        changed = False
        for j in range(protect, n):
            if not keep[j]:
                continue
            others = keep.copy()
            others[j] = False
            if not np.any(a[others, j]) and not np.any(c[:, j]):
                keep[j] = False
                changed = True
    return np.flatnonzero(keep)


def _continuous(sc: Scenario, kernel, packed, z: np.ndarray) -> LoopModel:
    import control

    args = packed.args()
    buf = kernel.scratch(*args[1:])
    t = sc.duration
    no_s = np.zeros(kernel.NS)
    n_loop = kernel.OQ  # plant | actuation | controller | estimator; metrics left out
    n_p, n_pa = kernel.NP, kernel.NP + kernel.NA
    sig = np.zeros(kernel.N_SIG)

    def loop(x: np.ndarray) -> np.ndarray:
        zz = z.copy()
        zz[:n_loop] = x
        dz, _ = kernel.evaluate(t, zz, no_s, *args, buf, sig)
        return np.concatenate([dz[:n_loop], _command(sig, kernel)])

    x0 = z[:n_loop].copy()
    rest = loop(x0)
    residual = float(np.max(np.abs(rest[:n_loop])))
    if not residual < TRIM_TOLERANCE:
        raise TrimError(f"{sc.label}: the still hover has not come to rest after "
                        f"{TRIM_DURATION:g} s (largest |dz/dt| {residual:.3g}); no trim")
    jac = _jacobian(loop, x0, np.arange(n_loop))
    a_cl, c_cmd = jac[:n_loop], jac[n_loop:]
    a_p, b_p = _process(sc, kernel, packed, z, rest[n_loop:])
    # K: controller and observer states, fed by the measured plant state.
    ce = np.arange(n_pa, n_loop)
    a_k, b_k = a_cl[np.ix_(ce, ce)], a_cl[np.ix_(ce, np.arange(n_p))]
    c_k, d_k = c_cmd[:, ce], c_cmd[:, :n_p]
    # The split must give the loop back: P and K closed on each other.
    closed = np.zeros_like(a_cl)
    closed[:n_pa, :n_pa] = a_p
    closed[:n_pa, :n_p] += b_p @ d_k
    closed[:n_pa, ce] = b_p @ c_k
    closed[np.ix_(ce, np.arange(n_p))] = b_k
    closed[np.ix_(ce, ce)] = a_k
    if np.any(a_cl[np.ix_(ce, np.arange(n_p, n_pa))]):
        raise TrimError(f"{sc.label}: the controller reads the actuation's state, which no "
                        f"sensor measures; the loop cannot be cut at the measurement")
    scale = max(1.0, float(np.max(np.abs(a_cl))))
    mismatch = float(np.max(np.abs(closed - a_cl))) / scale
    if mismatch > SPLIT_TOLERANCE:
        raise TrimError(f"{sc.label}: the loop is not plant and actuation driven by the "
                        f"command and a controller reading the plant's state (largest "
                        f"difference {mismatch:.3g}); it cannot be cut there")
    c_p = np.eye(n_pa)[:n_p]
    pk = _kept(a_p, b_p, c_p, n_p)
    kk = _kept(a_k, b_k, c_k, 0)
    process = control.ss(a_p[np.ix_(pk, pk)], b_p[pk], c_p[:, pk], np.zeros((n_p, 4)))
    controller = control.ss(a_k[np.ix_(kk, kk)], b_k[kk], c_k[:, kk], d_k)
    return LoopModel(scenario=sc, process=process, controller=controller,
                     outputs=_plant_names(kernel), dt=None, delay=0, trim_residual=residual,
                     mismatch=mismatch)


def _sampled(sc: Scenario, kernel, packed, z: np.ndarray, s: np.ndarray) -> LoopModel:
    import control

    args = packed.args()
    buf = kernel.scratch(*args[1:])
    n_p = kernel.NP
    h = sc.steps_per_sample * sc.dt
    t = sc.duration
    sig = np.zeros(kernel.N_SIG)
    n_s = kernel.NS

    def sample(x: np.ndarray) -> np.ndarray:
        zz = z.copy()
        zz[:n_p] = x[:n_p]
        s_next, _ = kernel.control_sample(t, zz, x[n_p:], h, *args, buf, sig)
        return np.concatenate([s_next, _command(sig, kernel)])

    x0 = np.concatenate([z[:n_p], s])
    rest = sample(x0)
    cmd0 = rest[n_s:]
    a_p, b_p = _process(sc, kernel, packed, z, cmd0)
    moving = _held(sc, kernel, packed)(z, cmd0)
    residual = float(max(np.max(np.abs(rest[:n_s] - s)) / h if n_s else 0.0,
                         np.max(np.abs(moving))))
    if not residual < TRIM_TOLERANCE:
        raise TrimError(f"{sc.label}: the still hover has not come to rest after "
                        f"{TRIM_DURATION:g} s (largest change per second {residual:.3g}); "
                        f"no trim")
    jac = _jacobian(sample, x0, np.arange(n_p + n_s))
    f_k, g_k = jac[:n_s], jac[n_s:]
    a_k, b_k = f_k[:, n_p:], f_k[:, :n_p]
    c_k, d_k = g_k[:, n_p:], g_k[:, :n_p]
    n_pa = a_p.shape[0]
    c_p = np.eye(n_pa)[:n_p]
    pk = _kept(a_p, b_p, c_p, n_p)
    continuous = control.ss(a_p[np.ix_(pk, pk)], b_p[pk], c_p[:, pk], np.zeros((n_p, 4)))
    process = control.c2d(continuous, h, method="zoh")
    if sc.measurement_delay:
        process = delay_line(n_p, sc.measurement_delay, h) * process
    kk = _kept(_shift(a_k), b_k, c_k, 0)
    controller = control.ss(a_k[np.ix_(kk, kk)], b_k[kk], c_k[:, kk], d_k, h)
    return LoopModel(scenario=sc, process=process, controller=controller,
                     outputs=_plant_names(kernel), dt=h, delay=sc.measurement_delay,
                     trim_residual=residual, mismatch=float("nan"))


def _shift(a: np.ndarray) -> np.ndarray:
    """A discrete state matrix as one whose zero entries mean "not read" (a - I's pattern)."""
    return a - np.eye(a.shape[0])


def _held(sc: Scenario, kernel, packed):
    """``f(z, cmd)``: d/dt of plant and actuation at ``z`` with the command ``cmd`` held.

    The parameters and the scratch record are made once, for every call.
    """
    args = packed.args()
    buf = kernel.scratch(*args[1:])
    out = np.zeros(kernel.NP + kernel.NA)

    def f(z: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        kernel.held_derivative(sc.duration, z, cmd, args[0], args[1], args[3], args[4], buf,
                               out)
        return out.copy()

    return f


def delay_line(n: int, d: int, dt: float) -> control.StateSpace:
    """z^-d I_n: ``n`` signals delayed by ``d`` samples of ``dt`` (a discrete system)."""
    import control

    if d == 0:
        return control.ss([], [], [], np.eye(n), dt)
    size = n * d
    a = np.zeros((size, size))
    a[n:, :-n] = np.eye(size - n)
    b = np.zeros((size, n))
    b[:n] = np.eye(n)
    c = np.zeros((n, size))
    c[:, -n:] = np.eye(n)
    return control.ss(a, b, c, np.zeros((n, n)), dt)


def _plant_names(kernel) -> tuple[str, ...]:
    return tuple(info.name for info in kernel.P.STATE)


__all__ = ["COMMAND", "STEP", "TRIM_DURATION", "TRIM_TOLERANCE", "LoopModel", "TrimError",
           "UnstableLoopError",
           "delay_line", "linearize", "still_hover"]
