"""``uwoc_sweep``: Monte Carlo of every agent pair over a grid of the field world.

For every protocol of the grid (``config/sweep.yaml`` by default: ``field`` over
``config/field.yaml`` and ``tan`` over ``config/tan.yaml``), every grid point (distance, LOS
rate or relative speed, water type, fading, LED margin; ``analysis/sweep_grid.py``) and every
agent pair that applies to the protocol (``core/control/agent_pairs.py``), R runs (1000, or
100 with ``--quick``) are run at once, vectorised over the runs, by ``core/field_loop.run_field``
and scored by ``core/field_scoring.score_field``. Every agent of a grid point runs on the same
runs of the same seed (the scenario's): the same random draws (common random numbers, paired
comparisons). A task is one (grid point, agent); tasks run in ``--jobs`` worker processes, in
this process (``--jobs 1``) or on a Dask cluster (``--scheduler tcp://host:port``), with
identical figures, since a task depends on nothing but its inputs.

Writes to ``--out`` (default ``out/sweep``): ``sweep.csv`` (one row per grid point and agent,
every field score), ``sweep.json`` (the grid, the agents applied and skipped, the rows, the
LOS rate at which each agent first loses the link, timings and load average) and
``sweep.png`` (error vs distance, error vs speed, availability vs speed, availability vs LED
margin, at each protocol's nominal cut).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Mapping, Sequence
import csv
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any

import yaml

from uwoc_ros.analysis.field_sim import load_field_config
from uwoc_ros.analysis.sweep_grid import (
    AXES,
    GridPoint,
    Protocol,
    load_grid,
    pan_range_exceeded,
    parse_axis_list,
    point_overrides,
)
from uwoc_ros.analysis.sweep_plots import AVAILABILITY_KEY, LOCKED_AVAILABILITY_KEY
from uwoc_ros.core.control.agent_pairs import agent_pair_names, get_agent_pair, make_agent_pair
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.field_scoring import score_field
from uwoc_ros.params import config_dir, load_params

DEFAULT_RUNS = 1000
QUICK_RUNS = 100
DEFAULT_LINK_LOSS_BELOW = 0.5
DEFAULT_OUT = Path('out/sweep')
PROGRESS_INTERVAL_S = 0.5


@dataclass(frozen=True)
class SweepTask:
    """One agent pair on one grid point: everything a worker needs (picklable)."""

    params_path: str
    scenario_overrides: Mapping[str, Any]
    point: GridPoint
    agent: str
    runs: int
    steps: int | None
    pan_range_exceeded: bool = False


@dataclass
class TaskResult:
    """Scores of one task (identical wherever it ran) and its wall time (not compared)."""

    point: GridPoint
    agent: str
    scores: dict[str, float]
    elapsed_s: float = 0.0


def scenario_params(params_path: str, scenario_overrides: Mapping[str, Any],
                    point: GridPoint) -> dict[str, Any]:
    """The flat parameters of a grid point: the protocol's file, ``--set``, then the point."""
    params = load_params([params_path], dict(scenario_overrides))
    params.update(point_overrides(point, params))
    return params


def run_task(task: SweepTask) -> TaskResult:
    """Run one agent pair on one grid point's runs and score it (runs in a worker)."""
    started = time.perf_counter()
    params = scenario_params(task.params_path, task.scenario_overrides, task.point)
    config, waypoints = load_field_config(params, [task.params_path])
    agents = make_agent_pair(task.agent, config)
    record = run_field(config, agents, range(task.runs),
                       steps=task.steps, waypoints=waypoints, agent_name=task.agent)
    scores = score_field(record, config.scoring)
    for agent in agents:          # a controller's own counts (both robots summed)
        for key, count in getattr(agent, 'control_counts', dict)().items():
            scores[f'control_{key}'] = scores.get(f'control_{key}', 0) + count
    scores['pan_range_exceeded'] = int(task.pan_range_exceeded)
    return TaskResult(task.point, task.agent, scores, time.perf_counter() - started)


@dataclass
class SweepPlan:
    """The tasks of a sweep and, per protocol, the agents applied and skipped (with why)."""

    protocols: list[Protocol]
    tasks: list[SweepTask]
    applied: dict[str, list[str]] = field(default_factory=dict)
    skipped: dict[str, dict[str, str]] = field(default_factory=dict)


