"""Two-axis gimbal MPC on OSQP: hard rate and acceleration limits, the BER cone soft.

The model is :mod:`uwoc_ros.core.control.field_model` (M3): per axis x = [e, ė], input the
relative acceleration v = u − a, the LOS motion a known disturbance. Both axes are one QP
because the BER cone |e| ≤ e_max couples them. Decision vector (sparse form)
z = [x(0) … x(N), v(0) … v(N−1), s(1) … s(N)], x(i) = [e_pan, ė_pan, e_tilt, ė_tilt]:

    min  Σ_{i<N} x(i)ᵀ Q x(i) + v(i)ᵀ R v(i) + x(N)ᵀ X x(N) + c1 Σ s + c2 Σ s²     (F1)
    s.t. x(0) = x̂,  x(i+1) = A x(i) + B v(i)                                        (F2, M3)
         −u_max − a ≤ v(i) ≤ u_max − a,              i = 0 … N−1   (hard, M4)      (F3)
         −ω_max − λ̇_i ≤ ė(i) ≤ ω_max − λ̇_i,          i = 1 … N     (hard, M4)      (F4)
         n_jᵀ e(i) ≤ cos(π/M) (e_max + s(i)),  j < M, i = 1 … N   (soft cone)      (F5)
         s ≥ 0

with λ̇_i = λ̇₀ + i T a, X the DARE solution of (Q, R) per axis (so that with no active
constraint the MPC is the LQR exactly), n_j = [cos 2πj/M, sin 2πj/M] the normals of the inner
M-gon of the disc |e| ≤ e_max (its vertices on the circle: for every s the polygon lies inside
the disc of radius e_max + s). The slack enters as an exact (L1) penalty: it is zero whenever
the hard problem is feasible and its multipliers are below c1. ė(0) is the estimate and cannot
be changed by the command, so (F4) starts at i = 1; (F3)-(F4) at i = 0, 1 are exactly the
interval of :func:`~uwoc_ros.core.control.field_model.command_interval`.

Units inside the QP: angles in mrad, time in samples (e' = e/θ, ė' = ė T/θ, v' = v T²/θ with
θ = 1 mrad), the cost divided by R: every entry is O(1) for OSQP.

Solving: first the exact shortcut, vectorised over runs. Without inequality rows the QP's
solution is linear in x̂ (z = G x̂, the LQR closed loop); every inequality row's value along
that plan is linear in x̂ and its bounds are affine in (a, λ̇₀, e_max), so one product per run
decides whether the plan meets every row (slacks zero). When it does, it is the QP's optimum
(KKT with zero multipliers on every inequality row and c1 on s ≥ 0) and OSQP is not called.
Runs that the caller declared unused for the step (:meth:`FieldController.skip_unused`: our
agent holds its centre there, its estimate not trusted) get the plan's command and no solve
(``skipped_count``); their warm starts are cleared, as they would be stale. The other runs
are solved together, exactly, by the dual active-set method of :mod:`.active_set_batch` (from
each run's last active set shifted one step along the horizon; ``active_set_count``): a
verified KKT point, OSQP's polished optimum to round-off (``batched = False``: the per-run
path, guessed active sets then OSQP, kept as the reference). A run it gives up on goes to
OSQP, set up at the run's first such call, only l and u updated, warm-started from the run's
last solution (else the plan), polished; a solve that does not end ``solved`` with a finite u(0)
is replaced by the saturated LQR command and counted (``fallback_count``, status
``'fallback:<reason>'``).
"""

from __future__ import annotations

import math
from time import perf_counter

import numpy as np
import osqp
from scipy.linalg import solve_discrete_are
import scipy.sparse as sp

from uwoc_ros.core.control.active_set import CondensedQp
from uwoc_ros.core.control.active_set_batch import BatchedActiveSet, rows_sum
from uwoc_ros.core.control.field_controllers import (
    FieldController,
    register_field_controller,
)
from uwoc_ros.core.control.field_model import FieldControlSettings
from uwoc_ros.core.control.osqp_conventions import OSQP_INFINITY, OSQP_SOLVED

