"""Synthetic PX4 logs: a quadeso simulation written as a ULog, in PX4's frames.

:func:`write_ulog` turns a :class:`~quadeso.result.SimulationResult` (or a
:class:`~quadeso.logs.flight.FlightLog`, or plain arrays) into the topics
:func:`quadeso.logs.ulog.read_ulog` reads, each at its own rate, converted back to NED / FRD
(the inverse of :mod:`quadeso.logs.flight`'s conversion), optionally with a dropout, missing
topics or timestamps that go backwards.  Its flights have a known disturbance, which makes
them the test bench of the offline estimate (:mod:`quadeso.logs.replay`).

The file is written by pyulog's own writer (``ULog.write_ulog``), from a ``ULog`` built in
memory: ``ULog(None)``, its ``message_formats`` (``ULog.MessageFormat`` from the format
text ``name:type field;...``), its ``data_list`` (``ULog.Data`` from each topic's packed
samples) and its ``dropouts`` (``ULog.MessageDropout``).  pyulog writes the data section
ordered by timestamp, so it cannot write timestamps that go backwards; with ``backwards``
the samples concerned are written at their true time and their timestamp field is then
rewritten in place (same size, so the file stays a valid ULog).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.errors import ConfigError
from quadeso.logs.flight import FlightLog, LogError
from quadeso.logs.ulog import (
    ANGULAR_VELOCITY,
    ATTITUDE,
    MOTORS,
    OLD_SETPOINT,
    PHASE_NAV_STATE,
    POSITION,
    SENSORS,
    SETPOINT,
    STATUS,
    THRUST,
)

FORMATS: dict[str, tuple[tuple[str, str], ...]] = {
    POSITION: (("uint64_t", "timestamp"), ("float", "x"), ("float", "y"), ("float", "z"),
               ("float", "vx"), ("float", "vy"), ("float", "vz"), ("bool", "xy_valid"),
               ("bool", "z_valid"), ("bool", "v_xy_valid"), ("bool", "v_z_valid")),
    ATTITUDE: (("uint64_t", "timestamp"), ("float[4]", "q")),
    ANGULAR_VELOCITY: (("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"),
                       ("float[3]", "xyz")),
    THRUST: (("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"),
             ("float[3]", "xyz")),
    MOTORS: (("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"),
             ("float[12]", "control")),
    SENSORS: (("uint64_t", "timestamp"), ("float[3]", "gyro_rad")),
    STATUS: (("uint64_t", "timestamp"), ("uint8_t", "nav_state"), ("uint8_t", "arming_state")),
    SETPOINT: (("uint64_t", "timestamp"), ("float[3]", "position"), ("float[3]", "velocity"),
               ("float", "yaw")),
    OLD_SETPOINT: (("uint64_t", "timestamp"), ("float", "x"), ("float", "y"), ("float", "z"),
                   ("float", "yaw")),
}
"""The fields written of each topic: the ones quadeso reads, a subset of PX4's."""

DEFAULT_TOPICS = (POSITION, ATTITUDE, ANGULAR_VELOCITY, THRUST, STATUS, SETPOINT)
"""Topics written unless told otherwise (``actuator_motors`` and ``sensor_combined``, the
fallbacks, on request); ``trajectory_setpoint`` (and, on request, the older
``vehicle_local_position_setpoint``) only for a source that has a set point."""

DEFAULT_RATES: dict[str, float] = {POSITION: 50.0, ATTITUDE: 100.0, ANGULAR_VELOCITY: 100.0,
                                   THRUST: 100.0, MOTORS: 100.0, SENSORS: 200.0,
                                   STATUS: 2.0, SETPOINT: 50.0,
                                   OLD_SETPOINT: 50.0}
"""Rate of each topic [Hz]; ``vehicle_status`` also gets a sample at each phase change."""

BACKWARDS_SAMPLES = 3
"""Samples per topic whose timestamp goes backwards with ``backwards=True``."""

