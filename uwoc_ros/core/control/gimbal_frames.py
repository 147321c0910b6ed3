"""Pointing directions of a pan-tilt gimbal and offsets applied in its roll-free centre frame.

Conventions (``robot_io``): gimbal angles ``[pan, tilt]`` in radians, pan about the body z axis
(positive towards +y), tilt the elevation above the body x-y plane (positive towards +z). The
boresight of angles (p, t) is

    b(p, t) = [cos t cos p, cos t sin p, sin t]                                         (F1)

and the gimbal's own frame at (p, t) is the roll-free frame F(p, t) = Rz(p) Ry(-t), whose
columns are b, [-sin p, cos p, 0] and [-sin t cos p, -sin t sin p, cos t]. An *offset*
(azimuth a, elevation e) expressed in a centre frame F(c) points along

    F(c) b(a, e)                                                                        (F2)

which is how the anchor (Solanki et al., TMECH) applies its scan around the scan centre and its
control step to the centre (``generate_motor_commands`` in their ``NodeEKF.m``: the centre frame
is kept free of roll, the offset is a rotation Ry(azimuth) Rz(elevation) in their y-up axes,
the same as (F2) here). Every function takes arrays with a leading run dimension R.
"""

from __future__ import annotations

import numpy as np

# One definition of the gimbal geometry: the world's (same conventions, F1).
from uwoc_ros.core.world.geometry import angle_between, boresight_body, cross_norm  # noqa: F401
from uwoc_ros.core.world.geometry import azimuth_elevation as gimbal_angles  # noqa: F401


class _TrigMemo:
    """cos and sin of the last few (R, 2) angle arrays, keyed by their bits: an agent's centre
    is offset at the end of one step, then inverted and rotated in the next, and its scan
    offset is commanded at the end of one step and measured at in the next (the same cosines
    two or three times). The same bits give the same values (the functions are deterministic),
    so a hit returns exactly what computing them again would; the arrays are read-only."""

    size = 8

    def __init__(self) -> None:
        self._entries: list[tuple[np.ndarray, tuple | None, tuple[np.ndarray, ...]]] = []

    def __call__(self, angles_rad: np.ndarray) -> tuple[np.ndarray, ...]:
        centre = np.asarray(angles_rad)
        if centre.dtype != np.float64:                   # not kept: computed as it comes
            return (np.cos(centre[:, 0]), np.sin(centre[:, 0]), np.cos(centre[:, 1]),
                    np.sin(centre[:, 1]))
        bits = np.ascontiguousarray(centre).view(np.int64)
        ends = (bits.shape, int(bits.flat[0]), int(bits.flat[-1])) if bits.size else None
        for key, key_ends, trig in self._entries:     # the ends first: a cheap filter
            if key_ends == ends and np.array_equal(key, bits):
                return trig
        trig = (np.cos(centre[:, 0]), np.sin(centre[:, 0]), np.cos(centre[:, 1]),
                np.sin(centre[:, 1]))
        for array in trig:
            array.flags.writeable = False
        self._entries.insert(0, (bits.copy(), ends, trig))
        del self._entries[self.size:]
        return trig


#: ``angle_trig(angles_rad)``: (cos, sin of column 0, cos, sin of column 1) of (R, 2) angles.
angle_trig = _TrigMemo()


def boresight(pan_tilt_rad) -> np.ndarray:
    """:func:`~uwoc_ros.core.world.geometry.boresight_body` (F1), its cosines from
    :data:`angle_trig` for (R, 2) float arrays (the same operations: the same numbers)."""
    angles = np.asarray(pan_tilt_rad)
    if angles.ndim != 2 or angles.shape[1] != 2 or angles.dtype != np.float64:
        return boresight_body(pan_tilt_rad)
    cos_pan, sin_pan, cos_tilt, sin_tilt = angle_trig(angles)
    return np.stack((cos_tilt * cos_pan, cos_tilt * sin_pan, sin_tilt), axis=-1)


