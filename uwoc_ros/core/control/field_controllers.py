"""Two-axis gimbal controllers of the field world behind one interface, and their registry.

Every controller maps the estimator's per-axis pointing error e, error rate ė, LOS rate λ̇ (and
optionally LOS acceleration a) and the BER cone e_max to a gimbal acceleration command u
(rad/s², held over the next sample), batched over R runs; the model is
:mod:`uwoc_ros.core.control.field_model` (M1)-(M4). The base class enforces the gimbal's hard
limits on every command: u is clipped to the interval that keeps |u| ≤ u_max and the gimbal
rate |ω₀ + T u| ≤ ω_max (ω₀ = ė + λ̇), and every clipped axis is counted
(``saturation_count``); the MPC meets the limits by construction and is clipped only by solver
round-off. A non-finite input gives u = 0 on that run (``'nonfinite_input'``), never a crash.

Names: ``p``, ``pid``, ``lqr`` here, ``mpc`` in :mod:`uwoc_ros.core.control.field_mpc` (it
imports osqp; registered when first asked for). Switching follows the paper's controllers
(:mod:`uwoc_ros.core.control.controllers`): :meth:`FieldController.reset` with the loop's state and
the last command makes the new controller take over bumplessly (static laws: a decaying
offset; PID: its integral; MPC: no memory).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
import math
from typing import Any

import numpy as np

from uwoc_ros.core.control.field_model import (
    FieldControlSettings,
    axis_lqr,
    command_interval,
)
from uwoc_ros.core.control.registry import Registry, memory_state, restore_memory
from uwoc_ros.core.schema import CONTROLLER_NAMES

_ADD_REDUCE = np.add.reduce
# A command beyond its interval by less than this is solver round-off, not a saturation.
SATURATION_TOLERANCE = 1e-9


class FieldControlOutput:
    """Commands of one :meth:`FieldController.compute`, in buffers the controller owns
    (overwritten by the next call: copy what you keep).

    Attributes
    ----------
    command : ndarray, shape (R, 2)
        Gimbal acceleration [pan, tilt] (rad/s²) within the gimbal's limits.
    raw : ndarray, shape (R, 2)
        What the law asked for.
    saturated : ndarray of bool, shape (R, 2)
        The axis was clipped to its limits this step.
    status : list of str
        ``'ok'`` or a reason per run (``'nonfinite_input'``, an MPC fallback).
    """

    __slots__ = ('command', 'raw', 'saturated', 'status')

    def __init__(self, runs: int) -> None:
        self.command = np.zeros((runs, 2))
        self.raw = np.zeros((runs, 2))
        self.saturated = np.zeros((runs, 2), dtype=bool)
        self.status = ['ok'] * runs


class FieldController(ABC):
    """Base class: subclasses implement :meth:`raw_command` (the law on finite inputs).

    Parameters
    ----------
    settings : FieldControlSettings
    runs : int
        R, the batch.
    """

    name = ''
    state_attributes: tuple[str, ...] = ()

    def __init__(self, settings: FieldControlSettings, runs: int = 1) -> None:
        if runs < 1:
            raise ValueError(f'{self.name} field controller: runs must be >= 1, got {runs}')
        self.settings = settings
        self.runs = int(runs)
        self.sample_period_s = settings.sample_period_s
        self.output = FieldControlOutput(runs)
        self.saturation_count = np.zeros((runs, 2), dtype=int)
        self.nonfinite_count = np.zeros(runs, dtype=int)
        self._lo = np.zeros((runs, 2))
        self._hi = np.zeros((runs, 2))
        self._rate = np.zeros((runs, 2))
        self._zero_accel = np.zeros((runs, 2))
        self._shape2 = (runs, 2)
        self._gap = np.zeros((runs, 2))
        self._rate_limit = settings.rate_limit
        self._accel_limit = settings.accel_limit

    def skip_unused(self, unused: np.ndarray) -> None:
        """Declare the runs whose command the caller will not use in the next :meth:`compute`
        (bool, shape (R,)): a controller may spend nothing on them (the MPC solves no QP
        there; its command is then the unconstrained plan's). The explicit laws compute
        every run, so their state and counts are those of a call without it."""

    # -- switching and memory -----------------------------------------------------------------

    def reset(self, error_rad=None, error_rate_rad_per_s=None, last_command=None) -> None:
        """Start, or take over after a switch from the loop's state, bumplessly."""

    def state(self) -> dict[str, Any]:
        """The controller's memory as JSON-compatible data."""
        return memory_state(self, 'runs', self.runs)

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from a :meth:`state` of a controller of the same name and batch.

        Raises
        ------
        ValueError
            If the state is another controller's or batch's, or lacks an attribute.
        """
        restore_memory(self, state, 'field controller', 'runs', self.runs)

    def diagnostics(self) -> dict[str, Any]:
        """Figures of the last step beyond the command (empty for the explicit laws)."""
        return {'saturation_count': self.saturation_count.tolist()}

    # -- the law ------------------------------------------------------------------------------

    @abstractmethod
    def raw_command(self, error_rad: np.ndarray, error_rate_rad_per_s: np.ndarray,
                    los_rate_rad_per_s: np.ndarray, los_accel_rad_per_s2: np.ndarray,
                    cone_rad: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                    raw: np.ndarray) -> None:
        """Write u (R, 2) into ``raw``; every input is finite, [lo, hi] is the interval of
        (M4) per axis."""

    def _after_command(self, saturated: np.ndarray) -> None:
        """Hook for stateful laws (anti-windup)."""

    # -- the step -----------------------------------------------------------------------------

    def compute(self, error_rad: np.ndarray, error_rate_rad_per_s: np.ndarray,
                los_rate_rad_per_s: np.ndarray, cone_rad: np.ndarray,
                los_accel_rad_per_s2: np.ndarray | None = None) -> FieldControlOutput:
        """Gimbal commands for one sample.

        Parameters
        ----------
        error_rad, error_rate_rad_per_s : ndarray, shape (R, 2)
            e = boresight − (LOS + scan offset) and ė per axis [pan, tilt].
        los_rate_rad_per_s : ndarray, shape (R, 2)
            λ̇, the estimated rate of the target angle per axis.
        cone_rad : ndarray, shape (R,)
            e_max, the largest pointing error that keeps the link under the FEC limit.
        los_accel_rad_per_s2 : ndarray, shape (R, 2), optional
            a, held over the horizon (default 0: constant LOS rate).

        Returns
        -------
        FieldControlOutput
            :attr:`output`, overwritten by the next call.

        Raises
        ------
        ValueError
            For arrays of the wrong shape.
        """
        accel = self._zero_accel if los_accel_rad_per_s2 is None else los_accel_rad_per_s2
        self._check_shapes(error_rad, error_rate_rad_per_s, los_rate_rad_per_s, accel, cone_rad)
        out = self.output
        status = out.status
        for run in range(self.runs):
            status[run] = 'ok'
        add = _ADD_REDUCE       # the ufunc itself: ndarray.sum's Python wrapper costs more
        total = (float(add(error_rad, None)) + float(add(error_rate_rad_per_s, None))
                 + float(add(los_rate_rad_per_s, None)) + float(add(accel, None))
                 + float(add(cone_rad, None)))
        finite = None
        if not math.isfinite(total):
            finite, error_rad, error_rate_rad_per_s, los_rate_rad_per_s, accel, cone_rad = (
                _finite_runs(error_rad, error_rate_rad_per_s, los_rate_rad_per_s, accel,
                             cone_rad))
        rate, lo, hi = self._rate, self._lo, self._hi
        np.add(error_rate_rad_per_s, los_rate_rad_per_s, out=rate)          # ω₀ = ė + λ̇
        command_interval(rate, self._rate_limit, self._accel_limit, self.sample_period_s,
                         lo, hi)                                             # (M4)
        raw = out.raw
        self.raw_command(error_rad, error_rate_rad_per_s, los_rate_rad_per_s, accel, cone_rad,
                         lo, hi, raw)
        if finite is not None or not math.isfinite(float(add(raw, None))):
            self._zero_nonfinite(raw, finite)
        self._clip_to_limits(raw, lo, hi)
        return out

    def _check_shapes(self, error_rad, error_rate_rad_per_s, los_rate_rad_per_s, accel,
                      cone_rad) -> None:
        """Raise ValueError unless every input has the batch's shape."""
        shape = self._shape2
        try:
            wrong = (error_rad.shape != shape or error_rate_rad_per_s.shape != shape
                     or los_rate_rad_per_s.shape != shape or accel.shape != shape
                     or cone_rad.shape != (self.runs,))
        except AttributeError:
            wrong = True
        if wrong:
            raise ValueError(f'{self.name} field controller (runs {self.runs}): compute needs '
                             f'error, error rate, LOS rate (and LOS acceleration) of shape '
                             f'{shape} and a cone of shape ({self.runs},), got '
                             f'{np.shape(error_rad)}, {np.shape(error_rate_rad_per_s)}, '
                             f'{np.shape(los_rate_rad_per_s)}, {np.shape(accel)}, '
                             f'{np.shape(cone_rad)}')

    def _zero_nonfinite(self, raw: np.ndarray, finite: np.ndarray | None) -> None:
        """u = 0 on every run with a non-finite input (``finite``) or command, counted."""
        status = self.output.status
        bad = ~np.isfinite(raw).all(axis=1)
        if finite is not None:
            bad |= ~finite
        for run in np.flatnonzero(bad):
            status[run] = 'nonfinite_input' if finite is not None and not finite[run] \
                else 'nonfinite_command'
        self.nonfinite_count += bad
        raw[bad] = 0.0

    def _clip_to_limits(self, raw: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        """The command: ``raw`` clipped to [lo, hi]; every clipped axis counted."""
        out = self.output
        command, gap = out.command, self._gap
        np.maximum(raw, lo, out=command)
        np.minimum(command, hi, out=command)
        np.subtract(command, raw, out=gap)
        np.abs(gap, out=gap)
        sat = out.saturated
        np.greater(gap, SATURATION_TOLERANCE, out=sat)
        self.saturation_count += sat
        self._after_command(sat)


def _finite_runs(error_rad, error_rate_rad_per_s, los_rate_rad_per_s, accel, cone_rad):
    """(runs whose inputs are all finite, the inputs with the other runs' zeroed, cone 1)."""
    finite = (np.isfinite(error_rad).all(axis=1)
              & np.isfinite(error_rate_rad_per_s).all(axis=1)
              & np.isfinite(los_rate_rad_per_s).all(axis=1)
              & np.isfinite(accel).all(axis=1) & np.isfinite(cone_rad))
    keep = finite[:, None]
    return (finite, np.where(keep, error_rad, 0.0), np.where(keep, error_rate_rad_per_s, 0.0),
            np.where(keep, los_rate_rad_per_s, 0.0), np.where(keep, accel, 0.0),
            np.where(finite, cone_rad, 1.0))


class StaticGainFieldController(FieldController):
    """u = a − K x per axis for x = [e, ė], with the bumpless transfer of the paper's static
    laws: after a switch the difference to the last command decays as exp(−k/τ)."""

    state_attributes = ('transfer_offset',)

    def __init__(self, settings: FieldControlSettings, runs: int = 1) -> None:
        super().__init__(settings, runs)
        gain = np.asarray(self.gain(), dtype=float)
        self._k_e, self._k_r = float(gain[0]), float(gain[1])
        steps = settings.switch_transfer_steps
        self.transfer_decay = math.exp(-1.0 / steps) if steps > 0 else 0.0
        self._transferring = False
        self.reset()

    def gain(self) -> np.ndarray:
        """[k_e, k_ė] per axis."""
        raise NotImplementedError

    def reset(self, error_rad=None, error_rate_rad_per_s=None, last_command=None) -> None:
        self.transfer_offset = np.zeros((self.runs, 2))
        self._transferring = False
        if error_rad is None or error_rate_rad_per_s is None or last_command is None:
            return
        if self.settings.switch_transfer_steps <= 0:
            return
        law = -(self._k_e * np.asarray(error_rad) + self._k_r * np.asarray(error_rate_rad_per_s))
        offset = np.asarray(last_command, dtype=float).reshape(self.runs, 2) - law
        self.transfer_offset = np.where(np.isfinite(offset), offset, 0.0)
        self._transferring = True

    def raw_command(self, error_rad, error_rate_rad_per_s, los_rate_rad_per_s,
                    los_accel_rad_per_s2, cone_rad, lo, hi, raw):
        np.multiply(error_rad, -self._k_e, out=raw)
        raw -= self._k_r * error_rate_rad_per_s
        raw += los_accel_rad_per_s2
        if self._transferring:
            raw += self.transfer_offset
            self.transfer_offset *= self.transfer_decay


class PFieldController(StaticGainFieldController):
    """u = a − (k_e e + k_ė ė) per axis (``field_control.p_gain``)."""

    name = 'p'

    def gain(self) -> np.ndarray:
        return np.asarray(self.settings.p_gain)


class LqrFieldController(StaticGainFieldController):
    """u = a − K_LQR x per axis, K_LQR from the DARE of (M3) (``field_control.lqr_*``)."""

    name = 'lqr'

    def __init__(self, settings: FieldControlSettings, runs: int = 1) -> None:
        self.lqr_gain, self.riccati = axis_lqr(settings)
        super().__init__(settings, runs)

    def gain(self) -> np.ndarray:
        return self.lqr_gain[0]


class PidFieldController(FieldController):
    """u = a − (kp e + ki I + kd ė) per axis, I_k = I_{k−1} + T e_k; the derivative is the
    estimator's ė (no differencing of a noisy e). With anti-windup the integral is held on a
    saturated axis (conditional integration)."""

    name = 'pid'
    state_attributes = ('integral',)

    def __init__(self, settings: FieldControlSettings, runs: int = 1) -> None:
        super().__init__(settings, runs)
        self.kp = np.asarray(settings.pid_kp, dtype=float)
        self.ki = np.asarray(settings.pid_ki, dtype=float)
        self.kd = np.asarray(settings.pid_kd, dtype=float)
        self._pending = np.zeros((runs, 2))
        self.reset()

    def reset(self, error_rad=None, error_rate_rad_per_s=None, last_command=None) -> None:
        """Zero integral, or (bumpless) the integral that reproduces ``last_command`` now."""
        self.integral = np.zeros((self.runs, 2))
        if error_rad is None or error_rate_rad_per_s is None or last_command is None:
            return
        e = np.asarray(error_rad, dtype=float)
        law = -(self.kp * e + self.kd * np.asarray(error_rate_rad_per_s, dtype=float))
        ki = np.where(self.ki > 0.0, self.ki, 1.0)
        target = np.where(self.ki > 0.0,
                          -(np.asarray(last_command, dtype=float).reshape(self.runs, 2) - law)
                          / ki, 0.0)
        # the next step adds T e before the law reads the integral
        self.integral = np.where(np.isfinite(target), target - e * self.sample_period_s, 0.0)

    def raw_command(self, error_rad, error_rate_rad_per_s, los_rate_rad_per_s,
                    los_accel_rad_per_s2, cone_rad, lo, hi, raw):
        pending = self._pending
        np.multiply(error_rad, self.sample_period_s, out=pending)
        pending += self.integral
        np.multiply(error_rad, -self.kp, out=raw)
        raw -= self.ki * pending
        raw -= self.kd * error_rate_rad_per_s
        raw += los_accel_rad_per_s2

    def _after_command(self, saturated):
        if self.settings.pid_anti_windup:
            np.copyto(self.integral, self._pending, where=~saturated)
        else:
            np.copyto(self.integral, self._pending)


FieldControllerFactory = Callable[[FieldControlSettings, int], FieldController]
FIELD_CONTROLLER_NAMES = CONTROLLER_NAMES     # the same names and switch as the paper's
# p, pid, lqr here; mpc registered by its module (it imports osqp), imported on first use.
_REGISTRY = Registry('field controller', FIELD_CONTROLLER_NAMES,
                     {'p': PFieldController, 'pid': PidFieldController,
                      'lqr': LqrFieldController},
                     {'mpc': 'uwoc_ros.core.control.field_mpc'})


def register_field_controller(name: str, factory: FieldControllerFactory) -> None:
    """Add a field controller to the registry under ``name``."""
    _REGISTRY.register(name, factory)


def make_field_controller(name: str, settings: FieldControlSettings,
                          runs: int = 1) -> FieldController:
    """Build the field controller ``name`` (mpc | lqr | pid | p).

    Raises
    ------
    ValueError
        For an unknown name (listing the known ones) or a bad configuration.
    """
    return _REGISTRY.factory(name)(settings, runs)


def switch_field_controller(current: FieldController, name: str, error_rad,
                            error_rate_rad_per_s) -> FieldController:
    """The controller ``name`` taking over from ``current`` bumplessly (same settings and
    batch), from the loop's state and ``current``'s last command."""
    new = make_field_controller(name, current.settings, current.runs)
    new.reset(error_rad, error_rate_rad_per_s, current.output.command.copy())
    return new
