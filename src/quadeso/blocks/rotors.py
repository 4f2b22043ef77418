"""Actuation block ``rotors``: four rotors with thrust limits, a saturation priority and motor lag.

The controller's command ``cmd`` (4) is a thrust zeta [N] along body z and torques tau_phi,
tau_theta, tau_psi [N m].  The rotors (:class:`quadeso.actuators.Rotors`) turn it into the input
``u`` (4, same meaning) the plant actually receives:

1. allocation: the rotor thrusts f = A cmd [N] that would produce the command exactly (A the
   inverse of the mixer M, :meth:`~quadeso.actuators.Rotors.allocation`);
2. saturation (:func:`limit`): thrusts f_sat within each rotor's [f_min, f_max] =
   [k_f speed_min^2, k_f speed_max^2], chosen by the priority.  A command the rotors can
   produce is passed on exactly (f_sat = A cmd).  Otherwise ``yaw-first``: the thrust is
   clipped to [4 f_min, 4 f_max]; if roll and pitch do not fit around it, the thrust moves
   (within those limits) as far as needed to make room for them, since a craft that keeps
   its thrust but loses its attitude falls; then roll/pitch are scaled together by the
   largest fraction s_rp in [0, 1] for which some yaw fraction in [0, 1] still fits (s_rp = 1
   whenever they fit); then the yaw torque by the largest fraction s_y in [0, 1] that fits.
   Yaw is given up first, thrust next, roll/pitch last.  All fractions come from closed-form
   per-rotor bounds, without iteration;
3. motor lag: each rotor speed omega_i follows omega_cmd_i = sqrt(f_sat_i / k_f) with the first
   order lag d omega_i/dt = (omega_cmd_i - omega_i) / time_constant, and the applied input is
   u = M f with f_i = k_f omega_i^2.  With ``time_constant`` 0 there is no lag: u = M f_sat.

Numbering, frame and spin directions are those of :mod:`quadeso.actuators`: rotors 1..4
counter-clockwise seen from above, starting at the front (``plus``) or front-left (``x``);
rotors 1 and 3 spin clockwise seen from above (reaction torque +k_m omega^2 about +z), rotors 2
and 4 counter-clockwise (-k_m omega^2).

``limited(cmd, p, u_lim)`` writes M f_sat: the command after saturation, what the rotors are
driven towards.  It is the input the controller and the observer must be told (not the raw
command, which the rotors may be unable to produce); with no lag it is also the applied input.

State (8): the rotor speeds omega_1..4 [rad/s] (unused, zero derivative, when time_constant is
0), then sat_1..4 [s], the time during which rotor i's unprioritized allocation (A cmd)_i lay
outside [f_min, f_max] (its derivative is 1 then, else 0).
"""

from __future__ import annotations

import math

import numpy as np

from quadeso._jit import jit_inline
from quadeso.actuators import Priority, Rotors
from quadeso.errors import ConfigError
from quadeso.signal_names import SignalInfo
from quadeso.validation import check_positive

KIND = "actuation"
NAME = "rotors"

STATE: tuple[SignalInfo, ...] = (
    *(SignalInfo(f"omega_{i}", "rad/s", f"speed of rotor {i}") for i in range(1, 5)),
    *(SignalInfo(f"sat_{i}", "s", f"time rotor {i}'s allocation was outside its thrust limits")
      for i in range(1, 5)),
)
N_STATE = 8
SPEED = 0
"""Offset of the rotor speeds omega_1..4 in the block's state."""
SATURATED = 4
"""Offset of the saturated-time accumulators sat_1..4 in the block's state."""

PRIORITY_YAW_FIRST = 0
_PRIORITY_CODE = {Priority.YAW_FIRST: PRIORITY_YAW_FIRST}

PARAMS_DTYPE = np.dtype([
    ("mixer", "f8", (4, 4)),         # M: [zeta, tau_phi, tau_theta, tau_psi] = M f
    ("allocation", "f8", (4, 4)),    # A = M^-1: f = A cmd
    ("thrust_coefficient", "f8"),    # k_f [N/(rad/s)^2]
    ("f_min", "f8"),                 # per-rotor thrust limits [N]
    ("f_max", "f8"),
    ("speed_min", "f8"),             # rotor speed limits [rad/s]
    ("speed_max", "f8"),
    ("time_constant", "f8"),         # rotor speed lag [s] (0: none)
    ("priority", "i8"),              # PRIORITY_YAW_FIRST (the only one)
])


