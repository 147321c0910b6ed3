"""Channel node: the water channel and the photodiode, owner of the truth and the noise.

Owns the true state x_k and ``numpy.random.default_rng(seed)``, drawn in the simulator's order
(v_0 first, then per step w_k and v_{k+1}, :func:`uwoc_ros.core.world.paper_plant.step_noise`).

Sample k is published as ``/clock`` (lockstep), ``truth``, ``photodiode`` (Vd_k, ψ_k and the
command u_{k−1} it applied, so the estimator never has to pair two topics) and ``channel/step``
(deadline miss, injected fault, counters as named scalars), all stamped t_k = t_0 + k Δ
(t_0 = ``start_time_s`` in lockstep, the wall-clock time of step 0 in real time). Step
k → k+1 applies u_k:

* lockstep: from the ``command`` callback as soon as the command stamped t_k arrives (no sleep);
  if it does not arrive within ``command_timeout_s`` (wall clock) the step is a deadline miss;
* realtime: on a wall-clock timer of period Δ, with the latest command; a command that was not
  computed from sample k is a deadline miss, a command that arrives after its sample was
  superseded is counted late.

Every received command is checked first (:func:`uwoc_ros.core.safety.check_command`): one that
is not finite or beyond ``actuator.hard_limit`` is never applied; it is counted per reason
(``rejected_commands.<reason>``) and logged (throttled), and the step goes on waiting for its
command (so without a valid one it is a deadline miss: the missing-command policy below).
Violations of ``controller.u_max`` within the hard limit are applied and counted by the
controller and the scorer, as before. **First wins**: the first valid command for a sample is
the one applied; any further command for that sample (a second publisher, a safe command that
crossed a normal one) is not applied and is counted as ``duplicate_commands``.

A deadline miss repeats the last applied command up to ``missing_command.hold_steps`` times in
a row; after that the actuator times out and applies ``missing_command.policy`` (default
``brake``: u = −clip(x3, ±u_max) on the true state,
:func:`uwoc_ros.core.safety.missing_command`) until commands return (counted as
``timeout_commands``), so a dead controller never leaves an acceleration applied for ever.

Before step 0 the channel waits until every expected node is matched on its topics (and the
transmitter's latched link message, which carries the motion profile, has arrived). After
``steps`` steps it publishes a final ``/diagnostics`` status ``run complete`` and, with
``exit_when_done``, exits after its subscribers acknowledged everything.

Restart (issue 12 item 3): before it publishes sample k (and after sample k − 1's deferred
messages) the channel writes its run (step k, t_0, x_k, generator state, Vd_k, last command,
counters) to ``channel_checkpoint_path`` (default
``$ROS_HOME/uwoc/checkpoints/<ns>/channel.json``; ``off``: none), ``ended`` at the end and on a
clean stop. A channel started within ``channel_checkpoint_max_age_s`` of an unended
checkpoint of the same run (steps, seed, mode, Δ, t_0) publishes sample k again (the estimator
drops a duplicate stamp) and goes on: one time line, truth and noise sequence; its ``loop``
status says ``run resumed from a checkpoint of step k`` (``resumed_from``, also in its stats).

Fault injection (``fault.*``, :class:`uwoc_ros.core.safety.FaultPlan`): NaN samples and a
multiplicative fade window on the published Vd (the truth is untouched); the diagnostics count
the injected samples (``faults.nan``, ``faults.fade``).
"""

from __future__ import annotations

import functools
import json
import time

import numpy as np

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.core.safety import (
    COMMAND_REJECT_REASONS,
    FaultPlan,
    check_command,
    inject_vd,
    missing_command,
)
from uwoc_ros.core.world.motion import MotionProfile, bearing_change_rad, channel_step
from uwoc_ros.core.world.paper_plant import (
    initial_noise,
    measure,
    scan_offset_rad,
    scan_offsets_rad,
    step_noise,
)
from uwoc_ros.nodes.base import UwocNode, run
from uwoc_ros.nodes.latency import latency_summary, latency_worst

