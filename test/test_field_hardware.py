"""Each robot its own hardware (per-robot keys over the shared ones, validated like them), and
the lazily drawn bubbles of the field world (no result depends on the horizon or the block)."""

import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uwoc_ros.core.control.field_agents import make_field_agents
from uwoc_ros.core.world import link_budget
from uwoc_ros.core.world.field import FieldWorld
from uwoc_ros.core.world.field_schema import (
    FIELD_SCHEMA,
    ROBOT_HARDWARE_SCHEMA,
    field_config_from_params,
)
from uwoc_ros.core.world.robot_io import RobotAction
from uwoc_ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
FIELD = ROOT / 'config' / 'field.yaml'
ALIGNED = {'field.fading.enabled': False, 'field.bubbles.enabled': False,
           'field.robot_b.motion.kind': 'static', 'field.gimbal.initial_error_rad': 0.0}


def _config(**overrides):
    return field_config_from_params(load_params([FIELD], overrides), str(FIELD))


def _steps(world, steps):
    """Step a world with still gimbals; per step both links' figures and both encoders."""
    zero = RobotAction(np.zeros((world.runs, 2)), np.zeros((world.runs, 0)),
                       np.zeros((world.runs, 2)))
    rows = []
    for _ in range(steps):
        observations = world.step([zero, zero])
        rows.append(([link.mean_power_w.copy() for link in world.links],
                     [link.bit_errors.copy() for link in world.links],
                     [o.vd_v.copy() for o in observations],
                     [o.encoder_rad.copy() for o in observations]))
    return rows


def test_without_own_keys_both_robots_share_the_hardware():
    config = _config()
    a, b = config.robots
    assert (a.led, a.receiver, a.front_end, a.gimbal, a.imu) == \
        (b.led, b.receiver, b.front_end, b.gimbal, b.imu)
    shared = {spec.name for spec in FIELD_SCHEMA}
    for spec in ROBOT_HARDWARE_SCHEMA:
        robot, rest = spec.name.split('.', 2)[1:]
        assert robot in ('robot_a', 'robot_b') and f'field.{rest}' in shared
        base = next(s for s in FIELD_SCHEMA if s.name == f'field.{rest}')
        assert (spec.type, spec.unit, spec.min_value, spec.max_value, spec.length,
                spec.choices) == (base.type, base.unit, base.min_value, base.max_value,
                                  base.length, base.choices)
    assert len(ROBOT_HARDWARE_SCHEMA) == 2 * sum(
        s.name.split('.')[1] in ('led', 'receiver', 'frontend', 'gimbal', 'imu')
        for s in FIELD_SCHEMA)


def test_each_robot_its_own_led_photodiode_gimbal_and_encoder():
    config = _config(**ALIGNED, **{
        'field.robot_a.led.intensity_w_per_sr': 0.5 * 0.0181878082,
        'field.robot_b.frontend.post_gain': 1000.0,
        'field.robot_b.gimbal.rate_limit_rad_per_s': [0.5, 0.25],
        'field.robot_a.gimbal.encoder_noise_std_rad': 0.0,
        'field.robot_a.gimbal.encoder_resolution_rad': 0.0})
    a, b = config.robots
    assert a.led.intensity_w_per_sr == pytest.approx(0.5 * b.led.intensity_w_per_sr)
    assert b.front_end.post_gain == 2.0 * a.front_end.post_gain
    assert b.gimbal.rate_limit_rad_per_s == (0.5, 0.25)
    assert a.gimbal.rate_limit_rad_per_s == (1.0471975512, 1.0471975512)
    assert link_budget.aligned_power_w(config, 5.0, 0) == pytest.approx(
        0.5 * link_budget.aligned_power_w(config, 5.0, 1), rel=1e-12)
    oracles = make_field_agents('oracle', config)
    np.testing.assert_array_equal(oracles[1].rate_max, [0.5, 0.25])
    np.testing.assert_array_equal(oracles[0].rate_max, a.gimbal.rate_limit_rad_per_s)
    shared = _config(**ALIGNED)
    worlds = [FieldWorld(c, runs=3) for c in (config, shared)]
    for world in worlds:
        world.reset()
    own, same = (_steps(world, 5) for world in worlds)
    for (power, _, vd, encoder), (power0, _, vd0, _) in zip(own, same):
        np.testing.assert_allclose(power[0], 0.5 * power0[0], rtol=1e-12)   # A's LED
        np.testing.assert_array_equal(power[1], power0[1])                   # B's LED
        np.testing.assert_array_equal(vd[1] > 1.5 * vd0[1], True)            # B's gain ×2
        np.testing.assert_array_equal(encoder[0], worlds[0].gimbals[0].angle)  # exact
        assert np.any(encoder[1] != worlds[0].gimbals[1].angle)


