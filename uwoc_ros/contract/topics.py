"""The topic contract of a pair: every topic in ONE table, and the stamp convention.

Each :class:`Topic` says its (relative) name, ROS 2 type, QoS (plain data, converted to an
rclpy profile in :mod:`uwoc_ros.nodes.qos`), the fields of its named-scalar layout, their
units, its ``frame_id``, and which nodes publish and subscribe it. The publishers wait for the
subscribers listed here (restricted to the pair's ``expected_nodes``) before they start, the
channel waits for all of them before step 0, docs/graph.md's topic table is generated from
here, and the scorer finds its topics by these names. How a message is packed and unpacked is
:mod:`uwoc_ros.contract.messages`.

Topic names are relative, so a pair runs under a namespace (``/pair1/photodiode``); only the
clock is global in ROS and is remapped per pair by the launcher (``/clock:=/pair1/clock``).

Stamps: every message about sample k carries the channel's time of that sample,
``t_k = t_0 + k Δ`` in integer nanoseconds (the sim time in lockstep), so the step index of
any message is ``round((stamp − t_0) / Δ)``; a command carries the stamp of the estimate it
was computed from.

Pure Python: importing the contract imports no ROS package.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The nodes of a pair, one executable each.
NODES = ('transmitter', 'channel', 'estimator', 'controller', 'recorder')
#: The node that records every topic of its namespace.
RECORDER = 'recorder'
#: Prefix of the one JSON line every node prints on stdout at exit (read by the graph runner).
STATS_PREFIX = 'UWOC_STATS '
NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Qos:
    """A QoS profile as plain data (the rmw policy names).

    Attributes
    ----------
    reliability : str
        ``reliable`` or ``best_effort``.
    durability : str
        ``volatile`` or ``transient_local`` (latched: a late joiner gets the history).
    history : str
        ``keep_all`` or ``keep_last``.
    depth : int
        History depth for ``keep_last`` (unused with ``keep_all``).
    """

    reliability: str
    durability: str
    history: str
    depth: int = 0

    def describe(self) -> str:
        """``reliable, keep_all, volatile`` (the docs' QoS column)."""
        history = self.history if self.history == 'keep_all' else f'keep_last {self.depth}'
        return f'{self.reliability}, {history}, {self.durability}'


#: History depth of every stream (docs/reliability.md, "QoS"): reliable KEEP_LAST, so a
#: subscriber that does not acknowledge (a stalled or frozen outside reader) holds at most this
#: many samples per writer in the publisher's memory and never blocks it, while one sample per
#: step and topic leaves a lagging recorder this many steps (≥ 2 s of lockstep, 100 s at
#: Δ = 0.1 s) before it would lose any. The loop topics have one sample in flight (lockstep).
STREAM_DEPTH = 1000
#: Every stream of the graph.
STREAM = Qos('reliable', 'volatile', 'keep_last', STREAM_DEPTH)
#: Set-point schedule and link parameters: latched, a late joiner gets the whole history.
LATCHED = Qos('reliable', 'transient_local', 'keep_all')


@dataclass(frozen=True)
class Topic:
    """A topic of the graph.

    Attributes
    ----------
    name : str
        Relative topic name (``/clock`` is the one absolute name).
    type_name : str
        ROS 2 type, ``pkg/msg/Type``.
    qos : Qos
    units : str
        What the fields mean and their units (the docs' content column).
    publishers : tuple of str
        Nodes that publish it.
    subscribers : tuple of str
        Nodes that subscribe to it whenever they run (the recorder records every topic); a
        publisher waits for those of them that are expected in the pair.
    fields : tuple of str
        ``sensor_msgs/JointState`` layouts: ``name[i]`` labels ``position[i]``.
    optional_subscribers : tuple of str
        Nodes that subscribe in some modes only (not waited for).
    frame_id : str
        ``header.frame_id`` of its messages.
    loop : bool
        A topic of the control loop (photodiode → estimator → controller → channel): delivered
        intra-process in single-process mode.
    """

    name: str
    type_name: str
    qos: Qos
    units: str
    publishers: tuple[str, ...]
    subscribers: tuple[str, ...]
    fields: tuple[str, ...] = ()
    optional_subscribers: tuple[str, ...] = ()
    frame_id: str = ''
    loop: bool = False

    @property
    def latched(self) -> bool:
        """Transient-local durability."""
        return self.qos.durability == 'transient_local'


CLOCK = Topic(
    '/clock', 'rosgraph_msgs/msg/Clock', STREAM,
    "sim time t_k (lockstep only); every node's time source subscribes (use_sim_time)",
    ('channel',), ('transmitter', RECORDER))
PHOTODIODE = Topic(
    'photodiode', 'sensor_msgs/msg/JointState', STREAM,
    'position = [Vd_k (V), ψ_k (rad), u_{k−1} as applied by the channel (rad/step²)]',
    ('channel',), ('estimator', RECORDER), fields=('vd', 'psi', 'applied_command'), loop=True)
TRUTH = Topic(
    'truth', 'sensor_msgs/msg/JointState', STREAM,
    'position = [x1 (V), x2 φ (rad), x3 φ̇ (rad/step)] of sample k; scoring only',
    ('channel',), (RECORDER,), fields=('x1', 'x2', 'x3'))
ESTIMATE = Topic(
    'estimate', 'geometry_msgs/msg/PoseWithCovarianceStamped', STREAM,
    'pose.position.{x,y,z} = x̂_k = [x̂1 (V), x̂2 (rad), x̂3 (rad/step)]; covariance[0:3, 0:3] '
    'of the 6×6 row-major matrix = P_k, other entries 0',
    ('estimator',), ('controller', RECORDER), loop=True)
COMMAND = Topic(
    'command', 'geometry_msgs/msg/AccelStamped', STREAM,
    'accel.angular.z = u_k (rad/step²), stamp of the estimate it answers (the estimator '
    'reads the applied command from photodiode instead)',
    ('controller',), ('channel', RECORDER), loop=True)
# The set-point schedule travels as one latched message per entry: [r2, r3] plus the entry's
# place in its schedule revision, so a subscriber knows when it holds a complete schedule.
SETPOINT = Topic(
    'setpoint', 'sensor_msgs/msg/JointState', LATCHED,
    'position = [r2 (rad), r3 (rad/step), revision, index, count]: r in effect from the stamp '
    'on; entry index of count of schedule revision (the whole schedule is published at start '
    'and on every change)',
    ('transmitter',), ('controller', RECORDER), fields=('x2', 'x3', 'revision', 'index', 'count'))
TRANSMITTER_MOTION = Topic(
    'transmitter/motion', 'sensor_msgs/msg/JointState', STREAM,
    'position = [bearing b_k of the transmitter (rad)] at every step: a report; the channel '
    'applies the profile of transmitter/link',
    ('transmitter',), (RECORDER,), fields=('bearing',))
TRANSMITTER_LINK = Topic(
    'transmitter/link', 'diagnostic_msgs/msg/DiagnosticArray', LATCHED,
    'LED / water / link-budget parameters and the motion profile (motion.*, '
    'core/world/motion.py) as key–value pairs (SI units)',
    ('transmitter',), ('channel', RECORDER))
DIAGNOSTICS = Topic(
    'diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', STREAM,
    'per-node status as key–value strings: counters, solve time, deadline misses (the '
    "transmitter reads the channel's `run started` in real time); the scorer reads the "
    'per-step topics instead',
    ('channel', 'estimator', 'controller', RECORDER), (RECORDER,),
    optional_subscribers=('transmitter',))

# ---- per-step figures: named scalars of each step, recorded and scored ---------------------
# Every field is a float (a flag is 0 or 1, a code an index into the lists below); a field the
# node has no value for at that step (an LQR has no solver iterations) is NaN, documented as
# such, never a made-up number. Counters are cumulative since the node started.

#: ``controller/step`` ``status``: the index of the controller's status in this list
#: (``fallback:<reason>`` counts as ``fallback``; any other status as len(list)).
CONTROLLER_STATUSES = ('ok', 'fallback', 'nonfinite_input', 'nonfinite_command',
                       'stale_estimate', 'untrusted_estimate')
CONTROLLER_STEP = Topic(
    'controller/step', 'sensor_msgs/msg/JointState', STREAM,
    'one message per command, stamped as the command: u_k as sent and as the law asked, the '
    'bound u_max (rad/step²), the set-point r2 used (rad), status (index in '
    'CONTROLLER_STATUSES), violated / clipped (0/1), compute time of the node and the '
    "solver's own (s), solver iterations, active constraint kinds, largest slack (rad), BER "
    "box released (0/1), fallbacks, safe commands, switches so far, the MPC's exact shortcut "
    'taken (0/1: the unconstrained plan returned without the solver); NaN where the controller '
    'has none (solver figures of LQR, PID, P; compute time of a safe command)',
    ('controller',), (RECORDER,),
    fields=('command', 'raw_command', 'u_max', 'setpoint', 'status', 'violated', 'clipped',
            'compute_time_s', 'solve_time_s', 'iterations', 'active_constraints', 'slack',
            'ber_released', 'fallbacks', 'safe_commands', 'switches', 'shortcut'))
ESTIMATOR_STEP = Topic(
    'estimator/step', 'sensor_msgs/msg/JointState', STREAM,
    'one message per estimate, stamped as the estimate: the sample rejected (0/1) and why '
    '(1 + index in core/safety.py REJECT_REASONS, 0: accepted), a predict-only step (0/1); '
    'rejections, predict-only steps, updates, scan-phase re-learnings so far; trace of P_k '
    '(state units²)',
    ('estimator',), (RECORDER,),
    fields=('rejected', 'reject_reason', 'predict_only', 'rejections', 'predict_only_steps',
            'updates', 'scan_phase_relearned', 'covariance_trace'))
CHANNEL_STEP = Topic(
    'channel/step', 'sensor_msgs/msg/JointState', STREAM,
    "one message per sample, stamped t_k: the step's command was missing (0/1: a deadline "
    'miss, u_{k−1} repeated or the timeout policy), NaN / fade injected into Vd_k (0/1); '
    'deadline misses, late commands, actuator timeouts so far; the planned run length (steps)',
    ('channel',), (RECORDER,),
    fields=('missed_command', 'fault_nan', 'fault_fade', 'deadline_misses', 'late_commands',
            'timeout_commands', 'steps_planned'))

#: Every topic of a pair, in the order of the docs' table.
TOPICS: tuple[Topic, ...] = (CLOCK, PHOTODIODE, TRUTH, ESTIMATE, COMMAND, SETPOINT,
                             TRANSMITTER_MOTION, TRANSMITTER_LINK, CONTROLLER_STEP,
                             ESTIMATOR_STEP, CHANNEL_STEP, DIAGNOSTICS)
TOPICS_BY_NAME: dict[str, Topic] = {topic.name: topic for topic in TOPICS}
#: Topics delivered intra-process in single-process mode.
LOOP_TOPICS: tuple[str, ...] = tuple(topic.name for topic in TOPICS if topic.loop)


def published_by(node: str) -> tuple[Topic, ...]:
    """The topics ``node`` publishes."""
    return tuple(topic for topic in TOPICS if node in topic.publishers)


def subscribed_by(node: str) -> tuple[Topic, ...]:
    """The topics ``node`` always subscribes to."""
    return tuple(topic for topic in TOPICS if node in topic.subscribers)


def period_ns(seconds: float) -> int:
    """Δ (or t_0) in integer nanoseconds: stamps are t_0 + k Δ exactly."""
    return int(round(seconds * 1e9))


def step_of_stamp(stamp_ns: int, start_ns: int, sample_period_s: float) -> int:
    """Step index of a message from its stamp, ``round((stamp − t_0) / Δ)``."""
    return round((stamp_ns - start_ns) / (sample_period_s * 1e9))
