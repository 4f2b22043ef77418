"""The closed loop as one right-hand side, and the RK4 driver that integrates it (numerical core).

This module is the single source of truth for the simulated system: plant (1)-(9), inner loop
(10), outer loop (27)/(29), ESO (17)-(18), disturbance and reference.  The compiled engine runs
:func:`integrate` as compiled code, the reference engine runs ``integrate.py_func`` (the same
source, interpreted), the solve_ivp engine hands :func:`closed_loop_rhs` to scipy, and the batch
engine runs :func:`integrate` for many scenarios in parallel.

A scenario is one record of :data:`SCENARIO_DTYPE`; the closed-loop state ``z`` is laid out as
described by the ``Z_*`` constants and the recorded signals by the ``SIG_*`` constants.  Those
constants are the only place that knows the layouts; :mod:`quadeso.result` names the pieces.

The hot path allocates nothing per step: :func:`integrate` creates one workspace record of
:data:`WORK_DTYPE` (RK4 stages and every intermediate of the right-hand side), and the ``*_into``
functions (:func:`control_law_into`, :func:`closed_loop_rhs_into`, :func:`store_signals`) write
into it.  The plain functions (:func:`closed_loop_rhs`, :func:`record_signals`) allocate a
fresh workspace and call the same ``*_into`` functions, so every engine evaluates the same
arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso._jit import jit, jit_inline, jit_parallel, prange
from quadeso.dynamics import (
    N_EULER,
    N_TRANSLATIONAL_DERIVATIVES,
    STATUS_DIVERGED,
    STATUS_NONFINITE,
    STATUS_OK,
    linearizing_input_into,
    output_highest_derivatives_into,
    plant_derivative_into,
    singularity,
    thrust_direction_into,
    translational_derivatives_into,
)
from quadeso.params import N_PARAMS
from quadeso.signals import MAX_TERMS, eval_planned_sines_into, plan_sines, sine_table_into
from quadeso.states import N_AXES, N_DIST_CHANNELS, N_STATES, N_TRANSLATIONAL, S

MAX_ESO_ORDER = 8
"""Largest ESO order per axis the packed representation holds."""

# Modes, as the integers the core sees (the Python API uses the enums of quadeso.config).
FEEDBACK_TRUE = 0
FEEDBACK_NOMINAL = 1
FEEDBACK_ESTIMATED = 2
ENTRY_FORCE = 0
ENTRY_LINEARIZED = 1
STATUS_NOT_RUN = -1
"""Status a batch reports for a scenario that an interruption left undone."""

SCENARIO_DTYPE = np.dtype([
    ("plant", "f8", (N_PARAMS,)),        # true physical parameters (quadeso.params layout)
    ("model", "f8", (N_PARAMS,)),        # parameters the inner loop believes
    ("k", "f8", (N_AXES, 4)),            # SF gains K_j on [q, q', q'', q'''] / [psi, psi']
    ("g", "f8", (N_AXES,)),              # SF feed-forward gains G_j
    ("feedforward", "i8"),               # 1: add K_j (derivatives of R) + R^(r) to (27)
    ("compensate", "i8", (N_AXES,)),     # 1: subtract the ESO's d_hat on this axis (29)
    ("feedback", "i8"),                  # FEEDBACK_* source of the states the SF uses
    ("entry", "i8"),                     # ENTRY_* where the disturbance enters
    ("eso_order", "i8", (N_AXES,)),      # 0: no ESO on this axis
    ("eso_beta", "f8", (N_AXES, MAX_ESO_ORDER)),
    ("dist_amp", "f8", (N_DIST_CHANNELS, MAX_TERMS)),
    ("dist_freq", "f8", (N_DIST_CHANNELS, MAX_TERMS)),
    ("dist_phase", "f8", (N_DIST_CHANNELS, MAX_TERMS)),
    ("dist_offset", "f8", (N_DIST_CHANNELS,)),
    ("ref_amp", "f8", (N_AXES, MAX_TERMS)),
    ("ref_freq", "f8", (N_AXES, MAX_TERMS)),
    ("ref_phase", "f8", (N_AXES, MAX_TERMS)),
    ("ref_offset", "f8", (N_AXES,)),
    ("x0", "f8", (N_STATES,)),
    ("eso0", "f8", (N_AXES, MAX_ESO_ORDER)),
    ("dt", "f8"),                        # RK4 step [s]
    ("n_steps", "i8"),                   # duration = n_steps * dt
])

RELATIVE_DEGREE = (4, 4, 4, 2)
OUTPUT_INDEX = (int(S.X), int(S.Y), int(S.Z), int(S.PSI))
MAX_REFERENCE_ORDER = max(RELATIVE_DEGREE)
"""Highest reference derivative the feed-forward uses, R_j^(r_j) with r_j <= 4."""

# Closed-loop state z.
Z_PLANT = 0
Z_ESO = N_STATES
Z_QUAD = Z_ESO + N_AXES * MAX_ESO_ORDER
QUAD_IAE, QUAD_ISE, QUAD_ITAE, QUAD_EFFORT = 0, 1, 2, 3
N_QUAD = 4
N_Z = Z_QUAD + N_QUAD * N_AXES

# Recorded signals, one row per stored grid point.
SIG_V = 0            # linearized input v actually applied (4)
SIG_UBAR = 4         # plant input u_bar (4)
SIG_DHAT = 8         # ESO disturbance estimate (4; zero where there is no ESO)
SIG_DTRUE = 12       # true lumped disturbance: highest output derivative minus v (4)
SIG_DIST = 16        # external disturbance channels (6)
SIG_REF = 22         # reference values (4)
N_SIG = 26

LINEARIZED_DIST_CHANNEL = (0, 1, 2, 5)
"""Disturbance channel (T_x, T_y, T_z, T_psi) added to each axis' v with ENTRY_LINEARIZED."""
YAW_TORQUE = 2
"""Index of the yaw torque T_psi among the three body torques (channels 3..5)."""

