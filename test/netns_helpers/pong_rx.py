"""Receiver side of the link test: echo every ``uwoc_ping`` message back on ``uwoc_pong``.

Runs until SIGINT (a 0.25 s timer keeps the executor responsive to it). Prints ``PONG READY``
once its endpoints exist and ``PONG DONE <n>`` with the number of echoed messages at the end.

Usage: ``python pong_rx.py [--reliability reliable|best_effort] [--depth N (0: keep all)]``
"""

from __future__ import annotations

import argparse
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header


def qos_from_args(reliability: str, depth: int) -> QoSProfile:
    """Return the QoS of both topics: keep-last ``depth`` (0: keep all), reliable or not."""
    if depth < 0:
        raise ValueError(f'depth must be >= 0 (0: keep all), got {depth}')
    policy = {'reliable': ReliabilityPolicy.RELIABLE,
              'best_effort': ReliabilityPolicy.BEST_EFFORT}.get(reliability)
    if policy is None:
        raise ValueError(f'unknown reliability {reliability!r}')
    if depth == 0:
        return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=policy)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=policy)


class Pong(Node):
    """Echoes pings."""

    def __init__(self, qos: QoSProfile) -> None:
        super().__init__('uwoc_pong')
        self.echoed = 0
        self._pub = self.create_publisher(Header, 'uwoc_pong', qos)
        self.create_subscription(Header, 'uwoc_ping', self._on_ping, qos)
        self.create_timer(0.25, lambda: None)

    def _on_ping(self, msg: Header) -> None:
        self._pub.publish(msg)
        self.echoed += 1


def main(argv: list[str] | None = None) -> int:
    """Run the echo node until SIGINT; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--reliability', default='reliable')
    parser.add_argument('--depth', type=int, default=10)
    args = parser.parse_args(argv)
    rclpy.init()
    node = None
    try:
        node = Pong(qos_from_args(args.reliability, args.depth))
        print('PONG READY', flush=True)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            print(f'PONG DONE {node.echoed}', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
