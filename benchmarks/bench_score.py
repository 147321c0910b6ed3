"""Time the bag scorer on a synthetic 1-hour bag (10 Hz, 36 000 steps, the graph's topics).

The bag is an in-process LQR run written by ``uwoc_ros.graph.sim_bag.write_simulation_bag``
(clock, truth, photodiode, transmitter/motion, estimate, command, set-point, transmitter/link,
the per-step typed topics and /diagnostics once per second of the run). The scorer reads it
through the one decoder of the package (rosbags' CDR deserialiser, ``uwoc_ros.bag.decode``) and the
contract's unpack functions. Its time is compared with what it is made of and with an
independent decoder in the same run: reading the raw records only, decoding every message
with the package's decoder (``uwoc_ros.bag.reader.read_bag``), decoding every message with
``mcap_ros2``.

Usage: ``python benchmarks/bench_score.py [--steps 36000] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time


def _mcap_ros2_decode(bag: Path) -> int:
    from mcap_ros2.decoder import DecoderFactory

    from uwoc_ros.bag.reader import BagReader

    factory, count = DecoderFactory(), 0
    for _, channel, schema, message in BagReader(bag)._iter(None):
        factory.decoder_for(channel.message_encoding, schema)(message.data)
        count += 1
    return count


def main(argv: list[str] | None = None) -> int:
    """Write the bag, time the scorer and the baselines, print the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=36_000)
    parser.add_argument('--keep', help='write the bag here and keep it')
    parser.add_argument('--skip-baselines', action='store_true')
    parser.add_argument('--repeat', type=int, default=3, help='scorer runs (best is kept)')
    args = parser.parse_args(argv)

    from uwoc_ros.analysis.score.bag_score import score_bag
    from uwoc_ros.bag.reader import read_bag, read_raw
    from uwoc_ros.core.sim import simulate
    from uwoc_ros.graph.sim_bag import write_simulation_bag
    from uwoc_ros.params import load_scenario

    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='bench_score_'))
    bag = work / 'one_hour'
    if bag.exists():
        shutil.rmtree(bag)
    scenario = load_scenario().with_overrides(steps=args.steps)
    started = time.perf_counter()
    result = simulate(scenario, 'lqr', seeds=[0])
    write_simulation_bag(bag, result, scenario,
                         on_step=lambda k: k % 6000 == 0 and print(
                             f'  writing step {k}/{args.steps}', file=sys.stderr))
    size_mb = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
    print(f'wrote {bag} ({size_mb:.0f} MB) in {time.perf_counter() - started:.1f} s',
          file=sys.stderr)

    walls, cpus = [], []
    for _ in range(args.repeat):
        started, started_cpu = time.perf_counter(), time.process_time()
        score = score_bag(bag)
        walls.append(time.perf_counter() - started)
        cpus.append(time.process_time() - started_cpu)
    scorer_s = min(walls)
    print(f'scorer: best of {args.repeat}: {scorer_s:.2f} s wall, {min(cpus):.2f} s CPU for '
          f'{args.steps} steps, {score.figures["steps"]:.0f} scored (tracking RMSE x̂2 '
          f'{score.figures["tracking_rmse_x2"]:.4f}); target < 5 s: '
          f'{"ok" if scorer_s < 5 else "TOO SLOW"} (load average '
          f'{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)')
    if not args.skip_baselines:
        for label, count_messages in (
                ('raw records only (no decoding)', lambda: sum(1 for _ in read_raw(bag))),
                ('decode every message (rosbags, the package decoder)',
                 lambda: sum(1 for _ in read_bag(bag))),
                ('decode every message (mcap_ros2)', lambda: _mcap_ros2_decode(bag))):
            started = time.perf_counter()
            count = count_messages()
            elapsed = time.perf_counter() - started
            print(f'baseline {label}: {count} messages in {elapsed:.2f} s '
                  f'({elapsed / scorer_s:.2f} × the scorer)')
    if not args.keep:
        shutil.rmtree(work)
    return 0


if __name__ == '__main__':
    sys.exit(main())
