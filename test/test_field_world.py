"""The field world as a whole: scenarios, link budget through the world, bits, geometry,
random streams and subset reproducibility, the paper world, gimbal, messages, scoring, CLI."""

import dataclasses
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from uwoc_ros.core.control.reference_agents import FrozenAgent, OracleAgent
from uwoc_ros.core.field_loop import FieldRecord, run_field
from uwoc_ros.core.field_scoring import acquisition_samples, score_field
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.world import link_budget, photodiode, streams
from uwoc_ros.core.world.field import FieldWorld, _segment_weights, interpolation_matrix
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.core.world.gimbal import Gimbal, GimbalConfig
from uwoc_ros.core.world.paper_world import PaperWorld
from uwoc_ros.core.world.robot_io import RobotAction
from uwoc_ros.core.world.water import WATER_TABLE
from uwoc_ros.params import load_params, load_scenario

ROOT = Path(__file__).resolve().parents[1]
FIELD = ROOT / 'config' / 'field.yaml'
TAN = ROOT / 'config' / 'tan.yaml'
Z_1E5 = float(stats.norm.isf(0.5e-5))  # two-sided false-alarm rate 1e-5
STATIC_B = {'field.robot_b.motion.kind': 'static'}
QUIET = {'field.fading.enabled': False, 'field.bubbles.enabled': False}


def field_config(path=FIELD, **overrides):
    return field_config_from_params(load_params([path], overrides), str(path))


def agents(kind, config):
    g = config.robots[0].gimbal
    if kind == 'oracle':
        return [OracleAgent(config.sample_period_s, g.rate_limit_rad_per_s,
                            g.accel_limit_rad_per_s2, config.message_slots, g.joint_lower_rad,
                            g.joint_upper_rad) for _ in (0, 1)]
    return [FrozenAgent(config.message_slots) for _ in (0, 1)]


def test_scenarios_load_and_paper_keeps_its_model():
    assert load_scenario().world_model == 'paper'
    assert load_scenario([FIELD]).world_model == 'field'
    field = field_config()
    tan = field_config(TAN)
    assert field.attenuation_per_m == 0.151 and field.fading.scintillation_index == 0.1
    assert math.degrees(field.robots[1].motion.rate_rad_per_s) == pytest.approx(5.0)
    assert tan.attenuation_per_m == pytest.approx(1 / 36)
    assert tan.sample_period_s == 0.5 and tan.steps == 300


