"""The anchor's EKF (Solanki, Bopardikar, Tan, TMECH), batched over Monte Carlo runs.

Re-implemented from the equations in ``docs/anchor.md`` (section 2); the constants are those of
their simulation (``Fig7-Simulation/Dependencies/NodeEKF.m`` in ``pratapbhanusolanki/tmech2021``),
converted once from their degrees to SI here.

State of one robot, per run: x = [x1, x2, x3] = [gain (V), azimuth (rad), elevation (rad)] of
the line of sight (LOS) in the robot's scan-centre frame; x1 lumps the source power, the other
robot's LED profile and the channel (everything but the own receiver's profile). Model:

    x_{k+1|k} = x_{k|k} - [0, u_k]            (A = I; u_k the centre rotation applied)   (E1)
    y_k       = x1 g(psi_k) + v_k,  cos psi_k = b(s_k) . b(x2, x3)                       (E2)
    g(psi)    = exp(-(psi / w)^2),  w = 15 deg                                          (E3)

with s_k the scan offset in the centre frame and b the boresight of ``gimbal_frames`` (F1).
The Jacobian of (E2) is C = [g, x1 g'(psi) dpsi/dX dX/dx2, x1 g'(psi) dpsi/dX dX/dx3] with
X = cos psi, g' = -2 psi g / w^2 and dpsi/dX = -1 / sin psi, and C = [g, 0, 0] where psi = 0 (the
limit) (E4). The filter runs with *scaled* tuning, not with the simulated noise: the prior
grows by Q = diag(1e-4 V^2, 9e-3 deg^2, 9e-3 deg^2) x 1e5 per full update and the measurement
variance is R x (1 / R) = 1 V^2 (their R_scaling = 1 / (5.15e-4 V)^2) (E5). The full update is
the standard EKF with x1 clamped at 0 (E6). Numbers refer to docs/anchor.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Their published constants, in their units (NodeEKF.m: x_hat_prior, P_prior, Q_system,
#: Q_scaling, R_system, R_scaling; g_simple.m: c).
INITIAL_GAIN_V = 0.5
INITIAL_COVARIANCE_V2_DEG2 = (10.0, 900.0, 900.0)
PROCESS_NOISE_V2_DEG2 = (1e-4, 9e-3, 9e-3)
PROCESS_NOISE_SCALING = 1e5
SIMULATED_NOISE_STD_V = 5.15e-4
MEASUREMENT_NOISE_SCALED_V2 = 1.0      # R_system x R_scaling, R_scaling = 1 / R_system
RECEIVER_WIDTH_DEG = 15.0

_DEG2 = (np.pi / 180.0) ** 2


def _to_si(diag_v2_deg2: tuple[float, float, float], scale: float = 1.0) -> tuple[float, ...]:
    """(V^2, deg^2, deg^2) diagonal to (V^2, rad^2, rad^2), times ``scale``."""
    return (diag_v2_deg2[0] * scale, diag_v2_deg2[1] * scale * _DEG2,
            diag_v2_deg2[2] * scale * _DEG2)


@dataclass(frozen=True)
class AnchorEkfConfig:
    """Tuning of the anchor's EKF, SI units (defaults: their simulation).

    Attributes
    ----------
    initial_gain_v : float
        x1 at the start; the angles start at 0 (the LOS assumed on the boresight).
    initial_covariance_diag : tuple of 3 float
        P0 diagonal (V^2, rad^2, rad^2): diag(10 V^2, 900 deg^2, 900 deg^2).
    process_noise_diag : tuple of 3 float
        Q added per full update (V^2, rad^2, rad^2), their Q_system x Q_scaling.
    measurement_noise_var_v2 : float
        R used by the filter (V^2), their R_system x R_scaling = 1 V^2.
    receiver_width_rad : float
        w of the receiver profile g(psi) = exp(-(psi / w)^2) the filter assumes (15 deg).
    """

    initial_gain_v: float = INITIAL_GAIN_V
    initial_covariance_diag: tuple[float, float, float] = _to_si(INITIAL_COVARIANCE_V2_DEG2)
    process_noise_diag: tuple[float, float, float] = _to_si(PROCESS_NOISE_V2_DEG2,
                                                            PROCESS_NOISE_SCALING)
    measurement_noise_var_v2: float = MEASUREMENT_NOISE_SCALED_V2
    receiver_width_rad: float = float(np.deg2rad(RECEIVER_WIDTH_DEG))

    def __post_init__(self) -> None:
        for name in ('initial_covariance_diag', 'process_noise_diag'):
            values = getattr(self, name)
            if len(values) != 3 or not all(np.isfinite(v) and v >= 0.0 for v in values):
                raise ValueError(f'AnchorEkfConfig.{name}: three finite values >= 0 expected, '
                                 f'got {values!r}')
        if not (np.isfinite(self.measurement_noise_var_v2) and self.measurement_noise_var_v2 > 0):
            raise ValueError('AnchorEkfConfig.measurement_noise_var_v2: must be > 0, got '
                             f'{self.measurement_noise_var_v2!r}')
        if not (np.isfinite(self.receiver_width_rad) and self.receiver_width_rad > 0):
            raise ValueError('AnchorEkfConfig.receiver_width_rad: must be > 0, got '
                             f'{self.receiver_width_rad!r}')
        if not (np.isfinite(self.initial_gain_v) and self.initial_gain_v >= 0):
            raise ValueError('AnchorEkfConfig.initial_gain_v: must be >= 0, got '
                             f'{self.initial_gain_v!r}')


def anchor_measurement(state: np.ndarray, offset_rad: np.ndarray,
                       receiver_width_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Predicted photodiode voltage (E2) and its Jacobian (E4).

    Parameters
    ----------
    state : ndarray, shape (R, 3)
        [gain (V), LOS azimuth (rad), LOS elevation (rad)] in the scan-centre frame.
    offset_rad : ndarray, shape (R, 2)
        Scan offset [azimuth, elevation] (rad) in the scan-centre frame.
    receiver_width_rad : float
        w of (E3).

    Returns
    -------
    y_hat_v : ndarray, shape (R,)
    jacobian : ndarray, shape (R, 3)
        d y_hat / d state (V/V, V/rad, V/rad).
    """
    from uwoc_ros.core.estimation.kernels import anchor_measurement_rows

    state = np.ascontiguousarray(state, dtype=float)
    offset = np.ascontiguousarray(offset_rad, dtype=float)
    y_hat = np.empty(state.shape[0])
    jacobian = np.empty((state.shape[0], 3))
    # one pass per run (the numbers of the numpy model in test_kernels.py)
    anchor_measurement_rows(state, offset, float(receiver_width_rad),
                            float(receiver_width_rad) ** 2, y_hat, jacobian)
    return y_hat, jacobian


