"""How long the default sweep takes, estimated from per-task times (issue 16 item 4).

One task of every (protocol, fading on/off, agent pair) class of the grid (``config/sweep.yaml``
by default) is run in this process at ``--runs`` runs (``field``: the 5 m, 2 deg/s point; the
other protocols their first point), and its time is multiplied by the number of tasks of its
class. Printed: each class's time and count, the sum over the grid (one process), that sum
over ``--jobs`` processes, the sum per pair and per protocol, and the load average before and
after (docs/field.md, "Timing the 709-task grid"). A task that another task of the grid
duplicates (:func:`uwoc_ros.analysis.sweep.task_key`: the sweep runs it once) is not counted.
``--agent`` (repeatable) times those pairs' classes only.

Usage: ``python benchmarks/sweep_task_times.py [--runs 100] [--jobs 2] [--grid FILE]
[--agent NAME] [--json OUT]``
"""

from __future__ import annotations

import argparse
from collections import defaultdict
import json
import os
from pathlib import Path
import time

from uwoc_ros.analysis import sweep
from uwoc_ros.analysis.sweep_grid import load_grid

ROOT = Path(__file__).resolve().parents[1]


def _representatives(plan: sweep.SweepPlan) -> tuple[dict, dict]:
    """Task count per class, and one task per class."""
    counts: dict[tuple, int] = defaultdict(int)
    chosen: dict[tuple, sweep.SweepTask] = {}
    seen = set()
    for task in plan.tasks:
        if sweep.task_key(task) in seen:
            continue
        seen.add(sweep.task_key(task))
        point = task.point
        key = (point.protocol, 'off' if point.fading is None else 'on', task.agent)
        counts[key] += 1
        nominal = point.protocol != 'field' or (point.distance_m == 5.0
                                                 and point.los_rate_deg_s == 2.0)
        if key not in chosen and nominal:
            chosen[key] = task
    return counts, chosen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=100)
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--grid', default=str(ROOT / 'config' / 'sweep.yaml'))
    parser.add_argument('--json', default=None)
    parser.add_argument('--agent', action='append', default=None)
    args = parser.parse_args()
    plan = sweep.plan_sweep(load_grid(args.grid), args.agent, args.runs, None, {})
    counts, chosen = _representatives(plan)
    load_before = os.getloadavg()
    times = {}
    for key, task in chosen.items():
        started = time.perf_counter()
        sweep.run_task(task)
        times[key] = time.perf_counter() - started
        print(f'{"/".join(key):45s} {counts[key]:3d} tasks  {times[key]:8.2f} s', flush=True)
    by_agent: dict[str, float] = defaultdict(float)
    by_protocol: dict[str, float] = defaultdict(float)
    for key, count in counts.items():
        by_agent[key[2]] += count * times.get(key, 0.0)
        by_protocol[key[0]] += count * times.get(key, 0.0)
    total = sum(by_agent.values())
    load_after = os.getloadavg()
    distinct = sum(counts.values())
    print(f'\n{len(plan.tasks)} tasks ({distinct} distinct) x {args.runs} runs: '
          f'{total:.0f} s of one process, '
          f'{total / args.jobs:.0f} s on {args.jobs} processes; load average (1 min) '
          f'{load_before[0]:.1f} before, {load_after[0]:.1f} after')
    print('by pair: ' + ', '.join(f'{k} {v:.0f} s' for k, v in by_agent.items()))
    print('by protocol: ' + ', '.join(f'{k} {v:.0f} s' for k, v in by_protocol.items()))
    if args.json:
        Path(args.json).write_text(json.dumps({
            'runs': args.runs, 'tasks': len(plan.tasks), 'sum_s': total, 'jobs': args.jobs,
            'load_before': load_before, 'load_after': load_after, 'by_agent': by_agent,
            'by_protocol': by_protocol,
            'classes': [{'class': list(k), 'tasks': counts[k], 'task_s': times.get(k)}
                        for k in counts]}, indent=1))


if __name__ == '__main__':
    main()
