"""Rotor actuation: mixer and allocation, yaw-first saturation, motor lag, validation, preset."""

import math

import numpy as np
import pytest

from quadeso import actuators
from quadeso.actuators import Frame, Priority, Rotors, check_feasible_hover, reference_rotors
from quadeso.blocks import rotors as block
from quadeso.errors import ConfigError
from quadeso.params import PAPER_QUADROTOR

HOVER = PAPER_QUADROTOR.hover_thrust  # 0.6 kg x 9.81 m/s^2 [N]


def make_rotors(frame=Frame.PLUS, **changes):
    values = dict(frame=frame, arm_length=0.17, thrust_coefficient=8.54858e-6,
                  drag_coefficient=1.3677728e-7, speed_min=100.0, speed_max=656.0,
                  time_constant=0.03, priority=Priority.YAW_FIRST)
    values.update(changes)
    return Rotors(**values)


def packed(rotors):
    return block.pack(rotors)[()]


def run_limit(p, cmd):
    f_sat, flags = np.full(4, np.nan), np.full(4, np.nan)
    block.limit(np.asarray(cmd, dtype=float), p, f_sat, flags)
    return f_sat, flags


def new_work():
    return np.zeros(1, dtype=block.WORK_DTYPE)[0]


def run_limited(p, cmd, w=None):
    """limited() of ``cmd``; it also keeps in ``w`` what output() and derivative() read."""
    u = np.full(4, np.nan)
    block.limited(np.asarray(cmd, dtype=float), p, new_work() if w is None else w, u)
    return u


def prepared(p, cmd):
    """The work record after limited(cmd), as the loop calls it before output and derivative."""
    w = new_work()
    run_limited(p, cmd, w)
    return w


def random_commands(rng, rotors, n):
    """Commands from far inside to far outside what the rotors can produce."""
    f_max = rotors.thrust_limits[1]
    cmd = np.empty((n, 4))
    cmd[:, 0] = rng.uniform(-0.5, 1.3, n) * 4 * f_max
    cmd[:, 1:3] = rng.normal(0.0, 0.5, (n, 2)) * rotors.arm_length * f_max
    cmd[:, 3] = rng.normal(0.0, 0.5, n) * rotors.moment_arm * f_max
    return cmd


def within(f, lo, hi):
    return bool(np.all(f >= lo) and np.all(f <= hi))


# --- mixer and allocation ---------------------------------------------------------------------

@pytest.mark.parametrize("frame", list(Frame))
def test_mixer_allocation_round_trip(frame):
    r = make_rotors(frame)
    m, a = r.mixer(), r.allocation()
    np.testing.assert_allclose(m @ a, np.eye(4), atol=1e-14)
    np.testing.assert_allclose(a @ m, np.eye(4), atol=1e-14)
    np.testing.assert_allclose(a, np.linalg.inv(m), rtol=1e-12, atol=1e-12)
    p = packed(r)
    np.testing.assert_array_equal(p["mixer"], m)
    np.testing.assert_array_equal(p["allocation"], a)


@pytest.mark.parametrize("frame", list(Frame))
def test_pure_roll_torque_gives_symmetric_thrusts(frame):
    r = make_rotors(frame)
    tau = 0.2
    f = r.allocation() @ np.array([HOVER, tau, 0.0, 0.0])
    el = r.arm_length
    if frame is Frame.PLUS:
        # left (+y, rotor 2) up, right (rotor 4) down by tau / (2 l); front and rear untouched
        delta = tau / (2 * el)
        expected = HOVER / 4 + np.array([0.0, delta, 0.0, -delta])
    else:
        # left pair (rotors 1, 2 at +y) up, right pair (3, 4) down by tau / (4 d)
        delta = tau / (4 * el * math.sqrt(0.5))
        expected = HOVER / 4 + np.array([delta, delta, -delta, -delta])
    np.testing.assert_allclose(f, expected, rtol=1e-13)
    # and back through the mixer
    np.testing.assert_allclose(r.mixer() @ f, [HOVER, tau, 0.0, 0.0], atol=1e-13)


