"""Robot poses over time: position (m, world frame) and attitude [roll, pitch, yaw] (rad).

Base motions (``kind``):

* ``static``: at ``position_m``;
* ``constant_velocity``: ``position_m + velocity_m_per_s · t``;
* ``circle``: around ``circle_centre_m`` in the horizontal plane through the start position,
  at ``rate_rad_per_s`` (counter-clockwise seen from above for a positive rate);
* ``los_turn``: a circle around the *other* robot's start position at ``rate_rad_per_s``:
  the distance stays constant and the LOS turns at exactly that rate (in both robots' body
  frames, since the attitude does not turn with it);
* ``los_sinusoid``: the same circle, the angle swinging as a sinusoid of period
  ``period_s`` whose peak angular rate is ``rate_rad_per_s`` (the LOS rate oscillates between
  ± that rate; d constant);
* ``waypoints``: linear interpolation of (time, x, y, z[, roll, pitch, yaw]) rows, held
  before the first and after the last.

The attitude is ``attitude_rpy_rad`` plus ``yaw_rate_rad_per_s · t``. Wave-induced sway adds,
per axis, a sinusoid (amplitude, period, a random phase per run) and an Ornstein–Uhlenbeck
process (stationary std, time constant) to the position and to the attitude.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

MOTION_KINDS = ('static', 'constant_velocity', 'circle', 'los_turn', 'los_sinusoid', 'waypoints')
_ORBITS = ('circle', 'los_turn', 'los_sinusoid')


@dataclass(frozen=True)
class SwayConfig:
    """Wave-induced sway: sinusoid + Ornstein–Uhlenbeck per axis (position and attitude)."""

    amplitude_m: tuple[float, float, float]
    period_s: tuple[float, float, float]
    ou_std_m: tuple[float, float, float]
    ou_time_constant_s: float
    amplitude_rad: tuple[float, float, float]
    ou_std_rad: tuple[float, float, float]

    @property
    def has_ou(self) -> bool:
        """Any Ornstein–Uhlenbeck component (needs random draws per step)."""
        return any(self.ou_std_m) or any(self.ou_std_rad)


@dataclass(frozen=True)
class MotionConfig:
    """One robot's motion (see the module docstring)."""

    kind: str
    position_m: tuple[float, float, float]
    velocity_m_per_s: tuple[float, float, float]
    circle_centre_m: tuple[float, float, float]
    rate_rad_per_s: float
    period_s: float
    attitude_rpy_rad: tuple[float, float, float]
    yaw_rate_rad_per_s: float
    waypoints_csv: str
    sway: SwayConfig


