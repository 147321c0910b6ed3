"""Our 2-axis scanning EKF for one robot's photodiode, batched over Monte Carlo runs.

State per run (SI): x = [theta, e_az, e_el, w_az, w_el, f_az, f_el, theta'] with

* theta = ln y_c, y_c (V) the noiseless signal with both robots pointing at their scan centres
  (source, channel and both profiles at the centres' errors);
* e = [azimuth, elevation] (rad) of the line of sight (LOS) in this robot's scan-centre frame
  (its receiver's pointing error is s - e for a scan offset s);
* w (rad/s) the rate of e due to the LOS rotation (estimated);
* f (rad) the LOS in the *other* robot's scan-centre frame: its LED error (LED and photodiode
  share a gimbal, so f is also the other robot's receiver error);
* theta' = ln y'_c, the other robot's signal at the centres (state index 7), for its samples.

With Gaussian profiles exp(-(psi / w)^2) in the small-angle metric psi^2 = |a - b|^2, ln y is
*linear* in this state: for y = K g(psi_rx) h(psi_tx) + v and theta = ln K - |e|^2 / w_rx^2
- |f|^2 / w_tx^2,

    z_k = ln y_k = theta + (2 e.s_k - |s_k|^2) / w_rx^2 + (2 f.s'_k - |s'_k|^2) / w_tx^2
          + v_k / y_k                                                                    (X2)

so the update is exact (a Kalman update, variance (sigma / y)^2 to first order in v / y),
with s, s' the scan offsets of both robots (own: known; other: from its message) and w_rx,
w_tx the 1/e half-widths of the receiver and LED profiles. The nonlinearity moves to the
prediction (T the sample period, u this robot's centre step after the last sample, a known
input from its own command / encoders, u' the other robot's, received over the link):

    e+ = e + d,  d = T w - u,   w+ = w,   f+ = f - u',
    theta+ = theta - (2 e.d + |d|^2) / w_rx^2 + (2 f.u' - |u'|^2) / w_tx^2,   + noise        (X1)

(the centres moved, so the signal at the centres changes), linearised per run. Samples under
``min_signal_snr`` noise stds carry no usable log and are skipped (counted). Each update is
gated: a sample whose normalised innovation squared (NIS) exceeds ``gate_nis`` is down-weighted
to NIS = gate_nis (its variance inflated) and counted (X4). The raw NIS of every update is kept
for the consistency test (X5).

The other robot's sample of the same instant, sent over the link, is a second measurement
(X6): z' = theta' + (2 f.s' - |s'|^2) / w_rx^2 + (2 e.s - |s|^2) / w_tx^2 (its receiver error
is f, its LED's view of this robot is e), applied before the next prediction; theta' follows
(X1) with the widths swapped. It carries e through the sharper LED profile.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

#: State layout.
THETA, E_AZ, E_EL, W_AZ, W_EL, F_AZ, F_EL, THETA_OTHER = range(8)
STATE_SIZE = 8
ANGLES = slice(E_AZ, E_EL + 1)
RATES = slice(W_AZ, W_EL + 1)
OTHER = slice(F_AZ, F_EL + 1)
#: The parameters of the static model (no rates): theta, e, f (indices into the state).
STATIC_PARAMETERS = (THETA, E_AZ, E_EL, F_AZ, F_EL)
#: How (X1) propagates the covariance: linearised (EKF) or by the unscented (cubature) rule.
PREDICTIONS = ('ekf', 'unscented')
#: The photodiode noise of the anchor's simulation (NodeEKF.m R_system), V.
TAN_NOISE_STD_V = 5.15e-4


@dataclass(frozen=True)
class ScanningEkfConfig:
    """Model and tuning of :class:`ScanningEkf` (SI).

    Attributes
    ----------
    noise_std_v : float
        Photodiode noise std (V): the sensor's specification, the filter's R.
    receiver_width_rad, led_width_rad : float
        1/e half-widths of the receiver and LED profiles (rad).
    sample_period_s : float
        T (s).
    initial_log_gain_std : float
        Prior std of theta around ln y of the first sample.
    initial_angle_std_rad, initial_rate_std_rad_s : float
        Prior std of e and f (rad) and of w (rad/s), means 0.
    log_gain_process_std, angle_process_std_rad, rate_process_std_rad_s : float
        Process noise std per sample of theta, e (rad) and w (rad/s). The defaults are the
        static tuning (tan model: no LOS motion; the rate is held at 0 by its tiny prior);
        a moving LOS needs ``initial_rate_std_rad_s`` and ``rate_process_std_rad_s`` raised
        (not yet validated: docs/estimator.md).
    other_angle_process_std_rad : float
        Process noise std per sample of f when the other robot's message arrived (rad).
    other_angle_lost_std_rad : float
        The same when its step is unknown (added to Sigma, below).
    other_unknown_log_gain_std : float
        Extra process noise std of theta per sample in which the other's step is unknown (its
        step changes the signal at the centres through its LED profile), added to
        (tr Sigma / w_tx^2)^2.
    other_step_uncertainty_factor : float
        Sigma = factor x P_f: the covariance of the other's unknown step about its expected
        value G f_hat (its own estimate of f differs from ours); 0.5 measured best of 0.5, 1
        and 2 (docs/estimator.md).
    gate_nis : float
        NIS above which a sample is down-weighted (X4); 9 = 3 sigma.
    min_signal_snr : float
        Samples with y < min_signal_snr * noise_std_v are not used (X2 needs y >> sigma).
    relative_noise_std : float
        Std of a multiplicative noise on y (turbulence fading averaged over the sample, as a
        fraction of y): it adds its log variance ln(1 + std^2) to that of z (X2); 0 in the
        tan model.
    couple_gain_to_angles : bool
        Propagate the correlation that (X1) creates between theta and the angles (the full
        EKF prediction; the static default). False: the change of theta is added as noise
        without its correlations, which loses the information that the change of the centre
        signal carries about e (slower acquisition) but stays consistent when the rate is
        estimated, where the coupled prediction drifts (measured; docs/estimator.md).
    prediction : str
        ``'ekf'`` (linearised, with the second-order mean) or ``'unscented'`` (the 2n-point
        unscented/cubature rule on (X1); the update (X2) is linear either way, so this is the
        UKF option). ``couple_gain_to_angles`` applies to ``'ekf'`` only.
    """

    noise_std_v: float = TAN_NOISE_STD_V
    receiver_width_rad: float = math.radians(15.0)
    led_width_rad: float = math.radians(11.0)
    sample_period_s: float = 0.5
    initial_log_gain_std: float = 2.0
    initial_angle_std_rad: float = math.radians(10.0)
    initial_rate_std_rad_s: float = 1e-6
    log_gain_process_std: float = 1e-5
    angle_process_std_rad: float = 0.0
    rate_process_std_rad_s: float = 0.0
    other_angle_process_std_rad: float = math.radians(1e-3)
    other_angle_lost_std_rad: float = math.radians(0.01)
    other_unknown_log_gain_std: float = 0.0
    other_step_uncertainty_factor: float = 0.5
    gate_nis: float = 9.0
    min_signal_snr: float = 10.0
    relative_noise_std: float = 0.0
    couple_gain_to_angles: bool = True
    prediction: str = 'ekf'

    def __post_init__(self) -> None:
        if self.prediction not in PREDICTIONS:
            raise ValueError(f'ScanningEkfConfig.prediction: one of {PREDICTIONS} expected, got '
                             f'{self.prediction!r}')
        for name, value in vars(self).items():
            if name == 'prediction':
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f'ScanningEkfConfig.{name}: a finite value >= 0 expected, got '
                                 f'{value!r}')
        for name in ('noise_std_v', 'receiver_width_rad', 'led_width_rad', 'sample_period_s',
                     'initial_log_gain_std', 'initial_angle_std_rad', 'gate_nis'):
            if getattr(self, name) <= 0:
                raise ValueError(f'ScanningEkfConfig.{name}: must be > 0, got '
                                 f'{getattr(self, name)!r}')


def log_signal_model(theta: np.ndarray, own_rad: np.ndarray, own_scan_rad: np.ndarray,
                     other_rad: np.ndarray, other_scan_rad: np.ndarray,
                     receiver_width_rad: float, led_width_rad: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """z = ln y of (X2) and its Jacobian with respect to [theta, e, f] (state-independent).

    Parameters
    ----------
    theta : ndarray, shape (R,)
        ln of the signal at the scan centres.
    own_rad, other_rad : ndarray, shape (R, 2)
        e and f (rad).
    own_scan_rad, other_scan_rad : ndarray, shape (R, 2)
        s and s' (rad).
    receiver_width_rad, led_width_rad : float

    Returns
    -------
    z : ndarray, shape (R,)
    jacobian : ndarray, shape (R, 5)
        d z / d [theta, e_az, e_el, f_az, f_el].
    """
    wr2 = receiver_width_rad ** 2
    wt2 = led_width_rad ** 2
    own = 2.0 * own_scan_rad / wr2
    other = 2.0 * other_scan_rad / wt2
    z = (theta + np.einsum('ri,ri->r', own_rad, own)
         - np.einsum('ri,ri->r', own_scan_rad, own_scan_rad) / wr2
         + np.einsum('ri,ri->r', other_rad, other)
         - np.einsum('ri,ri->r', other_scan_rad, other_scan_rad) / wt2)
    jacobian = np.concatenate((np.ones((theta.shape[0], 1)), own, other), axis=1)
    return z, jacobian


def centre_log_signal(log_gain: np.ndarray, own_rad: np.ndarray, other_rad: np.ndarray,
                      receiver_width_rad: float, led_width_rad: float) -> np.ndarray:
    """theta = ln K - |e|^2 / w_rx^2 - |f|^2 / w_tx^2 (the state's theta from ln K)."""
    return (log_gain - np.einsum('ri,ri->r', own_rad, own_rad) / receiver_width_rad ** 2
            - np.einsum('ri,ri->r', other_rad, other_rad) / led_width_rad ** 2)


def transition(x: np.ndarray, own_step_rad: np.ndarray, other_step_rad: np.ndarray,
               sample_period_s: float, receiver_width2_rad2: float, led_width2_rad2: float
               ) -> np.ndarray:
    """The mean map of (X1) (without the second-order term), for N states at once.

    Parameters
    ----------
    x : ndarray, shape (N, 7)
    own_step_rad, other_step_rad : ndarray, shape (N, 2)
        u and u' (rad).
    sample_period_s, receiver_width2_rad2, led_width2_rad2 : float
        T, w_rx^2, w_tx^2.

    Returns
    -------
    ndarray, shape (N, 7)
    """
    e = x[:, ANGLES]
    f = x[:, OTHER]
    d = sample_period_s * x[:, RATES] - own_step_rad
    out = x.copy()
    out[:, THETA] += (-(2.0 * np.einsum('ri,ri->r', e, d) + np.einsum('ri,ri->r', d, d))
                      / receiver_width2_rad2
                      + (2.0 * np.einsum('ri,ri->r', f, other_step_rad)
                         - np.einsum('ri,ri->r', other_step_rad, other_step_rad))
                      / led_width2_rad2)
    # the other's signal at the centres: its receiver error is f (w_rx), its LED sees e (w_tx)
    out[:, THETA_OTHER] += ((2.0 * np.einsum('ri,ri->r', f, other_step_rad)
                             - np.einsum('ri,ri->r', other_step_rad, other_step_rad))
                            / receiver_width2_rad2
                            - (2.0 * np.einsum('ri,ri->r', e, d) + np.einsum('ri,ri->r', d, d))
                            / led_width2_rad2)
    out[:, ANGLES] = e + d
    out[:, OTHER] = f - other_step_rad
    return out


class ScanningEkf:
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
