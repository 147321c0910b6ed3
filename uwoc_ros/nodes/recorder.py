"""Recorder node: every topic of the pair into a rosbag2 (MCAP) bag via ``BagWriter``.

Records ``/diagnostics`` (absolute, shared by every pair) keeping only the statuses of its
own robots (``robots``; by ``hardware_id``). Discovers the other topics periodically (every
``discovery_period_s``): each topic of the namespaces in ``namespaces`` (default ``['.']``:
the recorder's own, i.e. its pair's; the pair's ``clock`` included, remapped there) that has a
publisher is added to the bag with the publishers' offered QoS
(``get_publishers_info_by_topic``) and subscribed raw (``raw=True``: the CDR bytes are stored
as sent) with reliable, KEEP_ALL QoS, transient-local
when every publisher is (latched topics). Log time is the wall-clock time DDS received the
message (its ``received_timestamp``; the time it is written when DDS gives none), publish
time the publisher's source timestamp. Each change in the publishers a subscription has
matched is logged (``<topic>: matched N publisher(s)``) and given as ``matched.<topic>`` in
the ``bag`` status: on a volatile topic a sample is recorded only once this side has matched
its publisher (the publisher matching the recorder first is not enough). The channel waits
for this node's subscriptions before step 0, so nothing of the run is missed.

A topic is of namespace N when it is N/<name> or N/<node>/<name> for a node of the pair
(:data:`uwoc_ros.contract.topics.NODES`: ``controller/step``, ``transmitter/link``): matched
exactly, so a pair in ``/nest`` does not record ``/nest/inner/*`` and a pair in the root
namespace does not record the other pairs (:func:`in_namespaces`).

In real time the loop topics (``photodiode``, ``estimate``, ``command``) are subscribed from
a hidden node of their own (``_recorder_loop``) whose executor is not spun while the loop
works: their messages wait in the readers and are written when the step's ``truth`` arrives,
which the channel publishes half a sample period after the sample, once the loop is quiet
(their log time is still their reception time). The periodic work (the writer's flush
and ``metadata.yaml`` rewrite, discovery, the node's own ``/diagnostics``) runs there too,
each when it falls due before the next step's truth (:class:`~uwoc_ros.nodes.quiet.StepEnds`);
the timers take both over while no step runs. On a 2-core machine every wake-up of the
recorder while the loop's three processes hand a sample on delays that sample (issue 17 item
4, benchmarks/README.md). In lockstep there is no quiet moment and all of it runs as it comes.

On SIGINT/SIGTERM the node takes what is still queued, then closes the bag (summary, footer,
``metadata.yaml``). The writer uses small chunks and flushes every ``flush_interval_s``, so a
SIGKILL loses at most about that much. A recorder started again on the same ``bag_dir``
continues the bag as its next split file (``BagWriter(append=True)``: the killed file is
completed first), so the bag holds one run in several files.
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime
import os
from pathlib import Path, PurePosixPath
import time

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from uwoc_ros.bag.writer import BagWriter
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.nodes.base import UwocNode, run
from uwoc_ros.nodes.quiet import StepEnds
from uwoc_ros.nodes.stopping import take_queued


def default_bag_dir(namespace: str) -> Path:
    """``$ROS_HOME/bags/<namespace>_<date>``."""
    home = Path(os.environ.get('ROS_HOME', Path.home() / '.ros'))
    label = namespace.strip('/').replace('/', '_') or 'root'
    return home / 'bags' / f'{label}_{datetime.now():%Y%m%d_%H%M%S}'


#: Topics of the ROS graph itself, never a pair's (the root namespace has them).
GLOBAL_TOPICS = ('/rosout', '/parameter_events')


def resolve_namespaces(own: str, given: Iterable[str]) -> tuple[str, ...]:
    """Absolute namespaces from the ``namespaces`` parameter: absolute names as they are,
    relative ones under ``own`` (``'.'`` is ``own`` itself).

    Raises
    ------
    ValueError
        For an empty list or an empty name.
    """
    resolved = []
    for name in given:
        if not name or not name.strip():
            raise ValueError(f'namespaces: empty namespace name in {list(given)!r}')
        path = PurePosixPath(name if name.startswith('/') else f'{own.rstrip("/")}/{name}')
        parts = [part for part in path.parts if part not in ('/', '.')]
        resolved.append('/' + '/'.join(parts))
    if not resolved:
        raise ValueError("namespaces: empty list (give ['.'] for the recorder's own)")
    return tuple(dict.fromkeys(resolved))


def in_namespaces(topic: str, namespaces: Iterable[str]) -> bool:
    """Whether ``topic`` is N/<name> or N/<node>/<name> (a node of the pair) for some N."""
    if topic in GLOBAL_TOPICS:
        return False
    parent = PurePosixPath(topic).parent
    for namespace in namespaces:
        if str(parent) == namespace or (parent.name in topics.NODES
                                        and str(parent.parent) == namespace):
            return True
    return False


class Recorder(UwocNode):
    """Record the pair's topics."""

    def __init__(self) -> None:
        super().__init__('recorder')
        bag_dir = self.get_parameter('bag_dir').value
        self.bag_dir = Path(bag_dir) if bag_dir else default_bag_dir(self.get_namespace())
        self.namespaces = resolve_namespaces(self.get_namespace(),
                                             self.get_parameter('namespaces').value)
        try:
            self.writer = BagWriter(self.bag_dir,
                                    chunk_size=self.get_parameter('chunk_size').value,
                                    flush_interval_s=self.get_parameter('flush_interval_s').value,
                                    append=True)
        except OSError as error:   # a configuration error: one line, exit 2
            raise ValueError(f'bag_dir {self.bag_dir}: cannot write the bag there '
                             f'({error.strerror or error})') from None
        self.subscriptions_by_topic: dict[str, object] = {}
        self.matched: dict[str, int] = {}    # publishers matched per topic, by this recorder
        # tests only: a slow recorder (each message takes this long), to make it lag the run
        self.test_delay_s = float(os.environ.get('UWOC_TEST_WRITE_DELAY_S') or 0.0)
        ns = self.get_namespace()
        robots = self.get_parameter('robots').value
        self.robots = {r.strip() for r in robots.split(',') if r.strip()} if robots else {
            topics.default_robot(ns, role) for role in topics.ROLES}
        self.foreign_statuses = 0
        self.write_rate = self.frequency_check('messages written')
        continued = (f' (continued as split file {self.writer.file_name})'
                     if self.writer.split_index else '')
        self.get_logger().info(f'recording namespaces {", ".join(self.namespaces)} and the '
                               f'/diagnostics statuses of {", ".join(sorted(self.robots))} '
                               f'into {self.bag_dir}{continued}')
        # real time: the loop topics and the periodic work after each step's truth (module
        # docstring)
        self.step_ends = StepEnds()
        self.step_end_topics = (frozenset(f'{ns.rstrip("/")}/{topics.TRUTH.name}'
                                          for ns in self.namespaces)
                                if self.mode == 'realtime' else frozenset())
        self.loop_node = self.loop_executor = None
        self.loop_callbacks = 0
        if self.mode == 'realtime':
            self.loop_node = rclpy.create_node(
                topics.RECORDER_LOOP_NODE, namespace=self.get_namespace(),
                context=self.context, use_global_arguments=False, enable_rosout=False,
                start_parameter_services=False)
            self.loop_executor = SingleThreadedExecutor(context=self.context)
            self.loop_executor.add_node(self.loop_node)
        self.discovery_period_s = float(self.get_parameter('discovery_period_s').value)
        self._last_discovery = -float('inf')
        self.after_step_work = {'flush': 0, 'metadata': 0, 'discovery': 0, 'diagnostics': 0}
        self.subscribe_diagnostics()   # at once: the nodes publish health once it is matched
        self.when_active(self.discover)
        self.create_timer(self.discovery_period_s, self._discovery_timer,
                          clock=self.steady_clock)

    def _discovery_timer(self) -> None:
        """Discover and take the loop topics, unless a running loop's next step end will
        (:meth:`after_step`)."""
        if not self.step_ends.running(time.monotonic()):
            self.take_loop_topics()
            self.discover()

    def take_loop_topics(self) -> int:
        """Write what the loop topics' readers hold (real time); the callbacks run."""
        if self.loop_executor is None:
            return 0
        first = self.loop_callbacks
        while True:
            before = self.loop_callbacks
            self.loop_executor.spin_once(timeout_sec=0.0)
            if self.loop_callbacks == before:
                return self.loop_callbacks - first

    def _health_timer(self) -> None:
        """While a real-time loop runs, the recorder's ``/diagnostics`` wait for the next
        step end (:meth:`after_step`); at once otherwise."""
        if self.step_ends.running(time.monotonic()) and not self._health_due:
            self._health_due = True
            return
        self._health_due = False
        self.publish_health()

    def after_step(self) -> None:
        """A step's truth arrived (real time): the loop is quiet until its next sample, so
        the loop topics are taken, and the writer's intervals, discovery and a pending health
        update applied, each counted due when it falls due before the next truth."""
        self.take_loop_topics()
        now = time.monotonic()
        early_s = self.step_ends.ended(now)
        if early_s is None:
            return
        flushed, rewritten = self.writer.housekeep(early_s=early_s)
        self.after_step_work['flush'] += flushed
        self.after_step_work['metadata'] += rewritten
        if now + early_s - self._last_discovery >= self.discovery_period_s:
            self.after_step_work['discovery'] += 1
            self.discover()
        if self._health_due:
            self._health_due = False
            self.after_step_work['diagnostics'] += 1
            self.publish_health()

    def discover(self) -> None:
        """Subscribe to every new topic of the namespace that has a publisher (once active)."""
        if not self.lifecycle_active:
            return
        self._last_discovery = time.monotonic()
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic or topic == topics.DIAGNOSTICS.name \
                    or not in_namespaces(topic, self.namespaces):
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
            path = PurePosixPath(topic)
            owner = (self.loop_node if self.loop_node is not None
                     and path.name in topics.LOOP_TOPICS and str(path.parent) in self.namespaces
                     else self)
            self.subscriptions_by_topic[topic] = owner.create_subscription(
                msg_type, topic, self._writer_callback(topic, owner is not self), qos, raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    matched=self._matched_callback(topic)))
            self.received[topic] = 0
            self.matched.setdefault(topic, 0)
            self.get_logger().info(f'recording {topic} [{type_name}]'
                                   f'{" (latched)" if latched else ""}')

    def _matched_callback(self, topic: str):
        def matched(info) -> None:
            self.loop_callbacks += 1
            self.matched[topic] = info.current_count
            self.get_logger().info(f'{topic}: matched {info.current_count} publisher(s) '
                                   f'({info.total_count} so far)')
        return matched

    def _writer_callback(self, topic: str, loop: bool = False):
        step_end = topic in self.step_end_topics

        def write(data: bytes, info: dict) -> None:
            if step_end:
                self.after_step()       # the loop topics first: they were received before
            self.received[topic] += 1
            self.loop_callbacks += loop
            if self.test_delay_s:
                time.sleep(self.test_delay_s)
            self.write_rate.tick()
            self.writer.write(topic, data, info.get('received_timestamp') or time.time_ns(),
                              info.get('source_timestamp'))
        return write

    def subscribe_diagnostics(self) -> None:
        """``/diagnostics`` (shared by every pair): only the statuses of this recorder's
        robots (by ``hardware_id``) go into the bag; an array of other robots only is skipped,
        a mixed one is written with the foreign statuses left out (counted)."""
        name = topics.DIAGNOSTICS.name
        msg_type = msgs.message_class(topics.DIAGNOSTICS.type_name)
        self.writer.add_topic(name, topics.DIAGNOSTICS.type_name)
        self.received[name] = 0
        from rclpy.serialization import deserialize_message, serialize_message

        def write(data: bytes, info: dict) -> None:
            msg = deserialize_message(data, msg_type)
            keep = [status for status in msg.status if status.hardware_id in self.robots]
            self.foreign_statuses += len(msg.status) - len(keep)
            if not keep:
                return
            if len(keep) < len(msg.status):
                msg.status = keep
                data = serialize_message(msg)
            self.received[name] += 1
            self.write_rate.tick()
            self.writer.write(name, data, time.time_ns(), info.get('source_timestamp'))

        self.subscriptions_by_topic[name] = self.create_subscription(
            msg_type, name, write, QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                              reliability=ReliabilityPolicy.RELIABLE,
                                              durability=DurabilityPolicy.VOLATILE), raw=True)

    def health_state(self) -> tuple[bool, str]:
        """Messages are expected once the first arrived (the pair's statuses come at least
        once a second), until the bag is closed."""
        if self.writer.closed:
            return False, f'bag closed: {self.bag_dir}'
        if self.write_rate.count == 0:
            return False, 'waiting for the first message'
        return True, ''

    def node_status(self) -> list[msgs.Status]:
        """``<node>: bag``: messages written so far, per topic (OK while the bag is open)."""
        counts = self.writer.topic_counts()
        values = {f'written.{topic}': count for topic, count in counts.items()}
        values.update({f'matched.{topic}': count for topic, count in self.matched.items()})
        values['bag_dir'] = str(self.bag_dir)
        values['foreign_statuses_skipped'] = self.foreign_statuses
        values.update({f'after_step.{work}': count
                       for work, count in self.after_step_work.items()})
        values['published.diagnostics'] = self.published['diagnostics'] + 1
        if self.writer.closed:
            return [self.status('bag', 'ok', f'bag closed: {self.bag_dir}', values)]
        return [self.status('bag', 'ok', f'recording: {sum(counts.values())} messages of '
                            f'{len(counts)} topics in {self.bag_dir}', values)]

    def drain(self, timeout_s: float | None = None) -> None:
        """Take every message still queued (until none arrives for 0.5 s, at most
        :data:`topics.RECORDER_DRAIN_S`), then close; logs how many it took."""
        self.heartbeat_timer.cancel()
        self.diagnostics_timer.cancel()
        started = time.monotonic()
        taken = self.take_loop_topics()
        taken += take_queued(_Both(self.executor, self), lambda: sum(self.received.values()),
                             quiet_s=0.5, max_s=topics.RECORDER_DRAIN_S)
        elapsed = time.monotonic() - started
        if elapsed >= topics.RECORDER_DRAIN_S:
            self.get_logger().warning(f'stopping: still receiving after {elapsed:.1f} s '
                                      f'({taken} queued message(s) taken); closing the bag')
        elif taken:
            self.get_logger().info(f'stopping: {taken} queued message(s) taken in '
                                   f'{elapsed:.1f} s')

    def close(self) -> None:
        """Close the bag (footer, summary, metadata.yaml)."""
        super().close()
        if self.loop_executor is not None:
            self.loop_executor.shutdown()
            self.loop_node.destroy_node()
            self.loop_executor = None
        self.writer.close()
        self.get_logger().info(f'bag closed: {self.bag_dir} ({self.writer.message_count} '
                               'messages)')

    def stats(self) -> dict:
        """Messages written per topic and the bag path."""
        stats = super().stats()
        stats.update({'bag_dir': str(self.bag_dir), 'written': self.writer.topic_counts(),
                      'foreign_statuses_skipped': self.foreign_statuses,
                      'step_ends': self.step_ends.count, 'after_step': dict(self.after_step_work),
                      'closed': self.writer.closed})
        return stats


class _Both:
    """The recorder's two executors as one for :func:`take_queued`: the loop topics' readers
    are emptied before each wait of the main executor."""

    def __init__(self, executor, recorder: Recorder) -> None:
        self.executor, self.recorder = executor, recorder

    def spin_once(self, timeout_sec: float) -> None:
        self.recorder.take_loop_topics()
        if self.executor is not None:
            self.executor.spin_once(timeout_sec=timeout_sec)


def main(args=None) -> None:
    """Run the recorder node."""
    raise SystemExit(run(Recorder, args))


if __name__ == '__main__':
    main()