RK4_STAGES = 4
RK4_NODES = (0.0, 0.5, 0.5, 1.0)
"""Classical RK4: stage s is evaluated at t + RK4_NODES[s] dt (the Butcher nodes c_s)."""

POSITION_LIMIT = 1.0e4
"""A run is declared diverged when |x|, |y| or |z| exceeds this [m]."""
RATE_LIMIT = 1.0e4
"""... or when an Euler-angle rate exceeds this [rad/s]."""


WORK_DTYPE = np.dtype([
    # Integrator (written by integrate only).
    ("z", "f8", (N_Z,)),                 # state at the current grid point
    ("z_next", "f8", (N_Z,)),            # candidate state at the next grid point
    ("z_stage", "f8", (N_Z,)),           # state at which the next RK4 stage is evaluated
    ("k", "f8", (RK4_STAGES, N_Z)),      # RK4 stage derivatives k1..k4
    # Right-hand side; after control_law_into these describe its evaluation point (t, z).
    ("r3", "f8", (N_EULER,)),            # thrust direction of the plant state
    ("jac", "f8", (N_EULER, N_EULER)),   # its Jacobian in the Euler angles
    ("hess", "f8", (N_EULER, N_EULER, N_EULER)),  # its Hessian in the Euler angles
    ("signal_time", "f8"),               # time [s] dist, dist_dot and ref hold (NaN: none yet)
    ("dist_start", "i8", (N_DIST_CHANNELS + 1,)),          # sine plans (signals.plan_sines)
    ("dist_term", "i8", (N_DIST_CHANNELS * MAX_TERMS,)),
    ("dist_source", "i8", (N_DIST_CHANNELS * MAX_TERMS,)),
    ("ref_start", "i8", (N_AXES + 1,)),
    ("ref_term", "i8", (N_AXES * MAX_TERMS,)),
    ("ref_source", "i8", (N_AXES * MAX_TERMS,)),
    ("dist_sin", "f8", (N_DIST_CHANNELS * MAX_TERMS,)),  # sin / cos of each distinct
    ("dist_cos", "f8", (N_DIST_CHANNELS * MAX_TERMS,)),  # disturbance term at signal_time
    ("ref_sin", "f8", (N_AXES * MAX_TERMS,)),            # ... and reference term
    ("ref_cos", "f8", (N_AXES * MAX_TERMS,)),
    ("dist", "f8", (N_DIST_CHANNELS,)),  # disturbance channels
    ("dist_dot", "f8", (N_DIST_CHANNELS,)),   # their rates (only if the true feedback needs them)
    ("dist_ddot", "f8", (N_DIST_CHANNELS,)),  # their second derivatives (only store_signals)
    ("ref", "f8", (N_AXES, MAX_REFERENCE_ORDER + 1)),  # R_j^(k); orders not needed stay zero
    ("torque", "f8", (N_TRANSLATIONAL,)),      # torque on the plant with ENTRY_LINEARIZED [N m]
    ("no_force", "f8", (N_TRANSLATIONAL,)),    # always zero: what the undisturbed model assumes
    ("w", "f8", (N_AXES, N_TRANSLATIONAL_DERIVATIVES)),  # states the state feedback acts on
    ("v", "f8", (N_AXES,)),              # linearized input of the outer loop (recorded)
    ("v_in", "f8", (N_AXES,)),           # linearized input handed to the inner loop
    ("u_bar", "f8", (N_AXES,)),          # plant input (zero when Delta is singular)
    ("delta", "f8", (N_AXES, N_AXES)),   # decoupling matrix Delta of the model
    ("b", "f8", (N_AXES,)),              # drift b of the model
    ("dx", "f8", (N_STATES,)),           # plant state derivative (store_signals)
    ("top", "f8", (N_AXES,)),            # true highest output derivatives (store_signals)
])
"""Scratch memory of one run of one scenario: a record that :func:`new_workspace` allocates.

Views of a record's fields own no memory (numba keeps no reference count for them), so the hot
path passes around the record and its fields at no cost; whoever holds the array that
:func:`new_workspace` returned must keep it until the last use of such a view.  A workspace
belongs to the scenario it was made for: it holds the scenario's sine plans, and
``signal_time`` caches the time-dependent signals of the last time evaluated, which RK4 asks
for twice at ``t + dt/2`` (and again at the start of the next step whenever ``t + dt`` rounds to
the same number as ``(n + 1) dt``).
"""