@pytest.mark.parametrize("frame", list(Frame))
def test_pitch_and_yaw_signs_match_documented_geometry_and_spins(frame):
    r = make_rotors(frame)
    m = r.mixer()
    k_f, k_m = r.thrust_coefficient, r.drag_coefficient
    omega = 500.0
    pos = r.positions()
    for i in range(4):
        f = np.zeros(4)
        f[i] = k_f * omega**2
        u = m @ f
        # tau = r x F with F = (0, 0, f_i): (y_i f_i, -x_i f_i, 0)
        np.testing.assert_allclose(u[1:3], [pos[i, 1] * f[i], -pos[i, 0] * f[i]], atol=1e-15)
        # rotors 1 and 3 clockwise seen from above: reaction torque +k_m omega^2 about +z
        spin = 1.0 if i in (0, 2) else -1.0
        assert actuators.SPIN[i] == spin
        np.testing.assert_allclose(u[3], spin * k_m * omega**2, rtol=1e-13)
    # documented positions: plus rotor 1 at the front, x rotor 1 front-left; numbered CCW
    azimuth = np.degrees(np.arctan2(pos[:, 1], pos[:, 0])) % 360
    start = 0.0 if frame is Frame.PLUS else 45.0
    np.testing.assert_allclose(azimuth, start + np.array([0, 90, 180, 270]), atol=1e-12)
    np.testing.assert_allclose(np.hypot(pos[:, 0], pos[:, 1]), r.arm_length, rtol=1e-15)
    # a positive yaw command speeds up the clockwise rotors 1 and 3
    f = r.allocation() @ np.array([HOVER, 0.0, 0.0, 0.05])
    assert f[0] > HOVER / 4 and f[2] > HOVER / 4 and f[1] < HOVER / 4 and f[3] < HOVER / 4


# --- saturation -------------------------------------------------------------------------------

@pytest.mark.parametrize("frame", list(Frame))
def test_random_commands_saturate_within_limits(frame, rng):
    r = make_rotors(frame)
    p = packed(r)
    lo, hi = r.thrust_limits
    a = r.allocation()
    n_flagged = 0
    for cmd in random_commands(rng, r, 2000):
        f_sat, flags = run_limit(p, cmd)
        assert within(f_sat, lo, hi), (cmd, f_sat)
        f = a @ cmd
        outside = (f < lo - 1e-12) | (f > hi + 1e-12)
        inside = (f > lo + 1e-12) & (f < hi - 1e-12)
        assert np.all(flags[outside] == 1.0) and np.all(flags[inside] == 0.0)
        assert set(np.unique(flags)) <= {0.0, 1.0}
        n_flagged += flags.any()
    assert 200 < n_flagged < 1800  # the sample covers both cases


