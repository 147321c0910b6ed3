"""Reliability (issue 6): bad input, lost messages, crashed nodes, fades and jumps.

Real nodes as processes on a private ROS_DOMAIN_ID (102–120), discovery on localhost:

* a standalone estimator fed crafted ``photodiode`` samples by an in-test injector node, with a
  probe on ``estimate`` and ``diagnostics``;
* a whole pair with the channel's fault injection (NaN samples, a fade), a transmitter bearing
  jump and MPC solver failures; every message of its bag is checked;
* a standalone controller fed estimates by an in-test node, which stop (its safe command);
* pairs without a controller (the channel's actuator timeout) and with a delayed start.

The SIGKILL-and-restart tests are in test_faults_restart.py.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import time

from fault_helpers import (  # test/fault_helpers.py
    DT,
    STALE,
    SUFFIX,
    controller_steps,
    covariance_trace,
    private_env,
)
from graph_helpers import (  # test/graph_helpers.py
    DT_NS,
    START_NS,
    probe_node,
    read_recording,
    ros_context,
    run_pair,
    step_of,
)
import numpy as np
import pytest

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import CONTROLLER_STATUSES, CONTROLLER_STEP, TRUTH
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.units import PER_S2, to_si
from uwoc_ros.graph.runner import Graph
from uwoc_ros.params import load_scenario

pytestmark = pytest.mark.graph



# --------------------------------------------------------------------------------------------
# Bad input to a standalone estimator
# --------------------------------------------------------------------------------------------

def test_estimator_rejects_bad_samples(tmp_path):
    """NaN/±Inf/negative/huge Vd, missing/wrong ψ, out-of-order and duplicated stamps: each is
    rejected and counted by reason, the filter does predict-only steps (covariance grows), the
    log is throttled, and every published estimate is finite.

    One function: one scenario end to end, the steps depend on each other (the bad samples go
    in order into one running estimator, and each check reads the counters the earlier samples
    left).
    """
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from sensor_msgs.msg import JointState

    from uwoc_ros.contract.messages import joint_state
    from uwoc_ros.contract.topics import DIAGNOSTICS, STREAM
    from uwoc_ros.nodes.qos import qos_profile

    QOS_STREAM = qos_profile(STREAM)

    steps = 80
    sim = simulate(load_scenario(overrides={'steps': steps}), 'lqr')
    vd, psi, command = sim.vd[0], sim.psi_rad, sim.command[0]
    names = ('vd', 'psi', 'applied_command')

    def sample(k: int, vd_k=None, psi_k=None, stamp_k=None):
        applied = math.nan if k == 0 else to_si(float(command[k - 1]), PER_S2, DT)
        return joint_state(START_NS + (k if stamp_k is None else stamp_k) * DT_NS, names,
                           [vd[k] if vd_k is None else vd_k, psi[k] if psi_k is None else psi_k,
                            applied])

    bad = {40: dict(vd_k=math.nan), 41: dict(vd_k=math.inf), 42: dict(vd_k=-math.inf),
           43: dict(vd_k=-50.0), 44: dict(vd_k=1e6), 45: dict(psi_k=math.nan),
           47: dict(psi_k=float(psi[48]))}
    sequence = []
    for k in range(steps):
        if k == 46:   # ψ absent from the message altogether
            msg = joint_state(START_NS + k * DT_NS, ('vd', 'applied_command'),
                              [vd[k], to_si(float(command[k - 1]), PER_S2, DT)])
            sequence.append(('new', msg))
            continue
        sequence.append(('new', sample(k, **bad.get(k, {}))))
        if k == 47:
            sequence.append(('drop', sample(30)))            # out of order
            sequence.append(('drop', sample(47)))            # duplicate stamp
    env = private_env()
    ns = f'/fx{SUFFIX}'
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', env=env, nodes=('estimator',),
                  mode='lockstep', extra=['-p', 'expected_nodes:=[estimator]'])
    context = ros_context(env['ROS_DOMAIN_ID'])
    estimates: dict[int, JointState] = {}
    received: list[int] = []
    diagnostics: list[dict[str, str]] = []
    levels: list[tuple[str, str]] = []
    own = f'{ns.lstrip("/")}/estimator: samples'

    def on_diagnostics(msg) -> None:
        for status in msgs.unpack_statuses(msg):
            if status.name == own:
                diagnostics.append(dict(status.values))
                levels.append((status.level, status.message))
    try:
        node, executor = probe_node(context, 'injector')
        pub = node.create_publisher(JointState, f'{ns}/photodiode', QOS_STREAM)

        def on_estimate(msg) -> None:
            estimates[step_of(msg)] = msg
            received.append(step_of(msg))

        sub = node.create_subscription(JointState, f'{ns}/estimate', on_estimate, QOS_STREAM)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS.name, on_diagnostics,
                                 qos_profile(DIAGNOSTICS.qos))
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and (pub.get_subscription_count() < 1
                                               or sub.get_publisher_count() < 1):
            executor.spin_once(timeout_sec=0.05)
        assert pub.get_subscription_count() >= 1, graph.log('estimator')
        for kind, msg in sequence:
            count = len(received)
            pub.publish(msg)
            wait_until = time.monotonic() + (0.3 if kind == 'drop' else 10.0)
            while time.monotonic() < wait_until and len(received) == count:
                executor.spin_once(timeout_sec=0.01)
            assert (len(received) == count + 1) == (kind == 'new'), (kind, step_of(msg))
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not (
                diagnostics and int(diagnostics[-1]['samples']) == steps):
            executor.spin_once(timeout_sec=0.05)
    finally:
        rclpy.try_shutdown(context=context)
        graph.stop()
    assert graph.poll() == {'estimator': 0}
    assert received == list(range(steps))         # one estimate per new stamp, none for drops
    last = diagnostics[-1]
    expected = {'vd_nonfinite': 3, 'vd_negative': 1, 'vd_too_large': 1, 'psi_missing': 2,
                'psi_mismatch': 1, 'stamp_out_of_order': 1, 'stamp_duplicate': 1}
    assert {k[len('rejected.'):]: int(v) for k, v in last.items()
            if k.startswith('rejected.')} == expected
    assert int(last['rejections']) == 10
    assert int(last['predict_only_steps']) == 8    # samples 40–47
    for k in range(steps):
        assert all(math.isfinite(v) for v in estimates[k].position), k
    traces = [covariance_trace(estimates[k]) for k in range(39, 49)]
    assert all(b > a for a, b in zip(traces[:9], traces[1:9])), traces   # grows 39 → 47
    assert covariance_trace(estimates[60]) < traces[8]                    # shrinks again
    # the filter recovers: after the faults the estimate tracks the simulator's again
    assert abs(estimates[79].position[1] - sim.estimate[0, 79, 1]) < 0.05
    # /diagnostics: WARN only while samples are rejected, and then it says so (never "ok")
    assert levels and all(level in ('ok', 'warn') for level, _ in levels), levels
    assert all('rejected' in message for level, message in levels if level == 'warn'), levels
    assert all(message != 'ok' for _, message in levels), levels
    assert any(level == 'warn' for level, _ in levels), levels
    log = graph.log('estimator')
    assert 0 < len(re.findall('rejected sample', log)) <= 3, log   # throttled (1 s)
    print(f'\nrejections {expected}, predict-only 8, trace P 39→47: {traces[0]:.4g} → '
          f'{traces[8]:.4g}, at 60: {covariance_trace(estimates[60]):.4g}')


# --------------------------------------------------------------------------------------------
# A whole pair with injected faults
# --------------------------------------------------------------------------------------------

FAULT_STEPS = 1000
NAN_START, NAN_STEPS = 100, 5          # Vd NaN for samples 100–104
FADE_START, FADE_STEPS = 300, 10       # Vd × 0.02 for 1 s (samples 300–309)
JUMP_STEP, JUMP_RAD = 600, 0.5         # transmitter bearing step
FAIL_EVERY = 50                        # every 50th MPC solve fails


def last_values(diagnostics, node: str, check: str) -> dict[str, str]:
    """The last key–values of the status ``<node>: <check>`` on /diagnostics."""
    return [values for name, _, values, _ in diagnostics
            if name.endswith(f'/{node}: {check}')][-1]


def numbers(msg):
    """Every float of a message, recursively (fields, sequences, nested messages)."""
    if isinstance(msg, float):
        yield msg
        return
    if isinstance(msg, (int, str, bytes, bool)) or msg is None:
        return
    if dataclasses.is_dataclass(msg):                           # a rosbags-decoded message
        for field in dataclasses.fields(msg):
            yield from numbers(getattr(msg, field.name))
        return
    for item in msg:
        yield from numbers(float(item) if isinstance(item, (float, np.floating)) else item)


@pytest.fixture(scope='module')
def fault_run(tmp_path_factory):
    """One 1000-step lockstep MPC run with NaN samples, a fade, a bearing jump and solver
    failures; returns (result, bag, series, diagnostics, messages)."""
    tmp_path = tmp_path_factory.mktemp('faults')
    ns = f'/fault{SUFFIX}'
    result, bag, _ = run_pair(tmp_path, private_env(), ns, timeout=120.0, mode='lockstep',
                              controller='mpc', extra=[
                                  '-p', f'steps:={FAULT_STEPS}',
                                  '-p', f'fault.vd_nan_start_step:={NAN_START}',
                                  '-p', f'fault.vd_nan_steps:={NAN_STEPS}',
                                  '-p', f'fault.fade_start_step:={FADE_START}',
                                  '-p', f'fault.fade_steps:={FADE_STEPS}',
                                  '-p', 'fault.fade_gain:=0.02',
                                  '-p', 'motion.kind:=step',
                                  '-p', f'motion.start_step:={JUMP_STEP}',
                                  '-p', f'motion.amplitude_rad:={JUMP_RAD}',
                                  '-p', f'controller.mpc.inject_failure_every:={FAIL_EVERY}'])
    return (result, bag) + read_recording(bag, ns)


def test_nothing_non_finite_is_published(fault_run):
    """Every float of every recorded message is finite, except what the channel publishes on
    purpose: the NaN Vd it injects and the applied command of sample 0 (none yet, by contract);
    diagnostics values that are numbers are finite too (latencies: once measured); the
    per-step figures too, except the slack of a failed MPC solve (NaN: none, by contract)."""
    from uwoc_ros.contract.topics import CONTROLLER_STATUSES

    fallback = CONTROLLER_STATUSES.index('fallback')
    _, _, series, _, messages = fault_run
    assert len(messages) > 5 * FAULT_STEPS
    checked = 0
    for name, msg in messages:
        if name.endswith('/step'):
            values = dict(zip(msg.name, (float(v) for v in msg.position)))
            for key, value in values.items():
                if name == 'controller/step' and key == 'slack' and values['status'] == fallback:
                    assert math.isnan(value), values
                    continue
                assert math.isfinite(value), (name, key, values)
                checked += 1
            continue
        if name == 'photodiode':
            step = step_of(msg)
            vd, psi, applied = msg.position
            assert math.isfinite(vd) == (not NAN_START <= step < NAN_START + NAN_STEPS), step
            assert math.isfinite(psi) and math.isfinite(applied) == (step > 0)
            continue
        if name == 'diagnostics':
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                for key, text in values.items():
                    try:
                        number = float(text)
                    except ValueError:
                        continue
                    if key.startswith('latency_') and values.get('latency_count') == '0':
                        continue
                    assert math.isfinite(number), (status.name, key, text)
                    checked += 1
            continue
        for number in numbers(msg):
            assert math.isfinite(number), (name, msg)
            checked += 1
    assert checked > 10 * FAULT_STEPS
    assert len(series['estimate']) == FAULT_STEPS + 1


def test_injected_nan_samples_are_rejected_and_counted(fault_run):
    """The channel's NaN samples: visible in its diagnostics, rejected by the estimator
    (counted by reason), predict-only steps, covariance growth, then recovery."""
    _, _, series, diagnostics, _ = fault_run
    channel = last_values(diagnostics, 'channel', 'loop')
    assert int(channel['faults.nan']) == NAN_STEPS and int(channel['faults.fade']) == FADE_STEPS
    estimator = last_values(diagnostics, 'estimator', 'samples')
    assert int(estimator['rejected.vd_nonfinite']) == NAN_STEPS
    assert int(estimator['rejections']) == NAN_STEPS
    assert int(estimator['predict_only_steps']) == NAN_STEPS
    traces = [covariance_trace(series['estimate'][k]) for k in range(NAN_START - 1,
                                                                   NAN_START + NAN_STEPS)]
    assert all(b > a for a, b in zip(traces, traces[1:])), traces
    after = covariance_trace(series['estimate'][NAN_START + NAN_STEPS + 20])
    assert after < traces[-1]
    print(f'\nNaN samples: trace P {traces[0]:.4g} → {traces[-1]:.4g} over {NAN_STEPS} '
          f'predict-only steps, {after:.4g} 20 steps later')


def test_mpc_failures_fall_back_and_are_scored(fault_run):
    """Injected MPC failures fall back to h(x) clipped: the fallback status of
    ``controller/step``, its counter, WARN statuses on /diagnostics and the scorer's fallback
    count from the bag agree."""
    from uwoc_ros.analysis.score.bag_score import score_bag

    _, bag, series, diagnostics, messages = fault_run
    controller = controller_steps(messages)
    fallbacks = [step for step, values in controller
                 if values['status'] == CONTROLLER_STATUSES.index('fallback')]
    expected = len(series['command']) // FAIL_EVERY
    assert len(fallbacks) == expected
    assert int(controller[-1][1]['fallbacks']) == expected
    u_max = load_scenario().controller.u_max
    assert all(abs(msgs.unpack_command(series['command'][k], DT)[1]) <= u_max + 1e-9
               for k in fallbacks)
    warned = [message for name, _, _, message in diagnostics
              if name.endswith('/controller: control') and 'fallbacks' in message]
    assert warned, 'no WARN status named the fallbacks'
    score = score_bag(bag)
    assert score.figures['mpc_fallbacks'] == expected
    print(f'\nMPC: {expected} injected failures, scored fallbacks '
          f'{score.figures["mpc_fallbacks"]:.0f}')


def test_fade_and_bearing_jump_are_reacquired(fault_run):
    """After the fade and after the transmitter's bearing jump, x̂2 and x2 come back within
    ±0.05 rad of the set-point and stay: the scorer reports the re-acquisition times."""
    from uwoc_ros.analysis.score.align import align
    from uwoc_ros.analysis.score.figures import fault_events, reacquire_figures
    from uwoc_ros.analysis.score.read import read_bag_data

    _, bag, series, _, _ = fault_run
    data = read_bag_data(bag)
    arrays = align(data)
    events = fault_events(data, arrays)
    assert events == [('nan', NAN_START, NAN_START + NAN_STEPS),
                      ('fade', FADE_START, FADE_START + FADE_STEPS),
                      ('bearing_step', JUMP_STEP, JUMP_STEP)], events
    figures, notes = reacquire_figures(arrays, events)
    assert figures['reacquire_events'] == 3
    assert math.isfinite(figures['reacquire_time_s']) and figures['reacquire_time_s'] < 20.0, \
        notes
    # the jump really disturbed the alignment: x2 moved by about the jump
    x2 = [series['truth'][k].position[1] for k in (JUMP_STEP - 1, JUMP_STEP)]
    assert abs(x2[1] - x2[0] - JUMP_RAD) < 0.05
    print('\n' + '\n'.join(notes) + f'\nreacquire_time_s {figures["reacquire_time_s"]:.2f}')


# --------------------------------------------------------------------------------------------
# Stale estimate: the controller's safe command
# --------------------------------------------------------------------------------------------

def test_stale_estimate_safe_command_and_recovery(tmp_path):
    """A standalone controller fed estimates by an in-test node (named ``channel``, so the
    controller knows a channel waits): when estimates stop it sends u = −clip(x̂3, ±u_max) on the
    propagated last estimate, stamped for the next samples, with WARN diagnostics and a counter;
    the next estimate ends it. Run-time parameter changes are validated with a reason.

    One function: one scenario end to end, the steps depend on each other (the estimates stop
    and resume on one running controller; the parameter checks use the same node).
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped
    import rclpy
    from sensor_msgs.msg import JointState

    from uwoc_ros.contract.topics import DIAGNOSTICS, STREAM
    from uwoc_ros.graph.set_param import set_parameters
    from uwoc_ros.nodes.qos import qos_profile

    QOS_STREAM = qos_profile(STREAM)

    ns, timeout_s, u_max = f'/stale{SUFFIX}', 0.3, load_scenario().controller.u_max
    env = private_env()
    graph = Graph(namespace=ns, log_dir=tmp_path / 'logs', env=env, nodes=('controller',),
                  mode='lockstep', controller='lqr', extra=[
                      '-p', 'expected_nodes:=[controller, estimator, channel]',
                      '-p', f'stale_estimate_timeout_s:={timeout_s}'])
    context = ros_context(env['ROS_DOMAIN_ID'])
    commands: list[tuple[int, float, float]] = []
    statuses: list[tuple[int, int, dict[str, float]]] = []       # controller/step
    health: list[msgs.Status] = []                               # its /diagnostics statuses
    own = f'{ns.lstrip("/")}/controller: control'
    try:
        node, executor = probe_node(context, 'channel', namespace=ns)
        pub = node.create_publisher(JointState, 'estimate', QOS_STREAM)
        node.create_subscription(AccelStamped, 'command', lambda m: commands.append(
            (step_of(m), msgs.unpack_command(m, DT)[1], time.monotonic())), QOS_STREAM)

        def on_step(msg) -> None:
            values = msgs.unpack_step(msg, CONTROLLER_STEP, DT)
            statuses.append((step_of(msg), int(values['status']), values))

        node.create_subscription(JointState, 'controller/step', on_step, QOS_STREAM)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS.name, lambda m: health.extend(
            s for s in msgs.unpack_statuses(m) if s.name == own), qos_profile(DIAGNOSTICS.qos))

        def spin(seconds: float) -> None:
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)

        def send(k: int, x3: float) -> None:
            msg = msgs.pack_estimate(START_NS + k * DT_NS, (5.0, 0.05, x3), np.eye(3), DT)
            count = len(commands)
            pub.publish(msg)
            deadline = time.monotonic() + 10.0
            while len(commands) == count and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)

        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and pub.get_subscription_count() < 1:
            executor.spin_once(timeout_sec=0.05)
        spin(0.5)
        for k in range(10):
            send(k, 0.2)
        assert [c[0] for c in commands] == list(range(10)), commands
        stopped = time.monotonic()
        spin(6 * timeout_s)                   # estimates stop: safe commands
        safe = commands[10:]
        assert 2 <= len(safe) <= 7, safe
        assert [c[0] for c in safe] == list(range(10, 10 + len(safe)))   # t_10, t_11, …
        assert safe[0][1] == pytest.approx(-0.2)      # damps x̂3 = 0.2 in one step
        assert all(c[1] == pytest.approx(0.0, abs=1e-12) for c in safe[1:])
        assert timeout_s * 0.9 <= safe[0][2] - stopped <= timeout_s * 4.0   # under load
        warn = [s for s in statuses if s[1] == STALE]
        assert len(safe) - 1 <= len(warn) <= len(safe)    # the last figures may be on their way
        assert [s[0] for s in warn] == [c[0] for c in safe[:len(warn)]]
        assert int(warn[-1][2]['safe_commands']) == len(warn)
        # estimates return: normal commands again, with the counters kept
        resume = 10 + len(safe)
        send(resume, 0.0)
        spin(0.2)
        assert commands[-1][0] >= resume and abs(commands[-1][1]) <= u_max
        # (one more safe command may have crossed the estimate; the answer to it is normal)
        answer = [s for s in statuses if s[0] == resume and s[1] == 0]
        assert answer and int(answer[-1][2]['safe_commands']) in (len(safe), len(safe) + 1)
        # run-time parameter changes: validated, rejected with a reason
        for name, value, reason in (('controller.mpc.horizon', 0, 'horizon'),
                                    ('controller.lqr.q_diag', [1.0, -1.0], 'q_diag'),
                                    ('controller.u_max', float('nan'), 'u_max'),
                                    ('controller', 'foo', 'foo'),
                                    ('stale_estimate_timeout_s', 1.0, 'read-only')):
            [(_, ok, why)] = set_parameters(node, f'{ns}/controller', {name: value},
                                            executor=executor)
            assert not ok and reason in why, (name, value, why)
        # /diagnostics (~1 Hz): a WARN that names the safe commands of the first stale event
        spin(1.5)
        stale = [s for s in health if s.level == 'warn' and 'safe commands' in s.message]
        assert stale and int(stale[0].values['stale_events']) == 1, health
    finally:
        rclpy.try_shutdown(context=context)
        graph.stop()
    assert graph.poll() == {'controller': 0}
    log = graph.log('controller')
    assert 'estimates resumed after' in log
    # throttled (1 s) while a safe command goes out every 0.3 s (a second stale episode starts
    # after the last estimate of the test)
    total = json.loads(log.split('UWOC_STATS ', 1)[1].splitlines()[0])['safe_commands']
    assert 0 < log.count('stale estimate (') < total, (log.count('stale estimate ('), total)
    print(f'\nsafe commands {[(c[0], round(c[1], 4)) for c in safe]}, first after '
          f'{safe[0][2] - stopped:.2f} s (timeout {timeout_s} s)')