def pack(rotors: Rotors) -> np.ndarray:
    """The 0-d parameter record of ``rotors``."""
    if not isinstance(rotors, Rotors):
        raise ConfigError(f"rotors must be a quadeso.actuators.Rotors, got "
                          f"{type(rotors).__name__}")
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["mixer"] = rotors.mixer()
    rec["allocation"] = rotors.allocation()
    rec["thrust_coefficient"] = rotors.thrust_coefficient
    rec["f_min"], rec["f_max"] = rotors.thrust_limits
    rec["speed_min"], rec["speed_max"] = rotors.speed_min, rotors.speed_max
    rec["time_constant"] = rotors.time_constant
    rec["priority"] = _PRIORITY_CODE[rotors.priority]
    return rec


def initial_state(rotors: Rotors, hover_thrust: float) -> np.ndarray:
    """Initial state: rotor speeds at the hover allocation of ``hover_thrust`` [N], sat times 0.

    ConfigError if the hover thrust lies outside the rotors' total thrust range
    [4 f_min, 4 f_max].
    """
    hover_thrust = check_positive("hover thrust", hover_thrust, "N")
    f_min, f_max = rotors.thrust_limits
    if not 4.0 * f_min <= hover_thrust <= 4.0 * f_max:
        raise ConfigError(f"hover thrust {hover_thrust:.6g} N is outside the rotors' thrust range "
                          f"[{4.0 * f_min:.6g}, {4.0 * f_max:.6g}] N")
    f = rotors.allocation() @ np.array([hover_thrust, 0.0, 0.0, 0.0])
    out = np.zeros(N_STATE)
    out[SPEED:SPEED + 4] = np.sqrt(f / rotors.thrust_coefficient)
    return out


WORK_DTYPE = np.dtype([("f_sat", "f8", (4,)), ("flags", "f8", (4,))])
"""Scratch of one run: the rotor thrusts [N] and saturation flags of the last command that
:func:`limited` saturated (read by :func:`output` and :func:`derivative`)."""


@jit_inline
def init_work(p, w) -> None:
    """Prepare the scratch record ``w`` of WORK_DTYPE for a run (nothing to do)."""


@jit_inline
def _largest_fraction(s: float, base: float, step: float, lo: float, hi: float) -> float:
    """Largest s' in [0, s] with lo <= base + s' step <= hi, for base within [lo, hi].

    Closed form: the bound hit first is hi when ``step`` > 0 and lo when ``step`` < 0.  The
    value is only lowered when base + s step crosses a limit, so a fraction that fits stays
    exactly s (1.0 for a feasible command, which keeps the allocation bit for bit).
    """
    if step > 0.0 and base + s * step > hi:
        s = (hi - base) / step
    elif step < 0.0 and base + s * step < lo:
        s = (lo - base) / step
    return max(s, 0.0)  # base may sit a rounding error outside [lo, hi]


@jit_inline
def _thrust(a: np.ndarray, i: int, zeta: float, tau_phi: float, tau_theta: float,
            tau_psi: float) -> float:
    """Rotor i's thrust (A c)_i for c = (zeta, tau_phi, tau_theta, tau_psi), in one fixed order."""
    return (a[i, 0] * zeta + (a[i, 1] * tau_phi + a[i, 2] * tau_theta)) + a[i, 3] * tau_psi


@jit_inline
def _rotor(a: np.ndarray, i: int, zeta: float, tau_phi: float, tau_theta: float,
           tau_psi: float, lo: float, hi: float) -> float:
    """Rotor i's thrust for the (already scaled) command, clipped to [lo, hi] (rounding only)."""
    return min(max(_thrust(a, i, zeta, tau_phi, tau_theta, tau_psi), lo), hi)


@jit_inline
def _flag(a: np.ndarray, i: int, zeta: float, tau_phi: float, tau_theta: float,
          tau_psi: float, lo: float, hi: float) -> float:
    """1.0 if rotor i's unprioritized thrust lies outside [lo, hi], else 0.0."""
    f = _thrust(a, i, zeta, tau_phi, tau_theta, tau_psi)
    return 1.0 if (f < lo or f > hi) else 0.0


