"""Run one scenario on one of three engines that share the same compiled equations."""

from __future__ import annotations

import importlib
import math
import warnings
from enum import StrEnum

import numpy as np

from quadeso import status as st
from quadeso.compose import composition, pack, signal_layout
from quadeso.errors import ConfigError, EvaluationBudgetError, Interrupted
from quadeso.kernel.build import compile_lock, kernel_for
from quadeso.result import SimulationResult, metrics_from_quadrature, signal_table
from quadeso.scenario import Scenario
from quadeso.status import Status, status_of
from quadeso.validation import check_int, check_positive
from quadeso.watch import (
    ProgressBar,
    ProgressOption,
    check_progress_option,
    new_control,
    run_watched,
)


class Engine(StrEnum):
    """How the composed loop is integrated."""

    COMPILED = "compiled"  #: fixed-step RK4, compiled with numba
    REFERENCE = "reference"  #: the same RK4 driver run as interpreted Python
    SOLVE_IVP = "solve_ivp"  #: scipy's adaptive solve_ivp (cross-check of the fixed step)


IVP_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
"""solve_ivp's integrators (the implicit ones suit a stiff observer, omega_q in the hundreds)."""
DEFAULT_IVP_METHOD = "DOP853"
DEFAULT_IVP_RTOL = 1e-10
IVP_MIN_RTOL = 1e-13
DEFAULT_IVP_ATOL = 1e-10
DEFAULT_IVP_MAX_EVALUATIONS = 2_000_000
"""Most right-hand-side evaluations one solve_ivp run may make (``max_evaluations``).

The paper's 50 s SF-ESO runs need 400,000 (hover) and 450,000 (circle), 15 s on a loaded
2-core machine; a stiff loop (an ESO bandwidth in the hundreds of rad/s) needs millions per
simulated second (at 500 rad/s: 1.5 million for the first second, 21 s), where the compiled
RK4 engine takes a fraction of a second.  The budget stops such a run after about a minute
(35,000 evaluations per second there), with a message naming the compiled engine."""
DEFAULT_MEMORY_BUDGET = 2 * 1024**3
"""Largest recorded time series :func:`simulate` allocates [bytes] (2 GiB)."""


