"""``uwoc_reproduce``: reproduce the paper's Tables II–IV, Fig. 3–6 and text claims; write
docs/reproduction.md.

Everything is regenerated from nothing with the in-process simulator (batched over seeds, a
process pool over (controller, w)) and scored by :func:`uwoc_ros.core.scoring.score_run`; the
ROS graph is cross-checked on one seed per controller when its runner is available (run as
``uwoc_graph``, the bag it records scored by :mod:`uwoc_ros.analysis.score`). The
interpretation held to is ``docs/interpretation.md``.

Usage::

    uwoc_reproduce [--seeds 100] [--steps 1200] [--jobs 2] [--out runs/reproduce | --docs]
                   [--no-graph]

The report and figures go to ``runs/reproduce/`` (untracked) unless ``--docs`` is given, which
rewrites the tracked ``docs/reproduction.md`` and ``docs/figures/``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import os
from pathlib import Path
import sys
import time

from uwoc_ros.analysis.reproduce.cells import (
    CONTROLLERS,
    LABELS,
    NOISE_LEVELS,
    ROW_ORDER,
    run_cells,
    table_rows,
)
from uwoc_ros.analysis.reproduce.claims import evaluate_claims, format_claims_text
from uwoc_ros.analysis.reproduce.graph_check import GraphCheck, run_graph_checks
from uwoc_ros.analysis.reproduce.report import (
    build_report,
    format_tables_text,
    mpc_settings_text,
    write_figures,
)
from uwoc_ros.params import load_scenario

#: Where a run writes its report and figures unless ``--docs`` asks for the tracked ones.
DEFAULT_OUT = Path('runs') / 'reproduce'


def build_parser() -> argparse.ArgumentParser:
    """The ``uwoc_reproduce`` command line."""
    parser = argparse.ArgumentParser(prog='uwoc_reproduce',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=100, help='seeds per table cell')
    parser.add_argument('--steps', type=int, default=1200, help='steps per run')
    parser.add_argument('--setpoint-seeds', type=int, default=20,
                        help='seeds of the set-point-change runs (Fig. 5)')
    parser.add_argument('--setpoint-change', type=float, default=5.0,
                        help='x2 set-point after mid-run (rad), Fig. 5')
    parser.add_argument('--jobs', type=int, default=2, help='worker processes')
    parser.add_argument('--controllers', nargs='+', default=list(ROW_ORDER),
                        choices=ROW_ORDER, help='rows of the tables (lqr_clipped: reference)')
    parser.add_argument('--noise', nargs='+', type=float, default=list(NOISE_LEVELS),
                        help='process-noise std levels w')
    parser.add_argument('--params-file', action='append', default=[],
                        help='scenario over config/paper.yaml')
    parser.add_argument('--out', default=str(DEFAULT_OUT),
                        help='where reproduction.md and figures/ go (default: '
                        f'{DEFAULT_OUT}, untracked)')
    parser.add_argument('--docs', nargs='?', const='docs', default=None, metavar='DIR',
                        help='write the tracked report instead: docs/reproduction.md and '
                        'docs/figures/ (or DIR)')
    parser.add_argument('--no-graph', action='store_true', help='skip the ROS graph check')
    parser.add_argument('--graph-steps', type=int, default=1200)
    parser.add_argument('--domain-id', type=int, default=67,
                        help='private ROS_DOMAIN_ID of the graph check')
    parser.add_argument('--work-dir', default=None,
                        help='bags and logs of the graph check (default $ROS_HOME/reproduce)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``uwoc_reproduce``."""
    args = build_parser().parse_args(argv)
    started = time.perf_counter()

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        base = load_scenario(args.params_file)
    except ValueError as error:
        print(f'uwoc_reproduce: error: {error}', file=sys.stderr)
        return 2
    progress(f'simulating {len(args.controllers)} controllers × {len(args.noise)} noise levels '
             f'× {args.seeds} seeds × {args.steps} steps on {args.jobs} processes ...')
    cells = run_cells(args.params_file, args.seeds, args.steps, args.setpoint_seeds,
                      args.setpoint_change, args.jobs, args.controllers, args.noise, progress)
    simulated_s = time.perf_counter() - started
    rows = table_rows(cells)
    claims = evaluate_claims(cells, base.controller.u_max, base.sample_period_s)
    docs_dir = Path(args.docs if args.docs is not None else args.out)
    figures = write_figures(cells, rows, docs_dir / 'figures', base.sample_period_s,
                            base.controller.u_max)
    graph_started = time.perf_counter()
    if args.no_graph:
        graph_checks = [GraphCheck(c, 'skipped (--no-graph)') for c in args.controllers
                        if c in CONTROLLERS]
    else:
        progress('ROS graph cross-check ...')
        graph_checks = run_graph_checks(args.params_file,
                                        [c for c in args.controllers if c in CONTROLLERS],
                                        args.graph_steps,
                                        Path(args.work_dir or Path(os.environ.get(
                                            'ROS_HOME', '.ros')) / 'reproduce'),
                                        args.domain_id, progress)
    total_s = time.perf_counter() - started
    timing = (f'Simulation and scoring took {simulated_s:.0f} s, the graph check '
              f'{time.perf_counter() - graph_started:.0f} s, {total_s:.0f} s in all.')
    print(format_tables_text(rows))
    print('Claims of the text:')
    print(format_claims_text(claims))
    print('Graph cross-check:')
    for check in graph_checks:
        line = f'  {LABELS.get(check.controller, check.controller)}: {check.status}'
        if check.graph:
            line += (f'; x̂2 RMSE graph {check.graph["tracking_rmse_x2"]:.6f} vs in-process '
                     f'{check.in_process["tracking_rmse_x2"]:.6f}, x̂3 '
                     f'{check.graph["tracking_rmse_x3"]:.6f} vs '
                     f'{check.in_process["tracking_rmse_x3"]:.6f}, max |x̂_graph − x̂_sim| = '
                     f'{check.max_abs_difference:.3g}')
        print(line)
    print(timing)
    argv_text = ' '.join(argv if argv is not None else sys.argv[1:]) or '(defaults)'
    report = build_report(rows=rows, claims=claims, cells=cells, graph_checks=graph_checks,
                          figures=figures, args_text=argv_text, timing=timing,
                          sample_period_s=base.sample_period_s, docs_dir=docs_dir,
                          mpc_text=mpc_settings_text(base))
    docs_dir.mkdir(parents=True, exist_ok=True)
    (docs_dir / 'reproduction.md').write_text(report)
    progress(f'wrote {docs_dir / "reproduction.md"} and {len(figures)} figures')
    return 0


if __name__ == '__main__':
    sys.exit(main())
