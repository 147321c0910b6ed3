"""What the field graph's nodes share: their parameters, the scenario, stamps, QoS.

Every field node (:mod:`uwoc_ros.nodes.world`, :mod:`uwoc_ros.nodes.field_robot`,
:mod:`uwoc_ros.nodes.field_recorder`) is a plain rclpy node with these parameters:

* ``params_files`` (string array): the scenario's params files (``config/field.yaml``), read
  over ``config/paper.yaml`` as ``uwoc_sim`` reads them;
* ``agent`` (string): the agent pair (``core/control/agent_pairs.py``: ``oracle``, ...);
* ``steps`` (int, −1: the scenario's), ``run_index`` (int: the run's random streams);
* ``mode`` (``lockstep``: the world waits for both robots' answers; ``realtime``: it steps
  on a wall-clock timer of Δ with the latest answers);
* ``start_time_s`` (t_0 of the stamps), ``start_timeout_s`` (longest wait for the graph);
* ``record`` (bool): a recorder subscribes every topic (each publisher waits for it too).
"""

from __future__ import annotations

from collections.abc import Sequence
import time

from rclpy.node import Node

from uwoc_ros.contract import field_topics as ft
from uwoc_ros.contract.field_topics import FieldTopic
from uwoc_ros.contract.messages import message_class
from uwoc_ros.core.control.agent_pairs import make_agent_pair
from uwoc_ros.core.world.field_schema import FieldConfig, field_config_from_params
from uwoc_ros.nodes.qos import qos_profile
from uwoc_ros.params import MODES, load_params

#: Parameter → (default, description) of every field node.
FIELD_PARAMETERS = {
    'params_files': ([''], "the scenario's params files, read over config/paper.yaml "
                     '(uwoc_field_graph: config/field.yaml)'),
    'agent': ('oracle', 'the agent pair (core/control/agent_pairs.py)'),
    'steps': (-1, "samples N of the run (−1: the scenario's `steps`)"),
    'run_index': (0, "the run's random streams (run r of uwoc_sim)"),
    'mode': ('lockstep', 'lockstep or realtime'),
    'start_time_s': (1.0, 't_0 of the stamps [s]'),
    'start_timeout_s': (120.0, 'longest wait for the outputs to be matched [s] (lockstep: '
                        'then the world gives up, the robot nodes go on waiting)'),
    'record': (True, 'a recorder subscribes every topic (each output waits for it)'),
}
#: The recorder's own parameters (default, description).
RECORDER_PARAMETERS = {
    'bag_dir': ('', 'the bag directory (required; new or empty)'),
    'namespaces': ([ft.WORLD_NAMESPACE, *ft.ROBOT_NAMESPACES],
                   'the namespaces recorded (and /clock)'),
}


def parameter_table_markdown() -> str:
    """docs/graph.md's table of the field nodes' parameters."""
    lines = ['| parameter | default | nodes | description |', '|---|---|---|---|']
    for table, nodes in ((FIELD_PARAMETERS, 'all'), (RECORDER_PARAMETERS, 'recorder')):
        for name, (default, description) in table.items():
            lines.append(f'| `{name}` | `{default!r}` | {nodes} | {description} |')
    return '\n'.join(lines) + '\n'


def load_field_scenario(files: Sequence[str]) -> FieldConfig:
    """The validated field scenario of params files (``config/paper.yaml`` first).

    Raises
    ------
    ValueError
        Naming the file and key at fault, or a scenario the graph cannot run (waypoints).
    """
    files = [f for f in files if f]
    config = field_config_from_params(load_params(files), ', '.join(files))
    if any(robot.motion.kind == 'waypoints' for robot in config.robots):
        raise ValueError('the field graph does not read waypoint files yet: use uwoc_sim for '
                         'field.robot_*.motion.kind waypoints')
    return config


class FieldNode(Node):
    """A field graph node: the shared parameters, the scenario and the agent pair."""

    def __init__(self, name: str, namespace: str = '', **kwargs) -> None:
        super().__init__(name, namespace=namespace, **kwargs)
        for key, (default, _) in FIELD_PARAMETERS.items():
            self.declare_parameter(key, default)
        files = self.get_parameter('params_files').value or []
        self.config = load_field_scenario(list(files))
        self.mode = self.get_parameter('mode').value
        if self.mode not in MODES:
            raise ValueError(f'{self.get_fully_qualified_name()}: mode must be one of '
                             f'{", ".join(MODES)}, got {self.mode!r}')
        self.agent_name = self.get_parameter('agent').value
        self.agents = make_agent_pair(self.agent_name, self.config)
        steps = self.get_parameter('steps').value
        self.steps = self.config.steps if steps < 0 else int(steps)
        self.run_index = int(self.get_parameter('run_index').value)
        self.period_ns = int(round(self.config.sample_period_s * 1e9))
        self.start_ns = int(round(self.get_parameter('start_time_s').value * 1e9))
        self.finished = False
        self.record = 1 if self.get_parameter('record').value else 0
        #: (publisher, subscribers it waits for) of every output.
        self.outputs: list[tuple[object, int]] = []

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
        timeout = self.get_parameter('start_timeout_s').value
        timer = None

        def check() -> None:
            missing = self.missing()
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
