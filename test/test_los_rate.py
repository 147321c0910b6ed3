"""The LOS-rate line fit (core/estimation/los_rate.py)."""

import math

import numpy as np
import pytest

from uwoc_ros.core.control.gimbal_frames import rotate_centre
from uwoc_ros.core.estimation.los_rate import LosRateEstimator


def _track(rate_rad_s, noise_rad, steps, window=40, significance=3.0, runs=50):
    """A centre that moves at 0.7 x the LOS rate, the estimate e_hat = LOS - centre with
    white noise: returns the estimator after ``steps`` samples of T = 0.1 s."""
    rng = np.random.default_rng(1)
    fit = LosRateEstimator(runs, window, 0.1, significance)
    rate = np.asarray(rate_rad_s, dtype=float)
    for k in range(steps):
        truth = k * 0.1 * rate
        centre = rotate_centre(np.zeros((runs, 2)), np.tile(0.7 * truth, (runs, 1)))
        estimate = (truth - 0.7 * truth) + noise_rad * rng.standard_normal((runs, 2))
        fit.update(centre, estimate, np.full(runs, noise_rad))
    return fit


def test_the_fit_finds_a_constant_los_rate_and_keeps_zero_for_a_still_los():
    noise = math.radians(0.25)
    rate = np.radians([2.0, -1.0])
    fit = _track(rate, noise, 80)
    # slope std s / (T sqrt(N (N^2 - 1) / 12)): 0.068 deg/s for N = 40; 5 stds
    bound = 5 * noise / (0.1 * math.sqrt(40 * (40 ** 2 - 1) / 12))
    assert np.all(np.abs(fit.rate_rad_s - rate) < bound), np.degrees(fit.rate_rad_s)
    still = _track([0.0, 0.0], noise, 80)
    assert np.mean(still.rate_rad_s == 0.0) > 0.95        # 3-std test: ~0.3 % per axis
    short = _track(rate, noise, 39)                       # window not full yet
    assert np.all(short.rate_rad_s == 0.0)


def test_restart_empties_the_window_and_bad_settings_are_refused():
    fit = _track(np.radians([2.0, 0.0]), math.radians(0.1), 60, runs=4)
    mask = np.array([True, False, False, False])
    fit.restart(mask)
    assert np.all(fit.rate_rad_s[0] == 0.0) and fit.count[0] == 0
    assert np.all(fit.rate_rad_s[1:, 0] > 0)
    with pytest.raises(ValueError, match='window >= 3'):
        LosRateEstimator(2, 2, 0.1)
    with pytest.raises(ValueError, match='significance >= 0'):
        LosRateEstimator(2, 10, 0.1, -1.0)
