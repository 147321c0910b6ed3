"""The exact shortcut of the MPC: the unconstrained plan and the check that it meets every row.

The unconstrained problem's solution (with the DARE terminal cost, the LQR closed loop) is
linear in x̃(0) (:func:`unconstrained_solution`); when it meets every inequality row
(:class:`PlanCheck`: the few rows that can bind, found once at set-up by :func:`plan_check`)
it is the QP's optimum, and :mod:`uwoc_ros.core.control.mpc` returns it without calling OSQP
(``controller.mpc.shortcut``; off, OSQP is warm-started with it and certifies it in one
iteration).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from uwoc_ros.core.control.mpc_qp import QpLayout
from uwoc_ros.core.control.osqp_conventions import OSQP_INFINITY

# The unconstrained solution counts as feasible within this (round-off of G x̃0 vs −K x̃0).
FEASIBILITY_TOLERANCE = 1e-9


def unconstrained_solution(layout: QpLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Primal-dual solution of the QP without inequality rows, linear in x̃(0).

    With the DARE terminal cost it is the LQR closed loop u(i) = −K x̃(i) (NOTES item 5).
    It is the exact solution of the constrained QP whenever it satisfies every inequality row
    (all multipliers zero, slacks zero with the bound multipliers −c1), which makes it an exact
    warm start: OSQP then certifies it in one iteration.

    Returns
    -------
    G : ndarray, shape (n, 2)
        z* = G x̃(0).
    Y : ndarray, shape (m, 2)
        Duals of the dynamics rows, y* = Y x̃(0) + y0.
    y0 : ndarray, shape (m,)
        The constant part (−c1 on the slack bounds).
    """
    n = layout.P_full.shape[0]
    m = layout.A.shape[0]
    n_eq = layout.n_x                                    # dynamics and initial-state rows
    n_free = layout.n_x + (layout.slack_ber.start - layout.n_x)     # states and inputs
    P = layout.P_full[:n_free, :n_free].toarray()
    A_eq = layout.A[:n_eq, :n_free].toarray()
    kkt = np.block([[P, A_eq.T], [A_eq, np.zeros((n_eq, n_eq))]])
    rhs = np.zeros((n_free + n_eq, 2))
    rhs[n_free, 0] = rhs[n_free + 1, 1] = 1.0            # x̃(0) = e1, e2
    sol = np.linalg.solve(kkt, rhs)
    G = np.zeros((n, 2))
    G[:n_free] = sol[:n_free]
    Y = np.zeros((m, 2))
    Y[:n_eq] = sol[n_free:]
    y0 = np.zeros(m)
    y0[layout.rows_slack] = -layout.q[n_free:]
    return G, Y, y0


