"""Run a pair's whole graph as processes: start, drive the lifecycle, supervise, stop, collect.

``uwoc_graph [--ns /pair1] [--controller NAME] [--params FILE]... [--bag DIR]
[--mode lockstep|realtime] [--log-dir DIR] [--timeout S] [--respawn NODE]... [--respawn-delay S]
[--respawn-max-retries N] [-- extra ros args]``

Every node is started as ``python -m uwoc_ros.nodes.entry <node> --ros-args -r __ns:=NS
-r /clock:=NS/clock --params-file config/paper.yaml --params-file config/graph.yaml
[--params-file FILE]... -p mode:=... [extra ros args] -p autostart:=false`` in one process
group of the pair (a Ctrl-C on the terminal reaches this runner only, and the runner stops the
nodes in order), with SIGTERM as its parent-death signal (the nodes stop cleanly, the bag is
closed, even if the runner is SIGKILLed). The runner configures every node, then activates
every one (lifecycle services), so the pair starts together. A node that dies is respawned if
its policy allows (``--respawn``: configured and activated again), else the pair is stopped.
The channel exits when the run is complete (``exit_when_done``); the runner then SIGTERMs
transmitter, estimator and controller, waits, and the recorder last so it has everything.
Each node's output goes to ``<log_dir>/<node>.log``; its final ``UWOC_STATS`` line is parsed
into the result; a failed node's first error line is printed. Exit code: 0 for a complete run,
128 + the signal when a signal stopped it before its last step, 1 otherwise.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

from uwoc_ros.contract.topics import DRAIN_S, STATS_PREFIX
from uwoc_ros.core.schema import CONTROLLER_NAMES
from uwoc_ros.graph.args import (
    START_ORDER,
    STOP_ORDER,
    check_ros_args,
    graph_ros_args,
    split_extra_ros_args,
)
from uwoc_ros.graph.processes import (
    CONFIG_ERROR,
    RespawnPolicy,
    die_with_parent,
    exit_summary,
    first_error_line,
)
from uwoc_ros.params import MODES, check_params_file

#: The line a respawn adds to a node's log (what comes after belongs to the new process).
RESPAWN_MARK = '--- uwoc_graph:'


def node_command(node: str, ros_args: Sequence[str]) -> list[str]:
    """Command line of one node (run by this interpreter through
    :mod:`uwoc_ros.nodes.entry`, which handles signals from the process's first moment)."""
    return [sys.executable, '-m', 'uwoc_ros.nodes.entry', node, '--ros-args', *ros_args]


def loop_pinning(available: Iterable[int]) -> dict[str, str]:
    """CPU lists that keep the control loop (channel, estimator, controller: serial, one CPU
    is enough) on the last available CPU and the transmitter and recorder on the others, so
    the recorder's work on every message never delays the loop (``--pin-loop``).

    Raises
    ------
    ValueError
        With fewer than two CPUs.
    """
    cpus = sorted(set(available))
    if len(cpus) < 2:
        raise ValueError(f'--pin-loop needs at least 2 CPUs, this process may use {cpus}')
    loop, others = str(cpus[-1]), ','.join(str(c) for c in cpus[:-1])
    return {'channel': loop, 'estimator': loop, 'controller': loop, 'transmitter': others,
            'recorder': others}


@dataclass
class GraphResult:
    """Outcome of a graph run."""

    exit_codes: dict[str, int | None]
    stats: dict[str, dict[str, Any]]
    log_dir: Path
    bag_dir: Path | None
    wall_s: float
    killed: list[str] = field(default_factory=list)
    #: Exit codes of the earlier lives of each respawned node.
    respawns: dict[str, list[int]] = field(default_factory=dict)
    #: Nodes whose lifecycle transition failed, and why.
    lifecycle_errors: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Every node exited with 0."""
        return all(code == 0 for code in self.exit_codes.values())

    @property
    def complete(self) -> bool:
        """The channel ran its last step."""
        return bool(self.stats.get('channel', {}).get('done'))


class Graph:
    """A running graph (the processes of one pair).

    Every node runs in the process group of the first one (``kill -- -PGID`` stops the pair;
    a Ctrl-C on the terminal reaches this runner only) and gets SIGTERM if this runner dies,
    even by SIGKILL (:func:`~uwoc_ros.graph.processes.die_with_parent`). With ``lifecycle``
    the nodes start with ``autostart:=false`` and the runner configures all, then activates all
    (:class:`~uwoc_ros.graph.lifecycle.LifecycleDriver`), before this constructor returns.

    Parameters
    ----------
    namespace : str
        The pair's namespace, e.g. ``/pair1``.
    log_dir : path-like
        Where each node's output goes.
    params, mode, controller, bag_dir, extra
        See :func:`graph_ros_args`.
    env : mapping, optional
        Environment of the nodes (default: this process's).
    nodes : sequence of str
        The nodes to start (default: all five).
    per_node_args : mapping, optional
        Extra ``--ros-args`` per node.
    cpu_affinity : mapping, optional
        CPU list per node (``cpu_affinity`` parameter, e.g. :func:`loop_pinning`).
    respawn : mapping, optional
        :class:`~uwoc_ros.graph.processes.RespawnPolicy` per node (:meth:`supervise`).
    lifecycle : bool
        Drive configure → activate from here (else every node autostarts).
    lifecycle_timeout_s : float
        Wait at most this long for one node's lifecycle service or answer.
    stop_requested : callable, optional
        True when a stop was asked for (e.g. a signal to the runner): the lifecycle waits end.
    """

    def __init__(self, namespace: str = '/', log_dir: str | Path | None = None,
                 params: Sequence[str | Path] = (), mode: str | None = None,
                 controller: str | None = None, bag_dir: str | Path | None = None,
                 extra: Sequence[str] = (), env: Mapping[str, str] | None = None,
                 nodes: Sequence[str] = START_ORDER,
                 per_node_args: Mapping[str, Sequence[str]] | None = None,
                 cpu_affinity: Mapping[str, str] | None = None,
                 respawn: Mapping[str, RespawnPolicy] | None = None, lifecycle: bool = True,
                 lifecycle_timeout_s: float = 120.0,
                 stop_requested: Callable[[], bool] | None = None) -> None:
        self.namespace = namespace
        stamp = f'{datetime.now():%Y%m%d_%H%M%S}'
        home = Path(os.environ.get('ROS_HOME', Path.home() / '.ros'))
        label = namespace.strip('/').replace('/', '_') or 'root'
        self.log_dir = Path(log_dir) if log_dir else home / 'graph_logs' / f'{label}_{stamp}'
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.bag_dir = Path(bag_dir) if bag_dir else None
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.processes: dict[str, subprocess.Popen] = {}
        self.commands: dict[str, list[str]] = {}
        self.respawn = dict(respawn or {})
        self.respawns: dict[str, list[int]] = {}
        self.notes: dict[str, list[str]] = {}
        self.ended: set[str] = set()
        self.lifecycle_times: dict[str, dict[str, float]] = {}
        self.lifecycle_errors: dict[str, str] = {}
        self.lifecycle_timeout_s = lifecycle_timeout_s
        self.stopping = False
        self.stop_requested = stop_requested or (lambda: False)
        self.pgid: int | None = None
        self.driver = None
        self.started = time.monotonic()
        for node in nodes:
            args = graph_ros_args(node, namespace, params, mode, controller, bag_dir, extra)
            args += list((per_node_args or {}).get(node, ()))
            if (cpu_affinity or {}).get(node):
                args += ['-p', f'cpu_affinity:={cpu_affinity[node]}']
            if lifecycle:
                args += ['-p', 'autostart:=false']
            self.commands[node] = node_command(node, args)
            self._spawn(node)
        if lifecycle:
            from uwoc_ros.graph.lifecycle import LifecycleDriver

            try:
                self.driver = LifecycleDriver(self.env)
                self.bring_up(list(nodes))
            except BaseException:
                self.stop()
                raise

    def _spawn(self, node: str, mode: str = 'w') -> None:
        """Start ``node``'s process (its output to its log, appended for a respawn)."""
        log = open(self.log_dir / f'{node}.log', mode)  # noqa: SIM115 - closed by the child
        kwargs = dict(stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                      env=self.env, preexec_fn=die_with_parent(os.getpid()))
        try:
            process = subprocess.Popen(self.commands[node], process_group=self.pgid or 0,
                                       **kwargs)
        except (OSError, subprocess.SubprocessError):   # the group is gone: a new one
            process = subprocess.Popen(self.commands[node], process_group=0, **kwargs)
        log.close()
        self.processes[node] = process
        if self.pgid is None:
            self.pgid = process.pid

    def full_name(self, node: str) -> str:
        """The fully qualified name of ``node`` in this pair."""
        return f'{self.namespace.rstrip("/")}/{node}'

    def bring_up(self, nodes: Sequence[str]) -> bool:
        """Configure every node of ``nodes``, then (if all succeeded) activate every one; the
        times of both in :attr:`lifecycle_times`, failures in :attr:`lifecycle_errors`."""
        for transition, state in (('configure', 'inactive'), ('activate', 'active')):
            for node in nodes:
                process = self.processes[node]
                error = self.driver.change_state(
                    self.full_name(node), transition,
                    lambda p=process: (p.poll() is None and not self.stopping
                                       and not self.stop_requested()),
                    self.lifecycle_timeout_s)
                if error is None:
                    self.lifecycle_times.setdefault(node, {})[state] = time.monotonic()
                elif self.stopping or self.stop_requested():
                    self.lifecycle_errors[node] = f'{transition} interrupted by a stop'
                    return False
                else:
                    self.lifecycle_errors[node] = error
            if any(node in self.lifecycle_errors for node in nodes):
                return False
        return True

    def supervise(self) -> list[str]:
        """Respawn every node that died and whose :class:`RespawnPolicy` allows it (after its
        ``respawn_delay``; configured and activated again); return the nodes that ended for
        good since the last call (not the channel's exit 0 after its last step). A node
        with a configuration error (exit 2) is not respawned."""
        ended = []
        for node, process in list(self.processes.items()):
            code = process.poll()
            if code is None or node in self.ended or (node == 'channel' and code == 0):
                continue
            policy = self.respawn.get(node)
            lives = self.respawns.setdefault(node, [])
            if policy is not None and not self.stopping and not self.stop_requested():
                if code == CONFIG_ERROR:
                    self.notes.setdefault(node, []).append('configuration error: not respawned')
                elif policy.allows(len(lives)):
                    self._respawn(node, code, policy)
                    continue
                else:
                    self.notes.setdefault(node, []).append('no respawn left')
            self.ended.add(node)
            ended.append(node)
        return ended

    def _respawn(self, node: str, code: int, policy: RespawnPolicy) -> None:
        """Start ``node`` again after ``respawn_delay`` and drive it to active."""
        lives = self.respawns[node]
        lives.append(code)
        limit = ('no limit' if policy.respawn_max_retries < 0
                 else f'of {policy.respawn_max_retries}')
        time.sleep(policy.respawn_delay)
        with open(self.log_dir / f'{node}.log', 'a') as log:
            log.write(f'{RESPAWN_MARK} respawn {len(lives)} {limit} after exit {code} '
                      f'(graph runner) ---\n')
        print(f'{node}: exit {code}, respawn {len(lives)} {limit}', file=sys.stderr,
              flush=True)
        self._spawn(node, 'a')
        if self.driver is not None:
            self.bring_up([node])

    def poll(self) -> dict[str, int | None]:
        """Exit code per node (None while running)."""
        return {node: p.poll() for node, p in self.processes.items()}

    def wait_for(self, node: str, timeout: float) -> int | None:
        """Wait until ``node`` exits (or the timeout); return its exit code."""
        try:
            return self.processes[node].wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def send(self, node: str, signum: int = signal.SIGINT) -> None:
        """Send a signal to one node."""
        process = self.processes[node]
        if process.poll() is None:
            process.send_signal(signum)

    def stop(self, signum: int = signal.SIGTERM, timeout: float = 15.0) -> list[str]:
        """Stop every node in :data:`STOP_ORDER` (recorder last); SIGKILL what hangs.

        SIGTERM by default: a node stops cleanly on it from its first moment
        (:mod:`uwoc_ros.nodes.entry`), and dies silently before that. A node that takes what is
        still queued for it at a stop is given its :data:`DRAIN_S` more."""
        self.stopping = True
        killed = []
        order = [n for n in STOP_ORDER if n in self.processes]
        others, last = order[:-1], order[-1:]
        for group in (others, last):
            for node in group:
                self.send(node, signum)
            for node in group:
                if self.wait_for(node, timeout + DRAIN_S.get(node, 0.0)) is None:
                    self.processes[node].kill()
                    self.processes[node].wait()
                    killed.append(node)
        if self.driver is not None:
            self.driver.close()
            self.driver = None
        return killed

    def stats(self) -> dict[str, dict[str, Any]]:
        """The ``UWOC_STATS`` line of each node's log (its last life's)."""
        stats = {}
        for node in self.processes:
            path = self.log_dir / f'{node}.log'
            for line in path.read_text(errors='replace').splitlines():
                if line.startswith(STATS_PREFIX):
                    stats[node] = json.loads(line[len(STATS_PREFIX):])
        return stats

    def log(self, node: str) -> str:
        """A node's output so far (every life of it)."""
        return (self.log_dir / f'{node}.log').read_text(errors='replace')

    def reason(self, node: str) -> str | None:
        """Why ``node`` failed: the first error line of its last life's output, or its
        lifecycle error."""
        return first_error_line(self.last_life_log(node)) or self.lifecycle_errors.get(node)

    def last_life_log(self, node: str) -> str:
        """The output of ``node``'s current (last) process."""
        return self.log(node).rsplit(RESPAWN_MARK, 1)[-1]

    def result(self, killed: Sequence[str] = ()) -> GraphResult:
        """Exit codes, stats, paths."""
        stats = self.stats()
        bag = self.bag_dir
        if bag is None and 'recorder' in stats:
            bag = Path(stats['recorder'].get('bag_dir', '')) or None
        return GraphResult(self.poll(), stats, self.log_dir, bag,
                           time.monotonic() - self.started, list(killed),
                           {n: list(c) for n, c in self.respawns.items() if c},
                           dict(self.lifecycle_errors))

    def run_to_completion(self, timeout: float = 600.0) -> GraphResult:
        """Wait for the channel to exit (respawning what :meth:`supervise` allows), then stop
        the rest in order."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self.lifecycle_errors:
            if self.wait_for('channel', 0.2) == 0:
                break
            self.supervise()
            if 'channel' in self.ended:
                break
        killed = self.stop()
        return self.result(killed)


def run_graph(timeout: float = 600.0, **kwargs) -> GraphResult:
    """Start a graph (arguments of :class:`Graph`), wait for the run, stop it, return results."""
    graph = Graph(**kwargs)
    try:
        return graph.run_to_completion(timeout)
    finally:
        graph.stop()


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``uwoc_graph``."""
    parser = argparse.ArgumentParser(prog='uwoc_graph', description=__doc__.splitlines()[0])
    parser.add_argument('--ns', default='/', help='namespace of the pair, e.g. /pair1')
    parser.add_argument('--controller', choices=CONTROLLER_NAMES, help='initial controller')
    parser.add_argument('--params', action='append', default=[],
                        help='extra params file (after config/paper.yaml, config/graph.yaml)')
    parser.add_argument('--bag', help='bag directory (default $ROS_HOME/bags/<ns>_<date>)')
    parser.add_argument('--mode', choices=MODES)
    parser.add_argument('--log-dir', help='node logs (default $ROS_HOME/graph_logs/...)')
    parser.add_argument('--timeout', type=float, default=3600.0,
                        help='stop everything after this many seconds')
    parser.add_argument('--print-parameter-tables', action='store_true',
                        help='print the generated topic and parameter tables and exit')
    parser.add_argument('--update-docs', metavar='FILE',
                        help='rewrite the generated tables of FILE (docs/graph.md) and exit')
    parser.add_argument('--pin-loop', action='store_true',
                        help='channel, estimator and controller on the last CPU, transmitter '
                        'and recorder on the others (cpu_affinity parameters)')
    parser.add_argument('--respawn', action='append', default=[], metavar='NODE',
                        help='start NODE again when it dies (repeatable, or a comma list, or '
                        "all), configured and activated again, like launch's respawn")
    parser.add_argument('--respawn-delay', type=float, default=1.0, metavar='S',
                        help="seconds between a death and the respawn (launch's "
                        'respawn_delay; default 1)')
    parser.add_argument('--respawn-max-retries', type=int, default=3, metavar='N',
                        help='at most N respawns per node in a run (-1: no limit; default 3)')
    parser.add_argument('--single-process', action='store_true',
                        help='run the five nodes in this one process on one executor '
                        '(uwoc_ros.graph.container); output on stdout, --log-dir unused')
    return parser


def run_single_process(args: argparse.Namespace, extra: Sequence[str]) -> int:
    """``--single-process``: the same pair in this process (``uwoc_container``, issue 7)."""
    from uwoc_ros.graph.container import main as container_main

    argv = ['--ns', args.ns, '--timeout', str(args.timeout)]
    for flag, value in (('--controller', args.controller), ('--mode', args.mode)):
        argv += [flag, value] if value else []
    for path in args.params:
        argv += ['--params', path]
    bag = ['-p', f'bag_dir:={args.bag}'] if args.bag else []
    return container_main([*argv, '--', *bag, *extra])


def respawn_policies(args: argparse.Namespace) -> dict[str, RespawnPolicy]:
    """``--respawn NODE``... (``all``: every node) with ``--respawn-delay`` and
    ``--respawn-max-retries``.

    Raises
    ------
    ValueError
        For an unknown node or a bad delay or count.
    """
    names = [n for value in args.respawn for n in value.split(',') if n]
    if 'all' in names:
        names = list(START_ORDER)
    unknown = sorted(set(names) - set(START_ORDER))
    if unknown:
        raise ValueError(f'--respawn: unknown node {", ".join(unknown)} (one of '
                         f'{", ".join(START_ORDER)}, or all)')
    policy = RespawnPolicy(args.respawn_delay, args.respawn_max_retries)
    return dict.fromkeys(names, policy)


def report(graph: Graph, result: GraphResult, interrupted: int | None) -> int:
    """Print every node's end (with its reason) and the run's; the runner's exit code: 0 for
    a complete run with every node at exit 0, 128 + the signal for a run stopped by one, 1
    otherwise."""
    for node, code in result.exit_codes.items():
        lives = result.respawns.get(node, [])
        notes = ([f'respawned {len(lives)} time{"s" if len(lives) > 1 else ""}: '
                  + ', '.join(f'exit {c}' for c in lives)] if lives else [])
        notes += graph.notes.get(node, [])
        notes += ['did not stop: SIGKILLed by the runner'] if node in result.killed else []
        if node in result.lifecycle_errors and code in (0, None):
            line = first_error_line(graph.last_life_log(node))
            notes.append(f'lifecycle: {result.lifecycle_errors[node]}'
                         + (f': {line}' if line else ''))
        reason = graph.reason(node) if code != 0 else None
        print('  ' + exit_summary(node, code, notes, reason))
    channel = result.stats.get('channel', {})
    if channel.get('steps', -1) < 0:
        print(f'  steps: none of {channel.get("run_steps", "?")} (the run had not started)')
    elif channel:
        print(f'  steps: {channel.get("steps")} of {channel.get("run_steps")} in '
              f'{channel.get("run_wall_s", 0):.3f} s, deadline misses '
              f'{channel.get("deadline_misses")}, late commands {channel.get("late_commands")}')
    print(f'bag: {result.bag_dir}')
    if result.complete and result.ok and not result.killed:
        return 0
    if not result.complete:
        done = (f'{max(channel.get("steps", 0), 0)} of {channel.get("run_steps")} steps'
                if channel else 'the channel left no stats')
        cause = f' stopped by {signal.Signals(interrupted).name}' if interrupted else ' ended'
        print(f'graph {graph.namespace}: run{cause} before its last step ({done}); logs in '
              f'{graph.log_dir}', file=sys.stderr)
    return 128 + interrupted if interrupted and not result.complete else 1


def run_processes(args: argparse.Namespace, extra: Sequence[str],
                  pinning: Mapping[str, str] | None,
                  respawn: Mapping[str, RespawnPolicy]) -> int:
    """Start the pair as processes (configure, then activate all), wait for the channel (or a
    signal), respawn what may be, stop, report."""
    stop: dict[str, Any] = {'signum': None}

    def on_signal(signum, frame) -> None:  # noqa: ARG001
        stop['signum'] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    graph = Graph(namespace=args.ns, log_dir=args.log_dir, params=args.params, mode=args.mode,
                  controller=args.controller, bag_dir=args.bag, extra=extra,
                  cpu_affinity=pinning, respawn=respawn,
                  stop_requested=lambda: stop['signum'] is not None)
    print(f'graph {args.ns}: logs in {graph.log_dir} (process group {graph.pgid})', flush=True)
    deadline = time.monotonic() + args.timeout
    while stop['signum'] is None and time.monotonic() < deadline:
        if graph.lifecycle_errors:
            print(f'lifecycle start failed ({", ".join(graph.lifecycle_errors)}): stopping the '
                  'pair', file=sys.stderr)
            break
        if graph.wait_for('channel', 0.2) == 0:
            break
        ended = graph.supervise()
        if ended:
            print(f'{", ".join(ended)} ended early: stopping the pair', file=sys.stderr)
            break
    if time.monotonic() >= deadline:
        print(f'--timeout {args.timeout:g} s reached: stopping the pair', file=sys.stderr)
    killed = graph.stop()
    return report(graph, graph.result(killed), stop['signum'])


def main(argv: Sequence[str] | None = None) -> None:
    """CLI: run one pair's graph to completion and print where the bag and logs are (a
    Ctrl-C before the pair started: exit 130, no traceback)."""
    try:
        cli(argv)
    except KeyboardInterrupt:
        print('uwoc_graph: interrupted before the pair started', file=sys.stderr)
        raise SystemExit(128 + signal.SIGINT) from None


def cli(argv: Sequence[str] | None = None) -> None:
    """:func:`main` (which turns an early Ctrl-C into exit 130)."""
    argv, extra = split_extra_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from uwoc_ros.nodes.base import check_params_files, one_line

    if args.print_parameter_tables or args.update_docs:
        from uwoc_ros.graph.docs import generated_docs, update_docs

        if args.update_docs:
            print('updated' if update_docs(args.update_docs) else 'up to date')
        else:
            print(generated_docs(), end='')
        return
    try:
        if args.single_process and args.pin_loop:
            raise ValueError('--pin-loop pins separate processes; not with --single-process')
        for path in args.params:     # unknown keys stop the run before anything starts
            check_params_files(['--params-file', path])     # readable YAML: one line if not
            check_params_file(path)
        if args.bag and Path(args.bag).is_dir() and any(Path(args.bag).iterdir()):
            raise ValueError(f'--bag {args.bag} is not empty: a new run needs a new bag '
                             'directory (a recorder restarted within a run continues its bag)')
        pinning = loop_pinning(os.sched_getaffinity(0)) if args.pin_loop else None
        for node in START_ORDER:     # so do bad final values (files, then -p, in order)
            check_ros_args(node, args.ns, graph_ros_args(
                node, args.ns, args.params, args.mode, args.controller, args.bag, extra))
        respawn = respawn_policies(args)
        if respawn and args.single_process:
            raise ValueError('--respawn restarts node processes; not with --single-process')
    except ValueError as error:
        print(f'configuration error: {one_line(error)}', file=sys.stderr)
        raise SystemExit(2) from None
    if args.single_process:
        raise SystemExit(run_single_process(args, extra))
    raise SystemExit(run_processes(args, extra, pinning, respawn))


if __name__ == '__main__':
    main()
