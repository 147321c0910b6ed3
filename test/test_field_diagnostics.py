"""``/diagnostics`` of the field graph's nodes (issue 14 item 8, nodes/field_health.py): every
node publishes its statuses each ``diagnostics_period_s`` of the steady clock; the counters
in them are the node's.

The graph runs on its own ROS_DOMAIN_ID (the ``ros_domain_id`` fixture).
"""

from __future__ import annotations

import time

import pytest

from uwoc_ros.contract import field_topics as ft
from uwoc_ros.params import config_dir

pytestmark = pytest.mark.graph

FIELD = str(config_dir() / 'field.yaml')
PERIOD_S = 0.5



def _spin_to_the_end(context, nodes):
    """Spin ``nodes`` until the world has run its last sample, then for three diagnostics
    periods more (the updates after the last sample)."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    for node in nodes.values():
        executor.add_node(node)
    deadline = time.monotonic() + 300.0
    while not nodes['world'].finished and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    after = time.monotonic() + 3 * PERIOD_S
    while time.monotonic() < after:
        executor.spin_once(timeout_sec=0.05)

def _run_and_listen(ros_domain_id, steps: int, mode: str):
    """Run the graph (no recorder) with a /diagnostics listener; (nodes' stats, statuses by
    name: [(level, message, hardware_id, values)], arrays per node)."""
    import rclpy
    from rclpy.parameter import Parameter

    from uwoc_ros.contract.messages import message_class
    from uwoc_ros.contract.topics import DIAGNOSTICS
    from uwoc_ros.graph.field_graph import build_nodes, node_parameters
    from uwoc_ros.nodes.qos import qos_profile

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    nodes, statuses, arrays = {}, {}, {}

    def on_array(msg) -> None:
        names = {status.name.split(':')[0] for status in msg.status}
        for name in names:
            arrays[name] = arrays.get(name, 0) + 1
        for status in msg.status:
            statuses.setdefault(status.name, []).append(
                (status.level[0], status.message, status.hardware_id,
                 {kv.key: kv.value for kv in status.values}))

    try:
        listener = rclpy.create_node('diagnostics_listener', context=context)
        listener.create_subscription(message_class(DIAGNOSTICS.type_name), DIAGNOSTICS.name,
                                     on_array, qos_profile(DIAGNOSTICS.qos))
        overrides = [*node_parameters([FIELD], 'oracle', steps, 0, mode, False),
                     Parameter('diagnostics_period_s', Parameter.Type.DOUBLE, PERIOD_S)]
        nodes = build_nodes(context, overrides, None)
        nodes['listener'] = listener
        _spin_to_the_end(context, nodes)
        stats = {label: node.stats() for label, node in nodes.items() if label != 'listener'}
        return stats, statuses, arrays
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_field_nodes_publish_diagnostics_with_their_counters(ros_domain_id):
    """realtime, 40 samples of Δ = 0.1 s (4 s, 8 periods): every node's statuses arrive
    repeatedly with its namespace as hardware_id; after the run the world says so, and the
    last counters (controller steps, photodiode samples, late samples) are the nodes'."""
    steps = 40
    stats, statuses, arrays = _run_and_listen(ros_domain_id, steps, 'realtime')
    assert stats['world']['done'], stats['world']
    expected = {'world/world': ('samples frequency', 'late samples', 'link', 'parameters')}
    for ns in ft.ROBOT_NAMESPACES:
        robot = ns.strip('/')
        expected[f'{robot}/estimator'] = ('estimates frequency', 'message delivery')
        expected[f'{robot}/controller'] = ('commands frequency', 'controller steps')
        expected[f'{robot}/transmitter'] = ('LED frames frequency', 'parameters')
    for node, checks in expected.items():
        assert arrays.get(node, 0) >= 2, (node, arrays)
        for check in checks:
            name = f'{node}: {check}'
            assert name in statuses, (name, sorted(statuses))
            assert {s[2] for s in statuses[name]} == {node.split('/')[0]}, name
    assert statuses['world/world: samples frequency'][-1][1] == 'run complete'
    late = statuses['world/world: late samples'][-1][3]
    assert [int(late[f'{ns.strip("/")} late samples']) for ns in ft.ROBOT_NAMESPACES] \
        == stats['world']['late_samples']
    for ns in ft.ROBOT_NAMESPACES:
        robot = ns.strip('/')
        controller = statuses[f'{robot}/controller: controller steps'][-1][3]
        assert int(controller['Steps']) == stats[f'{robot}/controller']['commands']
        delivery = statuses[f'{robot}/estimator: message delivery'][-1][3]
        assert int(delivery['Samples']) == steps + 1
        assert 0 <= int(delivery['Frames received']) <= steps
        assert statuses[f'{robot}/transmitter: parameters'][-1][0] == 0     # OK: none refused


