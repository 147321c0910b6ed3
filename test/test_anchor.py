"""The anchor baseline (issue 15 item 6): EKF, scan, gate, alternation, extremum seeking."""

import importlib.util
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uwoc_ros.core.control import gimbal_frames
from uwoc_ros.core.control.anchor import (
    AnchorAgent,
    AnchorConfig,
    AnchorScanSchedule,
    adaptive_scan_radius_deg,
    innovation_gate,
)
from uwoc_ros.core.control.extremum_seeking import (
    ExtremumSeekingAgent,
    ExtremumSeekingConfig,
    dither_offset,
    perturb_and_observe_step,
)
from uwoc_ros.core.control.gimbal_frames import (
    angle_between,
    boresight,
    centre_from_pointing,
    offset_angles,
    offset_direction,
)
from uwoc_ros.core.estimation.anchor_ekf import AnchorEkf, AnchorEkfConfig, anchor_measurement
from uwoc_ros.core.world.geometry import boresight_body
from uwoc_ros.core.world.robot_io import RobotObservation

ROOT = Path(__file__).resolve().parents[1]
DEG = math.pi / 180.0


def _reference_module():
    """benchmarks/anchor_reference.py (their simulation's driver), imported by path."""
    spec = importlib.util.spec_from_file_location('anchor_reference',
                                                  ROOT / 'benchmarks' / 'anchor_reference.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault('anchor_reference', module)
    spec.loader.exec_module(module)
    return module


def _observation(y, encoder, step=0):
    runs = len(y)
    return RobotObservation(step=step, time_s=0.5 * step, vd_v=np.asarray(y, dtype=float),
                            encoder_rad=np.asarray(encoder, dtype=float),
                            gyro_rad_per_s=np.zeros((runs, 3)), rx_message=np.zeros((runs, 0)),
                            rx_valid=np.ones(runs, dtype=bool))


# --- the EKF ---------------------------------------------------------------------------------

def test_full_update_matches_a_hand_worked_step():
    # x = [1 V, 0, 0], P0 = diag(10, 900, 900), scan offset 4 deg in azimuth, y = 0.9 V.
    # By hand, in degrees: psi = 4, g = exp(-(4/15)^2), C = [g, 2 * 4 g / 15^2, 0] (V/deg);
    # P_prior = P0 + diag(10, 900, 900); S = C P_prior C' + 1; K = P_prior C' / S.
    g = math.exp(-(4.0 / 15.0) ** 2)
    c2 = 2.0 * 4.0 * g / 225.0
    s = 20.0 * g * g + 1800.0 * c2 * c2 + 1.0
    k1, k2 = 20.0 * g / s, 1800.0 * c2 / s
    y = 0.9
    ekf = AnchorEkf()
    ekf.reset(2)
    ekf.x[:, 0] = 1.0
    y_hat, innovation = ekf.full_update(np.full(2, y), np.array([[4 * DEG, 0.0]] * 2),
                                        np.zeros((2, 2)))
    assert y_hat == pytest.approx([g, g], rel=1e-12)
    assert innovation == pytest.approx([y - g] * 2, rel=1e-12)
    assert ekf.x[0, 0] == pytest.approx(1.0 + k1 * (y - g), rel=1e-12)
    assert np.degrees(ekf.x[0, 1]) == pytest.approx(k2 * (y - g), rel=1e-10)
    assert ekf.x[0, 2] == 0.0
    P_deg = ekf.P[0] / np.outer([1, DEG, DEG], [1, DEG, DEG])
    assert P_deg[0, 0] == pytest.approx(20.0 - k1 * 20.0 * g, rel=1e-12)
    assert P_deg[1, 1] == pytest.approx(1800.0 - k2 * 1800.0 * c2, rel=1e-10)
    assert P_deg[0, 1] == pytest.approx(-k1 * 1800.0 * c2, rel=1e-10)
    assert P_deg[2, 2] == pytest.approx(1800.0, rel=1e-12)


def test_full_update_predicts_with_the_applied_rotation_and_clamps_the_gain():
    ekf = AnchorEkf()
    ekf.reset(1)
    ekf.x[0] = [0.5, 2 * DEG, -1 * DEG]
    applied = np.array([[1.5 * DEG, -0.5 * DEG]])
    x_prior = np.array([[0.5, 0.5 * DEG, -0.5 * DEG]])
    y_hat_expected, _ = anchor_measurement(x_prior, np.zeros((1, 2)), 15 * DEG)
    y_hat, _ = ekf.full_update(np.array([-5.0]), np.zeros((1, 2)), applied)
    assert y_hat == pytest.approx(y_hat_expected, rel=1e-12)
    assert ekf.x[0, 0] == 0.0                       # a planted negative voltage: x1 >= 0


def test_gain_only_update_is_the_scalar_filter_on_x1():
    g = math.exp(-(3.0 / 15.0) ** 2)
    k1 = 20.0 * g / (20.0 * g * g + 1.0)
    ekf = AnchorEkf()
    ekf.reset(1)
    ekf.x[0] = [1.0, 0.3 * DEG, 0.2 * DEG]
    P_before = ekf.P.copy()
    ekf.gain_update(np.array([0.7]), np.array([[0.3 * DEG, 3.2 * DEG]]), np.zeros((1, 2)))
    assert ekf.x[0, 0] == pytest.approx(1.0 + k1 * (0.7 - g), rel=1e-9)
    assert ekf.x[0, 1:] == pytest.approx([0.3 * DEG, 0.2 * DEG], abs=0.0)
    assert ekf.P[0, 0, 0] == pytest.approx((1.0 - k1 * g) * 20.0, rel=1e-9)
    assert np.array_equal(ekf.P[0, 1:, 1:], P_before[0, 1:, 1:])


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(4)
    runs = 200
    state = np.column_stack((rng.uniform(0.1, 3.0, runs), rng.uniform(-12, 12, (runs, 2)) * DEG))
    offset = rng.uniform(-5, 5, (runs, 2)) * DEG
    _, C = anchor_measurement(state, offset, 15 * DEG)
    h = 1e-7
    for i in range(3):
        step = np.zeros(3)
        step[i] = h
        plus, _ = anchor_measurement(state + step, offset, 15 * DEG)
        minus, _ = anchor_measurement(state - step, offset, 15 * DEG)
        np.testing.assert_allclose(C[:, i], (plus - minus) / (2 * h), rtol=1e-5, atol=1e-9)
    _, C0 = anchor_measurement(np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 2)), 15 * DEG)
    assert C0[0] == pytest.approx([1.0, 0.0, 0.0])  # on the peak: the limit [g, 0, 0]


