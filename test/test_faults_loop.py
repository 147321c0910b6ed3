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

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from fault_helpers import private_env  # test/fault_helpers.py
from graph_helpers import (  # test/graph_helpers.py
    probe_node,
    read_recording,
    ros_context,
    spin_until,
    step_of,
    wait_for_graph_ready,
)
import numpy as np
import pytest

from uwoc_ros.core.sim import simulate
from uwoc_ros.graph.runner import Graph
from uwoc_ros.params import graph_params_path, load_scenario, read_params_file

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
SUFFIX = f'_{os.getpid()}'


def graph_param(name: str):
    """A node parameter's packaged default (config/graph.yaml)."""
    return read_params_file(graph_params_path())[name]


def sample_period() -> float:
    """Δ (s) of the packaged scenario: the contract's unit conversions (SI on the topics)."""
    return load_scenario().sample_period_s


def truth_state(msg, dt: float) -> np.ndarray:
    """x_k of a ``truth`` message in the paper's per-step units (x3 in rad/step)."""
    from uwoc_ros.contract import messages as msgs
    from uwoc_ros.contract.topics import TRUTH

    values = msgs.unpack_step(msg, TRUTH, dt)
    return np.array([values[name] for name in TRUTH.fields])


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

    hard_limit = graph_param('actuator.hard_limit')      # rad/step², as u_max
    u_max = load_scenario().controller.u_max
    dt = sample_period()
    assert hard_limit >= u_max
    bad = [math.nan] * 5 + [math.inf, -math.inf, 100.0, -100.0, hard_limit * 1.01]
    extra_valid = 5
    steps = 400
    ns = f'/cmdattack{SUFFIX}'
    env = private_env(tmp_path / 'ros', PYTHONPATH=str(ROOT))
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
            stamp = msgs.unpack_photodiode(msg, dt).stamp_ns
            step = step_of(msg)
            if not plan:   # the attack starts 20 samples after the first one seen
                first = step + 20
                plan.update({first + i: u for i, u in enumerate(bad)})
                plan.update({first + 100 + i: 0.0 for i in range(extra_valid)})
            if step in plan and step not in sent:
                pub.publish(msgs.pack_command(stamp, plan[step], dt))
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
    truth = np.array([truth_state(series['truth'][k], dt) for k in range(steps + 1)])
    assert np.isfinite(truth).all()
    applied = np.array([msgs.unpack_photodiode(series['photodiode'][k], dt).applied_command
                        for k in range(1, steps + 1)])        # rad/step²
    assert np.isfinite(applied).all() and np.abs(applied).max() <= hard_limit
    # up to the valid second commands the run is the simulator's (nothing bad was applied)
    first_valid = min(k for k, u in sent.items() if u == 0.0)
    sim = simulate(load_scenario(overrides={'steps': steps}), 'lqr')
    assert np.abs(truth[:first_valid + 1] - sim.truth[0, :first_valid + 1]).max() <= 1e-9
    channel = result.stats['channel']
    assert channel['rejected_commands'] == {'nonfinite': 7, 'over_hard_limit': 3}, channel
    assert channel['duplicate_commands'] == extra_valid, channel
    assert channel['deadline_misses'] == 0 and channel['steps'] == steps
    # the channel's last health status on /diagnostics (its final one: run complete)
    last = [values for name, _, values, _ in diagnostics if name == f'{ns[1:]}/channel: loop'][-1]
    assert int(last['step']) == steps
    assert int(last['rejected_commands.nonfinite']) == 7
    assert int(last['rejected_commands.over_hard_limit']) == 3
    assert int(last['duplicate_commands']) == extra_valid
    log = graph.log('channel')
    assert 0 < log.count('rejected command stamped') <= 3, log     # throttled (1 s)
    print(f'\nrejected {channel["rejected_commands"]}, duplicates '
          f'{channel["duplicate_commands"]}, deadline misses {channel["deadline_misses"]}')


