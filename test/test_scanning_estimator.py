"""Our 2-axis scanning estimator: filter equations, scan and radius, gating, CRLB, a short run."""

import math

import numpy as np
import pytest

from uwoc_ros.core.control.gimbal_frames import (
    angle_between,
    boresight,
    centre_frame_angles,
    offset_angles,
    offset_direction,
)
from uwoc_ros.core.control.scanning_agent import (
    SEARCHING,
    TRACKING,
    ScanningAgent,
    ScanningAgentConfig,
)
from uwoc_ros.core.estimation.field_ekf import (
    ScanningEkf,
    ScanningEkfConfig,
    log_signal_model,
)
from uwoc_ros.core.estimation.pcrb import (
    joint_angle_bound_rad,
    joint_information,
    nis_band,
    observability_condition,
    own_angle_bound_rad,
    sample_information,
)
from uwoc_ros.core.estimation.scan_patterns import (
    adaptive_scan_radius,
    circular_scan_offset,
    spiral_search_offset,
)
from uwoc_ros.core.world.robot_io import RobotObservation

CFG = ScanningEkfConfig()
WR = CFG.receiver_width_rad
WT = CFG.led_width_rad
SIGMA = CFG.noise_std_v


def _ekf_at(theta, p_diag):
    ekf = ScanningEkf(CFG)
    ekf.reset(np.array([math.exp(theta)]))
    ekf.P[0] = np.diag(p_diag)
    return ekf


def test_update_matches_a_hand_worked_kalman_step():
    # prior: theta = ln 0.5, e = f = 0, P diagonal; own scan s = (0.01, 0), other's (0, 0.02)
    p_diag = [0.04, 1e-4, 2e-4, 1e-8, 1e-8, 3e-4, 5e-4, 0.04]
    ekf = _ekf_at(math.log(0.5), p_diag)
    s, s2, y = np.array([[0.01, 0.0]]), np.array([[0.0, 0.02]]), 0.49
    ekf.update(np.array([y]), s, s2)
    # by hand: H = [1, 2 s_az / wr^2, 0, 0, 0, 0, 2 s2_el / wt^2], z_hat = theta - |s|^2/wr^2
    # - |s2|^2/wt^2, R = (sigma / y)^2, S = sum_i H_i^2 P_ii + R, K_i = P_ii H_i / S
    h = np.array([1.0, 0.02 / WR ** 2, 0, 0, 0, 0, 0.04 / WT ** 2, 0])
    z_hat = math.log(0.5) - 1e-4 / WR ** 2 - 4e-4 / WT ** 2
    r = (SIGMA / y) ** 2
    s_var = float(np.sum(h ** 2 * p_diag)) + r
    k = np.array(p_diag) * h / s_var
    x_expected = np.array([math.log(0.5), 0, 0, 0, 0, 0, 0, math.log(0.5)]) + k * (
        math.log(y) - z_hat)
    np.testing.assert_allclose(ekf.x[0], x_expected, rtol=1e-12, atol=1e-15)
    p_expected = np.diag(p_diag) - np.outer(k, k) * s_var
    np.testing.assert_allclose(ekf.P[0], p_expected, rtol=1e-10, atol=1e-18)
    assert ekf.nis[0] == pytest.approx((math.log(y) - z_hat) ** 2 / s_var, rel=1e-12)
    assert ekf.gated[0] == 0


