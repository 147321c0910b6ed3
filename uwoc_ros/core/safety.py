"""Reliability rules of the loop as pure functions (no ROS): input plausibility, the safe
command for a stale estimate, the estimator's restart prior, channel fault injection.

* :func:`check_sample` decides whether a photodiode sample is usable and, if not, why (one of
  :data:`REJECT_REASONS`). Stamps that are not newer than the last accepted one are dropped
  altogether (no estimate is published for them); a sample with a new stamp but an unusable
  Vd or ψ still advances the filter by a predict-only step.
* :class:`ScanPhase` knows which ψ the receiver's scan sequence prescribes at a stamp, from a
  known t_0 (lockstep) or, without one, from the samples seen so far (real time, restarts).
* :func:`safe_command` is what the controller sends while its estimate is stale: it damps the
  angular velocity, u = −clip(x̂3, ±u_max), on the last estimate propagated with the safe
  commands already sent (the receiver stops turning instead of chasing an old error).
* :func:`restart_prior` re-initialises a restarted estimator from its last checkpoint: the
  checkpointed (x̂, P) predicted over the missed steps (unknown commands taken as 0), so the
  covariance grows with the gap.
* :class:`FaultPlan` / :func:`inject_vd` are the channel's fault injection (NaN samples,
  a multiplicative fade window).
* :func:`untrusted_estimate` is the controller's covariance gate: an estimate whose covariance
  says it knows (next to) nothing, or with a non-positive amplitude, is not acted on.
* :func:`check_command` decides whether the actuator may apply a received command (finite and
  within its hard limit), and if not, why (one of :data:`COMMAND_REJECT_REASONS`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

from uwoc_ros.core.world.paper_plant import A_MATRIX, propagate

#: Why a sample was rejected (the estimator counts each in its diagnostics).
REJECT_REASONS = ('vd_nonfinite', 'vd_negative', 'vd_too_large', 'psi_missing',
                  'psi_mismatch', 'stamp_out_of_order', 'stamp_duplicate')
#: Reasons for which the message is dropped without any filter step.
DROP_REASONS = ('stamp_out_of_order', 'stamp_duplicate')


@dataclass(frozen=True)
class SampleLimits:
    """Plausible range of a photodiode sample.

    Attributes
    ----------
    vd_min_v : float
        Lowest plausible Vd (V). The model's Vd = x1 cos(x2 + ψ) + v is signed (the scan's
        cosine), down to −x1 − |v|; below ``vd_min_v`` it is negative beyond any amplitude
        plus noise.
    vd_max_v : float
        Highest plausible Vd (V).
    psi_tolerance_rad : float
        Allowed difference between the reported ψ and the scan sequence's.
    """

    vd_min_v: float = -10.0
    vd_max_v: float = 100.0
    psi_tolerance_rad: float = 1e-9

    def __post_init__(self) -> None:
        if not (math.isfinite(self.vd_min_v) and math.isfinite(self.vd_max_v)):
            raise ValueError('SampleLimits: vd_min_v and vd_max_v must be finite')
        if self.vd_min_v >= self.vd_max_v:
            raise ValueError(f'SampleLimits: vd_min_v ({self.vd_min_v}) must be < vd_max_v '
                             f'({self.vd_max_v})')
        if not self.psi_tolerance_rad >= 0.0:
            raise ValueError('SampleLimits: psi_tolerance_rad must be >= 0')


class ScanPhase:
    """Which scan offset ψ belongs to a stamp.

    Parameters
    ----------
    offsets_rad : sequence of float
        The cycled scan sequence (ψ_k = offsets[k mod L]).
    dt_ns : int
        Δ in nanoseconds.
    t0_ns : int, optional
        Stamp of sample 0 when known (lockstep); otherwise the phase is learnt from the first
        accepted samples (every index whose offset matches stays a candidate).
    tolerance_rad : float
    relearn_after : int
        After this many consecutive mismatches the phase is forgotten and learnt again from
        the next sample (a wrong first sample, or a sender with another scan phase, must not
        leave the estimator rejecting everything for ever).
    """

    def __init__(self, offsets_rad: Sequence[float], dt_ns: int, t0_ns: int | None = None,
                 tolerance_rad: float = 1e-9, relearn_after: int = 3) -> None:
        if dt_ns <= 0:
            raise ValueError(f'ScanPhase: dt_ns must be > 0, got {dt_ns}')
        self.offsets = np.asarray(offsets_rad, dtype=float)
        if self.offsets.size == 0:
            raise ValueError('ScanPhase: empty scan sequence')
        self.dt_ns = int(dt_ns)
        self.tolerance = float(tolerance_rad)
        self.anchor_ns = t0_ns
        self.candidates: set[int] | None = None if t0_ns is None else {0}
        self.relearn_after = int(relearn_after)
        self.mismatch_streak = 0
        self.relearned = 0

    def _steps(self, stamp_ns: int) -> int:
        return int(round((stamp_ns - self.anchor_ns) / self.dt_ns))

    def expected(self, stamp_ns: int) -> set[float] | None:
        """The ψ values possible at ``stamp_ns`` (None while nothing is known)."""
        if self.candidates is None:
            return None
        n = self._steps(stamp_ns)
        size = self.offsets.size
        return {float(self.offsets[(j + n) % size]) for j in self.candidates}

    def matches(self, stamp_ns: int, psi: float) -> bool:
        """True when ψ is one the sequence allows at ``stamp_ns`` (always, while unknown)."""
        allowed = self.expected(stamp_ns)
        if allowed is None:
            return True
        return any(abs(psi - value) <= self.tolerance for value in allowed)

    def mismatch(self) -> bool:
        """Count a ψ mismatch; True when the phase was just forgotten (to be re-learnt)."""
        self.mismatch_streak += 1
        if self.mismatch_streak < self.relearn_after:
            return False
        self.candidates, self.mismatch_streak = None, 0
        self.relearned += 1
        return True

    def accept(self, stamp_ns: int, psi: float) -> None:
        """Narrow the phase with an accepted sample."""
        self.mismatch_streak = 0
        size = self.offsets.size
        if self.candidates is None:
            self.anchor_ns = int(stamp_ns)
            self.candidates = {j for j in range(size)
                               if abs(self.offsets[j] - psi) <= self.tolerance}
            return
        n = self._steps(stamp_ns)
        kept = {j for j in self.candidates
                if abs(self.offsets[(j + n) % size] - psi) <= self.tolerance}
        self.candidates = kept or self.candidates


def check_sample(vd: float, psi: float | None, stamp_ns: int, last_stamp_ns: int | None,
                 limits: SampleLimits, phase: ScanPhase | None = None) -> str | None:
    """Why a photodiode sample is unusable, or None when it is plausible.

    Parameters
    ----------
    vd : float
        Vd_k (V).
    psi : float or None
        ψ_k (rad); None or NaN when the message does not carry it.
    stamp_ns : int
        The sample's stamp.
    last_stamp_ns : int or None
        Stamp of the last sample taken (accepted or predict-only), None before the first.
    limits : SampleLimits
    phase : ScanPhase, optional
        The scan sequence's phase (ψ mismatch check).

    Returns
    -------
    str or None
        One of :data:`REJECT_REASONS` (stamp first, then ψ, then Vd), or None.
    """
    if last_stamp_ns is not None:
        if stamp_ns == last_stamp_ns:
            return 'stamp_duplicate'
        if stamp_ns < last_stamp_ns:
            return 'stamp_out_of_order'
    if psi is None or not math.isfinite(psi):
        return 'psi_missing'
    if phase is not None and not phase.matches(stamp_ns, psi):
        return 'psi_mismatch'
    if not math.isfinite(vd):
        return 'vd_nonfinite'
    if vd < limits.vd_min_v:
        return 'vd_negative'
    if vd > limits.vd_max_v:
        return 'vd_too_large'
    return None


#: What the channel's actuator applies when no command arrived for a step (``hold`` the last
#: one, ``zero``, or ``brake``: :func:`safe_command` on the true state), after ``hold_steps``.
MISSING_COMMAND_POLICIES = ('hold', 'zero', 'brake')


def missing_command(policy: str, missed_in_a_row: int, hold_steps: int, last_command: float,
                    true_state: Sequence[float], u_max: float) -> float:
    """The command the actuator applies at a step whose command did not arrive.

    The first ``hold_steps`` missing commands in a row repeat the last applied one (a late
    command is usually only late); from then on ``policy`` decides: ``hold`` keeps repeating
    it (an acceleration held for ever), ``zero`` applies u = 0 (the rate stays), ``brake``
    applies u = −clip(x3, ±u_max) on the true state (the actuator's own rate loop stops the
    rotation: :func:`safe_command`).

    Parameters
    ----------
    policy : str
        One of :data:`MISSING_COMMAND_POLICIES`.
    missed_in_a_row : int
        Missing commands in a row, this one included (≥ 1).
    hold_steps : int
        Missing commands that still repeat the last one (≥ 0).
    last_command : float
        The command applied at the previous step (rad/step²).
    true_state : sequence of 3 floats
        x = [x1, x2, x3] of the plant now.
    u_max : float
        Input bound (> 0).

    Raises
    ------
    ValueError
        On an unknown policy or a negative count.
    """
    if policy not in MISSING_COMMAND_POLICIES:
        raise ValueError(f'missing_command.policy {policy!r}: one of '
                         f'{", ".join(MISSING_COMMAND_POLICIES)}')
    if missed_in_a_row < 1 or hold_steps < 0:
        raise ValueError(f'missing_command: missed_in_a_row {missed_in_a_row} must be >= 1, '
                         f'hold_steps {hold_steps} >= 0')
    if missed_in_a_row <= hold_steps or policy == 'hold':
        return float(last_command)
    if policy == 'zero':
        return 0.0
    return safe_command(true_state, u_max)[0]


#: Why the channel rejected a received command (counted per reason in its diagnostics).
COMMAND_REJECT_REASONS = ('nonfinite', 'over_hard_limit')


def check_command(command: float, hard_limit: float) -> str | None:
    """None if the actuator may apply ``command``, else the reason it must not.

    The hard limit is the actuator's own (physical) bound, above the controller's u_max: a
    command beyond u_max but within the hard limit is applied (and counted as a u_max violation
    by the controller and the scorer), one beyond the hard limit is never applied.

    Parameters
    ----------
    command : float
        u_k as received (rad/step²).
    hard_limit : float
        Largest |u| the actuator applies (> 0).
    """
    if not math.isfinite(command):
        return 'nonfinite'
    if abs(command) > hard_limit:
        return 'over_hard_limit'
    return None


#: Why the controller's covariance gate did not trust an estimate.
GATE_REASONS = ('uncertain_rate', 'uncertain_bearing', 'nonpositive_amplitude', 'nonfinite')


def untrusted_estimate(estimate: Sequence[float], covariance, max_rate_variance: float,
                       max_bearing_variance: float) -> str | None:
    """None if the controller may act on the estimate, else why not (:data:`GATE_REASONS`).

    An estimate is not trusted when its velocity variance P33 exceeds ``max_rate_variance``
    ((rad/step)²) or its bearing variance P22 exceeds ``max_bearing_variance`` (rad²): the
    filter says it does not know where the receiver points or how fast it turns (P0 = 1000 I
    of a restart from the prior); or when x̂1 ≤ 0 (the amplitude of Vd = x1 cos(x2 + ψ) is
    positive; x̂1 < 0 with x̂2 + π is the measurement's mirror image, into which a filter
    started from far away can fall).
    """
    x = np.asarray(estimate, dtype=float).reshape(3)
    P = np.asarray(covariance, dtype=float).reshape(3, 3)
    if not (np.isfinite(x).all() and np.isfinite(P).all()):
        return 'nonfinite'
    if P[2, 2] > max_rate_variance:
        return 'uncertain_rate'
    if P[1, 1] > max_bearing_variance:
        return 'uncertain_bearing'
    if x[0] <= 0.0:
        return 'nonpositive_amplitude'
    return None


def safe_command(estimate: Sequence[float], u_max: float) -> tuple[float, np.ndarray]:
    """The command for a stale estimate and the estimate it leads to.

    u = −clip(x̂3, −u_max, u_max): damp the angular velocity (with h = 1, x3 ← x3 + u, so a
    velocity within ±u_max stops in one step, a larger one decreases by u_max per step); the
    bearing is held where it is. Always finite and within ±u_max.

    Parameters
    ----------
    estimate : sequence of 3 floats
        x̂ = [x1, x2, x3], the last estimate propagated with the safe commands sent since.
    u_max : float
        Input bound (> 0).

    Returns
    -------
    u : float
    next_estimate : ndarray, shape (3,)
        x̂ propagated one step with u (the model of eq. 18 without noise).
    """
    if not u_max > 0.0 or not math.isfinite(u_max):
        raise ValueError(f'safe_command: u_max must be finite and > 0, got {u_max}')
    x = np.asarray(estimate, dtype=float).reshape(3)
    x = np.where(np.isfinite(x), x, 0.0)
    u = -float(np.clip(x[2], -u_max, u_max))
    return u, propagate(x[None, :], np.array([u]))[0]


def stale_command_stamp(last_stamp_ns: int, issued: int, dt_ns: int,
                        now_ns: int | None = None) -> int:
    """Stamp of the ``issued``-th safe command (1, 2, …) after the estimate ``last_stamp_ns``.

    Lockstep (``now_ns`` None): t_{k+issued}, the sample the channel waits for. Real time
    (stamps are wall-clock t_0 + k Δ, the channel applies a command at its next tick): the
    latest sample stamped at least Δ/2 before ``now_ns``, at least t_{k+1}. The margin covers
    the lag of the channel's tick behind its stamp; sent Δ/2 … 3Δ/4 after t_j (the caller
    checks every Δ/4), the command for sample j reaches the channel after sample j and before
    the tick that applies it.
    """
    if now_ns is None:
        return last_stamp_ns + issued * dt_ns
    steps = max(1, (now_ns - last_stamp_ns - dt_ns // 2) // dt_ns)
    return last_stamp_ns + steps * dt_ns


def restart_prior(estimate: Sequence[float], covariance, gap_steps: int,
                  process_cov) -> tuple[np.ndarray, np.ndarray]:
    """Prior of a restarted estimator from its checkpoint (x̂_c, P_c) ``gap_steps`` ago.

    Predict-only steps with an unknown (zero) command: x̂ ← A x̂, P ← A P Aᵀ + Q per step.
    """
    if gap_steps < 0:
        raise ValueError(f'restart_prior: gap_steps must be >= 0, got {gap_steps}')
    x = np.asarray(estimate, dtype=float).reshape(3)
    P = np.asarray(covariance, dtype=float).reshape(3, 3)
    Q = np.asarray(process_cov, dtype=float).reshape(3, 3)
    if not (np.isfinite(x).all() and np.isfinite(P).all()):
        raise ValueError('restart_prior: non-finite checkpoint')
    for _ in range(int(gap_steps)):
        x = A_MATRIX @ x
        P = A_MATRIX @ P @ A_MATRIX.T + Q
    return x, 0.5 * (P + P.T)


def blind_restart_prior(initial_estimate: Sequence[float], initial_covariance_diag,
                        rate_variance: float) -> tuple[np.ndarray, np.ndarray]:
    """Prior of an estimator restarted in the middle of a run without a usable checkpoint.

    The Table I prior (x̂3 = 3 rad/step, P0 = 1000 I) is the receiver's state at step 0 only;
    mid-run, the controller's safe commands have stopped the rotation while the estimator was
    away (u = −clip(x̂3, ±u_max), :func:`safe_command`), so x̂3 = 0 with variance
    ``rate_variance`` ((rad/step)²); amplitude and bearing keep the prior's x̂ and P0 (unknown).
    From the Table I prior the filter was measured to fall into the measurement's mirror
    image (x̂1 < 0, x̂3 ≈ 2π) and never re-acquire.
    """
    if not rate_variance > 0.0 or not math.isfinite(rate_variance):
        raise ValueError(f'blind_restart_prior: rate_variance must be finite and > 0, got '
                         f'{rate_variance}')
    x = np.asarray(initial_estimate, dtype=float).reshape(3).copy()
    P = np.diag(np.asarray(initial_covariance_diag, dtype=float).reshape(3))
    x[2], P[2, 2] = 0.0, rate_variance
    return x, P


def positive_branch(estimate: Sequence[float], covariance) -> tuple[np.ndarray, np.ndarray,
                                                                     bool]:
    """(x̂, P) on the branch x̂1 ≥ 0 of the measurement's mirror symmetry; flipped or not.

    Vd = x1 cos(x2 + ψ) is unchanged by (x1, x2) → (−x1, x2 + π), and the model's dynamics
    commute with it (x1 is constant, x2 ← x2 + x3), so a filter on the branch x̂1 < 0 is
    equivalent to its mirror image, whose x̂2 is the real bearing: x̂1 → −x̂1, x̂2 → x̂2 − π,
    P → J P J with J = diag(−1, 1, 1). A filter started from far away (a restart from the prior)
    can fall on that branch; the controller would then turn the receiver by π.
    """
    x = np.asarray(estimate, dtype=float).reshape(3).copy()
    P = np.asarray(covariance, dtype=float).reshape(3, 3).copy()
    if not x[0] < 0.0:
        return x, P, False
    x[0], x[1] = -x[0], x[1] - math.pi
    P[0, 1:] *= -1.0
    P[1:, 0] *= -1.0
    return x, P, True


def bearing_on_setpoint_branch(bearing_rad: float, setpoint_rad: float) -> float:
    """The estimated bearing on the whole-turn branch of the set-point: r + rem(x̂2 − r, 2π).

    Vd = x1 cos(x2 + ψ) is 2π-periodic in x2 (eq. 19), so an estimator restarted without a
    checkpoint learns the bearing modulo 2π only: it settles on x̂2 = x2 + 2πn for an n set by
    the scan phase at the restart (measured in process: up to 4 whole turns). Acting on x̂2
    as it is would turn the receiver n whole turns to reach a direction it already points in;
    on the branch of r, the controller turns it by at most π. Returns a value within π of r
    (the bearing as it is when either is not finite).
    """
    if not (math.isfinite(bearing_rad) and math.isfinite(setpoint_rad)):
        return bearing_rad
    return setpoint_rad + math.remainder(bearing_rad - setpoint_rad, 2.0 * math.pi)


@dataclass(frozen=True)
class FaultPlan:
    """Faults the channel injects into Vd (fault injection for the reliability tests).

    Attributes
    ----------
    vd_nan_steps : tuple of int
        Samples whose Vd is replaced by NaN.
    fade_start_step, fade_steps : int
        Fade window [start, start + steps) (0 steps: no fade).
    fade_gain : float
        Multiplicative attenuation of Vd inside the window (turbulence, a passing object).
    """

    vd_nan_steps: tuple[int, ...] = ()
    fade_start_step: int = 0
    fade_steps: int = 0
    fade_gain: float = 1.0

    def __post_init__(self) -> None:
        if self.fade_steps < 0 or self.fade_start_step < 0:
            raise ValueError('FaultPlan: fade_start_step and fade_steps must be >= 0')
        if not (math.isfinite(self.fade_gain) and self.fade_gain >= 0.0):
            raise ValueError(f'FaultPlan: fade_gain must be finite and >= 0, got '
                             f'{self.fade_gain}')
        if any(step < 0 for step in self.vd_nan_steps):
            raise ValueError('FaultPlan: vd_nan_steps must be >= 0')

    def in_fade(self, step: int) -> bool:
        """Whether ``step`` lies in the fade window."""
        return self.fade_start_step <= step < self.fade_start_step + self.fade_steps

    @property
    def active(self) -> bool:
        """Any fault configured."""
        return bool(self.vd_nan_steps) or (self.fade_steps > 0 and self.fade_gain != 1.0)


def inject_vd(vd: float, step: int, plan: FaultPlan) -> tuple[float, str | None]:
    """Vd of sample ``step`` after the plan's faults, and which fault (``nan``/``fade``)."""
    if step in plan.vd_nan_steps:
        return math.nan, 'nan'
    if plan.in_fade(step):
        return vd * plan.fade_gain, 'fade'
    return vd, None


def rejected_step(ekf, command) -> None:
    """The filter step for a rejected sample with a new stamp: predict only.

    The stored Vd_{k−1} is dropped too (it was already used as Vd_k in the previous update),
    so no row of the stacked measurement is left and the covariance grows by A P Aᵀ + Q.
    ``ekf`` is a :class:`~uwoc_ros.core.estimation.scanning_ekf.ScanningEkf` (batch rows all
    rejected).
    """
    ekf.prev_vd[:] = np.nan
    ekf.prev_psi[:] = np.nan
    return ekf.step(command, np.nan, np.nan)
