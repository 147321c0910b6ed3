"""Transmitter node: the transmitting robot's LED/link parameters, motion and set-point schedule.

Publishes (relative names, see :mod:`uwoc_ros.contract.topics`):

* ``transmitter/link`` (latched): link-budget parameters, Vmin, and the motion profile the
  channel applies (core/world/motion.py), again on every parameter change;
* ``setpoint`` (latched): the whole set-point schedule, one message per entry stamped with the
  time of the step it applies from, ``t_0 + s Δ``; a revision number and the entry count let the
  controller know when it holds the complete schedule, so r_k is known for estimate k without a
  race. A run-time change of ``setpoint.*`` publishes a new revision;
* ``transmitter/motion``: the bearing b_k at every step (lockstep: on every /clock tick,
  step = round((t − t_0) / Δ); real time: on a Δ wall-clock timer). The motion reports are
  not part of the lockstep loop, so a transmitter on a busy machine may lag the channel's clock
  by hundreds of ticks (the /clock history holds topics.STREAM_DEPTH); at a stop it first
  takes the ticks still queued (:func:`uwoc_ros.nodes.stopping.take_queued`, logged), so the
  bag has the motion of every step the channel ran.

In real time the schedule is published once the channel's first ``channel/step`` message
gives its t_0 (stamp − k Δ; the controller holds its first estimates until then), so set-point
changes fall on the scheduled samples. Health on ``/diagnostics`` at ~1 Hz (motion reports,
the schedule revision).
"""

from __future__ import annotations

import os
import time

from rcl_interfaces.msg import SetParametersResult

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.core.schema import SCHEMA_BY_NAME
from uwoc_ros.core.world.link import attenuation_per_m, minimum_voltage_v
from uwoc_ros.core.world.motion import MotionProfile, bearing_rad
from uwoc_ros.nodes.base import UwocNode, run
from uwoc_ros.nodes.stopping import take_queued

RUNTIME_PREFIXES = ('setpoint.', 'link.', 'motion.')