def test_predict_moves_the_centres_exactly_in_the_small_angle_model():
    p_diag = [0.01, 1e-4, 1e-4, 1e-6, 2e-6, 1e-4, 1e-4, 0.01]
    ekf = _ekf_at(-1.0, p_diag)
    ekf.x[0, 1:7] = [0.02, -0.01, 0.001, -0.002, 0.005, 0.01]
    ekf.x[0, 7] = -1.1
    u, u2 = np.array([[0.015, -0.004]]), np.array([[0.003, 0.006]])
    e0, f0 = np.array([0.02, -0.01]), np.array([0.005, 0.01])
    log_gain = -1.0 + e0 @ e0 / WR ** 2 + f0 @ f0 / WT ** 2
    ekf.predict(u, u2, np.array([True]))
    T = CFG.sample_period_s
    e = e0 + T * np.array([0.001, -0.002]) - u[0]
    f = f0 - u2[0]
    np.testing.assert_allclose(ekf.x[0, 1:3], e)
    np.testing.assert_allclose(ekf.x[0, 3:5], [0.001, -0.002])
    np.testing.assert_allclose(ekf.x[0, 5:7], f)
    # theta is ln of the signal at the centres: ln K - |e|^2 / wr^2 - |f|^2 / wt^2, K unchanged,
    # less the second-order term of the mean, T^2 tr(P_ww) / wr^2 here (P_ew = 0)
    expected = log_gain - e @ e / WR ** 2 - f @ f / WT ** 2 - T ** 2 * 3e-6 / WR ** 2
    assert ekf.x[0, 0] == pytest.approx(expected, rel=1e-12)
    # the covariance: F P F^T + Q with F the Jacobian of the mean (finite differences)
    ekf2 = _ekf_at(-1.0, p_diag)
    x0 = np.r_[-1.0, e0, 0.001, -0.002, f0, -1.1]
    jac = np.zeros((8, 8))
    for i in range(8):
        means = []
        for sign in (1.0, -1.0):
            probe = _ekf_at(-1.0, [0.0] * 8)
            probe.x[0] = x0 + sign * 1e-7 * np.eye(8)[i]
            probe.predict(u, u2, np.array([True]))
            means.append(probe.x[0].copy())
        jac[:, i] = (means[0] - means[1]) / 2e-7
    ekf2.x[0] = x0
    ekf2.predict(u, u2, np.array([True]))
    q = np.diag([CFG.log_gain_process_std ** 2, 0, 0, 0, 0, CFG.other_angle_process_std_rad ** 2,
                 CFG.other_angle_process_std_rad ** 2, CFG.log_gain_process_std ** 2])
    np.testing.assert_allclose(ekf2.P[0], jac @ np.diag(p_diag) @ jac.T + q, rtol=1e-6,
                               atol=1e-14)


def test_circular_scan_points_and_orthogonal_slots():
    r = np.array([0.01, 0.02])
    pts = np.stack([circular_scan_offset(k, r, 8, 1) for k in range(8)])
    np.testing.assert_allclose(np.hypot(pts[..., 0], pts[..., 1]), np.broadcast_to(r, (8, 2)))
    np.testing.assert_allclose(pts[1, 0], r[0] * np.array([math.cos(math.pi / 4),
                                                           math.sin(math.pi / 4)]))
    other = np.stack([circular_scan_offset(k, r, 8, 3) for k in range(8)])
    # every point of the circle is visited once by harmonic 3 as well
    angles = np.sort(np.round(np.degrees(np.arctan2(other[:, 0, 1], other[:, 0, 0])) % 360))
    np.testing.assert_allclose(angles, np.arange(0, 360, 45))
    # the two slots' regressors are orthogonal over one period, and each has zero mean
    a, b = pts[:, 0, :], other[:, 0, :]
    np.testing.assert_allclose(a.T @ b, 0.0, atol=1e-15)
    np.testing.assert_allclose(a.sum(axis=0), 0.0, atol=1e-15)
    with pytest.raises(ValueError, match='harmonic'):
        circular_scan_offset(0, r, 8, 2)


def test_adaptive_radius_follows_uncertainty_and_link_margin():
    kw = dict(std_factor=1.0, min_rad=0.004, max_rad=0.05, resolution_rad=0.026,
              required_signal_v=0.0)
    std = np.array([0.5, 0.01, 0.0, 0.0])
    gain = np.array([0.5, 0.5, 0.5, 0.05])
    r = adaptive_scan_radius(std, gain, SIGMA, WR, **kw)
    assert r[0] == 0.05                      # uncertain: largest scan
    assert r[1] == pytest.approx(0.01)       # follows the std
    assert r[2] == 0.004                     # locked, strong link: the smallest
    assert r[3] == pytest.approx(WR ** 2 * SIGMA / (2 * 0.026 * 0.05))   # weak link: wider
    # a BER target: the scan never takes an aligned link under the required signal
    kw['required_signal_v'] = 0.49
    capped = adaptive_scan_radius(std, gain, SIGMA, WR, **kw)
    assert capped[0] == pytest.approx(WR * math.sqrt(math.log(0.5 / 0.49)))
    assert math.exp(-(capped[0] / WR) ** 2) * 0.5 == pytest.approx(0.49)
    with pytest.raises(ValueError, match='min_rad'):
        adaptive_scan_radius(std, gain, SIGMA, WR, **{**kw, 'min_rad': 0.1})


