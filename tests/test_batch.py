"""Batches: every scenario is a single scenario, checked and derived by the same code."""

import math
import sys
import tracemalloc

import numpy as np
import pytest

from quadeso.batch import Batch, run_batch
from quadeso.changes import apply_changes, keys_of
from quadeso.errors import ConfigError, Interrupted
from quadeso.experiments import experiment_config
from quadeso.scenario import InitialCondition
from quadeso.simulate import simulate
from quadeso.states import AXES

METRICS = ("iae", "ise", "itae", "effort", "max_abs")


def assert_same_metrics(batch_metrics, single_metrics):
    for a in AXES:
        for name in METRICS:
            assert getattr(batch_metrics, name)[a] == pytest.approx(
                getattr(single_metrics, name)[a], rel=1e-9, abs=1e-15), (name, a)
    for name in batch_metrics.SCALARS:
        assert getattr(batch_metrics, name) == pytest.approx(
            getattr(single_metrics, name), rel=1e-9, abs=1e-15), name


@pytest.mark.parametrize("experiment,controller,options", [
    ("hover", "sf-eso", {}),
    ("circle", "sf", {}),
    ("circle", "sf-eso", {"feedback": "estimated"}),
    ("hover", "pid", {}),
    ("hover", "sf-eso", {"execution": "sampled", "control_rate": 250.0, "dt": 0.002,
                         "measurement_delay": 1}),
    ("hover", "adrc", {"conditions": "realistic"}),
])
def test_a_batch_equals_its_single_runs(experiment, controller, options):
    base = experiment_config(experiment, controller, duration=2.0, **options)
    masses = np.array([0.5, 0.6, 0.7])
    out = run_batch(Batch(base, {"plant.mass": masses}))
    assert list(out.status) == ["ok"] * 3
    for i, m in enumerate(masses):
        single = simulate(base.with_(plant=base.plant.scaled(mass=m / base.plant.mass)))
        assert_same_metrics(out.metrics(i), single.metrics)


def test_rotors_start_at_the_hover_speed_of_each_scenarios_mass():
    # The rotors' initial speed is derived from the plant, as in a single run.
    base = experiment_config("hover", "sf-eso", conditions="realistic", duration=1.0)
    batch = Batch(base, {"plant.mass": [0.5, 0.7]})
    from quadeso.compose import pack

    for i, m in enumerate((0.5, 0.7)):
        single = base.with_(plant=base.plant.scaled(mass=m / base.plant.mass))
        np.testing.assert_array_equal(pack(batch.scenario(i)).z0, pack(single).z0)
    assert not np.array_equal(pack(batch.scenario(0)).z0, pack(batch.scenario(1)).z0)


def test_varied_bandwidth_and_phase_equal_single_runs():
    from dataclasses import replace

    from quadeso.blocks.estimation import EsoSettings
    from quadeso.signals import Channel, Sine

    base = experiment_config("hover", "sf-eso", duration=3.0)
    out = run_batch(Batch(base, {"estimator.omega_q": [40.0, 90.0],
                                 "disturbance.tz.terms[0].phase": [0.0, 1.0]}))
    for i, (w, phase) in enumerate(((40.0, 0.0), (90.0, 1.0))):
        tz = base.disturbance.tz
        terms = (Sine(tz.terms[0].amplitude, tz.terms[0].frequency, phase), *tz.terms[1:])
        dist = replace(base.disturbance, tz=Channel(tz.offset, terms))
        single = simulate(base.with_(estimator=EsoSettings(omega_q=w), disturbance=dist))
        assert_same_metrics(out.metrics(i), single.metrics)


def test_any_field_of_any_block_varies():
    base = experiment_config("hover", "adrc", conditions="realistic", duration=1.0)
    vary = {"controller.position_bandwidth": [2.0, 3.0], "rotors.time_constant": [0.02, 0.04],
            "sensors.position_noise": [0.0, 1e-3], "wind.mean": [[0.0, 0.0, 0.0],
                                                                [2.0, 0.0, 0.0]]}
    out = run_batch(Batch(base, vary))
    for i in range(2):
        single = simulate(apply_changes(base, {k: v[i] for k, v in vary.items()}))
        assert_same_metrics(out.metrics(i), single.metrics)
    assert out.iae[0, 0] != out.iae[1, 0]


