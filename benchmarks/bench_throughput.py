"""Throughput of the field sweep (issue 17 item 5): robot-steps/s of the whole closed loop.

The anchor's distance sweep on ``config/tan.yaml`` in our field world, their protocol
(``ours_in_world.tan_batch``: their start draws, bodies fixed to the world frame, 0.92, 2.30,
3.68, 5.06 m, 300 iterations), R runs per distance, every distance a block of runs of one batch
(4 R runs), through the loop the Monte Carlo tools use (``core.field_loop.run_field``: world,
both robots' estimators and controllers, the record), for

* (a) the re-implemented anchor baseline (``anchor``: their EKF, scan and gated PI), target
  >= 1 000 000 robot-steps/s;
* (b) ours: the scanning EKF with its explicit P controller (``scanning``), target
  >= 500 000 robot-steps/s.

One robot-step is one robot's iteration of one run: a sweep is 4 x R x 300 x 2 robot-steps.
Printed per row: the wall-clock rate of the sweep once its workers are up (the target is
judged on it: a rate of a sweep of any size), the rate with the workers' start counted in
(spawned interpreters importing the loop and running one short run, which loads the
compiled loops: ≈ 1 s once per sweep, beside it), the CPU-time
rate of the processes (robot-steps per CPU second: what the code costs when the other
helpers' load is taken out), the agents' share of the time, pass/fail, and the load average
before and after. ``--jobs 2`` shares every distance's runs between 2 spawned processes (both
cores; run indices j, j + 2, ...: the same work each), one batch each.

Usage: ``python benchmarks/bench_throughput.py [--runs 1000] [--steps 300] [--jobs 1]
[--agent anchor --agent scanning]``
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import os
from pathlib import Path
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ours_in_world import SCALES, run_tan_batch, tan_point  # noqa: E402

from uwoc_ros.core.control.field_agents import make_field_agents  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: Issue 17 item 5: robot-steps/s of the whole loop on the 2 cores.
TARGETS = {'anchor': 1_000_000, 'scanning': 500_000}
#: Steps of a worker's first run (enough for the anchor's first full update: every compiled
#: loop of the sweep is loaded before it is timed).
WARM_UP_STEPS = 20
LABELS = {'anchor': '(a) anchor baseline (their EKF, scan, gated PI)',
          'scanning': '(b) ours: scanning EKF + explicit P controller'}


class TimedAgent:
    """An agent whose ``step`` time is summed (the loop's agent share)."""

    def __init__(self, agent) -> None:
        self.agent = agent
        self.command_mode = agent.command_mode
        self.name = getattr(agent, 'name', '')
        self.seconds = 0.0

    def reset(self, runs, seed=None) -> None:
        self.agent.reset(runs, seed)

    def step(self, observation):
        started = time.perf_counter()
        action = self.agent.step(observation)
        self.seconds += time.perf_counter() - started
        return action


def run_point(name: str, runs: int, steps: int, part: tuple[int, int] = (0, 1)) -> dict:
    """Share ``part`` of the sweep's runs as one batch: wall, CPU and agent seconds."""
    config = tan_point(SCALES[0], 2)[0]
    agents = [TimedAgent(a) for a in make_field_agents(name, config)]
    wall, cpu = time.perf_counter(), time.process_time()
    record, distances = run_tan_batch(name, runs, steps=steps, agents=agents, part=part)
    return {'distances_m': distances, 'wall_s': time.perf_counter() - wall,
            'cpu_s': time.process_time() - cpu, 'agent_s': sum(a.seconds for a in agents),
            'robot_steps': 2 * record.runs * steps,
            'final_error_deg': float(np.degrees(record.pointing_error_rad[-1].mean()))}


_READY = {}


def _keep_barrier(barrier) -> None:
    """Each worker's initializer: the barrier its first task waits at (a barrier reaches a
    spawned process only this way)."""
    _READY['barrier'] = barrier


def _worker_ready(name: str) -> None:
    """A worker's first task, run by every worker at once (the barrier): each has imported the
    loop (a spawned process re-imports this module) and run one run of 20 steps (every
    compiled loop loaded from numba's cache, or compiled on a machine's first run) before the
    sweep is timed."""
    run_point(name, 1, WARM_UP_STEPS)
    _READY['barrier'].wait(timeout=120.0)


def run_sweep(name: str, runs: int, steps: int, jobs: int) -> dict:
    """The sweep in one batch, or its runs shared by ``jobs`` processes (run indices j,
    j + jobs, ... of every distance: the same work each). ``start_s``: starting the spawned
    workers (the interpreter and the imports), paid once per sweep whatever its size, so
    that the rate the target is judged on is the sweep's once they are up (``wall_rate``);
    ``cold_rate`` counts it in."""
    started = time.perf_counter()
    if jobs > 1:
        import multiprocessing

        context = multiprocessing.get_context('spawn')
        with ProcessPoolExecutor(jobs, mp_context=context, initializer=_keep_barrier,
                                 initargs=(context.Barrier(jobs),)) as pool:
            for future in [pool.submit(_worker_ready, name) for _ in range(jobs)]:
                future.result()
            ready = time.perf_counter()
            points = list(pool.map(run_point, [name] * jobs, [runs] * jobs, [steps] * jobs,
                                   [(j, jobs) for j in range(jobs)]))
            done = time.perf_counter()
    else:
        run_point(name, 1, WARM_UP_STEPS)     # as a worker's start: the compiled loops loaded
        ready = time.perf_counter()
        points = [run_point(name, runs, steps)]
        done = time.perf_counter()
    total = sum(p['robot_steps'] for p in points)
    cpu = sum(p['cpu_s'] for p in points)
    return {'agent': name, 'runs': runs, 'steps': steps, 'jobs': jobs, 'robot_steps': total,
            'wall_s': done - ready, 'start_s': ready - started, 'cpu_s': cpu,
            'agent_share': sum(p['agent_s'] for p in points) / sum(p['wall_s'] for p in points),
            'wall_rate': total / (done - ready), 'cold_rate': total / (done - started),
            'cpu_rate': total / cpu, 'target': TARGETS[name],
            'passed': total / (done - ready) >= TARGETS[name], 'points': points}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=1000, help='runs per distance')
    parser.add_argument('--steps', type=int, default=300, help='iterations per run')
    parser.add_argument('--jobs', type=int, default=1, help='processes (distances split)')
    parser.add_argument('--agent', action='append', choices=sorted(TARGETS),
                        help='repeatable (default both)')
    parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results'))
    args = parser.parse_args(argv)
    if args.runs < 1 or args.steps < 1 or args.jobs < 1:
        parser.error('--runs, --steps and --jobs must be >= 1')
    rows = []
    for name in args.agent or list(TARGETS):
        before = os.getloadavg()[0]
        row = run_sweep(name, args.runs, args.steps, args.jobs)
        row['load'] = (before, os.getloadavg()[0])
        rows.append(row)
        print(f'{name}: {row["robot_steps"]:,} robot-steps in {row["wall_s"]:.1f} s',
              file=sys.stderr)
    lines = [f'# Field sweep throughput: tan.yaml distance sweep ({len(SCALES)} distances x '
             f'{args.runs} runs x {args.steps} iterations x 2 robots), {args.jobs} process(es), '
             f'{os.cpu_count()} CPUs', '',
             '| loop | target | wall robot-steps/s | with worker start | CPU robot-steps/s | '
             'agents share | pass | load before -> after |',
             '|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {LABELS[r['agent']]} | >= {r['target']:,} | {r['wall_rate']:,.0f} | "
                     f"{r['cold_rate']:,.0f} ({r['start_s']:.2f} s) | "
                     f"{r['cpu_rate']:,.0f} | {r['agent_share']:.0%} | "
                     f"{'pass' if r['passed'] else 'FAIL'} | {r['load'][0]:.2f} -> "
                     f"{r['load'][1]:.2f} |")
    text = '\n'.join(lines)
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'bench_throughput.json').write_text(json.dumps(rows, indent=1))
    (out / 'bench_throughput.md').write_text(text + '\n')
    return 0 if all(r['passed'] for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