def test_adaptive_radius_drops_to_its_floor_once_locked():
    """lock_std_rad: a large scan (std_factor 20) until the std falls under it, then the
    smallest; 0 keeps the plain rule."""
    kw = dict(std_factor=20.0, min_rad=0.002, max_rad=0.07, resolution_rad=0.026,
              required_signal_v=0.0)
    std = np.array([0.01, 0.006, 0.004])
    gain = np.full(3, 0.5)
    plain = adaptive_scan_radius(std, gain, SIGMA, WR, **kw)
    np.testing.assert_allclose(plain, [0.07, 0.07, 0.07])          # 20 std > max
    locked = adaptive_scan_radius(std, gain, SIGMA, WR, lock_std_rad=0.005, **kw)
    np.testing.assert_allclose(locked, [0.07, 0.07, 0.002])
    with pytest.raises(ValueError, match='lock_std_rad'):
        adaptive_scan_radius(std, gain, SIGMA, WR, lock_std_rad=-1.0, **kw)


def test_spiral_search_stays_within_limits_and_widens():
    steps = np.arange(400)
    pts = spiral_search_offset(steps, 0.14, 0.07, 0.7)
    rho = np.hypot(pts[:, 0], pts[:, 1])
    assert rho.max() <= 0.7 + 1e-12
    first_wrap = int(np.argmax(np.diff(rho) < 0))
    assert np.all(np.diff(rho[:first_wrap + 1]) > 0)       # widening until the restart
    assert rho[first_wrap] > 0.6
    gaps = np.hypot(*np.diff(pts[:first_wrap + 1], axis=0).T)
    assert gaps[5:].max() <= 0.07 * 1.2                       # about one step per sample


def test_gate_down_weights_a_planted_outlier():
    p_diag = [1e-4, 1e-6, 1e-6, 1e-12, 1e-12, 1e-6, 1e-6, 1e-4]
    s = np.array([[0.005, 0.0]])
    z0 = np.zeros((1, 2))
    clean, planted = _ekf_at(math.log(0.5), p_diag), _ekf_at(math.log(0.5), p_diag)
    z_hat, _ = log_signal_model(np.array([math.log(0.5)]), z0, s, z0, z0, WR, WT)
    y_model = math.exp(z_hat[0])
    clean.update(np.array([y_model + SIGMA]), s, z0)
    assert clean.gated[0] == 0
    ungated = ScanningEkf(ScanningEkfConfig(gate_nis=1e12))
    ungated.reset(np.array([0.5]))
    ungated.P[0] = np.diag(p_diag)
    planted.update(np.array([3.0 * y_model]), s, z0)        # a 3x surge: an outlier
    ungated.update(np.array([3.0 * y_model]), s, z0)
    assert planted.gated[0] == 1
    assert planted.nis[0] > CFG.gate_nis                     # the raw NIS is kept
    start = np.r_[math.log(0.5), np.zeros(6), math.log(0.5)]
    moved = np.abs(planted.x[0] - start)
    moved_ungated = np.abs(ungated.x[0] - start)
    ratio = math.sqrt(CFG.gate_nis / ungated.nis[0])
    # down-weighted to NIS = gate: the step shrinks by at least sqrt(gate / NIS)
    assert np.all(moved <= moved_ungated * ratio * (1 + 1e-9) + 1e-18)
    assert moved[0] > 0


