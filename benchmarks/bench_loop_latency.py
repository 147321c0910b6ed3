"""The loop-latency target row alone (issue 17 item 4): mpc at 10 Hz, five processes
(``uwoc_graph``, real time, unpinned, no real-time priority), for a chosen sample count.

Prints the target, the measured figures (p50, p99, max, misses, samples, the estimates the
controller skipped as superseded or late; the JSON also the five slowest steps), pass/fail and
the load average before and after (one line, then the same as JSON) and keeps the run's logs and
bag under ``--work`` (the bag and the channel's log feed ``loop_timeline.py``). ``--domain``
picks the ROS domain (default: graph_runs' cycle from 91), so that two runs can go side by
side on the same load (an A/B, e.g. ``-p executor:=single`` against the default).

Usage: ``python benchmarks/bench_loop_latency.py --samples 3000 [--controller mpc]
[--period 0.1] [--work DIR] [--domain N] [--without-recorder] [-p name:=value ...]`` (after
``source scripts/env.sh``).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import functools
import itertools
import json
import os
from pathlib import Path
import tempfile

import graph_runs
from graph_runs import load_average, log, run_processes

from uwoc_ros.graph.args import START_ORDER

#: The issue's target (issue 17 item 4): p99 ≤ 5 ms over ≥ 3000 samples with 0 misses.
TARGET_P99_MS = 5.0
TARGET_SAMPLES = 3000


def main(argv: Sequence[str] | None = None) -> None:
    """Run the case once and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=3000, help='steps (default 3000)')
    parser.add_argument('--controller', default='mpc')
    parser.add_argument('--period', type=float, default=0.1, help='sample period, s')
    parser.add_argument('--work', type=Path, default=None, help='logs and bag (kept)')
    parser.add_argument('--domain', type=int, default=None, help='ROS domain (retry: next)')
    parser.add_argument('-p', dest='params', action='append', default=[],
                        help='extra node parameter name:=value (all nodes)')
    parser.add_argument('--without-recorder', action='store_true',
                        help='a pair of four (an experiment: what the recorder costs the loop)')
    args = parser.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix='uwoc_loop_latency_'))
    extra = ['-p', f'steps:={args.samples}', '-p', f'sample_period_s:={args.period}']
    for p in args.params:
        extra += ['-p', p]
    if args.without_recorder:
        nodes = tuple(node for node in START_ORDER if node != 'recorder')
        graph_runs.Graph = functools.partial(graph_runs.Graph, nodes=nodes)
        extra += ['-p', f'expected_nodes:=[{", ".join(nodes)}]']
    if args.domain is not None:
        graph_runs.DOMAINS = itertools.count(args.domain)
    before = os.getloadavg()
    log(f'{args.controller} at Δ = {args.period} s, {args.samples} steps, work {work}')
    out = run_processes(['/lat'], work, 'realtime', extra, controller=args.controller,
                        timeout=args.samples * args.period + 120.0)
    after = os.getloadavg()
    ch = out['channels'][0] if out['channels'] else {}
    ctl = out['controllers'][0] if out.get('controllers') else {}
    worst = sorted(ch.get('latency_worst_ms', {}).items(), key=lambda item: -item[1])
    result = {'controller': args.controller, 'dt_s': args.period, 'steps': ch.get('steps'),
              'p50_ms': 1e3 * ch.get('latency_p50_s', float('nan')),
              'p99_ms': 1e3 * ch.get('latency_p99_s', float('nan')),
              'max_ms': 1e3 * ch.get('latency_max_s', float('nan')),
              'deadline_misses': ch.get('deadline_misses'),
              'late_commands': ch.get('late_commands'), 'done': ch.get('done', False),
              'skipped_superseded': ctl.get('skipped_superseded'),
              'skipped_late': ctl.get('skipped_late'),
              'slowest_ms': {step: ms for step, ms in worst[:5]},
              'load_before': [round(v, 2) for v in before],
              'load_after': [round(v, 2) for v in after], 'load_now': load_average(),
              'work': str(work)}
    print(verdict_line(result))
    print(json.dumps(result))


def verdict_line(result: dict) -> str:
    """Target, measured, pass/fail and load in one line."""
    ok = (result['p99_ms'] <= TARGET_P99_MS and result['deadline_misses'] == 0
          and (result['steps'] or 0) >= TARGET_SAMPLES and result['done'])
    return (f'target p99 <= {TARGET_P99_MS:g} ms, 0 misses, >= {TARGET_SAMPLES} samples | '
            f'measured p50 {result["p50_ms"]:.2f} ms, p99 {result["p99_ms"]:.2f} ms, max '
            f'{result["max_ms"]:.2f} ms, {result["deadline_misses"]} misses / '
            f'{result["steps"]}, estimates skipped {result["skipped_superseded"]} superseded '
            f'+ {result["skipped_late"]} late | {"PASS" if ok else "FAIL"} | load (1 min) '
            f'{result["load_before"][0]:.2f} -> {result["load_after"][0]:.2f}')


if __name__ == '__main__':
    main()
