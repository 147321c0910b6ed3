"""The anchor's baselines at their own 0.5 s iteration on a faster world (issue 16 item 1)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.analysis import sweep
from uwoc_ros.analysis.sweep_grid import GridPoint
from uwoc_ros.core.control.agent_pairs import get_agent_pair, make_agent_pair
from uwoc_ros.core.control.anchor import AnchorAgent
from uwoc_ros.core.control.extremum_seeking import ExtremumSeekingAgent
from uwoc_ros.core.control.field_agents import make_field_agents
from uwoc_ros.core.control.iteration_hold import IterationHoldAgent, iteration_ratio
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation

CONFIG = Path(__file__).resolve().parents[1] / 'config'


class _Recorder:
    """An agent that records what it is given and answers its call count as the command."""

    command_mode = 'position'

    def reset(self, runs, seed=None):
        self.seen = []

    def step(self, observation):
        self.seen.append(observation)
        command = np.full((2, 2), float(len(self.seen)))
        return RobotAction(gimbal_command=command, tx_message=np.zeros((2, 0)),
                           scan_offset_rad=np.zeros((2, 2)))


def _observation(k, vd):
    return RobotObservation(step=k, time_s=0.1 * k, vd_v=np.asarray(vd, dtype=float),
                            encoder_rad=np.full((2, 2), float(k)),
                            gyro_rad_per_s=np.zeros((2, 3)), rx_message=np.zeros((2, 5)),
                            rx_valid=np.ones(2, dtype=bool))


def test_the_agent_acts_every_dth_sample_on_the_mean_vd_of_its_iteration():
    inner = _Recorder()
    agent = IterationHoldAgent(inner, 5, vd_offset_v=0.25)
    agent.reset(2)
    vd = [np.array([k, 10.0 * k]) for k in range(11)]
    commands = [agent.step(_observation(k, vd[k])).gimbal_command[0, 0] for k in range(11)]
    assert commands == [1.0] * 5 + [2.0] * 5 + [3.0]          # held in between
    assert [o.step for o in inner.seen] == [0, 1, 2]           # its own iteration count
    assert [o.encoder_rad[0, 0] for o in inner.seen] == [0.0, 5.0, 10.0]
    assert np.array_equal(inner.seen[0].vd_v, vd[0] - 0.25)
    assert np.allclose(inner.seen[1].vd_v, np.mean(vd[1:6], axis=0) - 0.25)
    assert np.allclose(inner.seen[2].vd_v, np.mean(vd[6:11], axis=0) - 0.25)
    assert agent.command_mode == 'position'


def test_the_ratio_and_where_the_baselines_apply():
    assert iteration_ratio(0.5, 0.1) == 5 and iteration_ratio(0.5, 0.5) == 1
    assert iteration_ratio(0.5, 0.3) is None and iteration_ratio(0.5, 1.0) is None
    with pytest.raises(ValueError, match='ratio'):
        IterationHoldAgent(_Recorder(), 0)


def _config(params_name, point, overrides=None):
    path = CONFIG / params_name
    params = sweep.scenario_params(str(path), overrides or {}, point)
    return sweep.load_field_config(params, [path])[0]


TAN_POINT = GridPoint('tan', 0, 2.3, math.degrees(0.01 / 2.3), 0.01, 'los_turn', 'custom', None,
                      0.0)
FIELD_POINT = GridPoint('field', 0, 2.0, 0.0, 0.0, 'los_turn', 'clear_ocean', None, 0.0)


def test_on_tan_yaml_the_baselines_are_the_bare_agents_bit_identical():
    config = _config('tan.yaml', TAN_POINT, {'field.messages.slots': 5})
    for name in ('anchor', 'extremum_seeking'):
        agents = make_agent_pair(name, config)
        assert not any(isinstance(a, IterationHoldAgent) for a in agents)
    bare = make_field_agents('anchor', config)
    paired = run_field(config, make_agent_pair('anchor', config), range(3), steps=30)
    alone = run_field(config, bare, range(3), steps=30)
    assert np.array_equal(paired.pointing_error_rad, alone.pointing_error_rad)


def test_on_field_yaml_the_baselines_run_at_their_iteration_and_hold_between():
    config = _config('field.yaml', FIELD_POINT)
    assert config.sample_period_s == pytest.approx(0.1)
    for name, kind in (('anchor', AnchorAgent), ('extremum_seeking', ExtremumSeekingAgent)):
        assert get_agent_pair(name).not_applicable(config) is None
        agents = make_agent_pair(name, config)
        assert all(isinstance(a, IterationHoldAgent) and a.ratio == 5
                   and isinstance(a.inner, kind) for a in agents)
        record = run_field(config, agents, range(2), steps=26)
        assert agents[0].iteration == 6                        # samples 0, 5, ..., 25
        assert np.all(np.isfinite(record.pointing_error_rad))
    anchor = make_agent_pair('anchor', config)
    assert anchor[0].config.sample_period_s == pytest.approx(0.5)    # their integral's T
    assert anchor[0].vd_offset_v > 0                             # the dark level calibrated
    slow = _config('field.yaml', FIELD_POINT, {'sample_period_s': 0.3})
    assert 'does not divide' in get_agent_pair('anchor').not_applicable(slow)
