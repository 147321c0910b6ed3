"""Posterior Cramér-Rao bound of the static pointing problem, NIS bands, observability.

Static case: theta, e and f constant up to the known centre steps (which only translate e and f,
so they move information without changing it). For y_k ~ N(mu_k(p), sigma^2), p = [theta, e, f]
and mu_k = exp(z_k) of (X2) in ``field_ekf``, the Fisher information of sample k is

    J_k = (d mu_k / d p)^T (d mu_k / d p) / sigma^2 = (y_k / sigma)^2 (d z_k / d p)^T (d z_k / d p)

evaluated at the *true* parameters and the scan actually flown, and the posterior (Bayesian)
information after n samples is J_0 + sum_k J_k with J_0 the prior's inverse covariance (Van
Trees). The bound on the RMS error of e is sqrt(trace([J^-1]_ee)) (B1).
"""

from __future__ import annotations

import numpy as np
from scipy.special import gammaincinv

from uwoc_ros.core.estimation.field_ekf import log_signal_model

#: Indices of e (own azimuth, elevation) in p = [theta, e_az, e_el, f_az, f_el].
OWN_ANGLES = slice(1, 3)


def sample_information(theta: np.ndarray, own_rad: np.ndarray, own_scan_rad: np.ndarray,
                       other_rad: np.ndarray, other_scan_rad: np.ndarray, noise_std_v: float,
                       receiver_width_rad: float, led_width_rad: float) -> np.ndarray:
    """Fisher information J_k of one sample about p = [theta, e, f] at the true values.

    Parameters
    ----------
    theta : ndarray, shape (R,)
        ln K, true.
    own_rad, other_rad : ndarray, shape (R, 2)
        True e and f (rad).
    own_scan_rad, other_scan_rad : ndarray, shape (R, 2)
        The scan offsets flown (rad).
    noise_std_v, receiver_width_rad, led_width_rad : float

    Returns
    -------
    ndarray, shape (R, 5, 5)
    """
    if noise_std_v <= 0:
        raise ValueError(f'sample_information: noise_std_v must be > 0, got {noise_std_v!r}')
    z, jac = log_signal_model(theta, own_rad, own_scan_rad, other_rad, other_scan_rad,
                              receiver_width_rad, led_width_rad)
    weight = np.exp(2.0 * z) / noise_std_v ** 2
    return weight[:, None, None] * jac[:, :, None] * jac[:, None, :]


#: Joint parameters of one robot: [theta, theta_other, e_az, e_el, f_az, f_el]; where the five
#: parameters [theta, e, f] of its own sample and [theta', f, e] of the other's land in them.
JOINT_FROM_OWN = (0, 2, 3, 4, 5)
JOINT_FROM_OTHER = (1, 4, 5, 2, 3)


def joint_information(own: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Information (R, 6, 6) about [theta, theta', e, f] of one robot's sample (``own``,
    about [theta, e, f]) and the other robot's (``other``, about [theta', f, e] from its side:
    its own error is this robot's f, its LED sees e), both (R, 5, 5)."""
    out = np.zeros(own.shape[:-2] + (6, 6))
    for part, where in ((own, JOINT_FROM_OWN), (other, JOINT_FROM_OTHER)):
        idx = np.asarray(where)
        out[..., idx[:, None], idx[None, :]] += part
    return out


def joint_angle_bound_rad(information: np.ndarray) -> np.ndarray:
    """(B1) for the joint parameters: sqrt(trace of the e block of J^-1) (rad), shape (R,)."""
    cov = np.linalg.inv(information)
    return np.sqrt(cov[:, 2, 2] + cov[:, 3, 3])


def own_angle_bound_rad(information: np.ndarray) -> np.ndarray:
    """(B1): sqrt(trace of the e block of J^-1), the bound on the 2-D RMS error of e (rad).

    Parameters
    ----------
    information : ndarray, shape (R, 5, 5)

    Returns
    -------
    ndarray, shape (R,)
    """
    cov = np.linalg.inv(information)
    return np.sqrt(np.trace(cov[:, OWN_ANGLES, OWN_ANGLES], axis1=1, axis2=2))


def nis_band(samples: np.ndarray, dof: int = 1, confidence: float = 0.95
             ) -> tuple[np.ndarray, np.ndarray]:
    """Two-sided band of the time-averaged NIS of N samples: chi2(dof N) / N (X5).

    Parameters
    ----------
    samples : ndarray of int, shape (R,)
        N per run (>= 1).
    dof : int
        Measurement dimension.
    confidence : float
        Two-sided probability of the band.

    Returns
    -------
    low, high : ndarray, shape (R,)
    """
    n = np.asarray(samples, dtype=float)
    if np.any(n < 1) or dof < 1 or not (0.0 < confidence < 1.0):
        raise ValueError(f'nis_band: need samples >= 1, dof >= 1, 0 < confidence < 1; got min '
                         f'{n.min() if n.size else None!r}, {dof!r}, {confidence!r}')
    tail = 0.5 * (1.0 - confidence)
    total = dof * n
    # the chi2(k) quantile 2 P^-1(k/2, q) (regularised lower incomplete gamma), the function
    # scipy.stats.chi2.ppf evaluates, without importing scipy.stats (0.6 s per process)
    return (2.0 * gammaincinv(0.5 * total, tail) / n,
            2.0 * gammaincinv(0.5 * total, 1.0 - tail) / n)


def observability_condition(whitened_rows: np.ndarray) -> np.ndarray:
    """Condition number of the stacked whitened Jacobian over a window (inf if rank-deficient).

    Parameters
    ----------
    whitened_rows : ndarray, shape (R, W, n)
        d z / d p times y / sigma of the last W samples (zero rows where unused).

    Returns
    -------
    ndarray, shape (R,)
        sqrt(lambda_max / lambda_min) of the windowed information sum_k H_k^T H_k.
    """
    info = np.einsum('rwi,rwj->rij', whitened_rows, whitened_rows)
    lam = np.linalg.eigvalsh(info)
    with np.errstate(divide='ignore', invalid='ignore'):
        cond = np.sqrt(lam[:, -1] / lam[:, 0])
    return np.where(lam[:, 0] > 1e-12 * np.maximum(lam[:, -1], 1e-300), cond, np.inf)
