"""Controllers behind one interface, and the registry that names them.

Every controller maps the estimate x̂ = [x̂1, x̂2, x̂3] and the set-point [r2, r3] to a command
u, batched over a leading dimension S. The deviation x̃ = [x̂2 − r2, x̂3 − r3] is what they act
on (x1 is not controllable). The base class turns a raw command into the applied one: it
flags a violation of |u| ≤ u_max, clips only when ``controller.clip_to_u_max`` is on (off in
the paper scenario, so violations are measured as in the paper), and never lets a non-finite
command out.

The step is thin (issue 17): :meth:`Controller.compute` allocates no arrays, validates only
the shapes, and writes into the controller's preallocated :class:`ControlOutput`; with one row (a
ROS node, a single run) the law runs on Python floats, and :meth:`Controller.compute_one` takes
and returns floats (the node's path: no array on the way). Figures beyond the command
(:meth:`Controller.diagnostics`, e.g. the MPC's solve time) are assembled only when someone
asks for them. A new controller implements :meth:`Controller.raw_command` (the batch law into
a given array) and registers itself (:func:`register_controller`); ``raw_command_one`` (the
float law) is optional.

``p``, ``pid`` and ``lqr`` live here; ``mpc`` lives in :mod:`uwoc_ros.core.control.mpc` (the only
module that imports osqp) and registers itself when first asked for.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
import math
from math import isfinite
from typing import Any

import numpy as np
from scipy.linalg import solve_discrete_are

from uwoc_ros.core.control.registry import Registry, memory_state, restore_memory
from uwoc_ros.core.schema import CONTROLLER_NAMES, Scenario
from uwoc_ros.core.world.paper_plant import A_CONTROLLED, B_CONTROLLED

# Tolerance on |u| ≤ u_max when flagging a violation (solver round-off is not a violation).
VIOLATION_TOLERANCE = 1e-9


class ControlOutput:
    """The commands of one :meth:`Controller.compute` call, in buffers the controller owns.

    The arrays and the status list are allocated once, with the controller, and overwritten
    by its next ``compute``: copy what you keep (``out.command.copy()``). ``compute`` returns
    the same object every time. After :meth:`Controller.compute_one` (the float path of one
    row) the arrays are written when one of them is first read.

    Attributes
    ----------
    command : ndarray, shape (S,)
        The command to apply (clipped when clipping is on; always finite).
    raw : ndarray, shape (S,)
        What the control law asked for.
    violated : ndarray of bool, shape (S,)
        ``|raw| > u_max``.
    clipped : ndarray of bool, shape (S,)
        The command was clipped to ±u_max.
    status : list of str
        ``'ok'`` or a reason per row (e.g. ``'nonfinite_input'``, an MPC fallback).
    """

    __slots__ = ('_command', '_raw', '_violated', '_clipped', 'status', '_controller',
                 '_pending')

    def __init__(self, controller: Controller, batch: int) -> None:
        self._command = np.zeros(batch)
        self._raw = np.zeros(batch)
        self._violated = np.zeros(batch, dtype=bool)
        self._clipped = np.zeros(batch, dtype=bool)
        self.status = ['ok'] * batch
        self._controller = controller
        self._pending: tuple[float, float, bool, bool] | None = None

    def _arrays(self) -> None:
        """Write the one-row results of the float path into the arrays."""
        pending, self._pending = self._pending, None
        self._command[0], self._raw[0], self._violated[0], self._clipped[0] = pending

    @property
    def command(self) -> np.ndarray:
        if self._pending is not None:
            self._arrays()
        return self._command

    @property
    def raw(self) -> np.ndarray:
        if self._pending is not None:
            self._arrays()
        return self._raw

    @property
    def violated(self) -> np.ndarray:
        if self._pending is not None:
            self._arrays()
        return self._violated

    @property
    def clipped(self) -> np.ndarray:
        if self._pending is not None:
            self._arrays()
        return self._clipped

    @property
    def diagnostics(self) -> dict[str, Any]:
        """The controller's figures of this step (:meth:`Controller.diagnostics`), assembled
        now: read it before the next ``compute``."""
        return self._controller.diagnostics()


def lqr_gain(q_diag, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon LQR gain of eq. 34 and the DARE solution X of eq. 35.

    For the controlled pair (A = [[1, 1], [0, 1]], B = [0, 1]ᵀ). Eq. 35 as printed lacks the
    "+" in (BᵀXB + R)⁻¹ (NOTES item 13); this is the standard DARE.

    Returns
    -------
    K : ndarray, shape (1, 2)
    X : ndarray, shape (2, 2)
    """
    Q = np.diag(np.asarray(q_diag, dtype=float))
    R = np.array([[float(r)]])
    X = solve_discrete_are(A_CONTROLLED, B_CONTROLLED, Q, R)                    # eq. 35
    K = np.linalg.solve(B_CONTROLLED.T @ X @ B_CONTROLLED + R,
                        B_CONTROLLED.T @ X @ A_CONTROLLED)                       # eq. 34
    return K, X