def test_scenarios_of_other_blocks_run_on_their_own_loop():
    base = experiment_config("hover", "sf-eso", duration=1.0)
    tables = [{"kind": "pid"}, {"kind": "dfl", "compensate": True}]
    out = run_batch(Batch(base, {"controller": tables}))
    assert list(out.label) == ["PID", "SF-ESO"]
    assert_same_metrics(out.metrics(0), simulate(experiment_config(
        "hover", "pid", duration=1.0)).metrics)
    assert_same_metrics(out.metrics(1), simulate(base).metrics)


def test_varying_dt_alone_keeps_the_duration():
    base = experiment_config("hover", "sf", duration=2.0)
    out = run_batch(Batch(base, {"dt": [0.005, 0.0025, 0.001]}))
    np.testing.assert_allclose(out.t_stop, 2.0)
    assert_same_metrics(out.metrics(1), simulate(base.with_(dt=0.0025)).metrics)


def test_one_failure_keeps_the_other_results():
    base = experiment_config("hover", "sf-eso", duration=2.0)
    r = run_batch(Batch(base, {"initial.thrust": [5.886, 6.0, 0.0, 5.5]}))
    assert list(r.status) == ["ok", "ok", "singular-thrust", "ok"]
    fails = r.failures()
    assert len(fails) == 1 and fails[0].startswith("scenario 2:") and "t = 0" in fails[0]
    single = simulate(base.with_(initial=InitialCondition(thrust=6.0)))
    assert_same_metrics(r.metrics(1), single.metrics)


def _single_error(base, changes):
    try:
        apply_changes(base, changes)
    except ConfigError as err:
        return str(err)
    return None


# What a single scenario refuses, a batch refuses, naming the index and with the single
# path's own reason (each of these ran in batches before they shared the single path).
REFUSED = [
    ("hover", "sf-eso", {"conditions": "realistic"}, {"plant.mass": [0.6, 3.0]},
     "cannot lift"),
    ("hover", "pid", {}, {"dt": [0.005, 0.2]}, "too large for the PID"),
    ("hover", "se3", {}, {"plant.ixx": [0.005796, 1e-7], "plant.iyy": [0.005796, 1e-7]},
     "too large for the SE3"),
    ("hover", "sf-eso", {"execution": "sampled", "control_rate": 100.0, "dt": 0.01,
                         "measurement_delay": 5}, {"duration": [1.0, 0.03]},
     "measurement_delay"),
    ("hover", "sf-eso", {"conditions": "realistic"},
     {"controller.feedback": ["estimated", "true"]}, "oracle"),
    ("hover", "sf", {}, {"controller.gains.k": [[[81, 108, 54, 12]] * 3 + [[6, 9]],
                                                [[81, 108, 54, 12]] * 3 + [[6, 9, 1, 1]]]},
     "K_psi needs 2 entries"),
    ("hover", "sf", {}, {"controller.feedback": ["true", "estimated"]}, "give an estimator"),
    ("hover", "sf-eso", {}, {"controller.feedback": ["true", 7]}, "must be one of"),
    ("hover", "sf-eso", {}, {"disturbance.entry": ["force", 9]}, "must be one of"),
    ("hover", "sf-eso", {}, {"duration": [50.0, 1.7e-3]}, "shorter than one step"),
    ("hover", "sf-eso", {}, {"dt": [0.005, 0.003]}, "does not divide"),
    ("hover", "sf-eso", {}, {"dt": [0.005, 0.05]}, "too large for the ESO"),
    ("hover", "sf-eso", {}, {"plant.mass": [0.6, math.nan]}, "mass"),
    ("hover", "sf-eso", {}, {"plant.mass": [0.6, -1.0]}, "mass"),
    ("hover", "sf-eso", {}, {"estimator.omega_q": [70.0, 1e300]}, "omega_q"),
    ("hover", "sf-eso", {}, {"initial.thrust": [1.0, -1.0]}, "initial thrust"),
    ("hover", "sf-eso", {}, {"plant.mass": [0.6, "heavy"]}, "mass"),
    ("hover", "sf-eso", {}, {"plant.mass": [0.6, True]}, "mass"),
    ("hover", "sf-eso", {}, {"seed": [1, -1]}, "seed"),
    ("hover", "sf-eso", {}, {"seed": [1, 2.5]}, "seed"),
]


