"""The scanning EKF's covariance arithmetic as it was before the structure-of-arrays rewrite
(``core/estimation/field_ekf.py`` at 84ab53c: P as (R, 8, 8), F P F^T by two batched matmuls,
the update by einsum): the reference the fast path is tested against (to 1e-12)."""

from __future__ import annotations

import math

import numpy as np

from uwoc_ros.core.estimation.field_ekf import (
    ANGLES,
    E_AZ,
    E_EL,
    F_AZ,
    F_EL,
    OTHER,
    RATES,
    STATE_SIZE,
    STATIC_PARAMETERS,
    THETA,
    THETA_OTHER,
    W_AZ,
    W_EL,
    ScanningEkfConfig,
    log_signal_model,
    transition,
)


class ReferenceScanningEkf:
    """The EKF of (X1)-(X5) for R runs of one robot.

    Attributes
    ----------
    x : ndarray, shape (R, 7)
    P : ndarray, shape (R, 7, 7)
    nis : ndarray, shape (R,)
        NIS of the last update (NaN where no update ran).
    updated : ndarray of bool, shape (R,)
        Whether the last sample was used.
    gated, skipped : ndarray of int, shape (R,)
        Samples down-weighted by the gate (X4), samples skipped (too weak or non-finite).
    innovation_variance : ndarray, shape (R,)
        S of the last scalar update (own or other's sample; NaN where it was not used).
    """

    def __init__(self, config: ScanningEkfConfig | None = None) -> None:
        self.config = config or ScanningEkfConfig()
        c = self.config
        T = c.sample_period_s
        self.F = np.eye(STATE_SIZE)
        self.F[E_AZ, W_AZ] = self.F[E_EL, W_EL] = T
        self._q = np.zeros(STATE_SIZE)
        self._q[THETA] = self._q[THETA_OTHER] = c.log_gain_process_std ** 2
        self._q[ANGLES] = c.angle_process_std_rad ** 2
        self._q[RATES] = c.rate_process_std_rad_s ** 2
        self._q[OTHER] = c.other_angle_process_std_rad ** 2
        self.runs = 0

    def reset(self, y_v: np.ndarray) -> None:
        """Start R runs from the first sample: theta = ln y, e = w = f = 0, P = prior."""
        c = self.config
        y = np.asarray(y_v, dtype=float)
        runs = y.shape[0]
        self.runs = runs
        self.x = np.zeros((runs, STATE_SIZE))
        floor = c.min_signal_snr * c.noise_std_v
        self.x[:, THETA] = np.log(np.where(np.isfinite(y), np.maximum(y, floor), floor))
        self.x[:, THETA_OTHER] = self.x[:, THETA]        # a symmetric link, until it reports
        self.P = np.zeros((runs, STATE_SIZE, STATE_SIZE))
        self.P[:] = np.diag(self.prior_variances())
        self.nis = np.full(runs, np.nan)
        self.updated = np.zeros(runs, dtype=bool)
        self.nis_other = np.full(runs, np.nan)
        self.updated_other = np.zeros(runs, dtype=bool)
        self.gated = np.zeros(runs, dtype=np.int64)
        self.skipped = np.zeros(runs, dtype=np.int64)

    def prior_variances(self) -> np.ndarray:
        """Diagonal of P0, shape (7,)."""
        c = self.config
        p0 = np.empty(STATE_SIZE)
        p0[THETA] = p0[THETA_OTHER] = c.initial_log_gain_std ** 2
        p0[ANGLES] = p0[OTHER] = c.initial_angle_std_rad ** 2
        p0[RATES] = c.initial_rate_std_rad_s ** 2
        return p0

    def reset_angles(self, mask: np.ndarray, angle_std_rad: float) -> None:
        """Restart e and w of the runs in ``mask`` (after a search): mean 0, given std."""
        if not mask.any():
            return
        c = self.config
        self.x[mask, E_AZ:W_EL + 1] = 0.0
        self.P[mask, E_AZ:W_EL + 1, :] = 0.0
        self.P[mask, :, E_AZ:W_EL + 1] = 0.0
        for i in (E_AZ, E_EL):
            self.P[mask, i, i] = angle_std_rad ** 2
        for i in (W_AZ, W_EL):
            self.P[mask, i, i] = c.initial_rate_std_rad_s ** 2

    def predict(self, own_step_rad: np.ndarray, other_step_rad: np.ndarray,
                other_known: np.ndarray) -> None:
        """(X1): propagate by one sample with the centre steps of both robots.

        Parameters
        ----------
        own_step_rad, other_step_rad : ndarray, shape (R, 2)
            u and u' (rad).
        other_known : ndarray of bool, shape (R,)
            Whether u' (and the other's scan) came in a message; else f gets the larger noise.
        """
        c = self.config
        if c.prediction == 'unscented':
            self._predict_unscented(own_step_rad, other_step_rad)
            extra = np.zeros((self.runs, 2))
        else:
            extra = self._predict_linearised(own_step_rad, other_step_rad)
        idx = np.arange(STATE_SIZE)
        self.P[:, idx, idx] += self._q
        self.P[:, THETA, THETA] += extra[:, 0]
        self.P[:, THETA_OTHER, THETA_OTHER] += extra[:, 1]
        lost = ~np.asarray(other_known, dtype=bool)
        if lost.any():
            extra = c.other_angle_lost_std_rad ** 2 - c.other_angle_process_std_rad ** 2
            # the other's step was expected as G f_hat; its own estimate differs from ours by
            # Sigma = factor P_f: f gains Sigma, theta the second-order change of the signal,
            # (tr Sigma / w_tx^2)^2 (its first order vanishes at the new centre)
            p_f = self.P[lost][:, OTHER, OTHER]
            block = np.ix_(lost, [F_AZ, F_EL], [F_AZ, F_EL])
            self.P[block] += c.other_step_uncertainty_factor * p_f
            self.P[lost, F_AZ, F_AZ] += extra
            self.P[lost, F_EL, F_EL] += extra
            trace = c.other_step_uncertainty_factor * (p_f[:, 0, 0] + p_f[:, 1, 1])
            self.P[lost, THETA, THETA] += ((trace / c.led_width_rad ** 2) ** 2
                                           + c.other_unknown_log_gain_std ** 2)
            self.P[lost, THETA_OTHER, THETA_OTHER] += ((trace / c.receiver_width_rad ** 2) ** 2
                                                       + c.other_unknown_log_gain_std ** 2)

    def _predict_linearised(self, own_step_rad: np.ndarray, other_step_rad: np.ndarray
                            ) -> np.ndarray:
        """(X1) by linearisation (EKF); returns the extra variance of theta (decoupled)."""
        c = self.config
        x = self.x
        T = c.sample_period_s
        wr2 = c.receiver_width_rad ** 2
        wt2 = c.led_width_rad ** 2
        e = x[:, ANGLES].copy()
        d = T * x[:, RATES] - own_step_rad
        F = np.broadcast_to(self.F, self.P.shape).copy()
        g_e = -2.0 * d / wr2
        g_w = -2.0 * T * (e + d) / wr2
        g_f = 2.0 * other_step_rad / wt2
        extra = np.zeros((self.runs, 2))
        p_old = self.P
        # theta sees e through w_rx and f through w_tx; the other's theta the other way round
        for col, (w_e2, w_f2) in enumerate(((wr2, wt2), (wt2, wr2))):
            row = (THETA, THETA_OTHER)[col]
            ge, gw, gf = g_e * wr2 / w_e2, g_w * wr2 / w_e2, g_f * wt2 / w_f2
            if c.couple_gain_to_angles:
                F[:, row, ANGLES] = ge
                F[:, row, RATES] = gw
                F[:, row, OTHER] = gf
            else:                   # the change of theta as noise, without its correlations
                extra[:, col] = (np.einsum('ri,rij,rj->r', ge, p_old[:, ANGLES, ANGLES], ge)
                                 + np.einsum('ri,rij,rj->r', gw, p_old[:, RATES, RATES], gw)
                                 + np.einsum('ri,rij,rj->r', gf, p_old[:, OTHER, OTHER], gf))
        # second-order term of the mean: E[2 e.d + |d|^2] adds 2 T tr P_ew + T^2 tr P_ww
        p_ew = self.P[:, E_AZ, W_AZ] + self.P[:, E_EL, W_EL]
        p_ww = self.P[:, W_AZ, W_AZ] + self.P[:, W_EL, W_EL]
        self.x = transition(x, own_step_rad, other_step_rad, T, wr2, wt2)
        self.x[:, THETA] -= (2.0 * T * p_ew + T * T * p_ww) / wr2
        self.x[:, THETA_OTHER] -= (2.0 * T * p_ew + T * T * p_ww) / wt2
        self.P = F @ self.P @ np.swapaxes(F, 1, 2)
        return extra

    def _predict_unscented(self, own_step_rad: np.ndarray, other_step_rad: np.ndarray) -> None:
        """(X1) by the 2n-point unscented (cubature) rule: points x +- sqrt(n) columns of
        chol(P), equal weights 1 / 2n (Merwe's scaled points with alpha = 1, beta = kappa = 0)."""
        c = self.config
        n = STATE_SIZE
        try:
            root = np.linalg.cholesky(self.P)
        except np.linalg.LinAlgError:              # not positive definite in some run
            vals, vecs = np.linalg.eigh(self.P)
            root = vecs * np.sqrt(np.maximum(vals, 0.0))[:, None, :]
        cols = math.sqrt(n) * np.swapaxes(root, 1, 2)
        points = self.x[:, None, :] + np.concatenate((cols, -cols), axis=1)     # (R, 2n, n)
        runs = self.runs
        moved = transition(points.reshape(runs * 2 * n, n),
                           np.repeat(own_step_rad, 2 * n, axis=0),
                           np.repeat(other_step_rad, 2 * n, axis=0), c.sample_period_s,
                           c.receiver_width_rad ** 2, c.led_width_rad ** 2
                           ).reshape(runs, 2 * n, n)
        self.x = moved.mean(axis=1)
        dev = moved - self.x[:, None, :]
        self.P = np.einsum('rki,rkj->rij', dev, dev) / (2 * n)

    def update(self, y_v: np.ndarray, own_scan_rad: np.ndarray,
               other_scan_rad: np.ndarray) -> np.ndarray:
        """(X2)-(X5): update with one own sample per run; returns the static Jacobian (R, 5).

        The returned rows are d z / d [theta, e, f] scaled by y / sigma (whitened), zero where
        the sample was not used: the caller stacks them for the observability figure.
        """
        c = self.config
        x = self.x
        z_hat, jac5 = log_signal_model(x[:, THETA], x[:, ANGLES], own_scan_rad, x[:, OTHER],
                                       other_scan_rad, c.receiver_width_rad, c.led_width_rad)
        H = np.zeros((self.runs, STATE_SIZE))
        H[:, STATIC_PARAMETERS] = jac5
        usable, y_safe, nis = self._scalar_update(y_v, z_hat, H)
        self.nis = nis
        self.updated = usable
        return np.where(usable[:, None], jac5 * (y_safe / c.noise_std_v)[:, None], 0.0)

    def update_other(self, y_other_v: np.ndarray, other_scan_rad: np.ndarray,
                     own_scan_rad: np.ndarray) -> None:
        """(X6): the other robot's sample of the *same* instant as the state (sent over the
        link, applied before the next prediction): z' = theta' + (2 f.s' - |s'|^2) / w_rx^2
        + (2 e.s - |s|^2) / w_tx^2, its receiver error f, its LED's view of e."""
        c = self.config
        x = self.x
        z_hat, jac5 = log_signal_model(x[:, THETA_OTHER], x[:, OTHER], other_scan_rad,
                                       x[:, ANGLES], own_scan_rad, c.receiver_width_rad,
                                       c.led_width_rad)
        H = np.zeros((self.runs, STATE_SIZE))
        H[:, (THETA_OTHER, F_AZ, F_EL, E_AZ, E_EL)] = jac5
        usable, _, nis = self._scalar_update(y_other_v, z_hat, H)
        self.nis_other = nis
        self.updated_other = usable

    def _scalar_update(self, y_v: np.ndarray, z_hat: np.ndarray, H: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gated Kalman update with z = ln y (X2, X4); returns (usable, y, raw NIS or NaN)."""
        c = self.config
        y = np.asarray(y_v, dtype=float)
        usable = np.isfinite(y) & (y > c.min_signal_snr * c.noise_std_v)
        self.skipped += ~usable
        y_safe = np.where(usable, y, 1.0)
        r = (c.noise_std_v / y_safe) ** 2 + math.log1p(c.relative_noise_std ** 2)   # (X2)
        innovation = np.log(y_safe) - z_hat
        PH = np.einsum('rij,rj->ri', self.P, H)
        s = np.einsum('ri,ri->r', H, PH) + r
        nis = innovation ** 2 / s
        self.innovation_variance = np.where(usable, s, np.nan)   # of the last update
        gate = usable & (nis > c.gate_nis)                                     # (X4)
        self.gated += gate
        s_eff = np.where(gate, innovation ** 2 / c.gate_nis, s)
        gain = np.where(usable[:, None], PH / s_eff[:, None], 0.0)
        self.x = self.x + gain * innovation[:, None]
        updated = gain[:, :, None] * PH[:, None, :]     # two (R, n, n) buffers, not four
        np.subtract(self.P, updated, out=updated)
        self.P = np.add(updated, np.swapaxes(updated, 1, 2))
        self.P *= 0.5
        return usable, y_safe, np.where(usable, nis, np.nan)                   # (X5)

    def angle_std_rad(self) -> np.ndarray:
        """sqrt of the largest eigenvalue of P_e (rad), shape (R,)."""
        a = self.P[:, E_AZ, E_AZ]
        b = self.P[:, E_AZ, E_EL]
        d = self.P[:, E_EL, E_EL]
        lam = 0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b * b)
        return np.sqrt(np.maximum(lam, 0.0))
