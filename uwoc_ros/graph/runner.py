"""Run a pair's whole graph as processes: start, wait for the channel, stop in order, collect.

``uwoc_graph [--ns /pair1] [--controller NAME] [--params FILE]... [--bag DIR]
[--mode lockstep|realtime] [--log-dir DIR] [--timeout S] [-- extra ros args]``

Every node is started as ``python -m uwoc_ros.nodes.<node> --ros-args -r __ns:=NS
-r /clock:=NS/clock --params-file config/paper.yaml --params-file config/graph.yaml
[--params-file FILE]... -p mode:=... [extra ros args]`` in its own session (so a Ctrl-C on the
terminal reaches this runner only, and the runner stops the nodes in order). The channel exits
when the run is complete (``exit_when_done``); the runner then SIGINTs transmitter, estimator
and controller, waits, and SIGINTs the recorder last so it has everything. Each node's output
goes to ``<log_dir>/<node>.log``; its final ``UWOC_STATS`` line is parsed into the result.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping, Sequence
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

from uwoc_ros.contract.topics import STATS_PREFIX
from uwoc_ros.core.schema import CONTROLLER_NAMES
from uwoc_ros.graph.args import (
    START_ORDER,
    STOP_ORDER,
    check_ros_args,
    graph_ros_args,
    split_extra_ros_args,
)
from uwoc_ros.params import MODES, check_params_file


def node_command(node: str, ros_args: Sequence[str]) -> list[str]:
    """Command line of one node (module run by this interpreter)."""
    return [sys.executable, '-m', f'uwoc_ros.nodes.{node}', '--ros-args', *ros_args]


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

    @property
    def ok(self) -> bool:
        """Every node exited with 0."""
        return all(code == 0 for code in self.exit_codes.values())


class Graph:
    """A running graph (the processes of one pair).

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
    """

    def __init__(self, namespace: str = '/', log_dir: str | Path | None = None,
                 params: Sequence[str | Path] = (), mode: str | None = None,
                 controller: str | None = None, bag_dir: str | Path | None = None,
                 extra: Sequence[str] = (), env: Mapping[str, str] | None = None,
                 nodes: Sequence[str] = START_ORDER,
                 per_node_args: Mapping[str, Sequence[str]] | None = None,
                 cpu_affinity: Mapping[str, str] | None = None) -> None:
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
        self.started = time.monotonic()
        for node in nodes:
            args = graph_ros_args(node, namespace, params, mode, controller, bag_dir, extra)
            args += list((per_node_args or {}).get(node, ()))
            if (cpu_affinity or {}).get(node):
                args += ['-p', f'cpu_affinity:={cpu_affinity[node]}']
            log = open(self.log_dir / f'{node}.log', 'w')  # noqa: SIM115 - closed by the child
            self.processes[node] = subprocess.Popen(
                node_command(node, args), stdout=log, stderr=subprocess.STDOUT, env=self.env,
                start_new_session=True)
            log.close()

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

    def stop(self, signum: int = signal.SIGINT, timeout: float = 15.0) -> list[str]:
        """Stop every node in :data:`STOP_ORDER` (recorder last); SIGKILL what hangs."""
        killed = []
        order = [n for n in STOP_ORDER if n in self.processes]
        others, last = order[:-1], order[-1:]
        for group in (others, last):
            for node in group:
                self.send(node, signum)
            for node in group:
                if self.wait_for(node, timeout) is None:
                    self.processes[node].kill()
                    self.processes[node].wait()
                    killed.append(node)
        return killed

    def stats(self) -> dict[str, dict[str, Any]]:
        """The ``UWOC_STATS`` line of each node's log."""
        stats = {}
        for node in self.processes:
            path = self.log_dir / f'{node}.log'
            for line in path.read_text(errors='replace').splitlines():
                if line.startswith(STATS_PREFIX):
                    stats[node] = json.loads(line[len(STATS_PREFIX):])
        return stats

    def log(self, node: str) -> str:
        """A node's output so far."""
        return (self.log_dir / f'{node}.log').read_text(errors='replace')

    def result(self, killed: Sequence[str] = ()) -> GraphResult:
        """Exit codes, stats, paths."""
        stats = self.stats()
        bag = self.bag_dir
        if bag is None and 'recorder' in stats:
            bag = Path(stats['recorder'].get('bag_dir', '')) or None
        return GraphResult(self.poll(), stats, self.log_dir, bag,
                           time.monotonic() - self.started, list(killed))

    def run_to_completion(self, timeout: float = 600.0) -> GraphResult:
        """Wait for the channel to exit, then stop the rest in order."""
        self.wait_for('channel', timeout)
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


def run_processes(args: argparse.Namespace, extra: Sequence[str],
                  pinning: Mapping[str, str] | None) -> int:
    """Start the pair as processes, wait for the channel (or a signal), stop, report."""
    stop = {'requested': False}

    def on_signal(signum, frame) -> None:  # noqa: ARG001
        stop['requested'] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    graph = Graph(namespace=args.ns, log_dir=args.log_dir, params=args.params, mode=args.mode,
                  controller=args.controller, bag_dir=args.bag, extra=extra,
                  cpu_affinity=pinning)
    print(f'graph {args.ns}: logs in {graph.log_dir}', flush=True)
    deadline = time.monotonic() + args.timeout
    while not stop['requested'] and time.monotonic() < deadline:
        if graph.wait_for('channel', 0.2) is not None:
            break
        if any(code is not None for code in graph.poll().values()):
            print(f'a node exited early: {graph.poll()}', file=sys.stderr)
            break
    killed = graph.stop()
    result = graph.result(killed)
    for node, code in result.exit_codes.items():
        print(f'  {node}: exit {code}')
    channel = result.stats.get('channel', {})
    if channel:
        print(f'  steps: {channel.get("steps")} in {channel.get("run_wall_s", 0):.3f} s, '
              f'deadline misses {channel.get("deadline_misses")}, late commands '
              f'{channel.get("late_commands")}')
    print(f'bag: {result.bag_dir}')
    return 0 if result.ok and not killed else 1


def main(argv: Sequence[str] | None = None) -> None:
    """CLI: run one pair's graph to completion and print where the bag and logs are."""
    argv, extra = split_extra_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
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
            check_params_file(path)
        if args.bag and Path(args.bag).is_dir() and any(Path(args.bag).iterdir()):
            raise ValueError(f'--bag {args.bag} is not empty: a new run needs a new bag '
                             'directory (a recorder restarted within a run continues its bag)')
        pinning = loop_pinning(os.sched_getaffinity(0)) if args.pin_loop else None
        for node in START_ORDER:     # so do bad final values (files, then -p, in order)
            check_ros_args(node, args.ns, graph_ros_args(
                node, args.ns, args.params, args.mode, args.controller, args.bag, extra))
    except ValueError as error:
        print(f'configuration error: {error}', file=sys.stderr)
        raise SystemExit(2) from None
    if args.single_process:
        raise SystemExit(run_single_process(args, extra))
    raise SystemExit(run_processes(args, extra, pinning))


if __name__ == '__main__':
    main()
