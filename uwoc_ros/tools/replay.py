"""Replay a recorded bag onto its topics, or re-run the estimator offline on its data.

Two modes:

* **publish** (needs ROS): every recorded message is published again, as the raw CDR bytes it
  was recorded as, on its topic with its recorded type, with the original timing divided by
  ``--rate`` (``--rate 0``: as fast as possible), optionally only ``--topics``. Nodes under
  test then run against recorded data.
* **re-estimate** (``--reestimate``, no ROS graph): the recorded Vd_k, ψ_k and applied commands
  go through the core :class:`~uwoc_ros.core.ekf.ScanningEkf` built from other estimator
  parameters (``--params FILE``, ``-p estimator.xxx=VALUE``); the new estimate is scored
  against the recorded truth next to the recorded estimate (offline estimator tuning).

:func:`write_simulation_bag` records an in-process :func:`~uwoc_ros.core.simulator.simulate`
run as the graph would (the topic contract of :mod:`uwoc_ros.interfaces`); the tests and the
scoring benchmark use it.

Usage::

    uwoc_replay BAG [--rate 2] [--topics estimate photodiode]
    uwoc_replay BAG --reestimate [--params FILE] [-p estimator.measurement_noise_cov_diag=[1,1]]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Collection, Sequence
import importlib
import math
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np
import yaml

from uwoc_ros import interfaces
from uwoc_ros.core.config import EstimatorConfig, Scenario, load_scenario
from uwoc_ros.core.ekf import ScanningEkf
from uwoc_ros.core.link import minimum_voltage_v
from uwoc_ros.tools import score as scorer

NS_PER_S = 1_000_000_000


# --------------------------------------------------------------------------------------------
# A simulate() run as a bag
# --------------------------------------------------------------------------------------------

def _stamp(msg: Any, stamp_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS_PER_S)


def _diagnostic_array(stamp_ns: int, name: str, values: dict[str, Any]):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    array = DiagnosticArray()
    _stamp(array, stamp_ns)
    status = DiagnosticStatus(name=name, message='ok', hardware_id='sim')
    status.values = [KeyValue(key=key, value=repr(value) if isinstance(value, float)
                              else str(value)) for key, value in values.items()]
    array.status = [status]
    return array


def write_simulation_bag(bag_dir: str | Path, result: Any, scenario: Scenario, row: int = 0, *,
                         namespace: str = '/pair1', start_ns: int = 1_000 * NS_PER_S,
                         stop_step: int | None = None, drop: dict[str, Collection[int]] | None
                         = None, diagnostics: bool = True,
                         vd_override: np.ndarray | None = None,
                         writer_kwargs: dict[str, Any] | None = None,
                         events: dict[str, Collection[int]] | None = None,
                         on_step: Callable[[int], None] | None = None) -> Path:
    """Write one run of a :class:`~uwoc_ros.core.simulator.SimResult` as the graph records it.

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
        Write per-step controller / channel / estimator diagnostics and ``transmitter/link``.
    vd_override : ndarray, shape (N + 1,), optional
        Vd written on ``photodiode`` instead of the simulated one.
    writer_kwargs : dict, optional
        Passed to :class:`~uwoc_ros.tools.bag.BagWriter`.
    events : mapping, optional
        Steps at which the diagnostics count a ``deadline_miss``, ``late_command``,
        ``rejection`` or ``fallback`` (cumulative counters, as the graph's nodes publish).
    on_step : callable, optional
        Called with k after each sample (the tests kill the writer from there).
    """
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401 - fail early without ROS
    from geometry_msgs.msg import AccelStamped, PoseWithCovarianceStamped
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from uwoc_ros.tools.bag import BagWriter

    drop = {name: set(steps) for name, steps in (drop or {}).items()}
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    delta_ns = int(round(scenario.sample_period_s * NS_PER_S))
    n_steps = result.command.shape[1]
    samples = n_steps + 1 if stop_step is None else min(stop_step, n_steps + 1)
    vd = result.vd[row] if vd_override is None else np.asarray(vd_override, dtype=float)
    topics = {t.name: f'{prefix}/{t.name}' if t.name != '/clock' else f'{prefix}/clock'
              for t in interfaces.ALL_TOPICS}
    writer = BagWriter(bag_dir, **(writer_kwargs or {}))
    for topic in interfaces.ALL_TOPICS:
        writer.add_topic(topics[topic.name], topic.type_name)

    def put(name: str, msg: Any, step: int, order: int) -> None:
        if step in drop.get(name, ()):
            return
        writer.write(topics[name], serialize_message(msg),
                     start_ns + step * delta_ns + order * 100_000)

    node = f'{prefix}/' if prefix else '/'
    if diagnostics:
        link = {f'link.{key}': value for key, value in vars(scenario.link).items()}
        link['vmin_v'] = minimum_voltage_v(scenario.link)
        link['start_time_ns'] = start_ns
        link['sample_period_ns'] = delta_ns
        put(interfaces.TRANSMITTER_LINK.name,
            _diagnostic_array(start_ns, f'{node}transmitter', link), 0, 0)
    schedule = scenario.setpoint
    for index, (step, value) in enumerate(zip(schedule.steps, schedule.values_rad)):
        entry = JointState(name=list(interfaces.SETPOINT_FIELDS),
                           position=[float(value), 0.0, 0.0, float(index), float(len(
                               schedule.steps))], velocity=[0.0] * 5, effort=[0.0] * 5)
        _stamp(entry, start_ns + step * delta_ns)
        if 0 not in drop.get(interfaces.SETPOINT.name, ()):
            writer.write(topics[interfaces.SETPOINT.name], serialize_message(entry), start_ns)
    truth_msg = JointState(name=list(interfaces.TRUTH_FIELDS), velocity=[0.0] * 3,
                           effort=[0.0] * 3)
    diode_msg = JointState(name=list(interfaces.PHOTODIODE_FIELDS), velocity=[0.0] * 3,
                           effort=[0.0] * 3)
    motion_msg = JointState(name=list(interfaces.TRANSMITTER_MOTION_FIELDS), position=[0.0],
                            velocity=[0.0], effort=[0.0])
    estimate_msg = PoseWithCovarianceStamped()
    command_msg = AccelStamped()
    events = {name: set(steps) for name, steps in (events or {}).items()}
    counts = dict.fromkeys(('deadline_miss', 'late_command', 'rejection', 'fallback'), 0)
    for k in range(samples):
        stamp = start_ns + k * delta_ns
        for name in counts:
            counts[name] += k in events.get(name, ())
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(stamp, NS_PER_S)
        put('/clock', clock, k, 0)
        _stamp(truth_msg, stamp)
        truth_msg.position = [float(v) for v in result.truth[row, k]]
        put(interfaces.TRUTH.name, truth_msg, k, 1)
        _stamp(motion_msg, stamp)
        put(interfaces.TRANSMITTER_MOTION.name, motion_msg, k, 1)
        _stamp(diode_msg, stamp)
        applied = float(result.command[row, k - 1]) if k else 0.0
        diode_msg.position = [float(vd[k]), float(result.psi_rad[k]), applied]
        put(interfaces.PHOTODIODE.name, diode_msg, k, 2)
        _stamp(estimate_msg, stamp)
        x_hat = result.estimate[row, k]
        position = estimate_msg.pose.pose.position
        position.x, position.y, position.z = (float(v) for v in x_hat)
        covariance = np.zeros((6, 6))
        covariance[:3, :3] = result.covariance[row, k]
        estimate_msg.pose.covariance = [float(v) for v in covariance.ravel()]
        put(interfaces.ESTIMATE.name, estimate_msg, k, 3)
        if k < n_steps:
            _stamp(command_msg, stamp)
            command_msg.accel.angular.z = float(result.command[row, k])
            put(interfaces.COMMAND.name, command_msg, k, 4)
            if diagnostics:
                solve = (float(result.compute_time_s[row, k])
                         if result.compute_time_s is not None else 0.0)
                put(interfaces.DIAGNOSTICS.name, _diagnostic_array(stamp, f'{node}controller', {
                    'controller': result.controller,
                    'command': float(result.command[row, k]),
                    'raw': float(result.raw_command[row, k]),
                    'violated': bool(result.violated[row, k]),
                    'clipped': bool(result.clipped[row, k]), 'status': 'ok',
                    'setpoint': float(result.setpoint_rad[k]), 'compute_time_s': solve,
                    'u_max': float(scenario.controller.u_max), 'switches': 0,
                    'solve_time_s': solve, 'iterations': 25,
                    'solver_status': 'solved', 'warm_start': 'shifted',
                    'active': "('input',)", 'slack': 0.0,
                    'fallback_count': counts['fallback'],
                    'h': float(result.raw_command[row, k]), 'ber_released': False,
                    'published.command': k + 1, 'published.diagnostics': k + 1}), k, 5)
        if diagnostics:
            put(interfaces.DIAGNOSTICS.name, _diagnostic_array(stamp, f'{node}channel', {
                'step': k, 'steps': n_steps, 'deadline_misses': counts['deadline_miss'],
                'late_commands': counts['late_command']}), k, 6)
            put(interfaces.DIAGNOSTICS.name, _diagnostic_array(stamp, f'{node}estimator', {
                'rejections': counts['rejection'], 'predict_only_steps': 0}), k, 6)
        if on_step is not None:
            on_step(k)
    writer.close()
    return Path(bag_dir)


# --------------------------------------------------------------------------------------------
# Re-estimation
# --------------------------------------------------------------------------------------------

def reestimate(vd: np.ndarray, psi: np.ndarray, applied: np.ndarray,
               config: EstimatorConfig) -> np.ndarray:
    """Run the scanning EKF over recorded samples, as the simulator's loop does.

    Parameters
    ----------
    vd, psi : ndarray, shape (N + 1,)
        Vd_k and ψ_k of samples 0 … N (NaN: missing, rejected by the filter).
    applied : ndarray, shape (N,)
        u_k applied between samples k and k + 1.
    config : EstimatorConfig

    Returns
    -------
    ndarray, shape (N + 1, 3)
        x̂_0 … x̂_N.
    """
    vd = np.asarray(vd, dtype=float)
    psi = np.asarray(psi, dtype=float)
    applied = np.asarray(applied, dtype=float)
    if not len(vd) == len(psi) == len(applied) + 1:
        raise ValueError(f'reestimate: need N + 1 samples and N commands, got {len(vd)}, '
                         f'{len(psi)}, {len(applied)}')
    ekf = ScanningEkf(config, 1)
    estimate = np.empty((len(vd), 3))
    ekf.first_sample(vd[:1], psi[:1])
    estimate[0] = ekf.x[0]
    for k in range(len(applied)):
        ekf.step(applied[k:k + 1], vd[k + 1:k + 2], psi[k + 1:k + 2])
        estimate[k + 1] = ekf.x[0]
    return estimate


def recorded_inputs(arrays: scorer.RunArrays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Vd, ψ, applied u) of aligned bag arrays for :func:`reestimate`.

    The applied command u_k is the photodiode's ``applied_command`` of sample k + 1 (what the
    channel applied), else the command topic.

    Raises
    ------
    ValueError
        If the bag has no photodiode topic.
    """
    if arrays.vd is None or arrays.psi is None:
        raise ValueError('re-estimation needs the photodiode topic (Vd, ψ, applied command)')
    applied = arrays.command.copy()
    if arrays.applied is not None:
        recorded = arrays.applied[1:arrays.steps + 1]
        applied = np.where(np.isfinite(recorded), recorded, applied)
    return arrays.vd, arrays.psi, applied


def parse_assignment(text: str) -> tuple[str, Any]:
    """``name=value`` with a YAML value (``-p estimator.process_noise_cov_diag=[1,1,1]``).

    Raises
    ------
    ValueError
        Without ``=``.
    """
    name, sep, value = text.partition('=')
    if not sep or not name:
        raise ValueError(f'-p {text!r}: expected name=value')
    name = name.strip()
    return name, yaml.safe_load(value)


def reestimate_bag(path: str | Path, params_files: Sequence[str] = (),
                   overrides: dict[str, Any] | None = None, *, namespace: str | None = None,
                   u_max: float | None = None, window_s: str | None = None
                   ) -> dict[str, Any]:
    """Re-run the estimator on a bag with other parameters and score both estimates.

    Returns a mapping with ``recorded`` and ``reestimated`` figures, the new ``estimate``
    (N + 1, 3), the aligned ``arrays``, the largest difference to the recorded estimate
    ``max_abs_difference``, and the ``scenario`` used.
    """
    scenario = load_scenario(params_files, overrides)
    recorded = scorer.score_bag(path, u_max=u_max, window_s=window_s, namespace=namespace,
                                scenario=scenario)
    arrays = recorded.arrays
    vd, psi, applied = recorded_inputs(arrays)
    estimate = reestimate(vd, psi, applied, scenario.estimator)
    new_arrays = scorer.RunArrays(**{**vars(arrays), 'estimate': estimate})
    figures = scorer.score_arrays(new_arrays, recorded.figures['u_max'],
                                  recorded.figures['vmin_v'],
                                  scorer.parse_window(window_s, arrays.sample_period_s))
    difference = np.abs(estimate - arrays.estimate)
    return {'recorded': recorded.figures, 'reestimated': figures, 'estimate': estimate,
            'arrays': arrays, 'scenario': scenario, 'truncated': recorded.truncated,
            'max_abs_difference': float(np.nanmax(difference)) if difference.size else math.nan}


def format_reestimate(report: dict[str, Any]) -> str:
    """The recorded and re-estimated figures side by side."""
    keys = ('tracking_rmse_x2', 'tracking_rmse_x3', 'truth_tracking_rmse_x2',
            'estimation_rmse_x1', 'estimation_rmse_x2', 'estimation_rmse_x3',
            'window_estimation_rmse_x2', 'window_tracking_rmse_x2', 'convergence_steps_x2')
    lines = [f'{"figure":28s} {"recorded":>12s} {"re-estimated":>12s}']
    for key in keys:
        if key in report['reestimated'] or key in report['recorded']:
            lines.append(f'{key:28s} {report["recorded"].get(key, math.nan):12.6f} '
                         f'{report["reestimated"].get(key, math.nan):12.6f}')
    lines.append(f'max |x̂_new − x̂_recorded| = {report["max_abs_difference"]:.3g}')
    return '\n'.join(lines)


# --------------------------------------------------------------------------------------------
# Publishing
# --------------------------------------------------------------------------------------------

def message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type``.

    Raises
    ------
    ValueError
        If the package or type cannot be imported.
    """
    package, _, name = type_name.replace('/msg/', '/').partition('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f'type {type_name}: cannot import {package}.msg.{name}') from error


def select_topics(bag_topics: Collection[str], wanted: Sequence[str] | None) -> list[str]:
    """Bag topics to replay: all, or those matching ``wanted`` on their last components.

    Raises
    ------
    ValueError
        If a wanted topic matches nothing (names it).
    """
    if not wanted:
        return sorted(bag_topics)
    chosen = []
    for name in wanted:
        matches = [t for t in bag_topics if t == name or scorer.topic_matches(t, name)]
        if not matches:
            raise ValueError(f'topic {name}: not in the bag ({", ".join(sorted(bag_topics))})')
        chosen += [m for m in matches if m not in chosen]
    return chosen


def replay_schedule(log_times_ns: Sequence[int], rate: float) -> np.ndarray:
    """Wall-clock offset (s) of each message from the first: Δt / rate (0 when rate is 0)."""
    times = np.asarray(log_times_ns, dtype=np.int64)
    if rate < 0:
        raise ValueError(f'--rate must be >= 0, got {rate}')
    if rate == 0 or times.size == 0:
        return np.zeros(times.size)
    return (times - times[0]) / NS_PER_S / rate


def is_latched(offered_qos_profiles: str) -> bool:
    """Whether every recorded publisher of a topic offered transient-local durability."""
    try:
        profiles = yaml.safe_load(offered_qos_profiles or '[]') or []
    except yaml.YAMLError:
        return False
    return bool(profiles) and all(isinstance(p, dict) and p.get('durability') ==
                                  'transient_local' for p in profiles)


def replay_qos(offered_qos_profiles: str):
    """Reliable, depth 100; transient-local when the recorded publishers were (latched)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL
                      if is_latched(offered_qos_profiles) else DurabilityPolicy.VOLATILE)


