"""Bag scorer: metrics on hand-made bags with known answers, decoding, output, errors."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import types

import numpy as np
import pytest

from uwoc_ros.analysis.score import align, bag_score, cli, figures, read, table
from uwoc_ros.core.scoring import score_run
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.world.link import minimum_voltage_v
from uwoc_ros.graph.sim_bag import write_simulation_bag
from uwoc_ros.params import load_scenario

STEPS = 200


@pytest.fixture(scope='module')
def scenario():
    return load_scenario().with_overrides(steps=STEPS)


@pytest.fixture(scope='module')
def lqr_run(scenario):
    return simulate(scenario, 'lqr', seeds=[0])


@pytest.fixture(scope='module')
def lqr_bag(tmp_path_factory, lqr_run, scenario):
    return write_simulation_bag(tmp_path_factory.mktemp('bags') / 'lqr', lqr_run, scenario)


def fake_run(estimate_x2, setpoint, *, x3=None, command=None, truth=None, vd=None):
    """A SimResult-like namespace of one run with given trajectories (N + 1 samples)."""
    samples = len(estimate_x2)
    estimate = np.zeros((1, samples, 3))
    estimate[0, :, 0] = 5.0
    estimate[0, :, 1] = estimate_x2
    if x3 is not None:
        estimate[0, :, 2] = x3
    command = np.zeros((1, samples - 1)) if command is None else np.asarray(command)[None]
    truth_array = estimate.copy() if truth is None else np.asarray(truth)[None]
    return types.SimpleNamespace(
        controller='fake', truth=truth_array, estimate=estimate,
        covariance=np.zeros((1, samples, 3, 3)),
        vd=np.full((1, samples), 5.0) if vd is None else np.asarray(vd, dtype=float)[None],
        psi_rad=np.zeros(samples), setpoint_rad=np.asarray(setpoint, dtype=float),
        command=command, raw_command=command.copy(), violated=np.abs(command) > 1.5,
        clipped=np.zeros_like(command, dtype=bool), compute_time_s=None)


def _mcap_ros2_decoded(bag):
    """Every message of a bag decoded by mcap_ros2 (an independent decoder), per topic."""
    from mcap_ros2.decoder import DecoderFactory

    from uwoc_ros.bag.reader import BagReader

    factory, decoded = DecoderFactory(), {}
    for _, channel, schema, message in BagReader(bag)._iter(None):
        decoder = factory.decoder_for(channel.message_encoding, schema)
        decoded.setdefault(channel.topic, []).append(decoder(message.data))
    return decoded


def test_one_decoder_path_matches_mcap_ros2(lqr_bag):
    """rosbags (the one decoder) + the contract's unpack functions give exactly what an
    independent decoder (mcap_ros2) reads from the same bytes."""
    data = read.read_bag_data(lqr_bag)
    decoded = _mcap_ros2_decoded(lqr_bag)
    estimate = data.series['estimate']
    reference = np.array([m.position for m in decoded[estimate.topic]])      # SI, as recorded
    np.testing.assert_array_equal(estimate.values, reference)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for m in decoded[estimate.topic]]
    np.testing.assert_array_equal(estimate.stamps_ns, stamps)
    command = data.series['command']
    np.testing.assert_array_equal(command.values[:, 0],
                                  [m.accel.angular.z for m in decoded[command.topic]])
    diode = data.series['photodiode']
    np.testing.assert_array_equal(diode.values, [m.position for m in decoded[diode.topic]])
    assert diode.labels == ('vd', 'psi', 'applied_command')
    steps = data.series['controller/step']
    assert steps.labels == tuple(decoded[steps.topic][0].name)
    np.testing.assert_array_equal(steps.values, [m.position for m in decoded[steps.topic]])
    assert data.link == {kv.key: kv.value for m in decoded['/pair1/transmitter/link']
                         for s in m.status for kv in s.values}


def test_columns_fast_path_and_its_fallback(tmp_path):
    """A topic of one byte layout is read as one view; a changed layout (another frame id
    length) goes message by message through the one decoder; both read the same numbers."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from uwoc_ros.bag import columns
    from uwoc_ros.bag.reader import BagReader
    from uwoc_ros.bag.writer import BagWriter

    def message(index, frame):
        msg = JointState(name=['vd', 'psi', 'applied_command'],
                         position=[float(index), 2.0, math.nan], velocity=[0.0] * 3,
                         effort=[0.0] * 3)
        msg.header.frame_id, msg.header.stamp.sec = frame, index
        return serialize_message(msg)

    uniform = [message(i, 'a') for i in range(4)]
    changed = [message(i, f) for i, f in enumerate(['a', 'longer_frame', '', 'a'])]
    assert columns.vectorised('sensor_msgs/msg/JointState', uniform) is not None
    assert columns.vectorised('sensor_msgs/msg/JointState', changed) is None
    with BagWriter(tmp_path / 'b') as writer:      # the bag holds the schema the decoder uses
        writer.add_topic('/x/photodiode', 'sensor_msgs/msg/JointState')
        writer.write('/x/photodiode', uniform[0], 1)
    reader = BagReader(tmp_path / 'b')
    list(reader.read_raw())
    for datas in (uniform, changed):
        series = read.decode_series('/x/photodiode', 'sensor_msgs/msg/JointState', datas,
                                    reader.decoder())
        np.testing.assert_array_equal(series.values[:, 0], [0.0, 1.0, 2.0, 3.0])
        assert np.isnan(series.values[:, 2]).all()
        np.testing.assert_array_equal(series.stamps_ns, np.arange(4) * 10**9)


