"""Single-process mode: the nodes of one or many pairs in one process, on one executor.

Like a ROS 2 component container: ``uwoc_container --pairs 8`` (pairs ``/pair1`` …
``/pair8``) or ``uwoc_container --ns /pairA --ns /pairB --controller lqr,mpc`` instantiates the
existing node classes (:class:`~uwoc_ros.nodes.channel.Channel`, …) of every pair, each with
exactly the ``--ros-args`` the process runner gives it (namespace, ``/clock`` remap, params
files, ``-p`` overrides: :func:`uwoc_ros.graph.args.graph_ros_args`) as its *local* arguments,
and spins them all on one executor. Nothing of the nodes' logic is copied: a node class only
gets a thin mixin that passes its arguments to :class:`rclpy.node.Node`.

The channels start step 0 together, once every pair's graph is ready (:class:`StartBarrier`).
The run ends when every channel has finished (``exit_when_done``) or on SIGINT/SIGTERM; then
transmitters, estimators, controllers and channels drain (every message acknowledged), the
recorders take what is still queued and close their bags, and each node prints its
``UWOC_STATS`` line, as in separate processes. Exit code 0 on a clean stop, 2 on a
configuration error, 1 otherwise.

Intra-process delivery (``--intra-process``, default on; :mod:`uwoc_ros.nodes.intra_process`):
photodiode, estimate and command go from publisher to subscriber inside the process, the
step's chain runs as one executor task, DDS copies go out after it (recorders, tools, other
processes); the loop latency at 10 Hz drops from ~2.4 ms to ~1 ms (benchmarks/README.md).

Executors (``--executor``): ``events`` (default) spins every transmitter, channel, estimator and
controller on one rclpy EventsExecutor in the main thread; each recorder, whose raw
subscriptions rclpy 7.1's EventsExecutor cannot take, gets a SingleThreadedExecutor spun by a
thread of its own (see :func:`recorder_executor`). ``single`` puts every node on one
SingleThreadedExecutor (slow: rclpy rebuilds the wait set of all entities on every callback).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
import json
import os
from pathlib import Path
import signal
import sys
import threading
import time

from uwoc_ros.graph.args import START_ORDER, STOP_ORDER, graph_ros_args, split_extra_ros_args
from uwoc_ros.params import EXECUTORS, MODES


@dataclass(frozen=True)
class NodeSpec:
    """One node to instantiate: its graph name, the pair's namespace and its ``--ros-args``."""

    node: str
    namespace: str
    ros_args: tuple[str, ...]


def pair_namespaces(pairs: int | None = None, namespaces: Sequence[str] = ()) -> list[str]:
    """The namespaces of the pairs: the given ones, else ``/pair1`` … ``/pairN``."""
    if namespaces:
        return [ns if ns.startswith('/') else '/' + ns for ns in namespaces]
    return [f'/pair{i}' for i in range(1, (pairs or 1) + 1)]


def per_pair(values: str | None, count: int) -> list[str | None]:
    """A comma-separated list (e.g. ``lqr,mpc``) spread over ``count`` pairs, cycled."""
    if not values:
        return [None] * count
    items = [v.strip() for v in values.split(',') if v.strip()]
    return [items[i % len(items)] for i in range(count)]


def bag_dir_of(bag_root: str | Path | None, namespace: str) -> Path | None:
    """The recorder's bag directory of a pair: ``<bag_root>/<label>`` (None: its default)."""
    if not bag_root:
        return None
    return Path(bag_root) / (namespace.strip('/').replace('/', '_') or 'root')


def node_specs(namespaces: Sequence[str], nodes: Sequence[str] = START_ORDER,
               params: Sequence[str | Path] = (), mode: str | None = None,
               controllers: Sequence[str | None] = (), bag_root: str | Path | None = None,
               extra: Sequence[str] = ()) -> list[NodeSpec]:
    """Every node of every pair with the same ``--ros-args`` as a separate process gets."""
    controllers = list(controllers) or [None] * len(namespaces)
    specs = []
    for ns, controller in zip(namespaces, controllers):
        for node in nodes:
            args = graph_ros_args(node, ns, params, mode, controller,
                                  bag_dir_of(bag_root, ns), extra)
            specs.append(NodeSpec(node, ns, tuple(args)))
    return specs


