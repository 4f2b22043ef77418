"""Composition: one generated, cached loop per composition; a new controller is one module."""

import importlib
import sys
import textwrap

import numpy as np
import pytest

from quadeso.blocks import control
from quadeso.compose import composition, pack
from quadeso.disturbances import no_disturbance
from quadeso.experiments import experiment_config
from quadeso.kernel.build import cache_dir, kernel_for
from quadeso.simulate import simulate

HOLD_MODULE = '''
"""A test controller: hover thrust of its model and zero torques, whatever the state."""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadeso import status as st
from quadeso._jit import jit_inline
from quadeso.blocks.control.base import ControllerParams
from quadeso.signal_names import SignalInfo

STATE = ()
N_STATE = 0
AUX = (SignalInfo("thrust", "N"),)
N_AUX = 1
V_UNITS = ("m/s^2", "m/s^2", "m/s^2", "rad/s^2")
PARAMS_DTYPE = np.dtype([("thrust", "f8")])
WORK_DTYPE = np.dtype([("unused", "f8")])


@dataclass(frozen=True, slots=True)
class Hold(ControllerParams):
    MODULE: ClassVar[str] = __name__

    @property
    def label(self):
        return "HOLD"

    def pack(self, plant, estimator_axes):
        rec = np.zeros((), dtype=PARAMS_DTYPE)
        rec["thrust"] = plant.mass * plant.gravity
        return rec

    def initial_state(self, scenario):
        return np.zeros(0)


@jit_inline
def init_work(p, w):
    pass


@jit_inline
def output(t, xc, xm, att, oracle, w_hat, d_hat, has, ref, v_dist, p, work, cmd, v, aux):
    cmd[0] = p["thrust"]
    for i in range(1, 4):
        cmd[i] = 0.0
    for i in range(4):
        v[i] = 0.0
    aux[0] = p["thrust"]
    return st.OK


@jit_inline
def derivative(xc, p, work, dxc):
    pass


@jit_inline
def applied(xc, cmd, u_lim, v, p, work, v_app):
    for i in range(4):
        v_app[i] = v[i]


@jit_inline
def advance(xc, p, work, h):
    pass
'''


def test_each_composition_has_one_generated_cached_loop():
    sc = experiment_config("hover", "sf-eso", duration=0.1)
    k1 = kernel_for(composition(sc))
    assert kernel_for(composition(sc)) is k1
    assert k1.__file__.startswith(str(cache_dir()))
    source = open(k1.__file__).read()
    assert "import quadeso.blocks.control.dfl as C" in source and "SAMPLED = False" in source
    sampled = sc.with_(execution="sampled", control_rate=200.0)
    k2 = kernel_for(composition(sampled))
    assert k2 is not k1 and k2.SAMPLED and k2.NS == k1.NC + k1.NE