def test_the_field_recorder_records_the_graphs_diagnostics(tmp_path, ros_domain_id):
    """Issue 14 gap: /diagnostics is in the field bag. realtime, 30 samples (3 s, 6 periods of
    0.5 s): every node's statuses are in the bag, several arrays each, hardware_id its
    namespace; a probe on the domain publishes arrays mixing a status of robot_a and one of
    another robot: the bag holds the first without the second, the recorder counts each one
    left out, and nothing of another robot is written."""
    import rclpy
    from rclpy.parameter import Parameter

    from uwoc_ros.bag.reader import read_bag
    from uwoc_ros.contract.messages import Status, message_class, pack_statuses
    from uwoc_ros.contract.topics import DIAGNOSTICS
    from uwoc_ros.graph.field_graph import build_nodes, node_parameters
    from uwoc_ros.nodes.qos import qos_profile

    steps, bag = 30, tmp_path / 'bag'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    nodes = {}
    try:
        probe = rclpy.create_node('diagnostics_probe', context=context)
        publisher = probe.create_publisher(message_class(DIAGNOSTICS.type_name),
                                           DIAGNOSTICS.name, qos_profile(DIAGNOSTICS.qos))
        mixed = [Status('probe: mine', 'ok', 'of robot_a', 'robot_a', {}),
                 Status('probe: theirs', 'warn', 'of another robot', 'elsewhere', {})]
        probe.create_timer(0.2, lambda: publisher.publish(pack_statuses(0, mixed)))
        overrides = [*node_parameters([FIELD], 'oracle', steps, 0, 'realtime', True),
                     Parameter('diagnostics_period_s', Parameter.Type.DOUBLE, PERIOD_S)]
        nodes = build_nodes(context, overrides, bag)
        nodes['probe'] = probe
        _spin_to_the_end(context, nodes)
        stats = nodes['recorder'].stats()
        assert nodes['world'].stats()['done']
    finally:
        for node in nodes.values():
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    arrays, names = {}, []
    for _, _, _, msg in read_bag(bag, [DIAGNOSTICS.name]):
        assert msg.status
        for status in msg.status:
            assert status.hardware_id in ('world', 'robot_a', 'robot_b'), status
            names.append(status.name)
        for node in {status.name.split(':')[0] for status in msg.status}:
            arrays[node] = arrays.get(node, 0) + 1
    expected = ['world/world', *(f'{ns.strip("/")}/{node}' for ns in ft.ROBOT_NAMESPACES
                                 for node in ('estimator', 'controller', 'transmitter'))]
    for node in expected:
        assert arrays.get(node, 0) >= 2, (node, arrays)
    assert stats['diagnostics'] == sum(1 for _ in read_bag(bag, [DIAGNOSTICS.name]))
    assert 'probe: theirs' not in names
    assert 0 < names.count('probe: mine') == stats['foreign_statuses_skipped']
    # the run's own topics are complete beside it
    assert stats['received'][ft.TRUTH.full_names()[0]] == steps + 1
