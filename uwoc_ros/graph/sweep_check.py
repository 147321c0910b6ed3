"""``uwoc_sweep``: the field sweep (:mod:`uwoc_ros.analysis.sweep`), and with
``--graph-check N`` a few of its grid points rerun through the two-robot ROS graph (issue 16
item 3: graph = in-process).

The sweep itself runs in-process (vectorised over the runs, in worker processes or on Dask);
this entry point adds what needs ROS, which the analysis layer may not import. After the sweep,
``N`` grid points spread evenly over the grid (every protocol, in order) are rerun, each with
every agent pair the sweep ran there: run 0, ``--graph-check-steps`` samples (default the
sweep's steps), through the lockstep field graph in this process
(:func:`uwoc_ros.graph.field_check.check_run`: private discovery, scored from its bag) and
through the in-process loop. The grid point's scenario goes to the graph as one more params
file (``<out>/graph_check/<protocol>_<index>/point.yaml``: the protocol's overrides, ``--set``
and the point), checked to give the sweep's parameters; the bags lie beside it. Printed: one
line per rerun and the largest relative difference of the records and of the figures, also
written to ``<out>/graph_check.json``. Exit 1 if a rerun fails or differs by more than
:data:`GRAPH_TOLERANCE`.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
import json
from pathlib import Path
import sys
from typing import Any

import yaml

from uwoc_ros.analysis import sweep
from uwoc_ros.analysis.sweep_grid import point_overrides

#: Largest relative difference graph vs in-process accepted (lockstep: exact, 0 measured).
GRAPH_TOLERANCE = 1e-9
_OPTIONS = ('--graph-check', '--graph-check-steps')


def build_parser() -> argparse.ArgumentParser:
    """The sweep's command line and the graph check's options."""
    parser = sweep.build_parser()
    parser.add_argument('--graph-check', type=int, default=0, metavar='N',
                        help='after the sweep rerun N grid points (spread over the grid) x 1 '
                        'run through the lockstep two-robot ROS graph, every agent, and print '
                        'the largest relative difference to the in-process loop (default 0)')
    parser.add_argument('--graph-check-steps', type=int, default=None, metavar='S',
                        help="samples of each graph rerun (default: the sweep's steps)")
    return parser


def sweep_argv(argv: Sequence[str]) -> list[str]:
    """``argv`` without the graph check's options (what :func:`sweep.main` parses)."""
    out, skip = [], False
    for item in argv:
        if skip:
            skip = False
        elif item in _OPTIONS:
            skip = True
        elif not item.startswith(tuple(f'{option}=' for option in _OPTIONS)):
            out.append(item)
    return out


def spread(total: int, count: int) -> list[int]:
    """``count`` indices of ``range(total)`` spread evenly, first and last included."""
    count = min(count, total)
    if count <= 0:
        return []
    if count == 1:
        return [0]
    return sorted({round(i * (total - 1) / (count - 1)) for i in range(count)})


def describe(point) -> str:
    """A grid point's axes in one line (``distance_m 5.0, los_rate_deg_s 5.0, ...``)."""
    return ', '.join(f'{key} {value:g}' if isinstance(value, float) else f'{key} {value}'
                     for key, value in point.as_row().items()
                     if key not in ('protocol', 'index'))


def point_params_file(path: Path, scenario: Mapping[str, Any]) -> Path:
    """Write the flat parameters ``scenario`` as a ROS 2 params file (``/**``, nested)."""
    tree: dict[str, Any] = {}
    for name, value in scenario.items():
        *parents, leaf = name.split('.')
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = list(value) if isinstance(value, tuple) else value
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': tree}}, sort_keys=False))
    return path


def graph_check(plan: sweep.SweepPlan, count: int, steps: int | None, out_dir: Path,
                stream=sys.stdout) -> tuple[list[dict[str, Any]], list[str]]:
    """Rerun ``count`` grid points of ``plan`` through the graph (module docstring); the rows
    (point, agent, differences, wall time) and the failures (one line each)."""
    from uwoc_ros.graph.field_check import check_run, format_difference
    from uwoc_ros.params import load_params

    tasks: dict[tuple[str, int], list[sweep.SweepTask]] = {}
    for task in plan.tasks:
        tasks.setdefault((task.point.protocol, task.point.index), []).append(task)
    keys = list(tasks)
    rows, failures = [], []
    for key in (keys[i] for i in spread(len(keys), count)):
        first = tasks[key][0]
        where = out_dir / 'graph_check' / f'{key[0]}_{key[1]}'
        scenario = sweep.scenario_params(first.params_path, first.scenario_overrides,
                                         first.point)
        base = load_params([first.params_path], dict(first.scenario_overrides))
        overrides = {**first.scenario_overrides, **point_overrides(first.point, base)}
        files = [first.params_path, str(point_params_file(where / 'point.yaml', overrides))]
        if load_params(files) != scenario:
            failures.append(f'graph check {key[0]} #{key[1]}: the params files do not give '
                            "the sweep's parameters")
            continue
        for task in tasks[key]:
            n_steps = steps if steps is not None else task.steps
            label = f'{key[0]} #{key[1]} ({describe(task.point)}) {task.agent}'
            try:
                run = check_run(files, task.agent, where / task.agent, n_steps)
            except ValueError as error:
                failures.append(f'graph check {label}: {" ".join(str(error).split())}')
                continue
            rows.append({**task.point.as_row(), 'agent': task.agent, 'steps': n_steps,
                         'record_difference': run.record_difference,
                         'figures_difference': run.figures_difference, 'wall_s': run.wall_s,
                         'bag': str(run.bag_dir)})
            print(f'graph check {label}: record {format_difference(run.record_difference)}, '
                  f'figures {format_difference(run.figures_difference)} ({run.wall_s:.1f} s)',
                  file=stream, flush=True)
    return rows, failures


def main(argv: Sequence[str] | None = None) -> int:
    """``uwoc_sweep`` (module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    for option, value, low in (('--graph-check', args.graph_check, 0),
                               ('--graph-check-steps', args.graph_check_steps, 1)):
        if value is not None and value < low:
            print(f'uwoc_sweep: {option} must be >= {low}, got {value}', file=sys.stderr)
            return 2
    code = sweep.main(sweep_argv(argv))
    if code or not args.graph_check:
        return code
    protocols, overrides, runs = sweep._options(args)
    plan = sweep.plan_sweep(protocols, args.agent, runs, args.steps, overrides)
    rows, failures = graph_check(plan, args.graph_check, args.graph_check_steps, args.out)
    worst = {key: max((row[key] for row in rows), default=float('nan'))
             for key in ('record_difference', 'figures_difference')}
    points = len({(row['protocol'], row['index']) for row in rows})
    print(f'graph check: {points} grid points x 1 run, {len(rows)} graph runs; largest '
          f'relative difference graph vs in-process: record {worst["record_difference"]:.1e}, '
          f'figures {worst["figures_difference"]:.1e} (tolerance {GRAPH_TOLERANCE:g})')
    (args.out / 'graph_check.json').write_text(json.dumps(
        {'rows': rows, 'failures': failures, 'largest': worst, 'tolerance': GRAPH_TOLERANCE},
        indent=1, default=float))
    for failure in failures:
        print(f'uwoc_sweep: {failure}', file=sys.stderr)
    if failures or not rows or max(worst.values()) > GRAPH_TOLERANCE:
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