def offset_direction(centre_rad: np.ndarray, offset_rad: np.ndarray) -> np.ndarray:
    """Direction F(c) b(a, e) of an offset (a, e) applied in the centre frame F(c) (F2).

    Parameters
    ----------
    centre_rad : ndarray, shape (R, 2)
        Centre gimbal angles ``[pan, tilt]`` (rad).
    offset_rad : ndarray, shape (R, 2)
        Offset ``[azimuth, elevation]`` (rad) in the centre frame.

    Returns
    -------
    ndarray, shape (R, 3)
        Unit vectors in the body frame.
    """
    cp, sp, ct, st = angle_trig(centre_rad)
    cos_az, sin_az, ce, up = angle_trig(offset_rad)
    forward = ce * cos_az
    left = ce * sin_az
    along = forward * ct - up * st          # component in the plane of pan, before panning
    return np.stack((along * cp - left * sp, along * sp + left * cp, forward * st + up * ct),
                    axis=-1)


def offset_angles(centre_rad: np.ndarray, offset_rad: np.ndarray) -> np.ndarray:
    """Gimbal angles of the offset (a, e) applied in the centre frame F(c).

    Parameters
    ----------
    centre_rad, offset_rad : ndarray, shape (R, 2)
        As in :func:`offset_direction`.

    Returns
    -------
    ndarray, shape (R, 2)
        ``[pan, tilt]`` (rad); pan is unwrapped to within pi of the centre's pan.
    """
    angles = gimbal_angles(offset_direction(centre_rad, offset_rad))
    angles[:, 0] = centre_rad[:, 0] + wrap_angle(angles[:, 0] - centre_rad[:, 0])
    return angles


def centre_from_pointing(pointing_rad: np.ndarray, offset_rad: np.ndarray) -> np.ndarray:
    """The centre c with F(c) b(offset) = b(pointing): the inverse of :func:`offset_angles`.

    With v = b(offset), the tilt t of the centre solves sin t v_x + cos t v_z = sin(tilt) (the
    z row of Rz(p) Ry(-t) v), taken on the branch nearest tilt - elevation; the pan then
    follows from the direction of Ry(-t) v in the x-y plane.

    Parameters
    ----------
    pointing_rad : ndarray, shape (R, 2)
        Gimbal angles ``[pan, tilt]`` (rad) actually pointed.
    offset_rad : ndarray, shape (R, 2)
        Offset ``[azimuth, elevation]`` (rad) believed to be included in the pointing.

    Returns
    -------
    ndarray, shape (R, 2)
        Centre ``[pan, tilt]`` (rad).
    """
    v = boresight(offset_rad)
    amplitude = np.hypot(v[:, 0], v[:, 2])
    phase = np.arctan2(v[:, 2], v[:, 0])
    ratio = np.clip(np.sin(pointing_rad[:, 1]) / amplitude, -1.0, 1.0)
    tilt = np.arcsin(ratio) - phase
    ct = np.cos(tilt)
    st = np.sin(tilt)
    along = v[:, 0] * ct - v[:, 2] * st
    pan = pointing_rad[:, 0] - np.arctan2(v[:, 1], along)
    return np.stack((pan, tilt), axis=-1)


def wrap_angle(angle_rad: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (angle_rad + np.pi) % (2.0 * np.pi) - np.pi


def rotate_centre(centre_rad: np.ndarray, step_rad: np.ndarray) -> np.ndarray:
    """The centre rotated by ``step`` in its own roll-free frame (F2), pan unwrapped."""
    centre = gimbal_angles(offset_direction(centre_rad, step_rad))
    centre[:, 0] = centre_rad[:, 0] + wrap_angle(centre[:, 0] - centre_rad[:, 0])
    return centre


def centre_frame_angles(centre_rad: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Offset (azimuth, elevation) of ``direction`` in the centre frame F(c): F2 inverted.

    Parameters
    ----------
    centre_rad : ndarray, shape (R, 2)
        Centre gimbal angles ``[pan, tilt]`` (rad).
    direction : ndarray, shape (R, 3)
        Vectors in the body frame (need not be unit).

    Returns
    -------
    ndarray, shape (R, 2)
        (a, e) with F(c) b(a, e) parallel to ``direction`` (rad).
    """
    cp, sp, ct, st = angle_trig(centre_rad)
    x = direction[:, 0]
    y = direction[:, 1]
    z = direction[:, 2]
    forward = ct * (cp * x + sp * y) + st * z
    left = -sp * x + cp * y
    up = -st * (cp * x + sp * y) + ct * z
    return np.stack((np.arctan2(left, forward), np.arctan2(up, np.hypot(forward, left))),
                    axis=-1)
