"""Recorder node: every topic of the pair into a rosbag2 (MCAP) bag via ``BagWriter``.

Discovers topics periodically (every ``discovery_period_s``): each topic inside the node's
namespace (the pair's ``clock`` included, remapped there) that has a publisher is added to the
bag with the publishers' offered QoS (``get_publishers_info_by_topic``) and subscribed raw
(``raw=True``: the CDR bytes are stored as sent) with reliable, KEEP_ALL QoS, transient-local
when every publisher is (latched topics). Log time is the wall-clock receive time, publish
time the publisher's source timestamp. The channel waits for this node's subscriptions before
step 0, so nothing of the run is missed.

On SIGINT/SIGTERM the node takes what is still queued, then closes the bag (summary, footer,
``metadata.yaml``). The writer uses small chunks and flushes every ``flush_interval_s``, so a
SIGKILL loses at most about that much.
"""

from __future__ import annotations

from datetime import datetime
import os
from pathlib import Path
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from uwoc_ros.bag.writer import BagWriter
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.nodes.base import UwocNode, run


def default_bag_dir(namespace: str) -> Path:
    """``$ROS_HOME/bags/<namespace>_<date>``."""
    home = Path(os.environ.get('ROS_HOME', Path.home() / '.ros'))
    label = namespace.strip('/').replace('/', '_') or 'root'
    return home / 'bags' / f'{label}_{datetime.now():%Y%m%d_%H%M%S}'


class Recorder(UwocNode):
    """Record the pair's topics."""

    def __init__(self) -> None:
        super().__init__('recorder')
        bag_dir = self.get_parameter('bag_dir').value
        self.bag_dir = Path(bag_dir) if bag_dir else default_bag_dir(self.get_namespace())
        self.writer = BagWriter(self.bag_dir, chunk_size=self.get_parameter('chunk_size').value,
                                flush_interval_s=self.get_parameter('flush_interval_s').value)
        self.subscriptions_by_topic: dict[str, object] = {}
        self.make_publisher('diagnostics', topics.DIAGNOSTICS)
        ns = self.get_namespace()
        self.prefix = '/' if ns == '/' else ns + '/'
        self.get_logger().info(f'recording {self.prefix}* into {self.bag_dir}')
        self.when_active(self.discover)
        self.create_timer(self.get_parameter('discovery_period_s').value, self.discover,
                          clock=self.steady_clock)

    def discover(self) -> None:
        """Subscribe to every new topic of the namespace that has a publisher (once active)."""
        if not self.lifecycle_active:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic or not topic.startswith(self.prefix):
                continue
            if self.prefix == '/' and topic in ('/rosout', '/parameter_events'):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos or len(types) != 1:
                continue
            type_name = types[0]
            offered = [info.qos_profile for info in infos]
            latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                             else DurabilityPolicy.VOLATILE)
            try:
                msg_type = msgs.message_class(type_name)
                self.writer.add_topic(topic, type_name, offered)
            except (ImportError, AttributeError, ValueError) as error:
                self.get_logger().error(f'cannot record {topic} ({type_name}): {error}')
                self.subscriptions_by_topic[topic] = None
                continue
            self.subscriptions_by_topic[topic] = self.create_subscription(
                msg_type, topic, self._writer_callback(topic), qos, raw=True)
            self.received[topic] = 0
            self.get_logger().info(f'recording {topic} [{type_name}]'
                                   f'{" (latched)" if latched else ""}')

    def _writer_callback(self, topic: str):
        def write(data: bytes, info: dict) -> None:
            self.received[topic] += 1
            self.writer.write(topic, data, time.time_ns(), info.get('source_timestamp'))
        return write

    def heartbeat(self) -> None:
        """Messages written so far, per topic."""
        values = {f'written.{topic}': count for topic, count in self.writer.topic_counts().items()}
        values['bag_dir'] = str(self.bag_dir)
        values['published.diagnostics'] = self.published['diagnostics'] + 1
        self.publish('diagnostics', msgs.pack_diagnostics(
            time.time_ns(), self.diagnostics_name(), values, message='recording'))

    def drain(self, timeout_s: float | None = None) -> None:
        """Take every message still queued (quiet for 0.2 s, at most 5 s), then close."""
        self.heartbeat_timer.cancel()
        executor = self.executor
        if executor is None:
            return
        deadline = time.monotonic() + 5.0
        last_count, quiet_since = -1, time.monotonic()
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            count = sum(self.received.values())
            if count != last_count:
                last_count, quiet_since = count, time.monotonic()
            elif time.monotonic() - quiet_since > 0.2:
                break

    def close(self) -> None:
        """Close the bag (footer, summary, metadata.yaml)."""
        super().close()
        self.writer.close()
        self.get_logger().info(f'bag closed: {self.bag_dir} ({self.writer.message_count} '
                               'messages)')

    def stats(self) -> dict:
        """Messages written per topic and the bag path."""
        stats = super().stats()
        stats.update({'bag_dir': str(self.bag_dir), 'written': self.writer.topic_counts(),
                      'closed': self.writer.closed})
        return stats


def main(args=None) -> None:
    """Run the recorder node."""
    raise SystemExit(run(Recorder, args))


if __name__ == '__main__':
    main()