@jit_inline
def _yaw_bound(a: np.ndarray, i: int, upper: bool, zeta_c: float, tau_phi: float,
               tau_theta: float, tau_psi: float, lo: float, hi: float):
    """Bound t >= c0 + c1 s (``upper`` False) or t <= c0 + c1 s (True) on the yaw fraction t.

    Rotor i (0..3) must keep base_i + s step_i + t yaw_i within [lo, hi] (base_i its thrust
    share, step_i its roll/pitch thrust, yaw_i its yaw thrust, s the roll/pitch fraction); index
    4 is the box t >= 0 or t <= 1.  Returns (c0, c1, active): ``active`` is False when the
    rotor has no yaw thrust (then it bounds s alone, not t).
    """
    if i == 4:
        return (1.0 if upper else 0.0), 0.0, True
    base = a[i, 0] * zeta_c
    step = a[i, 1] * tau_phi + a[i, 2] * tau_theta
    yaw = a[i, 3] * tau_psi
    if yaw == 0.0:
        return 0.0, 0.0, False
    # dividing by yaw < 0 swaps the roles of lo and hi
    limit = hi if (upper == (yaw > 0.0)) else lo
    return (limit - base) / yaw, -step / yaw, True


@jit_inline
def _saturate(cmd: np.ndarray, p):
    """Prioritized rotor thrusts and saturation flags of ``cmd`` (yaw-first).

    Returns the 9-tuple (f_sat_1..4 [N], flag_1..4, thrust [N]) (a tuple of scalars: no
    array allocated); the thrust is the total of f_sat without its rounding error.
    """
    a = p["allocation"]
    f_min = p["f_min"]
    f_max = p["f_max"]
    zeta = cmd[0]
    tau_phi = cmd[1]
    tau_theta = cmd[2]
    tau_psi = cmd[3]

    # Flags: where the unprioritized allocation A cmd lies outside the limits.
    g0 = _flag(a, 0, zeta, tau_phi, tau_theta, tau_psi, f_min, f_max)
    g1 = _flag(a, 1, zeta, tau_phi, tau_theta, tau_psi, f_min, f_max)
    g2 = _flag(a, 2, zeta, tau_phi, tau_theta, tau_psi, f_min, f_max)
    g3 = _flag(a, 3, zeta, tau_phi, tau_theta, tau_psi, f_min, f_max)
    if g0 + g1 + g2 + g3 == 0.0:
        # Feasible: the allocation itself, bit for bit (same sums as allocate()).
        return (_thrust(a, 0, zeta, tau_phi, tau_theta, tau_psi),
                _thrust(a, 1, zeta, tau_phi, tau_theta, tau_psi),
                _thrust(a, 2, zeta, tau_phi, tau_theta, tau_psi),
                _thrust(a, 3, zeta, tau_phi, tau_theta, tau_psi), g0, g1, g2, g3, zeta)

    # 1. Thrust, clipped to what four rotors can give: its share zeta / 4 per rotor (A's
    #    first column is 1/4) must lie within [f_min, f_max].
    zeta_c = min(max(zeta, 4.0 * f_min), 4.0 * f_max)
    # Roll/pitch before thrust: their rotor thrusts d_i (which sum to zero) must fit around
    # the share, f_min <= share + d_i <= f_max.  When they do not, the share moves into
    # [f_min - min d, f_max - max d], or, when that is empty, to where the largest fraction of
    # them fits, f_min - s* min d with s* = (f_max - f_min) / (max d - min d).
    d_lo = 0.0
    d_hi = 0.0
    for i in range(4):
        d = a[i, 1] * tau_phi + a[i, 2] * tau_theta
        d_lo = min(d_lo, d)
        d_hi = max(d_hi, d)
    share = a[0, 0] * zeta_c
    lower = f_min - d_lo
    upper = f_max - d_hi
    if lower <= upper:
        moved = min(max(share, lower), upper)
    else:
        moved = f_min - (f_max - f_min) / (d_hi - d_lo) * d_lo
    if moved != share:
        zeta_c = moved / a[0, 0]

    # Rotor i's thrust for the fractions s (roll/pitch) and t (yaw) in [0, 1] is
    #     base_i + s step_i + t yaw_i,   base_i = (A (zeta_c, 0, 0, 0))_i,
    #     step_i = (A (0, tau_phi, tau_theta, 0))_i,  yaw_i = (A (0, 0, 0, tau_psi))_i,
    # linear in s and t; s = t = 0 fits (step 1).

    # 2. Roll/pitch fraction s_rp: the largest s in [0, 1] for which some t in [0, 1] fits
    #    (t = 0 is allowed: roll/pitch give way only when no yaw fraction makes room for them).
    #    A rotor without yaw thrust bounds s directly; the others bound t from below and above
    #    by lines in s (_yaw_bound), and some t fits iff every lower line lies below every
    #    upper one: each (lower, upper) pair is one closed-form bound on s.  A bound lowers s
    #    only where it is violated, so a roll/pitch command that fits keeps s_rp = 1.0 exactly.
    s_rp = 1.0
    for i in range(4):
        if a[i, 3] * tau_psi == 0.0:
            s_rp = _largest_fraction(s_rp, a[i, 0] * zeta_c,
                                     a[i, 1] * tau_phi + a[i, 2] * tau_theta, f_min, f_max)
    for j in range(5):
        lo0, lo1, lo_active = _yaw_bound(a, j, False, zeta_c, tau_phi, tau_theta, tau_psi,
                                         f_min, f_max)
        if not lo_active:
            continue
        for k in range(5):
            hi0, hi1, hi_active = _yaw_bound(a, k, True, zeta_c, tau_phi, tau_theta, tau_psi,
                                             f_min, f_max)
            if not hi_active:
                continue
            # need hi0 + hi1 s >= lo0 + lo1 s, i.e. gap + slope s >= 0 with gap >= 0 (s = 0 fits)
            gap = hi0 - lo0
            slope = hi1 - lo1
            if slope < 0.0 and gap + slope * s_rp < 0.0:
                s_rp = max(gap / -slope, 0.0)

    # 3. Yaw fraction s_y: the largest t in [0, 1] that fits with s_rp, the least of the upper
    #    bounds (closed form per rotor); the lower ones hold by the choice of s_rp.
    s_y = 1.0
    for k in range(4):
        hi0, hi1, hi_active = _yaw_bound(a, k, True, zeta_c, tau_phi, tau_theta, tau_psi,
                                         f_min, f_max)
        if hi_active:
            s_y = min(s_y, hi0 + hi1 * s_rp)
    s_y = max(s_y, 0.0)

    # Saturated thrusts; the clip in _rotor only removes rounding errors.
    sp = s_rp * tau_phi
    st = s_rp * tau_theta
    sy = s_y * tau_psi
    return (_rotor(a, 0, zeta_c, sp, st, sy, f_min, f_max),
            _rotor(a, 1, zeta_c, sp, st, sy, f_min, f_max),
            _rotor(a, 2, zeta_c, sp, st, sy, f_min, f_max),
            _rotor(a, 3, zeta_c, sp, st, sy, f_min, f_max), g0, g1, g2, g3, zeta_c)


