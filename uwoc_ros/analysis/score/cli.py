"""``uwoc_score``: score one or more recorded bags (no ROS graph needed).

Usage::

    uwoc_score BAG [BAG ...] [--window 60:120] [--out DIR] [--u-max 1.5] [--vmin 1.0]
               [--recover]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import math
from pathlib import Path
import sys

from uwoc_ros.analysis.score.bag_score import score_bag
from uwoc_ros.analysis.score.table import (
    format_comparison,
    format_details,
    format_table,
    write_outputs,
)
from uwoc_ros.bag.recover import recover_bag
from uwoc_ros.params import load_scenario


def _number(check: Callable[[float], bool], what: str) -> Callable[[str], float]:
    """An argparse type: a finite float for which ``check`` holds (else a one-line error)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
        if not math.isfinite(value) or not check(value):
            raise argparse.ArgumentTypeError(f'{text!r} is not {what}')
        return value
    return parse


_POSITIVE = _number(lambda v: v > 0, 'a finite number > 0')
_NON_NEGATIVE = _number(lambda v: v >= 0, 'a finite number >= 0')


def build_parser() -> argparse.ArgumentParser:
    """The ``uwoc_score`` command line."""
    parser = argparse.ArgumentParser(
        prog='uwoc_score', description='Score one or more recorded bags (no ROS graph needed).')
    parser.add_argument('bags', nargs='+', help='bag directories (or .mcap files)')
    parser.add_argument('--window', help='START_S:END_S window for the windowed RMSE')
    parser.add_argument('--out', help='directory for scores.json, scores.csv, runs.png')
    parser.add_argument('--u-max', type=_POSITIVE, help='input bound > 0 (default: recorded, '
                        'else the configuration)')
    parser.add_argument('--vmin', type=_NON_NEGATIVE, help='Vmin in V, >= 0 (default: '
                        'transmitter/link, else the configuration link budget)')
    parser.add_argument('--sample-period', type=_POSITIVE, help='Δ in s, > 0 (default: '
                        'recorded or inferred from the stamps)')
    parser.add_argument('--recover', action='store_true', help='rewrite a bag whose recorder '
                        'was killed as a complete bag first (uwoc_bag recover, in place); '
                        'without it a cut bag is read as it is and left untouched')
    parser.add_argument('--namespace', help='pair to score in a bag holding several')
    parser.add_argument('--params-file', action='append', default=[],
                        help='fallback scenario parameters (over config/paper.yaml)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``uwoc_score``."""
    args = build_parser().parse_args(argv)
    try:
        if args.out and Path(args.out).exists() and not Path(args.out).is_dir():
            raise ValueError(f'--out {args.out} exists and is not a directory')
        scenario = load_scenario(args.params_file)
        scores = []
        for index, bag in enumerate(args.bags):
            if args.recover and Path(bag).is_dir():
                recovery = recover_bag(bag)
                if recovery.recovered:
                    print(f'recovered {bag}:\n{recovery.format()}', file=sys.stderr)
            print(f'[{index + 1}/{len(args.bags)}] scoring {bag} ...', file=sys.stderr)
            scores.append(score_bag(bag, u_max=args.u_max, vmin_v=args.vmin,
                                    window_s=args.window, sample_period_s=args.sample_period,
                                    namespace=args.namespace, scenario=scenario))
    except (ValueError, OSError) as error:
        print(f'uwoc_score: error: {error}', file=sys.stderr)
        return 2
    print(format_table(scores))
    comparison = format_comparison(scores)
    if comparison:
        print(comparison)
    for score in scores:
        print(format_details(score))
    if args.out:
        try:
            written = write_outputs(scores, args.out)
        except OSError as error:
            print(f'uwoc_score: error: --out {args.out}: {error}', file=sys.stderr)
            return 2
        for path in written:
            print(f'wrote {path}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