def test_a_new_controller_is_one_module_and_one_registration(tmp_path, monkeypatch):
    (tmp_path / "hold_controller.py").write_text(textwrap.dedent(HOLD_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    import hold_controller

    monkeypatch.setitem(control.CONTROLLERS, "hold", control.ControllerPreset(
        "hold", "hover thrust, no torque", lambda **kw: (hold_controller.Hold(), None), ()))
    r = simulate(experiment_config("hover", "hold", duration=2.0,
                                   disturbance=no_disturbance()))
    # Undisturbed, the craft stays at the origin: every error is the set-point offset.
    assert r.ok and r.label == "HOLD"
    assert r.metrics.iae["x"] == pytest.approx(1.0 * 2.0, rel=1e-12)
    assert r.metrics.iae["z"] == pytest.approx(2.0 * 2.0, rel=1e-12)
    assert np.all(r.signals["control.thrust"] == pytest.approx(0.6 * 9.81))

    from quadeso.plots import experiment_figures
    from quadeso.reproduce import run_paper

    rep = run_paper(controllers=("sf", "hold"), duration=2.0)
    assert set(rep.labels()) == {"SF", "HOLD"}
    text = rep.format_tables()
    assert "HOLD" in text and "Reduction" not in text
    paths = experiment_figures(rep.runs, tmp_path)
    assert {p.name for p in paths} == {"fig2_hover.png", "circle_time.png", "fig3_circle.png"}
    # Editing the controller's own file gives its loop a new name (no stale compiled code).
    from quadeso.kernel.build import kernel_name

    comp = composition(experiment_config("hover", "hold"))
    before = kernel_name(comp)
    (tmp_path / "hold_controller.py").write_text(textwrap.dedent(HOLD_MODULE) + "\n# edited\n")
    assert kernel_name(comp) != before
    sys.modules.pop("hold_controller", None)


@pytest.mark.parametrize("sampled", [False, True])
def test_the_big_pieces_of_a_loop_are_never_compiled_for_a_literal_argument(sampled):
    # numba compiles a called function once per argument type, and a literal (a constant 0
    # passed as the sample counter) is a type of its own: that compiled the control sample
    # twice per sampled loop.  Every overload of the loop's right-hand side and control sample,
    # compiled here or found in numba's cache, takes non-literal arguments.
    from numba.core import types

    extra = {"execution": "sampled", "control_rate": 500.0} if sampled else {}
    sc = experiment_config("hover", "sf-eso", duration=0.5, **extra)
    simulate(sc)
    kernel = kernel_for(composition(sc))
    p = pack(sc, kernel)
    args = p.args()
    kernel.evaluate(0.1, p.z0, p.s0, *args, kernel.scratch(*args[1:]), np.zeros(kernel.N_SIG))
    if not sampled:
        simulate(sc, "solve_ivp")
    piece = kernel.sample_into if sampled else kernel.rhs_into
    cached = [key[0] for key in piece._cache._cache_file._load_index()]
    signatures = [*piece.signatures, *cached]
    assert signatures
    for sig in signatures:
        assert not any(isinstance(a, types.Literal) for a in sig), sig


def test_only_the_composition_header_of_the_loop_is_generated():
    from pathlib import Path

    import quadeso.kernel.loop as loop
    from quadeso.compose import composition
    from quadeso.experiments import experiment_config
    from quadeso.kernel.template import BEGIN, END

    text = Path(loop.__file__).read_text()
    head, tail = text[:text.index(BEGIN)], text[text.index(END) + len(END):]
    for sc in (experiment_config("hover", "sf-eso"),
               experiment_config("hover", "pid", conditions="realistic")):
        source = composition(sc).source()
        assert source.startswith(head) and source.endswith(tail)
        header = source[len(head):len(source) - len(tail)]
        assert all(line.startswith(("import ", "SAMPLED = ", "#")) or not line
                   for line in header.splitlines())
        assert f"import {sc.controller.MODULE} as C" in header


def test_loops_missing_from_the_cache_compile_in_child_processes(monkeypatch):
    import quadeso.kernel.warm as warm

    scenarios = [experiment_config("hover", c, duration=0.1) for c in ("sf", "sf-eso")]
    scenarios += [sc.with_(execution="sampled", control_rate=200.0) for sc in scenarios]
    comps = {composition(sc) for sc in scenarios}
    assert len(comps) == 2  # SF and SF-ESO share a loop; each execution has its own
    loaded = []
    monkeypatch.setattr(warm, "_load", lambda sc: loaded.append(composition(sc)))
    assert warm.warm_loops(scenarios) == 2 and set(loaded) == comps
    # Once the loops are in the cache, each is loaded once here and none is compiled again.
    for sc in scenarios:
        simulate(sc)
    assert all(warm.is_cached(c) for c in comps)
    monkeypatch.undo()  # children cannot see a monkeypatched _load: they run the real one
    monkeypatch.setattr(warm, "is_cached", lambda comp: False)
    monkeypatch.setenv(warm.WORKERS_ENV, "2")
    ready = []
    assert warm.warm_loops(scenarios, ready.append) == 2
    assert ready[-1] == 2 and sorted(set(ready)) == [1, 2]


def test_the_number_of_compiling_processes_is_checked(monkeypatch):
    import quadeso.kernel.warm as warm
    from quadeso.errors import ConfigError

    monkeypatch.setenv(warm.WORKERS_ENV, "0")
    with pytest.raises(ConfigError, match="QUADESO_COMPILE_WORKERS must be a whole number"):
        warm.compile_workers()
    monkeypatch.setenv(warm.WORKERS_ENV, "3")
    assert warm.compile_workers() == 3


def test_a_second_process_waits_for_the_loop_another_is_compiling(tmp_path):
    import subprocess

    from quadeso.kernel.build import compile_lock

    kernel = kernel_for(composition(experiment_config("hover", "sf-eso", duration=0.1)))
    log = tmp_path / "order.txt"
    child = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import time
            from quadeso.compose import composition
            from quadeso.experiments import experiment_config
            from quadeso.kernel.build import compile_lock, kernel_for
            kernel = kernel_for(composition(experiment_config("hover", "sf-eso", duration=0.1)))
            with compile_lock(kernel):
                print("held", flush=True)
                time.sleep(0.5)
                open({str(log)!r}, "a").write("child\\n")
            """)], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "held"
    with compile_lock(kernel):
        log.open("a").write("parent\n")
    assert child.wait(timeout=60) == 0
    assert log.read_text() == "child\nparent\n"


# --- a damaged loop file in the cache --------------------------------------------------------


@pytest.mark.parametrize("damage", ["truncated", "bytes", "other code"])
def test_a_damaged_loop_file_in_the_cache_is_rewritten(damage, tmp_path, monkeypatch):
    """A cut-short or garbled loop file gave a SyntaxError on every run (and a different but
    valid file would have run other code): its content is compared and the file rewritten.
    Only the module is loaded here; nothing is compiled."""
    import os

    from quadeso.kernel import build

    comp = composition(experiment_config("hover", "sf-eso", duration=0.1))
    source = comp.source()
    name = build.kernel_name(comp, source)
    monkeypatch.setenv(build.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(build, "_LOADED", {})
    monkeypatch.delitem(sys.modules, name, raising=False)  # restored afterwards
    path = tmp_path / f"{name}.py"
    bad = {"truncated": source[:len(source) // 2].encode(),
           "bytes": b"\x00\xff\xfe garbage \x80" * 10,
           "other code": b"integrate = None\n"}[damage]
    path.write_bytes(bad)
    module = kernel_for(comp)
    assert path.read_text(encoding="utf-8") == source
    assert callable(module.integrate) and module.__file__ == str(path)
    assert not list(tmp_path.glob("*.tmp"))
    # An intact file is left as it is (numba's cache is keyed on its time stamp).
    monkeypatch.setattr(build, "_LOADED", {})
    os.utime(path, ns=(1_000_000_000, 1_000_000_000))
    kernel_for(comp)
    assert path.stat().st_mtime_ns == 1_000_000_000


# --- solve_ivp's budget of evaluations ---------------------------------------------------------


def test_solve_ivp_stops_at_its_budget_of_evaluations_and_says_so():
    from quadeso.errors import EvaluationBudgetError
    from quadeso.simulate import DEFAULT_IVP_MAX_EVALUATIONS
    from quadeso.status import Status

    assert DEFAULT_IVP_MAX_EVALUATIONS == 2_000_000
    sc = experiment_config("hover", "sf-eso", duration=1.0)
    with pytest.raises(EvaluationBudgetError) as err:
        simulate(sc, "solve_ivp", max_evaluations=3000)
    message = str(err.value)
    assert "\n" not in message
    for words in ("of 1 s", "budget of 3,000 right-hand-side evaluations", "max_evaluations",
                  "compiled engine", "--engine compiled"):
        assert words in message, message
    partial, used = err.value.partial, err.value.evaluations
    assert 3000 <= used < 3100  # stopped at the end of the step that used the budget up
    assert partial.status is Status.INTERRUPTED and partial.message == message
    assert 0.0 < partial.t_stop < 1.0 and partial.t[-1] <= partial.t_stop
    assert partial.signals.data.shape[0] == len(partial.t) > 1
    # The same run with room enough, or without a limit, ends as before.
    full = simulate(sc.with_(duration=0.1), "solve_ivp", max_evaluations=None)
    assert full.ok and full.t_stop == pytest.approx(0.1)
    assert simulate(sc.with_(duration=0.1), "solve_ivp").ok
    from quadeso.errors import ConfigError

    for bad in (0, 2.5, "many", True):
        with pytest.raises(ConfigError, match="max_evaluations"):
            simulate(sc, "solve_ivp", max_evaluations=bad)


def test_a_stiff_solve_ivp_run_on_the_cli_ends_in_one_line_naming_the_compiled_engine(
        monkeypatch, capsys):
    """`quadeso simulate --engine solve_ivp --omega-q 500 --duration 5` ran for minutes; at
    the default budget it stops after about a minute here, at this smaller one at once."""
    from quadeso.cli import main

    engine = importlib.import_module("quadeso.simulate")
    monkeypatch.setitem(engine.simulate.__kwdefaults__, "max_evaluations", 20_000)
    code = main(["simulate", "--engine", "solve_ivp", "--omega-q", "500", "--duration", "5"])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()
             and not line.startswith("quadeso: compiling the closed loop")]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("quadeso simulate: error: stopped at t = ")
    for words in ("20,000 right-hand-side evaluations", "--engine compiled"):
        assert words in lines[0], lines[0]


def test_the_bench_states_how_much_slower_short_runs_are():
    from quadeso.bench import _short_run_slowdown, format_table

    batch = {"1000": {"scenario_steps_per_s": 9e5, "seconds": 1.0, "scenario_duration_s": 5.0,
                      "runs_per_s": 90.0, "failed": 0, "failures": []},
             "10000": {"scenario_steps_per_s": 8e5, "seconds": 10.0,
                       "scenario_duration_s": 5.0, "runs_per_s": 80.0, "failed": 0,
                       "failures": []}}
    probe = {"n": 100, "steps_per_s": 2e5, "peak_rss_bytes": 2**20,
             "rss_before_batch_bytes": 2**20, "input_bytes": 0}
    assert _short_run_slowdown(batch, probe) == 4.0  # against the largest batch, not the first
    data = {"scenario": "s", "single_s": {}, "iae_x": {}, "ratio_to_compiled": {},
            "ns_per_rk4_step": {}, "throughput": {}, "batch": batch, "memory_probe": probe,
            "process_simulate_s": 1.0, "short_run_slowdown": 4.0}
    assert "0.20 M scenario-steps/s, 4.0x fewer than the batch of 10000 above" in format_table(
        data)
