"""Transmitter side of the link test: stamped pings out, echoes back, round-trip statistics.

Phase 1 (discovery): a warm-up ping every 0.1 s until the first echo arrives (or
``--discovery-timeout``). Phase 2: ``--count`` pings at ``--rate`` Hz from a timer, each a
``std_msgs/Header`` with ``frame_id = str(seq)`` and the send time as stamp. Then it waits up to
``--drain`` s for the missing echoes and prints one line ``RESULT {json}``: discovery time,
sent, received, delivery ratio, round-trip p50/p90/p99/max (ms). Exits 0 when the run completed
(statistics printed), 2 when discovery timed out. SIGINT ends it early (results so far).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

from pong_rx import qos_from_args
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import Header


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile ``q`` (0–100) of ``values``; NaN when empty."""
    if not values:
        return math.nan
    ordered = sorted(values)
    rank = max(1, math.ceil(q / 100.0 * len(ordered)))
    return ordered[rank - 1]


class Ping(Node):
    """Sends pings and times their echoes."""

    def __init__(self, qos, count: int, rate: float) -> None:
        super().__init__('uwoc_ping')
        self.count = count
        self.sent: dict[int, int] = {}
        self.rtt_ms: dict[int, float] = {}
        self.duplicates = 0
        self.warm_echoes = 0
        self.first_echo_ns: int | None = None
        self.done_sending_ns: int | None = None
        self._warm_seq = 0
        self._pub = self.create_publisher(Header, 'uwoc_ping', qos)
        self.create_subscription(Header, 'uwoc_pong', self._on_pong, qos)
        self._warm_timer = self.create_timer(0.1, self._send_warmup)
        self._timer = self.create_timer(1.0 / rate, self._send)
        self._timer.cancel()

    def _publish(self, frame_id: str) -> None:
        msg = Header()
        msg.frame_id = frame_id
        msg.stamp = self.get_clock().now().to_msg()
        self._pub.publish(msg)

    def _send_warmup(self) -> None:
        self._warm_seq += 1
        self._publish(f'w{self._warm_seq}')

    def _send(self) -> None:
        seq = len(self.sent)
        if seq >= self.count:
            self._timer.cancel()
            self.done_sending_ns = time.monotonic_ns()
            return
        self.sent[seq] = time.monotonic_ns()
        self._publish(str(seq))

    def _on_pong(self, msg: Header) -> None:
        now = time.monotonic_ns()
        if msg.frame_id.startswith('w'):
            self.warm_echoes += 1
            if self.first_echo_ns is None:
                self.first_echo_ns = now
                self._warm_timer.cancel()
                self._timer.reset()
            return
        seq = int(msg.frame_id)
        if seq in self.rtt_ms:
            self.duplicates += 1
        elif seq in self.sent:
            self.rtt_ms[seq] = (now - self.sent[seq]) / 1e6

    def finished(self) -> bool:
        """All pings sent and echoed."""
        return self.done_sending_ns is not None and len(self.rtt_ms) == self.count


def summary(node: Ping, start_ns: int, completed: bool) -> dict:
    """Statistics of a run as a JSON-able dict."""
    rtts = list(node.rtt_ms.values())
    sent = len(node.sent)
    return {
        'completed': completed,
        'discovery_s': None if node.first_echo_ns is None
        else round((node.first_echo_ns - start_ns) / 1e9, 3),
        'sent': sent, 'received': len(rtts), 'duplicates': node.duplicates,
        'delivery': round(len(rtts) / sent, 4) if sent else 0.0,
        'p50_ms': round(percentile(rtts, 50), 2), 'p90_ms': round(percentile(rtts, 90), 2),
        'p99_ms': round(percentile(rtts, 99), 2),
        'max_ms': round(max(rtts), 2) if rtts else math.nan,
        'env': {k: os.environ.get(k) for k in (
            'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
            'FASTDDS_BUILTIN_TRANSPORTS', 'FASTRTPS_DEFAULT_PROFILES_FILE')},
    }


def main(argv: list[str] | None = None) -> int:
    """Run discovery, the pings and the drain; print ``RESULT {json}``; return the status."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--count', type=int, default=200)
    parser.add_argument('--rate', type=float, default=20.0)
    parser.add_argument('--discovery-timeout', type=float, default=15.0)
    parser.add_argument('--drain', type=float, default=6.0)
    parser.add_argument('--reliability', default='reliable')
    parser.add_argument('--depth', type=int, default=10)
    args = parser.parse_args(argv)
    if args.count < 1 or args.rate <= 0:
        raise ValueError('count must be >= 1 and rate > 0')
    rclpy.init()
    start_ns = time.monotonic_ns()
    node = Ping(qos_from_args(args.reliability, args.depth), args.count, args.rate)
    status, completed = 0, False
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
            now = time.monotonic_ns()
            if node.first_echo_ns is None:
                if now - start_ns > args.discovery_timeout * 1e9:
                    status = 2
                    break
            elif node.finished():
                completed = True
                break
            elif (node.done_sending_ns is not None
                  and now - node.done_sending_ns > args.drain * 1e9):
                completed = True
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        status = 130
    finally:
        print('RESULT ' + json.dumps(summary(node, start_ns, completed)), flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
