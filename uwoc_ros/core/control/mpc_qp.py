"""The sparse QP of eq. 37: its layout (built once), the per-step bounds, the warm-start shift.

In deviation coordinates x̃ = [x̂2 − r2, x̂3 − r3] (x1 = x̂1 constant over the horizon, NOTES
item 2) the decision vector is z = [x̃(0) … x̃(N), u(0) … u(N−1), s_ber, s_reg] and, divided by
R_MPC,

    min  Σ_{i<N} x̃(i)ᵀ Q x̃(i) + R u(i)² + x̃(N)ᵀ X x̃(N)                (37a, X: DARE, NOTES 5)
         + c1 Σ (s_ber + s_reg) + c2 Σ (s_ber² + s_reg²)              (exact-penalty slacks)
    s.t. x̃(0) = x̂ − r,  x̃(i+1) = A x̃(i) + B u(i)                      (37e, 37b)
         |u(i)| ≤ u_max                                               (37c, hard)
         lo − s_ber(i) ≤ x̃2(i) ≤ hi + s_ber(i),  i = 1 … N            (37d as a box, NOTES 1)
         a_jᵀ x̃(i) ≤ cos(π/M) (√(2ρ) + s_reg(i)),  j < M, i = 1 … N   (37f, inner M-gon)
         |x̃3(0) + u(0)| ≤ |x̃3(0) + h(x̂)|                             (37g, NOTES 4; optional)
         s ≥ 0

The BER box lies on the set-point's 2π branch. After a start or a set-point change it is
released until x̂2 first enters it (the outage of the transient, which no input can avoid);
from then on it holds, soft, until the set-point changes (:func:`ber_box_rad`, docs/mpc.md).
Only the vectors change from step to step (x̃(0), the box, the interval of u(0)): the
matrices are assembled once here (:func:`build_qp`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import scipy.sparse as sp

from uwoc_ros.core.control.controllers import lqr_gain
from uwoc_ros.core.control.mpc_settings import PREFIX, MpcSettings
from uwoc_ros.core.control.osqp_conventions import OSQP_INFINITY
from uwoc_ros.core.world.link import ber_angle_bound_rad
from uwoc_ros.core.world.paper_plant import A_CONTROLLED, B_CONTROLLED

# A released BER box gets these finite bounds (rad): an infinite bound would change the row's
# type in OSQP (loose vs inequality) and force a refactorisation of the KKT matrix.
RELEASED_BOUND = 1.0e6


def ber_box_rad(x1_v: float, vmin_v: float, setpoint_rad: float) -> tuple[float, float]:
    """Interval of x2 on which x1 cos(x2) ≥ Vmin (37d), on the set-point's 2π branch.

    cos(x2) ≥ Vmin/x1 holds on every [2πk − a, 2πk + a], a = arccos(Vmin/x1). The box is the
    branch k = round(r/2π) nearest to the set-point r (for r = 5 rad: k = 1, [4.91, 7.65] rad
    with the defaults), so that the set-point is reachable; crossing from one branch to another
    (the 0 → 5 rad change of Fig. 5) is an unavoidable outage, during which the controller
    releases the box (``ber_when_outside``). When
    Vmin > x1 no angle meets the BER: the box shrinks to the branch centre (where cos is
    largest) and stays soft. When Vmin ≤ 0 there is no bound.

    Returns
    -------
    (lo, hi) : float, float
        Bounds on x2 in rad (±inf when unbounded).
    """
    half = ber_angle_bound_rad(x1_v, vmin_v)
    if math.isinf(half):
        return -math.inf, math.inf
    if math.isnan(half):
        half = 0.0
    centre = 2.0 * math.pi * math.floor(setpoint_rad / (2.0 * math.pi) + 0.5)
    return centre - half, centre + half


def polygon_normals(facets: int) -> tuple[np.ndarray, float]:
    """Unit normals (M, 2) of the regular M-gon inscribed in the unit circle, and cos(π/M).

    The polygon {x : a_jᵀ x ≤ cos(π/M) R} has its vertices on the circle of radius R: it lies
    inside the disc and contains the disc of radius R cos(π/M).
    """
    if facets < 3:
        raise ValueError(f'parameter {PREFIX}region_facets: must be >= 3, got {facets}')
    angles = 2.0 * math.pi * np.arange(facets) / facets
    return np.column_stack([np.cos(angles), np.sin(angles)]), math.cos(math.pi / facets)


@dataclass
class QpLayout:
    """The sparse QP of eq. 37 and where each block sits in z and in the constraint rows."""

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray  # noqa: E741 (OSQP's name)
    u: np.ndarray
    n_x: int                     # index of u(0) in z (the states come first)
    n_slack_ber: int             # number of BER slacks (0 when off)
    n_slack_reg: int
    slack_ber: slice             # in z
    slack_reg: slice
    row_u0: int                  # row of u(0) (input bound ∩ contraction interval)
    rows_input: slice
    rows_ber_lo: slice           # x̃2(i) + s_ber(i) ≥ lo
    rows_ber_hi: slice           # x̃2(i) − s_ber(i) ≤ hi
    rows_region: slice
    rows_slack: slice            # s ≥ 0
    cost_scale: float
    P_full: sp.csc_matrix        # symmetric P (OSQP gets its upper triangle)


@dataclass(frozen=True)
class QpSizes:
    """Sizes of the blocks of z = [x̃(0) … x̃(N), u(0) … u(N−1), s_ber, s_reg]."""

    horizon: int
    n_x: int                     # states, 2 (N + 1); also the index of u(0)
    n_slack_ber: int
    n_slack_reg: int

    @property
    def n(self) -> int:
        """Length of z."""
        return self.n_x + self.horizon + self.n_slack_ber + self.n_slack_reg

    @property
    def i_slack_ber(self) -> int:
        return self.n_x + self.horizon

    @property
    def i_slack_reg(self) -> int:
        return self.i_slack_ber + self.n_slack_ber


def qp_sizes(settings: MpcSettings) -> QpSizes:
    """The block sizes that ``settings`` give (one slack per step, or one for the horizon)."""
    N = settings.horizon
    n_sb = (N if settings.ber_slack == 'sum' else 1) if settings.ber_box else 0
    n_sr = (N if settings.region_slack == 'sum' else 1) if settings.region else 0
    return QpSizes(horizon=N, n_x=2 * (N + 1), n_slack_ber=n_sb, n_slack_reg=n_sr)


def qp_cost(settings: MpcSettings, sizes: QpSizes) -> tuple[sp.csc_matrix, np.ndarray]:
    """P (symmetric) and q of eq. 37a with the slack penalties, all divided by R_MPC.

    OSQP minimises ½ zᵀPz + qᵀz, the paper Σ xᵀQx + uᵀRu: P = 2 diag(Q, …, Q, X, R, …)/R.
    """
    N = sizes.horizon
    Q = np.diag(np.asarray(settings.q_diag, dtype=float))
    R = float(settings.r)
    if settings.terminal_cost:
        _, X = lqr_gain(settings.q_diag, settings.r)                    # NOTES item 5
    else:
        X = np.zeros((2, 2))
    diag_blocks = [sp.csc_matrix(2.0 * Q / R)] * N + [sp.csc_matrix(2.0 * X / R)]
    P_states = sp.block_diag(diag_blocks, format='csc')
    P_inputs = sp.identity(N, format='csc') * (2.0 * R / R)
    n_slack = sizes.n_slack_ber + sizes.n_slack_reg
    P_slack = sp.identity(n_slack, format='csc') * (2.0 * settings.slack_quadratic_weight)
    P = sp.block_diag([P_states, P_inputs, P_slack], format='csc')
    q = np.zeros(sizes.n)
    q[sizes.i_slack_ber:] = settings.slack_weight
    return P, q


class _Rows:
    """Constraint rows stacked block by block, each with its bounds."""

    def __init__(self) -> None:
        self.blocks: list[sp.csc_matrix] = []
        self.lows: list[np.ndarray] = []
        self.highs: list[np.ndarray] = []
        self.count = 0

    def add(self, block, low, high) -> slice:
        """Append ``low ≤ block z ≤ high`` (scalars broadcast); the rows' slice."""
        m = block.shape[0]
        self.blocks.append(sp.csc_matrix(block))
        self.lows.append(np.broadcast_to(np.asarray(low, dtype=float), (m,)).copy())
        self.highs.append(np.broadcast_to(np.asarray(high, dtype=float), (m,)).copy())
        self.count += m
        return slice(self.count - m, self.count)


