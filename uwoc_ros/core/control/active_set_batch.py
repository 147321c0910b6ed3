"""The field MPC's exact active-set step for many runs at once (one vectorised path).

:meth:`~uwoc_ros.core.control.active_set.CondensedQp.solve_on` solves (K2) of
:mod:`~uwoc_ros.core.control.active_set` for one run and verifies the KKT conditions. Here the
same primal-dual active-set iteration runs for every run of a step together: each run's
working set W_r is a row mask, the rows are gathered into a padded stack (R, K) with K the
next power of two ≥ max(|W_r|, 4) (:func:`padded_width`: padded rows are identity in S with
zero residual, so their multiplier is zero; runs of one K share a stack), and

    S_r λ_r = v_u,r[W_r] − b_r[W_r],   v_r = v_u,r − S_full[:, W_r] λ_r                 (B1)

with S_full = C H⁻¹ Cᵀ (the rows' mutual coupling) and v_u = C w_u + D x̂ the rows' values
along the unconstrained plan: (B1) is (K2) written on the rows' values (C w + D x̂ with
w = w_u − H⁻¹ C_Wᵀ λ). A run is solved when its point verifies (every row within its bounds,
every multiplier of its sign, to ``KKT_TOLERANCE``): it is then the QP's unique optimum, the
same point the per-run path returns for the same working set (to round-off). Runs whose
iteration does not verify within the updates, whose W has more rows than variables, or whose
S is singular are returned unsolved: the caller solves them one by one (per-run guesses, then
OSQP).
"""

from __future__ import annotations

import numpy as np

from uwoc_ros.core.control.active_set import KKT_TOLERANCE, CondensedQp

DEPENDENT_GAIN = 1e-12   # a Schur gain (or a multiplier's rate) below this counts as zero


