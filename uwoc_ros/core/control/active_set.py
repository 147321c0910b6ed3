"""The field MPC's QP condensed onto its inputs, and its exact solution on a guessed active set.

With the dynamics (F2) eliminated, z = Φ_z x̂ + N w for w = [v(0) … v(N−1), s(1) … s(N)]
(Φ_z, N from the recursion x(i+1) = A x(i) + B v(i)), and the QP of
:class:`~uwoc_ros.core.control.field_mpc.FieldQp` becomes

    min ½ wᵀ H w + (F x̂ + h)ᵀ w   s.t.  l ≤ C w + D x̂ ≤ u                            (K1)

with H = Nᵀ P N positive definite. For a set W of inequality rows held at their bounds b_W
(upper or lower), the KKT conditions give, with w_u = −H⁻¹(F x̂ + h) and S = C_W H⁻¹ C_Wᵀ,

    S λ = C_W w_u + D_W x̂ − b_W,    w = w_u − H⁻¹ C_Wᵀ λ                                (K2)

(Nocedal & Wright, *Numerical Optimization*, 2nd ed., §16.1, the range-space method). If every
row of (K1) holds at w and every multiplier has its sign (λ ≥ 0 on rows at their upper bound,
≤ 0 at their lower one: OSQP's convention), w is the QP's unique optimum (H ≻ 0: the KKT
conditions are necessary and sufficient). :meth:`CondensedQp.solve_on` returns it, else None
(after a few primal-dual active-set updates of W, Hintermüller, Ito & Kunisch, SIAM J. Optim.
13(3), 2003); a wrong guess costs tens of µs per update and the caller then solves the step
with OSQP. The guesses (the caller's): the previous step's active set, the same set shifted one
step along the horizon (what a constraint active at step i becomes at the next sample), or,
with no history, the unconstrained plan's (the slacks at zero).
"""

from __future__ import annotations

import numpy as np

# Primal (QP units) and dual-sign tolerance of the verification.
KKT_TOLERANCE = 1e-9


class CondensedQp:
    """(K1) for a :class:`~uwoc_ros.core.control.field_mpc.FieldQp` ``qp``.

    Parameters
    ----------
    qp : FieldQp
        Provides P, q, A, the bound maps, the block sizes and the per-axis model.
    facets : int
        M, cone rows per horizon step (for the shift of an active set).
    """

    def __init__(self, qp, facets: int) -> None:
        N = qp.horizon
        n_state = qp.A4.shape[0]
        n_in = qp.B4.shape[1]
        n_w = qp.n_v + qp.n_s
        # z = Phi_z x0 + N w
        phi = np.zeros((qp.n, n_state))
        null = np.zeros((qp.n, n_w))
        state_phi = np.eye(n_state)
        state_null = np.zeros((n_state, n_w))
        for i in range(N + 1):
            phi[n_state * i:n_state * (i + 1)] = state_phi
            null[n_state * i:n_state * (i + 1)] = state_null
            if i < N:
                state_phi = qp.A4 @ state_phi
                state_null = qp.A4 @ state_null
                state_null[:, n_in * i:n_in * (i + 1)] += qp.B4
        null[qp.n_x:, :] = np.eye(n_w)
        P = qp.P.toarray()
        H = null.T @ P @ null
        self.h_inv = np.linalg.inv(H)
        F = null.T @ P @ phi
        h = null.T @ qp.q
        self.w_map = -self.h_inv @ F                     # w_u = w_map x0 + w_const
        self.w_const = -self.h_inv @ h
        A_ineq = qp.A[qp.rows_ineq]
        self.C = np.asarray(A_ineq @ null)
        self.D = np.asarray(A_ineq @ phi)
        self.hc = self.h_inv @ self.C.T                  # H⁻¹ Cᵀ, columns per row
        self.phi, self.null = phi, null
        self.n_eq = qp.n_eq
        self.n_rows = self.C.shape[0]
        self.n_w = n_w
        self.n_x = qp.n_x
        # blocks of inequality rows (offsets from the first inequality row) and their stride
        # per horizon step, for the shift of an active set
        first = qp.n_eq
        self._blocks = ((qp.row_v0 - first, qp.row_rate1 - first, n_in),
                        (qp.row_rate1 - first, qp.row_cone - first, n_in),
                        (qp.row_cone - first, qp.row_slack - first, facets),
                        (qp.row_slack - first, self.n_rows, 1))

    def shifted(self, rows: np.ndarray) -> np.ndarray:
        """Rows of the next sample's active set if each constraint moves one step closer:
        step i → i − 1 (step 0's rows leave), the last step's rows kept."""
        out = []
        for start, stop, stride in self._blocks:
            block = rows[(rows >= start) & (rows < stop)]
            moved = block - stride
            moved = moved[moved >= start]
            tail = block[block >= stop - stride]
            out.append(np.union1d(moved, tail))
        return np.concatenate(out).astype(int)

    def solve_on(self, x0: np.ndarray, upper: np.ndarray, lower: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray, max_updates: int = 0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(K2) on W = upper ∪ lower (inequality-row indices), verified.

        When the point fails the verification and ``max_updates`` > 0, W is updated as in a
        primal-dual active-set method (rows beyond a bound join W at that bound, rows with a
        multiplier of the wrong sign leave it) and (K2) is solved again, at most
        ``max_updates`` times. Whatever path led to it, only a verified point is returned.

        Parameters
        ----------
        x0 : ndarray, shape (4,)
            x̂ in QP units.
        upper, lower : ndarray of int
            Rows held at their upper / lower bound (the guess).
        lo, hi : ndarray, shape (n_rows,)
            The inequality rows' bounds of this step.
        max_updates : int
            Updates of W after a failed verification.

        Returns
        -------
        (w, lam, upper, lower) or None
            The optimum's w, the multipliers of every inequality row (zero off W) and the
            active set that verified, or None (W degenerate, or no verified point).
        """
        w_u = self.w_map @ x0 + self.w_const
        for _ in range(max_updates + 1):
            w, lam = w_u, np.zeros(self.n_rows)
            rows = np.concatenate((upper, lower))
            if rows.size > self.n_w:
                return None          # more rows than variables: dependent, S singular (K2)
            wrong_up = wrong_lo = rows[:0]
            if rows.size:
                hc_w = self.hc[:, rows]
                bound = np.concatenate((hi[upper], lo[lower]))
                c_w = self.C[rows]
                residual = c_w @ w_u + self.D[rows] @ x0 - bound
                try:
                    lam_w = np.linalg.solve(c_w @ hc_w, residual)
                except np.linalg.LinAlgError:
                    return None
                if not np.all(np.isfinite(lam_w)):
                    return None
                w = w_u - hc_w @ lam_w
                lam[rows] = lam_w
                n_up = upper.size
                wrong_up = upper[lam_w[:n_up] < -KKT_TOLERANCE]
                wrong_lo = lower[lam_w[n_up:] > KKT_TOLERANCE]
            values = self.C @ w + self.D @ x0
            above = np.flatnonzero(values > hi + KKT_TOLERANCE)
            below = np.flatnonzero(values < lo - KKT_TOLERANCE)
            if not (above.size or below.size or wrong_up.size or wrong_lo.size):
                return w, lam, upper, lower
            upper = np.union1d(np.setdiff1d(upper, wrong_up), above)
            lower = np.union1d(np.setdiff1d(lower, wrong_lo), below)
        return None

    def primal(self, x0: np.ndarray, w: np.ndarray) -> np.ndarray:
        """z of (F1)-(F5) for x̂ and w."""
        return self.phi @ x0 + self.null @ w
