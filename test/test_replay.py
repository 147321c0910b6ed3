"""Replay: offline re-estimation from a bag, and publishing a bag onto ROS topics."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from uwoc_ros.analysis import reestimate
from uwoc_ros.core.sim import simulate
from uwoc_ros.graph import replay
from uwoc_ros.graph.sim_bag import write_simulation_bag
from uwoc_ros.params import load_scenario

STEPS = 300
DOMAIN_ID = 64  # private domain of this test file (61–70 are reserved for tests)


@pytest.fixture(scope='module')
def scenario():
    return load_scenario().with_overrides(steps=STEPS)


@pytest.fixture(scope='module')
def sim(scenario):
    return simulate(scenario, 'lqr', seeds=[3])


@pytest.fixture(scope='module')
def bag(tmp_path_factory, sim, scenario):
    return write_simulation_bag(tmp_path_factory.mktemp('replay') / 'run', sim, scenario)


def test_reestimate_same_parameters_reproduces_the_recording(bag, sim):
    report = reestimate.reestimate_bag(bag, overrides={'steps': STEPS})
    assert report['max_abs_difference'] == 0.0      # exact: the applied u as recorded (SI)
    np.testing.assert_array_equal(report['estimate'], sim.estimate[0])
    for key in ('tracking_rmse_x2', 'estimation_rmse_x2'):
        assert report['reestimated'][key] == pytest.approx(report['recorded'][key], abs=1e-12)


def test_reestimate_other_parameters_changes_the_estimate(bag, capsys):
    code = replay.main([str(bag), '--reestimate', '-p',
                        'estimator.measurement_noise_cov_diag=[0.01, 0.01]', '--window', '10:'])
    assert code == 0
    out = capsys.readouterr().out
    assert 'estimation_rmse_x2' in out and 're-estimated' in out
    report = reestimate.reestimate_bag(bag, overrides={
        'estimator.measurement_noise_cov_diag': [0.01, 0.01]})
    assert report['max_abs_difference'] > 1e-6
    assert np.isfinite(report['reestimated']['estimation_rmse_x2'])


def test_reestimate_params_file(bag, tmp_path):
    params = tmp_path / 'ekf.yaml'
    params.write_text('/**:\n  ros__parameters:\n    estimator:\n'
                      '      process_noise_cov_diag: [0.01, 0.01, 0.01]\n')
    report = reestimate.reestimate_bag(bag, [str(params)])
    assert report['scenario'].estimator.process_noise_cov_diag == (0.01, 0.01, 0.01)
    assert report['max_abs_difference'] > 1e-6


def test_reestimate_errors(bag, tmp_path, capsys):
    with pytest.raises(ValueError, match='name=value'):
        reestimate.parse_assignment('estimator.x')
    assert replay.main([str(bag), '--reestimate', '-p', 'estimator.nope=1']) == 2
    assert 'estimator.nope' in capsys.readouterr().err
    assert replay.main([str(tmp_path / 'missing'), '--reestimate']) == 2


def test_schedule_and_topic_selection():
    offsets = replay.replay_schedule([0, 10**8, 3 * 10**8], rate=2.0)
    np.testing.assert_allclose(offsets, [0.0, 0.05, 0.15])
    assert not replay.replay_schedule([0, 10**9], rate=0.0).any()
    topics = ['/pair1/estimate', '/pair1/transmitter/link', '/pair1/command']
    assert replay.select_topics(topics, ['estimate', 'transmitter/link']) == [
        '/pair1/estimate', '/pair1/transmitter/link']
    with pytest.raises(ValueError, match='topic truth'):
        replay.select_topics(topics, ['truth'])
    assert replay.message_class('sensor_msgs/msg/JointState').__name__ == 'JointState'
    assert replay.is_latched('- durability: transient_local\n  depth: 1\n')
    assert not replay.is_latched('- durability: volatile\n')
    assert not replay.is_latched('')
    assert replay.remap_topic('/pair1/estimate', [('/pair1', '/replay')]) == '/replay/estimate'
    assert replay.remap_topic('/pair10/estimate', [('pair1', 'x')]) == '/pair10/estimate'
    assert replay.parse_remap('/pair1:=/r') == ('/pair1', '/r')
    with pytest.raises(ValueError, match='FROM:=TO'):
        replay.parse_remap('/pair1')


def test_publish_in_order_on_a_private_domain(bag):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from uwoc_ros.bag.reader import read_bag

    expected = [m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec
                for m in read_bag(bag, ['/pair1/estimate'])]
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    received: list[int] = []
    try:
        node = rclpy.create_node('replay_test_listener', context=context)
        node.create_subscription(
            JointState, '/replayed/estimate',
            lambda m: received.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
        proc = subprocess.Popen(
            [sys.executable, '-m', 'uwoc_ros.graph.replay', str(bag), '--rate', '20',
             '--topics', 'estimate', '--wait-subscribers', '15', '--remap', '/pair1:=/replayed'],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline and len(received) < len(expected):
            executor.spin_once(timeout_sec=0.05)
            if proc.poll() is not None and len(received) < len(expected):
                for _ in range(20):
                    executor.spin_once(timeout_sec=0.05)
                break
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert received == expected


def _copy_bag(source, target, log_time=lambda ns: ns, topics=None):
    """A copy of a bag with other receive times (``log_time`` of the recorded one)."""
    from uwoc_ros.bag.reader import BagReader, bag_info
    from uwoc_ros.bag.writer import BagWriter

    info = bag_info(source)
    chosen = sorted(info.topics) if topics is None else topics
    with BagWriter(target) as writer:
        for name in chosen:
            writer.add_topic(name, info.topics[name].type_name)
        for message in BagReader(source).read_raw(chosen):
            writer.write(message.topic, message.data, log_time(message.log_time_ns))
    return target


def test_lockstep_bag_is_replayed_by_its_sim_clock(bag, scenario, tmp_path):
    """A lockstep graph receives its 300 steps in a few wall-clock seconds (here compressed 20
    times); replayed "at the recorded timing" it must take the simulated 300 × Δ = 30 s."""
    from uwoc_ros.bag.reader import BagReader, bag_info

    start = 10**9
    fast = _copy_bag(bag, tmp_path / 'fast', lambda ns: start + (ns - start) // 20)
    info = bag_info(fast)
    types = {t: v.type_name for t, v in info.topics.items()}
    messages = list(BagReader(fast).read_raw(sorted(info.topics)))
    steps, period = scenario.steps, scenario.sample_period_s
    by_sim = replay.message_schedule(fast, messages, 1.0, 'auto', list(info.topics), types)
    assert by_sim[-1] == pytest.approx(steps * period, abs=1e-9)
    assert np.all(np.diff(by_sim) >= 0)
    assert replay.message_schedule(fast, messages, 2.0, 'sim', list(info.topics),
                                   types)[-1] == pytest.approx(steps * period / 2)
    by_wall = replay.message_schedule(fast, messages, 1.0, 'wall', list(info.topics), types)
    assert by_wall[-1] < steps * period / 10
    no_clock = [t for t in info.topics if not t.endswith('/clock')]
    assert replay.message_schedule(fast, messages, 1.0, 'auto', no_clock, types)[-1] == (
        pytest.approx(by_wall[-1]))
    with pytest.raises(ValueError, match='needs a /clock'):
        replay.message_schedule(fast, messages, 1.0, 'sim', no_clock, types)
    text = replay.build_parser().format_help()
    assert '--timing' in text and 'recorded /clock' in text


def test_sim_clock_times():
    times = replay.sim_clock_times([5, 10, 11, 25, 31], clock_log_ns=[10, 20, 30],
                                   clock_ns=[100, 200, 300])
    assert list(times) == [100, 100, 100, 200, 300]


@pytest.mark.parametrize('rate', ['nan', 'inf', '-1'])
def test_replay_rejects_a_bad_rate(bag, rate, capsys):
    assert replay.main([str(bag), '--rate', rate]) == 2
    err = capsys.readouterr().err
    assert '--rate' in err and len(err.strip().splitlines()) == 1


def test_replay_of_an_empty_bag_is_an_error(bag, tmp_path, capsys):
    empty = _copy_bag(bag, tmp_path / 'empty', topics=[])
    assert replay.main([str(empty), '--rate', '0']) == 2
    assert 'no messages' in capsys.readouterr().err


def test_replay_namespace_selects_the_pair_exactly(bag, capsys):
    topics = ['/nest/estimate', '/nest/inner/estimate', '/nest/transmitter/link', '/estimate']
    assert replay.namespace_topics(topics, '/nest') == ['/nest/estimate',
                                                         '/nest/transmitter/link']
    assert replay.namespace_topics(topics, '/') == ['/estimate']
    assert replay.main([str(bag), '--rate', '0', '--namespace', '/other']) == 2
    err = capsys.readouterr().err
    assert '--namespace /other' in err and '/pair1' in err


def test_reestimate_override_errors_name_the_override(bag, capsys):
    """An error in a ``-p`` value names the override, not config/paper.yaml."""
    assert replay.main([str(bag), '--reestimate', '-p', 'steps=abc']) == 2
    err = capsys.readouterr().err
    assert "(in -p steps='abc')" in err and 'paper.yaml' not in err
