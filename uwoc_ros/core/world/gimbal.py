"""A two-axis gimbal [pan, tilt] per robot, batched over runs.

Integrated on Q sub-steps of dt = Δ/Q per sample. Two command modes
(:data:`uwoc_ros.core.world.robot_io.COMMAND_MODES`):

* ``acceleration``: the commanded angular acceleration per axis (rad/s², the paper's u) is
  held over the sample and clipped to the acceleration limit;
* ``position``: a target angle per axis (clipped to the joint limits) reached by the gimbal's
  own servo: far from the target a time-optimal law on a discrete braking curve at 0.9 a_max
  (:meth:`Gimbal._servo_rate`: the acceleration that reaches that curve's rate in one
  sub-step, clipped to a_max); once both accelerations of the two-step deadbeat law
  (e/dt² − 1.5 ω/dt, then −e/dt² + 0.5 ω/dt) are within a_max, that law, which comes to rest
  exactly on the target two sub-steps later.

Each sub-step the rate is clipped to ±ω_max and the angle to the joint limits (the rate is
zeroed at a limit). A command issued at t_k acts from t_k + latency (the latency rounded to
the sub-step); before the first command acts, the gimbal holds (zero acceleration, or its
start angles as target). What the gimbal actually did is recorded: the mean applied
acceleration per sample and the number of sub-steps in which the acceleration limit, the rate
limit or a joint limit cut the command.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

from uwoc_ros.core.world.robot_io import COMMAND_MODES

INITIAL_ERROR_DIRECTIONS = ('random', 'pan', 'tilt')
BRAKING_MARGIN = 0.9  # the servo brakes at 90 % of a_max, so that it does not overshoot


@dataclass(frozen=True)
class GimbalConfig:
    """Limits, latency and encoder of one gimbal; angles in rad."""

    rate_limit_rad_per_s: tuple[float, float]
    accel_limit_rad_per_s2: tuple[float, float]
    joint_lower_rad: tuple[float, float]
    joint_upper_rad: tuple[float, float]
    command_latency_s: float
    encoder_noise_std_rad: float
    encoder_resolution_rad: float
    initial_error_rad: float
    initial_error_direction: str


class Gimbal:
    """State and integration of R gimbals.

    Parameters
    ----------
    config : GimbalConfig
    runs : int
    sample_period_s : float
    substeps : int
        Q, integration sub-steps per sample.
    mode : str
        ``acceleration`` or ``position``.
    """

    def __init__(self, config: GimbalConfig, runs: int, sample_period_s: float, substeps: int,
                 mode: str) -> None:
        if mode not in COMMAND_MODES:
            raise ValueError(f'gimbal command mode {mode!r} is not one of '
                             f'{", ".join(COMMAND_MODES)}')
        self.config = config
        self.mode = mode
        self.runs = runs
        self.substeps = substeps
        self.dt = sample_period_s / substeps
        self.latency_substeps = int(round(config.command_latency_s / self.dt))
        # the per-axis limits materialised to the state's shape (R, 2): an operation that
        # broadcasts a (2,) array along the rows runs an inner loop of 2 elements, ≈ 10×
        # slower than the same operation on two (R, 2) arrays (the same numbers)
        self.rate_max, self.accel_max, self.lower, self.upper = (
            np.ascontiguousarray(np.broadcast_to(np.asarray(limit, dtype=float), (runs, 2)))
            for limit in (config.rate_limit_rad_per_s, config.accel_limit_rad_per_s2,
                          config.joint_lower_rad, config.joint_upper_rad))
        self.angle = np.zeros((runs, 2))
        self.rate = np.zeros((runs, 2))
        self._commands: deque[np.ndarray] = deque()
        self._step = 0
        self._hold = np.zeros((runs, 2))

    def reset(self, angle_rad: np.ndarray) -> None:
        """Start at ``angle_rad`` (R, 2), at rest, with no command issued."""
        self.angle = np.clip(np.asarray(angle_rad, dtype=float), self.lower, self.upper)
        self.rate = np.zeros((self.runs, 2))
        self._hold = self.angle.copy() if self.mode == 'position' else np.zeros((self.runs, 2))
        self._commands = deque()
        self._step = 0

    def command(self, command: np.ndarray) -> None:
        """Issue the command of the coming sample (at t_k)."""
        command = np.asarray(command, dtype=float)
        if command.shape != (self.runs, 2):
            raise ValueError(f'gimbal command must have shape ({self.runs}, 2), got '
                             f'{command.shape}')
        if self.mode == 'position':
            command = np.clip(command, self.lower, self.upper)
        self._commands.append(command.copy())
        keep = self.latency_substeps // self.substeps + 2
        while len(self._commands) > keep:
            self._commands.popleft()

    def _command_at(self, substep: int) -> np.ndarray:
        """The command in force at global sub-step index ``substep``."""
        issued = math.floor((substep - self.latency_substeps) / self.substeps)
        if issued < 0:
            return self._hold
        newest = self._step  # commands issued so far: 0 … newest
        back = newest - issued
        if back >= len(self._commands):
            return self._hold
        return self._commands[-1 - back]

    def advance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate one sample.

        Returns
        -------
        angles : ndarray, shape (R, Q, 2)
            Angles at the ends of the Q sub-steps (the last is t_{k+1}).
        mean_accel : ndarray, shape (R, 2)
            Applied acceleration averaged over the sample.
        cut : ndarray, shape (R,)
            Sub-steps in which a limit cut the command (any axis).
        """
        angles = np.empty((self.runs, self.substeps, 2))
        accel_sum = np.zeros((self.runs, 2))
        cut = np.zeros(self.runs)
        dt = self.dt
        accel_max, rate_max = self.accel_max, self.rate_max
        low_accel, low_rate = -accel_max, -rate_max
        position = self.mode == 'position'
        scratch = np.empty((self.runs, 2))
        # Exact shortcuts: a clip whose input is within its bounds returns its input, so it is
        # skipped when no element is out; a cut is counted only where some limit acted. The
        # sums and products are the reference's, operands swapped at most (IEEE + and ×
        # commute), in buffers.
        for q in range(self.substeps):
            command = self._command_at(self._step * self.substeps + q)
            if position:
                wanted, within = self._position_accel(command, scratch)
            else:
                wanted, within = command, False
            accel = wanted if within else np.minimum(np.maximum(wanted, low_accel), accel_max)
            unlimited_rate = accel * dt
            unlimited_rate += self.rate
            over_rate = np.abs(unlimited_rate, out=scratch) > rate_max
            rate_cut = over_rate.any()
            rate = np.minimum(np.maximum(unlimited_rate, low_rate), rate_max) if rate_cut \
                else unlimited_rate
            angle = self.rate + rate
            angle *= 0.5
            angle *= dt
            angle += self.angle
            limited = angle < self.lower
            limited |= angle > self.upper
            joint_cut = limited.any()
            if joint_cut:
                np.minimum(np.maximum(angle, self.lower, out=angle), self.upper, out=angle)
                rate[limited] = 0.0
            applied = rate - self.rate
            applied /= dt
            if position:
                if not (within and not rate_cut and not joint_cut):
                    tolerance = np.abs(wanted)
                    tolerance += 1.0
                    tolerance *= 1e-9
                    off = np.abs(accel - wanted) > tolerance
                    off |= limited
                    off |= over_rate
                    cut += off[:, 0] | off[:, 1]
            else:
                tolerance = np.abs(wanted)
                tolerance += 1.0
                tolerance *= 1e-9
                off = np.abs(applied - wanted) > tolerance
                cut += off[:, 0] | off[:, 1]
            accel_sum += applied
            self.angle, self.rate = angle, rate
            angles[:, q] = angle
        self._step += 1
        return angles, accel_sum / self.substeps, cut

    def _position_accel(self, command: np.ndarray, scratch: np.ndarray | None = None
                        ) -> tuple[np.ndarray, bool]:
        """The acceleration wanted towards ``command`` this sub-step (position mode), and
        whether the deadbeat law holds in every run (then the wanted acceleration is within
        a_max everywhere). ``scratch``: a float buffer of the state's shape.

        Near the target, the two-step deadbeat law of the sampled double integrator (rest
        exactly on the target after two sub-steps); elsewhere the braking curve (feasible
        when both of its accelerations, a1 = e/dt² − 1.5 ω/dt and then a2 = −e/dt² + 0.5 ω/dt,
        are within a_max). The braking curve is evaluated only where it is used.
        """
        dt = self.dt
        error = command - self.angle
        scaled = error / (dt * dt)
        damping = np.multiply(self.rate, 1.5, out=scratch)
        damping /= dt
        deadbeat = scaled - damping
        np.multiply(self.rate, 0.5, out=damping)
        damping /= dt
        second = np.subtract(scaled, damping, out=damping)
        size = np.abs(deadbeat, out=scaled)
        np.abs(second, out=second)
        feasible = size <= self.accel_max
        feasible &= second <= self.accel_max
        if feasible.all():
            return deadbeat, True
        far = ~feasible
        shape = error.shape
        rate = self.rate[far]
        servo = _servo_rate(error[far], rate, np.broadcast_to(self.accel_max, shape)[far],
                            np.broadcast_to(self.rate_max, shape)[far], dt)
        deadbeat[far] = (servo - rate) / dt
        return deadbeat, False

    def _servo_rate(self, error: np.ndarray) -> np.ndarray:
        """Servo rate of every element (:func:`_servo_rate` with this gimbal's state)."""
        return _servo_rate(error, self.rate, self.accel_max, self.rate_max, self.dt)

    def encoder(self, normals: np.ndarray) -> np.ndarray:
        """Encoder reading of the current angles: noise, then quantisation to the resolution."""
        reading = self.angle + self.config.encoder_noise_std_rad * normals
        resolution = self.config.encoder_resolution_rad
        if resolution > 0.0:
            reading = np.rint(reading / resolution) * resolution
        return reading


def _servo_rate(error: np.ndarray, rate_now: np.ndarray, accel_max, rate_max, dt: float
                ) -> np.ndarray:
    """Servo: the rate to end this sub-step with, so that the gimbal can still stop on the
    target braking at 0.9 a_max (discrete braking curve), within the rate limit.

    In the frame where the error E = |e| is positive, with rate W now and W' at the end
    of the sub-step, the error left is E' = E − (W + W') dt / 2; W' solves
    W'² = 2 a' E' (braking from W' stops exactly on the target), at most 2E/dt − W
    (E' ≥ 0: no overshoot). Elementwise; the limits broadcast against ``error``.
    """
    sign = np.where(error >= 0.0, 1.0, -1.0)
    distance = sign * error
    rate = sign * rate_now
    brake = BRAKING_MARGIN * accel_max
    rest = distance - 0.5 * rate * dt
    braking = 0.5 * (-brake * dt + np.sqrt((brake * dt) ** 2
                                           + 8.0 * brake * np.maximum(rest, 0.0)))
    exact = 2.0 * distance / dt - rate
    target = np.where(rest >= 0.0, np.minimum(braking, exact), exact)
    return sign * np.minimum(target, rate_max)