def plan_sweep(protocols: Sequence[Protocol], agents: Sequence[str] | None, runs: int,
               steps: int | None, scenario_overrides: Mapping[str, Any]) -> SweepPlan:
    """Every (grid point, agent) task. ``agents`` None: every registered pair that applies
    to a protocol; an agent named explicitly that applies to no protocol is an error."""
    plan = SweepPlan(list(protocols), [])
    for name in agents or ():
        get_agent_pair(name)                       # unknown name: ValueError
    for protocol in protocols:
        overrides = {**protocol.overrides, **scenario_overrides}    # --set wins
        params = load_params([protocol.params_path], overrides)
        points = protocol.points()
        n_steps = steps if steps is not None else protocol.steps
        config, _ = load_field_config({**params, **point_overrides(points[0], params)},
                                      [protocol.params_path])
        applied, skipped = [], {}
        for name in agents or agent_pair_names():
            reason = get_agent_pair(name).not_applicable(config)
            if reason is None:
                applied.append(name)
            else:
                skipped[name] = reason
        plan.applied[protocol.name], plan.skipped[protocol.name] = applied, skipped
        for point in points[1:]:                   # every point's scenario is valid here
            try:
                load_field_config({**params, **point_overrides(point, params)},
                                  [protocol.params_path])
            except ValueError as error:
                raise ValueError(f'protocol {protocol.name}, grid point {point.as_row()}: '
                                 f'{error}') from None
        for point in points:
            exceeded = pan_range_exceeded(point, params, n_steps or config.steps)
            for name in applied:
                plan.tasks.append(SweepTask(str(protocol.params_path), overrides, point, name,
                                            runs, n_steps, exceeded))
    if agents:
        nowhere = [name for name in agents
                   if all(name not in plan.applied[p.name] for p in protocols)]
        if nowhere:
            reasons = '; '.join(f'{p.name}: {plan.skipped[p.name][nowhere[0]]}'
                                for p in protocols)
            raise ValueError(f'--agent {nowhere[0]}: applies to no protocol of the grid '
                             f'({reasons})')
    return plan


class SweepProgress:
    """A one-line progress bar over tasks on a stream: bar, count, elapsed, time left."""

    def __init__(self, total: int, label: str = 'sweep', stream=None) -> None:
        self.total, self.label = total, label
        self.stream = sys.stderr if stream is None else stream
        self.started = time.perf_counter()
        self._last = -math.inf

    def __call__(self, done: int, latest: TaskResult | None = None) -> None:
        now = time.perf_counter()
        if done < self.total and now - self._last < PROGRESS_INTERVAL_S:
            return
        self._last = now
        elapsed = now - self.started
        fraction = done / self.total if self.total else 1.0
        left = f'{elapsed / fraction - elapsed:.0f} s' if fraction > 0 else '? s'
        what = '' if latest is None else (f' (last: {latest.point.protocol} #'
                                         f'{latest.point.index} {latest.agent})')
        self.stream.write(f'\r{self.label}: [{"#" * int(30 * fraction):<30}] {fraction:4.0%} '
                          f'{done}/{self.total} tasks, {elapsed:.0f} s elapsed, '
                          f'{left} left{what}   ')
        if done >= self.total:
            self.stream.write('\n')
        self.stream.flush()


def _serial(tasks: Sequence[SweepTask]) -> Iterable[tuple[int, TaskResult]]:
    for index, task in enumerate(tasks):
        yield index, run_task(task)


def _processes(tasks: Sequence[SweepTask], jobs: int) -> Iterable[tuple[int, TaskResult]]:
    from concurrent.futures import ProcessPoolExecutor, as_completed
    import multiprocessing

    context = multiprocessing.get_context('spawn')   # no forked BLAS/thread state
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {pool.submit(run_task, task): index for index, task in enumerate(tasks)}
        for future in as_completed(futures):
            yield futures[future], future.result()


def _dask(tasks: Sequence[SweepTask], scheduler: Any) -> Iterable[tuple[int, TaskResult]]:
    from dask.distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = client.map(run_task, tasks, pure=False)
        index_of = {future.key: index for index, future in enumerate(futures)}
        for future in as_completed(futures):
            yield index_of[future.key], future.result()
    finally:
        if client is not scheduler:
            client.close()