def test_crlb_information_matches_finite_difference_fisher_of_the_exact_world():
    rng = np.random.default_rng(3)
    theta = np.log(np.array([0.5, 0.1]))
    e = rng.normal(0, 0.004, (2, 2))
    f = rng.normal(0, 0.004, (2, 2))
    s = rng.normal(0, 0.006, (2, 2))
    s2 = rng.normal(0, 0.006, (2, 2))

    def mean_signal(p):
        # the world's exact geometry: angles between b(scan) and b(LOS) in the centre frames
        th, ee, ff = p[:, 0], p[:, 1:3], p[:, 3:5]
        k = np.exp(th + (ee ** 2).sum(1) / WR ** 2 + (ff ** 2).sum(1) / WT ** 2)
        psi_rx = angle_between(boresight(s), boresight(ee))
        psi_tx = angle_between(boresight(s2), boresight(ff))
        return k * np.exp(-(psi_rx / WR) ** 2 - (psi_tx / WT) ** 2)

    p = np.concatenate((theta[:, None], e, f), axis=1)
    grad = np.zeros((2, 5))
    for i in range(5):
        step = np.zeros(5)
        step[i] = 1e-7
        grad[:, i] = (mean_signal(p + step) - mean_signal(p - step)) / 2e-7
    fisher_fd = grad[:, :, None] * grad[:, None, :] / SIGMA ** 2
    fisher = sample_information(theta, e, s, f, s2, SIGMA, WR, WT)
    np.testing.assert_allclose(fisher, fisher_fd, rtol=2e-3, atol=1e-6 * np.abs(fisher_fd).max())
    # the bound is the e block of the inverse: a full-rank case from the prior plus samples
    info = fisher.sum(axis=0, keepdims=True) + np.diag([1.0, 1e4, 1e4, 1e4, 1e4])[None]
    cov = np.linalg.inv(info[0])
    assert own_angle_bound_rad(info)[0] == pytest.approx(math.sqrt(cov[1, 1] + cov[2, 2]))


def test_nis_band_and_observability_figures():
    low, high = nis_band(np.array([60]))
    assert low[0] < 1.0 < high[0]
    assert low[0] == pytest.approx(40.48 / 60, rel=1e-3) and high[0] == pytest.approx(
        83.30 / 60, rel=1e-3)
    # the reference the core's own quantile must equal, bit for bit
    from scipy import stats

    samples = np.random.default_rng(3).integers(1, 5000, 2000)
    for dof, confidence in ((1, 0.95), (2, 0.95), (3, 0.99), (5, 0.5)):
        tail, total = 0.5 * (1.0 - confidence), dof * samples
        low, high = nis_band(samples, dof, confidence)
        assert np.array_equal(low, stats.chi2.ppf(tail, total) / samples)
        assert np.array_equal(high, stats.chi2.ppf(1.0 - tail, total) / samples)
    rows = np.zeros((1, 8, 5))
    rows[0, :, 0] = 1.0
    assert np.isinf(observability_condition(rows))[0]        # no scan: angles unobservable
    for k in range(8):
        s = circular_scan_offset(k, np.array([0.01]), 8, 1)[0]
        s2 = circular_scan_offset(k, np.array([0.01]), 8, 3)[0]
        rows[0, k] = [1.0, *(2 * s / WR ** 2), *(2 * s2 / WT ** 2)]
    assert np.isfinite(observability_condition(rows))[0]


def _observation(k, y, encoder, rx=None):
    runs = y.shape[0]
    return RobotObservation(step=k, time_s=0.5 * k, vd_v=y, encoder_rad=encoder,
                            gyro_rad_per_s=np.zeros((runs, 3)),
                            rx_message=np.zeros((runs, 0)) if rx is None else rx,
                            rx_valid=np.full(runs, rx is not None))


