"""Recorder of the field graph: every topic of the namespaces it is given into one rosbag2
(MCAP) bag (:class:`uwoc_ros.bag.writer.BagWriter`).

Parameters (besides :mod:`uwoc_ros.nodes.field_common`'s): ``bag_dir`` (string, required: a
new or empty directory) and ``namespaces`` (string array, default ``/world``, ``/robot_a``,
``/robot_b``; ``/clock`` is always recorded). The topics are those of the field contract
(:func:`uwoc_ros.contract.field_topics.recorded_topics`) under these namespaces, subscribed
raw (the CDR bytes as sent) with reliable, KEEP_ALL QoS before the world starts, so nothing
of the run is missed. Log time: the wall-clock receive time. The bag's ``metadata.yaml``
stores the run's scenario (the merged parameters of ``params_files``), agent, run index,
steps and mode as ``custom_data`` (:mod:`uwoc_ros.bag.field_metadata`), so that the bag
scores on its own.

``/diagnostics`` (absolute, shared by everything on the domain; the field nodes publish their
statuses there each ``diagnostics_period_s``, :mod:`uwoc_ros.nodes.field_health`) is recorded
too, as the paper graph's recorder records it: only the statuses whose ``hardware_id`` is one
of the recorded namespaces (``world``, ``robot_a``, ``robot_b``); an array of others only is
skipped, a mixed one written without the foreign statuses (counted:
``foreign_statuses_skipped``). It is subscribed at once, reliable KEEP_ALL, and not counted
in :meth:`FieldRecorder.total` (the run's sampled messages, which the graph waits on).
"""

from __future__ import annotations

from pathlib import Path
import time

from uwoc_ros.bag.field_metadata import field_custom_data
from uwoc_ros.bag.writer import BagWriter
from uwoc_ros.contract import field_topics as ft
from uwoc_ros.contract.messages import message_class
from uwoc_ros.contract.topics import DIAGNOSTICS
from uwoc_ros.nodes.field_common import FieldNode, scenario_files
from uwoc_ros.nodes.qos import qos_profile
from uwoc_ros.params import load_params


def own_statuses(msg, hardware_ids) -> int:
    """Drop the statuses of a ``DiagnosticArray`` whose ``hardware_id`` is not one of
    ``hardware_ids`` (in place); how many were dropped."""
    keep = [status for status in msg.status if status.hardware_id in hardware_ids]
    dropped = len(msg.status) - len(keep)
    if dropped:
        msg.status = keep
    return dropped


def in_namespaces(topic: str, namespaces: list[str]) -> bool:
    """``topic`` is ``/clock`` or ``<ns>/<name>`` for one of ``namespaces``."""
    return topic == ft.FIELD_CLOCK.name or any(topic.rsplit('/', 1)[0] == ns.rstrip('/')
                                               for ns in namespaces)


class FieldRecorder(FieldNode):
    """Records the field graph (module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', namespace=ft.WORLD_NAMESPACE, **kwargs)
        bag_dir = self.params['bag_dir']
        if not bag_dir:
            raise ValueError(f'{self.get_fully_qualified_name()}: bag_dir is required')
        self.bag_dir = Path(bag_dir)
        namespaces = list(self.params['namespaces'])
        files = scenario_files(self.params['params_files'])
        self.writer = BagWriter(self.bag_dir, custom_data=field_custom_data(
            load_params(files), files, self.agent_name, self.params['run_index'],
            self.params['steps'], self.mode))
        self.received: dict[str, int] = {}
        self.subs = []
        for name, type_name in ft.recorded_topics():
            if not in_namespaces(name, namespaces):
                continue
            self.writer.add_topic(name, type_name)
            self.received[name] = 0
            self.subs.append(self.create_subscription(
                message_class(type_name), name, self._writer(name), qos_profile(ft.RECORD_QOS),
                raw=True))
        self.hardware_ids = {ns.strip('/') for ns in namespaces}
        self.diagnostics = 0
        self.foreign_statuses = 0
        self._subscribe_diagnostics()

    def _subscribe_diagnostics(self) -> None:
        """``/diagnostics``: the statuses of the recorded namespaces (module docstring)."""
        from rclpy.serialization import deserialize_message, serialize_message

        msg_type = message_class(DIAGNOSTICS.type_name)
        self.writer.add_topic(DIAGNOSTICS.name, DIAGNOSTICS.type_name)

        def write(data: bytes) -> None:
            msg = deserialize_message(data, msg_type)
            dropped = own_statuses(msg, self.hardware_ids)
            self.foreign_statuses += dropped
            if not msg.status:
                return
            self.diagnostics += 1
            self.writer.write(DIAGNOSTICS.name, serialize_message(msg) if dropped else data,
                              time.time_ns())

        self.subs.append(self.create_subscription(msg_type, DIAGNOSTICS.name, write,
                                                  qos_profile(ft.RECORD_QOS), raw=True))

    def _writer(self, topic: str):
        def write(data: bytes) -> None:
            self.received[topic] += 1
            self.writer.write(topic, data, time.time_ns())
        return write

    def total(self) -> int:
        """Messages of the run's topics recorded so far (``/diagnostics`` apart)."""
        return sum(self.received.values())

    def close(self) -> None:
        """Close the bag (summary, footer, ``metadata.yaml``)."""
        if not self.writer.closed:
            self.writer.close()

    def stats(self) -> dict:
        """Messages per topic and the bag."""
        return {'node': self.get_fully_qualified_name(), 'received': dict(self.received),
                'diagnostics': self.diagnostics,
                'foreign_statuses_skipped': self.foreign_statuses, 'bag_dir': str(self.bag_dir)}
