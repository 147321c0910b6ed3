"""The graph runner as a supervisor (issue 12 items 4, 12; issue 13 item 8).

* respawn: a node SIGKILLed mid-run is started again (``--respawn``), configured and activated
  by the runner, and the run completes; the count is bounded (``--respawn-max-retries``);
* the children die with the runner, even if it is SIGKILLed (``PR_SET_PDEATHSIG``: SIGTERM,
  so the recorder still closes its bag);
* a run that ended before its last step exits non-zero;
* a failing node's reason on the runner's terminal; configuration errors and early signals give
  one line, never a traceback;
* managed (lifecycle) nodes: a node started with ``autostart:=false`` waits unconfigured until
  something drives configure → activate.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from graph_helpers import probe_node, ros_context, spin_until, wait_for_graph_ready
import pytest

from uwoc_ros.bag.reader import bag_info
from uwoc_ros.graph.args import START_ORDER
from uwoc_ros.graph.runner import Graph
from uwoc_ros.nodes.base import STOP_GRACE_S

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / 'scripts'
SUFFIX = f'_{os.getpid()}'
_counter = itertools.count()
# a bound for the start of one node process on a loaded 2-core machine (interpreter, rclpy,
# discovery); not a performance target
START_S = 60.0


def private_env(**extra) -> dict[str, str]:
    """A private ROS_DOMAIN_ID in 121–140, localhost discovery, UDP only (a SIGKILLed node
    leaves no shared-memory files)."""
    domain = 121 + (os.getpid() * 3 + next(_counter)) % 20
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               UWOC_SKIP_SETUP='1', FASTDDS_BUILTIN_TRANSPORTS='UDPv4', PYTHONUNBUFFERED='1')
    env.update(extra)
    return env


def start_script(args, env, **kwargs) -> subprocess.Popen:
    """``scripts/graph.sh args`` with its output captured (own session: a test's kill never
    reaches pytest)."""
    return subprocess.Popen([str(SCRIPTS / 'graph.sh'), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            **kwargs)


def wait_for_file_text(path: Path, text: str, timeout_s: float) -> bool:
    """Wait until ``path`` exists and holds ``text``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.is_file() and text in path.read_text(errors='replace'):
            return True
        time.sleep(0.1)
    return False


def children_of(pid: int) -> set[int]:
    """The direct children of ``pid`` (/proc)."""
    children = set()
    for task in Path(f'/proc/{pid}/task').iterdir():
        children.update(int(c) for c in (task / 'children').read_text().split())
    return children


def alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state != 'Z'


