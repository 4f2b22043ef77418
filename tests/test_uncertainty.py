"""Uncertainty studies: the probability of flying and the IAE of each controller on random vehicles.

The interval against the binomial distribution; the shipped studies' draws (bounds, the
nominal model kept, the same draws for every controller and condition, every built-in
controller); a tiny version of the realistic study run through the Python API, whose summary
must count every run of the dataset, failed ones included; the command and its refusals.
"""

import dataclasses
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom, norm

from quadeso.blocks.control import CONTROLLERS
from quadeso.cli import main
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.study import load_study, run_study, study_from_text
from quadeso.summary import Dataset, load_dataset
from quadeso.tuning.draws import with_nominal_model
from quadeso.uncertainty import (
    NOT_APPLICABLE,
    NOT_RUN,
    TOTAL,
    check_uncertainty,
    condition_rows,
    controller_figure,
    flight_probability,
    format_uncertainty,
    paired,
    refusal,
)

STUDIES = Path(__file__).resolve().parents[1] / "studies"
IDEAL = STUDIES / "uncertainty_ideal.toml"
REALISTIC = STUDIES / "uncertainty_realistic.toml"

# Relative half-widths of the uniform draws the study files state, around the nominal vehicle.
HALF_WIDTHS = {"plant.mass": 0.2, "plant.ixx": 0.3, "plant.iyy": 0.3, "plant.izz": 0.3,
               "rotors.thrust_coefficient": 0.1}
MOTOR_LAG = (0.010, 0.060)
"""Bounds of the rotors' time constant [s]."""
REALISTIC_OMEGA_Q = 20.0
"""The ESO bandwidth of SF, SF-ESO and SF-ESO+FF in the realistic study [rad/s]."""


# ---------------------------------------------------------------------------------------------
# The probability of flying and its interval


@pytest.mark.parametrize("n", [1, 7, 64])
def test_clopper_pearson_bounds_are_the_binomial_tails(n):
    """Each exact bound is where the binomial tail of the observed count is alpha/2."""
    alpha = 0.05
    for k in range(n + 1):
        p = flight_probability(k, n, 0.95, "exact")
        assert p.estimate == k / n
        if k == 0:
            assert p.low == 0.0
        else:  # P(X >= k | low) = alpha/2
            assert binom.sf(k - 1, n, p.low) == pytest.approx(alpha / 2, rel=1e-6)
        if k == n:
            assert p.high == 1.0
        else:  # P(X <= k | high) = alpha/2
            assert binom.cdf(k, n, p.high) == pytest.approx(alpha / 2, rel=1e-6)


@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_wilson_interval_is_the_score_interval(confidence):
    """Wilson's interval: (p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)."""
    z = norm.ppf(0.5 + confidence / 2)
    for n in (5, 64, 256):
        for k in range(n + 1):
            q = k / n
            centre = (q + z * z / (2 * n)) / (1 + z * z / n)
            half = z * math.sqrt(q * (1 - q) / n + z * z / (4 * n * n)) / (1 + z * z / n)
            p = flight_probability(k, n, confidence, "wilson")
            assert p.low == pytest.approx(max(0.0, centre - half), abs=1e-12)
            assert p.high == pytest.approx(min(1.0, centre + half), abs=1e-12)
            assert p.low <= q <= p.high


def _bounds(n, method):
    """Lower and upper bounds of the interval of every count 0..n."""
    ci = [flight_probability(k, n, 0.95, method) for k in range(n + 1)]
    return np.array([c.low for c in ci]), np.array([c.high for c in ci])


def _coverage(n, p, bounds):
    """P(the interval covers p) when the count is binomial(n, p)."""
    low, high = bounds
    return float(binom.pmf(np.arange(n + 1), n, p)[(low <= p) & (p <= high)].sum())


def test_intervals_cover_the_probability_as_the_binomial_distribution_says():
    """Coverage computed exactly from the binomial distribution, on 64 draws.

    Clopper-Pearson never covers less than 95 % (it is conservative by construction);
    Wilson's covers 95 % on average over p, and no less than 93 % anywhere on the grid.
    """
    n = 64
    grid = np.linspace(0.02, 0.98, 49)
    exact_bounds, wilson_bounds = _bounds(n, "exact"), _bounds(n, "wilson")
    exact = [_coverage(n, p, exact_bounds) for p in grid]
    wilson = [_coverage(n, p, wilson_bounds) for p in grid]
    assert min(exact) >= 0.95
    assert min(wilson) >= 0.93
    assert np.mean(wilson) == pytest.approx(0.95, abs=0.005)


