"""Estimator node: the scanning EKF (:class:`uwoc_ros.core.estimation.scanning_ekf.ScanningEkf`).

Subscribes ``photodiode`` only: Vd_k, ψ_k and the command u_{k−1} the channel applied travel in
one message, so the filter predicts with exactly what was applied (a repeated command after a
deadline miss included). The first sample primes the filter (``first_sample``), every later one
is one ``step``. Publishes ``estimate`` (x̂_k and P_k, stamped t_k), with each estimate
``estimator/step`` (rejected and why, predict-only, the counters, trace P_k as named scalars,
:data:`uwoc_ros.contract.topics.ESTIMATOR_STEP`), and its health on ``/diagnostics``
(rejections, predict-only steps; WARN while samples are being rejected).

Every sample is checked first (:func:`uwoc_ros.core.safety.check_sample`): an implausible
Vd or ψ is rejected (counted per reason, logged with throttling) and the filter does a
predict-only step (an estimate is still published, so the loop goes on); a stamp that is not
newer than the last one is dropped without any step.

Restart: the last (x̂, P) is written at every step (after the estimate went out) to
``checkpoint_path``, by default ``$ROS_HOME/uwoc/checkpoints/<namespace>/estimator.json``
(``off``: none), and marked ``ended`` when the node stops cleanly. A restarted estimator whose
first sample is 1 … ``checkpoint_max_gap_steps`` steps newer than a checkpoint that did not end
starts from it (predicted over the gap, :func:`uwoc_ros.core.safety.restart_prior`), else from
the prior (mid-run in lockstep: with x̂3 = 0, :func:`uwoc_ros.core.safety.blind_restart_prior`).
The run's cold start (lockstep: the sample stamped t_0) always starts from the prior, as in the
paper. An estimate with x̂1 < 0 is taken on its positive mirror branch. The ``samples`` health
status carries where the filter started (``started_from``) and ``mirror_flips`` in its values.
"""

from __future__ import annotations

import math

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.core.estimation.scanning_ekf import ScanningEkf
from uwoc_ros.core.safety import (
    DROP_REASONS,
    REJECT_REASONS,
    SampleLimits,
    ScanPhase,
    blind_restart_prior,
    check_sample,
    positive_branch,
    rejected_step,
    restart_prior,
)
from uwoc_ros.core.units import covariance_trace_si
from uwoc_ros.core.world.paper_plant import scan_offsets_rad
from uwoc_ros.nodes.base import UwocNode, run


