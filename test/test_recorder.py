"""The recorder: namespaces matched exactly (issue 12 item 7) and a restarted recorder that
continues its bag as the next split file (items 6 and 14), with real recorder processes and an
in-test publisher."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import time

from graph_helpers import probe_node, ros_context, spin_until
from mcap.reader import make_reader
import pytest
from rclpy.event_handler import PublisherEventCallbacks
from rosbags.rosbag2 import Reader as RosbagsReader

from uwoc_ros.bag.reader import BagReader
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import ESTIMATE
from uwoc_ros.graph.runner import Graph
from uwoc_ros.nodes.quiet import StepEnds
from uwoc_ros.nodes.recorder import in_namespaces, resolve_namespaces

SUFFIX = f'_{os.getpid()}'
DISCOVERY_PERIOD_S = 0.1           # config/graph.yaml discovery_period_s
FLUSH_INTERVAL_S = 0.2             # config/graph.yaml flush_interval_s
SAMPLE_PERIOD_S = 0.1              # Δ of the paper scenario (the stamps step by 0.1 s)


def test_step_ends_tell_when_the_loop_is_quiet():
    """The first step end (and the first after a pause) gives no period; then each gives the
    last interval, and the loop counts as running until two periods have passed."""
    ends = StepEnds(max_period_s=1.0)
    assert not ends.running(0.0)
    assert ends.ended(10.0) is None and not ends.running(10.05)
    assert ends.ended(10.1) == pytest.approx(0.1)
    assert ends.running(10.15) and ends.running(10.29) and not ends.running(10.31)
    assert ends.ended(10.2) == pytest.approx(0.1)
    assert ends.ended(13.0) is None and not ends.running(13.01)     # a 2.8 s pause: stopped
    assert ends.ended(13.5) == pytest.approx(0.5) and ends.running(13.9)
    assert ends.count == 5
    for bad in (0.0, -1.0, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='max_period_s'):
            StepEnds(max_period_s=bad)


def test_namespace_matching_is_exact():
    nest = resolve_namespaces('/nest', ['.'])
    assert nest == ('/nest',)
    assert in_namespaces('/nest/estimate', nest)
    assert in_namespaces('/nest/controller/step', nest)
    assert in_namespaces('/nest/transmitter/link', nest)
    for other in ('/nest/inner/estimate', '/nest/inner/controller/step', '/nestle/estimate',
                  '/estimate'):
        assert not in_namespaces(other, nest), other
    root = resolve_namespaces('/', ['.'])
    assert root == ('/',)
    assert in_namespaces('/estimate', root) and in_namespaces('/controller/step', root)
    for other in ('/pair1/estimate', '/pair1/controller/step', '/rosout', '/parameter_events'):
        assert not in_namespaces(other, root), other
    assert resolve_namespaces('/a', ['.', 'b', '/c/', '/a']) == ('/a', '/a/b', '/c')
    with pytest.raises(ValueError, match='empty'):
        resolve_namespaces('/a', [''])


def _on_disk(bag: Path, topic: str) -> int:
    """Messages of ``topic`` in the bag's files as they are on disk now."""
    if not any(bag.glob('*.mcap')):
        return 0
    return sum(1 for message in BagReader(bag).read_raw([topic]))


def _stamps_on_disk(bag: Path, topic: str, msg_type) -> list[int]:
    """The header stamps (ns) of ``topic``'s messages in the bag's files, in file order."""
    from rclpy.serialization import deserialize_message

    stamps = []
    for message in BagReader(bag).read_raw([topic]):
        stamp = deserialize_message(message.data, msg_type).header.stamp
        stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
    return stamps