@pytest.mark.parametrize("frame", list(Frame))
def test_feasible_command_is_allocated_exactly(frame, rng):
    r = make_rotors(frame)
    p = packed(r)
    lo, hi = r.thrust_limits
    for _ in range(500):
        cmd = r.mixer() @ rng.uniform(lo + 1e-6, hi - 1e-6, 4)
        f_sat, flags = run_limit(p, cmd)
        f = np.empty(4)
        block.allocate(cmd, p, f)
        np.testing.assert_array_equal(f_sat, f)  # bit for bit
        np.testing.assert_allclose(f_sat, r.allocation() @ cmd, rtol=1e-13, atol=1e-15)
        np.testing.assert_array_equal(flags, 0.0)
        np.testing.assert_allclose(run_limited(p, cmd), cmd, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("frame", list(Frame))
def test_yaw_first_keeps_thrust_roll_pitch_and_gives_largest_yaw_fraction(frame, rng):
    r = make_rotors(frame)
    p = packed(r)
    lo, hi = r.thrust_limits
    a = r.allocation()
    checked = 0
    while checked < 200:
        cmd = np.array([rng.uniform(0.6, 1.6) * HOVER, *rng.normal(0.0, 0.15, 2),
                        rng.choice([-1.0, 1.0]) * rng.uniform(0.08, 0.4)])
        no_yaw = a @ np.array([*cmd[:3], 0.0])
        if not within(no_yaw, lo, hi) or within(a @ cmd, lo, hi):
            continue  # want: feasible without yaw, infeasible with it
        checked += 1
        _, flags = run_limit(p, cmd)
        u = run_limited(p, cmd)
        np.testing.assert_allclose(u[:3], cmd[:3], rtol=1e-12, atol=1e-13)
        fraction = u[3] / cmd[3]
        assert 0.0 <= fraction < 1.0
        # what was kept is feasible, and a slightly larger yaw fraction is not
        kept = a @ np.array([*cmd[:3], fraction * cmd[3]])
        assert within(kept, lo - 1e-12, hi + 1e-12)
        more = a @ np.array([*cmd[:3], (fraction + 1e-6) * cmd[3]])
        assert not within(more, lo + 1e-12, hi - 1e-12)
        assert flags.any()


def test_yaw_makes_room_for_roll_pitch_before_they_are_scaled():
    # plus frame at hover: a pitch torque of 0.5 N m alone drives the front rotor below f_min.
    # Thrust comes before roll/pitch: the share rises to f_min + 0.5 / (2 l), just enough for
    # the pitch to fit, which is kept exactly; the yaw then gets the largest fraction that fits
    r = make_rotors(Frame.PLUS)
    p = packed(r)
    lo, hi = r.thrust_limits
    a = r.allocation()
    el, c = r.arm_length, r.moment_arm
    cmd = np.array([HOVER, 0.0, 0.5, 0.1])
    assert not within(a @ np.array([*cmd[:3], 0.0]), lo, hi)
    assert not within(a @ cmd, lo, hi)
    u = run_limited(p, cmd)
    delta = 0.5 / (2 * el)  # pitch thrust: front rotor down, rear rotor up
    thrust = 4 * (lo + delta)
    assert thrust > HOVER
    assert u[0] == pytest.approx(thrust, rel=1e-12)
    np.testing.assert_allclose(u[1:3], cmd[1:3], rtol=1e-12, atol=1e-13)
    # largest yaw: rotor 3 (rear, clockwise) at f_max, share + delta + yaw / (4 c) = f_max
    expected = 4 * c * (hi - lo - 2 * delta)
    assert 0.0 < expected < cmd[3]
    assert u[3] == pytest.approx(expected, rel=1e-12)
    f_sat, flags = run_limit(p, cmd)
    yaw = expected / (4 * c)
    np.testing.assert_allclose(f_sat, [lo + yaw, lo + delta - yaw, hi, lo + delta - yaw],
                               rtol=1e-12)
    assert f_sat[2] == pytest.approx(hi, rel=1e-14)
    # A cmd (yaw 0.1 N m = 4 c x 1.5625 N): rotors 2 and 4 below f_min, rotor 3 above f_max
    np.testing.assert_array_equal(flags, [0.0, 1.0, 1.0, 1.0])


def test_roll_pitch_scaled_together_when_they_do_not_fit():
    # x frame: the roll/pitch thrusts d = (2, 0.4, -2, -0.4) / (4 d_arm) (d_arm = l / sqrt 2)
    # span 1 / d_arm > f_max - f_min, so they fit around no thrust: they are scaled by
    # s* = (f_max - f_min) / (max d - min d) and the share sits at f_min - s* min d, the middle
    # of [f_min, f_max]; rotor 1 is then at f_max, rotor 3 at f_min and no yaw fits
    r = make_rotors(Frame.X)
    p = packed(r)
    lo, hi = r.thrust_limits
    a = r.allocation()
    cmd = np.array([HOVER, 1.2, -0.8, 0.03])
    d_arm = r.arm_length * math.sqrt(0.5)
    d = np.array([2.0, 0.4, -2.0, -0.4]) / (4 * d_arm)
    np.testing.assert_allclose(a[:, 1:3] @ cmd[1:3], d, rtol=1e-13)
    assert d.max() - d.min() > hi - lo
    s_star = (hi - lo) / (d.max() - d.min())
    assert s_star == pytest.approx((hi - lo) * d_arm, rel=1e-13)
    assert 0.0 < s_star < 1.0
    share = lo - s_star * d.min()
    assert share == pytest.approx((lo + hi) / 2, rel=1e-13)
    u = run_limited(p, cmd)
    assert u[0] == pytest.approx(4 * share, rel=1e-12)
    assert u[0] == pytest.approx(2 * (lo + hi), rel=1e-12)
    assert u[1] == pytest.approx(s_star * cmd[1], rel=1e-12)
    assert u[2] == pytest.approx(s_star * cmd[2], rel=1e-12)  # ratio kept
    assert u[3] == pytest.approx(0.0, abs=1e-12)
    f_sat, flags = run_limit(p, cmd)
    np.testing.assert_allclose(f_sat, share + s_star * d, rtol=1e-12)
    np.testing.assert_allclose(f_sat, [hi, share + 0.1 * (hi - lo), lo,
                                       share - 0.1 * (hi - lo)], rtol=1e-12)
    np.testing.assert_array_equal(flags, [1.0, 0.0, 1.0, 0.0])


@pytest.mark.parametrize("frame", list(Frame))
def test_thrust_clipped_to_total_limits(frame):
    r = make_rotors(frame)
    p = packed(r)
    lo, hi = r.thrust_limits
    a = r.allocation()
    # above the total thrust, no torques: every rotor at f_max
    for zeta in (20.0, 4 * hi + 1e-9):
        cmd = [zeta, 0.0, 0.0, 0.0]
        f_sat, flags = run_limit(p, cmd)
        np.testing.assert_array_equal(f_sat, hi)
        np.testing.assert_array_equal(flags, 1.0)
        u = run_limited(p, cmd)
        assert u[0] == 4 * hi
        np.testing.assert_allclose(u[1:], 0.0, atol=1e-14)
    # thrust at 4 f_max and a roll torque: the roll is kept exactly and the thrust drops by
    # 4 max d, the room the roll needs below f_max (plus: d = (0, tau / (2 l), 0, -tau / (2 l));
    # x: d = (1, 1, -1, -1) tau / (4 l / sqrt 2))
    tau = 0.3
    cmd = [4 * hi, tau, 0.0, 0.0]
    if frame is Frame.PLUS:
        delta = tau / (2 * r.arm_length)
        d = np.array([0.0, delta, 0.0, -delta])
    else:
        delta = tau / (4 * r.arm_length * math.sqrt(0.5))
        d = np.array([delta, delta, -delta, -delta])
    np.testing.assert_allclose(a[:, 1] * tau, d, rtol=1e-13, atol=1e-15)
    f_sat, flags = run_limit(p, cmd)
    np.testing.assert_allclose(f_sat, hi - delta + d, rtol=1e-13)
    assert f_sat.max() == pytest.approx(hi, rel=1e-14)
    assert within(f_sat, lo, hi)
    np.testing.assert_array_equal(flags, (d > 0.0).astype(float))  # pushed above f_max
    u = run_limited(p, cmd)
    assert u[0] == pytest.approx(4 * hi - 4 * delta, rel=1e-13)
    assert u[0] < 4 * hi
    assert u[1] == pytest.approx(tau, rel=1e-12)
    np.testing.assert_allclose(u[2:], 0.0, atol=1e-14)
    # negative thrust: every rotor at f_min
    cmd = [-1.0, 0.0, 0.0, 0.0]
    f_sat, flags = run_limit(p, cmd)
    np.testing.assert_array_equal(f_sat, lo)
    np.testing.assert_array_equal(flags, 1.0)
    u = run_limited(p, cmd)
    assert u[0] == pytest.approx(4 * lo, rel=1e-14)
    np.testing.assert_allclose(u[1:], 0.0, atol=1e-14)


@pytest.mark.parametrize("frame", list(Frame))
def test_limited_thrust_is_sum_of_saturated_rotor_thrusts(frame, rng):
    r = make_rotors(frame)
    p = packed(r)
    lo, hi = r.thrust_limits
    cmds = [*random_commands(rng, r, 2000), [20.0, 0.0, 0.0, 0.0], [4 * hi, 0.3, 0.0, 0.0],
            [4 * hi, 0.3, -0.2, 0.05], [20.0, 1.2, -0.8, 0.03], [20.0, 3.0, 3.0, 1.0],
            [-1.0, 1.2, -0.8, 0.03]]
    n_flagged = 0
    for cmd in cmds:
        f_sat, flags = run_limit(p, cmd)
        u = run_limited(p, cmd)
        assert abs(u[0] - f_sat.sum()) <= 1e-12, (cmd, u[0], f_sat)
        assert 4 * lo <= u[0] <= 4 * hi, (cmd, u[0])
        n_flagged += flags.any()
    assert 200 < n_flagged < len(cmds) - 200  # saturated and feasible commands both checked


# --- motor lag and saturated time -------------------------------------------------------------

def rk4(p, cmd_of_t, xa, t_end, n):
    h = t_end / n
    xa = np.array(xa, dtype=float)
    k = [np.empty(block.N_STATE) for _ in range(4)]
    for j in range(n):
        t = j * h
        cmd = cmd_of_t(t)  # held over the step (the loop's zero-order hold)
        w = prepared(p, cmd)
        block.derivative(xa, cmd, p, w, k[0])
        block.derivative(xa + 0.5 * h * k[0], cmd, p, w, k[1])
        block.derivative(xa + 0.5 * h * k[1], cmd, p, w, k[2])
        block.derivative(xa + h * k[2], cmd, p, w, k[3])
        xa = xa + h / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
    return xa


def test_rotor_speed_step_reaches_63_percent_at_time_constant():
    r = make_rotors(Frame.PLUS, time_constant=0.03)
    p = packed(r)
    xa0 = block.initial_state(r, HOVER)
    omega0 = xa0[0]
    np.testing.assert_allclose(4 * r.thrust_coefficient * xa0[:4] ** 2, HOVER, rtol=1e-14)
    omega1 = 550.0
    cmd = np.array([4 * r.thrust_coefficient * omega1**2, 0.0, 0.0, 0.0])
    xa = rk4(p, lambda t: cmd, xa0, r.time_constant, 300)
    reached = (xa[:4] - omega0) / (omega1 - omega0)
    np.testing.assert_allclose(reached, 1.0 - math.exp(-1.0), rtol=1e-4)
    np.testing.assert_array_equal(xa[4:], 0.0)  # never saturated
    # the applied input follows the rotor speeds, not the command
    u = np.empty(4)
    block.output(xa, cmd, p, prepared(p, cmd), u)
    np.testing.assert_allclose(u, r.mixer() @ (r.thrust_coefficient * xa[:4] ** 2), rtol=1e-14)
    assert HOVER < u[0] < cmd[0]


def test_saturated_time_grows_at_rate_one_only_while_saturated():
    r = make_rotors(Frame.PLUS)
    p = packed(r)
    # 0 <= t < 0.05: large roll torque, rotor 2 above f_max and rotor 4 below f_min;
    # 0.05 <= t < 0.08: feasible hover
    roll = np.array([HOVER, 1.0, 0.0, 0.0])
    hover = np.array([HOVER, 0.0, 0.0, 0.0])
    dxa = np.empty(block.N_STATE)
    xa0 = block.initial_state(r, HOVER)
    block.derivative(xa0, roll, p, prepared(p, roll), dxa)
    np.testing.assert_array_equal(dxa[4:], [0.0, 1.0, 0.0, 1.0])
    block.derivative(xa0, hover, p, prepared(p, hover), dxa)
    np.testing.assert_array_equal(dxa, 0.0)
    xa = rk4(p, lambda t: roll if t < 0.05 - 1e-12 else hover, xa0, 0.08, 80)
    np.testing.assert_allclose(xa[4:], [0.0, 0.05, 0.0, 0.05], rtol=1e-12, atol=0.0)


def test_no_lag_output_is_mixer_of_saturated_command(rng):
    r = make_rotors(Frame.X, time_constant=0.0)
    p = packed(r)
    xa = rng.uniform(0.0, 700.0, block.N_STATE)  # ignored without lag
    u, dxa = np.empty(4), np.empty(block.N_STATE)
    for cmd in random_commands(rng, r, 300):
        f_sat, flags = run_limit(p, cmd)
        w = prepared(p, cmd)
        block.output(xa, cmd, p, w, u)
        mixed = r.mixer() @ f_sat
        np.testing.assert_allclose(u, mixed, rtol=1e-13, atol=1e-14)
        # limited: M f_sat too, but with the priority's exact thrust (the command itself when
        # feasible), which differs from sum(f_sat) by rounding only
        u_lim = run_limited(p, cmd)
        np.testing.assert_allclose(u_lim[1:], mixed[1:], rtol=1e-13, atol=1e-14)
        assert abs(u_lim[0] - mixed[0]) <= 1e-12
        assert abs(u_lim[0] - f_sat.sum()) <= 1e-12
        block.derivative(xa, cmd, p, w, dxa)
        np.testing.assert_array_equal(dxa[:4], 0.0)
        np.testing.assert_array_equal(dxa[4:], flags)


def test_state_layout():
    assert block.KIND == "actuation" and block.NAME == "rotors"
    assert block.N_STATE == len(block.STATE) == 8
    assert [s.name for s in block.STATE] == [f"omega_{i}" for i in range(1, 5)] + [
        f"sat_{i}" for i in range(1, 5)]
    assert [s.unit for s in block.STATE] == ["rad/s"] * 4 + ["s"] * 4


# --- validation -------------------------------------------------------------------------------

@pytest.mark.parametrize(("field", "value", "unit"), [
    ("frame", "hexa", None),
    ("arm_length", 0.0, "m"),
    ("arm_length", -0.2, "m"),
    ("arm_length", float("nan"), "m"),
    ("thrust_coefficient", -1e-6, "N/(rad/s)^2"),
    ("thrust_coefficient", "big", "N/(rad/s)^2"),
    ("drag_coefficient", 0.0, "N m/(rad/s)^2"),
    ("drag_coefficient", float("inf"), "N m/(rad/s)^2"),
    ("speed_min", -1.0, "rad/s"),
    ("speed_min", 700.0, "rad/s"),  # >= speed_max
    ("speed_max", 100.0, "rad/s"),  # == speed_min
    ("speed_max", float("nan"), "rad/s"),
    ("time_constant", -0.01, "s"),
    ("time_constant", float("nan"), "s"),
    ("priority", "thrust-first", None),
])
def test_bad_field_raises_config_error_naming_it(field, value, unit):
    with pytest.raises(ConfigError) as info:
        make_rotors(**{field: value})
    message = str(info.value)
    assert f"'{field}'" in message
    if unit is not None:
        assert f"[{unit}]" in message


def test_fields_are_converted():
    r = make_rotors("x", arm_length=1, priority="yaw-first")
    assert r.frame is Frame.X and r.priority is Priority.YAW_FIRST
    assert isinstance(r.arm_length, float)


def test_hover_feasibility_and_other_refusals():
    r = make_rotors()
    check_feasible_hover(r, 0.6, 9.81)
    with pytest.raises(ConfigError, match="cannot lift"):
        check_feasible_hover(r, 2.0, 9.81)  # 19.6 N > 14.7 N
    with pytest.raises(ConfigError, match="minimum"):
        check_feasible_hover(make_rotors(speed_min=500.0), 0.6, 9.81)
    with pytest.raises(ConfigError, match="mass"):
        r.thrust_to_weight(-1.0)
    with pytest.raises(ConfigError, match="hover thrust"):
        block.initial_state(r, 20.0)
    with pytest.raises(ConfigError, match="Rotors"):
        block.pack("rotors")


# --- preset -----------------------------------------------------------------------------------

def test_reference_rotors_thrust_to_weight_and_hover():
    r = reference_rotors()
    ratio = r.thrust_to_weight(PAPER_QUADROTOR.mass, PAPER_QUADROTOR.gravity)
    assert "2.5000" in reference_rotors.__doc__
    assert round(ratio, 4) == 2.5
    assert r.max_thrust >= 2.0 * HOVER  # the paper's disturbance asks up to about 2 g
    check_feasible_hover(r, PAPER_QUADROTOR.mass, PAPER_QUADROTOR.gravity)
    xa = block.initial_state(r, HOVER)
    assert np.all((xa[:4] > r.speed_min) & (xa[:4] < r.speed_max))
    assert 0.01 <= r.moment_arm <= 0.02 and 0.17 <= r.arm_length <= 0.23
    assert r.time_constant == 0.03