def test_realtime_foreign_commands_never_override(tmp_path):
    """Real time (the channel steps on its timer with the command of the current sample): the
    same attack; nothing non-finite or beyond the hard limit is applied, rejections are counted
    exactly, and a second valid command for a sample never replaces the first (before, the
    latest one was taken): it is a duplicate, or late if its sample had gone without one."""
    from geometry_msgs.msg import AccelStamped
    import rclpy
    from sensor_msgs.msg import JointState

    from uwoc_ros.bag.reader import read_bag
    from uwoc_ros.contract import messages as msgs
    from uwoc_ros.contract.topics import STREAM
    from uwoc_ros.nodes.qos import qos_profile

    hard_limit = graph_param('actuator.hard_limit')      # rad/step²
    dt = sample_period()
    bad = [math.nan, math.inf, -math.inf, 100.0, hard_limit * 1.01]
    extra_valid, steps = 5, 120
    ns = f'/rtattack{SUFFIX}'
    env = private_env(tmp_path / 'ros', PYTHONPATH=str(ROOT))
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', bag_dir=tmp_path / 'bag', env=env,
                  mode='realtime', controller='lqr',
                  extra=['-p', f'steps:={steps}',
                         '-p', f'start_not_before_unix_s:={time.time() + 6.0:.3f}'])
    context = ros_context(env['ROS_DOMAIN_ID'])
    seen: list[int] = []
    sent: dict[int, float] = {}
    try:
        node, executor = probe_node(context, 'attacker')
        pub = node.create_publisher(AccelStamped, f'{ns}/command', qos_profile(STREAM))

        def on_sample(msg) -> None:
            stamp = msgs.unpack_photodiode(msg, dt).stamp_ns
            seen.append(stamp)
            index = len(seen) - 1 - 10          # from the 11th sample seen on
            plan = bad + [math.nan] * 20 + [0.0] * extra_valid
            if 0 <= index < len(plan) and (index < len(bad) or index >= len(bad) + 20):
                pub.publish(msgs.pack_command(stamp, plan[index], dt))
                sent[stamp] = plan[index]

        node.create_subscription(JointState, f'{ns}/photodiode', on_sample, qos_profile(STREAM))
        spin_while_running(graph, executor, 'channel', 120.0)
        result = graph.run_to_completion(30.0)
    finally:
        rclpy.try_shutdown(context=context)
        graph.stop()
    assert result.ok, (result.exit_codes, graph.log('channel')[-2000:])
    assert len(sent) == len(bad) + extra_valid, (len(sent), len(seen))
    truth, applied, unapplied = [], [], []
    first_stamp_ns = math.inf
    for topic, _, _, msg in read_bag(tmp_path / 'bag'):
        if topic == f'{ns}/truth':
            truth.append(msg.position)
        elif topic == f'{ns}/photodiode':
            sample = msgs.unpack_photodiode(msg, dt)            # u in rad/step²
            if math.isfinite(sample.applied_command):
                applied.append(sample.applied_command)
            else:
                unapplied.append(sample.stamp_ns)
            first_stamp_ns = min(first_stamp_ns, sample.stamp_ns)
    # only sample 0 has no applied command (the run's first sample in the bag: the attacker may
    # have matched the channel a few samples after the start on a loaded machine)
    assert unapplied == [first_stamp_ns], (unapplied, first_stamp_ns)
    assert len(truth) == steps + 1 and np.isfinite(np.array(truth)).all()
    assert len(applied) == steps and max(abs(u) for u in applied) <= hard_limit
    channel = result.stats['channel']
    assert channel['rejected_commands'] == {'nonfinite': 3, 'over_hard_limit': 2}, channel
    assert channel['duplicate_commands'] >= 1, channel
    assert channel['duplicate_commands'] + channel['late_commands'] >= extra_valid, channel
    print(f'\nreal time: rejected {channel["rejected_commands"]}, duplicates '
          f'{channel["duplicate_commands"]}, late {channel["late_commands"]}, deadline misses '
          f'{channel["deadline_misses"]}')


