"""The anchor EKF's measurement model compiled (numba): one pass per run.

:func:`anchor_measurement_rows` is ``anchor_ekf.anchor_measurement`` (E2)-(E4) element by
element, with the same IEEE operations in the same order (no fused multiply-add, no
fast-math), the same libm functions (numpy's float64 sin, cos, exp and arctan2 and numba's are
glibc's here) and the dot product of the two unit vectors summed as numpy's einsum sums three
products, (p0 + p2) + p1: the same bits (``test_kernels.py`` holds it equal to the numpy
model, at the peak and on non-finite states). Issue 17 item 5: the model was a third of the
anchor agent's step (≈ 25 numpy passes over the runs).
"""

from __future__ import annotations

import math

from numba import njit
import numpy as np

from uwoc_ros.core.world.kernels import boresight, cross_norm_dot


@njit(cache=True)
def anchor_measurement_rows(state, offset, width_rad, width_sq, y_hat_out, jacobian_out):
    """Predicted voltage and its Jacobian, in place.

    Parameters
    ----------
    state : ndarray, shape (R, 3)
        [gain (V), LOS azimuth (rad), LOS elevation (rad)] in the scan-centre frame.
    offset : ndarray, shape (R, 2)
        Scan offset [azimuth, elevation] (rad).
    width_rad, width_sq : float
        w of (E3) and w ** 2 (as Python computes it).
    y_hat_out : ndarray, shape (R,)
    jacobian_out : ndarray, shape (R, 3)
        Written.
    """
    for r in range(state.shape[0]):
        _measure(state[r, 0], state[r, 1], state[r, 2], offset[r, 0], offset[r, 1], width_rad,
                 width_sq, jacobian_out[r], y_hat_out, r)


@njit(cache=True)
def anchor_full_update_rows(x, p, y, offset, applied, valid, q, noise_var, width_rad, width_sq,
                            x_out, p_out, y_hat_out, innovation_out):
    """``AnchorEkf.full_update`` (E1)-(E6) of every run, in place: x and P of the prior (the
    centre rotation ``applied`` taken off the angles, ``q`` on P's diagonal), the measurement
    model, the gain K = P Cᵀ / S and the update, x1 clamped at 0; a run whose ``valid`` is
    False only predicts (K · 0, innovation 0). The sums of three products as numpy's einsum
    takes them for these shapes: P Cᵀ and C (P Cᵀ) as (p0 + p2) + p1, C P in order.
    """
    jacobian = np.empty(3)
    pct = np.empty(3)
    cp = np.empty(3)
    prior = np.empty((3, 3))
    for r in range(x.shape[0]):
        x0 = x[r, 0]
        x1 = x[r, 1] - applied[r, 0]
        x2 = x[r, 2] - applied[r, 1]
        _measure(x0, x1, x2, offset[r, 0], offset[r, 1], width_rad, width_sq, jacobian,
                 y_hat_out, r)
        for i in range(3):
            for j in range(3):
                prior[i, j] = p[r, i, j]
            prior[i, i] += q[i]
        for i in range(3):
            pct[i] = (prior[i, 0] * jacobian[0] + prior[i, 2] * jacobian[2]) \
                + prior[i, 1] * jacobian[1]
            cp[i] = (jacobian[0] * prior[0, i] + jacobian[1] * prior[1, i]) \
                + jacobian[2] * prior[2, i]
        s = ((jacobian[0] * pct[0] + jacobian[2] * pct[2]) + jacobian[1] * pct[1]) + noise_var
        mask = 1.0 if valid[r] else 0.0
        innovation = y[r] - y_hat_out[r] if valid[r] else 0.0
        innovation_out[r] = innovation
        prior_x = (x0, x1, x2)
        for i in range(3):
            gain = pct[i] / s * mask
            value = prior_x[i] + gain * innovation
            if i == 0 and not (value >= 0.0 or value != value):
                value = 0.0
            x_out[r, i] = value
            for j in range(3):
                p_out[r, i, j] = prior[i, j] - gain * cp[j]


@njit(cache=True, inline='always')
def _measure(gain, pan, tilt, pan_o, tilt_o, width_rad, width_sq, jacobian, y_hat_out, r):
    """One run of :func:`anchor_measurement_rows` (its Jacobian into ``jacobian``)."""
    a0, a1, a2 = boresight(pan_o, tilt_o)                 # f1: the offset's boresight
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    sin_psi, cos_psi = cross_norm_dot(a0, a1, a2, ct * cp, ct * sp, st)   # f2: the LOS's
    psi = math.atan2(sin_psi, cos_psi)
    ratio = psi / width_rad
    g = math.exp(-(ratio * ratio))
    dx_dpan = ct * (a1 * cp - a0 * sp)
    dx_dtilt = a2 * ct - st * (a0 * cp + a1 * sp)
    factor = 0.0 if sin_psi <= 0.0 else gain * 2.0 * psi * g / (width_sq * sin_psi)
    y_hat_out[r] = gain * g
    jacobian[0] = g
    jacobian[1] = factor * dx_dpan
    jacobian[2] = factor * dx_dtilt
