"""The two-robot field graph with every node in its own process (``uwoc_field_graph
--processes``).

Each node is ``python -m uwoc_ros.nodes.field_entry NODE [NS] --ros-args -p ...`` with the
same parameters the one-process graph gives it, in one process group, with SIGTERM as its
parent-death signal (:func:`uwoc_ros.graph.processes.die_with_parent`), its output in
``<log_dir>/<label>.log``. Start order: recorder, per robot transmitter, controller,
estimator, then the world (which sends sample 0 once its outputs are matched, the robots'
chains listening). The run ends when the world exits after sample N (or any other node
exits before it: the run is incomplete); then each robot's
estimator, controller and transmitter are stopped in this order (each first takes what is
still on its way: the answers to the last sample), the recorder last.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from uwoc_ros.contract import field_topics as ft
from uwoc_ros.contract.topics import STATS_PREFIX
from uwoc_ros.graph.processes import die_with_parent, first_error_line

#: Longest wait for a stopped node to exit before it is SIGKILLed (s).
STOP_TIMEOUT_S = 30.0


def ros_arguments(params_files: Sequence[str], agent: str, steps: int | None, run_index: int,
                  mode: str, record: bool) -> list[str]:
    """The ``--ros-args`` every node gets (:mod:`uwoc_ros.nodes.field_common`'s parameters)."""
    return ['--ros-args', '-p', f'params_files:={json.dumps(list(params_files))}',
            '-p', f'agent:={json.dumps(agent)}',
            '-p', f'steps:={-1 if steps is None else int(steps)}',
            '-p', f'run_index:={int(run_index)}', '-p', f'mode:={mode}',
            '-p', f'record:={"true" if record else "false"}']


def node_commands(ros_args: list[str], bag_dir: Path | None) -> dict[str, list[str]]:
    """Label → command line of every node, in start order."""
    base = [sys.executable, '-m', 'uwoc_ros.nodes.field_entry']
    commands = {}
    if bag_dir is not None:
        commands['recorder'] = [*base, 'recorder', *ros_args, '-p',
                                f'bag_dir:={json.dumps(str(bag_dir))}']
    for ns in ft.ROBOT_NAMESPACES:
        for node in ('transmitter', 'controller', 'estimator'):
            commands[f'{ns.strip("/")}/{node}'] = [*base, node, ns, *ros_args]
    commands['world'] = [*base, 'world', *ros_args]
    return commands


def _stats(log: str) -> dict:
    stats = {}
    for line in log.splitlines():
        if line.startswith(STATS_PREFIX):
            stats = json.loads(line[len(STATS_PREFIX):])
    return stats


def run_processes(ros_args: list[str], bag_dir: Path | None, timeout_s: float,
                  log_dir: Path | None = None, stop=lambda: False):
    """Start every node, wait for the world (or the timeout, or ``stop()``), stop the rest in
    order; (exit codes, stats per label, log directory, failure lines)."""
    home = Path(os.environ.get('ROS_HOME', Path.home() / '.ros'))
    log_dir = Path(log_dir) if log_dir else (
        home / 'graph_logs' / f'field_{datetime.now():%Y%m%d_%H%M%S}')
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    processes: dict[str, subprocess.Popen] = {}
    group = 0
    for label, command in node_commands(ros_args, bag_dir).items():
        with open(log_dir / f'{label.replace("/", "_")}.log', 'w') as log:
            processes[label] = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                env=env, process_group=group, preexec_fn=die_with_parent(os.getpid()))
        group = group or processes[label].pid
    deadline = time.monotonic() + timeout_s
    world = processes['world']
    while world.poll() is None and time.monotonic() < deadline and not stop():
        if any(p.poll() is not None for p in processes.values()):
            break       # a robot node or the recorder ended before the world: the run cannot go on
        time.sleep(0.1)
    order = [label for label in processes if label not in ('world', 'recorder')]
    order = sorted(order, key=lambda label: ('estimator', 'controller', 'transmitter').index(
        label.split('/')[1]))
    for label in ['world', *order, 'recorder']:
        process = processes.get(label)
        if process is None or process.poll() is not None:
            continue
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    codes, stats, failures = {}, {}, {}
    for label, process in processes.items():
        log = (log_dir / f'{label.replace("/", "_")}.log').read_text(errors='replace')
        codes[label] = process.returncode
        stats[label] = _stats(log)
        if process.returncode != 0:
            failures[label] = first_error_line(log) or f'exit {process.returncode}'
    return codes, stats, log_dir, failures