class Trajectory:
    """Poses of one robot over R runs, evaluated at increasing times.

    Parameters
    ----------
    motion : MotionConfig
    other_start_m : array_like, shape (3,)
        The other robot's start position (the centre of ``los_turn``).
    phases_rad : ndarray, shape (R, 6)
        Random sinusoid phases per run (position xyz, attitude rpy).
    ou_initial : ndarray, shape (R, 6)
        Standard normals for the stationary start of the OU processes.
    waypoints : ndarray, shape (W, 4) or (W, 7), optional
        (t, x, y, z[, roll, pitch, yaw]) rows for ``waypoints``; read by the caller.
    """

    def __init__(self, motion: MotionConfig, other_start_m, phases_rad: np.ndarray,
                 ou_initial: np.ndarray, waypoints: np.ndarray | None = None,
                 start_m: np.ndarray | None = None) -> None:
        self.motion = motion
        self.runs = phases_rad.shape[0]
        # a static position per run (R, 3) instead of ``position_m`` (a sweep's points batched)
        self._starts = None if start_m is None else np.asarray(start_m, dtype=float)
        if self._starts is not None and (motion.kind != 'static'
                                         or self._starts.shape != (self.runs, 3)):
            raise ValueError(f'a start position per run needs static motion and shape '
                             f'({self.runs}, 3), got {motion.kind!r}, {self._starts.shape}')
        start = np.asarray(motion.position_m, dtype=float)
        if motion.kind in _ORBITS:
            centre = np.asarray(motion.circle_centre_m if motion.kind == 'circle'
                                else other_start_m, dtype=float)
            offset = start - centre
            self._centre = np.array([centre[0], centre[1], start[2]])
            self._radius = math.hypot(offset[0], offset[1])
            self._phase = math.atan2(offset[1], offset[0])
            if self._radius == 0.0:
                raise ValueError(f'motion {motion.kind}: the start position is the centre')
        if motion.kind == 'waypoints':
            if waypoints is None or waypoints.ndim != 2 or waypoints.shape[1] not in (4, 7) \
                    or len(waypoints) < 1:
                raise ValueError('motion waypoints: need rows of t, x, y, z[, roll, pitch, yaw]')
            if np.any(np.diff(waypoints[:, 0]) <= 0.0):
                raise ValueError('motion waypoints: times must increase strictly')
        self._waypoints = waypoints
        sway = motion.sway
        self._amplitude = np.array([*sway.amplitude_m, *sway.amplitude_rad])
        self._omega = np.array([2.0 * math.pi / p if p > 0 else 0.0
                                for p in (*sway.period_s, *sway.period_s)])
        self._phases = phases_rad
        self._ou_std = np.array([*sway.ou_std_m, *sway.ou_std_rad])
        self._ou = ou_initial * self._ou_std
        self._ou_time = 0.0
        self.ou_draws_per_node = 6 if sway.has_ou else 0
        self._has_sinusoid = bool(np.any((self._amplitude != 0.0) & (self._omega != 0.0)))
        #: The attitude never changes (no yaw rate, attitude sway or waypoint attitude).
        self.constant_attitude = (motion.yaw_rate_rad_per_s == 0.0
                                  and not any(sway.amplitude_rad) and not any(sway.ou_std_rad)
                                  and not (motion.kind == 'waypoints'
                                           and waypoints.shape[1] == 7))

    def base(self, times_s) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic position (T, 3) and attitude (T, 3) at ``times_s``, shape (T,)."""
        t = np.asarray(times_s, dtype=float)
        m = self.motion
        start = np.asarray(m.position_m, dtype=float)
        rpy = np.asarray(m.attitude_rpy_rad, dtype=float) + np.outer(t, [0, 0, 1.0]) \
            * m.yaw_rate_rad_per_s
        if m.kind == 'static':
            position = np.broadcast_to(start, (t.size, 3)).copy()
        elif m.kind == 'constant_velocity':
            position = start + np.outer(t, m.velocity_m_per_s)
        elif m.kind in _ORBITS:
            if m.kind == 'los_sinusoid':
                omega = 2.0 * math.pi / m.period_s
                angle = self._phase + m.rate_rad_per_s / omega * np.sin(omega * t)
            else:
                angle = self._phase + m.rate_rad_per_s * t
            position = np.empty((t.size, 3))
            position[:, 0] = self._centre[0] + self._radius * np.cos(angle)
            position[:, 1] = self._centre[1] + self._radius * np.sin(angle)
            position[:, 2] = self._centre[2]
        elif m.kind == 'waypoints':
            table = self._waypoints
            position = np.stack([np.interp(t, table[:, 0], table[:, 1 + axis])
                                 for axis in range(3)], axis=-1)
            if table.shape[1] == 7:
                rpy = rpy + np.stack([np.interp(t, table[:, 0], table[:, 4 + axis])
                                      for axis in range(3)], axis=-1)
        else:
            raise ValueError(f'unknown motion kind {m.kind!r}; known: {", ".join(MOTION_KINDS)}')
        return position, rpy

    def poses(self, times_s, normals: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """Positions and attitudes of every run at increasing ``times_s`` (T,).

        ``normals`` (R, T·6) are the OU innovations (``None`` without OU). Returns arrays of
        shape (R, T, 3) (read-only broadcast views when nothing differs between runs).
        """
        t = np.asarray(times_s, dtype=float)
        position, rpy = self.base(t)
        if self._starts is None:
            pose = np.concatenate((position, rpy), axis=-1)[None, :, :]
        else:
            shape = (self.runs, t.size, 3)
            starts, rpy = np.broadcast_to(self._starts[:, None, :], shape), np.broadcast_to(
                rpy, shape)
            if not self._has_sinusoid and not self.ou_draws_per_node:
                return starts, rpy      # read-only views, constant over the times
            pose = np.concatenate((starts, rpy), axis=-1)
        if not self._has_sinusoid and not self.ou_draws_per_node:
            bits = pose.view(np.int64)
            if t.size > 1 and (bits == bits[:, :1]).all():   # static: one node, broadcast
                pose = pose[:, :1]
            pose = np.broadcast_to(pose, (self.runs, t.size, 6))
            return pose[..., :3], pose[..., 3:]
        if self._has_sinusoid:
            pose = pose + self._amplitude * np.sin(self._omega * t[:, None]
                                                   + self._phases[:, None, :])
        if self.ou_draws_per_node:
            if normals is None:
                raise ValueError('OU sway needs normals')
            xi = normals.reshape(self.runs, t.size, 6)
            tau = self.motion.sway.ou_time_constant_s
            ou = np.empty((self.runs, t.size, 6))
            previous_time, state = self._ou_time, self._ou
            for node in range(t.size):
                rho = math.exp(-(t[node] - previous_time) / tau)
                state = rho * state + self._ou_std * math.sqrt(1.0 - rho * rho) * xi[:, node]
                ou[:, node] = state
                previous_time = t[node]
            self._ou, self._ou_time = state, previous_time
            pose = pose + ou
        return pose[..., :3], pose[..., 3:]
