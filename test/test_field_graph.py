"""The two-robot field graph (issue 14 item 8): one world node, per robot (/robot_a, /robot_b)
its estimator, controller and LED driver, and the recorder, in one process (graph/field_graph.py).

* lockstep graph = the in-process loop (core/field_loop.py) to 1e-9 (relative), sample by
  sample, on field.yaml with a truth-fed agent that also talks to the other robot, and on
  tan.yaml with our scanning agent (its messages carry its scan schedule);
* what a robot receives is the other robot's LED frame of the sample before, only in samples
  whose link delivered (counted BER under the FEC limit), nothing otherwise;
* the bag opens in rosbags and the scorer's field table from it equals the in-process one;
* realtime: one sample per Δ of the wall clock, every sample recorded.

Each test runs its graph on its own ROS_DOMAIN_ID (the ``ros_domain_id`` fixture), discovery
on localhost. The agents are registered in this process, which is the graph's process.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwoc_ros.analysis.field_bag import record_from_bag
from uwoc_ros.contract import field_messages as fm
from uwoc_ros.contract import field_topics as ft
from uwoc_ros.contract.topics import DIAGNOSTICS
from uwoc_ros.core.control.agent_pairs import AGENT_PAIRS, AgentPair, make_agent_pair
from uwoc_ros.core.control.reference_agents import OracleAgent
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.field_scoring import score_field
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.params import config_dir, load_params

pytestmark = pytest.mark.graph

FIELD = str(config_dir() / 'field.yaml')
TAN = str(config_dir() / 'tan.yaml')
COUNTING = 'test_counting_oracle'
RECORD_ARRAYS = ('pointing_error_rad', 'scan_centre_error_rad', 'vd_v', 'gimbal_angle_rad',
                 'gimbal_accel_rad_per_s2', 'gimbal_limited', 'bit_errors', 'window_ber',
                 'delivered', 'mean_power_w', 'snr_db')


class CountingOracle(OracleAgent):
    """The oracle that tells the other robot its step and robot, and echoes what it got."""

    def __init__(self, robot: int, *args) -> None:
        super().__init__(*args)
        self.robot = robot

    def step(self, observation):
        action = super().step(observation)
        message = np.zeros_like(action.tx_message)
        message[:, 0] = observation.step + 1
        message[:, 1] = self.robot + 1
        message[:, 2] = observation.rx_message[:, 0]
        action.tx_message = message
        return action


def _counting_pair(config):
    return tuple(CountingOracle(i, config.sample_period_s, robot.gimbal.rate_limit_rad_per_s,
                                robot.gimbal.accel_limit_rad_per_s2, config.message_slots)
                 for i, robot in enumerate(config.robots))


@pytest.fixture
def counting_agent(monkeypatch) -> str:
    """The counting oracle registered for one test only (the registry is global: a pair left
    in it would join every later sweep and agent listing in the pytest process)."""
    assert COUNTING not in AGENT_PAIRS
    monkeypatch.setitem(AGENT_PAIRS, COUNTING,
                        AgentPair(COUNTING, 'test: the oracle, sending its step', _counting_pair))
    return COUNTING


def _expected_counts(steps: int) -> dict[str, int]:
    """Messages per recorded topic of a lockstep run of ``steps`` samples: one per sample, the
    latched gimbal limits once."""
    once = set(ft.GIMBAL_LIMITS.full_names())
    return {name: 1 if name in once else steps + 1 for name, _ in ft.recorded_topics()}


def _config(path: str):
    return field_config_from_params(load_params([path]), path)


def _run_graph(tmp_path, domain, path, agent, steps, run_index=0, mode='lockstep',
               processes=False):
    from uwoc_ros.graph.field_graph import run_field_graph

    bag = tmp_path / 'bag'
    result = run_field_graph([path], agent, steps, run_index, mode, bag, timeout_s=300.0,
                             domain_id=domain, processes=processes,
                             log_dir=tmp_path / 'logs')
    assert result.complete, (result.stats, result.missing)
    return result, bag


def _relative_difference(graph, reference) -> float:
    """Largest |graph − reference| / max(|reference|, tiny) over every recorded array."""
    worst = 0.0
    for name in RECORD_ARRAYS:
        a = np.asarray(getattr(graph, name), dtype=float)
        b = np.asarray(getattr(reference, name), dtype=float)
        assert a.shape == b.shape, name
        same = (a == b)
        scale = np.maximum(np.abs(b), np.finfo(float).tiny)
        diff = np.where(same, 0.0, np.abs(a - b) / scale)
        worst = max(worst, float(np.max(diff)))
    return worst


def _assert_equal_to_in_process(bag, path, agent, steps, run_index):
    config = _config(path)
    graph = record_from_bag(bag, config, agent)
    reference = run_field(config, make_agent_pair(agent, config), [run_index], steps)
    worst = _relative_difference(graph, reference)
    print(f'{agent} on {path}: largest relative difference graph vs in-process {worst:.3g}')
    assert worst <= 1e-9
    return config, graph, reference


def _frames(bag, topics):
    from uwoc_ros.bag.reader import read_bag

    series = {name: {} for name in topics}
    for topic, _, _, msg in read_bag(bag, list(topics)):
        series[topic][msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg
    return {name: [series[name][s] for s in sorted(series[name])] for name in topics}


def test_lockstep_field_graph_equals_in_process_and_messages_travel_only_by_the_link(
        tmp_path, ros_domain_id, counting_agent):
    """field.yaml, 40 samples (the link is down in the first samples: the oracle starts 10°
    off), run 3: every recorded figure equals the in-process loop's; robot i receives the
    other's LED frame of sample k − 1 at sample k exactly when that direction delivered."""
    steps, run_index = 40, 3
    _, bag = _run_graph(tmp_path, ros_domain_id, FIELD, COUNTING, steps, run_index)
    config, graph, reference = _assert_equal_to_in_process(bag, FIELD, COUNTING, steps,
                                                           run_index)
    assert score_field(graph, config.scoring) == score_field(reference, config.scoring)
    from uwoc_ros.analysis.field_bag import main as score_main

    assert score_main([str(bag), '--params', TAN]) == 2    # another Δ: refused, not scored
    topics = [*ft.PHOTODIODE.full_names(), *ft.LED.full_names()]
    frames = _frames(bag, topics)
    delivered = graph.delivered[:, :, 0]                                  # (N+1, direction)
    assert not delivered.all() and delivered.any()      # both cases occur in this run
    for i in (0, 1):
        photodiode, led = frames[topics[i]], frames[topics[2 + (1 - i)]]
        assert len(photodiode) == steps + 1 and len(led) == steps + 1
        for k in range(steps + 1):
            _, valid, slots = fm.unpack_photodiode(photodiode[k])
            incoming = delivered[k, 1 - i] and k > 0
            assert valid == incoming, (i, k)
            sent = fm.values_of(led[k - 1]) if k > 0 else np.zeros_like(slots)
            np.testing.assert_array_equal(slots, sent if incoming else np.zeros_like(slots))
            if incoming:
                assert slots[0] == k and slots[1] == 2 - i      # the other's step k − 1 + 1


