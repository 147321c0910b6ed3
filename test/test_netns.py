"""Two hosts on one machine: the netns harness, DDS discovery and the loop across a lossy link.

Everything marked ``netns`` needs root, iproute2 and nftables (installed with apt-get when
missing) and skips with the reason otherwise. Namespaces are ``uwoc_nt<name>_{tx,rx}``;
leftovers of a crashed run are removed first, and every test removes its own.
Results (latency, delivery) are printed: run with ``-s`` to see them.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import netns
import pytest

ROOT = Path(__file__).resolve().parents[1]
HELPERS = Path(__file__).resolve().parent / 'netns_helpers'
PROFILE = ROOT / 'config' / 'fastdds_lossy_link.xml'
# Namespace names are global to the machine: they carry the pytest process id, so that the
# suites of several worktrees run side by side without deleting each other's namespaces.
TAG_BASE = 'uwoc_nt'
TAG_PREFIX = f'{TAG_BASE}{os.getpid()}'

sys.path.insert(0, str(HELPERS))
from measure_link import run_once  # noqa: E402


def _remove_dead_runs_leftovers() -> None:
    """Delete the namespaces of earlier runs of this file whose process is gone."""
    for name in netns.list_namespaces(TAG_BASE):
        match = re.match(rf'{TAG_BASE}(\d+)[a-z]', name)
        if match and not Path(f'/proc/{match.group(1)}').exists():
            netns.delete_namespace(name)


@pytest.fixture(scope='module')
def netns_ok():
    """Skip unless network namespaces work; remove leftovers of earlier runs."""
    reason = netns.skip_reason(install=True)
    if reason:
        pytest.skip(reason)
    _remove_dead_runs_leftovers()
    yield
    leftovers = netns.cleanup_leftovers(TAG_PREFIX)
    assert not leftovers, f'namespaces left behind: {leftovers}'


def _tag(name: str) -> str:
    return f'nt{os.getpid()}{name}'


# ----------------------------------------------------------------------------- pure parts
def test_loss_ruleset_deletes_table_first():
    text = netns.loss_ruleset(30, 'veth_rx')
    assert text.index('delete table inet uwoc_loss') < text.index('chain input')
    assert 'iifname "veth_rx" numgen random mod 100 < 30 counter drop' in text
    with pytest.raises(ValueError, match='within'):
        netns.loss_ruleset(101, 'veth_rx')
    with pytest.raises(ValueError, match='interface'):
        netns.loss_ruleset(10, 'veth rx; flush ruleset')


def test_ros_env_explicit_peer_variant():
    env = netns.ros_env(77, peers=['10.231.1.2'], profiles_file=PROFILE, base={'X': '1'})
    assert env['ROS_DOMAIN_ID'] == '77'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_STATIC_PEERS'] == '10.231.1.2'
    assert env['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(PROFILE)
    bare = netns.ros_env(77, transports=None, base={'ROS_STATIC_PEERS': 'x',
                                                    'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'})
    assert 'ROS_STATIC_PEERS' not in bare and 'FASTDDS_BUILTIN_TRANSPORTS' not in bare
    with pytest.raises(ValueError):
        netns.ros_env(77, peers=['not-an-ip'])
    with pytest.raises(ValueError, match='discovery_range'):
        netns.ros_env(77, discovery_range='LAN')


def test_link_rejects_bad_names():
    with pytest.raises(ValueError, match='tag'):
        netns.TwoHostLink('Bad_Tag')
    with pytest.raises(ValueError, match='10.0.0.0/8'):
        netns.TwoHostLink('ok', subnet='192.168.1')
    with pytest.raises(ValueError, match='prefix|outside'):
        netns.cleanup_leftovers('other_')


def test_skip_reason_names_root(monkeypatch):
    monkeypatch.setattr(netns.os, 'geteuid', lambda: 1000)
    reason = netns.skip_reason(install=False)
    assert reason is not None and 'root' in reason


# ------------------------------------------------------------------------- the harness
@pytest.mark.netns
def test_link_lifecycle_and_cleanup_on_error(netns_ok):
    link = netns.TwoHostLink(_tag('life'), subnet='10.231.11')
    with pytest.raises(RuntimeError, match='boom'), link:
        assert set(netns.list_namespaces(TAG_PREFIX + 'life')) == {link.tx_ns, link.rx_ns}
        addrs = link.run('rx', ['ip', '-br', 'addr', 'show', 'veth_rx']).stdout
        assert '10.231.11.2/24' in addrs
        lo = link.run('tx', ['ip', '-br', 'link', 'show', 'lo']).stdout
        assert 'UNKNOWN' in lo or 'UP' in lo
        # the host's own namespace got no veth end
        host = subprocess.run(['ip', '-br', 'link'], capture_output=True, text=True).stdout
        assert 'veth_tx' not in host and 'veth_rx' not in host
        raise RuntimeError('boom')
    assert netns.list_namespaces(TAG_PREFIX + 'life') == []


@pytest.mark.netns
def test_loss_rule_replaced_not_added(netns_ok):
    with netns.TwoHostLink(_tag('loss'), subnet='10.231.12') as link:
        link.set_loss('rx', 10)
        link.set_loss('rx', 30)
        table = netns.loss_counters(link.rx_ns)
        assert table.count('numgen random mod 100') == 1, table
        assert '< 30' in table
        link.set_loss('rx', 0)
        assert netns.loss_counters(link.rx_ns) == ''
        assert netns.dropped_packets(link.rx_ns) == 0


@pytest.mark.netns
def test_start_in_stops_with_sigint_then_sigkill(netns_ok, tmp_path):
    polite = ('import signal, sys, time\n'
              'signal.signal(signal.SIGINT, lambda *a: sys.exit(3))\n'
              'print("up", flush=True)\n'
              'time.sleep(60)\n')
    stubborn = ('import signal, time\n'
                'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                'print("up", flush=True)\n'
                'time.sleep(60)\n')
    with netns.TwoHostLink(_tag('proc'), subnet='10.231.13') as link:
        procs = [link.start('rx', [sys.executable, '-c', code], log_path=tmp_path / f'{i}.log')
                 for i, code in enumerate((polite, stubborn))]
        deadline = time.monotonic() + 20
        while not all('up' in p.output() for p in procs) and time.monotonic() < deadline:
            time.sleep(0.05)
        ident = subprocess.run(['ip', 'netns', 'identify', str(procs[0].pid)],
                               capture_output=True, text=True).stdout.strip()
        assert ident == link.rx_ns  # the command itself runs inside rx (exec in place)
        started = time.monotonic()
        assert procs[0].stop(timeout=5) == 3
        assert procs[1].stop(timeout=1) == -signal.SIGKILL
        assert time.monotonic() - started < 10


# ------------------------------------------------------------------------ DDS across it
DISCOVERY_CASES = [
    # (range, static peer, transports, expect discovery)
    ('LOCALHOST', True, 'UDPv4', True),
    ('LOCALHOST', True, None, True),
    ('LOCALHOST', False, None, False),
    ('SUBNET', False, 'UDPv4', True),
    ('OFF', True, 'UDPv4', False),
]


@pytest.mark.netns
@pytest.mark.graph
@pytest.mark.parametrize(('rng', 'peer', 'transports', 'expected'), DISCOVERY_CASES,
                         ids=[f'{r}-{"peer" if p else "nopeer"}-{t or "default"}'
                              for r, p, t, _ in DISCOVERY_CASES])
def test_discovery_across_namespaces(netns_ok, tmp_path, rng, peer, transports, expected):
    """Which discovery configuration crosses the veth (SHM in the shared /dev/shm does not)."""
    domain = 71 + DISCOVERY_CASES.index((rng, peer, transports, expected))
    with netns.TwoHostLink(_tag('disc'), subnet='10.231.14') as link:
        result = run_once(link, domain, 0, False, f'{rng}{"+peers" if peer else ""}',
                          transports, count=20, rate=20.0, reliability='reliable', depth=10,
                          logdir=tmp_path, disc_timeout=8.0 if expected else 5.0)
    print('\nDISCOVERY', json.dumps(result))
    if expected:
        assert result['rc'] == 0 and result['delivery'] == 1.0, result
        assert result['discovery_s'] < 8.0
    else:
        assert result['rc'] == 2 and result['received'] == 0, result


LOSS_CASES = [
    # (loss %, lossy-link profile, depth (0: keep all), bound on p99 round trip in ms or None,
    # min delivery). Keep-last 10 at 20 Hz: a sample not repaired within ~0.5 s is
    # overwritten, which bounds the tail (~0.5 s plus the round trip) at the price of rare
    # losses; keep-all delivers everything, and only the profile keeps its tail short (the
    # defaults measured p99 2.9 s at 10 %, 8.9 s at 30 %). The bounds have CI margin over the
    # measured figures (docs/networking.md).
    (0, False, 10, 100.0, 1.0),
    (0, True, 10, 100.0, 1.0),
    (10, False, 10, None, 0.95),
    (10, True, 10, 600.0, 0.99),
    (30, False, 10, None, 0.9),
    (30, True, 10, 750.0, 0.97),
    (30, True, 0, 750.0, 1.0),
]


@pytest.mark.netns
@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.parametrize(('loss', 'profile', 'depth', 'p99_bound', 'min_delivery'), LOSS_CASES,
                         ids=[f'loss{c[0]}-{"profile" if c[1] else "default"}-'
                              f'{"keepall" if c[2] == 0 else f"depth{c[2]}"}'
                              for c in LOSS_CASES])
def test_ping_pong_under_loss(netns_ok, tmp_path, loss, profile, depth, p99_bound,
                              min_delivery):
    """Reliable ping-pong, 200 pings at 20 Hz, loss on rx's input.

    With the lossy-link profile (50 ms heartbeat) the median stays at a few ms and nearly
    everything is delivered; with the defaults (3 s heartbeat) only delivery is checked (the
    median round trip at 30 % loss is ~0.1 s and 2-3 % are overwritten before repair).
    """
    domain = 76 + LOSS_CASES.index((loss, profile, depth, p99_bound, min_delivery))
    with netns.TwoHostLink(_tag('loss'), subnet='10.231.15') as link:
        result = run_once(link, domain, loss, profile, 'LOCALHOST+peers', 'UDPv4', count=200,
                          rate=20.0, reliability='reliable', depth=depth, logdir=tmp_path,
                          disc_timeout=20.0)
    print('\nPINGPONG', json.dumps(result))
    assert result['rc'] == 0 and result['completed'], result
    assert result['pong_rc'] == 0 and result['pong_echoed'] >= result['received'], result
    assert result['delivery'] >= min_delivery, result
    if loss:
        assert result['dropped_packets'] > 0, 'the nftables rule dropped nothing'
    if p99_bound is not None:
        assert result['p99_ms'] <= p99_bound, result
    if profile and loss:
        assert result['p50_ms'] <= 80.0, result  # defaults: ~0.1 s at 30 %
    assert not math.isnan(result['p50_ms'])


# ------------------------------------------------------------------- the real graph across
TX_NODES = ('transmitter',)
RX_NODES = ('recorder', 'estimator', 'controller', 'channel')


def _stats(log: str) -> dict:
    """The node's final ``UWOC_STATS`` JSON line ({} if none)."""
    lines = [x for x in log.splitlines() if x.startswith('UWOC_STATS ')]
    return json.loads(lines[-1][len('UWOC_STATS '):]) if lines else {}


