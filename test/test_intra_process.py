"""Intra-process delivery (uwoc_ros/nodes/intra_process.py) without a ROS graph.

A fake executor runs the manager's tasks one at a time, like rclpy's executors; fake nodes
resolve topic names under their namespace and record their DDS subscription callbacks.
"""

from __future__ import annotations

from collections import deque
from types import SimpleNamespace

import pytest

from uwoc_ros.nodes.intra_process import IntraProcessManager


class FakeExecutor:
    """Runs tasks in FIFO order when :meth:`run` is called."""

    def __init__(self) -> None:
        self.tasks: deque = deque()

    def create_task(self, fn, *args):
        self.tasks.append((fn, args))

    def run(self, limit: int = 1000) -> int:
        done = 0
        while self.tasks and done < limit:
            fn, args = self.tasks.popleft()
            fn(*args)
            done += 1
        return done


class FakeNode:
    def __init__(self, executor, namespace: str = '/pair1') -> None:
        self.executor = executor
        self.namespace = namespace
        self.dds_callbacks = {}

    def resolve_topic_name(self, name: str) -> str:
        return f'{self.namespace}/{name}'

    def create_subscription(self, msg_type, topic, callback, qos):
        self.dds_callbacks[topic] = callback
        return SimpleNamespace(topic=topic)


def message(sec: int, nanosec: int = 0, value: float = 0.0):
    return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=sec,
                                                                        nanosec=nanosec)),
                           value=value)


def test_local_delivery_runs_after_the_publisher_and_chains_in_one_task():
    executor = FakeExecutor()
    manager = IntraProcessManager(executor)
    events = []
    estimator, controller = FakeNode(executor), FakeNode(executor)
    dds_out = []

    def on_photodiode(msg):
        events.append(('estimator', msg.value))
        manager.publish('/pair1/estimate', message(msg.header.stamp.sec, value=msg.value * 2),
                        lambda m: dds_out.append(('estimate', m.value)))

    manager.subscribe(estimator, None, 'photodiode', on_photodiode, None)
    manager.subscribe(controller, None, 'estimate',
                      lambda msg: events.append(('controller', msg.value)), None)
    queued = manager.publish('/pair1/photodiode', message(1, value=1.5),
                             lambda m: dds_out.append(('photodiode', m.value)))
    assert queued == 1
    assert events == [] and dds_out == []        # nothing runs inside the publisher's call
    assert executor.run() == 1                   # one task: the whole chain
    assert events == [('estimator', 1.5), ('controller', 3.0)]
    assert dds_out == [('photodiode', 1.5), ('estimate', 3.0)]   # DDS after, in order
    assert manager.drains == 1


def test_dds_copy_of_a_local_delivery_is_dropped_and_a_remote_message_is_delivered():
    executor = FakeExecutor()
    manager = IntraProcessManager(executor)
    node = FakeNode(executor)
    got = []
    local = manager.subscribe(node, None, 'command', lambda msg: got.append(msg.value), None)
    dds_callback = node.dds_callbacks['command']
    sent = message(5, 100, value=0.25)
    manager.publish('/pair1/command', sent, lambda m: dds_callback(m))   # DDS loops back
    executor.run()
    assert got == [0.25]
    remote = message(6, 0, value=-0.5)     # from another process: only DDS
    dds_callback(remote)
    assert got == [0.25, -0.5]
    assert local.stats() == {'local_deliveries': 1, 'dds_messages': 2,
                             'dds_copies_dropped': 1}


def test_other_namespaces_and_topics_are_not_served():
    executor = FakeExecutor()
    manager = IntraProcessManager(executor)
    got = []
    manager.subscribe(FakeNode(executor, '/pair2'), None, 'photodiode', got.append, None)
    out = []
    assert manager.publish('/pair1/photodiode', message(1), out.append) == 0
    assert out and not executor.tasks      # published over DDS at once, nothing queued
    assert not manager.serves('truth') and manager.serves('photodiode')


def test_lockstep_chain_is_one_step_per_task():
    """A chain that never ends (lockstep) yields to the executor after one round."""
    executor = FakeExecutor()
    manager = IntraProcessManager(executor)
    node = FakeNode(executor)
    steps = []

    def on_photodiode(msg):
        steps.append(msg.header.stamp.sec)
        if len(steps) < 5:
            manager.publish('/pair1/photodiode', message(msg.header.stamp.sec + 1),
                            lambda m: None)

    manager.subscribe(node, None, 'photodiode', on_photodiode, None)
    manager.publish('/pair1/photodiode', message(0), lambda m: None)
    assert executor.run(limit=1) == 1 and steps == [0]
    assert len(executor.tasks) == 1          # the next step is a new task
    executor.run()
    assert steps == [0, 1, 2, 3, 4]


def test_exception_in_a_delivered_callback_is_kept_for_the_spin_loop():
    executor = FakeExecutor()
    manager = IntraProcessManager(executor)

    def broken(msg):
        raise RuntimeError('estimator failed')

    manager.subscribe(FakeNode(executor), None, 'photodiode', broken, None)
    out = []
    manager.publish('/pair1/photodiode', message(1), out.append)
    executor.run()                            # the task itself does not raise
    assert out                                # the DDS copy still went out
    with pytest.raises(RuntimeError, match='estimator failed'):
        manager.raise_pending()
    manager.raise_pending()                   # raised once


def test_publishes_outside_a_drain_go_out_at_once():
    executor = FakeExecutor()
    manager = IntraProcessManager(executor)
    out = []
    manager.publish_dds(out.append, 'diagnostics')
    assert out == ['diagnostics']
    manager.subscribe(FakeNode(executor), None, 'photodiode', lambda msg: None, None)
    manager.publish('/pair1/photodiode', message(1), out.append)
    manager.publish_dds(out.append, 'truth')          # while the drain is pending: waits
    assert out == ['diagnostics']
    executor.run()
    assert out[1:] == [out[1], 'truth'] and out[1].header.stamp.sec == 1
