"""The field MPC's batched dual active-set path equals the per-run path (guesses, then OSQP)."""

from __future__ import annotations

import math

import numpy as np
from test_field_control import SETTINGS, random_inputs

from uwoc_ros.core.control.active_set_batch import padded_width, rows_sum3
from uwoc_ros.core.control.field_controllers import make_field_controller
from uwoc_ros.core.control.field_model import field_control_settings

T = SETTINGS.sample_period_s
CONE_RAD = math.radians(1.5)
# u(0) [rad/s²]. The batched path is exact to round-off: against OSQP run cold to 1e-10
# (TIGHT) within EXACT (measured 3.8e-9, TIGHT's own tolerance). The per-run path's OSQP
# solves (eps 1e-3, polished, verified or refined to 1e-7 in QP units) are within
# OSQP_ACCURACY of it (measured: 3.6e-6 on a step the per-run path also had to clip into the
# hard interval, 1e-13 where its polish found the active set).
EXACT = 1e-8
OSQP_ACCURACY = 1e-5
TIGHT = {'mpc_active_set': False, 'mpc_shortcut': False, 'mpc_eps_abs': 1e-10,
         'mpc_eps_rel': 1e-10, 'mpc_refine_eps': 1e-10, 'mpc_max_iter': 200000}


def _pair(runs: int):
    batched = make_field_controller('mpc', SETTINGS, runs)
    per_run = make_field_controller('mpc', SETTINGS, runs)
    per_run.batched = False
    return batched, per_run


def test_batched_path_equals_the_per_run_path_on_random_states():
    """300 runs × 8 draws of random states from aligned to far beyond the limits, cold (no
    active-set history): every command within TOLERANCE of the per-run path's, every state
    the batched path took solved without OSQP, and the same shortcut steps."""
    rng = np.random.default_rng(3)
    runs = 300
    batched, per_run = _pair(runs)
    osqp_only = make_field_controller('mpc', field_control_settings({'mpc_active_set': False}),
                                      runs)
    worst = worst_osqp = 0.0
    for step in range(8):
        inputs = random_inputs(rng, runs, scale=0.05 + 0.1 * step)
        for controller in (batched, per_run, osqp_only):
            controller.reset()
        u_batched = batched.compute(*inputs).command.copy()
        u_per_run = per_run.compute(*inputs).command.copy()
        u_osqp = osqp_only.compute(*inputs).command
        worst = max(worst, float(np.max(np.abs(u_batched - u_per_run))))
        worst_osqp = max(worst_osqp, float(np.max(np.abs(u_batched - u_osqp))))
    assert np.array_equal(batched.shortcut_count, per_run.shortcut_count)
    assert per_run.solve_count.sum() >= 500           # the per-run path needed OSQP often
    assert batched.active_set_count.sum() >= 1000
    assert batched.solve_count.sum() <= batched.active_set_count.sum() // 100
    assert batched.fallback_count.sum() == per_run.fallback_count.sum() == 0
    assert worst <= OSQP_ACCURACY
    assert worst_osqp <= OSQP_ACCURACY


def test_batched_path_equals_the_per_run_path_in_a_closed_loop():
    """Closed loops with transients (a jump of the target half-way) warm-start each run from
    its last active set: every command within EXACT of a tight cold OSQP solve and within
    OSQP_ACCURACY of the per-run path; the gimbal limits met by the QP (no clipping)."""
    rng = np.random.default_rng(9)
    runs, steps = 40, 60
    batched, per_run = _pair(runs)
    tight = make_field_controller('mpc', field_control_settings(TIGHT), runs)
    theta = rng.normal(0.0, 0.15, (runs, 2))
    omega = np.zeros((runs, 2))
    los_rate = rng.normal(0.0, math.radians(5.0), (runs, 2))
    cone = np.full(runs, CONE_RAD)
    worst = worst_tight = 0.0
    for k in range(steps):
        if k == steps // 2:
            theta += rng.normal(0.0, 0.3, (runs, 2))
        error = theta + rng.normal(0.0, 1e-3, (runs, 2))
        error_rate = omega - los_rate
        u_batched = batched.compute(error, error_rate, los_rate, cone).command.copy()
        u_per_run = per_run.compute(error, error_rate, los_rate, cone).command
        tight.reset()
        u_tight = tight.compute(error, error_rate, los_rate, cone).command
        worst = max(worst, float(np.max(np.abs(u_batched - u_per_run))))
        worst_tight = max(worst_tight, float(np.max(np.abs(u_batched - u_tight))))
        theta = theta + T * (omega - los_rate) + 0.5 * T * T * u_batched
        omega = omega + T * u_batched
    assert batched.active_set_count.sum() >= 100
    assert batched.solve_count.sum() == 0
    assert batched.fallback_count.sum() == per_run.fallback_count.sum() == 0
    assert batched.saturation_count.sum() == 0
    assert tight.fallback_count.sum() == 0
    assert worst_tight <= EXACT
    assert worst <= OSQP_ACCURACY


