"""Pack and unpack the field graph's messages (:mod:`uwoc_ros.contract.field_topics`).

The one place where the field world's arrays (:mod:`uwoc_ros.core.world.robot_io`, one run)
become messages and back. Every number travels as a float64, so that a lockstep graph
reproduces the in-process loop exactly. No rclpy: the message classes are imported lazily
(:func:`uwoc_ros.contract.messages.message_class`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from uwoc_ros.contract.field_topics import (
    GIMBAL_JOINTS,
    GIMBAL_LIMIT_NAMES,
    LINK_FIGURES,
    ORACLE_ESTIMATE_NAMES,
    TRUTH_NAMES,
)
from uwoc_ros.contract.messages import header, header_stamp_ns, joint_state, message_class

#: The directions of the link, as the world names them (A→B, B→A).
LINK_DIRECTIONS = ('a_to_b', 'b_to_a')
#: The sensed sample as an estimate (agents whose estimator and law are one object).
SENSED_NAMES = ('vd', 'encoder_pan', 'encoder_tilt', 'gyro_x', 'gyro_y', 'gyro_z', 'rx_valid')


def slot_names(slots: int) -> list[str]:
    """``slot_0`` … of a robot-to-robot message."""
    return [f'slot_{i}' for i in range(slots)]


def named(ns: int, names: Sequence[str], values, frame_id: str = ''):
    """A JointState of named float64 scalars."""
    return joint_state(ns, names, [float(v) for v in values], frame_id)


def values_of(msg: Any, names: Sequence[str] | None = None) -> np.ndarray:
    """The positions of a named-scalar JointState (in the order of ``names`` if given).

    Raises
    ------
    ValueError
        If a name is missing.
    """
    if names is None:
        return np.asarray(msg.position, dtype=float)
    index = {str(name): i for i, name in enumerate(msg.name)}
    missing = [name for name in names if name not in index]
    if missing:
        raise ValueError(f'message lacks the fields {", ".join(missing)}')
    position = msg.position
    return np.array([position[index[name]] for name in names], dtype=float)


def stamp_of(msg: Any) -> int:
    """The header stamp in nanoseconds."""
    return header_stamp_ns(msg)


# ---- the world's outputs -----------------------------------------------------------------

def pack_photodiode(ns: int, vd_v: float, rx_valid: bool, rx_message: Sequence[float],
                    frame_id: str = ''):
    """``photodiode``: Vd, rx_valid and the decoded frame's slots."""
    return named(ns, ['vd', 'rx_valid', *slot_names(len(rx_message))],
                 [vd_v, 1.0 if rx_valid else 0.0, *rx_message], frame_id)


def unpack_photodiode(msg: Any) -> tuple[float, bool, np.ndarray]:
    """(Vd, rx_valid, slots) of a ``photodiode`` message."""
    values = values_of(msg)
    return float(values[0]), bool(values[1] > 0.5), values[2:].copy()


def pack_joint_states(ns: int, encoder_rad: Sequence[float], frame_id: str = ''):
    """``joint_states``: the encoder angles of pan and tilt."""
    return named(ns, GIMBAL_JOINTS, encoder_rad, frame_id)


def pack_gimbal_limits(ns: int, gimbal, frame_id: str = ''):
    """``gimbal_limits`` of a :class:`~uwoc_ros.core.world.gimbal.GimbalConfig`."""
    lower, upper = gimbal.joint_lower_rad, gimbal.joint_upper_rad
    return named(ns, GIMBAL_LIMIT_NAMES, [lower[0], upper[0], lower[1], upper[1],
                                          *gimbal.rate_limit_rad_per_s,
                                          *gimbal.accel_limit_rad_per_s2], frame_id)


