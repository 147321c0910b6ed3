"""Reliability (issue 6): crashed nodes, SIGKILLed and restarted by their start scripts.

Real nodes as processes on a private ROS_DOMAIN_ID (102–120), discovery on localhost:

* a whole lockstep pair whose estimator and controller are SIGKILLed and restarted by their
  start scripts, whose recorder is SIGKILLed at the end;
* a real-time pair whose estimator is SIGKILLed and restarted while the channel keeps stepping.

Bad samples, injected faults and stale estimates are in test_faults.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import time

from fault_helpers import (  # test/fault_helpers.py
    DT,
    STALE,
    SUFFIX,
    controller_steps,
    private_env,
)
from graph_helpers import (  # test/graph_helpers.py
    DT_NS,
    probe_node,
    read_recording,
    ros_context,
    spin_until,
    stamp_of,
    step_of,
    wait_for_graph_ready,
)
import pytest

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import CONTROLLER_STEP
from uwoc_ros.graph.runner import Graph
from uwoc_ros.params import load_scenario

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
#: The controller's stale-estimate timeout in the lockstep restart test (s).
STALE_S = 0.2


# --------------------------------------------------------------------------------------------
# Crashed nodes: SIGKILL and restart by the start scripts
# --------------------------------------------------------------------------------------------

def _truths_on_disk(bag: Path, ns: str) -> int:
    """Truth messages in the bag's files as they are on disk now (flushed chunks)."""
    from uwoc_ros.bag.reader import BagReader

    if not any(bag.glob('*.mcap')):
        return 0
    return sum(1 for _ in BagReader(bag).read_raw([f'{ns}/truth']))


