"""When a real-time loop is quiet: right after each step's last message, until the next sample.

A node off the loop (the recorder) does its periodic work (the bag's flush and
``metadata.yaml``, topic discovery, its health) there instead of on timers that fall wherever
they fall: on a 2-core machine a 15 ms ``metadata.yaml`` rewrite that lands while the loop's
three processes hand a sample on delays that sample (benchmarks/README.md, issue 17 item 4).
"""

from __future__ import annotations

import math


class StepEnds:
    """Arrival times of a loop's step ends (one message per step, e.g. ``command``).

    Parameters
    ----------
    max_period_s : float
        Longest interval between two step ends still taken for a running loop: after a longer
        pause the loop counts as stopped, and the timers do the periodic work again.
    """

    def __init__(self, max_period_s: float = 1.0) -> None:
        if not 0.0 < max_period_s < math.inf:
            raise ValueError(f'StepEnds max_period_s {max_period_s!r} is not a finite number '
                             '> 0')
        self.max_period_s = float(max_period_s)
        self.last_s: float | None = None
        self.period_s: float | None = None
        self.count = 0

    def ended(self, now_s: float) -> float | None:
        """A step ended at ``now_s`` (steady clock, s): the time until the next step end is
        expected (the last interval, s), or None for the first one or after a pause longer
        than ``max_period_s`` (the loop's period is not known yet)."""
        last, self.last_s = self.last_s, now_s
        self.count += 1
        if last is None or not 0.0 <= now_s - last <= self.max_period_s:
            self.period_s = None
            return None
        self.period_s = now_s - last
        return self.period_s

    def running(self, now_s: float) -> bool:
        """Whether the loop's next step end is still expected soon (within two periods of the
        last one): then the periodic work waits for it rather than running now."""
        if self.last_s is None or self.period_s is None:
            return False
        return now_s - self.last_s < 2.0 * self.period_s
