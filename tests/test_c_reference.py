"""The benchmark's hand-written C computes what the compiled core computes (needs gcc)."""

import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest

from quadeso import closed_loop as cl
from quadeso.config import EsoSettings
from quadeso.experiments import experiment_config

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


@pytest.fixture(scope="module")
def c_ref():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "c_reference.py"
    spec = importlib.util.spec_from_file_location("c_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.build()
    return module


@pytest.mark.parametrize("kw", [{}, {"feedback": "estimated"}, {"entry": "linearized-input"},
                                {"reference_feedforward": True},
                                {"eso": EsoSettings(omega_psi=10.0, order_q=6)}])
@pytest.mark.parametrize("experiment,controller", [("hover", "sf-eso"), ("circle", "sf")])
def test_c_equals_compiled(c_ref, experiment, controller, kw):
    sc = experiment_config(experiment, controller, duration=5.0, **kw).pack()
    status, steps, _, z, max_err = cl.integrate(sc[()], 0, np.zeros((0, cl.N_Z)),
                                                np.zeros((0, cl.N_SIG)))
    out = c_ref.run(sc)
    assert out["status"] == status and out["steps_done"] == steps
    np.testing.assert_allclose(out["z"], z, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out["max_err"], max_err, rtol=1e-9, atol=1e-12)
