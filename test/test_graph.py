"""Integration tests of the ROS graph: real nodes as processes on a private ROS_DOMAIN_ID.

Each test starts one pair through :class:`uwoc_ros.graph.runner.Graph` (the same runner as
``scripts/graph.sh``) under its own namespace and reads the recorded bag back with
:func:`uwoc_ros.bag.reader.read_bag`.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path
import signal
import subprocess
import time

from graph_helpers import (  # test/graph_helpers.py
    DT_NS,
    arrays,
    probe_node,
    read_recording,
    ros_context,
    run_pair,
    spin_until,
    step_of,
    wait_for_graph_ready,
    wire_arrays,
)
import numpy as np
import pytest

from uwoc_ros.bag.mcap_records import MCAP_MAGIC
from uwoc_ros.bag.reader import BagReader, bag_info, read_bag
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import CONTROLLER_STEP
from uwoc_ros.core.control.controllers import make_controller
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.units import PER_S, PER_S2, to_si
from uwoc_ros.graph.runner import Graph
from uwoc_ros.params import load_scenario

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
_counter = itertools.count()
# Namespaces carry the pytest process id: concurrent runs of this file (other engineers) may
# land on the same ROS_DOMAIN_ID, and must still not meet.
SUFFIX = f'_{os.getpid()}'
LOCK, SWAP, RT, MOVE, KILL, SCRIPT = (f'/{n}{SUFFIX}' for n in (
    'lock', 'swap', 'rt', 'move', 'kill', 'script'))


@pytest.fixture
def graph_env(monkeypatch):
    """Environment with a private ROS_DOMAIN_ID in 40–60 and localhost discovery."""
    domain = 40 + (os.getpid() * 7 + next(_counter)) % 21
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env = dict(os.environ)
    env['UWOC_SKIP_SETUP'] = '1'
    return env


def scenario_file(tmp_path: Path, steps: int, change_step: int) -> Path:
    """A params file: ``steps`` steps, set-point 0 → 5 rad at ``change_step`` (Fig. 5)."""
    path = tmp_path / 'scenario.yaml'
    path.write_text('/**:\n  ros__parameters:\n'
                    f'    steps: {steps}\n'
                    f'    setpoint:\n      steps: [0, {change_step}]\n'
                    '      values_rad: [0.0, 5.0]\n')
    return path


def read_series(bag: Path, ns: str) -> dict[str, dict]:
    """Per topic (relative name): step → message; diagnostics as a list of (node, dict)."""
    series, diagnostics, _ = read_recording(bag, ns)
    series['diagnostics'] = diagnostics
    return series


@pytest.fixture(scope='module')
def lockstep_run(tmp_path_factory):
    """One 300-step lockstep run with a set-point step at 150, shared by two tests."""
    tmp_path = tmp_path_factory.mktemp('lockstep')
    domain = 40 + (os.getpid() * 7 + next(_counter)) % 21
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               UWOC_SKIP_SETUP='1')
    params = scenario_file(tmp_path, 300, 150)
    result, bag, _ = run_pair(tmp_path, env, LOCK, params=[params], mode='lockstep')
    return result, bag, params


def test_lockstep_matches_simulator(lockstep_run):
    """Truth, estimate and command of the graph equal simulate() to 1e-9."""
    result, bag, params = lockstep_run
    scenario = load_scenario([params])
    steps = scenario.steps
    sim = simulate(scenario, steps=steps)
    recorded = read_series(bag, LOCK)
    truth, estimate, command = arrays(recorded, steps)
    assert np.abs(truth - sim.truth[0]).max() <= 1e-9
    assert np.abs(estimate - sim.estimate[0]).max() <= 1e-9
    assert np.abs(command - sim.command[0]).max() <= 1e-9
    # bit for bit: on the wire (SI) the graph carries exactly the simulator's values in SI
    dt = scenario.sample_period_s
    wire_truth, wire_estimate, wire_command = wire_arrays(recorded, steps)
    assert np.array_equal(wire_command, to_si(sim.command[0], PER_S2, dt))
    assert np.array_equal(wire_truth[:, 2], to_si(sim.truth[0, :, 2], PER_S, dt))
    assert np.array_equal(wire_truth[:, :2], sim.truth[0, :, :2])
    assert np.array_equal(wire_estimate[:, 2], to_si(sim.estimate[0, :, 2], PER_S, dt))
    assert result.stats['channel']['deadline_misses'] == 0
    # the set-point step took effect exactly at step 150 (the controller's step figures)
    _, _, messages = read_recording(bag, LOCK)
    setpoints = {step_of(msg): msgs.unpack_step(msg)['setpoint'] for name, msg in messages
                 if name == CONTROLLER_STEP.name}
    assert setpoints[149] == 0.0 and setpoints[150] == 5.0
    # the channel's last status on /diagnostics says the run is complete
    channel = [(message, values) for name, _, values, message in recorded['diagnostics']
               if name.endswith('channel: loop')]
    message, values = channel[-1]
    assert message.startswith('run complete') and values['deadline_misses'] == '0'
    assert values['step'] == str(steps)


def test_bag_holds_every_message(lockstep_run):
    """Per topic, the bag count equals what the publishing node reports having published."""
    result, bag, _ = lockstep_run
    stats = result.stats
    info = bag_info(bag)
    assert not info.truncated
    # the lifecycle transitions (<node>/transition_event, issue 13 item 8) are recorded from
    # whenever the recorder found them: not counted here
    counts = {'diagnostics' if name == '/diagnostics' else name[len(LOCK) + 1:]:
              topic.message_count for name, topic in info.topics.items()
              if not name.endswith('/transition_event')}
    pub = {node: stats[node]['published'] for node in stats}
    expected = {
        'clock': pub['channel']['clock'], 'truth': pub['channel']['truth'],
        'photodiode': pub['channel']['photodiode'], 'estimate': pub['estimator']['estimate'],
        'command': pub['controller']['command'], 'setpoint': pub['transmitter']['setpoint'],
        'transmitter/link': pub['transmitter']['link'],
        'transmitter/motion': pub['transmitter']['motion'],
        'diagnostics': sum(pub[n].get('diagnostics', 0) for n in pub),
        'controller/step': pub['controller']['step'], 'estimator/step': pub['estimator']['step'],
        'channel/step': pub['channel']['step'],
    }
    assert counts == expected
    assert expected['truth'] == 301 and expected['command'] == 301
    # lockstep has no quiet moment: the recorder's timers do its periodic work
    assert stats['recorder']['step_ends'] == 0
    assert not any(stats['recorder']['after_step'].values())


def test_per_step_figures_are_typed(lockstep_run):
    """controller/step, estimator/step and channel/step: one message per command, estimate and
    sample, stamped alike, named scalars the scorer reads (they agree with the other topics)."""
    from uwoc_ros.contract.topics import CHANNEL_STEP, CONTROLLER_STEP, ESTIMATOR_STEP

    _, bag, params = lockstep_run
    steps = load_scenario([params]).steps
    _, _, messages = read_recording(bag, LOCK)
    by_topic: dict[str, dict[int, dict[str, float]]] = {}
    for name, msg in messages:
        if name.endswith('/step'):
            by_topic.setdefault(name, {})[step_of(msg)] = dict(zip(msg.name, msg.position))
    series = read_series(bag, LOCK)
    controller = by_topic[CONTROLLER_STEP.name]
    assert sorted(controller) == sorted(series['command'])
    assert all(tuple(v) == CONTROLLER_STEP.fields for v in controller.values())
    for k, values in controller.items():
        assert values['command'] == series['command'][k].accel.angular.z   # both SI
        assert values['setpoint'] == (5.0 if k >= 150 else 0.0)
        assert values['u_max'] == to_si(1.5, PER_S2, 0.1)                   # rad/s²
        assert values['switches'] == 0 and values['switches_in_step'] == 0
        assert values['status'] == 0 and math.isnan(values['solve_time_s'])   # lqr: no solver
    assert sorted(by_topic[ESTIMATOR_STEP.name]) == sorted(series['estimate'])
    assert by_topic[ESTIMATOR_STEP.name][steps]['rejections'] == 0
    channel = by_topic[CHANNEL_STEP.name]
    assert sorted(channel) == list(range(steps + 1))
    assert channel[steps]['steps_planned'] == steps and channel[steps]['deadline_misses'] == 0
    assert all(values['step'] == k for k, values in channel.items())


def test_diagnostics_follow_the_ros_rules(lockstep_run):
    """One absolute ``/diagnostics`` stream the aggregator accepts: per node ~1 Hz of the
    steady clock (on average over the recording), statuses named ``<node>: <check>`` with
    frequency and timestamp checks, hardware_id = the node's robot, a level OK/WARN/ERROR
    whose message says why (never "ok"); and every data topic's frame_id is
    ``<robot>/<frame>`` (REP-105 style)."""
    from uwoc_ros.contract.topics import DIAGNOSTICS, NODES, ROLE_OF_NODE, TOPICS_BY_NAME

    _, bag, _ = lockstep_run
    period_ns = 1e9                       # diagnostics_period_s in config/graph.yaml
    pair = LOCK.lstrip('/')
    robots = {node: f'{pair}/{ROLE_OF_NODE[node]}' for node in NODES}
    assert f'{LOCK}/diagnostics' not in bag_info(bag).topics
    arrays_by_node: dict[str, list[int]] = {}
    checks: dict[str, set[str]] = {}
    for topic, _, log_ns, msg in read_bag(bag):
        if topic != DIAGNOSTICS.name:
            relative = topic[len(LOCK) + 1:]
            spec = TOPICS_BY_NAME.get(relative)
            if spec is not None and spec.frame:
                publisher = spec.publishers[0]
                assert msg.header.frame_id == f'{robots[publisher]}/{spec.frame}', topic
            continue
        statuses = msgs.unpack_statuses(msg)
        nodes = {status.name.split(': ', 1)[0] for status in statuses}
        assert len(nodes) == 1, nodes               # one array per node and update
        node = nodes.pop()
        assert node.startswith(f'{pair}/') and node[len(pair) + 1:] in NODES, node
        short = node[len(pair) + 1:]
        arrays_by_node.setdefault(short, []).append(log_ns)
        for status in statuses:
            check = status.name.split(': ', 1)[1]
            checks.setdefault(short, set()).add(check)
            assert status.hardware_id == robots[short], status
            assert status.level in ('ok', 'warn', 'error'), status
            assert status.message and status.message.lower() != 'ok', status
            if status.level != 'ok':
                assert not status.message.lower().startswith('ok'), status
    assert set(arrays_by_node) == set(NODES), arrays_by_node.keys()
    for node, times in arrays_by_node.items():
        # ~1 Hz on average over the recording (a node skips a timer call less than half a
        # period after its last update; single gaps at the recorder vary with the load), plus
        # the channel's final status
        # At least one interval per node: a node publishes once it sees the recorder's
        # subscription (health_ready), which discovery may show 2-3 s late, and a 300-step
        # lockstep run lasts about as long (fresh-clone CI of 272ee57: the controller's first
        # array 3.7 s into an 8.2 s recording, 2 in all; locally the channel's at 2.8 s)
        span = (times[-1] - times[0]) / period_ns
        assert len(times) >= 2 and len(times) - 1 <= 2 * span + 1 + (node == 'channel'), \
            (node, np.diff(times))
        assert len(times) - 1 >= 0.5 * span, (node, np.diff(times))
        assert any(c.endswith(' frequency') for c in checks[node]), checks[node]
    for node in ('channel', 'estimator', 'controller'):
        assert any(c.endswith(' timestamps') for c in checks[node]), checks[node]
    assert {'loop'} <= checks['channel'] and {'samples'} <= checks['estimator']
    assert {'control'} <= checks['controller'] and {'bag'} <= checks['recorder']


def test_controller_swap_bad_parameters_and_truth_isolation(tmp_path, graph_env):
    """Swap lqr → pid mid-run through the parameter service; bad values are rejected.

    One function: one scenario end to end, the steps depend on each other (the probe, the
    rejected values, the switch and the schedule change act on one running graph, and the
    checks after the run read its one recording).
    """
    from geometry_msgs.msg import AccelStamped
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import Header  # noqa: F401 - message package import check

    from uwoc_ros.graph.set_param import set_parameters

    ns = SWAP
    steps = 6000                   # long enough for the script to land mid-run under load
    params = scenario_file(tmp_path, steps, 5900)
    bag = tmp_path / 'bag'
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', params=[params], bag_dir=bag,
                  env=graph_env, mode='lockstep')
    context = ros_context(graph_env['ROS_DOMAIN_ID'])
    try:
        probe, executor = probe_node(context)
        latest = {'step': -1}
        probe.create_subscription(AccelStamped, f'{ns}/command',
                                  lambda m: latest.update(step=step_of(m)),
                                  qos_profile_sensor_data)

        def spin_until_step(step: int, timeout: float = 40.0) -> None:
            assert spin_until(executor, lambda: latest['step'] >= step, timeout), \
                graph.log('channel')[-2000:]

        spin_until_step(200)
        # only the recorder sees the truth: once the probe has discovered the estimator's and
        # the controller's subscriptions, neither is among the truth's subscribers
        def readers(topic: str) -> set[str]:
            return {i.node_name for i in probe.get_subscriptions_info_by_topic(f'{ns}/{topic}')}

        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and not (
                {'estimator', 'recorder'} <= readers('photodiode')
                and {'controller', 'recorder'} <= readers('estimate')
                and 'recorder' in readers('truth')
                and '_NODE_NAME_UNKNOWN_' not in readers('truth')):
            executor.spin_once(timeout_sec=0.1)
        assert {'estimator', 'recorder'} <= readers('photodiode')
        assert {'controller', 'recorder'} <= readers('estimate')
        assert readers('truth') == {'recorder'}
        for name, value, reason in (('controller', 'foo', 'foo'),
                                    ('controller.u_max', -1.0, 'out of range'),
                                    ('controller.u_max', 0.0, 'must be > 0'),
                                    ('controller.name', 'pid', 'read-only')):
            [(_, ok, why)] = set_parameters(probe, f'{ns}/controller', {name: value},
                                            executor=executor)
            assert not ok and reason in why, (name, value, why)
        spin_until_step(800)
        switch = subprocess.run([str(ROOT / 'scripts' / 'set_controller.sh'), ns, 'pid'],
                                env=graph_env, capture_output=True, text=True, timeout=30)
        assert switch.returncode == 0 and 'controller: set' in switch.stdout, switch
        # the transmitter's schedule changes while running: a new revision, 1 rad from 5000
        [(_, ok, why), _] = set_parameters(
            probe, f'{ns}/transmitter',
            {'setpoint.steps': [0, 5000], 'setpoint.values_rad': [0.0, 1.0]},
            executor=executor, atomically=True)
        assert ok, why
        # a cap, not a performance target: 6000 lockstep steps took 69 s at a load of ~15
        result = graph.run_to_completion(300.0)
    finally:
        graph.stop()
        rclpy.try_shutdown(context=context)
    assert result.ok, result.exit_codes
    assert result.stats['channel']['done'], result.stats['channel']
    assert result.stats['controller']['switches'] == 1
    series = read_series(bag, ns)
    figures = {step_of(msg): msgs.unpack_step(msg) for name, msg in read_recording(bag, ns)[2]
               if name == CONTROLLER_STEP.name}
    switches = sorted((step, values['switches']) for step, values in figures.items())
    first_pid = next(step for step, count in switches if count == 1)
    assert all(count == 0 for step, count in switches if step < first_pid)
    assert all(count == 1 for step, count in switches if step >= first_pid)
    assert figures[first_pid]['switches_in_step'] == 1
    assert sum(values['switches_in_step'] for values in figures.values()) == 1
    assert 800 < first_pid < 5900
    # the switch is named on /diagnostics (the controller's status of that second)
    notes = [values['switch.1'] for name, _, values, _ in series['diagnostics']
             if name.endswith('controller: control') and 'switch.1' in values]
    assert len(notes) == 1 and notes[0].startswith('lqr->pid')
    setpoints = {step: values['setpoint'] for step, values in figures.items()}
    assert setpoints[4999] == 0.0 and setpoints[5000] == 1.0 and setpoints[5950] == 1.0
    # the command trajectory follows each controller's law exactly
    scenario = load_scenario([params], overrides={'setpoint.steps': [0, 5000],
                                                  'setpoint.values_rad': [0.0, 1.0]})
    _, estimate, command = arrays(series, steps)
    setpoint = np.array([[scenario.setpoint.value_at(k), 0.0] for k in range(steps + 1)])
    lqr = make_controller('lqr', scenario)
    for k in range(first_pid):
        assert abs(lqr.compute(estimate[k:k + 1], setpoint[k:k + 1]).command[0]
                   - command[k]) <= 1e-9
    pid = make_controller('pid', scenario)
    s = first_pid
    pid.reset(estimate[s - 1:s], setpoint[s - 1:s], command[s - 1:s])
    for k in range(s, steps):
        assert abs(pid.compute(estimate[k:k + 1], setpoint[k:k + 1]).command[0]
                   - command[k]) <= 1e-9
    # bumpless: the switch step's change is of the size of a normal step-to-step change of
    # the controllers around it (200 steps of lqr before, 200 of pid after); the switch step
    # is wherever the parameter call lands, so a calm stretch gets a margin (measured up to
    # 1.04× the largest neighbouring change)
    changes = np.abs(np.diff(command[s - 200:s + 200]))
    jump = changes[199]            # command[s] - command[s - 1]
    assert jump <= 1.5 * np.delete(changes, 199).max()


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_stops_every_node_cleanly(tmp_path, graph_env, signum):
    """A signal to every node at once: all exit 0 and the bag is closed (footer present)."""
    ns = f'/sig{int(signum)}{SUFFIX}'
    bag = tmp_path / 'bag'
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', bag_dir=bag, env=graph_env,
                  mode='lockstep', extra=['-p', 'steps:=1000000'])
    try:
        assert wait_for_graph_ready(graph, 30.0), graph.log('channel')
        time.sleep(1.0)
        for node in graph.processes:
            graph.send(node, signum)
        codes = {node: graph.wait_for(node, 20.0) for node in graph.processes}
    finally:
        graph.stop()
    assert codes == {node: 0 for node in graph.processes}, codes
    mcap = next(bag.glob('*.mcap'))
    assert mcap.read_bytes()[-len(MCAP_MAGIC):] == MCAP_MAGIC
    assert (bag / 'metadata.yaml').is_file()
    info = bag_info(bag)
    assert not info.truncated and info.topics[f'{ns}/truth'].message_count > 10
    stats = graph.stats()
    assert stats['recorder']['closed'] is True


def test_realtime_run(tmp_path, graph_env):
    """Real-time mode: a 40-step run at Δ = 0.1 s completes; every sample is recorded; stamps
    are wall-clock times and the set-point change of the transmitter's schedule takes effect."""
    params = scenario_file(tmp_path, 40, 30)
    started_ns = time.time_ns()
    result, bag, _ = run_pair(tmp_path, graph_env, RT, params=[params], mode='realtime')
    channel = result.stats['channel']
    assert channel['steps'] == 40 and channel['done']
    assert channel['start_missing'] == []       # every match seen: no start timeout waited
    assert channel['run_wall_s'] >= 3.9
    assert channel['deadline_misses'] <= 3
    # the recorder took the loop topics and did its periodic work when each step's truth came
    # (half a period after the sample: nodes/quiet.py), and lost none of them
    recorder = result.stats['recorder']
    assert recorder['step_ends'] == recorder['received'][f'{RT}/truth'] == 41
    assert all(recorder['after_step'][work] >= 1 for work in ('flush', 'discovery',
                                                              'diagnostics'))
    info = bag_info(bag)
    assert info.topics[f'{RT}/truth'].message_count == 41
    for node, topic in (('channel', 'photodiode'), ('estimator', 'estimate'),
                        ('controller', 'command')):
        assert info.topics[f'{RT}/{topic}'].message_count == \
            result.stats[node]['published'][topic] >= 41, topic
    assert f'{RT}/clock' not in info.topics
    stamps, answers = [], []
    for topic, _, _, msg in read_bag(bag, topics=[f'{RT}/truth', f'{RT}/controller/step']):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if topic == f'{RT}/truth':
            stamps.append(stamp)
        else:
            values = msgs.unpack_step(msg)
            if values['status'] == 0:              # commands computed from estimates
                answers.append((stamp, values['setpoint']))
    assert started_ns < stamps[0] < time.time_ns()
    assert np.all(np.diff(stamps) == DT_NS)
    # the channel's first channel/step gives the transmitter t_0, which the controller's first
    # command waits for (the schedule): published at once, before that sample's deferred truth
    first_published = {}
    for _, bag_channel, _, record in BagReader(bag)._iter(
            lambda name: name in (f'{RT}/truth', f'{RT}/channel/step')):
        first_published.setdefault(bag_channel.topic, record.publish_time)
    assert first_published[f'{RT}/channel/step'] < first_published[f'{RT}/truth']
    # the transmitter anchored its schedule at the channel's t_0: the change lands at 30
    setpoint = {round((stamp - stamps[0]) / DT_NS): value for stamp, value in answers}
    assert setpoint[0] == 0.0 and setpoint[29] == 0.0 and setpoint[30] == 5.0
    # real time: the frequency checks hold the nodes to 1/Δ = 10 Hz
    targets = {status.name.rsplit('/', 1)[-1]: status.values.get('Target frequency (Hz)')
               for _, _, _, m in read_bag(bag, topics=['/diagnostics'])
               for status in msgs.unpack_statuses(m) if status.name.endswith(' frequency')}
    assert {name: float(value) for name, value in targets.items() if value is not None} == {
        'channel: photodiode samples frequency': 10.0, 'estimator: estimates frequency': 10.0,
        'controller: commands frequency': 10.0, 'transmitter: motion reports frequency': 10.0}