def test_short_run_reduces_a_ten_degree_offset():
    """Two robots facing each other at 2.3 m, exact geometry, their noise; 10 deg off each."""
    rng = np.random.default_rng(11)
    runs = 20
    d = 2.3
    k_v = 3.0 * math.exp(-d / 36.0) / d ** 2
    los = [np.tile([1.0, 0.0, 0.0], (runs, 1)), np.tile([-1.0, 0.0, 0.0], (runs, 1))]
    direction = rng.uniform(0, 2 * math.pi, (2, runs))
    ten = math.radians(10.0)
    gimbal = [offset_angles(np.zeros((runs, 2)), ten * np.stack(
        (np.cos(direction[0]), np.sin(direction[0])), axis=1)),
        offset_angles(np.tile([math.pi, 0.0], (runs, 1)), ten * np.stack(
            (np.cos(direction[1]), np.sin(direction[1])), axis=1))]
    agents = [ScanningAgent(ScanningAgentConfig(scan_slot=i)) for i in (0, 1)]
    for a in agents:
        a.reset(runs)
    messages = None
    for k in range(40):
        psi = [angle_between(boresight(gimbal[i]), los[i]) for i in (0, 1)]
        y = [k_v * np.exp(-(psi[i] / WR) ** 2 - (psi[1 - i] / WT) ** 2)
             + rng.normal(0, SIGMA, runs) for i in (0, 1)]
        actions = [agents[i].step(_observation(
            k, y[i], gimbal[i], None if messages is None else messages[1 - i])) for i in (0, 1)]
        messages = [a.tx_message for a in actions]
        gimbal = [a.gimbal_command for a in actions]
    for i in (0, 1):
        centre = agents[i].centre_rad
        error = angle_between(offset_direction(centre, np.zeros((runs, 2))), los[i])
        std = agents[i].ekf.angle_std_rad()
        # within 4 of the filter's own sigma (chi-square, 2 dof: 3e-4 per run), and that sigma
        # a small fraction of the receiver's beam
        assert np.all(error <= 4.0 * std + 1e-9), (np.degrees(error), np.degrees(std))
        assert np.all(std < 0.02 * WR)
        assert np.all(agents[i].mode == TRACKING) and agents[i].searches.sum() == 0
        e_true = centre_frame_angles(centre, los[i])
        assert np.all(np.hypot(*e_true.T) < math.radians(10.0) / 10)


def test_lost_link_starts_a_search_and_returns_to_tracking():
    runs = 2
    # one robot's spiral alone (the alternate spirals of two: test_two_way.py)
    agent = ScanningAgent(ScanningAgentConfig(search_block=0))
    agent.reset(runs)
    zero = np.zeros(runs)
    encoder = np.zeros((runs, 2))
    for k in range(agent.config.lost_samples):
        action = agent.step(_observation(k, zero.copy(), encoder))
    assert np.all(agent.mode == SEARCHING) and np.all(agent.searches == 1)
    centres = []
    for k in range(3, 30):
        action = agent.step(_observation(k, zero.copy(), action.gimbal_command))
        centres.append(agent.centre_rad.copy())
    rho = np.hypot(*np.stack(centres)[:, 0].T)
    assert rho.max() <= agent.config.search_max_rad + 1e-12 and rho[-1] > rho[1]
    found = np.array([0.3, 0.0])
    agent.step(_observation(30, found, action.gimbal_command))
    assert agent.mode.tolist() == [TRACKING, SEARCHING]


def test_link_down_rule_own_blocks_and_conventional_radius():
    """Without messages a robot scans at the link-down radius and moves only in its blocks."""
    cfg = ScanningAgentConfig(scan_slot=1)
    agent = ScanningAgent(cfg)
    runs = 3
    agent.reset(runs)
    encoder = np.zeros((runs, 2))
    moved = []
    for k in range(4 * cfg.scan_points):
        before = agent.centre_rad.copy()
        action = agent.step(_observation(k, np.full(runs, 0.5), encoder))
        encoder = action.gimbal_command
        radius = np.hypot(*agent.offset_rad.T)
        np.testing.assert_allclose(radius, cfg.radius_link_down_rad)
        moved.append(bool(np.abs(agent.centre_rad - before).max() > 1e-12))
        assert np.all(agent.link_down)
    blocks = np.array(moved).reshape(4, cfg.scan_points)
    # slot 1 moves only in odd blocks (it does move there: the signal is strong and steady)
    assert not blocks[0].any() and not blocks[2].any()
    assert blocks[1].any() or blocks[3].any()


