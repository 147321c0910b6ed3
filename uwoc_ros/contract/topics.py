"""The topic contract of a pair: every topic in ONE table, and the stamp convention.

Each :class:`Topic` says its (relative) name, ROS 2 type, QoS (plain data, converted to an
rclpy profile in :mod:`uwoc_ros.nodes.qos`), the fields of its named-scalar layout, their
units, its ``frame_id``, and which nodes publish and subscribe it. The publishers wait for the
subscribers listed here (restricted to the pair's ``expected_nodes``) before they start, the
channel waits for all of them before step 0, docs/graph.md's topic table is generated from
here, and the scorer finds its topics by these names. How a message is packed and unpacked is
:mod:`uwoc_ros.contract.messages`.

Topic names are relative, so a pair runs under a namespace (``/pair1/photodiode``); the clock
is global in ROS and is remapped per pair by the launcher (``/clock:=/pair1/clock``), and
``/diagnostics`` is the one absolute topic that every node of every pair shares, as ROS tools
expect (statuses told apart by name and ``hardware_id``).

Units: every field is in SI units (V, rad, rad/s, rad/s², s; REP-103); the paper's per-step
units (rad/step, rad/step²) live only inside the core (the paper model) and the scorer, which
convert with :mod:`uwoc_ros.core.units` through the contract's pack and unpack functions.
``frame_id`` is ``<robot>/<frame>`` (REP-105 style) with the robot of the publishing node (its
``robot`` parameter; empty: :func:`default_robot`).

Stamps: every message about sample k carries the channel's time of that sample,
``t_k = t_0 + k Δ`` in integer nanoseconds (the sim time in lockstep), so the step index of
any message is ``round((stamp − t_0) / Δ)``; a command carries the stamp of the estimate it
was computed from. ``/diagnostics`` arrays are stamped with the publishing node's clock at the
update (sim time in lockstep), as diagnostic_updater does.

Pure Python: importing the contract imports no ROS package.
"""

from __future__ import annotations

from dataclasses import dataclass

from uwoc_ros.core.units import PER_S, PER_S2, SAME

#: The nodes of a pair, one executable each.
NODES = ('transmitter', 'channel', 'estimator', 'controller', 'recorder')
#: The node that records every topic of its namespace.
RECORDER = 'recorder'
#: The recorder's hidden node for the loop topics in real time (``nodes/recorder.py``): its
#: subscriptions are the recorder's.
RECORDER_LOOP_NODE = '_recorder_loop'
#: ROS node name → the graph node it belongs to, for the names that differ.
GRAPH_NODE_OF = {RECORDER_LOOP_NODE: RECORDER}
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
#: How long a recorder told to stop goes on taking what is still queued in its readers (it
#: stops earlier once nothing arrives for 0.5 s): a recorder ``STREAM_DEPTH`` steps behind
#: holds ≈ 10 topics × 1000 samples, which it takes in ≈ 10 s on a busy 2-core machine. The
#: graph runner waits this long plus its stop timeout before it kills the recorder.
RECORDER_DRAIN_S = 30.0
#: How long a lockstep transmitter told to stop goes on reporting the clock ticks still
#: queued (it stops earlier once none arrives for 0.2 s): inside the graph's stop timeout.
TRANSMITTER_DRAIN_S = 5.0
#: Each node's drain bound at a stop (the nodes not listed take nothing more): the graph
#: runner waits this long beyond its stop timeout before it kills the node.
DRAIN_S = {'recorder': RECORDER_DRAIN_S, 'transmitter': TRANSMITTER_DRAIN_S}
#: Every stream of the graph.
STREAM = Qos('reliable', 'volatile', 'keep_last', STREAM_DEPTH)
#: Set-point schedule and link parameters: latched, a late joiner gets the whole history.
LATCHED = Qos('reliable', 'transient_local', 'keep_all')
#: ``/diagnostics``: what diagnostic_updater offers (reliable, volatile, a bounded history).
DIAGNOSTICS_QOS = Qos('reliable', 'volatile', 'keep_last', 100)