def test_field_keys_are_validated(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    field:\n      gimbal:\n        rate: 1.0\n')
    with pytest.raises(ValueError, match=r"unknown parameter 'field.gimbal.rate'"):
        field_config_from_params(load_params([FIELD, bad]), str(bad))
    with pytest.raises(ValueError, match='field.gimbal.rate_limit_rad_per_s.*> 0'):
        field_config(**{'field.gimbal.rate_limit_rad_per_s': [-1.0, 1.0]})
    params = load_params([FIELD])
    del params['field.led.width_rad']
    with pytest.raises(ValueError, match='missing field parameter.*field.led.width_rad'):
        field_config_from_params(params)
    with pytest.raises(ValueError, match='waypoints_csv is empty'):
        field_config(**{'field.robot_a.motion.kind': 'waypoints'})
    with pytest.raises(ValueError, match='not one of'):
        field_config(**{'field.water.type': 'bathtub'})


def test_field_led_power_gives_ber_1e6_aligned_at_5_m():
    config = field_config(**STATIC_B, **QUIET, **{'field.gimbal.initial_error_rad': 0.0})
    assert link_budget.aligned_ber(config, 5.0) == pytest.approx(1e-6, rel=1e-6)
    assert link_budget.led_intensity_for_ber(config, 5.0, 1e-6) == pytest.approx(
        config.robots[0].led.intensity_w_per_sr, rel=1e-8)
    world = FieldWorld(config, runs=3)
    world.reset()
    for _ in range(3):
        world.step([RobotAction(np.zeros((3, 2)), np.zeros((3, 0)), np.zeros((3, 2)))] * 2)
        for link in world.links:
            np.testing.assert_allclose(link.window_ber, 1e-6, rtol=1e-6)


@pytest.mark.parametrize('nodes, substeps', [(2, 1), (6, 5), (6, 80), (11, 40), (4, 3)])
def test_segment_interpolation_is_bit_identical_to_the_weight_loop(nodes, substeps):
    weights_t = interpolation_matrix(nodes, substeps).T.copy()
    left, right = _segment_weights(weights_t)
    values = np.random.default_rng(5).uniform(0.0, 1e-7, (7, nodes))
    loop = values[:, :1] * weights_t[0]
    for q in range(1, nodes):
        loop += values[:, q:q + 1] * weights_t[q]
    fast = (values[:, :-1, None] * left + values[:, 1:, None] * right).reshape(loop.shape)
    np.testing.assert_array_equal(fast, loop)
    assert _segment_weights(interpolation_matrix(4, 5).T.copy()) is None  # 5 % 3 != 0


@pytest.mark.parametrize('path', [FIELD, TAN])
def test_the_ber_table_world_equals_the_exact_one_but_for_the_ber(path):
    """The world's default per-sub-step BER (table) against the erfc reference, same draws:
    everything but the BER and the bits it draws is bit-identical; the window BER agrees to
    the table's bound (1e-6 relative) and the counted errors by at most one."""
    config = field_config(path)
    records = [run_field(config, agents('oracle', config), range(12), steps=60,
                         ber_method=method) for method in ('table', 'exact')]
    for name in ('pointing_error_rad', 'vd_v', 'mean_power_w', 'gimbal_angle_rad', 'snr_db'):
        np.testing.assert_array_equal(getattr(records[0], name), getattr(records[1], name))
    floor = 0.5 * math.erfc(photodiode.BER_TABLE_MAX_Q / math.sqrt(2.0))  # beyond the table
    np.testing.assert_allclose(records[0].window_ber, records[1].window_ber, rtol=1e-6,
                               atol=floor)
    assert np.max(np.abs(records[0].bit_errors - records[1].bit_errors)) <= 1
    with pytest.raises(ValueError, match='ber_method'):
        FieldWorld(config, runs=1, ber_method='fast')


@pytest.mark.parametrize('water_type', sorted(WATER_TABLE))
def test_link_budget_through_the_world_per_water_type(water_type):
    """Received power = I h(ψ) A g(ψ) e^(-cd)/d², by hand, with ψ = 3° on both robots."""
    psi = math.radians(3.0)
    config = field_config(**STATIC_B, **QUIET, **{
        'field.water.type': water_type, 'field.gimbal.initial_error_rad': psi,
        'field.robot_b.motion.position_m': [3.0, 0.0, 0.0]})
    table = {'pure_sea': 0.043, 'clear_ocean': 0.151, 'coastal_ocean': 0.398,
             'turbid_harbor': 2.19, 'gabriel_pure_sea': 0.056, 'gabriel_clear_ocean': 0.149,
             'gabriel_coastal': 0.304, 'gabriel_harbor': 2.17}
    hand = (0.0181878082 * math.exp(-(psi / math.radians(11)) ** 2) * 1e-4
            * math.exp(-(psi / math.radians(15)) ** 2) * math.exp(-table[water_type] * 3.0)
            / 9.0)
    world = FieldWorld(config, runs=4)
    world.reset()
    for d in (0, 1):
        np.testing.assert_allclose(world.links[d].mean_power_w, hand, rtol=1e-9)
    world.step([RobotAction(np.zeros((4, 2)), np.zeros((4, 0)), np.zeros((4, 2)))] * 2)
    for d in (0, 1):
        np.testing.assert_allclose(world.links[d].mean_power_w, hand, rtol=1e-9)
    np.testing.assert_allclose(world.truths[0].pointing_error_rad, psi, rtol=1e-12)


def test_counted_bits_agree_with_the_window_ber():
    """Σ errors against Σ n·BER over every sample of a faded run (z-test, false alarm 1e-5)."""
    config = field_config(**{'field.bubbles.rate_per_s': 0.5})
    record = run_field(config, agents('oracle', config), range(40), steps=150)
    p = record.window_ber[1:]
    n = record.bits_per_sample
    expected = n * p.sum()
    spread = math.sqrt(np.sum(n * p * (1 - p)))
    assert abs(record.bit_errors[1:].sum() - expected) <= Z_1E5 * spread
    assert np.array_equal(record.delivered, record.bit_errors < config.fec_ber_limit * n)


def test_los_turn_gives_the_known_los_rate_to_both_robots():
    config = field_config(**QUIET)
    world = FieldWorld(config, runs=2)
    world.reset()
    rate = config.robots[1].motion.rate_rad_per_s
    for _ in range(20):
        world.step([RobotAction(np.zeros((2, 2)), np.zeros((2, 0)), np.zeros((2, 2)))] * 2)
        for truth in world.truths:
            np.testing.assert_allclose(truth.los_az_el_rate_rad_per_s[:, 0], rate, rtol=1e-9)
            np.testing.assert_allclose(truth.los_az_el_rate_rad_per_s[:, 1], 0.0, atol=1e-12)
            np.testing.assert_allclose(truth.distance_m, 5.0, rtol=1e-12)


def _busy_config():
    return field_config(**{
        'field.bubbles.rate_per_s': 2.0, 'field.bubbles.shared': False,
        'field.fading.direction_correlation': 0.4,
        'field.robot_a.motion.sway.ou_std_m': [0.02, 0.02, 0.01],
        'field.robot_a.motion.sway.ou_std_rad': [0.01, 0.01, 0.02],
        'field.robot_b.motion.sway.amplitude_rad': [0.02, 0.0, 0.0],
        'field.robot_b.motion.sway.period_s': [4.0, 0.0, 0.0]})


def test_any_subset_of_runs_reproduces_alone():
    config = _busy_config()
    full = run_field(config, agents('oracle', config), range(7), steps=160)
    for subset in ([4, 1], [5], [0, 3, 6]):
        part = run_field(config, agents('oracle', config), subset, steps=160)
        assert part.bit_errors[1:].sum() > 0
        for field in dataclasses.fields(FieldRecord):
            value = getattr(full, field.name)
            if isinstance(value, np.ndarray) and value.ndim >= 3:
                np.testing.assert_array_equal(value[:, :, subset], getattr(part, field.name),
                                              err_msg=field.name)


def test_streams_follow_the_spawn_tree():
    root = np.random.SeedSequence(42)
    child = root.spawn(4)[3].spawn(2)[1].spawn(5)[4]
    expected = np.random.Generator(np.random.PCG64(child)).standard_normal(5)
    np.testing.assert_array_equal(streams.run_generator(42, 3, (1, 4)).standard_normal(5),
                                  expected)


@pytest.mark.parametrize('seed, key', [(0, (0, 1)), (2021, (2, 3)), (12345678, ()),
                                       (7, (1, 4, 9)), (2 ** 32 - 1, (2, 4)),
                                       (2 ** 40 + 3, (1, 2)), (5, (2 ** 33, 1))])
def test_run_generators_at_once_equal_one_by_one(seed, key):
    """The seed words of many runs at once (numpy's SeedSequence mixing on arrays): every
    generator's state and draws are numpy's (values over 32 bits: numpy's own path)."""
    runs = [*range(0, 3000, 7), 2 ** 32 - 1, 3, 3]
    generators = streams.run_generators(seed, runs, key)
    assert len(generators) == len(runs)
    for run, generator in zip(runs, generators):
        reference = streams.run_generator(seed, run, key)
        assert generator.bit_generator.state == reference.bit_generator.state, run
        np.testing.assert_array_equal(generator.standard_normal(3),
                                      reference.standard_normal(3))
    assert streams.run_generators(seed, [], key) == []


def test_agents_share_the_draws():
    """The draws do not depend on what the agents do: two worlds driven by different commands
    give the same gyro readings and encoder noise (common random numbers between agents)."""
    config = field_config(**{'field.gimbal.encoder_resolution_rad': 0.0,
                             'field.robot_a.motion.yaw_rate_rad_per_s': 0.05})
    worlds = [FieldWorld(config, runs=4) for _ in (0, 1)]
    observations = [world.reset() for world in worlds]
    rng = np.random.default_rng(0)
    for _ in range(30):
        for index, world in enumerate(worlds):
            command = rng.normal(size=(4, 2)) * (index + 1)
            observations[index] = world.step(
                [RobotAction(command, np.zeros((4, 0)), np.zeros((4, 2)))] * 2)
        for i in (0, 1):
            one, two = observations[0][i], observations[1][i]
            np.testing.assert_array_equal(one.gyro_rad_per_s, two.gyro_rad_per_s)
            np.testing.assert_allclose(one.encoder_rad - worlds[0].gimbals[i].angle,
                                       two.encoder_rad - worlds[1].gimbals[i].angle,
                                       atol=1e-15)
    assert not np.allclose(worlds[0].gimbals[0].angle, worlds[1].gimbals[0].angle)


def test_paper_world_equals_the_plant():
    scenario = load_scenario()
    result = simulate(scenario, 'lqr', seeds=[0, 1, 5], steps=300)
    world = PaperWorld(scenario, [0, 1, 5], steps=300)
    np.testing.assert_allclose(world.reset(), result.vd[:, 0], rtol=0, atol=1e-12)
    for k in range(300):
        vd = world.step(result.command[:, k])
        assert np.max(np.abs(vd - result.vd[:, k + 1])) <= 1e-12
        assert np.max(np.abs(world.state - result.truth[:, k + 1])) <= 1e-12


def _gimbal(mode, latency=0.0):
    config = GimbalConfig((1.0, 0.5), (5.0, 2.0), (-3.0, -1.5), (3.0, 1.5), latency, 0.0, 0.0,
                          0.0, 'random')
    return Gimbal(config, 2, 0.1, 5, mode)


def test_gimbal_respects_limits_and_latency():
    gimbal = _gimbal('acceleration', latency=0.04)
    gimbal.reset(np.zeros((2, 2)))
    gimbal.command(np.array([[100.0, -100.0], [0.1, 0.0]]))
    angles, mean_accel, limited = gimbal.advance()
    assert np.all(angles[:, :2] == 0.0)          # 40 ms = 2 sub-steps of latency
    assert angles[1, 2, 0] > 0.0
    for _ in range(30):
        gimbal.command(np.array([[100.0, -100.0], [0.1, 0.0]]))
        angles, mean_accel, limited = gimbal.advance()
        assert np.all(np.abs(gimbal.rate) <= [1.0, 0.5])
        assert np.all(np.abs(mean_accel) <= np.array([5.0, 2.0]) + 1e-12)
    assert limited[0] == 5 and limited[1] == 0   # robot 0 saturates, robot 1 does not
    assert np.all(gimbal.angle <= [3.0, 1.5]) and np.all(gimbal.angle >= [-3.0, -1.5])


def test_gimbal_position_servo_reaches_its_target():
    gimbal = _gimbal('position')
    gimbal.reset(np.zeros((2, 2)))
    target = np.array([[0.5, -0.2], [-0.1, 0.05]])
    peak = np.zeros((2, 2))
    for _ in range(20):
        gimbal.command(target)
        gimbal.advance()
        peak = np.maximum(peak, np.abs(gimbal.angle))
        assert np.all(np.abs(gimbal.rate) <= [1.0, 0.5])
    np.testing.assert_allclose(gimbal.angle, target, atol=1e-12)
    np.testing.assert_allclose(gimbal.rate, 0.0, atol=1e-12)
    assert np.all(peak <= np.abs(target) + 1e-3)    # overshoot below 1 mrad
    # a small step ends at rest exactly on the target within one sample (deadbeat approach)
    small = target + np.array([[0.005, -0.001], [0.002, 0.0]])  # feasible within 0.1 s
    gimbal.command(small)
    gimbal.advance()
    np.testing.assert_allclose(gimbal.angle, small, atol=1e-12)
    np.testing.assert_allclose(gimbal.rate, 0.0, atol=1e-12)


class EchoAgent(FrozenAgent):
    """Sends its step number; records what it received."""

    def reset(self, runs, seed=None):
        super().reset(runs, seed)
        self.received = []

    def step(self, observation):
        self.received.append((observation.rx_valid.copy(), observation.rx_message[:, 0].copy()))
        message = np.full((self.runs, self.message_slots), float(observation.step))
        return RobotAction(self._zeros, message, self._zeros)


def test_messages_arrive_only_through_the_link():
    config = field_config(**{'field.robot_b.motion.kind': 'static',
                             'field.gimbal.initial_error_rad': math.radians(4.5)})
    pair = [EchoAgent(config.message_slots) for _ in (0, 1)]
    record = run_field(config, pair, range(30), steps=60)
    for i, agent in enumerate(pair):
        for k, (valid, message) in enumerate(agent.received):
            delivered = record.delivered[k, 1 - i]
            np.testing.assert_array_equal(valid, delivered & (k > 0))
            np.testing.assert_array_equal(message, np.where(valid, k - 1.0, 0.0))
    share = record.delivered[1:].mean()
    assert 0.05 < share < 0.95   # the 4.5° case loses some samples and keeps others


def _synthetic_record(errors_deg, delivered, period=0.1):
    samples, runs = errors_deg.shape
    zeros = np.zeros((samples, 2, runs))
    errors = np.deg2rad(np.repeat(errors_deg[:, None, :], 2, axis=1))
    return FieldRecord(agent='test', run_indices=np.arange(runs), sample_period_s=period,
                       bits_per_sample=1000, fec_ber_limit=3.8e-3, pointing_error_rad=errors,
                       scan_centre_error_rad=errors, vd_v=zeros, gimbal_angle_rad=np.zeros(
                           (samples, 2, runs, 2)), gimbal_accel_rad_per_s2=np.zeros(
                           (samples, 2, runs, 2)), gimbal_limited=zeros,
                       bit_errors=np.where(delivered, 0, 500).astype(np.int64),
                       window_ber=zeros, delivered=delivered, mean_power_w=zeros,
                       snr_db=zeros)


def test_scoring_definitions_on_a_hand_made_record():
    config = field_config()
    scoring = dataclasses.replace(config.scoring, lock_deadline_s=3.0)
    samples = 51  # N = 50 steps of 0.1 s
    errors = np.full((samples, 2), 25.0)
    errors[12:, 0] = 0.5                   # run 0 good from sample 12 on
    delivered = np.ones((samples, 2, 2), bool)
    delivered[15:17, 0, 0] = False         # A→B lost inside the first candidate window
    record = _synthetic_record(errors, delivered)
    assert acquisition_samples(record, scoring).tolist() == [17, -1]
    delivered[15:17, 0, 0] = True
    delivered[40:42, 0, 0] = False
    record = _synthetic_record(errors, delivered)
    first = acquisition_samples(record, scoring)
    assert first.tolist() == [12, -1]
    scores = score_field(record, scoring)
    assert scores['locked_fraction'] == 0.5
    assert scores['acquisition_median_s'] == pytest.approx(1.2)  # CDF reaches 1/2 at run 0
    assert scores['acquisition_p95_s'] == math.inf                # run 1 never locks
    # after lock: run 0 from t = 1.2 s (39 samples, 2 lost); run 1 never locks, so its 21
    # samples from the deadline 3.0 s on count as unavailable although their bits arrived
    assert scores['availability_a_to_b_after_lock'] == pytest.approx((39 - 2) / 60)
    assert scores['availability_a_to_b'] == pytest.approx((100 - 2) / 100)
    assert scores['outages_a_to_b_per_run'] == pytest.approx(1.0)     # one each
    assert scores['outage_a_to_b_longest_s'] == pytest.approx(2.1)    # run 1, 3.0 s to 5.0 s
    assert scores['diverged_runs'] == 1    # run 1: 25° > 20° throughout the last 20 %
    assert scores['error_a_mean_deg'] == pytest.approx((0.5 + 25.0) / 2)
    assert scores['ber_a_to_b'] == pytest.approx(2 * 500 / (1000 * 100))


def test_uwoc_sim_prints_the_field_table(tmp_path):
    for params in (FIELD, TAN):
        out = subprocess.run(
            [sys.executable, '-m', 'uwoc_ros.analysis.sim_cli', '--params', str(params),
             '--runs', '3', '--steps', '30', '--out', str(tmp_path / params.stem)],
            capture_output=True, text=True, cwd=ROOT, check=True)
        assert 'availability both, after lock' in out.stdout
        assert 'oracle' in out.stdout and 'frozen' in out.stdout
        for name in ('field_scores.json', 'field_scores.csv', 'field_timeseries.png'):
            assert (tmp_path / params.stem / name).is_file()
    bad = subprocess.run([sys.executable, '-m', 'uwoc_ros.analysis.sim_cli', '--params',
                          str(FIELD), '--set', 'field.led.width_rad=-1'],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and 'field.led.width_rad' in bad.stderr
    assert 'Traceback' not in bad.stderr
    for args in (['--params', str(FIELD), '-c', 'lqr'], ['--agent', 'oracle']):
        wrong = subprocess.run([sys.executable, '-m', 'uwoc_ros.analysis.sim_cli', *args],
                               capture_output=True, text=True, cwd=ROOT)
        assert wrong.returncode == 2 and 'not for world.model' in wrong.stderr


def test_field_modules_import_no_ros():
    modules = [p.relative_to(ROOT).with_suffix('').as_posix().replace('/', '.')
               for folder in ('uwoc_ros/core/world', 'uwoc_ros/core/control')
               for p in (ROOT / folder).glob('*.py')]
    modules += ['uwoc_ros.core.field_loop', 'uwoc_ros.core.field_scoring',
                'uwoc_ros.analysis.field_sim']
    code = ('import sys\n' + ''.join(f'import {m}\n' for m in modules)
            + "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'std_msgs',"
              " 'sensor_msgs')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert out.stdout.strip() == '[]'


def test_field_docs_parameter_table_is_current():
    from uwoc_ros.analysis.field_sim import DOCS_BEGIN, DOCS_END, parameter_table_markdown

    text = (ROOT / 'docs' / 'field.md').read_text()
    generated = text.split(DOCS_BEGIN, 1)[1].split(DOCS_END, 1)[0]
    assert generated.strip() == parameter_table_markdown().strip(), \
        'run uwoc_ros.analysis.field_sim.update_parameter_docs("docs/field.md")'
    assert (ROOT / 'docs' / 'figures' / 'field_timeseries.png').is_file()


def test_bad_actions_are_rejected_with_the_robot_named():
    config = field_config()
    world = FieldWorld(config, runs=2)
    world.reset()
    good = RobotAction(np.zeros((2, 2)), np.zeros((2, 0)), np.zeros((2, 2)))
    slots = config.message_slots
    with pytest.raises(ValueError, match=rf'robot_b: tx_message must have shape \(2, {slots}\)'):
        world.step([good, RobotAction(np.zeros((2, 2)), np.zeros((2, 3)), np.zeros((2, 2)))])
    with pytest.raises(ValueError, match=r'robot_a: gimbal_command must have shape \(2, 2\)'):
        world.step([RobotAction(np.zeros((3, 2)), np.zeros((2, 0)), np.zeros((2, 2))), good])
    assert len(world.gimbals[0]._commands) == 0     # nothing was applied
    world.step([good, good])
    assert world.step_index == 1


def test_vd_window_and_given_start_angles():
    """tan.yaml reads Vd at rest at the end of the iteration; start angles can be given."""
    config = field_config(TAN)
    world = FieldWorld(config, runs=2, command_modes=('position', 'position'),
                       initial_gimbal_rad=(np.array([[0.1, 0.0], [0.0, -0.1]]), None))
    world.reset()
    assert world.vd_substeps == [1, 1]
    np.testing.assert_allclose(world.gimbals[0].angle, [[0.1, 0.0], [0.0, -0.1]])
    np.testing.assert_allclose(world.truths[0].pointing_error_rad, 0.1, rtol=1e-9)
    # command both robots onto the LOS: the moves end inside the iteration, so the Vd read
    # at its end is the aligned voltage (Ad e^(-cd)/d² + noise) for every run
    aligned = RobotAction(np.zeros((2, 2)), np.zeros((2, 0)), np.zeros((2, 2)))  # both face
    observations = world.step([aligned, aligned])                               # each other
    expected = 3.0 * math.exp(-2.3 / 36) / 2.3 ** 2
    for observation in observations:
        assert np.all(np.abs(observation.vd_v - expected) < 5 * 5.15e-4)
    with pytest.raises(ValueError, match='initial_gimbal_rad must have shape'):
        FieldWorld(config, runs=2, initial_gimbal_rad=(np.zeros((3, 2)), None))
    with pytest.raises(ValueError, match='vd_window_s must be <= sample_period_s'):
        field_config(**{'field.frontend.vd_window_s': 0.2})


def test_los_sinusoid_swings_the_los_at_the_given_peak_rate():
    peak, period = math.radians(5.0), 4.0
    config = field_config(**QUIET, **{'field.robot_b.motion.kind': 'los_sinusoid',
                                      'field.robot_b.motion.rate_rad_per_s': peak,
                                      'field.robot_b.motion.period_s': period})
    world = FieldWorld(config, runs=1)
    world.reset()
    rates, times = [], []
    for k in range(80):
        world.step([RobotAction(np.zeros((1, 2)), np.zeros((1, 0)), np.zeros((1, 2)))] * 2)
        rates.append(world.truths[0].los_az_el_rate_rad_per_s[0, 0])
        times.append((k + 1) * 0.1 - 0.01)     # the rate is the mean over the last 20 ms
        np.testing.assert_allclose(world.truths[1].distance_m, 5.0, rtol=1e-12)
    expected = peak * np.cos(2 * math.pi * np.array(times) / period)
    np.testing.assert_allclose(rates, expected, atol=1e-3 * peak)


def test_parallel_runs_equal_one_process():
    from uwoc_ros.analysis.field_sim import run_agents

    config = _busy_config()
    one = run_agents(config, ['oracle'], 5, steps=25, show_progress=False)['oracle']
    two = run_agents(config, ['oracle'], 5, steps=25, show_progress=False, jobs=2)['oracle']
    assert two.run_indices.tolist() == list(range(5))
    for field in dataclasses.fields(FieldRecord):
        value = getattr(one, field.name)
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, getattr(two, field.name), err_msg=field.name)


def test_waypoints_from_a_csv_next_to_the_params_file(tmp_path):
    from uwoc_ros.analysis.field_sim import load_field_config

    (tmp_path / 'path.csv').write_text('t,x,y,z\n0,5,0,0\n10,5,1,0\n')
    params = tmp_path / 'moving.yaml'
    params.write_text('/**:\n  ros__parameters:\n    field:\n      robot_b:\n        motion:\n'
                      '          kind: waypoints\n          waypoints_csv: path.csv\n')
    config, waypoints = load_field_config(
        load_params([FIELD, params], QUIET), [str(FIELD), str(params)])
    assert waypoints[0] is None and waypoints[1].shape == (2, 4)
    world = FieldWorld(config, runs=2, waypoints=waypoints)
    world.reset()
    for _ in range(50):   # 5 s: B at (5, 0.5, 0)
        world.step([RobotAction(np.zeros((2, 2)), np.zeros((2, 0)), np.zeros((2, 2)))] * 2)
    np.testing.assert_allclose(world.truths[0].distance_m, math.hypot(5.0, 0.5), rtol=1e-12)
    np.testing.assert_allclose(world.truths[0].los_az_el_rad[:, 0], math.atan2(0.5, 5.0),
                               rtol=1e-12)
    (tmp_path / 'bad.csv').write_text('0,1,2\n')
    params.write_text(params.read_text().replace('path.csv', 'bad.csv'))
    with pytest.raises(ValueError, match='4 or 7 numeric columns'):
        load_field_config(load_params([FIELD, params]), [str(FIELD), str(params)])


def test_ou_sway_has_its_stationary_spread():
    """The OU sway's std over many runs equals the configured std (χ² bounds, 1e-5)."""
    std = 0.05
    config = field_config(**QUIET, **STATIC_B, **{
        'field.robot_b.motion.sway.ou_std_m': [0.0, std, 0.0],
        'field.robot_b.motion.sway.ou_time_constant_s': 0.5})
    runs = 4000
    world = FieldWorld(config, runs=runs)
    world.reset()
    for _ in range(10):
        world.step([RobotAction(np.zeros((runs, 2)), np.zeros((runs, 0)),
                                np.zeros((runs, 2)))] * 2)
    lateral = world.truths[0].los_az_el_rad[:, 0] * 5.0      # small angles: y offset / d
    ratio = (runs - 1) * np.var(lateral, ddof=1) / std ** 2
    assert stats.chi2.ppf(0.5e-5, runs - 1) <= ratio * (1 - 1e-3) and \
        ratio * (1 + 1e-3) <= stats.chi2.isf(0.5e-5, runs - 1)


def test_anchor_agents_in_the_tan_world_match_their_simulation():
    """tan.yaml is the anchor's simulation: their agents on their start draws give the same
    mean net error (last 20 %) in this world as in the driver of their model (benchmarks/
    anchor_reference.py), within the two runs' Monte Carlo error (z false-alarm 1e-5)."""
    import importlib.util

    from uwoc_ros.core.control.anchor import AnchorAgent, AnchorConfig

    spec = importlib.util.spec_from_file_location(
        'anchor_reference', ROOT / 'benchmarks' / 'anchor_reference.py')
    reference = sys.modules.setdefault('anchor_reference', importlib.util.module_from_spec(spec))
    if not hasattr(reference, 'sweep'):
        spec.loader.exec_module(reference)
    runs = 150
    theta = np.random.default_rng(2021).uniform(0.0, 360.0, size=(2, runs))
    for scale in (1.0, 1.6):                              # 2.30 m and 3.68 m
        theirs = reference.sweep('distance', np.array([scale]), runs, theta, 300, 10.0,
                                 'published', 2021, False)['anchor EKF'].net_angle_deg
        positions, angles = reference.initial_pointing(np.full(runs, scale), theta, 10.0,
                                                       'published')
        config = field_config(TAN, **{
            'field.robot_a.motion.position_m': positions[0, 0].tolist(),
            'field.robot_b.motion.position_m': positions[1, 0].tolist(),
            'field.robot_a.motion.attitude_rpy_rad': [0.0, 0.0, 0.0],
            'field.robot_b.motion.attitude_rpy_rad': [0.0, 0.0, 0.0]})
        record = run_field(config, [AnchorAgent(AnchorConfig(scan_slot=0)),
                                    AnchorAgent(AnchorConfig(scan_slot=1))], range(runs),
                           initial_gimbal_rad=(angles[0], angles[1]))
        ours = np.degrees(record.pointing_error_rad[241:].mean(axis=(0, 1)))  # last 60 of 300
        spread = math.sqrt(ours.var(ddof=1) / runs + theirs.var(ddof=1) / runs)
        assert abs(ours.mean() - theirs.mean()) <= Z_1E5 * spread + 1e-3, (scale, ours.mean(),
                                                                           theirs.mean())


def test_a_late_lock_counts_unavailable_from_the_deadline():
    config = field_config()
    scoring = dataclasses.replace(config.scoring, lock_deadline_s=3.0)
    errors = np.full((51, 1), 25.0)
    errors[40:, 0] = 0.5                   # locks at t = 4.0 s, after the 3.0 s deadline
    delivered = np.ones((51, 2, 1), bool)  # the bits always arrive
    scores = score_field(_synthetic_record(errors, delivered), scoring)
    assert acquisition_samples(_synthetic_record(errors, delivered), scoring).tolist() == [40]
    # after lock = t >= 3.0 s: samples 30..50 (21), of which 30..39 (10) before the lock
    assert scores['availability_both_after_lock'] == pytest.approx(11 / 21)
    assert scores['outage_both_longest_s'] == pytest.approx(1.0)