def deviation(estimate, setpoint) -> np.ndarray:
    """x̃ = [x̂2 − r2, x̂3 − r3], shape (S, 2)."""
    estimate = np.atleast_2d(np.asarray(estimate, dtype=float))
    setpoint = np.atleast_2d(np.asarray(setpoint, dtype=float))
    return estimate[:, 1:3] - setpoint


class Controller(ABC):
    """Base class: subclasses implement the control law :meth:`raw_command`.

    The step (:meth:`compute`) allocates no arrays (but on a batch's rare non-finite input): it
    writes into the preallocated :attr:`output` and leaves the controller's figures in its
    state, assembled by :meth:`diagnostics` only when someone asks (a node that publishes
    them, a benchmark). With one row (a ROS node, a single run) the law runs on Python floats
    (:meth:`raw_command_one`), with more rows on arrays.

    Parameters
    ----------
    scenario : Scenario
        The controller reads ``scenario.controller`` (and the MPC also the link budget).
    batch : int
        Number of independent loops controlled at once.
    """

    name = ''
    #: Attributes that carry the controller's memory from one step to the next: what
    #: :meth:`state` saves and :meth:`restore` puts back (a restarted node continues).
    state_attributes: tuple[str, ...] = ()

    def __init__(self, scenario: Scenario, batch: int = 1) -> None:
        if batch < 1:
            raise ValueError(f'controller batch must be >= 1, got {batch}')
        self.scenario = scenario
        self.config = scenario.controller
        self.sample_period_s = scenario.sample_period_s
        self.u_max = self.config.u_max
        self.clip = self.config.clip_to_u_max
        self.batch = batch
        self.output = ControlOutput(self, batch)
        self._violation_limit = self.u_max + VIOLATION_TOLERANCE
        self._estimate_shape, self._setpoint_shape = (batch, 3), (batch, 2)
        self._ok_status = ['ok'] * batch
        self._deviation = np.zeros((batch, 2))          # x̃ of the batch path
        self._abs_raw = np.zeros(batch)
        # the one-row path of a law that has only the batch form
        self._float_law = type(self).raw_command_one is not Controller.raw_command_one
        self._zero_estimate, self._zero_setpoint = np.zeros((1, 3)), np.zeros((1, 2))
        self._one_estimate, self._one_setpoint = np.zeros((1, 3)), np.zeros((1, 2))
        self._one_raw = np.zeros(1)

    def reset(self, estimate=None, setpoint=None, last_command=None) -> None:
        """Start (or restart after a switch) from the current loop state, bumpless.

        Stateless controllers have nothing to do; stateful ones initialise their memory so that
        their first command continues ``last_command`` where they can.
        """

    def state(self) -> dict[str, Any]:
        """The controller's memory (:attr:`state_attributes`) as JSON-compatible data."""
        return memory_state(self, 'batch', self.batch)

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from a :meth:`state` of a controller of the same name and batch.

        Raises
        ------
        ValueError
            If the state is of another controller or batch, lacks an attribute, or an array
            has another shape than this controller's.
        """
        restore_memory(self, state, 'controller', 'batch', self.batch)

    def diagnostics(self) -> dict[str, Any]:
        """Controller-specific figures of the last step (e.g. solve time, iterations), lists
        per row, built from the controller's state now. Empty for the explicit laws."""
        return {}

    # -- the control law (subclasses) ---------------------------------------------------------

    @abstractmethod
    def raw_command(self, estimate: np.ndarray, setpoint: np.ndarray, x_dev: np.ndarray,
                    raw: np.ndarray) -> None:
        """The control law on a batch: write u per row into ``raw`` (S,).

        ``x_dev`` is x̃ = [x̂2 − r2, x̂3 − r3] (S, 2); every input is finite. A row whose
        law fails writes its reason into ``self.output.status[row]`` (preset to ``'ok'``).
        """

    def raw_command_one(self, x1: float, e2: float, e3: float, r2: float) -> float:
        """The control law on one row of Python floats (x̂1, x̃2, x̃3, r2): u (optional).

        The laws of this package implement it (the ROS node's path, no arrays); a controller
        without it runs :meth:`raw_command` on its one-row arrays instead.
        """
        raise NotImplementedError

    def _raw_one_from_batch(self, estimate: np.ndarray, setpoint: np.ndarray,
                            finite_in: bool) -> float:
        if not finite_in:
            estimate, setpoint = self._zero_estimate, self._zero_setpoint
        x_dev = self._deviation
        np.subtract(estimate[:, 1:3], setpoint, out=x_dev)
        self.raw_command(estimate, setpoint, x_dev, self._one_raw)
        return self._one_raw.item(0)

    def _after_command(self, raw: np.ndarray, command: np.ndarray, clipped: np.ndarray) -> None:
        """Hook for stateful controllers (anti-windup), batch path."""

    def _after_command_one(self, clipped: bool) -> None:
        """Hook for stateful controllers, one-row path (default: the batch hook on
        :attr:`output`)."""
        out = self.output
        self._after_command(out.raw, out.command, out.clipped)

    # -- the step -----------------------------------------------------------------------------

    def compute(self, estimate: np.ndarray, setpoint: np.ndarray) -> ControlOutput:
        """Commands for estimates (S, 3) and set-points (S, 2), with bound handling.

        A non-finite estimate or set-point gives the command 0 and the status
        ``'nonfinite_input'`` (the law sees zeros); a non-finite raw command gives 0 and
        ``'nonfinite_command'``. Returns :attr:`output`, overwritten by the next call.

        Raises
        ------
        ValueError
            If the arrays do not have the shapes (S, 3) and (S, 2) of this controller.
        """
        try:
            wrong = (estimate.shape != self._estimate_shape
                     or setpoint.shape != self._setpoint_shape)
        except AttributeError:
            wrong = True
        if wrong:
            raise ValueError(f'{self.name} controller (batch {self.batch}): compute needs '
                             f'arrays of shape {self._estimate_shape} and '
                             f'{self._setpoint_shape}, got {np.shape(estimate)} and '
                             f'{np.shape(setpoint)}')
        if self.batch == 1:
            self._compute_one(estimate, setpoint)
        else:
            self._compute_batch(estimate, setpoint)
        return self.output

    def compute_one(self, x1: float, x2: float, x3: float, r2: float, r3: float) -> float:
        """The command for one estimate [x̂1, x̂2, x̂3] and set-point [r2, r3] given as
        floats: :meth:`compute` of a batch-1 controller without its arrays (a ROS node's
        path: the message's floats in, the command's float out).

        The same law, bound handling and statuses as :meth:`compute`; :attr:`output` holds
        the step's results (its arrays are written when first read). No checks: the caller
        passes floats to a controller of batch 1.
        """
        return self._step_one(x1, x2, x3, r2, r3, None, None)

    def _compute_one(self, estimate: np.ndarray, setpoint: np.ndarray) -> None:
        (x1, x2, x3), = estimate.tolist()
        (r2, r3), = setpoint.tolist()
        self._step_one(x1, x2, x3, r2, r3, estimate, setpoint)

    def _step_one(self, x1: float, x2: float, x3: float, r2: float, r3: float,
                  estimate: np.ndarray | None, setpoint: np.ndarray | None) -> float:
        out = self.output
        # a finite sum has finite terms; an overflowing one is settled term by term
        finite_in = ((x1 + x2 + x3 + r2 + r3) * 0.0 == 0.0
                     or (isfinite(x1) and isfinite(x2) and isfinite(x3) and isfinite(r2)
                         and isfinite(r3)))
        if not finite_in:
            x1 = x2 = x3 = r2 = r3 = 0.0
        out.status[0] = 'ok'
        if self._float_law:
            raw = self.raw_command_one(x1, x2 - r2, x3 - r3, r2)
        else:
            if estimate is None:
                estimate, setpoint = self._one_estimate, self._one_setpoint
                estimate[0, 0], estimate[0, 1], estimate[0, 2] = x1, x2, x3
                setpoint[0, 0], setpoint[0, 1] = r2, r3
            raw = self._raw_one_from_batch(estimate, setpoint, finite_in)
        if not finite_in:
            out.status[0], raw = 'nonfinite_input', 0.0
        elif raw * 0.0 != 0.0:
            out.status[0], raw = 'nonfinite_command', 0.0
        limit = self._violation_limit
        violated = raw > limit or raw < -limit
        if self.clip:
            u_max = self.u_max
            command = u_max if raw > u_max else -u_max if raw < -u_max else raw
        else:
            command = raw
        clipped = violated and self.clip
        out._pending = (command, raw, violated, clipped)
        self._after_command_one(clipped)
        return command

    def _compute_batch(self, estimate: np.ndarray, setpoint: np.ndarray) -> None:
        out = self.output
        raw = out.raw
        out.status[:] = self._ok_status
        # one sum tells whether every input is finite (an overflow of finite values only
        # sends the step down the exact path)
        finite_in = None
        if not isfinite(float(estimate.sum()) + float(setpoint.sum())):
            finite_in = np.isfinite(estimate).all(axis=1) & np.isfinite(setpoint).all(axis=1)
            estimate = np.where(finite_in[:, None], estimate, 0.0)
            setpoint = np.where(finite_in[:, None], setpoint, 0.0)
        x_dev = self._deviation
        np.subtract(estimate[:, 1:3], setpoint, out=x_dev)
        self.raw_command(estimate, setpoint, x_dev, raw)
        if finite_in is not None or not isfinite(float(raw.sum())):
            self._nonfinite_rows(finite_in)
        np.abs(raw, out=self._abs_raw)
        np.greater(self._abs_raw, self._violation_limit, out=out.violated)
        if self.clip:
            np.clip(raw, -self.u_max, self.u_max, out=out.command)
            np.copyto(out.clipped, out.violated)
        else:
            np.copyto(out.command, raw)
        self._after_command(raw, out.command, out.clipped)

    def _nonfinite_rows(self, finite_in: np.ndarray | None) -> None:
        """Zero the commands of rows with a non-finite input or command, and say why."""
        out = self.output
        finite_out = np.isfinite(out.raw)
        if finite_in is None:
            finite_in = np.ones(self.batch, dtype=bool)
        for index in np.flatnonzero(~finite_in):
            out.status[index] = 'nonfinite_input'
        for index in np.flatnonzero(finite_in & ~finite_out):
            out.status[index] = 'nonfinite_command'
        out.raw[~(finite_in & finite_out)] = 0.0