def run_graph_across(link: netns.TwoHostLink, domain: int, loss: float, workdir: Path,
                     profile: Path | None = PROFILE, timeout: float = 45.0) -> dict:
    """Transmitter in tx, channel/estimator/controller/recorder in rx; lockstep; loss on rx.

    Returns the nodes' exit codes and stats, the bag score figures and the link figures.
    """
    from uwoc_ros.graph import args as graph_args
    from uwoc_ros.graph.runner import node_command

    link.set_loss('rx', loss)
    namespace = '/pair1'
    bag = workdir / 'bag'
    procs: dict[str, netns.NetnsProcess] = {}
    started = time.monotonic()
    try:
        for node in graph_args.START_ORDER:  # recorder first, channel last (as the runner does)
            side = 'tx' if node in TX_NODES else 'rx'
            env = link.ros_env(side, domain, profiles_file=profile)
            args = graph_args.graph_ros_args(node, namespace, mode='lockstep', bag_dir=bag)
            procs[node] = link.start(side, node_command(node, args), env=env,
                                     log_path=workdir / f'{node}.log', cwd=workdir)
        try:
            procs['channel'].wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pass
        order = [n for n in graph_args.STOP_ORDER if n in procs]
        codes = netns.stop_all([procs[n] for n in order[:-1]], timeout=15)
        codes.update(netns.stop_all([procs[order[-1]]], timeout=15))
    finally:
        for proc in procs.values():
            proc.stop(timeout=2)
        dropped = netns.dropped_packets(link.rx_ns)
        link.clear_loss('rx')
    wall = time.monotonic() - started
    stats = {node: _stats(proc.output()) for node, proc in procs.items()}
    exit_codes = {node: proc.popen.returncode for node, proc in procs.items()}
    motion_sent = stats['transmitter'].get('published', {}).get('motion', 0)
    motion_got = stats['recorder'].get('received', {}).get(f'{namespace}/transmitter/motion', 0)
    return {'loss': loss, 'exit_codes': exit_codes, 'stats': stats, 'bag': str(bag),
            'wall_s': round(wall, 2), 'dropped_packets': dropped,
            'motion_sent': motion_sent, 'motion_received': motion_got,
            'logs': {n: p.output()[-1500:] for n, p in procs.items()}}


