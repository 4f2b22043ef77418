"""PX4 flight logs (ULog) read into a :class:`~quadeso.logs.flight.FlightLog`.

:func:`read_ulog` reads the topics below with pyulog (the optional extra ``quadeso[logs]``),
converts them from PX4's frames (NED earth, FRD body) to quadeso's (NWU, FLU) as
:mod:`quadeso.logs.flight` states, and resamples them onto one uniform grid.

=========================  ===================================================  ==========
signal                     topic (field)                                        needed
=========================  ===================================================  ==========
position, velocity         ``vehicle_local_position`` (x, y, z, vx, vy, vz)     yes
attitude                   ``vehicle_attitude`` (q[0..3]: w, x, y, z)           yes
thrust                     ``vehicle_thrust_setpoint`` (-xyz[2]), else          yes
                           ``actuator_motors`` (mean of control[0..3])
rates                      ``vehicle_angular_velocity`` (xyz), else             no
                           ``sensor_combined`` (gyro_rad[0..2])
phases                     ``vehicle_status`` (nav_state)                       no
setpoint                   ``trajectory_setpoint`` (position[0..2], yaw), else  no
                           ``vehicle_local_position_setpoint`` (x, y, z, yaw)
=========================  ===================================================  ==========

The thrust is PX4's normalized collective thrust command (0 to 1 of the largest thrust):
``vehicle_thrust_setpoint`` holds it along body z, negative up in FRD, so the thrust is
``-xyz[2]``.  Without that topic, the mean of the four motor commands of ``actuator_motors``
stands in for it; that equals the collective thrust only when each motor's thrust is linear
in its command (PX4's ``THR_MDL_FAC`` = 0).  Both are commands, not measured thrust.

Phases come from the changes of ``vehicle_status.nav_state``, named as :data:`NAV_STATES`
says (the numbers of PX4's ``VehicleStatus.msg``; unknown numbers give ``"nav_state N"``).
"""

from __future__ import annotations

import contextlib
import io
import math
import numbers
import struct
import warnings
from pathlib import Path

import numpy as np

from quadeso.logs.flight import FlightLog, LogError

GAP_FACTOR = 5.0
"""A topic's stretch without samples longer than GAP_FACTOR times its median sample interval
is a gap: nothing is interpolated across it."""

NAV_STATES: dict[int, tuple[str, str]] = {
    0: ("MANUAL", "piloted"),
    1: ("ALTCTL", "piloted"),
    2: ("POSCTL", "piloted"),
    3: ("AUTO_MISSION", "manoeuvre"),
    4: ("AUTO_LOITER", "hover"),
    5: ("AUTO_RTL", "manoeuvre"),
    6: ("POSITION_SLOW", "piloted"),
    8: ("ALTITUDE_CRUISE", "piloted"),
    10: ("ACRO", "piloted"),
    12: ("DESCEND", "landing"),
    13: ("TERMINATION", "termination"),
    14: ("OFFBOARD", "manoeuvre"),
    15: ("STAB", "piloted"),
    17: ("AUTO_TAKEOFF", "takeoff"),
    18: ("AUTO_LAND", "landing"),
    19: ("AUTO_FOLLOW_TARGET", "manoeuvre"),
    20: ("AUTO_PRECLAND", "landing"),
    21: ("ORBIT", "manoeuvre"),
    22: ("AUTO_VTOL_TAKEOFF", "takeoff"),
    **{22 + i: (f"EXTERNAL{i}", "manoeuvre") for i in range(1, 9)},
}
"""PX4's ``vehicle_status.nav_state`` -> (its NAVIGATION_STATE_ name, quadeso's phase).

The phases: ``takeoff``, ``hover`` (Hold, AUTO_LOITER: the vehicle holds its position),
``manoeuvre`` (missions, return, offboard, orbit, follow, external modes), ``landing``
(land, precision land, descend), ``piloted`` (manual, altitude, position, stabilized, acro:
what the vehicle does is up to the pilot) and ``termination``.  Consecutive modes with the
same phase make one phase.  The numbers are those of PX4 v1.14 and later; older logs used
6 to 11 for modes since removed, which read as ``"nav_state N"``."""

