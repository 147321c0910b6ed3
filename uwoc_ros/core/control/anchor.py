"""The anchor's controller (Solanki, Bopardikar, Tan, TMECH) as a ``robot_io.Agent``, batched.

One robot's EKF (``estimation.anchor_ekf``), circular covariance-driven scan, innovation-gated
PI law and turn-taking with the other robot, re-implemented from ``docs/anchor.md`` (the
equations are numbered there and cited here). The two robots take turns by their own clocks
only: each counts its iterations from a common start, and its *scan slot* (0 or 1, their
``scan_alternation_flag``) shifts its 16-iteration cycle by 8. Nothing is sent over the optical
link (``tx_message`` has ``message_width`` zero columns); ``rx_message`` is ignored.

Per iteration n of a robot (period T), with cycle counter c_n in 1..16 (S1):

* c in 16, 1..8: *active*: full EKF update at the scan offset s_n; c in 9..15: gain-only
  update, no control, integral reset.
* c in 1..7: *scanning*: s_n = r [cos psi, sin psi], psi = (c - 1) 45 deg (S2), and the PI law
  u_n = G (0.98 x_hat + 0.1 I_n) with I_n = T sum of x_hat since the reset (C1), applied only
  if the mean relative innovation |y - y_hat| / y over the last 3 iterations (0 for the
  iterations without a full update) is below 0.3 (C2).
* at the end of c = 8 (after iteration 10): r = clamp(floor(mean lambda_max(P_angles) over the
  last 8 iterations / 7000 deg^2), 2 deg, 5 deg), a whole number of degrees (S3).

The centre of the scan is kept in software: it starts where the gimbal points (less the first
scan offset, 0 here) and is rotated by u_n in its own roll-free frame each iteration; the
gimbal is commanded (``command_mode = 'position'``) to the centre plus the next scan offset
(``gimbal_frames`` F2), as their motors are moved by the commanded angle each iteration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from uwoc_ros.core.control.centred_agent import CentredAgent
from uwoc_ros.core.control.gimbal_frames import (
    offset_angles,
    rotate_centre,
)
from uwoc_ros.core.estimation.anchor_ekf import AnchorEkf, AnchorEkfConfig
from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation

#: Their scan and control constants (NodeEKF.m: update_scan_parameters(flag, 5, 45), run()).
SCAN_STEP_DEG = 45.0
SCAN_RADIUS_INITIAL_DEG = 4.0
SCAN_RADIUS_MIN_DEG = 2.0
SCAN_RADIUS_MAX_DEG = 5.0
SCAN_RADIUS_DIVISOR_DEG2 = 7000.0
SCAN_RADIUS_WARMUP_ITERATIONS = 10
GATE_THRESHOLD = 0.3
GATE_WINDOW = 3
PROPORTIONAL_GAIN = 0.98
INTEGRAL_GAIN = 0.1
SAMPLE_PERIOD_S = 0.5


@dataclass(frozen=True)
class AnchorConfig:
    """The anchor's scan, gate and PI constants (defaults: their simulation).

    Attributes
    ----------
    scan_slot : int
        0: this robot's cycle starts at c = 16 after its first iteration (their rover); 1: its
        cycle is 8 iterations later (their elevator). The two robots must differ.
    sample_period_s : float
        T of the integral (C1), s.
    scan_step_deg : float
        Angle between consecutive scan points, degrees; 360 / scan_step_deg points per circle.
    radius_initial_deg, radius_min_deg, radius_max_deg, radius_divisor_deg2 : float
        The radius rule (S3), in their units (degrees, deg^2).
    radius_warmup_iterations : int
        The rule runs only after this many iterations (their ``ind > 10``).
    gate_threshold : float
        Bound on the mean relative innovation (C2).
    gate_window : int
        Iterations averaged by the gate (C2); the sum is divided by this count.
    proportional_gain, integral_gain : float
        G and Gi of (C1) (per iteration, and per second of integral).
    ekf : AnchorEkfConfig
        The filter's tuning.
    message_width : int
        Columns of the (empty) ``tx_message``.
    """

    scan_slot: int = 0
    sample_period_s: float = SAMPLE_PERIOD_S
    scan_step_deg: float = SCAN_STEP_DEG
    radius_initial_deg: float = SCAN_RADIUS_INITIAL_DEG
    radius_min_deg: float = SCAN_RADIUS_MIN_DEG
    radius_max_deg: float = SCAN_RADIUS_MAX_DEG
    radius_divisor_deg2: float = SCAN_RADIUS_DIVISOR_DEG2
    radius_warmup_iterations: int = SCAN_RADIUS_WARMUP_ITERATIONS
    gate_threshold: float = GATE_THRESHOLD
    gate_window: int = GATE_WINDOW
    proportional_gain: float = PROPORTIONAL_GAIN
    integral_gain: float = INTEGRAL_GAIN
    ekf: AnchorEkfConfig = field(default_factory=AnchorEkfConfig)
    message_width: int = 0

    def __post_init__(self) -> None:
        if self.scan_slot not in (0, 1):
            raise ValueError(f'AnchorConfig.scan_slot: 0 or 1 expected, got {self.scan_slot!r}')
        points = 360.0 / self.scan_step_deg if self.scan_step_deg > 0 else 0.0
        if not (points >= 2 and float(points).is_integer()):
            raise ValueError('AnchorConfig.scan_step_deg: must divide 360 into >= 2 points, got '
                             f'{self.scan_step_deg!r}')
        if not (0 < self.radius_min_deg <= self.radius_max_deg):
            raise ValueError('AnchorConfig: need 0 < radius_min_deg <= radius_max_deg, got '
                             f'{self.radius_min_deg!r}, {self.radius_max_deg!r}')
        if not (self.radius_min_deg <= self.radius_initial_deg <= self.radius_max_deg):
            raise ValueError('AnchorConfig.radius_initial_deg: must lie in [radius_min_deg, '
                             f'radius_max_deg], got {self.radius_initial_deg!r}')
        for name in ('sample_period_s', 'radius_divisor_deg2', 'gate_threshold'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'AnchorConfig.{name}: must be > 0, got {value!r}')
        for name in ('proportional_gain', 'integral_gain'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'AnchorConfig.{name}: must be >= 0, got {value!r}')
        if self.gate_window < 1 or self.radius_warmup_iterations < 0 or self.message_width < 0:
            raise ValueError('AnchorConfig: gate_window >= 1, radius_warmup_iterations >= 0 and '
                             'message_width >= 0 expected')

    @property
    def points_per_circle(self) -> int:
        """k = 360 / scan_step_deg (8 for 45 degrees)."""
        return int(round(360.0 / self.scan_step_deg))


def adaptive_scan_radius_deg(mean_lambda_max_deg2: np.ndarray, min_deg: float = 2.0,
                             max_deg: float = 5.0, divisor_deg2: float = 7000.0) -> np.ndarray:
    """The scan-radius rule (S3): clamp(floor(mean lambda_max / divisor), min, max) degrees.

    Parameters
    ----------
    mean_lambda_max_deg2 : ndarray, shape (R,)
        Mean over the last circle of max |eig(P_angles)|, deg^2.
    min_deg, max_deg : float
        Clamp bounds, degrees.
    divisor_deg2 : float
        deg^2 of variance per degree of radius.

    Returns
    -------
    ndarray, shape (R,)
        Radius in whole degrees (NaN input gives ``max_deg``, as MATLAB's min/max ignore NaN).
    """
    if divisor_deg2 <= 0 or not (0 < min_deg <= max_deg):
        raise ValueError(f'adaptive_scan_radius_deg: need divisor > 0 and 0 < min <= max, got '
                         f'{divisor_deg2!r}, {min_deg!r}, {max_deg!r}')
    raw = np.floor(np.asarray(mean_lambda_max_deg2, dtype=float) / divisor_deg2)
    return np.clip(np.where(np.isnan(raw), max_deg, raw), min_deg, max_deg)


def innovation_gate(relative_innovations: np.ndarray, threshold: float = 0.3) -> np.ndarray:
    """The control gate (C2): mean of the last window's relative innovations below threshold.

    Parameters
    ----------
    relative_innovations : ndarray, shape (R, W)
        |y - y_hat| / y of the last W iterations, 0 where no full update ran (their zero-filled
        history), inf or NaN where y = 0.
    threshold : float

    Returns
    -------
    ndarray of bool, shape (R,)
        False where the mean is NaN.
    """
    return relative_innovations.sum(axis=1) / relative_innovations.shape[1] < threshold


class AnchorScanSchedule:
    """The cycle counter and phase flags of one robot (S1), shared by all runs.

    The counter starts at k * scan_slot - 1 (k points per circle) and advances at the end of
    every iteration as c <- (c mod 2k) + 1; the flags are set and reset at fixed counts:
    ``scanning`` (their pause_flag) on at c = 1 and off at c = k, ``active`` on at c = 2k and
    off at c = k + 1. Both start off, so slot 1 waits for its first cycle.
    """

    def __init__(self, points_per_circle: int, scan_slot: int) -> None:
        self.k = points_per_circle
        self.counter = points_per_circle * scan_slot - 1
        self.active = False
        self.scanning = False

    def advance(self) -> bool:
        """Move to the next iteration; True when the radius rule is due (c became k + 1)."""
        k = self.k
        self.counter = self.counter % (2 * k) + 1
        if self.counter == 1:
            self.scanning = True
        if self.counter == k:
            self.scanning = False
        if self.counter == 2 * k:
            self.active = True
        if self.counter == k + 1:
            self.active = False
            return True
        return False

    @property
    def scan_angle_rad(self) -> float:
        """psi = (c - 1) x step (S2)."""
        return (self.counter - 1) * 2.0 * math.pi / self.k


class AnchorAgent(CentredAgent):
    """The anchor's estimator and controller for R runs of one robot (``robot_io.Agent``).

    Attributes (after :meth:`step`)
    ----------
    ekf : AnchorEkf
        The filter (``ekf.x`` the estimate after the last update).
    centre_rad : ndarray, shape (R, 2)
        The scan centre's gimbal angles for the next iteration.
    scan_radius_rad : ndarray, shape (R,)
        The radius of the next scan point (0 outside the scanning iterations).
    gate_open : ndarray of bool, shape (R,)
        Whether (C2) let the PI law act in the last iteration.
    rejected_samples : ndarray of int, shape (R,)
        Non-finite ``vd_v`` samples since :meth:`reset` (each is used for prediction only and
        closes the gate; their simulation never produces one).
    iteration : int
        Iterations answered since :meth:`reset`.
    """

    def __init__(self, config: AnchorConfig | None = None) -> None:
        self.config = config or AnchorConfig()
        self.ekf = AnchorEkf(self.config.ekf)
        self.runs = 0
        self.iteration = 0

    def reset(self, runs: int, seed: np.random.SeedSequence | None = None) -> None:
        """Start ``runs`` new runs (the anchor draws nothing at random: ``seed`` is unused)."""
        cfg = self.config
        self.ekf.reset(runs)
        self.runs = runs
        self.iteration = 0
        self.schedule = AnchorScanSchedule(cfg.points_per_circle, cfg.scan_slot)
        self.radius_adaptive_rad = np.full(runs, math.radians(cfg.radius_initial_deg))
        self.scan_radius_rad = np.zeros(runs)
        self.offset_rad = np.zeros((runs, 2))
        self.applied_rad = np.zeros((runs, 2))
        self.integral_rad_s = np.zeros((runs, 2))
        self.relative_innovation = np.zeros((runs, cfg.gate_window))
        self.lambda_history_rad2 = np.zeros((runs, cfg.points_per_circle))
        self.gate_open = np.zeros(runs, dtype=bool)
        self.rejected_samples = np.zeros(runs, dtype=np.int64)
        self.centre_rad = np.zeros((runs, 2))
        self._tx = np.zeros((runs, cfg.message_width))

    def step(self, observation: RobotObservation) -> RobotAction:
        """Answer iteration n: update the EKF, the PI law and the scan; command the gimbal."""
        cfg = self.config
        y = self._begin_step(observation)
        n = self.iteration
        valid = None
        finite = np.isfinite(y)
        if not finite.all():                 # a non-finite sample: counted, predict only
            valid = finite
            self.rejected_samples += ~finite
        schedule = self.schedule
        slot = n % cfg.gate_window
        if schedule.active:
            y_hat, innovation = self.ekf.full_update(y, self.offset_rad, self.applied_rad, valid)
            self.integral_rad_s += cfg.sample_period_s * self.ekf.x[:, 1:]
            with np.errstate(divide='ignore', invalid='ignore'):
                relative = np.abs(innovation / y)
            self.relative_innovation[:, slot] = relative if valid is None else np.where(
                valid, relative, np.inf)     # a rejected sample closes the gate
            if schedule.scanning:
                self.gate_open = innovation_gate(self.relative_innovation, cfg.gate_threshold)
                gain = np.where(self.gate_open, 1.0, 0.0)[:, None]
                u = gain * (cfg.proportional_gain * self.ekf.x[:, 1:]
                            + cfg.integral_gain * self.integral_rad_s)       # (C1)
            else:
                self.gate_open[:] = False
                u = np.zeros((self.runs, 2))
        else:
            self.ekf.gain_update(y, self.offset_rad, self.applied_rad, valid)
            self.integral_rad_s[:] = 0.0
            self.relative_innovation[:, slot] = 0.0
            self.gate_open[:] = False
            u = np.zeros((self.runs, 2))
        self.lambda_history_rad2[:, n % cfg.points_per_circle] = self.ekf.angle_lambda_max()
        self.applied_rad = u
        if schedule.active and schedule.scanning:        # else u = 0: the centre stays
            self.centre_rad = rotate_centre(self.centre_rad, u)
        if schedule.advance() and n > cfg.radius_warmup_iterations:
            mean_deg2 = self.lambda_history_rad2.mean(axis=1) * (180.0 / math.pi) ** 2
            self.radius_adaptive_rad = np.radians(adaptive_scan_radius_deg(
                mean_deg2, cfg.radius_min_deg, cfg.radius_max_deg, cfg.radius_divisor_deg2))
        self.scan_radius_rad = self.radius_adaptive_rad * float(schedule.scanning)
        psi = schedule.scan_angle_rad
        self.offset_rad = self.scan_radius_rad[:, None] * np.array([math.cos(psi), math.sin(psi)])
        if schedule.scanning:
            command = offset_angles(self.centre_rad, self.offset_rad)
        else:                                             # no scan offset: point at the centre
            command = self.centre_rad.copy()
        return self._action(command)
