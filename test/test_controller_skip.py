"""A real-time controller answers the newest estimate, not a backlog (issue 17 item 4).

A standalone controller in real time whose compute is slowed by the test hook
``UWOC_TEST_COMPUTE_DELAY_S`` is fed estimates by an in-test node (named ``channel``) faster
than it computes. Before: it answered every estimate in order, each later than the last (the
overload collapse of a 10 Hz loop at load >= 20: a queue of 1000 estimates that never
catches up). Now an estimate already superseded by a newer one in the controller's queue is
skipped (counted in its stats and on ``/diagnostics``, WARN), so each command answers the
newest estimate and the lag stays bounded by about one compute; an estimate whose sample the
channel has already replaced by the next one (older than a sample period on the channel's
time line) is skipped as late.
"""

from __future__ import annotations

import json
import time

from fault_helpers import SUFFIX, private_env  # test/fault_helpers.py
from graph_helpers import probe_node, ros_context  # test/graph_helpers.py
import numpy as np
import pytest

from uwoc_ros.contract import messages as msgs
from uwoc_ros.graph.runner import Graph

pytestmark = pytest.mark.graph

#: The test's sample period (s): long, so that a callback delayed by a loaded machine stays
#: far inside its deadline.
DT_S = 0.5
#: The compute delay of the test hook (s), and the burst's spacing: 4 estimates per compute.
DELAY_S = 0.2
BURST_S = 0.05
BURST = 24


def test_realtime_controller_answers_the_newest_estimate_and_counts_the_skipped(tmp_path):
    """A burst of estimates 4× faster than the controller computes: commands go to the newest
    estimate at each compute, the others are counted as superseded, the last one is answered,
    no answer lags its estimate by more than a few computes; an estimate already a period late
    is skipped (counted late); lockstep is untouched (test_graph's equality tests)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped
    import rclpy
    from sensor_msgs.msg import JointState

    from uwoc_ros.contract.topics import DIAGNOSTICS, STREAM
    from uwoc_ros.nodes.qos import qos_profile

    qos, ns = qos_profile(STREAM), f'/skip{SUFFIX}'
    env = private_env(UWOC_TEST_COMPUTE_DELAY_S=str(DELAY_S))
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', env=env, nodes=('controller',),
                  mode='realtime', controller='lqr', extra=[
                      '-p', 'expected_nodes:=[controller, estimator, channel]',
                      '-p', f'sample_period_s:={DT_S}',
                      '-p', 'stale_estimate_timeout_s:=60.0'])
    context = ros_context(env['ROS_DOMAIN_ID'])
    commands: list[tuple[int, float]] = []      # (stamp ns, receipt time.monotonic)
    health: list[msgs.Status] = []
    own = f'{ns.lstrip("/")}/controller: control'
    sent: dict[int, float] = {}                 # stamp ns -> publish time.monotonic
    try:
        node, executor = probe_node(context, 'channel', namespace=ns)
        pub = node.create_publisher(JointState, 'estimate', qos)
        node.create_subscription(AccelStamped, 'command', lambda m: commands.append((
            msgs.header_stamp_ns(m), time.monotonic())), qos)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS.name, lambda m: health.extend(
            s for s in msgs.unpack_statuses(m) if s.name == own), qos_profile(DIAGNOSTICS.qos))

        def spin(seconds: float) -> None:
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.005)

        def send(stamp_ns: int) -> None:
            pub.publish(msgs.pack_estimate(stamp_ns, (5.0, 0.05, 0.01), np.eye(3), DT_S))
            sent[stamp_ns] = time.monotonic()

        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and pub.get_subscription_count() < 1:
            executor.spin_once(timeout_sec=0.05)
        spin(1.0)
        send(time.time_ns())       # a first estimate, answered alone (the reference lag)
        spin(3 * DELAY_S + 0.5)
        assert len(commands) == 1, commands
        # the burst: stamped on the channel's time line (now), 4 per compute
        for _ in range(BURST):
            send(time.time_ns())
            spin(BURST_S)
        spin(4 * DELAY_S + 1.0)
        burst = sorted(sent)[1:]
        answered = [stamp for stamp, _ in commands[1:]]
        assert answered == sorted(set(answered)) and set(answered) <= set(burst), answered
        assert answered[-1] == burst[-1], 'the newest estimate is answered'
        # one compute per DELAY_S: about BURST_S / DELAY_S of the burst answered (load: fewer)
        assert len(answered) <= BURST // 2, (len(answered), BURST)
        lags = [receipt - sent[stamp] for stamp, receipt in commands[1:]]
        assert max(lags) < 3 * DELAY_S + DT_S, lags       # before: ~BURST * DELAY_S
        # a late estimate: its sample was replaced by the next one a period ago
        before = len(commands)
        send(time.time_ns() - int(3 * DT_S * 1e9))
        spin(3 * DELAY_S + 0.5)
        assert len(commands) == before, 'a late estimate is not answered'
        send(time.time_ns())
        spin(3 * DELAY_S + 0.5)
        assert len(commands) == before + 1, 'the next, on time, is'
        spin(2.5)                                          # /diagnostics at ~1 Hz
    finally:
        rclpy.try_shutdown(context=context)
        graph.stop()
    assert graph.poll() == {'controller': 0}
    superseded = BURST - len(answered)
    check_counts(graph.log('controller'), health, superseded, len(sent), len(commands))
    print(f'\nburst of {BURST}: answered {len(answered)}, skipped {superseded}; lags '
          f'{min(lags):.3f}-{max(lags):.3f} s (compute {DELAY_S} s)')


def check_counts(log: str, health: list, superseded: int, sent: int, commands: int) -> None:
    """The controller's stats, log and ``/diagnostics`` count the skipped estimates."""
    stats = json.loads(log.split('UWOC_STATS ', 1)[1].splitlines()[0])
    assert stats['skipped_superseded'] == superseded, stats
    assert stats['skipped_late'] == 1, stats
    assert stats['received']['estimate'] == sent
    assert stats['published']['command'] == commands
    assert 'skipped' in log                                # logged (throttled)
    warned = [s for s in health if s.level == 'warn' and 'skipped' in s.message]
    assert warned, [s.message for s in health]
    assert max(int(s.values['skipped_superseded']) for s in health) == superseded
