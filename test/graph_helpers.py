"""Helpers shared by the graph tests (test_graph, test_faults, test_container): stamps of the
default scenario, reading a pair's recording, a probe node on the test's own ROS context.

Not a test module (pytest collects ``test_*.py`` only); imported as ``graph_helpers``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
import time

import numpy as np

from uwoc_ros.bag.reader import read_bag
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import DIAGNOSTICS, TRUTH

START_NS = 1_000_000_000       # start_time_s in config/graph.yaml
DT_NS = 100_000_000            # sample_period_s in config/paper.yaml
DT = 0.1                       # the same in s (the contract's unit conversions)
DATA_TOPICS = ('truth', 'estimate', 'command', 'photodiode')


def stamp_of(msg) -> int:
    """The header stamp of a message in nanoseconds."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def step_of(msg) -> int:
    """Step index of a stamped message (lockstep stamps t_k = t_0 + k Δ)."""
    return round((stamp_of(msg) - START_NS) / DT_NS)


def read_recording(bag: Path, ns: str):
    """A pair's bag: per data topic step → message, every diagnostics status as (name, step,
    key–values, message), and every message as (relative topic, message)."""
    series: dict[str, dict[int, object]] = {topic: {} for topic in DATA_TOPICS}
    diagnostics, messages = [], []
    for topic, _, _, msg in read_bag(bag):
        name = 'diagnostics' if topic == DIAGNOSTICS.name else topic[len(ns) + 1:]
        messages.append((name, msg))
        if name in series:
            series[name][step_of(msg)] = msg
        elif name == 'diagnostics':
            for status in msg.status:
                diagnostics.append((status.name, step_of(msg),
                                    {kv.key: kv.value for kv in status.values}, status.message))
    return series, diagnostics, messages


def arrays(series, steps: int):
    """truth (N+1, 3), estimate (N+1, 3), command (N,) from the recorded messages, in the
    paper's per-step units (the contract's unpack functions)."""
    truth = np.array([[v for v in msgs.unpack_step(series['truth'][k], TRUTH, DT).values()]
                      for k in range(steps + 1)])
    estimate = np.array([msgs.unpack_estimate(series['estimate'][k], DT)[1]
                         for k in range(steps + 1)])
    command = np.array([msgs.unpack_command(series['command'][k], DT)[1] for k in range(steps)])
    return truth, estimate, command


def wire_arrays(series, steps: int):
    """truth (N+1, 3), estimate mean (N+1, 3), command (N,) as recorded: SI units."""
    truth = np.array([list(series['truth'][k].position) for k in range(steps + 1)])
    estimate = np.array([list(series['estimate'][k].position[:3]) for k in range(steps + 1)])
    command = np.array([series['command'][k].accel.angular.z for k in range(steps)])
    return truth, estimate, command


def recorded_arrays(bag: Path, ns: str, steps: int):
    """truth, estimate, command arrays of a pair's bag (:func:`arrays`)."""
    return arrays(read_recording(bag, ns)[0], steps)


def run_pair(tmp_path: Path, env, ns: str, params=(), timeout: float = 50.0, **kwargs):
    """Run a pair (:class:`uwoc_ros.graph.runner.Graph`, logs and bag under ``tmp_path``) to
    completion, every node exiting 0; (result, bag path, graph)."""
    from uwoc_ros.graph.runner import Graph

    bag = tmp_path / 'bag'
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', params=params, bag_dir=bag, env=env,
                  **kwargs)
    try:
        result = graph.run_to_completion(timeout)
    finally:
        graph.stop()
    assert result.ok, (result.exit_codes, {n: graph.log(n)[-2000:] for n in graph.processes})
    return result, bag, graph


def wait_for_graph_ready(graph, timeout_s: float = 60.0) -> bool:
    """Wait until the pair's channel logged 'graph ready' (a probe subscribing earlier would
    count among the matches the nodes wait for before they start)."""
    deadline = time.monotonic() + timeout_s
    while 'graph ready' not in graph.log('channel') and time.monotonic() < deadline:
        time.sleep(0.05)
    return 'graph ready' in graph.log('channel')


def ros_context(domain_id: int | str):
    """A private, initialised rclpy context on ``domain_id`` (shut it down with
    ``rclpy.try_shutdown(context=...)``)."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(domain_id))
    return context


def probe_node(context, name: str = 'probe', namespace: str = ''):
    """(node, SingleThreadedExecutor) on ``context``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node(name, namespace=namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return node, executor


def spin_until(executor, condition: Callable[[], bool], timeout_s: float,
               period_s: float = 0.02) -> bool:
    """Spin ``executor`` until ``condition()`` or the timeout; the condition's last value."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=period_s)
    return condition()