def test_unscented_prediction_matches_filterpy_ukf():
    """The UKF option's prediction is filterpy's UKF predict with Merwe points (1, 0, 0)."""
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    from uwoc_ros.core.estimation.field_ekf import transition

    cfg = ScanningEkfConfig(prediction='unscented', log_gain_process_std=0.0,
                            other_angle_process_std_rad=0.0)
    rng = np.random.default_rng(5)
    a = rng.normal(size=(8, 8))
    p0 = a @ a.T * 1e-4 + np.eye(8) * 1e-5
    x0 = np.array([-1.2, 0.05, -0.03, 0.01, 0.02, 0.04, -0.02, -1.3])
    u, u2 = np.array([[0.04, -0.02]]), np.array([[0.03, 0.01]])
    ekf = ScanningEkf(cfg)
    ekf.reset(np.array([0.3]))
    ekf.x[0], ekf.P[0] = x0, p0
    ekf.predict(u, u2, np.array([True]))

    def fx(x, dt):
        return transition(x[None], u, u2, dt, WR ** 2, WT ** 2)[0]

    ukf = UnscentedKalmanFilter(dim_x=8, dim_z=1, dt=CFG.sample_period_s, hx=lambda x: x[:1],
                                fx=fx, points=MerweScaledSigmaPoints(8, alpha=1.0, beta=0.0,
                                                                     kappa=0.0))
    ukf.x, ukf.P, ukf.Q = x0.copy(), p0.copy(), np.zeros((8, 8))
    ukf.predict()
    np.testing.assert_allclose(ekf.x[0], ukf.x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ekf.P[0], ukf.P, rtol=1e-9, atol=1e-15)
    # and the mean differs from the linearised one by the second-order term only
    lin = ScanningEkf(ScanningEkfConfig(log_gain_process_std=0.0, other_angle_process_std_rad=0.0))
    lin.reset(np.array([0.3]))
    lin.x[0], lin.P[0] = x0, p0
    lin.predict(u, u2, np.array([True]))
    np.testing.assert_allclose(lin.x[0], ukf.x, rtol=1e-9, atol=1e-12)


def test_update_with_the_other_robots_sample_matches_a_hand_worked_step():
    # the other's sample sees theta' (index 7), its receiver error f through w_rx and s', and
    # this robot's error e through its LED (w_tx) and this robot's scan s
    p_diag = [0.04, 1e-4, 2e-4, 1e-8, 1e-8, 3e-4, 5e-4, 0.05]
    ekf = _ekf_at(math.log(0.5), p_diag)
    s, s2, y = np.array([[0.01, 0.0]]), np.array([[0.0, 0.02]]), 0.47
    ekf.update_other(np.array([y]), s2, s)
    h = np.array([0, 0.02 / WT ** 2, 0, 0, 0, 0, 0.04 / WR ** 2, 1.0])
    z_hat = math.log(0.5) - 4e-4 / WR ** 2 - 1e-4 / WT ** 2
    s_var = float(np.sum(h ** 2 * p_diag)) + (SIGMA / y) ** 2
    k = np.array(p_diag) * h / s_var
    x0 = np.array([math.log(0.5), 0, 0, 0, 0, 0, 0, math.log(0.5)])
    np.testing.assert_allclose(ekf.x[0], x0 + k * (math.log(y) - z_hat), rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(ekf.P[0], np.diag(p_diag) - np.outer(k, k) * s_var, rtol=1e-10,
                               atol=1e-18)
    assert ekf.updated_other[0] and not np.isnan(ekf.nis_other[0])


def test_joint_information_places_both_samples():
    rng = np.random.default_rng(8)
    theta = np.log(np.array([0.5]))
    e, f, s, s2 = (rng.normal(0, 0.005, (1, 2)) for _ in range(4))
    own = sample_information(theta, e, s, f, s2, SIGMA, WR, WT)
    other = sample_information(theta - 0.1, f, s2, e, s, SIGMA, WR, WT)
    joint = joint_information(own, other)[0]
    # finite differences of both samples' log means over [theta, theta', e, f]
    def log_means(p):
        th, th2, ee, ff = p[0], p[1], p[None, 2:4], p[None, 4:6]
        z1, _ = log_signal_model(np.array([th]), ee, s, ff, s2, WR, WT)
        z2, _ = log_signal_model(np.array([th2]), ff, s2, ee, s, WR, WT)
        return np.array([z1[0], z2[0]])
    p0 = np.r_[theta[0], theta[0] - 0.1, e[0], f[0]]
    jac = np.stack([(log_means(p0 + 1e-7 * np.eye(6)[i]) - log_means(p0 - 1e-7 * np.eye(6)[i]))
                    / 2e-7 for i in range(6)], axis=1)
    weights = np.exp(2 * log_means(p0)) / SIGMA ** 2
    np.testing.assert_allclose(joint, (jac.T * weights) @ jac, rtol=1e-5,
                               atol=1e-9 * np.abs(joint).max())
    cov = np.linalg.inv(joint + np.eye(6))
    assert joint_angle_bound_rad((joint + np.eye(6))[None])[0] == pytest.approx(
        math.sqrt(cov[2, 2] + cov[3, 3]))