@jit
def new_workspace(sc) -> np.ndarray:
    """A (1,)-array of :data:`WORK_DTYPE` for scenario ``sc``: zeroed, signal cache empty."""
    buffers = np.zeros(1, dtype=WORK_DTYPE)
    work = buffers[0]
    work["signal_time"] = math.nan
    plan_sines(sc["dist_amp"], sc["dist_freq"], sc["dist_phase"], work["dist_start"],
               work["dist_term"], work["dist_source"])
    plan_sines(sc["ref_amp"], sc["ref_freq"], sc["ref_phase"], work["ref_start"],
               work["ref_term"], work["ref_source"])
    return buffers


@jit_inline
def reference_derivatives_into(sc, work, max_order: int, out: np.ndarray) -> None:
    """Write R_j^(k) for axes j and k = 0..max_order into ``out`` (4, 5); other orders zero.

    ``work`` is the scenario's workspace record, holding the sine table of the reference at the
    time of interest (see :func:`time_signals_into`).
    """
    for k in range(MAX_REFERENCE_ORDER + 1):
        if k <= max_order:
            eval_planned_sines_into(sc["ref_amp"], sc["ref_freq"], sc["ref_offset"],
                                    work["ref_start"], work["ref_term"], work["ref_source"], k,
                                    work["ref_sin"], work["ref_cos"], out[:, k])
        else:
            out[:, k] = 0.0


