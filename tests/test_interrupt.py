"""Ctrl-C stops every engine within a moment, keeps what finished and says so."""

import json
import subprocess
import sys

import pytest

# Each case runs in a child process: a SIGINT sent to the test process itself could land
# outside the code under test.  The child warms its loop, then interrupts a long run of it.
CHILD = r"""
import json, os, signal, sys, threading
import numpy as np
from quadeso import Batch, experiment_config, run_batch, simulate
from quadeso.errors import Interrupted

case = sys.argv[1]
def soon(delay):
    threading.Timer(delay, lambda: os.kill(os.getpid(), signal.SIGINT)).start()

out = {}
try:
    if case == "batch":
        run_batch(Batch.replicate(experiment_config("hover", "sf-eso", duration=0.05), 2))
        # Interrupt during the second chunk, so that the first one has finished.
        run_batch(Batch.replicate(experiment_config("hover", "sf-eso", duration=200.0), 64),
                  chunk=16, progress=lambda done, total: soon(0.05) if done == 16 else None)
        out["error"] = "not interrupted"
    else:
        engine = case
        simulate(experiment_config("hover", "sf-eso", duration=0.05), engine)
        long = 1e5 if engine == "compiled" else 50.0
        soon(1.0)
        simulate(experiment_config("hover", "sf-eso", duration=long, record=False), engine)
        out["error"] = "not interrupted"
except Interrupted as stop:
    p = stop.partial
    if case == "batch":
        out = {"completed": p.completed, "status": sorted(set(p.status)),
               "ok_iae_finite": bool(np.isfinite(p.iae[p.ok]).all()), "n": len(p.status)}
    else:
        out = {"status": p.status.value, "t_stop": p.t_stop, "message": p.message,
               "iae_finite": bool(np.isfinite(list(p.metrics.iae.values())).all())}
print(json.dumps(out))
"""


@pytest.mark.parametrize("engine", ["compiled", "reference", "solve_ivp"])
def test_ctrl_c_stops_a_single_run_and_keeps_its_result(engine):
    p = subprocess.run([sys.executable, "-c", CHILD, engine], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out.get("status") == "interrupted", out
    assert out["t_stop"] > 0
    assert out["iae_finite"]
    assert "interrupted" in out["message"]


def test_ctrl_c_stops_a_batch_and_keeps_the_finished_scenarios():
    p = subprocess.run([sys.executable, "-c", CHILD, "batch"], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert 16 <= out["completed"] < out["n"], out
    assert "not-run" in out["status"] and "ok" in out["status"]
    assert out["ok_iae_finite"]


CLI_CHILD = r"""
import importlib, os, signal, sys, threading
from quadeso.cli import main

sim = importlib.import_module("quadeso.simulate")  # the module, not the function

original = sim.simulate
def simulate_then_interrupt(scenario, *args, **kwargs):
    if scenario.duration > 1.0:  # the long run, not the CLI's warm-up
        threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    return original(scenario, *args, **kwargs)
sim.simulate = simulate_then_interrupt
sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_in_the_cli_exits_130_and_says_so():
    p = subprocess.run([sys.executable, "-c", CLI_CHILD, "simulate", "--metrics-only",
                        "--duration", "100000", "--json"], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 130, p.stderr
    assert "interrupted" in p.stderr and "Traceback" not in p.stderr
    record = json.loads(p.stdout.strip().splitlines()[-1])
    assert record["status"] == "interrupted" and record["t_stop"] > 0
