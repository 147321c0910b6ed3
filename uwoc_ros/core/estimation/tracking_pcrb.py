"""Posterior Cramer-Rao bound of a LOS turning at a constant rate (the moving case, issue 16).

``pcrb`` bounds the static problem. Here e and f (the LOS in each robot's centre frame) each
move at a constant unknown rate, so the parameters are p = [theta, theta', e, f, w_e, w_f]
(rad, rad/s) with the linear Gaussian motion

    e_{k+1} = e_k + T w_e,   f_{k+1} = f_k + T w_f,   w and theta constant             (B2)

(the known centre steps only translate e and f). For a linear Gaussian motion the posterior
information obeys the Kalman information recursion J_{k+1} = (F J_k^-1 F^T)^-1 + J_{k+1}^meas
(Tichavsky et al.), with J^meas the joint information of both robots' samples at the true
values (``pcrb.joint_information``). The bound on the RMS error of e after n samples is
sqrt(trace([J_n^-1]_ee)), on the rate sqrt(trace([J_n^-1]_ww)).
"""

from __future__ import annotations

import numpy as np

from uwoc_ros.core.estimation.pcrb import joint_information, sample_information

#: p = [theta, theta', e_az, e_el, f_az, f_el, w_e (2), w_f (2)]; e at 2:4, w_e at 6:8.
TRACKING_SIZE = 10
E_BLOCK = slice(2, 4)
W_BLOCK = slice(6, 8)


def tracking_bound(own_scans_rad: np.ndarray, other_scans_rad: np.ndarray, log_gain: float,
                   noise_std_v: float, receiver_width_rad: float, led_width_rad: float,
                   sample_period_s: float, prior_angle_std_rad: float,
                   prior_rate_std_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(B2) bounds after each of n samples, at the aligned point (e = f = 0 at the samples).

    Parameters
    ----------
    own_scans_rad, other_scans_rad : ndarray, shape (n, 2)
        The scan offsets flown by this robot and the other, per sample (rad).
    log_gain : float
        ln K, the aligned signal (V).
    noise_std_v, receiver_width_rad, led_width_rad, sample_period_s : float
    prior_angle_std_rad, prior_rate_std_rad_s : float
        Prior stds of e, f and of their rates (the log gains get a std of 2).

    Returns
    -------
    angle_bound_rad, rate_bound_rad_s : ndarray, shape (n,)
    """
    own = np.asarray(own_scans_rad, dtype=float)
    other = np.asarray(other_scans_rad, dtype=float)
    if own.ndim != 2 or own.shape[1] != 2 or other.shape != own.shape:
        raise ValueError('tracking_bound: scans of shape (n, 2) each expected, got '
                         f'{own.shape} and {other.shape}')
    if not (prior_angle_std_rad > 0 and prior_rate_std_rad_s > 0 and sample_period_s > 0):
        raise ValueError('tracking_bound: priors and sample_period_s must be > 0')
    n = own.shape[0]
    zero = np.zeros((n, 2))
    theta = np.full(n, float(log_gain))
    args = (noise_std_v, receiver_width_rad, led_width_rad)
    measured = joint_information(sample_information(theta, zero, own, zero, other, *args),
                                 sample_information(theta, zero, other, zero, own, *args))
    F = np.eye(TRACKING_SIZE)
    for i in range(4):
        F[2 + i, 6 + i] = sample_period_s
    cov = np.diag([4.0, 4.0] + [prior_angle_std_rad ** 2] * 4 + [prior_rate_std_rad_s ** 2] * 4)
    angle = np.empty(n)
    rate = np.empty(n)
    for k in range(n):
        information = np.linalg.inv(cov)
        information[:6, :6] += measured[k]
        cov = np.linalg.inv(information)
        angle[k] = np.sqrt(np.trace(cov[E_BLOCK, E_BLOCK]))
        rate[k] = np.sqrt(np.trace(cov[W_BLOCK, W_BLOCK]))
        cov = F @ cov @ F.T
    return angle, rate


__all__ = ['tracking_bound']
