"""Running graphs for the graph benchmark: pairs as processes or in one container, retried
after a discovery stall, with peak RSS and the channels' stats; the machine's figures.

Imported by ``bench_graph.py`` (run as a script from this folder, which is then on
``sys.path``). ROS_DOMAIN_IDs 91–101, discovery on localhost.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import itertools
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
import time
from typing import Any

from uwoc_ros.contract.topics import STATS_PREFIX
from uwoc_ros.graph.runner import Graph, loop_pinning

DOMAINS = itertools.cycle(range(91, 102))


def log(message: str) -> None:
    """Progress on stderr."""
    print(f'[bench_graph {time.strftime("%H:%M:%S")}] {message}', file=sys.stderr, flush=True)


def load_average() -> float:
    """1-minute load average."""
    return round(os.getloadavg()[0], 2)


def machine_info() -> dict[str, Any]:
    """nproc, CPU model, memory, Python and load average."""
    model = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    mem_kb = 0
    try:
        for line in Path('/proc/meminfo').read_text().splitlines():
            if line.startswith('MemTotal:'):
                mem_kb = int(line.split()[1])
    except OSError:
        pass
    return {'nproc': os.cpu_count(), 'cpu_model': model, 'mem_total_gib': round(mem_kb / 2**20,
                                                                                1),
            'python': platform.python_version(), 'kernel': platform.release(),
            'rmw': os.environ.get('RMW_IMPLEMENTATION', ''), 'load_average_start':
            [round(v, 2) for v in os.getloadavg()]}


def rss_kib(pid: int) -> int:
    """VmRSS of a process in KiB (0 when it is gone)."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


def graph_env(domain: int) -> dict[str, str]:
    """Environment of the nodes: private domain, localhost discovery, no set-up re-run."""
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                UWOC_SKIP_SETUP='1', PYTHONUNBUFFERED='1')


def wait_sampling(alive: Callable[[], bool], pids: Callable[[], list[int]], timeout: float,
                  period: float = 0.5, on_poll: Callable[[], None] | None = None) -> int:
    """Wait while ``alive()``; return the peak of the summed RSS (KiB) of ``pids()``."""
    peak = 0
    deadline = time.monotonic() + timeout
    while alive() and time.monotonic() < deadline:
        peak = max(peak, sum(rss_kib(pid) for pid in pids()))
        if on_poll is not None:
            on_poll()
        time.sleep(period)
    return peak


