"""Tracking MPC of eq. 37 as one sparse QP, built once and solved by OSQP every step.

The parts: :mod:`~uwoc_ros.core.control.mpc_settings` (the ``controller.mpc.*`` schema),
:mod:`~uwoc_ros.core.control.mpc_qp` (the formulation, the QP's layout and per-step bounds),
:mod:`~uwoc_ros.core.control.mpc_shortcut` (the exact shortcut) and this module, the
controller that runs them (docs/mpc.md has the derivation and the measured choices).

Solving. The exact shortcut first: when the unconstrained plan meets every inequality row it
is the QP's optimum and is returned without calling OSQP (``controller.mpc.shortcut``, on by
default; off, OSQP is warm-started with it and certifies it in one iteration). Otherwise only
the vectors change from step to step (x̃(0), the box, the interval of u(0)); the matrices are
set up once. OSQP is warm-started with the previous solution shifted by one step, else the
saturated LQR rollout. Away from the optimum ADMM runs to a loose tolerance and the solution
is polished; a polished point that is not a verified KKT point is refined by ADMM to
``refine_eps``. A solve that does not end ``solved`` (or gives a non-finite u(0)) is replaced
by h(x̂) clipped to the bounds and flagged ``'fallback:<reason>'``. This is the only module of
the paper's controllers that imports osqp.
"""

from __future__ import annotations

from collections.abc import Mapping
import math
from time import perf_counter
from typing import Any

import numpy as np
import osqp

from uwoc_ros.core.control.controllers import Controller, lqr_gain, register_controller
from uwoc_ros.core.control.mpc_qp import (
    RELEASED_BOUND,
    ber_box_rad,
    build_qp,
    contraction_interval,
    polygon_normals,
    shift_maps,
)
from uwoc_ros.core.control.mpc_settings import (  # noqa: F401 (the node reads the specs here)
    MPC_PARAM_SPECS,
    mpc_settings,
)
from uwoc_ros.core.control.mpc_shortcut import plan_check, unconstrained_solution
from uwoc_ros.core.control.osqp_conventions import OSQP_INFINITY, OSQP_SOLVED
from uwoc_ros.core.schema import Scenario
from uwoc_ros.core.world.link import minimum_voltage_v
from uwoc_ros.core.world.paper_plant import A_CONTROLLED, B_CONTROLLED

# The names of the constraints that ``diagnostics()['active']`` reports.
CONSTRAINT_NAMES = ('input', 'ber', 'region', 'contraction')
# A constraint counts as active when its multiplier exceeds this (cost units, see docs/mpc.md).
ACTIVE_DUAL_TOLERANCE = 1e-6


