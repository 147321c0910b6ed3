"""The floor of the loop's latency (issue 17 item 4): three DDS hops between three plain rclpy
processes and nothing else, next to which ``bench_loop_latency.py`` can be read.

Process ``a`` publishes a ``sensor_msgs/JointState`` (the loop's message type) every period;
``b`` forwards it to ``c``, ``c`` back to ``a``, each from a subscription callback, with the
loop topics' QoS (reliable, volatile, keep last 1000) and the nodes' executor
(``EventsExecutor``); ``a`` times publish → arrival on the steady clock, as the channel times
photodiode → command. No recorder, no node code: what is left above this floor in the loop's
figures is the nodes' own work and the recorder's share of the wake-ups.

Usage: ``python benchmarks/dds_floor.py [--samples 1000] [--period 0.1] [--domain 209]``
(after ``source scripts/env.sh``); prints p50 / p99 / max in ms, the misses (a reply after
the next sample was due) and the load.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import os
import subprocess
import sys
import time

import numpy as np

HOPS = {'a': ('floor/a', 'floor/b'), 'b': ('floor/b', 'floor/c'), 'c': ('floor/c', 'floor/a')}


def relay(role: str, samples: int, period: float) -> None:
    """One process of the ring: ``a`` sends and times, ``b`` and ``c`` forward."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node(f'floor_{role}')
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE)
    out_topic, in_topic = (HOPS[role][1], HOPS['c'][1]) if role == 'a' else HOPS[role][::-1]
    publisher = node.create_publisher(JointState, out_topic, qos)
    sent: dict[int, int] = {}
    latencies: list[int] = []

    def on_message(msg) -> None:
        if role != 'a':
            publisher.publish(msg)
            return
        k = msg.header.stamp.sec
        if k in sent:
            latencies.append(time.monotonic_ns() - sent[k])

    node.create_subscription(JointState, in_topic, on_message, qos)
    executor = EventsExecutor()
    executor.add_node(node)
    if role == 'a':
        run_sender(node, executor, publisher, sent, samples, period)
        print(json.dumps({'latencies_ns': latencies, 'sent': len(sent)}), flush=True)
    else:
        deadline = time.monotonic() + samples * period + 60.0
        try:
            while rclpy.ok() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:   # terminated by main() at the end
            pass
    rclpy.try_shutdown()


def run_sender(node, executor, publisher, sent: dict[int, int], samples: int,
               period: float) -> None:
    """Wait for the ring to be matched, then send ``samples`` messages, one per ``period``
    (a steady-clock timer, as the channel's tick)."""
    from sensor_msgs.msg import JointState

    start = time.monotonic()
    while time.monotonic() - start < 60.0 and (publisher.get_subscription_count() < 1 or
                                               node.count_publishers(HOPS['c'][1]) < 1):
        executor.spin_once(timeout_sec=0.05)
    time.sleep(2.0)   # the relays' own matches

    def tick() -> None:
        k = len(sent)
        if k >= samples:
            return
        msg = JointState(name=['vd', 'psi', 'applied'], position=[0.1, 0.2, 0.3])
        msg.header.stamp.sec = k
        publisher.publish(msg)
        sent[k] = time.monotonic_ns()

    node.create_timer(period, tick)
    end = time.monotonic() + (samples + 5) * period
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


def main(argv: Sequence[str] | None = None) -> None:
    """Start the three processes, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=1000)
    parser.add_argument('--period', type=float, default=0.1, help='s')
    parser.add_argument('--domain', type=int, default=209)
    parser.add_argument('--role', choices=sorted(HOPS), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role:
        relay(args.role, args.samples, args.period)
        return
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    command = [sys.executable, __file__, '--samples', str(args.samples), '--period',
               str(args.period), '--role']
    before = os.getloadavg()
    relays = [subprocess.Popen(command + [role], env=env) for role in ('b', 'c')]
    try:
        out = subprocess.run(command + ['a'], env=env, capture_output=True, text=True,
                             timeout=args.samples * args.period + 180.0)
    finally:
        for process in relays:
            process.terminate()
            process.wait(timeout=30)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    ms = np.asarray(result['latencies_ns'], dtype=float) / 1e6
    misses = int(np.sum(ms > args.period * 1e3)) + result['sent'] - ms.size
    print(f'3 DDS hops, {ms.size} / {result["sent"]} samples at {args.period} s: p50 '
          f'{np.percentile(ms, 50):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, max '
          f'{ms.max():.2f} ms, {misses} misses | load (1 min) {before[0]:.2f} -> '
          f'{os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