@jit_inline
def _mix(m: np.ndarray, f0: float, f1: float, f2: float, f3: float, out: np.ndarray) -> None:
    """Write M f into ``out`` (4) for the rotor thrusts f = (f0, f1, f2, f3)."""
    for j in range(4):
        out[j] = m[j, 0] * f0 + m[j, 1] * f1 + m[j, 2] * f2 + m[j, 3] * f3


@jit_inline
def allocate(cmd: np.ndarray, p, f: np.ndarray) -> None:
    """Write the unprioritized allocation f = A cmd (4) [N], limits ignored."""
    a = p["allocation"]
    for i in range(4):
        f[i] = _thrust(a, i, cmd[0], cmd[1], cmd[2], cmd[3])


@jit_inline
def limit(cmd: np.ndarray, p, f_sat: np.ndarray, sat_flags: np.ndarray) -> None:
    """Saturate ``cmd`` (4) into rotor thrusts by the priority (yaw-first).

    Parameters
    ----------
    cmd : ndarray (4,)
        Commanded thrust [N] and torques [N m].
    f_sat : ndarray (4,)
        Written: rotor thrusts [N] within [f_min, f_max]; equal to the allocation A cmd when
        that is within limits.
    sat_flags : ndarray (4,)
        Written: 1.0 where rotor i's unprioritized allocation (A cmd)_i is outside
        [f_min, f_max], else 0.0.
    """
    f0, f1, f2, f3, g0, g1, g2, g3, _ = _saturate(cmd, p)
    f_sat[0], f_sat[1], f_sat[2], f_sat[3] = f0, f1, f2, f3
    sat_flags[0], sat_flags[1], sat_flags[2], sat_flags[3] = g0, g1, g2, g3