def node_class(node: str):
    """The node class of a graph node name (imported lazily: rclpy only when running)."""
    if node == 'transmitter':
        from uwoc_ros.nodes.transmitter import Transmitter
        return Transmitter
    if node == 'channel':
        from uwoc_ros.nodes.channel import Channel
        return Channel
    if node == 'estimator':
        from uwoc_ros.nodes.estimator import Estimator
        return Estimator
    if node == 'controller':
        from uwoc_ros.nodes.controller import ControllerNode
        return ControllerNode
    if node == 'recorder':
        from uwoc_ros.nodes.recorder import Recorder
        return Recorder
    raise ValueError(f'unknown node {node!r} (one of {", ".join(START_ORDER)})')


class StartBarrier:
    """The channels of one container start step 0 together.

    A channel whose graph is ready (nothing missing) waits until every channel of the process
    is ready (or its own ``start_timeout_s`` passed): otherwise the first pair's first samples
    compete on the one executor with the other pairs' start-up (discovery, matching) and miss
    their deadlines (measured: 8 pairs at 10 Hz, misses only at steps 1–2 of the first pairs
    to start).
    """

    def __init__(self) -> None:
        self.channels: list = []
        self.ready: set[int] = set()
        self.created = time.monotonic()

    def open_for(self, channel) -> bool:
        """Whether ``channel`` may start now (called from its start timer)."""
        if len(self.ready) < len(self.channels) and not channel._missing():
            self.ready.add(id(channel))
        waited = time.monotonic() - self.created
        return (len(self.ready) >= len(self.channels)
                or waited >= channel.get_parameter('start_timeout_s').value)


def instantiate(spec: NodeSpec, context=None, barrier: StartBarrier | None = None):
    """An instance of the node class of ``spec`` with its own (local) ``--ros-args``.

    The node classes take no arguments; a mixin placed between :class:`UwocNode` and
    :class:`rclpy.node.Node` in the method resolution order adds ``cli_args`` (and
    ``use_global_arguments=False``, so one pair's arguments never reach another's nodes). A
    channel also joins ``barrier`` (its ``try_start`` waits for it). The node is configured
    and activated here (lifecycle, without services: the container drives it).
    """
    from rclpy.node import Node

    base = node_class(spec.node)
    cli_args = ['--ros-args', *spec.ros_args]

    class _LocalArgs(Node):
        def __init__(self, node_name: str, **kwargs) -> None:
            kwargs.setdefault('cli_args', cli_args)
            kwargs.setdefault('use_global_arguments', False)
            self.cli_ros_args = cli_args    # what the node checks its parameters against
            if context is not None:
                kwargs.setdefault('context', context)
            super().__init__(node_name, **kwargs)

    # the container drives the lifecycle of its nodes itself: no lifecycle services
    attributes = {'__doc__': base.__doc__, 'lifecycle_services': False}
    if barrier is not None and spec.node == 'channel':
        def try_start(self) -> None:
            if barrier.open_for(self):
                base.try_start(self)

        attributes['try_start'] = try_start
    contained = type(base.__name__, (base, _LocalArgs), attributes)
    node = contained()
    node.configure_and_activate()
    if barrier is not None and spec.node == 'channel':
        barrier.channels.append(node)
    return node


def make_loop_executor(kind: str):
    """The executor of the loop nodes: rclpy's EventsExecutor (``events``) or, for every node
    including the recorders, one SingleThreadedExecutor (``single``)."""
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def recorder_executor(kind: str, loop):
    """The executor of one recorder: the loop's (``single``) or its own SingleThreadedExecutor
    (``events``: rclpy 7.1's EventsExecutor fails on raw subscriptions with "SystemError: null
    argument to internal routine"). One per recorder, each spun by its own thread, so that
    one pair's recorder never waits for another's wait set (rclpy's executor rebuilds the wait
    set of all its entities on every wake-up)."""
    if kind == 'single':
        return loop
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def stop_groups(instances: Sequence) -> list[list]:
    """Nodes in stopping order: per entry of :data:`STOP_ORDER` (recorders last)."""
    return [[n for n in instances if n.node_key == node] for node in STOP_ORDER]


