"""Health on /diagnostics (issue 13 item 4, issue 12 item 14): the diagnostic_updater-style
checks, and nodes built in-process (no graph) whose statuses and per-step figures are read
directly: two controller switches inside one step, an estimator that warns with a reason.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import CONTROLLER_STEP
from uwoc_ros.nodes.health import MAX_DELAY_S, FrequencyCheck, TimestampCheck

START_NS = 1_000_000_000
DT = 0.1
LEVELS = ('ok', 'warn', 'error')


def test_frequency_check_levels_and_messages():
    check = FrequencyCheck('n/channel: photodiode samples frequency', 'photodiode samples',
                           expected_hz=10.0)
    first = check.status(0.0, 'r', True, '')
    assert first.level == 'ok' and 'Actual frequency (Hz)' not in first.values  # not measured
    for _ in range(10):
        check.tick()
    met = check.status(1.0, 'r', True, '')
    assert met.level == 'ok' and 'desired frequency met' in met.message
    assert met.values['Actual frequency (Hz)'] == 10.0
    for _ in range(3):
        check.tick()
    low = check.status(2.0, 'r', True, '')     # 13 events in 2 s: 6.5 Hz < 9 Hz
    assert low.level == 'warn' and 'too low' in low.message
    for _ in range(100):
        check.tick()
    high = check.status(3.0, 'r', True, '')
    assert high.level == 'warn' and 'too high' in high.message
    for second in range(4, 10):                # a whole window without an event
        stalled = check.status(float(second), 'r', True, '')
    assert stalled.level == 'error' and stalled.message.startswith('no photodiode samples')
    idle = check.status(10.0, 'r', False, 'run complete')
    assert idle.level == 'ok' and idle.message == 'run complete' and idle.hardware_id == 'r'


def test_timestamp_check_levels_and_messages():
    check = TimestampCheck('n/estimator: photodiode timestamps', 'photodiode')
    assert check.status('r', True, '').level == 'warn'            # no data since the last
    check.tick(START_NS, START_NS + 50_000_000)
    good = check.status('r', True, '')
    assert good.level == 'ok' and 'reasonable' in good.message
    assert good.values['Latest timestamp delay (s)'] == pytest.approx(0.05)
    check.tick(START_NS, START_NS + int((MAX_DELAY_S + 1) * 1e9))
    late = check.status('r', True, '')
    assert late.level == 'error' and 'past' in late.message
    assert late.values['Late diagnostic update count'] == 1
    check.tick(START_NS + 2_000_000_000, START_NS)
    assert 'future' in check.status('r', True, '').message
    check.tick(0, START_NS)
    assert check.status('r', True, '').message.endswith('zero timestamp seen')
    # nothing non-finite: the delays are absent rather than NaN without data
    assert all(not isinstance(v, float) or math.isfinite(v)
               for v in check.status('r', False, 'idle').values.values())


@pytest.fixture
def ros(monkeypatch, tmp_path):
    """The default rclpy context on a private domain (nodes built in this process)."""
    import rclpy

    monkeypatch.setenv('ROS_HOME', str(tmp_path))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = 121 + os.getpid() % 60
    ns = f'/health_{os.getpid()}'

    def init(*extra: str) -> None:
        rclpy.init(args=['--ros-args', '-r', f'__ns:={ns}', *extra], domain_id=domain)

    yield init, ns
    rclpy.try_shutdown()


def capture(node) -> list[tuple[str, object]]:
    """Replace ``node.publish`` by a recorder of (key, message)."""
    published: list[tuple[str, object]] = []
    node.publish = lambda key, msg: published.append((key, msg))
    return published


def test_two_switches_inside_one_step_are_both_visible(ros):
    """lqr → pid → p between two estimates: ``controller/step`` counts 2 switches in that
    step, and the next health status names both (before: only the last was reported)."""
    from rclpy.parameter import Parameter

    from uwoc_ros.nodes.controller import ControllerNode

    init, ns = ros
    init('-p', 'expected_nodes:=[controller]', '-p', 'controller:=lqr')
    node = ControllerNode()
    try:
        published = capture(node)

        def command(k: int) -> dict[str, float]:
            node.on_estimate(msgs.pack_estimate(START_NS + k * int(DT * 1e9), (5.0, 0.1, 0.0),
                                                np.eye(3), DT))
            node.flush_deferred()
            steps = [m for key, m in published if key == 'step']
            return msgs.unpack_step(steps[-1], CONTROLLER_STEP, DT)

        assert command(0)['switches_in_step'] == 0
        for name in ('pid', 'p'):
            assert node.set_parameters([Parameter('controller', value=name)])[0].successful
        figures = command(1)
        assert figures['switches_in_step'] == 2 and figures['switches'] == 2
        assert command(2)['switches_in_step'] == 0
        [status] = node.node_status()
        assert status.name == f'{ns.lstrip("/")}/controller: control'
        assert status.values['switch.1'].startswith('lqr->pid')
        assert status.values['switch.2'].startswith('pid->p')
        assert 'lqr->pid' in status.message and 'pid->p' in status.message
        assert status.level == 'ok' and status.hardware_id == f'{ns.lstrip("/")}/receiver'
        assert 'switch.1' not in node.node_status()[0].values      # reported once
    finally:
        node.destroy_node()


def test_robot_parameter_names_frames_and_hardware_id(ros):
    """``robot:=robot_a``: frame_ids ``robot_a/<frame>`` (REP-105 style) on what the node
    publishes and ``hardware_id`` robot_a on its statuses."""
    from uwoc_ros.contract.topics import COMMAND
    from uwoc_ros.nodes.controller import ControllerNode

    init, _ = ros
    init('-p', 'expected_nodes:=[controller]', '-p', 'robot:=robot_a')
    node = ControllerNode()
    try:
        published = capture(node)
        node.on_estimate(msgs.pack_estimate(START_NS, (5.0, 0.1, 0.0), np.eye(3), DT))
        node.flush_deferred()
        frames = {key: m.header.frame_id for key, m in published}
        assert frames == {'command': 'robot_a/gimbal', 'step': 'robot_a/gimbal'}
        assert node.frame(COMMAND) == 'robot_a/gimbal'
        assert {s.hardware_id for s in node.node_status()} == {'robot_a'}
    finally:
        node.destroy_node()


def test_estimator_warns_with_its_reason_never_ok(ros):
    """A rejected sample: the estimator's next status is WARN and says how many and why; with
    no new rejection it is OK again (the totals in the message)."""
    from uwoc_ros.core.sim import simulate
    from uwoc_ros.nodes.estimator import Estimator
    from uwoc_ros.params import load_scenario

    init, ns = ros
    init('-p', 'expected_nodes:=[estimator]')
    node = Estimator()
    try:
        capture(node)
        sim = simulate(load_scenario(overrides={'steps': 5}), 'lqr')
        assert node.node_status()[0].level == 'ok'                # waiting: nothing expected
        for k in range(5):
            vd = math.nan if k == 3 else float(sim.vd[0, k])
            applied = float(sim.command[0, k - 1]) if k else math.nan
            node.on_photodiode(msgs.pack_photodiode(START_NS + k * int(DT * 1e9), vd,
                                                    float(sim.psi_rad[k]), applied, DT))
        [warn] = node.node_status()
        assert warn.level == 'warn' and warn.message != 'ok'
        assert '1 samples rejected' in warn.message and 'vd_nonfinite 1' in warn.message
        [calm] = node.node_status()
        assert calm.level == 'ok' and '1 so far' in calm.message
        statuses = [check.status(1.0, node.robot, True, '') if isinstance(check, FrequencyCheck)
                    else check.status(node.robot, True, '') for check in node.checks]
        assert {s.name.rsplit(': ', 1)[1] for s in statuses} == {
            'estimates frequency', 'photodiode timestamps'}
        assert all(s.level in LEVELS and s.message for s in statuses)
    finally:
        node.destroy_node()


@pytest.mark.graph
def test_recorder_keeps_the_statuses_of_its_own_robots(tmp_path):
    """``/diagnostics`` is shared by every pair: a recorder writes the statuses of its robots
    only (by hardware_id): a foreign array is skipped, a mixed one is written without the
    foreign statuses (counted)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from graph_helpers import probe_node, ros_context, spin_until  # test/graph_helpers.py
    import rclpy

    from uwoc_ros.bag.reader import read_bag
    from uwoc_ros.contract.topics import DIAGNOSTICS
    from uwoc_ros.graph.runner import Graph
    from uwoc_ros.nodes.qos import qos_profile

    ns = f'/diag_{os.getpid()}'
    own, foreign = f'{ns.lstrip("/")}/receiver', 'someone_else/receiver'
    env = dict(os.environ, ROS_DOMAIN_ID=str(121 + (os.getpid() + 7) % 60),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', UWOC_SKIP_SETUP='1')
    bag = tmp_path / 'bag'
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', bag_dir=bag, env=env,
                  nodes=('recorder',), mode='lockstep',
                  extra=['-p', 'expected_nodes:=[recorder]'])
    context = ros_context(env['ROS_DOMAIN_ID'])
    try:
        probe, executor = probe_node(context, 'probe')
        pub = probe.create_publisher(DiagnosticArray, DIAGNOSTICS.name,
                                     qos_profile(DIAGNOSTICS.qos))

        def recorder_subscribed() -> bool:
            return any(i.node_name == 'recorder' and i.node_namespace == ns
                       for i in probe.get_subscriptions_info_by_topic(DIAGNOSTICS.name))

        assert spin_until(executor, recorder_subscribed, 30.0), graph.log('recorder')
        spin_until(executor, lambda: False, 0.5)
        for statuses in ([('a: x', own)], [('b: x', foreign)], [('c: x', own), ('d: x', foreign)]):
            pub.publish(msgs.pack_statuses(START_NS, [
                msgs.Status(name, 'ok', 'fine', robot, {'k': 1}) for name, robot in statuses]))
        spin_until(executor, lambda: False, 1.5)
    finally:
        rclpy.try_shutdown(context=context)
        graph.stop()
    recorded = [(status.name, status.hardware_id)
                for topic, _, _, msg in read_bag(bag, topics=[DIAGNOSTICS.name])
                for status in msgs.unpack_statuses(msg)]
    probe_statuses = [item for item in recorded if item[0] in ('a: x', 'b: x', 'c: x', 'd: x')]
    assert probe_statuses == [('a: x', own), ('c: x', own)], recorded
    assert all(robot == own for _, robot in recorded), recorded
    assert graph.stats()['recorder']['foreign_statuses_skipped'] >= 2