def task_key(task: SweepTask) -> tuple:
    """What a task's figures depend on: two tasks with the same key (e.g. the ``field``
    point 5 m, 5 °/s, σ_I² 0.1 and ``field_margin``'s +0 dB point) give the same figures."""
    point = task.point
    return (task.params_path, repr(sorted(task.scenario_overrides.items())), point.distance_m,
            point.los_rate_deg_s, point.speed_m_per_s, point.motion, point.water, point.fading,
            point.led_margin_db, task.agent, task.runs, task.steps, task.pan_range_exceeded)


def cost_hint(task: SweepTask) -> float:
    """A rough relative cost, to start the longest tasks first (fewer idle workers at the
    end): steps × runs, × 3 for our estimator's pairs, × 2 with fading."""
    steps = task.steps or 600
    weight = 3.0 if task.agent.startswith('scanning_') else 1.0
    return steps * task.runs * weight * (2.0 if task.point.fading is not None else 1.0)


def execute(tasks: Sequence[SweepTask], jobs: int = 1, scheduler: Any = None,
            progress: Callable[[int, TaskResult | None], None] | None = None
            ) -> list[TaskResult]:
    """Run the tasks (serially, in ``jobs`` processes or on a Dask scheduler: an address or a
    ``dask.distributed.Client``); the results in task order, whatever order they finish in.

    A task whose :func:`task_key` an earlier task has is not run again: it gets that task's
    figures under its own grid point. The distinct tasks are started longest first
    (:func:`cost_hint`); a task's figures depend on nothing but its inputs, so neither
    changes a figure."""
    first: dict[tuple, int] = {}
    unique: list[int] = []
    copy_of = []
    for index, task in enumerate(tasks):
        key = task_key(task)
        if key not in first:
            first[key] = index
            unique.append(index)
        copy_of.append(first[key])
    order = sorted(unique, key=lambda i: -cost_hint(tasks[i]))      # stable: ties in order
    distinct = [tasks[i] for i in order]
    if scheduler is not None:
        stream = _dask(distinct, scheduler)
    elif jobs > 1 and len(distinct) > 1:
        stream = _processes(distinct, min(jobs, len(distinct)))
    else:
        stream = _serial(distinct)
    results: list[TaskResult | None] = [None] * len(tasks)
    if progress is not None:
        progress(0, None)
    copies: dict[int, list[int]] = {}
    for index, source in enumerate(copy_of):
        if source != index:
            copies.setdefault(source, []).append(index)
    done = 0
    for position, result in stream:
        index = order[position]
        for target in [index, *copies.get(index, [])]:
            results[target] = result if target == index else TaskResult(
                tasks[target].point, result.agent, dict(result.scores), 0.0)
            done += 1
            if progress is not None:
                progress(done, results[target])
    return results  # type: ignore[return-value]


def result_rows(results: Sequence[TaskResult]) -> list[dict[str, Any]]:
    """One flat row per task: the grid point's columns, the agent, every score."""
    return [{**result.point.as_row(), 'agent': result.agent, **result.scores}
            for result in results]


def link_loss_rates(results: Sequence[TaskResult], below: float = DEFAULT_LINK_LOSS_BELOW
                    ) -> list[dict[str, Any]]:
    """Per protocol, agent and (distance, motion, water, fading, margin): the lowest swept rate
    (absolute) at which the both-ways availability over the run falls under ``below``, and the
    highest rate below it at which the link still held (None where there is none)."""
    groups: dict[tuple, list[TaskResult]] = {}
    for result in results:
        p = result.point
        key = (p.protocol, result.agent, p.distance_m, p.motion, p.water, p.fading,
               p.led_margin_db)
        groups.setdefault(key, []).append(result)
    out = []
    for (protocol, agent, distance, motion, water, fading, margin), group in groups.items():
        group = sorted(group, key=lambda r: abs(r.point.los_rate_deg_s))
        lost = held = None
        for result in group:
            availability = result.scores.get(AVAILABILITY_KEY, math.nan)
            if not availability >= below:             # NaN (never locked) counts as lost
                lost = result
                break
            held = result
        out.append({'protocol': protocol, 'agent': agent, 'distance_m': distance,
                    'motion': motion, 'water': water,
                    'fading': 'off' if fading is None else fading,
                    'led_margin_db': margin,
                    'lost_at_los_rate_deg_s': None if lost is None
                    else abs(lost.point.los_rate_deg_s),
                    'lost_at_speed_m_per_s': None if lost is None
                    else abs(lost.point.speed_m_per_s),
                    'held_up_to_los_rate_deg_s': None if held is None
                    else abs(held.point.los_rate_deg_s),
                    'lost_beyond_pan_range': bool(lost is not None
                                                  and lost.scores.get('pan_range_exceeded')),
                    'swept_up_to_los_rate_deg_s': abs(group[-1].point.los_rate_deg_s)})
    return out


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return format('n/a', '>' + spec.split('.')[0])
    return format(value, spec)