def dynamics_rows(sizes: QpSizes) -> sp.lil_matrix:
    """x̃(0) = x̃0 (37e) and x̃(i+1) − A x̃(i) − B u(i) = 0 (37b): 2 (N + 1) rows."""
    N, n_x = sizes.horizon, sizes.n_x
    dyn = sp.lil_matrix((n_x, sizes.n))
    dyn[0, 0] = dyn[1, 1] = 1.0
    for i in range(N):
        for a in range(2):
            dyn[2 * (i + 1) + a, 2 * (i + 1) + a] = 1.0
            for b in range(2):
                if A_CONTROLLED[a, b]:
                    dyn[2 * (i + 1) + a, 2 * i + b] = -A_CONTROLLED[a, b]
            if B_CONTROLLED[a, 0]:
                dyn[2 * (i + 1) + a, n_x + i] = -B_CONTROLLED[a, 0]
    return dyn


def ber_rows(sizes: QpSizes) -> tuple[sp.lil_matrix, sp.lil_matrix]:
    """x̃2(i) + s_ber(i) (≥ lo) and x̃2(i) − s_ber(i) (≤ hi), i = 1 … N (37d)."""
    N, n_sb, i_sb = sizes.horizon, sizes.n_slack_ber, sizes.i_slack_ber
    lo = sp.lil_matrix((N, sizes.n))
    hi = sp.lil_matrix((N, sizes.n))
    for i in range(N):
        lo[i, 2 * (i + 1)] = 1.0
        lo[i, i_sb + i % n_sb] = 1.0
        hi[i, 2 * (i + 1)] = 1.0
        hi[i, i_sb + i % n_sb] = -1.0
    return lo, hi


