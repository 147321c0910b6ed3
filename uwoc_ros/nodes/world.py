"""World node of the two-robot field graph: the water, both photodiodes, gimbals and IMUs, and
the robots' motion (:class:`uwoc_ros.core.world.field.FieldWorld`, one run).

At start it publishes each robot's latched ``gimbal_limits``. Per sample k it publishes, for
each robot under its namespace, ``truth``, ``joint_states``,
``imu`` and ``photodiode`` (whose frame is the other robot's ``led`` frame of the sample, if
the sample's counted BER was under the FEC limit), then ``/world/link`` and (lockstep)
``/clock``, all stamped t_k (:mod:`uwoc_ros.contract.field_topics`). It applies each robot's
``command`` and ``led`` frame answering sample k over the next sample.

``lockstep``: sample k + 1 is computed as soon as both robots' command and LED frame of
sample k arrived, so the run equals the in-process loop (:func:`uwoc_ros.core.field_loop.
run_field`) number for number. ``realtime``: a wall-clock timer of Δ steps the world with each
robot's latest command and frame (a robot that has not answered sample k yet keeps its
previous ones: counted as a late sample). Sample 0 goes out once every expected subscriber
matched (lockstep: the run fails after ``start_timeout_s`` without; realtime: starts anyway);
the node is finished after sample N. ``/diagnostics`` (:mod:`uwoc_ros.nodes.field_health`):
the samples frequency, the late samples and the link of the latest sample.
"""

from __future__ import annotations

from collections.abc import Mapping
import time

import numpy as np
from rclpy.clock import Clock, ClockType

from uwoc_ros.contract import field_messages as fm
from uwoc_ros.contract import field_topics as ft
from uwoc_ros.contract.messages import pack_clock
from uwoc_ros.core.world.field import FieldWorld
from uwoc_ros.core.world.robot_io import RobotAction
from uwoc_ros.nodes.field_common import FieldNode

ROBOTS = ft.ROBOT_NAMESPACES


def newest_answer(commands: Mapping[int, object], frames: Mapping[int, object],
                  k: int) -> tuple[int | None, list[int], bool]:
    """Realtime: which of a robot's answers to apply at sample ``k``.

    Parameters
    ----------
    commands, frames : mapping of int
        The robot's commands and LED frames received so far, by the sample they answer.
    k : int
        The sample being stepped.

    Returns
    -------
    newest : int or None
        The newest sample answered by both a command and a frame (None: none yet).
    older : list of int
        The older complete answers, superseded (to be dropped).
    late : bool
        Sample ``k`` has no complete answer (the robot keeps its previous one).
    """
    answers = sorted(set(commands) & set(frames))
    return (answers[-1] if answers else None), answers[:-1], k not in answers


