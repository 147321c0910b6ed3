"""The "heard you" bit and the two-way rule (control/two_way.py, H1), and the alternate
spiral search of two robots that do not take turns (ScanningAgentConfig.search_block)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.core.control.field_agents import make_field_agents
from uwoc_ros.core.control.scanning_agent import SEARCHING, ScanningAgent, ScanningAgentConfig
from uwoc_ros.core.control.two_way import (
    HEARD_SLOT,
    heard_bits,
    other_uncertain,
    samples_since,
    two_way_links,
)
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.core.world.robot_io import RobotObservation
from uwoc_ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
TURNS = {'turn_return_samples': 4, 'link_down_block': 12, 'scan_points': 16,
         'radius_link_down_rad': math.radians(6.0), 'radius_max_rad': math.radians(10.0),
         'radius_std_factor': 16.0}


def test_heard_bit_is_the_validity_of_the_message_just_received():
    np.testing.assert_array_equal(heard_bits(np.array([True, False])), [1.0, 0.0])


def test_two_way_needs_a_valid_message_that_says_heard_you():
    valid = np.array([True, True, False, True])
    message = np.zeros((4, HEARD_SLOT + 1))
    message[:, HEARD_SLOT] = [1.0, 0.0, 1.0, np.nan]
    np.testing.assert_array_equal(two_way_links(valid, message), [True, False, False, False])
    # a message without the slot never says it
    assert not two_way_links(valid, np.ones((4, HEARD_SLOT))).any()


def test_after_a_two_way_sample_a_lost_message_leaves_the_other_uncertain():
    since = np.array([1 << 30, 0, 0, 1])
    since = samples_since(np.array([False, True, False, False]), since)
    np.testing.assert_array_equal(since, [(1 << 30) + 1, 0, 1, 2])
    valid = np.array([False, False, False, True])
    np.testing.assert_array_equal(other_uncertain(valid, since, 2), [False, True, True, False])
    np.testing.assert_array_equal(other_uncertain(valid, since, 1), [False, True, True, False])
    with pytest.raises(ValueError, match='uncertain_samples'):
        other_uncertain(valid, since, 0)


def _observation(k, runs, encoder, message, valid):
    return RobotObservation(step=k, time_s=0.1 * k, vd_v=np.full(runs, 0.5),
                            encoder_rad=encoder, gyro_rad_per_s=np.zeros((runs, 3)),
                            rx_message=message, rx_valid=valid)


def test_the_two_way_rule_needs_the_sixth_slot():
    cfg = ScanningAgentConfig(two_way_radius_max_rad=math.radians(4.0), **TURNS)
    with pytest.raises(ValueError, match='field.messages.slots'):
        ScanningAgent(cfg, 5)
    assert not ScanningAgent(ScanningAgentConfig(**TURNS), 5).two_way_enabled


def test_two_way_a_robot_scans_and_moves_out_of_its_turn_and_sends_the_bit():
    """Slot 1 in slot 0's block (samples 0-11): with messages that say "heard you" it scans
    (capped radius) and sends heard = 1; with messages that do not, it holds still, no scan;
    with no message, heard = 0."""
    cap = math.radians(4.0)
    runs = 3
    agent = ScanningAgent(ScanningAgentConfig(scan_slot=1, two_way_radius_max_rad=cap,
                                              **TURNS), 6)
    agent.reset(runs)
    encoder = np.zeros((runs, 2))
    message = np.zeros((runs, 6))
    message[:, 4] = 0.5
    message[:, HEARD_SLOT] = [1.0, 0.0, 1.0]
    valid = np.array([True, True, False])
    for k in range(8):
        action = agent.step(_observation(k, runs, encoder, message, valid))
        encoder = action.gimbal_command
    np.testing.assert_array_equal(agent.two_way, [True, False, False])
    np.testing.assert_array_equal(action.tx_message[:, HEARD_SLOT], [1.0, 1.0, 0.0])
    radius = np.hypot(*agent.offset_rad.T)
    assert 0 < radius[0] <= cap + 1e-12
    np.testing.assert_array_equal(radius[1:], 0.0)          # out of its turn: still
    assert agent.two_way_samples[0] == 8 and agent.two_way_samples[1:].sum() == 0


def _tan_run_442(block_samples):
    """Run 442 of the tan sweep at 5.06 m (1000-run draws; benchmarks/ours_in_world.py), the
    run that diverged: the link lost at iteration ~22, then both robots searching."""
    spec = importlib.util.spec_from_file_location(
        'ours_in_world', ROOT / 'benchmarks' / 'ours_in_world.py')
    ours_in_world = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ours_in_world)
    _, _, angles, starts, _ = ours_in_world.tan_batch(1000, (2.2,))
    params = load_params([ROOT / 'config' / 'tan.yaml'], {
        'field.robot_a.motion.position_m': starts[0][0].tolist(),
        'field.robot_b.motion.position_m': starts[1][0].tolist(),
        'field.robot_a.motion.attitude_rpy_rad': [0.0, 0.0, 0.0],
        'field.robot_b.motion.attitude_rpy_rad': [0.0, 0.0, 0.0],
        'field.estimator.search.block_samples': block_samples})
    config = field_config_from_params(params, 'tan.yaml')
    agents = make_field_agents('scanning', config)
    record = run_field(config, agents, [442], initial_gimbal_rad=(angles[0][[442]],
                                                                  angles[1][[442]]))
    return record, agents


def test_two_searching_robots_meet_again_with_alternate_spirals():
    """tan.yaml, run 442 at 5.06 m: both robots search. With the spirals at once
    (``search.block_samples: 0``, the code before) they never met (diverged: both over 20 deg
    through the last 20 %; this test failed so); with alternate blocks of 20 samples the
    one waiting at its origin is found and both end locked (final errors under 1 deg, the
    link delivering). The case with 0 is not asserted: whether that one run diverges depends
    on the tracking path too."""
    record, agents = _tan_run_442(20)
    error = np.degrees(record.pointing_error_rad[:, :, 0])
    final = slice(int(0.8 * error.shape[0]), None)
    assert all(agent.searches[0] >= 1 for agent in agents)
    assert np.all(error[-1] < 1.0), error[-1]
    assert record.delivered[final].all(axis=1).mean() > 0.9
    assert all(agent.mode[0] != SEARCHING for agent in agents)
