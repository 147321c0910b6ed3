"""The channel's loop-latency figures (uwoc_ros/nodes/latency.py): summary and slowest steps."""

from __future__ import annotations

import math

from uwoc_ros.nodes.latency import WORST_LISTED, latency_summary, latency_worst


def test_summary_and_slowest_steps_by_step():
    """Step k -> ns: the percentiles of the values; the slowest steps named, slowest first,
    at most WORST_LISTED of them."""
    latencies = {k: 1_000_000 * (k % 7 + 1) for k in range(300)}   # 1 … 7 ms
    latencies[123] = 60_000_000                                     # one 60 ms sample
    summary = latency_summary(latencies)
    assert summary['latency_count'] == 300
    assert math.isclose(summary['latency_max_s'], 0.06)
    assert math.isclose(summary['latency_p50_s'], 0.004)
    worst = latency_worst(latencies)
    assert len(worst) == WORST_LISTED
    assert next(iter(worst.items())) == ('123', 60.0)
    assert all(value == 7.0 for key, value in list(worst.items())[1:])


def test_no_sample_gives_nan_and_nothing_listed():
    """Before the first command: NaN percentiles, count 0, no slow step."""
    summary = latency_summary({})
    assert summary['latency_count'] == 0 and math.isnan(summary['latency_p99_s'])
    assert latency_worst({}) == {}
