"""Scale and speed of the ROS graph (issue 7): latency, lockstep throughput, pairs, Monte Carlo.

Sections (``--sections``, default all):

* ``latency``: loop latency (the channel's steady-clock time from publishing photodiode k to
  the arrival of command k, reported in its stats) median and p99 with deadline misses, per
  controller (p, pid, lqr, mpc), five nodes as processes, real time at Δ = 0.1 s and 0.01 s;
* ``lockstep``: steps per second of a whole pair in lockstep (processes, and the single-process
  container), against the in-process simulator ``simulate`` in the same run (ratio);
* ``pairs``: how many pairs (each a full graph under /pairN, recorder included) run at 10 Hz
  real time with zero deadline misses, as separate processes and in one process
  (``uwoc_container``); RSS per pair (peak sum of the processes' VmRSS / pairs, /proc);
* ``montecarlo``: closed-loop steps per second of the vectorised simulator over S = 1000 seeds,
  per controller, against one seed (ratio).

Progress goes to stderr; one table to stdout (target, measured, pass/fail, with ``nproc``, the
CPU model and the load average per row); JSON and a PNG plot to ``benchmarks/results/``.
No timed assertions anywhere: this script only measures.
Beside it: ``graph_runs.py`` runs the graphs, ``bench_graph_report.py`` holds the targets,
the table and the plot.

Usage: ``python benchmarks/bench_graph.py [--quick] [--sections lockstep,pairs]`` (after
``source scripts/env.sh``), or ``bash benchmarks/run.sh``. ROS_DOMAIN_IDs 91–101, discovery on
localhost.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import os
from pathlib import Path
import shutil
import tempfile
import time
from typing import Any

from bench_graph_report import EXPLICIT, format_table, plot
from graph_runs import RUNNERS, load_average, log, machine_info, run_container, run_processes

from uwoc_ros.core.sim import simulate
from uwoc_ros.params import load_scenario

RESULTS_DIR = Path(__file__).resolve().parent / 'results'
SECTIONS = ('latency', 'lockstep', 'pairs', 'montecarlo')
CONTROLLERS = ('p', 'pid', 'lqr', 'mpc')
PAIRS_PERIOD_S = 0.1               # the pairs rows run at 10 Hz


# ---- sections --------------------------------------------------------------------------------

def bench_latency(work: Path, quick: bool, rt_priority: int) -> list[dict[str, Any]]:
    """Loop latency per controller at Δ = 0.1 s and 0.01 s (real time, processes); then the
    target cases in one process (``uwoc_container``, with and without intra-process delivery)
    and, with SCHED_FIFO on the pair's nodes (``rt_priority``, 0: skipped), in processes and
    one process. The target row (mpc, 10 Hz) runs 30 s (300 samples: its p99 is not the
    maximum of 100), the others 10 s."""
    cases = [(dt, name, 0, 'processes') for dt in (0.1, 0.01) for name in CONTROLLERS]
    targets = [(0.1, 'mpc'), (0.01, 'lqr'), (0.01, 'mpc')]
    cases += [(dt, name, 0, kind) for kind in ('processes, loop pinned', 'single process',
                                               'single process, DDS only')
              for dt, name in targets]
    if rt_priority:
        cases += [(dt, name, rt_priority, kind) for kind in ('processes', 'single process')
                  for dt, name in targets]
    rows = []
    for dt, name, priority, kind in cases:
        seconds = 3.0 if quick else (30.0 if (dt, name) == (0.1, 'mpc') else 10.0)
        steps = int(round(seconds / dt))
        label = f', SCHED_FIFO {priority}' if priority else ''
        log(f'latency: {name} at Δ = {dt} s, {steps} steps (real time, {kind}{label})')
        load = load_average()
        runner = RUNNERS[kind]
        out = runner(['/lat'], work / f'lat_{name}_{dt}_{priority}_{kind.replace(" ", "_")}',
                     'realtime',
                     ['-p', f'steps:={steps}', '-p', f'sample_period_s:={dt}'],
                     controller=name, rt_priority=priority)
        ch = out['channels'][0] if out['channels'] else {}
        rows.append({'controller': name, 'dt_s': dt, 'rt_priority': priority, 'kind': kind,
                     'steps': ch.get('steps'),
                     'p50_s': ch.get('latency_p50_s', float('nan')),
                     'p99_s': ch.get('latency_p99_s', float('nan')),
                     'max_s': ch.get('latency_max_s', float('nan')),
                     'deadline_misses': ch.get('deadline_misses'),
                     'late_commands': ch.get('late_commands'),
                     'done': ch.get('done', False), 'start_stalls': out['start_stalls'],
                     'load': load, 'load_after': load_average()})
        log(f'  p50 {rows[-1]["p50_s"] * 1e3:.2f} ms, p99 {rows[-1]["p99_s"] * 1e3:.2f} ms,'
            f' misses {rows[-1]["deadline_misses"]}')
    return rows


def time_simulate(steps: int, controller: str, repeats: int) -> float:
    """Best steps/s of ``simulate`` (one seed) over ``repeats`` runs."""
    scenario = load_scenario()
    best = 0.0
    for _ in range(repeats):
        started = time.perf_counter()
        simulate(scenario, controller, steps=steps)
        best = max(best, steps / (time.perf_counter() - started))
    return best


def bench_lockstep(work: Path, quick: bool) -> list[dict[str, Any]]:
    """Lockstep steps/s of a pair (processes, one process) against ``simulate``."""
    steps = 300 if quick else 1200
    rows = []
    for name in ('lqr', 'mpc'):
        log(f'lockstep: simulate() {name}, {steps} steps')
        load = load_average()
        sim = time_simulate(steps, name, 2 if quick else 3)
        for kind, runner in RUNNERS.items():
            log(f'lockstep: graph ({kind}) {name}, {steps} steps')
            load = load_average()
            out = runner(['/lock'], work / f'lock_{name}_{kind.replace(" ", "_")}', 'lockstep',
                         ['-p', f'steps:={steps}'], controller=name)
            ch = out['channels'][0] if out['channels'] else {}
            rate = ch.get('steps', 0) / max(ch.get('run_wall_s', 0.0), 1e-9) if ch else 0.0
            rows.append({'controller': name, 'kind': kind, 'steps': ch.get('steps'),
                         'steps_per_s': rate, 'simulate_steps_per_s': sim,
                         'ratio_to_simulate': rate / sim if sim else float('nan'),
                         'deadline_misses': ch.get('deadline_misses'),
                         'done': ch.get('done', False), 'load': load,
                         'load_after': load_average()})
            log(f'  {rate:.0f} steps/s (simulate {sim:.0f} steps/s)')
    return rows


def bench_pairs(work: Path, quick: bool, max_pairs: int) -> list[dict[str, Any]]:
    """Pairs at 10 Hz real time with zero deadline misses and every pair's p99 loop latency
    below Δ (a saturated executor ticks late, so "no miss" alone does not mean 10 Hz):
    processes and one process.

    As processes, every pair's channel starts step 0 at one wall-clock time
    (``start_not_before_unix_s``) once all processes run, as the container's pairs start
    together. Counts go up until a count fails twice in a row (a failure is repeated once:
    other jobs on the machine cause occasional misses); the largest count that passed is the
    result.
    """
    steps = 30 if quick else 60
    extra = ['-p', f'steps:={steps}', '-p', f'sample_period_s:={PAIRS_PERIOD_S}',
             '-p', 'start_timeout_s:=180.0']
    counts = {'processes': [1, 2, 4, 8], 'single process': [1, 2, 4, 8, 12, 16, 24]}
    if quick:
        counts = {'processes': [1, 2, 4], 'single process': [1, 4, 8]}
    rows = []
    for kind, runner in (('processes', run_processes), ('single process', run_container)):
        for n in [c for c in counts[kind] if c <= max_pairs]:
            namespaces = [f'/pair{i}' for i in range(1, n + 1)]
            for attempt in range(2):
                log(f'pairs: {n} pair(s) as {kind}, 10 Hz, {steps} steps (try {attempt + 1})')
                load = load_average()
                started = time.monotonic()
                # processes: every pair's step 0 at one wall-clock time, after all 5N
                # processes have started (a pair that runs while the others still import
                # numpy and rclpy misses its first ticks); the container has its StartBarrier
                start = ['-p', f'start_not_before_unix_s:={time.time() + 10.0 + 3.0 * n:.3f}'] \
                    if kind == 'processes' else []
                out = runner(namespaces, work / f'pairs_{kind[0]}_{n}_{attempt}', 'realtime',
                             [*extra, *start], timeout=steps * 0.1 + 240)
                chans = out['channels']
                misses = [c.get('deadline_misses') for c in chans]
                complete = len(chans) == n and all(c.get('done') for c in chans)
                total = sum(m or 0 for m in misses) if complete else None
                p99 = max((c.get('latency_p99_s', float('nan')) for c in chans),
                          default=float('nan'))
                rows.append({'kind': kind, 'pairs': n, 'try': attempt + 1,
                             'complete': complete, 'deadline_misses': total,
                             'misses_per_pair': misses, 'worst_p99_latency_s': p99,
                             'rss_mib_per_pair': out['peak_rss_kib'] / 1024 / n,
                             'peak_rss_mib': out['peak_rss_kib'] / 1024,
                             'processes': out['processes'], 'start_stalls': out['start_stalls'],
                             'wall_s': time.monotonic() - started, 'load': load,
                             'load_after': load_average()})
                log(f'  complete {complete}, misses {total}, worst p99 {p99 * 1e3:.1f} ms, '
                    f'RSS/pair {rows[-1]["rss_mib_per_pair"]:.0f} MiB')
                rows[-1]['passed'] = passed = complete and total == 0 and p99 < PAIRS_PERIOD_S
                if passed:
                    break
            if not passed:
                break                      # failed twice: larger counts fail as well
    return rows


def bench_montecarlo(quick: bool) -> list[dict[str, Any]]:
    """Closed-loop steps/s of simulate() over S = 1000 seeds against one seed."""
    scenario = load_scenario()
    seeds = range(1000)
    rows = []
    for name in CONTROLLERS:
        steps = (50 if quick else 300) if name in EXPLICIT else (3 if quick else 10)
        log(f'montecarlo: {name}, S = {len(seeds)}, {steps} steps')
        load = load_average()
        one = time_simulate(steps * 10 if name in EXPLICIT else steps * 20, name, 2)
        started = time.perf_counter()
        simulate(scenario, name, seeds=seeds, steps=steps)
        wall = time.perf_counter() - started
        rate = len(seeds) * steps / wall
        rows.append({'controller': name, 'seeds': len(seeds), 'steps': steps,
                     'steps_per_s': rate, 'one_seed_steps_per_s': one,
                     'ratio_to_one_seed': rate / one, 'wall_s': wall, 'load': load,
                     'load_after': load_average()})
        log(f'  {rate:.0f} steps/s ({rate / one:.0f}× one seed)')
    return rows



def main(argv: Sequence[str] | None = None) -> None:
    """Run the selected sections, print the table, write JSON and PNG."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='short runs (about 3 minutes)')
    parser.add_argument('--sections', default=','.join(SECTIONS),
                        help=f'comma-separated subset of {",".join(SECTIONS)}')
    parser.add_argument('--max-pairs', type=int, default=24, help='largest pair count tried')
    parser.add_argument('--out', default=str(RESULTS_DIR / 'bench_graph'),
                        help='output path without extension (.json, .png, .md)')
    parser.add_argument('--keep', action='store_true', help='keep the logs and bags')
    parser.add_argument('--rt-priority', type=int, default=10 if os.geteuid() == 0 else 0,
                        help="SCHED_FIFO priority of the pair's nodes in the extra latency rows "
                        '(default 10 as root; 0: skip them)')
    args = parser.parse_args(argv)
    sections = [s.strip() for s in args.sections.split(',') if s.strip()]
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        parser.error(f'unknown sections: {", ".join(sorted(unknown))}')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    work = Path(tempfile.mkdtemp(prefix='bench_graph_'))
    results: dict[str, Any] = {'machine': machine_info(), 'quick': args.quick,
                               'started': time.strftime('%Y-%m-%d %H:%M:%S')}
    log(f'machine: {results["machine"]}; work dir {work}')
    started = time.monotonic()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    runs = {'latency': lambda: bench_latency(work, args.quick, args.rt_priority),
            'lockstep': lambda: bench_lockstep(work, args.quick),
            'pairs': lambda: bench_pairs(work, args.quick, args.max_pairs),
            'montecarlo': lambda: bench_montecarlo(args.quick)}
    try:
        for section in [s for s in SECTIONS if s in sections]:
            try:
                results[section] = runs[section]()
            except Exception as error:  # noqa: BLE001 - report, keep the other sections
                log(f'section {section} failed: {type(error).__name__}: {error}')
                results.setdefault('errors', {})[section] = f'{type(error).__name__}: {error}'
            out.with_suffix('.json').write_text(json.dumps(results, indent=1, default=float))
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    results['load_average_end'] = [round(v, 2) for v in os.getloadavg()]
    results['wall_s'] = time.monotonic() - started
    table = format_table(results)
    out.with_suffix('.json').write_text(json.dumps(results, indent=1, default=float))
    out.with_suffix('.md').write_text(table + '\n')
    try:
        plot(results, out.with_suffix('.png'))
    except Exception as error:  # noqa: BLE001 - the table matters more than the plot
        log(f'plot failed: {error}')
    log(f'done in {results["wall_s"]:.0f} s; wrote {out}.json/.md/.png')
    print(table)


if __name__ == '__main__':
    main()