PHASE_NAV_STATE = {"takeoff": 17, "hover": 4, "manoeuvre": 3, "landing": 18, "piloted": 2,
                   "termination": 13}
"""A nav_state of each phase (used to write synthetic logs)."""

POSITION = "vehicle_local_position"
ATTITUDE = "vehicle_attitude"
THRUST = "vehicle_thrust_setpoint"
MOTORS = "actuator_motors"
ANGULAR_VELOCITY = "vehicle_angular_velocity"
SENSORS = "sensor_combined"
STATUS = "vehicle_status"
SETPOINT = "trajectory_setpoint"
OLD_SETPOINT = "vehicle_local_position_setpoint"
TOPICS = (POSITION, ATTITUDE, THRUST, MOTORS, ANGULAR_VELOCITY, SENSORS, STATUS, SETPOINT,
          OLD_SETPOINT)
"""Every topic :func:`read_ulog` may read."""

_POSITION_FLAGS = ("xy_valid", "z_valid", "v_xy_valid", "v_z_valid")
_HEADER = b"\x55\x4c\x6f\x67\x01\x12\x35"
"""The first 7 bytes of every ULog (pyulog's ULog.HEADER_BYTES)."""
_TIME_TOLERANCE = 1e-9
"""Grid points this close [s] outside a topic's first or last sample are on it (timestamps
are whole microseconds; the grid's times are sums that may differ from them in the last bit)."""
MOTOR_COUNT = 4
"""Motor commands of ``actuator_motors`` averaged into the thrust: a quadrotor's four."""


class TimestampWarning(UserWarning):
    """Samples of a topic whose timestamps go backwards were dropped."""


def read_ulog(path: str | Path, rate: float | None = None) -> FlightLog:
    """Read a PX4 ULog into a :class:`FlightLog` on one uniform grid, in quadeso's frames.

    Frames, as :mod:`quadeso.logs.flight` states: position and velocity (x, -y, -z) of NED;
    the attitude quaternion (Hamilton, w x y z, body FRD to NED) becomes ZYX Euler angles
    (phi, theta, psi) in NED/FRD with scipy's Rotation, then (phi, -theta, -psi); body rates
    (p, -q, -r) of FRD.  psi lies in (-pi, pi].

    Resampling.  Time is (timestamp - the log's start timestamp) in seconds.  The grid runs at
    ``rate`` (default: the rate of ``vehicle_local_position``, 1 / its median sample interval,
    rounded to a whole Hz) from the latest first sample to the earliest last sample of the
    topics read (position, attitude, thrust and rates).  Each topic is interpolated linearly
    between its samples (the attitude by spherical linear interpolation, scipy's Slerp)
    *within* runs of samples only: a stretch between two samples longer than
    :data:`GAP_FACTOR` times the topic's median sample interval is a gap, and so is every
    logged dropout (``ULog.dropouts``: its interval, widened to the topic's last sample before
    and first sample after it).  Grid points inside a gap
    hold NaN in that topic's signals, and ``valid`` is False wherever any signal read is NaN;
    ``gaps`` lists the union of the gaps on the grid.  ``vehicle_local_position`` samples
    whose PX4 validity flags (xy_valid, z_valid, v_xy_valid, v_z_valid) are false, quaternions
    that are not finite or not of unit length, and thrust samples that are not finite are left
    out before that, so that a long stretch of them is a gap.

    Timestamps that go backwards are repaired, with a warning: a sample whose timestamp is not
    later than every earlier sample of its topic is dropped, and a :class:`TimestampWarning`
    names the topic and how many were dropped.

    Parameters
    ----------
    path : path-like
        The ``.ulg`` file.
    rate : float, optional
        Rate of the grid [Hz].

    Returns
    -------
    FlightLog
        With ``thrust_unit`` "normalized", ``topics`` naming the topic and fields of each
        signal and ``missing`` the topics looked for and not found (a fallback is looked for
        only when its first choice is missing).  ``rates`` is NaN when neither rate topic is
        there; ``phases`` is empty without ``vehicle_status``.

    Raises
    ------
    LogError
        In one line naming the file: pyulog is not installed, the file cannot be read, is not
        a ULog, is truncated or corrupt (its chain of messages does not end with the file, or
        pyulog finds a corrupt message or cannot get through one), or lacks
        position, attitude or thrust (naming the topic), or a needed topic has fewer than two
        samples or the topics do not overlap in time.
    """
    try:
        from pyulog import ULog
        from pyulog.exceptions import ULogException
    except ImportError:
        raise LogError("reading ULogs needs pyulog: pip install 'quadeso[logs]'") from None
    if rate is not None and not (isinstance(rate, numbers.Real) and not isinstance(rate, bool)
                                 and math.isfinite(rate) and rate > 0):
        raise LogError(f"the grid rate must be a positive number [Hz], got {rate!r}")
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise LogError(f"cannot read {path}: {err.strerror or err}") from None
    if data[:len(_HEADER)] != _HEADER:
        raise LogError(f"{path} is not a ULog: it does not start with the ULog header")
    if not _appended(data):
        end = _messages_end(data)
        if end != len(data):
            raise LogError(f"{path} is a truncated or corrupt ULog: its messages do not end "
                           f"with the file (the last would end at byte {end}, the file has "
                           f"{len(data)})")
    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said):
            ulog = ULog(_Bounded(data), message_name_filter_list=list(TOPICS))
    except (ULogException, OSError, struct.error, ValueError, IndexError, KeyError,
            OverflowError) as err:
        raise LogError(f"{path} is not a readable ULog: {_first_line(str(err))}") from None
    del data
    if ulog.file_corruption:
        why = _first_line(said.getvalue()) or "pyulog detected a corrupt message"
        raise LogError(f"{path} is a corrupt ULog: {why}")
    return _flight_log(ulog, str(path), rate)


