"""Issue 17 item 5: the throughput shortcuts of the field loop change no result.

* The world computes the line of sight once when every run has the same poses (broadcast
  views: no per-run sway), instead of once per run: every recorded array is bit-identical to
  the per-run computation (poses materialised per run), on the tan protocol with the anchor
  pair and with ours (scanning EKF + P), and on ``field.yaml`` without sway.
* The scanning agent's observability figure (a diagnostic) is computed when read: the same
  value as computing it every step, and the same records.
* The seeding contract: any subset of runs recomputed alone gives the same records.
"""

from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.core.control.field_agents import make_field_agents
from uwoc_ros.core.estimation.pcrb import observability_condition
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world import trajectories
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
TAN = ROOT / 'config' / 'tan.yaml'
FIELD = ROOT / 'config' / 'field.yaml'
RUNS = (3, 7, 11, 40)
STEPS = 40
#: tan.yaml at the anchor's 1.84 m point, bodies fixed to the world frame (their protocol).
TAN_PROTOCOL = {'field.robot_a.motion.position_m': [1.2, 0.0, 0.0],
                'field.robot_b.motion.position_m': [-0.64, 0.0, 0.0],
                'field.robot_a.motion.attitude_rpy_rad': [0.0, 0.0, 0.0],
                'field.robot_b.motion.attitude_rpy_rad': [0.0, 0.0, 0.0]}
NO_SWAY = {f'field.robot_{r}.motion.sway.{key}': [0.0, 0.0, 0.0] for r in 'ab'
           for key in ('amplitude_m', 'ou_std_m', 'amplitude_rad', 'ou_std_rad')}


def _config(path, overrides):
    return field_config_from_params(load_params([path], overrides), str(path))


def _arrays(record):
    return {k: v for k, v in vars(record).items() if isinstance(v, np.ndarray)}


def _run(config, name, runs=RUNS):
    agents = make_field_agents(name, config)
    return run_field(config, agents, runs, steps=STEPS), agents


def _assert_identical(a, b):
    first, second = _arrays(a), _arrays(b)
    assert first.keys() == second.keys()
    for key in first:
        assert np.array_equal(first[key], second[key], equal_nan=True), key


@pytest.mark.parametrize('path, overrides, name', [
    (TAN, TAN_PROTOCOL, 'anchor'), (TAN, TAN_PROTOCOL, 'scanning'),
    (FIELD, NO_SWAY, 'oracle')])
def test_shared_line_of_sight_is_bit_identical_to_per_run(monkeypatch, path, overrides, name):
    config = _config(path, overrides)
    shared, _ = _run(config, name)
    original = trajectories.Trajectory.poses
    calls = []

    def per_run(self, times_s, normals=None):   # materialised: the per-run computation
        position, rpy = original(self, times_s, normals)
        calls.append(position.strides[0] == 0)
        return np.array(position), np.array(rpy)

    monkeypatch.setattr(trajectories.Trajectory, 'poses', per_run)
    reference, _ = _run(config, name)
    assert any(calls), 'the scenario has no shared poses: the test would not test the shortcut'
    _assert_identical(shared, reference)


def test_observability_computed_when_read_equals_every_step():
    config = _config(TAN, TAN_PROTOCOL)
    lazy, lazy_agents = _run(config, 'scanning')
    eager_agents = make_field_agents('scanning', config)
    seen = []

    class Reading:  # reads the figure after every step, as a node publishing it would
        def __init__(self, agent):
            self.agent = agent
            self.command_mode = agent.command_mode

        def reset(self, runs, seed):
            self.agent.reset(runs, seed)

        def step(self, observation):
            action = self.agent.step(observation)
            seen.append(self.agent.observability.copy())
            np.testing.assert_array_equal(seen[-1], observability_condition(self.agent._rows))
            return action

    eager = run_field(config, [Reading(a) for a in eager_agents], RUNS, steps=STEPS)
    _assert_identical(lazy, eager)
    assert np.isfinite(seen[-1]).all()
    for lazy_agent, eager_agent in zip(lazy_agents, eager_agents):
        np.testing.assert_array_equal(lazy_agent.observability, eager_agent.observability)


