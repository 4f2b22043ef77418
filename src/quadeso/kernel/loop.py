"""The compiled closed loop: one module, generated per composition of blocks.

Source of the compiled loop; :mod:`quadeso.kernel.build` fills in the blocks and writes it.

The loop in words (the ``SAMPLED`` constant is fixed when the source is generated, so numba
compiles only the branch of the chosen execution):

* continuous: at every RK4 stage, disturbance, reference, sensing, (the controller's chain
  state, for an estimator that reads it), estimator output, controller output, actuation, and
  the derivatives of plant, actuation, controller, estimator and metrics.  State z = [plant |
  actuation | controller | estimator | metrics].  The estimator starts (``E.start``) from the
  first evaluation's measurement.
* sampled: every ``n_sub`` steps (one control period h = n_sub dt), sensing (kept ``delay``
  samples in a ring buffer), (chain state,) estimator output (started at the first sample),
  controller output, then the controller and the estimator advance their own discrete states
  over h; in between, RK4 integrates plant, actuation and metrics with the command held
  (zero-order hold).  z = [plant | actuation | metrics], s = [controller | estimator].

Nothing here knows a block's layout: sizes come from the blocks' N_STATE, the bus carries the
signals of the fixed interface (see :mod:`quadeso.blocks`).

The blocks' functions are inlined (numba ``inline="always"``) into the two big pieces of the
loop, the continuous right-hand side ``rhs_into`` and the control sample ``sample_into``;
those two are compiled as functions of their own and called from :func:`integrate`.  Inlining
them too made the first compile of the paper's loop about 1.7 times longer (numba copies
the inlined code's IR once per block, which grows with the square of its size), and calling
them costs the 50 s paper run about 20 % of its 14 ms.

This file is the loop itself, linted and tested like any module; it runs the paper's
composition as it stands.  :mod:`quadeso.kernel.build` writes a copy per composition whose
lines between the composition markers name that composition's blocks, and numba compiles and
caches that copy.
"""

import math

import numpy as np

from quadeso import status as st
from quadeso._jit import jit, jit_inline

# isort: off
# BEGIN COMPOSITION (quadeso.kernel.build writes these lines for each composition)
import quadeso.blocks.plant as P
import quadeso.blocks.actuation as A
import quadeso.blocks.sensing as SN
import quadeso.blocks.disturbance as D
import quadeso.blocks.reference as R
import quadeso.blocks.estimation as E
import quadeso.blocks.control.dfl as C
import quadeso.blocks.metrics as M
import quadeso.blocks.source_none as S0
import quadeso.blocks.source_none as S1
import quadeso.blocks.sensor_error_none as SE0
import quadeso.blocks.sensor_error_none as SE1

SAMPLED = False
# END COMPOSITION
# isort: on

SOURCES = not (S0.NULL and S1.NULL)
"""Whether a source slot holds a source (a constant: without one, no sum is compiled)."""
CHAIN = E.NEEDS_CHAIN
"""Whether the estimator reads the controller's chain state (a constant: numba compiles the
call only for such an estimator)."""

PD_DTYPE = np.dtype([("base", D.PARAMS_DTYPE), ("s0", S0.PARAMS_DTYPE),
                     ("s1", S1.PARAMS_DTYPE)])
"""Parameters of the disturbance: the disturbance block's and each source slot's."""
WD_DTYPE = np.dtype([("base", D.WORK_DTYPE), ("s0", S0.WORK_DTYPE), ("s1", S1.WORK_DTYPE)])
PS_DTYPE = np.dtype([("base", SN.PARAMS_DTYPE), ("e0", SE0.PARAMS_DTYPE),
                     ("e1", SE1.PARAMS_DTYPE)])
"""Parameters of the measurement: the sensing block's and each sensor-error slot's."""
WS_DTYPE = np.dtype([("base", SN.WORK_DTYPE), ("e0", SE0.WORK_DTYPE), ("e1", SE1.WORK_DTYPE)])

