"""Tuning and judging: a known optimum, reproducible and resumable searches, held-out draws
that never meet the training ones, intervals that cover."""

import math

import numpy as np
import pytest
from scipy import integrate

from quadeso.batch import Batch, run_batch
from quadeso.blocks.control import CONTROLLERS, make_controller
from quadeso.cli import main
from quadeso.disturbances import no_disturbance
from quadeso.errors import ConfigError, Interrupted
from quadeso.experiments import experiment_config
from quadeso.scenario_file import write_scenario
from quadeso.simulate import simulate
from quadeso.tuning import (
    Draws,
    Objective,
    Role,
    Search,
    Space,
    Training,
    apply_fragment,
    disjoint,
    format_judgement,
    interval,
    judge,
    load_fragment,
    load_fragments,
    paired_p,
    trained_cases,
    tune,
    with_nominal_model,
    write_tuning,
)

EXACT = Draws(n=1, mass=0.0, inertia=0.0, thrust_coefficient=0.0, phases=False)
"""One draw with no mismatch: the nominal plant."""


@pytest.fixture(scope="module")
def still_hover(tmp_path_factory):
    """A scenario file: the paper's hover with SF and no disturbance, 10 s."""
    path = tmp_path_factory.mktemp("cases") / "still.toml"
    write_scenario(experiment_config("hover", "sf", duration=10.0,
                                     disturbance=no_disturbance()), path)
    return path


# ------------------------------------------------------------------------------------------
# Every controller declares what can be tuned


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_declares_tunables_within_their_bounds(name):
    sc = experiment_config("hover", name)
    space = Space.of(sc)
    assert len(space) >= 1
    u = space.point(sc)
    assert np.all((0.0 < u) & (u < 1.0)), (space.keys, u)  # defaults inside the bounds
    values = space.values(u)
    tuned = space.apply(sc, values)
    for key, value in values.items():
        block, field = key.split(".")
        assert getattr(tuned, block).tuning()[field] == pytest.approx(value, rel=1e-12)
    if CONTROLLERS[name].name in ("sf-eso", "sf-ldo", "sf-eso-ff"):
        assert "estimator.omega_q" in space.keys


def test_the_pole_of_feedback_linearization_sets_the_paper_gains_at_3():
    ctrl, _ = make_controller("sf")
    assert ctrl.tuning() == {"position_pole": pytest.approx(3.0)}
    assert ctrl.tuned({"position_pole": 3.0}).gains.k[:3] == ((81.0, 108.0, 54.0, 12.0),) * 3
    with pytest.raises(ConfigError, match="no tunable 'gain'"):
        ctrl.tuned({"gain": 1.0})
    with pytest.raises(ConfigError, match="must be > 0"):
        make_controller("pid")[0].tuned({"position_bandwidth": -1.0})


# ------------------------------------------------------------------------------------------
# Tuning finds a known optimum


def test_tuning_the_sf_pole_finds_the_analytic_minimiser_of_iae_plus_effort(still_hover):
    # Without disturbance each axis of the feedback-linearized loop is (s + p)^4 acting on
    # the initial error a_j: e = a e^{-pt} (1 + pt + (pt)^2/2 + (pt)^3/6), so IAE = 4 a / p and
    # int v^2 = int (e'''')^2 = a^2 p^7 C with C = int_0^inf f''''(tau)^2 dtau.  The cost
    # A / p + w B p^7 is least at p* = (A / (7 w B))^(1/8).
    def f4(tau):  # the fourth derivative of e^-tau (1 + tau + tau^2/2 + tau^3/6)
        return math.exp(-tau) * (-tau**3 / 6 + 1.5 * tau**2 - 3 * tau + 1)

    c = integrate.quad(lambda t: f4(t) ** 2, 0, 60, epsabs=1e-14, limit=200)[0]
    ref = experiment_config("hover", "sf").reference
    a = np.array([abs(ref.x.offset), abs(ref.y.offset), abs(ref.z.offset)])
    big_a, big_b = 4.0 * a.sum(), c * float(np.sum(a**2))
    p_star = 2.2
    w = big_a / (7.0 * big_b * p_star**8)
    result = tune("sf", Training((str(still_hover),), EXACT), Objective(effort_weight=w),
                  Search(generations=40, popsize=6, seed=3))
    assert result.values["controller.position_pole"] == pytest.approx(p_star, rel=2e-3)
    assert result.cost == pytest.approx(big_a / p_star + w * big_b * p_star**7, rel=1e-3)
    assert result.cost < result.start_cost


