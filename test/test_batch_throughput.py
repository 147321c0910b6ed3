"""Issue 17 item 5: the throughput shortcuts of the field loop change no result.

* The world computes the line of sight once when every run has the same poses (broadcast
  views: no per-run sway), instead of once per run: every recorded array is bit-identical to
  the per-run computation (poses materialised per run), on the tan protocol with the anchor
  pair and with ours (scanning EKF + P), and on ``field.yaml`` without sway.
* The scanning agent's observability figure (a diagnostic) is computed when read: the same
  value as computing it every step, and the same records.
* The seeding contract: any subset of runs recomputed alone gives the same records.
* The world's fast paths against their plain computation: ψ and the patterns only at the
  nodes whose gimbal angle changed (static LOS) and the binomial inversion on the elements
  still below u (the compiled gimbal and node patterns against numpy: test_kernels.py).
"""

import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.core.control.field_agents import make_field_agents
from uwoc_ros.core.estimation.pcrb import observability_condition
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world import field, node_reuse, photodiode, trajectories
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


# ---------------------------------------------------------------- the world's fast paths
@pytest.mark.parametrize('path, overrides, name', [
    (TAN, TAN_PROTOCOL, 'anchor'), (TAN, TAN_PROTOCOL, 'scanning'),
    (TAN, TAN_PROTOCOL, 'oracle')])
def test_node_reuse_is_bit_identical_to_every_node(monkeypatch, path, overrides, name):
    """ψ and the patterns only at the nodes whose gimbal angle changed (static LOS), against
    computing them at every node: every record bit-identical."""
    config = _config(path, overrides)
    used = []

    def spy(array):
        used.append(node_reuse.shared_along_nodes(array))
        return used[-1]

    monkeypatch.setattr(field, 'shared_along_nodes', spy)
    reused, _ = _run(config, name)
    assert any(used), 'the scenario never reuses a node: the test would not test the shortcut'
    monkeypatch.setattr(field, 'shared_along_nodes', lambda array: False)
    every, _ = _run(config, name)
    _assert_identical(reused, every)


@pytest.mark.parametrize('path, overrides, name', [
    (TAN, TAN_PROTOCOL, 'anchor'), (FIELD, {}, 'oracle')])
def test_los_azimuth_elevation_kept_by_bits_equals_computing_it(monkeypatch, path, overrides,
                                                                name):
    """The LOS's azimuth/elevation kept with its bits (static robots: the same LOS at every
    sample) equals computing it at every sample, bit for bit; the moving field.yaml pair
    recomputes it."""
    kept = field.FieldWorld._los_azimuth_elevation
    hits = []

    def check(world, robot, los):
        memo = world._azel_memo[robot]
        hits.append(memo is not None and np.array_equal(memo[0], los.view(np.int64)
                                                        if los.flags.c_contiguous else
                                                        np.ascontiguousarray(los).view(
                                                            np.int64)))
        value = kept(world, robot, los)
        assert np.array_equal(value, field.azimuth_elevation(los), equal_nan=True)
        return value

    monkeypatch.setattr(field.FieldWorld, '_los_azimuth_elevation', check)
    _run(_config(path, overrides), name)
    assert sum(hits) > 0 if path == TAN else sum(hits) == 0, sum(hits)


def _reference_binomial_inverse(u, trials, p):
    """The recursion on every element at every k (the code before the compaction)."""
    count = np.zeros(u.shape)
    with np.errstate(divide='ignore'):
        pmf = np.exp(trials * np.log1p(-p))
        odds = p / (1.0 - p)
    cdf = pmf.copy()
    below = cdf < u
    largest_mean = float(np.max(trials * p)) if p.size else 0.0
    k_max = min(trials, int(largest_mean + 12.0 * math.sqrt(largest_mean) + 30.0))
    k = 0
    while k < k_max and below.any():
        count += below
        pmf *= (trials - k) / (k + 1.0) * odds
        cdf += pmf
        below &= cdf < u
        k += 1
    return count


def test_binomial_inversion_equals_the_full_recursion():
    """The compiled inversion (kernels.binomial_exact_counts: one element at a time, along k
    until the CDF reaches u) against the recursion on every element at every k, with p = 0,
    p > 1/2 (flipped), u at the top of its interval and NaN u."""
    rng = np.random.default_rng(11)
    n = 4000
    p = np.concatenate((np.zeros(300), 10.0 ** rng.uniform(-12, -1, 2000),
                        rng.uniform(0.0, 0.01, 1000), [1e-300, 0.5, 1.0 - 1e-9]))
    u = rng.uniform(size=p.size)
    u[:50] = photodiode.UNIFORM_MAX
    u[60:63] = np.nan
    for trials in (1, 49, n):
        low = np.minimum(p, 1.0 - p)
        exact = trials * low <= photodiode.EXACT_BINOMIAL_MEAN
        assert exact.sum() > 1000 and (~exact).sum() > 100 or trials < n, trials
        counts = photodiode.binomial_from_uniform(u, trials, p)
        reference = np.where(exact, 0, counts)   # the Cornish-Fisher part is unchanged
        u_low = np.clip(np.where(p > 0.5, 1.0 - u, u), photodiode.UNIFORM_MIN,
                        photodiode.UNIFORM_MAX)
        inverted = exact & (low > 0.0)
        reference[exact] = 0
        reference[inverted] = _reference_binomial_inverse(u_low[inverted], trials,
                                                          low[inverted])
        flip = p > 0.5
        reference[exact & flip] = trials - reference[exact & flip]
        np.testing.assert_array_equal(counts, reference)


def test_tan_batch_reads_the_params_once_with_the_per_distance_inputs():
    """The benchmark's batch (``benchmarks/ours_in_world.tan_batch``) reads tan.yaml once:
    its config is the first distance's, its start angles, positions and distances those of
    every distance's own :func:`tan_point` and draws (as when each distance read its own)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        'ours_in_world', ROOT / 'benchmarks' / 'ours_in_world.py')
    ours = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ours)
    runs = 5
    config, indices, angles, starts, distances = ours.tan_batch(runs)
    points = [ours.tan_point(scale, runs) for scale in ours.SCALES]
    assert config == points[0][0] and config != points[1][0]
    assert np.array_equal(angles, np.concatenate([p[1] for p in points], axis=1))
    assert distances == [p[2] for p in points]
    theta = np.random.default_rng(ours.DRAW_SEED).uniform(0.0, 360.0, size=(2, runs))
    for j, scale in enumerate(ours.SCALES):
        positions, _ = ours.initial_pointing(np.full(runs, scale), theta,
                                             ours.OFFSET_AMPLITUDE_DEG, 'published')
        assert np.array_equal(starts[:, j * runs:(j + 1) * runs], positions)
    assert np.array_equal(indices, np.tile(np.arange(runs), len(ours.SCALES)))