NP = P.N_STATE
NA = A.N_STATE
NC = C.N_STATE
NE = E.N_STATE
NQ = M.N_STATE
OA = NP
if SAMPLED:
    OC = 0
    OE = NC
    OQ = NP + NA
    NS = NC + NE
else:
    OC = NP + NA
    OE = OC + NC
    OQ = OE + NE
    NS = 0
NZ = OQ + NQ
NO = SN.N_ORACLE
NT = P.N_ATTITUDE
NM = NP + NT + NO + 4
NAUX = C.N_AUX
NREF = R.MAX_ORDER + 1

BUS_DTYPE = np.dtype([
    ("force", "f8", (3,)), ("torque", "f8", (3,)), ("v_dist", "f8", (4,)),
    ("force_dot", "f8", (3,)), ("ref", "f8", (4, NREF)), ("att", "f8", (P.N_ATTITUDE,)),
    ("xm", "f8", (NP,)), ("att_m", "f8", (P.N_ATTITUDE,)),
    ("oracle", "f8", (NO,)), ("y", "f8", (4,)), ("y_true", "f8", (4,)),
    ("w_hat", "f8", (4, 4)), ("d_hat", "f8", (4,)), ("has", "f8", (4,)),
    ("cmd", "f8", (4,)), ("v", "f8", (4,)), ("aux", "f8", (NAUX,)), ("u", "f8", (4,)),
    ("u_lim", "f8", (4,)), ("v_app", "f8", (4,)), ("wind", "f8", (3,)),
    ("fresh", "f8", (4,)), ("chain", "f8", (4, 4)),
    ("d_force", "f8", (3,)), ("d_torque", "f8", (3,)), ("d_force_dot", "f8", (3,)),
])

SIG_U = 0
SIG_CMD = SIG_U + 4
SIG_V = SIG_CMD + 4
SIG_AUX = SIG_V + 4
SIG_DHAT = SIG_AUX + NAUX
SIG_FORCE = SIG_DHAT + 4
SIG_TORQUE = SIG_FORCE + 3
SIG_VDIST = SIG_TORQUE + 3
SIG_REF = SIG_VDIST + 4
SIG_Y = SIG_REF + 4
SIG_ULIM = SIG_Y + 4
SIG_WIND = SIG_ULIM + 4
N_SIG = SIG_WIND + 3
REC_S = NZ
"""Column of s in a recorded row, which is [z | s | signals]."""
REC_SIG = NZ + NS
"""Column of the signals in a recorded row."""
N_REC = REC_SIG + N_SIG
"""Columns of a recorded row."""

RK4_NODES = (0.0, 0.5, 0.5, 1.0)
SMALLEST_NORMAL = 2.2250738585072014e-308
"""Smallest positive normal float64; smaller state values are stored as zero."""
CHECK_MASK = 1023
"""Steps between two looks at the stop request, minus one: 1024 steps, about a millisecond of
compiled loop."""



SCRATCH_DTYPE = np.dtype([
    ("bus", BUS_DTYPE), ("wa", A.WORK_DTYPE), ("ws", WS_DTYPE), ("wd", WD_DTYPE),
    ("wr", R.WORK_DTYPE), ("we", E.WORK_DTYPE), ("wc", C.WORK_DTYPE),
    ("z", "f8", (NZ,)), ("z_next", "f8", (NZ,)), ("z_stage", "f8", (NZ,)), ("k", "f8", (4, NZ)),
    ("s", "f8", (NS,)),
])
"""All scratch memory of one run in one record: the bus, every block's work record and the
integrator's arrays.  Being fields of one allocation at fixed offsets, they are known not to
overlap, so the compiled loop keeps values in registers across the blocks' stores (separate
allocations cost about twice the time per step); and views of record fields carry no
reference count."""