def test_two_pairs_side_by_side(tmp_path, graph_env):
    """Two pairs in one domain (/pairA lqr, /pairB mpc or pid), each equals its simulate()."""
    from uwoc_ros.core.control.controllers import make_controller as make

    try:
        make('mpc', load_scenario())
        second = 'mpc'
    except ValueError:
        second = 'pid'
    runs = {f'/pairA{SUFFIX}': ('lqr', 1), f'/pairB{SUFFIX}': (second, 2)}
    graphs = {ns: Graph(namespace=ns, log_dir=tmp_path / ns[1:] / 'logs',
                        bag_dir=tmp_path / ns[1:] / 'bag', env=graph_env, mode='lockstep',
                        controller=controller,
                        extra=['-p', f'seed:={seed}', '-p', 'steps:=200'])
              for ns, (controller, seed) in runs.items()}
    try:
        results = {ns: graph.run_to_completion(50.0) for ns, graph in graphs.items()}
    finally:
        for graph in graphs.values():
            graph.stop()
    for ns, (controller, seed) in runs.items():
        assert results[ns].ok, results[ns].exit_codes
        sim = simulate(load_scenario(overrides={'seed': seed, 'steps': 200}), controller)
        truth, estimate, command = arrays(read_series(tmp_path / ns[1:] / 'bag', ns), 200)
        assert np.abs(truth - sim.truth[0]).max() <= 1e-9
        assert np.abs(estimate - sim.estimate[0]).max() <= 1e-9
        assert np.abs(command - sim.command[0]).max() <= 1e-9