ANGLE_UNIT_RAD = 1.0e-3         # θ: the QP's angles are in mrad
FEASIBILITY_TOLERANCE = 1e-9    # scaled units (mrad, mrad/sample): round-off of G x̂
N_STATE = 4                     # [e_pan, ė_pan, e_tilt, ė_tilt]
ACTIVE_DUAL_TOLERANCE = 1e-7   # |y| above this: the row is in the active set
N_PARAM = 9                     # p = [x̂ (4, scaled), a (2), λ̇₀ (2), e_max], SI for the last 5
BATCH_MAX_STEPS = 200           # batched dual active set: steps before a run goes to OSQP


class _Rows:
    """Constraint rows as (row, column, value) entries, each with its bounds and bound maps."""

    def __init__(self) -> None:
        self.entries: list[tuple[int, int, float]] = []
        self.lo: list[float] = []
        self.hi: list[float] = []
        self.l_map: list[np.ndarray] = []
        self.u_map: list[np.ndarray] = []
        self._zero = np.zeros(N_PARAM)

    @property
    def count(self) -> int:
        return len(self.lo)

    def add(self, entries, low: float, high: float, low_map=None, high_map=None) -> None:
        """Append the row ``low + low_map p ≤ Σ value z[column] ≤ high + high_map p``."""
        r = len(self.lo)
        self.entries.extend((r, c, v) for c, v in entries)
        self.lo.append(low)
        self.hi.append(high)
        self.l_map.append(self._zero if low_map is None else low_map)
        self.u_map.append(self._zero if high_map is None else high_map)

    def arrays(self, n: int):
        """A (csc, rows × n), l_const, u_const, l_map, u_map."""
        r_idx, c_idx, vals = zip(*self.entries)
        A = sp.csc_matrix((vals, (r_idx, c_idx)), shape=(self.count, n))
        return (A, np.array(self.lo), np.array(self.hi), np.array(self.l_map),
                np.array(self.u_map))