@jit_inline
def disturb(t, x, pd, wd, bus):
    """The disturbance block's outputs on the bus, plus what each source slot adds.

    With sources, the block writes into its own bus fields (it may keep them while the time
    does not change) and the sum is formed at every call.
    """
    if not SOURCES:
        D.evaluate(t, x, pd["base"], wd["base"], bus["force"], bus["torque"], bus["v_dist"],
                   bus["force_dot"], bus["wind"])
        return
    D.evaluate(t, x, pd["base"], wd["base"], bus["d_force"], bus["d_torque"], bus["v_dist"],
               bus["d_force_dot"], bus["wind"])
    force, torque, force_dot = bus["force"], bus["torque"], bus["force_dot"]
    for i in range(3):
        force[i] = bus["d_force"][i]
        torque[i] = bus["d_torque"][i]
        force_dot[i] = bus["d_force_dot"][i]
    S0.add(t, x, pd["s0"], wd["s0"], force, torque, force_dot)
    S1.add(t, x, pd["s1"], wd["s1"], force, torque, force_dot)


@jit_inline
def measure(t, x, pp, ps, ws, bus, xm, att_m, oracle, fresh):
    """The sensing block's measurement, then each sensor-error slot applied to it."""
    SN.measure(t, x, bus["att"], bus["force"], bus["force_dot"], pp, ps["base"], ws["base"], xm,
               att_m, oracle, fresh)
    SE0.apply(t, ps["e0"], ws["e0"], xm, att_m)
    SE1.apply(t, ps["e1"], ws["e1"], xm, att_m)


@jit_inline
def new_scratch(pa, ps, pd, pr, pe, pc):
    """The (1,)-array of SCRATCH_DTYPE for one run, each block's work prepared."""
    buf = np.zeros(1, dtype=SCRATCH_DTYPE)
    w = buf[0]
    A.init_work(pa, w["wa"])
    SN.init_work(ps["base"], w["ws"]["base"])
    SE0.init_work(ps["e0"], w["ws"]["e0"])
    SE1.init_work(ps["e1"], w["ws"]["e1"])
    D.init_work(pd["base"], w["wd"]["base"])
    S0.init_work(pd["s0"], w["wd"]["s0"])
    S1.init_work(pd["s1"], w["wd"]["s1"])
    R.init_work(pr, w["wr"])
    E.init_work(pe, w["we"])
    C.init_work(pc, w["wc"])
    return buf


@jit
def rhs_into(t, z, pp, pa, ps, pd, pr, pe, pc, wa, ws, wd, wr, we, wc, bus, dz, first):
    """Continuous execution: dz/dt of the whole loop; returns the status.

    ``first``: the first evaluation of the run, at which the estimator starts from the first
    measurement (``E.start`` writes its state in ``z``).
    """
    x = z[0:NP]
    xa = z[OA:OA + NA]
    xc = z[OC:OC + NC]
    xe = z[OE:OE + NE]
    P.attitude(x, bus["att"])
    disturb(t, x, pd, wd, bus)
    R.evaluate(t, pr, wr, bus["ref"])
    measure(t, x, pp, ps, ws, bus, bus["xm"], bus["att_m"], bus["oracle"], bus["fresh"])
    P.outputs(bus["xm"], bus["y"])
    if CHAIN:
        C.chain(t, xc, bus["xm"], bus["att_m"], bus["oracle"], pc, wc, bus["chain"])
    if first:
        E.start(xe, bus["y"], bus["chain"], pe)
    E.output(xe, bus["chain"], pe, bus["w_hat"], bus["d_hat"], bus["has"])
    status = C.output(t, xc, bus["xm"], bus["att_m"], bus["oracle"], bus["w_hat"],
                      bus["d_hat"], bus["has"], bus["ref"], bus["v_dist"], pc, wc, bus["cmd"],
                      bus["v"], bus["aux"])
    if status != st.OK:
        dz[:] = 0.0
        return status
    A.limited(bus["cmd"], pa, wa, bus["u_lim"])
    C.applied(xc, bus["cmd"], bus["u_lim"], bus["v"], pc, wc, bus["v_app"])
    A.output(xa, bus["cmd"], pa, wa, bus["u"])
    P.derivative(t, x, bus["att"], bus["u"], bus["force"], bus["torque"], pp, dz[0:NP])
    A.derivative(xa, bus["cmd"], pa, wa, dz[OA:OA + NA])
    C.derivative(xc, pc, wc, dz[OC:OC + NC])
    E.derivative(t, xe, bus["y"], bus["chain"], bus["v_app"], bus["fresh"], pe,
                 dz[OE:OE + NE])
    P.outputs(x, bus["y_true"])
    M.derivative(t, bus["y_true"], bus["ref"], bus["v"], bus["u"][0], P.weight(t, pp),
                 dz[OQ:OQ + NQ])
    return st.OK


