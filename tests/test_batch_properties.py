"""Property: a batch refuses exactly when its single scenarios refuse, else equals them.

The single scenarios are built by the scenario-file path (the base written as data, the
changed keys set in it, read back by ``scenario_from_dict``), a route that shares with the
batch's change plan only the conversion of a file value into a field's type; both end in the
records' own checks.  Random bases cover continuous
and sampled execution, rotors, noisy sensors and wind; random changes mix valid and invalid
values of fields of every block.
"""

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

import quadeso.batch as batch_module
from quadeso.batch import Batch, run_batch
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.scenario_file import scenario_from_dict, scenario_to_dict
from quadeso.simulate import simulate
from quadeso.states import AXES

DURATION = 0.4

BASES = {
    "paper": lambda: experiment_config("hover", "sf-eso", duration=DURATION),
    "realistic": lambda: experiment_config("hover", "adrc", conditions="realistic",
                                           duration=DURATION),
}

# Keys of each base with a strategy of values, valid and invalid alike.
_number = hs.one_of(hs.floats(-1.0, 3.0), hs.sampled_from([0.0, -0.5, math.inf, math.nan]))
KEYS = {
    "paper": {
        "plant.mass": hs.one_of(hs.floats(0.3, 1.2), _number),
        "plant.izz": hs.one_of(hs.floats(0.005, 0.02), _number),
        "estimator.omega_q": hs.one_of(hs.floats(5.0, 120.0), hs.sampled_from([0.0, 1e4])),
        "initial.thrust": hs.one_of(hs.none(), hs.floats(4.0, 8.0), hs.just(-1.0)),
        "initial.position": hs.lists(hs.floats(-1.0, 1.0), min_size=2, max_size=4),
        "disturbance.tz.terms[0].phase": hs.floats(-4.0, 4.0),
        "controller.feedback": hs.sampled_from(["true", "nominal", "estimated", "oracle"]),
        "controller.compensate": hs.sampled_from([True, False, 1]),
        "dt": hs.sampled_from([0.005, 0.002, 0.004, 0.05, 0.003]),
    },
    "realistic": {
        "plant.mass": hs.one_of(hs.floats(0.3, 1.2), hs.just(3.0), _number),
        "rotors.time_constant": hs.one_of(hs.floats(0.005, 0.08), _number),
        "sensors.position_noise": hs.one_of(hs.floats(0.0, 3e-3), hs.just(-1e-3)),
        "wind.mean": hs.lists(hs.floats(-3.0, 3.0), min_size=3, max_size=3),
        "controller.position_bandwidth": hs.one_of(hs.floats(0.5, 5.0), hs.just(-1.0)),
        "seed": hs.one_of(hs.integers(0, 2**63 - 1), hs.just(-3)),
        "initial.thrust": hs.one_of(hs.none(), hs.just(5.0)),
        "measurement_delay": hs.integers(0, 3),
    },
}


def _set(data, key, value):
    """``data`` (a scenario as file data) with ``value`` at the dotted ``key``."""
    import re

    parts = [p for p in re.split(r"\.|\[(\d+)\]", key) if p]
    node = data
    for p in parts[:-1]:
        node = node[int(p)] if p.isdigit() else node[p]
    last = parts[-1]
    node[int(last) if last.isdigit() else last] = "none" if value is None else value


def single_scenario(base, changes):
    """The scenario of ``changes`` built from a scenario file's data, or its error message."""
    data = copy.deepcopy(scenario_to_dict(base))
    for key, value in changes.items():
        _set(data, key, value)
    try:
        return scenario_from_dict(data), None
    except ConfigError as err:
        return None, str(err)


def _reason(message):
    """A refusal without where it came from (file or index) and the key it names."""
    import re

    message = re.sub(r"^(<scenario>|scenario \d+): ", "", message)
    return re.sub(r"^[A-Za-z_][\w.\[\]]*: ", "", message)


def check_batch_against_single_runs(base, vary):
    """Assert the property for one base and one set of changes (N values per key)."""
    n = len(next(iter(vary.values())))
    singles = [single_scenario(base, {k: v[i] for k, v in vary.items()}) for i in range(n)]
    refused = [i for i, (_, err) in enumerate(singles) if err is not None]
    if refused:
        with pytest.raises(ConfigError) as err:
            run_batch(Batch(base, vary), progress=False)
        assert str(err.value).startswith(f"scenario {refused[0]}: ")
        assert _reason(str(err.value)) == _reason(singles[refused[0]][1])
        return
    out = run_batch(Batch(base, vary), progress=False)
    for i, (sc, _) in enumerate(singles):
        single = simulate(sc.with_(record=False), progress=False)
        assert out.status[i] == single.status.value, i
        assert out.label[i] == single.label, i
        assert out.t_stop[i] == pytest.approx(single.t_stop, rel=1e-12)
        for a, axis in enumerate(AXES):
            for metric in ("iae", "ise", "effort"):
                got = getattr(out, metric)[i, a]
                want = getattr(single.metrics, metric)[axis]
                assert got == pytest.approx(want, rel=1e-9, abs=1e-15), (i, metric, axis)


@hs.composite
def cases(draw):
    name = draw(hs.sampled_from(sorted(BASES)))
    keys = draw(hs.lists(hs.sampled_from(sorted(KEYS[name])), min_size=1, max_size=3,
                         unique=True))
    n = draw(hs.integers(1, 3))
    vary = {k: [draw(KEYS[name][k]) for _ in range(n)] for k in keys}
    return name, vary


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_a_batch_is_its_single_scenarios(case):
    name, vary = case
    check_batch_against_single_runs(BASES[name](), vary)


def test_the_property_fails_when_the_batch_breaks_a_derived_value(monkeypatch):
    # A batch that took every scenario's initial state from its first scenario (as batches
    # once started the rotors at the base's hover speed) must fail the property.
    original = batch_module._pack_range

    def broken(batch, start, stop, on_scenario=None):
        groups = original(batch, start, stop, on_scenario)
        for g in groups:
            g.z0[:] = g.z0[0].copy()
        return groups

    monkeypatch.setattr(batch_module, "_pack_range", broken)
    base = BASES["realistic"]()
    with pytest.raises(AssertionError):
        check_batch_against_single_runs(base, {"plant.mass": [0.6, 0.9]})
    monkeypatch.undo()
    check_batch_against_single_runs(base, {"plant.mass": [0.6, 0.9]})


def test_seeds_keep_all_64_bits_in_the_property_helpers():
    base = BASES["realistic"]()
    sc, err = single_scenario(base, {"seed": 2**53 + 1})
    assert err is None and sc.seed == 2**53 + 1
    assert np.int64(2**63 - 1) == Batch(base, {"seed": [2**63 - 1]}).scenario(0).seed
