"""Controller node: one of mpc | lqr | pid | p, switchable at run time by a parameter.

Subscribes ``estimate`` and the latched ``setpoint`` schedule; for estimate k it applies the
set-point entry with the latest stamp ≤ t_k of the newest *complete* schedule revision (so r_k
is known without a race; estimates that arrive before the schedule is complete wait for it).
Publishes ``command`` (u_k, stamped t_k) and, per command, ``controller/step`` (the step's
figures as named scalars: raw and applied command, u_max, status code, compute and solve time,
active constraints, fallbacks, the switches since the previous command…;
:data:`uwoc_ros.contract.topics.CONTROLLER_STEP`), and its health on ``/diagnostics`` at
~1 Hz (every switch since the last update listed; WARN for fallbacks, violated bounds, safe
commands).

The parameter ``controller`` (initialised from the scenario's read-only ``controller.name``)
switches the controller; ``controller.*`` gains and bounds may change too. A change is
validated by building the new controller from the core (unknown names, ``u_max <= 0`` … are
rejected with the core's reason and the running controller stays) and is bumpless: the new
controller starts with ``reset(x̂, r, u_last)`` from the current loop state.

Stale estimate: when no estimate arrived for ``stale_estimate_timeout_s`` (steady clock), the
node sends the safe command of :func:`uwoc_ros.core.safety.safe_command` (damp the angular
velocity, u = −clip(x̂3, ±u_max), on the last estimate propagated with the safe commands sent),
once per timeout in lockstep (each drives one step), once per sample period in real time,
stamped for the sample the channel waits for (lockstep: t_{k+n}; real time: the current
sample), with a WARN health status; the next estimate ends it.

Real time (DDS delivery): the newest estimate is answered, not a backlog
(:mod:`uwoc_ros.nodes.newest`): estimates already waiting behind it are skipped as superseded,
one more than two periods behind the smallest recent arrival lag as late; counted
(``skipped_superseded``, ``skipped_late``: stats, ``/diagnostics`` with WARN, a throttled log
line). Lockstep answers every estimate. Test hook: the environment variable
``UWOC_TEST_COMPUTE_DELAY_S`` makes every compute that much longer (test_controller_skip.py).

Restart: with ``controller_checkpoint_path`` the controller's memory
(:meth:`uwoc_ros.core.control.controllers.Controller.state`: PID integral and last error, MPC warm
start and set-point flags, the static laws' transfer offset) is written after every command
(atomic replace, off the loop's critical path); a restarted controller whose first estimate is
1 … ``controller_checkpoint_max_gap_steps`` steps newer and that runs the same controller
continues from it, otherwise it starts fresh (logged; ``started_from`` in its stats).

Covariance gate (:func:`uwoc_ros.core.safety.untrusted_estimate`): once an estimate of the run
was trusted (P33 ≤ ``covariance_gate.max_rate_variance``, P22 ≤
``covariance_gate.max_bearing_variance``, x̂1 > 0), an estimate that fails the gate (an
estimator restarted from the prior P0 = 1000 I says it knows nothing) is not acted on: the
command for it is the safe command on the last trusted estimate propagated with the safe
commands sent since (its ``controller/step`` status ``untrusted_estimate``; the ``control``
health status WARN, counting them as ``gated_estimates`` in its values and in the stats),
until an estimate passes again. From then on the estimate's bearing is taken on the
set-point's whole-turn branch (:func:`uwoc_ros.core.safety.bearing_on_setpoint_branch`; Vd is
2π-periodic in x2, so a filter that lost its bearing finds it again modulo 2π only, and the
receiver would otherwise be turned whole turns; ``bearing_on_setpoint_branch`` in the
values). The gate reads P in per-step units (``unpack_covariance``).
The paper's cold start from P0 at step 0 is not gated (no estimate was trusted yet), so it
stays exactly as it is; a controller restarted mid-run in lockstep (first estimate after step
0) gates from its first estimate on.
"""

from __future__ import annotations

