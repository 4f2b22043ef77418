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
    fails = r.failures()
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


def test_varied_batch_equals_the_same_records():
    from quadeso.batch import VariedBatch

    base = experiment_config("hover", "sf-eso", duration=2.0)
    masses = np.array([0.5, 0.6, 0.7, 0.8, 0.9])
    plant = np.repeat(base.pack()["plant"][None], 5, axis=0)
    plant[:, MASS] = masses
    varied = run_batch(VariedBatch.from_config(base, plant=plant), chunk=2)
    records = replicate(base, 5)
    records["plant"][:, MASS] = masses
    full = run_batch(records)
    np.testing.assert_array_equal(varied.z_final, full.z_final)
    assert list(varied.status) == list(full.status)


def test_varied_batch_checks_every_chunk_before_running_any():
    from quadeso.batch import VariedBatch

    base = experiment_config("hover", "sf-eso", duration=1.0)
    dt = np.full(7, base.dt)
    dt[6] = 0.05
    b = VariedBatch.from_config(base, dt=dt)
    with pytest.raises(ConfigError, match=r"scenario 6: dt = 0\.05 s is too large"):
        run_batch(b, chunk=2)
    with pytest.raises(ConfigError, match="different numbers of scenarios"):
        VariedBatch.from_config(base, dt=dt, n_steps=np.ones(3, dtype=np.int64))
    with pytest.raises(ConfigError, match="unknown scenario field 'mass'"):
        VariedBatch.from_config(base, mass=dt)
    with pytest.raises(ConfigError, match=r"needs shape \(N, \(5,\)\)"):
        VariedBatch.from_config(base, plant=np.ones((7, 4)))
