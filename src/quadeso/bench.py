"""Side-by-side benchmark of ways to simulate the same closed loop (``quadeso bench``).

Every approach integrates the paper's SF-ESO hover scenario (50 s) with quadeso's own composed
loop: scipy's solve_ivp and python-control's input_output_response on the loop's right-hand
side (what a user would write without quadeso's integrator), the reference engine (the RK4
driver interpreted), the compiled single run and the compiled batch.  Each reports its IAE so
that one can see they computed the same thing.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable

import numpy as np

from quadeso.batch import Batch, run_batch
from quadeso.changes import keys_of
from quadeso.compose import composition, pack
from quadeso.disturbances import no_disturbance
from quadeso.experiments import experiment_config
from quadeso.kernel.build import kernel_for
from quadeso.scenario import DEFAULT_DT, Scenario
from quadeso.simulate import Engine, simulate

IVP_RTOL = 1e-6
IVP_ATOL = 1e-8


def _best_time(fn: Callable[[], object], repeats: int) -> float:
    """Shortest of ``repeats`` runs: the least disturbed by the machine's other load."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def _peak_numpy_bytes(fn: Callable[[], object]) -> int:
    """Peak bytes allocated through Python/numpy while ``fn`` runs (tracemalloc)."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


class _MetricsOnly:
    """The compiled kernel of a scenario, called directly with no time series stored."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.kernel = kernel_for(composition(scenario))
        self.packed = pack(scenario, self.kernel)
        k = self.kernel
        self.empty = (np.zeros((0, k.N_REC)), np.zeros(2, np.int64))

    def __call__(self) -> float:
        """Run once; return IAE x."""
        sc, k, p = self.scenario, self.kernel, self.packed
        out = k.integrate(*p.args(), p.z0, p.s0, sc.dt, sc.n_steps, sc.steps_per_sample,
                          sc.measurement_delay, 0, *self.empty, 0)
        return float(out[3][k.OQ])


def _python_control_run(scenario: Scenario) -> float:
    import control

    kernel = kernel_for(composition(scenario))
    packed = pack(scenario, kernel)
    args = packed.args()
    buf = kernel.scratch(*args[1:])
    sig, no_s = np.zeros(kernel.N_SIG), np.zeros(0)

    def update(t, z, u, params):
        return kernel.evaluate(t, z, no_s, *args, buf, sig)[0]

    sys_ = control.nlsys(update, None, states=kernel.NZ, inputs=0, outputs=kernel.NZ,
                         name="loop")
    t = np.linspace(0.0, scenario.duration, scenario.n_steps + 1)
    resp = control.input_output_response(sys_, t, 0, X0=packed.z0, solve_ivp_method="RK45",
                                         solve_ivp_kwargs={"rtol": IVP_RTOL, "atol": IVP_ATOL})
    return float(resp.states[kernel.OQ, -1])


