"""The topic contract of the two-robot field graph (issue 14 item 8): every topic in ONE table.

One world node (``/world``: the water, both photodiodes, both gimbals and IMUs, the robots'
motion: :class:`uwoc_ros.core.world.field.FieldWorld`) and, per robot under its own namespace
(``/robot_a``, ``/robot_b``), its estimator, its controller and its transmitter (the robot's
LED driver). A robot's nodes see only what its hardware gives: ``photodiode`` (Vd and the
frame its receiver decoded), ``joint_states`` (the gimbal encoders) and ``imu`` (the rate
gyro); ``truth`` is for scoring (and for the ``oracle``'s estimator, which is fed the truth
by definition). Anything a robot tells the other leaves on its own ``led`` topic (what its
LED modulates in the next sample) and reaches the other robot only inside that robot's
``photodiode`` message of a sample whose counted BER is under the FEC limit (``rx_valid`` 1);
in any other sample the frame is lost (``rx_valid`` 0, the slots 0). There is no other path
between the robots.

Stamps: every message about sample k carries ``t_k = t_0 + k Δ`` (integer nanoseconds, the
field graph's ``start_time_s`` and ``sample_period_s``); the estimate, the command, the
message to send and the LED frame answering sample k carry the stamp of sample k.

Units: SI (V, rad, rad/s, rad/s², m, W, s; REP-103). The gimbal axes are ``[pan, tilt]``.
Pure Python: importing this imports no ROS package.
"""

from __future__ import annotations

from dataclasses import dataclass

from uwoc_ros.contract.topics import LATCHED, STREAM, Qos

#: The robots' namespaces (robot A, robot B), in the world's robot order.
ROBOT_NAMESPACES = ('/robot_a', '/robot_b')
#: The world node's namespace.
WORLD_NAMESPACE = '/world'
#: The nodes of one robot, one class each.
ROBOT_NODES = ('estimator', 'controller', 'transmitter')
#: Every node of the field graph (``recorder``: the bag of every namespace).
FIELD_NODES = ('world', *ROBOT_NODES, 'recorder')
#: Every bag topic is recorded reliable and complete (the recorder's subscription QoS).
RECORD_QOS = Qos('reliable', 'volatile', 'keep_all')


@dataclass(frozen=True)
class FieldTopic:
    """One topic of the field graph.

    Attributes
    ----------
    name : str
        Relative name (under a robot's namespace, or ``/world``); ``/clock`` is absolute.
    type_name : str
        ROS 2 type.
    description : str
        What it carries (the docs' table).
    publisher : str
        The node that publishes it.
    subscribers : tuple of str
        The nodes that subscribe (the recorder subscribes every topic).
    fields : tuple of str
        The named scalars of a JointState (``name[i]``) with their unit, ``name [unit]``;
        for another type its fields.
    per_robot : bool
        One topic per robot namespace (else one under ``/world``).
    qos : Qos
    """

    name: str
    type_name: str
    description: str
    publisher: str
    subscribers: tuple[str, ...]
    fields: tuple[str, ...]
    per_robot: bool = True
    qos: Qos = STREAM

    @property
    def names(self) -> tuple[str, ...]:
        """The JointState names (the fields without their units)."""
        return tuple(field.split(' [', 1)[0] for field in self.fields)

    def full_names(self) -> tuple[str, ...]:
        """The absolute topic names (one per robot, or the world's one)."""
        if self.name.startswith('/'):
            return (self.name,)
        if self.per_robot:
            return tuple(f'{ns}/{self.name}' for ns in ROBOT_NAMESPACES)
        return (f'{WORLD_NAMESPACE}/{self.name}',)


JOINT_STATE = 'sensor_msgs/msg/JointState'
#: The gimbal joints of a robot (``joint_states``, ``command``).
GIMBAL_JOINTS = ('pan', 'tilt')


def message_fields(slots: int) -> tuple[str, ...]:
    """The named slots of a robot-to-robot message (``field.messages.slots`` of them)."""
    return tuple(f'slot_{i} [-]' for i in range(slots))


FIELD_CLOCK = FieldTopic(
    '/clock', 'rosgraph_msgs/msg/Clock', 'sim time t_k (lockstep only)', 'world', (),
    ('clock [s]',))
PHOTODIODE = FieldTopic(
    'photodiode', JOINT_STATE,
    "sample k at the robot's photodiode: Vd_k (mean over the sample window) and the frame "
    "decoded from the other robot's LED (valid only if the sample's counted BER is under "
    'the FEC limit; else lost: rx_valid 0, slots 0)', 'world', ('estimator',),
    ('vd [V]', 'rx_valid [0/1]', '... slot_i [-] (field.messages.slots)'))
JOINT_STATES = FieldTopic(
    'joint_states', JOINT_STATE,
    'the gimbal encoders at t_k (noise and quantisation included); name pan, tilt (their '
    'limits: gimbal_limits)',
    'world', ('estimator',), ('pan [rad]', 'tilt [rad]'))
GIMBAL_LIMITS = FieldTopic(
    'gimbal_limits', JOINT_STATE,
    "the gimbal's joint limits (what a URDF would say; latched, published once at start, "
    'stamped t_0): the angle range, rate and acceleration limit per axis', 'world', (),
    ('pan_lower, pan_upper, tilt_lower, tilt_upper [rad]', 'pan_rate, tilt_rate [rad/s]',
     'pan_accel, tilt_accel [rad/s²]'), qos=LATCHED)