@jit_inline
def plant_rhs_into(t, z, pp, pa, pd, pr, wa, wd, wr, bus, dz):
    """Sampled execution: dz/dt of plant, actuation and metrics with the held command."""
    x = z[0:NP]
    xa = z[OA:OA + NA]
    P.attitude(x, bus["att"])
    disturb(t, x, pd, wd, bus)
    R.evaluate(t, pr, wr, bus["ref"])
    A.output(xa, bus["cmd"], pa, wa, bus["u"])
    P.derivative(t, x, bus["att"], bus["u"], bus["force"], bus["torque"], pp, dz[0:NP])
    A.derivative(xa, bus["cmd"], pa, wa, dz[OA:OA + NA])
    P.outputs(x, bus["y_true"])
    M.derivative(t, bus["y_true"], bus["ref"], bus["v"], bus["u"][0], P.weight(t, pp),
                 dz[OQ:OQ + NQ])
    return st.OK


@jit
def sample_into(t, z, s, k, delay, h, pp, pa, ps, pd, pr, pe, pc, wa, ws, wd, wr, we, wc,
                bus, hist):
    """Sampled execution: the k-th control sample at time t; returns the status."""
    x = z[0:NP]
    P.attitude(x, bus["att"])
    disturb(t, x, pd, wd, bus)
    R.evaluate(t, pr, wr, bus["ref"])
    depth = delay + 1
    row = k % depth
    measure(t, x, pp, ps, ws, bus, hist[row, 0:NP], hist[row, NP:NP + NT],
            hist[row, NP + NT:NP + NT + NO], hist[row, NP + NT + NO:NM])
    if k == 0:
        for i in range(1, depth):
            copy_into(hist[i], hist[0])
    use = (k + 1) % depth
    xm = hist[use, 0:NP]
    att_m = hist[use, NP:NP + NT]
    oracle = hist[use, NP + NT:NP + NT + NO]
    fresh = hist[use, NP + NT + NO:NM]
    return controller_step(t, k == 0, xm, att_m, oracle, fresh, bus["ref"], bus["v_dist"],
                           s[OC:OC + NC], s[OE:OE + NE], h, pa, pe, pc, wa, we, wc, bus)


@jit_inline
def controller_step(t, first, xm, att_m, oracle, fresh, ref, v_dist, xc, xe, h, pa, pe, pc, wa,
                    we, wc, bus):
    """One control sample of controller and estimator at time t; returns the status.

    From the measurement (``xm``, ``att_m``, ``oracle``, ``fresh``), the reference ``ref``
    and the disturbance on the linearized input ``v_dist``: the estimator's output, the
    command (``bus["cmd"]``), the actuation's limits of it, and the advance of the
    controller's state ``xc`` and the estimator's ``xe`` over the control period ``h``
    (``first``: the first sample, at which the estimator starts from the measurement).
    This is the function ``quadeso export`` translates into the C ``step``.
    """
    P.outputs(xm, bus["y"])
    if CHAIN:
        C.chain(t, xc, xm, att_m, oracle, pc, wc, bus["chain"])
    if first:
        E.start(xe, bus["y"], bus["chain"], pe)
    E.output(xe, bus["chain"], pe, bus["w_hat"], bus["d_hat"], bus["has"])
    status = C.output(t, xc, xm, att_m, oracle, bus["w_hat"], bus["d_hat"], bus["has"], ref,
                      v_dist, pc, wc, bus["cmd"], bus["v"], bus["aux"])
    if status != st.OK:
        return status
    A.limited(bus["cmd"], pa, wa, bus["u_lim"])
    C.applied(xc, bus["cmd"], bus["u_lim"], bus["v"], pc, wc, bus["v_app"])
    E.advance(t, xe, bus["y"], bus["chain"], bus["v_app"], fresh, pe, we)
    C.advance(xc, pc, wc, h)
    return st.OK


