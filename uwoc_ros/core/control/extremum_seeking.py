"""The anchor paper's extremum-seeking baseline (perturb and observe on Vd), batched over runs.

Re-implemented from ``docs/anchor.md`` (section 3; their ``NodeES.m``): a circular dither of
fixed amplitude A around a centre, advanced by a fixed phase step each iteration (120 deg on
one robot, 90 deg on the other, so the two dithers differ in frequency); the voltage is
high-passed by subtracting its mean over the last ``window`` samples, and the centre moves
along the dither offset in proportion to the high-passed voltage:

    s_n   = A [cos phi_n, -sin phi_n],  phi_n = n dphi                                  (ES1)
    y~_n  = y_n - mean(y_{n-40} .. y_n)                                                (ES2)
    u_n   = K y~_n s_n,  K = 5 / V                                                      (ES3)

and the centre is rotated by u_n in its roll-free frame (``gimbal_frames`` F2). As in their
simulation, the robot believes from the start that it points at its first dither point s_1
(the gimbal is at the centre then), which shifts its centre by s_1 once.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from uwoc_ros.core.control.centred_agent import CentredAgent
from uwoc_ros.core.control.gimbal_frames import (
    offset_angles,
    rotate_centre,
)
from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation

#: Their constants (NodeES.m: K, phase1, phase2; the sweeps' NodeES(pos, orient, 3, 120 | 90)).
DITHER_AMPLITUDE_DEG = 3.0
DITHER_STEP_DEG = (120.0, 90.0)
ES_GAIN_PER_V = 5.0
HIGH_PASS_WINDOW = 41


@dataclass(frozen=True)
class ExtremumSeekingConfig:
    """Perturb-and-observe constants (defaults: their simulation, first robot).

    Attributes
    ----------
    dither_amplitude_rad : float
        A of (ES1).
    dither_step_rad : float
        Phase advance per iteration (their rover 120 deg, elevator 90 deg).
    gain_per_v : float
        K of (ES3): radians of centre motion per volt of high-passed signal per radian of
        dither (1/V).
    high_pass_window : int
        Samples averaged by (ES2), the current one included (their ``ind - 40 .. ind``).
    message_width : int
        Columns of the (empty) ``tx_message``.
    """

    dither_amplitude_rad: float = math.radians(DITHER_AMPLITUDE_DEG)
    dither_step_rad: float = math.radians(DITHER_STEP_DEG[0])
    gain_per_v: float = ES_GAIN_PER_V
    high_pass_window: int = HIGH_PASS_WINDOW
    message_width: int = 0

    def __post_init__(self) -> None:
        for name in ('dither_amplitude_rad', 'gain_per_v'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'ExtremumSeekingConfig.{name}: must be >= 0, got {value!r}')
        if not math.isfinite(self.dither_step_rad):
            raise ValueError('ExtremumSeekingConfig.dither_step_rad: must be finite')
        if self.high_pass_window < 1 or self.message_width < 0:
            raise ValueError('ExtremumSeekingConfig: high_pass_window >= 1 and message_width '
                             '>= 0 expected')


def dither_offset(phase_rad: float, amplitude_rad: float, runs: int) -> np.ndarray:
    """(ES1): the dither offset [azimuth, elevation] (rad) at a phase, for ``runs`` runs."""
    offset = amplitude_rad * np.array([math.cos(phase_rad), -math.sin(phase_rad)])
    return np.broadcast_to(offset, (runs, 2)).copy()


def perturb_and_observe_step(high_passed_v: np.ndarray, offset_rad: np.ndarray,
                             gain_per_v: float) -> np.ndarray:
    """(ES3): the centre rotation u = K y~ s (R, 2) that climbs the intensity."""
    return gain_per_v * high_passed_v[:, None] * offset_rad


class ExtremumSeekingAgent(CentredAgent):
    """Perturb-and-observe on Vd for R runs of one robot (``robot_io.Agent``).

    Attributes (after :meth:`step`)
    ----------
    centre_rad : ndarray, shape (R, 2)
        The dither centre's gimbal angles for the next iteration.
    offset_rad : ndarray, shape (R, 2)
        The dither offset of the next iteration.
    rejected_samples : ndarray of int, shape (R,)
        Non-finite ``vd_v`` samples since :meth:`reset` (no step is taken on them).
    """

    def __init__(self, config: ExtremumSeekingConfig | None = None) -> None:
        self.config = config or ExtremumSeekingConfig()
        self.runs = 0
        self.iteration = 0

    def reset(self, runs: int, seed: np.random.SeedSequence | None = None) -> None:
        """Start ``runs`` new runs (nothing random: ``seed`` is unused)."""
        if runs < 1:
            raise ValueError(f'ExtremumSeekingAgent.reset: runs must be >= 1, got {runs}')
        cfg = self.config
        self.runs = runs
        self.iteration = 0
        self.phase_rad = cfg.dither_step_rad
        self.offset_rad = dither_offset(self.phase_rad, cfg.dither_amplitude_rad, runs)
        self.history_v = np.zeros((runs, cfg.high_pass_window))
        self.rejected_samples = np.zeros(runs, dtype=np.int64)
        self.centre_rad = np.zeros((runs, 2))
        self._tx = np.zeros((runs, cfg.message_width))

    def step(self, observation: RobotObservation) -> RobotAction:
        """Answer iteration n: high-pass Vd, move the centre along the dither, dither on."""
        cfg = self.config
        y = self._begin_step(observation)
        n = self.iteration
        window = cfg.high_pass_window
        finite = np.isfinite(y)
        if not finite.all():                 # a non-finite sample: counted, no step
            self.rejected_samples += ~finite
            previous = min(n - 1, window)
            neutral = self.history_v.sum(axis=1) / max(previous, 1)
            y = np.where(finite, y, neutral)
        self.history_v[:, (n - 1) % window] = y
        count = min(n, window)
        high_passed = y - self.history_v.sum(axis=1) / count                 # (ES2)
        if not finite.all():
            high_passed = np.where(finite, high_passed, 0.0)
        u = perturb_and_observe_step(high_passed, self.offset_rad, cfg.gain_per_v)
        self.centre_rad = rotate_centre(self.centre_rad, u)
        self.phase_rad += cfg.dither_step_rad
        self.offset_rad = dither_offset(self.phase_rad, cfg.dither_amplitude_rad, self.runs)
        command = offset_angles(self.centre_rad, self.offset_rad)
        return self._action(command)