# --------------------------------------------------------------------------------------------
# Items 2 and 3: restarts with the default settings
# --------------------------------------------------------------------------------------------

def restart_node(graph: Graph, node: str, ns: str, env, extra, logs: Path, tag: str,
                 before=None) -> None:
    """SIGKILL ``node`` and start it again with its start script and the same --ros-args
    (the defaults: no checkpoint parameter); ``before()`` runs while it is down."""
    from uwoc_ros.graph.args import graph_ros_args

    graph.send(node, signal.SIGKILL)
    graph.wait_for(node, 10.0)
    (logs / f'{node}.log').rename(logs / f'{node}.{tag}.log')
    if before is not None:
        before()
    args = graph_ros_args(node, ns, mode='lockstep', controller='lqr', extra=extra)
    log = open(logs / f'{node}.log', 'w')  # noqa: SIM115 - closed by the child
    graph.processes[node] = subprocess.Popen(
        [str(ROOT / 'scripts' / f'{node}.sh'), '--ros-args', *args], stdout=log,
        stderr=subprocess.STDOUT, env=env, start_new_session=True)
    log.close()


def probe_lead(lead_s: float = 10.0) -> list[str]:
    """``-p start_not_before_unix_s`` ``lead_s`` from now: step 0 waits that long after the
    graph is ready, so the probe (:func:`watch`, created once the graph is ready: earlier it
    would count among the matches the channel waits for) sees the run from its start; on an
    idle machine a run of 800 steps takes 2 s and was over before the probe matched. A node
    restarted later starts at once (its start is past)."""
    return ['-p', f'start_not_before_unix_s:={time.time() + lead_s:.3f}']


