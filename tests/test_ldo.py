"""The linear disturbance observer (LDO) against its closed forms and the nonlinear loop.

On a feedback-linearized axis the LDO is d_hat = lambda / (s + lambda) d: a first-order
low-pass of the lumped disturbance, in continuous time, and with the pole exp(-lambda h)
(ZOH) or 1 - lambda h (Euler) in sampled execution.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quadeso.batch import Batch, run_batch
from quadeso.blocks.control.pid import CascadedPID
from quadeso.blocks.estimation import Discretization, EsoInit, EsoSettings
from quadeso.blocks.estimation_ldo import LdoSettings
from quadeso.cli import main
from quadeso.compare import NOT_APPLICABLE, cases_of, format_ranking, plan, run_comparison
from quadeso.disturbances import Disturbance, DisturbanceEntry, constant_disturbance
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.scenario import InitialCondition
from quadeso.scenario_file import dump_scenario, loads_scenario
from quadeso.signals import Channel, Sine
from quadeso.simulate import simulate
from quadeso.status import Status

LAM = 70.0
AT_REFERENCE = InitialCondition(position=(1.0, -1.0, 2.0), yaw=0.0)
D = np.array([2.0, -1.0, 0.5])


def ldo_hover(disturbance: Disturbance, duration: float, **overrides):
    """SF-LDO holding the paper's set point from rest at it, disturbance on the linearized input."""
    return simulate(experiment_config("hover", "sf-ldo", disturbance=disturbance,
                                      entry=DisturbanceEntry.LINEARIZED_INPUT,
                                      initial=AT_REFERENCE, duration=duration, **overrides))


def test_continuous_ldo_is_the_first_order_response_to_a_constant_disturbance():
    r = ldo_hover(constant_disturbance(tuple(D)), 0.5, dt=0.001)  # RK4 error ~ (lambda dt)^5
    assert r.status is Status.OK and r.label == "SF-LDO"
    expected = D[None, :] * (1.0 - np.exp(-LAM * r.t))[:, None]
    assert np.max(np.abs(r.d_hat[:, :3] - expected)) < 1e-6
    assert np.all(r.d_hat[:, 3] == 0.0)  # no yaw observer


@pytest.mark.parametrize(("method", "other"), [("zoh", "euler"), ("euler", "zoh")])
def test_sampled_ldo_has_its_discrete_pole(method, other):
    h = 1.0 / 500.0
    poles = {"zoh": math.exp(-LAM * h), "euler": 1.0 - LAM * h}
    r = ldo_hover(constant_disturbance(tuple(D)), 0.1, execution="sampled", control_rate=500.0,
                  ldo=LdoSettings(discretization=Discretization(method)))
    assert r.status is Status.OK
    at = np.isclose(np.mod(r.t + 1e-9, h), 0.0, atol=1e-8)  # the control samples
    k = np.rint(r.t[at] / h)
    got = r.d_hat[at, :3]

    def response(a: float) -> np.ndarray:
        return D[None, :] * (1.0 - a ** k)[:, None]

    # Within a sample the nonlinear loop is not exactly v + d (the torques are held), which
    # leaves an error far below the difference between the two discretizations.
    assert np.max(np.abs(got - response(poles[method]))) < 2e-3 * np.max(np.abs(D))
    assert np.max(np.abs(got - response(poles[other]))) > 1e-2 * np.max(np.abs(D))


