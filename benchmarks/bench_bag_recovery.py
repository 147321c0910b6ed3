"""SIGKILL a bag writer at many random instants; recover every bag; read it with rosbags.

Each instant: a forked writer with the recorder's settings (config/graph.yaml chunk_size and
flush_interval_s) writes a 200 messages/s stream (test/bag_kill.py) and is SIGKILLed at a
uniform random time in [0, --max-kill-s] after the fork (its creation included); the bag is
recovered (``uwoc_ros.bag.recover.recover_bag``) and read by ``rosbags.rosbag2.Reader``. The
loss is the time span of the messages the writer had taken after the last one recovered.
Every fifth instant the writer is restarted on the killed bag (``append=True``: the next split
file) and killed again, so the recovery of a split bag is measured too.

Usage::

    source scripts/env.sh && python benchmarks/bench_bag_recovery.py            # 1000 instants
    python benchmarks/bench_bag_recovery.py --instants 50 --jobs 2

Prints target / measured / pass; exit status 1 if a target is not met.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
from pathlib import Path
import random
import struct
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

from bag_kill import kill_writer, lost_seconds  # noqa: E402
from rosbags.rosbag2 import Reader as RosbagsReader  # noqa: E402

from uwoc_ros.bag.recover import recover_bag  # noqa: E402

MAX_LOST_S = 0.5


def one_instant(args: tuple[int, float, float, str]) -> dict:
    """Kill, (restart and kill again,) recover, read; the figures of one instant."""
    index, kill_s, restart_kill_s, root = args
    bag = Path(root) / f'bag{index}'
    kills = [kill_writer(bag, kill_s).written]
    if restart_kill_s > 0 and kills[0]:
        kills.append(kill_writer(bag, restart_kill_s, first=kills[0][-1][0] + 1,
                                 append=True).written)
    written = [w for kill in kills for w in kill]
    if not (bag.is_dir() and any(bag.glob('*.mcap'))):
        return {'index': index, 'files': 0, 'written': len(written), 'read': 0,
                'lost_s': 0.0 if not written else float('inf'), 'error': ''}
    error, numbers, log_times = '', [], []
    try:
        recover_bag(bag)
        with RosbagsReader(bag) as reader:
            for _, timestamp, raw in reader.messages():
                numbers.append(int(struct.unpack_from('<d', raw, 4)[0]))
                log_times.append(timestamp)
    except Exception as exc:  # noqa: BLE001 - any failure of an instant is counted, not raised
        error = f'{type(exc).__name__}: {exc}'
    lost = 0.0      # the worst of the kills: what each writer had taken after its last message
    for kill in kills:
        if kill:
            ours = [t for n, t in zip(numbers, log_times) if kill[0][0] <= n <= kill[-1][0]]
            lost = max(lost, lost_seconds(kill, ours))
    ordered = numbers == sorted(numbers) and len(set(numbers)) == len(numbers)
    return {'index': index, 'files': len(list(bag.glob('*.mcap'))), 'written': len(written),
            'read': len(numbers), 'lost_s': lost, 'error': error or ('' if ordered else
                                                                     'messages out of order')}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--instants', type=int, default=1000)
    parser.add_argument('--max-kill-s', type=float, default=1.0)
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--seed', type=int, default=12)
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix='bench_bag_recovery_') as root:
        tasks = [(i, rng.uniform(0.0, args.max_kill_s),
                  rng.uniform(0.0, args.max_kill_s) if i % 5 == 4 else 0.0, root)
                 for i in range(args.instants)]
        context = multiprocessing.get_context('fork')
        with ProcessPoolExecutor(args.jobs, mp_context=context) as pool:
            results = list(pool.map(one_instant, tasks, chunksize=4))
    elapsed = time.monotonic() - started
    with_bag = [r for r in results if r['files']]
    failed = [r for r in results if r['error']]
    worst = max((r['lost_s'] for r in results), default=0.0)
    lost = sorted(r['lost_s'] for r in with_bag)
    median = lost[len(lost) // 2] if lost else 0.0
    rows = [
        ('bags recovered and read by rosbags', f'{len(with_bag)} of {len(with_bag)}',
         f'{len(with_bag) - len(failed)} of {len(with_bag)}', not failed),
        ('worst loss (s)', f'<= {MAX_LOST_S}', f'{worst:.3f} (median {median:.3f})',
         worst <= MAX_LOST_S),
    ]
    print(f'{args.instants} kill instants in [0, {args.max_kill_s}] s (seed {args.seed}), '
          f'{sum(1 for t in tasks if t[2] > 0)} with a restart, {len(with_bag)} left a bag; '
          f'{elapsed:.0f} s on {args.jobs} jobs')
    print(f'{"figure":40s} {"target":>14s} {"measured":>24s}  pass')
    for name, target, measured, ok in rows:
        print(f'{name:40s} {target:>14s} {measured:>24s}  {"yes" if ok else "NO"}')
    for r in failed[:5]:
        print(f'  instant {r["index"]}: {r["error"]}')
    return 0 if all(ok for *_, ok in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
