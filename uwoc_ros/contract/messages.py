"""The only functions that pack and unpack the graph's messages (:mod:`.topics` lists them).

Packing builds rclpy message objects; the message classes (``sensor_msgs.msg`` …) are
imported lazily, on first use, so importing the contract imports no ROS package. Unpacking
takes any object with the message's attributes: an rclpy message, a message deserialised by
rosbags (:mod:`uwoc_ros.bag.decode`) or by mcap_ros2. The nodes, the recorder, the simulation
bag writer and the scorer all go through these functions, so a field moves in one place.

Units: the functions take and return the paper's per-step units (the core's: x3 in rad/step,
u in rad/step²) and put SI units on the wire (rad/s, rad/s²), converting with Δ (``dt``, the
sample period in s) through :mod:`uwoc_ros.core.units`, the same functions the in-process
simulator round-trips through, so the graph equals it bit for bit.

``sensor_msgs/JointState`` layouts carry named scalars (``name[i]`` labels ``position[i]``,
which PlotJuggler and Foxglove plot per name). ``velocity`` and ``effort`` always have the
length of ``position`` (zeros, except the gimbal angle's velocity: its rate): the rosbags
reader rejects a JointState whose trailing float64 arrays are empty as rclpy serialises them
("CDR message size mismatch"), and bags must stay readable by it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
import functools
import importlib
import math
from typing import Any

import numpy as np

from uwoc_ros.contract.topics import (
    COMMAND,
    CONTROLLER_STATUSES,
    ESTIMATE,
    ESTIMATE_COVARIANCE_INDEX,
    JOINT_RATES,
    NS_PER_S,
    PHOTODIODE,
    SETPOINT,
    TRANSMITTER_MOTION,
    TRUTH,
    Topic,
)
from uwoc_ros.core.safety import REJECT_REASONS
from uwoc_ros.core.units import PER_S, PER_S2, covariance_kind, from_si, to_si

#: Status levels by name, in the order of their values (``diagnostic_msgs/DiagnosticStatus``
#: OK = 0, WARN = 1, ERROR = 2, STALE = 3).
LEVELS = ('ok', 'warn', 'error', 'stale')
#: Keys of ``transmitter/link`` that other parts read (the scorer): t_0 and Δ in nanoseconds,
#: Vmin of the BER target in volts; the channel's ``loop`` health status carries t_0 too.
START_TIME_KEY = 'start_time_ns'
SAMPLE_PERIOD_KEY = 'sample_period_ns'
VMIN_KEY = 'vmin_v'
_PHOTODIODE_VD, _PHOTODIODE_PSI, _PHOTODIODE_APPLIED = range(3)


@functools.lru_cache(maxsize=64)
def message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type`` (or ``pkg/Type``), imported on first use.

    Raises
    ------
    ValueError
        If the package or type cannot be imported (names the type).
    """
    package, _, name = type_name.replace('/msg/', '/').partition('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f'type {type_name}: cannot import {package}.msg.{name}') from error


# ---- time ------------------------------------------------------------------------------------

def stamp_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time`` (any object with ``sec``, ``nanosec``)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def header_stamp_ns(msg: Any) -> int:
    """Nanoseconds of ``msg.header.stamp``."""
    return stamp_ns(msg.header.stamp)


def time_msg(ns: int):
    """``builtin_interfaces/Time`` of nanoseconds."""
    return message_class('builtin_interfaces/msg/Time')(sec=int(ns // NS_PER_S),
                                                        nanosec=int(ns % NS_PER_S))


def header(ns: int, frame_id: str = ''):
    """``std_msgs/Header`` with the stamp in nanoseconds."""
    return message_class('std_msgs/msg/Header')(stamp=time_msg(ns), frame_id=frame_id)


def pack_clock(ns: int):
    """``rosgraph_msgs/Clock`` at ``ns``."""
    return message_class('rosgraph_msgs/msg/Clock')(clock=time_msg(ns))


def unpack_clock(msg: Any) -> int:
    """The time of a ``rosgraph_msgs/Clock`` in nanoseconds."""
    return stamp_ns(msg.clock)


# ---- named scalars (JointState) --------------------------------------------------------------

def joint_state(ns: int, names: Sequence[str], positions: Iterable[float], frame_id: str = ''):
    """``sensor_msgs/JointState`` of named scalars, effort zero-filled; velocity zero-filled
    except that a joint angle whose rate is also named carries it as its velocity
    (:data:`~uwoc_ros.contract.topics.JOINT_RATES`: ``gimbal_angle`` gets ``gimbal_rate``, so a
    viewer sees the gimbal as a joint, position in rad and velocity in rad/s)."""
    names = list(names)
    positions = [float(p) for p in positions]
    velocity = [0.0] * len(positions)
    for angle, rate in JOINT_RATES.items():
        if angle in names and rate in names:
            velocity[names.index(angle)] = positions[names.index(rate)]
    return message_class('sensor_msgs/msg/JointState')(
        header=header(ns, frame_id), name=names, position=positions, velocity=velocity,
        effort=[0.0] * len(positions))


def unpack_named(msg: Any) -> tuple[int, tuple[str, ...], list[float]]:
    """(stamp ns, names, positions) of a JointState."""
    return header_stamp_ns(msg), tuple(msg.name), [float(p) for p in msg.position]


def named_values(msg: Any) -> dict[str, float]:
    """``{name: position}`` of a JointState."""
    return {str(name): float(value) for name, value in zip(msg.name, msg.position)}


@dataclass(frozen=True)
class PhotodiodeSample:
    """One photodiode sample as the estimator reads it.

    Attributes
    ----------
    stamp_ns : int
    vd_v : float
        Vd_k (NaN when the message does not carry it).
    psi_rad : float or None
        ψ_k; None when the message does not carry it (a named message without ``psi``).
    applied_command : float
        u_{k−1} as applied by the channel (NaN when absent).
    """

    stamp_ns: int
    vd_v: float
    psi_rad: float | None
    applied_command: float


def pack_photodiode(ns: int, vd_v: float, psi_rad: float, applied_command: float, dt: float,
                    frame_id: str = ''):
    """Photodiode sample k: [Vd_k (V), ψ_k (rad), u_{k−1} applied (rad/step² → rad/s²)]."""
    return joint_state(ns, PHOTODIODE.fields,
                       (vd_v, psi_rad, to_si(float(applied_command), PER_S2, dt)), frame_id)


def unpack_photodiode(msg: Any, dt: float) -> PhotodiodeSample:
    """The sample of a photodiode message (u in rad/step²); missing fields are NaN (ψ: None),
    never an error."""
    position = msg.position
    count = len(position)
    vd = float(position[_PHOTODIODE_VD]) if count > _PHOTODIODE_VD else math.nan
    psi = float(position[_PHOTODIODE_PSI]) if count > _PHOTODIODE_PSI and (
        not len(msg.name) or 'psi' in msg.name) else None
    applied = from_si(float(position[_PHOTODIODE_APPLIED]), PER_S2, dt) \
        if count > _PHOTODIODE_APPLIED else math.nan
    return PhotodiodeSample(header_stamp_ns(msg), vd, psi, applied)


def pack_truth(ns: int, state: Sequence[float], dt: float, frame_id: str = ''):
    """The true state x_k = [x1 (V), x2 (rad), x3 (rad/step → rad/s)] (scoring only)."""
    return pack_step(TRUTH, ns, dict(zip(TRUTH.fields, (float(v) for v in state))), dt,
                     frame_id)


def pack_motion(ns: int, bearing_rad: float, frame_id: str = ''):
    """The transmitter's bearing b_k (a report)."""
    return joint_state(ns, TRANSMITTER_MOTION.fields, (bearing_rad,), frame_id)


@dataclass(frozen=True)
class SetpointEntry:
    """One entry of a set-point schedule revision: r = [r2, r3] from ``stamp_ns`` on."""

    stamp_ns: int
    r2_rad: float
    r3_rad_per_step: float
    revision: int
    index: int
    count: int


def pack_setpoint(entry: SetpointEntry, dt: float, frame_id: str = ''):
    """One latched schedule entry: [r2 (rad), r3 (rad/step → rad/s), revision, index, count]."""
    return pack_step(SETPOINT, entry.stamp_ns, dict(zip(SETPOINT.fields, (
        entry.r2_rad, entry.r3_rad_per_step, entry.revision, entry.index, entry.count))), dt,
        frame_id)


def unpack_setpoint(msg: Any, dt: float) -> SetpointEntry:
    """The schedule entry of a set-point message (r3 in rad/step)."""
    r2, r3, revision, index, count = (float(v) for v in msg.position[:5])
    return SetpointEntry(header_stamp_ns(msg), r2, from_si(r3, PER_S, dt), int(revision),
                         int(index), int(count))


# ---- estimate and command --------------------------------------------------------------------

def pack_estimate(ns: int, estimate: Sequence[float], covariance, dt: float,
                  frame_id: str = ''):
    """x̂_k and P_k (per-step units) as the named SI scalars of ``estimate``."""
    values = [float(v) for v in estimate]
    values += [to_si(float(covariance[row][col]), covariance_kind(row, col), dt)
               for row, col in ESTIMATE_COVARIANCE_INDEX]
    values[2] = to_si(values[2], PER_S, dt)
    return joint_state(ns, ESTIMATE.fields, values, frame_id)


def unpack_estimate(msg: Any, dt: float) -> tuple[int, tuple[float, float, float]]:
    """(stamp ns, x̂ = (x̂1, x̂2, x̂3 in rad/step)) of an estimate."""
    position = msg.position
    return header_stamp_ns(msg), (float(position[0]), float(position[1]),
                                  from_si(float(position[2]), PER_S, dt))


def unpack_covariance(msg: Any, dt: float) -> list[list[float]]:
    """P_k (3×3, per-step units) of an estimate."""
    matrix = [[0.0] * 3 for _ in range(3)]
    for offset, (row, col) in enumerate(ESTIMATE_COVARIANCE_INDEX):
        value = from_si(float(msg.position[3 + offset]), covariance_kind(row, col), dt)
        matrix[row][col] = matrix[col][row] = value
    return matrix


def pack_command(ns: int, command: float, dt: float, frame_id: str = ''):
    """u_k (rad/step² → rad/s² about the gimbal axis), stamped with the estimate it answers."""
    msg = message_class(COMMAND.type_name)(header=header(ns, frame_id))
    msg.accel.angular.z = to_si(float(command), PER_S2, dt)
    return msg


def unpack_command(msg: Any, dt: float) -> tuple[int, float]:
    """(stamp ns, u_k in rad/step²) of a command."""
    return header_stamp_ns(msg), from_si(float(msg.accel.angular.z), PER_S2, dt)


def step_units(topic: Topic, labels: Sequence[str], values: np.ndarray, dt: float
               ) -> np.ndarray:
    """Columns of a topic read from a bag (SI, as on the wire) in the paper's per-step units.

    ``labels`` name the columns (a JointState's names); without names the columns are the
    topic's fields in order (``command``). Columns of unknown names are returned unchanged.
    """
    out = np.array(values, dtype=float, copy=True)
    kinds = dict(zip((f.name for f in topic.field_specs), topic.kinds))
    names = list(labels) if len(labels) else [f.name for f in topic.field_specs]
    for column, name in enumerate(names[:out.shape[1] if out.ndim > 1 else 0]):
        out[:, column] = from_si(out[:, column], kinds.get(name, ''), dt)
    return out


# ---- key-value statuses (/diagnostics, transmitter/link) ------------------------------------

def _status_value(value: Any) -> str:
    """Floats as ``repr`` (exact), the rest as ``str``."""
    return repr(value) if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class Status:
    """One ``diagnostic_msgs/DiagnosticStatus``.

    Attributes
    ----------
    name : str
        ``<node>: <check>`` on ``/diagnostics``.
    level : str
        One of :data:`LEVELS`.
    message : str
        Says why (for a level above OK, never ``ok``).
    hardware_id : str
        The robot.
    values : dict of str to str
    """

    name: str
    level: str
    message: str
    hardware_id: str = ''
    values: Mapping[str, Any] = field(default_factory=dict)


def pack_statuses(ns: int, statuses: Sequence[Status], frame_id: str = ''):
    """A ``diagnostic_msgs/DiagnosticArray`` of ``statuses`` stamped ``ns``."""
    status_class = message_class('diagnostic_msgs/msg/DiagnosticStatus')
    key_value = message_class('diagnostic_msgs/msg/KeyValue')
    packed = []
    for status in statuses:
        if status.level not in LEVELS:
            raise ValueError(f'status {status.name}: level {status.level!r} not in {LEVELS}')
        item = status_class(level=bytes([LEVELS.index(status.level)]), name=status.name,
                            message=status.message, hardware_id=status.hardware_id)
        item.values = [key_value(key=str(key), value=_status_value(value))
                       for key, value in status.values.items()]
        packed.append(item)
    return message_class('diagnostic_msgs/msg/DiagnosticArray')(header=header(ns, frame_id),
                                                                 status=packed)


def level_name(level: Any) -> str:
    """The name in :data:`LEVELS` of a status level (``bytes`` of rclpy, or an int)."""
    number = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    return LEVELS[number] if 0 <= number < len(LEVELS) else f'level {number}'


def unpack_statuses(msg: Any) -> list[Status]:
    """The statuses of a DiagnosticArray."""
    return [Status(str(status.name), level_name(status.level), str(status.message),
                   str(status.hardware_id), {str(kv.key): str(kv.value) for kv in status.values})
            for status in msg.status]


def unpack_diagnostics(msg: Any) -> list[tuple[str, dict[str, str]]]:
    """[(status name, {key: value}), ...] of a DiagnosticArray."""
    return [(status.name, dict(status.values)) for status in unpack_statuses(msg)]


def pack_link(ns: int, name: str, values: Mapping[str, Any], hardware_id: str = '',
              frame_id: str = ''):
    """``transmitter/link``: the link-budget parameters and motion profile as key–values."""
    return pack_statuses(ns, [Status(name, 'ok', 'link parameters', hardware_id, values)],
                         frame_id)


def unpack_link(msg: Any) -> dict[str, str]:
    """The key–values of a ``transmitter/link`` message (all statuses merged)."""
    values: dict[str, str] = {}
    for _, status_values in unpack_diagnostics(msg):
        values.update(status_values)
    return values


# ---- per-step figures ----------------------------------------------------------------------

def controller_status_code(status: str) -> int:
    """The ``status`` field of ``controller/step``: index in ``CONTROLLER_STATUSES``."""
    kind = status.split(':', 1)[0]
    return CONTROLLER_STATUSES.index(kind) if kind in CONTROLLER_STATUSES \
        else len(CONTROLLER_STATUSES)


def reject_reason_code(reason: str | None) -> int:
    """The ``reject_reason`` field of ``estimator/step``: 0 accepted, else 1 + the index of
    the reason in :data:`uwoc_ros.core.safety.REJECT_REASONS`."""
    return 0 if reason is None else 1 + REJECT_REASONS.index(reason)


def pack_step(topic: Topic, ns: int, values: Mapping[str, float], dt: float,
              frame_id: str = ''):
    """A named-scalar message of ``topic`` (its fields in order, NaN where not given) from
    values in the paper's units (converted to SI by each field's kind).

    Raises
    ------
    ValueError
        For a name that is not a field of the topic (names it).
    """
    unknown = sorted(set(values) - set(topic.fields))
    if unknown:
        raise ValueError(f'topic {topic.name}: no field(s) {", ".join(unknown)} (fields: '
                         f'{", ".join(topic.fields)})')
    return joint_state(ns, topic.fields, [
        to_si(float(values.get(name, math.nan)), kind, dt)
        for name, kind in zip(topic.fields, topic.kinds)], frame_id)


def unpack_step(msg: Any, topic: Topic | None = None, dt: float | None = None
                ) -> dict[str, float]:
    """``{field: value}`` of a named-scalar message: SI as on the wire, or with ``topic``
    and ``dt`` in the paper's per-step units."""
    values = named_values(msg)
    if topic is None or dt is None:
        return values
    kinds = dict(zip(topic.fields, topic.kinds))
    return {name: from_si(value, kinds.get(name, ''), dt) for name, value in values.items()}