class FieldQp:
    """The QP (F1)-(F5) in scaled units, built once, and its affine bound maps.

    Attributes
    ----------
    P, A : scipy.sparse.csc_matrix
        Cost and constraint matrices.
    q : ndarray
        Linear cost.
    l_const, u_const : ndarray, shape (m,)
        Bounds at p = 0.
    l_map, u_map : ndarray, shape (m, N_PARAM)
        l = l_const + l_map p, u = u_const + u_map p.
    n_x, n_v, n_s : int
        Sizes of the state, input and slack blocks of z.
    rows_ineq : slice
        The inequality rows (after the 4(N+1) equality rows).
    """

    def __init__(self, settings: FieldControlSettings) -> None:
        N = settings.mpc_horizon
        self.horizon = N
        self.n_x, self.n_v, self.n_s = N_STATE * (N + 1), 2 * N, N
        self.n = self.n_x + self.n_v + self.n_s
        self._cost(settings)
        rows = _Rows()
        self._dynamics_rows(rows)
        self.n_eq = rows.count
        self._limit_rows(rows, settings)
        self._cone_rows(rows, settings)
        self.A, self.l_const, self.u_const, self.l_map, self.u_map = rows.arrays(self.n)
        self.rows_ineq = slice(self.n_eq, rows.count)
        self.G = self._unconstrained_map()
        self._plan_check()

    # indices in z of x(i), v(i) and s(i)
    def _ix(self, i: int) -> int:
        return N_STATE * i

    def _iv(self, i: int) -> int:
        return self.n_x + 2 * i

    def _is(self, i: int) -> int:
        return self.n_x + self.n_v + i - 1

    def _cost(self, s: FieldControlSettings) -> None:
        """(F1) in scaled units, and the per-axis model and LQR gain (M3)."""
        N, T = s.mpc_horizon, s.sample_period_s
        A1 = np.array([[1.0, 1.0], [0.0, 1.0]])                   # (M3) in scaled units
        B1 = np.array([[0.5], [1.0]])
        q_e, q_r = s.lqr_q_diag
        Q1 = np.diag([q_e * T ** 4 / s.lqr_r, q_r * T ** 2 / s.lqr_r])
        X1 = solve_discrete_are(A1, B1, Q1, np.eye(1))
        self.axis_gain = np.linalg.solve(B1.T @ X1 @ B1 + 1.0, B1.T @ X1 @ A1)   # scaled K
        self.A4, self.B4 = np.kron(np.eye(2), A1), np.kron(np.eye(2), B1)
        Q4, X4 = np.kron(np.eye(2), Q1), np.kron(np.eye(2), X1)
        # cost (F1); OSQP minimises ½ zᵀPz + qᵀz, hence the 2
        blocks = [sp.csc_matrix(Q4)] * N + [sp.csc_matrix(X4), sp.identity(self.n_v),
                                            s.mpc_slack_quadratic_weight * sp.identity(N)]
        self.P = 2.0 * sp.block_diag(blocks, format='csc')
        self.q = np.zeros(self.n)
        self.q[self.n_x + self.n_v:] = s.mpc_slack_weight

    def _dynamics_rows(self, rows: _Rows) -> None:
        """(F2): x(0) = x̂ and the dynamics, 4 (N + 1) equality rows."""
        A4, B4, ix, iv = self.A4, self.B4, self._ix, self._iv
        for k in range(N_STATE):                                    # (F2): x(0) = x̂
            unit = np.zeros(N_PARAM)
            unit[k] = 1.0
            rows.add([(ix(0) + k, 1.0)], 0.0, 0.0, unit, unit)
        for i in range(self.horizon):                               # (F2): dynamics
            for k in range(N_STATE):
                entries = [(ix(i + 1) + k, -1.0)]
                entries += [(ix(i) + j, A4[k, j]) for j in range(N_STATE) if A4[k, j]]
                entries += [(iv(i) + j, B4[k, j]) for j in range(2) if B4[k, j]]
                rows.add(entries, 0.0, 0.0)

    def _limit_rows(self, rows: _Rows, s: FieldControlSettings) -> None:
        """(F3) on v(i) and (F4) on ė(i), hard, their bounds affine in (a, λ̇₀)."""
        N, T = self.horizon, s.sample_period_s
        u_max, w_max = s.accel_limit, s.rate_limit
        v_scale = T * T / ANGLE_UNIT_RAD                            # rad/s² → scaled
        r_scale = T / ANGLE_UNIT_RAD                                # rad/s → scaled
        self.row_v0 = rows.count
        for i in range(N):                                          # (F3)
            for axis in range(2):
                m = np.zeros(N_PARAM)
                m[4 + axis] = -v_scale                              # − a
                rows.add([(self._iv(i) + axis, 1.0)], -u_max[axis] * v_scale,
                         u_max[axis] * v_scale, m, m)
        self.row_rate1 = rows.count
        for i in range(1, N + 1):                                   # (F4)
            for axis in range(2):
                m = np.zeros(N_PARAM)
                m[6 + axis] = -r_scale                              # − λ̇₀
                m[4 + axis] = -r_scale * i * T                      # − i T a
                rows.add([(self._ix(i) + 2 * axis + 1, 1.0)], -w_max[axis] * r_scale,
                         w_max[axis] * r_scale, m, m)

    def _cone_rows(self, rows: _Rows, s: FieldControlSettings) -> None:
        """(F5), the soft cone on the inner M-gon, and s ≥ 0."""
        N, M = self.horizon, s.mpc_cone_facets
        zero = np.zeros(N_PARAM)
        self.row_cone = rows.count
        shrink = math.cos(math.pi / M)
        for i in range(1, N + 1):                                   # (F5)
            for j in range(M):
                angle = 2.0 * math.pi * j / M
                m = zero.copy()
                m[8] = shrink / ANGLE_UNIT_RAD                      # cos(π/M) e_max
                rows.add([(self._ix(i), math.cos(angle)), (self._ix(i) + 2, math.sin(angle)),
                          (self._is(i), -shrink)], -OSQP_INFINITY, 0.0, zero, m)
        self.row_slack = rows.count
        for i in range(1, N + 1):
            rows.add([(self._is(i), 1.0)], 0.0, OSQP_INFINITY)

    def _unconstrained_map(self) -> np.ndarray:
        """z* = G x̂ of the QP with its equality rows only and the slacks at zero (n, 4).

        With the terminal cost the DARE's X that plan is the LQR's closed loop, v(i) = −K x(i),
        x(i+1) = A x(i) + B v(i), x(0) = x̂ (the KKT system of (F1)-(F2) has this unique
        solution). It is built by that recursion in fixed-order products (``einsum``, no BLAS)
        rather than by an LU of the KKT matrix: LAPACK's threaded LU gave last bits that
        depended on the BLAS thread count (test_mpc_determinism).
        """
        k4 = np.kron(np.eye(2), self.axis_gain)                     # (2, 4), scaled
        G = np.zeros((self.n, N_STATE))
        state = np.eye(N_STATE)
        for i in range(self.horizon + 1):
            G[self._ix(i):self._ix(i) + N_STATE] = state
            if i < self.horizon:
                v = -np.einsum('ij,jk->ik', k4, state)
                G[self._iv(i):self._iv(i) + 2] = v
                state = (np.einsum('ij,jk->ik', self.A4, state)
                         + np.einsum('ij,jk->ik', self.B4, v))
        return G

    def _plan_check(self) -> None:
        """Rows of the plan check: along z = G x̂ row r is C_r x̂, against bounds affine in p.
        Folded into one matrix per side over p: feasible ⇔ D_hi p ≤ u_const ∧ D_lo p ≥ l_const.
        """
        rows = self.rows_ineq
        C = np.zeros((self.A.shape[0] - self.n_eq, N_PARAM))
        C[:, :N_STATE] = (self.A[rows] @ self.G)
        self.check_hi = np.ascontiguousarray((C - self.u_map[rows]).T)    # (N_PARAM, rows)
        self.check_lo = np.ascontiguousarray((C - self.l_map[rows]).T)
        self.check_u = self.u_const[rows] + FEASIBILITY_TOLERANCE
        self.check_l = self.l_const[rows] - FEASIBILITY_TOLERANCE