def test_series_of_rclpy_messages():
    """The same unpacking serves rclpy message objects; changing frame ids do not matter,
    changing names are refused."""
    from sensor_msgs.msg import JointState

    messages = []
    for index, frame in enumerate(['a', 'longer_frame', '']):
        msg = JointState(name=['vd', 'psi', 'applied_command'],
                         position=[float(index), 2.0, 3.0])
        msg.header.frame_id = frame
        msg.header.stamp.sec = index
        messages.append(msg)
    series = read.series_of('/x/photodiode', 'sensor_msgs/msg/JointState', messages)
    np.testing.assert_array_equal(series.values[:, 0], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(series.stamps_ns, [0, 10**9, 2 * 10**9])
    messages[1].name = ['vd', 'psi']
    with pytest.raises(ValueError, match='message 1 has names'):
        read.series_of('/x/photodiode', 'sensor_msgs/msg/JointState', messages)


def test_scores_equal_core_score_run(lqr_bag, lqr_run, scenario):
    result = bag_score.score_bag(lqr_bag, scenario=scenario)
    assert result.sources['u_max'] == 'controller/step'
    reference = score_run(
        estimate=lqr_run.estimate[0], setpoint_rad=lqr_run.setpoint_rad,
        command=lqr_run.command[0], sample_period_s=scenario.sample_period_s,
        u_max=scenario.controller.u_max, truth=lqr_run.truth[0],
        raw_command=lqr_run.raw_command[0], vd=lqr_run.vd[0],
        vmin_v=minimum_voltage_v(scenario.link))
    for key, value in reference.items():
        assert result.figures[key] == pytest.approx(value, nan_ok=True), key
    assert result.figures['missing_messages'] == 0
    assert result.figures['deadline_misses'] == 0
    assert result.figures['mpc_fallbacks'] == 0
    assert result.sources['vmin_v'].startswith('transmitter/link')
    assert not result.truncated


def test_constant_offset_gives_known_rmse(tmp_path, scenario):
    samples = STEPS + 1
    run = fake_run(np.full(samples, 0.3), np.zeros(samples), x3=np.full(samples, -0.1))
    result = bag_score.score_bag(write_simulation_bag(tmp_path / 'offset', run, scenario),
                              scenario=scenario)
    assert result.figures['tracking_rmse_x2'] == pytest.approx(0.3, abs=1e-12)
    assert result.figures['tracking_rmse_x3'] == pytest.approx(0.1, abs=1e-12)
    assert result.figures['estimation_rmse_x2'] == 0.0


def test_step_response_settling_and_overshoot(tmp_path, scenario):
    samples = STEPS + 1
    setpoint = np.where(np.arange(samples) >= 50, 1.0, 0.0)
    x2 = np.zeros(samples)
    x2[50:61] = np.arange(11) / 10.0          # ramp 0 → 1 over 10 steps
    x2[61:63] = 1.2                           # 20 % overshoot at steps 61, 62
    x2[63:] = 1.0
    run = fake_run(x2, setpoint)
    scenario_step = scenario.with_overrides(**{'setpoint.steps': [0, 50],
                                               'setpoint.values_rad': [0.0, 1.0]})
    result = bag_score.score_bag(write_simulation_bag(tmp_path / 'step', run, scenario_step),
                              scenario=scenario_step)
    assert result.figures['change1_step'] == 50
    assert result.figures['change1_settling_steps'] == 13
    assert result.figures['change1_settling_time_s'] == pytest.approx(1.3)
    assert result.figures['change1_overshoot'] == pytest.approx(0.2)
    assert result.figures['setpoint_mismatch_steps'] == 0
    # without the set-point topic: the set-point the controller reports it used
    no_topic = write_simulation_bag(tmp_path / 'step_no_sp', run, scenario_step,
                                    drop={'setpoint': [0]})
    again = bag_score.score_bag(no_topic, scenario=scenario)
    assert again.figures['change1_settling_steps'] == 13
    assert again.sources['setpoint'] == 'controller/step'
    assert math.isnan(again.figures['setpoint_mismatch_steps'])
    bare = write_simulation_bag(tmp_path / 'step_bare', run, scenario_step,
                                drop={'setpoint': [0]}, diagnostics=False)
    fallback = bag_score.score_bag(bare, scenario=scenario_step)
    assert fallback.sources['setpoint'] == 'configuration'
    assert fallback.figures['change1_settling_steps'] == 13


def test_gaps_in_the_steps(tmp_path, lqr_run, scenario):
    bag = write_simulation_bag(tmp_path / 'gaps', lqr_run, scenario,
                               drop={'estimate': [10, 11, 12], 'command': [20]})
    result = bag_score.score_bag(bag, scenario=scenario)
    estimate_gaps = result.topic_gaps['/pair1/estimate']
    assert (estimate_gaps['missing'], estimate_gaps['gaps'], estimate_gaps['longest_gap']) == (
        3, 1, 3)
    assert result.topic_gaps['/pair1/command']['missing'] == 1
    assert result.figures['missing_messages'] == 4
    expected = lqr_run.estimate[0, :STEPS, 1].copy()
    expected[[10, 11, 12]] = np.nan
    assert result.figures['tracking_rmse_x2'] == pytest.approx(
        math.sqrt(np.nanmean(expected ** 2)))
    assert result.figures['steps'] == STEPS


def test_health_counters_and_solve_times(tmp_path, scenario):
    samples = STEPS + 1
    run = fake_run(np.zeros(samples), np.zeros(samples))
    run.compute_time_s = np.tile(np.arange(1, 101) * 1e-4, 2)[None, :STEPS]  # 0.1 … 10 ms
    bag = write_simulation_bag(tmp_path / 'health', run, scenario, events={
        'deadline_miss': [5, 50, 150], 'late_command': [50], 'rejection': [7, 8],
        'fallback': [3, 4, 5, 6]})
    figures = bag_score.score_bag(bag, scenario=scenario).figures
    assert (figures['deadline_misses'], figures['late_commands'],
            figures['estimator_rejections'], figures['mpc_fallbacks']) == (3, 1, 2, 4)
    assert figures['solve_time_median_ms'] == pytest.approx(5.05)
    assert figures['solve_time_p99_ms'] == pytest.approx(np.percentile(
        np.tile(np.arange(1, 101) * 0.1, 2), 99))


def test_gap_report_counts_duplicates():
    report = align.gap_report(np.array([0, 1, 1, 4, 5, 9]))
    assert report == {'count': 6, 'first_step': 0, 'last_step': 9, 'missing': 5, 'gaps': 2,
                      'longest_gap': 3, 'duplicates': 1}


def test_vd_below_vmin_for_a_known_stretch(tmp_path, lqr_run, scenario):
    vd = np.full(STEPS + 1, 2.0)
    vd[100:150] = 0.5
    bag = write_simulation_bag(tmp_path / 'outage', lqr_run, scenario, vd_override=vd)
    result = bag_score.score_bag(bag, scenario=scenario)
    assert result.figures['vmin_v'] == pytest.approx(1.0, rel=1e-6)
    assert result.figures['ber_met_fraction'] == pytest.approx((STEPS - 50) / STEPS)
    assert result.figures['longest_outage_steps'] == 50
    assert result.figures['longest_outage_s'] == pytest.approx(5.0)
    forced = bag_score.score_bag(bag, scenario=scenario, vmin_v=3.0)
    assert forced.figures['ber_met_fraction'] == 0.0


def test_window_rmse(lqr_bag, lqr_run, scenario):
    result = bag_score.score_bag(lqr_bag, scenario=scenario, window_s='10:15')
    expected = math.sqrt(np.mean(lqr_run.estimate[0, 100:150, 1] ** 2))
    assert result.figures['window_tracking_rmse_x2'] == pytest.approx(expected)
    assert figures.parse_window('5:', 0.1)[0] == 50
    with pytest.raises(ValueError, match='--window'):
        figures.parse_window('7:3', 0.1)


def test_cut_file_is_scored_up_to_its_end(tmp_path, lqr_run, scenario):
    bag = write_simulation_bag(tmp_path / 'cut', lqr_run, scenario)
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    result = bag_score.score_bag(bag, scenario=scenario)
    assert result.truncated
    assert 10 < result.figures['steps'] < STEPS
    assert any('truncated' in note for note in result.notes)
    assert '(cut)' in table.format_table([result])


def test_sigkilled_writer(tmp_path):
    bag = tmp_path / 'killed'
    code = (
        'import os, signal, time\n'
        'from uwoc_ros.params import load_scenario\n'
        'from uwoc_ros.core.sim import simulate\n'
        'from uwoc_ros.graph.sim_bag import write_simulation_bag\n'
        's = load_scenario().with_overrides(steps=400)\n'
        'r = simulate(s, "lqr", seeds=[0])\n'
        'def step(k):\n'
        '    time.sleep(0.004)\n'
        '    if k == 300: os.kill(os.getpid(), signal.SIGKILL)\n'
        f'write_simulation_bag({str(bag)!r}, r, s, on_step=step,\n'
        '                     writer_kwargs={"flush_interval_s": 0.1})\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL
    result = bag_score.score_bag(bag, scenario=load_scenario())
    assert result.truncated
    assert 100 < result.figures['steps'] <= 300
    assert result.figures['planned_steps'] == 400
    assert any('run incomplete' in note for note in result.notes)


def test_multi_bag_comparison_and_outputs(tmp_path, lqr_bag, scenario, capsys):
    p_run = simulate(scenario, 'p', seeds=[0])
    p_bag = write_simulation_bag(tmp_path / 'p', p_run, scenario)
    out = tmp_path / 'out'
    code = cli.main([str(lqr_bag), str(p_bag), '--out', str(out), '--window', '5:'])
    assert code == 0
    printed = capsys.readouterr().out
    assert 'lqr' in printed and '\np ' in printed and 'relative to lqr' in printed
    document = json.loads((out / 'scores.json').read_text())
    assert [Path(entry['bag']).name for entry in document] == ['lqr', 'p']
    assert 'window_tracking_rmse_x2' in document[1]['figures']
    with (out / 'scores.csv').open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2
    assert float(rows[1]['tracking_rmse_x2']) == pytest.approx(
        document[1]['figures']['tracking_rmse_x2'])
    assert (out / 'runs.png').stat().st_size > 1000


def test_missing_dir_and_missing_topic(tmp_path, lqr_run, scenario, capsys):
    assert cli.main([str(tmp_path / 'nowhere')]) == 2
    assert 'nowhere' in capsys.readouterr().err
    from rclpy.serialization import serialize_message

    from uwoc_ros.bag.writer import BagWriter
    from uwoc_ros.contract import messages as msgs
    from uwoc_ros.contract.topics import COMMAND, ESTIMATE

    estimate = serialize_message(msgs.pack_estimate(1, (5.0, 0.0, 0.0), np.eye(3),
                                                    scenario.sample_period_s))
    with BagWriter(tmp_path / 'partial') as writer:
        writer.add_topic('/pair1/estimate', ESTIMATE.type_name)
        writer.write('/pair1/estimate', estimate, 1)
    with pytest.raises(ValueError, match=r'no topic command \(looked for \.\.\./command'):
        bag_score.score_bag(tmp_path / 'partial', scenario=scenario)
    with BagWriter(tmp_path / 'empty') as writer:
        writer.add_topic('/pair1/estimate', ESTIMATE.type_name)
        writer.add_topic('/pair1/command', COMMAND.type_name)
        writer.write('/pair1/estimate', estimate, 1)
    with pytest.raises(ValueError, match='topic /pair1/command has no message'):
        bag_score.score_bag(tmp_path / 'empty', scenario=scenario)


def test_topic_matching():
    assert read.topic_matches('/pair1/transmitter/link', 'transmitter/link')
    assert not read.topic_matches('/pair1/link', 'transmitter/link')
    assert read.topic_matches('/a/b/estimate', 'estimate')
    found = read.match_topics(['/pair1/estimate', '/pair1/command', '/pair1/diagnostics'])
    assert found['estimate'] == '/pair1/estimate'
    with pytest.raises(ValueError, match='--namespace'):
        read.match_topics(['/pair1/estimate', '/pair2/estimate'])
    assert read.match_topics(['/pair1/estimate', '/pair2/estimate'],
                               'pair2')['estimate'] == '/pair2/estimate'


def test_setpoint_revisions():
    labels = ('x2', 'x3', 'revision', 'index', 'count')
    values = np.array([[0.0, 0, 0, 0, 2], [5.0, 0, 0, 1, 2], [1.0, 0, 1, 0, 1]])
    steps = np.array([0, 20, 0])
    series = read.TopicSeries('/p/setpoint', steps, values, labels,
                                log_times_ns=np.array([0, 0, 305]))
    activation = (np.arange(100) * 10, np.arange(100))   # estimate k logged at 10 k
    out = align.setpoint_by_step(series, steps, 100, activation)
    assert (out[19], out[20], out[30], out[31], out[99]) == (0.0, 5.0, 5.0, 1.0, 1.0)


def test_score_script_runs(lqr_bag):
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, UWOC_SKIP_SETUP='1')
    proc = subprocess.run(['bash', str(root / 'scripts' / 'score.sh'), str(lqr_bag)],
                          capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert 'rmse x̂2' in proc.stdout


def _step_data(topic, rows):
    """Bag data holding one per-step figures topic with the given rows (dicts of fields)."""
    values = np.array([[row.get(field, math.nan) for field in topic.fields] for row in rows])
    series = read.TopicSeries(f'/p/{topic.name}', np.arange(len(rows), dtype=np.int64),
                              values.reshape(len(rows), len(topic.fields)), topic.fields)
    return types.SimpleNamespace(series={topic.name: series})


def test_u_max_changed_during_the_run_is_reported():
    """controller.u_max can change at run time: every recorded value is listed, in order."""
    from uwoc_ros.contract.topics import CONTROLLER_STEP

    data = _step_data(CONTROLLER_STEP, [{'u_max': 1.5}, {'u_max': 1.5}, {'u_max': 1.2},
                                        {'command': 0.1}])
    assert figures.recorded_u_max_values(data) == [1.5, 1.2]
    assert figures.recorded_u_max_values(types.SimpleNamespace(series={})) == []


def test_actuator_timeouts_are_a_health_figure():
    """The channel's cumulative ``timeout_commands`` (missing_command policy) is scored."""
    from uwoc_ros.contract.topics import CHANNEL_STEP

    data = _step_data(CHANNEL_STEP, [{'deadline_misses': 2, 'timeout_commands': 0},
                                     {'deadline_misses': 9, 'timeout_commands': 6}])
    health = figures.health(data)
    assert health['actuator_timeouts'] == 6 and health['deadline_misses'] == 9
    assert math.isnan(health['estimator_rejections'])      # no estimator/step recorded