class BatchedActiveSet:
    """(B1) over runs for a :class:`~uwoc_ros.core.control.active_set.CondensedQp`.

    Parameters
    ----------
    condensed : CondensedQp
        The condensed QP (its C, D, H⁻¹, w_u map).
    """

    def __init__(self, condensed: CondensedQp) -> None:
        self.condensed = condensed
        C, D = condensed.C, condensed.D
        self.s_full = C @ condensed.hc                                     # (rows, rows)
        self.values_map = (C @ condensed.w_map + D).T                      # x̂ → v_u, (4, rows)
        self.values_const = C @ condensed.w_const
        self.hc_rows = np.ascontiguousarray(condensed.hc.T)                # (rows, n_w)
        self.n_rows, self.n_w = condensed.n_rows, condensed.n_w

    def solve(self, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, upper: np.ndarray,
              lower: np.ndarray, max_steps: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The exact optimum of every run by the dual active-set method, from a guessed W.

        Each run first drops the rows of its guess whose multipliers have the wrong sign
        (until none has: a dual-feasible start), then runs Goldfarb & Idnani's dual method
        (Math. Programming 27, 1983): the most violated row p is added with its multiplier t
        growing from 0 while W stays at its bounds; a row of W whose multiplier would change
        sign first leaves W (a partial step, p kept). Every multiplier keeps its sign, the
        dual objective grows, and the method ends in finitely many steps at the optimum. Every
        state is recomputed from (B1) (not updated), and the end point is a verified KKT point.

        Every run's figures depend on its own inputs only (not on which other runs share the
        call): the runs are grouped by their padded width K (:func:`padded_width` of their
        own |W|), each group's (B1) solved as a stack of K-square systems (one LAPACK call
        per run, the same for any group), and every sum over rows is taken in row order (a
        padded row's terms are exact zeros). Grouping by K, not |W|, makes a step a few
        vectorised calls instead of one per distinct |W|.

        Parameters
        ----------
        x0 : ndarray, shape (R, 4)
            x̂ in QP units.
        lo, hi : ndarray, shape (R, rows)
            The inequality rows' bounds.
        upper, lower : ndarray of bool, shape (R, rows)
            The guessed working sets (rows at their upper / lower bound).
        max_steps : int
            Steps (a drop, an addition or a partial step each) before a run is given up.

        Returns
        -------
        solved : ndarray of bool, shape (R,)
        w : ndarray, shape (R, n_w)
            The optimum's w (rows not solved: zero).
        lam : ndarray, shape (R, rows)
            Multipliers of every inequality row (OSQP's sign convention).
        upper, lower : ndarray of bool, shape (R, rows)
            The active sets at the optimum (rows not solved: the last ones tried).
        """
        runs = x0.shape[0]
        state = _DualState(runs, self.n_rows, self.n_w, upper, lower)
        state.values_u = rows_sum(x0, self.values_map) + self.values_const          # (R, rows)
        state.lo, state.hi = lo, hi
        live = np.arange(runs)
        for _ in range(max_steps):
            count = (state.upper[live] | state.lower[live]).sum(axis=1)
            bucket = np.minimum(padded_width(count), self.n_rows)
            still = []
            for width in np.unique(bucket):
                group = live[bucket == width]
                still.append(self._step(state, group, int(width), count[bucket == width]))
            live = np.sort(np.concatenate(still)) if still else live[:0]
            if live.size == 0:
                break
        solved = state.solved
        if solved.any():
            idx = np.flatnonzero(solved)
            state.w[idx] += rows_sum(x0[idx], self.condensed.w_map.T) + self.condensed.w_const
        return solved, state.w, state.lam, state.upper, state.lower

    def _step(self, st: _DualState, group: np.ndarray, width: int,
              count: np.ndarray) -> np.ndarray:
        """One step of the runs ``group`` (|W| = ``count``, padded to ``width``); the runs
        still going."""
        n = group.size
        take = np.arange(n)[:, None]
        active = st.upper[group] | st.lower[group]
        rows = np.argsort(~active, axis=1, kind='stable')[:, :width]        # in row order
        real = np.arange(width)[None, :] < count[:, None]                   # else padding
        up_w = st.upper[group][take, rows] & real
        side_w = np.where(up_w, 1.0, -1.0)                                   # σ of W's rows
        p, t = st.p[group], st.t[group]
        has_p = p >= 0
        p_col = np.where(has_p, p, 0)
        s_wp = np.where(real, self.s_full[rows, p_col[:, None]], 0.0)       # (n, K)
        S = self.s_full[rows[:, :, None], rows[:, None, :]]
        S[~(real[:, :, None] & real[:, None, :])] = 0.0
        S[:, np.arange(width), np.arange(width)] += ~real                   # padding: I
        inv, ok = _inverse(S)
        bound = np.where(up_w, st.hi[group][take, rows], st.lo[group][take, rows])
        rhs = np.where(real, st.values_u[group][take, rows] - bound - s_wp * t[:, None], 0.0)
        lam_w = np.where(real, (inv * rhs[:, None, :]).sum(axis=2), 0.0)
        used = int(count.max()) if n else 0          # the padding's terms are exact zeros
        values = (st.values_u[group] - rows_sum3(lam_w[:, :used], self.s_full[rows[:, :used]])
                  - self.s_full[p_col] * t[:, None])
        ok &= np.isfinite(lam_w).all(axis=1) & np.isfinite(values).all(axis=1)
        going = np.zeros(n, dtype=bool)
        # without p: drop wrong-signed rows (the start), else pick p or finish
        wrong = (side_w * lam_w < -KKT_TOLERANCE) & ~has_p[:, None] & ok[:, None]
        dropping = wrong.any(axis=1)
        for k in np.flatnonzero(dropping):
            run = group[k]
            st.upper[run, rows[k, wrong[k]]] = st.lower[run, rows[k, wrong[k]]] = False
        going |= dropping
        over = values - st.hi[group]
        under = st.lo[group] - values
        worst_over, worst_under = over.max(axis=1), under.max(axis=1)
        pick = ok & ~has_p & ~dropping
        finished = pick & (np.maximum(worst_over, worst_under) <= KKT_TOLERANCE)
        for k in np.flatnonzero(finished):
            run = group[k]
            st.solved[run] = True
            st.lam[run, rows[k]] = lam_w[k]
            st.w[run] = -(lam_w[k][:, None] * self.hc_rows[rows[k]]).sum(axis=0)
        new_p = pick & ~finished
        upper_side = worst_over >= worst_under
        p = np.where(new_p, np.where(upper_side, over.argmax(axis=1), under.argmax(axis=1)),
                     p)
        st.side[group] = np.where(new_p, np.where(upper_side, 1.0, -1.0), st.side[group])
        t = np.where(new_p, 0.0, t)
        moving = ok & (has_p | new_p)
        if moving.any():
            self._move(st, group, rows, real, side_w, inv, lam_w, values, p, t, moving)
        going |= moving & ~st.failed[group]
        st.failed[group[~ok]] = True
        return group[going]

    def _move(self, st, group, rows, real, side_w, inv, lam_w, values, p, t,
              moving) -> None:
        """The dual step of the runs with a row p being added: to p's bound (p joins W) or
        to the first row of W whose multiplier reaches zero (it leaves W)."""
        take = np.arange(group.size)
        s_wp = np.where(real, self.s_full[rows, p[:, None]], 0.0)
        u = np.where(real, (inv * s_wp[:, None, :]).sum(axis=2), 0.0)       # S_W⁻¹ S_Wp
        gain = self.s_full[p, p] - (s_wp * u).sum(axis=1)        # > 0 unless p ∈ span W
        sigma = st.side[group]
        bound_p = np.where(sigma > 0, st.hi[group][take, p], st.lo[group][take, p])
        full = np.where(gain > DEPENDENT_GAIN * np.maximum(1.0, self.s_full[p, p]),
                        sigma * (values[take, p] - bound_p) / np.where(gain > 0, gain, 1.0),
                        np.inf)
        rate = side_w * sigma[:, None] * u                                    # λ's fall per τ
        ratio = np.where(rate > DEPENDENT_GAIN, side_w * lam_w / np.where(rate > 0, rate, 1.0),
                         np.inf)
        block = ratio.argmin(axis=1) if ratio.shape[1] else np.zeros(group.size, dtype=int)
        partial = ratio[take, block] if ratio.shape[1] else np.full(group.size, np.inf)
        for k in np.flatnonzero(moving):
            run = group[k]
            if full[k] <= partial[k]:
                (st.upper if sigma[k] > 0 else st.lower)[run, p[k]] = True
                st.p[run], st.t[run] = -1, 0.0
            elif np.isfinite(partial[k]):
                st.upper[run, rows[k, block[k]]] = st.lower[run, rows[k, block[k]]] = False
                st.p[run], st.t[run] = p[k], t[k] + sigma[k] * max(partial[k], 0.0)
            else:
                st.failed[run] = True            # p dependent on W and nothing to drop


class _DualState:
    """Per-run state of :meth:`BatchedActiveSet.solve`."""

    def __init__(self, runs, n_rows, n_w, upper, lower) -> None:
        self.upper, self.lower = upper.copy(), lower.copy()
        self.p = np.full(runs, -1)
        self.t = np.zeros(runs)
        self.side = np.zeros(runs)
        self.solved = np.zeros(runs, dtype=bool)
        self.failed = np.zeros(runs, dtype=bool)
        self.lam = np.zeros((runs, n_rows))
        self.w = np.zeros((runs, n_w))
        self.values_u = self.lo = self.hi = None


def _inverse(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """S⁻¹ of a stack (one LAPACK call per matrix) and which were invertible."""
    ok = np.ones(S.shape[0], dtype=bool)
    try:
        return np.linalg.inv(S), ok
    except np.linalg.LinAlgError:
        out = np.zeros_like(S)
        for k in range(S.shape[0]):
            try:
                out[k] = np.linalg.inv(S[k])
            except np.linalg.LinAlgError:
                ok[k] = False
        return out, ok


def padded_width(count: np.ndarray) -> np.ndarray:
    """The width a working set of ``count`` rows is padded to: the next power of two, at
    least 4 (a run's own count decides it, so its figures do not depend on the others')."""
    count = np.asarray(count)
    return np.where(count <= 4, 4, 2 ** np.ceil(np.log2(np.maximum(count, 1))).astype(int))


def rows_sum(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for a (n, k), b (k, m), summed over k in order (no BLAS: every row's result
    is independent of the other rows and of the thread count)."""
    return rows_sum3(a, np.broadcast_to(b, (a.shape[0], *b.shape)))


def rows_sum3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Σ_k a[r, k] b[r, k, :] in order of k, (n, m): one reduction over the middle axis, which
    numpy adds slice by slice in order of k (not pairwise: the axis is not the inner one), the
    same bits as the loop ``out += a[:, k, None] * b[:, k, :]`` from zero and for any n
    (test_rows_sum3_is_the_sequential_sum_bit_for_bit)."""
    return np.add.reduce(a[:, :, None] * b, axis=1)