@jit_inline
def store_signals(bus, out, row, col):
    """Write the recorded signals of the bus into ``out[row, col:col + N_SIG]``.

    Indexed stores into the caller's 2-d array, not into a view of its row: a view would
    take and release a reference at every recorded step.
    """
    for i in range(4):
        out[row, col + SIG_U + i] = bus["u"][i]
        out[row, col + SIG_CMD + i] = bus["cmd"][i]
        out[row, col + SIG_V + i] = bus["v"][i]
        out[row, col + SIG_DHAT + i] = bus["d_hat"][i]
        out[row, col + SIG_VDIST + i] = bus["v_dist"][i]
        out[row, col + SIG_REF + i] = bus["ref"][i, 0]
        out[row, col + SIG_Y + i] = bus["y"][i]
        out[row, col + SIG_ULIM + i] = bus["u_lim"][i]
    for i in range(NAUX):
        out[row, col + SIG_AUX + i] = bus["aux"][i]
    for i in range(3):
        out[row, col + SIG_FORCE + i] = bus["force"][i]
        out[row, col + SIG_TORQUE + i] = bus["torque"][i]
        out[row, col + SIG_WIND + i] = bus["wind"][i]


@jit_inline
def store_row(z, s, bus, rec, row):
    """Write the recorded row [z | s | signals] into ``rec[row]`` (see :data:`N_REC`)."""
    for i in range(NZ):
        rec[row, i] = z[i]
    for i in range(NS):
        rec[row, REC_S + i] = s[i]
    store_signals(bus, rec, row, REC_SIG)


@jit_inline
def copy_into(dst, src):
    """dst[:] = src for 1-d arrays of equal length, as a loop.

    A slice assignment would compile numba's shape-mismatch error machinery (string
    formatting) into the loop, seconds of compile time for nothing.
    """
    for i in range(src.shape[0]):
        dst[i] = src[i]


@jit_inline
def nonfinite(a):
    """Whether any entry of ``a`` is inf or NaN."""
    finite = True
    for i in range(a.shape[0]):  # no early exit: the loop vectorizes
        finite &= math.isfinite(a[i])
    return not finite


