"""Reference agents of the field world: ``oracle`` (the ceiling) and ``frozen`` (no control).

* ``oracle`` is fed the **true** LOS direction and rate (:class:`RobotTruth`), which no real
  robot has; pointing as well as its gimbal allows, it measures the availability ceiling of a
  scenario: what its fading and bubbles leave when pointing is perfect up to the gimbal's
  limits. Law per axis (acceleration mode), with e = LOS angle − gimbal angle and ė its rate:
  the two-step deadbeat law of the double integrator under a zero-order-hold acceleration,
  a = e/Δ² + 1.5 ė/Δ (both closed-loop poles at 0), and where that exceeds the acceleration
  limit, a time-optimal approach: reach the rate ω_LOS + sign(e) min(ω_max − sign(e) ω_LOS,
  √(2 · 0.8 a_max |e|)) as fast as a_max allows (the full rate limit whichever way the move
  goes). It sends no messages and does not scan.
  **Cable wrap.** The LOS angles repeat every 2π but the gimbal's joints do not (the pan of
  ``field.yaml`` turns ±360° on its cable wrap): e is taken to the nearest equivalent of the
  LOS (LOS + 2πk) that lies inside the joint limits, so a pan that reaches its limit while
  the LOS keeps turning unwinds the whole turn to the equivalent angle on the other side
  (the link is down while it does, at the gimbal's full rate) instead of resting at the
  limit; where no equivalent is inside (a range under 2π), the target is the nearest limit.
* ``frozen`` commands zero acceleration: the gimbals keep their start angles.
"""

from __future__ import annotations

import math

import numpy as np

from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation, RobotTruth

ORACLE_BRAKING_MARGIN = 0.8  # brake at 80 % of a_max (margin for the sampled law)


class FrozenAgent:
    """Gimbal still: zero acceleration on both axes."""

    command_mode = 'acceleration'
    name = 'frozen'

    def __init__(self, message_slots: int = 1) -> None:
        self.message_slots = message_slots
        self.runs = 0

    def reset(self, runs: int, seed: np.random.SeedSequence | None = None) -> None:
        """Start R runs (no random draws)."""
        self.runs = runs
        self._zeros = np.zeros((runs, 2))
        self._message = np.zeros((runs, self.message_slots))

    def step(self, observation: RobotObservation) -> RobotAction:
        """Zero acceleration, no scan, an empty message."""
        return RobotAction(self._zeros, self._message, self._zeros)


class OracleAgent(FrozenAgent):
    """Points with the true LOS (see the module docstring).

    Parameters
    ----------
    sample_period_s : float
        Δ.
    rate_limit_rad_per_s, accel_limit_rad_per_s2 : array_like, shape (2,)
        The gimbal's limits (the oracle knows its own hardware).
    """

    name = 'oracle'

    def __init__(self, sample_period_s: float, rate_limit_rad_per_s, accel_limit_rad_per_s2,
                 message_slots: int = 1, joint_lower_rad=(-math.inf, -math.inf),
                 joint_upper_rad=(math.inf, math.inf)) -> None:
        super().__init__(message_slots)
        self.period = float(sample_period_s)
        self.rate_max = np.asarray(rate_limit_rad_per_s, dtype=float)
        self.accel_max = np.asarray(accel_limit_rad_per_s2, dtype=float)
        self.joint_lower = np.asarray(joint_lower_rad, dtype=float)
        self.joint_upper = np.asarray(joint_upper_rad, dtype=float)
        self._truth: RobotTruth | None = None

    def see_truth(self, truth: RobotTruth) -> None:
        """The truth of the sample the next step answers."""
        self._truth = truth

    def target_error(self, los_rad: np.ndarray, gimbal_rad: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Per axis, the move e to the nearest equivalent LOS angle inside the joint limits
        (the cable wrap), and whether that target is a limit instead (no equivalent inside).

        Parameters
        ----------
        los_rad, gimbal_rad : ndarray, shape (R, 2)
            The LOS angles (any branch) and the true gimbal angles.

        Returns
        -------
        error : ndarray, shape (R, 2)
        at_limit : ndarray of bool, shape (R, 2)
        """
        nearest = np.pi - np.mod(np.pi - (los_rad - gimbal_rad), 2.0 * math.pi)  # (−π, π]
        turns = np.array([0.0, -1.0, 1.0]) * 2.0 * math.pi   # k = 0 first: ties keep it
        target = gimbal_rad[..., None] + nearest[..., None] + turns
        reachable = np.clip(target, self.joint_lower[:, None], self.joint_upper[:, None])
        miss = np.abs(target - reachable)
        travel = np.abs(reachable - gimbal_rad[..., None])
        # the least pointing miss first (0 inside the limits), then the least travel
        best = np.argmin(np.where(miss > 0.0, 4.0 * math.pi + miss, 0.0) + travel, axis=-1)
        choice = np.take_along_axis(reachable, best[..., None], axis=-1)[..., 0]
        at_limit = np.take_along_axis(miss, best[..., None], axis=-1)[..., 0] > 0.0
        # the nearest equivalent itself where it is the target (no rounding through choice)
        return np.where((best == 0) & ~at_limit, nearest, choice - gimbal_rad), at_limit

    def step(self, observation: RobotObservation) -> RobotAction:
        """Acceleration command that drives the true pointing error to zero."""
        truth = self._truth
        if truth is None:
            raise ValueError('oracle: see_truth() must be called before every step')
        error, at_limit = self.target_error(truth.los_az_el_rad, truth.gimbal_angle_rad)
        los_rate = np.where(at_limit, 0.0, truth.los_az_el_rate_rad_per_s)  # a limit stays
        error_rate = los_rate - truth.gimbal_rate_rad_per_s
        deadbeat = error / self.period ** 2 + 1.5 * error_rate / self.period
        # rate left beyond the LOS's in the direction of the move (more against the LOS)
        headroom = np.maximum(self.rate_max - np.sign(error) * los_rate, 0.0)
        approach = np.sign(error) * np.minimum(
            headroom, np.sqrt(2.0 * ORACLE_BRAKING_MARGIN * self.accel_max * np.abs(error)))
        time_optimal = (los_rate + approach - truth.gimbal_rate_rad_per_s) / self.period
        command = np.where(np.abs(deadbeat) <= self.accel_max, deadbeat, time_optimal)
        command = np.clip(command, -self.accel_max, self.accel_max)
        self._truth = None
        return RobotAction(command, self._message, self._zeros)


REFERENCE_AGENT_NAMES = ('oracle', 'frozen')


def make_reference_agent(name: str, sample_period_s: float, rate_limit_rad_per_s,
                         accel_limit_rad_per_s2, message_slots: int = 1,
                         joint_lower_rad=(-math.inf, -math.inf),
                         joint_upper_rad=(math.inf, math.inf)):
    """An ``oracle`` or ``frozen`` agent for one robot (the joint limits: the oracle's cable
    wrap)."""
    if name == 'oracle':
        return OracleAgent(sample_period_s, rate_limit_rad_per_s, accel_limit_rad_per_s2,
                           message_slots, joint_lower_rad, joint_upper_rad)
    if name == 'frozen':
        return FrozenAgent(message_slots)
    raise ValueError(f'unknown field agent {name!r}; known: {", ".join(REFERENCE_AGENT_NAMES)}')
