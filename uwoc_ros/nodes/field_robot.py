"""One robot's nodes of the field graph, under its namespace (``/robot_a``, ``/robot_b``).

* :class:`FieldEstimator` gathers sample k of the robot's own sensors (``photodiode``,
  ``joint_states``, ``imu``) and answers with ``estimate``: the sample as sensed, which the
  controller's agent estimates from (the core's field agents are one object each, estimator
  and law together: ``core/control/``; a separable field estimator would publish its state
  here). For the ``oracle`` (fed the truth by definition: the ceiling) it subscribes
  ``truth`` too and the estimate starts with the true LOS and gimbal state; no other
  estimator subscribes ``truth``.
* :class:`FieldController` runs the robot's agent of the pair (``core/control/agent_pairs``)
  on each estimate: the ``command`` of the gimbal and the ``tx_message`` for the other robot.
* :class:`FieldTransmitter`, the robot's LED driver: each ``tx_message`` becomes the ``led``
  frame the LED modulates during the next sample (the world delivers it to the other robot
  only in samples whose counted BER is under the FEC limit).

The robot is the node's namespace (``/robot_a``: robot 0, ``/robot_b``: robot 1). Each node's
``/diagnostics`` (:mod:`uwoc_ros.nodes.field_health`): its frequency of estimates, commands or
LED frames; the estimator's message delivery, the controller's step count.
"""

from __future__ import annotations

import numpy as np

from uwoc_ros.contract import field_messages as fm
from uwoc_ros.contract import field_topics as ft
from uwoc_ros.core.world.robot_io import RobotObservation, RobotTruth
from uwoc_ros.nodes.field_common import FieldNode

#: The agent's random stream of robot i: the in-process loop's (core/field_loop.py).
AGENT_SPAWN_KEY = 2 ** 31


def robot_index(namespace: str) -> int:
    """0 for ``/robot_a``, 1 for ``/robot_b``.

    Raises
    ------
    ValueError
        For another namespace.
    """
    if namespace not in ft.ROBOT_NAMESPACES:
        raise ValueError(f'a robot node runs under {" or ".join(ft.ROBOT_NAMESPACES)}, not '
                         f'{namespace!r}')
    return ft.ROBOT_NAMESPACES.index(namespace)


class RobotNode(FieldNode):
    """A node of one robot (its index from its namespace)."""

    def __init__(self, name: str, namespace: str, **kwargs) -> None:
        super().__init__(name, namespace=namespace, **kwargs)
        self.index = robot_index(self.get_namespace())
        if hasattr(self, 'agents'):
            self.agent = self.agents[self.index]
            self.oracle = hasattr(self.agent, 'see_truth')
        self.frame_id = f'{self.get_namespace().strip("/")}/gimbal'
        self.answered = 0

    def health_state(self) -> tuple[bool, str]:
        """Answers are expected from sample 0 on."""
        return (True, '') if self.answered else (False, 'waiting for sample 0')


class FieldEstimator(RobotNode):
    """Sample k of the robot's sensors → ``estimate`` (module docstring)."""

    def __init__(self, namespace: str, **kwargs) -> None:
        super().__init__('estimator', namespace, **kwargs)
        self.inputs = {'photodiode': {}, 'joint_states': {}, 'imu': {}}
        if self.oracle:
            self.inputs['truth'] = {}
        self.estimate_pub = self.publisher(ft.ESTIMATE)
        self.estimate_rate = self.health.frequency_check('estimates', self.expected_hz())
        self.samples_seen = self.frames_received = 0
        self.reported_frames = (0, 0)
        self.when_outputs_matched(self.subscribe_inputs)

    def subscribe_inputs(self) -> None:
        """The robot's sensors (and the oracle's truth)."""
        for topic in (ft.PHOTODIODE, ft.JOINT_STATES, ft.IMU, ft.TRUTH):
            if topic.name in self.inputs:
                self.subscription(topic, lambda msg, name=topic.name: self.on_input(name, msg))

    def on_input(self, name: str, msg) -> None:
        """Keep an input of sample k; answer once all of sample k arrived."""
        k = self.step_of(fm.stamp_of(msg))
        self.inputs[name][k] = msg
        if name == 'photodiode':
            self.samples_seen += 1
            self.frames_received += int(fm.unpack_photodiode(msg)[1])
        if all(k in held for held in self.inputs.values()):
            sample = {key: held.pop(k) for key, held in self.inputs.items()}
            self.estimate_pub.publish(self.estimate(fm.stamp_of(msg), sample))
            self.answered += 1
            self.estimate_rate.tick()

    def node_status(self) -> list:
        """Message delivery: the samples that brought the other robot's LED frame."""
        samples = self.samples_seen - self.reported_frames[0]
        frames = self.frames_received - self.reported_frames[1]
        self.reported_frames = (self.samples_seen, self.frames_received)
        values = {'Samples': self.samples_seen, 'Frames received': self.frames_received,
                  'Samples in window': samples, 'Frames in window': frames}
        if samples and not frames:
            return [self.health.status('message delivery', 'warn', f'no frame from the other '
                                       f'robot in the last {samples} samples (link down)',
                                       values)]
        return [self.health.status('message delivery', 'ok', f'{frames} of {samples} samples '
                                   "brought the other robot's frame" if samples else
                                   'no sample since the last update', values)]

    def estimate(self, ns: int, sample: dict):
        """The estimate of one complete sample: the sample as sensed, after the truth's LOS
        and gimbal state for the oracle."""
        vd, valid, slots = fm.unpack_photodiode(sample['photodiode'])
        truth = None
        if self.oracle:
            values = fm.unpack_truth(sample['truth'])
            truth = [values[name] for name in ft.ORACLE_ESTIMATE_NAMES]
        return fm.pack_estimate(ns, vd, fm.values_of(sample['joint_states']),
                                fm.unpack_imu(sample['imu']), valid, slots, truth,
                                self.frame_id)

    def stats(self) -> dict:
        """Estimates sent."""
        return {'node': self.get_fully_qualified_name(), 'estimates': self.answered}


