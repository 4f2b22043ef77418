"""The batch engine: equal to single runs, validation naming the scenario, failures isolated."""

import math

import numpy as np
import pytest

from quadeso.batch import pack_batch, replicate, run_batch, single_metrics
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.params import MASS
from quadeso.simulate import simulate
from quadeso.states import AXES


def test_one_scenario_in_a_batch_equals_the_single_run():
    configs = [experiment_config("hover", "sf-eso", duration=5.0),
               experiment_config("circle", "sf", duration=5.0),
               experiment_config("circle", "sf-eso", duration=5.0, feedback="estimated")]
    batch = run_batch(pack_batch(configs))
    for i, cfg in enumerate(configs):
        single = simulate(cfg).metrics
        got = single_metrics(batch, i)
        for a in AXES:
            for name in ("iae", "ise", "itae", "effort", "max_abs"):
                assert getattr(got, name)[a] == pytest.approx(getattr(single, name)[a],
                                                              rel=1e-9, abs=1e-15)


def test_batch_varies_parameters_and_keeps_other_results_when_one_fails():
    base = experiment_config("hover", "sf-eso", duration=5.0)
    b = replicate(base, 4)
    b["plant"][:, MASS] = [0.6, 0.7, 0.8, 0.6]
    b["x0"][3, 6] = 0.0  # zero initial thrust: singular at t = 0
    r = run_batch(b)
    assert list(r.status[:3]) == ["ok"] * 3
    assert r.status[3] == "singular-thrust"
    assert len(set(np.round(r.iae[:3, 2], 9))) == 3
    fails = r.failures(b["dt"])
    assert len(fails) == 1 and fails[0].startswith("scenario 3:") and "t = 0" in fails[0]


def test_batch_validation_names_the_bad_scenario():
    b = replicate(experiment_config("hover", "sf-eso", duration=1.0), 5)
    b["plant"][2, MASS] = math.nan
    with pytest.raises(ConfigError, match="scenario 2: field 'plant'"):
        run_batch(b)
    b = replicate(experiment_config("hover", "sf-eso", duration=1.0), 5)
    b["dt"][4] = 0.05
    with pytest.raises(ConfigError, match=r"scenario 4: dt = 0\.05 s is too large"):
        run_batch(b)
    b = replicate(experiment_config("hover", "sf-eso", duration=1.0), 5)
    b["model"][1, MASS] = -1.0
    with pytest.raises(ConfigError, match="scenario 1: model parameters must be positive"):
        run_batch(b)


def test_interrupted_batch_keeps_finished_chunks():
    b = replicate(experiment_config("hover", "sf", duration=1.0), 6)
    calls = []

    def progress(done, total):
        calls.append(done)
        if done >= 2:
            raise KeyboardInterrupt

    r = run_batch(b, chunk=2, progress=progress)
    assert r.completed == 2
    assert list(r.status) == ["ok", "ok"] + ["not-run"] * 4