_NUMPY = {"uint64_t": "<u8", "float": "<f4", "bool": "i1", "uint8_t": "u1"}
_STRUCT = {"uint64_t": "Q", "float": "f", "bool": "?", "uint8_t": "B"}
_ARMED = 2


@dataclass(frozen=True)
class _Field:
    """A flattened field as ``ULog.Data`` and the writer read it."""

    field_name: str
    type_str: str


@dataclass
class _Subscription:
    """What ``ULog.Data`` is built from: a topic's format and its packed samples."""

    multi_id: int
    msg_id: int
    message_name: str
    field_data: list[_Field]
    timestamp_idx: int
    buffer: bytes
    dtype: np.dtype


def _flat_fields(topic: str) -> list[_Field]:
    out = []
    for type_str, name in FORMATS[topic]:
        base, _, size = type_str.partition("[")
        if size:
            out += [_Field(f"{name}[{i}]", base) for i in range(int(size[:-1]))]
        else:
            out.append(_Field(name, base))
    return out


def _format_text(topic: str) -> bytes:
    return (topic + ":" + "".join(f"{t} {n};" for t, n in FORMATS[topic])).encode()


def _source_arrays(source: Any, hover_thrust: float) -> dict[str, np.ndarray]:
    """t, position, velocity, attitude, rates (body FLU), thrust (normalized), quadeso frames.

    Also ``setpoint`` (x, y, z, psi) when the source has one: a simulation's reference.
    """
    from quadeso.result import SimulationResult

    if isinstance(source, SimulationResult):
        sig = source.signals
        t = np.asarray(source.t, dtype=float)
        euler = sig.columns(["plant.phi", "plant.theta", "plant.psi"])
        euler_rates = sig.columns(["plant.dphi", "plant.dtheta", "plant.dpsi"])
        weight = source.scenario.plant.mass * source.scenario.plant.gravity
        return {"t": t, "position": sig.columns(["plant.x", "plant.y", "plant.z"]),
                "velocity": sig.columns(["plant.vx", "plant.vy", "plant.vz"]),
                "attitude": euler, "rates": body_rates(euler, euler_rates),
                "thrust": sig["actuation.thrust"] / weight * hover_thrust,
                "setpoint": np.asarray(source.reference, dtype=float)}
    if isinstance(source, FlightLog):
        if source.thrust_unit != "normalized":
            raise ConfigError("write_ulog writes PX4's normalized thrust; this flight log's "
                              "thrust is in N")
        out = {"t": source.t, "position": source.position, "velocity": source.velocity,
               "attitude": source.attitude, "rates": source.rates, "thrust": source.thrust}
        if source.setpoint is not None:
            out["setpoint"] = source.setpoint
        return out
    if isinstance(source, Mapping):
        need = ("t", "position", "velocity", "attitude", "thrust")
        lacking = [k for k in need if k not in source]
        if lacking:
            raise ConfigError(f"write_ulog needs arrays {', '.join(need)} (and optionally "
                              f"rates); missing: {', '.join(lacking)}")
        out = {k: np.asarray(source[k], dtype=float) for k in need}
        n = len(out["t"])
        for k in ("position", "velocity", "attitude"):
            if out[k].shape != (n, 3):
                raise ConfigError(f"write_ulog: {k} must be ({n}, 3), got {out[k].shape}")
        if out["thrust"].shape != (n,):
            raise ConfigError(f"write_ulog: thrust must be ({n},), got {out['thrust'].shape}")
        if "setpoint" in source:
            out["setpoint"] = np.asarray(source["setpoint"], dtype=float)
            if out["setpoint"].shape != (n, 4):
                raise ConfigError(f"write_ulog: setpoint must be ({n}, 4), got "
                                  f"{out['setpoint'].shape}")
        if "rates" in source:
            out["rates"] = np.asarray(source["rates"], dtype=float)
        else:
            angles = np.unwrap(out["attitude"], axis=0)
            out["rates"] = body_rates(out["attitude"], np.gradient(angles, out["t"], axis=0))
        return out
    raise ConfigError(f"write_ulog writes a SimulationResult, a FlightLog or a mapping of "
                      f"arrays, got {type(source).__name__}")


