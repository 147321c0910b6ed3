"""Record an in-process simulation as the graph records it (a bag with the topic contract).

:func:`write_simulation_bag` turns one run of :func:`uwoc_ros.core.sim.simulate` into the bag
a lockstep graph run of the same scenario would have recorded: every topic of
:mod:`uwoc_ros.contract.topics`, stamped t_k = t_0 + k Δ, packed by the contract's own
functions (:mod:`uwoc_ros.contract.messages`) and serialized by rclpy, as in the graph; the
tests and the scoring benchmark use it. It needs rclpy, so it belongs to the graph side.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from uwoc_ros.bag.writer import BagWriter
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.contract.topics import NS_PER_S
from uwoc_ros.core.schema import Scenario
from uwoc_ros.core.units import PER_S2, covariance_trace_si, round_trip
from uwoc_ros.core.world.link import minimum_voltage_v

#: Counters the per-step figures and the statuses can be told to advance (``events``).
EVENT_KINDS = ('deadline_miss', 'late_command', 'rejection', 'fallback')
# Log time of a message after t_k, by topic (the graph's order within a step), in units of 0.1 ms.
_LOG_ORDER = {topics.CLOCK.name: 0, topics.TRUTH.name: 1, topics.TRANSMITTER_MOTION.name: 1,
              topics.PHOTODIODE.name: 2, topics.ESTIMATE.name: 3, topics.COMMAND.name: 4}
_LOG_STEP_NS = 100_000


class _Recording:
    """The bag of one simulated run, written topic by topic and step by step."""

    def __init__(self, bag_dir: str | Path, result: Any, scenario: Scenario, row: int,
                 namespace: str, start_ns: int, drop: Mapping[str, Collection[int]],
                 writer_kwargs: Mapping[str, Any]) -> None:
        from rclpy.serialization import serialize_message

        self.serialize = serialize_message
        self.result, self.scenario, self.row, self.start_ns = result, scenario, row, start_ns
        self.drop = {name: set(steps) for name, steps in drop.items()}
        self.prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
        self.node = f'{self.prefix}/' if self.prefix else '/'
        self.delta_ns = topics.period_ns(scenario.sample_period_s)
        self.steps = result.command.shape[1]
        self.writer = BagWriter(bag_dir, **writer_kwargs)
        self.names = {t.name: t.name if t is topics.DIAGNOSTICS
                      else f'{self.prefix}/{t.name.lstrip("/")}' for t in topics.TOPICS}
        self.dt = scenario.sample_period_s
        self.receiver = topics.default_robot(namespace, 'receiver')
        self.transmitter = topics.default_robot(namespace, 'transmitter')
        for topic in topics.TOPICS:
            self.writer.add_topic(self.names[topic.name], topic.type_name)

    def stamp(self, k: int) -> int:
        """t_k."""
        return self.start_ns + k * self.delta_ns

    def put(self, name: str, msg: Any, k: int, order: int | None = None) -> None:
        """Write ``msg`` of sample k on the contract topic ``name`` (unless dropped)."""
        if k in self.drop.get(name, ()):
            return
        order = _LOG_ORDER[name] if order is None else order
        self.writer.write(self.names[name], self.serialize(msg),
                          self.stamp(k) + order * _LOG_STEP_NS)

    def link(self) -> None:
        """``transmitter/link``: the link budget, Vmin, t_0 and Δ."""
        values = {f'link.{key}': value for key, value in vars(self.scenario.link).items()}
        values['vmin_v'] = minimum_voltage_v(self.scenario.link)
        values['start_time_ns'] = self.start_ns
        values['sample_period_ns'] = self.delta_ns
        self.put(topics.TRANSMITTER_LINK.name,
                 msgs.pack_link(self.start_ns, f'{self.node.lstrip("/")}transmitter', values,
                                self.transmitter,
                                topics.frame_id(self.transmitter, topics.TRANSMITTER_LINK)), 0, 0)

    def frame(self, topic: topics.Topic) -> str:
        """The frame_id the pair's node would give ``topic``."""
        robot = self.transmitter if 'transmitter' in topic.publishers else self.receiver
        return topics.frame_id(robot, topic)

    def schedule(self) -> None:
        """The latched set-point schedule, every entry logged at t_0."""
        schedule = self.scenario.setpoint
        if 0 in self.drop.get(topics.SETPOINT.name, ()):
            return
        for index, (step, value) in enumerate(zip(schedule.steps, schedule.values_rad)):
            entry = msgs.SetpointEntry(self.stamp(step), float(value), 0.0, 0, index,
                                       len(schedule.steps))
            self.writer.write(self.names[topics.SETPOINT.name],
                              self.serialize(msgs.pack_setpoint(
                                  entry, self.dt, self.frame(topics.SETPOINT))), self.start_ns)

    def sample(self, k: int, vd: np.ndarray) -> None:
        """Clock, truth, motion, photodiode and estimate of sample k, and command k."""
        result, row, stamp = self.result, self.row, self.stamp(k)
        self.put(topics.CLOCK.name, msgs.pack_clock(stamp), k)
        dt, frame = self.dt, self.frame
        self.put(topics.TRUTH.name, msgs.pack_truth(stamp, result.truth[row, k], dt,
                                                    frame(topics.TRUTH)), k)
        self.put(topics.TRANSMITTER_MOTION.name,
                 msgs.pack_motion(stamp, 0.0, frame(topics.TRANSMITTER_MOTION)), k)
        # the channel applies (and reports) the command as it read it from the command topic
        applied = round_trip(float(result.command[row, k - 1]), PER_S2, dt) if k else 0.0
        self.put(topics.PHOTODIODE.name,
                 msgs.pack_photodiode(stamp, float(vd[k]), float(result.psi_rad[k]), applied,
                                      dt, frame(topics.PHOTODIODE)), k)
        self.put(topics.ESTIMATE.name, msgs.pack_estimate(
            stamp, result.estimate[row, k], result.covariance[row, k], dt,
            frame(topics.ESTIMATE)), k)
        if k < self.steps:
            self.put(topics.COMMAND.name, msgs.pack_command(
                stamp, float(result.command[row, k]), dt, frame(topics.COMMAND)), k)

    def step_figures(self, k: int, counts: Mapping[str, int], missed: bool) -> None:
        """The per-step figures of controller, estimator and channel at sample k."""
        result, row, stamp = self.result, self.row, self.stamp(k)
        if k < self.steps:
            solve = self.solve_time(k)
            self.put(topics.CONTROLLER_STEP.name, msgs.pack_step(topics.CONTROLLER_STEP, stamp, {
                'command': float(result.command[row, k]),
                'raw_command': float(result.raw_command[row, k]),
                'u_max': float(self.scenario.controller.u_max),
                'setpoint': float(result.setpoint_rad[k]),
                'status': msgs.controller_status_code('ok'),
                'violated': float(result.violated[row, k]),
                'clipped': float(result.clipped[row, k]), 'compute_time_s': solve,
                'solve_time_s': solve, 'fallbacks': counts['fallback'], 'safe_commands': 0,
                'switches': 0, 'switches_in_step': 0}, self.dt,
                self.frame(topics.CONTROLLER_STEP)), k, 5)
        self.put(topics.ESTIMATOR_STEP.name, msgs.pack_step(topics.ESTIMATOR_STEP, stamp, {
            'rejected': 0.0, 'reject_reason': 0, 'predict_only': 0.0,
            'rejections': counts['rejection'], 'predict_only_steps': 0, 'updates': k,
            'scan_phase_relearned': 0,
            'covariance_trace': covariance_trace_si(result.covariance[row, k], self.dt)}, self.dt,
            self.frame(topics.ESTIMATOR_STEP)), k, 6)
        self.put(topics.CHANNEL_STEP.name, msgs.pack_step(topics.CHANNEL_STEP, stamp, {
            'missed_command': float(missed), 'fault_nan': 0.0, 'fault_fade': 0.0,
            'deadline_misses': counts['deadline_miss'], 'late_commands': counts['late_command'],
            'timeout_commands': 0, 'steps_planned': self.steps, 'step': k}, self.dt,
            self.frame(topics.CHANNEL_STEP)), k, 6)

    def solve_time(self, k: int) -> float:
        """The controller's compute time of step k (0 when the result has none)."""
        times = self.result.compute_time_s
        return float(times[self.row, k]) if times is not None else 0.0

    def diagnostics(self, k: int, counts: Mapping[str, int]) -> None:
        """The health statuses of controller, channel and estimator on ``/diagnostics``, once
        per second of the run (the graph's nodes publish them once per second of the steady
        clock)."""
        if k % max(1, round(1.0 / self.dt)):
            return
        name = topics.DIAGNOSTICS.name
        node = self.node.lstrip('/')
        misses, rejections = counts['deadline_miss'], counts['rejection']
        statuses = [
            msgs.Status(f'{node}controller: control', 'ok',
                        f'{self.result.controller}: {min(k, self.steps)} commands',
                        self.receiver, {'controller': self.result.controller,
                                        'fallbacks': counts['fallback'], 'switches': 0}),
            msgs.Status(f'{node}channel: loop', 'warn' if misses else 'ok',
                        f'step {k} of {self.steps}; {misses} deadline misses so far',
                        self.receiver, {'step': k, 'steps': self.steps,
                                        'deadline_misses': misses,
                                        'late_commands': counts['late_command']}),
            msgs.Status(f'{node}estimator: samples', 'warn' if rejections else 'ok',
                        f'{rejections} samples rejected so far' if rejections
                        else f'{k + 1} samples, none rejected', self.receiver,
                        {'rejections': rejections, 'predict_only_steps': 0})]
        self.put(name, msgs.pack_statuses(self.stamp(k), statuses), k, 6)


