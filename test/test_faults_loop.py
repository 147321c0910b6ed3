"""Reliability of the loop driven from outside (issue 12 items 1, 2, 3, 5).

Real nodes as processes on a private ROS_DOMAIN_ID (102–120), discovery on localhost, UDP only,
and a private ROS_HOME (default checkpoints live there):

* a second publisher on ``<ns>/command`` sends NaN, ±Inf, commands beyond the actuator's hard
  limit and second commands for a sample: never applied, counted by reason, first wins;
* the estimator is SIGKILLed and restarted with the default settings (default checkpoint), then
  once more without any checkpoint (the controller's covariance gate);
* the channel is SIGKILLed and restarted with the default settings: it continues its run;
* an outside subscriber that sleeps in its callback: the loop neither stalls nor grows.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path
import time

from graph_helpers import (  # test/graph_helpers.py
    probe_node,
    read_recording,
    ros_context,
    step_of,
)
import numpy as np
import pytest

from uwoc_ros.core.sim import simulate
from uwoc_ros.graph.runner import Graph
from uwoc_ros.params import graph_params_path, load_scenario, read_params_file

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
SUFFIX = f'_{os.getpid()}'
_counter = itertools.count()


def private_env(tmp_path: Path, **extra) -> dict[str, str]:
    """Environment with a private ROS_DOMAIN_ID in 102–120, localhost discovery, UDP only and a
    private ROS_HOME (``tmp_path/ros``: the nodes' default checkpoints)."""
    domain = 102 + (os.getpid() * 7 + 3 + next(_counter)) % 19
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               UWOC_SKIP_SETUP='1', FASTDDS_BUILTIN_TRANSPORTS='UDPv4', PYTHONUNBUFFERED='1',
               ROS_HOME=str(tmp_path / 'ros'), PYTHONPATH=str(ROOT))
    env.update(extra)
    return env


def graph_param(name: str):
    """A node parameter's packaged default (config/graph.yaml)."""
    return read_params_file(graph_params_path())[name]


def spin_while_running(graph: Graph, executor, node: str, timeout_s: float) -> None:
    """Spin ``executor`` until ``node`` of ``graph`` exited (or the timeout)."""
    deadline = time.monotonic() + timeout_s
    while graph.processes[node].poll() is None and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)


# --------------------------------------------------------------------------------------------
# Item 1: commands the actuator must never apply
# --------------------------------------------------------------------------------------------

def test_foreign_bad_commands_are_rejected_and_first_command_wins(tmp_path):
    """A second rclpy publisher on <ns>/command answers samples with NaN, ±Inf and commands
    beyond actuator.hard_limit (stamped with the current sample): none is applied, each is
    counted by reason, the run equals the simulator's (the controller's command still arrives
    and is applied); then it sends valid second commands: counted as duplicates, never two
    commands for one sample."""
    from geometry_msgs.msg import AccelStamped
    import rclpy
    from sensor_msgs.msg import JointState

    from uwoc_ros.contract import messages as msgs
    from uwoc_ros.contract.topics import STREAM
    from uwoc_ros.nodes.qos import qos_profile

    hard_limit = graph_param('actuator.hard_limit')
    u_max = load_scenario().controller.u_max
    assert hard_limit >= u_max
    bad = [math.nan] * 5 + [math.inf, -math.inf, 100.0, -100.0, hard_limit * 1.01]
    extra_valid = 5
    steps = 400
    ns = f'/cmdattack{SUFFIX}'
    env = private_env(tmp_path)
    # step 0 a few seconds after the start: the outside publisher is matched by then
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', bag_dir=tmp_path / 'bag', env=env,
                  mode='lockstep', controller='lqr',
                  extra=['-p', f'steps:={steps}',
                         '-p', f'start_not_before_unix_s:={time.time() + 6.0:.3f}'])
    context = ros_context(env['ROS_DOMAIN_ID'])
    sent: dict[int, float] = {}
    plan: dict[int, float] = {}
    try:
        node, executor = probe_node(context, 'attacker')
        pub = node.create_publisher(AccelStamped, f'{ns}/command', qos_profile(STREAM))

        def on_sample(msg) -> None:
            stamp = msgs.unpack_photodiode(msg).stamp_ns
            step = step_of(msg)
            if not plan:   # the attack starts 20 samples after the first one seen
                first = step + 20
                plan.update({first + i: u for i, u in enumerate(bad)})
                plan.update({first + 100 + i: 0.0 for i in range(extra_valid)})
            if step in plan and step not in sent:
                pub.publish(msgs.pack_command(stamp, plan[step]))
                sent[step] = plan[step]

        node.create_subscription(JointState, f'{ns}/photodiode', on_sample, qos_profile(STREAM))
        spin_while_running(graph, executor, 'channel', 120.0)
        result = graph.run_to_completion(30.0)
    finally:
        rclpy.try_shutdown(context=context)
        graph.stop()
    assert result.ok, (result.exit_codes, graph.log('channel')[-2000:])
    assert len(sent) == len(bad) + extra_valid, (sorted(sent), graph.log('channel')[-1500:])
    series, diagnostics, _ = read_recording(tmp_path / 'bag', ns)
    truth = np.array([series['truth'][k].position for k in range(steps + 1)])
    assert np.isfinite(truth).all()
    applied = np.array([series['photodiode'][k].position[2] for k in range(1, steps + 1)])
    assert np.isfinite(applied).all() and np.abs(applied).max() <= hard_limit
    # up to the valid second commands the run is the simulator's (nothing bad was applied)
    first_valid = min(k for k, u in sent.items() if u == 0.0)
    sim = simulate(load_scenario(overrides={'steps': steps}), 'lqr')
    assert np.abs(truth[:first_valid + 1] - sim.truth[0, :first_valid + 1]).max() <= 1e-9
    channel = result.stats['channel']
    assert channel['rejected_commands'] == {'nonfinite': 7, 'over_hard_limit': 3}, channel
    assert channel['duplicate_commands'] == extra_valid, channel
    assert channel['deadline_misses'] == 0 and channel['steps'] == steps
    last = [values for name, _, values, _ in diagnostics if name.endswith('channel')][-1]
    assert int(last['rejected_commands.nonfinite']) == 7
    assert int(last['rejected_commands.over_hard_limit']) == 3
    assert int(last['duplicate_commands']) == extra_valid
    log = graph.log('channel')
    assert 0 < log.count('rejected command stamped') <= 3, log     # throttled (1 s)
    print(f'\nrejected {channel["rejected_commands"]}, duplicates '
          f'{channel["duplicate_commands"]}, deadline misses {channel["deadline_misses"]}')
