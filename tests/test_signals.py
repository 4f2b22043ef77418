"""Disturbances and references: exact derivatives, the paper's (31), (33), (34)."""

import math

import numpy as np
import pytest

from quadeso.disturbances import paper_disturbance
from quadeso.errors import ConfigError
from quadeso.references import circle_reference, hover_reference
from quadeso.signals import MAX_TERMS, Channel, Sine, eval_sines


def test_paper_disturbance_is_eq_31_literally():
    d = paper_disturbance()
    t = np.linspace(0, 50, 1001)
    tx = 5 * np.sin(0.5 * t) + 2 * np.sin(0.5 * t) + 2 * np.sin(2 * t + np.pi / 2) + np.sin(
        3 * t - np.pi / 3)
    tz = 3 * np.sin(1.5 * t) + 2 * np.sin(0.5 * t) + 0.2 * np.sin(t + np.pi / 2)
    np.testing.assert_allclose(d(t)[0], tx, atol=1e-12)
    np.testing.assert_allclose(d(t)[1], tx, atol=1e-12)
    np.testing.assert_allclose(d(t)[2], tz, atol=1e-12)
    np.testing.assert_allclose(d(t)[3:], 0.0)
    # 5 sin 0.5t + 2 sin 0.5t is 7 sin 0.5t
    np.testing.assert_allclose(tx, 7 * np.sin(0.5 * t) + 2 * np.cos(2 * t) + np.sin(
        3 * t - np.pi / 3), atol=1e-12)


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_derivatives_match_finite_differences(order):
    ref = circle_reference()
    d = paper_disturbance()
    h = 1e-4
    t = np.linspace(0.5, 20, 40)
    for sig in (ref, d):
        fd = (sig(t + h, order - 1) - sig(t - h, order - 1)) / (2 * h)
        np.testing.assert_allclose(sig(t, order), fd, rtol=1e-6, atol=1e-6)


def test_packed_evaluation_equals_python(rng):
    d = paper_disturbance()
    amp, freq, phase, offset = d.pack()
    for t in rng.uniform(0, 50, 10):
        for k in range(4):
            np.testing.assert_allclose(eval_sines(amp, freq, phase, offset, t, k), d(t, k),
                                       atol=1e-12)


def test_circle_is_eq_34():
    r = circle_reference()
    t = np.linspace(0, 50, 11)
    np.testing.assert_allclose(r(t)[0], 5 * np.sin(0.1257 * t))
    np.testing.assert_allclose(r(t)[1], 5 * np.sin(0.1257 * t + math.pi / 2))
    np.testing.assert_allclose(r(t)[2], 2.0)
    np.testing.assert_allclose(r(t)[3], 0.0)
    h = hover_reference()
    np.testing.assert_allclose(h(3.0), [1, -1, 2, 0])
    np.testing.assert_allclose(h(3.0, 1), 0.0)


def test_bad_signals_are_refused():
    with pytest.raises(ConfigError, match="frequency"):
        Sine(1.0, -2.0)
    with pytest.raises(ConfigError, match="finite"):
        Sine(math.nan, 1.0)
    with pytest.raises(ConfigError, match="at most"):
        Channel(terms=tuple(Sine(1.0, 1.0) for _ in range(MAX_TERMS + 1)))


