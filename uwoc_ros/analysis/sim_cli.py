"""``uwoc_sim``: the in-process closed loop for one or more controllers, with a score table.

Runs the embedded default scenario (``config/paper.yaml``) unless params files are given,
for each controller over one or more seeds, and prints the figures of
:func:`uwoc_ros.core.scoring.score_run` (mean ± std over seeds). ``--out DIR`` also writes
``scores.json``, ``scores.csv`` and ``trajectories.png``.

Examples
--------
``uwoc_sim``                                   the four controllers, seed 0
``uwoc_sim --seeds 100 -c lqr -c pid``         100 seeds, two controllers
``uwoc_sim --set plant.process_noise_std=[0.025,0.025,0.025]``
``uwoc_sim --params config/field.yaml --agent oracle --runs 1000 --out out/``
    the field world (``world.model: field``): the field table of
    :mod:`uwoc_ros.analysis.field_sim` for the agents given (default: oracle and frozen)
"""

from __future__ import annotations

import argparse
import csv
import json
import os
from pathlib import Path
import sys
import time

import yaml

from uwoc_ros.core.control.agent_pairs import agent_pair_names
from uwoc_ros.core.control.field_agents import DEFAULT_FIELD_AGENTS
from uwoc_ros.core.schema import CONTROLLER_NAMES, Scenario
from uwoc_ros.core.scoring import score_run, summarize
from uwoc_ros.core.sim import SimResult, simulate
from uwoc_ros.core.world.link import minimum_voltage_v
from uwoc_ros.params import load_params, load_scenario

TABLE_COLUMNS = (
    ('tracking_rmse_x2', 'RMSE x̂2', '{:.4f}'),
    ('tracking_rmse_x3', 'RMSE x̂3', '{:.4f}'),
    ('estimation_rmse_x2', 'est. x2', '{:.4f}'),
    ('max_abs_u', 'max|u|', '{:.3f}'),
    ('u_violations', 'viol.', '{:.1f}'),
    ('convergence_steps_x2', 'conv. x2 [steps]', '{:.1f}'),
    ('control_energy', 'Σu²', '{:.3f}'),
    ('ber_met_fraction', 'BER met (Vd)', '{:.3f}'),
    ('aligned_ber_met_fraction', 'BER met (aligned)', '{:.3f}'),
)


