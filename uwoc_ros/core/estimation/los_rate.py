"""The LOS rate from the sequence of the filter's LOS estimates (a windowed line fit).

Per sample k and run, the filter's LOS estimate in the body frame is the direction of the
scan centre c_k offset by e_hat_k (``gimbal_frames`` F2): l_k = d(c_k, e_hat_k). The centre
is moved by the controller and e_hat by the filter, so l_k is the LOS alone. The last
``window`` directions, expressed in the current centre frame (offsets a_j), are fitted by a
line per axis, weighted by w_j = 1 / std_j^2 of the filter's angle estimate (least squares);
its slope is the LOS rate w_hat in that frame (rad/s):

    w_hat = sum_j w_j (t_j - t_w) a_j / sum_j w_j (t_j - t_w)^2,  t_w = sum w_j t_j / sum w_j
                                                                                    (R1)

A white error of std s on e_hat gives the slope a std s / (T sqrt(N (N^2 - 1) / 12)) (0.05
deg/s for s = 0.25 deg, N = 30, T = 0.1 s). w_hat per axis is the slope only where it
exceeds ``significance`` times its std estimated from the fit's residuals (R2), else 0, so
that a still LOS keeps w_hat = 0. A run's fit starts again (its window empty, w_hat 0)
where :meth:`LosRateEstimator.restart` is called; w_hat is given once the window is full.
"""

from __future__ import annotations

import numpy as np

from uwoc_ros.core.control.gimbal_frames import centre_frame_angles, offset_direction


class LosRateEstimator:
    """(R1), (R2) for R runs at once.

    Parameters
    ----------
    runs : int
    window : int
        N, samples of the fit (>= 3).
    sample_period_s : float
        T.
    significance : float
        Slopes under this many of their stds give w_hat = 0 (0: every slope is taken).

    Attributes
    ----------
    rate_rad_s : ndarray, shape (R, 2)
        The last w_hat (rad/s, centre frame of the last update).
    """

    def __init__(self, runs: int, window: int, sample_period_s: float,
                 significance: float = 0.0) -> None:
        if window < 3 or not sample_period_s > 0 or not significance >= 0:
            raise ValueError('LosRateEstimator: need window >= 3, sample_period_s > 0 and '
                             f'significance >= 0, got {window!r}, {sample_period_s!r}, '
                             f'{significance!r}')
        self.window = int(window)
        self.significance = float(significance)
        self._t = np.arange(self.window, dtype=float) * sample_period_s   # oldest first
        self._directions = np.zeros((runs, self.window, 3))
        self._weights = np.zeros((runs, self.window))
        self.count = np.zeros(runs, dtype=np.int64)
        self.rate_rad_s = np.zeros((runs, 2))

    def restart(self, runs: np.ndarray) -> None:
        """Empty the window of the runs in the boolean mask ``runs``; their w_hat is 0."""
        self.count[runs] = 0
        self.rate_rad_s[runs] = 0.0

    def update(self, centre_rad: np.ndarray, estimate_rad: np.ndarray,
               std_rad: np.ndarray) -> np.ndarray:
        """Add l_k = d(c_k, e_hat_k) with weight 1 / std^2; return w_hat (R, 2) in the frame
        of ``centre_rad`` (rad/s; 0 where the window is not full)."""
        for buf in (self._directions, self._weights):
            buf[:, :-1] = buf[:, 1:]
        self._directions[:, -1] = offset_direction(centre_rad, estimate_rad)
        self._weights[:, -1] = 1.0 / np.maximum(std_rad, 1e-6) ** 2
        self.count += 1
        full = self.count >= self.window
        self.rate_rad_s[~full] = 0.0
        if full.any():
            self.rate_rad_s[full] = self._fit(centre_rad[full], self._directions[full],
                                              self._weights[full])
        return self.rate_rad_s

    def _fit(self, centre: np.ndarray, directions: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(R1), (R2) for the full windows (F runs)."""
        runs, n = directions.shape[:2]
        a = centre_frame_angles(np.repeat(centre, n, axis=0),
                                directions.reshape(-1, 3)).reshape(runs, n, 2)
        total = w.sum(axis=1)
        t = self._t - (w @ self._t / total)[:, None]
        wt = w * t
        slope = np.einsum('rj,rja->ra', wt, a) / np.sum(wt * t, axis=1)[:, None]
        mean = np.einsum('rj,rja->ra', w, a) / total[:, None]
        residual = a - mean[:, None, :] - slope[:, None, :] * t[:, :, None]
        variance = np.einsum('rj,rja->ra', w, residual ** 2) / total[:, None]
        slope_std = np.sqrt(variance / np.sum(t * t, axis=1)[:, None] * n / (n - 2))
        return np.where(np.abs(slope) > self.significance * slope_std, slope, 0.0)


__all__ = ['LosRateEstimator']
