"""The table reference: samples through a spline, as a reference block of the compiled loop."""

import math

import numpy as np
import pytest

from quadeso.blocks import reference_table as RT
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.references import MAX_TABLE_SAMPLES, TableReference, circle_reference
from quadeso.scenario_file import dump_scenario, loads_scenario
from quadeso.simulate import simulate


def evaluate(table: TableReference, t: float, work=None, max_order: int = 4) -> np.ndarray:
    """R_j^(k) (4, 5) of the compiled block at ``t``."""
    p = RT.pack(table, max_order).reshape(1)[0]
    if work is None:
        work = new_work(p)
    ref = np.zeros((4, RT.MAX_ORDER + 1))
    RT.evaluate(t, p, work, ref)
    return ref


def new_work(p):
    """A prepared work record of the block."""
    work = np.zeros(1, dtype=RT.WORK_DTYPE)[0]
    RT.init_work(p, work)
    return work


def quintic(t: np.ndarray, order: int, a: np.ndarray) -> np.ndarray:
    """d^order/dt^order of sum_c a[c] t^c."""
    poly = np.polynomial.Polynomial(a).deriv(order) if order else np.polynomial.Polynomial(a)
    return poly(t)


COEFS = (np.array([1.0, -0.5, 0.3, 0.02, -0.004, 0.0003]),
         np.array([-2.0, 0.1, 0.0, -0.03, 0.002, -0.0001]),
         np.array([2.0, 0.0, 0.05, 0.0, 0.0, 0.0]),
         np.array([0.5, 0.2, -0.01, 0.0, 0.0, 0.0]))


@pytest.mark.parametrize("spacing", ["even", "uneven"])
def test_quintic_spline_reproduces_a_quintic_and_its_derivatives(spacing):
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 8.0, 17)
    if spacing == "uneven":
        t[1:-1] += rng.uniform(-0.2, 0.2, 15)
    values = np.column_stack([quintic(t, 0, a) for a in COEFS])
    table = TableReference.from_samples(t, values[:, :3], values[:, 3])
    work = new_work(RT.pack(table).reshape(1)[0])
    # forwards and backwards in time: the piece search goes both ways
    for s in [*np.linspace(0.0, 7.99, 37), *np.linspace(7.5, 0.1, 11)]:
        ref = evaluate(table, s, work)
        for j, a in enumerate(COEFS):
            for k in range(5):
                expected = quintic(np.array(s), k, a)
                assert ref[j, k] == pytest.approx(expected, rel=1e-9, abs=1e-9), (s, j, k)


def test_outside_the_samples_the_reference_holds_the_end_values():
    t = np.linspace(1.0, 3.0, 9)
    table = TableReference.from_samples(t, np.column_stack([t, t**2, 0 * t]), np.sin(t))
    before, after = evaluate(table, 0.5), evaluate(table, 4.0)
    np.testing.assert_allclose(before[:, 0], [1.0, 1.0, 0.0, math.sin(1.0)], atol=1e-12)
    np.testing.assert_allclose(after[:, 0], [3.0, 9.0, 0.0, math.sin(3.0)], atol=1e-12)
    assert not before[:, 1:].any() and not after[:, 1:].any()
    inside = evaluate(table, 2.0)
    assert inside[0, 1] == pytest.approx(1.0, abs=1e-12)      # the slope of x = t
    assert inside[1, 1] == pytest.approx(4.0, abs=1e-9)       # of y = t^2


def test_orders_above_max_order_are_not_written():
    t = np.linspace(0.0, 4.0, 9)
    table = TableReference.from_samples(t, np.column_stack([t**2, t, t]), t)
    ref = evaluate(table, 1.3, max_order=0)
    assert ref[0, 0] == pytest.approx(1.69, abs=1e-12)
    assert not ref[:, 1:].any()


@pytest.mark.parametrize("degree, tol", [(1, 2e-2), (3, 2e-5), (5, 1e-7)])
def test_each_degree_converges_on_a_sampled_sine(degree, tol):
    t = np.linspace(0.0, 10.0, 101)
    table = TableReference.from_samples(t, np.column_stack([np.sin(t), 0 * t, 0 * t]), 0 * t,
                                        degree=degree)
    s = np.linspace(0.05, 9.95, 57)
    got = np.array([evaluate(table, v, max_order=0)[0, 0] for v in s])
    assert np.abs(got - np.sin(s)).max() < tol
    np.testing.assert_allclose(table(s)[0], got, atol=1e-12)  # the Python form agrees