class Transmitter(UwocNode):
    """The transmitting robot."""

    def __init__(self) -> None:
        super().__init__('transmitter', scenario_read_only=False, runtime_prefixes=('motion.',))
        self.scenario_now = self.scenario()
        self.motion = self._motion_from_params()
        self.dt_ns = topics.period_ns(self.scenario_now.sample_period_s)
        if self.mode == 'lockstep':
            self.t0_ns = topics.period_ns(self.get_parameter('start_time_s').value)
        else:
            self.t0_ns = self.get_clock().now().nanoseconds
        self.revision = 0
        self.last_step = -1
        # tests only: a slow transmitter (each clock tick takes this long), to make it lag
        self.test_delay_s = float(os.environ.get('UWOC_TEST_CLOCK_DELAY_S') or 0.0)
        self.make_publisher('link', topics.TRANSMITTER_LINK)
        self.make_publisher('setpoint', topics.SETPOINT)
        self.make_publisher('motion', topics.TRANSMITTER_MOTION)
        self.motion_rate = self.frequency_check(
            'motion reports', 1.0 / self.scenario_now.sample_period_s
            if self.mode == 'realtime' else None)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.publish_link()
        # lockstep: t_0 is known (start_time_s); real time: once the channel announces it
        self.t0_known = self.mode == 'lockstep'
        self.schedule_published = False
        if self.t0_known:
            self.publish_schedule()
        self.when_outputs_matched(self.start_motion)

    def start_motion(self) -> None:
        """Follow the clock (lockstep) or a Δ timer (real time) once the outputs match."""
        if self.mode == 'lockstep':
            self.subscribe(topics.CLOCK, self.on_clock)
        else:
            self.create_timer(self.scenario_now.sample_period_s, self.on_tick,
                              clock=self.steady_clock)
            self.start_sub = self.subscribe(topics.CHANNEL_STEP, self.on_channel_step)

    def on_channel_step(self, msg) -> None:
        """Real time: anchor the schedule at the channel's t_0 = stamp − k Δ of its first
        ``channel/step`` message."""
        step = msgs.unpack_step(msg).get('step')
        if step is None or step != step:
            return
        self.destroy_subscription(self.start_sub)
        self.t0_ns = msgs.header_stamp_ns(msg) - int(step) * self.dt_ns
        self.t0_known = True
        self.last_step = round((self.get_clock().now().nanoseconds - self.t0_ns) / self.dt_ns)
        self.publish_schedule()
        self.publish_link()

    def _motion_from_params(self, changes=()) -> MotionProfile:
        values = {name: self.get_parameter(name).value for name in self.own_specs
                  if name.startswith('motion.')}
        values.update({p.name: p.value for p in changes if p.name.startswith('motion.')})
        return MotionProfile.from_mapping(values)

    def on_set_parameters(self, params) -> SetParametersResult:
        """Validate and apply run-time changes of the schedule, link or motion."""
        result = self.validate_own(params)
        if not result.successful:
            return result
        names = [p.name for p in params]
        bad = [n for n in names if (n in SCHEMA_BY_NAME or n in self.own_specs)
               and not n.startswith(RUNTIME_PREFIXES)]
        if bad:
            return SetParametersResult(successful=False,
                                       reason=f'read at start only: {", ".join(bad)}')
        try:
            scenario = self.scenario([p for p in params if p.name in SCHEMA_BY_NAME])
            motion = self._motion_from_params(params)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        schedule_changed = scenario.setpoint != self.scenario_now.setpoint
        self.scenario_now, self.motion = scenario, motion
        if schedule_changed and self.t0_known:
            self.publish_schedule()
        self.publish_link()
        return SetParametersResult(successful=True)

    def stamp_of_step(self, step: int) -> int:
        """t_0 + step Δ in nanoseconds."""
        return self.t0_ns + step * self.dt_ns

    def publish_link(self) -> None:
        """Link budget and motion profile as key–value pairs (exact floats)."""
        link = self.scenario_now.link
        values = {name: getattr(link, name[len('link.'):]) for name in SCHEMA_BY_NAME
                  if name.startswith('link.')}
        values['attenuation_used_per_m'] = attenuation_per_m(link)
        values[msgs.VMIN_KEY] = minimum_voltage_v(link)
        values.update(self.motion.as_strings())
        values[msgs.START_TIME_KEY] = self.t0_ns
        values[msgs.SAMPLE_PERIOD_KEY] = self.dt_ns
        stamp = self.get_clock().now().nanoseconds
        self.publish('link', msgs.pack_link(stamp, self.diagnostics_name(), values, self.robot,
                                            self.frame(topics.TRANSMITTER_LINK)))

    def publish_schedule(self) -> None:
        """Every entry of the set-point schedule, stamped with its step's time."""
        if self.schedule_published:
            self.revision += 1
        self.schedule_published = True
        schedule = self.scenario_now.setpoint
        count = len(schedule.steps)
        for index, (step, value) in enumerate(zip(schedule.steps, schedule.values_rad)):
            self.publish('setpoint', msgs.pack_setpoint(msgs.SetpointEntry(
                self.stamp_of_step(step), value, 0.0, self.revision, index, count),
                self.scenario_now.sample_period_s, self.frame(topics.SETPOINT)))
        self.get_logger().info(f'set-point schedule revision {self.revision}: '
                               f'{list(zip(schedule.steps, schedule.values_rad))}')

    def publish_motion(self, step: int, stamp: int) -> None:
        """Bearing b_k of this step."""
        self.publish('motion', msgs.pack_motion(stamp, bearing_rad(self.motion, step),
                                                self.frame(topics.TRANSMITTER_MOTION)))
        self.motion_rate.tick()

    def health_state(self) -> tuple[bool, str]:
        """Motion reports are expected once the run's clock (or t_0) is known."""
        if self.last_step < 0:
            return False, 'waiting for step 0'
        return True, ''

    def node_status(self) -> list[msgs.Status]:
        """``<node>: schedule``: the set-point schedule in force (OK once published)."""
        values = {'revision': self.revision, 'schedule_published': self.schedule_published,
                  'step': self.last_step, 'motion': self.motion.kind,
                  'published.diagnostics': self.published['diagnostics'] + 1}
        message = (f'set-point schedule revision {self.revision} published'
                   if self.schedule_published else 'waiting for t_0 to publish the schedule')
        return [self.status('schedule', 'ok', message, values)]

    def on_clock(self, msg) -> None:
        """Lockstep: one motion sample per new step of the channel's clock."""
        self.count_received('clock')
        if self.test_delay_s:
            time.sleep(self.test_delay_s)
        t = msgs.unpack_clock(msg)
        step = round((t - self.t0_ns) / self.dt_ns)
        if step > self.last_step:
            self.last_step = step
            self.publish_motion(step, t)

    def drain(self, timeout_s: float | None = None) -> None:
        """Lockstep: report the clock ticks still queued, then wait for the acknowledgements."""
        if self.mode == 'lockstep':
            taken = take_queued(self.executor, lambda: self.received.get('clock', 0),
                                quiet_s=0.2, max_s=topics.TRANSMITTER_DRAIN_S)
            if taken:
                self.get_logger().info(f'stopping: {taken} queued clock tick(s) reported, '
                                       f'last step {self.last_step}')
        super().drain(timeout_s)

    def on_tick(self) -> None:
        """Real time: one motion sample per period of the transmitter's own clock."""
        self.last_step += 1
        self.publish_motion(self.last_step, self.get_clock().now().nanoseconds)


def main(args=None) -> None:
    """Run the transmitter node."""
    raise SystemExit(run(Transmitter, args))


if __name__ == '__main__':
    main()
