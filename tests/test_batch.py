"""Batches: equal to single runs, every varied value checked by name, failures isolated."""

import math

import numpy as np
import pytest

from quadeso.batch import VARYING, Batch, run_batch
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


@pytest.mark.parametrize("experiment,controller,options", [
    ("hover", "sf-eso", {}),
    ("circle", "sf", {}),
    ("circle", "sf-eso", {"feedback": "estimated"}),
    ("hover", "pid", {}),
    ("hover", "sf-eso", {"execution": "sampled", "control_rate": 250.0, "dt": 0.002,
                         "measurement_delay": 1}),
])
def test_a_batch_equals_its_single_runs(experiment, controller, options):
    base = experiment_config(experiment, controller, duration=4.0, **options)
    masses = np.array([0.55, 0.6, 0.7])
    out = run_batch(Batch(base, {"plant.mass": masses}))
    assert list(out.status) == ["ok"] * 3
    for i, m in enumerate(masses):
        single = simulate(base.with_(plant=base.plant.scaled(mass=m / base.plant.mass)))
        assert_same_metrics(out.metrics(i), single.metrics)


def test_varied_bandwidth_gains_and_phases_equal_single_runs():
    from dataclasses import replace

    from quadeso.blocks.estimation import EsoSettings
    from quadeso.signals import Channel, Sine

    base = experiment_config("hover", "sf-eso", duration=3.0)
    omegas = np.array([40.0, 90.0])
    from quadeso.blocks import disturbance

    phase = np.repeat(disturbance.pack(base.disturbance)["phase"][None], 2, axis=0)
    phase[1, 2, 0] = 1.0  # first term of T_z at phase 1 rad in scenario 1
    out = run_batch(Batch(base, {"estimator.omega_q": omegas, "disturbance.phase": phase}))
    for i, w in enumerate(omegas):
        dist = base.disturbance
        if i == 1:
            tz = dist.tz
            terms = (Sine(tz.terms[0].amplitude, tz.terms[0].frequency, 1.0), *tz.terms[1:])
            dist = replace(dist, tz=Channel(tz.offset, terms))
        single = simulate(base.with_(estimator=EsoSettings(omega_q=w), disturbance=dist))
        assert_same_metrics(out.metrics(i), single.metrics)


def test_varying_dt_alone_keeps_the_duration():
    base = experiment_config("hover", "sf", duration=2.0)
    out = run_batch(Batch(base, {"dt": [0.005, 0.0025, 0.001]}))
    np.testing.assert_allclose(out.t_stop, 2.0)
    single = simulate(base.with_(dt=0.0025))
    assert_same_metrics(out.metrics(1), single.metrics)


def test_one_failure_keeps_the_other_results():
    base = experiment_config("hover", "sf-eso", duration=2.0)
    r = run_batch(Batch(base, {"initial.thrust": [5.886, 6.0, 0.0, 5.5]}))
    assert list(r.status) == ["ok", "ok", "singular-thrust", "ok"]
    fails = r.failures()
    assert len(fails) == 1 and fails[0].startswith("scenario 2:") and "t = 0" in fails[0]
    single = simulate(base.with_(initial=InitialCondition(thrust=6.0)))
    assert_same_metrics(r.metrics(1), single.metrics)


@pytest.mark.parametrize("vary,message", [
    ({"controller.feedback": ["true", "nominal", 7]},
     r"scenario 2: controller.feedback must be one of \['true', 'nominal', 'estimated'\], got 7"),
    ({"disturbance.entry": ["force", 9]},
     r"scenario 1: disturbance.entry must be one of \['force', 'linearized-input'\], got 9"),
    ({"controller.k": np.array([[[81, 108, 54, 12]] * 3 + [[6, 9, 0, 0]],
                                [[81, -108, 54, 12]] * 3 + [[6, 9, 0, 0]]], dtype=float)},
     r"scenario 1: controller.k row 0 = \[81.0, -108.0, 54.0, 12.0\] makes the loop unstable"),
    ({"duration": [50.0, 1.7e-3]}, r"scenario 1: dt = 0.005 s does not divide duration"),
    ({"dt": [0.005, 0.003]}, r"scenario 1: dt = 0.003 s does not divide duration = 50 s"),
    ({"dt": [0.005, 0.005, 0.005, 0.005, 0.05]}, r"scenario 4: dt = 0.05 s is too large for "
                                                 r"the ESO bandwidth omega_q"),
    ({"plant.mass": [0.6, 0.6, math.nan]}, r"scenario 2: plant.mass must be a finite number > 0"),
    ({"plant.mass": [0.6, -1.0]}, r"scenario 1: plant.mass must be a finite number > 0"),
    ({"estimator.omega_q": [70.0, 1e300]}, r"scenario 1: estimator.omega_q = 1e\+300 rad/s "
                                           r"overflows"),
    ({"initial.thrust": [1.0, -1.0]}, r"scenario 1: initial.thrust must be a finite number >= 0"),
    ({"n_steps": [10, 1.7]}, r"unknown batch field 'n_steps' \(batches vary scenario fields"),
    ({"eso_order": [5, 2]}, r"unknown batch field 'eso_order'"),
    ({"plant.mass": np.ones((3, 2))}, r"'plant.mass' needs shape \(N\) for N scenarios"),
    ({"plant.mass": [0.6], "plant.ixx": [0.1, 0.2]}, "different numbers of scenarios"),
    ({"plant.mass": []}, "the batch is empty"),
    ({"plant.mass": ["heavy"]}, "must be an array of numbers"),
])
def test_every_bad_record_is_refused_with_index_and_field(vary, message):
    base = experiment_config("hover", "sf-eso")
    with pytest.raises(ConfigError, match=message):
        run_batch(Batch(base, vary))


def test_fields_of_another_controller_are_refused():
    with pytest.raises(ConfigError, match="belongs to feedback linearization"):
        Batch(experiment_config("hover", "pid"), {"controller.k": np.zeros((1, 4, 4))})
    with pytest.raises(ConfigError, match="needs an estimator"):
        Batch(experiment_config("hover", "sf"), {"estimator.omega_q": [50.0]})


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
    dt = np.full(7, base.dt)
    dt[6] = 0.05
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


def test_every_varying_field_has_a_unit_or_choices_and_a_description():
    for f in VARYING.values():
        assert f.description
        assert f.rule is not None or f.choices


def test_a_varied_model_is_not_replaced_by_the_varied_plant():
    from quadeso.blocks.control.dfl import FeedbackLinearization
    from quadeso.params import PAPER_QUADROTOR

    base = experiment_config("hover", "sf", duration=2.0)
    heavy = PAPER_QUADROTOR.scaled(mass=1.2)
    model = np.array([[m.mass, m.ixx, m.iyy, m.izz, m.gravity] for m in (PAPER_QUADROTOR,)])
    out = run_batch(Batch(base, {"plant.mass": [heavy.mass], "controller.model": model}))
    single = simulate(base.with_(plant=heavy, controller=FeedbackLinearization(
        compensate=False, model=PAPER_QUADROTOR),
        initial=InitialCondition(thrust=heavy.hover_thrust)))
    assert_same_metrics(out.metrics(0), single.metrics)
