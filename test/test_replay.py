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
