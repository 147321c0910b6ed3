"""The field agent registry and our scanning agent in the field world (issue 15)."""

import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.analysis import sim_cli
from uwoc_ros.core.control.anchor import AnchorAgent
from uwoc_ros.core.control.field_agents import (
    FIELD_AGENT_NAMES,
    make_field_agents,
    scanning_agent_config,
    servo_reach_rad,
    window_mean_relative_std,
)
from uwoc_ros.core.control.scanning_agent import MESSAGE_WIDTH, ScanningAgent
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.field_scoring import acquisition_samples
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
FIELD = ROOT / 'config' / 'field.yaml'
TAN = ROOT / 'config' / 'tan.yaml'


def field_config(path=FIELD, **overrides):
    return field_config_from_params(load_params([path], overrides), str(path))


@pytest.mark.parametrize('path', [FIELD, TAN])
def test_registry_builds_every_agent_for_both_robots(path):
    config = field_config(path)
    for name in FIELD_AGENT_NAMES:
        agents = make_field_agents(name, config)
        assert len(agents) == 2
        assert all(a.command_mode in ('acceleration', 'position') for a in agents)
    ours = make_field_agents('scanning', config)
    assert [a.config.scan_slot for a in ours] == [0, 1]      # orthogonal circles
    anchor = make_field_agents('anchor', config)
    assert all(isinstance(a, AnchorAgent) for a in anchor)
    assert [a.config.scan_slot for a in anchor] == [0, 1]
    with pytest.raises(ValueError, match='unknown field agent'):
        make_field_agents('nobody', config)


def test_scanning_agent_reads_its_hardware_from_the_scenario():
    tan = scanning_agent_config(field_config(TAN), 1)
    assert tan.ekf.noise_std_v == 5.15e-4 and tan.signal_offset_v == 0.0
    assert tan.ekf.relative_noise_std == 0.0 and tan.measured_offset_weight is None
    assert tan.ekf.receiver_width_rad == pytest.approx(math.radians(15.0))
    assert tan.ekf.led_width_rad == pytest.approx(math.radians(11.0))
    assert tan.max_step_rad == pytest.approx(math.radians(10.0))   # their servo is fast
    field = scanning_agent_config(field_config(FIELD), 0)
    assert field.signal_offset_v > 0.0          # ambient and dark current through the TIA
    assert field.ekf.relative_noise_std > 0.0 and field.measured_offset_weight == 0.5
    assert field.ekf.sample_period_s == 0.1 and field.delayed_update
    assert not tan.delayed_update and tan.slot_harmonics == (1, 3) and tan.lock_std_rad == 0
    assert field.slot_harmonics == (1, 1) and field.slot_periods == (1, 1)
    assert field.link_down_block == 16 and tan.link_down_block == 0    # 0: scan_points
    assert field.turn_return_samples == 4 and tan.turn_return_samples is None   # turns
    assert field.lock_std_rad > 0 and field.radius_link_down_rad > tan.radius_link_down_rad
    with pytest.raises(ValueError, match='field.led.pattern'):
        scanning_agent_config(field_config(FIELD, **{'field.led.pattern': 'lambertian'}), 0)
    with pytest.raises(ValueError, match='field.messages.slots'):
        ScanningAgent(tan, MESSAGE_WIDTH - 1)


def test_window_mean_of_the_fading_has_its_limits():
    """Short window: the point std sigma_I; long window: sigma_I^2 of the mean falls as
    2 tau_c' / W, with tau_c' = int_0^inf cov / sigma_I^2 (series of the lognormal cov)."""
    index, tau = 0.1, 0.01
    assert window_mean_relative_std(0.0, tau, 0.1) == 0.0
    assert window_mean_relative_std(index, tau, 1e-6 * tau) == pytest.approx(math.sqrt(index),
                                                                             rel=1e-4)
    s2 = math.log1p(index)
    integral = tau * sum(s2 ** n / (n * math.factorial(n)) for n in range(1, 30))
    window = 2000.0 * tau
    expected = math.sqrt(2.0 * integral / window)
    assert window_mean_relative_std(index, tau, window, points=200001) == pytest.approx(
        expected, rel=2e-3)
    with pytest.raises(ValueError, match='positive times'):
        window_mean_relative_std(index, 0.0, 0.1)


def test_servo_reach_is_bang_bang_then_rate_limited():
    accel, rate = [10.0, 20.0], [100.0, 100.0]
    brake = 0.9 * 10.0                                # the worst axis, braking at 0.9 a_max
    assert servo_reach_rad(accel, rate, 0.2) == pytest.approx(brake * 0.2 ** 2 / 4.0)
    slow = [0.5, 0.5]                                 # rate binds: b t / 2 = 0.9 > 0.5
    assert servo_reach_rad(accel, slow, 0.2) == pytest.approx(0.5 * (0.2 - 0.5 / brake))
    assert servo_reach_rad(accel, rate, 0.0) == 0.0


def test_scanning_agent_acquires_in_the_tan_world():
    """Both robots start 10 deg off (tan.yaml at 2.30 m): every run locks (the scoring's
    definition) before the scenario's lock deadline and ends under its 1 deg threshold, scan
    included; a few short runs."""
    config = field_config(TAN)
    scoring = config.scoring
    steps = int(round(2 * scoring.lock_deadline_s / config.sample_period_s))
    runs = 12
    record = run_field(config, make_field_agents('scanning', config), range(runs),
                       steps=steps)
    first = acquisition_samples(record, scoring)
    assert np.all(first >= 1)
    assert np.all(record.time_s[first] <= scoring.lock_deadline_s), record.time_s[first]
    final = int(round((1 - scoring.final_fraction) * steps))
    assert np.all(record.pointing_error_rad[final:].mean(axis=0) < scoring.error_threshold_rad)


def test_scanning_agent_locks_in_the_noise_free_field_world():
    """field.yaml with robot B static and no fading or bubbles, 3 deg on both robots: the
    scan centre ends near the LOS (median of the last 20 % under 0.3 deg) and most runs lock.
    Defect before ``delayed_update``: the filter took the other's commanded scan, which its
    servo does not fly within a sample, and settled 0.8 deg off while its std said 0.03 deg."""
    config = field_config(**{'field.robot_b.motion.kind': 'static',
                             'field.fading.enabled': False, 'field.bubbles.enabled': False,
                             'field.gimbal.initial_error_rad': math.radians(3.0)})
    steps, runs = 100, 12
    record = run_field(config, make_field_agents('scanning', config), range(runs),
                       steps=steps)
    final = int(round((1 - config.scoring.final_fraction) * steps))
    centre = np.degrees(record.scan_centre_error_rad[final:].mean(axis=0))     # (2, R)
    assert np.median(centre) < 0.3, np.median(centre)
    assert np.mean(acquisition_samples(record, config.scoring) >= 1) >= 0.75


def test_uwoc_sim_runs_ours_beside_the_anchor(capsys):
    code = sim_cli.main(['--params', str(TAN), '--agent', 'scanning', '--agent', 'anchor',
                         '--runs', '3', '--steps', '4'])
    out = capsys.readouterr().out
    assert code == 0
    assert 'scanning' in out.splitlines()[1] and 'anchor' in out.splitlines()[1]
    code = sim_cli.main(['--params', str(TAN), '--agent', 'scanning', '--runs', '2',
                         '--steps', '2', '--set', 'field.messages.slots=4'])
    assert code == 2
    assert 'field.messages.slots' in capsys.readouterr().err
