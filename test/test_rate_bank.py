"""The multiple-model LOS-rate bootstrap (``estimation/rate_bank``, issue 16): the selection
(B2) alone, and the controlled agent holding a 5 deg/s LOS turn with it."""

import math
from pathlib import Path

import numpy as np
import pytest
from turning_helpers import turning_run

from uwoc_ros.core.estimation.field_ekf import ScanningEkfConfig
from uwoc_ros.core.estimation.rate_bank import RateBank, RateBankSettings, select_rate

ROOT = Path(__file__).resolve().parents[1]
FIELD = ROOT / 'config' / 'field.yaml'
GRID = np.radians([[-6.0, 0.0], [-3.0, 0.0], [0.0, 0.0], [3.0, 0.0], [6.0, 0.0]])


def test_a_planted_best_hypothesis_wins_and_ties_give_the_mean():
    """(B2): the hypothesis whose score is far below the others' is the rate (its index the
    best); equal scores give the plain mean; two within 2 ln 3 of each other share the rate
    3 : 1; a non-finite score is the worst."""
    rng = np.random.default_rng(3)
    scores = 1000.0 + rng.uniform(0, 50, (6, 5))
    planted = np.array([0, 1, 2, 3, 4, 3])
    scores[np.arange(6), planted] = 10.0
    rate, best = select_rate(scores, GRID)
    np.testing.assert_array_equal(best, planted)
    np.testing.assert_allclose(rate, GRID[planted], atol=1e-12)
    rate, _ = select_rate(np.zeros((1, 5)), GRID)
    np.testing.assert_allclose(rate[0], GRID.mean(axis=0), atol=1e-15)
    pair = np.full((1, 5), 500.0)
    pair[0, 3], pair[0, 4] = 0.0, 2.0 * math.log(3.0)
    rate, best = select_rate(pair, GRID)
    np.testing.assert_allclose(rate[0, 0], 0.75 * GRID[3, 0] + 0.25 * GRID[4, 0], rtol=1e-9)
    bad = np.array([[np.nan, 5.0, np.inf, 4.0, 7.0]])
    assert select_rate(bad, GRID)[1][0] == 3
    rate, _ = select_rate(np.full((1, 5), np.nan), GRID)
    assert np.all(np.isfinite(rate))


def test_the_bank_refuses_a_bad_grid_in_one_line():
    with pytest.raises(ValueError, match='RateBank: hypotheses of shape'):
        RateBank(ScanningEkfConfig(), np.zeros(5), 20)
    with pytest.raises(ValueError, match='temperature > 0 expected'):
        RateBank(ScanningEkfConfig(), GRID, 20, 0.0)


def test_a_five_degree_per_second_turn_is_held_with_the_rate_bank():
    """Issue 16's motion case: LOS turning at 5 deg/s in pan (fading off), LQR on our
    estimator, 3 deg starts, 200 samples, 4 runs: both ways deliver in > 90 % of the final 20 %
    and robot A's mean pointing error there (scan included) is under the issue's 0.5 deg, with
    the rate the bank bootstraps. Without the bank (w_hat 0 until the fit has a window, which a
    5 deg/s turn never lets it have) the link is lost: ~100 deg mean error (docs/field.md)."""
    config, agents, record, final = turning_run(5.0, 4, 200)
    both = record.delivered[final:].all(axis=1).mean()
    error = record.pointing_error_rad[final:, 0].mean()
    assert both > 0.9, both
    assert error < math.radians(0.5), math.degrees(error)
    for agent in agents:
        assert agent.control_counts()['fallbacks'] == 0
        # the bank's hypothesis nearest the truth scores best on the turning axis
        best = select_rate(agent.bank.scores(), agent.bank.hypotheses)[1]
        assert np.all(np.abs(np.degrees(agent.bank.hypotheses[best, 0]) - 5.0) <= 1.5 + 1e-9)
    assert RateBankSettings().enabled