def test_ekf_tuning_is_theirs_in_si():
    cfg = AnchorEkfConfig()
    assert np.degrees(np.sqrt(cfg.process_noise_diag[1])) == pytest.approx(30.0)  # 900 deg^2
    assert cfg.process_noise_diag[0] == pytest.approx(10.0)
    assert cfg.measurement_noise_var_v2 == 1.0
    with pytest.raises(ValueError, match='receiver_width_rad'):
        AnchorEkfConfig(receiver_width_rad=0.0)


# --- scan radius, gate, schedule -------------------------------------------------------------

@pytest.mark.parametrize('mean_deg2, radius', [
    (0.0, 2), (13_999.0, 2), (20_999.0, 2), (21_000.0, 3), (34_999.0, 4), (35_000.0, 5),
    (1e9, 5), (float('nan'), 5)])
def test_scan_radius_rule(mean_deg2, radius):
    assert adaptive_scan_radius_deg(np.array([mean_deg2]))[0] == radius


def test_scan_radius_rule_rejects_bad_bounds():
    with pytest.raises(ValueError, match='divisor'):
        adaptive_scan_radius_deg(np.zeros(1), divisor_deg2=0.0)


def test_innovation_gate():
    # a lone deep fade (|y - y_hat| / y > 0.9) closes the gate; a lone 3x surge (2/3) does not
    rel = np.array([[0.1, 0.2, 0.3], [0.3, 0.3, 0.3], [0.0, 0.0, 0.85], [0.0, 0.0, 0.95],
                    [0.0, np.inf, 0.0], [0.0, np.nan, 0.0], [0.0, 0.0, 2 / 3]])
    assert innovation_gate(rel, 0.3).tolist() == [True, False, True, False, False, False, True]