def test_lockstep_scanning_agent_on_tan_equals_in_process_and_bag_opens_in_rosbags(
        tmp_path, ros_domain_id):
    """tan.yaml with our scanning agent (messages of 5 numbers, position mode), 30 samples:
    equal to the in-process loop; the bag is a rosbag2 bag that rosbags' AnyReader reads."""
    from rosbags.highlevel import AnyReader

    from uwoc_ros.bag.reader import read_bag

    steps = 30
    result, bag = _run_graph(tmp_path, ros_domain_id, TAN, 'scanning', steps)
    _assert_equal_to_in_process(bag, TAN, 'scanning', steps, 0)
    with AnyReader([bag]) as reader:
        counts = {c.topic: 0 for c in reader.connections}
        for connection, _, raw in reader.messages():
            counts[connection.topic] += 1
            reader.deserialize(raw, connection.msgtype)
    expected = _expected_counts(steps)
    diagnostics = counts.pop(DIAGNOSTICS.name)       # health at 1 Hz: as many as came
    assert counts == expected
    assert diagnostics == result.stats['recorder']['diagnostics']
    limits = [fm.values_of(msg)
              for _, _, _, msg in read_bag(bag, [ft.GIMBAL_LIMITS.full_names()[0]])]
    gimbal = _config(TAN).robots[0].gimbal
    assert len(limits) == 1 and list(limits[0][4:6]) == list(gimbal.rate_limit_rad_per_s)
    assert result.recorded == sum(expected.values())