class Estimator(UwocNode):
    """Scanning EKF over the photodiode samples."""

    def __init__(self) -> None:
        super().__init__('estimator')
        self.scn = self.scenario()
        self.ekf = ScanningEkf(self.scn.estimator, batch=1)
        self.primed = False
        self.last_stamp = None
        self.samples = 0
        tolerance = self.get_parameter('validation.psi_tolerance_rad').value
        try:
            self.limits = SampleLimits(self.get_parameter('validation.vd_min_v').value,
                                       self.get_parameter('validation.vd_max_v').value,
                                       tolerance)
        except ValueError as error:
            raise ValueError(f'parameters validation.vd_min_v / validation.vd_max_v: '
                             f'{error}') from error
        self.dt_ns = topics.period_ns(self.scn.sample_period_s)
        t0_ns = topics.period_ns(self.get_parameter('start_time_s').value) \
            if self.mode == 'lockstep' else None
        self.phase = ScanPhase(scan_offsets_rad(self.scn.scan), self.dt_ns, t0_ns, tolerance)
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.t0_ns = t0_ns
        self.checkpoint = self.checkpoint_path('checkpoint_path')
        self.restored = 'prior'
        self.mirror_flips = 0
        self.make_publisher('estimate', topics.ESTIMATE)
        self.make_publisher('step', topics.ESTIMATOR_STEP)
        self.dt = self.scn.sample_period_s
        self.estimate_rate = self.frequency_check(
            'estimates', 1.0 / self.dt if self.mode == 'realtime' else None)
        self.sample_stamps = self.timestamp_check('photodiode')
        self.reported_rejections = 0
        self.when_outputs_matched(lambda: self.subscribe_loop(topics.PHOTODIODE,
                                                              self.on_photodiode))

    def on_photodiode(self, msg) -> None:
        """One sample → one EKF call → one estimate."""
        self.count_received('photodiode')
        sample = msgs.unpack_photodiode(msg, self.dt)
        self.sample_stamps.tick(sample.stamp_ns, self.get_clock().now().nanoseconds)
        stamp, vd, psi, applied = (sample.stamp_ns, sample.vd_v, sample.psi_rad,
                                   sample.applied_command)
        reason = check_sample(vd, psi, stamp, self.last_stamp, self.limits, self.phase)
        if reason is not None:
            self.rejected[reason] += 1
            self.get_logger().warn(f'rejected sample stamped {stamp}: {reason} (Vd {vd!r}, '
                                   f'ψ {psi!r}); {sum(self.rejected.values())} so far',
                                   throttle_duration_sec=1.0)
            if reason == 'psi_mismatch' and self.phase.mismatch():
                self.get_logger().error(f'{self.phase.relearn_after} ψ mismatches in a row: '
                                        'learning the scan phase again from the next sample')
            if reason in DROP_REASONS:
                return
            vd, psi = math.nan, math.nan
        else:
            self.phase.accept(stamp, psi)
        predict_only = False
        if not self.primed:
            self.restore(stamp)
            self.ekf.first_sample(vd, psi)
            self.primed = True
        elif reason is not None:
            predict_only = bool(rejected_step(self.ekf, applied).predict_only[0])
        else:
            predict_only = bool(self.ekf.step(applied, vd, psi).predict_only[0])
        self.samples += 1
        self.last_stamp = stamp
        if self.ekf.x[0, 0] < 0.0:   # never in a normal run (x̂1 ≈ 5 V); after a restart
            self.ekf.x[0], self.ekf.P[0], _ = positive_branch(self.ekf.x[0], self.ekf.P[0])
            self.mirror_flips += 1
            self.get_logger().warning(f'estimate stamped {stamp} had x̂1 < 0: taken on its '
                                      f'mirror branch ({self.mirror_flips} so far)',
                                      throttle_duration_sec=1.0)
        x, P = self.ekf.x[0], self.ekf.P[0]
        self.publish('estimate', msgs.pack_estimate(stamp, x, P, self.dt,
                                                    self.frame(topics.ESTIMATE)))
        self.estimate_rate.tick()
        step = self.step_figures(reason, predict_only)
        self.publish_deferred('step', lambda: msgs.pack_step(
            topics.ESTIMATOR_STEP, stamp, step, self.dt, self.frame(topics.ESTIMATOR_STEP)))
        if self.checkpoint is not None:
            self.write_checkpoint(stamp, x, P)

    def close(self) -> None:
        """A clean stop: the checkpoint is marked ``ended`` (a later start is a new run)."""
        if self.checkpoint is not None and self.last_stamp is not None:
            self.write_checkpoint(self.last_stamp, self.ekf.x[0], self.ekf.P[0], ended=True)
        super().close()

    def step_figures(self, reason: str | None, predict_only: bool) -> dict[str, float]:
        """The ``estimator/step`` figures of the estimate just published."""
        return {'rejected': float(reason is not None),
                'reject_reason': msgs.reject_reason_code(reason),
                'predict_only': float(predict_only),
                'rejections': sum(self.rejected.values()),
                'predict_only_steps': int(self.ekf.predict_only_steps[0]),
                'updates': int(self.ekf.updates[0]),
                'scan_phase_relearned': self.phase.relearned,
                'covariance_trace': covariance_trace_si(self.ekf.P[0], self.dt)}

    def restore(self, stamp: int) -> None:
        """Restart: start from the checkpoint if it is recent (predicted over the gap)."""
        if stamp == self.t0_ns:
            return               # lockstep: sample 0, the run's cold start from the prior
        found = self.read_checkpoint(self.checkpoint, stamp, self.dt_ns,
                                     self.get_parameter('checkpoint_max_gap_steps').value)
        if found is not None and found[0].get('ended'):
            self.get_logger().info(f'checkpoint {self.checkpoint} is of a run that ended: '
                                   'not used')
            found = None
        try:
            if found is None:
                self.blind_restart(stamp)
                return
            saved, gap = found
            x, P = restart_prior(saved['x'], saved['P'], gap, self.ekf.process_cov)
        except (ValueError, KeyError, TypeError) as error:
            self.get_logger().warning(f'checkpoint {self.checkpoint} unusable: {error}')
            self.blind_restart(stamp)
            return
        self.ekf.reset(x, P)
        self.restored = f'checkpoint stamped {saved["stamp_ns"]}, gap {gap} steps'
        self.get_logger().info(f'restarted from the {self.restored}')

    def blind_restart(self, stamp: int) -> None:
        """No usable checkpoint: in the middle of a lockstep run (a stamp after t_0) the prior
        with x̂3 = 0 (:func:`uwoc_ros.core.safety.blind_restart_prior`); in real time, where
        the run's start is not known here, the Table I prior."""
        if self.t0_ns is None or stamp <= self.t0_ns:
            return
        config = self.scn.estimator
        x, P = blind_restart_prior(config.initial_estimate, config.initial_covariance_diag,
                                   self.get_parameter('restart_rate_variance').value)
        self.ekf.reset(x, P)
        self.restored = 'mid-run prior (x̂3 = 0)'
        self.get_logger().warning(f'no usable checkpoint at stamp {stamp} (mid-run): starting '
                                  f'from the prior with x̂3 = 0, P33 {P[2, 2]:g}')

    def write_checkpoint(self, stamp: int, x, P, ended: bool = False) -> None:
        """(x̂, P) of the last step (one write: the old or the new content, never half)."""
        self.write_checkpoint_file(self.checkpoint, stamp, {
            'x': [float(v) for v in x], 'P': [[float(v) for v in row] for row in P],
            'ended': ended})

    def health_state(self) -> tuple[bool, str]:
        """Estimates are expected once the first sample arrived."""
        if self.last_stamp is None:
            return False, 'waiting for the first photodiode sample'
        return True, ''

    def node_status(self) -> list[msgs.Status]:
        """``<node>: samples``: WARN when samples were rejected since the last update (the
        message names how many and why), else OK (the totals so far in the message)."""
        rejections = sum(self.rejected.values())
        new = rejections - self.reported_rejections
        self.reported_rejections = rejections
        reasons = ', '.join(f'{reason} {n}' for reason, n in self.rejected.items() if n)
        values = {
            'samples': self.samples, 'rejections': rejections,
            **{f'rejected.{reason}': n for reason, n in self.rejected.items()},
            'predict_only_steps': int(self.ekf.predict_only_steps[0]),
            'updates': int(self.ekf.updates[0]), 'started_from': self.restored,
            'scan_phase_relearned': self.phase.relearned, 'mirror_flips': self.mirror_flips,
            'covariance_trace': covariance_trace_si(self.ekf.P[0], self.dt),
            'published.estimate': self.published['estimate'],
            'published.diagnostics': self.published['diagnostics'] + 1}
        if self.last_stamp is None:
            level, message = 'ok', 'waiting for the first photodiode sample'
        elif new:
            level, message = 'warn', (f'{new} samples rejected since the last update '
                                      f'({rejections} of {self.samples} so far: {reasons})')
        elif rejections:
            level, message = 'ok', (f'{self.samples} samples, none rejected since the last '
                                    f'update ({rejections} so far: {reasons})')
        else:
            level, message = 'ok', f'{self.samples} samples, none rejected'
        return [self.status('samples', level, message, values)]


def main(args=None) -> None:
    """Run the estimator node."""
    raise SystemExit(run(Estimator, args))


if __name__ == '__main__':
    main()