def _phases(slot, iterations):
    """(active, scanning) flags in force at each iteration 1..N."""
    schedule = AnchorScanSchedule(8, slot)
    flags = []
    for _ in range(iterations):
        flags.append((schedule.active, schedule.scanning))
        schedule.advance()
    return np.array(flags)


def test_alternation_schedule():
    rover, elevator = _phases(0, 400), _phases(1, 400)
    scans_r = rover[:, 0] & rover[:, 1]
    scans_e = elevator[:, 0] & elevator[:, 1]
    iterations = np.arange(1, 401)
    # their sequence: the rover scans at iterations 3..9, the elevator at 11..17, and so on
    assert iterations[scans_r][:7].tolist() == list(range(3, 10))
    assert iterations[scans_e][:7].tolist() == list(range(11, 18))
    assert not np.any(scans_r & scans_e)
    # while one scans, the other runs its gain-only update (inactive)
    assert not np.any(scans_r & elevator[:, 0]) and not np.any(scans_e & rover[:, 0])
    for scans in (scans_r, scans_e):
        per_cycle = scans[16:16 * 24].reshape(-1, 16).sum(axis=1)
        assert np.all(per_cycle == 7)
    # 9 full updates in every 16 iterations once started
    assert np.all(rover[16:16 * 24, 0].reshape(-1, 16).sum(axis=1) == 9)


def test_scan_points_step_45_degrees_around_the_circle():
    agent = AnchorAgent(AnchorConfig(scan_slot=0))
    agent.reset(1)
    offsets = []
    for n in range(1, 12):
        action = agent.step(_observation([0.5], [[0.0, 0.0]], n - 1))
        offsets.append(np.degrees(agent.offset_rad[0]).copy())
        assert action.scan_offset_rad.shape == (1, 2)
    offsets = np.array(offsets)
    # after iteration 2 the rover's counter is 1: psi = 0, 45, ..., 270 deg at radius 4 deg
    scan = offsets[1:8]
    angles = np.degrees(np.arctan2(scan[:, 1], scan[:, 0])) % 360
    assert np.allclose(np.hypot(scan[:, 0], scan[:, 1]), 4.0)
    assert np.allclose(angles, np.arange(0, 315, 45))
    assert np.allclose(offsets[8:], 0.0)


def test_radius_follows_the_covariance_after_warm_up():
    agent = AnchorAgent(AnchorConfig(scan_slot=0))
    agent.reset(3)
    radii = []
    lambdas = []
    for n in range(1, 42):
        agent.step(_observation([0.5, 0.05, 0.0], np.zeros((3, 2)), n - 1))
        lambdas.append(agent.ekf.angle_lambda_max() / DEG ** 2)
        radii.append(np.degrees(agent.scan_radius_rad).copy())
    radii = np.array(radii)
    # the rover's counter reaches 9 after iterations 10, 26, 42; the rule is skipped at 10
    # (warm-up) and at 26 averages lambda_max of iterations 19..26 (its scan circle and c = 8)
    expected = adaptive_scan_radius_deg(np.mean(lambdas[18:26], axis=0))
    assert np.allclose(radii[1:8], 4.0) and np.allclose(radii[17:24], 4.0)
    assert np.allclose(radii[33:40], expected[None, :])
    assert not np.allclose(expected, 4.0)
    assert set(np.unique(radii)) <= {0.0, 2.0, 3.0, 4.0, 5.0}