def test_a_runs_batched_command_does_not_depend_on_the_other_runs():
    """A run's figures depend on its own inputs only: solved alone or among 200 others, its
    command is the same bit for bit (the sweep's skip of held runs relies on it)."""
    rng = np.random.default_rng(11)
    runs = 200
    inputs = random_inputs(rng, runs, scale=0.5)
    many = make_field_controller('mpc', SETTINGS, runs)
    u_many = many.compute(*inputs).command.copy()
    assert many.active_set_count.sum() >= 50
    for run in np.flatnonzero(many.active_set_count)[:20]:
        alone = make_field_controller('mpc', SETTINGS, 1)
        one = tuple(None if x is None else x[run:run + 1] for x in inputs)
        assert np.array_equal(alone.compute(*one).command[0], u_many[run])


def _kkt_residuals(controller, run: int) -> tuple[float, float, float]:
    """Of the full QP (F1)-(F5) in OSQP's form (P, q, A, l ≤ Az ≤ u, not the condensed one):
    the worst bound violation, the stationarity residual P z + q + Aᵀ y (equality rows'
    multipliers by least squares) and the worst multiplier of a row off its bound or of the
    wrong sign, at the run's last solution."""
    qp = controller.qp
    z, y = controller.last_solution[run]
    p = controller._params[run]
    lower = qp.l_const + qp.l_map @ p
    upper = qp.u_const + qp.u_map @ p
    values = qp.A @ z
    violation = float(max(np.max(values - upper), np.max(lower - values), 0.0))
    n_eq = qp.n_eq
    a_eq = qp.A[:n_eq].toarray()
    partial = qp.P @ z + qp.q + qp.A[n_eq:].T @ y[n_eq:]
    y_eq = np.linalg.lstsq(a_eq.T, -partial, rcond=None)[0]
    stationarity = float(np.max(np.abs(partial + a_eq.T @ y_eq)))
    ineq = y[n_eq:]
    at_upper = np.abs(values[n_eq:] - upper[n_eq:]) <= 1e-9
    at_lower = np.abs(values[n_eq:] - lower[n_eq:]) <= 1e-9
    wrong = np.where(ineq > 0, ineq * ~at_upper, -ineq * ~at_lower)
    return violation, stationarity, float(np.max(wrong))


def test_batched_points_are_kkt_points_of_the_full_qp():
    """An independent certificate of exactness: every step the batched path solves, from
    random states cold and warm, is a KKT point of the uncondensed QP (its bounds met, the
    stationarity residual and the multipliers off their bounds or of the wrong sign zero),
    to 1e-9 in QP units."""
    rng = np.random.default_rng(3)
    runs = 300
    controller = make_field_controller('mpc', SETTINGS, runs)
    checked = 0
    for step in range(8):
        before = controller.active_set_count.copy()
        if step % 2 == 0:
            controller.reset()
        controller.compute(*random_inputs(rng, runs, scale=0.05 + 0.1 * step))
        for run in np.flatnonzero(controller.active_set_count > before):
            violation, stationarity, wrong = _kkt_residuals(controller, run)
            assert violation <= 1e-9 and stationarity <= 1e-9 and wrong <= 1e-9, (
                step, run, violation, stationarity, wrong)
            checked += 1
    assert checked >= 1000


def test_padded_width_is_a_power_of_two_from_four():
    """The stack width a working set is padded to depends on its own size only."""
    counts = [0, 1, 4, 5, 8, 9, 16, 17, 33, 60, 64, 65]
    assert padded_width(np.array(counts)).tolist() == [4, 4, 4, 8, 8, 16, 16, 32, 64, 64, 64,
                                                        128]


def test_rows_sum3_is_the_sequential_sum_bit_for_bit():
    """rows_sum3 adds in order of k, for any number of rows: a run's sums are the same alone."""
    rng = np.random.default_rng(2)
    for n in (1, 3, 50):
        for k in (0, 1, 4, 17, 64):
            a = rng.normal(size=(n, k)) * 10.0 ** rng.uniform(-5, 5, (n, k))
            b = rng.normal(size=(n, k, 261))
            loop = np.zeros((n, 261))
            for i in range(k):
                loop += a[:, i, None] * b[:, i, :]
            assert np.array_equal(rows_sum3(a, b), loop)
            assert np.array_equal(rows_sum3(a[:1], b[:1])[0], loop[0])
