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
#: The same for the other robot's sample (X6): theta', f, e.
OTHER_PARAMETERS = (THETA_OTHER, F_AZ, F_EL, E_AZ, E_EL)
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


def _log_signal(theta: np.ndarray, own_rad: np.ndarray, own_scan_rad: np.ndarray,
                other_rad: np.ndarray, other_scan_rad: np.ndarray, receiver_width_rad: float,
                led_width_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`log_signal_model` along the runs: angles (2, R), scans (R, 2); returns z (R,)
    and the Jacobian (5, R)."""
    wr2 = receiver_width_rad ** 2
    wt2 = led_width_rad ** 2
    s = own_scan_rad.T
    t = other_scan_rad.T
    h = np.empty((5, theta.shape[0]))
    h[0] = 1.0
    np.divide(2.0 * s, wr2, out=h[1:3])
    np.divide(2.0 * t, wt2, out=h[3:5])
    z = (theta + (own_rad[0] * h[1] + own_rad[1] * h[2])
         - (s[0] * s[0] + s[1] * s[1]) / wr2
         + (other_rad[0] * h[3] + other_rad[1] * h[4])
         - (t[0] * t[0] + t[1] * t[1]) / wt2)
    return z, h


def _quadratic(g: np.ndarray, p: np.ndarray, block: slice) -> np.ndarray:
    """g^T P_block g per run: g (2, R), ``p`` the (8, 8, R) store."""
    i, j = block.start, block.start + 1
    return (g[0] * (p[i, i] * g[0] + p[i, j] * g[1])
            + g[1] * (p[j, i] * g[0] + p[j, j] * g[1]))


def _congruence(p: np.ndarray, rows: dict, period_s: float, buffer: np.ndarray) -> None:
    """P <- F P F^T in place on the (8, 8, R) store ``p``, F = I + G with G[E, W] = T
    (E_AZ/W_AZ, E_EL/W_EL) and, for each ``rows[i]`` (6, R), G[i, 1:7] = rows[i].

    X = F P changes rows 0, 1, 2, 7 of P (rows 0 and 7 first: they read rows 1, 2 as they
    were); F P F^T = X F^T changes the same columns of X, computed in the changed rows only
    and mirrored (F P F^T is symmetric; its unchanged rows are X's). ``buffer`` (8, 8, R)
    scratch."""
    terms = buffer[1:7]
    for i, g in rows.items():                             # X = F P: the full rows
        np.multiply(p[1:7], g[:, None, :], out=terms)
        p[i] += terms.sum(axis=0)
    for e, w in ((E_AZ, W_AZ), (E_EL, W_EL)):
        p[e] += p[w] * period_s
    blocks = (slice(THETA, E_EL + 1), slice(THETA_OTHER, THETA_OTHER + 1)) if rows else (
        slice(E_AZ, E_EL + 1),)
    for j, g in rows.items():                             # X F^T: the changed columns
        for block in blocks:
            n = block.stop - block.start
            part = np.multiply(p[block, 1:7], g[None], out=buffer[1:1 + n, :6])
            p[block, j] += part.sum(axis=1)
    for e, w in ((E_AZ, W_AZ), (E_EL, W_EL)):
        for block in blocks:
            p[block, e] += p[block, w] * period_s
    for j in ([THETA, E_AZ, E_EL, THETA_OTHER] if rows else [E_AZ, E_EL]):
        p[:, j] = p[j]


class ScanningEkf:
    """The EKF of (X1)-(X5) for R runs of one robot.

    Attributes
    ----------
    x : ndarray, shape (R, 8)
    P : ndarray, shape (R, 8, 8)
        Views of the mean and covariance, stored structure-of-arrays as (8, R) and
        (8, 8, R) (``_x``, ``_p``) so that every operation runs along the runs (contiguous);
        writes through the views land in the stores; assigning ``x`` or ``P`` copies. The
        mean is a new array after every call (a view taken before keeps its values), the
        covariance is updated in place.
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
        self._p = np.zeros((STATE_SIZE, STATE_SIZE, 0))
        self._x = np.zeros((STATE_SIZE, 0))
        self._buffer = np.empty_like(self._p)

    @property
    def x(self) -> np.ndarray:
        """The mean (R, 8), a view of the (8, R) store."""
        return self._x.T

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self._x = np.ascontiguousarray(np.transpose(value), dtype=float)

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (the covariance's usual name)
        """The covariance (R, 8, 8), a view of the (8, 8, R) store."""
        return self._p.transpose(2, 0, 1)

    @P.setter
    def P(self, value: np.ndarray) -> None:  # noqa: N802
        self._p = np.ascontiguousarray(np.transpose(value, (1, 2, 0)), dtype=float)
        if self._buffer.shape != self._p.shape:
            self._buffer = np.empty_like(self._p)

    def reset(self, y_v: np.ndarray) -> None:
        """Start R runs from the first sample: theta = ln y, e = w = f = 0, P = prior."""
        c = self.config
        y = np.asarray(y_v, dtype=float)
        runs = y.shape[0]
        self.runs = runs
        self._x = np.zeros((STATE_SIZE, runs))
        floor = c.min_signal_snr * c.noise_std_v
        self._x[THETA] = np.log(np.where(np.isfinite(y), np.maximum(y, floor), floor))
        self._x[THETA_OTHER] = self._x[THETA]            # a symmetric link, until it reports
        self._p = np.zeros((STATE_SIZE, STATE_SIZE, runs))
        for i, value in enumerate(self.prior_variances()):
            self._p[i, i] = value
        self._buffer = np.empty_like(self._p)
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
        p = self._p
        for i, q in enumerate(self._q):
            p[i, i] += q
        p[THETA, THETA] += extra[:, 0]
        p[THETA_OTHER, THETA_OTHER] += extra[:, 1]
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
        """(X1) by linearisation (EKF); returns the extra variance of theta (decoupled).

        P <- F P F^T with F = I + G, G nonzero in rows THETA, E_AZ, E_EL, THETA_OTHER only
        (rows THETA and THETA_OTHER only when coupled): rows and columns of those four
        indices change, the rest of P is kept; written as operations along the runs on the
        (8, 8, R) store (equal to the batched matmul to rounding: ``test_field_ekf_fast``).
        """
        c = self.config
        x = self._x
        T = c.sample_period_s
        wr2 = c.receiver_width_rad ** 2
        wt2 = c.led_width_rad ** 2
        e = x[ANGLES]
        d = T * x[RATES] - own_step_rad.T                  # (2, R)
        other = np.ascontiguousarray(other_step_rad.T)
        g_e = -2.0 * d / wr2
        g_w = -2.0 * T * (e + d) / wr2
        g_f = 2.0 * other / wt2
        extra = np.zeros((self.runs, 2))
        p = self._p
        rows = {}                              # row -> its G coefficients (6, R), columns 1-6
        for col, (w_e2, w_f2) in enumerate(((wr2, wt2), (wt2, wr2))):
            row = (THETA, THETA_OTHER)[col]
            ge, gw, gf = g_e * wr2 / w_e2, g_w * wr2 / w_e2, g_f * wt2 / w_f2
            if c.couple_gain_to_angles:
                rows[row] = np.concatenate((ge, gw, gf))
            else:                   # the change of theta as noise, without its correlations
                extra[:, col] = (_quadratic(ge, p, ANGLES) + _quadratic(gw, p, RATES)
                                 + _quadratic(gf, p, OTHER))
        # (X1)'s mean, then its second-order term: E[2 e.d + |d|^2] adds 2 T tr P_ew
        # + T^2 tr P_ww
        ed = 2.0 * (e[0] * d[0] + e[1] * d[1]) + (d[0] * d[0] + d[1] * d[1])
        fu = (2.0 * (x[F_AZ] * other[0] + x[F_EL] * other[1])
              - (other[0] * other[0] + other[1] * other[1]))
        second = 2.0 * T * (p[E_AZ, W_AZ] + p[E_EL, W_EL]) + T * T * (p[W_AZ, W_AZ]
                                                                     + p[W_EL, W_EL])
        moved = x.copy()
        moved[THETA] += -ed / wr2 + fu / wt2
        moved[THETA_OTHER] += fu / wr2 - ed / wt2
        moved[ANGLES] = e + d
        moved[OTHER] = x[OTHER] - other
        moved[THETA] -= second / wr2
        moved[THETA_OTHER] -= second / wt2
        self._x = moved
        _congruence(p, rows, T, self._buffer)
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
        x = self._x
        z_hat, h = _log_signal(x[THETA], x[ANGLES], own_scan_rad, x[OTHER], other_scan_rad,
                               c.receiver_width_rad, c.led_width_rad)
        usable, y_safe, nis = self._scalar_update(y_v, z_hat, h, STATIC_PARAMETERS)
        self.nis = nis
        self.updated = usable
        return np.where(usable, h * (y_safe / c.noise_std_v), 0.0).T

    def update_other(self, y_other_v: np.ndarray, other_scan_rad: np.ndarray,
                     own_scan_rad: np.ndarray) -> None:
        """(X6): the other robot's sample of the *same* instant as the state (sent over the
        link, applied before the next prediction): z' = theta' + (2 f.s' - |s'|^2) / w_rx^2
        + (2 e.s - |s|^2) / w_tx^2, its receiver error f, its LED's view of e."""
        c = self.config
        x = self._x
        z_hat, h = _log_signal(x[THETA_OTHER], x[OTHER], other_scan_rad, x[ANGLES],
                               own_scan_rad, c.receiver_width_rad, c.led_width_rad)
        usable, _, nis = self._scalar_update(y_other_v, z_hat, h, OTHER_PARAMETERS)
        self.nis_other = nis
        self.updated_other = usable

    def _scalar_update(self, y_v: np.ndarray, z_hat: np.ndarray, h: np.ndarray,
                       columns: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gated Kalman update with z = ln y (X2, X4); returns (usable, y, raw NIS or NaN).

        H is ``h`` (5, R) in the state's ``columns`` (0 elsewhere; its first row is 1).
        """
        c = self.config
        y = np.asarray(y_v, dtype=float)
        usable = np.isfinite(y) & (y > c.min_signal_snr * c.noise_std_v)
        self.skipped += ~usable
        y_safe = np.where(usable, y, 1.0)
        r = (c.noise_std_v / y_safe) ** 2 + math.log1p(c.relative_noise_std ** 2)   # (X2)
        innovation = np.log(y_safe) - z_hat
        p = self._p
        ph = p[:, columns[0]].copy()                       # P H^T, (8, R): H's first entry 1
        for m in range(1, len(columns)):
            ph += p[:, columns[m]] * h[m]
        s = ph[columns[0]] + r
        for m in range(1, len(columns)):
            s += h[m] * ph[columns[m]]
        nis = innovation ** 2 / s
        self.innovation_variance = np.where(usable, s, np.nan)   # of the last update
        gate = usable & (nis > c.gate_nis)                                     # (X4)
        self.gated += gate
        s_eff = np.where(gate, innovation ** 2 / c.gate_nis, s)
        gain = np.where(usable, ph / s_eff, 0.0)                  # (8, R)
        self._x = self._x + gain * innovation
        # (A + A^T) / 2 of A = P - gain ph^T, as the old code (elementwise: the same values
        # for the same gain and ph; P - v v^T with v = ph / sqrt S, exactly symmetric in two
        # passes, was measured to move closed-loop field.yaml runs much further from it)
        updated = np.multiply(gain[:, None, :], ph[None, :, :], out=self._buffer)
        np.subtract(p, updated, out=updated)
        np.add(updated, updated.transpose(1, 0, 2), out=p)
        p *= 0.5
        return usable, y_safe, np.where(usable, nis, np.nan)                   # (X5)

    def angle_std_rad(self) -> np.ndarray:
        """sqrt of the largest eigenvalue of P_e (rad), shape (R,)."""
        a = self.P[:, E_AZ, E_AZ]
        b = self.P[:, E_AZ, E_EL]
        d = self.P[:, E_EL, E_EL]
        lam = 0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b * b)
        return np.sqrt(np.maximum(lam, 0.0))
