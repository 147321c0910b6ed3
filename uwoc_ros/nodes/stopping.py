"""What a node still has queued when it is told to stop.

The graph stops its nodes as soon as the lockstep channel is done; a node behind the run (the
recorder, the transmitter's motion reports per clock tick) still holds up to
``topics.STREAM_DEPTH`` samples per topic in its readers. :func:`take_queued` runs their
callbacks before the node closes, so it loses none that reached it before the stop.
"""

from __future__ import annotations

from collections.abc import Callable
import time


def take_queued(executor, count: Callable[[], int], *, quiet_s: float, max_s: float) -> int:
    """Spin ``executor`` until ``count()`` (the messages taken so far) has not changed for
    ``quiet_s`` seconds, at most ``max_s`` seconds.

    Parameters
    ----------
    executor : rclpy.executors.Executor or None
        The node's executor (nothing is taken without one).
    count : callable
        Messages taken so far (the node's received counters).
    quiet_s, max_s : float
        Seconds without a new message that end it, and its bound (the node's
        ``topics.DRAIN_S``, which the graph runner allows for).

    Returns
    -------
    int
        How many messages were taken.
    """
    if executor is None:
        return 0
    first = last = count()
    deadline = time.monotonic() + max_s
    quiet_since = time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=min(0.05, quiet_s))
        now = count()
        if now != last:
            last, quiet_since = now, time.monotonic()
        elif time.monotonic() - quiet_since > quiet_s:
            break
    return last - first
