"""Scan and search patterns of the 2-axis scanning estimator, as pure functions.

A scan offset s = [azimuth, elevation] (rad) is added to the boresight in the scan-centre frame
(``gimbal_frames`` F2). Both robots scan at the same time on *orthogonal* circles: robot slot m
visits the N points of a circle at the harmonic h_m of the base step (h = 1 and h = 3 for
N = 8), so over one period the regressors cos/sin(2 pi h_0 k / N) and cos/sin(2 pi h_1 k / N)
are orthogonal and each robot's photodiode signal, which depends on its own receiver error and
on the other robot's LED error, separates the two errors (docs/estimator.md):

    s_k = r_k [cos phi_k, sin phi_k],   phi_k = 2 pi h k / N                           (P1)

The radius follows the estimate's uncertainty and the link margin (P2), bounded by parameters;
the search when the link is lost is an Archimedean spiral of the centre (P3); the robots may
instead take turns on their own clocks (P4, :func:`turn_schedule`).
"""

from __future__ import annotations

import math

import numpy as np

#: Harmonics of the two scan slots on an 8-point circle: orthogonal over the 8-sample period.
SLOT_HARMONICS = (1, 3)


def circular_scan_offset(step: int, radius_rad: np.ndarray, points: int = 8,
                         harmonic: int = 1) -> np.ndarray:
    """Scan offset (P1) of sample ``step`` on an N-point circle at harmonic h.

    Parameters
    ----------
    step : int
        Sample index k (the robot's own clock).
    radius_rad : ndarray, shape (R,)
        Radius r_k per run (rad).
    points : int
        N, points per period (>= 3).
    harmonic : int
        h, 1 <= h < N / 2, coprime with N so that every point is visited.

    Returns
    -------
    ndarray, shape (R, 2)
        [azimuth, elevation] offsets (rad).
    """
    if points < 3 or not (1 <= harmonic < points / 2.0) or math.gcd(harmonic, points) != 1:
        raise ValueError(f'circular_scan_offset: need points >= 3 and 1 <= harmonic < points/2 '
                         f'coprime with points, got points={points!r}, harmonic={harmonic!r}')
    phase = 2.0 * math.pi * harmonic * (step % points) / points
    radius = np.asarray(radius_rad, dtype=float)
    return radius[:, None] * np.array([math.cos(phase), math.sin(phase)])


def adaptive_scan_radius(angle_std_rad: np.ndarray, gain_v: np.ndarray, noise_std_v: float,
                         receiver_width_rad: float, *, std_factor: float, min_rad: float,
                         max_rad: float, resolution_rad: float,
                         required_signal_v: float, lock_std_rad: float = 0.0) -> np.ndarray:
    """Scan radius (P2) from the estimate's uncertainty and the link margin.

    r = min(clip(max(std_factor * sigma_e, r_noise), min_rad, max_rad), r_link), where

    * sigma_e is the 1-sigma angle uncertainty (large while uncertain, small once locked);
    * r_noise = w^2 sigma_v / (2 K resolution) is the radius at which one sample resolves a
      pointing error of ``resolution`` at one noise std (first order of
      ln y = ln K - |e - s|^2 / w^2: d ln y / d e = 2 r / w^2 per unit of error along s), so the
      scan grows as the link margin K / sigma_v shrinks;
    * r_link = w sqrt(ln(K / required_signal_v)) is the largest scan that keeps the signal of
      an aligned link at the level the BER target needs; it overrides ``min_rad``;
    * locked: where sigma_e < ``lock_std_rad`` (0: never) the radius is ``min_rad`` whatever
      the rule above: with a multiplicative noise (fading) a small scan learns next to
      nothing, so the scan stays large until the estimate is good enough to stop it (the
      error counts the scan).

    Parameters
    ----------
    angle_std_rad : ndarray, shape (R,)
        sqrt of the largest eigenvalue of the angle covariance (rad).
    gain_v : ndarray, shape (R,)
        Estimated aligned signal K (V).
    noise_std_v : float
        Photodiode noise std (V).
    receiver_width_rad : float
        w of the receiver profile exp(-(psi / w)^2) (rad).
    std_factor, min_rad, max_rad, resolution_rad, required_signal_v : float
        The bounds (dimensionless, rad, rad, rad, V).
    lock_std_rad : float
        The angle std under which the scan drops to ``min_rad`` (rad; 0: never).

    Returns
    -------
    ndarray, shape (R,)
        Radius (rad).
    """
    if not (0.0 < min_rad <= max_rad) or std_factor < 0 or resolution_rad <= 0 \
            or noise_std_v <= 0 or required_signal_v < 0 or lock_std_rad < 0:
        raise ValueError('adaptive_scan_radius: need 0 < min_rad <= max_rad, std_factor >= 0, '
                         'resolution_rad > 0, noise_std_v > 0, required_signal_v >= 0, '
                         'lock_std_rad >= 0; got '
                         f'{min_rad!r}, {max_rad!r}, {std_factor!r}, {resolution_rad!r}, '
                         f'{noise_std_v!r}, {required_signal_v!r}, {lock_std_rad!r}')
    gain = np.maximum(np.asarray(gain_v, dtype=float), 1e-300)
    w2 = receiver_width_rad ** 2
    r_noise = w2 * noise_std_v / (2.0 * resolution_rad * gain)
    ratio = np.maximum(gain / max(required_signal_v, 1e-300), 1.0)
    r_link = receiver_width_rad * np.sqrt(np.log(ratio))
    std = np.asarray(angle_std_rad, dtype=float)
    radius = np.clip(np.maximum(std_factor * std, r_noise), min_rad, max_rad)
    radius = np.where(std < lock_std_rad, min_rad, radius)
    return np.minimum(radius, r_link)


