"""The base of every node of the graph, and the standard ``main()``.

* :class:`UwocNode`: parameters declared from the specs (:mod:`uwoc_ros.nodes.ros_params`:
  each node declares only the parameters it uses, with descriptors; defaults from the
  packaged config), publishers and subscriptions of the contract's topics (type and QoS from
  :mod:`uwoc_ros.contract.topics`), outputs matched before inputs are subscribed, counted and
  deferred publishing, intra-process delivery of the loop topics in single-process mode, a
  heartbeat timer on the steady clock, checkpoints, a final ``UWOC_STATS`` line on stdout,
  draining (wait until every message is acknowledged) before exit; a managed (lifecycle)
  node: configure checks the configuration, activate starts its work (inputs subscribed, the
  channel's start wait); ``autostart`` (default true) drives both at start, the graph runner
  sets it false and drives the whole pair itself;
* :func:`run`, the standard ``main()``: SIGINT and SIGTERM both ask the spin loop to stop, the
  node then drains and shuts down cleanly with exit code 0 (2 for a configuration error, a
  one-line message and never a traceback).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
import gc
import json
import os
from pathlib import Path
import signal
import sys
import threading
import time
from typing import Any

from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import (
    DIAGNOSTICS,
    RECORDER,
    ROLE_OF_NODE,
    STATS_PREFIX,
    TOPICS_BY_NAME,
    Topic,
    default_robot,
    frame_id,
)
from uwoc_ros.core.schema import (
    DELEGATED_PREFIXES,
    SCHEMA_BY_NAME,
    ParamSpec,
    Scenario,
    scenario_from_params,
)
from uwoc_ros.nodes.affinity import apply_cpu_affinity, apply_nice
from uwoc_ros.nodes.checkpoints import CheckpointFiles
from uwoc_ros.nodes.health import FrequencyCheck, TimestampCheck
from uwoc_ros.nodes.lifecycle import ManagedNode
from uwoc_ros.nodes.qos import qos_profile
from uwoc_ros.nodes.ros_params import NodeParameters, command_line, one_line, plain_value
from uwoc_ros.params import node_specs, packaged_defaults, scenario_specs


class UwocNode(Node, ManagedNode, CheckpointFiles):
    """Base of the graph's nodes: a managed (lifecycle) node.

    Constructed, a node has its parameters, publishers and state (lifecycle: unconfigured);
    configure checks the configuration (:meth:`configure`), activate starts the node's work
    (what it registered with :meth:`when_active`, e.g. :meth:`when_outputs_matched`). A
    running node refuses deactivate (a loop cannot pause); shutdown stops it like SIGINT.

    Parameters
    ----------
    node_name : str
        One of :data:`uwoc_ros.contract.topics.NODES`.
    scenario_read_only : bool
        Declare the scenario parameters read-only (nodes that read them once at start).
    writable : callable, optional
        ``writable(name)`` is true for scenario parameters that stay writable anyway.
    runtime_prefixes : tuple of str
        Node-specific parameters under these prefixes can change while running (the node
        applies them); the others are read-only (read once at start).
    """

    #: The process's intra-process manager (set by the container), None: DDS only.
    intra_process = None
    #: Offer the lifecycle services (``~/change_state``, ...); the container drives its own
    #: nodes without them.
    lifecycle_services = True

    def __init__(self, node_name: str, scenario_read_only: bool = True,
                 writable: Callable[[str], bool] | None = None,
                 runtime_prefixes: tuple[str, ...] = (), **kwargs) -> None:
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        self.node_key = node_name
        self.finished = False
        self.published: dict[str, int] = {}
        self.received: dict[str, int] = {}
        self._publishers_by_key: dict[str, Any] = {}
        self._topic_of_key: dict[str, str] = {}
        self._local_subscriptions: list = []
        self._deferred: list[Callable[[], None]] = []
        self._deferred_timer = None
        self._heap_frozen = False
        self._checkpoint_fds: dict[Path, int] = {}
        self.parameters = NodeParameters(self, packaged_defaults(self.get_fully_qualified_name()),
                                         command_line(self))
        self.scenario_specs = {spec.name: spec for spec in scenario_specs(node_name)}
        self.own_specs = {spec.name: spec for spec in node_specs(node_name)}
        for spec in self.scenario_specs.values():
            self.declare_from_spec(spec, read_only=scenario_read_only and not (
                writable is not None and writable(spec.name)))
        for spec in self.own_specs.values():
            if spec.name == 'controller':
                continue  # declared by the controller (default: controller.name)
            # `-p cpu_affinity:=1` arrives as an integer: a one-CPU list
            value = (str(self.parameters.value(spec.name)) if spec.name == 'cpu_affinity'
                     else None)
            self.declare_from_spec(spec, read_only=not spec.name.startswith(runtime_prefixes)
                                   if runtime_prefixes else True, value=value)
        self.declare_extra_parameters()
        self.parameters.undeclare_unused()
        self.mode = self.get_parameter('mode').value
        if self.mode == 'lockstep' and not self.get_parameter('use_sim_time').value:
            self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        self.steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.heartbeat_timer = self.create_timer(
            self.get_parameter('heartbeat_period_s').value, self._heartbeat,
            clock=self.steady_clock)
        self.robot = self.get_parameter('robot').value or default_robot(
            self.get_namespace(), ROLE_OF_NODE[node_name])
        self.checks: list[FrequencyCheck | TimestampCheck] = []
        self.make_publisher('diagnostics', DIAGNOSTICS)
        self._last_health = -float('inf')
        self._health_due = False         # real time: published with the next deferred work
        self.diagnostics_timer = self.create_timer(
            self.get_parameter('diagnostics_period_s').value, self._health_timer,
            clock=self.steady_clock)
        self.lifecycle_active = False
        self._when_active: list[Callable[[], None]] = []
        ManagedNode.__init__(self, enable_communication_interface=self.lifecycle_services)

    # ---- parameters ------------------------------------------------------------------------

    def declare_extra_parameters(self) -> None:
        """Hook: declare parameters beyond the specs of :mod:`uwoc_ros.params` (called at
        start, before the given parameters the node does not use are undeclared)."""

    def declare_from_spec(self, spec: ParamSpec, read_only: bool = False,
                          value: Any = None) -> Any:
        """Declare ``spec`` with its descriptor (:meth:`NodeParameters.declare`)."""
        return self.parameters.declare(spec, read_only, value)

    def scenario_params(self, changes: Iterable[Parameter] = ()) -> dict[str, Any]:
        """Flat scenario parameters (schema + delegated ``controller.mpc.*``), with changes.

        The scenario parameters this node declares have their current values; those it does
        not use keep the packaged defaults (so a complete scenario can be built)."""
        flat = {name: value for name, value in self.parameters.defaults.items()
                if name in SCHEMA_BY_NAME or name.startswith(DELEGATED_PREFIXES)}
        flat.update(self.parameters.values(self.scenario_specs))
        flat.update(self.parameters.values(
            name for name in self.parameters.declared if name.startswith(DELEGATED_PREFIXES)))
        for param in changes:
            flat[param.name] = plain_value(param.value)
        return flat

    def scenario(self, changes: Iterable[Parameter] = ()) -> Scenario:
        """The validated scenario of the current parameters (plus ``changes``)."""
        return scenario_from_params(self.scenario_params(changes),
                                    source=self.get_fully_qualified_name())

    def validate_own(self, params: Iterable[Parameter]) -> SetParametersResult:
        """Validate node-specific and scenario parameters by their specs (reason on failure)."""
        for param in params:
            spec = self.own_specs.get(param.name) or self.scenario_specs.get(param.name)
            if spec is None:
                continue
            try:
                spec.validate(plain_value(param.value))
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    # ---- publishing ------------------------------------------------------------------------

    def make_publisher(self, key: str, topic: Topic):
        """Create a counted publisher of a contract topic under ``key``."""
        publisher = self.create_publisher(msgs.message_class(topic.type_name), topic.name,
                                          qos_profile(topic.qos))
        self._publishers_by_key[key] = publisher
        self._topic_of_key[key] = topic.name
        self.published[key] = 0
        return publisher

    def subscribe(self, topic: Topic, callback: Callable[[Any], None]):
        """Subscribe to a contract topic (its type and QoS)."""
        return self.create_subscription(msgs.message_class(topic.type_name), topic.name,
                                        callback, qos_profile(topic.qos))

    def required_matches(self, key: str) -> int:
        """How many expected nodes subscribe to the topic of publisher ``key`` (contract)."""
        expected = set(self.get_parameter('expected_nodes').value)
        return len(set(TOPICS_BY_NAME[self._topic_of_key[key]].subscribers) & expected)

    def unmatched_outputs(self) -> list[str]:
        """Publishers with fewer matched subscriptions than expected."""
        return [f'{self._topic_of_key[key]} ({pub.get_subscription_count()}/'
                f'{self.required_matches(key)})'
                for key, pub in self._publishers_by_key.items()
                if pub.get_subscription_count() < self.required_matches(key)]

    def when_outputs_matched(self, on_ready: Callable[[], None]) -> None:
        """Once active (:meth:`when_active`), call ``on_ready`` (which creates the input
        subscriptions) once every publisher is matched by its expected subscribers, or after
        ``start_timeout_s`` with a warning."""
        self.when_active(lambda: self._match_outputs(on_ready))

    def _match_outputs(self, on_ready: Callable[[], None]) -> None:
        started = time.monotonic()
        timeout = self.get_parameter('start_timeout_s').value
        timer = None

        def check() -> None:
            missing = self.unmatched_outputs()
            if missing and time.monotonic() - started < timeout:
                return
            if missing:
                self.get_logger().warning(f'going on without matches on {", ".join(missing)}')
            timer.cancel()
            self.destroy_timer(timer)
            on_ready()

        timer = self.create_timer(0.02, check, clock=self.steady_clock)

    def subscribe_loop(self, topic: Topic, callback: Callable[[Any], None]):
        """Subscribe to a loop topic: intra-process when the process has an
        :class:`~uwoc_ros.nodes.intra_process.IntraProcessManager` (single-process mode), else
        an ordinary subscription. Returns the DDS subscription."""
        manager = UwocNode.intra_process
        if manager is None or not manager.serves(topic.name):
            return self.subscribe(topic, callback)
        local = manager.subscribe(self, msgs.message_class(topic.type_name), topic.name,
                                  callback, qos_profile(topic.qos))
        self._local_subscriptions.append(local)
        return local.dds_subscription

    def publish(self, key: str, msg) -> None:
        """Publish on the publisher ``key`` and count it; with intra-process delivery
        (:mod:`uwoc_ros.nodes.intra_process`) a loop topic goes to same-process subscribers
        directly and the DDS publish may wait for the end of the step's chain."""
        publisher = self._publishers_by_key[key]
        manager = UwocNode.intra_process
        if manager is None or self.executor is not manager.executor:
            publisher.publish(msg)
        elif manager.serves(self._topic_of_key[key]):
            manager.publish(publisher.topic_name, msg, publisher.publish)
        else:
            manager.publish_dds(publisher.publish, msg)
        self.published[key] += 1

    def publish_deferred(self, key: str, build: Callable[[], Any]) -> None:
        """Publish ``build()`` on ``key`` ``deferred_publish_s`` later (built then too): for
        messages only the recorder needs, off the loop's critical path (:meth:`defer`)."""
        self.defer(lambda: self.publish(key, build()))

    def defer(self, work: Callable[[], None]) -> None:
        """Run ``work()`` :meth:`deferred_delay_s` later, in order with the other deferred
        work (and before draining); with intra-process delivery (every DDS publish already
        waits for the end of the step's chain) at once. A health update that fell due since
        the last deferred work goes out with it (:meth:`_health_timer`)."""
        manager = UwocNode.intra_process
        if manager is not None and self.executor is manager.executor:
            work()
            return
        self._deferred.append(work)
        if self._health_due:
            self._health_due = False
            self._deferred.append(self.publish_health)
        if self._deferred_timer is None:
            self._deferred_timer = self.create_timer(
                self.deferred_delay_s(), self.flush_deferred, clock=self.steady_clock)
        elif self._deferred_timer.is_canceled():
            self._deferred_timer.reset()

    def deferred_delay_s(self) -> float:
        """How long deferred work waits: ``deferred_publish_s``; in real time at least half
        a sample period (``self.dt``), so that it runs between two samples, not while the
        loop waits for the next node."""
        delay = float(self.get_parameter('deferred_publish_s').value)
        period = getattr(self, 'dt', None)
        if self.mode == 'realtime' and period:
            delay = max(delay, 0.5 * float(period))
        return delay

    def flush_deferred(self) -> None:
        """Run every deferred work now (the timer's callback; also before draining)."""
        if self._deferred_timer is not None:
            self._deferred_timer.cancel()
        pending, self._deferred = self._deferred, []
        for work in pending:
            work()
        if not self._heap_frozen:   # after the first step: its lazy set-up (solvers) is done
            self._heap_frozen = True
            gc.freeze()             # no collection here (µs): a container has not frozen yet

    def count_received(self, key: str) -> None:
        """Count one received message of ``key``."""
        self.received[key] = self.received.get(key, 0) + 1

    def diagnostics_name(self) -> str:
        """The ``<node>`` of this node's status names: its fully qualified name without the
        leading slash (``pair1/channel``), unique on the shared ``/diagnostics``."""
        return self.get_fully_qualified_name().lstrip('/')

    def frame(self, topic: Topic) -> str:
        """``header.frame_id`` of ``topic`` published by this node (``<robot>/<frame>``)."""
        return frame_id(self.robot, topic)

    # ---- health (/diagnostics, nodes/health.py) ----------------------------------------------

    def frequency_check(self, what: str, expected_hz: float | None = None) -> FrequencyCheck:
        """A frequency check ``<node>: <what> frequency`` of this node's status."""
        check = FrequencyCheck(f'{self.diagnostics_name()}: {what} frequency', what,
                               expected_hz)
        self.checks.append(check)
        return check

    def timestamp_check(self, what: str) -> TimestampCheck:
        """A timestamp check ``<node>: <what> timestamps`` (tick it with each input)."""
        check = TimestampCheck(f'{self.diagnostics_name()}: {what} timestamps', what)
        self.checks.append(check)
        return check

    def health_state(self) -> tuple[bool, str]:
        """(events expected now, why not): override (waiting for step 0, run complete)."""
        return True, ''

    def node_status(self) -> list[msgs.Status]:
        """The node's own statuses (override): counters with a level that says why."""
        return []

    def status(self, check: str, level: str, message: str, values: Mapping[str, Any]
               ) -> msgs.Status:
        """A status ``<node>: <check>`` of this node's robot."""
        return msgs.Status(f'{self.diagnostics_name()}: {check}', level, message, self.robot,
                           dict(values))

    def health_ready(self) -> bool:
        """Whether ``/diagnostics`` may be published: the pair's recorder (when expected)
        subscribes, so the bag holds every status this node publishes."""
        if RECORDER not in set(self.get_parameter('expected_nodes').value) \
                or self.node_key == RECORDER:
            return True
        ns = self.get_namespace()
        return any(info.node_name == RECORDER and info.node_namespace == ns
                   for info in self.get_subscriptions_info_by_topic(DIAGNOSTICS.name))

    def _health_timer(self) -> None:
        """The ``diagnostics_period_s`` timer. In real time a node that defers work every step
        (the loop's nodes) publishes its health with the next step's deferred work, between two
        samples rather than while the loop waits for it; at once if no step deferred any since
        the last tick (no loop running)."""
        if self.mode == 'realtime' and self._deferred_timer is not None and \
                not self._health_due:
            self._health_due = True
            return
        self._health_due = False
        self.publish_health()

    def publish_health(self, force: bool = False) -> None:
        """One ``/diagnostics`` array: the checks, then the node's own statuses. A timer call
        less than half a period after the last update is skipped (a timer starved by a busy
        loop may fire in a burst); ``force``: publish now (a final status)."""
        now = time.monotonic()
        period = self.get_parameter('diagnostics_period_s').value
        if not force and now - self._last_health < 0.5 * period:
            return
        if not self.health_ready():
            return
        self._last_health = now
        running, why = self.health_state()
        statuses = [check.status(now, self.robot, running, why)
                    if isinstance(check, FrequencyCheck)
                    else check.status(self.robot, running, why) for check in self.checks]
        statuses += self.node_status()
        self.publish('diagnostics', msgs.pack_statuses(self.get_clock().now().nanoseconds,
                                                       statuses))

    # ---- life cycle ------------------------------------------------------------------------

    def _heartbeat(self) -> None:
        """The heartbeat timer: :meth:`heartbeat` once active (an inactive node publishes
        nothing, as a lifecycle publisher would not)."""
        if self.lifecycle_active:
            self.heartbeat()

    def heartbeat(self) -> None:
        """Periodic steady-clock callback (keeps the executor waking up; override to report)."""

    def drain(self, timeout_s: float | None = None) -> None:
        """Wait until every published message is acknowledged (reliable delivery done)."""
        self.flush_deferred()
        if timeout_s is None:
            timeout_s = float(self.get_parameter('ack_timeout_s').value)
        deadline = time.monotonic() + timeout_s
        for publisher in self._publishers_by_key.values():
            remaining = max(0.0, deadline - time.monotonic())
            try:
                publisher.wait_for_all_acked(Duration(seconds=remaining))
            except Exception:  # noqa: BLE001 - best effort at exit
                pass

    def close(self) -> None:
        """Release resources (override, calling this); called once before destruction."""
        for local in self._local_subscriptions:
            local.manager.unsubscribe(local)
        for fd in self._checkpoint_fds.values():
            os.close(fd)
        self._checkpoint_fds.clear()

    def stats(self) -> dict[str, Any]:
        """What the node did, printed as a ``UWOC_STATS`` JSON line at exit."""
        stats = {'node': self.get_fully_qualified_name(), 'published': dict(self.published),
                 'received': dict(self.received)}
        if self._local_subscriptions:
            stats['intra_process'] = {local.topic: local.stats()
                                      for local in self._local_subscriptions}
        return stats