# ---------------------------------------------------------------------------------------------
# Actuator timeout: no controller at all

@pytest.mark.graph
@pytest.mark.parametrize('policy', ['brake', 'zero', 'hold'])
def test_actuator_times_out_without_a_controller(tmp_path, policy):
    """A pair without a controller (lockstep, every step a deadline miss): the channel repeats
    the last command for missing_command.hold_steps steps, then applies the policy's command
    (brake: u_k = −clip(x3_k, ±u_max) on the true state x_k), counts it and logs it once."""
    from uwoc_ros.bag.reader import read_bag

    ns, steps, hold = f'/noctl{SUFFIX}', 30, 3
    u_max = load_scenario().controller.u_max
    result, bag, graph = run_pair(
        tmp_path, private_env(), ns, timeout=60.0, mode='lockstep',
        nodes=('transmitter', 'channel', 'estimator', 'recorder'),
        extra=['-p', f'steps:={steps}', '-p', 'command_timeout_s:=0.05',
               '-p', 'expected_nodes:=[transmitter, channel, estimator, recorder]',
               '-p', f'missing_command.hold_steps:={hold}',
               '-p', f'missing_command.policy:={policy}'])
    channel = result.stats['channel']
    assert channel['done'] and channel['deadline_misses'] == steps
    assert channel['timeout_commands'] == (0 if policy == 'hold' else steps - hold)
    truth, applied = {}, {}
    for topic, _, _, msg in read_bag(bag):
        if topic == f'{ns}/truth':
            truth[step_of(msg)] = np.array(list(msgs.unpack_step(msg, TRUTH, DT).values()))
        elif topic == f'{ns}/photodiode' and step_of(msg) > 0:       # u_k travels with k+1
            applied[step_of(msg) - 1] = msgs.unpack_photodiode(msg, DT).applied_command
    assert sorted(applied) == list(range(steps)) and sorted(truth) == list(range(steps + 1))
    for k in range(steps):
        if k < hold or policy in ('zero', 'hold'):
            expected = 0.0       # the last command before any arrived is 0
        else:
            expected = -float(np.clip(truth[k][2], -u_max, u_max))
        assert applied[k] == pytest.approx(expected, rel=1e-12, abs=1e-15), \
            (k, applied[k], expected)
    if policy == 'brake':
        assert any(abs(applied[k]) > 0 for k in range(hold, steps))   # it did act
        assert abs(truth[steps][2]) < abs(truth[hold][2]) + 1e-3       # the rate is held down
    log = graph.log('channel')
    assert log.count('until commands return') == (0 if policy == 'hold' else 1)