# ------------------------------------------------------------------------------------------
# Reproducible, interruptible, resumable


SMALL = Training(("hover",), Draws(n=2), duration=2.0)
SEARCH = Search(generations=4, popsize=4, seed=7)


def _history(result):
    return [(g.best, g.median, g.values) for g in result.history]


def test_tuning_is_reproducible_from_its_seed_and_a_resume_equals_an_uninterrupted_run(
        tmp_path):
    whole = tune("pid", SMALL, Objective(), SEARCH)
    again = tune("pid", SMALL, Objective(), SEARCH)
    assert _history(whole) == _history(again) and whole.values == again.values
    other = tune("pid", SMALL, Objective(), Search(generations=4, popsize=4, seed=8))
    assert _history(other) != _history(whole)

    def stop_after_two(gen):
        if gen.number == 2:
            raise KeyboardInterrupt

    state = tmp_path / "pid.state"
    with pytest.raises(Interrupted) as info:
        tune("pid", SMALL, Objective(), SEARCH, state=state, on_generation=stop_after_two)
    partial = info.value.partial
    assert len(partial.history) == 2 and not partial.complete
    resumed = tune("pid", SMALL, Objective(), SEARCH, state=state, resume=True)
    assert resumed.complete and _history(resumed) == _history(whole)
    assert resumed.values == whole.values and resumed.cost == whole.cost
    with pytest.raises(ConfigError, match="holds another tuning"):
        tune("pid", SMALL, Objective(max_saturated_s=2.0), SEARCH, state=state, resume=True)
    state.write_bytes(b"garbage")
    with pytest.raises(ConfigError, match="not a quadeso tuning state"):
        tune("pid", SMALL, Objective(), SEARCH, state=state, resume=True)


# ------------------------------------------------------------------------------------------
# Draws: training and held-out never meet


@pytest.mark.parametrize("n,seed", [(4, 0), (32, 0), (1000, 5), (7, 2**30 - 1)])
def test_training_and_held_out_seeds_never_overlap(n, seed):
    d = Draws(n=n, seed=seed)
    train, held = d.seeds(Role.TRAINING), d.seeds(Role.HELD_OUT)
    assert len(set(train)) == len(set(held)) == n and not set(train) & set(held)
    assert disjoint(d) and disjoint(d, Draws(n=3 * n, seed=seed))
    assert disjoint(d, Draws(n=n, seed=(seed + 1) % 2**30))
    assert all(0 <= s < 2**63 for s in train + held)


def test_a_draw_is_the_same_for_any_number_of_draws_and_differs_between_roles():
    sc = with_nominal_model(experiment_config("hover", "pid", conditions="realistic"))
    few, many = Draws(n=2).changes(sc, Role.TRAINING), Draws(n=5).changes(sc, Role.TRAINING)
    held = Draws(n=2).changes(sc, Role.HELD_OUT)
    for key, values in few.items():
        assert many[key][:2] == values
        if key != "seed":
            assert held[key] != values
    assert "rotors.thrust_coefficient" in few and "plant.mass" in few
    assert all(abs(m / sc.plant.mass - 1) <= 0.1 for m in many["plant.mass"])
    assert not any(k.endswith(".phase") for k in few)  # wind, not the paper's sines
    ideal = Draws(n=2).changes(experiment_config("hover", "pid"), Role.TRAINING)
    assert sum(k.endswith(".phase") for k in ideal) >= 3
    assert "rotors.thrust_coefficient" not in ideal
    with pytest.raises(ConfigError, match="mass mismatch must be < 1"):
        Draws(mass=1.5)