def simulate(scenario: Scenario, engine: Engine | str = Engine.COMPILED, *,
             progress: ProgressOption = None, memory_budget: float = DEFAULT_MEMORY_BUDGET,
             ivp_method: str = DEFAULT_IVP_METHOD, rtol: float = DEFAULT_IVP_RTOL,
             atol: float = DEFAULT_IVP_ATOL,
             max_evaluations: int | None = DEFAULT_IVP_MAX_EVALUATIONS) -> SimulationResult:
    """Simulate ``scenario`` and return its :class:`SimulationResult`.

    The fixed-step engines store every ``scenario.record_every``-th RK4 grid point (none with
    ``scenario.record = False``); solve_ivp chooses its own steps and is sampled on the same
    grid.  A singular or diverging run stops early: ``status`` and ``message`` say when and
    why, and everything up to then is kept.  Ctrl-C stops every engine within a moment and
    raises :class:`quadeso.errors.Interrupted`, whose ``partial`` is the result so far
    (status ``interrupted``).

    Parameters
    ----------
    progress : bool or None
        A progress bar for runs longer than two seconds: None when stderr is a terminal.
    memory_budget : float
        A run whose recorded series would need more bytes is refused with ConfigError.
    ivp_method, rtol, atol
        solve_ivp's method (one of IVP_METHODS) and tolerances (rtol >= 1e-13, atol > 0).
    max_evaluations : int or None
        solve_ivp's budget of right-hand-side evaluations (default
        :data:`DEFAULT_IVP_MAX_EVALUATIONS`; None: no limit).  A run that uses it up stops
        and raises :class:`EvaluationBudgetError`, which holds the result so far.

    Raises
    ------
    ConfigError
        For a scenario, engine or option the run cannot take (before anything runs).
    EvaluationBudgetError
        When solve_ivp used ``max_evaluations`` before the end of the run.
    quadeso.errors.Interrupted
        On Ctrl-C.
    """
    engine, kernel = check_run(scenario, engine, memory_budget)
    if engine is Engine.SOLVE_IVP:
        if ivp_method not in IVP_METHODS:
            raise ConfigError(f"ivp_method must be one of {list(IVP_METHODS)}, got "
                              f"{ivp_method!r}")
        rtol = check_positive("rtol", rtol)
        atol = check_positive("atol", atol)
        if rtol < IVP_MIN_RTOL:
            raise ConfigError(f"rtol must be >= {IVP_MIN_RTOL:g} (solve_ivp works to about 100 "
                              f"machine epsilons), got {rtol:g}")
        if max_evaluations is not None:
            max_evaluations = check_int("max_evaluations", max_evaluations, minimum=1)
    progress = check_progress_option(progress)
    packed = pack(scenario, kernel)
    bar = ProgressBar(scenario.duration, f"simulate ({engine.value})", "s", progress)
    control = new_control(1)
    budget = _Budget(max_evaluations)
    try:
        if engine is Engine.SOLVE_IVP:
            result = _simulate_ivp(scenario, kernel, packed, ivp_method, rtol, atol, control,
                                   bar, budget)
        else:
            result = _simulate_fixed_step(scenario, kernel, packed, engine, control, bar)
    finally:
        bar.close()
    if budget.exhausted:
        raise EvaluationBudgetError(result.message, result, budget.used)
    if result.status is Status.INTERRUPTED:
        raise Interrupted(result.message, result)
    return result


def simulate_driven(scenario: Scenario, driver, engine_name: str, *,
                    progress: ProgressOption = None,
                    memory_budget: float = DEFAULT_MEMORY_BUDGET) -> SimulationResult:
    """Simulate ``scenario`` with a Python RK4 driver of its loop in place of the compiled one.

    ``driver(kernel)`` returns a function with the signature of ``kernel.integrate`` (for
    example its ``py_func`` with a block of the loop replaced: the software-in-the-loop run
    of :mod:`quadeso.embedded.sil`); the result says ``engine_name``.  Checks, recording,
    progress and Ctrl-C are those of :func:`simulate`.
    """
    _, kernel = check_run(scenario, Engine.COMPILED, memory_budget)
    progress = check_progress_option(progress)
    packed = pack(scenario, kernel)
    bar = ProgressBar(scenario.duration, f"simulate ({engine_name})", "s", progress)
    control = new_control(1)
    try:
        result = _simulate_fixed_step(scenario, kernel, packed, Engine.REFERENCE, control, bar,
                                      run=driver(kernel), engine_name=engine_name)
    finally:
        bar.close()
    if result.status is Status.INTERRUPTED:
        raise Interrupted(result.message, result)
    return result


class _Budget:
    """solve_ivp's right-hand-side evaluations: the most allowed (None: any) and those made."""

    def __init__(self, most: int | None) -> None:
        self.most, self.used, self.exhausted = most, 0, False

    def spend(self) -> None:
        self.used += 1
        if self.most is not None and self.used >= self.most:
            self.exhausted = True

    def message(self, scenario: Scenario, t_stop: float) -> str:
        return (f"stopped at t = {t_stop:.6g} s of {scenario.duration:g} s: solve_ivp used "
                f"its budget of {self.most:,} right-hand-side evaluations (max_evaluations): "
                f"its adaptive steps are too short for the run to end soon (a stiff loop); "
                f"the compiled engine (fixed-step RK4, CLI --engine compiled) runs the same "
                f"equations at a fixed cost per step, or raise max_evaluations")