def test_transmitter_motion_disturbs_the_alignment(tmp_path, graph_env):
    """A bearing step of the transmitter at step 100 adds to x2; replayed offline exactly."""
    from uwoc_ros.core.world.motion import MotionProfile, bearing_rad, channel_step
    from uwoc_ros.core.world.paper_plant import (
        initial_noise,
        measure,
        scan_offset_rad,
        scan_offsets_rad,
        step_noise,
    )

    motion = MotionProfile('step', start_step=100, amplitude_rad=0.3)
    result, bag, _ = run_pair(tmp_path, graph_env, MOVE, mode='lockstep', extra=[
        '-p', 'steps:=200', '-p', 'motion.kind:=step', '-p', 'motion.start_step:=100',
        '-p', 'motion.amplitude_rad:=0.3'])
    series = read_series(bag, MOVE)
    truth, _, command = arrays(series, 200)
    reported = {step_of(m): m.position[0] for topic, _, _, m in read_bag(bag)
                if topic == f'{MOVE}/transmitter/motion'}
    assert all(reported[k] == bearing_rad(motion, k) for k in range(201))
    scenario = load_scenario(overrides={'steps': 200})
    rng = np.random.default_rng(scenario.seed)
    offsets = scan_offsets_rad(scenario.scan)
    x = np.array([scenario.plant.initial_state], dtype=float)
    vd0 = measure(x, scan_offset_rad(offsets, 0), np.array([initial_noise(rng, scenario.plant)]))
    assert series['photodiode'][0].position[0] == vd0[0]
    for k in range(200):
        w, v = step_noise(rng, scenario.plant)
        # the channel applied the command as it read it (command[k], per step) and reports
        # it in SI on the next sample
        applied = command[k]
        assert series['photodiode'][k + 1].position[2] == to_si(applied, PER_S2, 0.1)
        x, vd = channel_step(x, np.array([applied]), w[None, :], np.array([v]),
                             scan_offset_rad(offsets, k + 1),
                             bearing_rad(motion, k + 1) - bearing_rad(motion, k))
        assert np.abs(x[0] - truth[k + 1]).max() <= 1e-12
        assert abs(vd[0] - series['photodiode'][k + 1].position[0]) <= 1e-12
    # the disturbance is really there: without it the simulator's x2 differs by about 0.3
    sim = simulate(scenario)
    assert abs((truth[101, 1] - sim.truth[0, 101, 1]) - 0.3) < 0.05


