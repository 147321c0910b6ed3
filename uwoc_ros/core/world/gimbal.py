"""A two-axis gimbal [pan, tilt] per robot, batched over runs.

Integrated on Q sub-steps of dt = Δ/Q per sample. Two command modes
(:data:`uwoc_ros.core.world.robot_io.COMMAND_MODES`):

* ``acceleration``: the commanded angular acceleration per axis (rad/s², the paper's u) is
  held over the sample and clipped to the acceleration limit;
* ``position``: a target angle per axis (clipped to the joint limits) reached by the gimbal's
  own servo: far from the target a time-optimal law on a discrete braking curve at 0.9 a_max
  (:func:`.kernels.servo_rate`: the acceleration that reaches that curve's rate in one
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
        """Integrate one sample (the loop is :func:`.kernels.advance_sample`).

        Returns
        -------
        angles : ndarray, shape (R, Q, 2)
            Angles at the ends of the Q sub-steps (the last is t_{k+1}).
        mean_accel : ndarray, shape (R, 2)
            Applied acceleration averaged over the sample.
        cut : ndarray, shape (R,)
            Sub-steps in which a limit cut the command (any axis).
        """
        from uwoc_ros.core.world.kernels import advance_sample

        first = self._step * self.substeps
        commands = np.stack([self._command_at(first + q) for q in range(self.substeps)])
        angle, rate = self.angle.copy(), self.rate.copy()
        angles = np.empty((self.runs, self.substeps, 2))
        accel_sum = np.zeros((self.runs, 2))
        cut = np.zeros(self.runs)
        advance_sample(angle, rate, commands, self.accel_max, self.rate_max, self.lower,
                       self.upper, self.dt, self.mode == 'position', BRAKING_MARGIN, angles,
                       accel_sum, cut)
        self.angle, self.rate = angle, rate
        self._step += 1
        return angles, accel_sum / self.substeps, cut

    def encoder(self, normals: np.ndarray) -> np.ndarray:
        """Encoder reading of the current angles: noise, then quantisation to the resolution."""
        reading = self.angle + self.config.encoder_noise_std_rad * normals
        resolution = self.config.encoder_resolution_rad
        if resolution > 0.0:
            reading = np.rint(reading / resolution) * resolution
        return reading