def _first_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[0] if lines else ""


class _Bounded(io.BytesIO):
    """The file's bytes as pyulog reads them, with two guards against corrupt files.

    A seek before the start fails (as on a file; io.BytesIO would stop at 0), and reading
    stops once the file has been read three times over: pyulog re-reads a corrupt part byte
    by byte, which on garbage can take very long or never end.
    """

    def __init__(self, data: bytes) -> None:
        super().__init__(data)
        self._budget = 3 * len(data) + (1 << 20)

    def read(self, size: int | None = -1) -> bytes:
        out = super().read(size)
        self._budget -= len(out) + 1
        if self._budget < 0:
            raise OSError("pyulog keeps re-reading a corrupt part of the file")
        return out

    def seek(self, offset: int, whence: int = 0) -> int:
        target = offset if whence == 0 else self.tell() + offset if whence == 1 else (
            len(self.getbuffer()) + offset)
        if target < 0:
            raise OSError("pyulog seeks before the start of the file: a corrupt message")
        return super().seek(offset, whence)


def _appended(data: bytes) -> bool:
    """Whether the flag bits (the first message, 'B') say the log has data appended."""
    return len(data) > 27 and data[18:19] == b"B" and bool(data[27] & 1)


def _messages_end(data: bytes) -> int:
    """Offset where the chain of ULog messages after the 16-byte file header ends.

    Each message starts with its payload size (uint16) and type (uint8); a complete file ends
    exactly where its last message does.
    """
    size = struct.Struct("<H").unpack_from
    pos, n = 16, len(data)
    while pos + 3 <= n:
        pos += 3 + size(data, pos)[0]
    return pos if pos >= n else pos + 3


class _Series:
    """One topic's samples: times [s] in order, values (n, k), and the sample interval."""

    def __init__(self, source: str, topic: str, ulog, fields: list[str],
                 optional: tuple[str, ...] = ()) -> None:
        dataset = ulog.get_dataset(topic)
        raw = np.asarray(dataset.data["timestamp"]).astype(np.int64)
        t = (raw - np.int64(ulog.start_timestamp)) / 1e6
        ahead = np.maximum.accumulate(t)
        keep = np.ones(len(t), dtype=bool)
        keep[1:] = t[1:] > ahead[:-1]
        dropped = int(len(t) - keep.sum())
        if dropped:
            warnings.warn(f"{source}: {topic}: dropped {dropped} sample"
                          f"{'s' if dropped > 1 else ''} whose timestamps go backwards",
                          TimestampWarning, stacklevel=4)
        self.topic = topic
        self.t = t[keep]
        self.interval = float(np.median(np.diff(self.t))) if len(self.t) > 1 else math.nan
        self.fields = {name: np.asarray(dataset.data[name], dtype=float)[keep]
                       for name in (*fields, *optional) if name in dataset.data}
        missing = [name for name in fields if name not in dataset.data]
        if missing:
            raise LogError(f"{source}: topic {topic} has no field {', '.join(missing)}")

    def column(self, *names: str) -> np.ndarray:
        return np.column_stack([self.fields[n] for n in names])

    def keep(self, mask: np.ndarray) -> None:
        """Leave out the samples where ``mask`` is False (the interval stays the topic's)."""
        self.t = self.t[mask]
        self.fields = {name: v[mask] for name, v in self.fields.items()}