def test_gate_blocks_a_planted_outlier():
    ref = _reference_module()
    runs = 8
    theta = np.random.default_rng(0).uniform(0, 360, (2, runs))
    positions, angles = ref.initial_pointing(np.ones(runs), theta, 10.0, 'uniform')
    world = ref.TheirWorld(ref.TheirModel(), positions, angles, np.zeros_like(positions),
                           np.random.default_rng(1))
    agents = ref.anchor_pair()
    for agent in agents:
        agent.reset(runs)
    rover = agents[0]
    for step in range(16 * 12 + 4):                  # into a rover scan, lock established
        observations, _, _ = world.sense(step)
        actions = [a.step(o) for a, o in zip(agents, observations)]
        world.actuate(np.stack([a.gimbal_command for a in actions]))
    assert rover.schedule.active and rover.schedule.scanning
    assert rover.gate_open.all()
    centre = rover.centre_rad.copy()
    observations, _, _ = world.sense(0)
    fade = observations[0]
    fade.vd_v = fade.vd_v * 0.1                      # a deep fade: |y - y_hat| / y = 9
    rover.step(fade)
    assert not rover.gate_open.any()
    assert np.array_equal(rover.applied_rad, np.zeros((runs, 2)))
    np.testing.assert_allclose(rover.centre_rad, centre, atol=1e-15)


def test_agent_rejects_bad_input():
    agent = AnchorAgent()
    agent.reset(2)
    with pytest.raises(ValueError, match='vd_v of shape'):
        agent.step(_observation([0.5, 0.5, 0.5], np.zeros((3, 2))))
    with pytest.raises(ValueError, match='scan_slot'):
        AnchorConfig(scan_slot=2)
    with pytest.raises(ValueError, match='scan_step_deg'):
        AnchorConfig(scan_step_deg=50.0)


# --- gimbal frames ---------------------------------------------------------------------------

def test_offsets_in_the_centre_frame_round_trip():
    rng = np.random.default_rng(2)
    runs = 500
    centre = np.column_stack((rng.uniform(-math.pi, math.pi, runs),
                              rng.uniform(-1.2, 1.2, runs)))
    offset = rng.uniform(-10, 10, (runs, 2)) * DEG
    pointing = offset_angles(centre, offset)
    np.testing.assert_allclose(centre_from_pointing(pointing, offset), centre, atol=1e-12)
    # a rotation: the angle to the centre is the offset's own angle from its frame's x axis
    np.testing.assert_allclose(angle_between(boresight(pointing), boresight(centre)),
                               angle_between(boresight(offset), np.array([1.0, 0.0, 0.0])),
                               atol=1e-12)
    np.testing.assert_allclose(offset_direction(centre, np.zeros((runs, 2))), boresight(centre),
                               atol=1e-15)


# --- extremum seeking ------------------------------------------------------------------------

def test_perturb_and_observe_climbs_a_known_quadratic():
    # y(c + s) = y0 + grad . s - s' H s / 2 around the centre c; with the mean over a full
    # 4-point dither cycle removed, sum_n K y~_n s_n = K (N A^2 / 2) grad exactly (the
    # quadratic's third moments vanish on 4 equally spaced points).
    grad = np.array([0.8, -0.3])
    H = np.array([[2.0, 0.4], [0.4, 1.0]])
    amplitude, gain = 3 * DEG, 5.0
    offsets = np.array([dither_offset(k * math.pi / 2, amplitude, 1)[0] for k in range(4)])
    y = 1.0 + offsets @ grad - 0.5 * np.einsum('ni,ij,nj->n', offsets, H, offsets)
    steps = [perturb_and_observe_step(np.array([v - y.mean()]), s[None, :], gain)[0]
             for v, s in zip(y, offsets)]
    np.testing.assert_allclose(np.sum(steps, axis=0), gain * 4 * amplitude ** 2 / 2 * grad,
                               rtol=1e-12)