def write_simulation_bag(bag_dir: str | Path, result: Any, scenario: Scenario, row: int = 0, *,
                         namespace: str = '/pair1', start_ns: int = 1_000 * NS_PER_S,
                         stop_step: int | None = None, drop: dict[str, Collection[int]] | None
                         = None, diagnostics: bool = True,
                         vd_override: np.ndarray | None = None,
                         writer_kwargs: dict[str, Any] | None = None,
                         events: dict[str, Collection[int]] | None = None,
                         on_step: Callable[[int], None] | None = None) -> Path:
    """Write one run of a :class:`~uwoc_ros.core.sim.SimResult` as the graph records it.

    Parameters
    ----------
    bag_dir : path-like
        New bag directory.
    result : SimResult
    scenario : Scenario
        The scenario simulated (u_max, link parameters, Δ).
    row : int
        Which seed of the batch.
    namespace : str
        Topic prefix of the pair.
    start_ns : int
        t_0.
    stop_step : int, optional
        Write only samples 0 … stop_step − 1 (a run cut short).
    drop : mapping of contract topic name to steps, optional
        Messages left out (gaps), e.g. ``{'estimate': [10, 11]}``.
    diagnostics : bool
        Write what the nodes report: the per-step figures topics (``controller/step``,
        ``estimator/step``, ``channel/step``), the diagnostics and ``transmitter/link``.
    vd_override : ndarray, shape (N + 1,), optional
        Vd written on ``photodiode`` instead of the simulated one.
    writer_kwargs : dict, optional
        Passed to :class:`~uwoc_ros.bag.writer.BagWriter`.
    events : mapping, optional
        Steps at which the nodes count one of :data:`EVENT_KINDS` (cumulative counters in the
        per-step figures and the /diagnostics statuses, as the graph's nodes publish them).
    on_step : callable, optional
        Called with k after each sample (the tests kill the writer from there).
    """
    recording = _Recording(bag_dir, result, scenario, row, namespace, start_ns, drop or {},
                           writer_kwargs or {})
    samples = recording.steps + 1 if stop_step is None else min(stop_step, recording.steps + 1)
    vd = result.vd[row] if vd_override is None else np.asarray(vd_override, dtype=float)
    if diagnostics:
        recording.link()
    recording.schedule()
    events = {name: set(steps) for name, steps in (events or {}).items()}
    counts = dict.fromkeys(EVENT_KINDS, 0)
    for k in range(samples):
        for name in counts:
            counts[name] += k in events.get(name, ())
        recording.sample(k, vd)
        if diagnostics:
            recording.step_figures(k, counts, k in events.get('deadline_miss', ()))
            recording.diagnostics(k, counts)
        if on_step is not None:
            on_step(k)
    recording.writer.close()
    return Path(bag_dir)