def _dataset_names(ulog) -> set[str]:
    return {d.name for d in ulog.data_list if d.multi_id == 0}


def _flight_log(ulog, source: str, rate: float | None) -> FlightLog:
    present = _dataset_names(ulog)
    missing: list[str] = []
    topics: dict[str, str] = {}

    for topic, what in ((POSITION, "position and velocity"), (ATTITUDE, "attitude")):
        if topic not in present:
            raise LogError(f"{source} has no {topic} topic ({what}), which quadeso needs")
    if THRUST not in present and MOTORS not in present:
        raise LogError(f"{source} has no {THRUST} topic (thrust), nor {MOTORS} to stand in "
                       f"for it; quadeso needs the thrust")

    pos = _Series(source, POSITION, ulog, ["x", "y", "z", "vx", "vy", "vz"],
                  optional=_POSITION_FLAGS)
    flags = [pos.fields.pop(f) for f in _POSITION_FLAGS if f in pos.fields]
    ned = pos.column("x", "y", "z", "vx", "vy", "vz")
    good = np.isfinite(ned).all(axis=1)
    for flag in flags:
        good &= flag != 0
    pos.fields = {"nwu": ned * np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])}
    pos.keep(good)
    topics["position"] = f"{POSITION} (x, y, z; NED)"
    topics["velocity"] = f"{POSITION} (vx, vy, vz; NED)"

    att = _Series(source, ATTITUDE, ulog, [f"q[{i}]" for i in range(4)])
    q = att.column("q[1]", "q[2]", "q[3]", "q[0]")  # scalar last, as scipy takes it
    norm = np.linalg.norm(q, axis=1)
    att.fields = {"q": q}
    att.keep(np.isfinite(norm) & (np.abs(norm - 1.0) < 0.1))
    topics["attitude"] = f"{ATTITUDE} (q, body FRD to NED)"

    if THRUST in present:
        thr = _Series(source, THRUST, ulog, ["xyz[2]"])
        thr.fields = {"thrust": -thr.fields["xyz[2]"][:, None]}
        topics["thrust"] = f"{THRUST} (-xyz[2], normalized)"
    else:
        missing.append(THRUST)
        thr = _Series(source, MOTORS, ulog, [f"control[{i}]" for i in range(MOTOR_COUNT)])
        motors = thr.column(*(f"control[{i}]" for i in range(MOTOR_COUNT)))
        thr.fields = {"thrust": motors.mean(axis=1)[:, None]}
        topics["thrust"] = (f"{MOTORS} (mean of control[0..{MOTOR_COUNT - 1}], normalized: "
                            f"the collective thrust if the motors are linear)")
    thr.keep(np.isfinite(thr.fields["thrust"][:, 0]))

    gyro = None
    if ANGULAR_VELOCITY in present:
        gyro = _Series(source, ANGULAR_VELOCITY, ulog, ["xyz[0]", "xyz[1]", "xyz[2]"])
        frd = gyro.column("xyz[0]", "xyz[1]", "xyz[2]")
        topics["rates"] = f"{ANGULAR_VELOCITY} (xyz; FRD)"
    else:
        missing.append(ANGULAR_VELOCITY)
        if SENSORS in present:
            gyro = _Series(source, SENSORS, ulog, ["gyro_rad[0]", "gyro_rad[1]",
                                                   "gyro_rad[2]"])
            frd = gyro.column("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]")
            topics["rates"] = f"{SENSORS} (gyro_rad; FRD)"
        else:
            missing.append(SENSORS)
    if gyro is not None:
        gyro.fields = {"flu": frd * np.array([1.0, -1.0, -1.0])}
        gyro.keep(np.isfinite(frd).all(axis=1))

    read = [pos, att, thr, *([gyro] if gyro is not None else [])]
    for series in read:
        if len(series.t) < 2:
            raise LogError(f"{source}: topic {series.topic} has {len(series.t)} usable "
                           f"sample{'s' if len(series.t) != 1 else ''}; quadeso needs at "
                           f"least two")
    if rate is None:
        rate = float(round(1.0 / pos.interval)) if pos.interval < 2.0 else 1.0 / pos.interval
    start = max(s.t[0] for s in read)
    stop = min(s.t[-1] for s in read)
    if stop <= start:
        raise LogError(f"{source}: the topics {', '.join(s.topic for s in read)} do not "
                       f"overlap in time")
    n = math.floor((stop - start) * rate + 1e-9) + 1
    if n < 2:
        raise LogError(f"{source}: the flight is shorter than one sample at {rate:g} Hz")
    t = start + np.arange(n) / rate

    dropouts = [((d.timestamp - ulog.start_timestamp) / 1e6,
                 (d.timestamp - ulog.start_timestamp) / 1e6 + d.duration / 1e3)
                for d in ulog.dropouts]
    gaps: list[tuple[float, float]] = []
    position = _resample(pos, pos.fields["nwu"], t, dropouts, gaps)
    attitude = _resample_attitude(att, t, dropouts, gaps)
    thrust = _resample(thr, thr.fields["thrust"], t, dropouts, gaps)[:, 0]
    if gyro is not None:
        rates = _resample(gyro, gyro.fields["flu"], t, dropouts, gaps)
    else:
        rates = np.full((n, 3), np.nan)
    valid = (np.isfinite(position).all(axis=1) & np.isfinite(attitude).all(axis=1)
             & np.isfinite(thrust))
    if gyro is not None:
        valid &= np.isfinite(rates).all(axis=1)

    phases: tuple[tuple[float, str], ...] = ()
    if STATUS in present:
        phases = _phases(_Series(source, STATUS, ulog, ["nav_state"]))
        topics["phases"] = f"{STATUS} (nav_state)"
    else:
        missing.append(STATUS)
    setpoint = _setpoint(source, ulog, present, t, dropouts, topics, missing)
    return FlightLog(t=t, rate=float(rate), position=position[:, :3],
                     velocity=position[:, 3:], attitude=attitude, rates=rates, thrust=thrust,
                     thrust_unit="normalized", valid=valid,
                     gaps=_merge(gaps, float(t[0]), float(t[-1])), phases=phases,
                     topics=topics, missing=tuple(missing), source=source,
                     setpoint=setpoint)