def check_run(scenario: Scenario, engine: Engine | str = Engine.COMPILED,
              memory_budget: float = DEFAULT_MEMORY_BUDGET):
    """Every check :func:`simulate` makes before it compiles or runs anything.

    Returns the engine and the composed loop's module; raises ConfigError naming the problem.
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"simulate needs a quadeso Scenario, got {type(scenario).__name__}")
    try:
        engine = Engine(engine)
    except ValueError:
        raise ConfigError(f"engine must be one of {[e.value for e in Engine]}, "
                          f"got {engine!r}") from None
    memory_budget = check_positive("memory_budget", memory_budget, unit="bytes")
    if engine is not Engine.COMPILED and scenario.random:
        raise ConfigError(f"the {engine.value} engine does not draw the compiled loop's seeded "
                          f"random numbers (sensor noise, turbulence); use engine 'compiled'")
    if engine is Engine.SOLVE_IVP and scenario.sampled:
        raise ConfigError("the solve_ivp engine integrates continuous execution only; use "
                          "engine 'compiled' or 'reference' for sampled execution")
    kernel = kernel_for(composition(scenario))
    check_memory(scenario, kernel, engine, memory_budget)
    return engine, kernel


def recorded_rows(scenario: Scenario, engine: Engine) -> int:
    """Grid points a run of ``scenario`` on ``engine`` keeps in memory."""
    if engine is Engine.SOLVE_IVP:  # evaluated on every grid point, then thinned
        return scenario.n_steps + 1
    if not scenario.record:
        return 0
    return scenario.n_steps // scenario.record_every + 1


def check_memory(scenario: Scenario, kernel, engine: Engine, budget: float) -> None:
    """ConfigError when the recorded series of the run would not fit ``budget`` bytes."""
    # The recorded rows (the signal table is a view of them), plus time.
    row = 8 * (kernel.N_REC + 1)
    need = recorded_rows(scenario, engine) * row
    if need <= budget:
        return
    hint = ("the solve_ivp engine keeps every grid point; use the compiled engine"
            if engine is Engine.SOLVE_IVP else
            f"record less: record_every = {math.ceil(need / budget)} or more (CLI "
            f"--record-every), or metrics only (record=False, CLI --metrics-only)")
    raise ConfigError(f"the time series of {scenario.n_steps + 1:,} grid points would need "
                      f"{_size(need)}, above the memory budget of {_size(budget)}; {hint}")


def _size(n: float) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"


def _simulate_fixed_step(scenario: Scenario, kernel, packed, engine: Engine,
                         control: np.ndarray, bar: ProgressBar, run=None,
                         engine_name: str | None = None) -> SimulationResult:
    stride = scenario.record_every if scenario.record else 0
    n_rec = recorded_rows(scenario, engine)
    # Not zeroed: the loop writes every row it reports stored, and only those are read.
    rec = np.empty((n_rec, kernel.N_REC))
    args = (*packed.args(), packed.z0, packed.s0, scenario.dt)
    if run is None and engine is Engine.COMPILED:
        run, tail = kernel.integrate, (control, 0)
    else:  # the RK4 driver as Python: the caller's (simulate_driven), or the loop's own
        # (with NUMBA_DISABLE_JIT=1 there is no .py_func)
        run = run or getattr(kernel.integrate, "py_func", kernel.integrate)
        tail = (control, 0, 0)  # look at the stop request at every (slow) step
    fixed = (scenario.steps_per_sample, scenario.measurement_delay, stride)
    if engine is Engine.REFERENCE or not getattr(kernel.integrate, "signatures", True):
        # Compile (or load from the cache) here, where Ctrl-C is received, with zero steps.
        with compile_lock(kernel):
            run(*args, 0, *fixed[:2], 0, rec[:0], new_control(1), *tail[1:])
    (code, steps, n_stored, z_end, _, max_err, max_tilt), _ = run_watched(
        lambda: run(*args, scenario.n_steps, *fixed, rec, *tail), control,
        lambda: bar.update_to(control[1] * scenario.dt))
    status = status_of(code)
    t_stop = steps * scenario.dt
    t = np.arange(n_stored) * (stride * scenario.dt)
    layout = signal_layout(kernel, importlib.import_module(scenario.controller.MODULE))
    # A run that stopped early keeps a copy of its rows, not the buffer of the whole run.
    table = signal_table(layout, rec[:n_stored] if n_stored == n_rec else rec[:n_stored].copy())
    q = z_end[kernel.OQ:kernel.OQ + kernel.NQ]
    return SimulationResult(
        scenario=scenario, engine=engine_name or engine.value, t=t, signals=table,
        metrics=metrics_from_quadrature(q, max_err, t_stop, max_tilt), status=status,
        t_stop=t_stop,
        message=status.message(t_stop, None if status.ok else scenario.dt))


class _Stop(Exception):
    def __init__(self, code: int, t: float) -> None:
        super().__init__(code, t)
        self.code, self.t = code, t


def _simulate_ivp(scenario: Scenario, kernel, packed, method: str, rtol: float, atol: float,
                  control: np.ndarray, bar: ProgressBar, budget: _Budget) -> SimulationResult:
    args = packed.args()
    # Compile (or load from the cache) here, where Ctrl-C is received.
    with compile_lock(kernel):
        kernel.evaluate(0.0, packed.z0, np.zeros(0), *args, kernel.scratch(*args[1:]),
                        np.zeros(kernel.N_SIG))
    reached = [0.0]

    def work() -> SimulationResult:
        # A diverging state overflows inside scipy's error norms before quadeso stops the run;
        # the run's status says so, numpy's warnings would only repeat it.
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return _integrate_ivp(scenario, kernel, packed, method, rtol, atol, control,
                                  reached, budget)

    result, _ = run_watched(work, control, lambda: bar.update_to(reached[0]))
    return result


def _solution(sol, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(z (n, NZ), t (n,)) of a solve_ivp solution, (z0, 0) when it has no point at all."""
    t = np.asarray(sol.t, dtype=float).ravel()
    if t.size == 0:
        return z0[None, :].copy(), np.zeros(1)
    return np.asarray(sol.y, dtype=float).reshape(z0.size, t.size).T, t