def test_extremum_seeking_agent_converges_on_a_quadratic_peak():
    peak = np.array([[2.0 * DEG, -1.5 * DEG]])
    width = 10 * DEG
    agent = ExtremumSeekingAgent(ExtremumSeekingConfig(dither_step_rad=math.pi / 2))
    agent.reset(1)
    pointing = np.zeros((1, 2))
    centres = []
    for n in range(120):
        error = angle_between(boresight(pointing), boresight(peak))
        y = 1.0 - (error / width) ** 2                          # a quadratic peak of 1 V
        action = agent.step(_observation(y, pointing, n))
        pointing = action.gimbal_command
        centres.append(angle_between(boresight(agent.centre_rad), boresight(peak))[0])
    # averaged dynamics: c <- c - K A^2 (c - peak) / w^2 per iteration (contraction 0.45)
    assert centres[-1] < 0.05 * centres[0]
    assert np.degrees(centres[-1]) < 0.2


# --- a short reference run -------------------------------------------------------------------

def test_agents_reduce_a_10_degree_offset_in_their_simulation():
    ref = _reference_module()
    runs, iterations = 64, 300
    theta = np.random.default_rng(11).uniform(0, 360, (2, runs))
    positions, angles = ref.initial_pointing(np.ones(runs), theta, 10.0, 'uniform')
    world = ref.TheirWorld(ref.TheirModel(), positions, angles, np.zeros_like(positions),
                           np.random.default_rng(12))
    start = np.degrees(world.sense(0)[1])
    # rotz(10 cos t) roty(10 sin t): acos(cos(10 cos t) cos(10 sin t)), within 0.013 of 10 deg
    beta, alpha = 10 * np.cos(np.radians(theta)), 10 * np.sin(np.radians(theta))
    expected = np.degrees(np.arccos(np.cos(np.radians(beta)) * np.cos(np.radians(alpha))))
    np.testing.assert_allclose(start, expected, atol=1e-9)
    result = ref.run_batch(ref.anchor_pair(), world, iterations, 'test', progress=False)
    cfg = AnchorConfig()
    scan_fraction = 7 / 16                     # each robot scans 7 of every 16 iterations
    # the scan centre ends within 10 % of the initial offset in every run ...
    assert result.centre_error_deg.max() < 1.0
    # ... and the error, which counts the scan at r in [2, 5] deg, lies between the scan's
    # floor and its ceiling given that centre error
    centre = result.centre_error_deg.max()
    assert result.net_angle_deg.mean() > scan_fraction * (cfg.radius_min_deg - centre)
    assert result.net_angle_deg.mean() < scan_fraction * cfg.radius_max_deg + centre


def test_published_draws_give_one_robot_a_pure_elevation_offset():
    ref = _reference_module()
    theta = np.array([[30.0, 200.0], [10.0, 300.0]])
    _, angles = ref.initial_pointing(np.ones(2), theta, 10.0, 'published')
    rover = np.degrees(angles[0])
    assert np.allclose(np.abs(np.cos(angles[0, :, 0])), 1.0)       # faces the other robot
    expected = -10.0 * (np.cos(np.radians(theta[0])) + np.sin(np.radians(theta[0])))
    np.testing.assert_allclose(rover[:, 1], expected, atol=1e-12)


def test_anchor_modules_import_no_ros():
    code = ('import sys\n'
            'import uwoc_ros.core.control.anchor, uwoc_ros.core.control.extremum_seeking\n'
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'std_msgs')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert out.stdout.strip() == '[]'


