"""Turn-taking of the two scanning robots while no message arrives (scan_patterns P4)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.core.control.field_agents import scanning_agent_config
from uwoc_ros.core.control.scanning_agent import ScanningAgent, ScanningAgentConfig
from uwoc_ros.core.estimation.scan_patterns import turn_schedule
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.core.world.robot_io import RobotObservation
from uwoc_ros.params import load_params

FIELD = Path(__file__).resolve().parents[1] / 'config' / 'field.yaml'
TURNS = {'turn_return_samples': 4, 'link_down_block': 12,
         'radius_link_down_rad': math.radians(6.0)}


def test_turn_schedule_alternates_blocks_and_never_overlaps():
    block, back = 12, 4
    mine = np.array([[turn_schedule(k, slot, block, back)[0] for k in range(96)]
                     for slot in (0, 1)])
    active = np.array([[turn_schedule(k, slot, block, back)[1] for k in range(96)]
                       for slot in (0, 1)])
    assert np.all(mine[0] ^ mine[1])                       # exactly one robot's turn
    assert not np.any(active[0] & active[1])               # never both scanning
    assert np.all(mine[0].reshape(8, block) == (np.arange(8) % 2 == 0)[:, None])
    # active: the first block - back samples of each own block, then the return
    np.testing.assert_array_equal(active[0].reshape(8, block).sum(axis=1),
                                  np.where(np.arange(8) % 2 == 0, block - back, 0))
    assert active[1][block:block + block - back].all() and not active[1][2 * block - back:
                                                                        2 * block].any()
    assert turn_schedule(5, 0, 1)[0] == (5 % 2 == 0)       # blocks of one sample


@pytest.mark.parametrize('args', [(0, 2, 12, 4), (0, 0, 0, 0), (0, 0, 4, 4), (-1, 0, 4, 0)])
def test_turn_schedule_rejects_bad_arguments(args):
    with pytest.raises(ValueError, match='turn_schedule'):
        turn_schedule(*args)


def test_config_rejects_a_return_as_long_as_the_block():
    with pytest.raises(ValueError, match='turn_schedule'):
        ScanningAgentConfig(turn_return_samples=8, link_down_block=8)
    with pytest.raises(ValueError, match='turn_max_step_rad'):
        ScanningAgentConfig(turn_return_samples=2, link_down_block=8, turn_max_step_rad=0.0)


def test_out_of_its_turn_a_robot_holds_still_and_ignores_its_samples():
    """No messages: slot 1 neither scans nor moves in slot 0's block, and uses none of its
    samples there; in its own active samples it scans at the link-down radius."""
    cfg = ScanningAgentConfig(scan_slot=1, **TURNS)
    agent = ScanningAgent(cfg)
    runs = 2
    agent.reset(runs)
    encoder = np.zeros((runs, 2))
    block = cfg.link_down_block
    for k in range(2 * block):
        before = agent.centre_rad.copy()
        action = agent.step(RobotObservation(
            step=k, time_s=0.5 * k, vd_v=np.full(runs, 0.5), encoder_rad=encoder,
            gyro_rad_per_s=np.zeros((runs, 3)), rx_message=np.zeros((runs, 0)),
            rx_valid=np.zeros(runs, dtype=bool)))
        encoder = action.gimbal_command
        radius = np.hypot(*agent.offset_rad.T)
        mine, active = turn_schedule(k + 1, 1, block, cfg.turn_return_samples)
        np.testing.assert_allclose(radius, cfg.radius_link_down_rad if active else 0.0)
        if not turn_schedule(k, 1, block, cfg.turn_return_samples)[1]:
            np.testing.assert_array_equal(agent.centre_rad, before)
        if k >= 1:                 # the own sample is used in the own block only
            assert np.all(agent.ekf.updated == turn_schedule(k, 1, block)[0])


def test_turn_taking_acquires_from_ten_degrees_on_field_yaml():
    """Statistical: field.yaml, static, the start error on both robots; after three turn
    cycles the median scan-centre error of each robot is under half the start error (the
    start error never shrinks without control: the frozen gimbals keep it). 24 runs; the
    medians measured are about 1 deg."""
    params = load_params([FIELD], {'field.robot_b.motion.kind': 'static'})
    config = field_config_from_params(params, str(FIELD))
    agents = [ScanningAgent(dataclasses.replace(scanning_agent_config(config, i), **TURNS),
                            config.message_slots) for i in (0, 1)]
    steps = 6 * TURNS['link_down_block']
    record = run_field(config, agents, range(24), steps=steps, agent_name='scanning')
    start = config.robots[0].gimbal.initial_error_rad
    np.testing.assert_allclose(record.scan_centre_error_rad[0], start, rtol=1e-3)
    # two samples before the end of robot B's turn: both robots hold still (A out of its
    # turn, B returned to its centre), so the scan-centre error is not a servo transient
    final = np.median(record.scan_centre_error_rad[steps - 2], axis=-1)
    assert np.all(final < 0.5 * start), np.degrees(final)