# ------------------------------------------------------------------------------------------
# Judging: intervals cover, paired tests, failures kept


def test_the_95_percent_interval_covers_the_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(11)
    reps, hits = 2000, 0
    for _ in range(reps):
        mean, half = interval(rng.normal(5.0, 2.0, 32))
        hits += abs(mean - 5.0) <= half
    tolerance = 3.0 * math.sqrt(0.95 * 0.05 / reps)
    assert abs(hits / reps - 0.95) <= tolerance, hits / reps


def test_the_paired_test_tells_a_shift_from_noise():
    rng = np.random.default_rng(3)
    a = rng.normal(10.0, 3.0, 32)
    assert paired_p(a, a + 0.5 + rng.normal(0, 0.1, 32)) < 1e-6  # same draws, shifted
    assert paired_p(a, a + rng.normal(0, 0.1, 32)) > 0.01
    assert paired_p(a, a) == 1.0


def test_judging_ranks_by_mean_cost_keeps_failures_and_applies_fragments():
    draws = Draws(n=3)
    rows = judge(["sf-eso", "pid"], ["hover"], {}, draws, duration=2.0)
    assert [r["rank"] for r in rows] == [1, 2]
    assert rows[0]["cost"] <= rows[1]["cost"] and rows[0]["p_next"] is not None
    assert all(r["n"] == 3 and r["failures"] == 0 and not r["tuned"] for r in rows)
    # the earlier hand-picked PID (3, 20, 3 rad/s) flips in some realistic hovers: those runs
    # are counted, not dropped
    fragment = {"controller": {"kind": "pid", "position_bandwidth": 3.0,
                               "attitude_bandwidth": 20.0, "yaw_bandwidth": 3.0}}
    bad = judge(["pid"], ["hover:realistic"], {"pid": fragment}, draws, duration=3.0)
    assert bad[0]["tuned"] and bad[0]["failures"] == 1 and bad[0]["failed_status"] == [
        "flipped"]
    assert bad[0]["cost"] > Objective().failure_cost / 3  # the failed run is in the mean
    assert "1/3" in format_judgement(bad)
    # a controller that cannot run a case is refused, or listed as not applicable
    with pytest.raises(ConfigError, match="LDO"):
        judge(["sf-ldo"], ["hover:realistic"], {}, draws, duration=1.0)
    rows = judge(["sf-ldo", "pid"], ["hover:realistic"], {}, Draws(n=2), duration=1.0,
                 skip_refused=True)
    assert [r["controller"] for r in rows] == ["pid", "sf-ldo"] and rows[1]["rank"] is None
    assert "| - | sf-ldo | - | not applicable |" in format_judgement(rows)


# ------------------------------------------------------------------------------------------
# Fragments and files


def test_the_tuned_fragment_applies_to_any_scenario_of_that_controller(tmp_path):
    result = tune("sf-eso", SMALL, Objective(), Search(generations=2, popsize=4, seed=2))
    untuned = SMALL.bases("sf-eso")[0][1]
    assert result.untuned == untuned and result.spec["training"] == SMALL.spec()
    paths = write_tuning(result, tmp_path, figure=False)
    assert [p.name for p in paths] == ["sf-eso.toml", "sf-eso.json", "sf-eso_history.csv"]
    (tmp_path / "fig").mkdir()
    figure = write_tuning(result, tmp_path / "fig", figure=True)[-1]
    assert figure.name == "sf-eso_convergence.png" and figure.read_bytes()[:4] == b"\x89PNG"
    tables = load_fragment(tmp_path / "sf-eso.toml")
    assert set(tables) == {"controller", "estimator"} and tables["controller"]["kind"] == "dfl"
    assert "gains" in tables["controller"] and "omega_q" in tables["estimator"]
    other = experiment_config("circle", "sf-eso", conditions="realistic")
    applied = apply_fragment(other, tables)
    assert applied.controller.gains == result.scenario.controller.gains
    assert applied.estimator.omega_q == pytest.approx(result.values["estimator.omega_q"])
    assert applied.plant == other.plant and applied.controller.feedback == \
        other.controller.feedback
    assert load_fragments(tmp_path) == {"sf-eso": tables}
    with pytest.raises(ConfigError, match="tunes a controller of kind 'dfl'"):
        apply_fragment(experiment_config("hover", "pid"), tables)


