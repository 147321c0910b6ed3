"""Estimator node: the scanning EKF (:class:`uwoc_ros.core.ekf.ScanningEkf`).

Subscribes ``photodiode`` only: Vd_k, ψ_k and the command u_{k−1} the channel applied travel in
one message, so the filter predicts with exactly what was applied (a repeated command after a
deadline miss included). The first sample primes the filter (``first_sample``), every later one
is one ``step``. Publishes ``estimate`` (x̂_k and P_k, stamped t_k) and ``diagnostics``
(rejections, predict-only steps, stamp gaps) on the heartbeat.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped
from sensor_msgs.msg import JointState

from uwoc_ros import interfaces as itf
from uwoc_ros.core.ekf import ScanningEkf
from uwoc_ros.nodes.common import QOS_STREAM, UwocNode, diagnostic_array, run, stamp_ns

_VD, _PSI, _APPLIED = (itf.PHOTODIODE_FIELDS.index(f) for f in ('vd', 'psi', 'applied_command'))


class Estimator(UwocNode):
    """Scanning EKF over the photodiode samples."""

    def __init__(self) -> None:
        super().__init__('estimator')
        self.scn = self.scenario()
        self.ekf = ScanningEkf(self.scn.estimator, batch=1)
        self.primed = False
        self.last_stamp = None
        self.samples = 0
        self.make_publisher('estimate', PoseWithCovarianceStamped, itf.ESTIMATE.name,
                            QOS_STREAM)
        self.make_publisher('diagnostics', DiagnosticArray, itf.DIAGNOSTICS.name, QOS_STREAM)
        self.when_outputs_matched(lambda: self.create_subscription(
            JointState, itf.PHOTODIODE.name, self.on_photodiode, QOS_STREAM))

    def on_photodiode(self, msg: JointState) -> None:
        """One sample → one EKF call → one estimate."""
        self.count_received('photodiode')
        vd, psi, applied = msg.position[_VD], msg.position[_PSI], msg.position[_APPLIED]
        if not self.primed:
            self.ekf.first_sample(vd, psi)
            self.primed = True
        else:
            self.ekf.step(applied, vd, psi)
        self.samples += 1
        self.last_stamp = stamp_ns(msg.header.stamp)
        out = PoseWithCovarianceStamped()
        out.header = msg.header
        x = self.ekf.x[0]
        out.pose.pose.position.x, out.pose.pose.position.y, out.pose.pose.position.z = (
            float(x[0]), float(x[1]), float(x[2]))
        covariance = [0.0] * 36
        P = self.ekf.P[0]
        for row in range(3):
            for col in range(3):
                covariance[6 * row + col] = float(P[row, col])
        out.pose.covariance = covariance
        self.publish('estimate', out)

    def heartbeat(self) -> None:
        """Rejections and predict-only steps."""
        if self.last_stamp is None:
            return
        rejections = int(self.ekf.rejections[0])
        level = DiagnosticStatus.WARN if rejections else DiagnosticStatus.OK
        self.publish('diagnostics', diagnostic_array(self.last_stamp, self.diagnostics_name(), {
            'samples': self.samples, 'rejections': rejections,
            'predict_only_steps': int(self.ekf.predict_only_steps[0]),
            'updates': int(self.ekf.updates[0]),
            'published.estimate': self.published['estimate'],
            'published.diagnostics': self.published['diagnostics'] + 1}, level=level))


def main(args=None) -> None:
    """Run the estimator node."""
    raise SystemExit(run(Estimator, args))


if __name__ == '__main__':
    main()