@pytest.mark.slow
def test_lockstep_field_graph_as_processes_equals_in_process(tmp_path, ros_domain_id):
    """--processes (every node its own process, on this test's ROS_DOMAIN_ID): the oracle on
    field.yaml, run 1, equals the in-process loop; every node exits 0 and every message of
    every topic is in the bag."""
    steps = 20
    result, bag = _run_graph(tmp_path, ros_domain_id, FIELD, 'oracle', steps, run_index=1,
                             processes=True)
    _assert_equal_to_in_process(bag, FIELD, 'oracle', steps, 1)
    assert result.recorded == sum(_expected_counts(steps).values())
    assert result.stats['robot_b/transmitter']['frames'] == steps + 1


def test_realtime_field_graph_one_sample_per_period(tmp_path, ros_domain_id):
    """realtime: N samples take at least N Δ of the wall clock; every sample of every topic
    is in the bag and the scorer reads it."""
    steps = 20
    result, bag = _run_graph(tmp_path, ros_domain_id, FIELD, 'oracle', steps, mode='realtime')
    config = _config(FIELD)
    world = result.stats['world']
    assert world['steps'] == steps
    assert world['run_wall_s'] >= 0.9 * steps * config.sample_period_s
    record = record_from_bag(bag, config, 'oracle')
    assert record.samples == steps + 1
    scores = score_field(record, config.scoring)
    assert 0.0 <= scores['availability_both'] <= 1.0
    assert not math.isnan(scores['error_a_mean_deg'])