@jit_inline
def disturbance_into(sc, work, order: int, out: np.ndarray) -> None:
    """Write the ``order``-th derivative of the six disturbance channels into ``out``.

    At the time of the disturbance sine table in ``work`` (see :func:`time_signals_into`).
    """
    eval_planned_sines_into(sc["dist_amp"], sc["dist_freq"], sc["dist_offset"],
                            work["dist_start"], work["dist_term"], work["dist_source"], order,
                            work["dist_sin"], work["dist_cos"], out)


@jit_inline
def time_signals_into(t: float, sc, work) -> None:
    """Evaluate the disturbance, its rate (if needed) and the reference at ``t`` into ``work``.

    ``work`` is the scenario's workspace record; nothing is done when it already holds time
    ``t`` (the signals depend on t only).
    """
    if work["signal_time"] == t:
        return
    sine_table_into(sc["dist_freq"], sc["dist_phase"], work["dist_start"], work["dist_term"],
                    work["dist_source"], t, work["dist_sin"], work["dist_cos"])
    sine_table_into(sc["ref_freq"], sc["ref_phase"], work["ref_start"], work["ref_term"],
                    work["ref_source"], t, work["ref_sin"], work["ref_cos"])
    dist = work["dist"]
    disturbance_into(sc, work, 0, dist)
    if sc["entry"] == ENTRY_FORCE:
        if sc["feedback"] == FEEDBACK_TRUE:
            disturbance_into(sc, work, 1, work["dist_dot"])
    else:
        # The yaw torque enters through v_psi instead; roll and pitch torques act as usual.
        torque = work["torque"]
        for i in range(N_TRANSLATIONAL):
            torque[i] = dist[N_TRANSLATIONAL + i]
        torque[YAW_TORQUE] = 0.0
    reference_derivatives_into(sc, work, MAX_REFERENCE_ORDER if sc["feedforward"] else 0,
                               work["ref"])
    work["signal_time"] = t


@jit_inline
def plant_disturbance(sc, work) -> tuple[np.ndarray, np.ndarray]:
    """Force (3,) [N] and torque (3,) [N m] acting on the plant, as views into ``work``.

    With ENTRY_FORCE these are the disturbance channels themselves; with ENTRY_LINEARIZED the
    force is zero and so is the yaw torque (both enter through v instead), see
    :func:`time_signals_into`.  Valid for the time ``work`` holds signals of.
    """
    if sc["entry"] == ENTRY_FORCE:
        dist = work["dist"]
        return dist[0:N_TRANSLATIONAL], dist[N_TRANSLATIONAL:N_DIST_CHANNELS]
    return work["no_force"][0:N_TRANSLATIONAL], work["torque"][0:N_TRANSLATIONAL]


