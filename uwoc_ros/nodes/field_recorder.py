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
"""

from __future__ import annotations

from pathlib import Path
import time

from uwoc_ros.bag.field_metadata import field_custom_data
from uwoc_ros.bag.writer import BagWriter
from uwoc_ros.contract import field_topics as ft
from uwoc_ros.contract.messages import message_class
from uwoc_ros.nodes.field_common import FieldNode, scenario_files
from uwoc_ros.nodes.qos import qos_profile
from uwoc_ros.params import load_params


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

    def _writer(self, topic: str):
        def write(data: bytes) -> None:
            self.received[topic] += 1
            self.writer.write(topic, data, time.time_ns())
        return write

    def total(self) -> int:
        """Messages recorded so far."""
        return sum(self.received.values())

    def close(self) -> None:
        """Close the bag (summary, footer, ``metadata.yaml``)."""
        if not self.writer.closed:
            self.writer.close()

    def stats(self) -> dict:
        """Messages per topic and the bag."""
        return {'node': self.get_fully_qualified_name(), 'received': dict(self.received),
                'bag_dir': str(self.bag_dir)}