IMU = FieldTopic(
    'imu', 'sensor_msgs/msg/Imu',
    "the body's rate gyro at t_k (noise and bias included), body frame; orientation and "
    'linear acceleration not given (covariance[0] = -1)', 'world', ('estimator',),
    ('angular_velocity.x [rad/s]', 'angular_velocity.y [rad/s]',
     'angular_velocity.z [rad/s]'))
TRUTH = FieldTopic(
    'truth', JOINT_STATE,
    'what is true for the robot at t_k and what its gimbal did over the sample: scoring, '
    "and the oracle's estimator only", 'world', ('estimator (oracle)',),
    ('pointing_error [rad]', 'scan_centre_error [rad]', 'los_pan [rad]', 'los_tilt [rad]',
     'los_pan_rate [rad/s]', 'los_tilt_rate [rad/s]', 'gimbal_pan [rad]',
     'gimbal_tilt [rad]', 'gimbal_pan_rate [rad/s]', 'gimbal_tilt_rate [rad/s]',
     'distance [m]', 'accel_pan [rad/s²]', 'accel_tilt [rad/s²]',
     'limited_substeps [count]'))
ESTIMATE = FieldTopic(
    'estimate', JOINT_STATE,
    "the estimator's answer to sample k: the sample as sensed (the core's field agents "
    'estimate and act in one object, run by the controller node); for the oracle first the '
    'true LOS and gimbal state', 'estimator', ('controller',),
    ('oracle only: los_pan, los_tilt [rad], los_pan_rate, los_tilt_rate [rad/s], gimbal_pan, '
     'gimbal_tilt [rad], gimbal_pan_rate, gimbal_tilt_rate [rad/s]',
     'vd [V], encoder_pan, encoder_tilt [rad], gyro_x, gyro_y, gyro_z [rad/s], '
     'rx_valid [0/1], slot_i [-]'))
COMMAND = FieldTopic(
    'command', JOINT_STATE,
    'the gimbal command answering sample k, applied over the next sample (after the '
    "gimbal's latency): per axis the angular acceleration (rad/s²) or the target angle (rad), "
    "per the agent's command mode; and the scan offset included in it",
    'controller', ('world',),
    ('pan [rad/s² or rad]', 'tilt [rad/s² or rad]', 'scan_pan [rad]', 'scan_tilt [rad]'))
TX_MESSAGE = FieldTopic(
    'tx_message', JOINT_STATE,
    'what the controller asks the LED to send to the other robot in the next sample',
    'controller', ('transmitter',), ('slot_i [-] (field.messages.slots)',))
LED = FieldTopic(
    'led', JOINT_STATE,
    "the LED driver's frame for the next sample: what the LED modulates (the world delivers it "
    "to the other robot's photodiode only if that sample's BER is under the FEC limit)",
    'transmitter', ('world',), ('slot_i [-] (field.messages.slots)',))
LINK = FieldTopic(
    'link', JOINT_STATE,
    'both directions of sample k: bits sent, counted bit errors, the window-mean BER, '
    'delivered (counted BER under the FEC limit), mean received power and electrical SNR',
    'world', (), ('bits [count]', '<d>_bit_errors [count]', '<d>_window_ber [-]',
                  '<d>_delivered [0/1]', '<d>_mean_power [W]', '<d>_snr [dB]',
                  '(d: a_to_b, b_to_a)'), per_robot=False)

#: Every topic of the field graph, in the docs' order.
FIELD_TOPICS: tuple[FieldTopic, ...] = (FIELD_CLOCK, PHOTODIODE, JOINT_STATES, GIMBAL_LIMITS,
                                        IMU, TRUTH, ESTIMATE, COMMAND, TX_MESSAGE, LED, LINK)
#: The names of ``gimbal_limits``.
GIMBAL_LIMIT_NAMES = ('pan_lower', 'pan_upper', 'tilt_lower', 'tilt_upper', 'pan_rate',
                      'tilt_rate', 'pan_accel', 'tilt_accel')
#: The scalars of ``truth`` in order.
TRUTH_NAMES = TRUTH.names
#: The oracle estimate's scalars.
ORACLE_ESTIMATE_NAMES = ('los_pan', 'los_tilt', 'los_pan_rate', 'los_tilt_rate', 'gimbal_pan',
                         'gimbal_tilt', 'gimbal_pan_rate', 'gimbal_tilt_rate')
#: The link figures per direction (``<direction>_<figure>``).
LINK_FIGURES = ('bit_errors', 'window_ber', 'delivered', 'mean_power', 'snr')


def recorded_topics() -> list[tuple[str, str]]:
    """(absolute name, type) of every topic the field recorder writes."""
    return [(name, topic.type_name) for topic in FIELD_TOPICS for name in topic.full_names()]


def topic_table_markdown() -> str:
    """docs/graph.md's table of the field graph's topics."""
    lines = ['| topic | type | publisher → subscribers | QoS | fields [unit] | content |',
             '|---|---|---|---|---|---|']
    for topic in FIELD_TOPICS:
        where = ('/clock' if topic.name.startswith('/') else
                 f'/robot_{{a,b}}/{topic.name}' if topic.per_robot
                 else f'{WORLD_NAMESPACE}/{topic.name}')
        subs = ', '.join((*topic.subscribers, 'recorder'))
        lines.append(f'| `{where}` | `{topic.type_name}` | {topic.publisher} → {subs} | '
                     f'{topic.qos.describe()} | {"; ".join(topic.fields)} | '
                     f'{topic.description} |')
    return '\n'.join(lines) + '\n'