@jit
def integrate(pp1, pa1, ps1, pd1, pr1, pe1, pc1, z0, s0, dt, n_steps, n_sub, delay, stride,
              rec, control, slot, check_mask=CHECK_MASK):
    """Fixed-step classical RK4 of the loop from t = 0 over ``n_steps`` steps of ``dt``.

    Each block's parameters come as a (1,)-array of its record (numba unboxes an array much
    faster than a numpy.void record, and a batch passes views of its arrays).  A block that
    draws random numbers seeds its own generator from the seed in its parameters
    (:mod:`quadeso.rng`), so a scenario gives the same run in any thread and any batch.

    Stores every ``stride``-th grid point as a row [z | s | signals] of ``rec`` (n, N_REC)
    when stride > 0 (the rows after the last one stored are not written).  Every
    ``check_mask + 1`` steps (a power of two) it writes the steps done into
    ``control[1 + slot]`` and stops with status INTERRUPTED when ``control[0]`` is non-zero
    (another thread watches both).  Returns (status, steps done,
    points stored, final z, final s, largest |R - y| per axis on the grid, largest tilt on the
    grid [rad]).
    """
    pp, pa, ps, pd, pr, pe, pc = pp1[0], pa1[0], ps1[0], pd1[0], pr1[0], pe1[0], pc1[0]
    # The record views below own no memory: ``buf`` is read again at the return, which keeps
    # the allocation alive for as long as they are used.
    buf = new_scratch(pa, ps, pd, pr, pe, pc)
    w = buf[0]
    wa, ws, wd, wr, we, wc, bus = w["wa"], w["ws"], w["wd"], w["wr"], w["we"], w["wc"], w["bus"]
    z, z_next, z_stage, k, s = w["z"], w["z_next"], w["z_stage"], w["k"], w["s"]
    copy_into(z, z0)
    copy_into(s, s0)
    hist = np.zeros((delay + 1, NM))
    max_err = np.zeros(4)
    max_tilt = 0.0
    h_sample = n_sub * dt
    n_stored = 0
    status = st.OK
    steps_done = 0
    # An int64 from the start: a literal 0 would have numba compile sample_into twice, for
    # the literal and for int64 (half of a sampled loop's compile time).
    k_sample = np.int64(0)
    for n in range(n_steps + 1):
        steps_done = n
        if n & check_mask == 0:
            control[1 + slot] = n
            if control[0] != 0:
                status = st.INTERRUPTED
                break
        t = n * dt
        D.begin_step(t, pd["base"], wd["base"])
        R.begin_step(t, pr, wr)
        if SAMPLED and n % n_sub == 0 and n < n_steps:
            status = sample_into(t, z, s, k_sample, delay, h_sample, pp, pa, ps, pd, pr, pe, pc,
                                 wa, ws, wd, wr, we, wc, bus, hist)
            k_sample += 1
            if status != st.OK:
                break
        last = n == n_steps
        # One call site of the right-hand side for the four RK4 stages keeps the compiled
        # loop small: stage 0 is evaluated at (t, z), stage s at t + c_s dt, z + c_s dt k_s-1.
        for stage in range(4):
            h = RK4_NODES[stage] * dt
            if stage == 0:
                copy_into(z_stage, z)
            else:
                for i in range(NZ):
                    z_stage[i] = z[i] + h * k[stage - 1, i]
            if SAMPLED:
                status = plant_rhs_into(t + h, z_stage, pp, pa, pd, pr, wa, wd, wr, bus,
                                        k[stage])
            else:
                first = n == 0 and stage == 0
                status = rhs_into(t + h, z_stage, pp, pa, ps, pd, pr, pe, pc, wa, ws, wd, wr, we,
                                  wc, bus, k[stage], first)
                if first:
                    copy_into(z, z_stage)  # the estimator's start, written by rhs_into
            if status != st.OK:
                break
            if stage == 0:
                for j in range(4):
                    e = abs(bus["ref"][j, 0] - bus["y_true"][j])
                    if e > max_err[j]:
                        max_err[j] = e
                max_tilt = max(max_tilt, P.tilt(bus["att"]))
                if stride > 0 and n % stride == 0:
                    store_row(z, s, bus, rec, n_stored)
                    n_stored += 1
                if last:
                    break
        if status != st.OK or last:
            break
        h_sixth = dt / 6.0
        for i in range(NZ):
            v = z[i] + h_sixth * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
            # Flush subnormal numbers to zero, as the processor's flush-to-zero mode would: a
            # state decaying towards zero (the yaw after a few hundred seconds) otherwise
            # enters the subnormal range, where every operation on it is many times slower.
            z_next[i] = v if abs(v) >= SMALLEST_NORMAL else 0.0
        if nonfinite(z_next) or nonfinite(s):
            status = st.NONFINITE
            break
        status = P.divergence(z_next[0:NP])
        if status != st.OK:
            break
        copy_into(z, z_next)
    control[1 + slot] = steps_done
    return (status, steps_done, n_stored, buf[0]["z"].copy(), buf[0]["s"].copy(), max_err,
            max_tilt)