def format_sweep_table(plan: SweepPlan, results: Sequence[TaskResult]) -> str:
    """Per protocol: one line per grid point, per agent mean / p95 error of robot A (last
    20 %, scan included) and both-ways availability, over the run and after lock."""
    by_key = {(r.point.protocol, r.point.index, r.agent): r for r in results}
    lines = []
    for protocol in plan.protocols:
        agents = plan.applied[protocol.name]
        head = f'{"d [m]":>6} {"rate [°/s]":>10} {"v [cm/s]":>8} {"motion":<16} ' \
               f'{"water":<14} {"fading":>6} {"+dB":>4}'
        cells = ''.join(f' | {name[:31]:^33}' for name in agents)
        lines += [f'protocol {protocol.name} ({protocol.params_path.name}): error A mean/p95 [°], '
                  'availability both ways (run, after lock)', head + cells,
                  f'{"":>6} {"":>10} {"":>8} {"":<16} {"":<14} {"":>6} {"":>4}'
                  + ''.join(f' | {"mean":>7} {"p95":>7} {"avail":>8} {"locked":>8}'
                            for _ in agents)]
        for point in protocol.points():
            first = by_key[(protocol.name, point.index, agents[0])] if agents else None
            mark = '!' if first is not None and first.scores.get('pan_range_exceeded') else ' '
            row = (f'{point.distance_m:6.2f} {point.los_rate_deg_s:9.3f}{mark} '
                   f'{100 * point.speed_m_per_s:8.2f} {point.motion:<16} {point.water:<14} '
                   f'{"off" if point.fading is None else f"{point.fading:g}":>6} '
                   f'{point.led_margin_db:4g}')
            for name in agents:
                s = by_key[(protocol.name, point.index, name)].scores
                row += (f' | {_fmt(s.get("error_a_mean_deg"), "7.3f")} '
                        f'{_fmt(s.get("error_a_p95_deg"), "7.3f")} '
                        f'{_fmt(s.get(AVAILABILITY_KEY), "8.2%")} '
                        f'{_fmt(s.get(LOCKED_AVAILABILITY_KEY), "8.2%")}')
            lines.append(row)
        if any(r.scores.get('pan_range_exceeded') for r in results
               if r.point.protocol == protocol.name):
            lines.append('  ! the LOS turns further over the run than the pan joint reaches: '
                         'such a point measures the cable wrap, not the tracking')
        lines += _control_lines(protocol.name, agents, results)
        for name, reason in plan.skipped[protocol.name].items():
            lines.append(f'  not run on {protocol.name}: {name} ({reason})')
        lines.append('')
    return '\n'.join(lines)


def _control_lines(protocol: str, agents: Sequence[str],
                   results: Sequence[TaskResult]) -> list[str]:
    """Per agent with controller counts: its MPC fallbacks, clipped axis-steps and the
    share of samples in which the gimbal cut a command, over every point of the protocol."""
    lines = []
    for name in agents:
        mine = [r.scores for r in results if r.point.protocol == protocol and r.agent == name]
        if not any('control_fallbacks' in s for s in mine):
            continue
        total = {key: int(sum(s.get(f'control_{key}', 0) for s in mine))
                 for key in ('fallbacks', 'saturations', 'nonfinite', 'skipped')}
        cut = max(max(s.get('effort_a_limited_fraction', 0.0),
                      s.get('effort_b_limited_fraction', 0.0)) for s in mine)
        lines.append(f'  {name}: {total["fallbacks"]} fallbacks, {total["saturations"]} '
                     f'clipped axis-steps, {total["nonfinite"]} non-finite inputs; gimbal '
                     f'limit cut the command in at most {cut:.2%} of the samples of a point'
                     + (f'; {total["skipped"]} held run-steps solved nothing'
                        if total['skipped'] else ''))
    return lines