@pytest.mark.graph
def test_step_0_waits_for_start_not_before(tmp_path):
    """``start_not_before_unix_s``: the channel is ready, waits, then starts step 0 at that
    wall-clock time (pairs started one after the other begin together)."""
    # The start must lie after the moment the graph is ready. Readiness takes ~1 s on an idle
    # machine and may take up to start_timeout_s (config/graph.yaml: 30 s) on a busy one, so a
    # run whose graph was ready only after the chosen start proves nothing: try again with
    # twice the lead, within start_timeout_s.
    for lead_s in (4.0, 8.0, 16.0):
        start_at = time.time() + lead_s
        _, _, graph = run_pair(tmp_path / f'lead{lead_s:g}', private_env(), f'/later{SUFFIX}',
                               timeout=60.0, mode='lockstep',
                               nodes=('transmitter', 'channel', 'estimator'),
                               extra=['-p', 'steps:=3', '-p', 'command_timeout_s:=0.05',
                                      '-p', 'expected_nodes:=[transmitter, channel, estimator]',
                                      '-p', f'start_not_before_unix_s:={start_at:.3f}'])
        if 'after start_not_before_unix_s: starting now' not in graph.log('channel'):
            break
    log = graph.log('channel')
    assert 'step 0 in' in log, log
    running = re.search(r'\[(\d+\.\d+)\] \[later\w*\.channel\]: graph ready after [\d.]+ s; '
                        r'running 3 steps', log)
    assert running, log
    assert start_at - 0.01 <= float(running.group(1)) <= start_at + 1.0