def freeze_heap() -> None:
    """Collect, then move every object alive now to the collector's permanent generation
    (``gc.freeze``): the node's start-up heap (rclpy, numpy, the solvers: ~50 000 objects) is
    no longer traversed by the full collections that its steps' allocations trigger now and
    then (~17 ms each on the 2-core machine, a loop-latency spike; then µs)."""
    gc.collect()
    gc.freeze()


def make_executor(node: UwocNode):
    """The node's executor (parameter ``executor``, overridden by the environment variable
    ``UWOC_EXECUTOR``): rclpy's SingleThreadedExecutor (``single``) or its experimental C++
    EventsExecutor (``events``, ~1.5× the lockstep rate). The recorder always uses the
    single-threaded one: the EventsExecutor fails on raw subscriptions in rclpy 7.1."""
    kind = os.environ.get('UWOC_EXECUTOR') or node.get_parameter('executor').value
    if kind == 'events' and node.node_key != 'recorder':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def report_failure(error: Exception) -> int:
    """Print why a node process failed; its exit code: 2 for a configuration error, else 1."""
    if isinstance(error, ValueError):
        print(f'configuration error: {error}', file=sys.stderr)
        return 2
    print(f'error: {type(error).__name__}: {error}', file=sys.stderr)
    import traceback

    traceback.print_exc()
    return 1