def settle(spin: Callable[[float], None], nodes: Sequence, quiet_s: float = 0.2,
           timeout_s: float = 5.0) -> None:
    """Spin (``spin(timeout_sec)``) until the nodes received nothing for ``quiet_s`` (at
    most ``timeout_s``): what a separate process does between the channel's exit and the
    runner's SIGINT (e.g. the estimator answers the last sample)."""
    deadline = time.monotonic() + timeout_s
    last, quiet_since = -1, time.monotonic()
    while time.monotonic() < deadline:
        spin(0.05)
        count = sum(sum(n.received.values()) for n in nodes)
        if count != last:
            last, quiet_since = count, time.monotonic()
        elif time.monotonic() - quiet_since > quiet_s:
            break


class _Spinner(threading.Thread):
    """Spins one executor in a thread until :meth:`stop`."""

    def __init__(self, executor, name: str = 'uwoc_recorder') -> None:
        super().__init__(name=name, daemon=True)
        self.executor = executor
        self.stopping = threading.Event()

    def run(self) -> None:
        import rclpy

        while rclpy.ok() and not self.stopping.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        self.stopping.set()
        self.join(timeout=5.0)


def set_fifo_priority(priority: int) -> int:
    """SCHED_FIFO ``priority`` for every thread of this process (root); number of threads set.

    The executor thread, the recorders' thread and the DDS threads then preempt any ordinary
    process of the machine: deadline misses from CPU contention disappear (measured in
    benchmarks/bench_graph.py). Applied only once every channel runs (start-up stays normal).
    """
    done = 0
    for tid in os.listdir('/proc/self/task'):
        try:
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
            done += 1
        except (OSError, ValueError):
            pass
    return done


class _Container:
    """The nodes of one process, their executors and the intra-process manager."""

    def __init__(self, executor_kind: str, intra_process: bool) -> None:
        from uwoc_ros.nodes.base import UwocNode
        from uwoc_ros.nodes.intra_process import IntraProcessManager

        self.executor_kind = executor_kind
        self.loop = make_loop_executor(executor_kind)
        self.manager = None
        if intra_process:
            self.manager = UwocNode.intra_process = IntraProcessManager(self.loop)
        self.instances: list = []
        self.added: list[tuple] = []
        self.spinners: list[_Spinner] = []

    def spin_loop(self, timeout_sec: float) -> None:
        """One turn of the loop executor (an exception of an intra-process task re-raised)."""
        self.loop.spin_once(timeout_sec=timeout_sec)
        if self.manager is not None:
            self.manager.raise_pending()

    def start(self, specs: Sequence[NodeSpec]) -> list:
        """Instantiate every node on its executor, start the recorders' threads; the channels."""
        barrier = StartBarrier()
        for spec in specs:
            node = instantiate(spec, barrier=barrier)
            self.instances.append(node)
            executor = (recorder_executor(self.executor_kind, self.loop)
                        if node.node_key == 'recorder' else self.loop)
            executor.add_node(node)
            self.added.append((executor, node))
            if executor is not self.loop:
                self.spinners.append(_Spinner(executor,
                                              name=f'uwoc_{spec.namespace.strip("/")}'))
        for spinner in self.spinners:
            spinner.start()
        return [n for n in self.instances if n.node_key == 'channel']

    def run(self, channels: Sequence, stop: threading.Event, timeout_s: float,
            rt_priority: int) -> None:
        """Spin until every channel finished (or a signal, or the timeout); SCHED_FIFO once
        every channel runs when ``rt_priority`` > 0."""
        import rclpy

        deadline = time.monotonic() + timeout_s
        boosted = rt_priority <= 0
        while (rclpy.ok() and not stop.is_set() and time.monotonic() < deadline
               and not all(c.finished for c in channels)):
            self.spin_loop(0.1)
            if not boosted and all(c.started for c in channels):
                boosted = True
                threads = set_fifo_priority(rt_priority)
                print(f'SCHED_FIFO {rt_priority} on {threads} threads', file=sys.stderr)

    def drain(self) -> None:
        """Let the nodes answer what is in flight, then drain them in stopping order."""
        settle(self.spin_loop, [n for n in self.instances if n.node_key != 'recorder'])
        for group in stop_groups(self.instances):
            if group and group[0].node_key == 'recorder':
                for spinner in self.spinners:   # the recorders' drain spins their executors
                    spinner.stop()
                self.spinners = []
            if self.manager is not None:
                self.manager.flush()
            for node in group:
                node.drain()

    def close(self) -> None:
        """Close every node (its stats line on stdout), remove and destroy it, shut down."""
        from uwoc_ros.contract.topics import STATS_PREFIX
        from uwoc_ros.nodes.base import UwocNode

        for spinner in self.spinners:
            spinner.stop()
        for group in stop_groups(self.instances):
            for node in group:
                try:
                    node.close()
                finally:
                    print(STATS_PREFIX + json.dumps(node.stats(), sort_keys=True), flush=True)
        for executor, node in self.added:
            executor.remove_node(node)
        for node in self.instances:
            node.destroy_node()
        for executor in {id(e): e for e, _ in self.added}.values():
            executor.shutdown()
        UwocNode.intra_process = None