class StaticGainController(Controller):
    """u = −G x̃ for a fixed gain G, with a bumpless transfer after a switch.

    A static law has no memory to initialise, so taking over from another controller would
    jump by the difference of the two laws. :meth:`reset` with a ``last_command`` records that
    difference as an offset added to the law and decaying as exp(−k / τ) with
    τ = ``controller.switch_transfer_steps`` (0: no transfer), the classic bumpless transfer.
    """

    state_attributes = ('transfer_offset',)

    def __init__(self, scenario: Scenario, batch: int = 1) -> None:
        super().__init__(scenario, batch)
        self._gain = np.array(self.gain(), dtype=float)
        self._g2, self._g3 = (float(g) for g in self._gain)
        self.reset()

    def gain(self) -> np.ndarray:
        """G, shape (2,)."""
        raise NotImplementedError

    def reset(self, estimate=None, setpoint=None, last_command=None) -> None:
        self.transfer_offset = np.zeros(self.batch)
        steps = self.config.switch_transfer_steps
        self.transfer_decay = math.exp(-1.0 / steps) if steps > 0 else 0.0
        if estimate is None or setpoint is None or last_command is None or steps <= 0:
            return
        law = -(deviation(estimate, setpoint) @ self.gain())
        offset = np.asarray(last_command, dtype=float).reshape(-1) - law
        self.transfer_offset = np.where(np.isfinite(offset), offset, 0.0)

    def raw_command(self, estimate, setpoint, x_dev, raw):
        np.matmul(x_dev, self._gain, out=raw)
        np.negative(raw, out=raw)
        offset = self.transfer_offset
        raw += offset
        offset *= self.transfer_decay

    def raw_command_one(self, x1, e2, e3, r2):
        offset = self.transfer_offset
        transfer = offset.item(0)
        if transfer:
            offset[0] = transfer * self.transfer_decay
        return -(e2 * self._g2 + e3 * self._g3) + transfer

    def _after_command_one(self, clipped: bool) -> None:
        """Nothing to do: a static law has no memory to hold back."""