def check_params_files(argv: Iterable[str]) -> None:
    """Every ``--params-file`` of ``argv`` is readable YAML (rcl would fail with a traceback
    and its own log line otherwise).

    Raises
    ------
    ValueError
        Naming the file, the line and the problem.
    """
    import yaml

    argv = list(argv)
    for flag, path in zip(argv, argv[1:]):
        if flag != '--params-file':
            continue
        try:
            yaml.safe_load(Path(path).read_text())
        except OSError as error:
            raise ValueError(f'params file {path}: {error.strerror}') from None
        except yaml.YAMLError as error:
            mark = getattr(error, 'problem_mark', None)
            where = f' line {mark.line + 1}, column {mark.column + 1}:' if mark else ''
            problem = getattr(error, 'problem', None) or error
            raise ValueError(f'params file {path}:{where} not valid YAML '
                             f'({one_line(problem)})') from None


#: A node still running this long after its stop signal (beyond twice its ``ack_timeout_s``)
#: is hung in its shutdown: it exits with code 1 (so that it never outlives its graph).
STOP_GRACE_S = 20.0


def stop_watchdog(node: UwocNode | None) -> threading.Timer:
    """Start a daemon timer that ends the process (exit 1, one line on stderr) if the clean
    stop takes longer than :data:`STOP_GRACE_S` + 2 × ``ack_timeout_s``."""
    ack_s = 5.0
    if node is not None:
        try:
            ack_s = float(node.get_parameter('ack_timeout_s').value)
        except Exception:  # noqa: BLE001 - a default bound is fine
            pass
    grace = STOP_GRACE_S + 2.0 * ack_s

    def hung() -> None:
        print(f'error: still stopping {grace:.0f} s after the stop signal: exiting',
              file=sys.stderr, flush=True)
        os._exit(1)

    timer = threading.Timer(grace, hung)
    timer.daemon = True
    timer.start()
    return timer


