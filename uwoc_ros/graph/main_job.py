"""``uwoc_main``: the main job. The paper scenario through the ROS graph, once per controller.

Each controller runs as a full lockstep graph (transmitter, channel, estimator, controller,
recorder as separate processes, :mod:`uwoc_ros.graph.runner`), records a bag under
``runs/<date>/<controller>``, and the score table is read back from the bags
(:mod:`uwoc_ros.analysis.score`). A last column checks every run against the in-process
simulator: the graph reproduces it to 1e-9. ``--in-process`` skips the graph and prints the
simulator's table (``uwoc_sim``).

After the paper's table come the field scenario's (``config/field.yaml``, issues 14 and 16):
first every controller pair that applies to it (oracle, frozen, our scanning EKF closed by
the MPC, LQR, PID and P) through the two-robot lockstep graph, one run of
``--field-graph-steps`` samples each (0: none), in this process, a bag per pair under
``runs/<date>/field/<pair>``, the table scored from the bags with two rows against the
in-process loop on the same run (:mod:`uwoc_ros.graph.field_check`); then the in-process
Monte Carlo of the oracle (fed the true pointing error: the availability ceiling) and frozen
gimbals, ``--field-runs`` runs (0: none).

The ROS domain is ``ROS_DOMAIN_ID`` (as for every node); discovery stays on localhost unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise. The pair's namespace carries the process id
(``/uwoc_<pid>``), so two main jobs on one host and domain do not exchange messages.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from datetime import datetime
import os
from pathlib import Path
import sys
import time

import numpy as np

from uwoc_ros.core.schema import CONTROLLER_NAMES
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.units import round_trip_state
from uwoc_ros.graph.field_check import MAIN_JOB_GRAPH_STEPS
from uwoc_ros.params import load_scenario

#: Runs of the field table (6.5 s of CPU on this machine; docs/field.md has 1000).
FIELD_RUNS = 200


def graph_matches_simulator(arrays, scenario, controller: str) -> float:
    """Largest |x̂_graph − x̂_sim| over the recorded steps (NaN when nothing to compare).

    The bag holds x̂ in SI units; the simulator's x̂ is compared as the same topic carries it
    (:func:`~uwoc_ros.core.units.round_trip_state`), so equal runs differ by exactly 0."""
    reference = round_trip_state(simulate(scenario, controller, seeds=[scenario.seed]).estimate[0],
                                 scenario.sample_period_s)
    recorded = np.asarray(arrays.estimate, dtype=float)
    samples = min(len(recorded), len(reference))
    if samples == 0:
        return float('nan')
    return float(np.nanmax(np.abs(recorded[:samples] - reference[:samples])))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='uwoc_main', description=__doc__.split('\n')[0])
    parser.add_argument('-c', '--controller', action='append', choices=CONTROLLER_NAMES,
                        help='controller(s) to run (default: all four)')
    parser.add_argument('--params', action='append', default=[], metavar='FILE',
                        help='ROS 2 params file(s) over config/paper.yaml')
    parser.add_argument('--runs-dir', type=Path, default=Path('runs'),
                        help='bags go to RUNS_DIR/<date>/<controller> (default: runs)')
    parser.add_argument('--timeout', type=float, default=600.0,
                        help='wall-clock limit of one graph run in seconds')
    parser.add_argument('--in-process', action='store_true',
                        help='run the in-process simulator instead of the ROS graph')
    parser.add_argument('--field-runs', type=int, default=FIELD_RUNS, metavar='N',
                        help='runs of the field table after the paper table (config/field.yaml '
                        f'in-process, oracle and frozen; default {FIELD_RUNS}; 0: no field '
                        'table)')
    parser.add_argument('--field-graph-steps', type=int, default=MAIN_JOB_GRAPH_STEPS,
                        metavar='N', help='samples of the one field graph run per controller '
                        f'pair, its table from the bags (default {MAIN_JOB_GRAPH_STEPS}; 0: '
                        'none; not with --in-process)')
    return parser


def print_field_graph_table(steps: int, run_dir: Path) -> list[str]:
    """Print the field table from the bags of the two-robot graph
    (:func:`~uwoc_ros.graph.field_check.graph_field_table`); its failures."""
    if steps == 0:
        return []
    from uwoc_ros.graph.field_check import graph_field_table
    from uwoc_ros.params import config_dir

    started = time.perf_counter()
    table, failures = graph_field_table(config_dir() / 'field.yaml', run_dir / 'field', steps)
    if table:
        print()
        print(table)
    print(f'    field graph table: {time.perf_counter() - started:.1f} s wall', file=sys.stderr)
    return failures


def print_field_table(runs: int) -> int:
    """Print the field scenario's table (:func:`main_job_field_table`); an exit code."""
    if runs == 0:
        return 0
    from uwoc_ros.analysis.field_sim import main_job_field_table
    from uwoc_ros.params import config_dir

    try:
        table = main_job_field_table(config_dir() / 'field.yaml', runs)
    except ValueError as error:
        print(f'uwoc_main: {error}', file=sys.stderr)
        return 2
    print()
    print(table)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    names = args.controller or list(CONTROLLER_NAMES)
    for option, value in (('--field-runs', args.field_runs),
                          ('--field-graph-steps', args.field_graph_steps)):
        if value < 0:
            print(f'uwoc_main: {option} must be >= 0, got {value}', file=sys.stderr)
            return 2
    if args.in_process:
        from uwoc_ros.analysis import sim_cli

        code = sim_cli.main([*(f'--params={p}' for p in args.params),
                             *(f'--controller={n}' for n in names)])
        return code or print_field_table(args.field_runs)
    from uwoc_ros.analysis.score.bag_score import score_bag
    from uwoc_ros.analysis.score.table import format_table, write_outputs
    from uwoc_ros.graph.runner import run_graph

    try:
        scenario = load_scenario(args.params)
    except ValueError as error:
        print(f'uwoc_main: {error}', file=sys.stderr)
        return 2
    params = [str(Path(p).resolve()) for p in args.params]
    run_dir = (args.runs_dir / f'{datetime.now():%Y%m%d_%H%M%S}').resolve()
    scores, failures, matches = [], [], {}
    # a namespace of this run: two main jobs on one host and ROS domain must not meet
    namespace = f'/uwoc_{os.getpid()}'
    for index, name in enumerate(names):
        bag_dir = run_dir / name
        print(f'[{index + 1}/{len(names)}] {name}: lockstep graph, {scenario.steps} steps ...',
              file=sys.stderr)
        started = time.perf_counter()
        outcome = run_graph(timeout=args.timeout, namespace=namespace, params=params,
                            mode='lockstep', controller=name, bag_dir=bag_dir,
                            log_dir=run_dir / f'{name}_logs')
        wall_s = time.perf_counter() - started
        if not outcome.ok:
            failures.append(f'{name}: node exit codes {outcome.exit_codes}, logs in '
                            f'{outcome.log_dir}')
        try:
            score = score_bag(bag_dir, scenario=scenario)
        except ValueError as error:
            failures.append(f'{name}: {error}')
            continue
        scores.append(score)
        matches[name] = graph_matches_simulator(score.arrays, scenario, name)
        print(f'    {wall_s:.1f} s wall ({scenario.steps / wall_s:.0f} steps/s), bag {bag_dir}',
              file=sys.stderr)
    if scores:
        print(f'scenario: {", ".join(args.params) or "config/paper.yaml (embedded default)"}, '
              f'seed {scenario.seed}, {scenario.steps} steps, lockstep ROS graph')
        print(format_table(scores))
        print('graph vs in-process simulator, max |x̂_graph − x̂_sim|: ' + ', '.join(
            f'{name} {value:.1e}' for name, value in matches.items()))
        written = write_outputs(scores, run_dir)
        print('bags and scores: ' + str(run_dir) + ' (' + ', '.join(p.name for p in written)
              + ')')
    if scores:
        failures += print_field_graph_table(args.field_graph_steps, run_dir)
    field_code = print_field_table(args.field_runs) if scores else 0
    for failure in failures:
        print(f'uwoc_main: {failure}', file=sys.stderr)
    return 1 if failures or not scores else field_code


if __name__ == '__main__':
    sys.exit(main())