@jit
def integrate_many(pp, pa, ps, pd, pr, pe, pc, z0, s0, dt, n_steps, n_sub, delay, first, step,
                   control, status, steps, z_end, max_err, max_tilt):
    """Run scenarios ``first``, ``first + step``, ... of a batch's packed arrays in turn.

    A worker thread of a batch calls this once for its share of a group of packed scenarios:
    the whole share runs without the GIL, so the threads do not wait on Python between
    scenarios.  Parameters are (m,)-arrays of each block's
    records, ``z0`` (m, NZ), ``s0`` (m, NS), and per scenario ``dt``, ``n_steps``,
    ``n_sub``, ``delay`` (m,).  Scenario i runs as :func:`integrate` with no time series,
    reports its steps done in ``control[1 + i]`` and stops at the stop request
    ``control[0]``; its status, steps done, final z, largest |R - y| per axis and largest
    tilt go into ``status[i]``, ``steps[i]``, ``z_end[i]``, ``max_err[i]``, ``max_tilt[i]``.
    Scenarios the stop request met before they started are left as they were.
    """
    rec = np.zeros((0, N_REC))
    no_stride = np.int64(0)
    for i in range(first, dt.shape[0], step):
        if control[0] != 0:
            break
        code, done, _, zf, _, err, tilt = integrate(
            pp[i:i + 1], pa[i:i + 1], ps[i:i + 1], pd[i:i + 1], pr[i:i + 1], pe[i:i + 1],
            pc[i:i + 1], z0[i], s0[i], dt[i], n_steps[i], n_sub[i], delay[i], no_stride, rec,
            control, i)
        status[i] = code
        steps[i] = done
        copy_into(z_end[i], zf)
        copy_into(max_err[i], err)
        max_tilt[i] = tilt


# Entry points called from Python take each block's parameters as a (1,)-array of its record,
# as :func:`integrate` does.


@jit
def scratch(pa, ps, pd, pr, pe, pc):
    """:func:`new_scratch` with (1,)-arrays of parameter records."""
    return new_scratch(pa[0], ps[0], pd[0], pr[0], pe[0], pc[0])


@jit
def started(z0, pp, pa, ps, pd, pr, pe, pc):
    """Continuous execution: ``z0`` after the estimator's start from the first measurement.

    What :func:`integrate` does at its first evaluation, for integrators outside the kernel
    (solve_ivp); parameters as in :func:`integrate`.
    """
    buf = new_scratch(pa[0], ps[0], pd[0], pr[0], pe[0], pc[0])
    w = buf[0]
    D.begin_step(0.0, pd[0]["base"], w["wd"]["base"])
    R.begin_step(0.0, pr[0], w["wr"])
    z = w["z_stage"]
    copy_into(z, z0)
    rhs_into(0.0, z, pp[0], pa[0], ps[0], pd[0], pr[0], pe[0], pc[0], w["wa"], w["ws"], w["wd"],
             w["wr"], w["we"], w["wc"], w["bus"], w["k"][0], np.bool_(True))
    return buf[0]["z_stage"].copy()


# The evaluations below pass the compiled pieces arguments of the types integrate passes
# (record fields, non-literal numbers), so that they reuse its compiled rhs_into and
# sample_into instead of compiling them again.


@jit
def evaluate_sampled(t, z, s, pp, pa, ps, pd, pr, pe, pc, buf, out):
    """:func:`evaluate` of sampled execution."""
    w = buf[0]
    copy_into(w["z"], z)
    copy_into(w["s"], s)
    hist = np.zeros((1, NM))
    status = sample_into(t, w["z"], w["s"], np.int64(0), np.int64(0), 0.0, pp[0], pa[0], ps[0],
                         pd[0], pr[0], pe[0], pc[0], w["wa"], w["ws"], w["wd"], w["wr"],
                         w["we"], w["wc"], w["bus"], hist)
    if status == st.OK:
        status = plant_rhs_into(t, w["z"], pp[0], pa[0], pd[0], pr[0], w["wa"], w["wd"],
                                w["wr"], w["bus"], w["z_next"])
    store_signals(w["bus"], out.reshape((1, N_SIG)), 0, 0)
    return buf[0]["z_next"].copy(), status


