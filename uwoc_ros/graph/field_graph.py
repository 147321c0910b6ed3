"""The two-robot field graph in one process (issue 14 item 8): ``uwoc_field_graph``.

``uwoc_field_graph [--params config/field.yaml]... [--agent oracle] [--steps N]
[--run-index R] [--mode lockstep|realtime] [--bag DIR] [--timeout S] [--no-score]``
(``scripts/graph.sh --world field ...``).

One world node (``/world/world``: :mod:`uwoc_ros.nodes.world`), per robot under ``/robot_a``
and ``/robot_b`` its estimator, controller and transmitter (:mod:`uwoc_ros.nodes.field_robot`)
and the recorder of all three namespaces (:mod:`uwoc_ros.nodes.field_recorder`), all in this
process on one executor, like a component container (``--processes``: each node in its own
process, :mod:`uwoc_ros.graph.field_processes`). Sample 0 goes out once the world's
outputs are matched (each robot node listens only once its own outputs are heard); the run
ends after sample N (lockstep: as fast as the nodes answer; realtime: one sample per Δ of the
wall clock), the recorder then takes what is still on its way and closes the bag, and the
field table of the bag is printed (:mod:`uwoc_ros.analysis.field_bag`). Exit code 0 for a
complete run, 2 for a configuration error (one line), 1 otherwise. Honours ROS_DOMAIN_ID
(discovery: the environment's range).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import sys
import time
from typing import Any

from uwoc_ros.contract import field_topics as ft
from uwoc_ros.params import MODES, config_dir

#: The environment variable of ROS 2's discovery range (LOCALHOST, SUBNET, OFF, SYSTEM_DEFAULT).
DISCOVERY_RANGE_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'

@dataclass
class FieldGraphResult:
    """Outcome of a field graph run."""

    complete: bool
    stats: dict[str, dict[str, Any]]
    bag_dir: Path | None
    wall_s: float
    recorded: int = 0
    interrupted: bool = False
    missing: list[str] = field(default_factory=list)


def node_parameters(params_files: Sequence[str], agent: str, steps: int | None,
                    run_index: int, mode: str, record: bool) -> list:
    """The rclpy parameter overrides every node of the graph gets."""
    from rclpy.parameter import Parameter

    return [Parameter('params_files', Parameter.Type.STRING_ARRAY, list(params_files)),
            Parameter('agent', Parameter.Type.STRING, agent),
            Parameter('steps', Parameter.Type.INTEGER, -1 if steps is None else int(steps)),
            Parameter('run_index', Parameter.Type.INTEGER, int(run_index)),
            Parameter('mode', Parameter.Type.STRING, mode),
            Parameter('record', Parameter.Type.BOOL, record)]


def build_nodes(context, overrides: list, bag_dir: Path | None) -> dict[str, Any]:
    """Every node of the graph (``world``, ``robot_a/estimator``, …, ``recorder``)."""
    from rclpy.parameter import Parameter

    from uwoc_ros.nodes.field_recorder import FieldRecorder
    from uwoc_ros.nodes.field_robot import FieldController, FieldEstimator, FieldTransmitter
    from uwoc_ros.nodes.world import WorldNode

    kwargs = {'context': context, 'parameter_overrides': overrides}
    nodes: dict[str, Any] = {}
    if bag_dir is not None:
        nodes['recorder'] = FieldRecorder(context=context, parameter_overrides=[
            *overrides, Parameter('bag_dir', Parameter.Type.STRING, str(bag_dir))])
    for ns in ft.ROBOT_NAMESPACES:
        label = ns.strip('/')
        nodes[f'{label}/transmitter'] = FieldTransmitter(ns, **kwargs)
        nodes[f'{label}/controller'] = FieldController(ns, **kwargs)
        nodes[f'{label}/estimator'] = FieldEstimator(ns, **kwargs)
    nodes['world'] = WorldNode(**kwargs)
    return nodes


def _settle(executor, nodes: dict[str, Any], quiet_s: float = 0.5,
            timeout_s: float = 20.0) -> None:
    """Spin until the recorder got nothing new for ``quiet_s`` (at most ``timeout_s``)."""
    recorder = nodes.get('recorder')
    if recorder is None:
        return
    deadline = time.monotonic() + timeout_s
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        total = recorder.total()
        if total != last:
            last, since = total, time.monotonic()
        elif time.monotonic() - since > quiet_s:
            break


def run_field_graph(params_files: Sequence[str] = (), agent: str = 'oracle',
                    steps: int | None = None, run_index: int = 0, mode: str = 'lockstep',
                    bag_dir: str | Path | None = None, timeout_s: float = 600.0,
                    domain_id: int | None = None, processes: bool = False,
                    log_dir: str | Path | None = None, private: bool = False
                    ) -> FieldGraphResult:
    """Run the field graph in this process on its own rclpy context (``processes``: every
    node in its own process, :mod:`uwoc_ros.graph.field_processes`, on the environment's
    ROS_DOMAIN_ID); its result. ``private`` (one process only): discovery off
    (:func:`private_discovery`), so no other process on the host and domain can join the graph
    (its namespaces are fixed: two field graphs on one domain would exchange messages).

    Raises
    ------
    ValueError
        For a bad scenario, agent or mode (before anything runs).
    """
    from uwoc_ros.core.control.agent_pairs import make_agent_pair
    from uwoc_ros.nodes.field_common import load_field_scenario

    if mode not in MODES:
        raise ValueError(f'--mode must be one of {", ".join(MODES)}, got {mode!r}')
    bag = Path(bag_dir) if bag_dir else None
    if bag is not None and bag.is_dir() and any(bag.iterdir()):
        raise ValueError(f'--bag {bag} is not empty: a new run needs a new bag directory')
    files = list(params_files) or [str(config_dir() / 'field.yaml')]
    make_agent_pair(agent, load_field_scenario(files))     # a bad input stops here
    if processes:
        if private:
            raise ValueError('a private field graph runs in one process, not --processes')
        return _run_processes(files, agent, steps, run_index, mode, bag, timeout_s, log_dir)
    return _run_in_process(files, agent, steps, run_index, mode, bag, timeout_s, domain_id,
                           private)


@contextmanager
def private_discovery(private: bool = True):
    """While inside (``private``): ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``, read when a context
    is initialised and its nodes are created: the context's nodes then match only each
    other (one process, one participant), never another process on the host."""
    if not private:
        yield
        return
    before = os.environ.get(DISCOVERY_RANGE_ENV)
    os.environ[DISCOVERY_RANGE_ENV] = 'OFF'
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(DISCOVERY_RANGE_ENV, None)
        else:
            os.environ[DISCOVERY_RANGE_ENV] = before


def _run_processes(files, agent, steps, run_index, mode, bag, timeout_s, log_dir
                   ) -> FieldGraphResult:
    from uwoc_ros.graph.field_processes import ros_arguments, run_processes

    stop = {'signal': False}
    previous = {sig: signal.signal(sig, lambda *_: stop.update(signal=True))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    started = time.monotonic()
    try:
        codes, stats, logs, failures = run_processes(
            ros_arguments(files, agent, steps, run_index, mode, bag is not None), bag,
            timeout_s, log_dir, lambda: stop['signal'])
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    recorded = sum(stats.get('recorder', {}).get('received', {}).values())
    complete = bool(stats.get('world', {}).get('done')) and not failures
    return FieldGraphResult(complete, stats, bag, time.monotonic() - started, recorded,
                            stop['signal'], [f'{label}: {line}' for label, line in
                                             failures.items()] + [f'logs in {logs}'])


def _run_in_process(files, agent, steps, run_index, mode, bag, timeout_s, domain_id,
                    private=False) -> FieldGraphResult:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    init = {} if domain_id is None else {'domain_id': int(domain_id)}
    with private_discovery(private):
        rclpy.init(context=context, **init)
    stop = {'signal': False}
    previous = {sig: signal.signal(sig, lambda *_: stop.update(signal=True))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    nodes: dict[str, Any] = {}
    started = time.monotonic()
    try:
        with private_discovery(private):
            nodes = build_nodes(context, node_parameters(files, agent, steps, run_index, mode,
                                                         bag is not None), bag)
        executor = SingleThreadedExecutor(context=context)
        for node in nodes.values():
            executor.add_node(node)
        world = nodes['world']
        deadline = time.monotonic() + timeout_s
        while not world.finished and not stop['signal'] and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        _settle(executor, nodes)
        missing = world.missing()
        stats = {name: node.stats() for name, node in nodes.items()}
        recorded = nodes['recorder'].total() if 'recorder' in nodes else 0
        return FieldGraphResult(bool(stats['world']['done']), stats, bag,
                                time.monotonic() - started,
                                recorded, stop['signal'], missing)
    finally:
        for node in nodes.values():
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``uwoc_field_graph``."""
    parser = argparse.ArgumentParser(prog='uwoc_field_graph',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--params', action='append', default=[],
                        help='scenario params file (default config/field.yaml)')
    parser.add_argument('--agent', default='oracle', help='agent pair (uwoc_sim --agent)')
    parser.add_argument('--steps', type=int, help='samples N (default the scenario steps)')
    parser.add_argument('--run-index', type=int, default=0, help="the run's random streams")
    parser.add_argument('--mode', choices=MODES, default='lockstep')
    parser.add_argument('--bag', help='bag directory (default $ROS_HOME/bags/field_<date>)')
    parser.add_argument('--timeout', type=float, default=3600.0)
    parser.add_argument('--no-score', action='store_true', help='do not print the field table')
    parser.add_argument('--processes', action='store_true',
                        help='every node in its own process (default: one process)')
    parser.add_argument('--log-dir', help='--processes: node logs (default '
                        '$ROS_HOME/graph_logs/field_<date>)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """CLI (module docstring)."""
    args = build_parser().parse_args(argv)
    from uwoc_ros.nodes.recorder import default_bag_dir

    bag = Path(args.bag) if args.bag else default_bag_dir('field')
    files = args.params or [str(config_dir() / 'field.yaml')]
    try:
        result = run_field_graph(files, args.agent, args.steps, args.run_index, args.mode,
                                 bag, args.timeout, processes=args.processes,
                                 log_dir=args.log_dir)
    except ValueError as error:
        print(f'configuration error: {error}', file=sys.stderr)
        return 2
    world = result.stats.get('world', {})
    where = 'processes' if args.processes else 'one process'
    wall = world.get('run_wall_s') if world.get('done') else result.wall_s
    print(f'field graph ({args.mode}, {where}, agent {args.agent}): {world.get("steps")} of '
          f'{world.get("run_steps")} samples in {wall or 0.0:.2f} s; late '
          f'samples {world.get("late_samples")}; {result.recorded} messages recorded')
    print(f'bag: {result.bag_dir}')
    if not result.complete:
        print('field graph: the run ended before its last sample'
              + (f' (missing {", ".join(result.missing)})' if result.missing else ''),
              file=sys.stderr)
        return 130 if result.interrupted else 1
    if not args.no_score:
        from uwoc_ros.analysis.field_bag import main as score_main

        score_args = [str(result.bag_dir), '--agent', args.agent]
        for path in files:
            score_args += ['--params', path]
        return score_main(score_args)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