def test_simulated_flights_are_covered_at_the_nominal_rate():
    """2,000 synthetic studies of 64 runs at p = 0.8: the Wilson interval covers p in
    95 % of them, within the binomial tolerance of 2,000 repetitions (4 standard errors)."""
    rng = np.random.default_rng(7)
    flew = rng.binomial(64, 0.8, size=2000)
    intervals = {int(k): flight_probability(int(k), 64) for k in np.unique(flew)}
    hits = sum(1 for k in flew if intervals[int(k)].low <= 0.8 <= intervals[int(k)].high)
    expected = _coverage(64, 0.8, _bounds(64, "wilson"))
    assert abs(hits / 2000 - expected) <= 4 * math.sqrt(expected * (1 - expected) / 2000)


@pytest.mark.parametrize("args, message", [
    ((3, 2), "runs that flew must be <= 2"),
    ((-1, 2), "runs that flew must be >= 0"),
    ((0, 0), "runs must be >= 1"),
    ((1.5, 2), "whole number"),
    ((1, 2, 1.0), "confidence level"),
    ((1, 2, 0.95, "wald"), "interval method"),
])
def test_bad_counts_and_levels_are_refused(args, message):
    with pytest.raises(ConfigError, match=message):
        flight_probability(*args)


# ---------------------------------------------------------------------------------------------
# Summaries of synthetic datasets: every run is counted


def _synthetic(runs, keys=("plant.mass",), axes=None):
    """A dataset of ``runs``: (label, status, iae_x, iae_y, iae_z) per row, one draw each."""
    n = len(runs)
    columns = {"index": list(range(n)), "label": [r[0] for r in runs],
               "status": [r[1] for r in runs],
               "t_fail": [None if r[1] == "ok" else 1.0 + i for i, r in enumerate(runs)],
               "iae_x": [r[2] for r in runs], "iae_y": [r[3] for r in runs],
               "iae_z": [r[4] for r in runs]}
    for k in keys:
        columns[k] = [0.6 + 0.01 * (i % 4) for i in range(n)]
    axes = axes or [{"kind": "random", "keys": list(keys)}]
    return Dataset(columns, tuple(keys), {"study": {"axes": axes}}, Path("synthetic"))


def test_a_failed_run_is_counted_never_dropped():
    runs = [("SF", "ok", 1.0, 2.0, 3.0), ("SF", "flipped", 50.0, 60.0, 70.0),
            ("SF", "ok", 2.0, 2.0, 2.0), ("SF", "diverged", np.nan, np.nan, np.nan),
            ("PID", "flipped", 9.0, 9.0, 9.0), ("PID", "flipped", 9.0, 9.0, 9.0),
            ("PID", "singular-roll", 9.0, 9.0, 9.0), ("PID", "flipped", 9.0, 9.0, 9.0)]
    rows = condition_rows(_synthetic(runs), "test", controllers=[])
    sf, pid = rows
    assert (sf.controller, sf.n, sf.flew, sf.failed) == ("sf", 4, 2, 2)
    assert sf.failures == {"diverged": 1, "flipped": 1}
    assert sf.t_fail == (2.0, 4.0)
    assert sf.probability.estimate == 0.5
    # Statistics are over the runs that flew only: the flipped run's IAE is not in them.
    assert sf.iae[TOTAL].median == pytest.approx(np.median([6.0, 6.0]))
    assert sf.iae["x"].p95 == pytest.approx(np.percentile([1.0, 2.0], 95))
    assert np.isnan(sf.samples[TOTAL][1]) and sf.samples[TOTAL][0] == 6.0
    assert (pid.n, pid.flew, pid.failures) == (4, 0, {"flipped": 3, "singular-roll": 1})
    assert pid.iae[TOTAL] is None and pid.probability.high < 1.0
    text = format_uncertainty(rows)
    assert "| test | SF | 2/4 |" in text and "2 (diverged 1, flipped 1, at t = 2-4 s)" in text
    assert "| test | PID | 0/4 | 0.000 [" in text and "4 (flipped 3, singular-roll 1" in text


def test_controllers_the_dataset_lacks_are_listed_with_the_reason():
    """Every registered controller appears: not applicable (with its refusal) or not run."""
    from quadeso.scenario_file import dump_scenario

    realistic = experiment_config("hover", "sf-eso", conditions="realistic")
    data = _synthetic([("PID", "ok", 1.0, 1.0, 1.0)])
    data = dataclasses.replace(data, manifest={**data.manifest,
                                               "base_scenario": dump_scenario(realistic)})
    rows = condition_rows(data, "realistic")
    assert [r.controller for r in rows] == list(CONTROLLERS)
    by = {r.controller: r for r in rows}
    assert by["pid"].applicable and by["pid"].n == 1
    assert by["sf-ldo"].status == NOT_APPLICABLE and "true full state" in by["sf-ldo"].reason
    assert by["sf-ldo"].reason == refusal(realistic, "sf-ldo")
    assert all(by[c].status == NOT_RUN for c in CONTROLLERS if c not in ("pid", "sf-ldo"))
    assert "* SF-LDO (realistic), not applicable: the LDO needs" in format_uncertainty(rows)
    ideal = experiment_config("hover", "sf-eso")
    assert all(refusal(ideal, c) is None for c in CONTROLLERS)


