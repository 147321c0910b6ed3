"""Health of a node on ``/diagnostics``, in the style of ROS's ``diagnostic_updater``.

Every node publishes one ``diagnostic_msgs/DiagnosticArray`` per ``diagnostics_period_s`` of
the steady clock (~1 Hz, in lockstep too) on the absolute ``/diagnostics`` topic: statuses
named ``<node>: <check>`` (the node's name within its pair), ``hardware_id`` = the node's
robot, a level OK / WARN / ERROR and a message that says why (never "ok" above OK). The checks:

* :class:`FrequencyCheck` (diagnostic_updater's ``FrequencyStatus``): events (samples,
  estimates, commands, …) over a window of the last updates against the expected rate; no
  events while running is an ERROR, outside the tolerance a WARN;
* :class:`TimestampCheck` (``TimeStampStatus``): the delay of the latest input stamps behind
  the node's clock (sim time in lockstep), ERROR when too far in the past or future or zero;
* the node's own status (counters of the run), :meth:`uwoc_ros.nodes.base.UwocNode.
  node_status`.

The per-step figures are not here: they are the typed ``*/step`` topics the scorer reads.
"""

from __future__ import annotations

from collections import deque
import math

from uwoc_ros.contract.messages import Status

#: diagnostic_updater's defaults: a window of 5 updates, 10 % frequency tolerance, stamps
#: between 1 s in the future and 5 s in the past.
WINDOW_UPDATES = 5
FREQUENCY_TOLERANCE = 0.1
MIN_DELAY_S = -1.0
MAX_DELAY_S = 5.0


class FrequencyCheck:
    """Events per second over the last :data:`WINDOW_UPDATES` updates.

    Parameters
    ----------
    name : str
        Status name (``<node>: <what> frequency``).
    what : str
        What an event is (``photodiode samples``), for the messages.
    expected_hz : float or None
        The rate a running node should reach (real time: 1 / Δ); None: any rate above zero
        (lockstep runs as fast as the loop goes).
    """

    def __init__(self, name: str, what: str, expected_hz: float | None = None) -> None:
        self.name = name
        self.what = what
        self.expected_hz = expected_hz
        self.count = 0
        self.window: deque[tuple[float, int]] = deque(maxlen=WINDOW_UPDATES + 1)

    def tick(self) -> None:
        """One event."""
        self.count += 1

    def status(self, now_s: float, hardware_id: str, running: bool, idle_reason: str
               ) -> Status:
        """The status at steady time ``now_s``; ``running`` false: events are not expected
        (``idle_reason`` says why: waiting for step 0, run complete)."""
        self.window.append((now_s, self.count))
        start_s, start_count = self.window[0]
        events = self.count - start_count
        duration = now_s - start_s
        frequency = events / duration if duration > 0 else math.nan
        values = {'Events in window': events, 'Events since startup': self.count,
                  'Duration of window (s)': round(duration, 6)}
        if duration > 0:                  # no made-up number: absent until measured
            values['Actual frequency (Hz)'] = frequency
        if self.expected_hz is not None:
            values['Target frequency (Hz)'] = self.expected_hz
            values['Tolerance (%)'] = 100 * FREQUENCY_TOLERANCE
        if not running:
            return Status(self.name, 'ok', idle_reason, hardware_id, values)
        if duration <= 0:
            return Status(self.name, 'ok', f'first update: counting {self.what}', hardware_id,
                          values)
        if events == 0:
            return Status(self.name, 'error', f'no {self.what} in the last {duration:.1f} s',
                          hardware_id, values)
        if self.expected_hz is not None:
            if frequency < self.expected_hz * (1 - FREQUENCY_TOLERANCE):
                return Status(self.name, 'warn', f'{self.what}: frequency too low '
                              f'({frequency:.3g} Hz < {self.expected_hz:g} Hz)', hardware_id,
                              values)
            if frequency > self.expected_hz * (1 + FREQUENCY_TOLERANCE):
                return Status(self.name, 'warn', f'{self.what}: frequency too high '
                              f'({frequency:.3g} Hz > {self.expected_hz:g} Hz)', hardware_id,
                              values)
        return Status(self.name, 'ok', f'{self.what}: {frequency:.3g} Hz, desired frequency '
                      'met', hardware_id, values)


class TimestampCheck:
    """Delays ``now − stamp`` of the inputs seen since the last update."""

    def __init__(self, name: str, what: str) -> None:
        self.name = name
        self.what = what
        self.earliest = math.inf
        self.latest = -math.inf
        self.zero_seen = False
        self.seen = 0
        self.late_updates = self.early_updates = self.zero_updates = 0

    def tick(self, stamp_ns: int, now_ns: int) -> None:
        """An input stamped ``stamp_ns`` arrived at ``now_ns`` (the node's clock)."""
        self.seen += 1
        if stamp_ns == 0:
            self.zero_seen = True
            return
        delay = (now_ns - stamp_ns) * 1e-9
        self.earliest = min(self.earliest, delay)
        self.latest = max(self.latest, delay)

    def status(self, hardware_id: str, running: bool, idle_reason: str) -> Status:
        """The status of the stamps since the last update (then reset)."""
        level, message = 'ok', f'{self.what}: timestamps are reasonable'
        if self.seen == 0:
            level, message = ('warn', f'{self.what}: no data since the last update') \
                if running else ('ok', idle_reason)
        elif self.zero_seen:
            level, message = 'error', f'{self.what}: zero timestamp seen'
            self.zero_updates += 1
        elif self.latest > MAX_DELAY_S:
            level, message = 'error', (f'{self.what}: timestamps too far in the past '
                                       f'({self.latest:.3g} s > {MAX_DELAY_S:g} s)')
            self.late_updates += 1
        elif self.earliest < MIN_DELAY_S:
            level, message = 'error', (f'{self.what}: timestamps too far in the future '
                                       f'({self.earliest:.3g} s < {MIN_DELAY_S:g} s)')
            self.early_updates += 1
        values = {} if self.seen == 0 or self.zero_seen and self.latest == -math.inf else {
            'Earliest timestamp delay (s)': self.earliest,
            'Latest timestamp delay (s)': self.latest}
        values.update({'Earliest acceptable timestamp delay (s)': MIN_DELAY_S,
                  'Latest acceptable timestamp delay (s)': MAX_DELAY_S,
                  'Late diagnostic update count': self.late_updates,
                  'Early diagnostic update count': self.early_updates,
                  'Zero seen diagnostic update count': self.zero_updates})
        self.earliest, self.latest, self.zero_seen, self.seen = math.inf, -math.inf, False, 0
        return Status(self.name, level, message, hardware_id, values)