def _oracle_truth(values: np.ndarray) -> RobotTruth:
    """The truth the oracle acts on, from its estimate (the rest unknown: NaN)."""
    unknown = np.full(1, np.nan)
    return RobotTruth(pointing_error_rad=unknown, scan_centre_error_rad=unknown,
                      los_az_el_rad=values[None, 0:2], los_az_el_rate_rad_per_s=values[None, 2:4],
                      gimbal_angle_rad=values[None, 4:6],
                      gimbal_rate_rad_per_s=values[None, 6:8], distance_m=unknown)


class FieldController(RobotNode):
    """``estimate`` of sample k → ``command`` and ``tx_message`` (module docstring)."""

    def __init__(self, namespace: str, **kwargs) -> None:
        super().__init__('controller', namespace, **kwargs)
        self.agent.reset(1, np.random.SeedSequence(self.config.seed,
                                                   spawn_key=(self.index, AGENT_SPAWN_KEY)))
        self.command_pub = self.publisher(ft.COMMAND)
        self.message_pub = self.publisher(ft.TX_MESSAGE)
        self.command_rate = self.health.frequency_check('commands', self.expected_hz())
        self.last_k = -1
        self.when_outputs_matched(lambda: self.subscription(ft.ESTIMATE, self.on_estimate))

    def observation(self, k: int, values: np.ndarray) -> RobotObservation:
        """The agent's observation of the sensed part of an estimate."""
        sensed = len(fm.SENSED_NAMES)
        return RobotObservation(k, k * self.config.sample_period_s, values[None, 0],
                                values[None, 1:3], values[None, 3:6],
                                values[None, sensed:], values[None, 6] > 0.5)

    def on_estimate(self, msg) -> None:
        """Run the agent on the estimate of sample k."""
        ns = fm.stamp_of(msg)
        k = self.step_of(ns)
        values = fm.values_of(msg)
        if self.oracle:
            truth, values = np.split(values, [len(ft.ORACLE_ESTIMATE_NAMES)])
            self.agent.see_truth(_oracle_truth(truth))
        action = self.agent.step(self.observation(k, values))
        self.command_pub.publish(fm.pack_command(ns, np.asarray(action.gimbal_command)[0],
                                                 np.asarray(action.scan_offset_rad)[0],
                                                 self.frame_id))
        self.message_pub.publish(fm.pack_message(ns, np.asarray(action.tx_message)[0]))
        self.answered += 1
        self.last_k = k
        self.command_rate.tick()

    def node_status(self) -> list:
        """The controller's step count: the agent's steps (one per estimate)."""
        return [self.health.status('controller steps', 'ok', f'{self.answered} steps, last '
                                   f'sample {self.last_k}', {'Steps': self.answered,
                                                             'Last sample': self.last_k})]

    def stats(self) -> dict:
        """Commands sent."""
        return {'node': self.get_fully_qualified_name(), 'commands': self.answered}


class FieldTransmitter(RobotNode):
    """The robot's LED driver: ``tx_message`` → ``led`` (module docstring)."""

    def __init__(self, namespace: str, **kwargs) -> None:
        super().__init__('transmitter', namespace, **kwargs)
        self.led_pub = self.publisher(ft.LED)
        self.frame_rate = self.health.frequency_check('LED frames')
        self.when_outputs_matched(lambda: self.subscription(ft.TX_MESSAGE, self.on_message))

    def on_message(self, msg) -> None:
        """The frame the LED sends in the next sample."""
        self.led_pub.publish(fm.pack_message(fm.stamp_of(msg), fm.values_of(msg),
                                             f'{self.get_namespace().strip("/")}/led'))
        self.answered += 1
        self.frame_rate.tick()

    def stats(self) -> dict:
        """Frames sent."""
        return {'node': self.get_fully_qualified_name(), 'frames': self.answered}