@jit_inline
def limited(cmd: np.ndarray, p, w, u_lim: np.ndarray) -> None:
    """Write M f_sat into ``u_lim`` (4): the command after saturation [N], [N m].

    Keeps f_sat and the saturation flags in ``w`` for :func:`output` and :func:`derivative`,
    which the loop calls after it with the same command.

    What the rotors are driven towards, and what the controller and observer must be told.
    A command within the limits is returned as it is (not remixed, which would differ from it
    by rounding), and the thrust is the priority's thrust without rounding error: a
    difference from the command means a limit acted.
    """
    f0, f1, f2, f3, g0, g1, g2, g3, thrust = _saturate(cmd, p)
    f_sat, flags = w["f_sat"], w["flags"]
    f_sat[0], f_sat[1], f_sat[2], f_sat[3] = f0, f1, f2, f3
    flags[0], flags[1], flags[2], flags[3] = g0, g1, g2, g3
    if g0 + g1 + g2 + g3 == 0.0:
        for i in range(4):
            u_lim[i] = cmd[i]
        return
    _mix(p["mixer"], f0, f1, f2, f3, u_lim)
    u_lim[0] = thrust


@jit_inline
def output(xa: np.ndarray, cmd: np.ndarray, p, w, u: np.ndarray) -> None:
    """Write the applied thrust [N] and torques [N m] into ``u`` (4).

    u = M f with f_i = k_f omega_i^2 from the state's rotor speeds when time_constant > 0;
    u = M f_sat of the command (kept by :func:`limited`) when time_constant is 0.
    """
    if p["time_constant"] > 0.0:
        k_f = p["thrust_coefficient"]
        w0 = xa[SPEED]
        w1 = xa[SPEED + 1]
        w2 = xa[SPEED + 2]
        w3 = xa[SPEED + 3]
        _mix(p["mixer"], k_f * w0 * w0, k_f * w1 * w1, k_f * w2 * w2, k_f * w3 * w3, u)
    else:
        f = w["f_sat"]
        _mix(p["mixer"], f[0], f[1], f[2], f[3], u)


@jit_inline
def derivative(xa: np.ndarray, cmd: np.ndarray, p, w, dxa: np.ndarray) -> None:
    """Write the rate of the actuation state into ``dxa`` (8).

    d omega_i/dt = (sqrt(f_sat_i / k_f) - omega_i) / time_constant [rad/s^2] (0 when
    time_constant is 0), then d sat_i/dt = 1 while rotor i's allocation is outside its limits,
    else 0.
    """
    f0, f1, f2, f3 = w["f_sat"][0], w["f_sat"][1], w["f_sat"][2], w["f_sat"][3]
    g0, g1, g2, g3 = w["flags"][0], w["flags"][1], w["flags"][2], w["flags"][3]
    tau = p["time_constant"]
    if tau > 0.0:
        k_f = p["thrust_coefficient"]
        dxa[SPEED] = (math.sqrt(f0 / k_f) - xa[SPEED]) / tau
        dxa[SPEED + 1] = (math.sqrt(f1 / k_f) - xa[SPEED + 1]) / tau
        dxa[SPEED + 2] = (math.sqrt(f2 / k_f) - xa[SPEED + 2]) / tau
        dxa[SPEED + 3] = (math.sqrt(f3 / k_f) - xa[SPEED + 3]) / tau
    else:
        for i in range(4):
            dxa[SPEED + i] = 0.0
    dxa[SATURATED] = g0
    dxa[SATURATED + 1] = g1
    dxa[SATURATED + 2] = g2
    dxa[SATURATED + 3] = g3