def pack_imu(ns: int, gyro_rad_per_s: Sequence[float], frame_id: str = ''):
    """``imu``: the body rate; orientation and acceleration not given (covariance[0] −1)."""
    imu = message_class('sensor_msgs/msg/Imu')(header=header(ns, frame_id))
    x, y, z = (float(v) for v in gyro_rad_per_s)
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = x, y, z
    unknown = [-1.0] + [0.0] * 8
    imu.orientation_covariance = unknown
    imu.linear_acceleration_covariance = unknown
    return imu


def unpack_imu(msg: Any) -> np.ndarray:
    """The body rate (3,) of an ``imu`` message."""
    rate = msg.angular_velocity
    return np.array([rate.x, rate.y, rate.z], dtype=float)


def truth_values(truth, accel_rad_per_s2, limited_substeps) -> list[float]:
    """The ``truth`` scalars of run 0 of a :class:`RobotTruth` and its gimbal's sample."""
    return [truth.pointing_error_rad[0], truth.scan_centre_error_rad[0],
            *truth.los_az_el_rad[0], *truth.los_az_el_rate_rad_per_s[0],
            *truth.gimbal_angle_rad[0], *truth.gimbal_rate_rad_per_s[0],
            truth.distance_m[0], *np.asarray(accel_rad_per_s2)[0],
            float(np.asarray(limited_substeps)[0])]


def pack_truth(ns: int, values: Sequence[float], frame_id: str = ''):
    """``truth`` of :func:`truth_values`."""
    return named(ns, TRUTH_NAMES, values, frame_id)


def unpack_truth(msg: Any) -> dict[str, float]:
    """``{name: value}`` of a ``truth`` message."""
    return dict(zip(TRUTH_NAMES, values_of(msg, TRUTH_NAMES).tolist()))


def link_names() -> list[str]:
    """The scalars of ``link``."""
    return ['bits'] + [f'{d}_{figure}' for d in LINK_DIRECTIONS for figure in LINK_FIGURES]


def pack_link(ns: int, bits: int, links: Sequence[Mapping[str, float]], frame_id: str = ''):
    """``link``: per direction the figures of :data:`LINK_FIGURES` (``links[d][figure]``)."""
    values = [float(bits)] + [float(links[d][figure]) for d in range(len(LINK_DIRECTIONS))
                              for figure in LINK_FIGURES]
    return named(ns, link_names(), values, frame_id)


def unpack_link(msg: Any) -> dict[str, float]:
    """``{name: value}`` of a ``link`` message."""
    names = link_names()
    return dict(zip(names, values_of(msg, names).tolist()))


# ---- the robots' outputs -----------------------------------------------------------------

def pack_estimate(ns: int, vd_v: float, encoder_rad, gyro_rad_per_s, rx_valid: bool,
                  rx_message, truth: Sequence[float] | None = None, frame_id: str = ''):
    """``estimate``: the oracle's truth (:data:`ORACLE_ESTIMATE_NAMES`) if given, then the
    sample as sensed (:data:`SENSED_NAMES` and the frame's slots)."""
    names = [*SENSED_NAMES, *slot_names(len(rx_message))]
    values = [vd_v, *encoder_rad, *gyro_rad_per_s, 1.0 if rx_valid else 0.0, *rx_message]
    if truth is not None:
        names, values = [*ORACLE_ESTIMATE_NAMES, *names], [*truth, *values]
    return named(ns, names, values, frame_id)


def pack_command(ns: int, command, scan_offset_rad, frame_id: str = ''):
    """``command``: per axis the gimbal command, then the scan offset."""
    return named(ns, [*GIMBAL_JOINTS, 'scan_pan', 'scan_tilt'],
                 [*command, *scan_offset_rad], frame_id)


def unpack_command(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(command (2,), scan offset (2,)) of a ``command`` message."""
    values = values_of(msg, [*GIMBAL_JOINTS, 'scan_pan', 'scan_tilt'])
    return values[:2], values[2:]


def pack_message(ns: int, slots: Sequence[float], frame_id: str = ''):
    """``tx_message`` or ``led``: the slots of a robot-to-robot message."""
    return named(ns, slot_names(len(slots)), slots, frame_id)