GRAPH_CASES = ((0, True), (10, True), (30, True), (30, False))


@pytest.mark.netns
@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.parametrize(('loss', 'profile'), GRAPH_CASES,
                         ids=[f'loss{x}-{"profile" if p else "default"}' for x, p in GRAPH_CASES])
def test_graph_across_two_hosts(netns_ok, tmp_path, loss, profile):
    """The paper run with the transmitter on the other host: it completes and converges.

    With the lossy-link profile the recorder also gets every motion message of the
    transmitter; with the defaults that is only reported (measured 261 of 1201 at 30 %), and
    the run itself may not complete in time (a late set-point schedule costs deadlines).

    Only the transmitter's topics (link parameters, set-point schedule, motion) and the
    clock cross the link; the loss is on rx's input, i.e. on everything the transmitter sends.
    """
    from uwoc_ros.analysis.score.bag_score import score_bag
    from uwoc_ros.params import load_scenario

    domain = 83 + GRAPH_CASES.index((loss, profile))
    with netns.TwoHostLink(_tag('graph'), subnet='10.231.16') as link:
        result = run_graph_across(link, domain, loss, tmp_path,
                                  profile=PROFILE if profile else None,
                                  timeout=40.0 if profile else 30.0)
    channel = result['stats']['channel']
    summary = {'profile': profile}
    summary.update({k: result[k] for k in ('loss', 'wall_s', 'dropped_packets', 'motion_sent',
                                           'motion_received', 'exit_codes')})
    summary.update(steps=channel.get('steps'), deadline_misses=channel.get('deadline_misses'),
                   late_commands=channel.get('late_commands'),
                   run_wall_s=channel.get('run_wall_s'))
    assert all(code is not None for code in result['exit_codes'].values())
    assert result['motion_sent'] > 0, 'the transmitter did not run across the link'
    if not profile and channel.get('done') is not True:
        # defaults under loss: the set-point schedule may arrive many heartbeats late; each
        # late step costs the channel's 2 s deadline, so the run may not finish in time
        print('\nGRAPH (defaults: did not complete in 30 s)', json.dumps(summary))
        return
    assert channel.get('done') is True, f'{summary}\n{result["logs"]}'
    assert all(code == 0 for code in result['exit_codes'].values()), \
        f'{summary}\n{result["logs"]}'
    score = score_bag(result['bag'])
    fig = score.figures
    summary.update({k: fig.get(k) for k in ('convergence_steps_x2', 'convergence_steps_x3',
                                            'tracking_rmse_x2', 'missing_messages')})
    print('\nGRAPH', json.dumps(summary))
    assert channel['steps'] == load_scenario().steps, summary
    assert math.isfinite(fig['convergence_steps_x2']), summary
    assert fig['convergence_steps_x2'] < 200, summary
    # the loop's topics are all there; the transmitter's motion report crosses the lossy link
    # and, with the defaults, may lose messages (reported, as the docstring says): it counts in
    # missing_messages since the scorer reports motion gaps (issue 12 item 14)
    loop_missing = sum(gaps['missing'] for topic, gaps in score.topic_gaps.items()
                       if not topic.endswith('/transmitter/motion'))
    summary.update(loop_missing=loop_missing)
    assert loop_missing == 0, summary
    if profile:
        assert fig['missing_messages'] == 0, summary
    if loss:
        assert result['dropped_packets'] > 0, 'the nftables rule dropped nothing'
    assert result['motion_sent'] > 0
    if profile:
        # without the profile the 3 s heartbeat leaves the keep-all stream seconds behind, and
        # the exit drain (ack_timeout_s) can end before the recorder has it all: only reported
        assert result['motion_received'] == result['motion_sent'], summary


