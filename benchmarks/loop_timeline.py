"""Per-hop timeline of the real-time loop from a bag recorded by the graph (issue 17 item 4).

Each message in the bag carries its publish time (the publisher's source timestamp, wall
clock: every node runs on this machine) and its stamp t_k. For every sample k this matches
photodiode k, estimate k and command k, and prints percentiles (p50 / p90 / p99 / max, ms) of

* ``photodiode -> estimate``: DDS delivery to the estimator, its executor wake-up, unpack,
  checks and the EKF step, packing the estimate;
* ``estimate -> command``: delivery to the controller, wake-up, the gate, the controller's
  compute (``controller/step`` ``compute_time_s``, shown on its own) and packing;
* ``photodiode -> command``: the sum; the channel's own latency (its stats: photodiode
  published → command received) minus this is the last hop (delivery to the channel).

With ``--channel-log`` (the channel's log of the run: its ``UWOC_STATS`` line lists the
slowest samples, ``latency_worst_ms``) each of those samples is split into its three hops, the
last one (command published → received by the channel) being the channel's latency minus
photodiode → command published.

Usage: ``python benchmarks/loop_timeline.py BAG [--skip 10] [--channel-log LOG]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
from pathlib import Path

import numpy as np

from uwoc_ros.bag.reader import BagReader
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import STATS_PREFIX

WANTED = ('photodiode', 'estimate', 'command', 'controller/step', 'estimator/step')


def publish_times(bag: Path) -> dict[str, dict[int, tuple[int, object]]]:
    """``{topic suffix: {stamp ns: (publish time ns, msg)}}`` of the loop's topics."""
    reader = BagReader(bag)
    raw = [(channel.topic, schema.name, record.publish_time, record.data)
           for _, channel, schema, record in reader._iter(
               lambda name: name.split('/', 2)[-1] in WANTED)]
    decoder = reader.decoder()
    out: dict[str, dict[int, tuple[int, object]]] = {key: {} for key in WANTED}
    for topic, type_name, publish_ns, data in raw:
        msg = decoder.decode(type_name, data)
        out[topic.split('/', 2)[-1]].setdefault(msgs.header_stamp_ns(msg), (publish_ns, msg))
    return out


def line(name: str, values_ms: np.ndarray) -> str:
    """One row: count, p50, p90, p99, max in ms."""
    if values_ms.size == 0:
        return f'{name:<34} (none)'
    p50, p90, p99 = np.percentile(values_ms, [50, 90, 99])
    return (f'{name:<34} n {values_ms.size:5d}  p50 {p50:6.3f}  p90 {p90:6.3f}  '
            f'p99 {p99:6.3f}  max {values_ms.max():7.3f}')


def main(argv: Sequence[str] | None = None) -> None:
    """Print the timeline."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', type=Path)
    parser.add_argument('--skip', type=int, default=10, help='first samples left out')
    parser.add_argument('--channel-log', type=Path, default=None,
                        help="the channel's log (its slowest samples, split into hops)")
    args = parser.parse_args(argv)
    t = publish_times(args.bag)
    every_sample = sorted(t['photodiode'])    # index: step k
    stamps = sorted(set(t['photodiode']) & set(t['estimate']) & set(t['command']))
    stamps = stamps[args.skip:]
    pd = np.array([t['photodiode'][s][0] for s in stamps], dtype=float)
    est = np.array([t['estimate'][s][0] for s in stamps], dtype=float)
    cmd = np.array([t['command'][s][0] for s in stamps], dtype=float)
    compute = np.array([msgs.named_values(t['controller/step'][s][1]).get('compute_time_s',
                                                                          np.nan)
                        for s in stamps if s in t['controller/step']], dtype=float)
    print(f'{len(stamps)} samples (publish times, ms)')
    print(line('photodiode -> estimate published', (est - pd) / 1e6))
    print(line('estimate -> command published', (cmd - est) / 1e6))
    print(line('  of which controller compute', compute[np.isfinite(compute)] * 1e3))
    print(line('photodiode -> command published', (cmd - pd) / 1e6))
    worst = np.argsort(cmd - pd)[-5:][::-1]
    for i in worst:
        print(f'  slow sample {i + args.skip}: pd->est {(est[i] - pd[i]) / 1e6:.3f}, '
              f'est->cmd {(cmd[i] - est[i]) / 1e6:.3f} ms')
    if args.channel_log is not None:
        print_worst(t, every_sample, args.channel_log)


def print_worst(t: dict, every_sample: list[int], channel_log: Path) -> None:
    """The channel's slowest samples (its stats), each split into its three hops (ms)."""
    stats = [json.loads(text[len(STATS_PREFIX):])
             for text in channel_log.read_text(errors='replace').splitlines()
             if text.startswith(STATS_PREFIX)]
    worst = stats[-1].get('latency_worst_ms', {}) if stats else {}
    print(f"the channel's {len(worst)} slowest samples (ms): total = pd->est + est->cmd + "
          'cmd->channel (the channel times from the end of its publish call, the hops from '
          "the publishers' source timestamps: a slow publish makes the last term negative)")
    hops = {'pd->est': [], 'est->cmd': [], 'cmd->channel': []}
    for step, total in sorted(worst.items(), key=lambda item: -item[1]):
        k = int(step)
        stamp = every_sample[k] if k < len(every_sample) else None
        if stamp is None or stamp not in t['estimate'] or stamp not in t['command']:
            print(f'  step {k}: {total:.3f} (not in the bag)')
            continue
        pd, est, cmd = (t[key][stamp][0] for key in ('photodiode', 'estimate', 'command'))
        split = ((est - pd) / 1e6, (cmd - est) / 1e6, total - (cmd - pd) / 1e6)
        for key, value in zip(hops, split):
            hops[key].append(value)
        print(f'  step {k:5d}: {total:7.3f} = {split[0]:7.3f} + {split[1]:7.3f} + '
              f'{split[2]:7.3f}')
    for key, values in hops.items():
        print(line(f'  {key} (slowest samples)', np.asarray(values)))


if __name__ == '__main__':
    main()