def watch(context, ns: str):
    """A probe recording the step of the latest ``truth`` sample; (executor, latest)."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    latest = {'truth': -1}
    probe, executor = probe_node(context, 'probe')
    probe.create_subscription(JointState, f'{ns}/truth',
                              lambda m: latest.update(truth=step_of(m)), qos_profile_sensor_data)
    return executor, latest


def test_estimator_restart_with_defaults_keeps_the_receiver(tmp_path):
    """The estimator is SIGKILLed mid-run and restarted with the default settings: it starts
    from its default checkpoint (ROS_HOME) and the alignment holds. Killed again with that
    checkpoint removed, it starts from the prior with x̂3 = 0 (P0 = 1000 I otherwise): the
    controller's covariance gate does not act on those first estimates (safe commands), the
    receiver is never turned by a whole turn (the bearing is taken on the set-point's
    branch) and is re-acquired. Before: the restart with the defaults
    starts from the Table I prior and sends x2 to hundreds of radians."""
    import rclpy

    from uwoc_ros.analysis.score.bag_score import score_bag

    ns, steps = f'/estdef{SUFFIX}', 1500
    env = private_env(tmp_path / 'ros', PYTHONPATH=str(ROOT))
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    extra = ['-p', f'steps:={steps}', '-p', 'command_timeout_s:=0.3',
             '-p', 'stale_estimate_timeout_s:=0.2', *probe_lead()]
    graph = Graph(namespace=ns, log_dir=logs, bag_dir=bag, env=env, mode='lockstep',
                  controller='lqr', extra=extra)
    context = ros_context(env['ROS_DOMAIN_ID'])
    checkpoint = tmp_path / 'ros' / 'uwoc' / 'checkpoints' / ns.strip('/') / 'estimator.json'
    kills, existed = [], []
    try:
        assert wait_for_graph_ready(graph), graph.log('channel')
        executor, latest = watch(context, ns)
        for tag, before in (('first', None),
                            ('second', lambda: checkpoint.unlink(missing_ok=True))):
            target = latest['truth'] + 300
            assert spin_until(executor, lambda t=target: latest['truth'] >= t, 120.0), \
                (latest, graph.log('channel')[-1500:])
            existed.append(checkpoint.is_file())
            kills.append(latest['truth'])
            restart_node(graph, 'estimator', ns, env, extra, logs, tag, before)
        spin_while_running(graph, executor, 'channel', 300.0)
        result = graph.run_to_completion(30.0)
    finally:
        rclpy.try_shutdown(context=context)
        graph.stop()
    assert result.ok, (result.exit_codes, graph.log('channel')[-2000:])
    series, _, _ = read_recording(bag, ns)
    setpoint = simulate(load_scenario(overrides={'steps': steps}), 'lqr').setpoint_rad
    x2 = {k: truth_state(m, sample_period())[1] for k, m in series['truth'].items()}
    error = {k: abs(x - setpoint[min(k, steps - 1)]) for k, x in x2.items()}
    between = max(e for k, e in error.items() if kills[0] <= k < kills[1])
    assert between < 0.2, (between, kills)          # restarted from the default checkpoint
    assert existed == [True, True]
    assert 'restarted from the checkpoint' in (logs / 'estimator.second.log').read_text()
    # Without a checkpoint the filter finds the bearing modulo 2π only (Vd is periodic in
    # x2), on a branch set by the scan phase at the restart; the controller takes it on the
    # set-point's branch, so the receiver, aligned when the estimator died, is never turned
    # by a whole turn (in process over 336 restart steps, gaps and seeds: at most 1.32 rad;
    # acting on x̂2 as it is: up to 4 whole turns, 13.46 rad for the graph's seed and kills
    # at 599/604, which the CI run of 84ab53c met)
    after = max(e for k, e in error.items() if k >= kills[1])
    assert after < math.pi, (after, kills)
    end = max(abs(float(x2[k]) - setpoint[k - 1]) for k in range(steps - 100, steps + 1))
    assert end < 0.1, end
    assert 'no usable checkpoint' in graph.log('estimator')
    controller = result.stats['controller']
    assert controller['gated_estimates'] > 0, controller
    assert controller['bearing_on_setpoint_branch'] is True, controller
    assert 'not trusted' in graph.log('controller')
    score = score_bag(bag)
    print(f'\nkilled at {kills}; |x2 − r| max {between:.3f} rad after the first restart '
          f'(checkpoint), {after:.3f} rad after the second (prior, '
          f'{controller["gated_estimates"]} gated estimates), {end:.3f} rad in the last 100 '
          f'steps; notes {score.notes[-2:]}')


def test_channel_restart_continues_its_run(tmp_path):
    """The channel is SIGKILLed mid-run and restarted with the default settings: it continues
    its own run from its default checkpoint (state, generator state, step) instead of starting
    a new one (x0 again, at t_0): every truth stamp once (the resumed sample again, the same),
    the truth after the restart follows from the recorded commands and the seed's noise
    exactly as an uninterrupted channel's would, the estimator is never reset, and the bag
    scores as one run. Today the restarted channel starts over at step 0."""
    import rclpy

    from uwoc_ros.analysis.score.bag_score import score_bag
    from uwoc_ros.contract import messages as msgs
    from uwoc_ros.core.sim import _noise
    from uwoc_ros.core.world.paper_plant import propagate

    ns, steps = f'/chdef{SUFFIX}', 800
    env = private_env(tmp_path / 'ros', PYTHONPATH=str(ROOT))
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    # deferred work 0.2 s late: the kill finds samples published whose record (truth, step)
    # and checkpoint are still pending, as a busy machine leaves them now and then
    extra = ['-p', f'steps:={steps}', '-p', 'command_timeout_s:=0.3',
             '-p', 'stale_estimate_timeout_s:=0.2', '-p', 'deferred_publish_s:=0.2',
             *probe_lead()]
    graph = Graph(namespace=ns, log_dir=logs, bag_dir=bag, env=env, mode='lockstep',
                  controller='lqr', extra=extra)
    context = ros_context(env['ROS_DOMAIN_ID'])
    try:
        assert wait_for_graph_ready(graph), graph.log('channel')
        executor, latest = watch(context, ns)
        assert spin_until(executor, lambda: latest['truth'] >= 300, 120.0), latest
        killed_at = latest['truth']
        restart_node(graph, 'channel', ns, env, extra, logs, 'killed')
        spin_while_running(graph, executor, 'channel', 300.0)
        result = graph.run_to_completion(30.0)
    finally:
        rclpy.try_shutdown(context=context)
        graph.stop()
    assert result.ok, (result.exit_codes, graph.log('channel')[-2000:])
    from uwoc_ros.bag.reader import read_bag

    dt = sample_period()
    truth: dict[int, list] = {}        # per-step units (x3 in rad/step)
    applied: dict[int, float] = {}     # rad/step²
    for topic, _, _, msg in read_bag(bag):
        if topic == f'{ns}/truth':
            truth.setdefault(step_of(msg), []).append(truth_state(msg, dt))
        elif topic == f'{ns}/photodiode' and step_of(msg) > 0:
            applied[step_of(msg) - 1] = msgs.unpack_photodiode(msg, dt).applied_command
    assert sorted(truth) == list(range(steps + 1))
    repeated = {k: len(v) for k, v in truth.items() if len(v) > 1}
    assert len(repeated) <= 2 and all(k >= killed_at - 2 for k in repeated), repeated
    assert all(np.array_equal(v[0], w) for v in truth.values() for w in v)   # the same sample
    # the generator continued: x_{k+1} = A x_k + B u_k + w_k with the seed's w_k throughout
    scenario = load_scenario(overrides={'steps': steps})
    _, w, _ = _noise(scenario.plant, np.array([scenario.seed]), steps)
    for k in range(steps):
        expected = propagate(truth[k][0][None, :], np.array([applied[k]]), w[:, k])[0]
        assert np.abs(truth[k + 1][0] - expected).max() <= 1e-9, (k, truth[k + 1][0], expected)
    log = graph.log('channel')
    assert 'resumed the run at step' in log, log[-1500:]
    assert result.stats['channel']['steps'] == steps and result.stats['channel']['done']
    # the resume is visible on /diagnostics: the channel's loop status says so right after
    # it and carries resumed_from (as its stats do) in its values to the end of the run
    resumed_from = result.stats['channel']['resumed_from']
    assert resumed_from.startswith('checkpoint of step '), resumed_from
    _, diagnostics, _ = read_recording(bag, ns)
    loop = [(values, message) for name, _, values, message in diagnostics
            if name == f'{ns[1:]}/channel: loop']
    assert any('run resumed' in message for _, message in loop), [m for _, m in loop]
    assert loop[-1][0].get('resumed_from') == resumed_from, loop[-1]
    estimator = result.stats['estimator']
    assert estimator['published']['estimate'] >= steps - 2     # never restarted: one filter
    score = score_bag(bag)
    gaps = {t.rsplit('/', 1)[-1]: g for t, g in score.topic_gaps.items()}
    assert gaps['truth']['missing'] == 0, gaps
    assert math.isfinite(score.figures['tracking_rmse_x2'])
    print(f'\nchannel killed at step {killed_at}; repeated samples {repeated}; '
          f'deadline misses after the resume {result.stats["channel"]["deadline_misses"]}; '
          f'{score.notes[-1:]}')


# --------------------------------------------------------------------------------------------
# Item 5: a stalled outside subscriber
# --------------------------------------------------------------------------------------------

STALLED_SUBSCRIBER = """
import sys, time
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from uwoc_ros.contract.messages import message_class
from uwoc_ros.contract.topics import TOPICS_BY_NAME
ns, sleep_s = sys.argv[1], float(sys.argv[2])
rclpy.init()
node = rclpy.create_node('stalled')
qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
for name in ('truth', 'photodiode', 'channel/step', 'estimate', 'command'):
    kind = message_class(TOPICS_BY_NAME[name].type_name)   # the contract's types
    node.create_subscription(kind, f'{ns}/{name}', lambda m: time.sleep(sleep_s), qos)