def region_rows(settings: MpcSettings, sizes: QpSizes) -> tuple[sp.lil_matrix, float]:
    """a_jᵀ x̃(i) − cos(π/M) s_reg(i) (≤ cos(π/M) √(2ρ)), j < M, i = 1 … N (37f); the bound."""
    normals, shrink = polygon_normals(settings.region_facets)
    radius = math.sqrt(2.0 * settings.region_rho)
    N, M, n_sr, i_sr = sizes.horizon, len(normals), sizes.n_slack_reg, sizes.i_slack_reg
    reg = sp.lil_matrix((N * M, sizes.n))
    for i in range(N):
        for j in range(M):
            reg[i * M + j, 2 * (i + 1)] = normals[j, 0]
            reg[i * M + j, 2 * (i + 1) + 1] = normals[j, 1]
            reg[i * M + j, i_sr + i % n_sr] = -shrink
    return reg, shrink * radius


def build_qp(settings: MpcSettings, u_max: float) -> QpLayout:
    """Assemble P, q, A, l, u of eq. 37 (bounds for x̃(0) = 0, set-point 0, box released).

    The objective is divided by R_MPC (``cost_scale``) so that its entries are O(1); the
    slack weights are given in these units.
    """
    sizes = qp_sizes(settings)
    N, n, n_x = sizes.horizon, sizes.n, sizes.n_x
    n_sb, n_sr = sizes.n_slack_ber, sizes.n_slack_reg
    P, q = qp_cost(settings, sizes)
    rows = _Rows()
    rows.add(dynamics_rows(sizes), 0.0, 0.0)                                # 37b, 37e
    # Input bound (37c) on every u(i); row 0 also carries the contraction interval (37g).
    bound = u_max if settings.input_bound else math.inf
    inputs = sp.lil_matrix((N, n))
    for i in range(N):
        inputs[i, n_x + i] = 1.0
    rows_input = rows.add(inputs, -bound, bound)
    rows_ber_lo = rows_ber_hi = slice(0, 0)
    if n_sb:                                                                # 37d
        lo, hi = ber_rows(sizes)
        rows_ber_lo = rows.add(lo, -RELEASED_BOUND, math.inf)
        rows_ber_hi = rows.add(hi, -math.inf, RELEASED_BOUND)
    rows_region = slice(0, 0)
    if n_sr:                                                                # 37f
        reg, reg_bound = region_rows(settings, sizes)
        rows_region = rows.add(reg, -math.inf, reg_bound)
    rows_slack = slice(0, 0)
    if n_sb + n_sr:
        slack = sp.hstack([sp.csc_matrix((n_sb + n_sr, n_x + N)), sp.identity(n_sb + n_sr)])
        rows_slack = rows.add(slack, 0.0, math.inf)
    return QpLayout(
        P=sp.triu(P, format='csc'), q=q, A=sp.vstack(rows.blocks, format='csc'),
        l=np.clip(np.concatenate(rows.lows), -OSQP_INFINITY, OSQP_INFINITY),
        u=np.clip(np.concatenate(rows.highs), -OSQP_INFINITY, OSQP_INFINITY),
        n_x=n_x, n_slack_ber=n_sb, n_slack_reg=n_sr,
        slack_ber=slice(sizes.i_slack_ber, sizes.i_slack_ber + n_sb),
        slack_reg=slice(sizes.i_slack_reg, sizes.i_slack_reg + n_sr),
        row_u0=rows_input.start, rows_input=rows_input, rows_ber_lo=rows_ber_lo,
        rows_ber_hi=rows_ber_hi, rows_region=rows_region, rows_slack=rows_slack,
        cost_scale=float(settings.r), P_full=P)