def test_non_finite_samples_are_counted_and_only_predict():
    agent = AnchorAgent(AnchorConfig(scan_slot=0))
    agent.reset(3)
    for n in range(1, 5):                           # into the rover's first scan
        agent.step(_observation([0.5, 0.5, 0.5], np.zeros((3, 2)), n - 1))
    x_before, P_before = agent.ekf.x.copy(), agent.ekf.P.copy()
    applied = agent.applied_rad.copy()
    action = agent.step(_observation([0.5, np.nan, np.inf], np.zeros((3, 2)), 4))
    assert agent.rejected_samples.tolist() == [0, 1, 1]
    assert np.all(np.isfinite(agent.ekf.x)) and np.all(np.isfinite(action.gimbal_command))
    assert not agent.gate_open[1:].any()
    # the rejected runs only predicted: x = x - [0, u], P = P + Q
    np.testing.assert_allclose(agent.ekf.x[1:, 1:], x_before[1:, 1:] - applied[1:], atol=1e-15)
    np.testing.assert_allclose(agent.ekf.P[1:], P_before[1:]
                               + np.diag(agent.config.ekf.process_noise_diag), rtol=1e-12)
    es = ExtremumSeekingAgent()
    es.reset(2)
    es.step(_observation([0.5, 0.5], np.zeros((2, 2))))
    centre = es.centre_rad.copy()
    es.step(_observation([0.6, np.nan], np.zeros((2, 2)), 1))
    assert es.rejected_samples.tolist() == [0, 1]
    np.testing.assert_allclose(es.centre_rad[1], centre[1], atol=1e-15)
    assert not np.allclose(es.centre_rad[0], centre[0])


def test_angle_trig_memo_returns_what_computing_again_would():
    """The angles' cos/sin kept by bits (gimbal_frames.angle_trig): every call of
    offset_direction, centre_frame_angles and boresight equals the formulas without the memo
    (boresight: the world's boresight_body), bit for bit, through hits, misses, more arrays
    than it keeps, in-place changes, -0.0 and NaN."""
    rng = np.random.default_rng(8)

    def plain_direction(centre, offset):
        cp, sp = np.cos(centre[:, 0]), np.sin(centre[:, 0])
        ct, st = np.cos(centre[:, 1]), np.sin(centre[:, 1])
        ce = np.cos(offset[:, 1])
        forward, left = ce * np.cos(offset[:, 0]), ce * np.sin(offset[:, 0])
        up = np.sin(offset[:, 1])
        along = forward * ct - up * st
        return np.stack((along * cp - left * sp, along * sp + left * cp, forward * st + up * ct),
                        axis=-1)

    centres = [rng.uniform(-3.0, 3.0, (50, 2)) for _ in range(6)]
    centres[0][:3] = [[0.0, -0.0], [-0.0, 0.0], [np.nan, 1.0]]
    offset = rng.uniform(-0.1, 0.1, (50, 2))
    direction = rng.normal(size=(50, 3))
    for k in range(40):
        centre = centres[k % len(centres) if k < 20 else k % 3]
        if k % 7 == 3:
            centre[k % 50, 1] += 1e-3                    # the same array, changed in place
        assert np.array_equal(gimbal_frames.offset_direction(centre, offset),
                              plain_direction(centre, offset), equal_nan=True)
        expected = centre_frame_angles_plain(centre, direction)
        assert np.array_equal(gimbal_frames.centre_frame_angles(centre, direction), expected,
                              equal_nan=True)
        for angles in (centre, offset):
            assert np.array_equal(gimbal_frames.boresight(angles), boresight_body(angles),
                                  equal_nan=True)
        if k % 5 == 0:
            offset = rng.uniform(-0.1, 0.1, (50, 2))
    trig = gimbal_frames.angle_trig(centres[1])
    assert all(not t.flags.writeable for t in trig)
    single = centres[1].astype(np.float32)              # other dtypes: as they come
    assert gimbal_frames.angle_trig(single)[0].dtype == np.float32


def centre_frame_angles_plain(centre, direction):
    cp, sp = np.cos(centre[:, 0]), np.sin(centre[:, 0])
    ct, st = np.cos(centre[:, 1]), np.sin(centre[:, 1])
    x, y, z = direction[:, 0], direction[:, 1], direction[:, 2]
    forward = ct * (cp * x + sp * y) + st * z
    left = -sp * x + cp * y
    up = -st * (cp * x + sp * y) + ct * z
    return np.stack((np.arctan2(left, forward), np.arctan2(up, np.hypot(forward, left))),
                    axis=-1)
