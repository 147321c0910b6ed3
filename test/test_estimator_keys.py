"""The scanning estimator's tuning keys (``field.estimator.*``, docs/field.md): the defaults are
today's built-in values, a key changes what the agent does, bad values are refused in one line
naming the key and the file, an unknown key gets the nearest known one."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.analysis import sim_cli
from uwoc_ros.core.control.agent_pairs import make_agent_pair
from uwoc_ros.core.control.field_agents import (
    ESTIMATOR_KEYS,
    RATE_BANK_KEYS,
    TURN_TAKING,
    estimator_defaults,
    make_field_agents,
    rate_bank_settings,
    scanning_agent_config,
)
from uwoc_ros.core.estimation.rate_bank import RateBankSettings
from uwoc_ros.core.world.field_schema import (
    ESTIMATOR_PREFIX,
    ESTIMATOR_SCHEMA_BY_NAME,
    field_config_from_params,
)
from uwoc_ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
FIELD = ROOT / 'config' / 'field.yaml'
TAN = ROOT / 'config' / 'tan.yaml'


def field_config(path=FIELD, drop_estimator=False, **overrides):
    params = load_params([path], overrides)
    if drop_estimator:
        params = {k: v for k, v in params.items() if not k.startswith(ESTIMATOR_PREFIX)}
    return field_config_from_params(params, str(path))


def test_every_key_is_declared_mapped_and_has_a_unit_and_default():
    defaults = estimator_defaults()
    assert set(ESTIMATOR_SCHEMA_BY_NAME) == set(defaults) == {
        ESTIMATOR_PREFIX + key for key in (*ESTIMATOR_KEYS, *RATE_BANK_KEYS)}
    for name, spec in ESTIMATOR_SCHEMA_BY_NAME.items():
        assert spec.unit in ('rad', 'rad/s', 'samples', '-'), name
        assert name.endswith('_rad') == (spec.unit == 'rad'), name
        assert name.endswith('_rad_s') == (spec.unit == 'rad/s'), name
        spec.validate(defaults[name])


@pytest.mark.parametrize('path', [FIELD, TAN])
@pytest.mark.parametrize('fading', [True, False])
def test_the_files_give_todays_values(path, fading):
    """The keys in field.yaml and tan.yaml are the built-in values, to the last bit: the agent's
    configuration is the same with them as without (fading off: the turn-taking keys are
    ignored, as the turns are)."""
    over = {'field.fading.enabled': fading}
    given = field_config(path, **over)
    assert given.estimator, 'the file sets the keys'
    bare = field_config(path, drop_estimator=True, **over)
    assert bare.estimator == ()
    for robot in (0, 1):
        assert scanning_agent_config(given, robot) == scanning_agent_config(bare, robot)
    defaults = estimator_defaults()
    for name, value in given.estimator:
        assert value == defaults[name], name


def test_block_length_key_changes_the_agents_turns():
    """turns.block_samples = 8: the agent takes turns of 8 samples (turn_schedule), not 16."""
    config = field_config(**{'field.estimator.turns.block_samples': 8,
                             'field.estimator.turns.return_samples': 2})
    agent = make_field_agents('scanning', config)[0]
    assert agent.config.link_down_block == 8 and agent.config.turn_return_samples == 2
    base = make_field_agents('scanning', field_config())[0]
    assert base.config.link_down_block == TURN_TAKING['link_down_block'] == 16
    active = [agent._active(k, 0) for k in range(32)]
    assert active == [k % 16 < 6 for k in range(32)]
    assert [base._active(k, 0) for k in range(32)] == [k < 12 for k in range(32)]


def test_everywhere_keys_apply_in_tan_and_turn_keys_do_not():
    config = field_config(TAN, **{'field.estimator.link.lost_samples': 7,
                                  'field.estimator.search.max_rad': math.radians(20.0),
                                  'field.estimator.turns.block_samples': 5})
    cfg = scanning_agent_config(config, 1)
    assert cfg.lost_samples == 7 and cfg.search_max_rad == math.radians(20.0)
    assert cfg.link_down_block == scanning_agent_config(field_config(TAN), 1).link_down_block
    tan = scanning_agent_config(field_config(TAN, **{
        'field.estimator.at_rest.scan.points': 16,
        'field.estimator.at_rest.scan.slot_harmonics': [1, 5]}), 1)
    assert tan.scan_points == 16 and tan.slot_harmonics == (1, 5)
    assert scanning_agent_config(field_config(**{
        'field.estimator.at_rest.scan.points': 5}), 0).scan_points == 16   # field.yaml: turns
    cfg = scanning_agent_config(field_config(**{
        'field.estimator.turns.scan.radius_std_factor': 4.0,
        'field.estimator.turns.scan.lock_std_rad': 0.0}), 0)
    assert cfg.radius_std_factor == 4.0 and cfg.lock_std_rad == 0.0


@pytest.mark.parametrize('key, value, message', [
    ('turns.block_samples', 0, r"'field.estimator.turns.block_samples' .*: must be >= 1"),
    ('turns.scan.points', 2.5, 'field.estimator.turns.scan.points.*expected an integer'),
    ('turns.scan.slot_periods', [1], 'field.estimator.turns.scan.slot_periods.*2 elements'),
    ('turns.scan.radius_max_rad', -0.1, 'field.estimator.turns.scan.radius_max_rad.*> 0'),
    ('link.lost_snr', 'high', 'field.estimator.link.lost_snr.*expected a number'),
    ('control.gain', 1.5, 'field.estimator.control.gain.*must be <= 1.0'),
    ('at_rest.scan.points', 2, 'field.estimator.at_rest.scan.points.*must be >= 3'),
    ('rate_bank.window_samples', 0, 'field.estimator.rate_bank.window_samples.*must be >= 1'),
    ('rate_bank.pan_rates_rad_s', [0.1, 'x'],
     'field.estimator.rate_bank.pan_rates_rad_s.*expected a number'),
    ('rate_bank.pan_rates_rad_s', [], 'field.estimator.rate_bank.pan_rates_rad_s.*empty'),
    ('rate_bank.pan_rates_rad_s', [4.0], 'field.estimator.rate_bank.pan_rates_rad_s.*<= 3.14'),
    ('rate_bank.temperature', 0.0, 'field.estimator.rate_bank.temperature.*> 0'),
    ('rate_bank.gate_nis', -1.0, 'field.estimator.rate_bank.gate_nis.*> 0'),
    ('rate_bank.enabled', 1, 'field.estimator.rate_bank.enabled.*true or false'),
])
def test_bad_values_are_refused_naming_the_key_and_file(key, value, message):
    with pytest.raises(ValueError, match=message) as error:
        field_config(**{ESTIMATOR_PREFIX + key: value})
    assert 'field.yaml' in str(error.value) and '\n' not in str(error.value)


@pytest.mark.parametrize('over, message', [
    ({'turns.return_samples': 16},
     'field.estimator.turns.return_samples = 16 must be < field.estimator.turns.block_samples'),
    ({'turns.block_samples': 4},
     'field.estimator.turns.return_samples = 4 must be < field.estimator.turns.block_samples'),
    ({'link.lost_snr': 30.0},
     'field.estimator.link.acquire_snr = 20.0 must be >= field.estimator.link.lost_snr'),
    ({'at_rest.scan.radius_min_rad': 0.1},
     'field.estimator.at_rest.scan.radius_max_rad = 0.05235987755982989 must be >= '
     'field.estimator.at_rest.scan.radius_min_rad = 0.1'),
    ({'turns.scan.radius_max_rad': 1e-3},
     'field.estimator.turns.scan.radius_max_rad must be >= the scan floor'),
])
def test_keys_that_do_not_fit_together_are_refused(over, message):
    config = field_config(**{ESTIMATOR_PREFIX + k: v for k, v in over.items()})
    with pytest.raises(ValueError, match=message) as error:
        make_field_agents('scanning', config)
    assert 'field.yaml' in str(error.value) and '\n' not in str(error.value)


def test_unknown_key_gets_the_nearest_known_one(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    field:\n      estimator:\n        turns:\n'
                   '          block_sample: 8\n')
    with pytest.raises(ValueError, match=r"unknown parameter "
                       r"'field.estimator.turns.block_sample'.*bad.yaml.*did you mean "
                       r"'field.estimator.turns.block_samples'"):
        field_config_from_params(load_params([FIELD, bad]), str(bad))


@pytest.mark.parametrize('path, setting, key', [
    (FIELD, 'field.estimator.turns.block_samples=0', 'field.estimator.turns.block_samples'),
    (TAN, 'field.estimator.link.lost_snr=30.0', 'field.estimator.link.lost_snr'),
])
def test_uwoc_sim_refuses_a_bad_key_in_one_line(capsys, path, setting, key):
    code = sim_cli.main(['--params', str(path), '--agent', 'scanning', '--runs', '2',
                         '--steps', '2', '--set', setting])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert key in err and path.name in err and len(err.splitlines()) == 1, err


def test_a_key_changes_the_run_and_the_file_values_do_not():
    """A few short runs of field.yaml: block 8 instead of 16 changes the pointing; the file's
    keys give the same record, to the bit, as no keys (the built-in values)."""
    from uwoc_ros.core.field_loop import run_field

    def pointing(config):
        record = run_field(config, make_field_agents('scanning', config), range(3), steps=40)
        return record.pointing_error_rad

    base = pointing(field_config())
    assert np.array_equal(base, pointing(field_config(drop_estimator=True)))
    changed = pointing(field_config(**{'field.estimator.turns.block_samples': 8,
                                       'field.estimator.turns.return_samples': 2}))
    assert not np.array_equal(base, changed)


def test_the_rate_bank_keys_set_the_controlled_agents_bank():
    """field.yaml's rate_bank keys are the built-in RateBankSettings; a key reaches the
    scanning_* agents' bank (grid, window, temperature, gate), and enabled: false removes it
    (w_hat from the fit only)."""
    assert rate_bank_settings(field_config()) == RateBankSettings()
    assert rate_bank_settings(field_config(drop_estimator=True)) == RateBankSettings()
    agent = make_agent_pair('scanning_lqr', field_config())[0]
    np.testing.assert_allclose(np.degrees(agent.bank.hypotheses),
                               [[-6, 0], [-3, 0], [0, 0], [3, 0], [6, 0]], rtol=0, atol=1e-12)
    assert agent.bank.window == 80 and agent.bank.score_gate_nis == 100.0
    config = field_config(**{'field.estimator.rate_bank.pan_rates_rad_s': [-0.05, 0.0, 0.05],
                             'field.estimator.rate_bank.window_samples': 20,
                             'field.estimator.rate_bank.temperature': 10.0,
                             'field.estimator.rate_bank.gate_nis': 9.0})
    for agent in make_agent_pair('scanning_p', config):
        np.testing.assert_array_equal(agent.bank.hypotheses, [[-0.05, 0], [0, 0], [0.05, 0]])
        assert agent.bank.window == 20 and agent.bank.score_gate_nis == 9.0
        assert agent.bank.temperature == 10.0
    off = field_config(**{'field.estimator.rate_bank.enabled': False})
    assert all(agent.bank is None for agent in make_agent_pair('scanning_mpc', off))
    # the scanning agent (tan.yaml, the scanning pair) does not see the keys
    assert scanning_agent_config(off, 0) == scanning_agent_config(field_config(), 0)