@pytest.mark.parametrize('name', ['anchor', 'scanning'])
def test_a_subset_of_runs_alone_gives_the_same_records(name):
    config = _config(TAN, {**TAN_PROTOCOL, 'field.gimbal.encoder_noise_std_rad': 1e-4})
    batch, _ = _run(config, name, range(12))
    alone, _ = _run(config, name, (3, 11))
    for key, value in _arrays(alone).items():
        if key == 'run_indices':
            continue
        assert np.array_equal(value, _arrays(batch)[key][:, :, [3, 11]], equal_nan=True), key


#: Robot B swaying (a sinusoid and an OU process: per-run draws) about its static start.
SWAY = {'field.robot_b.motion.sway.amplitude_m': [0.01, 0.0, 0.0],
        'field.robot_b.motion.sway.period_s': [3.0, 0.0, 0.0],
        'field.robot_b.motion.sway.ou_std_m': [0.0, 0.005, 0.0]}


@pytest.mark.parametrize('name, materialise, sway', [
    ('anchor', False, {}), ('scanning', False, {}), ('scanning', True, {}),
    ('anchor', False, SWAY)])
def test_distances_batched_as_runs_equal_separate_worlds(monkeypatch, name, materialise, sway):
    """Two distances of the tan sweep as runs of one world (run indices repeated: the same
    draws at each distance), against one world per distance: every record bit-identical
    (also with the batch's poses materialised per run and node: no shared line of sight; and
    with robot B swaying about its start)."""
    a_starts = {0.92: [0.6, 0.0, 0.0], 3.68: [2.4, 0.0, 0.05]}
    b_starts = {0.92: [-0.32, 0.0, 0.0], 3.68: [-1.28, 0.1, 0.0]}
    runs = (0, 2, 5)
    rng = np.random.default_rng(3)
    angles = {d: rng.uniform(-0.2, 0.2, size=(2, len(runs), 2)) + [[[np.pi, 0.0]], [[0.0, 0.0]]]
              for d in a_starts}
    separate = []
    for d in a_starts:
        config = _config(TAN, {**TAN_PROTOCOL, **sway,
                               'field.robot_a.motion.position_m': a_starts[d],
                               'field.robot_b.motion.position_m': b_starts[d]})
        separate.append(run_field(config, make_field_agents(name, config), runs, steps=STEPS,
                                  initial_gimbal_rad=tuple(angles[d])))
    config = _config(TAN, {**TAN_PROTOCOL, **sway})
    if materialise:
        original = trajectories.Trajectory.poses
        monkeypatch.setattr(trajectories.Trajectory, 'poses', lambda self, *args: tuple(
            np.array(a) for a in original(self, *args)))
    starts = [np.concatenate([np.tile(table[d], (len(runs), 1)) for d in a_starts])
              for table in (a_starts, b_starts)]
    joint_angles = np.concatenate([angles[d] for d in a_starts], axis=1)
    batch = run_field(config, make_field_agents(name, config), runs * 2, steps=STEPS,
                      initial_gimbal_rad=tuple(joint_angles), start_positions_m=tuple(starts))
    for key, value in _arrays(batch).items():
        if key == 'run_indices':
            continue
        joint = np.concatenate([_arrays(r)[key] for r in separate], axis=2)
        assert np.array_equal(value, joint, equal_nan=True), key
    assert float(separate[0].pointing_error_rad[-1].mean()) != float(
        separate[1].pointing_error_rad[-1].mean())   # the distances differ


def test_start_positions_need_static_robots():
    config = _config(FIELD, NO_SWAY)
    with pytest.raises(ValueError, match='static'):
        run_field(config, make_field_agents('oracle', config), (0, 1), steps=2,
                  start_positions_m=(np.zeros((2, 3)), None))
