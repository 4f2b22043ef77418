"""The closed loop as one right-hand side, and the RK4 driver that integrates it (numerical core).

This module is the single source of truth for the simulated system: plant (1)-(9), inner loop
(10), outer loop (27)/(29), ESO (17)-(18), disturbance and reference.  The compiled engine runs
:func:`integrate` as compiled code, the reference engine runs ``integrate.py_func`` (the same
source, interpreted), the solve_ivp engine hands :func:`closed_loop_rhs` to scipy, and the batch
engine runs :func:`integrate` for many scenarios in parallel.

A scenario is one record of :data:`SCENARIO_DTYPE`; the closed-loop state ``z`` is laid out as
described by the ``Z_*`` constants and the recorded signals by the ``SIG_*`` constants.  Those
constants are the only place that knows the layouts; :mod:`quadeso.result` names the pieces.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso._jit import jit, jit_parallel, prange
from quadeso.dynamics import (
    STATUS_DIVERGED,
    STATUS_NONFINITE,
    STATUS_OK,
    linearizing_input,
    output_highest_derivatives,
    plant_derivative,
    singularity,
    translational_derivatives,
)
from quadeso.params import N_PARAMS
from quadeso.signals import MAX_TERMS, eval_sines
from quadeso.states import N_AXES, N_DIST_CHANNELS, N_STATES, S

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

POSITION_LIMIT = 1.0e4
"""A run is declared diverged when |x|, |y| or |z| exceeds this [m]."""
RATE_LIMIT = 1.0e4
"""... or when an Euler-angle rate exceeds this [rad/s]."""


@jit
def reference_derivatives(sc, t: float, max_order: int) -> np.ndarray:
    """R_j^(k)(t) for axes j and k = 0..max_order; shape (4, 5), unused orders zero."""
    out = np.zeros((N_AXES, 5))
    for k in range(max_order + 1):
        out[:, k] = eval_sines(sc["ref_amp"], sc["ref_freq"], sc["ref_phase"],
                               sc["ref_offset"], t, k)
    return out


@jit
def control_law(t: float, z: np.ndarray, sc):
    """Outer loop, disturbance compensation and inner loop at (t, z).

    Returns
    -------
    v : (4,) linearized input applied; u_bar : (4,) plant input; force, torque : (3,) the
    physical disturbance acting on the plant; dist : (6,) disturbance channels;
    ref : (4, 5) reference derivatives; status : STATUS_OK or a singularity code.
    """
    x = z[Z_PLANT:Z_PLANT + N_STATES]
    model = sc["model"]
    entry = sc["entry"]
    dist = eval_sines(sc["dist_amp"], sc["dist_freq"], sc["dist_phase"], sc["dist_offset"], t, 0)
    force = np.zeros(3)
    torque = dist[3:6].copy()
    if entry == ENTRY_FORCE:
        force[:] = dist[0:3]
    else:
        torque[2] = 0.0
    ff = sc["feedforward"]
    ref = reference_derivatives(sc, t, 4 if ff else 0)

    # States the state feedback acts on.
    if sc["feedback"] == FEEDBACK_TRUE:
        if entry == ENTRY_FORCE:
            dist_dot = eval_sines(sc["dist_amp"], sc["dist_freq"], sc["dist_phase"],
                                  sc["dist_offset"], t, 1)
            wq = translational_derivatives(x, force, dist_dot[0:3], sc["plant"])
        else:
            wq = translational_derivatives(x, np.zeros(3), np.zeros(3), sc["plant"])
    else:
        wq = translational_derivatives(x, np.zeros(3), np.zeros(3), model)
    w = np.zeros((N_AXES, 4))
    w[0:3, :] = wq
    w[3, 0] = x[S.PSI]
    w[3, 1] = x[S.DPSI]
    order = sc["eso_order"]
    if sc["feedback"] == FEEDBACK_ESTIMATED:
        for j in range(N_AXES):
            if order[j] > 0:
                for i in range(RELATIVE_DEGREE[j]):
                    w[j, i] = z[Z_ESO + j * MAX_ESO_ORDER + i]

    k = sc["k"]
    g = sc["g"]
    v = np.empty(N_AXES)
    for j in range(N_AXES):
        r = RELATIVE_DEGREE[j]
        vj = g[j] * ref[j, 0]
        for i in range(r):
            vj -= k[j, i] * w[j, i]
        if ff:
            vj += ref[j, r]
            for i in range(1, r):
                vj += k[j, i] * ref[j, i]
        if sc["compensate"][j]:
            vj -= z[Z_ESO + j * MAX_ESO_ORDER + r]
        v[j] = vj

    status = singularity(x, model)
    if status != STATUS_OK:
        return v, np.zeros(4), force, torque, dist, ref, status
    v_in = v.copy()
    if entry == ENTRY_LINEARIZED:
        v_in[0] += dist[0]
        v_in[1] += dist[1]
        v_in[2] += dist[2]
        v_in[3] += dist[5]
    u_bar = linearizing_input(x, v_in, model)
    return v, u_bar, force, torque, dist, ref, status


@jit
def closed_loop_rhs(t: float, z: np.ndarray, sc):
    """dz/dt of the whole closed loop, and a status (STATUS_OK or why it cannot be evaluated)."""
    dz = np.zeros(N_Z)
    v, u_bar, force, torque, _, ref, status = control_law(t, z, sc)
    if status != STATUS_OK:
        return dz, status
    x = z[Z_PLANT:Z_PLANT + N_STATES]
    dz[Z_PLANT:Z_PLANT + N_STATES] = plant_derivative(x, u_bar, force, torque, sc["plant"])

    order = sc["eso_order"]
    beta = sc["eso_beta"]
    for j in range(N_AXES):
        y = x[OUTPUT_INDEX[j]]
        n = order[j]
        if n > 0:
            base = Z_ESO + j * MAX_ESO_ORDER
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
    return dz, STATUS_OK


@jit
def record_signals(t: float, z: np.ndarray, sc, out: np.ndarray) -> None:
    """Write the SIG_* signals at (t, z) into ``out`` (called only at stored grid points)."""
    v, u_bar, force, torque, dist, ref, status = control_law(t, z, sc)
    out[:] = 0.0
    out[SIG_V:SIG_V + 4] = v
    out[SIG_UBAR:SIG_UBAR + 4] = u_bar
    out[SIG_DIST:SIG_DIST + N_DIST_CHANNELS] = dist
    out[SIG_REF:SIG_REF + 4] = ref[:, 0]
    for j in range(N_AXES):
        if sc["eso_order"][j] > 0:
            out[SIG_DHAT + j] = z[Z_ESO + j * MAX_ESO_ORDER + RELATIVE_DEGREE[j]]
    if status != STATUS_OK:
        for j in range(N_AXES):
            out[SIG_DTRUE + j] = math.nan
        return
    x = z[Z_PLANT:Z_PLANT + N_STATES]
    dx = plant_derivative(x, u_bar, force, torque, sc["plant"])
    force_ddot = np.zeros(3)
    if sc["entry"] == ENTRY_FORCE:
        force_ddot[:] = eval_sines(sc["dist_amp"], sc["dist_freq"], sc["dist_phase"],
                                   sc["dist_offset"], t, 2)[0:3]
    top = output_highest_derivatives(x, dx, force_ddot, sc["plant"])
    for j in range(N_AXES):
        out[SIG_DTRUE + j] = top[j] - v[j]


@jit
def initial_z(sc) -> np.ndarray:
    """Closed-loop state at t = 0 from the scenario's plant and ESO initial states."""
    z = np.zeros(N_Z)
    z[Z_PLANT:Z_PLANT + N_STATES] = sc["x0"]
    for j in range(N_AXES):
        for i in range(MAX_ESO_ORDER):
            z[Z_ESO + j * MAX_ESO_ORDER + i] = sc["eso0"][j, i]
    return z