def test_recorder_sigkill_loses_at_most_a_second(tmp_path, graph_env):
    """SIGKILL of the recorder in real time: the bag is readable up to ≤ ~1 s before the kill."""
    from uwoc_ros.bag.reader import BagReader

    env = dict(graph_env, FASTDDS_BUILTIN_TRANSPORTS='UDPv4')  # no shared memory left behind
    bag = tmp_path / 'bag'
    graph = Graph(namespace=KILL, log_dir=tmp_path / 'logs', bag_dir=bag, env=env,
                  mode='realtime', extra=['-p', 'steps:=100000'])
    try:
        assert wait_for_graph_ready(graph, 30.0), graph.log('channel')
        time.sleep(3.0)
        killed_ns = time.time_ns()
        graph.send('recorder', signal.SIGKILL)
        graph.wait_for('recorder', 10.0)
    finally:
        graph.stop()
    reader = BagReader(bag)
    times = [m.log_time_ns for m in reader.read_raw()]
    assert reader.truncated
    assert len(times) > 50
    assert killed_ns - max(times) <= 1.1e9


def test_graph_script_sigterm_stops_the_pair(tmp_path, graph_env):
    """scripts/graph.sh on SIGTERM stops every node in order (each exits 0), the bag is
    closed; the run ended before its last step, so the runner exits 128 + SIGTERM."""
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    process = subprocess.Popen(
        [str(ROOT / 'scripts' / 'graph.sh'), '--ns', SCRIPT, '--bag', str(bag), '--log-dir',
         str(logs), '--', '-p', 'steps:=1000000'], env=graph_env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 30.0
        channel_log = logs / 'channel.log'
        while time.monotonic() < deadline and not (
                channel_log.is_file() and 'graph ready' in channel_log.read_text()):
            time.sleep(0.1)
        time.sleep(1.0)
        process.send_signal(signal.SIGTERM)
        output, _ = process.communicate(timeout=45)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 128 + signal.SIGTERM, output
    assert 'run stopped by SIGTERM before its last step' in output, output
    for node in ('transmitter', 'channel', 'estimator', 'controller', 'recorder'):
        assert f'{node}: exit 0' in output
        assert 'UWOC_STATS' in (logs / f'{node}.log').read_text()
    assert f'bag: {bag}' in output
    assert not bag_info(bag).truncated
