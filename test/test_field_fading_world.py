"""The world's own fading: σ_I² and τc recovered from a long draw of the faded power that the
field world puts on its channel sub-steps (the physics test checks the AR(1) block alone)."""

import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.core.world import link_budget
from uwoc_ros.core.world.field import FieldWorld
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.core.world.robot_io import RobotAction
from uwoc_ros.params import load_params

FIELD = Path(__file__).resolve().parents[1] / 'config' / 'field.yaml'


@pytest.mark.parametrize('sigma_i2, tau_c', [(0.1, 0.01), (0.3, 0.025)])
def test_sigma_i2_and_tau_c_recovered_from_the_world(sigma_i2, tau_c):
    """Both robots aligned and still, no bubbles: each sub-step's power over the aligned
    power is the fade I(t). Over 40 runs × 15 s (≥ 24 000 τc) the estimates of var I / E[I]²
    and of the 1/e time of ln I have a standard error near 1 %; the tolerance is 5 %."""
    config = field_config_from_params(load_params([FIELD], {
        'field.bubbles.enabled': False, 'field.robot_b.motion.kind': 'static',
        'field.gimbal.initial_error_rad': 0.0, 'field.fading.scintillation_index': sigma_i2,
        'field.fading.coherence_time_s': tau_c}), str(FIELD))
    runs, steps = 40, 150
    world = FieldWorld(config, runs=runs, horizon_steps=steps)
    world.reset()
    still = RobotAction(np.zeros((runs, 2)), np.zeros((runs, 0)), np.zeros((runs, 2)))
    aligned = link_budget.aligned_power_w(config, 5.0)
    fades = [[], []]
    for _ in range(steps):
        world.step([still, still])
        for direction in (0, 1):
            fades[direction].append(world._power[direction] / aligned)  # (R, M) this sample
    dt = config.sample_period_s / world.channel_substeps
    lag = round(tau_c / dt)
    for direction in (0, 1):
        intensity = np.concatenate(fades[direction], axis=1)       # (R, steps · M)
        assert intensity.mean() == pytest.approx(1.0, abs=0.02)
        assert intensity.var() / intensity.mean() ** 2 == pytest.approx(sigma_i2, rel=0.05)
        log_i = np.log(intensity)
        centred = log_i - log_i.mean()
        corr = np.mean(centred[:, lag:] * centred[:, :-lag]) / np.mean(centred ** 2)
        assert -lag * dt / math.log(corr) == pytest.approx(tau_c, rel=0.05)
    # independent directions by default (field.fading.direction_correlation 0)
    both = [np.log(np.concatenate(f, axis=1)).ravel() for f in fades]
    assert abs(np.corrcoef(both[0], both[1])[0, 1]) < 0.03