@pytest.mark.parametrize("experiment,controller,options,vary,reason", REFUSED)
def test_a_batch_refuses_exactly_what_the_single_scenario_refuses(experiment, controller,
                                                                   options, vary, reason):
    base = experiment_config(experiment, controller, **options)
    changes = {k: v[1] for k, v in vary.items()}
    single = _single_error(base, changes)
    assert single is not None and reason in single
    with pytest.raises(ConfigError) as err:
        run_batch(Batch(base, vary))
    assert str(err.value) == f"scenario 1: {single}"
    assert _single_error(base, {k: v[0] for k, v in vary.items()}) is None


@pytest.mark.parametrize("vary,message", [
    ({"n_steps": [10, 1.7]}, r"no such key 'n_steps': the scenario \(Scenario\) has"),
    ({"plant.mas": [0.6]}, r"no such key 'plant.mas': plant \(QuadrotorParams\) has mass"),
    ({"disturbance.tx.terms[9].phase": [1.0]}, r"disturbance.tx.terms has 4 entries"),
    ({"rotors.time_constant": [0.02]}, r"rotors is None in the base scenario"),
    ({"plant.mass": 0.6}, r"needs a sequence of values"),
    ({"plant.mass": [0.6], "plant.ixx": [0.1, 0.2]}, "different numbers of scenarios"),
    ({"plant.mass": []}, "the batch is empty"),
    ({"plant": [None], "plant.mass": [0.6]}, "changed as a whole|inside it"),
    ({"plant..mass": [0.6]}, "malformed key"),
])
def test_bad_keys_and_shapes_are_refused_when_the_batch_is_made(vary, message):
    with pytest.raises(ConfigError, match=message):
        Batch(experiment_config("hover", "sf-eso"), vary)


def test_every_key_the_base_lists_can_vary():
    base = experiment_config("hover", "sf-eso", conditions="realistic")
    keys = keys_of(base)
    assert {"plant.mass", "controller.gains.k", "rotors.time_constant",
            "sensors.position_noise", "wind.mean", "estimator.omega_q", "seed"} <= set(keys)
    assert "disturbance.tx.terms[0].phase" in keys_of(experiment_config("hover", "sf-eso"))
    for key in keys:
        assert len(Batch(base, {key: [None]})) == 1  # the key is accepted (values later)


def test_seeds_are_whole_numbers_from_the_batch_to_the_loop():
    base = experiment_config("hover", "adrc", conditions="realistic", duration=0.5)
    big = 2**53
    seeds = [5, 5 + 2**32, big, big + 1, 5]
    out = run_batch(Batch(base, {"seed": seeds}))
    iae = out.iae[:, 0]
    assert len(set(iae[:4].tolist())) == 4   # distinct seeds give distinct noise
    assert iae[4] == iae[0]                  # the same seed gives the same run
    assert Batch(base, {"seed": seeds}).scenario(3).seed == big + 1
    single = simulate(base.with_(seed=big + 1))
    assert_same_metrics(out.metrics(3), single.metrics)


def test_the_size_is_checked_before_anything_is_allocated():
    base = experiment_config("hover", "sf-eso")
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=r"at most [\d,]+ scenarios fit"):
            Batch.replicate(base, 10**12)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000
    with pytest.raises(ConfigError, match="scenarios fit"):
        Batch.replicate(base, 2**70)


def test_the_memory_budget_can_be_set(monkeypatch):
    base = experiment_config("hover", "sf-eso")
    monkeypatch.setenv("QUADESO_BATCH_MEMORY", "1e6")
    with pytest.raises(ConfigError, match=r"at most 1,953 scenarios fit"):
        Batch.replicate(base, 10_000)
    assert len(Batch.replicate(base, 1953)) == 1953
    monkeypatch.setenv("QUADESO_BATCH_MEMORY", "lots")
    with pytest.raises(ConfigError, match="QUADESO_BATCH_MEMORY must be a number"):
        Batch.replicate(base, 2)


def test_bad_run_arguments_are_refused():
    b = Batch.replicate(experiment_config("hover", "sf", duration=1.0), 2)
    for chunk in (0, -1, 2.5, True):
        with pytest.raises(ConfigError, match="chunk"):
            run_batch(b, chunk=chunk)
    with pytest.raises(ConfigError, match="progress"):
        run_batch(b, progress=5)
    with pytest.raises(ConfigError, match="whole number >= 1"):
        Batch.replicate(experiment_config("hover", "sf"), 2.5)
    with pytest.raises(ConfigError, match="needs a quadeso Batch"):
        run_batch(np.zeros(3))