def _integrate_ivp(scenario: Scenario, kernel, packed, method: str, rtol: float, atol: float,
                   control: np.ndarray, reached: list[float],
                   budget: _Budget) -> SimulationResult:
    from scipy.integrate import solve_ivp

    stop_at: list[float] = []

    def keep_going(t: float, z: np.ndarray) -> float:
        """Event that ends the integration at the step during which a stop was requested.

        Positive until then; afterwards ``t_mark - t`` with t_mark just below the time at
        which the request was seen, so the root finder has a sign change on that step.  The
        budget of evaluations running out is such a request too.
        """
        reached[0] = max(reached[0], t)
        if (control[0] or budget.exhausted) and not stop_at:
            stop_at.append(max(t * (1.0 - 1e-12), 5e-324))
        return stop_at[0] - t if stop_at else 1.0

    keep_going.terminal = True  # type: ignore[attr-defined]
    args = packed.args()
    buf = kernel.scratch(*args[1:])
    sig_now, no_s = np.zeros(kernel.N_SIG), np.zeros(0)

    def fun(t: float, z: np.ndarray) -> np.ndarray:
        budget.spend()
        code = kernel.P.divergence(z[:kernel.NP]) if np.isfinite(z).all() else st.NONFINITE
        if code != st.OK:  # stop at once, as the fixed-step engines do, not crawl on
            raise _Stop(code, t)
        dz, code = kernel.evaluate(t, z, no_s, *args, buf, sig_now)
        if code != st.OK:
            raise _Stop(code, t)
        return dz

    # Evaluated on every RK4 grid point, so that max |e| is taken on the same grid as there.
    grid = np.arange(scenario.n_steps + 1) * scenario.dt
    grid[-1] = min(grid[-1], scenario.duration)
    z0 = kernel.started(packed.z0, *args)  # the estimator's start, as the kernel's own RK4
    status, t_stop = Status.OK, scenario.duration
    try:
        sol = solve_ivp(fun, (0.0, scenario.duration), z0, method=method, t_eval=grid,
                        rtol=rtol, atol=atol, events=keep_going)
        if not sol.success:
            status, t_stop = Status.NONFINITE, float(sol.t[-1]) if len(sol.t) else 0.0
        elif sol.status == 1:
            status, t_stop = Status.INTERRUPTED, float(sol.t[-1]) if len(sol.t) else 0.0
        z, t = _solution(sol, z0)
    except _Stop as stop:
        # solve_ivp's first-step estimate may probe at a NaN time when f(z0) overflows.
        status, t_stop = status_of(stop.code), stop.t if math.isfinite(stop.t) else 0.0
        keep = grid[grid < stop.t]
        if keep.size >= 2:
            budget.most = None  # the same steps again, up to the last grid point before
            sol = solve_ivp(fun, (0.0, keep[-1]), z0, method=method, t_eval=keep, rtol=rtol,
                            atol=atol, events=keep_going)
            z, t = _solution(sol, z0)
        else:
            z, t = z0[None, :], np.zeros(1)
    # Rows as contiguous arrays, the layout of solve_ivp's own calls: one compiled variant.
    z = np.ascontiguousarray(z)
    bad = np.array([not np.all(np.isfinite(zi)) or kernel.P.divergence(zi[:kernel.NP]) != st.OK
                    for zi in z], dtype=bool)
    if bad.any():
        first = int(np.argmax(bad))
        status, t_stop = Status.DIVERGED, float(t[first])
        z, t = z[:first], t[:first]
    rows = np.zeros((len(t), kernel.N_REC))
    rows[:, :kernel.NZ] = z
    sig = rows[:, kernel.REC_SIG:]
    empty = np.zeros(0)
    for i in range(len(t)):  # a row's signals are contiguous: evaluate writes them in place
        kernel.evaluate(float(t[i]), z[i], empty, *args, buf, sig[i])
    if len(t):
        ref = sig[:, kernel.SIG_REF:kernel.SIG_REF + 4]
        x = z[:, :kernel.NP]
        outputs = np.stack([x[:, i] for i in kernel.P.OUTPUT_INDEX], axis=1)
        max_err = np.abs(ref - outputs).max(axis=0)
        att = np.zeros(kernel.P.N_ATTITUDE)
        max_tilt = 0.0
        for zi in z:
            kernel.P.attitude(zi[:kernel.NP], att)
            max_tilt = max(max_tilt, kernel.P.tilt(att))
        z_end = z[-1]
    else:
        max_err, max_tilt, z_end = np.zeros(4), 0.0, z0
    if status.ok:
        t_stop = float(t[-1])
    elif status is Status.INTERRUPTED:
        t_stop = float(t[-1]) if len(t) else 0.0
    stride = scenario.record_every
    keep_rows = slice(0, len(t), stride)
    layout = signal_layout(kernel, importlib.import_module(scenario.controller.MODULE))
    table = signal_table(layout, rows[keep_rows])
    message = status.message(t_stop)
    if status is Status.INTERRUPTED and budget.exhausted and not control[0]:
        message = budget.message(scenario, t_stop)
    else:
        budget.exhausted = False  # a Ctrl-C, or an end reached, is what the run says
    return SimulationResult(
        scenario=scenario, engine=Engine.SOLVE_IVP.value, t=t[keep_rows], signals=table,
        metrics=metrics_from_quadrature(z_end[kernel.OQ:kernel.OQ + kernel.NQ], max_err,
                                        t_stop if len(t) else 0.0, max_tilt),
        status=status, t_stop=t_stop, message=message)