class FieldMpcController(FieldController):
    """The two-axis MPC (F1)-(F5), one OSQP problem per run, with the exact shortcut.

    Counters per run: ``shortcut_count``, ``active_set_count`` (steps solved on the previous
    OSQP solve's active set, verified), ``solve_count`` (OSQP calls), ``fallback_count``,
    ``refine_count`` (OSQP solves refined after a polish that failed verification),
    ``skipped_count`` (steps declared unused: no solve).

    ``solve_unused`` (False) is the reference of the skip: True solves the unused runs as well
    and then clears their warm starts as the skip does, so that every used command is the same
    bit for bit (test_mpc_determinism).
    """

    solve_unused = False
    batched = True

    name = 'mpc'

    def __init__(self, settings: FieldControlSettings, runs: int = 1) -> None:
        super().__init__(settings, runs)
        self.qp = qp = FieldQp(settings)
        T = settings.sample_period_s
        self._to_si = ANGLE_UNIT_RAD / (T * T)                     # scaled v → rad/s²
        self._x_scale = np.array([1.0, T, 1.0, T]) / ANGLE_UNIT_RAD
        self._params = np.zeros((runs, N_PARAM))
        self._g_v0 = np.ascontiguousarray(qp.G[qp.n_x:qp.n_x + 2].T)      # (4, 2)
        self._osqp_settings = {
            'verbose': False, 'eps_abs': settings.mpc_eps_abs, 'eps_rel': settings.mpc_eps_rel,
            'polishing': settings.mpc_polish, 'max_iter': settings.mpc_max_iter,
            'adaptive_rho_interval': 25, 'check_termination': 5, 'warm_starting': True,
            'polish_refine_iter': 5,
        }
        self.solvers: list[osqp.OSQP | None] = [None] * runs     # set up at a run's first call
        self.shortcut_count = np.zeros(runs, dtype=int)
        self.solve_count = np.zeros(runs, dtype=int)
        self.fallback_count = np.zeros(runs, dtype=int)
        self.iterations = np.zeros(runs, dtype=int)
        self.solve_time_s = np.zeros(runs)
        self.shortcut = np.zeros(runs, dtype=bool)
        self.refine_count = np.zeros(runs, dtype=int)
        self.active_set_count = np.zeros(runs, dtype=int)
        self.skipped_count = np.zeros(runs, dtype=int)
        self._unused: np.ndarray | None = None
        self._rho0: float | None = None
        self._rho_moved = np.zeros(runs, dtype=bool)
        self.condensed = CondensedQp(qp, settings.mpc_cone_facets)
        self.batch = BatchedActiveSet(self.condensed)
        ineq = qp.rows_ineq
        self._l_map_t = np.ascontiguousarray(qp.l_map[ineq].T)
        self._u_map_t = np.ascontiguousarray(qp.u_map[ineq].T)
        self._l_ineq, self._u_ineq = qp.l_const[ineq], qp.u_const[ineq]
        self._slack_rows = np.arange(qp.row_slack, qp.A.shape[0]) - qp.n_eq
        self._rate_reachable = settings.rate_limit + T * settings.accel_limit + 1e-12
        self._zero_x = np.zeros(qp.n)
        self._zero_y = np.zeros(qp.A.shape[0])
        self.forced_failures = 0
        self.reset()

    def reset(self, error_rad=None, error_rate_rad_per_s=None, last_command=None) -> None:
        """Clear the warm starts (the QP has no other memory: nothing to transfer)."""
        self.last_solution: list[tuple[np.ndarray, np.ndarray] | None] = [None] * self.runs
        self.last_active: list[tuple | None] = [None] * self.runs

    def inject_failure(self, count: int = 1) -> None:
        """Make the next ``count`` OSQP solves fail (max_iter = 1 from a cold start)."""
        if count < 0:
            raise ValueError(f'inject_failure: count must be >= 0, got {count}')
        self.forced_failures = int(count)

    def diagnostics(self) -> dict:
        return {'shortcut': self.shortcut.tolist(), 'iterations': self.iterations.tolist(),
                'solve_time_s': self.solve_time_s.tolist(),
                'shortcut_count': self.shortcut_count.tolist(),
                'solve_count': self.solve_count.tolist(),
                'fallback_count': self.fallback_count.tolist(),
                'refine_count': self.refine_count.tolist(),
                'active_set_count': self.active_set_count.tolist(),
                'skipped_count': self.skipped_count.tolist(),
                'saturation_count': self.saturation_count.tolist()}

    def _fallback(self, run: int, p: np.ndarray, lo: np.ndarray, hi: np.ndarray, reason: str,
                  started: float) -> np.ndarray:
        """The saturated LQR command in place of the QP's, counted and flagged."""
        self.fallback_count[run] += 1
        self.last_solution[run] = None
        self.output.status[run] = f'fallback:{reason}'
        k = self.qp.axis_gain[0]
        x0 = p[:N_STATE]
        lqr = -np.array([k @ x0[0:2], k @ x0[2:4]]) * self._to_si + p[4:6]
        self.solve_time_s[run] = perf_counter() - started
        return np.clip(lqr, lo, hi)

    def _solver(self, run: int) -> osqp.OSQP:
        """The run's OSQP problem, set up at its first use (a set-up is ~10 ms and most runs
        of a sweep never need one; a solver untouched since its set-up is the same whenever
        it was set up)."""
        solver = self.solvers[run]
        if solver is None:
            qp = self.qp
            solver = osqp.OSQP()
            solver.setup(qp.P, qp.q, qp.A, qp.l_const, qp.u_const, **self._osqp_settings)
            self.solvers[run] = solver
            self._rho0 = float(solver.settings.rho)
        return solver

    def _set(self, run: int, **values) -> None:
        """Change OSQP settings of one run's solver (vectors only: no refactorisation)."""
        solver = self._solver(run)
        for key, value in values.items():
            setattr(solver.settings, key, value)
        solver._solver.update_settings(solver.settings)

    def _polished(self, info) -> bool:
        """The polished point is a KKT point to ``mpc_refine_eps`` (OSQP accepts a polished
        point that merely improves on the ADMM residuals)."""
        if not self.settings.mpc_polish or int(info.status_polish) != 1:
            return False
        eps = self.settings.mpc_refine_eps
        return info.prim_res <= eps and info.dual_res <= eps

    def skip_unused(self, unused: np.ndarray) -> None:
        unused = np.asarray(unused, dtype=bool)
        if unused.shape != (self.runs,):
            raise ValueError(f'mpc field controller (runs {self.runs}): skip_unused needs a '
                             f'mask of shape ({self.runs},), got {unused.shape}')
        self._unused = unused.copy()

    def _forget(self, runs: np.ndarray) -> None:
        """Clear the warm starts of ``runs`` (their last solve is stale after a skip), and
        put back the initial ρ of each solver that OSQP has run since (adaptive ρ is memory:
        the next solve then starts as from a fresh set-up)."""
        for run in runs:
            self.last_solution[run] = None
            self.last_active[run] = None
            if self._rho_moved[run]:
                self.solvers[run]._solver.update_rho(self._rho0)
                self._rho_moved[run] = False

    def parameters(self, error_rad, error_rate_rad_per_s, los_rate_rad_per_s,
                   los_accel_rad_per_s2, cone_rad) -> np.ndarray:
        """p (R, N_PARAM) of the step: x̂ in QP units, then a, λ̇₀, e_max in SI."""
        p = self._params
        scale = self._x_scale
        p[:, 0] = error_rad[:, 0] * scale[0]
        p[:, 1] = error_rate_rad_per_s[:, 0] * scale[1]
        p[:, 2] = error_rad[:, 1] * scale[2]
        p[:, 3] = error_rate_rad_per_s[:, 1] * scale[3]
        p[:, 4:6] = los_accel_rad_per_s2
        p[:, 6:8] = los_rate_rad_per_s
        p[:, 8] = cone_rad
        return p

    def raw_command(self, error_rad, error_rate_rad_per_s, los_rate_rad_per_s,
                    los_accel_rad_per_s2, cone_rad, lo, hi, raw):
        qp = self.qp
        p = self.parameters(error_rad, error_rate_rad_per_s, los_rate_rad_per_s,
                            los_accel_rad_per_s2, cone_rad)
        x0 = p[:, :N_STATE]
        np.matmul(x0, self._g_v0, out=raw)                          # v(0) of the plan
        raw *= self._to_si
        raw += los_accel_rad_per_s2                                 # u = v + a
        if self.settings.mpc_shortcut:
            feasible = ((p @ qp.check_hi <= qp.check_u).all(axis=1)
                        & (p @ qp.check_lo >= qp.check_l).all(axis=1))
        else:
            feasible = np.zeros(self.runs, dtype=bool)
        unused, self._unused = self._unused, None
        skip = None
        if unused is not None and unused.any():
            skip = unused & ~feasible
            self.skipped_count += skip
        self.shortcut[:] = feasible
        self.shortcut_count += feasible
        if feasible.all():
            self.iterations[:] = 0
            self.last_solution = [None] * self.runs
            return
        solve = ~feasible if skip is None or self.solve_unused else ~feasible & ~skip
        plan = raw.copy() if skip is not None and self.solve_unused else None
        todo = np.flatnonzero(solve)
        tried = (self.batched and self.settings.mpc_active_set and todo.size
                 and not self.forced_failures)     # an injected failure: the per-run path
        if tried:
            todo = self._batched_solve(todo, p, raw)
        for run in todo:
            raw[run] = self._solve(run, p[run], lo[run], hi[run], not tried)
        if plan is not None:                 # the reference: the same commands as the skip
            raw[skip] = plan[skip]
        for run in np.flatnonzero(feasible):
            self.last_solution[run] = None
            self.iterations[run] = 0
        if skip is not None:
            skipped = np.flatnonzero(skip)
            self._forget(skipped)
            self.iterations[skipped] = 0
            # an unused command is not clipped (nor counted as clipped): inside its interval
            raw[skip] = np.minimum(np.maximum(raw[skip], lo[skip]), hi[skip])

    def _solve(self, run: int, p: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               active_set: bool = True) -> np.ndarray:
        """u(0) (2,) of one run: on a guessed active set (``active_set``), else OSQP; the
        saturated LQR command when it fails."""
        started = perf_counter()
        qp = self.qp
        if np.any(np.abs(self._rate[run]) > self._rate_reachable):
            # |ω₀| beyond ω_max + T u_max: no command brings the rate inside (F4) at i = 1, the
            # QP is infeasible; the interval of (M4) is the push back at full acceleration
            return self._fallback(run, p, lo, hi, 'rate_unreachable', started)
        l_vec = qp.l_const + qp.l_map @ p
        u_vec = qp.u_const + qp.u_map @ p
        if active_set and self.settings.mpc_active_set:
            solved = self._active_set_solve(run, p[:N_STATE], l_vec, u_vec)
            if solved is not None:
                z, y = solved
                self.active_set_count[run] += 1
                self.last_solution[run] = (z, y)
                self.iterations[run] = 0
                self.solve_time_s[run] = perf_counter() - started
                return z[qp.n_x:qp.n_x + 2] * self._to_si + p[4:6]
        self.solve_count[run] += 1
        self._rho_moved[run] = True
        engine = self._solver(run)._solver
        engine.update_data_vec(q=None, l=l_vec, u=u_vec)
        forced = self.forced_failures > 0
        last = self.last_solution[run]
        if forced:
            self.forced_failures -= 1
            self._set(run, max_iter=1)
        if forced or last is None:
            # a cold start: measured better than the plan with zero duals far from it
            engine.warm_start(self._zero_x, self._zero_y)
        else:
            engine.warm_start(last[0], last[1])
        engine.solve()
        info = engine.info
        iterations = int(info.iter)
        if forced:
            self._set(run, max_iter=self.settings.mpc_max_iter)
        elif int(info.status_val) == OSQP_SOLVED and not self._polished(info):
            # polishing missed the active set: ADMM continues from its iterate to refine_eps
            eps = self.settings.mpc_refine_eps
            self._set(run, eps_abs=eps, eps_rel=eps)
            engine.solve()
            info = engine.info
            iterations += int(info.iter)
            self._set(run, eps_abs=self.settings.mpc_eps_abs, eps_rel=self.settings.mpc_eps_rel)
            self.refine_count[run] += 1
        self.iterations[run] = iterations
        x = engine.solution.x
        v0 = x[qp.n_x:qp.n_x + 2] * self._to_si + p[4:6]
        self.solve_time_s[run] = perf_counter() - started
        if int(info.status_val) != OSQP_SOLVED or not np.all(np.isfinite(v0)):
            reason = str(info.status).replace(' ', '_')
            if reason == 'maximum_iterations_reached':
                reason = 'max_iter'
            return self._fallback(run, p, lo, hi, reason, started)
        y = engine.solution.y
        self.last_solution[run] = (x.copy(), y.copy())
        ineq = y[qp.n_eq:]
        self.last_active[run] = (np.flatnonzero(ineq > ACTIVE_DUAL_TOLERANCE),
                                 np.flatnonzero(ineq < -ACTIVE_DUAL_TOLERANCE))
        return v0

    def _batched_solve(self, runs: np.ndarray, p: np.ndarray, raw: np.ndarray) -> np.ndarray:
        """The exact optimum for ``runs`` at once by the dual active-set method of
        :mod:`.active_set_batch`, started from each run's last active set shifted one step
        along the horizon (:meth:`~.active_set.CondensedQp.shifted`: 18 % fewer dual steps
        than unshifted on ``field`` 5 m, 2 °/s; none: the slacks at zero); ``raw`` set for
        the runs solved, the others returned (for OSQP).

        A run whose rate no command reaches is left to :meth:`_solve` (its fallback)."""
        started = perf_counter()
        reachable = ~np.any(np.abs(self._rate[runs]) > self._rate_reachable, axis=1)
        left, runs = runs[~reachable], runs[reachable]
        n, n_rows = runs.size, self.batch.n_rows
        if n == 0:
            return left
        pr = p[runs]
        x0 = pr[:, :N_STATE]
        lo = rows_sum(pr, self._l_map_t) + self._l_ineq      # each run's own sums (no BLAS)
        hi = rows_sum(pr, self._u_map_t) + self._u_ineq
        upper = np.zeros((n, n_rows), dtype=bool)
        lower = np.zeros((n, n_rows), dtype=bool)
        for k, run in enumerate(runs):
            key = self.last_active[run]
            if key is None:
                lower[k, self._slack_rows] = True
            else:
                upper[k, self.condensed.shifted(key[0])] = True
                lower[k, self.condensed.shifted(key[1])] = True
        solved, w, lam, upper, lower = self.batch.solve(x0, lo, hi, upper, lower,
                                                        BATCH_MAX_STEPS)
        retry = np.flatnonzero(~solved)          # e.g. a singular last set: the slacks' set
        if retry.size:
            guess = np.zeros((retry.size, n_rows), dtype=bool)
            guess[:, self._slack_rows] = True
            ok, w_r, lam_r, up_r, low_r = self.batch.solve(
                x0[retry], lo[retry], hi[retry], np.zeros_like(guess), guess, BATCH_MAX_STEPS)
            done = retry[ok]
            solved[done], w[done], lam[done] = True, w_r[ok], lam_r[ok]
            upper[done], lower[done] = up_r[ok], low_r[ok]
        elapsed = (perf_counter() - started) / n
        n_eq = self.qp.n_eq
        for k in np.flatnonzero(solved):
            run = runs[k]
            z = self.condensed.primal(x0[k], w[k])
            y = np.zeros(self.qp.A.shape[0])
            y[n_eq:] = lam[k]
            self.last_solution[run] = (z, y)
            self.last_active[run] = (np.flatnonzero(upper[k]), np.flatnonzero(lower[k]))
            self.active_set_count[run] += 1
            self.iterations[run] = 0
            self.solve_time_s[run] = elapsed
            raw[run] = z[self.qp.n_x:self.qp.n_x + 2] * self._to_si + pr[k, 4:6]
        return np.sort(np.concatenate((left, runs[~solved])))

    def _active_set_solve(self, run: int, x0: np.ndarray, l_vec: np.ndarray,
                          u_vec: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The step's exact optimum from a guessed active set (:mod:`.active_set`), or None.

        Guesses: the last active set as it was, then shifted one step along the horizon with
        ``mpc_active_set_updates`` primal-dual updates; with no history, the slacks at zero
        (the shortcut's own set) with the updates.
        """
        condensed = self.condensed
        n_eq = self.qp.n_eq
        lo, hi = l_vec[n_eq:], u_vec[n_eq:]
        updates = self.settings.mpc_active_set_updates
        key = self.last_active[run]
        if key is None:
            guesses = (((), self._slack_rows), updates),
        else:
            upper, lower = key
            guesses = (((upper, lower), 0),
                       ((condensed.shifted(upper), condensed.shifted(lower)), updates))
        for (upper, lower), max_updates in guesses:
            solved = condensed.solve_on(x0, np.asarray(upper, dtype=int),
                                        np.asarray(lower, dtype=int), lo, hi, max_updates)
            if solved is not None:
                w, lam, upper, lower = solved
                self.last_active[run] = (upper, lower)
                y = np.zeros(self.qp.A.shape[0])
                y[n_eq:] = lam
                return condensed.primal(x0, w), y
        return None


register_field_controller('mpc', FieldMpcController)
