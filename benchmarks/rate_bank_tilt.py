"""The rate bank against a LOS turning in *tilt* (issue 16): both robots rolled by 90 deg, so
field.yaml's ``los_turn`` circle turns the LOS in each robot's tilt (checked here with the
truth: the oracle's gimbal moves in tilt, not in pan).

``python benchmarks/rate_bank_tilt.py --runs 10 --steps 150 --rates 0,2 --pairs scanning_lqr``
prints, per LOS rate and pair, robot A's mean / p95 pointing error over the last 20 % (scan
included), the both-ways availability over the run and the runs held (robot A's mean error
over the last 20 % under ``scoring.error_threshold_rad``), with the bank as configured
(``field.estimator.rate_bank.*``) and, with ``--without-bank``, also with it off. Fading off,
10 deg starts (field.yaml's), 150 samples keep the tilt within its +-90 deg joint limits up to
5 deg/s (75 deg). ``--axis pan`` keeps the robots upright (field.yaml's pan turn; e.g.
``--axis pan --runs 20 --steps 600 --rates 5`` for the sweep's runs held at 5 deg/s);
``--first N`` starts at run N (runs N..N+runs-1).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))                  # this tree, not an installed copy

from uwoc_ros.core.control.agent_pairs import make_agent_pair  # noqa: E402
from uwoc_ros.core.field_loop import run_field  # noqa: E402
from uwoc_ros.core.field_scoring import score_field  # noqa: E402
from uwoc_ros.core.world.field_schema import field_config_from_params  # noqa: E402
from uwoc_ros.params import load_params  # noqa: E402

FIELD = ROOT / 'config' / 'field.yaml'
ROLL = math.pi / 2


def tilt_overrides(rate_deg_s: float, axis: str = 'tilt') -> dict:
    """field.yaml keys for a LOS turning at ``rate_deg_s`` in tilt (or pan), fading off."""
    over = {'field.robot_b.motion.kind': 'los_turn',
            'field.robot_b.motion.rate_rad_per_s': math.radians(rate_deg_s),
            'field.fading.enabled': False}
    if axis == 'tilt':
        over['field.robot_a.motion.attitude_rpy_rad'] = [ROLL, 0.0, 0.0]
        over['field.robot_b.motion.attitude_rpy_rad'] = [ROLL, 0.0, math.pi]
    return over


def run(pair: str, rate_deg_s: float, runs: int, steps: int, axis: str, extra: dict,
        first: int = 0):
    """One pair on ``runs`` runs; returns the score and the record."""
    over = tilt_overrides(rate_deg_s, axis)
    over.update(extra)
    config = field_config_from_params(load_params([FIELD], over), str(FIELD))
    agents = make_agent_pair(pair, config)
    record = run_field(config, agents, range(first, first + runs), steps=steps)
    score = score_field(record, config.scoring)
    final = int(round((1 - config.scoring.final_fraction) * steps))
    error = record.pointing_error_rad[final:, 0].mean(axis=0)
    score['held'] = int(np.sum(error < config.scoring.error_threshold_rad))
    return score, record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=10)
    parser.add_argument('--steps', type=int, default=150)
    parser.add_argument('--first', type=int, default=0, help='first run index')
    parser.add_argument('--rates', default='0,2')
    parser.add_argument('--pairs', default='scanning_lqr')
    parser.add_argument('--axis', choices=('tilt', 'pan'), default='tilt')
    parser.add_argument('--without-bank', action='store_true',
                        help='also run with the bank off (field.estimator.rate_bank.enabled)')
    args = parser.parse_args(argv)
    rates = [float(r) for r in args.rates.split(',')]
    pairs = args.pairs.split(',')
    variants = [('bank', {})]
    if args.without_bank:
        variants.append(('no bank', {'field.estimator.rate_bank.enabled': False}))
    rows = []
    start = time.monotonic()
    total = len(rates) * len(pairs) * len(variants)
    for rate in rates:
        for pair in pairs:
            for name, extra in variants:
                score, record = run(pair, rate, args.runs, args.steps, args.axis, extra,
                                    args.first)
                rows.append((rate, pair, name, score))
                print(f'[{len(rows)}/{total}] {rate:g} deg/s {pair} {name}: '
                      f'{time.monotonic() - start:.0f} s', file=sys.stderr, flush=True)
    # the truth: the oracle's gimbal turns on the axis asked for
    _, record = run('oracle', max(rates), 1, args.steps, args.axis, {})
    settled = min(20, args.steps)            # after the oracle's first correction
    travel = np.degrees(np.abs(record.gimbal_angle_rad[-1, 0, 0]
                               - record.gimbal_angle_rad[settled, 0, 0]))
    print(f'LOS turning in {args.axis}, {args.runs} runs x {args.steps} samples, fading off; '
          f'oracle gimbal A travel from sample 20 at {max(rates):g} deg/s: '
          f'pan {travel[0]:.1f} deg, tilt {travel[1]:.1f} deg')
    print('| LOS rate | pair | bank | error A mean / p95 [deg] | both ways (run) | held |')
    print('|---|---|---|---|---|---|')
    for rate, pair, name, s in rows:
        print(f'| {rate:g} deg/s | {pair} | {name} | {s["error_a_mean_deg"]:.3f} / '
              f'{s["error_a_p95_deg"]:.3f} | {100 * s["availability_both"]:.1f} % | '
              f'{s["held"]} of {args.runs} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