@jit_inline
def control_law_into(t: float, z: np.ndarray, sc, work) -> int:
    """Outer loop, disturbance compensation and inner loop at (t, z), written into ``work``.

    ``work`` is a record of :data:`WORK_DTYPE`.  Writes the thrust direction (``r3``, ``jac``,
    ``hess``), the signals at ``t`` (see :func:`time_signals_into`), the feedback states
    ``w``, the applied linearized input ``v``, the inner loop's ``v_in`` and the plant input
    ``u_bar`` (zero when Delta is singular).

    Returns
    -------
    int
        STATUS_OK or a singularity code.
    """
    x = z[Z_PLANT:Z_PLANT + N_STATES]
    model = sc["model"]
    entry = sc["entry"]
    feedback = sc["feedback"]
    time_signals_into(t, sc, work)
    dist = work["dist"]
    ref = work["ref"]
    force, _ = plant_disturbance(sc, work)
    no_force = work["no_force"]
    r3, jac, hess = work["r3"], work["jac"], work["hess"]
    thrust_direction_into(x[S.PHI], x[S.THETA], x[S.PSI], r3, jac, hess)

    # States the state feedback acts on.
    w = work["w"]
    if feedback == FEEDBACK_TRUE:
        if entry == ENTRY_FORCE:
            translational_derivatives_into(x, force, work["dist_dot"], sc["plant"], r3, jac, w)
        else:
            translational_derivatives_into(x, no_force, no_force, sc["plant"], r3, jac, w)
    else:
        translational_derivatives_into(x, no_force, no_force, model, r3, jac, w)
    w[3, :] = 0.0
    w[3, 0] = x[S.PSI]
    w[3, 1] = x[S.DPSI]
    order = sc["eso_order"]
    if feedback == FEEDBACK_ESTIMATED:
        for j in range(N_AXES):
            if order[j] > 0:
                for i in range(RELATIVE_DEGREE[j]):
                    w[j, i] = z[Z_ESO + j * MAX_ESO_ORDER + i]

    k = sc["k"]
    g = sc["g"]
    compensate = sc["compensate"]
    ff = sc["feedforward"]
    v = work["v"]
    v_in = work["v_in"]
    for j in range(N_AXES):
        r = RELATIVE_DEGREE[j]
        vj = g[j] * ref[j, 0]
        for i in range(r):
            vj -= k[j, i] * w[j, i]
        if ff:
            vj += ref[j, r]
            for i in range(1, r):
                vj += k[j, i] * ref[j, i]
        if compensate[j]:
            vj -= z[Z_ESO + j * MAX_ESO_ORDER + r]
        v[j] = vj
        v_in[j] = vj + dist[LINEARIZED_DIST_CHANNEL[j]] if entry == ENTRY_LINEARIZED else vj

    status = singularity(x, model)
    if status != STATUS_OK:
        work["u_bar"][:] = 0.0
        return status
    linearizing_input_into(x, v_in, model, r3, jac, hess, work["delta"], work["b"], work["u_bar"])
    return status


@jit_inline
def closed_loop_rhs_into(t: float, z: np.ndarray, sc, work, dz: np.ndarray) -> int:
    """Write dz/dt of the whole closed loop into ``dz`` (N_Z,); return the status.

    ``work`` is a record of :data:`WORK_DTYPE`.  ``dz`` is all zero when the status is not
    STATUS_OK (the loop cannot be evaluated).
    """
    status = control_law_into(t, z, sc, work)
    if status != STATUS_OK:
        dz[:] = 0.0
        return status
    v = work["v"]
    ref = work["ref"]
    x = z[Z_PLANT:Z_PLANT + N_STATES]
    force, torque = plant_disturbance(sc, work)
    plant_derivative_into(x, work["u_bar"], force, torque, sc["plant"], work["r3"],
                          dz[Z_PLANT:Z_PLANT + N_STATES])

    order = sc["eso_order"]
    beta = sc["eso_beta"]
    for j in range(N_AXES):
        y = x[OUTPUT_INDEX[j]]
        n = order[j]
        base = Z_ESO + j * MAX_ESO_ORDER
        for i in range(MAX_ESO_ORDER):  # slots beyond the observer's order stay zero
            dz[base + i] = 0.0
        if n > 0:
            innov = z[base] - y
            for i in range(n - 1):
                dz[base + i] = z[base + i + 1] - beta[j, i] * innov
            dz[base + n - 1] = -beta[j, n - 1] * innov
            dz[base + RELATIVE_DEGREE[j] - 1] += v[j]
        e = ref[j, 0] - y
        dz[Z_QUAD + QUAD_IAE * N_AXES + j] = abs(e)
        dz[Z_QUAD + QUAD_ISE * N_AXES + j] = e * e
        dz[Z_QUAD + QUAD_ITAE * N_AXES + j] = t * abs(e)
        dz[Z_QUAD + QUAD_EFFORT * N_AXES + j] = v[j] * v[j]
    return STATUS_OK