def hull_vertices(points: np.ndarray) -> np.ndarray:
    """Indices of the vertices of the convex hull of 2-D points (monotone chain).

    Points on an edge are not vertices. For every direction x, max_p pᵀx over the points equals
    the maximum over these vertices (a linear function peaks at a vertex of the hull).

    Parameters
    ----------
    points : ndarray, shape (K, 2)

    Returns
    -------
    ndarray of int
        Row indices into ``points``, counter-clockwise (all of them when K ≤ 2).
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f'hull_vertices: points must have shape (K, 2), got {points.shape}')
    order = sorted(range(len(points)), key=lambda k: (points[k, 0], points[k, 1]))
    if len(order) <= 2:
        return np.array(order, dtype=int)

    def cross(o: int, a: int, b: int) -> float:
        (ox, oy), (ax, ay), (bx, by) = points[o], points[a], points[b]
        return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)

    chains = []
    for sequence in (order, order[::-1]):
        chain: list[int] = []
        for k in sequence:
            while len(chain) >= 2 and cross(chain[-2], chain[-1], k) <= 0.0:
                chain.pop()
            chain.append(k)
        chains.append(chain[:-1])
    vertices = chains[0] + chains[1]
    return np.array(vertices if vertices else order[:1], dtype=int)


@dataclass(frozen=True)
class PlanCheck:
    """Does the unconstrained plan z = G x̃0 meet every inequality row? In a few flops.

    Along the plan every inequality row is a linear function cᵀx̃0 of the initial state (c is
    the row of A G). Rows with constant bounds b (inputs u(1) … u(N−1), region, slacks) hold
    for x̃0 iff max_r cᵣᵀx̃0 / bᵣ ≤ 1 over them, and that maximum is attained at a vertex of
    the convex hull of the points cᵣ/bᵣ: only those rows are kept (``fixed``). The BER rows
    share one bound per step, [lo, hi] on x̃2(i) = vᵢᵀx̃0, so max and min over i are taken over
    the hull vertices of the vᵢ (``ber``). u(0) = ``u0``ᵀx̃0 has the step's own interval.
    Bounds at ±``OSQP_INFINITY`` are no constraint (as for OSQP).

    Attributes
    ----------
    u0 : (float, float)
    fixed : tuple of (c2, c3, b + tol)
        cᵀx̃0 ≤ b must hold (within the tolerance, added to b).
    ber : tuple of (v2, v3)
    fixed_radius : float
        min b/‖c‖ over ``fixed`` (inf without fixed rows).
    ber_gain : float
        max ‖v‖ over ``ber``.
    rows_kept : int
        Rows checked per step at most (of ``rows_total``).
    """

    u0: tuple[float, float]
    fixed: tuple[tuple[float, float, float], ...]
    ber: tuple[tuple[float, float], ...]
    fixed_radius: float
    ber_gain: float
    rows_kept: int
    rows_total: int

    def feasible(self, e2: float, e3: float, u_lo: float, u_hi: float, box_lo: float,
                 box_hi: float) -> tuple[bool, float]:
        """(every row holds within ``FEASIBILITY_TOLERANCE``, u(0) of the plan).

        Near the set-point a disc test answers for the fixed and the BER rows: cᵀx̃0 ≤
        ‖c‖ ‖x̃0‖, so every fixed row holds when ‖x̃0‖ ≤ ``fixed_radius`` = min b/‖c‖, and every
        x̃2(i) lies within ±``ber_gain`` ‖x̃0‖.
        """
        tol = FEASIBILITY_TOLERANCE
        u0 = self.u0[0] * e2 + self.u0[1] * e3
        if u0 < u_lo - tol or u0 > u_hi + tol:
            return False, u0
        norm = math.hypot(e2, e3)
        if norm > self.fixed_radius:
            for c2, c3, bound in self.fixed:
                if c2 * e2 + c3 * e3 > bound:
                    return False, u0
        if self.ber:
            reach = self.ber_gain * norm
            if reach > box_hi or -reach < box_lo:
                values = [v2 * e2 + v3 * e3 for v2, v3 in self.ber]
                if max(values) > box_hi + tol or min(values) < box_lo - tol:
                    return False, u0
        return True, u0


def plan_check(layout: QpLayout, G: np.ndarray) -> PlanCheck:
    """The :class:`PlanCheck` of ``layout`` for the plan z = G x̃0 (:func:`unconstrained_solution`).

    Raises
    ------
    ValueError
        If a constant row excludes x̃0 = 0 (the origin must be feasible for the reduction).
    """
    rows = np.arange(layout.n_x, layout.A.shape[0])
    AG = np.asarray(layout.A[rows] @ G)
    varying = {layout.row_u0}
    varying.update(range(layout.rows_ber_lo.start, layout.rows_ber_lo.stop))
    varying.update(range(layout.rows_ber_hi.start, layout.rows_ber_hi.stop))
    points, fixed = [], []
    for row, c in zip(rows, AG):
        if row in varying:
            continue
        for sign, bound in ((1.0, layout.u[row]), (-1.0, -layout.l[row])):
            if bound >= OSQP_INFINITY:
                continue
            if not np.any(c):
                if bound < 0.0:
                    raise ValueError(f'MPC row {row}: the plan can never meet it')
                continue
            if bound <= 0.0:
                raise ValueError(f'MPC row {row}: x̃0 = 0 violates it (bound {bound})')
            points.append(sign * c / bound)
            fixed.append((float(sign * c[0]), float(sign * c[1]),
                          float(bound) + FEASIBILITY_TOLERANCE))
    kept = [fixed[k] for k in hull_vertices(np.reshape(points, (-1, 2)))] if points else []
    ber: list[tuple[float, float]] = []
    if layout.n_slack_ber:
        v_hi = AG[layout.rows_ber_hi.start - layout.n_x:layout.rows_ber_hi.stop - layout.n_x]
        v_lo = AG[layout.rows_ber_lo.start - layout.n_x:layout.rows_ber_lo.stop - layout.n_x]
        if not np.array_equal(v_hi, v_lo):
            raise ValueError('MPC BER rows: lower and upper rows differ along the plan')
        ber = [(float(v[0]), float(v[1])) for v in v_hi[hull_vertices(v_hi)]]
    u0 = AG[layout.row_u0 - layout.n_x]
    radius = min((bound / math.hypot(c2, c3) for c2, c3, bound in kept), default=math.inf)
    gain = max((math.hypot(v2, v3) for v2, v3 in ber), default=0.0)
    return PlanCheck(u0=(float(u0[0]), float(u0[1])), fixed=tuple(kept), ber=tuple(ber),
                     fixed_radius=radius, ber_gain=gain, rows_kept=1 + len(kept) + len(ber),
                     rows_total=len(rows))