def body_rates(euler: np.ndarray, euler_rates: np.ndarray) -> np.ndarray:
    """Body angular velocity (p, q, r) of ZYX Euler angles and their rates, (n, 3) [rad/s].

    omega = W(eta) eta': p = phi' - psi' sin theta, q = theta' cos phi + psi' sin phi cos
    theta, r = -theta' sin phi + psi' cos phi cos theta (what a gyro on the body measures).
    """
    phi, theta = euler[:, 0], euler[:, 1]
    dphi, dtheta, dpsi = euler_rates.T
    return np.column_stack([
        dphi - dpsi * np.sin(theta),
        dtheta * np.cos(phi) + dpsi * np.sin(phi) * np.cos(theta),
        -dtheta * np.sin(phi) + dpsi * np.cos(phi) * np.cos(theta)])


def _nav_states(phases: Sequence[tuple[float, int | str]] | None) -> list[tuple[float, int]]:
    if phases is None:
        return [(-math.inf, PHASE_NAV_STATE["hover"])]
    out = []
    for time, state in phases:
        if isinstance(state, str):
            if state not in PHASE_NAV_STATE:
                raise ConfigError(f"unknown phase {state!r}; known: "
                                  f"{', '.join(PHASE_NAV_STATE)} (or a PX4 nav_state number)")
            state = PHASE_NAV_STATE[state]
        out.append((float(time), int(state)))
    return sorted(out)