@pytest.mark.graph
def test_lossy_link_profile_parses(tmp_path):
    """Fast DDS accepts every element of the profile (a bad one logs XMLPARSER and is dropped)."""
    code = ('import rclpy\nrclpy.init()\nnode = rclpy.create_node("uwoc_profile_probe")\n'
            'node.create_publisher(__import__("std_msgs.msg").msg.Header, "p", 10)\n'
            'print("NODE_OK")\nrclpy.try_shutdown()\n')
    env = netns.ros_env(90, profiles_file=PROFILE)
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert proc.returncode == 0 and 'NODE_OK' in proc.stdout, proc.stderr
    assert 'XMLPARSER' not in proc.stdout + proc.stderr, proc.stderr


@pytest.mark.graph
@pytest.mark.slow
def test_lossy_link_profile_keeps_localhost_graph_working(tmp_path):
    """The profile can stay exported: a localhost graph (SHM allowed) runs as before."""
    from uwoc_ros.graph.runner import run_graph

    env = netns.ros_env(90, profiles_file=PROFILE, transports=None)
    result = run_graph(timeout=50.0, namespace='/pairp', log_dir=tmp_path / 'logs',
                       bag_dir=tmp_path / 'bag', mode='lockstep', env=env)
    logs = {node: (result.log_dir / f'{node}.log').read_text(errors='replace')
            for node in result.exit_codes}
    assert result.ok and not result.killed, (result.exit_codes, logs)
    assert result.stats['channel']['steps'] > 0
    assert result.stats['channel']['deadline_misses'] == 0
    for node, text in logs.items():
        assert 'XMLPARSER' not in text, f'{node}: Fast DDS rejected the profile:\n{text[-2000:]}'
