"""The channel's loop latency (issue 7, issue 17 item 4): steady-clock time from publishing
photodiode k to the arrival of the first valid command stamped t_k, kept per step."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

#: Slowest samples listed by name in the channel's stats (``latency_worst_ms``): at 3000
#: samples, every sample above the p99 and a few more (``loop_timeline.py --channel-log``
#: splits each into its hops).
WORST_LISTED = 40


def latency_summary(latencies_ns: Mapping[int, int]) -> dict:
    """Median, p99 and maximum (s) of the loop latencies in nanoseconds (NaN when none)."""
    if not latencies_ns:
        return {'latency_count': 0, 'latency_p50_s': float('nan'),
                'latency_p99_s': float('nan'), 'latency_max_s': float('nan')}
    seconds = np.fromiter(latencies_ns.values(), dtype=float, count=len(latencies_ns)) * 1e-9
    return {'latency_count': int(seconds.size),
            'latency_p50_s': float(np.percentile(seconds, 50)),
            'latency_p99_s': float(np.percentile(seconds, 99)),
            'latency_max_s': float(seconds.max())}


def latency_worst(latencies_ns: Mapping[int, int], count: int = WORST_LISTED) -> dict[str, float]:
    """The ``count`` slowest samples: ``{step (as a string, JSON keys): latency in ms}``."""
    worst = sorted(latencies_ns.items(), key=lambda item: item[1], reverse=True)[:count]
    return {str(step): round(ns * 1e-6, 3) for step, ns in worst}