def remap_topic(topic: str, remaps: Sequence[tuple[str, str]]) -> str:
    """Apply the first matching ``(from_prefix, to_prefix)`` to a topic name."""
    for old, new in remaps:
        old = '/' + old.strip('/')
        if topic == old or topic.startswith(old + '/'):
            return '/' + (new.strip('/') + topic[len(old):]).strip('/')
    return topic


def parse_remap(text: str) -> tuple[str, str]:
    """``FROM:=TO`` (topic prefixes).

    Raises
    ------
    ValueError
        Without ``:=``.
    """
    old, sep, new = text.partition(':=')
    if not sep or not old:
        raise ValueError(f'--remap {text!r}: expected FROM:=TO')
    return old, new


def publish_bag(path: str | Path, *, rate: float = 1.0, topics: Sequence[str] | None = None,
                wait_for_subscribers_s: float = 0.0, node_name: str = 'uwoc_replay',
                remaps: Sequence[tuple[str, str]] = (),
                progress: Callable[[int, int], None] | None = None) -> int:
    """Publish a bag's messages (raw CDR) with their recorded types and timing; needs rclpy.

    Returns the number of messages published.
    """
    import rclpy

    from uwoc_ros.tools.bag import BagReader, bag_info

    info = bag_info(path)
    chosen = select_topics(info.topics, topics)
    messages = list(BagReader(path).read_raw(chosen))
    schedule = replay_schedule([m.log_time_ns for m in messages], rate)
    rclpy.init()
    try:
        node = rclpy.create_node(node_name)
        publishers = {t: node.create_publisher(
            message_class(info.topics[t].type_name), remap_topic(t, remaps),
            replay_qos(info.topics[t].offered_qos_profiles)) for t in chosen}
        deadline = time.monotonic() + wait_for_subscribers_s
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() for p in publishers.values()):
            time.sleep(0.02)
        started = time.monotonic()
        report_every = max(1, len(messages) // 10)
        for index, (message, offset) in enumerate(zip(messages, schedule)):
            delay = started + offset - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publishers[message.topic].publish(message.data)
            if progress is not None and ((index + 1) % report_every == 0):
                progress(index + 1, len(messages))
        time.sleep(0.2)  # let reliable writers deliver the tail
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return len(messages)


def build_parser() -> argparse.ArgumentParser:
    """The ``uwoc_replay`` command line."""
    parser = argparse.ArgumentParser(prog='uwoc_replay', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', help='bag directory (or .mcap file)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='speed-up of the recorded timing (0: as fast as possible)')
    parser.add_argument('--topics', nargs='+', help='replay only these (last components)')
    parser.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                        help='publish topics under FROM on TO instead (e.g. /pair1:=/replay)')
    parser.add_argument('--wait-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds for a subscriber on every topic')
    parser.add_argument('--reestimate', action='store_true',
                        help='re-run the EKF offline on the recorded data and score it')
    parser.add_argument('--params', action='append', default=[], metavar='FILE',
                        help='params file(s) over config/paper.yaml (re-estimation)')
    parser.add_argument('-p', dest='assignments', action='append', default=[],
                        metavar='NAME=VALUE', help='parameter override (re-estimation)')
    parser.add_argument('--window', help='START_S:END_S window for the windowed RMSE')
    parser.add_argument('--namespace', help='pair to use in a bag holding several')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``uwoc_replay``."""
    args = build_parser().parse_args(argv)
    try:
        if args.reestimate:
            overrides = dict(parse_assignment(a) for a in args.assignments)
            print(f're-estimating {args.bag} ...', file=sys.stderr)
            report = reestimate_bag(args.bag, args.params, overrides, namespace=args.namespace,
                                    window_s=args.window)
            if report['truncated']:
                print('note: the bag is truncated; re-estimated up to its end', file=sys.stderr)
            print(format_reestimate(report))
            return 0
        if args.assignments or args.params:
            raise ValueError('--params / -p apply to --reestimate only')

        def progress(done: int, total: int) -> None:
            print(f'  published {done}/{total}', file=sys.stderr)

        count = publish_bag(args.bag, rate=args.rate, topics=args.topics,
                            wait_for_subscribers_s=args.wait_subscribers,
                            remaps=[parse_remap(r) for r in args.remap], progress=progress)
        print(f'published {count} messages from {args.bag}', file=sys.stderr)
    except ValueError as error:
        print(f'uwoc_replay: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