def _bag_topics(bag: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    with RosbagsReader(bag) as reader:
        for connection, _, _ in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    return counts


@pytest.mark.graph
def test_recorder_records_its_namespaces_exactly_and_continues_after_a_restart(
        tmp_path, ros_domain_id):
    """A recorder in /nest records /nest/* and /nest/<node>/*, not /nest/inner/*; one in the
    root namespace records /* and not the other pairs. The /nest recorder SIGKILLed and started
    again on its bag directory goes on in <bag>_1.mcap; rosbags reads the two files as one bag
    whose MCAP sequence numbers continue.

    One function: one scenario end to end, the steps depend on each other (the restarted
    recorder is checked against the file written before the kill).
    """
    from sensor_msgs.msg import JointState

    estimate_type = msgs.message_class(ESTIMATE.type_name)
    env = dict(os.environ, UWOC_SKIP_SETUP='1', FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    nest = f'/nest{SUFFIX}'
    extra = ['-p', 'expected_nodes:=[recorder]', '-p', 'start_timeout_s:=0.5']
    bags = {'nest': tmp_path / 'nest', 'root': tmp_path / 'root'}
    graphs = {'nest': Graph(namespace=nest, log_dir=tmp_path / 'nest_logs',
                            bag_dir=bags['nest'], env=env, nodes=('recorder',), extra=extra),
              'root': Graph(namespace='/', log_dir=tmp_path / 'root_logs',
                            bag_dir=bags['root'], env=env, nodes=('recorder',), extra=extra)}
    context = ros_context(ros_domain_id)
    node, executor = probe_node(context, f'publisher{SUFFIX}')
    wanted = {f'{nest}/estimate': estimate_type, '/estimate': estimate_type,
              f'{nest}/controller/step': JointState, '/controller/step': JointState}
    unwanted = {f'{nest}/inner/estimate': estimate_type,
                f'{nest}/inner/controller/step': JointState,
                f'/other{SUFFIX}/estimate': estimate_type}
    # every match a publisher ever had (the publication-matched event's total_count): a
    # restarted recorder is known by a new match, not by a count that a killed recorder's
    # subscription (alive until its lease ends) can still make up
    total_matches = {topic: 0 for topic in {**wanted, **unwanted}}

    def on_matched(topic: str):
        def callback(info) -> None:
            total_matches[topic] = max(total_matches[topic], info.total_count)
        return PublisherEventCallbacks(matched=callback)

    publishers = {topic: node.create_publisher(kind, topic, 100,
                                               event_callbacks=on_matched(topic))
                  for topic, kind in {**wanted, **unwanted}.items()}
    sent = {'count': 0}

    def publish_batch(count: int, only=None) -> list[int]:
        stamps = []
        for _ in range(count):
            stamp = 1_000_000_000 + sent['count'] * 100_000_000
            stamps.append(stamp)
            for topic, publisher in publishers.items():
                if only is not None and topic not in only:
                    continue
                if topic.endswith('/estimate'):
                    publisher.publish(msgs.pack_estimate(stamp, [5.0, 0.0, 0.0],
                                                         [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                                                         SAMPLE_PERIOD_S))
                else:
                    publisher.publish(msgs.joint_state(stamp, ['a'], [1.0]))
            sent['count'] += 1
            spin_until(executor, lambda: False, 0.02)
        return stamps

    def matched(topics) -> bool:
        return all(publishers[t].get_subscription_count() >= 1 for t in topics)

    try:
        assert spin_until(executor, lambda: matched(wanted), 60.0), \
            {name: g.log('recorder')[-1500:] for name, g in graphs.items()}
        # both sides matched: the recorders know the publisher too (see the second batch)
        assert spin_until(executor, lambda: all(
            f'{t}: matched 1 publisher' in graphs['nest' if t.startswith(nest) else 'root']
            .log('recorder') for t in wanted), 60.0), \
            {name: g.log('recorder')[-1500:] for name, g in graphs.items()}
        spin_until(executor, lambda: False, 20 * DISCOVERY_PERIOD_S)   # time to take more
        assert not any(publishers[t].get_subscription_count() for t in unwanted), \
            {t: publishers[t].get_subscription_count() for t in unwanted}
        first_batch = publish_batch(20)
        # on disk before the kill (flushed every flush_interval_s): what a SIGKILL keeps, on
        # every topic (the fresh-clone CI of b52828b waited for the estimates only and found
        # 39 of 40 steps: the 20th still in the killed recorder's unflushed chunk)
        nest_wanted = [t for t in wanted if t.startswith(nest)]
        assert spin_until(executor, lambda: all(_on_disk(bags['nest'], t) >= len(first_batch)
                                                for t in nest_wanted), 60.0, period_s=0.1), \
            {t: _on_disk(bags['nest'], t) for t in nest_wanted}
        # the killed recorder's subscriptions stay matched until their lease ends: the
        # restarted one is known by one more match on each of its topics
        matches_before_kill = {t: total_matches[t] for t in nest_wanted}
        assert all(matches_before_kill.values()), matches_before_kill
        graphs['nest'].send('recorder', signal.SIGKILL)
        assert graphs['nest'].wait_for('recorder', 10.0) == -signal.SIGKILL
        restarted = Graph(namespace=nest, log_dir=tmp_path / 'nest_logs2', bag_dir=bags['nest'],
                          env=env, nodes=('recorder',), extra=extra)
        graphs['nest2'] = restarted
        deadline = time.monotonic() + 60.0
        while f'recording {nest}/estimate' not in restarted.log('recorder'):
            assert restarted.poll()['recorder'] is None, restarted.log('recorder')
            assert time.monotonic() < deadline, restarted.log('recorder')
            spin_until(executor, lambda: False, 0.1)

        def restarted_matched() -> bool:
            return all(total_matches[t] > matches_before_kill[t] for t in nest_wanted)

        assert spin_until(executor, restarted_matched, 60.0), \
            (total_matches, restarted.log('recorder'))
        # ... and the restarted recorder has matched the publisher: the publication-matched
        # event says the writer knows the new reader, not that the reader knows the writer,
        # and a volatile reader takes only what is sent after it does (under load a
        # fresh-clone run of 84ab53c lost all 20 of this batch, a later run 1)
        assert spin_until(executor, lambda: all(f'{t}: matched 1 publisher' in
                                                restarted.log('recorder') for t in nest_wanted),
                          60.0), restarted.log('recorder')
        # matched both ways, a volatile reader still takes only what is written after the
        # writer has it in step (DDS promises nothing about a sample written around the
        # match; rosbag2's recorder starts the same way): what the test holds the restarted
        # recorder to is that nothing is lost once it has taken a message on a topic, so
        # probes go out until it has one on each
        probes: list[int] = []
        for _ in range(30):
            probes += publish_batch(1, only=nest_wanted)
            if spin_until(executor, lambda: all(_on_disk(bags['nest'], t) > len(first_batch)
                                                for t in nest_wanted),
                          2.0 + 10 * FLUSH_INTERVAL_S, period_s=0.1):
                break
        else:
            raise AssertionError(f'none of {len(probes)} probes reached the restarted recorder: '
                                 f'{restarted.log("recorder")[-1500:]}')
        second_batch = publish_batch(20)
        # the publisher stays until both recorders have the batch on disk
        second = {bags['nest']: [f'{nest}/estimate', f'{nest}/controller/step'],
                  bags['root']: ['/estimate', '/controller/step']}

        def has_second_batch() -> bool:
            return all(set(second_batch) <= set(_stamps_on_disk(bag, t, wanted[t]))
                       for bag, names in second.items() for t in names)

        assert spin_until(executor, has_second_batch, 60.0, period_s=0.2), \
            {t: _on_disk(bag, t) for bag, names in second.items() for t in names}
    finally:
        node.destroy_node()
        import rclpy
        rclpy.try_shutdown(context=context)
        codes = {}
        for name in ('nest2', 'root'):
            if name in graphs:
                graphs[name].stop()
                codes[name] = graphs[name].poll()['recorder']
    assert codes == {'nest2': 0, 'root': 0}, codes
    assert 'continued as split file nest_1.mcap' in graphs['nest2'].log('recorder')
    assert sorted(p.name for p in bags['nest'].glob('*.mcap')) == ['nest_0.mcap', 'nest_1.mcap']
    nest_topics = _bag_topics(bags['nest'])
    for topic in nest_wanted:
        # the first batch (before the kill), the probes from the first one taken on, the
        # second batch: every message after the restarted recorder's first, none twice
        stamps = _stamps_on_disk(bags['nest'], topic, wanted[topic])
        taken = [p for p in probes if p in stamps]
        assert taken and taken == probes[probes.index(taken[0]):], (topic, probes, stamps)
        assert stamps == first_batch + taken + second_batch, (topic, stamps)
        assert nest_topics[topic] == len(stamps)
    assert not [t for t in nest_topics if '/inner/' in t or t.startswith('/other')]
    root_topics = _bag_topics(bags['root'])
    assert root_topics['/estimate'] == 40 and root_topics['/controller/step'] == 40
    assert not [t for t in root_topics if t.startswith((nest, '/other'))], root_topics
    sequences = []
    for name in ('nest_0.mcap', 'nest_1.mcap'):
        with open(bags['nest'] / name, 'rb') as handle:
            sequences += [m.sequence for _, c, m in make_reader(handle).iter_messages(
                log_time_order=False) if c.topic == f'{nest}/estimate']
    assert sequences == list(range(1, nest_topics[f'{nest}/estimate'] + 1))


def test_graph_refuses_a_bag_directory_of_another_run(tmp_path, capsys):
    """A recorder restarted within a run continues its bag; a new ``graph.sh --bag`` run on a
    directory that holds a bag would merge two runs: refused before anything starts."""
    from uwoc_ros.graph import runner

    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'bag_0.mcap').write_bytes(b'')
    with pytest.raises(SystemExit) as exit_info:
        runner.main(['--bag', str(tmp_path / 'bag')])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert 'is not empty: a new run needs a new bag directory' in err and err.count('\n') == 1


#: Issue 12 item 6: recorder SIGKILLs, each at a random instant.
RECORDER_KILLS = 20
#: The loss allowed per kill, measured from the kill: the target (0.5 s, met by the writer
#: itself whatever the load: test_bag_recovery.py) plus the DDS delivery to a recorder process
#: that a loaded machine may not run for a while (observed: worst 0.152 s).
MAX_LOST_S = 0.5 + 1.0


@pytest.mark.graph
def test_recorder_killed_at_random_instants_every_bag_recovered(tmp_path, ros_domain_id):
    """A real recorder SIGKILLed 20 times, each at a random instant 0.1–1.5 s after it
    subscribed, and started again on the same bag directory each time: every killed file is
    completed by the next start (the last by ``recover_bag``), rosbags reads the 20 files as
    one bag without error, and each file ends at most MAX_LOST_S before its kill."""
    import random

    import rclpy

    from uwoc_ros.bag.recover import recover_bag

    env = dict(os.environ, UWOC_SKIP_SETUP='1', FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    ns = f'/kill{SUFFIX}'
    bag = tmp_path / 'kill'
    extra = ['-p', 'expected_nodes:=[recorder]', '-p', 'start_timeout_s:=0.5']
    rng = random.Random(12)
    context = ros_context(ros_domain_id)
    node, executor = probe_node(context, f'publisher{SUFFIX}')
    publisher = node.create_publisher(msgs.message_class(ESTIMATE.type_name), f'{ns}/estimate',
                                      1000)
    sent = {'count': 0}

    def publish_for(seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            publisher.publish(msgs.pack_estimate(1_000_000_000 + sent['count'] * 10_000_000,
                                                 [5.0, 0.0, 0.0], [[1, 0, 0], [0, 1, 0],
                                                                   [0, 0, 1]], SAMPLE_PERIOD_S))
            sent['count'] += 1
            executor.spin_once(timeout_sec=0.01)

    kills_ns, subscribed_ns = [], []
    try:
        for index in range(RECORDER_KILLS):
            graph = Graph(namespace=ns, log_dir=tmp_path / f'logs{index}', bag_dir=bag, env=env,
                          nodes=('recorder',), extra=extra)
            deadline = time.monotonic() + 60.0
            while f'recording {ns}/estimate' not in graph.log('recorder'):
                assert graph.poll()['recorder'] is None, graph.log('recorder')
                assert time.monotonic() < deadline, graph.log('recorder')
                publish_for(0.05)
            subscribed_ns.append(time.time_ns())
            publish_for(rng.uniform(0.1, 1.5))
            kills_ns.append(time.time_ns())
            graph.send('recorder', signal.SIGKILL)
            assert graph.wait_for('recorder', 10.0) == -signal.SIGKILL
            if index:
                assert f'continued as split file kill_{index}.mcap' in graph.log('recorder')
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    recovery = recover_bag(bag)
    assert [f.path.name for f in recovery.files] == [f'kill_{i}.mcap'
                                                     for i in range(RECORDER_KILLS)]
    assert sum(not f.complete for f in recovery.files) == 1      # the others: by the restarts
    last_log: dict[int, int] = {}
    with RosbagsReader(bag) as reader:
        count = sum(1 for _ in reader.messages())
    assert count == recovery.contents.message_count > 0
    for index in range(RECORDER_KILLS):
        with open(bag / f'kill_{index}.mcap', 'rb') as handle:
            stats = make_reader(handle).get_summary().statistics
        # a recorder killed within its first flush interval may have nothing on disk yet
        last_log[index] = stats.message_end_time if stats.message_count else 0
    lost = {i: (kills_ns[i] - max(last_log[i], subscribed_ns[i])) / 1e9
            for i in range(RECORDER_KILLS)}
    print(f'loss per kill (s): worst {max(lost.values()):.3f}, '
          f'median {sorted(lost.values())[RECORDER_KILLS // 2]:.3f}')
    assert max(lost.values()) <= MAX_LOST_S, lost


@pytest.mark.graph
def test_transmitter_restart_motion_gap_is_scored(tmp_path, ros_domain_id):
    """SIGKILL the transmitter of a lockstep pair mid-run and start it again with its script:
    the run completes and the scorer reports the steps without a motion report (one gap) and
    names them in a note (issue 12 item 14)."""
    import subprocess

    import rclpy
    from sensor_msgs.msg import JointState

    from uwoc_ros.analysis.score.bag_score import score_bag
    from uwoc_ros.graph.args import graph_ros_args

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, UWOC_SKIP_SETUP='1', FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
               PYTHONUNBUFFERED='1')
    ns, steps = f'/txrestart{SUFFIX}', 3000     # long enough for the restart (~100 steps/s)
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    extra = ['-p', f'steps:={steps}', '-p', 'command_timeout_s:=0.3']
    graph = Graph(namespace=ns, log_dir=logs, bag_dir=bag, env=env, mode='lockstep',
                  controller='lqr', extra=extra)
    context = ros_context(ros_domain_id)
    latest = {'motion': -1}
    try:
        deadline = time.monotonic() + 60.0
        while 'graph ready' not in graph.log('channel'):
            assert time.monotonic() < deadline, graph.log('channel')
            time.sleep(0.05)
        probe, executor = probe_node(context, 'probe')
        probe.create_subscription(JointState, f'{ns}/transmitter/motion',
                                  lambda m: latest.update(motion=latest['motion'] + 1), 100)
        assert spin_until(executor, lambda: latest['motion'] >= 50, 60.0), graph.log('channel')
        graph.send('transmitter', signal.SIGKILL)
        assert graph.wait_for('transmitter', 10.0) == -signal.SIGKILL
        (logs / 'transmitter.log').rename(logs / 'transmitter.killed.log')
        args = graph_ros_args('transmitter', ns, mode='lockstep', controller='lqr', extra=extra)
        log = open(logs / 'transmitter.log', 'w')  # noqa: SIM115 - closed by the child
        graph.processes['transmitter'] = subprocess.Popen(
            [str(root / 'scripts' / 'transmitter.sh'), '--ros-args', *args], stdout=log,
            stderr=subprocess.STDOUT, env=env, start_new_session=True)
        log.close()
        result = graph.run_to_completion(240.0)
    finally:
        graph.stop()
        rclpy.try_shutdown(context=context)
    assert result.stats['channel']['done'], graph.log('channel')[-2000:]
    score = score_bag(bag)
    gaps = score.topic_gaps[f'{ns}/transmitter/motion']
    assert gaps['gaps'] == 1 and gaps['missing'] >= 1, gaps
    assert gaps['first_step'] == 0 and gaps['last_step'] == steps, gaps
    note = next(n for n in score.notes if 'without a motion report' in n)
    print(note)


def _lagging_lockstep_run(tmp_path, ns: str, steps: int, **delay_env: str):
    """A lockstep lqr graph of ``steps`` run to completion with a node made slow by the test
    hook in ``delay_env``; (graph, result, bag directory), the channel's completion asserted."""
    env = dict(os.environ, UWOC_SKIP_SETUP='1', FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
               PYTHONUNBUFFERED='1', **delay_env)
    bag = tmp_path / 'bag'
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', bag_dir=bag, env=env,
                  mode='lockstep', controller='lqr', extra=['-p', f'steps:={steps}'])
    try:
        result = graph.run_to_completion(240.0)
    finally:
        graph.stop()
    assert result.stats['channel']['done'], graph.log('channel')[-2000:]
    return graph, result, bag


@pytest.mark.graph
def test_lagging_transmitter_reports_the_motion_of_every_step_before_it_stops(tmp_path,
                                                                             ros_domain_id):
    """The transmitter's motion reports follow the channel's clock outside the lockstep loop,
    so on a busy machine it lags the clock; the graph stops it as soon as the channel is done.
    Made to lag (each tick 15 ms, against the channel's lockstep ≈ 100 steps/s) it first
    reports every tick still queued at the stop: the bag holds the motion of steps 0..N
    without a gap (before: the tail of the run was lost whenever the transmitter lagged)."""
    from uwoc_ros.analysis.score.bag_score import score_bag

    # 300 ticks at 15 ms: the lag at the stop is < 4.5 s, inside topics.TRANSMITTER_DRAIN_S
    ns, steps = f'/txlag{SUFFIX}', 300
    graph, result, bag = _lagging_lockstep_run(tmp_path, ns, steps,
                                               UWOC_TEST_CLOCK_DELAY_S='0.015')
    transmitter = result.stats['transmitter']
    assert transmitter['received']['clock'] == steps + 1, transmitter
    assert transmitter['published']['motion'] == steps + 1, transmitter
    gaps = score_bag(bag).topic_gaps[f'{ns}/transmitter/motion']
    assert gaps['gaps'] == 0 and gaps['missing'] == 0, gaps
    assert gaps['first_step'] == 0 and gaps['last_step'] == steps, gaps
    assert _on_disk(bag, f'{ns}/transmitter/motion') == steps + 1
    print('\n' + next((line for line in graph.log('transmitter').splitlines()
                       if 'queued clock tick' in line), 'the transmitter did not lag'))


@pytest.mark.graph
def test_lagging_recorder_takes_every_queued_message_before_it_closes(tmp_path, ros_domain_id):
    """A recorder behind the run (each message 5 ms: ≈ 18 s for the 300 steps' ≈ 3600
    messages, against the lockstep channel's few seconds) is stopped after the other nodes;
    it takes every message still queued in its readers (the history holds
    topics.STREAM_DEPTH samples per topic) before it closes the bag, so the bag holds every
    step of every loop topic (before: it stopped taking them after 5 s and the run's tail was
    lost: a CI-like load did it with no delay at all)."""
    from uwoc_ros.analysis.score.bag_score import score_bag

    ns, steps = f'/reclag{SUFFIX}', 300
    graph, result, bag = _lagging_lockstep_run(tmp_path, ns, steps,
                                               UWOC_TEST_WRITE_DELAY_S='0.005')
    assert result.stats['recorder']['closed'], graph.log('recorder')[-2000:]
    gaps = score_bag(bag).topic_gaps
    for name in ('truth', 'photodiode', 'estimate', 'command', 'transmitter/motion'):
        topic = gaps[f'{ns}/{name}']
        assert topic['gaps'] == 0 and topic['first_step'] == 0, (name, topic)
        assert topic['last_step'] >= steps - 1, (name, topic)
    for name in ('clock', 'truth', 'photodiode', 'estimate', 'estimator/step',
                 'controller/step'):
        assert _on_disk(bag, f'{ns}/{name}') == steps + 1, name
    print('\n' + next((line for line in graph.log('recorder').splitlines()
                       if 'queued' in line), 'the recorder did not lag'))