print('subscribed', flush=True)
rclpy.spin(node)
"""
LONG_LEASE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="long_lease" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseDuration><sec>1000</sec></leaseDuration>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


def rss_mb(pid: int) -> float:
    """Resident memory of a process (MiB), NaN once it is gone."""
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return math.nan


@pytest.mark.slow
def test_stalled_outside_subscriber_neither_stalls_nor_grows_the_loop(tmp_path):
    """An outside process subscribes to the loop's topics reliably with KEEP_ALL history and
    sleeps in its callback, then freezes (SIGSTOP, with a participant lease long enough that
    DDS keeps it matched): the pair's writers keep at most STREAM_DEPTH samples for it, so the
    run completes (today, with KEEP_ALL writers, the channel's writer history fills up, publish
    fails at Fast DDS's 5000-sample limit and the channel dies) and the channel's memory
    stops growing once the history is full."""
    from uwoc_ros.contract.topics import STREAM, STREAM_DEPTH

    assert STREAM.history == 'keep_last' and STREAM.depth == STREAM_DEPTH
    steps = 5000 + 2 * STREAM_DEPTH    # beyond Fast DDS's default 5000 samples of history
    ns = f'/stalled{SUFFIX}'
    env = private_env(tmp_path / 'ros', PYTHONPATH=str(ROOT))
    (tmp_path / 'lease.xml').write_text(LONG_LEASE)
    subscriber = subprocess.Popen(
        [sys.executable, '-c', STALLED_SUBSCRIBER, ns, '0.5'],
        env=dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=str(tmp_path / 'lease.xml')),
        stdout=subprocess.PIPE, text=True)
    graph = None
    samples: list[tuple[int, float]] = []
    try:
        assert subscriber.stdout.readline().strip() == 'subscribed'
        graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', bag_dir=tmp_path / 'bag',
                      env=env, mode='lockstep', controller='lqr',
                      extra=['-p', f'steps:={steps}'])
        assert wait_for_graph_ready(graph), graph.log('channel')
        time.sleep(2.0)                          # sleeping in its callback …
        subscriber.send_signal(signal.SIGSTOP)   # … then frozen: no acknowledgement at all
        channel = graph.processes['channel']
        deadline = time.monotonic() + 600.0
        while channel.poll() is None and time.monotonic() < deadline:
            samples.append((time.monotonic(), rss_mb(channel.pid)))
            time.sleep(1.0)
        result = graph.run_to_completion(60.0)
    finally:
        subscriber.send_signal(signal.SIGCONT)
        subscriber.kill()
        subscriber.wait()
        if graph is not None:
            graph.stop()
    assert result.ok, (result.exit_codes, graph.log('channel')[-1500:])
    stats = result.stats['channel']
    assert stats['steps'] == steps and stats['done'], stats
    # memory: the history the frozen reader pins is full after STREAM_DEPTH steps; over the
    # second half of the run the channel's RSS may not grow by more than that history could
    # hold (3 writers the reader subscribes × STREAM_DEPTH × 1 KiB per sample)
    half = [mb for _, mb in samples[len(samples) // 2:] if math.isfinite(mb)]
    bound = 3 * STREAM_DEPTH * 1024 / 2 ** 20
    assert len(half) >= 3 and max(half) - half[0] <= bound, (half, bound)
    print(f'\nstalled then frozen KEEP_ALL subscriber: {steps} steps in '
          f'{stats["run_wall_s"]:.1f} s, {stats["deadline_misses"]} deadline misses; channel '
          f'RSS {samples[0][1]:.1f} → {samples[-1][1]:.1f} MiB (second half +'
          f'{max(half) - half[0]:.2f} MiB, bound {bound:.2f})')