def format_link_loss(losses: Sequence[Mapping[str, Any]], below: float) -> str:
    """The LOS rate at which each agent first loses the link, per cut of the grid."""
    lines = [f'LOS rate at which the link is first lost (both-ways availability < {below:.0%}):']
    for loss in losses:
        rate = loss['lost_at_los_rate_deg_s']
        text = (f'not lost up to {loss["swept_up_to_los_rate_deg_s"]:g} °/s' if rate is None
                else f'lost at {rate:g} °/s ({100 * loss["lost_at_speed_m_per_s"]:.2f} cm/s)'
                + ('' if loss['held_up_to_los_rate_deg_s'] is None
                   else f', held at {loss["held_up_to_los_rate_deg_s"]:g} °/s')
                + (' [beyond the pan range over the run: cable wrap, not tracking]'
                   if loss['lost_beyond_pan_range'] else ''))
        lines.append(f'  {loss["protocol"]:<6} {loss["agent"]:<17} d = {loss["distance_m"]:g} m, '
                     f'{loss["motion"]}, {loss["water"]}, fading {loss["fading"]}, '
                     f'+{loss["led_margin_db"]:g} dB: {text}')
    return '\n'.join(lines)


def write_outputs(out_dir: Path, plan: SweepPlan, results: Sequence[TaskResult],
                  summary: Mapping[str, Any], below: float) -> list[Path]:
    """sweep.csv, sweep.json and sweep.png; the paths written."""
    from uwoc_ros.analysis.sweep_plots import plot_sweep

    out_dir.mkdir(parents=True, exist_ok=True)
    rows = result_rows(results)
    columns = ['protocol', 'index', *[a for a in AXES if a != 'fading'], 'fading', 'agent']
    score_keys = sorted({key for row in rows for key in row} - set(columns))
    with open(out_dir / 'sweep.csv', 'w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=columns + score_keys)
        writer.writeheader()
        writer.writerows(rows)
    grid = {p.name: {'params': str(p.params_path),
                     'axes': {k: ['off' if v is None else v for v in vs]
                              for k, vs in p.axes.items()},
                     'nominal': {k: 'off' if v is None else v for k, v in p.nominal.items()},
                     'points': len(p.points()), 'agents': plan.applied[p.name],
                     'skipped_agents': plan.skipped[p.name]} for p in plan.protocols}
    document = {'summary': dict(summary), 'grid': grid, 'rows': rows,
                'link_loss': link_loss_rates(results, below)}
    (out_dir / 'sweep.json').write_text(json.dumps(document, indent=1, default=float))
    plot_sweep(out_dir / 'sweep.png', plan, results)
    return [out_dir / name for name in ('sweep.csv', 'sweep.json', 'sweep.png')]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='uwoc_sweep', description=__doc__.split('\n')[0])
    parser.add_argument('--grid', type=Path, default=None,
                        help='grid YAML (default: config/sweep.yaml, stated in docs/field.md)')
    parser.add_argument('--protocol', action='append', default=[], metavar='NAME',
                        help='run only this protocol of the grid (repeatable)')
    parser.add_argument('--agent', action='append', default=None, metavar='NAME',
                        help='agent pair(s) (default: every registered pair that applies; '
                             f'known: {", ".join(agent_pair_names())})')
    parser.add_argument('--runs', type=int, default=None,
                        help=f'Monte Carlo runs per grid point (default {DEFAULT_RUNS})')
    parser.add_argument('--quick', action='store_true',
                        help=f'{QUICK_RUNS} runs per point, the same tables')
    parser.add_argument('--steps', type=int, default=None,
                        help='steps per run (default: the scenario steps)')
    for axis in AXES:
        parser.add_argument(f'--{axis.replace("_", "-")}', metavar='LIST', default=None,
                            help=f'replace the grid axis {axis} in every protocol, e.g. a,b,c')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override a scenario parameter in every protocol')
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                        help='worker processes (default: the number of cores; 1: this process)')
    parser.add_argument('--scheduler', default=None, metavar='ADDRESS',
                        help='run the tasks on a Dask cluster, e.g. tcp://host:8786')
    parser.add_argument('--link-loss-below', type=float, default=DEFAULT_LINK_LOSS_BELOW,
                        help='the link counts as lost where the both-ways availability over a '
                             f'run is under this (default {DEFAULT_LINK_LOSS_BELOW})')
    parser.add_argument('--out', type=Path, default=DEFAULT_OUT,
                        help=f'output directory (default {DEFAULT_OUT})')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    return parser