class WorldNode(FieldNode):
    """The field world as a node (see the module docstring).

    Sample 0 waits until every output is matched; each robot node subscribes its inputs only
    once its own outputs are matched (:meth:`FieldNode.when_outputs_matched`), so a matched
    world output means the robot's whole chain listens.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('world', namespace=ft.WORLD_NAMESPACE, **kwargs)
        modes = [agent.command_mode for agent in self.agents]
        self.world = FieldWorld(self.config, [self.run_index], command_modes=modes,
                                horizon_steps=self.steps)
        self.oracle = [hasattr(agent, 'see_truth') for agent in self.agents]
        self.pubs: list[dict[str, object]] = []
        for i, ns in enumerate(ROBOTS):
            pubs = {}
            for topic in (ft.TRUTH, ft.JOINT_STATES, ft.IMU, ft.PHOTODIODE):
                wanted = 1 if topic is not ft.TRUTH or self.oracle[i] else 0
                pubs[topic.name] = self.publisher(topic, f'{ns}/{topic.name}', wanted)
            self.pubs.append(pubs)
        self.limits_pubs = [self.publisher(ft.GIMBAL_LIMITS, f'{ns}/{ft.GIMBAL_LIMITS.name}', 0)
                            for ns in ROBOTS]
        self.link_pub = self.publisher(ft.LINK, ft.LINK.full_names()[0], 0)
        self.clock_pub = self.publisher(ft.FIELD_CLOCK, wanted=0)
        self.commands: list[dict[int, tuple]] = [{}, {}]
        self.frames: list[dict[int, np.ndarray]] = [{}, {}]
        self.latest: list[RobotAction | None] = [None, None]
        for i, ns in enumerate(ROBOTS):
            self.subscription(ft.COMMAND, lambda msg, i=i: self.on_command(i, msg),
                              f'{ns}/{ft.COMMAND.name}')
            self.subscription(ft.LED, lambda msg, i=i: self.on_led(i, msg),
                              f'{ns}/{ft.LED.name}')
        self.k = -1
        self.late_samples = [0, 0]
        self.started_wall = None
        self.run_wall_s = 0.0
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._created = time.monotonic()
        self.start_timer = self.create_timer(0.02, self.try_start, clock=self.steady)
        self.step_timer = None
        self.sample_rate = self.health.frequency_check('samples', self.expected_hz())
        self.reported_late = [0, 0]
        self.last_links: list[dict] = []

    # ---- start ----------------------------------------------------------------------------

    def try_start(self) -> None:
        """Publish sample 0 once the graph is matched. After ``start_timeout_s`` without:
        realtime starts anyway (a warning); lockstep, which would wait for ever for an answer
        that cannot come, gives up (an error; finished, not done)."""
        missing = self.missing()
        waited = time.monotonic() - self._created
        if missing and waited < self.get_parameter('start_timeout_s').value:
            return
        self.start_timer.cancel()
        if missing and self.mode == 'lockstep':
            self.get_logger().error(f'graph not ready after {waited:.0f} s (start_timeout_s): '
                                    f'missing {", ".join(missing)}')
            self.finished = True
            return
        if missing:
            self.get_logger().warning(f'starting without {", ".join(missing)}')
        self.get_logger().info('graph ready: sample 0')
        self.started_wall = time.monotonic()
        for i, publisher in enumerate(self.limits_pubs):
            publisher.publish(fm.pack_gimbal_limits(self.stamp(0), self.config.robots[i].gimbal,
                                                    f'{ROBOTS[i].strip("/")}/gimbal'))
        self.publish_sample(self.world.reset())
        if self.mode == 'realtime':
            self.step_timer = self.create_timer(self.config.sample_period_s, self.realtime_tick,
                                                clock=self.steady)

    # ---- inputs ---------------------------------------------------------------------------

    def on_command(self, i: int, msg) -> None:
        """A robot's command answering sample k."""
        command, scan = fm.unpack_command(msg)
        self.commands[i][self.step_of(fm.stamp_of(msg))] = (command, scan)
        self.try_step()

    def on_led(self, i: int, msg) -> None:
        """A robot's LED frame for the sample after k."""
        self.frames[i][self.step_of(fm.stamp_of(msg))] = fm.values_of(msg)
        self.try_step()

    def action(self, i: int, k: int) -> RobotAction | None:
        """Robot i's answer to sample k (None: not complete yet)."""
        if k not in self.commands[i] or k not in self.frames[i]:
            return None
        command, scan = self.commands[i].pop(k)
        frame = self.frames[i].pop(k)
        return RobotAction(command[None, :], frame[None, :], scan[None, :])

    def try_step(self) -> None:
        """Lockstep: step as soon as both robots answered the current sample."""
        if self.mode != 'lockstep' or self.finished or self.k < 0:
            return
        k = self.k
        if not all(k in self.commands[i] and k in self.frames[i] for i in (0, 1)):
            return
        actions = [self.action(i, k) for i in (0, 1)]
        self.publish_sample(self.world.step(actions))

    def realtime_tick(self) -> None:
        """Realtime: step with each robot's latest answer."""
        if self.finished:
            return
        actions = []
        for i in (0, 1):
            newest, older, late = newest_answer(self.commands[i], self.frames[i], self.k)
            self.late_samples[i] += int(late)
            for old in older:
                self.action(i, old)
            if newest is not None:
                self.latest[i] = self.action(i, newest)
            if self.latest[i] is None:
                self.latest[i] = RobotAction(np.zeros((1, 2)),
                                             np.zeros((1, self.config.message_slots)),
                                             np.zeros((1, 2)))
            actions.append(self.latest[i])
        self.publish_sample(self.world.step(actions))

    # ---- outputs --------------------------------------------------------------------------

    def publish_sample(self, observations) -> None:
        """Every output of the sample the world just computed."""
        world = self.world
        k = world.step_index
        ns = self.stamp(k)
        for i, robot in enumerate(('robot_a', 'robot_b')):
            obs, truth, gimbal = observations[i], world.truths[i], world.gimbal_samples[i]
            pubs = self.pubs[i]
            pubs['truth'].publish(fm.pack_truth(ns, fm.truth_values(
                truth, gimbal.mean_accel_rad_per_s2, gimbal.limited_substeps),
                f'{robot}/gimbal'))
            pubs['joint_states'].publish(fm.pack_joint_states(ns, obs.encoder_rad[0],
                                                              f'{robot}/gimbal'))
            pubs['imu'].publish(fm.pack_imu(ns, obs.gyro_rad_per_s[0], f'{robot}/imu'))
            pubs['photodiode'].publish(fm.pack_photodiode(
                ns, obs.vd_v[0], bool(obs.rx_valid[0]), obs.rx_message[0],
                f'{robot}/photodiode'))
        links = [{'bit_errors': link.bit_errors[0], 'window_ber': link.window_ber[0],
                  'delivered': float(link.delivered[0]), 'mean_power': link.mean_power_w[0],
                  'snr': link.snr_db[0]} for link in world.links]
        self.link_pub.publish(fm.pack_link(ns, world.bits, links, 'world'))
        self.sample_rate.tick()
        self.last_links = links
        if self.mode == 'lockstep':
            self.clock_pub.publish(pack_clock(ns))
        self.k = k
        if k >= self.steps:
            self.finished = True
            self.run_wall_s = time.monotonic() - self.started_wall
            if self.step_timer is not None:
                self.step_timer.cancel()

    # ---- health (/diagnostics: nodes/field_health.py) --------------------------------------

    def health_state(self) -> tuple[bool, str]:
        """Samples are expected between sample 0 and sample N."""
        if self.finished:
            return False, 'run complete' if self.k >= self.steps else 'gave up before sample 0'
        if self.k < 0:
            return False, 'waiting for the graph (sample 0)'
        return True, ''

    def node_status(self) -> list:
        """Late samples (realtime) and the link of the latest sample."""
        late = list(self.late_samples)
        new = [now - before for now, before in zip(late, self.reported_late)]
        self.reported_late = late
        values = {f'{ns.strip("/")} late samples': n for ns, n in zip(ROBOTS, late)}
        if self.mode == 'lockstep':
            late_status = self.health.status('late samples', 'ok', 'lockstep: every sample '
                                             'waits for both answers', values)
        elif any(new):
            late_status = self.health.status('late samples', 'warn', ', '.join(
                f'{ns.strip("/")} {n} late' for ns, n in zip(ROBOTS, new) if n)
                + ' since the last update (their previous answer applied)', values)
        else:
            late_status = self.health.status('late samples', 'ok', 'no late sample since the '
                                             'last update', values)
        return [late_status, self._link_status()]

    def _link_status(self):
        if not self.last_links:
            return self.health.status('link', 'ok', 'no sample yet')
        limit = self.config.fec_ber_limit
        values, down = {'Sample': self.k, 'FEC BER limit': limit}, []
        for direction, link in zip(fm.LINK_DIRECTIONS, self.last_links):
            for key in ('delivered', 'window_ber', 'snr'):
                values[f'{direction} {key}'] = float(link[key])
            if link['delivered'] < 0.5:
                down.append(f'{direction} down (window BER {float(link["window_ber"]):.3g})')
        if down:
            return self.health.status('link', 'warn', f'sample {self.k}: {", ".join(down)}',
                                      values)
        return self.health.status('link', 'ok', f'sample {self.k}: both directions delivered',
                                  values)

    def stats(self) -> dict:
        """Steps, wall time and late samples (realtime)."""
        return {'node': self.get_fully_qualified_name(), 'steps': self.k,
                'run_steps': self.steps, 'done': self.finished and self.k >= self.steps,
                'run_wall_s': self.run_wall_s,
                'late_samples': list(self.late_samples)}