def contraction_interval(x3_dev: float, h: float) -> tuple[float, float]:
    """Interval of u(0) with |x̃3 + u(0)| ≤ |x̃3 + h| (37g reduced, NOTES item 4)."""
    reach = abs(x3_dev + h)
    return -x3_dev - reach, -x3_dev + reach



def shift_maps(layout: QpLayout, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Index maps that shift a primal and a dual solution one step along the horizon.

    ``new = np.append(old, 0.0)[map]``: entry i of the next problem takes entry map[i] of the
    last solution (index len(old) selects 0); the terminal state and input are then filled
    in by the LQR law (``MpcController._warm_start`` in :mod:`uwoc_ros.core.control.mpc`).
    """
    N = horizon
    n = layout.P_full.shape[0]
    m = layout.A.shape[0]
    x_map = np.arange(n)
    x_map[:2 * N] = np.arange(2, 2 * N + 2)                     # x(i) <- x(i+1)
    u0 = layout.n_x
    x_map[u0:u0 + N - 1] = np.arange(u0 + 1, u0 + N)            # u(i) <- u(i+1)
    for block in (layout.slack_ber, layout.slack_reg):
        size = block.stop - block.start
        if size > 1:
            x_map[block.start:block.stop - 1] = np.arange(block.start + 1, block.stop)
    y_map = np.full(m, m)
    y_map[:2 * N] = np.arange(2, 2 * N + 2)                     # costates shift
    y_map[2 * N:2 * N + 2] = np.arange(2 * N, 2 * N + 2)
    for rows, width in ((layout.rows_input, 1), (layout.rows_ber_lo, 1),
                        (layout.rows_ber_hi, 1),
                        (layout.rows_region, (layout.rows_region.stop - layout.rows_region.start)
                         // N if layout.rows_region.stop > layout.rows_region.start else 1)):
        if rows.stop > rows.start:
            y_map[rows.start:rows.stop - width] = np.arange(rows.start + width, rows.stop)
    for block_rows in _slack_row_blocks(layout):
        if block_rows.stop - block_rows.start > 1:
            y_map[block_rows.start:block_rows.stop - 1] = np.arange(block_rows.start + 1,
                                                                    block_rows.stop)
        y_map[block_rows.stop - 1] = block_rows.stop - 1
    return x_map, y_map


def _slack_row_blocks(layout: QpLayout) -> list[slice]:
    start = layout.rows_slack.start
    blocks = []
    for size in (layout.n_slack_ber, layout.n_slack_reg):
        if size:
            blocks.append(slice(start, start + size))
            start += size
    return blocks