def test_closed_loop_error_is_the_linear_model_s_over_s_plus_lambda_times_sf():
    import control

    amp, freq = 2.0, 3.0
    r = ldo_hover(Disturbance(tx=Channel(terms=(Sine(amp, freq),))), 6.0)
    s = control.tf("s")
    # y'''' = -K (y - R) + d - d_hat with d_hat = lambda / (s + lambda) d:
    # y - R = s / ((s + lambda) (s + 3)^4) d.
    g = s / ((s + LAM) * (s + 3.0) ** 4)
    expected = control.forced_response(g, r.t, amp * np.sin(freq * r.t)).outputs
    got = r.signals["plant.x"] - r.signals["reference.x"]
    assert np.max(np.abs(got - expected)) < 1e-4 * np.max(np.abs(expected))
    # and SF alone lets 1 / (s + 3)^4 of the whole disturbance through: far more
    sf = simulate(experiment_config("hover", "sf", disturbance=r.scenario.disturbance,
                                    entry=DisturbanceEntry.LINEARIZED_INPUT,
                                    initial=AT_REFERENCE, duration=6.0))
    e_sf = sf.signals["plant.x"] - sf.signals["reference.x"]
    assert np.max(np.abs(e_sf)) > 10 * np.max(np.abs(got))


def test_ldo_low_passes_the_true_lumped_disturbance_of_the_paper_hover():
    import control

    r = simulate(experiment_config("hover", "sf-ldo", duration=10.0))
    assert r.status is Status.OK
    d = r.d_true[:, :3]
    lowpass = control.tf([LAM], [1.0, LAM])
    for j in range(3):
        expected = control.forced_response(lowpass, r.t, d[:, j]).outputs
        assert np.max(np.abs(r.d_hat[:, j] - expected)) < 1e-3 * np.max(np.abs(d[:, j]))


def test_ldo_rejects_the_paper_disturbance_better_than_sf():
    ldo = simulate(experiment_config("hover", "sf-ldo"))
    sf = simulate(experiment_config("hover", "sf"))
    for a in "xyz":
        assert ldo.metrics.iae[a] < 0.5 * sf.metrics.iae[a]


def test_batch_over_the_ldo_bandwidth_equals_single_runs():
    base = experiment_config("hover", "sf-ldo", duration=2.0)
    omegas = np.array([20.0, 70.0, 150.0])
    out = run_batch(Batch(base, {"estimator.omega_q": omegas}))
    for i, w in enumerate(omegas):
        single = simulate(base.with_(estimator=LdoSettings(omega_q=float(w))))
        for a in "xyz":
            assert out.metrics(i).iae[a] == pytest.approx(single.metrics.iae[a], rel=1e-12)


@pytest.mark.parametrize(("build", "match"), [
    (lambda: experiment_config("hover", "sf-ldo", conditions="realistic"),
     "LDO needs the true full state"),
    (lambda: experiment_config("hover", "pid").with_(estimator=LdoSettings()),
     "which controller PID does not have"),
    (lambda: experiment_config("hover", "sf-ldo", feedback="estimated"),
     "estimates only the disturbance"),
    (lambda: experiment_config("hover", "sf-ldo", execution="sampled", control_rate=30.0),
     "too long for the forward-Euler LDO"),
    (lambda: experiment_config("hover", "sf-ldo", dt=0.05), "too large for the LDO bandwidth"),
    (lambda: experiment_config("hover", "sf-ldo", eso_init="true"), "eso_init is an option"),
    (lambda: LdoSettings(omega_q=-1.0), "LDO omega_q must be > 0"),
    (lambda: experiment_config("hover", "sf-ldo", ldo=EsoSettings()),
     "option ldo must be an LdoSettings"),
])
def test_refusals(build, match):
    with pytest.raises(ConfigError, match=match):
        build()


def test_pid_record_is_not_an_estimator():
    with pytest.raises(ConfigError, match="EstimatorSettings"):
        experiment_config("hover", "pid").with_(estimator=CascadedPID())


def test_scenario_file_names_the_estimator_kind_and_round_trips():
    sc = experiment_config("hover", "sf-ldo", ldo=LdoSettings(omega_q=30.0, omega_psi=5.0))
    text = dump_scenario(sc)
    assert 'kind = "ldo"' in text
    assert loads_scenario(text) == sc
    eso = experiment_config("hover", "sf-eso")
    assert 'kind = "linear-eso"' in dump_scenario(eso)
    without_kind = dump_scenario(eso).replace('kind = "linear-eso"\n', "")
    assert loads_scenario(without_kind) == eso  # an [estimator] without kind is the ESO
    with pytest.raises(ConfigError, match=r"estimator\.kind: must be one of"):
        loads_scenario(text.replace('kind = "ldo"', 'kind = "kalman"'))
    with pytest.raises(ConfigError, match="unknown key; LdoSettings has kind, omega_q"):
        loads_scenario(text.replace('kind = "ldo"', 'kind = "ldo"\norder_q = 5'))