def set_fifo(pid: int, priority: int) -> int:
    """SCHED_FIFO ``priority`` for every thread of a process (needs root); threads set."""
    done = 0
    try:
        tids = [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    except OSError:
        return 0
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            done += 1
        except OSError:
            pass
    return done


def start_incomplete(log_text: str) -> bool:
    """The channel started after its start timeout without every match (a discovery stall)."""
    return 'starting after' in log_text


def processes_once(namespaces: Sequence[str], work: Path, mode: str, extra: Sequence[str],
                   controller: str | None, timeout: float, rt_priority: int,
                   pin_loop: bool = False) -> dict[str, Any]:
    """One run of pairs as separate processes (five per pair, :class:`Graph`), one domain;
    ``pin_loop``: :func:`~uwoc_ros.graph.runner.loop_pinning` (``uwoc_graph --pin-loop``)."""
    env = graph_env(next(DOMAINS))
    graphs: list[Graph] = []
    boosted: set[str] = set()

    def boost() -> None:
        for g in graphs:
            if g.namespace in boosted or 'graph ready' not in g.log('channel'):
                continue
            boosted.add(g.namespace)
            # the whole pair: a starved recorder would block the loop's reliable KEEP_ALL
            # publishers (back-pressure), so it gets the priority too
            for process in g.processes.values():
                set_fifo(process.pid, rt_priority)

    try:
        for ns in namespaces:
            graphs.append(Graph(namespace=ns, log_dir=work / ns.strip('/'),
                                bag_dir=work / ns.strip('/') / 'bag', mode=mode,
                                controller=controller, extra=extra, env=env,
                                cpu_affinity=loop_pinning(os.sched_getaffinity(0))
                                if pin_loop else None))
        peak = wait_sampling(
            lambda: any(g.poll()['channel'] is None for g in graphs),
            lambda: [p.pid for g in graphs for p in g.processes.values()], timeout,
            period=0.1 if rt_priority else 0.5, on_poll=boost if rt_priority else None)
    finally:
        for g in graphs:
            g.stop()
    return {'channels': [g.result().stats.get('channel', {}) for g in graphs],
            'controllers': [g.result().stats.get('controller', {}) for g in graphs],
            'peak_rss_kib': peak, 'processes': 5 * len(graphs),
            'start_stalls': sum(start_incomplete(g.log('channel')) for g in graphs)}


def container_once(namespaces: Sequence[str], work: Path, mode: str, extra: Sequence[str],
                   controller: str | None, timeout: float, rt_priority: int,
                   options: Sequence[str] = ()) -> dict[str, Any]:
    """One run of pairs in one process (``uwoc_container [options]``)."""
    env = graph_env(next(DOMAINS))
    command = [sys.executable, '-m', 'uwoc_ros.graph.container', '--mode', mode,
               '--bag-root', str(work / 'bags'), '--timeout', str(timeout), *options]
    for ns in namespaces:
        command += ['--ns', ns]
    if controller:
        command += ['--controller', controller]
    if rt_priority:
        command += ['--rt-priority', str(rt_priority)]
    command += ['--', *extra]
    work.mkdir(parents=True, exist_ok=True)
    out_path = work / 'container.log'
    with open(out_path, 'w') as out:
        process = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=env)
        try:
            peak = wait_sampling(lambda: process.poll() is None, lambda: [process.pid],
                                 timeout + 30)
        finally:
            if process.poll() is None:
                process.terminate()
            process.wait(timeout=30)
    text = out_path.read_text(errors='replace')
    stats = [json.loads(line[len(STATS_PREFIX):]) for line in text.splitlines()
             if line.startswith(STATS_PREFIX)]
    return {'channels': [s for s in stats if s.get('node', '').endswith('/channel')],
            'peak_rss_kib': peak, 'processes': 1, 'exit_code': process.returncode,
            'start_stalls': text.count('starting after')}


def with_retries(once: Callable[..., dict[str, Any]], namespaces: Sequence[str], work: Path,
                 mode: str, extra: Sequence[str], controller: str | None = None,
                 timeout: float = 300.0, rt_priority: int = 0,
                 retries: int = 1) -> dict[str, Any]:
    """``once(...)``, repeated on the next domain (up to ``retries`` times) when a channel
    started without every match (a DDS discovery stall: the start timeout passed)."""
    for attempt in range(retries + 1):
        out = once(namespaces, work / f'try{attempt}', mode, extra, controller, timeout,
                   rt_priority)
        out['attempts'] = attempt + 1
        if not out['start_stalls']:
            break
        log(f'  {out["start_stalls"]} channel(s) started without every match '
            '(discovery stall)' + ('; retrying' if attempt < retries else ''))
    return out


def run_processes(*args, **kwargs) -> dict[str, Any]:
    """Pairs as separate processes; channel stats, peak RSS (see :func:`with_retries`).
    ``rt_priority`` > 0: once a channel runs, SCHED_FIFO for every thread of its pair."""
    return with_retries(processes_once, *args, **kwargs)


def processes_pinned_once(*args) -> dict[str, Any]:
    """One run as separate processes with the loop pinned to one CPU."""
    return processes_once(*args, pin_loop=True)


def run_processes_pinned(*args, **kwargs) -> dict[str, Any]:
    """Pairs as separate processes, loop nodes on the last CPU, the others on the rest."""
    return with_retries(processes_pinned_once, *args, **kwargs)


def run_container(*args, **kwargs) -> dict[str, Any]:
    """Pairs in one process (``uwoc_container``, intra-process delivery); channel stats,
    peak RSS."""
    return with_retries(container_once, *args, **kwargs)


def container_dds_once(*args) -> dict[str, Any]:
    """One run in one process without intra-process delivery (every hop through DDS)."""
    return container_once(*args, options=('--no-intra-process',))


def run_container_dds(*args, **kwargs) -> dict[str, Any]:
    """Pairs in one process, DDS only (``uwoc_container --no-intra-process``)."""
    return with_retries(container_dds_once, *args, **kwargs)


#: How each kind of row runs its pairs.
RUNNERS = {'processes': run_processes, 'processes, loop pinned': run_processes_pinned,
           'single process': run_container, 'single process, DDS only': run_container_dds}
