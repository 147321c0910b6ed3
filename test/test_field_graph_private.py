"""A private field graph (``run_field_graph(private=True)``, the main job's and the sweep's
graph checks): its fixed namespaces (``/world``, ``/robot_a``, ``/robot_b``) are not reachable
from another process on the same host and ROS domain.

Without it two field graphs on one domain exchange messages (measured: two concurrent
200-sample runs recorded 18487 messages each instead of 3620). Here an intruder process on the
test's domain (discovery on localhost, like every node) publishes commands on
``/robot_a/command``; a probe on the same domain receives them first (so the intruder is
discoverable), then the private graph runs: it records exactly one message per topic and
sample, and equals the in-process loop.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from uwoc_ros.contract import field_topics as ft
from uwoc_ros.params import config_dir

pytestmark = pytest.mark.graph

FIELD = str(config_dir() / 'field.yaml')
INTRUDER = """
import sys, time
import rclpy
from uwoc_ros.contract import field_messages as fm
from uwoc_ros.contract import field_topics as ft
from uwoc_ros.contract.messages import message_class
from uwoc_ros.nodes.qos import qos_profile
rclpy.init()
node = rclpy.create_node('intruder')
pub = node.create_publisher(message_class(ft.COMMAND.type_name), '/robot_a/command',
                            qos_profile(ft.COMMAND.qos))
print('ready', flush=True)
k = 0
while rclpy.ok():
    msg = fm.pack_command(1_000_000_000 + (k % 40) * 100_000_000, [300.0, -300.0], [0.0, 0.0])
    pub.publish(msg)
    k += 1
    rclpy.spin_once(node, timeout_sec=0.005)
"""
#: Longest wait for the probe to hear the intruder [s] (discovery ~0.4 s when idle).
HEAR_TIMEOUT_S = 60.0


def _hear_intruder(domain: int) -> int:
    """Messages a localhost probe on ``domain`` received from the intruder (waits for one)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from uwoc_ros.contract.messages import message_class
    from uwoc_ros.nodes.qos import qos_profile

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    heard = []
    try:
        node = rclpy.create_node('probe', context=context)
        node.create_subscription(message_class(ft.COMMAND.type_name), '/robot_a/command',
                                 heard.append, qos_profile(ft.COMMAND.qos))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + HEAR_TIMEOUT_S
        while not heard and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return len(heard)


def test_a_private_field_graph_takes_nothing_from_another_process(tmp_path, ros_domain_id):
    from uwoc_ros.analysis.field_bag import record_difference, record_from_bag
    from uwoc_ros.analysis.field_sim import load_field_config
    from uwoc_ros.core.control.agent_pairs import make_agent_pair
    from uwoc_ros.core.field_loop import run_field
    from uwoc_ros.graph.field_graph import run_field_graph
    from uwoc_ros.params import load_params

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    intruder = subprocess.Popen([sys.executable, '-c', INTRUDER], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert intruder.stdout.readline().strip() == 'ready'
        assert _hear_intruder(ros_domain_id) > 0      # the intruder is discoverable
        steps = 30
        bag = tmp_path / 'bag'
        result = run_field_graph([FIELD], 'oracle', steps, 0, 'lockstep', bag, 300.0,
                                 domain_id=ros_domain_id, private=True)
        assert intruder.poll() is None                 # it published throughout
    finally:
        intruder.terminate()
        intruder.wait(timeout=30)
    assert result.complete, (result.stats, result.missing)
    once = set(ft.GIMBAL_LIMITS.full_names())
    expected = {name: 1 if name in once else steps + 1 for name, _ in ft.recorded_topics()}
    assert result.stats['recorder']['received'] == expected
    config, waypoints = load_field_config(load_params([FIELD]), [FIELD])
    reference = run_field(config, make_agent_pair('oracle', config), [0], steps,
                          waypoints=waypoints)
    assert record_difference(record_from_bag(bag, config, 'oracle'), reference) == 0.0


def test_a_private_graph_runs_in_one_process_only():
    from uwoc_ros.graph.field_graph import run_field_graph

    with pytest.raises(ValueError, match='one process'):
        run_field_graph([FIELD], 'oracle', 5, processes=True, private=True)
