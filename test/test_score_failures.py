"""The scorer does not hide failures and survives foreign input (issue 12 items 6, 8, 9, 13, 14):
killed bags scored on the fly and recovered on request, foreign or malformed messages skipped
and counted, "never" re-acquired, NaN truth spans, only in-run steps missing, foreign stamps
apart, bad options one-line errors, the transmitter's motion gap, a restarted recorder's
second file continuing the numbering."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from uwoc_ros.analysis.score import bag_score, cli, table
from uwoc_ros.bag.reader import BagReader
from uwoc_ros.bag.writer import BagWriter
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.core.sim import simulate
from uwoc_ros.graph.sim_bag import write_simulation_bag
from uwoc_ros.params import load_scenario

STEPS = 200
T0 = 1_000 * 1_000_000_000          # write_simulation_bag's default t_0
DT = 100_000_000


@pytest.fixture(scope='module')
def scenario():
    return load_scenario().with_overrides(steps=STEPS)


@pytest.fixture(scope='module')
def lqr_run(scenario):
    return simulate(scenario, 'lqr', seeds=[0])


def _append(bag: Path, messages) -> None:
    """Add a split file to a closed bag with (topic, type, msg, log time) messages."""
    with BagWriter(bag, append=True) as writer:
        for topic, type_name, msg, log_time in messages:
            writer.add_topic(topic, type_name)
            writer.write(topic, msg if isinstance(msg, bytes) else serialize_message(msg),
                         log_time)


def _digest(bag: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(bag.iterdir())}


# ---- item 6: killed bags -------------------------------------------------------------------

def test_killed_bag_scored_on_the_fly_and_recovered_on_request(tmp_path, lqr_run, scenario,
                                                               capsys):
    bag = write_simulation_bag(tmp_path / 'cut', lqr_run, scenario)
    mcap = next(bag.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size * 2 // 3])
    with pytest.raises(Exception):      # noqa: B017 - rosbags' own error: the defect
        with RosbagsReader(bag) as reader:
            list(reader.messages())
    before = _digest(bag)
    result = bag_score.score_bag(bag, scenario=scenario)
    assert _digest(bag) == before       # the input is not modified
    assert result.truncated
    assert any('recovered on the fly' in note and 'uwoc_bag recover' in note
               for note in result.notes)
    assert cli.main([str(bag), '--recover']) == 0
    assert 'recovered' in capsys.readouterr().err
    with RosbagsReader(bag) as reader:
        assert sum(1 for _ in reader.messages()) > 0
    again = bag_score.score_bag(bag, scenario=scenario)
    assert not again.truncated
    assert again.figures['steps'] == result.figures['steps']
    assert again.figures['tracking_rmse_x2'] == result.figures['tracking_rmse_x2']


def test_restarted_recorder_second_file_continues_the_numbering(tmp_path, lqr_run, scenario):
    """A recorder killed at step ~100 and started again on the same directory: the second
    file (``_1.mcap``) continues the steps; the scorer reads one run with the gap between."""
    whole = write_simulation_bag(tmp_path / 'whole', lqr_run, scenario)
    raw = list(BagReader(whole).read_raw())
    split = T0 + 100 * DT
    resumed = T0 + 110 * DT            # messages of steps 100-109: the recorder was down
    bag = tmp_path / 'restarted'
    for part, keep in enumerate((lambda t: t < split, lambda t: t >= resumed)):
        writer = BagWriter(bag, append=True)
        for message in raw:
            if keep(message.log_time_ns) or (part == 0 and 'link' in message.topic) \
                    or (part == 0 and 'setpoint' in message.topic):
                writer.add_topic(message.topic, message.type_name)
                writer.write(message.topic, message.data, message.log_time_ns)
        if part == 0:
            writer.flush()      # then killed: never closed
        else:
            writer.close()
    assert sorted(p.name for p in bag.glob('*.mcap')) == ['restarted_0.mcap',
                                                         'restarted_1.mcap']
    result = bag_score.score_bag(bag, scenario=scenario)
    gaps = result.topic_gaps['/pair1/estimate']
    assert (gaps['first_step'], gaps['last_step']) == (0, STEPS)
    assert (gaps['missing'], gaps['gaps'], gaps['longest_gap']) == (10, 1, 10)
    assert result.figures['steps'] == STEPS
    assert any('bag of 2 split files (restarted_0.mcap, restarted_1.mcap' in note
               for note in result.notes), result.notes


# ---- item 8: foreign and malformed messages ---------------------------------------------

def test_foreign_and_malformed_messages_are_skipped_and_counted(tmp_path, lqr_run, scenario):
    bag = write_simulation_bag(tmp_path / 'foreign', lqr_run, scenario)
    clean = bag_score.score_bag(bag, scenario=scenario)
    # effort not empty: rclpy pads an empty trailing float64[] in a way rosbags rejects
    # (that message would be counted as malformed instead)
    other_names = JointState(name=['a', 'b'], position=[1.0, 2.0], velocity=[0.0, 0.0],
                             effort=[0.0, 0.0])
    other_names.header.stamp = msgs.time_msg(T0 + 50 * DT)
    _append(bag, [
        ('/pair1/photodiode', 'sensor_msgs/msg/JointState', other_names, 1),
        ('/pair1/truth', 'std_msgs/msg/Float64', Float64(data=3.0), 2),   # another type
        ('/pair1/estimate', topics.ESTIMATE.type_name, b'\x00\x01\x00\x00\x01', 3),  # malformed
    ])
    result = bag_score.score_bag(bag, scenario=scenario)
    assert result.figures['foreign_messages'] == 3
    assert result.foreign == {'/pair1/photodiode': {'field names': 1},
                              '/pair1/truth': {'type std_msgs/msg/Float64': 1},
                              '/pair1/estimate': {'malformed': 1}}
    assert any('foreign' in note and '/pair1/photodiode' in note for note in result.notes)
    for key in ('tracking_rmse_x2', 'truth_tracking_rmse_x2', 'steps'):
        assert result.figures[key] == clean.figures[key], key
    assert result.as_json()['foreign_messages'] == result.foreign


def test_a_topic_of_foreign_messages_only_is_left_out(tmp_path, lqr_run, scenario):
    """Most messages on ``photodiode`` of a type the scorer cannot read: those are foreign,
    the one of the right type is the topic."""
    bag = write_simulation_bag(tmp_path / 'only', lqr_run, scenario,
                               drop={'photodiode': range(STEPS + 1)})
    _append(bag, [('/pair1/photodiode', 'std_msgs/msg/Float64', Float64(data=float(i)), i)
                  for i in range(5)])
    result = bag_score.score_bag(bag, scenario=scenario)
    assert result.foreign == {'/pair1/photodiode': {'type std_msgs/msg/Float64': 5}}
    assert math.isnan(result.figures.get('ber_met_fraction', math.nan))   # none scored
    assert any('no photodiode topic' in note for note in result.notes)


# ---- item 9: failures not hidden ----------------------------------------------------------

def test_never_reacquired_is_said_and_differs_from_no_fault(tmp_path, lqr_run, scenario,
                                                            capsys):
    truth = lqr_run.truth.copy()
    truth[0, 60:, 1] += 1.0                 # the true bearing runs away after the gap
    run = dataclasses.replace(lqr_run, truth=truth)
    lost = write_simulation_bag(tmp_path / 'lost', run, scenario,
                                drop={'estimate': [50, 51, 52]})
    fine = write_simulation_bag(tmp_path / 'fine', lqr_run, scenario)
    out = tmp_path / 'out'
    assert cli.main([str(lost), str(fine), '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    lost_row = next(line for line in printed.splitlines() if line.startswith('lost'))
    assert 'never' in lost_row
    document = json.loads((out / 'scores.json').read_text())
    assert document[0]['figures']['reacquire_time_s'] == 'never'
    assert document[0]['reacquire'] == 'never'
    assert document[1]['figures']['reacquire_time_s'] is None
    assert document[1]['reacquire'] == 'no fault'
    with (out / 'scores.csv').open() as handle:
        rows = list(csv.DictReader(handle))
    assert rows[0]['reacquire_time_s'] == 'never' and rows[0]['reacquire'] == 'never'
    assert rows[1]['reacquire_time_s'] == '' and rows[1]['reacquire'] == 'no fault'


def test_nan_truth_spans_are_flagged(tmp_path, lqr_run, scenario):
    truth = lqr_run.truth.copy()
    truth[0, 100:121, :] = np.nan
    truth[0, 150, 1] = np.nan
    run = dataclasses.replace(lqr_run, truth=truth)
    bag = write_simulation_bag(tmp_path / 'nan', run, scenario)
    result = bag_score.score_bag(bag, scenario=scenario)
    assert result.figures['truth_nonfinite_samples'] == 22
    note = next(n for n in result.notes if 'truth' in n and 'not finite' in n)
    assert '100–120' in note and '150' in note and '22 samples' in note


def test_only_in_run_steps_are_missing_and_foreign_stamps_apart(tmp_path, lqr_run, scenario):
    bag = write_simulation_bag(tmp_path / 'after', lqr_run, scenario)
    clean = bag_score.score_bag(bag, scenario=scenario)
    dt = scenario.sample_period_s
    assert topics.period_ns(dt) == DT
    command_type, estimate_type = topics.COMMAND.type_name, topics.ESTIMATE.type_name
    extra = []
    for k in (STEPS + 3, STEPS + 9, STEPS + 20):            # safe commands after the run
        extra.append(('/pair1/command', command_type,
                      msgs.pack_command(T0 + k * DT, 0.0, dt), 10 + k))
    for topic, type_name, msg in (
            ('/pair1/command', command_type, msgs.pack_command(0, 0.0, dt)),
            ('/pair1/estimate', estimate_type,
             msgs.pack_estimate(0, [5.0, 0.0, 0.0], np.eye(3), dt)),
            ('/pair1/command', command_type,
             msgs.pack_command(T0 + 50 * DT + DT // 2, 0.0, dt))):   # between two samples
        extra.append((topic, type_name, msg, 5))
    _append(bag, extra)
    result = bag_score.score_bag(bag, scenario=scenario)
    command = result.topic_gaps['/pair1/command']
    assert (command['first_step'], command['last_step'], command['missing']) == (
        0, STEPS - 1, 0)
    assert command['after_run'] == 3 and command['foreign_stamps'] == 2
    assert result.topic_gaps['/pair1/estimate']['foreign_stamps'] == 1
    assert result.figures['missing_messages'] == 0
    assert result.figures['foreign_stamps'] == 3
    for key in ('tracking_rmse_x2', 'steps', 'truth_tracking_rmse_x2'):
        assert result.figures[key] == clean.figures[key], key
    details = table.format_details(result)
    assert 'after the run 3' in details and 'foreign stamps 2' in details


# ---- item 13: options and files ---------------------------------------------------------

@pytest.mark.parametrize('option', [['--u-max', '-1'], ['--u-max', 'nan'], ['--u-max', '0'],
                                    ['--u-max', 'inf'], ['--sample-period', '0'],
                                    ['--sample-period', '-0.1'], ['--sample-period', 'nan'],
                                    ['--vmin', 'nan'], ['--vmin', '-1']])
def test_bad_numeric_options_are_one_line_errors(option, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main([str(tmp_path), *option])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert option[0] in err and 'Traceback' not in err


def test_out_an_existing_file_is_a_one_line_error(tmp_path, lqr_run, scenario, capsys):
    bag = write_simulation_bag(tmp_path / 'bag', lqr_run, scenario)
    target = tmp_path / 'scores.txt'
    target.write_text('mine')
    assert cli.main([str(bag), '--out', str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and str(target) in err and 'not a directory' in err
    assert target.read_text() == 'mine'


def test_zero_byte_mcap_is_not_an_mcap_file(tmp_path, capsys):
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    assert cli.main([str(empty)]) == 2
    assert 'not an MCAP file' in capsys.readouterr().err
    (tmp_path / 'dir').mkdir()
    (tmp_path / 'dir' / 'dir_0.mcap').write_bytes(b'')
    assert cli.main([str(tmp_path / 'dir')]) == 2
    assert 'not an MCAP file' in capsys.readouterr().err


# ---- item 14: the transmitter's motion gap ------------------------------------------------

def test_transmitter_motion_gap_is_reported(tmp_path, lqr_run, scenario):
    bag = write_simulation_bag(tmp_path / 'motion', lqr_run, scenario,
                               drop={'transmitter/motion': range(80, 92)})
    result = bag_score.score_bag(bag, scenario=scenario)
    gaps = result.topic_gaps['/pair1/transmitter/motion']
    assert (gaps['missing'], gaps['gaps'], gaps['longest_gap']) == (12, 1, 12)
    assert any('transmitter/motion' in note and '80–91' in note for note in result.notes)
    assert math.isfinite(result.figures['tracking_rmse_x2'])
