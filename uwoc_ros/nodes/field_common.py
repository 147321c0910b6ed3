"""What the field graph's nodes share: their parameters, the scenario, stamps, QoS.

Every field node (:mod:`uwoc_ros.nodes.world`, :mod:`uwoc_ros.nodes.field_robot`,
:mod:`uwoc_ros.nodes.field_recorder`) declares the parameters it uses from the specs of
:mod:`uwoc_ros.params.field_nodes` (:mod:`uwoc_ros.nodes.field_params`: descriptors, values
validated at start, a set validated by its spec, refused with the reason, logged and counted):

* ``params_files`` (string array): the scenario's params files (``config/field.yaml``), read
  over ``config/paper.yaml`` as ``uwoc_sim`` reads them;
* ``agent`` (string): the agent pair (``core/control/agent_pairs.py``: ``oracle``, ...);
* ``steps`` (int, −1: the scenario's), ``run_index`` (int: the run's random streams);
* ``mode`` (``lockstep``: the world waits for both robots' answers; ``realtime``: it steps
  on a wall-clock timer of Δ with the latest answers);
* ``start_time_s`` (t_0 of the stamps), ``start_timeout_s`` (longest wait for the graph);
* ``record`` (bool): a recorder subscribes every topic (each publisher waits for it too);
* ``diagnostics_period_s``: the period of the node's ``/diagnostics``.
"""

from __future__ import annotations

from collections.abc import Sequence
import time

from rclpy.node import Node

from uwoc_ros.contract.field_topics import FieldTopic
from uwoc_ros.contract.messages import message_class
from uwoc_ros.core.control.agent_pairs import make_agent_pair
from uwoc_ros.core.world.field_schema import FieldConfig, field_config_from_params
from uwoc_ros.nodes.field_health import FieldHealth
from uwoc_ros.nodes.field_params import declare_field_parameters, validate_set
from uwoc_ros.nodes.qos import qos_profile
from uwoc_ros.params import config_dir, load_params


def scenario_files(files: Sequence[str]) -> list[str]:
    """The params files a field node reads: the non-empty ones, else the package's
    ``config/field.yaml``."""
    return [f for f in files if f] or [str(config_dir() / 'field.yaml')]


def load_field_scenario(files: Sequence[str]) -> FieldConfig:
    """The validated field scenario of params files (``config/paper.yaml`` first; no file:
    the package's ``config/field.yaml``).

    Raises
    ------
    ValueError
        Naming the file and key at fault, or a scenario the graph cannot run (waypoints).
    """
    files = scenario_files(files)
    config = field_config_from_params(load_params(files), ', '.join(files))
    if any(robot.motion.kind == 'waypoints' for robot in config.robots):
        raise ValueError('the field graph does not read waypoint files yet: use uwoc_sim for '
                         'field.robot_*.motion.kind waypoints')
    return config