def random_phases(scenario: Scenario, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Changes that give every sine of the disturbance a random phase in each of ``n`` runs."""
    rng = np.random.default_rng(seed)
    return {key: rng.uniform(0.0, 2 * np.pi, n) for key in keys_of(scenario)
            if key.startswith("disturbance.") and key.endswith(".phase")}


def random_phase_batch(scenario: Scenario, n: int, seed: int = 0) -> Batch:
    """``n`` scenarios of ``scenario`` whose disturbance sines get random phases."""
    return Batch(scenario, random_phases(scenario, n, seed))


MEMORY_PROBE_N = 100_000
MEMORY_PROBE_DURATION = 0.5
_MEMORY_PROBE = """
import json, resource, sys, time
from quadeso.bench import random_phase_batch
from quadeso.batch import run_batch
from quadeso.experiments import experiment_config
n, duration, dt = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
run_batch(random_phase_batch(experiment_config("hover", "sf-eso", duration=dt, dt=dt), 2))
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
b = random_phase_batch(experiment_config("hover", "sf-eso", duration=duration, dt=dt), n)
start = time.perf_counter()
r = run_batch(b)
el = time.perf_counter() - start
print(json.dumps({"n": n, "seconds": el, "steps_per_s": float(r.t_stop.sum() / dt / el),
                  "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                  "rss_before_batch_bytes": base * 1024,
                  "input_bytes": int(sum(v.nbytes for v in b.vary.values()))}))
"""


def _memory_probe(dt: float) -> dict:
    """Peak memory of a batch of MEMORY_PROBE_N scenarios, measured in a fresh process."""
    p = subprocess.run([sys.executable, "-c", _MEMORY_PROBE, str(MEMORY_PROBE_N),
                        str(MEMORY_PROBE_DURATION), str(dt)], capture_output=True, text=True,
                       check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def _process_time() -> float:
    """Wall time of a whole ``quadeso simulate`` process (one 50 s run, cache warm)."""
    cmd = [sys.executable, "-m", "quadeso", "simulate", "--json"]
    subprocess.run(cmd, capture_output=True, check=True)  # make sure the cache is warm
    start = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True)
    return time.perf_counter() - start


THROUGHPUT_N = 4000
THROUGHPUT_DURATION = 5.0


def _throughput(batch: Batch) -> dict:
    scenario = batch.base
    start = time.perf_counter()
    res = run_batch(batch)
    el = time.perf_counter() - start
    steps = float(res.t_stop.sum() / scenario.dt)
    return {"seconds": el, "scenario_steps_per_s": steps / el, "failed": int((~res.ok).sum()),
            "failures": res.failures()}


def run_benchmark(quick: bool = False, dt: float = DEFAULT_DT,
                  log: Callable[[str], None] = print) -> dict:
    """Run every approach once or more and return the measurements as a dict."""
    cfg = experiment_config("hover", "sf-eso", dt=dt)
    duration, n_steps = cfg.duration, cfg.n_steps
    metrics_only = _MetricsOnly(cfg)

    log("compiling / warming up ...")
    metrics_only()  # compile time is not what is measured here
    run_batch(random_phase_batch(cfg.with_(duration=10 * dt), 4))

    single: dict[str, float] = {}
    iae: dict[str, float] = {}
    memory: dict[str, int] = {}
    reps = 5 if quick else 20
    single["compiled"] = _best_time(metrics_only, reps)
    iae["compiled"] = metrics_only()
    single["compiled_recorded"] = _best_time(lambda: simulate(cfg), max(3, reps // 4))
    circle = experiment_config("circle", "sf-eso", dt=dt)
    single["compiled_circle"] = _best_time(lambda: simulate(circle), max(3, reps // 4))
    memory["compiled_recorded"] = _peak_numpy_bytes(lambda: simulate(cfg))
    log(f"compiled: {single['compiled'] * 1e3:.2f} ms")

    single["reference"] = _best_time(lambda: simulate(cfg, Engine.REFERENCE), 1)
    log(f"reference: {single['reference']:.2f} s")

    def ivp():
        return simulate(cfg, Engine.SOLVE_IVP, ivp_method="RK45", rtol=IVP_RTOL, atol=IVP_ATOL)

    single["solve_ivp"] = _best_time(ivp, 1 if quick else 3)
    iae["solve_ivp"] = ivp().metrics.iae["x"]
    log(f"solve_ivp: {single['solve_ivp']:.2f} s")
    single["python_control"] = _best_time(lambda: _python_control_run(cfg), 1)
    iae["python_control"] = _python_control_run(cfg)
    log(f"python-control: {single['python_control']:.2f} s")

    # Throughput on short runs, as scenario-steps per second on all cores.
    short = experiment_config("hover", "sf-eso", dt=dt, duration=THROUGHPUT_DURATION)
    n = THROUGHPUT_N
    throughput = {
        "random phases": _throughput(Batch(short, random_phases(short, n))),
        "paper phases": _throughput(Batch.replicate(short, n)),
        "no disturbance": _throughput(Batch.replicate(short.with_(
            disturbance=no_disturbance()), n)),
    }
    for name, r in throughput.items():
        log(f"throughput, {name}: {r['scenario_steps_per_s'] / 1e6:.2f} M scenario-steps/s")

    batch: dict[str, dict] = {}
    batch_duration = 5.0 if quick else duration
    batch_cfg = experiment_config("hover", "sf-eso", dt=dt, duration=batch_duration)
    for n in (1000, 10000):
        b = random_phase_batch(batch_cfg, n)
        start = time.perf_counter()
        res = run_batch(b)
        el = time.perf_counter() - start
        steps_run = float(res.t_stop.sum() / dt)
        batch[str(n)] = {"seconds": el, "scenario_duration_s": batch_duration,
                         "runs_per_s": steps_run / el / n_steps,
                         "scenario_steps_per_s": steps_run / el,
                         "failed": int((~res.ok).sum()), "failures": res.failures(),
                         "input_bytes": int(sum(np.asarray(v).nbytes for v in b.vary.values()))}
        log(f"batch {n}: {el:.2f} s, {steps_run / el / 1e6:.2f} M steps/s")
        del b, res
    probe = _memory_probe(dt)
    log(f"batch {MEMORY_PROBE_N} ({MEMORY_PROBE_DURATION} s each): peak RSS "
        f"{probe['peak_rss_bytes'] / 2**20:.0f} MiB")
    process_s = _process_time()
    log(f"whole 'quadeso simulate' process: {process_s:.2f} s")

    return {
        "scenario": f"hover, SF-ESO, paper disturbance, {duration:g} s, RK4 dt = {dt:g} s "
                    f"({n_steps} steps)",
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                    "python": sys.version.split()[0], "processor": platform.processor()},
        "process_simulate_s": process_s,
        "memory_probe": probe,
        "short_run_slowdown": _short_run_slowdown(batch, probe),
        "single_s": single,
        "ratio_to_compiled": {k: v / single["compiled"] for k, v in single.items()},
        "ns_per_rk4_step": {k: v / n_steps * 1e9 for k, v in single.items()},
        "iae_x": iae,
        "throughput": throughput,
        "batch": batch,
        "batch_runs_per_s": {k: v["runs_per_s"] for k, v in batch.items()},
        "scenario_steps_per_s": {k: v["scenario_steps_per_s"] for k, v in batch.items()},
        "peak_numpy_bytes": memory,
        "max_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }


def _short_run_slowdown(batch: dict, probe: dict) -> float:
    """Throughput of the largest random-phase batch row over that of the short runs."""
    largest = batch[max(batch, key=int)]
    return largest["scenario_steps_per_s"] / probe["steps_per_s"]


def format_table(data: dict) -> str:
    """Markdown table of :func:`run_benchmark`'s result."""
    lines = [f"Scenario: {data['scenario']}", "",
             "| approach | time per run | ratio to compiled | ns per RK4 step | IAE x |",
             "|---|---|---|---|---|"]
    names = {"compiled": "quadeso compiled (numba), metrics only",
             "compiled_recorded": "quadeso compiled, full time series (simulate)",
             "compiled_circle": "quadeso compiled, full time series, circle experiment",
             "reference": "quadeso reference engine (interpreted RK4 driver)",
             "solve_ivp": f"scipy solve_ivp RK45 (rtol {IVP_RTOL:g}) on quadeso's RHS",
             "python_control": "python-control input_output_response (RK45) on quadeso's RHS"}
    for k, v in data["single_s"].items():
        t = f"{v * 1e3:.2f} ms" if v < 1 else f"{v:.2f} s"
        iae = data["iae_x"].get(k)
        lines.append(f"| {names.get(k, k)} | {t} | {data['ratio_to_compiled'][k]:.1f}x | "
                     f"{data['ns_per_rk4_step'][k]:.0f} | "
                     f"{'' if iae is None else f'{iae:.6f}'} |")
    lines += ["", f"| {THROUGHPUT_N} scenarios of {THROUGHPUT_DURATION:g} s | wall time | "
              "scenario-steps/s | failed |", "|---|---|---|---|"]
    for name, r in data["throughput"].items():
        lines.append(f"| {name} | {r['seconds']:.2f} s | {r['scenario_steps_per_s'] / 1e6:.2f} M "
                     f"| {r['failed']} |")
    lines += ["", "| batch size | s per scenario | wall time | 50 s runs/s | scenario-steps/s "
              "| failed |", "|---|---|---|---|---|---|"]
    for n, b in data["batch"].items():
        lines.append(f"| {n} | {b['scenario_duration_s']:g} | {b['seconds']:.2f} s | "
                     f"{b['runs_per_s']:.0f} | {b['scenario_steps_per_s'] / 1e6:.2f} M | "
                     f"{b['failed']} |")
    probe = data["memory_probe"]
    lines += ["", f"Batch of {probe['n']} scenarios ({MEMORY_PROBE_DURATION:g} s each, fresh "
              f"process, random phases as a Batch): peak RSS "
              f"{probe['peak_rss_bytes'] / 2**20:.0f} MiB (before the batch "
              f"{probe['rss_before_batch_bytes'] / 2**20:.0f} MiB; varied fields "
              f"{probe['input_bytes'] / 2**20:.0f} MiB); "
              f"{probe['steps_per_s'] / 1e6:.2f} M scenario-steps/s, "
              f"{data['short_run_slowdown']:.1f}x fewer than the batch of "
              f"{max(data['batch'], key=int)} above.",
              f"A whole `quadeso simulate` process (one 50 s run, compiled core cached): "
              f"{data['process_simulate_s']:.2f} s."]
    for b in data["batch"].values():
        lines += [f"- {f}" for f in b["failures"]]
    return "\n".join(lines)


def main_bench(quick: bool, dt: float, as_json: bool) -> int:
    """Run, print the table, and with ``as_json`` one JSON object as the last line."""
    data = run_benchmark(quick=quick, dt=dt, log=lambda s: print(s, file=sys.stderr))
    print(format_table(data))
    if as_json:
        from quadeso.export import json_safe

        print(json.dumps(json_safe(data), allow_nan=False))
    return 0
