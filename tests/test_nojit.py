"""The core run as plain Python (NUMBA_DISABLE_JIT=1) equals the compiled core."""

import json
import os
import subprocess
import sys

import numpy as np

from quadeso.experiments import experiment_config
from quadeso.simulate import simulate

SCRIPT = """
import json
from quadeso.experiments import experiment_config
from quadeso.simulate import simulate
r = simulate(experiment_config("circle", "sf-eso", duration=0.5), "reference")
print(json.dumps({"last": r.signals.data[-1].tolist(), "iae": r.metrics.iae}))
"""


def test_interpreted_core_equals_compiled():
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env,
                       timeout=600, check=True)
    pure = json.loads(p.stdout.strip().splitlines()[-1])
    r = simulate(experiment_config("circle", "sf-eso", duration=0.5))
    np.testing.assert_allclose(pure["last"], r.signals.data[-1], rtol=1e-9, atol=1e-12)
    for a, v in pure["iae"].items():
        assert v == np.float64(r.metrics.iae[a]) or abs(v / r.metrics.iae[a] - 1) < 1e-9