def run_container(specs: Sequence[NodeSpec], executor_kind: str = 'events',
                  timeout_s: float = 3600.0, rt_priority: int = 0,
                  intra_process: bool = True) -> int:
    """Instantiate ``specs`` in this process, spin until every channel finished, stop.

    ``rt_priority`` > 0: SCHED_FIFO for every thread once every channel has started.
    ``intra_process``: the loop topics go directly from publisher to subscriber within the
    process (:mod:`uwoc_ros.nodes.intra_process`), and over DDS to everybody else.

    Returns
    -------
    int
        0 on a clean stop, 2 on a configuration error, 1 on any other error.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from uwoc_ros.nodes.base import report_failure

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def request_stop(signum, frame) -> None:  # noqa: ARG001
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    container = None
    code = 0
    try:
        container = _Container(executor_kind, intra_process)
        channels = container.start(specs)
        container.run(channels, stop, timeout_s, rt_priority)
        if rclpy.ok():
            container.drain()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # noqa: BLE001 - reported, then a non-zero exit
        code = report_failure(error)
    finally:
        if container is not None:
            container.close()
        rclpy.try_shutdown()
    return code


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``uwoc_container``."""
    parser = argparse.ArgumentParser(prog='uwoc_container',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--pairs', type=int, help='run /pair1 … /pairN (default 1)')
    parser.add_argument('--ns', action='append', default=[],
                        help='namespace of a pair (repeat for several; overrides --pairs)')
    parser.add_argument('--controller', help='initial controller(s): mpc | lqr | pid | p, or a '
                        'comma-separated list, one per pair (cycled)')
    parser.add_argument('--params', action='append', default=[],
                        help='extra params file (after config/paper.yaml, config/graph.yaml)')
    parser.add_argument('--mode', choices=MODES)
    parser.add_argument('--bag-root', help='bags in <bag-root>/<pair> (default: each '
                        "recorder's $ROS_HOME/bags/<ns>_<date>)")
    parser.add_argument('--nodes', default=','.join(START_ORDER),
                        help='comma-separated nodes of every pair (default: all five)')
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help='events: one EventsExecutor (each recorder: a SingleThreadedExecutor '
                        'in a thread of its own); single: one SingleThreadedExecutor for all')
    parser.add_argument('--rt-priority', type=int, default=0,
                        help='SCHED_FIFO priority of every thread once every channel runs '
                        '(root; 0: normal scheduling)')
    parser.add_argument('--intra-process', action=argparse.BooleanOptionalAction, default=True,
                        help='deliver photodiode, estimate and command directly between the '
                        'nodes of this process (DDS copies for everybody else; default on)')
    parser.add_argument('--timeout', type=float, default=3600.0,
                        help='stop everything after this many seconds')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: ``uwoc_container [options] [-- extra ros args for every node]``."""
    argv, extra = split_extra_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    nodes = [n.strip() for n in args.nodes.split(',') if n.strip()]
    for node in nodes:
        if node not in START_ORDER:
            print(f'configuration error: unknown node {node!r}', file=sys.stderr)
            return 2
    if set(nodes) != set(START_ORDER):
        extra = ['-p', f'expected_nodes:=[{", ".join(nodes)}]', *extra]
    namespaces = pair_namespaces(args.pairs, args.ns)
    specs = node_specs(namespaces, nodes, args.params, args.mode,
                       per_pair(args.controller, len(namespaces)), args.bag_root, extra)
    return run_container(specs, args.executor, args.timeout, args.rt_priority,
                         args.intra_process)


if __name__ == '__main__':
    raise SystemExit(main())