def test_sigkill_and_restart_estimator_and_controller(tmp_path):
    """SIGKILL the estimator mid-run and restart it with scripts/estimator.sh (same
    --ros-args), then the same for the controller: the loop resumes and completes, the
    recorder records throughout, the controller sent safe commands while the estimator was
    away, the estimator restarted from its checkpoint, the scorer reports both gaps and the
    re-acquisition, both restarted from their checkpoints; finally a SIGKILLed recorder leaves
    a bag that is still scoreable.

    One function: one scenario end to end, the steps depend on each other (each kill and
    restart acts on the same running pair, and the checks read its one recording).
    """
    import signal
    import subprocess

    from geometry_msgs.msg import AccelStamped
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from uwoc_ros.analysis.score.bag_score import score_bag
    from uwoc_ros.bag.reader import bag_info
    from uwoc_ros.graph.args import graph_ros_args

    ns, steps = f'/restart{SUFFIX}', 3000
    env = private_env(PYTHONPATH=str(ROOT))
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    # the channel's command timeout well beyond the controller's stale-estimate watchdog
    # (0.2 s, checked every 0.05 s): while the estimator is away each step is driven by a safe
    # command, not by the channel giving up on it. With 0.3 s a fresh-clone CI run (8fd8c6a:
    # the estimator's restart importing on one of the two cores) had one safe command take
    # 460 ms: late, a second gap in the commands
    extra = ['-p', f'steps:={steps}', '-p', f'command_timeout_s:={STALE_S + 0.8}',
             '-p', f'stale_estimate_timeout_s:={STALE_S}',
             '-p', f'checkpoint_path:={tmp_path / "estimator_checkpoint.json"}',
             '-p', f'controller_checkpoint_path:={tmp_path / "controller_checkpoint.json"}']
    graph = Graph(namespace=ns, log_dir=logs, bag_dir=bag, env=env, mode='lockstep',
                  controller='lqr', extra=extra)
    context = ros_context(env['ROS_DOMAIN_ID'])
    latest = {'estimate': -1, 'command': -1}
    downtime = {}
    try:
        # subscribe only once the pair is running: a probe subscription would count among the
        # matches the nodes wait for before they start (when_outputs_matched)
        assert wait_for_graph_ready(graph), graph.log('channel')
        probe, executor = probe_node(context, 'probe')
        for topic, msg_type in (('estimate', JointState), ('command', AccelStamped)):
            probe.create_subscription(msg_type, f'{ns}/{topic}',
                                      lambda m, t=topic: latest.update({t: step_of(m)}),
                                      qos_profile_sensor_data)

        def spin_until_step(topic: str, step: int, timeout: float = 60.0) -> None:
            assert spin_until(executor, lambda: latest[topic] >= step, timeout), \
                (topic, latest, graph.log('channel')[-1500:])

        def kill_and_restart(node: str) -> None:
            graph.send(node, signal.SIGKILL)
            graph.wait_for(node, 10.0)
            (logs / f'{node}.log').rename(logs / f'{node}.killed.log')
            killed_at = time.monotonic()
            args = graph_ros_args(node, ns, mode='lockstep', controller='lqr', extra=extra)
            log = open(logs / f'{node}.log', 'w')  # noqa: SIM115 - closed by the child
            graph.processes[node] = subprocess.Popen(
                [str(ROOT / 'scripts' / f'{node}.sh'), '--ros-args', *args], stdout=log,
                stderr=subprocess.STDOUT, env=env, start_new_session=True)
            log.close()
            topic = 'estimate' if node == 'estimator' else 'command'
            deadline = time.monotonic() + 0.3           # what the killed node sent, first
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.02)
            before = latest[topic]
            spin_until_step(topic, before + 1)         # the restarted node publishes again
            downtime[node] = time.monotonic() - killed_at

        spin_until_step('command', 300)
        kill_and_restart('estimator')
        spin_until_step('command', latest['command'] + 300)
        kill_and_restart('controller')
        assert graph.wait_for('channel', 120.0) == 0, graph.log('channel')[-2000:]
        # every truth on disk before the kill: a recorder behind the loop on a busy machine
        # was 773 steps short 1.5 s after the run ended (2 CPU burners beside the test)
        deadline = time.monotonic() + 60.0
        while _truths_on_disk(bag, ns) < steps + 1:
            assert time.monotonic() < deadline, (_truths_on_disk(bag, ns), graph.log('recorder'))
            time.sleep(0.2)
        graph.send('recorder', signal.SIGKILL)
        graph.wait_for('recorder', 10.0)
        killed = graph.stop()
    finally:
        graph.stop()
        rclpy.try_shutdown(context=context)
    assert not killed
    codes = graph.poll()
    assert codes['recorder'] == -signal.SIGKILL
    assert all(codes[n] == 0 for n in ('transmitter', 'estimator', 'controller', 'channel')), \
        codes
    stats = graph.stats()
    assert stats['channel']['steps'] == steps and stats['channel']['done']
    assert 'restarted from the checkpoint' in graph.log('estimator'), graph.log('estimator')
    # the restarted controller continued from its checkpoint (Controller.state)
    assert 'lqr restarted from the checkpoint' in graph.log('controller'), graph.log('controller')
    assert stats['controller']['started_from'].startswith('checkpoint stamped')
    assert json.loads((tmp_path / 'controller_checkpoint.json').read_text())['state'][
        'controller'] == 'lqr'
    first_controller = (logs / 'controller.killed.log').read_text()
    assert 'stale estimate' in first_controller and 'estimates resumed' in first_controller
    # the bag: unclosed (SIGKILL) but readable and scoreable, with both gaps reported
    info = bag_info(bag)
    assert info.truncated
    series, _, messages = read_recording(bag, ns)
    assert sorted(series['truth']) == list(range(steps + 1))     # recorded throughout
    safe = [(step, values) for step, values in controller_steps(messages)
            if values['status'] == STALE]
    assert safe and all(abs(float(v['command'])) <= load_scenario().controller.u_max
                        for _, v in safe)
    score = score_bag(bag)
    gaps = {topic.rsplit('/', 1)[-1]: g for topic, g in score.topic_gaps.items()}
    assert gaps['estimate']['gaps'] == 1 and gaps['estimate']['missing'] >= 1, gaps
    assert gaps['command']['gaps'] == 1 and gaps['command']['missing'] >= 1, gaps
    assert gaps['truth']['missing'] == 0
    assert any('truncated' in note for note in score.notes), score.notes
    assert math.isfinite(score.figures['tracking_rmse_x2'])
    restarts = [n for n in score.notes if '_gap' in n]
    assert len(restarts) == 2 and not any('never' in n for n in restarts), score.notes
    assert math.isfinite(score.figures['reacquire_time_s'])
    print(f'\nsafe commands {len(safe)}; downtime {downtime}; gaps: estimate '
          f'{gaps["estimate"]["missing"]} steps, command {gaps["command"]["missing"]} steps; '
          f'{restarts}; reacquire_time_s {score.figures["reacquire_time_s"]:.2f}')



# --------------------------------------------------------------------------------------------
# Real time: the estimator SIGKILLed while the channel keeps stepping
# --------------------------------------------------------------------------------------------