def _setpoint(source: str, ulog, present: set[str], t: np.ndarray,
              dropouts: list[tuple[float, float]], topics: dict[str, str],
              missing: list[str]) -> np.ndarray | None:
    """The position set point (x, y, z NWU, psi) on the grid, or None without its topic.

    PX4 writes NaN into the axes it does not control by position (velocity or manual modes);
    those samples stay NaN, per axis.  The heading is unwrapped before it is interpolated.
    """
    if SETPOINT in present:
        series = _Series(source, SETPOINT, ulog, ["position[0]", "position[1]", "position[2]",
                                                  "yaw"])
        ned = series.column("position[0]", "position[1]", "position[2]", "yaw")
        topics["setpoint"] = f"{SETPOINT} (position, yaw; NED)"
    elif OLD_SETPOINT in present:
        missing.append(SETPOINT)
        series = _Series(source, OLD_SETPOINT, ulog, ["x", "y", "z", "yaw"])
        ned = series.column("x", "y", "z", "yaw")
        topics["setpoint"] = f"{OLD_SETPOINT} (x, y, z, yaw; NED)"
    else:
        missing.extend((SETPOINT, OLD_SETPOINT))
        return None
    if len(series.t) < 2:
        return None
    nwu = ned * np.array([1.0, -1.0, -1.0, -1.0])
    yaw = nwu[:, 3]
    finite = np.isfinite(yaw)
    yaw[finite] = np.unwrap(yaw[finite])
    out = np.full((len(t), 4), np.nan)
    gap = _gap_mask(series, t, dropouts, [])
    for j in range(4):
        ok = np.isfinite(nwu[:, j])
        if ok.sum() >= 2:
            out[:, j] = np.interp(t, series.t[ok], nwu[ok, j])
            # no value between two samples of which one is NaN
            known = np.interp(t, series.t, ok.astype(float)) == 1.0
            out[~known, j] = np.nan
    out[gap] = np.nan
    return out