@jit
def divergence(z: np.ndarray) -> int:
    """STATUS_NONFINITE, STATUS_DIVERGED or STATUS_OK for a state after a step."""
    for i in range(N_Z):
        if not math.isfinite(z[i]):
            return STATUS_NONFINITE
    for i in (S.X, S.Y, S.Z):
        if abs(z[Z_PLANT + i]) > POSITION_LIMIT:
            return STATUS_DIVERGED
    for i in (S.DPHI, S.DTHETA, S.DPSI):
        if abs(z[Z_PLANT + i]) > RATE_LIMIT:
            return STATUS_DIVERGED
    return STATUS_OK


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
    z = initial_z(sc)
    max_err = np.zeros(N_AXES)
    n_stored = 0
    half = 0.5 * dt
    for n in range(n_steps + 1):
        t = n * dt
        k1, status = closed_loop_rhs(t, z, sc)
        if status != STATUS_OK:
            return status, n, n_stored, z, max_err
        for j in range(N_AXES):
            e = k1[Z_QUAD + QUAD_IAE * N_AXES + j]
            if e > max_err[j]:
                max_err[j] = e
        if stride > 0 and n % stride == 0:
            rec_z[n_stored, :] = z
            record_signals(t, z, sc, rec_sig[n_stored])
            n_stored += 1
        if n == n_steps:
            break
        k2, status = closed_loop_rhs(t + half, z + half * k1, sc)
        if status != STATUS_OK:
            return status, n, n_stored, z, max_err
        k3, status = closed_loop_rhs(t + half, z + half * k2, sc)
        if status != STATUS_OK:
            return status, n, n_stored, z, max_err
        k4, status = closed_loop_rhs(t + dt, z + dt * k3, sc)
        if status != STATUS_OK:
            return status, n, n_stored, z, max_err
        z_new = z + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        status = divergence(z_new)
        if status != STATUS_OK:
            return status, n, n_stored, z, max_err
        z = z_new
    return STATUS_OK, n_steps, n_stored, z, max_err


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