@pytest.mark.parametrize('argv, says', [
    (['--agent', 'nope'], "unknown agent 'nope'"),
    (['--agent', 'scanning'], "agent 'scanning' does not apply"),
    (['--mode', 'lockstep', '--params', '/no/such/file.yaml'], '/no/such/file.yaml'),
], ids=['unknown-agent', 'agent-not-for-scenario', 'missing-params-file'])
def test_field_graph_bad_input_one_line_exit_2(tmp_path, ros_domain_id, capsys, argv, says):
    """A bad agent or scenario: one line naming it, exit 2, no bag left behind."""
    from uwoc_ros.graph.field_graph import main

    assert main([*argv, '--bag', str(tmp_path / 'bag')]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count('\n') == 1, err
    assert not (tmp_path / 'bag').exists()


def test_graph_script_world_field_prints_the_field_table_from_the_bag(tmp_path, ros_domain_id):
    """``scripts/graph.sh --world field`` (the DoD's one script): the graph runs, its bag is
    complete, and the field table scored from the bag is printed (exit 0)."""
    import os
    from pathlib import Path
    import subprocess

    root = Path(__file__).resolve().parents[1]
    bag = tmp_path / 'bag'
    env = dict(os.environ, UWOC_SKIP_SETUP='1')
    done = subprocess.run(['bash', str(root / 'scripts' / 'graph.sh'), '--world', 'field',
                           '--steps', '10', '--bag', str(bag)], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    out = done.stdout
    assert 'field graph (lockstep, one process, agent oracle): 10 of 10 samples' in out, out
    assert f'bag: {bag}' in out and 'availability both, after lock' in out, out
    assert f'{sum(_expected_counts(10).values())} messages recorded' in out, out


def test_lockstep_world_alone_gives_up_after_start_timeout(ros_domain_id):
    """A lockstep world whose robots never come: after start_timeout_s it gives up (finished,
    not done, no sample sent) instead of waiting for ever."""
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from uwoc_ros.graph.field_graph import node_parameters
    from uwoc_ros.nodes.world import WorldNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        world = WorldNode(context=context, parameter_overrides=[
            *node_parameters([FIELD], 'oracle', 5, 0, 'lockstep', False),
            Parameter('start_timeout_s', Parameter.Type.DOUBLE, 0.5)])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(world)
        deadline = time.monotonic() + 30.0
        while not world.finished and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert world.finished and world.k == -1
        assert world.stats()['done'] is False
        world.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('path, agent', [(FIELD, 'oracle'), (TAN, 'scanning')])
def test_robot_nodes_subscribe_only_their_own_robot(ros_domain_id, path, agent):
    """No side channel: every subscription of a robot's nodes is in its own namespace, and
    only the oracle's estimator subscribes ``truth`` (checked once the graph runs)."""
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from uwoc_ros.graph.field_graph import build_nodes, node_parameters

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    nodes = {}
    try:
        nodes = build_nodes(context, node_parameters([path], agent, 3, 0, 'lockstep', False),
                            None)
        executor = SingleThreadedExecutor(context=context)
        for node in nodes.values():
            executor.add_node(node)
        deadline = time.monotonic() + 120.0
        while not nodes['world'].finished and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert nodes['world'].stats()['done']
        for label, node in nodes.items():
            if label == 'world':
                continue
            topics = sorted(sub.topic_name for sub in node.subscriptions)
            ns = node.get_namespace()
            assert topics and all(t.startswith(ns + '/') for t in topics), (label, topics)
            truth = f'{ns}/truth' in topics
            assert truth == (label.endswith('estimator') and agent == 'oracle'), (label, topics)
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_field_recorder_namespaces_match_exactly():
    """The recorder's topics: /clock and <ns>/<name> of its namespaces, nothing deeper or
    of another namespace."""
    from uwoc_ros.nodes.field_recorder import in_namespaces

    given = ['/robot_a', '/world/']
    assert in_namespaces('/clock', given)
    assert in_namespaces('/robot_a/photodiode', given)
    assert in_namespaces('/world/link', given)
    assert not in_namespaces('/robot_b/photodiode', given)
    assert not in_namespaces('/robot_a/inner/photodiode', given)
    assert not in_namespaces('/robot_ab/photodiode', given)
    recorded = [name for name, _ in ft.recorded_topics() if in_namespaces(name, given)]
    per_robot = [topic for topic in ft.FIELD_TOPICS if topic.per_robot and topic.name[0] != '/']
    assert sorted(recorded) == sorted(['/clock', '/world/link',
                                       *(f'/robot_a/{topic.name}' for topic in per_robot)])


def test_realtime_world_takes_the_newest_complete_answer():
    """Realtime: the newest sample answered by both a command and a frame is applied, older
    complete answers are dropped, half answers wait, and a sample without a complete answer
    is late."""
    from uwoc_ros.nodes.world import newest_answer

    commands = {3: 'c3', 4: 'c4', 5: 'c5', 7: 'c7'}
    frames = {3: 'f3', 5: 'f5', 6: 'f6'}
    assert newest_answer(commands, frames, 5) == (5, [3], False)
    assert newest_answer(commands, frames, 6) == (5, [3], True)     # 6 has no command yet
    assert newest_answer({}, frames, 0) == (None, [], True)
    assert newest_answer({0: 'c'}, {0: 'f'}, 0) == (0, [], False)