@jit
def closed_loop_rhs(t: float, z: np.ndarray, sc):
    """dz/dt of the whole closed loop, and a status (STATUS_OK or why it cannot be evaluated)."""
    dz = np.zeros(N_Z)
    buffers = new_workspace(sc)
    status = closed_loop_rhs_into(t, z, sc, buffers[0], dz)
    return dz, status


@jit
def store_signals(t: float, z: np.ndarray, sc, work, status: int, out: np.ndarray) -> None:
    """Write the SIG_* signals at (t, z) into ``out``, right after ``control_law_into``.

    ``work`` (a record of :data:`WORK_DTYPE`) must hold the evaluation of
    :func:`control_law_into` at this (t, z), and ``status`` be what it returned.
    """
    v = work["v"]
    u_bar = work["u_bar"]
    dist = work["dist"]
    ref = work["ref"]
    out[:] = 0.0
    for j in range(N_AXES):
        out[SIG_V + j] = v[j]
        out[SIG_UBAR + j] = u_bar[j]
        out[SIG_REF + j] = ref[j, 0]
    for c in range(N_DIST_CHANNELS):
        out[SIG_DIST + c] = dist[c]
    for j in range(N_AXES):
        if sc["eso_order"][j] > 0:
            out[SIG_DHAT + j] = z[Z_ESO + j * MAX_ESO_ORDER + RELATIVE_DEGREE[j]]
    if status != STATUS_OK:
        for j in range(N_AXES):
            out[SIG_DTRUE + j] = math.nan
        return
    x = z[Z_PLANT:Z_PLANT + N_STATES]
    dx = work["dx"]
    force, torque = plant_disturbance(sc, work)
    plant_derivative_into(x, u_bar, force, torque, sc["plant"], work["r3"], dx)
    force_ddot = work["no_force"][0:N_TRANSLATIONAL]
    if sc["entry"] == ENTRY_FORCE:
        disturbance_into(sc, work, 2, work["dist_ddot"])
        force_ddot = work["dist_ddot"][0:N_TRANSLATIONAL]
    top = work["top"]
    output_highest_derivatives_into(x, dx, force_ddot, sc["plant"], work["r3"], work["jac"],
                                    work["hess"], top)
    for j in range(N_AXES):
        out[SIG_DTRUE + j] = top[j] - v[j]


@jit
def record_signals(t: float, z: np.ndarray, sc, out: np.ndarray) -> None:
    """Write the SIG_* signals at (t, z) into ``out`` (called only at stored grid points)."""
    buffers = new_workspace(sc)
    status = control_law_into(t, z, sc, buffers[0])
    store_signals(t, z, sc, buffers[0], status, out)


@jit
def initial_z(sc) -> np.ndarray:
    """Closed-loop state at t = 0 from the scenario's plant and ESO initial states."""
    z = np.zeros(N_Z)
    z[Z_PLANT:Z_PLANT + N_STATES] = sc["x0"]
    for j in range(N_AXES):
        for i in range(MAX_ESO_ORDER):
            z[Z_ESO + j * MAX_ESO_ORDER + i] = sc["eso0"][j, i]
    return z


@jit_inline
def divergence(z: np.ndarray) -> int:
    """STATUS_NONFINITE, STATUS_DIVERGED or STATUS_OK for a state after a step."""
    finite = True
    for i in range(N_Z):  # no early exit: the loop vectorizes
        finite &= math.isfinite(z[i])
    if not finite:
        return STATUS_NONFINITE
    for i in (S.X, S.Y, S.Z):
        if abs(z[Z_PLANT + i]) > POSITION_LIMIT:
            return STATUS_DIVERGED
    for i in (S.DPHI, S.DTHETA, S.DPSI):
        if abs(z[Z_PLANT + i]) > RATE_LIMIT:
            return STATUS_DIVERGED
    return STATUS_OK