class PController(StaticGainController):
    """u = −Kp x̃ (Table I: Kp = [0.1, 0.4])."""

    name = 'p'

    def gain(self) -> np.ndarray:
        return np.asarray(self.config.p.kp)


class LqrController(StaticGainController):
    """u = −K_LQR x̃ with K_LQR from the DARE (eq. 34–36)."""

    name = 'lqr'

    def __init__(self, scenario: Scenario, batch: int = 1) -> None:
        gains = scenario.controller.lqr
        self.lqr_gain, self.riccati = lqr_gain(gains.q_diag, gains.r)
        super().__init__(scenario, batch)

    def gain(self) -> np.ndarray:
        return self.lqr_gain[0]                                                   # eq. 36


class PidController(Controller):
    """PID on x̃ with the integral and derivative taken over Δ (NOTES item 7).

    u_k = −(Kp e_k + Ki I_k + Kd D_k), I_k = I_{k−1} + e_k Δ, D_k = (e_k − e_{k−1}) / Δ, with
    e = x̃ and e_{−1} = e_0 (no derivative kick on the first sample). With anti-windup on, the
    integral is not advanced on a step whose command is clipped (conditional integration).
    """

    name = 'pid'
    state_attributes = ('integral', 'previous_error')

    def __init__(self, scenario: Scenario, batch: int = 1) -> None:
        super().__init__(scenario, batch)
        gains = self.config.pid
        self.kp = np.asarray(gains.kp, dtype=float)
        self.ki = np.asarray(gains.ki, dtype=float)
        self.kd = np.asarray(gains.kd, dtype=float)
        self._gains_one = tuple(float(g) for g in (*self.kp, *self.ki, *self.kd))
        self._anti_windup = bool(gains.anti_windup)
        self._pending = np.zeros((batch, 2))            # I_k before the anti-windup decision
        self._pending_one = (0.0, 0.0)                  # the same, one-row path
        self._term = np.zeros(batch)
        self.reset()

    def reset(self, estimate=None, setpoint=None, last_command=None) -> None:
        """Zero memory, or (bumpless) an integral that reproduces ``last_command`` now."""
        self.integral = np.zeros((self.batch, 2))
        self.previous_error = None
        if estimate is None or setpoint is None or last_command is None:
            return
        error = deviation(estimate, setpoint)
        self.previous_error = error
        ki_norm2 = float(self.ki @ self.ki)
        if ki_norm2 > 0.0:
            # −(Kp e + Ki I) = u_last, I along Ki, less the e Δ the next step adds.
            target = -np.asarray(last_command, dtype=float).reshape(-1) - error @ self.kp
            self.integral = np.outer(target / ki_norm2, self.ki) - error * self.sample_period_s

    def raw_command(self, estimate, setpoint, x_dev, raw):
        dt = self.sample_period_s
        previous = self.previous_error
        if previous is None:
            previous = self.previous_error = x_dev.copy()          # once after a reset
        pending, term = self._pending, self._term
        np.multiply(x_dev, dt, out=pending)
        pending += self.integral                                      # I_k
        np.matmul(x_dev, self.kp, out=raw)                            # Kp e
        np.matmul(pending, self.ki, out=term)
        raw += term                                                   # + Ki I
        np.subtract(x_dev, previous, out=previous)                    # e_k − e_{k−1}
        previous /= dt
        np.matmul(previous, self.kd, out=term)
        raw += term                                                   # + Kd D
        np.negative(raw, out=raw)
        np.copyto(previous, x_dev)                                    # e_{k−1} ← e_k

    def raw_command_one(self, x1, e2, e3, r2):
        dt = self.sample_period_s
        kp2, kp3, ki2, ki3, kd2, kd3 = self._gains_one
        previous = self.previous_error
        if previous is None:
            previous = self.previous_error = np.array([[e2, e3]])    # once after a reset
        integral = self.integral
        i2 = integral.item(0) + e2 * dt
        i3 = integral.item(1) + e3 * dt
        d2 = (e2 - previous.item(0)) / dt
        d3 = (e3 - previous.item(1)) / dt
        self._pending_one = (i2, i3)
        previous[0, 0], previous[0, 1] = e2, e3
        return -((e2 * kp2 + e3 * kp3) + (i2 * ki2 + i3 * ki3) + (d2 * kd2 + d3 * kd3))

    def _after_command(self, raw, command, clipped) -> None:
        if self._anti_windup and clipped.any():
            np.copyto(self.integral, self._pending, where=~clipped[:, None])
        else:
            np.copyto(self.integral, self._pending)

    def _after_command_one(self, clipped: bool) -> None:
        if not (clipped and self._anti_windup):
            integral = self.integral
            integral[0, 0], integral[0, 1] = self._pending_one


ControllerFactory = Callable[[Scenario, int], Controller]
# p, pid, lqr here; mpc registered by its module, imported on first use.
_REGISTRY = Registry('controller', CONTROLLER_NAMES,
                     {'p': PController, 'pid': PidController, 'lqr': LqrController},
                     {'mpc': 'uwoc_ros.core.control.mpc'})


def register_controller(name: str, factory: ControllerFactory) -> None:
    """Add a controller to the registry under ``name``."""
    _REGISTRY.register(name, factory)


def available_controllers() -> tuple[str, ...]:
    """Names that :func:`make_controller` accepts."""
    return CONTROLLER_NAMES


def make_controller(name: str, scenario: Scenario, batch: int = 1) -> Controller:
    """Build the controller ``name`` (mpc | lqr | pid | p) for ``scenario``.

    Raises
    ------
    ValueError
        For an unknown name, listing the known ones, or an invalid configuration.
    """
    return _REGISTRY.factory(name)(scenario, batch)