def parse_set(text: str) -> tuple[str, Any]:
    """``--set KEY=VALUE`` with VALUE in YAML (``[1, 2]``, ``true``, ``0.5``)."""
    key, sep, value = text.partition('=')
    if not sep or not key.strip():
        raise ValueError(f'--set expects KEY=VALUE, got {text!r}')
    try:
        return key.strip(), yaml.safe_load(value)
    except yaml.YAMLError:
        raise ValueError(f'--set {key.strip()}: {value!r} is not a YAML value') from None


def _options(args: argparse.Namespace) -> tuple[list[Protocol], dict[str, Any], int]:
    if args.quick and args.runs is not None:
        raise ValueError('--quick and --runs exclude each other')
    runs = QUICK_RUNS if args.quick else (DEFAULT_RUNS if args.runs is None else args.runs)
    if runs < 1:
        raise ValueError(f'--runs must be >= 1, got {runs}')
    if args.steps is not None and args.steps < 1:
        raise ValueError(f'--steps must be >= 1, got {args.steps}')
    if args.jobs < 1:
        raise ValueError(f'--jobs must be >= 1, got {args.jobs}')
    if not 0.0 < args.link_loss_below <= 1.0:
        raise ValueError(f'--link-loss-below must be in (0, 1], got {args.link_loss_below}')
    axes = {axis: parse_axis_list(axis, getattr(args, axis)) for axis in AXES
            if getattr(args, axis) is not None}
    if 'los_rate_deg_s' in axes and 'speed_m_per_s' in axes:
        raise ValueError('--los-rate-deg-s and --speed-m-per-s exclude each other')
    overrides = dict(parse_set(item) for item in args.set)
    grid = args.grid or config_dir() / 'sweep.yaml'
    return load_grid(grid, args.protocol, axes), overrides, runs


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        protocols, overrides, runs = _options(args)
        plan = plan_sweep(protocols, args.agent, runs, args.steps, overrides)
    except ValueError as error:
        print(f'uwoc_sweep: {error}', file=sys.stderr)
        return 2
    where = (f'Dask scheduler {args.scheduler}' if args.scheduler else
             f'{args.jobs} process{"es" if args.jobs > 1 else ""}')
    load_before = os.getloadavg()
    print(f'uwoc_sweep: {len(plan.tasks)} tasks ({runs} runs each) on {where}; load average '
          f'{load_before[0]:.2f} before', file=sys.stderr)
    started = time.perf_counter()
    try:
        results = execute(plan.tasks, args.jobs, args.scheduler,
                          None if args.no_progress else SweepProgress(len(plan.tasks)))
    except (OSError, TimeoutError, ValueError) as error:
        print(f'uwoc_sweep: the tasks failed on {where}: {error}', file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - started
    load_after = os.getloadavg()
    print(format_sweep_table(plan, results))
    print(format_link_loss(link_loss_rates(results, args.link_loss_below),
                           args.link_loss_below))
    print(f'\n{len(plan.tasks)} tasks × {runs} runs in {elapsed:.1f} s on {where}; load '
          f'average (1 min) {load_before[0]:.2f} before, {load_after[0]:.2f} after')
    summary = {'runs': runs, 'steps': args.steps, 'tasks': len(plan.tasks),
               'elapsed_s': elapsed, 'executor': where, 'set': overrides,
               'load_average_before': load_before, 'load_average_after': load_after,
               'task_elapsed_s': [r.elapsed_s for r in results],
               'link_loss_below': args.link_loss_below}
    paths = write_outputs(args.out, plan, results, summary, args.link_loss_below)
    print(f'wrote {", ".join(str(p) for p in paths)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