# Who must be matched on which topic before step 0: what the expected nodes publish and
# always subscribe to (the clock, which only exists in lockstep, and the recorder, which
# subscribes to everything of the pair, are checked apart).
_PUBLISHED_BY = {node: tuple(t.name for t in topics.published_by(node) if t is not topics.CLOCK)
                 for node in ('transmitter', 'estimator', 'controller')}
_SUBSCRIBED_BY = {node: tuple(t.name for t in topics.subscribed_by(node)
                              if t is not topics.CLOCK) for node in ('estimator', 'controller')}


class Channel(UwocNode):
    """Water channel + photodiode simulator."""

    def __init__(self) -> None:
        super().__init__('channel')
        self.scn = self.scenario()
        plant = self.scn.plant
        self.steps = self.scn.steps
        self.offsets = scan_offsets_rad(self.scn.scan)
        self.dt_ns = topics.period_ns(self.scn.sample_period_s)
        self.t0_ns = topics.period_ns(self.get_parameter('start_time_s').value)
        self.timeout_s = self.get_parameter('command_timeout_s').value
        self.expected = set(self.get_parameter('expected_nodes').value)
        self.exit_when_done = self.get_parameter('exit_when_done').value
        self.rng = np.random.default_rng(self.scn.seed)
        nan_start, nan_steps = (self.get_parameter(f'fault.vd_nan_{n}').value
                                for n in ('start_step', 'steps'))
        self.faults = FaultPlan(tuple(range(nan_start, nan_start + nan_steps)),
                                self.get_parameter('fault.fade_start_step').value,
                                self.get_parameter('fault.fade_steps').value,
                                self.get_parameter('fault.fade_gain').value)
        self.faults_injected = {'nan': 0, 'fade': 0}
        self.truth = np.asarray(plant.initial_state, dtype=float)[None, :].copy()
        self.motion = MotionProfile()
        self.link_received = False
        self.k = -1                       # sample last published
        self.last_command = 0.0           # u applied last (0 before the first command)
        self.latest_command: tuple[int, float] | None = None   # realtime: (step, u)
        self.deadline_misses = 0
        self.missed_in_a_row = 0          # steps in a row without their command
        self.timeout_commands = 0         # steps given missing_command.policy's command
        self.hold_steps = self.get_parameter('missing_command.hold_steps').value
        self.timeout_policy = self.get_parameter('missing_command.policy').value
        self.late_commands = 0
        self.commands_received = 0
        self.hard_limit = self.get_parameter('actuator.hard_limit').value
        if self.hard_limit < self.scn.controller.u_max:
            raise ValueError(f"parameter 'actuator.hard_limit' (in channel): {self.hard_limit} "
                             f'is below controller.u_max {self.scn.controller.u_max}')
        self.rejected_commands = dict.fromkeys(COMMAND_REJECT_REASONS, 0)
        self.duplicate_commands = 0
        self.answered: set[int] = set()   # steps whose applied command was a received one
        self.started = False
        self.done = False
        self.wait_started = time.monotonic()
        self.start_missing: list[str] | None = None    # what step 0 started without
        self.run_started = 0.0
        self.run_wall_s = 0.0
        # Loop latency (issue 7): steady-clock time from publishing photodiode k to the arrival
        # of the command stamped t_k; reported in diagnostics and stats (latency_summary).
        self.sample_sent_ns: list[int | None] = []
        self.latencies_ns: dict[int, int] = {}   # step -> ns (first valid command)

        if self.mode == 'lockstep':
            self.make_publisher('clock', topics.CLOCK)
        self.make_publisher('truth', topics.TRUTH)
        self.make_publisher('photodiode', topics.PHOTODIODE)
        self.make_publisher('step', topics.CHANNEL_STEP)
        self.dt = self.scn.sample_period_s
        self.sample_rate = self.frequency_check(
            'photodiode samples', 1.0 / self.dt if self.mode == 'realtime' else None)
        self.command_stamps = self.timestamp_check('command')
        self.reported = (0, 0, 0, 0)   # misses, late, timeouts, refused at the last health update
        self.command_sub = self.subscribe_loop(topics.COMMAND, self.on_command)
        self.subscribe(topics.TRANSMITTER_LINK, self.on_link)
        self.start_timer = self.create_timer(0.05, self.try_start, clock=self.steady_clock)
        self.step_timer = None
        self.raw_vd = float('nan')        # Vd_k before fault injection (checkpoint)
        self.resumed_from = ''
        self.checkpoint = self.checkpoint_path('channel_checkpoint_path')
        self.resume = self.find_resume()

    # ---- start -----------------------------------------------------------------------------

    def required_matches(self, key: str) -> int:
        """``/clock`` is also read by every node's time source (all use sim time in lockstep),
        so the transmitter's and recorder's own subscriptions come on top of those."""
        required = super().required_matches(key)
        if key == 'clock':
            required += len(self.expected | {'channel'})
        return required

    def _missing(self) -> list[str]:
        """What is not matched yet (empty when the graph is ready)."""
        missing = []
        ns = self.get_namespace()

        def full(topic: str) -> str:
            return self.resolve_topic_name(topic)

        def nodes(infos) -> set[str]:
            return {topics.GRAPH_NODE_OF.get(i.node_name, i.node_name) for i in infos
                    if i.node_namespace == ns}

        for node, names in _PUBLISHED_BY.items():
            if node in self.expected:
                for topic in names:
                    if node not in nodes(self.get_publishers_info_by_topic(full(topic))):
                        missing.append(f'{node} publishing {topic}')
        for node, names in _SUBSCRIBED_BY.items():
            if node in self.expected:
                for topic in names:
                    if node not in nodes(self.get_subscriptions_info_by_topic(full(topic))):
                        missing.append(f'{node} subscribed to {topic}')
        if 'recorder' in self.expected:
            present = self.expected | {'channel'}
            for topic in topics.TOPICS:
                if topic is topics.CLOCK and self.mode != 'lockstep':
                    continue
                if not present & set(topic.publishers):
                    continue  # its publisher is not part of this graph
                subs = nodes(self.get_subscriptions_info_by_topic(full(topic.name)))
                if 'recorder' not in subs:
                    missing.append(f'recorder subscribed to {topic.name}')
        if 'transmitter' in self.expected and not self.link_received:
            missing.append('transmitter/link message')
        if 'controller' in self.expected and self.command_sub.get_publisher_count() < 1:
            missing.append('command publisher matched')
        missing += [f'matched {m}' for m in self.unmatched_outputs()]
        return missing

    def try_start(self) -> None:
        """Start step 0 once the expected nodes are matched (or the start timeout passed),
        not before ``start_not_before_unix_s``; only once active (lifecycle), the wait counted
        from then."""
        if not self.lifecycle_active:
            self.wait_started = time.monotonic()
            return
        missing = self._missing()
        waited = time.monotonic() - self.wait_started
        if missing and waited < self.get_parameter('start_timeout_s').value:
            return
        self.start_missing = missing
        if missing:
            self.get_logger().warning(f'starting after {waited:.1f} s without: '
                                      f'{", ".join(missing)}')
        self.start_timer.cancel()
        self.destroy_timer(self.start_timer)
        self.start_timer = None
        remaining = self.get_parameter('start_not_before_unix_s').value - time.time()
        if remaining > 0.0:
            self.get_logger().info(f'graph ready after {waited:.2f} s; step 0 in '
                                   f'{remaining:.2f} s (start_not_before_unix_s)')
            self.start_timer = self.create_timer(remaining, self.start_run,
                                                 clock=self.steady_clock)
            return
        if self.get_parameter('start_not_before_unix_s').value > 0.0:
            self.get_logger().warning(f'graph ready {-remaining:.2f} s after '
                                      'start_not_before_unix_s: starting now')
        self.start_run()

    def start_run(self) -> None:
        """Step 0."""
        if self.started:
            return
        if self.start_timer is not None:
            self.start_timer.cancel()
        waited = time.monotonic() - self.wait_started
        self.started = True
        self.run_started = time.perf_counter()
        if self.resume is not None:
            self.get_logger().info(f'graph ready after {waited:.2f} s; resuming')
            self.resume_run(self.resume)
        else:
            if self.mode == 'realtime':
                # wall-clock stamps, the frame of the transmitter's schedule in real time
                self.t0_ns = self.get_clock().now().nanoseconds
            self.get_logger().info(f'graph ready after {waited:.2f} s; running {self.steps} '
                                   f'steps ({self.mode})')
            v0 = initial_noise(self.rng, self.scn.plant)
            vd = measure(self.truth, scan_offset_rad(self.offsets, 0), np.array([v0]))
            self.k = 0
            self.publish_sample(vd, float('nan'))
        if self.mode == 'lockstep':
            self.step_timer = self.create_timer(self.timeout_s, self.on_deadline,
                                                clock=self.steady_clock)
        else:
            self.step_timer = self.create_timer(self.scn.sample_period_s, self.on_tick,
                                                clock=self.steady_clock)

    # ---- stepping --------------------------------------------------------------------------

    def stamp(self, k: int) -> int:
        """t_k in nanoseconds."""
        return self.t0_ns + k * self.dt_ns

    def publish_sample(self, vd: np.ndarray, applied: float, resumed: bool = False) -> None:
        """Photodiode (first: the loop's input), clock and truth of sample ``self.k``; the
        run's checkpoint is written before any of them."""
        stamp = self.stamp(self.k)
        psi = scan_offset_rad(self.offsets, self.k)
        self.raw_vd = float(vd[0])
        measured, fault = inject_vd(self.raw_vd, self.k, self.faults)
        if fault is not None and not resumed:    # a resumed sample k was counted already
            self.faults_injected[fault] += 1
        if self.checkpoint is not None:   # ahead of the sample: a kill never forks the run
            self.write_checkpoint_file(self.checkpoint, *self.run_checkpoint())
        self.publish('photodiode', msgs.pack_photodiode(stamp, measured, psi, applied, self.dt,
                                                        self.frame(topics.PHOTODIODE)))
        self.sample_rate.tick()
        self.sample_sent_ns.append(time.monotonic_ns())   # index k (loop latency)
        if self.mode == 'lockstep':
            self.publish('clock', msgs.pack_clock(stamp))
        truth = self.truth[0].copy()
        self.publish_deferred('truth', lambda: msgs.pack_truth(stamp, truth, self.dt,
                                                               self.frame(topics.TRUTH)))
        build = functools.partial(msgs.pack_step, topics.CHANNEL_STEP, stamp, self.step_figures(),
                                  self.dt, self.frame(topics.CHANNEL_STEP))
        if self.mode == 'realtime' and not self.published['step']:
            self.publish('step', build())   # t_0 for the schedule that command 0 waits for
        else:
            self.publish_deferred('step', build)

    def step_figures(self) -> dict[str, float]:
        """The ``channel/step`` figures of sample ``self.k``."""
        plan = self.faults
        return {'missed_command': float(self.k > 0 and self.missed_in_a_row > 0),
                'fault_nan': float(self.k in plan.vd_nan_steps),
                'fault_fade': float(plan.in_fade(self.k) and plan.fade_gain != 1.0),
                'deadline_misses': self.deadline_misses, 'late_commands': self.late_commands,
                'timeout_commands': self.timeout_commands, 'steps_planned': self.steps,
                'step': self.k}

    def command_for_miss(self) -> float:
        """A step without its command (deadline miss): the last command for
        ``missing_command.hold_steps`` steps in a row, then ``missing_command.policy``."""
        self.deadline_misses += 1
        self.missed_in_a_row += 1
        command = missing_command(self.timeout_policy, self.missed_in_a_row, self.hold_steps,
                                  self.last_command, self.truth[0], self.scn.controller.u_max)
        if self.missed_in_a_row > self.hold_steps and self.timeout_policy != 'hold':
            self.timeout_commands += 1
            if self.missed_in_a_row == self.hold_steps + 1:
                self.get_logger().warning(
                    f'no command for {self.missed_in_a_row} steps (step {self.k}): '
                    f'{self.timeout_policy} until commands return')
        return command

    def command_arrived(self) -> None:
        """The step has its command: the run of misses (if any) ends."""
        if self.missed_in_a_row > self.hold_steps and self.timeout_policy != 'hold':
            self.get_logger().info(f'commands resumed at step {self.k} after '
                                   f'{self.missed_in_a_row} missing')
        self.missed_in_a_row = 0

    def advance(self, command: float) -> None:
        """Apply u_k, publish sample k+1 (or finish after the last step). Sample k's deferred
        messages go out first: the checkpoint of k+1 then stands for every sample before it."""
        self.flush_deferred()
        w, v = step_noise(self.rng, self.scn.plant)
        self.truth, vd = channel_step(self.truth, np.array([command]), w[None, :],
                                      np.array([v]), scan_offset_rad(self.offsets, self.k + 1),
                                      bearing_change_rad(self.motion, self.k))
        self.last_command = command
        self.k += 1
        self.publish_sample(vd, command)
        if self.k >= self.steps:
            self.finish()
        elif self.mode == 'lockstep':
            self.step_timer.reset()

    def on_command(self, msg) -> None:
        """A command answers the sample whose stamp it carries: checked (rejected if not
        finite or beyond the hard limit), the first valid one per sample wins."""
        self.count_received('command')
        if not self.started or self.done:
            return
        self.commands_received += 1
        stamp, command = msgs.unpack_command(msg, self.dt)
        self.command_stamps.tick(stamp, self.get_clock().now().nanoseconds)
        step = topics.step_of_stamp(stamp, self.t0_ns, self.scn.sample_period_s)
        reason = check_command(command, self.hard_limit)
        if reason is not None:
            self.rejected_commands[reason] += 1
            self.get_logger().warning(
                f'rejected command stamped {stamp} (step {step}): {reason} ({command!r}, hard '
                f'limit {self.hard_limit}); {sum(self.rejected_commands.values())} so far',
                throttle_duration_sec=1.0)
            return
        if step in self.answered or (self.latest_command is not None
                                     and self.latest_command[0] == step):
            self.duplicate_commands += 1
            self.get_logger().warning(
                f'second command for step {step} ({command!r}) not applied (the first wins); '
                f'{self.duplicate_commands} so far', throttle_duration_sec=1.0)
            return
        if 0 <= step < len(self.sample_sent_ns) and self.sample_sent_ns[step] is not None:
            self.latencies_ns[step] = time.monotonic_ns() - self.sample_sent_ns[step]
        if step < self.k:
            self.late_commands += 1
            return
        if self.mode == 'lockstep':
            if step == self.k:
                self.answered.add(step)
                self.command_arrived()
                self.advance(command)
        else:
            self.latest_command = (step, command)

    def on_deadline(self) -> None:
        """Lockstep: command k did not arrive in time; apply the last command."""
        if self.done:
            return
        command = self.command_for_miss()
        self.get_logger().warning(f'deadline miss at step {self.k}: applying {command:.4g}',
                                  throttle_duration_sec=1.0)
        self.advance(command)

    def on_tick(self) -> None:
        """Real time: one step per period with the latest command."""
        if self.done:
            return
        if self.latest_command is not None and self.latest_command[0] == self.k:
            command = self.latest_command[1]
            self.answered.add(self.k)
            self.command_arrived()
        else:
            command = self.command_for_miss()
        self.advance(command)

    def on_link(self, msg) -> None:
        """The transmitter's link parameters and motion profile."""
        self.count_received('link')
        values = msgs.unpack_link(msg)
        try:
            self.motion = MotionProfile.from_mapping(values)
        except ValueError as error:
            self.get_logger().error(f'ignoring transmitter motion: {error}')
        self.link_received = True

    # ---- restart -----------------------------------------------------------------------------

    def run_identity(self) -> dict:
        """What a checkpoint must match to be this run's."""
        return {'steps': self.steps, 'seed': self.scn.seed, 'mode': self.mode,
                'dt_ns': self.dt_ns, 't0_ns': self.t0_ns if self.mode == 'lockstep' else None}

    def run_checkpoint(self, ended: bool = False) -> tuple[int, dict]:
        """The run as of sample ``self.k``: (its stamp, the checkpoint's content), a snapshot."""
        return self.stamp(self.k), {
            'identity': self.run_identity(), 'ended': ended, 'written_unix_s': time.time(),
            'k': self.k, 't0_ns': self.t0_ns, 'truth': [float(v) for v in self.truth[0]],
            'rng': self.rng.bit_generator.state, 'vd': self.raw_vd,
            'last_command': self.last_command, 'missed_in_a_row': self.missed_in_a_row,
            'counters': {'deadline_misses': self.deadline_misses,
                         'timeout_commands': self.timeout_commands,
                         'late_commands': self.late_commands,
                         'commands_received': self.commands_received,
                         'duplicate_commands': self.duplicate_commands},
            'rejected_commands': dict(self.rejected_commands),
            'faults': dict(self.faults_injected)}

    def find_resume(self) -> dict | None:
        """The checkpoint of this run to continue, or None (a new run; logged why)."""
        if self.checkpoint is None or not self.checkpoint.is_file():
            return None
        try:
            saved = json.loads(self.checkpoint.read_text())
            age = time.time() - float(saved['written_unix_s'])
            why = ('the run ended' if saved['ended'] else
                   'of another run' if saved['identity'] != self.run_identity() else
                   f'written {age:.0f} s ago (limit channel_checkpoint_max_age_s)'
                   if age > self.get_parameter('channel_checkpoint_max_age_s').value else
                   None)
        except (OSError, ValueError, KeyError, TypeError) as error:
            why = f'unusable: {error}'
        if why is not None:
            self.get_logger().info(f'checkpoint {self.checkpoint} not continued ({why}): '
                                   'a new run')
            return None
        return saved

    def resume_run(self, saved: dict) -> None:
        """Continue the checkpointed run: its state, generator, counters; sample k again."""
        self.k, self.t0_ns = int(saved['k']), int(saved['t0_ns'])
        self.truth = np.asarray(saved['truth'], dtype=float)[None, :]
        self.rng.bit_generator.state = saved['rng']
        self.last_command = float(saved['last_command'])
        self.missed_in_a_row = int(saved['missed_in_a_row'])
        for name, value in saved['counters'].items():
            setattr(self, name, int(value))
        self.rejected_commands.update(saved['rejected_commands'])
        self.sample_sent_ns = [None] * self.k
        self.answered = set(range(self.k))       # earlier samples had their commands
        self.resumed_from = f'checkpoint of step {self.k}'
        self.get_logger().warning(f'resumed the run at step {self.k} from {self.checkpoint}')
        self.faults_injected.update(saved['faults'])
        self.publish_sample(np.array([float(saved['vd'])]),
                            self.last_command if self.k > 0 else float('nan'), resumed=True)
        # the restored counters were reported by the killed channel: not new (a WARN would
        # hide the resume); the status says 'run resumed', its values carry resumed_from
        self.reported = self.health_counters()
        self.publish_health(force=True)

    def close(self) -> None:
        """A clean stop: the checkpoint is marked ``ended`` (a later start is a new run)."""
        if self.checkpoint is not None and self.started:
            self.flush_deferred()     # the last sample's record first, then the end
            self.write_checkpoint_file(self.checkpoint, *self.run_checkpoint(ended=True))
        super().close()

    # ---- reporting -------------------------------------------------------------------------

    def diag_values(self) -> dict:
        """Counters of the run."""
        values = {'step': self.k, 'steps': self.steps, 'mode': self.mode,
                  msgs.START_TIME_KEY: self.t0_ns,
                  'deadline_misses': self.deadline_misses, 'late_commands': self.late_commands,
                  'commands_received': self.commands_received,
                  'timeout_commands': self.timeout_commands,
                  'rejected_commands': sum(self.rejected_commands.values()),
                  **{f'rejected_commands.{r}': n for r, n in self.rejected_commands.items()},
                  'duplicate_commands': self.duplicate_commands,
                  'resumed_from': self.resumed_from}
        if self.faults.active:
            values.update({f'faults.{kind}': n for kind, n in self.faults_injected.items()})
            nan_steps, fade = self.faults.vd_nan_steps, self.faults
            values['faults.nan_start_step'] = min(nan_steps, default=0)
            values['faults.nan_end_step'] = max(nan_steps, default=-1) + 1
            values['faults.fade_start_step'] = fade.fade_start_step
            values['faults.fade_end_step'] = fade.fade_start_step + fade.fade_steps
        values.update(latency_summary(self.latencies_ns))
        values.update({f'published.{k}': v for k, v in self.published.items()})
        values['published.diagnostics'] += 1       # this update included
        return values

    def health_state(self) -> tuple[bool, str]:
        """Samples are expected between step 0 and the last step."""
        if not self.started:
            return False, 'waiting for the graph before step 0'
        if self.done:
            return False, f'run complete: {self.steps} steps'
        return True, ''

    def health_counters(self) -> tuple[int, int, int, int]:
        """Deadline misses, late commands, actuator timeouts, refused (rejected or duplicate)
        commands so far: a status WARNs (ERROR) for those new since the last update."""
        return (self.deadline_misses, self.late_commands, self.timeout_commands,
                sum(self.rejected_commands.values()) + self.duplicate_commands)

    def node_status(self) -> list[msgs.Status]:
        """``<node>: loop``: ERROR while the actuator timeout policy acts, WARN for deadline
        misses or late commands since the last update, else OK."""
        rejected = sum(self.rejected_commands.values())
        now = self.health_counters()
        new_misses, new_late, new_timeouts, new_refused = (
            a - b for a, b in zip(now, self.reported))
        self.reported = now
        summary = (f'{self.deadline_misses} deadline misses, {self.late_commands} late '
                   f'commands, {self.timeout_commands} actuator timeouts, {rejected} rejected '
                   f'and {self.duplicate_commands} duplicate commands so far')
        if not self.started:
            level, message = 'ok', 'waiting for the graph before step 0'
        elif new_timeouts:
            level, message = 'error', (f'actuator timeout: {self.timeout_policy} for '
                                       f'{new_timeouts} steps without a command; {summary}')
        elif new_misses or new_late or new_refused:
            level, message = 'warn', (f'{new_misses} deadline misses, {new_late} late and '
                                      f'{new_refused} refused (rejected or duplicate) commands '
                                      f'since the last update; {summary}')
        elif self.done:
            level, message = 'ok', f'run complete: {self.steps} steps; {summary}'
        else:
            resumed = f'; run resumed from a {self.resumed_from}' if self.resumed_from else ''
            level, message = 'ok', f'step {self.k} of {self.steps}{resumed}; {summary}'
        return [self.status('loop', level, message, self.diag_values())]

    def finish(self) -> None:
        """Last step done: final diagnostics, then (optionally) exit."""
        self.done = True
        self.run_wall_s = time.perf_counter() - self.run_started
        if self.step_timer is not None:
            self.step_timer.cancel()
        self.get_logger().info(
            f'run complete: {self.steps} steps in {self.run_wall_s:.3f} s '
            f'({self.steps / max(self.run_wall_s, 1e-9):.0f} steps/s), '
            f'{self.deadline_misses} deadline misses, {self.late_commands} late commands')
        self.publish_health(force=True)    # the final status: run complete
        if self.checkpoint is not None:   # after the last sample's deferred record
            self.flush_deferred()
            self.write_checkpoint_file(self.checkpoint, *self.run_checkpoint(ended=True))
        if self.exit_when_done:
            self.finished = True

    def stats(self) -> dict:
        """Counts plus the run's wall time and misses."""
        stats = super().stats()
        wall = self.run_wall_s if self.done or not self.started else \
            time.perf_counter() - self.run_started
        stats.update({'steps': self.k, 'run_steps': self.steps, 'run_wall_s': wall,
                      'deadline_misses': self.deadline_misses,
                      'timeout_commands': self.timeout_commands,
                      'late_commands': self.late_commands, 'done': self.done,
                      'rejected_commands': dict(self.rejected_commands),
                      'duplicate_commands': self.duplicate_commands,
                      'resumed_from': self.resumed_from,
                      'start_missing': self.start_missing})
        stats.update(latency_summary(self.latencies_ns))
        stats['latency_worst_ms'] = latency_worst(self.latencies_ns)
        return stats


def main(args=None) -> None:
    """Run the channel node."""
    raise SystemExit(run(Channel, args))


if __name__ == '__main__':
    main()
