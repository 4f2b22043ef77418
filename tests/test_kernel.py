"""Composition: one generated, cached loop per composition; a new controller is one module."""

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
