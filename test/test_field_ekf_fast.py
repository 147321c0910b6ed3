"""The scanning EKF's structure-of-arrays arithmetic (P as (8, 8, R), F P F^T and the scalar
update written along the runs) against the batched-matmul code it replaced
(``test/field_ekf_reference.py``): every call of a few hundred steps of a batch computes the
same as the old code to 1e-12, from the same state.

Both are the same function to rounding (the old one's BLAS uses fused multiply-adds, numpy's
elementwise operations do not), so over many steps the two filters drift apart as far as the
filter amplifies rounding: over the 300 steps here at most ~1e-9 relative in x and P (not
asserted; docs/field.md)."""

import dataclasses
import math

from field_ekf_reference import ReferenceScanningEkf
import numpy as np
import pytest

from uwoc_ros.core.estimation.field_ekf import (
    ANGLES,
    OTHER,
    THETA,
    ScanningEkf,
    ScanningEkfConfig,
)

RUNS = 300
STEPS = 300
#: Agreement: relative to each entry's scale (sqrt(P_ii P_jj) for P, |x_i| + sqrt(P_ii)
#: for x, with P_ii the larger of before and after the call: an update that shrinks a
#: variance cancels digits of the one before).
TOLERANCE = 1e-12
#: S = H P H^T + r (and the NIS) relative to their value: S sums terms of both signs.
TOLERANCE_S = 1e-11


def _drive(config, seed):
    """Both filters on one input sequence (a tan-like scan, P control from the estimate,
    weak, NaN and outlier samples, unknown other steps, restarts); the reference starts every
    call from the fast filter's state; yields both after every call."""
    rng = np.random.default_rng(seed)
    wr2, wt2 = config.receiver_width_rad ** 2, config.led_width_rad ** 2
    e = rng.normal(0.0, math.radians(8.0), (RUNS, 2))     # truth in the centre frames
    f = rng.normal(0.0, math.radians(8.0), (RUNS, 2))
    gain = rng.uniform(0.02, 0.5, RUNS)

    def sample(s_own, s_other, a, b):
        log_y = (np.log(gain) - np.sum((a - s_own) ** 2, axis=1) / wr2
                 - np.sum((b - s_other) ** 2, axis=1) / wt2)
        y = np.exp(log_y) + rng.normal(0.0, config.noise_std_v, RUNS)
        y[rng.random(RUNS) < 0.02] = np.nan
        y[rng.random(RUNS) < 0.02] *= 5.0                  # outliers for the gate
        return y

    fast, ref = ScanningEkf(config), ReferenceScanningEkf(config)
    radius = math.radians(2.0)
    for k in range(STEPS):
        phase = 2.0 * math.pi * k / 4
        s_own = np.tile([radius * math.cos(phase), radius * math.sin(phase)], (RUNS, 1))
        s_other = np.tile([radius * math.cos(phase / 2), radius * math.sin(phase / 2)],
                          (RUNS, 1))
        y = sample(s_own, s_other, e, f)
        y_other = sample(s_other, s_own, f, e)
        if k == 0:
            for ekf in (fast, ref):
                ekf.reset(y)
            yield fast, ref
            continue
        _copy_state(fast, ref)
        for ekf in (fast, ref):
            ekf.update_other(y_other, s_other, s_own)
        yield fast, ref
        _copy_state(fast, ref)
        for ekf in (fast, ref):
            ekf.rows = ekf.update(y, s_own, s_other)
        np.testing.assert_allclose(fast.rows, ref.rows, rtol=TOLERANCE, atol=0.0)
        yield fast, ref
        u = np.clip(0.5 * fast.x[:, ANGLES], -0.02, 0.02)
        u_other = np.clip(0.5 * fast.x[:, OTHER], -0.02, 0.02)
        known = rng.random(RUNS) < 0.9
        _copy_state(fast, ref)
        for ekf in (fast, ref):
            ekf.predict(u, u_other, known)
        e = e - u + rng.normal(0.0, 1e-4, (RUNS, 2))
        f = f - u_other
        yield fast, ref
        if k == 10:                # runs whose P lost positive definiteness: S < 0
            fast.P[:5, THETA, THETA] = -1.0
        if k % 50 == 25:
            mask = rng.random(RUNS) < 0.1
            _copy_state(fast, ref)
            for ekf in (fast, ref):
                ekf.reset_angles(mask, math.radians(3.0))
                ekf.x[mask, THETA] += 0.5
            yield fast, ref


def _copy_state(fast, ref):
    ref.variance_before = np.abs(np.einsum('rii->ri', fast.P))
    ref.x = fast.x.copy()
    ref.P = fast.P.copy()
    for name in ('gated', 'skipped'):
        setattr(ref, name, getattr(fast, name).copy())


def _assert_close(fast, ref):
    p_ref = ref.P
    scale = np.sqrt(np.maximum(np.abs(np.einsum('rii->ri', p_ref)),
                               getattr(ref, 'variance_before', 0.0)))
    np.testing.assert_array_less(np.abs(fast.P - p_ref),
                                 TOLERANCE * (scale[:, :, None] * scale[:, None, :]) + 1e-300)
    np.testing.assert_array_less(np.abs(fast.x - ref.x),
                                 TOLERANCE * (np.abs(ref.x) + scale) + 1e-300)
    for name in ('nis', 'nis_other', 'innovation_variance'):
        a, b = getattr(fast, name, None), getattr(ref, name, None)
        if b is None:
            continue
        assert np.array_equal(np.isnan(a), np.isnan(b)), name
        finite = np.isfinite(b)
        np.testing.assert_array_less(np.abs(a[finite] - b[finite]),
                                     TOLERANCE_S * np.abs(b[finite]) + 1e-300)
    for name in ('gated', 'skipped', 'updated', 'updated_other'):
        assert np.array_equal(getattr(fast, name), getattr(ref, name)), name


@pytest.mark.parametrize('changes', [
    {},                                             # the static (tan) tuning
    {'couple_gain_to_angles': False, 'initial_rate_std_rad_s': 1e-3,
     'rate_process_std_rad_s': 1e-4, 'angle_process_std_rad': 1e-4},
    {'relative_noise_std': 0.2, 'sample_period_s': 0.1, 'other_unknown_log_gain_std': 0.1},
])
def test_fast_filter_equals_the_matmul_filter_step_by_step(changes):
    config = dataclasses.replace(ScanningEkfConfig(initial_rate_std_rad_s=1e-4), **changes)
    calls, negative_s = 0, False
    for fast, ref in _drive(config, seed=17 + len(changes)):
        _assert_close(fast, ref)
        negative_s |= bool(np.any(getattr(ref, 'innovation_variance', 0.0) < 0.0))
        calls += 1
    assert calls >= 3 * (STEPS - 1)
    assert ref.gated.sum() > 0 and ref.skipped.sum() > 0      # the inputs exercised both
    assert negative_s


def test_covariance_view_writes_through_and_assigns():
    ekf = ScanningEkf()
    ekf.reset(np.full(3, 0.1))
    ekf.P[1, 2, 2] += 1.0
    assert ekf._p[2, 2, 1] == ekf.prior_variances()[2] + 1.0
    value = np.arange(3 * 64, dtype=float).reshape(3, 8, 8)
    ekf.P = value
    assert np.array_equal(ekf.P, value) and ekf._p.flags.c_contiguous
