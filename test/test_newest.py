"""The real-time controller's choice of estimate (uwoc_ros/nodes/newest.py), without a graph.

The graph test is test_controller_skip.py.
"""

from __future__ import annotations

from uwoc_ros.nodes.newest import LATE_PERIODS, past_deadline, take_newest

PERIOD = 100_000_000


class FakeHandle:
    """An rclpy subscription handle: a context manager whose take_message pops a queue."""

    def __init__(self, queue: list) -> None:
        self.queue = list(queue)
        self.entered = 0

    def __enter__(self):
        self.entered += 1
        return self

    def __exit__(self, *exc) -> None:
        return None

    def take_message(self, msg_type, raw):  # noqa: ARG002 - rclpy's signature
        return (self.queue.pop(0), {'info': True}) if self.queue else None


class FakeSubscription:
    """What take_newest reads of an rclpy Subscription."""

    msg_type = object
    raw = False

    def __init__(self, queue: list) -> None:
        self.handle = FakeHandle(queue)


def test_take_newest_drains_the_queue_and_counts_the_older():
    subscription = FakeSubscription(['k+1', 'k+2', 'k+3'])
    assert take_newest(subscription, 'k') == ('k+3', 3)
    assert subscription.handle.queue == [] and subscription.handle.entered == 1
    assert take_newest(subscription, 'k+4') == ('k+4', 0)     # nothing waiting: itself


def test_past_deadline_is_measured_from_the_smallest_recent_lag():
    recent = [7_000_000, 3_000_000, 40_000_000]              # ns; the reference is 3 ms
    limit = 3_000_000 + LATE_PERIODS * PERIOD
    assert not past_deadline(limit, recent, PERIOD)
    assert past_deadline(limit + 1, recent, PERIOD)
    assert not past_deadline(10 * PERIOD, [], PERIOD)         # no reference yet: answered
    # a negative lag (a clock ahead of the channel's) shifts the reference, not the rule
    assert past_deadline(-5_000_000 + LATE_PERIODS * PERIOD + 1, [-5_000_000], PERIOD)