class FieldNode(Node):
    """A field graph node: its parameters (:data:`uwoc_ros.params.field_nodes.
    FIELD_NODE_USES` of ``name``) and, if it uses them, the scenario and the agent pair."""

    def __init__(self, name: str, namespace: str = '', **kwargs) -> None:
        super().__init__(name, namespace=namespace,
                         automatically_declare_parameters_from_overrides=True, **kwargs)
        self.params = declare_field_parameters(self, name)
        self.parameter_refusals = 0
        self.add_on_set_parameters_callback(validate_set)
        if 'params_files' in self.params:
            self.config = load_field_scenario(list(self.params['params_files']))
            self.period_ns = int(round(self.config.sample_period_s * 1e9))
        if 'agent' in self.params:
            self.agent_name = self.params['agent']
            self.agents = make_agent_pair(self.agent_name, self.config)
        if 'steps' in self.params:
            steps = self.params['steps']
            self.steps = self.config.steps if steps < 0 else int(steps)
            self.run_index = int(self.params['run_index'])
        self.mode = self.params.get('mode')
        if 'start_time_s' in self.params:
            self.start_ns = int(round(self.params['start_time_s'] * 1e9))
        self.finished = False
        self.record = 1 if self.params.get('record') else 0
        #: (publisher, subscribers it waits for) of every output.
        self.outputs: list[tuple[object, int]] = []
        self.health = (FieldHealth(self, self.params['diagnostics_period_s'])
                       if 'diagnostics_period_s' in self.params else None)

    def expected_hz(self) -> float | None:
        """The rate of the node's events in realtime (1 / Δ); None: lockstep (any rate)."""
        return 1.0 / self.config.sample_period_s if self.mode == 'realtime' else None

    def health_state(self) -> tuple[bool, str]:
        """(events expected now, why not) for ``/diagnostics`` (override)."""
        return True, ''

    def node_status(self) -> list:
        """The node's own ``/diagnostics`` statuses (override)."""
        return []

    # ---- parameter sets: refusals logged and counted ------------------------------------

    def _count_refusals(self, results, names) -> None:
        for result, name in zip(results, names):
            if not result.successful:
                self.parameter_refusals += 1
                self.get_logger().warning(f'parameter {name!r} not set: {result.reason}')

    def set_parameters(self, parameter_list):
        """rclpy's, with every refusal logged and counted (``parameter_refusals``)."""
        results = super().set_parameters(parameter_list)
        self._count_refusals(results, [p.name for p in parameter_list])
        return results

    def set_parameters_atomically(self, parameter_list):
        """rclpy's (the ``~/set_parameters`` services call it), refusals logged and
        counted."""
        result = super().set_parameters_atomically(parameter_list)
        self._count_refusals([result], [', '.join(p.name for p in parameter_list)])
        return result

    def stamp(self, k: int) -> int:
        """t_k in nanoseconds."""
        return self.start_ns + k * self.period_ns

    def step_of(self, stamp_ns: int) -> int:
        """k of a stamp t_k."""
        return round((stamp_ns - self.start_ns) / self.period_ns)

    def publisher(self, topic: FieldTopic, name: str | None = None, wanted: int = 1):
        """A publisher of a contract topic (its type and QoS) that waits for ``wanted``
        subscribers (and the recorder's) before the run starts (:meth:`missing`)."""
        publisher = self.create_publisher(message_class(topic.type_name), name or topic.name,
                                          qos_profile(topic.qos))
        self.outputs.append((publisher, wanted + self.record))
        return publisher

    def missing(self) -> list[str]:
        """Outputs with fewer matched subscribers than they wait for."""
        return [f'{pub.topic_name} ({pub.get_subscription_count()}/{wanted})'
                for pub, wanted in self.outputs if pub.get_subscription_count() < wanted]

    def when_outputs_matched(self, on_ready) -> None:
        """Call ``on_ready`` (which subscribes the node's inputs) once every output is
        matched (:meth:`missing`); in realtime at most ``start_timeout_s`` (then with a
        warning), in lockstep for as long as it takes (the world gives up instead). A node
        subscribes its inputs only when what it publishes is heard, so the world's sample 0
        (sent once the world's own outputs are matched) finds the whole chain listening, in
        one process or many."""
        from rclpy.clock import Clock, ClockType

        started = time.monotonic()
        timer = None

        def check() -> None:
            missing = self.missing()
            timeout = self.get_parameter('start_timeout_s').value
            if missing and (self.mode == 'lockstep' or time.monotonic() - started < timeout):
                return
            if missing:
                self.get_logger().warning(f'going on without {", ".join(missing)}')
            timer.cancel()
            self.destroy_timer(timer)
            on_ready()

        timer = self.create_timer(0.02, check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def subscription(self, topic: FieldTopic, callback, name: str | None = None):
        """A subscription to a contract topic (its type and QoS)."""
        return self.create_subscription(message_class(topic.type_name), name or topic.name,
                                        callback, qos_profile(topic.qos))

    def stats(self) -> dict:
        """What the node did (override)."""
        return {'node': self.get_fully_qualified_name()}