# ------------------------------------------------------------------------------------------
# What the batch reports for the constraints


def test_the_batch_reports_the_rotors_saturated_time_of_each_run():
    sc = experiment_config("hover", "adrc", conditions="realistic", duration=3.0)
    batch = Batch(sc, {"seed": [1, 2]})
    res = run_batch(batch, progress=False)
    for i in range(2):
        single = simulate(batch.scenario(i))
        want = max(single.signals[f"actuation.sat_{j}"][-1] for j in range(1, 5))
        assert res.saturated_s[i] == pytest.approx(want, rel=1e-12, abs=1e-12)
    assert np.all(np.isnan(run_batch(Batch.replicate(experiment_config(
        "hover", "sf", duration=0.1), 2), progress=False).saturated_s))


def test_the_batch_reports_the_largest_tilt_and_the_thrust_deviation_of_each_run():
    # Realistic: rotors, so the applied thrust is the rotors', not the command.
    sc = experiment_config("hover", "pid", conditions="realistic", duration=2.0)
    batch = Batch(sc, {"seed": [1, 2]})
    res = run_batch(batch, progress=False)
    for i in range(2):
        single = simulate(batch.scenario(i))
        s, t = single.signals, single.t
        assert len(t) == round(2.0 / sc.dt) + 1  # every grid point is recorded
        # body z from earth z: cos(tilt) = cos(phi) cos(theta) for ZYX Euler angles
        tilt = np.arccos(np.cos(s["plant.phi"]) * np.cos(s["plant.theta"]))
        assert res.max_tilt[i] == pytest.approx(tilt.max(), rel=1e-12)
        assert single.metrics.max_tilt == res.max_tilt[i]
        weight = sc.plant.mass * sc.plant.gravity
        ratio = ((s["actuation.thrust"] - weight) / weight) ** 2
        # the RK4 quadrature against the trapezoid of the same grid
        assert res.thrust_rms[i] == pytest.approx(np.sqrt(np.trapezoid(ratio, t) / 2.0),
                                                  rel=1e-3)
        assert 0.0 < res.thrust_rms[i] < 1.0


def test_a_hover_at_rest_has_no_tilt_and_no_thrust_deviation():
    from quadeso.references import hover_reference

    sc = experiment_config("hover", "sf", duration=1.0, disturbance=no_disturbance())
    m = simulate(sc.with_(reference=hover_reference(sc.initial.position, sc.initial.yaw))).metrics
    assert m.max_tilt == 0.0 and m.thrust_rms == 0.0
    # a step of 2 m straight up tilts nothing, but the thrust leaves the weight
    up = simulate(sc.with_(reference=hover_reference((0.0, 0.0, 2.0), sc.initial.yaw))).metrics
    assert up.max_tilt == pytest.approx(0.0, abs=1e-12) and up.thrust_rms > 0.01


@pytest.mark.parametrize("field,limit,weight,value,cost", [
    ("max_tilt", "max_tilt_deg", "tilt_weight", np.radians(70.0), 20.0),   # 10 deg over, x2
    ("thrust_rms", "max_thrust_rms", "thrust_weight", 0.8, 60.0),          # 0.3 over, x200
])
def test_each_shared_constraint_costs_its_weight_times_the_excess(field, limit, weight, value,
                                                                  cost):
    from types import SimpleNamespace

    objective = Objective(**{limit: 60.0 if field == "max_tilt" else 0.5,
                             weight: 2.0 if field == "max_tilt" else 200.0})
    zeros = np.zeros((2, 4))
    run = {"iae": np.tile([1.0, 2.0, 3.0, 9.0], (2, 1)), "effort": zeros, "t_stop": np.full(2, 5.0),
           "status": np.array(["ok", "ok"]), "saturated_s": np.full(2, np.nan),
           "max_tilt": np.radians([10.0, 10.0]), "thrust_rms": np.array([0.1, 0.1])}
    run[field] = np.array([run[field][0], value])
    result = SimpleNamespace(**run, ok=run["status"] == "ok")
    costs = objective.costs(result, np.full(2, 5.0))
    assert costs[0] == pytest.approx(6.0)
    assert costs[1] == pytest.approx(6.0 + cost)


