"""Our 2-axis scanning estimator with a P controller on the estimate, as a ``robot_io.Agent``.

Per sample k of one robot (R runs at once):

1. update the EKF with the other robot's sample y'_{k-1} (X6, from its message); predict it
   (``estimation.field_ekf``, X1) with this robot's centre step u_{k-1} and
   the other robot's u'_{k-1} and scan s'_k from its last message; update it with ln y_k at the
   own scan offset s_k (X2-X5);
2. *tracking*: rotate the scan centre towards the estimated LOS, u_k = G e_hat (clipped to
   ``max_step_rad``; 0 while the angle std exceeds ``control_max_std_rad``), in its roll-free
   frame (``gimbal_frames`` F2); the next offset s_{k+1}
   is the circle of this robot's slot (``scan_patterns`` P1) at the adaptive radius (P2);
3. *lost link*: after ``lost_samples`` consecutive samples under ``lost_snr`` noise stds the run
   switches to a spiral search of the centre around where it was (P3, within
   ``search_max_rad``) and back to tracking, with the angle estimate restarted, at the first
   sample over ``acquire_snr``;
4. send [s_{k+1}, u_k, y_k] (rad, rad, V) to the other robot (``tx_message``, 5 columns),
   which updates with y_k as a second measurement before its next prediction (X6); with a
   sixth slot, the "heard you" bit (``two_way``: 1 where the other's message of this sample
   arrived), used by the optional two-way rule.

Both robots scan all the time, on orthogonal circles (slot 0 at harmonic 1, slot 1 at 3, of an
8-point circle), so each one's signal carries both errors and neither waits for a turn; the
messages make the other's scan and steps known inputs. **Link down** (no valid message in this
sample, the first sample included): by convention both robots then scan at
``radius_link_down_rad`` on their own clocks and move their centres only in alternate blocks
of ``scan_points`` samples (slot 0 in even blocks, slot 1 in odd ones), so each one knows the
other's scan and when the other may move; in the other's blocks its step is expected as
G f_hat (once f_hat is certain) with covariance ``other_step_uncertainty_factor`` x P_f, and
theta, theta' and f get the matching process noise (``ScanningEkfConfig``). This needs
the two clocks to agree to within a sample (a common start, as in the tan model).
**Turn-taking** (``turn_return_samples``, field.yaml): instead, the robots scan and move in
alternate blocks only (``scan_patterns.turn_schedule``) and each uses its own samples in its
own block only, where the other's LED is still (``ScanningAgentConfig``).

**Delayed update** (``delayed_update``, for a servo that is still moving while Vd is
averaged, as in field.yaml): the message carries the scan offset this robot *measured* during
sample k (encoders) instead of its next commanded one, and each robot updates with its own
y_k at k + 1, with the other's measured scan of sample k, before predicting to k + 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from uwoc_ros.core.control.gimbal_frames import (
    boresight,
    centre_frame_angles,
    offset_angles,
    rotate_centre,
)
from uwoc_ros.core.control.two_way import (
    HEARD_SLOT,
    heard_bits,
    other_uncertain,
    samples_since,
    two_way_links,
)
from uwoc_ros.core.estimation.field_ekf import (
    ANGLES,
    F_AZ,
    F_EL,
    OTHER,
    THETA,
    ScanningEkf,
    ScanningEkfConfig,
)
from uwoc_ros.core.estimation.pcrb import observability_condition
from uwoc_ros.core.estimation.scan_patterns import (
    SLOT_HARMONICS,
    adaptive_scan_radius,
    circular_scan_offset,
    spiral_search_offset,
    turn_schedule,
)
from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation

#: Columns of the message: next scan offset [az, el], the centre step just applied [az, el] and
#: the sample just taken (V).
MESSAGE_WIDTH = 5
TRACKING, SEARCHING = 0, 1
OTHER_AXES = (F_AZ, F_EL)


@dataclass(frozen=True)
class ScanningAgentConfig:
    """Scan, radius, controller and search parameters (SI; defaults for the tan model).

    Attributes
    ----------
    scan_slot : int
        0 or 1; the two robots must differ (their circles are then orthogonal).
    scan_points : int
        Points of one scan period.
    slot_harmonics, slot_periods : (int, int)
        Slot m scans harmonic ``slot_harmonics[m]`` of a circle of ``scan_points x
        slot_periods[m]`` points (P1): (1, 3) and (1, 1), the default, are orthogonal circles
        of one period; (1, 1) and (1, 2) are the same slow circle at one and half the speed,
        orthogonal over two periods, for a servo that cannot fly harmonic 3.
    radius_std_factor, radius_min_rad, radius_max_rad, radius_resolution_rad : float
        The radius rule (P2).
    required_signal_v : float
        Signal the BER target needs (V); the scan never takes an aligned link under it (0: no
        target).
    lock_std_rad : float
        Angle std under which the scan drops to ``radius_min_rad`` (P2; 0: never).
    proportional_gain : float
        G of u = G e_hat.
    control_max_std_rad : float
        The centre moves only once the angle estimate's std is under this (rad): an estimate
        the scan has not yet made observable is not acted on.
    max_step_rad : float
        Largest centre step per sample (rad).
    lost_snr, acquire_snr : float
        Lost-link and re-acquisition thresholds, in noise stds of the photodiode.
    lost_samples : int
        Consecutive weak samples before searching.
    search_spacing_rad, search_step_rad, search_max_rad : float
        The spiral (P3).
    search_block : int
        0: both robots' spirals advance at once. Else, where the robots do not take turns,
        the spirals advance in alternate blocks of this many samples on each robot's own
        clock (slot 0 in the even blocks, ``scan_patterns.turn_schedule``); out of its block
        a searching robot waits at its search origin, so that two searching robots can meet,
        and a search ends on a strong sample only together with a valid message (the other's
        LED is seen from far off, where no bit gets through).
    observability_window : int
        Samples stacked for the observability figure.
    radius_link_down_rad : float
        Scan radius while no message arrives (a convention both robots know, so each can
        predict the other's scan on its own clock).
    link_down_block : int
        Samples of one link-down block (the robots move in alternate blocks; 0: ``scan_points``).
    fuse_other_sample : bool
        Also update with the other robot's sample, received over the link (X6): it carries
        this robot's error through the other's sharper LED profile.
    measured_offset_weight : float or None
        None: the filter takes the commanded scan offset as where the gimbal pointed during
        the sample (a servo at rest when Vd is read, the tan model). A weight w: where it
        pointed is w x encoder(t_{k-1}) + (1 - w) x encoder(t_k), relative to the centre (0.5
        for a Vd averaged over the whole sample while the servo moves).
    signal_offset_v : float
        Part of Vd that is not the other's LED (ambient light and dark current through the
        front end, V; a calibration of the photodiode), subtracted before the filter; 0 in the
        tan model.
    turn_return_samples : int or None
        None: the link-down convention above (both scan at ``radius_link_down_rad``, the
        centres move in alternate blocks). An int g: *turn-taking* while no message arrives
        (P4, ``scan_patterns.turn_schedule``): in its block of ``link_down_block`` samples a
        robot scans at ``radius_link_down_rad`` and moves its centre (steps up to
        ``turn_max_step_rad``) in the first ``block - g`` samples, then returns to its centre;
        out of its block it holds still (no scan, no move). Each robot then uses its own
        samples of its own block only, with the other's LED still (its scan 0, its step 0) and
        the log gain restarted at the start of the block (the other moved in its block): the
        other's flown scan need not be known. With a message the scan is the other's measured
        one, as always.
    turn_max_step_rad : float
        Largest centre step per sample during an active turn (rad).
    turn_log_gain_std : float
        Std added to the log gain at the start of each own turn with the link down.
    two_way_radius_max_rad : float
        0: off. Else, taking turns with a message of more than :data:`HEARD_SLOT` slots: the
        *two-way* rule (``two_way``, H1): once this sample's message is valid and carries the
        other's "heard you" bit, both robots scan and move in every sample (not only in their
        own block), each using its own samples with the other's measured scan, at the
        adaptive radius capped to this (rad) so that the scan keeps the link up. The cap also
        applies wherever a valid message arrived.
    two_way_uncertain_samples : int
        After a two-way sample, for this many samples a sample without the other's message is
        not used and the other's step is unknown (it may have scanned or moved).
    delayed_update : bool
        Use the own sample one sample late, with the scan the other robot measured during it
        (sent in its message instead of its next commanded offset): for a servo that does not
        fly the commanded scan within a sample (docs/estimator.md).
    ekf : ScanningEkfConfig
    """

    scan_slot: int = 0
    scan_points: int = 8
    slot_harmonics: tuple[int, int] = SLOT_HARMONICS
    slot_periods: tuple[int, int] = (1, 1)
    radius_std_factor: float = 1.0
    radius_min_rad: float = math.radians(0.25)
    radius_max_rad: float = math.radians(3.0)
    radius_resolution_rad: float = math.radians(1.5)
    required_signal_v: float = 0.0
    lock_std_rad: float = 0.0
    proportional_gain: float = 1.0
    control_max_std_rad: float = math.radians(1.0)
    max_step_rad: float = math.radians(10.0)
    lost_snr: float = 10.0
    acquire_snr: float = 20.0
    lost_samples: int = 3
    search_spacing_rad: float = math.radians(8.0)
    search_step_rad: float = math.radians(4.0)
    search_max_rad: float = math.radians(40.0)
    search_block: int = 20
    observability_window: int = 8
    radius_link_down_rad: float = math.radians(0.5)
    link_down_block: int = 0
    fuse_other_sample: bool = True
    measured_offset_weight: float | None = None
    signal_offset_v: float = 0.0
    turn_return_samples: int | None = None
    turn_max_step_rad: float = math.radians(3.0)
    turn_log_gain_std: float = 1.0
    two_way_radius_max_rad: float = 0.0
    two_way_uncertain_samples: int = 2
    delayed_update: bool = False
    ekf: ScanningEkfConfig = field(default_factory=ScanningEkfConfig)

    def __post_init__(self) -> None:
        if self.scan_slot not in (0, 1):
            raise ValueError(f'ScanningAgentConfig.scan_slot: 0 or 1 expected, got '
                             f'{self.scan_slot!r}')
        if not (0.0 < self.proportional_gain <= 1.0):
            raise ValueError('ScanningAgentConfig.proportional_gain: must lie in (0, 1], got '
                             f'{self.proportional_gain!r}')
        if self.lost_samples < 1 or self.observability_window < 1:
            raise ValueError('ScanningAgentConfig: lost_samples and observability_window must '
                             'be >= 1')
        if not (0.0 < self.lost_snr <= self.acquire_snr):
            raise ValueError('ScanningAgentConfig: need 0 < lost_snr <= acquire_snr, got '
                             f'{self.lost_snr!r}, {self.acquire_snr!r}')
        # the pattern and the radius rule validate the rest on first use
        for slot in (0, 1):
            circular_scan_offset(0, np.zeros(1), self.scan_points * self.slot_periods[slot],
                                 self.slot_harmonics[slot])
        adaptive_scan_radius(np.zeros(1), np.ones(1), self.ekf.noise_std_v,
                             self.ekf.receiver_width_rad, std_factor=self.radius_std_factor,
                             min_rad=self.radius_min_rad, max_rad=self.radius_max_rad,
                             resolution_rad=self.radius_resolution_rad,
                             required_signal_v=self.required_signal_v,
                             lock_std_rad=self.lock_std_rad)
        if self.measured_offset_weight is not None and not 0 <= self.measured_offset_weight <= 1:
            raise ValueError('ScanningAgentConfig.measured_offset_weight: None or in [0, 1], '
                             f'got {self.measured_offset_weight!r}')
        spiral_search_offset(np.zeros(1, dtype=int), self.search_spacing_rad,
                             self.search_step_rad, self.search_max_rad)
        if self.search_block:
            turn_schedule(0, self.scan_slot, self.search_block)
        if self.turn_return_samples is not None:
            turn_schedule(0, self.scan_slot, self.link_down_block or self.scan_points,
                          self.turn_return_samples)
            if not (self.turn_max_step_rad > 0 and self.turn_log_gain_std >= 0):
                raise ValueError('ScanningAgentConfig: need turn_max_step_rad > 0 and '
                                 f'turn_log_gain_std >= 0, got {self.turn_max_step_rad!r}, '
                                 f'{self.turn_log_gain_std!r}')
        if not (self.two_way_radius_max_rad >= 0 and self.two_way_uncertain_samples >= 1):
            raise ValueError('ScanningAgentConfig: need two_way_radius_max_rad >= 0 and '
                             'two_way_uncertain_samples >= 1, got '
                             f'{self.two_way_radius_max_rad!r}, '
                             f'{self.two_way_uncertain_samples!r}')


class ScanningAgent:
    """Our estimator and P controller for R runs of one robot (``robot_io.Agent``).

    Attributes (after :meth:`step`)
    ----------
    ekf : ScanningEkf
    centre_rad : ndarray, shape (R, 2)
        Scan centre for the next sample.
    scan_radius_rad : ndarray, shape (R,)
    mode : ndarray of int, shape (R,)
        ``TRACKING`` or ``SEARCHING``.
    searches : ndarray of int, shape (R,)
        Searches started since :meth:`reset`.
    observability : ndarray, shape (R,)
        Condition number of the whitened Jacobian stacked over the last window (inf where
        rank-deficient).
    messages_missed : ndarray of int, shape (R,)
    """

    command_mode = 'position'
    name = 'scanning'

    def __init__(self, config: ScanningAgentConfig | None = None,
                 message_slots: int = MESSAGE_WIDTH) -> None:
        if message_slots < MESSAGE_WIDTH:
            raise ValueError(f'ScanningAgent: its message needs {MESSAGE_WIDTH} slots, got '
                             f'{message_slots} (field.messages.slots)')
        self.message_slots = int(message_slots)
        self.config = config or ScanningAgentConfig()
        if (self.config.turn_return_samples is not None and self.config.two_way_radius_max_rad > 0
                and self.message_slots <= HEARD_SLOT):
            raise ValueError(f'ScanningAgent: the two-way rule needs a heard bit, a message of '
                             f'{HEARD_SLOT + 1} slots, got {message_slots} '
                             '(field.messages.slots)')
        self.ekf = ScanningEkf(self.config.ekf)
        slot, cfg = self.config.scan_slot, self.config
        self.harmonic = cfg.slot_harmonics[slot]
        self.other_harmonic = cfg.slot_harmonics[1 - slot]
        self.points = cfg.scan_points * cfg.slot_periods[slot]
        self.other_points = cfg.scan_points * cfg.slot_periods[1 - slot]
        self.runs = 0
        #: The two-way rule applies (turn-taking, a cap, and a heard bit in the message).
        self.two_way_enabled = (self.config.turn_return_samples is not None
                                and self.config.two_way_radius_max_rad > 0
                                and self.message_slots > HEARD_SLOT)

    def reset(self, runs: int, seed: np.random.SeedSequence | None = None) -> None:
        """Start ``runs`` runs (nothing is drawn at random: ``seed`` is unused)."""
        cfg = self.config
        self.runs = runs
        self.iteration = 0
        self.centre_rad = np.zeros((runs, 2))
        self.offset_rad = np.zeros((runs, 2))
        self.prev_other_scan_rad = np.zeros((runs, 2))
        self.prev_own_scan_rad = np.zeros((runs, 2))
        self.other_sample_v = np.full(runs, np.nan)
        self.step_rad = np.zeros((runs, 2))
        self.scan_radius_rad = np.zeros(runs)
        self.link_down = np.zeros(runs, dtype=bool)
        self.turning = np.zeros(runs, dtype=bool)
        self.mode = np.full(runs, TRACKING)
        self.weak_count = np.zeros(runs, dtype=np.int64)
        self.search_step = np.zeros(runs, dtype=np.int64)
        self.search_origin_rad = np.zeros((runs, 2))
        self.searches = np.zeros(runs, dtype=np.int64)
        self.messages_missed = np.zeros(runs, dtype=np.int64)
        self.two_way = np.zeros(runs, dtype=bool)
        self.two_way_since = np.full(runs, 1 << 30, dtype=np.int64)
        self.other_uncertain = np.zeros(runs, dtype=bool)
        self.two_way_samples = np.zeros(runs, dtype=np.int64)
        self._rows = np.zeros((runs, cfg.observability_window, 5))
        self._observability = np.full(runs, np.inf)
        self._observability_stale = False

    @property
    def observability(self) -> np.ndarray:
        """The observability figure of the last window, computed when read (it is a
        diagnostic: the loop never reads it, and its eigenvalues were a third of the step)."""
        if self._observability_stale:
            self._observability = observability_condition(self._rows)
            self._observability_stale = False
        return self._observability

    def _other_inputs(self, observation: RobotObservation, step: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The other's scan s'_k, step u'_{k-1} and whether its message arrived."""
        message = np.asarray(observation.rx_message, dtype=float)
        valid = np.asarray(observation.rx_valid, dtype=bool).copy()
        if message.ndim != 2 or message.shape[1] < MESSAGE_WIDTH:
            valid[:] = False
            message = np.zeros((self.runs, MESSAGE_WIDTH))
        valid &= np.isfinite(message[:, :MESSAGE_WIDTH]).all(axis=1)
        # link down: the other scans at the link-down radius by convention
        radius = np.full(self.runs, self.config.radius_link_down_rad)
        guess = circular_scan_offset(step, radius, self.other_points, self.other_harmonic)
        if step == 0:
            guess[:] = 0.0      # both start without a scan
        guess[self.turning] = 0.0           # taking turns: the other holds still
        scan = np.where(valid[:, None], message[:, 0:2], guess)
        other_step = np.where(valid[:, None], message[:, 2:4], 0.0)
        self.messages_missed += ~valid
        if self.two_way_enabled:
            self.other_uncertain = other_uncertain(valid, self.two_way_since,
                                                   self.config.two_way_uncertain_samples)
            self.two_way = two_way_links(valid, message)
            self.two_way_since = samples_since(self.two_way, self.two_way_since)
            self.two_way_samples += self.two_way
        self.other_sample_v = np.where(valid, message[:, 4], np.nan)
        return scan, other_step, valid

    def step(self, observation: RobotObservation) -> RobotAction:
        """Answer sample k: EKF, lost-link logic, P control, next scan offset, message."""
        cfg = self.config
        y = np.asarray(observation.vd_v, dtype=float) - cfg.signal_offset_v
        if y.shape != (self.runs,):
            raise ValueError(f'ScanningAgent.step: vd_v of shape ({self.runs},) expected, got '
                             f'{y.shape}')
        k = self.iteration
        self.turning = self._turning()
        other_scan, other_step, valid = self._other_inputs(
            observation, k - 1 if cfg.delayed_update else k)
        self.link_down = ~valid              # at the first sample too: nothing heard yet
        own_scan = self._estimate(y, np.asarray(observation.encoder_rad, dtype=float),
                                  other_scan, other_step, valid)
        self._lost_link(y)
        searching = self.mode == SEARCHING
        turns = self.turning & ~self.two_way       # two-way: both scan and move at once
        hold = searching | (self.ekf.angle_std_rad() > cfg.control_max_std_rad)
        if not self._active(k, cfg.scan_slot):
            hold |= self.link_down | turns
        u = self._centre_step(hold)
        self.step_rad = u
        self.centre_rad = rotate_centre(self.centre_rad, u)
        if searching.any():
            spiral = spiral_search_offset(self.search_step[searching], cfg.search_spacing_rad,
                                          cfg.search_step_rad, cfg.search_max_rad)
            # taking turns, the spiral advances in the own block only (the other holds still)
            paused = turns & (not turn_schedule(k, cfg.scan_slot,
                                                cfg.link_down_block or cfg.scan_points)[0])
            if cfg.search_block:      # not taking turns: the spirals advance in alternate
                waiting = ~self.turning & (    # blocks; out of its own a robot waits at its
                    not turn_schedule(k, cfg.scan_slot, cfg.search_block)[0])   # origin
                paused = paused | waiting
                spiral[waiting[searching]] = 0.0
            self.centre_rad[searching] = offset_angles(self.search_origin_rad[searching],
                                                       spiral)
            self.search_step[searching & ~paused] += 1
        self.scan_radius_rad = np.where(searching | (
            turns & (not self._active(k + 1, cfg.scan_slot))), 0.0, np.where(
            self.link_down, cfg.radius_link_down_rad, adaptive_scan_radius(
            self.ekf.angle_std_rad(), np.exp(np.minimum(self.ekf.x[:, THETA], 700.0)),
            cfg.ekf.noise_std_v,
            cfg.ekf.receiver_width_rad, std_factor=cfg.radius_std_factor,
            min_rad=cfg.radius_min_rad, max_rad=cfg.radius_max_rad,
            resolution_rad=cfg.radius_resolution_rad,
            required_signal_v=cfg.required_signal_v, lock_std_rad=cfg.lock_std_rad)))
        if self.two_way_enabled:              # a message came: keep the scan within the link
            self.scan_radius_rad = np.where(valid, np.minimum(
                self.scan_radius_rad, cfg.two_way_radius_max_rad), self.scan_radius_rad)
        self.iteration = k + 1
        self.offset_rad = circular_scan_offset(k + 1, self.scan_radius_rad, self.points,
                                               self.harmonic)
        command = offset_angles(self.centre_rad, self.offset_rad)
        tx = np.zeros((self.runs, self.message_slots))
        sent_scan = own_scan if cfg.delayed_update else self.offset_rad
        tx[:, :MESSAGE_WIDTH] = np.concatenate((sent_scan, self._sent_step(), y[:, None]),
                                               axis=1)
        if self.message_slots > HEARD_SLOT:
            tx[:, HEARD_SLOT] = heard_bits(valid)
        return RobotAction(gimbal_command=command, tx_message=tx,
                           scan_offset_rad=command - self.centre_rad)

    def _centre_step(self, hold: np.ndarray) -> np.ndarray:
        """The centre step u_k (R, 2) (rad, centre frame): G e_hat clipped to
        ``max_step_rad``, 0 where ``hold``. Subclasses put other controllers here
        (``control/scanning_controlled.py``)."""
        cfg = self.config
        estimate = self.ekf.x[:, ANGLES]
        u = cfg.proportional_gain * estimate
        norm = np.hypot(u[:, 0], u[:, 1])
        u *= np.minimum(1.0, cfg.max_step_rad / np.maximum(norm, 1e-300))[:, None]
        turns = self.turning
        if turns.any():                  # an active turn takes larger steps
            turn = cfg.turn_max_step_rad / np.maximum(norm, 1e-300)
            u = np.where(turns[:, None], estimate * cfg.proportional_gain
                         * np.minimum(1.0, turn)[:, None], u)
        u[hold] = 0.0
        return u

    def _sent_step(self) -> np.ndarray:
        """The centre step the message carries (the other robot's u'_k): the step itself."""
        return self.step_rad

    def _estimate(self, y: np.ndarray, encoder: np.ndarray, other_scan: np.ndarray,
                  other_step: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Steps 1 of the class docstring for sample k; returns this robot's scan offset of
        sample k (commanded, or measured by the encoders).

        With ``delayed_update`` the own sample y_k waits one sample: it is used at k + 1,
        with the other's sample y'_k and the scan the other *measured* during sample k (its
        message), before the prediction to k + 1; without it, y_k is used at once with the
        other's commanded scan s'_k.
        """
        cfg = self.config
        k = self.iteration
        own_scan = self.offset_rad
        rows = np.zeros((self.runs, 5))
        if k == 0:
            self.centre_rad = encoder.copy()
            self.ekf.reset(y)
        else:
            if cfg.measured_offset_weight is not None:      # where it really pointed
                w = cfg.measured_offset_weight
                pointing = w * self.prev_encoder_rad + (1.0 - w) * encoder
                own_scan = centre_frame_angles(self.centre_rad, boresight(pointing))
            if cfg.fuse_other_sample:         # its sample of k - 1, before predicting (X6)
                self.ekf.update_other(self.other_sample_v, other_scan if cfg.delayed_update
                                      else self.prev_other_scan_rad, self.prev_own_scan_rad)
            if cfg.delayed_update:
                rows = self.ekf.update(self._usable(self.prev_y, k - 1, valid),
                                       self.prev_own_scan_rad, other_scan)
            # link down: the other moved its centre only in its own blocks (own clock), or
            # anywhere just after a two-way sample
            other_quiet = np.full(self.runs, not self._active(k - 1, 1 - cfg.scan_slot))
            other_quiet &= ~self.other_uncertain
            turns = self.turning
            if not other_quiet.all():     # it moved by about G f_hat once f_hat is certain
                expected = np.where(turns[:, None], 0.0, self._expected_other_step())
                other_step = np.where((valid | other_quiet)[:, None], other_step, expected)
            self.ekf.predict(self.step_rad, other_step, valid | other_quiet)
            moved = ~valid & turns & ~other_quiet   # taking turns: its step is unknown
            if moved.any():
                for i in OTHER_AXES:
                    self.ekf.P[moved, i, i] += cfg.turn_max_step_rad ** 2
        self.prev_encoder_rad = encoder
        if not cfg.delayed_update:
            rows = self.ekf.update(self._usable(y, k, valid), own_scan, other_scan)
        self.prev_y = y
        self.prev_other_scan_rad = other_scan
        self.prev_own_scan_rad = own_scan
        self._rows[:, k % cfg.observability_window] = rows
        self._observability_stale = True
        return own_scan

    def _expected_other_step(self) -> np.ndarray:
        """The other robot's step as this robot expects it without its message: G f_hat,
        clipped like its own, once this robot's f_hat is as certain as the control needs."""
        cfg = self.config
        f_hat = self.ekf.x[:, OTHER]
        step = cfg.proportional_gain * f_hat
        norm = np.hypot(step[:, 0], step[:, 1])
        step *= np.minimum(1.0, cfg.max_step_rad / np.maximum(norm, 1e-300))[:, None]
        p = self.ekf.P
        std = np.sqrt(np.maximum(np.maximum(p[:, OTHER.start, OTHER.start],
                                            p[:, OTHER.stop - 1, OTHER.stop - 1]), 0.0))
        return np.where((std <= cfg.control_max_std_rad)[:, None], step, 0.0)

    def _active(self, step: int, slot: int) -> bool:
        """Whether robot ``slot`` may move its centre (and, taking turns, scan) after sample
        ``step`` with the link down: alternate blocks of ``link_down_block`` samples on each
        robot's own clock (P4)."""
        cfg = self.config
        return turn_schedule(max(step, 0), slot, cfg.link_down_block or cfg.scan_points,
                             cfg.turn_return_samples or 0)[1]

    def _usable(self, y: np.ndarray, step: int, valid: np.ndarray) -> np.ndarray:
        """The own sample of ``step`` where the filter can use it: always with the other's
        message; taking turns without it, only in this robot's own block (the other's LED
        still), with the log gain restarted at the block's first sample."""
        cfg = self.config
        if not self.turning.any() or step < 0:
            return y
        block = cfg.link_down_block or cfg.scan_points
        mine = turn_schedule(step, cfg.scan_slot, block, cfg.turn_return_samples)[0]
        if mine and step % block == 0:
            self.ekf.P[~valid & self.turning, THETA, THETA] += cfg.turn_log_gain_std ** 2
        if not self.two_way_enabled:
            return y if mine else np.where(self.turning, np.nan, y)
        # two-way rule: with the other's message its measured scan is known, so the own
        # sample is usable in any block; without it, not just after a two-way sample
        usable = (valid | mine) & ~self.other_uncertain
        return np.where(self.turning & ~usable, np.nan, y)

    def _turning(self) -> np.ndarray:
        """Runs that take turns this sample (R,): all of them with ``turn_return_samples``
        set. (Leaving the turns once locked, angle std under ``lock_std_rad``, was measured
        worse: 75 % locked within 60 s from 10 deg instead of 100 %, 200 runs; one robot
        then scans and moves while the other still expects it to hold.)"""
        return np.full(self.runs, self.config.turn_return_samples is not None)

    def _lost_link(self, y: np.ndarray) -> None:
        """Count weak samples; start a search after ``lost_samples``, end it on a strong one."""
        cfg = self.config
        sigma = cfg.ekf.noise_std_v
        weak = ~(np.isfinite(y) & (y > cfg.lost_snr * sigma))
        self.weak_count = np.where(weak, self.weak_count + 1, 0)
        start = (self.mode == TRACKING) & (self.weak_count >= cfg.lost_samples)
        if start.any():
            self.mode[start] = SEARCHING
            self.search_origin_rad[start] = self.centre_rad[start]
            self.search_step[start] = 0
            self.searches += start
        found = (self.mode == SEARCHING) & np.isfinite(y) & (y > cfg.acquire_snr * sigma)
        if cfg.search_block:       # alternate spirals: a strong sample with a message (the
            found &= self.turning | ~self.link_down   # other's LED alone is seen from afar)
        if found.any():
            self.mode[found] = TRACKING
            self.ekf.x[found, THETA] = np.log(y[found])
            self.ekf.reset_angles(found, cfg.search_spacing_rad)