def test_studies_that_vary_more_than_the_vehicle_are_refused():
    grid = _synthetic([("SF", "ok", 1.0, 1.0, 1.0)], keys=("plant.mass", "estimator.omega_q"),
                      axes=[{"kind": "grid", "keys": ["estimator.omega_q"]},
                            {"kind": "random", "keys": ["plant.mass"]}])
    with pytest.raises(ConfigError, match=r"'estimator\.omega_q', which is neither a random"):
        check_uncertainty(grid)
    twice = _synthetic([("SF-ESO", "ok", 1.0, 1.0, 1.0), ("SF-ESO", "ok", 1.0, 1.0, 1.0)],
                       keys=("plant.mass", "estimator"),
                       axes=[{"kind": "zip", "keys": ["estimator"]},
                             {"kind": "random", "keys": ["plant.mass"]}])
    twice.columns["estimator"] = ['{"omega_q": 20.0}', '{"omega_q": 70.0}']
    with pytest.raises(ConfigError, match="SF-ESO runs with 2 different estimator tables"):
        condition_rows(twice, "x", controllers=[])

def test_the_figure_ends_each_curve_at_the_probability_of_flying():
    runs = [("ADRC", "ok", float(i), 1.0, 1.0) for i in range(1, 7)] + \
        [("ADRC", "flipped", 0.0, 0.0, 0.0)] * 2
    rows = condition_rows(_synthetic(runs), "realistic", controllers=[])
    fig = controller_figure(rows)
    line = fig.axes[0].lines[0]
    assert line.get_ydata()[-1] == pytest.approx(6 / 8)
    assert max(line.get_xdata()) == pytest.approx(8.0)
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert "2 failed" in texts
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["realistic: 6/8 flew, 2 flipped"]
    import matplotlib.pyplot as plt

    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# The shipped studies


@pytest.fixture(scope="module")
def studies():
    return load_study(IDEAL), load_study(REALISTIC)


def _draws(study):
    axis = next(a for a in study.axes if a.kind == "random")
    return {k: np.asarray(v) for k, v in zip(axis.keys, axis.values, strict=True)}


def test_draws_lie_within_their_stated_bounds(studies):
    for study in studies:
        base = study.base
        for key, values in _draws(study).items():
            if key == "rotors.time_constant":
                low, high = MOTOR_LAG
            else:
                record, name = key.split(".")
                nominal = getattr(getattr(base, record), name)
                low, high = nominal * (1 - HALF_WIDTHS[key]), nominal * (1 + HALF_WIDTHS[key])
                spec = next(a for a in study.axes if a.kind == "random").definition["vary"][key]
                assert (spec["low"], spec["high"]) == pytest.approx((low, high), rel=1e-12)
            assert np.all((values >= low) & (values <= high)), key
            # Uniform: the draws spread over the range, not bunched at its middle.
            u = (values - low) / (high - low)
            assert u.min() < 0.1 and u.max() > 0.9, key
    ideal, realistic = (set(_draws(s)) for s in studies)
    assert ideal == {"plant.mass", "plant.ixx", "plant.iyy", "plant.izz"}
    assert realistic == ideal | {"rotors.time_constant", "rotors.thrust_coefficient"}


def test_every_controller_flies_the_same_vehicles(studies):
    """Draw p is the same vehicle for every controller, and the same mass and inertia in both
    conditions; the controller keeps the nominal model while the plant differs from it."""
    ideal, realistic = studies
    for study in studies:
        n_controllers, n_draws = study.shape
        assert n_draws == 256
        for c in range(n_controllers):
            for p in (0, 17, n_draws - 1):
                a, b = study.point(p), study.point(c * n_draws + p)
                assert {k: v for k, v in a.items() if k not in ("controller", "estimator")} \
                    == {k: v for k, v in b.items() if k not in ("controller", "estimator")}
                sc = study.scenario(c * n_draws + p)
                assert sc.controller.model == study.base.plant
                assert sc.plant != study.base.plant
    ri, rr = _draws(ideal), _draws(realistic)
    for key in ri:
        np.testing.assert_array_equal(ri[key], rr[key])