@dataclass(frozen=True)
class Field:
    """One named scalar of a topic: its name, SI unit on the topic and conversion kind.

    Attributes
    ----------
    name : str
        ``name[i]`` of a JointState layout (or the message field, e.g. ``accel.angular.z``).
    unit : str
        SI unit on the topic (``''``: a count, flag or code).
    kind : str
        How the paper's per-step unit relates (:mod:`uwoc_ros.core.units`): ``SAME``,
        ``PER_S`` (rad/step ↔ rad/s) or ``PER_S2`` (rad/step² ↔ rad/s²).
    meaning : str
        What it is (the docs' field table).
    """

    name: str
    unit: str
    kind: str = SAME
    meaning: str = ''


@dataclass(frozen=True)
class Topic:
    """A topic of the graph.

    Attributes
    ----------
    name : str
        Relative topic name (``/clock`` and ``/diagnostics`` are absolute).
    type_name : str
        ROS 2 type, ``pkg/msg/Type``.
    qos : Qos
    units : str
        What the topic carries (the docs' content column); the unit of every field is in
        ``field_specs``.
    publishers : tuple of str
        Nodes that publish it.
    subscribers : tuple of str
        Nodes that subscribe to it whenever they run (the recorder records every topic); a
        publisher waits for those of them that are expected in the pair.
    field_specs : tuple of Field
        The named scalars: for a ``sensor_msgs/JointState`` layout ``name[i]`` labels
        ``position[i]`` (in SI units); for another type the message fields.
    optional_subscribers : tuple of str
        Nodes that subscribe in some modes only (not waited for).
    frame : str
        ``header.frame_id`` is ``<robot>/<frame>`` (REP-105 style) with the publishing
        node's robot (:func:`frame_id`); empty: no header or an empty frame_id.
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
    field_specs: tuple[Field, ...] = ()
    optional_subscribers: tuple[str, ...] = ()
    frame: str = ''
    loop: bool = False

    @property
    def latched(self) -> bool:
        """Transient-local durability."""
        return self.qos.durability == 'transient_local'

    @property
    def fields(self) -> tuple[str, ...]:
        """Names of the JointState layout (empty for other types)."""
        if self.type_name != JOINT_STATE:
            return ()
        return tuple(spec.name for spec in self.field_specs)

    @property
    def kinds(self) -> tuple[str, ...]:
        """Conversion kind of each field (:mod:`uwoc_ros.core.units`)."""
        return tuple(spec.kind for spec in self.field_specs)


JOINT_STATE = 'sensor_msgs/msg/JointState'
#: The two robots of a pair: the receiver (photodiode on a gimbal: channel, estimator,
#: controller, recorder) and the transmitter (LED).
ROLE_OF_NODE = {'transmitter': 'transmitter', 'channel': 'receiver', 'estimator': 'receiver',
                'controller': 'receiver', RECORDER: 'receiver'}
ROLES = ('receiver', 'transmitter')


def default_robot(namespace: str, role: str) -> str:
    """The robot name of a role in a namespace when the ``robot`` parameter is empty:
    ``pair1/receiver`` in ``/pair1``, ``receiver`` in the root namespace (unique per pair, so
    the statuses of concurrent pairs on the absolute ``/diagnostics`` stay apart)."""
    prefix = namespace.strip('/')
    return f'{prefix}/{role}' if prefix else role


def frame_id(robot: str, topic: Topic) -> str:
    """``header.frame_id`` of ``topic`` published by ``robot``: ``<robot>/<frame>``."""
    return f'{robot}/{topic.frame}' if topic.frame else ''


def _named(*specs: tuple) -> tuple[Field, ...]:
    return tuple(Field(*spec) for spec in specs)


_STATE = (('amplitude', 'V', SAME, 'x1: peak photodiode voltage at perfect alignment'),
          ('gimbal_angle', 'rad', SAME, 'x2 = φ: pointing error of the receiver gimbal'),
          ('gimbal_rate', 'rad/s', PER_S, "x3 = φ̇ (x3 / Δ of the paper's rad/step)"))
_COUNTER = ''

CLOCK = Topic(
    '/clock', 'rosgraph_msgs/msg/Clock', STREAM,
    "sim time t_k (lockstep only); every node's time source subscribes (use_sim_time)",
    ('channel',), ('transmitter', RECORDER), _named(('clock', 's', SAME, 't_k')))
PHOTODIODE = Topic(
    'photodiode', JOINT_STATE, STREAM,
    'sample k: Vd_k, the scan offset ψ_k and the command u_{k−1} the channel applied',
    ('channel',), ('estimator', RECORDER), _named(
        ('vd', 'V', SAME, 'Vd_k: photodiode output voltage'),
        ('psi', 'rad', SAME, 'ψ_k: scan offset of the gimbal'),
        ('applied_command', 'rad/s²', PER_S2,
         'u_{k−1} as applied by the channel (gimbal angular acceleration)')),
    frame='photodiode', loop=True)
TRUTH = Topic(
    'truth', JOINT_STATE, STREAM, 'the true state x_k of sample k; scoring only',
    ('channel',), (RECORDER,), _named(*_STATE), frame='gimbal')
ESTIMATE = Topic(
    'estimate', JOINT_STATE, STREAM,
    'x̂_k and its covariance P_k (every entry of the symmetric 3×3, in SI units)',
    ('estimator',), ('controller', RECORDER), _named(
        *_STATE,
        ('var_amplitude', 'V²', SAME, 'P11'),
        ('var_gimbal_angle', 'rad²', SAME, 'P22'),
        ('var_gimbal_rate', 'rad²/s²', PER_S2, 'P33'),
        ('cov_amplitude_gimbal_angle', 'V·rad', SAME, 'P12 = P21'),
        ('cov_amplitude_gimbal_rate', 'V·rad/s', PER_S, 'P13 = P31'),
        ('cov_gimbal_angle_rate', 'rad²/s', PER_S, 'P23 = P32')),
    frame='gimbal', loop=True)
#: A named joint angle and its named rate: the angle's JointState ``velocity`` carries the
#: rate too (truth, estimate, set-point), so tools see the gimbal as a joint.
JOINT_RATES = {'gimbal_angle': 'gimbal_rate'}
#: (row, col) of P of each covariance field of ``estimate``, in its order after the state.
ESTIMATE_COVARIANCE_INDEX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
COMMAND = Topic(
    'command', 'geometry_msgs/msg/AccelStamped', STREAM,
    'u_k as the angular acceleration of the gimbal about its axis, stamped as the estimate '
    'it answers (the estimator reads the applied command from photodiode instead)',
    ('controller',), ('channel', RECORDER), _named(
        ('accel.angular.z', 'rad/s²', PER_S2, "u_k (u_k / Δ² of the paper's rad/step²); "
         'the other components 0')),
    frame='gimbal', loop=True)
# The set-point schedule travels as one latched message per entry: [r2, r3] plus the entry's
# place in its schedule revision, so a subscriber knows when it holds a complete schedule.
SETPOINT = Topic(
    'setpoint', JOINT_STATE, LATCHED,
    'one entry of the set-point schedule, in effect from its stamp on (the whole schedule is '
    'published at start and on every change, as a new revision)',
    ('transmitter',), ('controller', RECORDER), _named(
        ('gimbal_angle', 'rad', SAME, 'r2'), ('gimbal_rate', 'rad/s', PER_S, 'r3'),
        ('revision', _COUNTER, SAME, 'schedule revision'),
        ('index', _COUNTER, SAME, 'entry index in the revision'),
        ('count', _COUNTER, SAME, 'entries in the revision')),
    frame='base_link')
TRANSMITTER_MOTION = Topic(
    'transmitter/motion', JOINT_STATE, STREAM,
    'the bearing of the transmitter at every step: a report; the channel applies the profile '
    'of transmitter/link',
    ('transmitter',), (RECORDER,), _named(('bearing', 'rad', SAME, 'b_k')), frame='base_link')
TRANSMITTER_LINK = Topic(
    'transmitter/link', 'diagnostic_msgs/msg/DiagnosticArray', LATCHED,
    'LED / water / link-budget parameters and the motion profile (motion.*, '
    'core/world/motion.py) as key–value pairs, the units in the key names (the motion '
    "profile keeps its parameters' names: motion.rate_rad_per_step, motion.period_steps); "
    'not a health status',
    ('transmitter',), ('channel', RECORDER), frame='led')
DIAGNOSTICS = Topic(
    '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', DIAGNOSTICS_QOS,
    'health at ~1 Hz of the steady clock (diagnostic_updater style): one array per node with '
    "the statuses `<node>: <check>` (frequency, timestamps, the node's own counters), "
    'hardware_id = its robot, level OK / WARN / ERROR with a message that says why; the '
    'scorer reads the per-step topics instead',
    ('transmitter', 'channel', 'estimator', 'controller', RECORDER), (RECORDER,))

# ---- per-step figures: named scalars of each step, recorded and scored ---------------------
# Every field is a float (a flag is 0 or 1, a code an index into the lists below); a field the
# node has no value for at that step (an LQR has no solver iterations) is NaN, documented as
# such, never a made-up number. Counters are cumulative since the node started.

#: ``controller/step`` ``status``: the index of the controller's status in this list
#: (``fallback:<reason>`` counts as ``fallback``; any other status as len(list)).
CONTROLLER_STATUSES = ('ok', 'fallback', 'nonfinite_input', 'nonfinite_command',
                       'stale_estimate', 'untrusted_estimate')
CONTROLLER_STEP = Topic(
    'controller/step', JOINT_STATE, STREAM,
    'one message per command, stamped as the command; NaN where the controller has none '
    '(solver figures of LQR, PID, P; compute time of a safe command)',
    ('controller',), (RECORDER,), _named(
        ('command', 'rad/s²', PER_S2, 'u_k as sent'),
        ('raw_command', 'rad/s²', PER_S2, 'u_k as the law asked (before the bound)'),
        ('u_max', 'rad/s²', PER_S2, 'the bound on |u|'),
        ('setpoint', 'rad', SAME, 'r2 used'),
        ('status', _COUNTER, SAME, 'index in CONTROLLER_STATUSES'),
        ('violated', _COUNTER, SAME, '|raw| > u_max (0/1)'),
        ('clipped', _COUNTER, SAME, 'the command was clipped (0/1)'),
        ('compute_time_s', 's', SAME, 'compute time of the node'),
        ('solve_time_s', 's', SAME, "the solver's own time"),
        ('iterations', _COUNTER, SAME, 'solver iterations'),
        ('active_constraints', _COUNTER, SAME, 'active constraint kinds'),
        ('slack', 'rad', SAME, 'largest slack'),
        ('ber_released', _COUNTER, SAME, 'BER box released (0/1)'),
        ('fallbacks', _COUNTER, SAME, 'fallbacks so far'),
        ('safe_commands', _COUNTER, SAME, 'safe commands so far'),
        ('switches', _COUNTER, SAME, 'controller switches so far'),
        ('shortcut', _COUNTER, SAME, "the MPC's exact shortcut taken (0/1: the unconstrained "
         'plan returned without the solver)'),
        ('switches_in_step', _COUNTER, SAME, 'controller switches since the previous command '
         '(two switches inside one step: 2)')),
    frame='gimbal')
ESTIMATOR_STEP = Topic(
    'estimator/step', JOINT_STATE, STREAM,
    'one message per estimate, stamped as the estimate',
    ('estimator',), (RECORDER,), _named(
        ('rejected', _COUNTER, SAME, 'the sample was rejected (0/1)'),
        ('reject_reason', _COUNTER, SAME, '1 + index in core/safety.py REJECT_REASONS, 0: '
         'accepted'),
        ('predict_only', _COUNTER, SAME, 'a predict-only step (0/1)'),
        ('rejections', _COUNTER, SAME, 'rejections so far'),
        ('predict_only_steps', _COUNTER, SAME, 'predict-only steps so far'),
        ('updates', _COUNTER, SAME, 'updates so far'),
        ('scan_phase_relearned', _COUNTER, SAME, 'scan-phase re-learnings so far'),
        ('covariance_trace', 'SI²', SAME, 'trace of P_k in SI units (V² + rad² + rad²/s²)')),
    frame='gimbal')
CHANNEL_STEP = Topic(
    'channel/step', JOINT_STATE, STREAM,
    'one message per sample, stamped t_k',
    ('channel',), (RECORDER,), _named(
        ('missed_command', _COUNTER, SAME, "the step's command was missing (0/1: a deadline "
         'miss, u_{k−1} repeated or the timeout policy)'),
        ('fault_nan', _COUNTER, SAME, 'NaN injected into Vd_k (0/1)'),
        ('fault_fade', _COUNTER, SAME, 'fade injected into Vd_k (0/1)'),
        ('deadline_misses', _COUNTER, SAME, 'deadline misses so far'),
        ('late_commands', _COUNTER, SAME, 'late commands so far'),
        ('timeout_commands', _COUNTER, SAME, 'actuator timeouts so far'),
        ('steps_planned', 'step', SAME, 'the planned run length'),
        ('step', 'step', SAME, 'k, the index of the sample (t_0 = stamp − k Δ)')),
    optional_subscribers=('transmitter',), frame='photodiode')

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