def write_ulog(source: Any, path: str | Path, rates: float | Mapping[str, float] | None = None,
               *, dropout: tuple[float, float] | None = None, dropout_logged: bool = True,
               missing: Sequence[str] = (),
               backwards: bool | int = False, topics: Sequence[str] = DEFAULT_TOPICS,
               phases: Sequence[tuple[float, int | str]] | None = None,
               hover_thrust: float = 0.5, time_offset: float = 0.0) -> Path:
    """Write a flight as a PX4 ULog, in PX4's frames, each topic at its own rate.

    Parameters
    ----------
    source : SimulationResult, FlightLog or mapping
        The flight in quadeso's frames.  A mapping holds ``t`` (n,), ``position``,
        ``velocity``, ``attitude`` (ZYX Euler angles) (n, 3), ``thrust`` (n,) normalized, and
        optionally ``rates`` (body, FLU; else from the attitude's derivative) and
        ``setpoint`` (n, 4: x, y, z, psi; a simulation's is its reference).  A simulation's
        body rates come from its Euler rates (:func:`body_rates`) and its thrust [N] is
        normalized so that the hover thrust m g is ``hover_thrust``.
    path : path-like
        The ``.ulg`` file to write.
    rates : float or mapping, optional
        Rate [Hz] of each topic (:data:`DEFAULT_RATES` for those not given); one number sets
        every topic but ``vehicle_status``.  A topic's samples are the source linearly
        interpolated at its times: exact when its period is a multiple of the source's step.
    dropout : (start, stop), optional
        Interval [s] with no samples of any topic, logged as a ULog dropout message
        (at most 65.535 s).
    dropout_logged : bool
        False leaves the dropout message out: the log then only lacks the samples, as when
        a topic is not published for a while.
    missing : sequence of str
        Topics left out.
    backwards : bool or int
        Number of samples of each topic (True: :data:`BACKWARDS_SAMPLES`), spread over the
        middle of the flight, whose timestamp is set to that of the sample two before it.
    topics : sequence of str
        Topics to write (keys of :data:`FORMATS`); ``actuator_motors`` holds the normalized
        thrust in each of the four motor commands (the others NaN), ``sensor_combined`` the
        body rates.
    phases : sequence of (time, phase or nav_state), optional
        Changes of ``vehicle_status.nav_state`` [s]: a phase name of
        :data:`quadeso.logs.ulog.PHASE_NAV_STATE` or a PX4 number.  Default: hover throughout.
    hover_thrust : float
        Normalized thrust of the hover, in (0, 1].
    time_offset : float
        Added to the source's times [s] to make the timestamps; the log's start timestamp is 0.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ConfigError
        For an unknown topic or phase, a bad rate, dropout or source.
    LogError
        When pyulog is not installed.
    """
    try:
        from pyulog import ULog
    except ImportError:
        raise LogError("writing ULogs needs pyulog: pip install 'quadeso[logs]'") from None
    from scipy.spatial.transform import Rotation

    if not (0 < hover_thrust <= 1):
        raise ConfigError(f"hover_thrust must be in (0, 1], got {hover_thrust!r}")
    unknown = sorted(set(topics) - set(FORMATS)) + sorted(set(missing) - set(FORMATS))
    if unknown:
        raise ConfigError(f"unknown topic {', '.join(map(repr, unknown))}; known: "
                          f"{', '.join(FORMATS)}")
    chosen = [topic for topic in topics if topic not in set(missing)]
    rate_of = dict(DEFAULT_RATES)
    if isinstance(rates, Mapping):
        unknown = sorted(set(rates) - set(FORMATS))
        if unknown:
            raise ConfigError(f"rates for unknown topic {', '.join(map(repr, unknown))}")
        rate_of.update({k: float(v) for k, v in rates.items()})
    elif rates is not None:
        rate_of.update({k: float(rates) for k in FORMATS if k != STATUS})
    for topic in chosen:
        if not (math.isfinite(rate_of[topic]) and rate_of[topic] > 0):
            raise ConfigError(f"rate of {topic} must be > 0 Hz, got {rate_of[topic]!r}")
    if dropout is not None:
        lo, hi = (float(v) for v in dropout)
        if not (hi > lo) or (hi - lo) * 1000 > 65535:
            raise ConfigError(f"dropout must be (start, stop) with 0 < stop - start <= "
                              f"65.535 s, got {dropout!r}")
    n_back = BACKWARDS_SAMPLES if backwards is True else int(backwards)

    src = _source_arrays(source, hover_thrust)
    if "setpoint" not in src:
        chosen = [topic for topic in chosen if topic not in (SETPOINT, OLD_SETPOINT)]
    t_src = src["t"]
    nav = _nav_states(phases)

    def at(name: str, times: np.ndarray) -> np.ndarray:
        values = src[name]
        if values.ndim == 1:
            return np.interp(times, t_src, values)
        return np.column_stack([np.interp(times, t_src, values[:, j])
                                for j in range(values.shape[1])])

    ulog = ULog(None)
    packed: dict[str, tuple[int, np.ndarray, list[_Field]]] = {}
    for msg_id, topic in enumerate(chosen):
        span = t_src[-1] - t_src[0]
        times = t_src[0] + np.arange(math.floor(span * rate_of[topic] + 1e-9) + 1
                                     ) / rate_of[topic]
        if topic == STATUS:
            changes = [time for time, _ in nav if t_src[0] <= time <= t_src[-1]]
            times = np.unique(np.concatenate([times, changes]))
        if dropout is not None:
            times = times[(times <= lo) | (times >= hi)]
        fields = _flat_fields(topic)
        dtype = np.dtype([(f.field_name, _NUMPY[f.type_str]) for f in fields])
        rows = np.zeros(len(times), dtype=dtype)
        stamps = np.round((times + time_offset) * 1e6).astype(np.uint64)
        rows["timestamp"] = stamps
        if "timestamp_sample" in dtype.names:
            rows["timestamp_sample"] = stamps
        if topic == POSITION:
            position, velocity = at("position", times), at("velocity", times)
            for j, (name, sign) in enumerate((("x", 1), ("y", -1), ("z", -1))):
                rows[name] = sign * position[:, j]
                rows["v" + name] = sign * velocity[:, j]
            for flag in ("xy_valid", "z_valid", "v_xy_valid", "v_z_valid"):
                rows[flag] = 1
        elif topic == ATTITUDE:
            euler = at("attitude", times)
            ned = np.column_stack([-euler[:, 2], -euler[:, 1], euler[:, 0]])  # psi theta phi
            xyzw = Rotation.from_euler("ZYX", ned).as_quat()
            for i, j in enumerate((3, 0, 1, 2)):  # PX4's q is w, x, y, z
                rows[f"q[{i}]"] = xyzw[:, j]
        elif topic in (ANGULAR_VELOCITY, SENSORS):
            flu = at("rates", times)
            name = "xyz" if topic == ANGULAR_VELOCITY else "gyro_rad"
            for j, sign in enumerate((1, -1, -1)):
                rows[f"{name}[{j}]"] = sign * flu[:, j]
        elif topic == THRUST:
            rows["xyz[2]"] = -at("thrust", times)
        elif topic == MOTORS:
            thrust = at("thrust", times)
            for j in range(12):
                rows[f"control[{j}]"] = thrust if j < 4 else np.nan
        elif topic == SETPOINT:
            sp = at("setpoint", times)
            for j, sign in enumerate((1, -1, -1)):
                rows[f"position[{j}]"] = sign * sp[:, j]
                rows[f"velocity[{j}]"] = np.nan
            rows["yaw"] = np.angle(np.exp(-1j * sp[:, 3]))  # PX4 wraps it to (-pi, pi]
        elif topic == OLD_SETPOINT:
            sp = at("setpoint", times)
            for j, (name, sign) in enumerate((("x", 1), ("y", -1), ("z", -1))):
                rows[name] = sign * sp[:, j]
            rows["yaw"] = np.angle(np.exp(-1j * sp[:, 3]))
        elif topic == STATUS:
            when = np.array([time for time, _ in nav])
            state = np.array([s for _, s in nav])
            index = np.searchsorted(when, times, side="right") - 1
            rows["nav_state"] = state[np.maximum(index, 0)]
            rows["arming_state"] = _ARMED
        packed[topic] = (msg_id, rows, fields)
        sub = _Subscription(0, msg_id, topic, fields, 0, rows.tobytes(), dtype)
        ulog.message_formats[topic] = ULog.MessageFormat(_format_text(topic), None)
        ulog.data_list.append(ULog.Data(sub))
    if dropout is not None and dropout_logged:
        ulog.dropouts.append(ULog.MessageDropout(
            struct.pack("<H", round((hi - lo) * 1000)), None,
            round((lo + time_offset) * 1e6)))
    path = Path(path)
    with open(path, "wb") as handle:
        ulog.write_ulog(handle)
    if n_back > 0:
        _go_backwards(path, packed, n_back)
    return path