@pytest.mark.parametrize('overrides, message', [
    ({'field.robot_a.led.power_w': 1.0},
     r"unknown parameter 'field.robot_a.led.power_w'.*did you mean"),
    ({'field.robot_c.led.width_rad': 0.2}, r"unknown parameter 'field.robot_c.led.width_rad'"),
    ({'field.robot_a.motion.gimbal.encoder_noise_std_rad': 0.0}, 'unknown parameter'),
    ({'field.robot_b.gimbal.rate_limit_rad_per_s': [-1.0, 1.0]},
     r"'field.robot_b.gimbal.rate_limit_rad_per_s'.*> 0"),
    ({'field.robot_b.frontend.model': 'eye'}, r"'field.robot_b.frontend.model'.*not one of"),
    ({'field.robot_a.gimbal.joint_upper_rad': [-7.0, 1.0]},
     'field.gimbal.joint_lower_rad must be below field.robot_a.gimbal.joint_upper_rad'),
    ({'field.robot_b.frontend.vd_window_s': 0.2},
     'field.robot_b.frontend.vd_window_s must be <= sample_period_s'),
])
def test_own_keys_are_validated_and_named(overrides, message):
    with pytest.raises(ValueError, match=message):
        _config(**overrides)


def test_uwoc_sim_refuses_an_unknown_robot_key_in_one_line():
    bad = subprocess.run([sys.executable, '-m', 'uwoc_ros.analysis.sim_cli', '--params',
                          str(FIELD), '--set', 'field.robot_b.led.intensity=0.01'],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and 'Traceback' not in bad.stderr
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "'field.robot_b.led.intensity'" in lines[0], bad.stderr


def test_bubbles_depend_on_neither_the_horizon_nor_the_block():
    """Bubbles are drawn a block ahead as the world advances: a world built for 30 steps,
    one open-ended (a real-time node's) and one refilling every 3 steps give the same
    bits; the event table holds the events still to come, not the whole run's."""
    config = _config(**{'field.bubbles.rate_per_s': 4.0, 'field.bubbles.shared': False,
                        'field.robot_b.motion.kind': 'static',
                        'field.gimbal.initial_error_rad': 0.0})
    worlds = [FieldWorld(config, [3, 8], horizon_steps=30),
              FieldWorld(config, [3, 8], horizon_steps=10 ** 12),
              FieldWorld(config, [3, 8], horizon_steps=30, block_steps=3)]
    results = []
    for world in worlds:
        world.reset()
        results.append(_steps(world, 30))
    for other in results[1:]:
        for row, row0 in zip(other, results[0]):
            for got, want in zip(row, row0):
                np.testing.assert_array_equal(got, want)
    assert sum(int(np.sum(b)) for _, b, _, _ in results[0]) > 0   # bubbles did hit
    assert worlds[2]._bubbles[0].table.shape[1] < 12 * config.bubbles.rate_per_s * 0.3 + 4
    with pytest.raises(ValueError, match='horizon_steps'):
        _steps(worlds[0], 1)
    assert math.isfinite(worlds[1]._bubbles[0].drawn_until_s)


def test_each_agent_is_configured_from_its_own_and_the_other_robots_hardware():
    """Our agent's filter on robot A models A's receiver and the LED it looks into, B's."""
    from uwoc_ros.core.control.field_agents import scanning_agent_config

    config = _config(**{'field.robot_b.led.width_rad': math.radians(8.0),
                        'field.robot_a.receiver.width_rad': math.radians(20.0)})
    a, b = (scanning_agent_config(config, i).ekf for i in (0, 1))
    assert (a.receiver_width_rad, a.led_width_rad) == (math.radians(20.0), math.radians(8.0))
    assert (b.receiver_width_rad, b.led_width_rad) == (
        config.robots[1].receiver.width_rad, config.robots[0].led.width_rad)