def test_stepped_table_equals_the_direct_sines_at_every_rk4_stage():
    """Rotated tables at t + h/2 and t + h agree with sin/cos there to rounding; the grid
    point is exact, and a time that is not a stage time is computed directly."""
    from quadeso.blocks import disturbance as dist_block
    from quadeso.disturbances import paper_disturbance
    from quadeso.signals import sine_table_into, stepped_sine_table_into

    h = 0.005
    p = dist_block.pack(paper_disturbance(), step=h)[()]
    w = np.zeros(1, dtype=dist_block.WORK_DTYPE)[0]
    dist_block.init_work(p, w)
    ref_sin, ref_cos = np.zeros_like(w["sin"]), np.zeros_like(w["cos"])
    used = np.unique(w["source"][:w["start"][-1]])
    plan = (p["frequency"], p["phase"], w["start"], w["term"], w["source"])
    worst = 0.0
    for n in (0, 1, 7, 9999):
        t = n * h
        dist_block.begin_step(t, p, w)
        for tq, exact in ((t, True), (t + 0.5 * h, False), (t + 1.0 * h, False),
                          (t + 0.3 * h, True)):
            stepped_sine_table_into(*plan, tq, w)
            sine_table_into(*plan, tq, ref_sin, ref_cos)
            if exact:
                np.testing.assert_array_equal(w["sin"][used], ref_sin[used])
                np.testing.assert_array_equal(w["cos"][used], ref_cos[used])
            worst = max(worst, np.max(np.abs(w["sin"][used] - ref_sin[used])),
                        np.max(np.abs(w["cos"][used] - ref_cos[used])))
    assert 0 < worst < 1e-13


# --- the result's signal table: looked up by name, clear errors otherwise ---------------------


@pytest.fixture(scope="module")
def short_result():
    from quadeso.experiments import experiment_config
    from quadeso.simulate import simulate

    return simulate(experiment_config("hover", "sf-eso", duration=0.05))


def test_an_unknown_block_is_refused_naming_the_known_ones(short_result):
    table = short_result.signals
    assert table.blocks == ("plant", "control", "estimation", "metrics", "actuation",
                            "disturbance", "reference", "sensing")
    names, data = table.block("plant")
    assert len(names) == 12 and data.shape == (len(short_result.t), 12)
    for bad in ("bogus", "plant.", "plant.x", ""):
        with pytest.raises(KeyError) as err:
            table.block(bad)
        message = err.value.args[0]
        assert f"no block {bad!r}" in message and "plant, control, estimation" in message


def test_the_metrics_columns_are_the_running_integrals_the_result_reports(short_result):
    table, m = short_result.signals, short_result.metrics
    for axis in ("x", "y", "z", "psi"):
        iae = table[f"metrics.iae_{axis}"]
        assert iae[0] == 0.0 and np.all(np.diff(iae) >= 0.0)
        assert iae[-1] == m.iae[axis]
        assert table[f"metrics.ise_{axis}"][-1] == m.ise[axis]
        assert table[f"metrics.effort_{axis}"][-1] == m.effort[axis]


def test_signals_are_looked_up_by_name_only(short_result):
    table = short_result.signals
    for key in (slice(0, 10), 0, ("plant.x",), None):
        with pytest.raises(TypeError) as err:
            table[key]
        message = err.value.args[0]
        assert "looked up by name" in message and "table['plant.x']" in message
        assert "table.columns" in message and "table.block('plant')" in message
        assert "\n" not in message
    assert slice(0, 10) not in table and "plant.x" in table
    with pytest.raises(KeyError, match=r"no signal 'plant\.q'; known: plant\.x"):
        table["plant.q"]
    with pytest.raises(KeyError, match=r"no signal 'x'; known: plant\.x"):
        table.columns(["x"])
    with pytest.raises(KeyError, match="no signal 'x'"):
        table.unit("x")
    with pytest.raises(TypeError, match="list of signal names"):
        table.columns("plant.x")
    np.testing.assert_array_equal(table.columns(("plant.x", "plant.y")),
                                  table.data[:, [0, 2]])


def test_eso_states_check_the_axis(short_result):
    r = short_result
    n = len(r.t)
    assert r.eso_states(0).shape == (n, 5) and r.eso_states(3).shape == (n, 0)
    np.testing.assert_array_equal(r.eso_states("z"), r.eso_states(np.int64(2)))
    assert r.eso_output_estimates("y").shape == (n, 4)
    for bad in (4, -1, 1.0, "q", None, True):
        with pytest.raises(ConfigError) as err:
            r.eso_states(bad)
        assert "0 (x), 1 (y), 2 (z), 3 (psi)" in str(err.value)
        with pytest.raises(ConfigError, match="axis must be one of"):
            r.eso_output_estimates(bad)