from collections import deque
import os
from pathlib import Path
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.core.control.controllers import make_controller
from uwoc_ros.core.safety import (
    bearing_on_setpoint_branch,
    safe_command,
    stale_command_stamp,
    untrusted_estimate,
)
from uwoc_ros.core.schema import scenario_from_params
from uwoc_ros.nodes.base import UwocNode, run
from uwoc_ros.nodes.newest import past_deadline, take_newest


class ControllerNode(UwocNode):
    """The alignment controller."""

    def __init__(self) -> None:
        # Scenario parameters are read-only here, except the controller's own.
        super().__init__('controller', writable=lambda name: name.startswith('controller.')
                         and name != 'controller.name')
        initial = self.get_parameter('controller').value
        self.scn = self.scenario()
        self.ctrl = make_controller(initial, self.scn, batch=1)
        self.ctrl.reset()
        self.name = initial
        self.switches = 0
        self.fallbacks = 0                # commands whose status was a fallback, so far
        self.switch_notes: list[str] = []        # switches since the last health update
        self.switches_at_command = 0             # switches when the last command was sent
        self.violations = 0
        # fallbacks, violations, safe commands, gated estimates, skipped (real time)
        self.reported = (0, 0, 0, 0, 0)
        self.schedules: dict[int, dict[int, tuple[int, float, float]]] = {}
        self.schedule_counts: dict[int, int] = {}
        self.active: list[tuple[int, float, float]] | None = None
        self.active_setpoints: list[np.ndarray] = []     # [[r2, r3]] per active entry
        self.active_setpoint_floats: list[tuple[float, float]] = []   # the same as floats
        self.estimate_buffer = np.zeros((1, 3))          # x̂_k, filled in place every step
        self.pending: list = []        # estimates waiting for a complete schedule
        self.last_estimate = self.last_setpoint = None
        self.last_command = None
        self.last_step_stamp = None
        self.dt_ns = topics.period_ns(self.scn.sample_period_s)
        # lockstep: the stamp of the last sample of the run (no safe command after it)
        self.last_run_stamp = topics.period_ns(self.get_parameter('start_time_s').value) \
            + self.scn.steps * self.dt_ns if self.mode == 'lockstep' else None
        self.stale_timeout_s = self.get_parameter('stale_estimate_timeout_s').value
        path = self.get_parameter('controller_checkpoint_path').value
        self.checkpoint = Path(path) if path else None
        self.checkpoint_checked = False
        self.restored = 'fresh'
        self.last_activity = time.monotonic()
        self.stale_estimate = None        # propagated last estimate while stale
        self.stale_issued = 0
        self.stale_events = 0
        self.safe_commands = 0
        self.last_safe_stamp = 0
        self.max_rate_var = self.get_parameter('covariance_gate.max_rate_variance').value
        self.max_bearing_var = self.get_parameter('covariance_gate.max_bearing_variance').value
        self.gate_armed = False           # an estimate of this run was trusted
        self.gated_estimate = None        # last trusted estimate, propagated while gated
        self.trusted_estimate = None
        self.gated_estimates = 0
        self.bearing_on_branch = False    # trusted again after the gate: x̂2 modulo 2π only
        # real time: estimates skipped (nodes/newest.py), the DDS subscription they come from
        self.skipped_superseded, self.skipped_late, self.estimate_queue = 0, 0, None
        self.t0_ns = topics.period_ns(self.get_parameter('start_time_s').value)
        # test hook (test_controller_skip.py): every compute takes this much longer
        self.test_delay_s = float(os.environ.get('UWOC_TEST_COMPUTE_DELAY_S') or 0.0)
        # real time: how far the channel's samples lag their stamps (wall clock at arrival of
        # the estimate minus its stamp; the smallest of the last ones, robust to latency spikes)
        self.arrival_lags_ns: deque[int] = deque(maxlen=10)
        # real time: once stale, one safe command per sample (the channel would otherwise
        # repeat the last one at every tick); lockstep: each safe command drives one step
        check_period = self.stale_timeout_s / 4.0
        if self.mode == 'realtime':
            check_period = min(check_period, self.scn.sample_period_s / 4.0)
        self.stale_timer = self.create_timer(check_period, self.check_stale,
                                             clock=self.steady_clock)
        if 'transmitter' not in self.get_parameter('expected_nodes').value:
            # No transmitter in this graph: the scenario's own schedule, stamped like the
            # transmitter would (t_0 + s Δ).
            t0, dt = topics.period_ns(self.get_parameter('start_time_s').value), topics.period_ns(
                self.scn.sample_period_s)
            self.activate([(t0 + step * dt, float(value), 0.0) for step, value in
                           zip(self.scn.setpoint.steps, self.scn.setpoint.values_rad)])
        self.make_publisher('command', topics.COMMAND)
        self.make_publisher('step', topics.CONTROLLER_STEP)
        self.dt = self.scn.sample_period_s
        self.command_rate = self.frequency_check(
            'commands', 1.0 / self.dt if self.mode == 'realtime' else None)
        self.estimate_stamps = self.timestamp_check('estimate')
        self.subscribe(topics.SETPOINT, self.on_setpoint)
        self.when_outputs_matched(self.subscribe_estimates)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.get_logger().info(f'controller {initial!r}')

    def declare_extra_parameters(self) -> None:
        """``controller`` (initialised from ``controller.name`` unless given) and the MPC's."""
        initial = self.parameters.given.get('controller',
                                            self.get_parameter('controller.name').value)
        self.declare_from_spec(self.own_specs['controller'], value=initial)
        self.declare_mpc_parameters()

    def declare_mpc_parameters(self) -> None:
        """``controller.mpc.*`` with descriptors from the MPC's own specs (core/control/mpc.py).

        The given values (params files, ``-p``) and the packaged ones (config/paper.yaml) are
        declared; keys the MPC leaves to other sections when absent (e.g. ``q_diag`` →
        ``controller.lqr.q_diag``) only when given. Unknown keys are declared untyped, so that
        building the MPC rejects them with its reason.
        """
        prefix = 'controller.mpc.'
        names = set(self.parameters.given_names(lambda n: n.startswith(prefix)))
        names |= {n for n in self.parameters.defaults if n.startswith(prefix)}
        try:
            from uwoc_ros.core.control.mpc import MPC_PARAM_SPECS
        except ImportError as error:  # the MPC module or osqp is missing
            self.get_logger().warning(f'MPC parameters untyped: {error}')
            for name in sorted(names):
                self.parameters.declare_untyped(name, 'validated by core/control/mpc.py')
            return
        for spec in MPC_PARAM_SPECS:
            if spec.name in names:
                self.declare_from_spec(spec)
                self.own_specs[spec.name] = spec
        for name in sorted(names - set(self.own_specs)):
            self.parameters.declare_untyped(name, 'not an MPC parameter')

    def subscribe_estimates(self) -> None:
        """Subscribe ``estimate``; in real time over DDS, waiting estimates can be skipped."""
        subscription = self.subscribe_loop(topics.ESTIMATE, self.on_estimate)
        manager = UwocNode.intra_process
        if self.mode == 'realtime' and (manager is None
                                        or not manager.serves(topics.ESTIMATE.name)):
            self.estimate_queue = subscription

    # ---- set-point schedule ----------------------------------------------------------------

    def on_setpoint(self, msg) -> None:
        """Collect schedule entries; a revision becomes active once complete."""
        self.count_received('setpoint')
        entry = msgs.unpack_setpoint(msg, self.scn.sample_period_s)
        entries = self.schedules.setdefault(entry.revision, {})
        entries[entry.index] = (entry.stamp_ns, entry.r2_rad, entry.r3_rad_per_step)
        self.schedule_counts[entry.revision] = entry.count
        complete = [r for r, e in self.schedules.items() if len(e) >= self.schedule_counts[r]]
        if complete:
            newest = max(complete)
            self.activate(sorted(self.schedules[newest].values()))
        while self.active is not None and self.pending:
            self.process(self.pending.pop(0))

    def activate(self, entries: list[tuple[int, float, float]]) -> None:
        """Make ``entries`` (stamp, r2, r3), sorted by stamp, the schedule in force."""
        self.active = entries
        self.active_setpoints = [np.array([[r2, r3]]) for _, r2, r3 in entries]
        self.active_setpoint_floats = [(float(r2), float(r3)) for _, r2, r3 in entries]

    def setpoint_at(self, stamp: int) -> np.ndarray:
        """[[r2, r3]] of the active schedule entry with the latest stamp ≤ ``stamp`` (the
        schedule's own array: read only)."""
        return self.active_setpoints[self.active_entry(stamp)]

    def active_entry(self, stamp: int) -> int:
        """Index of the active schedule entry with the latest stamp ≤ ``stamp`` (0 if none)."""
        chosen = 0
        for index, entry in enumerate(self.active):
            if entry[0] <= stamp:
                chosen = index
        return chosen

    # ---- control ---------------------------------------------------------------------------

    def on_estimate(self, msg) -> None:
        """Estimate k → command k (deferred until the schedule is known)."""
        self.count_received('estimate')
        self.last_activity = time.monotonic()
        late, superseded = False, 0
        if self.estimate_queue is not None:     # real time: the newest, if still on time
            msg, superseded = take_newest(self.estimate_queue, msg)
            self.received['estimate'] += superseded
            superseded += len(self.pending)
            self.pending.clear()
        if self.mode == 'realtime':
            lag = self.get_clock().now().nanoseconds - msgs.header_stamp_ns(msg)
            if self.estimate_queue is not None:
                late = past_deadline(lag, self.arrival_lags_ns, self.dt_ns)
                self.skip(superseded, late, msg)
            self.arrival_lags_ns.append(lag)
        if self.stale_estimate is not None:
            self.get_logger().info(f'estimates resumed after {self.stale_issued} safe commands')
            self.stale_estimate = None
        if late:
            return
        if self.active is None:
            self.pending.append(msg)
            return
        self.process(msg)

    def skip(self, superseded: int, late: bool, newest) -> None:
        """Count (and log, throttled) estimates not answered in real time."""
        if not (superseded or late):
            return
        self.skipped_superseded += superseded
        self.skipped_late += late
        what = 'and it is late (past the deadline of its command): not answered' if late \
            else 'answered'
        self.get_logger().warning(
            f'skipped {superseded} estimates superseded by the newest (stamp '
            f'{msgs.header_stamp_ns(newest)}), {what}; so far {self.skipped_superseded} '
            f'superseded, {self.skipped_late} late', throttle_duration_sec=1.0)

    def process(self, msg) -> None:
        """One core call: ``compute(x̂_k, r_k)``; publish the command and its figures."""
        stamp, x_hat = msgs.unpack_estimate(msg, self.dt)
        self.estimate_stamps.tick(stamp, self.get_clock().now().nanoseconds)
        entry = self.active_entry(stamp)
        setpoint = self.active_setpoints[entry]
        if not self.checkpoint_checked:
            self.checkpoint_checked = True
            self.restore_checkpoint(stamp)
            # restarted in the middle of a lockstep run: the estimator is running, gate at once
            self.gate_armed = self.mode == 'lockstep' and stamp > self.t0_ns
        if self.gate(stamp, x_hat, msgs.unpack_covariance(msg, self.dt), setpoint):
            return     # (the buffer keeps the last trusted estimate for the stale watchdog)
        x1, x2, x3 = x_hat
        r2, r3 = self.active_setpoint_floats[entry]
        if self.bearing_on_branch:
            x2 = bearing_on_setpoint_branch(x2, r2)
        started = time.perf_counter()
        if self.test_delay_s:
            time.sleep(self.test_delay_s)
        command = self.ctrl.compute_one(x1, x2, x3, r2, r3)       # the floats' path
        elapsed = time.perf_counter() - started
        self.publish('command', msgs.pack_command(stamp, command, self.dt,
                                                  self.frame(topics.COMMAND)))
        self.command_rate.tick()
        estimate = self.estimate_buffer     # for a controller switch (bumpless) and the watchdog
        estimate[0, 0], estimate[0, 1], estimate[0, 2] = x1, x2, x3
        self.last_estimate, self.last_setpoint, self.last_command = estimate, setpoint, command
        self.last_step_stamp = stamp
        out = self.ctrl.output
        # The command has gone. Everything the figures need is taken now: the controller's
        # buffers belong to the next step by the time they are published.
        figures = self.ctrl.diagnostics()
        if out.status[0].startswith('fallback'):
            self.fallbacks += 1
        self.violations += bool(out.violated[0])
        step = self.step_figures(out, figures, command, float(setpoint[0, 0]), elapsed)
        # built and published after the command has gone (off the loop's critical path)
        self.publish_step(stamp, step)
        if self.checkpoint is not None:
            state = self.ctrl.state()       # now: the memory this command left
            self.defer(lambda: self.write_checkpoint_file(self.checkpoint, stamp,
                                                          {'state': state}))

    def gate(self, stamp: int, x_hat, covariance, setpoint) -> bool:
        """Covariance gate: True if estimate ``stamp`` was not trusted and its safe command
        was sent instead of the controller's."""
        reason = untrusted_estimate(x_hat, covariance, self.max_rate_var, self.max_bearing_var)
        if reason is None:
            if self.gated_estimate is not None:
                self.bearing_on_branch = True
                self.get_logger().info(f'estimate trusted again at stamp {stamp} '
                                       f'({self.gated_estimates} gated so far); its bearing '
                                       "is taken on the set-point's whole-turn branch from "
                                       'now on')
            self.gate_armed, self.gated_estimate = True, None
            self.trusted_estimate = np.array(x_hat, dtype=float)
            return False
        if not self.gate_armed:
            return False          # the run's cold start: the paper's loop, unchanged
        if self.gated_estimate is None:
            self.gated_estimate = (self.trusted_estimate if self.trusted_estimate is not None
                                   else np.zeros(3))
        u, self.gated_estimate = safe_command(self.gated_estimate, self.scn.controller.u_max)
        self.gated_estimates += 1
        self.last_step_stamp, self.last_command = stamp, u
        self.get_logger().warn(f'estimate stamped {stamp} not trusted ({reason}: P22 '
                               f'{covariance[1][1]:.3g}, P33 {covariance[2][2]:.3g}, x̂1 '
                               f'{x_hat[0]:.3g}): safe command u = {u:.4f}',
                               throttle_duration_sec=1.0)
        self.publish('command', msgs.pack_command(stamp, u, self.dt,
                                                  self.frame(topics.COMMAND)))
        self.command_rate.tick()
        step = {'command': u, 'raw_command': u, 'u_max': float(self.ctrl.u_max),
                'setpoint': float(setpoint[0, 0]),
                'status': msgs.controller_status_code('untrusted_estimate'),
                'violated': 0.0, 'clipped': 0.0, 'fallbacks': self.fallbacks,
                'safe_commands': self.safe_commands, 'switches': self.switches}
        self.publish_step(stamp, step)
        return True

    def restore_checkpoint(self, stamp: int) -> None:
        """Restart: continue from the checkpoint if it is of this controller and recent."""
        found = self.read_checkpoint(
            self.checkpoint, stamp, self.dt_ns,
            self.get_parameter('controller_checkpoint_max_gap_steps').value)
        if found is None:
            return
        saved, gap = found
        try:
            if saved['state'].get('controller') != self.name:
                self.get_logger().info(f'controller checkpoint is of '
                                       f'{saved["state"].get("controller")!r}, not '
                                       f'{self.name!r}: starting fresh')
                return
            self.ctrl.restore(saved['state'])
        except (ValueError, KeyError, TypeError, AttributeError) as error:
            self.get_logger().warning(f'controller checkpoint {self.checkpoint} unusable: '
                                      f'{error}')
            return
        self.restored = f'checkpoint stamped {saved["stamp_ns"]}, gap {gap} steps'
        self.get_logger().info(f'{self.name} restarted from the {self.restored}')

    def step_figures(self, out, figures: dict, command: float, setpoint: float,
                     compute_time_s: float) -> dict[str, float]:
        """The ``controller/step`` figures of one command (contract: NaN where none).

        ``figures`` are the controller's own (``Controller.diagnostics()``), taken right after
        the command was published.
        """
        diag = {key: value[0] if isinstance(value, (list, tuple, np.ndarray)) and len(value)
                else value for key, value in figures.items()}
        step = {'command': command, 'raw_command': float(out.raw[0]),
                'u_max': float(self.ctrl.u_max), 'setpoint': setpoint,
                'status': msgs.controller_status_code(out.status[0]),
                'violated': float(out.violated[0]), 'clipped': float(out.clipped[0]),
                'compute_time_s': compute_time_s, 'fallbacks': self.fallbacks,
                'safe_commands': self.safe_commands, 'switches': self.switches}
        for key in ('solve_time_s', 'iterations', 'slack', 'ber_released', 'shortcut'):
            if key in diag:
                step[key] = float(diag[key])
        if 'active' in diag:
            step['active_constraints'] = float(len(diag['active']))
        return step

    def publish_step(self, stamp: int, step: dict[str, float]) -> None:
        """``controller/step`` of one command (deferred), with the switches since the last."""
        step['switches_in_step'] = self.switches - self.switches_at_command
        self.switches_at_command = self.switches
        self.publish_deferred('step', lambda: msgs.pack_step(
            topics.CONTROLLER_STEP, stamp, step, self.dt, self.frame(topics.CONTROLLER_STEP)))

    def health_state(self) -> tuple[bool, str]:
        """Commands are expected once estimates arrive, until the run's last sample."""
        if self.last_step_stamp is None:
            return False, 'waiting for the first estimate'
        if self.last_run_stamp is not None and self.last_step_stamp >= self.last_run_stamp:
            return False, 'run complete: the last estimate answered'
        return True, ''

    def node_status(self) -> list[msgs.Status]:
        """``<node>: control``: WARN for fallbacks, violated bounds or safe commands (stale
        estimates) since the last update, else OK; every switch since then is listed."""
        now = (self.fallbacks, self.violations, self.safe_commands, self.gated_estimates,
               self.skipped_superseded + self.skipped_late)
        new_fallbacks, new_violations, new_safe, new_gated, new_skipped = (
            a - b for a, b in zip(now, self.reported))
        self.reported = now
        notes, self.switch_notes = self.switch_notes, []
        values = {'controller': self.name, 'commands': self.published['command'],
                  'fallbacks': self.fallbacks, 'violations': self.violations,
                  'safe_commands': self.safe_commands, 'stale_events': self.stale_events,
                  'gated_estimates': self.gated_estimates,
                  'bearing_on_setpoint_branch': self.bearing_on_branch,
                  'skipped_superseded': self.skipped_superseded,
                  'skipped_late': self.skipped_late,
                  'switches': self.switches, 'switches_since_last_update': len(notes),
                  'started_from': self.restored,
                  'published.diagnostics': self.published['diagnostics'] + 1}
        values.update({f'switch.{i + 1}': note for i, note in enumerate(notes)})
        problems = [f'{n} {what}' for n, what in ((new_fallbacks, 'fallbacks'),
                                                 (new_violations, 'violated bounds'),
                                                 (new_safe, 'safe commands (stale estimate)'),
                                                 (new_gated, 'untrusted estimates (safe '
                                                             'command on the last trusted)'),
                                                 (new_skipped, 'estimates skipped (superseded '
                                                               'or late)'))
                    if n]
        switched = f'; switched {", ".join(notes)}' if notes else ''
        if problems:
            level = 'warn'
            message = f'{self.name}: {", ".join(problems)} since the last update{switched}'
        else:
            level = 'ok'
            message = f'{self.name}: {self.published["command"]} commands{switched}'
        return [self.status('control', level, message, values)]

    def check_stale(self) -> None:
        """Steady-clock watchdog: a safe command per timeout (lockstep) or per sample (real
        time) while no estimate arrives."""
        if self.last_estimate is None:
            return
        now = None
        if self.mode == 'realtime':   # on the channel's time line: now minus its lag
            now = self.get_clock().now().nanoseconds - min(self.arrival_lags_ns, default=0)
        stale = self.stale_estimate is not None
        if not (stale and now is not None) and \
                time.monotonic() - self.last_activity < self.stale_timeout_s:
            return
        stamp = stale_command_stamp(self.last_step_stamp, self.stale_issued + 1 if stale else 1,
                                    self.dt_ns, now)
        if stale and now is not None and stamp <= self.last_safe_stamp:
            return  # real time: this sample has its safe command already
        if self.last_run_stamp is not None and self.last_step_stamp >= self.last_run_stamp:
            return  # the run is over (lockstep), nothing is waiting for a command
        if not any(info.node_name == 'channel' and info.node_namespace == self.get_namespace()
                   for info in self.get_subscriptions_info_by_topic(
                       self.resolve_topic_name(topics.COMMAND.name))):
            return  # no channel (it finished or is not up): nobody waits for a command
        if not stale:
            self.stale_estimate, self.stale_issued = self.last_estimate[0].copy(), 0
            self.stale_events += 1
        u, self.stale_estimate = safe_command(self.stale_estimate, self.scn.controller.u_max)
        self.stale_issued += 1
        self.safe_commands += 1
        self.last_safe_stamp = stamp
        self.last_activity = time.monotonic()
        self.last_command = u
        self.get_logger().warn(f'stale estimate (none for {self.stale_timeout_s} s since '
                               f'stamp {self.last_step_stamp}): safe command u = {u:.4f}',
                               throttle_duration_sec=1.0)
        self.publish('command', msgs.pack_command(stamp, u, self.dt, self.frame(topics.COMMAND)))
        self.command_rate.tick()
        setpoint = float(self.setpoint_at(stamp)[0, 0])
        step = {'command': u, 'raw_command': u, 'u_max': float(self.ctrl.u_max),
                'setpoint': setpoint, 'status': msgs.controller_status_code('stale_estimate'),
                'violated': 0.0, 'clipped': 0.0, 'fallbacks': self.fallbacks,
                'safe_commands': self.safe_commands, 'switches': self.switches}
        self.publish_step(stamp, step)

    # ---- parameters ------------------------------------------------------------------------

    def on_set_parameters(self, params) -> SetParametersResult:
        """Validate a switch / gain change by building the controller; swap it bumplessly."""
        result = self.validate_own(params)
        if not result.successful:
            return result
        relevant = [p for p in params if p.name == 'controller'
                    or p.name.startswith('controller.')]
        if not relevant:
            return SetParametersResult(successful=True)
        name = self.name
        for p in relevant:
            if p.name == 'controller':
                name = p.value
        try:
            changes = [p for p in relevant if p.name != 'controller']
            flat = self.scenario_params(changes)
            flat['controller.name'] = name
            scenario = scenario_from_params(flat, source=self.get_fully_qualified_name())
            new = make_controller(name, scenario, batch=1)
        except ValueError as error:
            self.get_logger().warning(f'rejected {[(p.name, p.value) for p in params]}: {error}')
            return SetParametersResult(successful=False, reason=str(error))
        if self.last_estimate is not None:
            new.reset(self.last_estimate, self.last_setpoint, np.array([self.last_command]))
        else:
            new.reset()
        old = self.name
        self.ctrl, self.scn, self.name = new, scenario, name
        self.switches += 1
        self.switch_notes.append(f'{old}->{name} after stamp {self.last_step_stamp}')
        self.get_logger().info(f'controller {old!r} -> {name!r} (bumpless, from u = '
                               f'{self.last_command})')
        return SetParametersResult(successful=True)

    def stats(self) -> dict:
        """Counts and the controller in use."""
        stats = super().stats()
        stats.update({'controller': self.name, 'switches': self.switches,
                      'safe_commands': self.safe_commands, 'stale_events': self.stale_events,
                      'started_from': self.restored,
                      'gated_estimates': self.gated_estimates,
                      'bearing_on_setpoint_branch': self.bearing_on_branch,
                      'skipped_superseded': self.skipped_superseded,
                      'skipped_late': self.skipped_late})
        return stats


def main(args=None) -> None:
    """Run the controller node."""
    raise SystemExit(run(ControllerNode, args))


if __name__ == '__main__':
    main()
