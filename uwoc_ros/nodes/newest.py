"""Real time: answer the newest estimate, not a backlog (issue 17 item 4, overload collapse).

A real-time controller that falls behind (a starved CPU, a slow solve) used to work through
its subscription's queue (``keep_last 1000``) in order: every later command answered an older
estimate than the channel was waiting for, so the loop never caught up once it was behind.
Here, in the estimate callback:

* **superseded**: every estimate already waiting in the subscription's queue is taken at
  once (:func:`take_newest`); only the newest is answered, the others are counted as
  superseded (their commands could only be late: the channel applies the command of the
  sample it is at);
* **late**: an estimate whose command can no longer be on time is not answered either
  (:func:`past_deadline`): on the channel's time line, the arrival lag of an estimate (wall
  clock at arrival minus its stamp) is at least the channel's phase plus the pipeline's
  delay, so an estimate that arrives more than a sample period after the smallest recent lag
  arrived after the channel's next tick, the command's deadline. One more period is allowed
  for a channel whose tick is itself late (a starved process: a command that arrives before
  the late tick still counts; measured under load 12, an estimate 127 ms behind, skipped
  with a one-period rule, left its sample a miss).

Neither applies in lockstep (one estimate in flight, each one drives a step) nor to
intra-process delivery (single-process mode); a skipped estimate's sample is a deadline miss
in the channel's figures only if no command arrives in time, which is the channel's own rule.
"""

from __future__ import annotations

from collections.abc import Iterable


def take_newest(subscription, msg) -> tuple[object, int]:
    """The newest of ``msg`` and the messages already waiting in ``subscription``'s queue.

    The waiting ones are taken from the rclpy subscription's handle, as rclpy's executors
    take them (the executor finds nothing to take for them afterwards, which both executors
    handle: measured with the events and the single-threaded executor).

    Returns
    -------
    (message, skipped)
        The newest message and how many older ones were taken and dropped.
    """
    skipped = 0
    with subscription.handle:
        while True:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                return msg, skipped
            msg, skipped = taken[0], skipped + 1


#: How many sample periods behind the smallest recent arrival lag an estimate is late: its
#: sample's next tick (the deadline) passed, plus one period for a late tick.
LATE_PERIODS = 2


def past_deadline(lag_ns: int, recent_lags_ns: Iterable[int], period_ns: int) -> bool:
    """Whether an estimate that arrived ``lag_ns`` after its stamp is past its deadline: more
    than :data:`LATE_PERIODS` sample periods behind the smallest recent arrival lag (none
    yet: not late)."""
    reference = min(recent_lags_ns, default=None)
    return reference is not None and lag_ns > reference + LATE_PERIODS * period_ns
