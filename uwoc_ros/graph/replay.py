"""``uwoc_replay``: play a recorded bag back onto its topics, or re-run the estimator offline.

Two modes:

* **publish** (needs ROS): every recorded message is published again, as the raw CDR bytes it
  was recorded as, on its topic with its recorded type, with the recorded timing divided by
  ``--rate`` (``--rate 0``: as fast as possible), optionally only ``--topics`` or one pair
  (``--namespace``). The timing of a lockstep bag is its recorded sim clock (``/clock``: the
  sample period Δ per step, what a viewer needs), else the receive times (``--timing``).
  Nodes under test then run against recorded data.
* **re-estimate** (``--reestimate``, no ROS graph): :mod:`uwoc_ros.analysis.reestimate`.

Usage::

    uwoc_replay BAG [--rate 2] [--topics estimate photodiode]
    uwoc_replay BAG --reestimate [--params FILE] [-p estimator.measurement_noise_cov_diag=[1,1]]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Collection, Sequence
import importlib
import math
from pathlib import Path
import sys
import time

import numpy as np
import yaml

from uwoc_ros.analysis.reestimate import format_reestimate, parse_assignment, reestimate_bag
from uwoc_ros.analysis.score import read
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import CLOCK, TOPICS_BY_NAME

NS_PER_S = 1_000_000_000
#: ``--timing``: the recorded sim clock, the receive times, or sim when the bag has a clock.
TIMINGS = ('auto', 'sim', 'wall')


def message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type``.

    Raises
    ------
    ValueError
        If the package or type cannot be imported.
    """
    package, _, name = type_name.replace('/msg/', '/').partition('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f'type {type_name}: cannot import {package}.msg.{name}') from error


def select_topics(bag_topics: Collection[str], wanted: Sequence[str] | None) -> list[str]:
    """Bag topics to replay: all, or those matching ``wanted`` on their last components.

    Raises
    ------
    ValueError
        If a wanted topic matches nothing (names it).
    """
    if not wanted:
        return sorted(bag_topics)
    chosen = []
    for name in wanted:
        matches = [t for t in bag_topics if t == name or read.topic_matches(t, name)]
        if not matches:
            raise ValueError(f'topic {name}: not in the bag ({", ".join(sorted(bag_topics))})')
        chosen += [m for m in matches if m not in chosen]
    return chosen


def namespace_topics(bag_topics: Collection[str], namespace: str) -> list[str]:
    """The bag topics of the pair in ``namespace`` exactly: the namespace, then a contract
    topic (``/pair1/estimate``, ``/pair1/transmitter/link``; not ``/pair1/inner/estimate``).

    Raises
    ------
    ValueError
        If the bag has no topic of that namespace (names the bag's namespaces).
    """
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    names = {name.strip('/') for name in TOPICS_BY_NAME}
    own = sorted(t for t in bag_topics if t.startswith(prefix + '/')
                 and t[len(prefix) + 1:] in names)
    if not own:
        found = sorted({t[:-len(name) - 1] or '/' for t in bag_topics for name in names
                        if t.endswith('/' + name)})
        raise ValueError(f'--namespace {namespace}: no topic of that pair in the bag '
                         f'(namespaces: {", ".join(found) or "none"})')
    return own


def check_rate(rate: float) -> float:
    """``--rate``: a finite speed-up >= 0 (0: as fast as possible).

    Raises
    ------
    ValueError
        For a negative or non-finite rate.
    """
    if not math.isfinite(rate) or rate < 0:
        raise ValueError(f'--rate must be a finite number >= 0, got {rate}')
    return rate


def replay_schedule(log_times_ns: Sequence[int], rate: float) -> np.ndarray:
    """Wall-clock offset (s) of each message from the first: Δt / rate (0 when rate is 0)."""
    times = np.asarray(log_times_ns, dtype=np.int64)
    check_rate(rate)
    if rate == 0 or times.size == 0:
        return np.zeros(times.size)
    return (times - times[0]) / NS_PER_S / rate


def sim_clock_times(log_times_ns: Sequence[int], clock_log_ns: Sequence[int],
                    clock_ns: Sequence[int]) -> np.ndarray:
    """The recorded sim time of each message: the ``/clock`` value last received before it
    (the first clock value for messages before it), never decreasing (ns)."""
    times = np.asarray(log_times_ns, dtype=np.int64)
    clock_log = np.asarray(clock_log_ns, dtype=np.int64)
    clock = np.maximum.accumulate(np.asarray(clock_ns, dtype=np.int64))
    index = np.clip(np.searchsorted(clock_log, times, side='right') - 1, 0, None)
    return clock[index]


def clock_topic(bag_topics: Collection[str], types: dict[str, str]) -> str | None:
    """The bag's ``/clock`` (lockstep: the channel's sim time), None without one.

    Raises
    ------
    ValueError
        If the chosen topics hold several clocks (several pairs: choose one with
        ``--namespace``).
    """
    clocks = sorted(t for t in bag_topics if types[t] == CLOCK.type_name)
    if len(clocks) > 1:
        raise ValueError(f'several clocks in the bag ({", ".join(clocks)}): choose a pair '
                         'with --namespace, or --timing wall')
    return clocks[0] if clocks else None


def is_latched(offered_qos_profiles: str) -> bool:
    """Whether every recorded publisher of a topic offered transient-local durability."""
    try:
        profiles = yaml.safe_load(offered_qos_profiles or '[]') or []
    except yaml.YAMLError:
        return False
    return bool(profiles) and all(isinstance(p, dict) and p.get('durability') ==
                                  'transient_local' for p in profiles)


def replay_qos(offered_qos_profiles: str):
    """Reliable, depth 100; transient-local when the recorded publishers were (latched)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL
                      if is_latched(offered_qos_profiles) else DurabilityPolicy.VOLATILE)


def remap_topic(topic: str, remaps: Sequence[tuple[str, str]]) -> str:
    """Apply the first matching ``(from_prefix, to_prefix)`` to a topic name."""
    for old, new in remaps:
        old = '/' + old.strip('/')
        if topic == old or topic.startswith(old + '/'):
            return '/' + (new.strip('/') + topic[len(old):]).strip('/')
    return topic


def parse_remap(text: str) -> tuple[str, str]:
    """``FROM:=TO`` (topic prefixes).

    Raises
    ------
    ValueError
        Without ``:=``.
    """
    old, sep, new = text.partition(':=')
    if not sep or not old:
        raise ValueError(f'--remap {text!r}: expected FROM:=TO')
    return old, new


def message_schedule(path: str | Path, messages: Sequence, rate: float, timing: str,
                     topics: Collection[str], types: dict[str, str]) -> np.ndarray:
    """Wall-clock offset (s) of each message: by the recorded sim clock (``sim``; ``auto``
    with a ``/clock`` in the bag, i.e. lockstep) or by the receive times (``wall``).

    Raises
    ------
    ValueError
        For an unknown timing, ``sim`` without a clock, several clocks.
    """
    if timing not in TIMINGS:
        raise ValueError(f'--timing {timing!r}: one of {", ".join(TIMINGS)}')
    log_times = [m.log_time_ns for m in messages]
    clock = clock_topic(topics, types) if timing != 'wall' else None
    if timing == 'sim' and clock is None:
        raise ValueError(f'{path}: --timing sim needs a /clock topic (a lockstep bag)')
    if clock is None:
        return replay_schedule(log_times, rate)
    from uwoc_ros.bag.reader import read_bag

    ticks = [(m.log_time_ns, msgs.unpack_clock(m.msg)) for m in read_bag(path, [clock])]
    if not ticks:
        raise ValueError(f'{path}: {clock} has no messages; use --timing wall')
    clock_log, clock_ns = zip(*ticks)
    return replay_schedule(sim_clock_times(log_times, clock_log, clock_ns), rate)


def publish_bag(path: str | Path, *, rate: float = 1.0, topics: Sequence[str] | None = None,
                wait_for_subscribers_s: float = 0.0, node_name: str = 'uwoc_replay',
                remaps: Sequence[tuple[str, str]] = (),
                progress: Callable[[int, int], None] | None = None,
                namespace: str | None = None, timing: str = 'auto') -> int:
    """Publish a bag's messages (raw CDR) with their recorded types and timing; needs rclpy.

    Only the pair in ``namespace`` (exactly) when given. ``timing``: see
    :func:`message_schedule`.

    Returns the number of messages published.

    Raises
    ------
    ValueError
        For a bad rate or timing, a namespace or topic not in the bag, no messages.
    """
    import rclpy

    from uwoc_ros.bag.reader import BagReader, bag_info

    info = bag_info(path)
    check_rate(rate)
    available = namespace_topics(info.topics, namespace) if namespace else info.topics
    chosen = select_topics(available, topics)
    messages = list(BagReader(path).read_raw(chosen))
    if not messages:
        raise ValueError(f'{path}: no messages to publish (topics {", ".join(chosen) or "none"})')
    schedule = message_schedule(path, messages, rate, timing, available,
                                {t: info.topics[t].type_name for t in available})
    rclpy.init()
    try:
        node = rclpy.create_node(node_name)
        publishers = {t: node.create_publisher(
            message_class(info.topics[t].type_name), remap_topic(t, remaps),
            replay_qos(info.topics[t].offered_qos_profiles)) for t in chosen}
        deadline = time.monotonic() + wait_for_subscribers_s
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() for p in publishers.values()):
            time.sleep(0.02)
        started = time.monotonic()
        report_every = max(1, len(messages) // 10)
        for index, (message, offset) in enumerate(zip(messages, schedule)):
            delay = started + offset - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publishers[message.topic].publish(message.data)
            if progress is not None and ((index + 1) % report_every == 0):
                progress(index + 1, len(messages))
        time.sleep(0.2)  # let reliable writers deliver the tail
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return len(messages)


def build_parser() -> argparse.ArgumentParser:
    """The ``uwoc_replay`` command line."""
    parser = argparse.ArgumentParser(prog='uwoc_replay', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', help='bag directory (or .mcap file)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='speed-up of the recorded timing (0: as fast as possible)')
    parser.add_argument('--timing', choices=TIMINGS, default='auto',
                        help='recorded timing to replay: sim = the recorded /clock (the '
                        'simulated sample period, e.g. 0.1 s per step); wall = the receive '
                        'times of the recording; auto (default) = sim for a lockstep bag (it '
                        'has a /clock), else wall')
    parser.add_argument('--topics', nargs='+', help='replay only these (last components)')
    parser.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                        help='publish topics under FROM on TO instead (e.g. /pair1:=/replay)')
    parser.add_argument('--wait-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds for a subscriber on every topic')
    parser.add_argument('--reestimate', action='store_true',
                        help='re-run the EKF offline on the recorded data and score it')
    parser.add_argument('--params', action='append', default=[], metavar='FILE',
                        help='params file(s) over config/paper.yaml (re-estimation)')
    parser.add_argument('-p', dest='assignments', action='append', default=[],
                        metavar='NAME=VALUE', help='parameter override (re-estimation)')
    parser.add_argument('--window', help='START_S:END_S window for the windowed RMSE')
    parser.add_argument('--namespace', help='the pair to replay (or re-estimate) in a bag '
                        'holding several: its topics only, matched exactly')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``uwoc_replay``."""
    args = build_parser().parse_args(argv)
    try:
        if args.reestimate:
            overrides = dict(parse_assignment(a) for a in args.assignments)
            print(f're-estimating {args.bag} ...', file=sys.stderr)
            report = reestimate_bag(args.bag, args.params, overrides, namespace=args.namespace,
                                    window_s=args.window)
            if report['truncated']:
                print('note: the bag is truncated; re-estimated up to its end', file=sys.stderr)
            print(format_reestimate(report))
            return 0
        if args.assignments or args.params:
            raise ValueError('--params / -p apply to --reestimate only')

        def progress(done: int, total: int) -> None:
            print(f'  published {done}/{total}', file=sys.stderr)

        count = publish_bag(args.bag, rate=args.rate, topics=args.topics,
                            wait_for_subscribers_s=args.wait_subscribers,
                            remaps=[parse_remap(r) for r in args.remap], progress=progress,
                            namespace=args.namespace, timing=args.timing)
        print(f'published {count} messages from {args.bag}', file=sys.stderr)
    except ValueError as error:
        print(f'uwoc_replay: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
