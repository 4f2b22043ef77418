"""Run one configured simulation on one of three engines that share the same equations."""

from __future__ import annotations

from enum import StrEnum

import numpy as np
from scipy.integrate import solve_ivp

from quadeso import closed_loop as cl
from quadeso.config import SimulationConfig
from quadeso.dynamics import STATUS_OK
from quadeso.errors import ConfigError
from quadeso.result import (
    SimulationResult,
    Status,
    metrics_from_quadrature,
    status_message,
    status_of,
)
from quadeso.states import N_AXES, OUTPUT_STATE


class Engine(StrEnum):
    """How the closed loop of :mod:`quadeso.closed_loop` is integrated."""

    COMPILED = "compiled"  #: fixed-step RK4, compiled with numba
    REFERENCE = "reference"  #: the same RK4 driver run as interpreted Python
    SOLVE_IVP = "solve_ivp"  #: scipy's adaptive solve_ivp (cross-check of the fixed step)


DEFAULT_IVP_METHOD = "DOP853"
DEFAULT_IVP_RTOL = 1e-10
DEFAULT_IVP_ATOL = 1e-10


def simulate(config: SimulationConfig, engine: Engine | str = Engine.COMPILED, *,
             ivp_method: str = DEFAULT_IVP_METHOD, rtol: float = DEFAULT_IVP_RTOL,
             atol: float = DEFAULT_IVP_ATOL) -> SimulationResult:
    """Simulate ``config`` and return its :class:`SimulationResult`.

    The fixed-step engines store every ``config.record_every``-th RK4 grid point; solve_ivp
    chooses its own steps and is sampled on the same grid.  A singular or diverging run stops
    early: ``status`` and ``message`` say when and why, and everything up to then is kept.
    """
    try:
        engine = Engine(engine)
    except ValueError:
        raise ConfigError(f"engine must be one of {[e.value for e in Engine]}, "
                          f"got {engine!r}") from None
    sc = config.pack()
    if engine is Engine.SOLVE_IVP:
        return _simulate_ivp(config, sc, ivp_method, rtol, atol)
    stride = config.record_every
    n_rec = config.n_steps // stride + 1
    rec_z = np.zeros((n_rec, cl.N_Z))
    rec_sig = np.zeros((n_rec, cl.N_SIG))
    # With NUMBA_DISABLE_JIT=1 the core functions are plain functions without .py_func.
    run = cl.integrate if engine is Engine.COMPILED else getattr(cl.integrate, "py_func",
                                                                 cl.integrate)
    code, steps, n_stored, z_end, max_err = run(sc[()], stride, rec_z, rec_sig)
    status = status_of(code)
    t_stop = steps * config.dt
    t = np.arange(n_stored) * (stride * config.dt)
    return SimulationResult(
        config=config, engine=engine.value, t=t, z=rec_z[:n_stored], signals=rec_sig[:n_stored],
        metrics=metrics_from_quadrature(z_end, max_err, t_stop), status=status, t_stop=t_stop,
        message=status_message(status, t_stop, None if status.ok else config.dt))


class _Stop(Exception):
    def __init__(self, code: int, t: float) -> None:
        super().__init__(code, t)
        self.code, self.t = code, t


def _simulate_ivp(config: SimulationConfig, sc: np.ndarray, method: str, rtol: float,
                  atol: float) -> SimulationResult:
    rec = sc[()]

    def fun(t: float, z: np.ndarray) -> np.ndarray:
        dz, code = cl.closed_loop_rhs(t, z, rec)
        if code != STATUS_OK:
            raise _Stop(code, t)
        return dz

    t_grid = np.arange(config.n_steps // config.record_every + 1) * (
        config.record_every * config.dt)
    t_grid[-1] = min(t_grid[-1], config.duration)
    z0 = cl.initial_z(rec)
    status, t_stop = Status.OK, config.duration
    try:
        sol = solve_ivp(fun, (0.0, config.duration), z0, method=method, t_eval=t_grid,
                        rtol=rtol, atol=atol, dense_output=False)
        if not sol.success:
            status, t_stop = Status.NONFINITE, float(sol.t[-1]) if sol.t.size else 0.0
        z = sol.y.T
        t = sol.t
    except _Stop as stop:
        status, t_stop = status_of(stop.code), stop.t
        # Integrate again up to the stop to keep what was reached.
        keep = t_grid[t_grid < stop.t]
        if keep.size >= 2:
            sol = solve_ivp(fun, (0.0, keep[-1]), z0, method=method, t_eval=keep, rtol=rtol,
                            atol=atol)
            z, t = sol.y.T, sol.t
        else:
            z, t = z0[None, :], np.zeros(1)
    bad = ~np.all(np.isfinite(z), axis=1) | np.array([cl.divergence(zi) != STATUS_OK for zi in z])
    if bad.any():
        first = int(np.argmax(bad))
        status, t_stop = Status.DIVERGED, float(t[first])
        z, t = z[:first], t[:first]
    sig = np.zeros((len(t), cl.N_SIG))
    for i in range(len(t)):
        cl.record_signals(float(t[i]), z[i], rec, sig[i])
    outputs = z[:, [cl.Z_PLANT + i for i in OUTPUT_STATE]]
    err = np.abs(sig[:, cl.SIG_REF:cl.SIG_REF + N_AXES] - outputs) if len(t) else (
        np.zeros((1, N_AXES)))
    z_end = z[-1] if len(t) else z0
    if status.ok:
        t_stop = float(t[-1])
    return SimulationResult(
        config=config, engine=Engine.SOLVE_IVP.value, t=t, z=z, signals=sig,
        metrics=metrics_from_quadrature(z_end, err.max(axis=0), t_stop if len(t) else 0.0),
        status=status, t_stop=t_stop, message=status_message(status, t_stop, None))
