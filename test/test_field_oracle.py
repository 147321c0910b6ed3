"""The oracle (the field's availability ceiling) against its gimbal's joint limits: the cable
wrap, and the figures it was measured with unchanged where no limit is near."""

import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.core.control.field_agents import make_field_agents
from uwoc_ros.core.control.reference_agents import OracleAgent
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.params import load_params

FIELD = Path(__file__).resolve().parents[1] / 'config' / 'field.yaml'
QUIET = {'field.fading.enabled': False, 'field.bubbles.enabled': False,
         'field.gimbal.initial_error_rad': 0.0}


def _config(**overrides):
    return field_config_from_params(load_params([FIELD], overrides), str(FIELD))


def test_the_oracle_unwinds_its_cable_wrap():
    """The LOS turns 30°/s for 15 s (450°) on a pan that reaches ±200°: at the limit
    (6.7 s) the oracle turns back to the equivalent angle 360° away and points again once
    that turn is done (360° at the gimbal's 60°/s against the LOS's 30°/s, plus braking);
    it never leaves the joint range. Before the fix it rested at the limit for good."""
    rate_deg, limit_deg = 30.0, 200.0
    config = _config(**QUIET, **{
        'field.robot_b.motion.rate_rad_per_s': math.radians(rate_deg),
        'field.gimbal.joint_lower_rad': [-math.radians(limit_deg), -math.pi / 2],
        'field.gimbal.joint_upper_rad': [math.radians(limit_deg), math.pi / 2]})
    record = run_field(config, make_field_agents('oracle', config), range(2), steps=150)
    t = record.time_s
    error = np.degrees(record.pointing_error_rad)          # (N + 1, robot, run)
    pan = np.degrees(record.gimbal_angle_rad[:, :, 0])
    assert np.all(np.abs(pan) <= limit_deg + 1e-9)
    hit_s = limit_deg / rate_deg
    gimbal = config.robots[0].gimbal
    rate_max = math.degrees(gimbal.rate_limit_rad_per_s[0])
    accel = math.degrees(gimbal.accel_limit_rad_per_s2[0])
    unwound_s = hit_s + 360.0 / (rate_max + rate_deg) + 2.0 * (rate_max + rate_deg) / accel + 0.5
    assert np.all(error[(t > 1.0) & (t < hit_s - 0.2)] < 0.05)       # tracking before
    assert np.all(error[t > unwound_s] < 0.05)                       # and after the unwind
    assert np.max(error[(t > hit_s) & (t < unwound_s)]) > 90.0       # it did turn back
    assert np.all(np.abs(pan[t > unwound_s]) < limit_deg - 10.0)


def test_the_target_is_the_nearest_equivalent_inside_the_limits():
    oracle = OracleAgent(0.1, [1.0, 1.0], [5.0, 5.0], 1, [-2 * math.pi, -math.pi / 2],
                         [2 * math.pi, math.pi / 2])
    deg = math.radians
    los = np.array([[deg(10.0), 0.0], [deg(-170.0), deg(20.0)], [deg(179.0), 0.0]])
    gimbal = np.array([[deg(355.0), 0.0], [deg(185.0), 0.0], [deg(-359.0), 0.0]])
    error, at_limit = oracle.target_error(los, gimbal)
    # 355° → 370° is outside ±360°: back to 10°; 185° → 190° is inside; −359° → −181°
    np.testing.assert_allclose(np.degrees(error), [[-345.0, 0.0], [5.0, 20.0], [178.0, 0.0]],
                               atol=1e-9)
    assert not at_limit.any()
    narrow = OracleAgent(0.1, [1.0, 1.0], [5.0, 5.0], 1, [-deg(90.0), -deg(10.0)],
                         [deg(90.0), deg(10.0)])
    error, at_limit = narrow.target_error(np.array([[deg(120.0), deg(30.0)]]),
                                          np.array([[deg(80.0), 0.0]]))
    np.testing.assert_allclose(np.degrees(error), [[10.0, 10.0]], atol=1e-9)  # the limits
    assert at_limit.all()


@pytest.mark.parametrize('steps', [60])
def test_far_from_the_limits_the_oracle_is_unchanged(steps):
    """With the joint limits of field.yaml and no wrap in reach, the oracle's commands equal
    those of an oracle without limits bit for bit (the measured ceiling stands)."""
    config = _config()
    g = config.robots[0].gimbal
    free = [OracleAgent(config.sample_period_s, g.rate_limit_rad_per_s,
                        g.accel_limit_rad_per_s2, config.message_slots) for _ in (0, 1)]
    limited = make_field_agents('oracle', config)
    a = run_field(config, free, range(4), steps=steps)
    b = run_field(config, limited, range(4), steps=steps)
    np.testing.assert_array_equal(a.gimbal_angle_rad, b.gimbal_angle_rad)
    np.testing.assert_array_equal(a.bit_errors, b.bit_errors)