def parse_override(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE in YAML (``[1, 2]``, ``true``, ``0.5``, ``mpc``)."""
    key, sep, value = text.partition('=')
    if not sep or not key:
        raise ValueError(f'--set expects KEY=VALUE, got {text!r}')
    return key.strip(), yaml.safe_load(value)


def score_result(result: SimResult, scenario: Scenario) -> list[dict[str, float]]:
    """One score row per seed of a simulation."""
    vmin = minimum_voltage_v(scenario.link)
    return [score_run(estimate=result.estimate[row], setpoint_rad=result.setpoint_rad,
                      command=result.command[row], raw_command=result.raw_command[row],
                      truth=result.truth[row], vd=result.vd[row], vmin_v=vmin,
                      sample_period_s=scenario.sample_period_s,
                      u_max=scenario.controller.u_max)
            for row in range(len(result.seeds))]


def format_table(summaries: dict[str, dict[str, tuple[float, float]]], with_std: bool) -> str:
    """A fixed-width text table, one row per controller."""
    header = ['controller'] + [title for _, title, _ in TABLE_COLUMNS]
    lines = []
    for name, summary in summaries.items():
        cells = [name]
        for key, _, fmt in TABLE_COLUMNS:
            if key not in summary:
                cells.append('n/a')
                continue
            mean, std = summary[key]
            cells.append(fmt.format(mean) + (f' ±{std:.4f}' if with_std else ''))
        lines.append(cells)
    widths = [max(len(row[i]) for row in [header, *lines]) for i in range(len(header))]
    text = ['  '.join(cell.ljust(width) for cell, width in zip(row, widths))
            for row in [header, *lines]]
    text.insert(1, '  '.join('-' * width for width in widths))
    return '\n'.join(text)


def write_outputs(out_dir: Path, rows: dict[str, list[dict[str, float]]],
                  results: dict[str, SimResult], scenario: Scenario) -> None:
    """scores.json (every seed), scores.csv and a trajectory plot of the first seed."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'scores.json').write_text(json.dumps(rows, indent=1))
    keys = sorted({key for per_seed in rows.values() for row in per_seed for key in row})
    with open(out_dir / 'scores.csv', 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['controller', 'seed', *keys])
        for name, per_seed in rows.items():
            for seed, row in zip(results[name].seeds, per_seed):
                writer.writerow([name, int(seed), *(row.get(key, '') for key in keys)])
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for name, result in results.items():
        time_s = result.time_s
        axes[0].plot(time_s, result.estimate[0, :, 1], label=name)
        axes[1].plot(time_s, result.estimate[0, :, 2], label=name)
        axes[2].plot(time_s[:-1], result.raw_command[0], label=name)
    axes[0].plot(time_s, result.setpoint_rad, 'k--', lw=0.8, label='set-point')
    for sign in (1, -1):
        axes[2].axhline(sign * scenario.controller.u_max, color='r', ls=':', lw=0.8)
    axes[0].set_ylabel('x̂2 = φ̂ [rad]')
    axes[1].set_ylabel('x̂3 [rad/step]')
    axes[2].set_ylabel('u [rad/step²]')
    axes[2].set_xlabel('time [s]')
    axes[0].legend(ncol=5, fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / 'trajectories.png', dpi=110)
    plt.close(fig)


def check_out_dir(path: Path) -> None:
    """Make sure ``--out`` is (or can be created as) a writable directory, before any run.

    Raises
    ------
    ValueError
        If it is a file, cannot be created or is not writable (names it and why).
    """
    if path.exists() and not path.is_dir():
        raise ValueError(f'--out {path}: exists and is not a directory')
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f'--out {path}: cannot create the directory: '
                         f'{error.strerror or error}') from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise ValueError(f'--out {path}: directory not writable')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='uwoc_sim', description=__doc__.split('\n')[0])
    parser.add_argument('--params', action='append', default=[], metavar='FILE',
                        help='ROS 2 params file(s) over config/paper.yaml (later wins)')
    parser.add_argument('-c', '--controller', action='append', choices=CONTROLLER_NAMES,
                        help='controller(s) to run (default: all four)')
    parser.add_argument('--seeds', type=int, default=1,
                        help='number of seeds, starting at the scenario seed')
    parser.add_argument('--steps', type=int, help='run length (default: the scenario steps)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override one parameter, e.g. controller.clip_to_u_max=true')
    parser.add_argument('--out', type=Path, help='write scores.json, scores.csv, a PNG here')
    parser.add_argument('--agent', action='append', choices=agent_pair_names(),
                        help='field world only: agent(s) of both robots (default: oracle and '
                             'frozen, on the same runs)')
    parser.add_argument('--runs', type=int,
                        help='field world only: Monte Carlo runs (default 1000)')
    parser.add_argument('--jobs', type=int, default=1,
                        help='field world only: worker processes sharing the runs (same '
                             'results as one)')
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        overrides = dict(parse_override(item) for item in args.set)
        scenario = load_scenario(args.params, overrides, overrides_source='--set')
        for flag, value in (('--seeds', args.seeds), ('--steps', args.steps),
                            ('--runs', args.runs), ('--jobs', args.jobs)):
            if value is not None and value < 1:
                raise ValueError(f'{flag} must be >= 1, got {value}')
        if args.out is not None:
            check_out_dir(args.out)
    except ValueError as error:
        print(f'uwoc_sim: {error}', file=sys.stderr)
        return 2
    field = scenario.world_model == 'field'
    wrong = (['--controller'] if field and args.controller else []) + (
        ['--seeds'] if field and args.seeds != 1 else []) + (
        ['--agent'] if not field and args.agent else []) + (
        ['--runs'] if not field and args.runs is not None else []) + (
        ['--jobs'] if not field and args.jobs != 1 else [])
    if wrong:
        use = '--agent and --runs' if field else '--controller and --seeds'
        print(f'uwoc_sim: {", ".join(wrong)} not for world.model {scenario.world_model} '
              f'(use {use})', file=sys.stderr)
        return 2
    if field:
        from uwoc_ros.analysis.field_sim import field_main

        return field_main(load_params(args.params, overrides), args.params,
                          args.agent or list(DEFAULT_FIELD_AGENTS),
                          1000 if args.runs is None else args.runs, args.steps, args.out,
                          jobs=args.jobs)
    seeds = range(scenario.seed, scenario.seed + args.seeds)
    names = args.controller or list(CONTROLLER_NAMES)
    summaries: dict[str, dict[str, tuple[float, float]]] = {}
    rows: dict[str, list[dict[str, float]]] = {}
    results: dict[str, SimResult] = {}
    for name in names:
        started = time.perf_counter()
        try:
            result = simulate(scenario, name, seeds=seeds, steps=args.steps,
                              progress=lambda k, n, name=name: print(
                                  f'\r{name}: step {k}/{n}', end='', file=sys.stderr))
        except ValueError as error:
            print(f'\r{name}: not run: {error}', file=sys.stderr)
            summaries[f'{name} (not available)'] = {}
            continue
        print(f'\r{name}: {len(seeds)} seed(s) × {result.steps} steps in '
              f'{time.perf_counter() - started:.1f} s', file=sys.stderr)
        results[name] = result
        rows[name] = score_result(result, scenario)
        summaries[name] = summarize(rows[name])
    print(f'scenario: {", ".join(args.params) or "config/paper.yaml (embedded default)"}; '
          f'{len(seeds)} seed(s); u_max = {scenario.controller.u_max}; '
          f'clip = {scenario.controller.clip_to_u_max}')
    print(format_table(summaries, with_std=len(seeds) > 1))
    if args.out and results:
        try:
            write_outputs(args.out, rows, results, scenario)
        except OSError as error:
            print(f'uwoc_sim: --out {args.out}: cannot write: {error}', file=sys.stderr)
            return 1
        print(f'wrote {args.out}/scores.json, scores.csv, trajectories.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
