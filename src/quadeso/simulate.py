"""Run one scenario on one of three engines that share the same compiled equations."""

from __future__ import annotations

import importlib
from enum import StrEnum

import numpy as np

from quadeso import status as st
from quadeso.compose import composition, pack
from quadeso.errors import ConfigError
from quadeso.kernel.build import kernel_for
from quadeso.result import SimulationResult, metrics_from_quadrature, signal_table
from quadeso.scenario import Scenario
from quadeso.status import Status, status_message, status_of


class Engine(StrEnum):
    """How the composed loop is integrated."""

    COMPILED = "compiled"  #: fixed-step RK4, compiled with numba
    REFERENCE = "reference"  #: the same RK4 driver run as interpreted Python
    SOLVE_IVP = "solve_ivp"  #: scipy's adaptive solve_ivp (cross-check of the fixed step)


DEFAULT_IVP_METHOD = "DOP853"
DEFAULT_IVP_RTOL = 1e-10
DEFAULT_IVP_ATOL = 1e-10


def simulate(scenario: Scenario, engine: Engine | str = Engine.COMPILED, *,
             ivp_method: str = DEFAULT_IVP_METHOD, rtol: float = DEFAULT_IVP_RTOL,
             atol: float = DEFAULT_IVP_ATOL) -> SimulationResult:
    """Simulate ``scenario`` and return its :class:`SimulationResult`.

    The fixed-step engines store every ``scenario.record_every``-th RK4 grid point; solve_ivp
    chooses its own steps and is sampled on the same grid.  A singular or diverging run stops
    early: ``status`` and ``message`` say when and why, and everything up to then is kept.
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"simulate needs a quadeso Scenario, got {type(scenario).__name__}")
    try:
        engine = Engine(engine)
    except ValueError:
        raise ConfigError(f"engine must be one of {[e.value for e in Engine]}, "
                          f"got {engine!r}") from None
    if engine is Engine.SOLVE_IVP and scenario.sampled:
        raise ConfigError("the solve_ivp engine integrates continuous execution only; use "
                          "engine 'compiled' or 'reference' for sampled execution")
    kernel = kernel_for(composition(scenario))
    packed = pack(scenario, kernel)
    if engine is Engine.SOLVE_IVP:
        return _simulate_ivp(scenario, kernel, packed, ivp_method, rtol, atol)
    stride = scenario.record_every
    n_rec = scenario.n_steps // stride + 1
    rec_z = np.zeros((n_rec, kernel.NZ))
    rec_s = np.zeros((n_rec, kernel.NS))
    rec_sig = np.zeros((n_rec, kernel.N_SIG))
    if engine is Engine.COMPILED:
        run, args = kernel.run, packed.args()
    else:  # the RK4 driver as Python (with NUMBA_DISABLE_JIT=1 there is no .py_func)
        run = getattr(kernel.integrate, "py_func", kernel.integrate)
        args = tuple(a[0] for a in packed.args())
    code, steps, n_stored, z_end, _, max_err = run(
        *args, packed.z0, packed.s0, scenario.dt, scenario.n_steps,
        scenario.steps_per_sample, scenario.measurement_delay, stride, rec_z, rec_s, rec_sig)
    status = status_of(code)
    t_stop = steps * scenario.dt
    t = np.arange(n_stored) * (stride * scenario.dt)
    control = importlib.import_module(scenario.controller.MODULE)
    table = signal_table(kernel, control, rec_z[:n_stored], rec_s[:n_stored],
                         rec_sig[:n_stored])
    q = z_end[kernel.OQ:kernel.OQ + kernel.NQ]
    return SimulationResult(
        scenario=scenario, engine=engine.value, t=t, signals=table,
        metrics=metrics_from_quadrature(q, max_err, t_stop), status=status, t_stop=t_stop,
        message=status_message(status, t_stop, None if status.ok else scenario.dt))


class _Stop(Exception):
    def __init__(self, code: int, t: float) -> None:
        super().__init__(code, t)
        self.code, self.t = code, t


def _simulate_ivp(scenario: Scenario, kernel, packed, method: str, rtol: float,
                  atol: float) -> SimulationResult:
    from scipy.integrate import solve_ivp

    args = packed.args()
    buf = kernel.scratch(*args[1:])
    sig_now, no_s = np.zeros(kernel.N_SIG), np.zeros(0)

    def fun(t: float, z: np.ndarray) -> np.ndarray:
        dz, code = kernel.evaluate(t, z, no_s, *args, buf, sig_now)
        if code != st.OK:
            raise _Stop(code, t)
        return dz

    # Evaluated on every RK4 grid point, so that max |e| is taken on the same grid as there.
    grid = np.arange(scenario.n_steps + 1) * scenario.dt
    grid[-1] = min(grid[-1], scenario.duration)
    z0 = packed.z0
    status, t_stop = Status.OK, scenario.duration
    try:
        sol = solve_ivp(fun, (0.0, scenario.duration), z0, method=method, t_eval=grid,
                        rtol=rtol, atol=atol)
        if not sol.success:
            status, t_stop = Status.NONFINITE, float(sol.t[-1]) if sol.t.size else 0.0
        z, t = sol.y.T, sol.t
    except _Stop as stop:
        status, t_stop = status_of(stop.code), stop.t
        keep = grid[grid < stop.t]
        if keep.size >= 2:
            sol = solve_ivp(fun, (0.0, keep[-1]), z0, method=method, t_eval=keep, rtol=rtol,
                            atol=atol)
            z, t = sol.y.T, sol.t
        else:
            z, t = z0[None, :], np.zeros(1)
    bad = np.array([not np.all(np.isfinite(zi)) or kernel.P.divergence(zi[:kernel.NP]) != st.OK
                    for zi in z], dtype=bool)
    if bad.any():
        first = int(np.argmax(bad))
        status, t_stop = Status.DIVERGED, float(t[first])
        z, t = z[:first], t[:first]
    sig = np.zeros((len(t), kernel.N_SIG))
    empty = np.zeros(0)
    for i in range(len(t)):
        kernel.evaluate(float(t[i]), z[i], empty, *args, buf, sig[i])
    if len(t):
        ref = sig[:, kernel.SIG_REF:kernel.SIG_REF + 4]
        x = z[:, :kernel.NP]
        outputs = np.stack([x[:, i] for i in kernel.P.OUTPUT_INDEX], axis=1)
        max_err = np.abs(ref - outputs).max(axis=0)
        z_end = z[-1]
    else:
        max_err, z_end = np.zeros(4), z0
    if status.ok:
        t_stop = float(t[-1])
    stride = scenario.record_every
    keep_rows = slice(0, len(t), stride)
    control = importlib.import_module(scenario.controller.MODULE)
    table = signal_table(kernel, control, z[keep_rows], np.zeros((len(t[keep_rows]), 0)),
                         sig[keep_rows])
    return SimulationResult(
        scenario=scenario, engine=Engine.SOLVE_IVP.value, t=t[keep_rows], signals=table,
        metrics=metrics_from_quadrature(z_end[kernel.OQ:kernel.OQ + kernel.NQ], max_err,
                                        t_stop if len(t) else 0.0),
        status=status, t_stop=t_stop, message=status_message(status, t_stop, None))