def _gap_mask(series: _Series, t: np.ndarray, dropouts: list[tuple[float, float]],
              gaps: list[tuple[float, float]]) -> np.ndarray:
    """True at the grid points inside one of the topic's gaps (appended to ``gaps``)."""
    ts = series.t
    long = np.flatnonzero(np.diff(ts) > GAP_FACTOR * series.interval)
    lo = list(ts[long])
    hi = list(ts[long + 1])
    for a, b in dropouts:
        before = np.searchsorted(ts, a, side="right") - 1
        after = np.searchsorted(ts, b, side="left")
        lo.append(ts[before] if before >= 0 else -math.inf)
        hi.append(ts[after] if after < len(ts) else math.inf)
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    gaps.extend(zip(lo_a.tolist(), hi_a.tolist(), strict=True))
    # Points strictly inside (lo, hi): +1 after lo, -1 from hi on, then a running sum.
    edges = np.zeros(len(t) + 1, dtype=np.int64)
    np.add.at(edges, np.searchsorted(t, lo_a, side="right"), 1)
    np.add.at(edges, np.searchsorted(t, hi_a, side="left"), -1)
    inside = np.cumsum(edges[:-1]) > 0
    return inside | (t < ts[0] - _TIME_TOLERANCE) | (t > ts[-1] + _TIME_TOLERANCE)


def _resample(series: _Series, values: np.ndarray, t: np.ndarray,
              dropouts: list[tuple[float, float]], gaps: list[tuple[float, float]]
              ) -> np.ndarray:
    """Linear interpolation of ``values`` (samples, k) onto ``t``, NaN inside the gaps."""
    out = np.column_stack([np.interp(t, series.t, values[:, j])
                           for j in range(values.shape[1])])
    out[_gap_mask(series, t, dropouts, gaps)] = np.nan
    return out


def _resample_attitude(series: _Series, t: np.ndarray, dropouts: list[tuple[float, float]],
                       gaps: list[tuple[float, float]]) -> np.ndarray:
    """ZYX Euler angles (phi, theta, psi) in quadeso's frames on ``t``, NaN inside the gaps."""
    from scipy.spatial.transform import Rotation, Slerp

    rotations = Rotation.from_quat(series.fields["q"])
    inside = _gap_mask(series, t, dropouts, gaps)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gimbal lock at theta = +-90 degrees
        zyx = Slerp(series.t, rotations)(np.clip(t, series.t[0], series.t[-1])).as_euler("ZYX")
    out = np.column_stack([zyx[:, 2], -zyx[:, 1], -zyx[:, 0]])
    out[inside] = np.nan
    return out


def _phases(status: _Series) -> tuple[tuple[float, str], ...]:
    """(time, phase) at each change of phase of ``vehicle_status.nav_state``."""
    nav = status.fields["nav_state"].astype(int)
    if not len(nav):
        return ()
    values, index = np.unique(nav, return_inverse=True)
    phase = np.array([phase_of(v) for v in values])[index]
    change = np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])
    return tuple((float(status.t[i]), str(phase[i])) for i in change)


def phase_of(nav_state: int) -> str:
    """The phase (see :data:`NAV_STATES`) of a PX4 nav_state number."""
    return NAV_STATES.get(int(nav_state), (None, f"nav_state {int(nav_state)}"))[1]


def _merge(gaps: list[tuple[float, float]], start: float, stop: float
           ) -> tuple[tuple[float, float], ...]:
    """The union of ``gaps`` clipped to [start, stop], as disjoint intervals in order."""
    out: list[list[float]] = []
    for lo, hi in sorted((max(lo, start), min(hi, stop)) for lo, hi in gaps):
        if hi <= lo:
            continue
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return tuple((lo, hi) for lo, hi in out)


__all__ = ["GAP_FACTOR", "NAV_STATES", "TOPICS", "TimestampWarning", "phase_of", "read_ulog"]