def test_every_chunk_is_checked_before_any_runs():
    base = experiment_config("hover", "sf-eso", duration=1.0)
    dt = [base.dt] * 6 + [0.05]
    calls = []
    with pytest.raises(ConfigError, match=r"scenario 6: dt = 0\.05 s is too large"):
        run_batch(Batch(base, {"dt": dt}), chunk=2, progress=lambda d, n: calls.append(d))
    assert calls == []


def test_interrupted_batch_keeps_finished_chunks():
    b = Batch.replicate(experiment_config("hover", "sf", duration=1.0), 6)
    calls = []

    def progress(done, total):
        calls.append(done)
        if done >= 2:
            raise KeyboardInterrupt

    with pytest.raises(Interrupted) as stopped:
        run_batch(b, chunk=2, progress=progress)
    r = stopped.value.partial
    assert r.completed == 2
    assert list(r.status) == ["ok", "ok"] + ["not-run"] * 4
    # what did not run has no metrics, what ran has its own
    for metric in (r.iae, r.ise, r.itae, r.effort, r.max_abs, r.rms):
        assert np.isnan(metric[2:]).all() and np.isfinite(metric[:2]).all()
    assert np.isnan(r.max_tilt[2:]).all() and np.isnan(r.thrust_rms[2:]).all()
    assert (r.max_tilt[:2] >= 0).all() and np.isfinite(r.thrust_rms[:2]).all()


def test_a_varied_model_is_not_replaced_by_the_varied_plant():
    from quadeso.blocks.control.dfl import FeedbackLinearization
    from quadeso.params import PAPER_QUADROTOR

    base = experiment_config("hover", "sf", duration=2.0)
    heavy = PAPER_QUADROTOR.scaled(mass=1.2)
    out = run_batch(Batch(base, {"plant.mass": [heavy.mass],
                                 "controller.model": [PAPER_QUADROTOR]}))
    single = simulate(base.with_(plant=heavy, controller=FeedbackLinearization(
        compensate=False, model=PAPER_QUADROTOR),
        initial=InitialCondition(thrust=heavy.hover_thrust)))
    assert_same_metrics(out.metrics(0), single.metrics)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="packing processes are forked "
                    "on Linux only")
def test_scenarios_packed_in_processes_run_as_packed_in_one(monkeypatch):
    import quadeso.batch as batch_module

    base = experiment_config("hover", "sf-eso", duration=0.2)
    rng = np.random.default_rng(3)
    vary = {"disturbance.tx.terms[0].phase": rng.uniform(0, 2 * np.pi, 9),
            "plant.mass": rng.uniform(0.4, 0.6, 9)}
    here = run_batch(Batch(base, vary), chunk=2)
    monkeypatch.setattr(batch_module, "PACK_PROCESSES_FROM", 4)
    monkeypatch.setattr(batch_module, "BATCH_THREADS", 2)
    pools = []
    real = batch_module.multiprocessing.get_context

    def spied(method):
        pools.append(method)
        return real(method)

    monkeypatch.setattr(batch_module.multiprocessing, "get_context", spied)
    forked = run_batch(Batch(base, vary), chunk=2)
    assert pools == ["fork"]
    for name in ("status", "t_stop", "iae", "ise", "effort", "max_abs", "max_tilt", "label"):
        np.testing.assert_array_equal(getattr(forked, name), getattr(here, name), err_msg=name)
    # a daemonic process (a study's worker) may not start processes: it packs them itself
    monkeypatch.setattr(batch_module.multiprocessing.current_process(), "daemon", True,
                        raising=False)
    pools.clear()
    in_worker = run_batch(Batch(base, vary), chunk=2)
    assert pools == [] and np.array_equal(in_worker.iae, here.iae)
    monkeypatch.undo()
    monkeypatch.setattr(batch_module, "PACK_PROCESSES_FROM", 4)
    monkeypatch.setattr(batch_module, "BATCH_THREADS", 2)
    # the first refused scenario is the one named, whichever process found it
    bad = dict(vary, **{"plant.mass": np.r_[vary["plant.mass"][:5], -1.0, 0.5, -2.0, 0.5]})
    with pytest.raises(ConfigError, match=r"^scenario 5: plant.mass"):
        run_batch(Batch(base, bad), chunk=2)