@jit
def evaluate_continuous(t, z, s, pp, pa, ps, pd, pr, pe, pc, buf, out):
    """:func:`evaluate` of continuous execution."""
    w = buf[0]
    copy_into(w["z_stage"], z)
    status = rhs_into(t, w["z_stage"], pp[0], pa[0], ps[0], pd[0], pr[0], pe[0], pc[0],
                      w["wa"], w["ws"], w["wd"], w["wr"], w["we"], w["wc"], w["bus"], w["k"][0],
                      np.bool_(False))
    store_signals(w["bus"], out.reshape((1, N_SIG)), 0, 0)
    return buf[0]["k"][0].copy(), status


@jit
def held_derivative(t, z, cmd, pp, pa, pd, pr, buf, out):
    """d/dt of plant and actuation at (t, z) with the command ``cmd`` (4,) held, into ``out``.

    ``out`` is (NP + NA,): the plant's derivative, then the actuation's.  Parameters as in
    :func:`integrate`, ``buf`` from :func:`scratch`.  This is the loop cut at the plant input
    (see :mod:`quadeso.linearize`); either execution.
    """
    w = buf[0]
    bus = w["bus"]
    copy_into(bus["cmd"], cmd)
    x = z[0:NP]
    xa = z[OA:OA + NA]
    P.attitude(x, bus["att"])
    disturb(t, x, pd[0], w["wd"], bus)
    A.limited(bus["cmd"], pa[0], w["wa"], bus["u_lim"])
    A.output(xa, bus["cmd"], pa[0], w["wa"], bus["u"])
    P.derivative(t, x, bus["att"], bus["u"], bus["force"], bus["torque"], pp[0], out[0:NP])
    A.derivative(xa, bus["cmd"], pa[0], w["wa"], out[OA:OA + NA])


@jit
def control_sample(t, z, s, h, pp, pa, ps, pd, pr, pe, pc, buf, out):
    """Sampled execution: a control sample at (t, z, s) after the first; (s after it, status).

    The controller and the estimator advance over the control period ``h`` from the
    measurement of ``z`` without delay (the estimator does not start again); the signals (the
    command among them) go into ``out`` (N_SIG,).  Parameters as in :func:`integrate`,
    ``buf`` from :func:`scratch`.
    """
    w = buf[0]
    copy_into(w["z"], z)
    copy_into(w["s"], s)
    hist = np.zeros((1, NM))
    status = sample_into(t, w["z"], w["s"], np.int64(1), np.int64(0), h, pp[0], pa[0], ps[0],
                         pd[0], pr[0], pe[0], pc[0], w["wa"], w["ws"], w["wd"], w["wr"],
                         w["we"], w["wc"], w["bus"], hist)
    store_signals(w["bus"], out.reshape((1, N_SIG)), 0, 0)
    return buf[0]["s"].copy(), status


evaluate = evaluate_sampled if SAMPLED else evaluate_continuous
"""The loop at (t, z, s) outside the integrator: (dz/dt, status), signals into ``out``.

Parameters as in :func:`integrate`; ``buf`` is a scratch from :func:`scratch` for them (it may
be reused across calls: the blocks' caches are keyed by time and the bus holds nothing else),
``out`` (N_SIG,) receives the recorded signals.  In continuous execution dz/dt is what adaptive
integrators need; in sampled execution this is the first control sample taken at (t, z, s),
with s left unchanged, and dz/dt is the plant's with the command just computed.  Only the
execution's own variant is ever compiled.
"""