def spiral_search_offset(search_step: np.ndarray, spacing_rad: float, step_rad: float,
                         max_rad: float) -> np.ndarray:
    """Archimedean spiral (P3): rho = spacing * theta / (2 pi), arc length ~ step per sample.

    The spiral restarts from its centre once rho would pass ``max_rad`` (the gimbal limit
    around the point where the link was lost).

    Parameters
    ----------
    search_step : ndarray of int, shape (R,)
        Samples since the search started.
    spacing_rad : float
        Radial distance between turns (rad), below the beam's width so nothing is missed.
    step_rad : float
        Arc length between consecutive samples (rad).
    max_rad : float
        Largest radius (rad).

    Returns
    -------
    ndarray, shape (R, 2)
        Offsets [azimuth, elevation] (rad) of the centre from the search origin.
    """
    if not (0.0 < spacing_rad <= max_rad) or step_rad <= 0:
        raise ValueError(f'spiral_search_offset: need 0 < spacing <= max and step > 0, got '
                         f'{spacing_rad!r}, {max_rad!r}, {step_rad!r}')
    a = spacing_rad / (2.0 * math.pi)
    # arc length of rho = a theta is ~ a theta^2 / 2 for theta >> 1: theta = sqrt(2 s / a)
    theta_max = max_rad / a
    samples_per_sweep = max(int(math.ceil(a * theta_max ** 2 / (2.0 * step_rad))), 1)
    s = (np.asarray(search_step) % samples_per_sweep) * step_rad
    theta = np.sqrt(2.0 * s / a)
    rho = a * theta
    return np.stack((rho * np.cos(theta), rho * np.sin(theta)), axis=-1)


def turn_schedule(step: int, slot: int, block: int, return_samples: int = 0
                  ) -> tuple[bool, bool]:
    """Turn-taking on the robots' own clocks (P4): whose turn sample ``step`` is.

    The clock is cut into blocks of ``block`` samples; slot 0 owns the even blocks, slot 1 the
    odd ones. In its turn a robot may scan and move its centre during the first ``block -
    return_samples`` samples (*active*) and spends the last ``return_samples`` going back to
    its centre and settling, so that the other robot sees its LED still throughout its own
    turn; out of its turn it holds still.

    Parameters
    ----------
    step : int
        Sample index k (>= 0) on the robot's own clock.
    slot : int
        0 or 1.
    block : int
        Samples per turn (>= 1).
    return_samples : int
        Samples at the end of a turn in which the robot only returns to its centre
        (0 <= return_samples < block).

    Returns
    -------
    (bool, bool)
        Whether sample ``step`` lies in this slot's turn, and whether it is active.
    """
    if slot not in (0, 1) or block < 1 or not 0 <= return_samples < block or step < 0:
        raise ValueError(f'turn_schedule: need slot 0 or 1, block >= 1, 0 <= return_samples < '
                         f'block and step >= 0, got step={step!r}, slot={slot!r}, '
                         f'block={block!r}, return_samples={return_samples!r}')
    mine = (step // block) % 2 == slot
    return mine, mine and step % block < block - return_samples
