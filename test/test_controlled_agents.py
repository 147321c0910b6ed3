"""Our scanning estimator closed by each field controller, both robots at once (issue 16)."""

import math
from pathlib import Path

import numpy as np
import pytest
from turning_helpers import turning_run

from uwoc_ros.core.control import scanning_controlled
from uwoc_ros.core.control.agent_pairs import get_agent_pair, make_agent_pair
from uwoc_ros.core.control.scanning_controlled import (
    CONTROLLED_NAMES,
    LIMIT_SHARE,
    ControlledScanningAgent,
)
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
FIELD = ROOT / 'config' / 'field.yaml'


def field_config(**overrides):
    return field_config_from_params(load_params([FIELD], overrides), str(FIELD))


def test_every_controller_is_a_registered_pair_of_two_agents():
    config = field_config()
    for name in CONTROLLED_NAMES:
        pair = get_agent_pair(f'scanning_{name}')
        assert pair.not_applicable(config) is None
        agents = make_agent_pair(pair.name, config)
        assert [type(a) for a in agents] == [ControlledScanningAgent] * 2
        assert [a.config.scan_slot for a in agents] == [0, 1]
        rate = np.asarray(config.robots[0].gimbal.rate_limit_rad_per_s)
        np.testing.assert_allclose(agents[0].settings.rate_limit, LIMIT_SHARE * rate)
        assert agents[0].settings.sample_period_s == config.sample_period_s
    with pytest.raises(ValueError, match='controller one of'):
        ControlledScanningAgent('pd', agents[0].config, rate, rate, 5)


@pytest.mark.parametrize('name', CONTROLLED_NAMES)
def test_each_controller_closes_the_loop_on_a_short_field_run(name):
    """field.yaml with robot B static and no fading or bubbles, 3 deg start errors on both
    robots: with each controller on our estimator both scan centres end within 2 % of
    the receiver of the LOS (median over runs of the last 20 %), far under
    the start error, and the link delivers both ways in most of the final part; the
    controller's commands never left the gimbal's limits it was given (no fallback)."""
    start = math.radians(3.0)
    config = field_config(**{'field.robot_b.motion.kind': 'static',
                             'field.fading.enabled': False, 'field.bubbles.enabled': False,
                             'field.gimbal.initial_error_rad': start})
    steps, runs = 100, 6
    agents = make_agent_pair(f'scanning_{name}', config)
    record = run_field(config, agents, range(runs), steps=steps)
    final = int(round((1 - config.scoring.final_fraction) * steps))
    centre = record.scan_centre_error_rad[final:].mean(axis=0)          # (2, R)
    bound = 0.02 * config.robots[0].receiver.width_rad
    assert bound < start / 2
    assert np.median(centre) < bound, (np.degrees(np.median(centre)), np.degrees(bound))
    both = record.delivered[final:].all(axis=1)                          # (F, R)
    assert both.mean() > 0.9, both.mean()
    for agent in agents:
        counts = agent.control_counts()
        assert counts['fallbacks'] == 0 and counts['nonfinite'] == 0, counts
        assert np.all(np.isfinite(agent.centre_rate_rad_s))
        assert np.all(np.abs(agent.centre_rate_rad_s) <= agent.settings.rate_limit + 1e-12)


def _turning_run(monkeypatch, rate_deg_s, window):
    """LQR on field.yaml, robot B circling robot A at ``rate_deg_s`` (no fading), 3 deg
    starts, 200 samples, 6 runs, with the LOS-rate fit of ``window`` samples (0: none)."""
    monkeypatch.setattr(scanning_controlled, 'RATE_WINDOW', window)
    _, agents, record, final = turning_run(rate_deg_s, 6, 200)
    return (record.delivered[final:].all(axis=1).mean(),
            record.pointing_error_rad[final:, 0].mean(), agents)


def test_the_los_rate_fit_keeps_a_turning_link_and_a_still_los_at_zero_rate(monkeypatch):
    """At 1 deg/s of LOS rotation the loop with the LOS-rate fit (C2) delivers both ways in
    more than 90 % of the final samples with robot A's mean error under 0.5 deg; without it
    (w_hat = 0) the link holds too (the other robot's f follows by its process noise) but the
    error lags by more (measured: 99.6 % both ways, 0.42 deg with the fit, 0.83 deg without).
    With a still LOS the fit's significance test keeps w_hat
    at exactly 0 on both robots, so the static loop is the regulator it was."""
    with_fit, error_fit, agents = _turning_run(monkeypatch, 1.0, scanning_controlled.RATE_WINDOW)
    _, error_without, _ = _turning_run(monkeypatch, 1.0, 0)
    assert with_fit > 0.9 and error_fit < math.radians(0.5), (with_fit, error_fit)
    assert error_without > error_fit + math.radians(0.2), (error_fit, error_without)
    rates = np.degrees(np.concatenate([a.los_rate_rad_s for a in agents]))
    locked = rates[:, 0] != 0
    assert locked.sum() >= 6 and np.all(rates[locked, 0] > 0.5), rates   # the LOS turns +az
    _, _, still = _turning_run(monkeypatch, 0.0, scanning_controlled.RATE_WINDOW)
    for agent in still:
        assert np.all(agent.los_rate_rad_s == 0.0), agent.los_rate_rad_s


def test_a_two_degree_per_second_turn_keeps_the_link_and_the_error_small():
    """Issue 16: at 2 deg/s of LOS rotation (fading off), LQR on our estimator, 3 deg starts,
    200 samples, 6 runs: both ways deliver in > 90 % of the final 20 % and robot A's mean
    pointing error there (scan included) stays under 0.5 deg (measured 0.42 deg, 100 %).
    Before the other robot's LOS angle f was given process noise (its LOS turns with the same
    rate in its own frame, unmodelled until the rate is found) the link was lost at 2 deg/s
    (11.4 deg mean error, 21 % both ways on the 20-run sweep)."""
    _, agents, record, final = turning_run(2.0, 6, 200)
    both = record.delivered[final:].all(axis=1).mean()
    error = record.pointing_error_rad[final:, 0].mean()
    assert both > 0.9, both
    assert error < math.radians(0.5), math.degrees(error)
    for agent in agents:
        assert agent.control_counts()['fallbacks'] == 0