def lambda_max_2x2(block: np.ndarray) -> np.ndarray:
    """Largest eigenvalue magnitude of 2x2 matrices (the angle block of P).

    Parameters
    ----------
    block : ndarray, shape (R, 2, 2)

    Returns
    -------
    ndarray, shape (R,)
        max |lambda|; complex pairs (a non-symmetric block) give their modulus.
    """
    a = block[:, 0, 0]
    d = block[:, 1, 1]
    half_trace = 0.5 * (a + d)
    disc = 0.25 * (a - d) ** 2 + block[:, 0, 1] * block[:, 1, 0]
    root = np.sqrt(np.abs(disc))
    real = np.maximum(np.abs(half_trace + root), np.abs(half_trace - root))
    modulus = np.sqrt(np.abs(a * d - block[:, 0, 1] * block[:, 1, 0]))
    return np.where(disc >= 0.0, real, modulus)


class AnchorEkf:
    """The anchor's EKF for R runs of one robot.

    Attributes
    ----------
    x : ndarray, shape (R, 3)
        Posterior estimate [gain (V), azimuth (rad), elevation (rad)].
    P : ndarray, shape (R, 3, 3)
        Posterior covariance (V^2, rad^2).
    """

    def __init__(self, config: AnchorEkfConfig | None = None) -> None:
        self.config = config or AnchorEkfConfig()
        self._q = np.asarray(self.config.process_noise_diag, dtype=float)
        self.x = np.zeros((0, 3))
        self.P = np.zeros((0, 3, 3))

    def reset(self, runs: int) -> None:
        """x0 = [gain0, 0, 0], P0 = diag(initial_covariance_diag), for ``runs`` runs."""
        if runs < 1:
            raise ValueError(f'AnchorEkf.reset: runs must be >= 1, got {runs}')
        self.x = np.zeros((runs, 3))
        self.x[:, 0] = self.config.initial_gain_v
        self.P = np.broadcast_to(np.diag(self.config.initial_covariance_diag),
                                 (runs, 3, 3)).copy()

    def full_update(self, y_v: np.ndarray, offset_rad: np.ndarray, applied_rad: np.ndarray,
                    valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Predict with (E1) and update all three states (E2)-(E6); x1 clamped at 0.

        Parameters
        ----------
        y_v : ndarray, shape (R,)
            Measured voltage.
        offset_rad : ndarray, shape (R, 2)
            Scan offset the measurement was taken at.
        applied_rad : ndarray, shape (R, 2)
            Centre rotation [azimuth, elevation] applied since the last update (u_k of E1).
        valid : ndarray of bool, shape (R,), optional
            Runs whose sample may be used; the others only predict (K = 0, innovation 0).

        Returns
        -------
        y_hat_v, innovation_v : ndarray, shape (R,)
        """
        from uwoc_ros.core.estimation.kernels import anchor_full_update_rows

        runs = self.x.shape[0]
        width = float(self.config.receiver_width_rad)
        x, P = np.empty((runs, 3)), np.empty((runs, 3, 3))
        y_hat, innovation = np.empty(runs), np.empty(runs)
        usable = np.ones(runs, dtype=bool) if valid is None else valid
        inputs = (np.ascontiguousarray(a, dtype=dtype) for a, dtype in (
            (self.x, float), (self.P, float), (y_v, float), (offset_rad, float),
            (applied_rad, float), (usable, bool)))
        # one pass per run (the numbers of the numpy filter in test_kernels.py)
        anchor_full_update_rows(*inputs, self._q, float(self.config.measurement_noise_var_v2),
                                width, width ** 2, x, P, y_hat, innovation)
        self.x, self.P = x, P
        return y_hat, innovation

    def gain_update(self, y_v: np.ndarray, offset_rad: np.ndarray, applied_rad: np.ndarray,
                    valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Update x1 alone with the scalar filter on P[0, 0] (their non-scanning phase).

        The angles and the rest of P are left as they are (the angles are *not* moved by
        ``applied_rad``: in their schedule the applied rotation is always 0 here); x1 is not
        clamped in this branch.

        Parameters and returns as :meth:`full_update`.
        """
        x_prior = self.x.copy()
        x_prior[:, 1:] -= applied_rad
        y_hat, C = anchor_measurement(x_prior, offset_rad, self.config.receiver_width_rad)
        p11 = self.P[:, 0, 0] + self._q[0]
        c1 = C[:, 0]
        k1 = p11 * c1 / (c1 * p11 * c1 + self.config.measurement_noise_var_v2)
        innovation = y_v - y_hat
        if valid is not None:
            k1 = k1 * valid
            innovation = np.where(valid, innovation, 0.0)
        self.x = self.x.copy()
        self.x[:, 0] = x_prior[:, 0] + k1 * innovation
        self.P = self.P.copy()
        self.P[:, 0, 0] = (1.0 - k1 * c1) * p11
        return y_hat, innovation

    def angle_lambda_max(self) -> np.ndarray:
        """max |eig(P[1:, 1:])| per run (rad^2), the input of the scan-radius rule."""
        return lambda_max_2x2(self.P[:, 1:, 1:])
