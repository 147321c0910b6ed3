"""The anchor's own simulation world, re-implemented (Solanki, Bopardikar, Tan, TMECH 2021).

Their model's constants (``NodeEKF.m``, ``g_simple.m``, ``h_simple.m``), their frames and the
initial pointing of their sweeps, and their world of two robots whose motors reach the commanded
angles within an iteration. ``benchmarks/anchor_reference.py`` runs the anchor, extremum seeking
and ours in it (docs/anchor.md); our own field world is :mod:`uwoc_ros.core.world.field`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from uwoc_ros.core.control.gimbal_frames import (
    angle_between,
    boresight,
    gimbal_angles,
)
from uwoc_ros.core.world.robot_io import RobotObservation


@dataclass(frozen=True)
class TheirModel:
    """Their simulation's constants (NodeEKF.m, g_simple.m, h_simple.m, the two sweeps)."""

    source_gain_v_m2: float = 3.0              # Ad
    attenuation_per_m: float = 1.0 / 36.0      # c
    receiver_width_rad: float = math.radians(15.0)
    led_width_rad: float = math.radians(11.0)
    noise_std_v: float = 5.15e-4               # sqrt(R_system)
    sample_period_s: float = 0.5               # T
    offset_amplitude_deg: float = 10.0         # InitialConditionAmplitude (8 in the speed sweep)


def their_to_ours(v: np.ndarray) -> np.ndarray:
    """Their y-up axes (x, y, z) to ours, z up: (x, -z, y)."""
    return np.stack((v[..., 0], -v[..., 2], v[..., 1]), axis=-1)


def _their_rotz(angle_deg: np.ndarray, v: np.ndarray) -> np.ndarray:
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    return np.stack((c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]), axis=-1)


def _their_roty(angle_deg: np.ndarray, v: np.ndarray) -> np.ndarray:
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    return np.stack((c * v[:, 0] + s * v[:, 2], v[:, 1], -s * v[:, 0] + c * v[:, 2]), axis=-1)


#: Base positions (their axes, m) at scale 1 (distance 2.3 m), rover then elevator.
_BASE_POSITIONS = np.array([[1.5, -1.37, 0.25], [-0.8, -1.37, 0.25]])


def initial_pointing(scale: np.ndarray, theta_deg: np.ndarray, amplitude_deg: float,
                     draws: str) -> tuple[np.ndarray, np.ndarray]:
    """Positions (2, R, 3) and gimbal angles (2, R, 2), our axes, of their initial condition.

    ``draws='published'``: rover rotz(A cos t) rotz(A sin t) (a pure elevation offset),
    elevator rotz(A cos t') roty(A sin t') (A in direction t'), as their sweeps;
    ``'uniform'``: both robots as their elevator (A in a random direction on both).
    """
    runs = scale.shape[0]
    pos_their = scale[None, :, None] * _BASE_POSITIONS[:, None, :]
    angles = np.zeros((2, runs, 2))
    for i, other in ((0, 1), (1, 0)):
        towards = pos_their[other] - pos_their[i]
        beta = amplitude_deg * np.cos(np.radians(theta_deg[i]))
        alpha = amplitude_deg * np.sin(np.radians(theta_deg[i]))
        if i == 0 and draws == 'published':
            heading = _their_rotz(beta, _their_rotz(alpha, towards))
        else:
            heading = _their_rotz(beta, _their_roty(alpha, towards))
        angles[i] = gimbal_angles(their_to_ours(heading))
    return their_to_ours(pos_their), angles


class TheirWorld:
    """Their two-robot model for R runs (positions, gimbals, photodiodes)."""

    def __init__(self, model: TheirModel, positions_m: np.ndarray, gimbal_rad: np.ndarray,
                 velocity_m_s: np.ndarray, rng: np.random.Generator) -> None:
        self.model = model
        self.positions_m = positions_m.copy()
        self.gimbal_rad = gimbal_rad.copy()
        self.velocity_m_s = velocity_m_s
        self.rng = rng
        self.runs = positions_m.shape[1]
        self._empty = np.zeros((self.runs, 0))
        self._valid = np.ones(self.runs, dtype=bool)
        self._gyro = np.zeros((self.runs, 3))
        self.deliver_messages = True             # False: every message is lost (link test)

    def sense(self, step: int, messages: list[np.ndarray] | None = None
              ) -> tuple[list[RobotObservation], np.ndarray, np.ndarray]:
        """Observations of both robots, their net_angle (2, R) and the LOS (2, R, 3).

        ``messages``: what each robot sent in the last action (its ``tx_message``), delivered
        to the other robot in this sample (their model has no link errors: always valid).
        """
        m = self.model
        if not self.deliver_messages:
            messages = None
        los = self.positions_m[[1, 0]] - self.positions_m
        distance = np.sqrt(np.einsum('irk,irk->ir', los, los))
        los = los / distance[..., None]
        heading = boresight(self.gimbal_rad)
        psi_rx = angle_between(heading, los)
        psi_tx = angle_between(heading[[1, 0]], -los)
        channel = m.source_gain_v_m2 * np.exp(-m.attenuation_per_m * distance) / distance ** 2
        y = (channel * np.exp(-(psi_rx / m.receiver_width_rad) ** 2)
             * np.exp(-(psi_tx / m.led_width_rad) ** 2))
        y = np.maximum(0.0, y + self.rng.normal(0.0, m.noise_std_v, size=y.shape))
        time_s = step * m.sample_period_s
        invalid = np.zeros(self.runs, dtype=bool)
        observations = [RobotObservation(
            step=step, time_s=time_s, vd_v=y[i], encoder_rad=self.gimbal_rad[i].copy(),
            gyro_rad_per_s=self._gyro,
            rx_message=self._empty if messages is None else messages[1 - i],
            rx_valid=invalid if messages is None else self._valid) for i in range(2)]
        self.last_channel_v = channel
        return observations, psi_rx, los

    def actuate(self, commands: np.ndarray) -> None:
        """Their motors reach the commanded angles within the iteration; then the robots move."""
        self.gimbal_rad = commands
        self.positions_m = self.positions_m + self.velocity_m_s * self.model.sample_period_s