def _message_bytes(msg_id: int, row: np.void, fields: list[_Field]) -> bytes:
    """A data message as pyulog's writer packs it: header, msg_id, then each field."""
    body = struct.pack("<H", msg_id) + b"".join(
        struct.pack("<" + _STRUCT[f.type_str], row[f.field_name].item()) for f in fields)
    return struct.pack("<HB", len(body), ord("D")) + body


def _go_backwards(path: Path, packed: dict[str, tuple[int, np.ndarray, list[_Field]]],
                  count: int) -> None:
    """Set the timestamp of ``count`` samples of each topic to that of the sample two before."""
    data = bytearray(path.read_bytes())
    for topic, (msg_id, rows, fields) in packed.items():
        if topic == STATUS or len(rows) < 10:
            continue
        for k in np.unique(np.linspace(0.3 * len(rows), 0.7 * len(rows), count).astype(int)):
            message = _message_bytes(msg_id, rows[k], fields)
            at = data.find(message)
            if at < 0 or data.find(message, at + 1) >= 0:
                raise LogError(f"cannot locate sample {k} of {topic} in {path}")
            data[at + 5:at + 13] = struct.pack("<Q", int(rows["timestamp"][k - 2]))
    path.write_bytes(bytes(data))


__all__ = ["BACKWARDS_SAMPLES", "DEFAULT_RATES", "DEFAULT_TOPICS", "FORMATS", "body_rates",
           "write_ulog"]