def run(factory: Callable[[], UwocNode], args: list[str] | None = None) -> int:
    """Standard main: init, spin until SIGINT/SIGTERM or the node finishes, drain, shut down.

    rclpy's own signal handlers are replaced by handlers that only set a flag, so a signal
    never interrupts a callback half-way (e.g. the recorder in the middle of a write); the spin
    loop wakes at least every 0.1 s (and on every heartbeat) and then stops. A signal that
    arrived while the process was still starting (:mod:`uwoc_ros.nodes.entry`) ends it at once.

    Returns
    -------
    int
        0 on a clean stop, 2 on a configuration error, 1 on any other error.
    """
    from uwoc_ros.nodes.entry import early_stop_requested

    stop = threading.Event()
    node = None

    def request_stop(signum, frame) -> None:  # noqa: ARG001
        if not stop.is_set():
            stop_watchdog(node)
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    if early_stop_requested():
        return 0
    try:
        check_params_files(sys.argv[1:] if args is None else args)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except (ValueError, RCLError) as error:
        print(f'configuration error: {one_line(error)}', file=sys.stderr)
        return 2
    executor = None
    code = 0
    try:
        if not stop.is_set():
            node = factory()
            apply_cpu_affinity(node)
            apply_nice(node)
            executor = make_executor(node)
            executor.add_node(node)
            node.autostart()
            freeze_heap()
        while node is not None and rclpy.ok() and not stop.is_set() and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        if node is not None and rclpy.ok():
            node.drain()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # noqa: BLE001 - reported, then a non-zero exit
        code = report_failure(error)
    finally:
        if node is not None:
            try:
                node.close()
            finally:
                print(STATS_PREFIX + json.dumps(node.stats(), sort_keys=True), flush=True)
                if executor is not None:
                    executor.remove_node(node)
                    executor.shutdown()
                node.destroy_node()
        rclpy.try_shutdown()
        del executor
    return code