def test_sampled_circle_flies_as_the_sine_circle():
    """A quintic table of the circle (34) at 10 Hz runs the paper's circle to 1e-6."""
    base = experiment_config("circle", "sf-eso", duration=20.0)
    circle = circle_reference()
    t = np.arange(0.0, 20.0 + 1e-9, 0.1)
    values = circle(t)
    table = TableReference.from_samples(t, values[:3].T, values[3])
    sines, tabled = simulate(base), simulate(base.with_(reference=table))
    assert sines.ok and tabled.ok
    np.testing.assert_allclose(tabled.reference, sines.reference, atol=1e-7)
    for axis, iae in sines.metrics.iae.items():
        assert tabled.metrics.iae[axis] == pytest.approx(iae, rel=1e-6, abs=1e-9)


def test_constant_table_is_the_set_point_run_exactly():
    base = experiment_config("hover", "sf", duration=5.0)
    table = TableReference((0.0, 5.0), (1.0, 1.0), (-1.0, -1.0), (2.0, 2.0), (0.0, 0.0),
                           degree=1)
    a, b = simulate(base), simulate(base.with_(reference=table))
    np.testing.assert_array_equal(a.states, b.states)


def test_feed_forward_needs_the_derivatives_of_degree_five():
    base = experiment_config("circle", "sf-eso", reference_feedforward=True, duration=1.0)
    t = np.linspace(0.0, 2.0, 11)
    cubic = TableReference.from_samples(t, np.zeros((11, 3)), 0 * t, degree=3)
    with pytest.raises(ConfigError, match=r"up to order 4.*degree 3"):
        base.with_(reference=cubic)
    base.with_(reference=TableReference.from_samples(t, np.zeros((11, 3)), 0 * t))


@pytest.mark.parametrize("kwargs, message", [
    (dict(time=(0.0, 1.0, 1.0), x=(0, 0, 0), y=(0, 0, 0), z=(0, 0, 0), psi=(0, 0, 0),
          degree=1), r"increase strictly: time\[2\] = 1.0 follows time\[1\] = 1.0"),
    (dict(time=(0.0, 1.0), x=(0, 0, 0), degree=1), "x has 3 samples, time has 2"),
    (dict(time=(0.0, 1.0), x=(0, math.nan), degree=1), r"x\[1\] = nan is not finite"),
    (dict(degree=4), "degree must be one of"),
    (dict(time=(0.0, 1.0, 2.0), x=(0, 0, 0), y=(0, 0, 0), z=(0, 0, 0), psi=(0, 0, 0)),
     "degree 5 needs at least 6 samples, got 3"),
])
def test_bad_tables_are_refused(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        TableReference(**kwargs)


def test_too_many_samples_are_refused_and_from_samples_thins_them():
    n = MAX_TABLE_SAMPLES + 1
    t = np.linspace(0.0, 1.0, n)
    with pytest.raises(ConfigError, match=f"{n} samples, at most {MAX_TABLE_SAMPLES}"):
        TableReference(tuple(t), *(tuple(np.zeros(n)),) * 4)
    thin = TableReference.from_samples(np.linspace(0.0, 100.0, 20_001),
                                       np.zeros((20_001, 3)), np.zeros(20_001))
    assert len(thin.time) == MAX_TABLE_SAMPLES and thin.time[-1] == 100.0


def test_yaw_is_unwrapped():
    t = np.linspace(0.0, 1.0, 6)
    yaw = np.array([3.0, 3.1, -3.1, -3.0, -2.9, -2.8])  # crossing +-pi
    table = TableReference.from_samples(t, np.zeros((6, 3)), yaw)
    assert np.all(np.diff(table.psi) > 0) and max(table.psi) > math.pi


def test_scenario_file_round_trip_and_a_bad_key():
    t = np.linspace(0.0, 2.0, 11)
    table = TableReference.from_samples(t, np.column_stack([t, -t, 2 + 0 * t]), 0 * t,
                                        origin=12.5)
    scenario = experiment_config("hover", "sf", duration=2.0).with_(reference=table)
    text = dump_scenario(scenario)
    assert 'kind = "table"' in text
    assert loads_scenario(text) == scenario
    with pytest.raises(ConfigError, match="unknown key; TableReference has"):
        loads_scenario(text.replace("origin = 12.5", "start = 12.5"))