def test_comparison_lists_the_ldo_as_not_applicable_under_realistic_conditions():
    cases = cases_of(["hover:realistic"])
    with pytest.raises(ConfigError, match="LDO needs the true full state"):
        plan(["sf-ldo", "sf"], cases)
    planned = plan(["sf-ldo", "sf"], cases, skip_refused=True)
    assert [p.scenario is None for p in planned] == [True, False]
    rows = run_comparison(planned[:1])
    assert rows[0]["status"] == NOT_APPLICABLE and rows[0]["label"] == "SF-LDO"
    text = format_ranking(rows)
    assert "| - | SF-LDO |" in text and "SF-LDO cannot run this case: the LDO needs" in text
    with pytest.raises(ConfigError, match="LDO needs"):
        plan(["sf-ldo"], cases, skip_refused=True)  # nothing could run at all


def test_cli_runs_sf_ldo_with_its_bandwidth_and_refuses_eso_flags(capsys):
    assert main(["simulate", "--experiment", "hover", "--controller", "sf-ldo",
                 "--omega-q", "40", "--duration", "1", "--json"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("hover / SF-LDO / continuous")
    api = simulate(experiment_config("hover", "sf-ldo", duration=1.0,
                                     ldo=LdoSettings(omega_q=40.0)))
    assert json.loads(out.splitlines()[-1])["iae"]["x"] == api.metrics.iae["x"]
    assert main(["simulate", "--experiment", "hover", "--controller", "sf-ldo",
                 "--eso-init", "true", "--duration", "1"]) == 2
    assert "--eso-init sets an option of the ESO, and sf-ldo runs an LDO" in capsys.readouterr().err


def test_every_estimator_starts_from_the_first_measurement_in_a_batch():
    # ESO init 'measurement' in continuous execution: y_hat(0) is each scenario's own
    # initial position, also when a batch varies it.
    base = experiment_config("hover", "sf-eso", duration=0.01, eso_init=EsoInit.MEASUREMENT)
    starts = np.array([[0.0, 0.0, 0.0], [0.5, -0.2, 1.0]])
    out = run_batch(Batch(base, {"initial.position": starts}))
    for i, p in enumerate(starts):
        single = simulate(base.with_(initial=InitialCondition(position=tuple(p))))
        assert single.signals["estimation.x_0"][0] == p[0]
        assert out.metrics(i).iae["x"] == pytest.approx(single.metrics.iae["x"], rel=1e-12)


@pytest.mark.parametrize(("controller", "options"), [
    ("sf-ldo", {}), ("sf-eso", {"eso_init": EsoInit.MEASUREMENT})])
def test_every_engine_starts_the_estimator_from_the_first_measurement(controller, options):
    # From x = 0.5: the ESO's start sets y_hat(0) = 0.5, the LDO's d_hat(0) = 0; solve_ivp
    # integrates outside the kernel and must start the same way.
    cfg = experiment_config("hover", controller, duration=2.0,
                            initial=InitialCondition(position=(0.5, 0.0, 0.0)), **options)
    runs = {e: simulate(cfg, e) for e in ("compiled", "reference", "solve_ivp")}
    for r in runs.values():
        assert r.status is Status.OK
        assert r.d_hat[0, 0] == 0.0
    for a in "xyz":
        assert runs["reference"].metrics.iae[a] == pytest.approx(
            runs["compiled"].metrics.iae[a], rel=1e-12)
        assert runs["solve_ivp"].metrics.iae[a] == pytest.approx(
            runs["compiled"].metrics.iae[a], rel=1e-4)