def test_realtime_estimator_sigkill_safe_command_every_sample(tmp_path):
    """Real time: the estimator is SIGKILLed and restarted by its script while the channel's
    timer keeps stepping; after the stale timeout the controller sends one safe command per
    sample, which the channel applies; the run completes and the alignment is re-acquired.

    One function: one scenario end to end, the steps depend on each other (the kill, the safe
    commands and the recovery happen in one real-time run and are checked on its recording).
    """
    import signal
    import subprocess

    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from uwoc_ros.analysis.score.bag_score import score_bag
    from uwoc_ros.graph.args import graph_ros_args

    ns, steps, timeout_s = f'/rtkill{SUFFIX}', 200, 0.5
    env = private_env(PYTHONPATH=str(ROOT))
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    extra = ['-p', f'steps:={steps}', '-p', f'stale_estimate_timeout_s:={timeout_s}',
             '-p', f'checkpoint_path:={tmp_path / "checkpoint.json"}']
    graph = Graph(namespace=ns, log_dir=logs, bag_dir=bag, env=env, mode='realtime',
                  controller='lqr', extra=extra)
    context = ros_context(env['ROS_DOMAIN_ID'])
    count = {'estimate': 0}
    try:
        assert wait_for_graph_ready(graph), graph.log('channel')
        probe, executor = probe_node(context, 'probe')
        probe.create_subscription(JointState, f'{ns}/estimate',
                                  lambda m: count.update(estimate=count['estimate'] + 1),
                                  qos_profile_sensor_data)

        def spin_until_count(n: int, timeout: float = 30.0) -> None:
            assert spin_until(executor, lambda: count['estimate'] >= n, timeout), \
                graph.log('estimator')[-1500:]

        spin_until_count(40)
        graph.send('estimator', signal.SIGKILL)
        graph.wait_for('estimator', 10.0)
        # Keep it down for 1.5 s of the real-time run (15 samples, three stale timeouts): on an
        # idle machine the restart alone takes only ~0.4 s, too short to exercise the watchdog.
        time.sleep(1.5)
        (logs / 'estimator.log').rename(logs / 'estimator.killed.log')
        args = graph_ros_args('estimator', ns, mode='realtime', extra=extra)
        log = open(logs / 'estimator.log', 'w')  # noqa: SIM115 - closed by the child
        graph.processes['estimator'] = subprocess.Popen(
            [str(ROOT / 'scripts' / 'estimator.sh'), '--ros-args', *args], stdout=log,
            stderr=subprocess.STDOUT, env=env, start_new_session=True)
        log.close()
        result = graph.run_to_completion(60.0)
    finally:
        graph.stop()
        rclpy.try_shutdown(context=context)
    assert result.ok, (result.exit_codes, graph.log('estimator')[-1500:])
    assert result.stats['channel']['steps'] == steps and result.stats['channel']['done']

    series, _, messages = read_recording(bag, ns)
    start_ns = min(stamp_of(m) for m in series['truth'].values())

    def rel(msg) -> int:   # step of a real-time stamp (t_0 = the channel's wall-clock start)
        return round((stamp_of(msg) - start_ns) / DT_NS)

    assert sorted(rel(m) for m in series['truth'].values()) == list(range(steps + 1))
    safe = sorted((rel(m), values['command']) for m, values in (
        (m, msgs.unpack_step(m, CONTROLLER_STEP, DT)) for name, m in messages
        if name == CONTROLLER_STEP.name) if values['status'] == STALE)
    # (a channel still draining after its last step, here up to ack_timeout_s because of the
    # killed estimator's unacknowledged reader, still subscribes to command: safe commands
    # after the run reach nobody)
    after_run = [s for s in safe if s[0] >= steps]
    safe = [s for s in safe if s[0] < steps]
    score = score_bag(bag)
    gap = {t.rsplit('/', 1)[-1]: g for t, g in score.topic_gaps.items()}['estimate']
    assert gap['gaps'] == 1 and gap['missing'] >= 10, gap
    # after the timeout, about one safe command per sample of the gap, each for a new sample
    assert len(safe) >= gap['missing'] - int(timeout_s / 0.1) - 8, (len(safe), gap)
    stamps = [s[0] for s in safe]
    assert stamps == sorted(set(stamps))
    # the channel applied them: photodiode k+1 carries the safe command stamped k
    by_step = {rel(m): m for m in series['photodiode'].values()}
    applied = sum(1 for step, u in safe if step + 1 in by_step and math.isclose(
        msgs.unpack_photodiode(by_step[step + 1], DT).applied_command, u, rel_tol=1e-12))
    assert applied >= 0.7 * len(safe), (applied, len(safe))
    assert 'restarted from the checkpoint' in graph.log('estimator')
    assert math.isfinite(score.figures['reacquire_time_s']), score.notes
    print(f'\nreal time: estimate gap {gap["missing"]} steps, {len(safe)} safe commands, '
          f'{applied} applied by the channel ({len(after_run)} after the run), deadline misses '
          f'{result.stats["channel"]["deadline_misses"]}; {score.notes[-1]}')