@jit_inline
def rk4_stage_state(z: np.ndarray, h: float, k: np.ndarray, out: np.ndarray) -> None:
    """Write the state at which RK4 evaluates its next stage, ``z + h k``, into ``out``."""
    for i in range(N_Z):
        out[i] = z[i] + h * k[i]


@jit_inline
def rk4_update(z: np.ndarray, h_sixth: float, k: np.ndarray, out: np.ndarray) -> None:
    """Write the RK4 step ``z + (h/6) (k1 + 2 k2 + 2 k3 + k4)`` into ``out``; ``k`` is (4, N_Z)."""
    for i in range(N_Z):
        out[i] = z[i] + h_sixth * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])


@jit
def integrate(sc, stride: int, rec_z: np.ndarray, rec_sig: np.ndarray):
    """Fixed-step classical RK4 of the closed loop from t = 0 over ``sc['n_steps']`` steps.

    Parameters
    ----------
    sc : record of SCENARIO_DTYPE
    stride : int
        Store every ``stride``-th grid point into ``rec_z`` / ``rec_sig`` (0: store nothing).
    rec_z, rec_sig : ndarray
        Shapes (n_steps // stride + 1, N_Z) and (..., N_SIG) when stride > 0.

    Returns
    -------
    status : int
    steps_done : int
        Steps completed; the state reached is at t = steps_done * dt.
    n_stored : int
    z : ndarray (N_Z,)
        State at t = steps_done * dt (its Z_QUAD part holds the integrated metrics).
    max_abs_error : ndarray (4,)
        Largest |R_j - y_j| over the grid points reached.
    """
    dt = sc["dt"]
    n_steps = sc["n_steps"]
    # Every buffer of the run lives in one workspace record; the views below own no memory, so
    # `buffers` is read again at the single return to keep it alive for as long as they are used.
    buffers = new_workspace(sc)
    work = buffers[0]
    z, z_next, z_stage, k = work["z"], work["z_next"], work["z_stage"], work["k"]
    z[:] = initial_z(sc)
    max_err = np.zeros(N_AXES)
    n_stored = 0
    status = STATUS_OK
    steps_done = 0
    for n in range(n_steps + 1):
        steps_done = n
        t = n * dt
        status = closed_loop_rhs_into(t, z, sc, work, k[0])
        if status != STATUS_OK:
            break
        for j in range(N_AXES):
            e = k[0, Z_QUAD + QUAD_IAE * N_AXES + j]
            if e > max_err[j]:
                max_err[j] = e
        if stride > 0 and n % stride == 0:
            rec_z[n_stored, :] = z
            # work still holds the evaluation at (t, z) that produced k[0].
            store_signals(t, z, sc, work, status, rec_sig[n_stored])
            n_stored += 1
        if n == n_steps:
            break
        # Stages 2..4 at t + c_s dt and z + c_s dt k_(s-1).
        for s in range(1, RK4_STAGES):
            h = RK4_NODES[s] * dt
            rk4_stage_state(z, h, k[s - 1], z_stage)
            status = closed_loop_rhs_into(t + h, z_stage, sc, work, k[s])
            if status != STATUS_OK:
                break
        if status != STATUS_OK:
            break
        rk4_update(z, dt / 6.0, k, z_next)
        status = divergence(z_next)
        if status != STATUS_OK:
            break
        z[:] = z_next
    return status, steps_done, n_stored, buffers[0]["z"].copy(), max_err


@jit_parallel
def integrate_batch(scenarios, status: np.ndarray, steps_done: np.ndarray, z_final: np.ndarray,
                    max_err: np.ndarray) -> None:
    """Run :func:`integrate` for every scenario in parallel, keeping only end results."""
    empty_z = np.zeros((0, N_Z))
    empty_sig = np.zeros((0, N_SIG))
    for i in prange(scenarios.shape[0]):
        st, nd, _, z, me = integrate(scenarios[i], 0, empty_z, empty_sig)
        status[i] = st
        steps_done[i] = nd
        z_final[i, :] = z
        max_err[i, :] = me
