"""Our scanning estimator closed by a field controller (MPC, LQR, PID, P): one robot's agent.

:class:`ControlledScanningAgent` is our scanning agent (``control/scanning_agent.py``: the
2-axis scanning EKF, its scan, lost-link search and messages) with its centre step taken from
a field controller (``control/field_controllers.py``, ``control/field_mpc.py``) instead of
the P step u = G e_hat. The controller plans the *scan centre* as a double integrator per
axis of the centre frame (M1 of ``field_model``): with the centre rate omega (rad/s, the
agent's own state) and the controller's acceleration a_k held over the sample,

    u_k = T omega_k + T^2 / 2 a_k,   omega_{k+1} = omega_k + T a_k                     (C1)

is the centre step, flown by the gimbal's position servo together with the scan offset. The
controller's inputs come from the estimator (``estimation/field_ekf`` in its static model,
e = the LOS in the centre frame, with an angle process noise :data:`ANGLE_PROCESS_STD_RAD`
and a wide innovation gate (:data:`GATE_NIS`) so that it follows an unmodelled drift, and
the same freedom for f, the LOS in the other robot's frame, which turns with the LOS too:
:data:`OTHER_ANGLE_PROCESS_STD_RAD`) and a LOS-rate tracker outside it:

* error e_c = centre - LOS = -e_hat, its rate omega - w_hat, the LOS rate w_hat (a known
  disturbance over the horizon for the MPC, the rate the others' omega is driven to);
* w_hat (C2): the slope of a line fitted to the filter's last :data:`RATE_WINDOW` LOS
  estimates (centre + e_hat, ``estimation/los_rate``), where the angle std is under
  :data:`RATE_LOCK_STD_RAD` (the fit starts again where it is not) and the slope is
  significant (:data:`RATE_SIGNIFICANCE`); with the exact LOS rate as w_hat the loop holds
  2 deg/s at 0.41 deg mean error, so what limits it is this estimate;
  until the fit has a full window, w_hat is the rate bootstrapped by a bank of copies of the
  filter, one per fixed LOS-rate hypothesis (``field.estimator.rate_bank.*``), weighted by
  their innovation likelihoods (``estimation/rate_bank``, B1-B2); where the centre is held
  outside a search it turns at w_hat (:data:`HOLD_AT_LOS_RATE`);
* the filter and the message are told the step relative to that LOS motion, u_k - T w_hat
  (C3): the filter's own model has no LOS rate, and the other robot's models f (the LOS in
  this robot's centre frame) as moved by this robot's steps only;
* the BER cone e_max = w_rx sqrt(ln(K_hat / V_req)), the receiver error that keeps the
  aligned signal K_hat = exp(theta_hat + |e_hat|^2 / w_rx^2 + |f_hat|^2 / w_tx^2) over the
  signal the FEC limit needs (floored at :data:`CONE_FLOOR_RAD`).

Where the scanning agent holds the centre (angle std over its gate, searching, link-down
blocks of the other robot) the step and the centre rate are zero. The controller's limits are
a share (:data:`LIMIT_SHARE`) of the gimbal's rate and acceleration limits: the rest is left to
the scan, which the servo flies on top of the centre.

The filter's own LOS-rate states (``initial_rate_std_rad_s``, ``rate_process_std_rad_s``)
were tried first and are not used: with them the estimate diverged on field.yaml even with a
static LOS (6 of 6 runs lost from 3 deg, P controller as well); opened only once the angle
std is under 0.6-2 deg, with theta decoupled from w or with the unscented prediction, they
still lost the static LOS (docs/field.md, session 6).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from uwoc_ros.core.control.field_controllers import (
    FIELD_CONTROLLER_NAMES,
    make_field_controller,
)
from uwoc_ros.core.control.field_model import field_control_settings
from uwoc_ros.core.control.gimbal_frames import rotate_centre
from uwoc_ros.core.control.scanning_agent import (
    SEARCHING,
    ScanningAgent,
    ScanningAgentConfig,
)
from uwoc_ros.core.estimation.field_ekf import ANGLES, OTHER, THETA
from uwoc_ros.core.estimation.los_rate import LosRateEstimator
from uwoc_ros.core.estimation.rate_bank import BankedEkf, RateBank, RateBankSettings
from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation

#: The field controllers that close our estimator (``field_controllers`` registry names).
CONTROLLED_NAMES = FIELD_CONTROLLER_NAMES
#: Share of the gimbal's rate and acceleration limits given to the centre (the rest: the scan).
LIMIT_SHARE = 0.5
#: Smallest BER cone handed to the controller (rad): a soft constraint, never a point.
CONE_FLOOR_RAD = math.radians(0.5)
#: Gain of the earlier LOS-rate tracker (used only with :data:`RATE_WINDOW` 0): w_hat += g / T
#: x the filter's correction of e per sample. 0 (off): measured on field.yaml (6 runs, 3 deg
#: starts), 0.05 made the static centre error 0.1-0.6 deg against 0.05 deg without it, and
#: 0.1 (gate off, 0.5 deg process noise) lost 3 of 6 static runs that hold without it; with
#: its lock at 0.5 deg std (the filter's settled std is 0.40 deg, so 0.3 never locks) 0.02
#: gave 1.3 deg static mean error, 0.05 8.5 deg (8 runs, 300 samples; docs/field.md).
RATE_GAIN = 0.0
#: The LOS-rate fit takes only samples where the filter's angle std is under this (rad) and
#: starts again where it is over: before, the estimate is the filter learning the start
#: error, not LOS motion.
RATE_LOCK_STD_RAD = math.radians(1.0)
#: Samples of the LOS-rate line fit (C2, ``estimation/los_rate``; 0: the gain tracker).
#: Measured (LQR, 20 runs, 300 samples, fading off; mean error A, both ways available, at 0 /
#: 1 / 2 deg/s): 40: 0.403 / 2.79 / 10.4 deg, 88.6 / 74.6 / 23.2 %; 60: 0.399 / 2.91 / 13.4
#: deg, 88.8 / 73.1 / 16.0 %; without (w_hat 0): 0.398 / 3.54 / 12.1 deg, 88.8 / 61.0 /
#: 18.3 %. A lock at 1.5 deg (or a restart only above 2 deg) let the acquisition into the
#: fit: 2.4-8 deg static mean error.
RATE_WINDOW = 40
#: w_hat per axis is the fit's slope only where it exceeds this many of its stds (from the
#: fit's residuals), else 0: a static LOS keeps w_hat = 0 (3: static p95 0.499 deg against
#: 0.495 deg without the test, 1 deg/s p95 8.3 deg against 12.3 deg).
RATE_SIGNIFICANCE = 3.0
#: Angle process noise per sample given to the filter (rad), so that it follows a LOS
#: motion it does not model (the static default is 0), and its innovation gate (NIS; the
#: default 9 down-weights the samples that carry the motion, none lets the bubbles in).
#: Measured on field.yaml (LQR, 5 m, fading off, bubbles on, 10 deg starts, 20 runs; mean
#: error A / both-ways availability at 0 and 1 deg/s): 0.25 deg, NIS 100: 0.40 deg / 95.1 %,
#: 5.3 deg / 60.6 %; 0.5 deg, NIS 100: 0.78 / 94.7 %, 4.8 / 55.8 %; 0.5 deg, NIS 9: 0.80 /
#: 94.5 %, 5.3 / 51.3 %; 0.5 deg, no gate (30 runs): 2.5 / 83.8 %, 6.6 / 77.8 %; 0.05 deg,
#: NIS 9 (30 runs): 0.46 / 93.1 %, 25.8 / 12.4 %. Every setting lost 2 deg/s.
ANGLE_PROCESS_STD_RAD = math.radians(0.25)
GATE_NIS = 100.0
#: Process noise per sample of f, the LOS in the *other* robot's centre frame (rad; the static
#: default is 1e-3 deg). A turning LOS turns in the other robot's frame too (on los_turn at
#: the same rate), and the filter learns that only through the other's message once the other
#: has found its rate (C3): until then f must be free to follow, or the other's samples (X6)
#: and the f-terms of the own samples pull e off. Measured (LQR, field.yaml 5 m, fading off,
#: 10 deg starts, 20 runs, 600 samples; mean / p95 error A, deg, at 0 / 1 / 2 deg/s): the
#: static 1e-3 deg: 0.399 / 0.460, 1.75 / 7.97, 11.4 / 21.4 (link lost at 2 deg/s); 0.25
#: deg: 0.414 / 0.520, 0.417 / 0.546, 0.911 / 0.812 (held); 0.1 deg: 0.411 / 0.511 at 0,
#: 2.83 / 0.998 at 2 deg/s. 5 deg/s is lost with every value (the acquisition does not
#: follow the LOS before the fit has a rate).
OTHER_ANGLE_PROCESS_STD_RAD = math.radians(0.25)
#: The rate bank's grid, score window, temperature and gate are the
#: ``field.estimator.rate_bank.*`` keys (``estimation/rate_bank.RateBankSettings``, docs/field.md,
#: with what was measured): until the fit (C2) has a full window, w_hat is the bank's
#: likelihood-weighted hypothesis (B2); off: no bank (w_hat 0 until the fit has a window).
#: The bank scores only samples taken while the agent's filter has an angle std under this
#: (rad) and does not search (a search always freezes the score). Scoring only under 1.5 deg
#: (window 20): 2 of 10 held against 4; under 2.2 / 3 deg (window 80): 11 / 14 of 20 against
#: 16: the acquisition's own samples are where the rate is needed.
RATE_BANK_STD_RAD = math.inf
#: Where the agent holds its centre outside a search (angle std over its gate, 20 deg on
#: field.yaml; link-down blocks), the centre still turns at w_hat (step T w_hat, rate
#: w_hat): held relative to the LOS the filter is told about (C3), not to the body. Off: 11
#: of 20 held (window 80), 2 of 10 (window 20) against 6.
HOLD_AT_LOS_RATE = True
#: While the agent searches, turn the spiral's origin at the bank's rate (the rate found before
#: the search). Off: measured on as 21.6 deg mean error at 5 deg/s against 17.9 deg off, the
#: same 16 of 20 held (no search found the LOS either way).
SEARCH_AT_LOS_RATE = False


class ControlledScanningAgent(ScanningAgent):
    """Our scanning estimator with a field controller on the scan centre (``robot_io.Agent``).

    Parameters
    ----------
    controller : str
        One of :data:`CONTROLLED_NAMES`.
    config : ScanningAgentConfig
        The estimator, scan and search (as for :class:`ScanningAgent`).
    rate_limit_rad_per_s, accel_limit_rad_per_s2 : array_like, shape (2,)
        The gimbal's limits per axis; the controller gets :data:`LIMIT_SHARE` of them.
    message_slots : int
    settings : mapping, optional
        Further ``field_control.*`` keys (gains, horizon).
    rate_bank : RateBankSettings, optional
        The rate bank (default: the built-in values of ``field.estimator.rate_bank.*``).

    Attributes (after :meth:`reset`)
    ----------
    controller : FieldController
    centre_rate_rad_s : ndarray, shape (R, 2)
        omega of (C1).
    """

    command_mode = 'position'

    def __init__(self, controller: str, config: ScanningAgentConfig,
                 rate_limit_rad_per_s, accel_limit_rad_per_s2, message_slots: int,
                 settings: dict | None = None,
                 rate_bank: RateBankSettings | None = None) -> None:
        if controller not in CONTROLLED_NAMES:
            raise ValueError(f'ControlledScanningAgent: controller one of {CONTROLLED_NAMES}, '
                             f'got {controller!r}')
        config = dataclasses.replace(config, ekf=dataclasses.replace(
            config.ekf, angle_process_std_rad=max(config.ekf.angle_process_std_rad,
                                                  ANGLE_PROCESS_STD_RAD), gate_nis=GATE_NIS,
            other_angle_process_std_rad=max(config.ekf.other_angle_process_std_rad,
                                            OTHER_ANGLE_PROCESS_STD_RAD)))
        super().__init__(config, message_slots)
        bank = RateBankSettings() if rate_bank is None else rate_bank
        self.bank = (RateBank(self.config.ekf, bank.hypotheses_rad_s(), bank.window_samples,
                              bank.temperature, bank.gate_nis)
                     if bank.enabled else None)
        if self.bank is not None:
            self.ekf = BankedEkf(self.config.ekf, self.bank)
        self.controller_name = controller
        self.name = f'scanning_{controller}'
        values = {'sample_period_s': config.ekf.sample_period_s,
                  'rate_limit_rad_per_s': [LIMIT_SHARE * float(v)
                                           for v in np.broadcast_to(rate_limit_rad_per_s, 2)],
                  'accel_limit_rad_per_s2': [LIMIT_SHARE * float(v) for v in
                                             np.broadcast_to(accel_limit_rad_per_s2, 2)]}
        values.update(settings or {})
        self.settings = field_control_settings(values)
        self._log_required = (math.log(config.required_signal_v)
                              if config.required_signal_v > 0 else None)

    def reset(self, runs: int, seed: np.random.SeedSequence | None = None) -> None:
        super().reset(runs, seed)
        self.controller = make_field_controller(self.controller_name, self.settings, runs)
        self.centre_rate_rad_s = np.zeros((runs, 2))
        self.los_rate_rad_s = np.zeros((runs, 2))
        self._rate_error = np.zeros((runs, 2))
        self._expected = None
        self._acquired = np.zeros(runs, dtype=bool)
        if self.bank is not None:
            self.ekf.told_rate_rad_s = self.los_rate_rad_s
        self.rate_fit = (LosRateEstimator(runs, RATE_WINDOW, self.settings.sample_period_s,
                                          RATE_SIGNIFICANCE)
                         if RATE_WINDOW else None)

    def cone_rad(self) -> np.ndarray:
        """e_max per run (module docstring), at least :data:`CONE_FLOOR_RAD`."""
        ekf = self.config.ekf
        if self._log_required is None:
            return np.full(self.runs, ekf.receiver_width_rad)
        x = self.ekf.x
        aligned = (x[:, THETA] + np.sum(x[:, ANGLES] ** 2, axis=1) / ekf.receiver_width_rad ** 2
                   + np.sum(x[:, OTHER] ** 2, axis=1) / ekf.led_width_rad ** 2)
        cone = ekf.receiver_width_rad * np.sqrt(np.maximum(aligned - self._log_required, 0.0))
        return np.maximum(cone, CONE_FLOOR_RAD)

    def _centre_step(self, hold: np.ndarray) -> np.ndarray:
        """(C1) with the controller's acceleration; 0 (and the rate 0) where ``hold``."""
        T = self.settings.sample_period_s
        estimate = self.ekf.x[:, ANGLES]
        los_rate = self.los_rate_rad_s
        locked = self.ekf.angle_std_rad() < RATE_LOCK_STD_RAD
        if self.rate_fit is not None:                                    # (C2)
            fit = self.rate_fit
            fit.restart(~locked | (self.mode == SEARCHING))
            fitted = fit.update(self.centre_rad, estimate, self.ekf.angle_std_rad())
            if self.bank is None:
                los_rate[:] = fitted
            else:                          # the bank until the fit has its window (B2)
                los_rate[:] = np.where((fit.count >= fit.window)[:, None], fitted,
                                       self.bank.rate())
        elif self._expected is not None:
            los_rate += np.where(locked[:, None], (RATE_GAIN / T)
                                 * (estimate - self._expected), 0.0)
        limit = self.settings.rate_limit
        np.clip(los_rate, -limit, limit, out=los_rate)
        searching = self.mode == SEARCHING
        los_rate[searching] = 0.0
        if SEARCH_AT_LOS_RATE and self.bank is not None and searching.any():
            # the spiral's origin turns at the bank's rate, with the LOS it searches for
            self.search_origin_rad[searching] = rotate_centre(
                self.search_origin_rad[searching], T * self.bank.rate()[searching])
        omega = self.centre_rate_rad_s
        np.subtract(omega, los_rate, out=self._rate_error)
        self.controller.skip_unused(hold)              # held runs: no solve (field_mpc)
        out = self.controller.compute(-estimate, self._rate_error, los_rate, self.cone_rad())
        accel = out.command
        step = T * omega + 0.5 * T * T * accel
        omega = omega + T * accel
        step[hold] = 0.0
        omega[hold] = 0.0
        if HOLD_AT_LOS_RATE:
            held = hold & (self.mode != SEARCHING)
            step[held] = T * los_rate[held]
            omega[held] = los_rate[held]
        self.centre_rate_rad_s = omega
        return step

    def _sent_step(self) -> np.ndarray:
        """u_k - T w_hat: the step relative to the LOS motion this robot estimates."""
        return self.step_rad - self.settings.sample_period_s * self.los_rate_rad_s

    def step(self, observation: RobotObservation) -> RobotAction:
        """The scanning agent's step with (C1); the filter is then told the step relative to
        the estimated LOS motion, u_k - T w_hat (C3), and the e it should predict is kept for
        (C2)."""
        if self.bank is not None and self.iteration > 0:
            self.bank.frozen = ((self.mode == SEARCHING)     # this sample's mode and std
                                | (self.ekf.angle_std_rad() > RATE_BANK_STD_RAD))
        action = super().step(observation)
        self.step_rad = self._sent_step()
        self._expected = self.ekf.x[:, ANGLES] - self.step_rad
        return action

    def control_counts(self) -> dict[str, int]:
        """Counters of the controller over the runs: clipped axis-steps, non-finite inputs
        and (MPC) fallbacks to the saturated LQR and run-steps held with no solve."""
        ctrl = self.controller
        return {'saturations': int(ctrl.saturation_count.sum()),
                'nonfinite': int(ctrl.nonfinite_count.sum()),
                'fallbacks': int(np.sum(getattr(ctrl, 'fallback_count', 0))),
                'skipped': int(np.sum(getattr(ctrl, 'skipped_count', 0)))}


__all__ = ['CONTROLLED_NAMES', 'ControlledScanningAgent']
