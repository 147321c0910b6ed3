"""The tracking bound of a LOS turning at a constant rate (core/estimation/tracking_pcrb)."""

import math

import numpy as np
import pytest

from uwoc_ros.core.estimation.pcrb import (
    joint_angle_bound_rad,
    joint_information,
    sample_information,
)
from uwoc_ros.core.estimation.scan_patterns import circular_scan_offset
from uwoc_ros.core.estimation.tracking_pcrb import tracking_bound

WR, WT, SIGMA, T = math.radians(15.0), math.radians(11.0), 1.2e-4, 0.1


def scans(n, radius_deg=0.3):
    r = np.array([math.radians(radius_deg)])
    own = np.concatenate([circular_scan_offset(k, r, 8, 1) for k in range(n)])
    other = np.concatenate([circular_scan_offset(k, r, 16, 1) for k in range(n)])
    return own, other


def test_a_vanishing_rate_prior_gives_the_static_bound():
    """With the rate known (its prior std -> 0) (B2) is the static problem: the bound after
    n samples equals the static joint bound over the same samples with the same prior."""
    own, other = scans(12)
    angle, rate = tracking_bound(own, other, math.log(0.8), SIGMA, WR, WT, T,
                                 math.radians(1.0), 1e-12)
    zero = np.zeros((12, 2))
    theta = np.full(12, math.log(0.8))
    info = joint_information(sample_information(theta, zero, own, zero, other, SIGMA, WR, WT),
                             sample_information(theta, zero, other, zero, own, SIGMA, WR, WT))
    prior = np.diag([1 / 4.0, 1 / 4.0] + [1 / math.radians(1.0) ** 2] * 4)
    static = joint_angle_bound_rad((prior + info.sum(axis=0))[None])[0]
    assert angle[-1] == pytest.approx(static, rel=1e-6)
    assert rate[-1] < 1e-11


def test_an_unknown_rate_costs_angle_information_and_is_learnt():
    """An unknown rate makes the angle bound larger than with the rate known, and both bounds
    fall with the samples; on field.yaml's numbers they end far under the 0.5 deg target."""
    own, other = scans(40)
    args = (own, other, math.log(0.8), SIGMA, WR, WT, T, math.radians(1.0))
    moving, rate = tracking_bound(*args, math.radians(10.0))
    known, _ = tracking_bound(*args, 1e-12)
    assert np.all(moving >= known * (1 - 1e-9))
    assert moving[-1] < moving[9] < moving[0] and rate[-1] < rate[9]
    assert moving[9] < math.radians(0.5) and rate[-1] < math.radians(0.1)
    with pytest.raises(ValueError, match='tracking_bound'):
        tracking_bound(own[:, :1], other, 0.0, SIGMA, WR, WT, T, 1.0, 1.0)