def wait_for_text_after(path: Path, mark: str, text: str, timeout_s: float) -> bool:
    """Wait until ``path`` holds ``text`` after the last ``mark``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        content = path.read_text(errors='replace') if path.is_file() else ''
        if mark in content and text in content.rsplit(mark, 1)[1]:
            return True
        time.sleep(0.05)
    return False


def no_traceback(text: str) -> None:
    assert 'Traceback' not in text, text


# --------------------------------------------------------------------------------------------
# One-line errors, no tracebacks (issue 12 item 12)
# --------------------------------------------------------------------------------------------

def test_malformed_params_file_is_one_line(tmp_path):
    """``channel.sh --ros-args --params-file malformed.yaml`` and ``graph.sh --params
    malformed.yaml``: one line naming the file, exit 2 (today: 16 traceback lines of an
    RCLError, exit 1; the runner: 7 lines of the YAML parser)."""
    bad = tmp_path / 'malformed.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    steps: [1, 2\n')
    for command in ([str(SCRIPTS / 'channel.sh'), '--ros-args', '--params-file', str(bad)],
                    [str(SCRIPTS / 'graph.sh'), '--params', str(bad)]):
        done = subprocess.run(command, env=private_env(), capture_output=True, text=True,
                              timeout=120)
        output = (done.stdout + done.stderr).strip()
        assert done.returncode == 2, output
        no_traceback(output)
        lines = [line for line in output.splitlines() if line.strip()]
        assert len(lines) == 1 and str(bad) in lines[0] and 'error' in lines[0], output


def test_a_node_hung_in_its_stop_ends_itself():
    """The stop watchdog: a process still stopping STOP_GRACE_S + 2 ack_timeout_s after its
    stop signal exits 1 with one line (so a hung node never outlives its graph)."""
    code = ('import time, types\n'
            'import uwoc_ros.nodes.base as base\n'
            'base.STOP_GRACE_S = 0.2\n'
            'value = types.SimpleNamespace(value=0.0)\n'
            'base.stop_watchdog(types.SimpleNamespace(get_parameter=lambda name: value))\n'
            'time.sleep(60)\n')
    started = time.monotonic()
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 1, done.stderr
    assert done.stderr.strip().splitlines() == [
        'error: still stopping 0 s after the stop signal: exiting'], done.stderr
    assert time.monotonic() - started < 60


@pytest.mark.graph
def test_stop_during_start_gives_no_traceback(tmp_path):
    """The runner stops a pair whose nodes are still starting (importing rclpy): every node
    ends at once, none with a traceback in its log (today: SIGINT, KeyboardInterrupt
    tracebacks). SIGTERM before a node's first line of Python kills it silently; after it
    (uwoc_ros.nodes.entry) the node exits 0."""
    graph = Graph(namespace=f'/early{SUFFIX}', log_dir=tmp_path / 'logs', env=private_env(),
                  lifecycle=False)
    try:
        time.sleep(0.5)
        killed = graph.stop(timeout=START_S)
    finally:
        graph.stop()
    assert not killed
    for node in graph.processes:
        no_traceback(graph.log(node))
    codes = graph.poll()
    assert all(code in (0, -signal.SIGTERM) for code in codes.values()), codes


@pytest.mark.graph
def test_failing_node_reason_on_the_terminal(tmp_path):
    """A node that fails at start: the runner prints its first error line (not only "logs
    in"), exits non-zero, and no log holds a traceback. (A bad parameter value is caught by
    the runner before any node starts, test_nodes_params; a bag directory below a regular
    file passes that check and fails in the recorder.)"""
    logs = tmp_path / 'logs'
    (tmp_path / 'a_file').write_text('')
    process = start_script(['--ns', f'/fail{SUFFIX}', '--log-dir', str(logs), '--bag',
                            str(tmp_path / 'a_file' / 'bag')], private_env())
    output, _ = process.communicate(timeout=3 * START_S)
    assert process.returncode != 0, output
    assert 'recorder: exit 2: configuration error: bag_dir ' in output, output
    no_traceback(output)
    for node in START_ORDER:
        if (logs / f'{node}.log').is_file():
            no_traceback((logs / f'{node}.log').read_text())


# --------------------------------------------------------------------------------------------
# Supervision (issue 12 item 4)
# --------------------------------------------------------------------------------------------

@pytest.mark.graph
def test_interrupted_run_exits_non_zero(tmp_path):
    """SIGINT to the runner before the last step: the pair stops cleanly (bag closed) and the
    runner says at which step and exits 130 (today 0)."""
    logs, bag = tmp_path / 'logs', tmp_path / 'bag'
    process = start_script(['--ns', f'/intr{SUFFIX}', '--log-dir', str(logs), '--bag', str(bag),
                            '--', '-p', 'steps:=1000000'], private_env())
    try:
        assert wait_for_file_text(logs / 'channel.log', 'graph ready', 3 * START_S)
        time.sleep(1.0)
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=3 * START_S)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 128 + signal.SIGINT, output
    assert 'of 1000000 steps' in output and 'before its last step' in output, output
    assert not bag_info(bag).truncated


@pytest.mark.graph
def test_children_die_with_a_sigkilled_runner(tmp_path):
    """SIGKILL of the runner: every node stops (SIGTERM from PR_SET_PDEATHSIG), the recorder
    closes its bag (today: 5 nodes keep running, the bag is never closed)."""
    logs, bag = tmp_path / 'logs', tmp_path / 'bag'
    process = start_script(['--ns', f'/orphan{SUFFIX}', '--log-dir', str(logs), '--bag',
                            str(bag), '--', '-p', 'steps:=1000000'], private_env())
    nodes: set[int] = set()
    try:
        assert wait_for_file_text(logs / 'channel.log', 'graph ready', 3 * START_S)
        time.sleep(1.0)
        nodes = children_of(process.pid)
        assert len(nodes) == len(START_ORDER), nodes
        process.kill()
        process.wait(timeout=10)
        # a node stops cleanly within its drain bound (ack_timeout_s = 5 s) plus its shutdown;
        # one hung in its shutdown ends itself STOP_GRACE_S + 2 ack_timeout_s after the signal
        bound = STOP_GRACE_S + 2 * 5.0 + 15.0
        deadline = time.monotonic() + bound
        while any(alive(pid) for pid in nodes) and time.monotonic() < deadline:
            time.sleep(0.1)
        survivors = {pid: Path(f'/proc/{pid}/cmdline').read_text().split('\0')[3]
                     for pid in nodes if alive(pid)}
        gone_s = time.monotonic() - deadline + bound
    finally:
        for pid in nodes:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert not survivors, (survivors, {node: (logs / f'{node}.log').read_text()[-1500:]
                                       for node in survivors.values()})
    assert wait_for_file_text(logs / 'recorder.log', '"closed": true', 10.0), \
        (logs / 'recorder.log').read_text()
    assert not bag_info(bag).truncated
    print(f'\nrunner SIGKILLed: every node gone {gone_s:.1f} s later, bag closed')


@pytest.mark.graph
def test_respawn_survives_a_node_death(tmp_path):
    """``--respawn estimator``: a SIGKILLed estimator is started again, configured and
    activated by the runner (its log continues after the respawn line), and the run completes:
    exit 0, every step. Today one death tears the pair down."""
    logs, bag = tmp_path / 'logs', tmp_path / 'bag'
    steps = 3000
    process = start_script(['--ns', f'/respawn{SUFFIX}', '--log-dir', str(logs), '--bag',
                            str(bag), '--respawn', 'estimator', '--respawn-delay', '0.5',
                            '--respawn-max-retries', '1', '--', '-p', f'steps:={steps}'],
                           private_env())
    estimator_log = logs / 'estimator.log'
    try:
        assert wait_for_file_text(logs / 'channel.log', 'graph ready', 3 * START_S)
        time.sleep(1.0)
        first = [pid for pid in children_of(process.pid)
                 if 'estimator' in Path(f'/proc/{pid}/cmdline').read_text()]
        assert len(first) == 1
        os.kill(first[0], signal.SIGKILL)
        killed_at = time.monotonic()
        # the respawned estimator is driven to active by the runner
        assert wait_for_text_after(estimator_log, 'respawn 1 of 1', 'lifecycle: active',
                                   3 * START_S), estimator_log.read_text()
        downtime = time.monotonic() - killed_at
        output, _ = process.communicate(timeout=10 * START_S)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 0, output
    assert 'estimator: exit 0 (respawned 1 time' in output, output
    assert f'steps: {steps} of {steps}' in output, output
    assert not bag_info(bag).truncated
    log = estimator_log.read_text()
    assert log.count('lifecycle: inactive') == 2 and log.count('UWOC_STATS') == 1, log
    print(f'\nestimator SIGKILLed, active again {downtime:.1f} s later; '
          + next(line.strip() for line in output.splitlines() if 'steps:' in line))


@pytest.mark.graph
def test_respawn_count_is_bounded(tmp_path):
    """``--respawn-max-retries 0``: the first death is not respawned; the pair stops, the
    runner names the node and its exit, and exits 1."""
    logs, bag = tmp_path / 'logs', tmp_path / 'bag'
    process = start_script(['--ns', f'/bound{SUFFIX}', '--log-dir', str(logs), '--bag',
                            str(bag), '--respawn', 'controller', '--respawn-max-retries', '0',
                            '--', '-p', 'steps:=1000000'], private_env())
    try:
        assert wait_for_file_text(logs / 'channel.log', 'graph ready', 3 * START_S)
        time.sleep(1.0)
        controller = [pid for pid in children_of(process.pid)
                      if 'controller' in Path(f'/proc/{pid}/cmdline').read_text()]
        os.kill(controller[0], signal.SIGKILL)
        output, _ = process.communicate(timeout=3 * START_S)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 1, output
    assert 'controller: exit -9 (killed by SIGKILL; no respawn left)' in output, output
    assert 'before its last step' in output, output


# --------------------------------------------------------------------------------------------
# Managed (lifecycle) nodes (issue 13 item 8)
# --------------------------------------------------------------------------------------------

@pytest.mark.graph
def test_hand_started_node_waits_for_configure_and_activate(tmp_path):
    """A node started by hand with ``autostart:=false`` stays unconfigured (no input
    subscription) until a lifecycle client configures and activates it; with the default
    ``autostart`` (true) it is active by itself."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    import rclpy

    env = private_env()
    ns = f'/life{SUFFIX}'
    args = ['--ros-args', '-r', f'__ns:={ns}', '-p', 'expected_nodes:=[estimator]']
    managed = subprocess.Popen([str(SCRIPTS / 'estimator.sh'), *args, '-r',
                                '__node:=estimator', '-p', 'autostart:=false'], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
    context = ros_context(env['ROS_DOMAIN_ID'])
    try:
        probe, executor = probe_node(context, 'probe')
        get_state = probe.create_client(GetState, f'{ns}/estimator/get_state')
        change = probe.create_client(ChangeState, f'{ns}/estimator/change_state')

        def call(client, request):
            assert spin_until(executor, client.service_is_ready, START_S)
            future = client.call_async(request)
            assert spin_until(executor, future.done, START_S)
            return future.result()

        def state() -> str:
            return call(get_state, GetState.Request()).current_state.label

        def subscribed() -> bool:
            return any(i.node_name == 'estimator' for i in
                       probe.get_subscriptions_info_by_topic(f'{ns}/photodiode'))

        assert state() == 'unconfigured'
        spin_until(executor, lambda: False, 1.0)
        assert not subscribed()
        for transition, label in ((Transition.TRANSITION_CONFIGURE, 'inactive'),
                                  (Transition.TRANSITION_ACTIVATE, 'active')):
            request = ChangeState.Request()
            request.transition.id = transition
            assert call(change, request).success
            assert state() == label
        assert spin_until(executor, subscribed, START_S)
        # a transition not allowed in this state (a configure sent again) is refused, and
        # the node lives on (rclpy alone raises in the service callback: the node would die)
        request = ChangeState.Request()
        request.transition.id = Transition.TRANSITION_CONFIGURE
        assert not call(change, request).success
        assert state() == 'active' and managed.poll() is None
    finally:
        managed.send_signal(signal.SIGINT)
        output, _ = managed.communicate(timeout=START_S)
        rclpy.try_shutdown(context=context)
    assert managed.returncode == 0, output
    no_traceback(output)


@pytest.mark.graph
def test_runner_drives_every_node_to_active(tmp_path):
    """The runner starts every node unconfigured, configures all, then activates all: each
    log shows configure before activate, and no node was active before all were
    configured."""
    graph = Graph(namespace=f'/drive{SUFFIX}', log_dir=tmp_path / 'logs', env=private_env(),
                  extra=['-p', 'steps:=1000000'])
    try:
        assert wait_for_graph_ready(graph, 3 * START_S), graph.log('channel')
        assert graph.lifecycle_times, graph.lifecycle_times
    finally:
        graph.stop()
    configured = max(graph.lifecycle_times[n]['inactive'] for n in graph.processes)
    activated = min(graph.lifecycle_times[n]['active'] for n in graph.processes)
    assert configured <= activated, graph.lifecycle_times
    for node in graph.processes:
        log = graph.log(node)
        assert log.index('lifecycle: inactive') < log.index('lifecycle: active'), log
    print(f'\nconfigure -> activate of {len(graph.processes)} nodes: '
          f'{max(t["active"] for t in graph.lifecycle_times.values()) - graph.started:.2f} s '
          'after the start')


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v']))
