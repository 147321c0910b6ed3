"""A multiple-model bootstrap of the LOS rate (MMAE): a bank of the agent's filter, one copy
per fixed rate hypothesis, scored by its innovation likelihood.

The controlled agent's filter (``field_ekf``, static model: no rate) is told its centre step
relative to the LOS rate w_hat it uses (C3 of ``control/scanning_controlled``), u - T w_hat,
so it needs w_hat before it can follow a turning LOS; the line fit of ``los_rate`` gives it
only once the filter is locked, which a fast turn never lets happen. The bank runs H copies of
the same filter per run, copy h with the LOS moving at a *fixed* rate w_h (the known drift
e+ = e + T w_h - u of (X1), with the true step u = (u - T w_hat) + T w_hat), all fed the same
samples, scans and the other robot's inputs, so each copy is as stable as the static filter.
Each copy's innovations score it over the last ``window`` samples,

    J_h = sum over the own and the other's samples of  min(NIS, gate) + ln S          (B1)

(-2 ln of its Gaussian innovation likelihood up to a constant; a gated sample counts as at
the gate, so one outlier cannot decide), and the rate is the likelihood-weighted mean

    w_hat = sum_h p_h w_h,  p_h = exp(-J_h / 2) / sum_j exp(-J_j / 2)                 (B2)

(:func:`select_rate`; with well separated scores the best hypothesis). The grid, window,
temperature and gate are :class:`RateBankSettings` (field.yaml's
``field.estimator.rate_bank.*``). The bank is one
:class:`~uwoc_ros.core.estimation.field_ekf.ScanningEkf` over R x H rows (run-major), so its
cost is H times the filter's, vectorised as the filter is.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from uwoc_ros.core.estimation.field_ekf import ScanningEkf, ScanningEkfConfig


def select_rate(scores: np.ndarray, hypotheses_rad_s: np.ndarray, temperature: float = 1.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """(B2): the likelihood-weighted mean of the hypotheses, and the best one's index.

    Parameters
    ----------
    scores : ndarray, shape (R, H)
        J_h of (B1) (smaller is better; non-finite counts as the worst possible).
    hypotheses_rad_s : ndarray, shape (H, 2)
        w_h per axis (rad/s).
    temperature : float
        tau > 0: the weights are exp(-J_h / (2 tau)) (1: the likelihoods of (B2); larger
        trusts each score less, for a filter whose innovations are not yet consistent).

    Returns
    -------
    rate : ndarray, shape (R, 2)
    best : ndarray of int, shape (R,)
    """
    j = np.where(np.isfinite(scores), scores, np.inf)
    low = np.min(j, axis=1, keepdims=True)
    low = np.where(np.isfinite(low), low, 0.0)
    weights = np.exp(-0.5 / temperature * (j - low))
    total = weights.sum(axis=1, keepdims=True)
    weights = np.where(total > 0, weights / np.where(total > 0, total, 1.0),
                       1.0 / j.shape[1])
    return weights @ np.asarray(hypotheses_rad_s, dtype=float), np.argmin(j, axis=1)


def _deg(*rates: float) -> tuple[float, ...]:
    return tuple(math.radians(w) for w in rates)


@dataclass(frozen=True)
class RateBankSettings:
    """The controlled agents' rate bank: the ``field.estimator.rate_bank.*`` keys, whose
    built-in values these are. Measured (LQR, field.yaml 5 m, 5 deg/s pan, fading off, 10 deg
    starts, 20 runs x 600 samples; runs held of 20 with these values: 16; docs/field.md).

    Attributes
    ----------
    enabled : bool
        Off: no bank (w_hat 0 until the fit has its window).
    pan_rates_rad_s : tuple of float
        The copies' LOS rates on pan (rad/s; tilt 0), the w_h of (B2). -6..6 deg/s by 3: 16
        held; -8..8 by 4: 15; -6..6 by 2: 15; -9..9 by 3: 14; -6..6 by 1.5: 12; the cross
        grid (these and 4 on tilt) 8 of 10 against 10; the 5 x 5 product 5 of 10.
    window_samples : int
        Samples of (B1). 20: 10 held; 40: 15; 80: 16; 200 and 600 as 80 (the lost runs are
        decided in the first 2-4 s).
    temperature : float
        tau of (B2), the weights exp(-J_h / (2 tau)). 10: 14 held; 50: 15; 1: 16.
    gate_nis : float
        The gate of (B1): a sample's NIS counts at most this much (the agent's own gate).
        4: 9 held; 9: 13; 25: 15; 100: 16.
    """

    enabled: bool = True
    pan_rates_rad_s: tuple[float, ...] = _deg(-6, -3, 0, 3, 6)
    window_samples: int = 80
    temperature: float = 1.0
    gate_nis: float = 100.0

    def hypotheses_rad_s(self) -> np.ndarray:
        """The grid of :class:`RateBank`, shape (H, 2): [w_h, 0] per pan rate (rad/s)."""
        return np.array([(w, 0.0) for w in self.pan_rates_rad_s], dtype=float).reshape(-1, 2)


class RateBank:
    """H copies of the agent's filter per run, each with a fixed LOS rate, scored by (B1).

    Parameters
    ----------
    config : ScanningEkfConfig
        The agent's filter (the copies are the same filter).
    hypotheses_rad_s : array_like, shape (H, 2)
        w_h per axis of the centre frame (rad/s).
    window : int
        Samples of (B1) (>= 1).
    temperature : float
        tau of :func:`select_rate`.
    score_gate_nis : float, optional
        The gate of (B1) (default: the filter's own gate).

    Attributes (after :meth:`reset`)
    ----------
    ekf : ScanningEkf
        The copies, R x H rows, run-major (row r H + h).
    frozen : ndarray of bool, shape (R,)
        Runs whose samples are not scored and whose window is kept as it is (set by the
        agent: while it searches, the copies' angles are stale; while its filter is still
        acquiring, the acquisition's transient would be read as a rate).
    """

    def __init__(self, config: ScanningEkfConfig, hypotheses_rad_s, window: int,
                 temperature: float = 1.0, score_gate_nis: float | None = None) -> None:
        hyp = np.asarray(hypotheses_rad_s, dtype=float)
        if (hyp.ndim != 2 or hyp.shape[1] != 2 or hyp.shape[0] < 1 or window < 1
                or not temperature > 0):
            raise ValueError('RateBank: hypotheses of shape (H, 2), H >= 1, window >= 1 and '
                             f'temperature > 0 expected, got {hyp.shape}, {window!r} and '
                             f'{temperature!r}')
        self.temperature = float(temperature)
        self.score_gate_nis = float(config.gate_nis if score_gate_nis is None
                                    else score_gate_nis)
        self.config = config
        self.hypotheses = hyp
        self.window = int(window)
        self.ekf = ScanningEkf(config)
        self.runs = 0

    def _rep(self, a: np.ndarray) -> np.ndarray:
        return np.repeat(np.asarray(a), self.hypotheses.shape[0], axis=0)

    def reset(self, y_v: np.ndarray) -> None:
        """Start R runs from their first sample (all copies as the agent's filter)."""
        y = np.asarray(y_v, dtype=float)
        self.runs = y.shape[0]
        h = self.hypotheses.shape[0]
        self.ekf.reset(self._rep(y))
        self._drift = np.tile(self.hypotheses, (self.runs, 1)) * self.config.sample_period_s
        self._terms = np.zeros((self.runs, h, self.window))
        self._sample = np.zeros((self.runs, h))
        self._slot = 0
        self.frozen = np.zeros(self.runs, dtype=bool)

    def predict(self, told_step_rad: np.ndarray, told_rate_rad_s: np.ndarray,
                other_step_rad: np.ndarray, other_known: np.ndarray) -> None:
        """(X1) for every copy: the agent's filter was told u - T w_hat (``told_step_rad``)
        for the rate ``told_rate_rad_s``; copy h is told u - T w_h. Ends a sample of (B1)."""
        step = told_step_rad + self.config.sample_period_s * told_rate_rad_s
        self.ekf.predict(self._rep(step) - self._drift, self._rep(other_step_rad),
                         self._rep(other_known))
        scored = ~self.frozen           # a frozen run keeps its window as it was
        self._terms[scored, :, self._slot] = self._sample[scored]
        self._slot = (self._slot + 1) % self.window
        self._sample[:] = 0.0

    def _score(self, nis: np.ndarray) -> None:
        """Add (B1)'s term of the last update (0 where the sample was not used)."""
        s = self.ekf.innovation_variance
        used = np.isfinite(nis) & np.isfinite(s) & (s > 0)
        term = np.where(used, np.minimum(np.where(used, nis, 0.0), self.score_gate_nis)
                        + np.log(np.where(used, s, 1.0)), 0.0).reshape(self.runs, -1)
        term[self.frozen] = 0.0
        self._sample += term

    def update(self, y_v: np.ndarray, own_scan_rad: np.ndarray,
               other_scan_rad: np.ndarray) -> None:
        """(X2)-(X5) with the own sample, for every copy, and its (B1) term."""
        self.ekf.update(self._rep(y_v), self._rep(own_scan_rad), self._rep(other_scan_rad))
        self._score(self.ekf.nis)

    def update_other(self, y_other_v: np.ndarray, other_scan_rad: np.ndarray,
                     own_scan_rad: np.ndarray) -> None:
        """(X6) with the other robot's sample, for every copy, and its (B1) term."""
        self.ekf.update_other(self._rep(y_other_v), self._rep(other_scan_rad),
                              self._rep(own_scan_rad))
        self._score(self.ekf.nis_other)

    def reset_angles(self, mask: np.ndarray, angle_std_rad: float) -> None:
        """The agent's filter restarted the angles of the runs in ``mask``: so do the copies
        (each keeps its rate hypothesis and its score)."""
        self.ekf.reset_angles(self._rep(mask), angle_std_rad)

    def add_to_state(self, dx: np.ndarray, dp_diag: np.ndarray) -> None:
        """Add the changes (R, n) the agent made to its filter's mean and variances between
        two filter steps (a restarted log gain, a turn's extra variance) to every copy."""
        rows = self._rep(np.any(dx != 0, axis=1) | np.any(dp_diag != 0, axis=1))
        if not rows.any():
            return
        which = np.flatnonzero(rows)[:, None]
        idx = np.arange(dp_diag.shape[1])[None, :]
        self.ekf.x[which, idx] += self._rep(dx)[rows]
        self.ekf.P[which, idx, idx] += self._rep(dp_diag)[rows]

    def scores(self) -> np.ndarray:
        """J_h of (B1) over the last ``window`` samples, shape (R, H)."""
        return self._terms.sum(axis=2) + self._sample

    def rate(self) -> np.ndarray:
        """w_hat of (B2), shape (R, 2) (rad/s)."""
        return select_rate(self.scores(), self.hypotheses, self.temperature)[0]


class BankedEkf(ScanningEkf):
    """The agent's filter with every call repeated on a :class:`RateBank`.

    The agent calls its filter as always; the bank gets the same calls, and the changes the
    agent makes to the filter's mean and variances between calls (the lost-link logic's
    restarted log gain, a turn's extra variance) are added to every copy before the next one.
    ``told_rate_rad_s`` must be set to the w_hat the agent tells the filter its steps relative
    to (C3), an (R, 2) array the agent updates in place.
    """

    def __init__(self, config: ScanningEkfConfig, bank: RateBank) -> None:
        super().__init__(config)
        self.bank = bank
        self.told_rate_rad_s: np.ndarray | None = None

    def _diag(self) -> np.ndarray:
        return np.diagonal(self.P, axis1=1, axis2=2).copy()

    def _sync(self) -> None:
        self.bank.add_to_state(self.x - self._x_after, self._diag() - self._p_after)

    def _done(self) -> None:
        self._x_after = self.x.copy()
        self._p_after = self._diag()

    def reset(self, y_v: np.ndarray) -> None:
        super().reset(y_v)
        self.bank.reset(y_v)
        self._done()

    def reset_angles(self, mask: np.ndarray, angle_std_rad: float) -> None:
        self._sync()
        super().reset_angles(mask, angle_std_rad)
        self.bank.reset_angles(mask, angle_std_rad)
        self._done()

    def predict(self, own_step_rad: np.ndarray, other_step_rad: np.ndarray,
                other_known: np.ndarray) -> None:
        self._sync()
        super().predict(own_step_rad, other_step_rad, other_known)
        rate = (np.zeros_like(own_step_rad) if self.told_rate_rad_s is None
                else self.told_rate_rad_s)
        self.bank.predict(own_step_rad, rate, other_step_rad, other_known)
        self._done()

    def update(self, y_v: np.ndarray, own_scan_rad: np.ndarray,
               other_scan_rad: np.ndarray) -> np.ndarray:
        self._sync()
        rows = super().update(y_v, own_scan_rad, other_scan_rad)
        self.bank.update(y_v, own_scan_rad, other_scan_rad)
        self._done()
        return rows

    def update_other(self, y_other_v: np.ndarray, other_scan_rad: np.ndarray,
                     own_scan_rad: np.ndarray) -> None:
        self._sync()
        super().update_other(y_other_v, other_scan_rad, own_scan_rad)
        self.bank.update_other(y_other_v, other_scan_rad, own_scan_rad)
        self._done()


__all__ = ['BankedEkf', 'RateBank', 'RateBankSettings', 'select_rate']