class MpcController(Controller):
    """Tracking MPC (eq. 37) on OSQP, one warm-started problem per batch row.

    Parameters
    ----------
    scenario : Scenario
        ``controller.u_max``, ``controller.lqr`` (h = lqr_saturated and default weights),
        ``controller.pid`` (h = pi), ``link`` (Vmin of 37d) and ``controller.mpc_params``.
    batch : int
        Number of independent loops (Monte Carlo rows).
    overrides : mapping, optional
        ``controller.mpc.*`` keys (without the prefix) over the scenario's.

    Attributes
    ----------
    fallback_count : ndarray of int, shape (S,)
        Solves replaced by the fallback h(x), per row.
    shortcut_count : ndarray of int, shape (S,)
        Steps answered by the exact shortcut (no OSQP call), per row.
    solve_count : ndarray of int, shape (S,)
        Steps, per row (shortcuts included).
    """

    name = 'mpc'
    # the warm start of the next solve is computed from last_solution (OSQP's own iterate is
    # set from it every step), so these restore a restarted controller's next steps
    state_attributes = ('_pi_integral', 'last_solution', '_ber_engaged', '_ber_setpoint',
                        '_ber_released', 'fallback_count', 'solve_count', 'shortcut_count')

    def __init__(self, scenario: Scenario, batch: int = 1,
                 overrides: Mapping[str, Any] | None = None,
                 solver_overrides: Mapping[str, Any] | None = None) -> None:
        super().__init__(scenario, batch)
        self.settings = mpc_settings(scenario, overrides)
        s = self.settings
        self.vmin_v = minimum_voltage_v(scenario.link)
        self.gain_lqr, _ = lqr_gain(self.config.lqr.q_diag, self.config.lqr.r)
        self.gain_mpc, _ = lqr_gain(s.q_diag, s.r)
        self.closed_loop = A_CONTROLLED - B_CONTROLLED @ self.gain_mpc
        self.open_loop = A_CONTROLLED
        self.input_vector = B_CONTROLLED[:, 0]
        self._region_shrink = polygon_normals(s.region_facets)[1]
        self._k_lqr = tuple(float(k) for k in self.gain_lqr[0])
        self.pi_kp = tuple(float(k) for k in self.config.pid.kp)
        self.pi_ki = tuple(float(k) for k in self.config.pid.ki)
        self._h_is_pi = s.lyapunov_controller == 'pi'
        self._input_bound = self.u_max if s.input_bound else OSQP_INFINITY
        layout = self.layout = build_qp(s, self.u_max)
        self._G, self._Y, self._y0 = unconstrained_solution(layout)
        self.plan_check = plan_check(layout, self._G)
        self._rows_ineq = slice(layout.n_x, layout.A.shape[0])
        self._Y_dyn = np.ascontiguousarray(self._Y[:layout.n_x])
        self._zero_x = np.zeros(layout.P.shape[0])
        self._zero_y = np.zeros(layout.A.shape[0])
        self._x_map, self._y_map = shift_maps(layout, s.horizon)
        self._setup_solvers(solver_overrides)
        self._l = np.tile(layout.l, (batch, 1))
        self._u = np.tile(layout.u, (batch, 1))
        self.fallback_count = np.zeros(batch, dtype=int)
        self.solve_count = np.zeros(batch, dtype=int)
        self.shortcut_count = np.zeros(batch, dtype=int)
        self._forced_failures = 0
        self._forced_kind = 'max_iter'
        self._ber_released = False
        self.last_solution: list[tuple[np.ndarray, np.ndarray] | None] = [None] * batch
        # the figures of the last step per row, assembled by diagnostics() when asked for
        self._fig_time = [0.0] * batch
        self._fig_iterations = [0] * batch
        self._fig_status = [''] * batch
        self._fig_warm = [''] * batch
        self._fig_active: list[tuple[str, ...]] = [()] * batch
        self._fig_slack = [0.0] * batch
        self._fig_h = [0.0] * batch
        self._fig_released = [False] * batch
        self._fig_shortcut = [False] * batch
        self.reset()

    def _setup_solvers(self, solver_overrides: Mapping[str, Any] | None) -> None:
        """One OSQP problem per row, set up once (only the vectors change per step)."""
        s, layout = self.settings, self.layout
        self._osqp_settings = {
            'verbose': False, 'eps_abs': s.eps_abs, 'eps_rel': s.eps_rel,
            'polishing': s.polish, 'max_iter': s.max_iter, 'rho': s.rho,
            'adaptive_rho': True, 'adaptive_rho_interval': s.adaptive_rho_interval,
            'check_termination': s.check_termination, 'scaling': s.scaling,
            'warm_starting': True,
        }
        if s.time_limit_s > 0.0:
            self._osqp_settings['time_limit'] = s.time_limit_s
        self._osqp_settings.update(solver_overrides or {})
        self.solvers = []
        for _ in range(self.batch):
            solver = osqp.OSQP()
            solver.setup(layout.P, layout.q, layout.A, layout.l, layout.u,
                         **self._osqp_settings)
            self.solvers.append(solver)
        self._applied = [{key: getattr(solver.settings, key) for key in (
            'polishing', 'max_iter', 'check_termination', 'eps_abs', 'eps_rel')}
            for solver in self.solvers]

    # -- public hooks -------------------------------------------------------------------------

    def reset(self, estimate=None, setpoint=None, last_command=None) -> None:
        """Clear every warm start and the PI memory of h (bumpless: the QP has no memory)."""
        self._pi_integral = np.zeros((self.batch, 2))
        self.last_solution = [None] * self.batch
        self._ber_engaged = np.zeros(self.batch, dtype=bool)
        self._ber_setpoint = np.full(self.batch, math.nan)

    def inject_failure(self, count: int = 1, kind: str = 'max_iter') -> None:
        """Make the next ``count`` solves fail (fault injection for reliability tests).

        Parameters
        ----------
        count : int
            Number of solves (over all rows) to spoil.
        kind : str
            ``'max_iter'`` runs OSQP with max_iter = 1 (a real solver failure);
            ``'nonfinite'`` replaces the solution by NaN.
        """
        if kind not in ('max_iter', 'nonfinite'):
            raise ValueError(f'inject_failure: kind must be max_iter or nonfinite, got {kind!r}')
        if count < 0:
            raise ValueError(f'inject_failure: count must be >= 0, got {count}')
        self._forced_failures = int(count)
        self._forced_kind = kind

    def lyapunov_command(self, e2: float, e3: float, i2: float, i3: float) -> float:
        """h(x̂) of 37g, saturated to ±u_max: LQR on x̃ = (e2, e3), or the PI with its
        integral (i2, i3) of x̃ over Δ."""
        if self._h_is_pi:
            kp, ki = self.pi_kp, self.pi_ki
            value = -(kp[0] * e2 + kp[1] * e3 + ki[0] * i2 + ki[1] * i3)
        else:
            value = -(self._k_lqr[0] * e2 + self._k_lqr[1] * e3)
        return min(max(value, -self.u_max), self.u_max)

    def diagnostics(self) -> dict[str, list]:
        """The last step's figures, lists per row.

        ``solve_time_s`` (wall time of the row), ``iterations`` (ADMM iterations, refinement
        included; 0 for a shortcut), ``solver_status`` (OSQP's, ``'shortcut'`` when OSQP was
        not called), ``warm_start`` (unconstrained | shifted | lqr_rollout | cold),
        ``shortcut`` (the unconstrained plan met every constraint and was returned without
        OSQP), ``active`` (names of the constraints with a non-zero multiplier: input, ber,
        region, contraction), ``slack`` (largest slack, rad), ``h`` (h(x̂) of 37g),
        ``ber_released`` (the box of 37d is released or unbounded), ``fallback_count`` and
        ``shortcut_count`` (so far).
        """
        return {'solve_time_s': list(self._fig_time),
                'iterations': list(self._fig_iterations),
                'solver_status': list(self._fig_status), 'warm_start': list(self._fig_warm),
                'shortcut': list(self._fig_shortcut), 'active': list(self._fig_active),
                'slack': list(self._fig_slack), 'fallback_count': self.fallback_count.tolist(),
                'shortcut_count': self.shortcut_count.tolist(), 'h': list(self._fig_h),
                'ber_released': list(self._fig_released)}

    # -- the control law ----------------------------------------------------------------------

    def raw_command(self, estimate, setpoint, x_dev, raw):
        """u(0) of eq. 37 per row (one OSQP problem per row)."""
        for row in range(self.batch):
            raw[row] = self._solve_row(row, estimate.item(row, 0), x_dev.item(row, 0),
                                       x_dev.item(row, 1), setpoint.item(row, 0))

    def raw_command_one(self, x1, e2, e3, r2):
        return self._solve_row(0, x1, e2, e3, r2)

    def _after_command_one(self, clipped: bool) -> None:
        """Nothing to do: the QP keeps no memory of the applied command."""

    def _solve_row(self, row: int, x1: float, e2: float, e3: float, r2: float) -> float:
        """u(0) of one row: the exact shortcut when the unconstrained plan is feasible, else
        OSQP. Records the row's figures."""
        started = perf_counter()
        dt = self.sample_period_s
        integral = self._pi_integral
        i2, i3 = integral.item(row, 0) + e2 * dt, integral.item(row, 1) + e3 * dt
        integral[row, 0], integral[row, 1] = i2, i3
        h = self.lyapunov_command(e2, e3, i2, i3)
        u_lo, u_hi, box_lo, box_hi = self._row_bounds(row, x1, r2, e2, e3, h)
        self.solve_count[row] += 1
        forced = None
        if self._forced_failures > 0:
            forced = self._forced_kind
            self._forced_failures -= 1
        elif (self.settings.inject_failure_every
              and self.solve_count[row] % self.settings.inject_failure_every == 0):
            forced = 'max_iter'
        feasible, u_plan = self.plan_check.feasible(e2, e3, u_lo, u_hi, box_lo, box_hi)
        if feasible and forced is None and self.settings.shortcut:
            # The unconstrained optimum meets every row: it is the QP's solution (all
            # multipliers zero, slacks zero). OSQP would certify it in one iteration.
            self.last_solution[row] = None      # as after OSQP's certificate (docs/mpc.md)
            self.shortcut_count[row] += 1
            self._record(row, started, 0, 'shortcut', 'unconstrained', True, (), 0.0, h)
            return min(max(u_plan, u_lo), u_hi)
        return self._solve_osqp(row, started, (e2, e3), h, (u_lo, u_hi, box_lo, box_hi),
                                feasible, forced)

    def _record(self, row: int, started: float, iterations: int, solver_status: str,
                warm: str, shortcut: bool, active: tuple[str, ...], slack: float,
                h: float) -> None:
        self._fig_iterations[row] = iterations
        self._fig_status[row] = solver_status
        self._fig_warm[row] = warm
        self._fig_shortcut[row] = shortcut
        self._fig_active[row] = active
        self._fig_slack[row] = slack
        self._fig_h[row] = h
        self._fig_released[row] = self._ber_released
        self._fig_time[row] = perf_counter() - started

    def _row_bounds(self, row: int, x1_v: float, r2: float, e2: float, e3: float, h: float
                    ) -> tuple[float, float, float, float]:
        """Interval of u(0) (37c ∩ 37g) and the BER box on x̃2 (37d) of this step."""
        bound = self._input_bound
        u_lo, u_hi = -bound, bound                                              # eq. 37c
        if self.settings.contraction:                                           # eq. 37g
            c_lo, c_hi = contraction_interval(e3, h)
            u_lo, u_hi = max(u_lo, c_lo), min(u_hi, c_hi)
        if not self.layout.n_slack_ber:
            return u_lo, u_hi, -math.inf, math.inf
        box_lo, box_hi = ber_box_rad(x1_v, self.vmin_v, r2)                     # eq. 37d
        # Released from a start or a set-point change until x̂2 first enters the box (the
        # outage of the transient); from then on the box holds (soft) until r2 changes.
        engaged = self._ber_engaged
        if r2 != self._ber_setpoint.item(row):
            self._ber_setpoint[row] = r2
            engaged[row] = False
        if not engaged.item(row) and box_lo <= e2 + r2 <= box_hi:
            engaged[row] = True
        released = self.settings.ber_when_outside == 'release' and not engaged.item(row)
        self._ber_released = released or math.isinf(box_hi)
        if self._ber_released:
            box_lo, box_hi = r2 - RELEASED_BOUND, r2 + RELEASED_BOUND
        return u_lo, u_hi, box_lo - r2, box_hi - r2

    def _write_bounds(self, row: int, x_dev: tuple[float, float],
                      bounds: tuple[float, float, float, float]) -> None:
        """l and u of the row's QP for this step (37e, 37c/37g, 37d)."""
        layout = self.layout
        lo_vec, hi_vec = self._l[row], self._u[row]
        lo_vec[0], lo_vec[1] = x_dev                                            # eq. 37e
        hi_vec[0], hi_vec[1] = x_dev
        u_lo, u_hi, box_lo, box_hi = bounds
        lo_vec[layout.row_u0], hi_vec[layout.row_u0] = u_lo, u_hi
        if layout.n_slack_ber:
            lo_vec[layout.rows_ber_lo] = box_lo
            hi_vec[layout.rows_ber_hi] = box_hi

    def _solve_osqp(self, row: int, started: float, x_dev: tuple[float, float], h: float,
                    bounds: tuple[float, float, float, float], feasible: bool,
                    forced: str | None) -> float:
        """u(0) from OSQP, warm-started (module docstring); the fallback when it fails."""
        layout = self.layout
        s = self.settings
        u_lo, u_hi = bounds[0], bounds[1]
        engine = self.solvers[row]._solver        # the extension object: no per-call copies
        self._write_bounds(row, x_dev, bounds)
        engine.update_data_vec(q=None, l=self._l[row], u=self._u[row])
        if forced == 'max_iter':                 # a cold start cannot converge in 1 iteration
            x_warm, y_warm, warm_kind = self._zero_x, self._zero_y, 'cold'
        else:
            x_warm, y_warm, warm_kind = self._warm_start(row, np.array(x_dev), feasible)
        engine.warm_start(x_warm, y_warm)
        exact = warm_kind == 'unconstrained'
        # Polishing pays off only when ADMM starts away from the solution (docs/mpc.md).
        self._set(row, polishing=s.polish and not exact,
                  max_iter=1 if forced == 'max_iter' else s.max_iter,
                  check_termination=1 if exact else s.check_termination)
        engine.solve()
        info = engine.info
        iterations = int(info.iter)
        if (info.status_val == OSQP_SOLVED and s.polish and not exact and s.refine_eps > 0.0
                and not self._polish_exact(row, engine, info)):
            # Polishing missed the active set: continue ADMM from here to the refine tolerance.
            self._set(row, polishing=False, eps_abs=s.refine_eps, eps_rel=s.refine_eps)
            engine.solve()
            info = engine.info
            iterations += int(info.iter)
            self._set(row, eps_abs=s.eps_abs, eps_rel=s.eps_rel)
        status_val = int(info.status_val)
        solver_status = str(info.status)
        x = engine.solution.x
        if forced == 'nonfinite':
            x = np.full_like(x, math.nan)
        u0 = float(x[layout.n_x])
        if status_val != OSQP_SOLVED or not math.isfinite(u0):
            reason = solver_status.replace(' ', '_') if status_val != OSQP_SOLVED else 'nonfinite'
            if reason == 'maximum_iterations_reached':
                reason = 'max_iter'
            self.fallback_count[row] += 1
            self.last_solution[row] = None
            self.output.status[row] = f'fallback:{reason}'
            self._record(row, started, iterations, solver_status, warm_kind, False, (),
                         math.nan, h)
            return min(max(h, u_lo), u_hi)
        u0 = min(max(u0, u_lo), u_hi)            # solver tolerance never leaves the bounds
        if exact:
            self.last_solution[row] = None       # the next warm start is recomputed anyway
            self._record(row, started, iterations, solver_status, warm_kind, False, (), 0.0, h)
            return u0
        y = engine.solution.y
        self.last_solution[row] = (x, y)
        slack = 0.0
        if layout.n_slack_ber + layout.n_slack_reg:
            slack = float(max(0.0, np.max(x[layout.slack_ber.start:])))
        self._record(row, started, iterations, solver_status, warm_kind, False,
                     self._active(y, u_lo, u_hi), slack, h)
        return u0

    def _warm_start(self, row: int, x_dev: np.ndarray, feasible: bool
                    ) -> tuple[np.ndarray, np.ndarray, str]:
        """The exact unconstrained solution when it is ``feasible``, else the shifted last
        one, else the saturated LQR rollout."""
        if feasible:
            y = self._y0.copy()
            y[:self.layout.n_x] = self._Y_dyn @ x_dev
            return self._G @ x_dev, y, 'unconstrained'
        last = self.last_solution[row]
        if last is None:
            return self._saturated_rollout(row, x_dev), self._y0.copy(), 'lqr_rollout'
        x_prev, y_prev = last
        x_new = np.append(x_prev, 0.0)[self._x_map]
        N = self.settings.horizon
        x_end = x_prev[2 * N:2 * N + 2]
        x_new[2 * N:2 * N + 2] = self.closed_loop @ x_end
        x_new[self.layout.n_x + N - 1] = -(self.gain_mpc[0] @ x_end)
        y_new = np.append(y_prev, 0.0)[self._y_map]
        return x_new, y_new, 'shifted'

    def _set(self, row: int, **values) -> None:
        """Change OSQP settings of one row's solver, only where they differ (no refactoring).

        The current values are mirrored in a Python dict: reading the extension's settings
        object costs more than the comparison.
        """
        current = self._applied[row]
        changed = {key: value for key, value in values.items() if current.get(key) != value}
        if not changed:
            return
        solver = self.solvers[row]
        for key, value in changed.items():
            setattr(solver.settings, key, value)
        current.update(changed)
        solver._solver.update_settings(solver.settings)

    def _saturated_rollout(self, row: int, x_dev: np.ndarray) -> np.ndarray:
        """A feasible point: the saturated LQR closed loop over the horizon, its slacks."""
        layout = self.layout
        N = self.settings.horizon
        z = np.zeros(layout.P.shape[0])
        state = np.array(x_dev, dtype=float)
        u_lo = self._l[row, layout.rows_input]
        u_hi = self._u[row, layout.rows_input]
        for i in range(N):
            z[2 * i:2 * i + 2] = state
            u = min(max(-(self.gain_mpc[0] @ state), u_lo[i]), u_hi[i])
            z[layout.n_x + i] = u
            state = self.open_loop @ state + self.input_vector * u
        z[2 * N:2 * N + 2] = state
        ineq = layout.A[self._rows_ineq] @ z
        lo = self._l[row, self._rows_ineq]
        hi = self._u[row, self._rows_ineq]
        excess = np.maximum(ineq - hi, lo - ineq)
        # Smallest slacks that make the rollout feasible (per step or for the horizon).
        for block, rows_list in ((layout.slack_ber, (layout.rows_ber_lo, layout.rows_ber_hi)),
                                 (layout.slack_reg, (layout.rows_region,))):
            size = block.stop - block.start
            if not size:
                continue
            need = np.concatenate([excess[r.start - self._rows_ineq.start:
                                          r.stop - self._rows_ineq.start].reshape(N, -1)
                                   for r in rows_list], axis=1).max(axis=1)
            if block is layout.slack_reg:
                need = need / self._region_shrink
            need = np.maximum(need, 0.0)
            z[block] = need if size == N else need.max()
        return z

    def _polish_exact(self, row: int, engine, info) -> bool:
        """The polished solution is a KKT point: residuals at the refine tolerance and the
        multipliers' signs consistent. OSQP accepts a polished point that merely improves on
        the ADMM residuals (1e-3 here), so both are checked."""
        tol = self.settings.refine_eps
        return (info.status_polish == 1 and info.prim_res <= tol and info.dual_res <= tol
                and self._dual_signs_ok(row, engine))

    def _dual_signs_ok(self, row: int, engine) -> bool:
        """KKT sign conditions of a polished solution: y > 0 only on rows at their upper
        bound, y < 0 only at their lower bound (polishing with a wrong active set passes the
        residual tests but breaks these)."""
        x = engine.solution.x
        y = engine.solution.y
        ax = self.layout.A @ x
        slack_tol = 1e-7 * (1.0 + np.abs(ax))
        upper_free = ax < self._u[row] - slack_tol
        lower_free = ax > self._l[row] + slack_tol
        tol = ACTIVE_DUAL_TOLERANCE
        return not (np.any((y > tol) & upper_free) or np.any((y < -tol) & lower_free))

    def _active(self, y: np.ndarray, u_lo: float, u_hi: float) -> tuple[str, ...]:
        layout = self.layout
        tol = ACTIVE_DUAL_TOLERANCE
        active = []
        y_in = y[layout.rows_input]
        u0_dual = abs(y_in[0])
        contraction_tight = self.settings.contraction and (
            u_lo > -self.u_max or u_hi < self.u_max)
        if np.any(np.abs(y_in[1:]) > tol) or (u0_dual > tol and not contraction_tight):
            active.append('input')
        if layout.n_slack_ber and (np.any(np.abs(y[layout.rows_ber_lo]) > tol)
                                   or np.any(np.abs(y[layout.rows_ber_hi]) > tol)):
            active.append('ber')
        if layout.n_slack_reg and np.any(np.abs(y[layout.rows_region]) > tol):
            active.append('region')
        if u0_dual > tol and contraction_tight:
            active.append('contraction')
        return tuple(active)


register_controller('mpc', MpcController)