def test_the_margin_constraint_costs_the_disk_margin_short_of_its_minimum():
    from quadeso.linearize import linearize
    from quadeso.margins import loop_margins

    sc = experiment_config("hover", "sf")
    alpha = loop_margins(linearize(sc).loop_at_input(), "input all").disk_margin
    assert 0.5 < alpha < 0.9
    assert Objective().margin_penalty(sc) == 0.0  # off by default
    assert Objective(min_disk_margin=0.9, margin_weight=50.0).margin_penalty(sc) == \
        pytest.approx(50.0 * (0.9 - alpha))
    assert Objective(min_disk_margin=0.5).margin_penalty(sc) == 0.0
    # a loop that is unstable at hover counts as no margin at all
    bad = experiment_config("hover", "sf", execution="sampled", control_rate=100.0, dt=0.002,
                            measurement_delay=50)
    assert Objective(min_disk_margin=0.5, margin_weight=10.0).margin_penalty(bad) == 5.0


@pytest.mark.parametrize("options,words", [
    ({"max_tilt_deg": 0.0}, "max_tilt_deg must be > 0"),
    ({"max_tilt_deg": 180.0}, "below 180"),
    ({"max_thrust_rms": -0.1}, "max_thrust_rms"),
    ({"tilt_weight": float("nan")}, "tilt_weight"),
])
def test_bad_constraints_are_refused(options, words):
    with pytest.raises(ConfigError, match=words):
        Objective(**options)


# ------------------------------------------------------------------------------------------
# The command line


def test_tune_and_compare_tuned_from_the_command_line(tmp_path, capsys, still_hover):
    out = tmp_path / "tuned"
    code = main(["tune", "--controller", "sf", "pid", "--cases", str(still_hover),
                 "--draws", "1", "--duration", "2", "--generations", "2", "--popsize", "4",
                 "--no-figures", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "sf: cost" in text and "pid: cost" in text
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f"{n}{s}" for n in ("sf", "pid") for s in (".toml", ".json", "_history.csv",
                                                   ".state"))
    code = main(["compare", "--tuned", str(out), "--controllers", "sf", "pid", "--cases",
                 "hover", "--held-out", "2", "--duration", "2"])
    text = capsys.readouterr().out
    assert code == 0 and "held-out draws: 2" in text and "| yes |" in text
    # the default cases of a judgement
    assert trained_cases(out, ["sf", "pid"]) == [str(still_hover)]
    code = main(["compare", "--tuned", str(out), "--held-out", "2", "--duration", "1"])
    text = capsys.readouterr().out
    assert code == 0 and "**still**" in text and text.count("| yes |") == 2


@pytest.mark.parametrize("argv,words", [
    (["tune", "--controller", "pid"], "needs --out"),
    (["tune", "--controller", "pid", "--generations", "0", "--out", "{tmp}/o"],
     "generations must be >= 1"),
    (["tune", "--controller", "pid", "--draws", "0", "--out", "{tmp}/o"], "draws must be >= 1"),
    (["tune", "--controller", "pid", "--cases", "nowhere", "--out", "{tmp}/o"], "nowhere"),
    (["compare", "--tuned", "{tmp}/none"], "not a folder of tuned fragments"),
])
def test_bad_tuning_options_are_refused_in_one_line(argv, words, tmp_path, capsys):
    code = main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()