def test_the_studies_fly_every_built_in_controller_at_its_defaults(studies):
    """Each controller of a study, on the nominal vehicle, is the built-in preset of the hover
    under its condition with the nominal model kept (the realistic SF family at 20 rad/s);
    SF-LDO is missing from the realistic study only, because it cannot run there."""
    for study, conditions in zip(studies, ("ideal", "realistic"), strict=True):
        n_controllers, n_draws = study.shape
        flown = {}
        for c in range(n_controllers):
            sc = study.scenario(c * n_draws)
            sc = dataclasses.replace(sc, plant=study.base.plant, rotors=study.base.rotors)
            flown[sc.label] = sc
        expected = {}
        for name in CONTROLLERS:
            try:
                preset = with_nominal_model(experiment_config("hover", name,
                                                              conditions=conditions))
            except ConfigError:
                assert conditions == "realistic" and name == "sf-ldo"
                continue
            if conditions == "realistic" and preset.estimator is not None:
                preset = dataclasses.replace(preset, estimator=dataclasses.replace(
                    preset.estimator, omega_q=REALISTIC_OMEGA_Q))
            expected[preset.label] = preset
        assert list(flown) == list(expected)
        for label, sc in flown.items():
            assert sc == expected[label], label
        assert sc.duration == 50.0


# ---------------------------------------------------------------------------------------------
# A tiny version of the realistic study, run


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The realistic study with 3 draws of 2 s; SF-ESO at the paper's omega_q = 70 rad/s,
    which flips over within a second under these conditions: failures to count."""
    text = REALISTIC.read_text().replace("draws = 256", "draws = 3")
    eso = 'omega_q = {}, init = "measurement", multirate = "predict" }},  # sf-eso\n'
    assert text.count(eso.format("20.0")) == 1
    text = text.replace(eso.format("20.0"), eso.format("70.0"))
    study = study_from_text(text, "tiny", STUDIES)
    study = dataclasses.replace(study, base=dataclasses.replace(study.base, duration=2.0))
    folder = tmp_path_factory.mktemp("uncertainty") / "realistic"
    run_study(study, folder)
    return folder


def test_the_tiny_studys_summary_counts_every_run(tiny):
    data = load_dataset(tiny)
    assert len(data) == 7 * 3 and paired(data)
    statuses = Counter(zip(data.columns["label"], data.columns["status"], strict=True))
    assert statuses[("SF-ESO", "flipped")] >= 1  # there is a failure to count
    rows = condition_rows(data)
    assert {r.conditions for r in rows} == {"realistic"}
    ran = [r for r in rows if r.applicable]
    assert sum(r.n for r in ran) == len(data)
    for r in ran:
        assert r.n == 3
        assert r.flew == statuses[(r.label, "ok")]
        assert r.failures == {s: k for (label, s), k in statuses.items()
                              if label == r.label and s != "ok"}
        ok = [i for i in range(len(data)) if data.columns["label"][i] == r.label
              and data.columns["status"][i] == "ok"]
        if ok:
            total = [sum(data.columns[f"iae_{a}"][i] for a in "xyz") for i in ok]
            assert r.iae[TOTAL].median == pytest.approx(np.median(total), rel=1e-12)
            assert r.iae["y"].p5 == pytest.approx(
                np.percentile([data.columns["iae_y"][i] for i in ok], 5), rel=1e-12)
        assert r.probability.low <= r.flew / r.n <= r.probability.high
    (ldo,) = [r for r in rows if r.controller == "sf-ldo"]
    assert ldo.status == NOT_APPLICABLE


def test_the_command_prints_and_writes_the_summary(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["uncertainty", str(tiny), "--interval", "exact", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "P(flying) [95 % Clopper-Pearson]" in printed
    assert "| realistic | SF-LDO | not applicable |" in printed
    assert "3 runs per controller, draws the same for every controller" in printed
    data = json.loads((out / "uncertainty.json").read_text())
    assert {r["controller"] for r in data["rows"]} == set(CONTROLLERS)
    assert sum(r["n"] for r in data["rows"]) == 21
    figures = sorted(p.name for p in out.glob("*.png"))
    assert figures == sorted(f"uncertainty_{c}.png" for c in CONTROLLERS if c != "sf-ldo")


def test_the_command_refuses_bad_input_in_one_line(tiny, tmp_path, capsys):
    assert main(["uncertainty", str(tmp_path / "missing")]) == 2
    assert main(["uncertainty", f"={tiny}"]) == 2
    assert main(["uncertainty", f"a={tiny}", f"a={tiny}"]) == 2
    assert main(["uncertainty", str(tiny), "--confidence", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith("quadeso uncertainty: error: ") for line in err)
    assert "no study dataset" in err[0] and "name before '=' is empty" in err[1]
    assert "two datasets of conditions 'a'" in err[2] and "confidence level" in err[3]
