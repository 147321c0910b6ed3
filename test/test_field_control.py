"""Two-axis field controllers: model, MPC = LQR, hard limits, exact shortcut, cvxpy, registry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwoc_ros.core.control.field_controllers import (
    FIELD_CONTROLLER_NAMES,
    make_field_controller,
    switch_field_controller,
)
from uwoc_ros.core.control.field_model import (
    axis_lqr,
    error_model,
    field_control_settings,
)

SETTINGS = field_control_settings()
T = SETTINGS.sample_period_s
U_MAX = SETTINGS.accel_limit
W_MAX = SETTINGS.rate_limit
CONE_RAD = math.radians(1.5)


def random_inputs(rng: np.random.Generator, runs: int, scale: float = 1.0):
    """Errors, rates, LOS rates and accelerations from aligned to beyond the limits."""
    error = rng.normal(0.0, 0.02 * scale, (runs, 2))
    los_rate = rng.normal(0.0, 0.3 * scale, (runs, 2))
    # gimbal rates up to the limit and a little beyond it (an estimate can be)
    gimbal_rate = rng.uniform(-1.1, 1.1, (runs, 2)) * W_MAX * min(scale, 1.0)
    error_rate = gimbal_rate - los_rate
    accel = rng.normal(0.0, 0.3 * scale, (runs, 2))
    cone = rng.uniform(0.5, 2.0, runs) * CONE_RAD
    return error, error_rate, los_rate, cone, accel


def test_error_model_is_gimbal_minus_los():
    """(M3) is (M1) minus (M2) step by step, with v = u − a."""
    rng = np.random.default_rng(0)
    A, B = error_model(T)
    theta, omega, lam, lam_rate = 0.1, 0.2, -0.3, 0.05
    x = np.array([theta - lam, omega - lam_rate])
    for _ in range(50):
        u, a = rng.normal(0.0, 2.0), rng.normal(0.0, 0.5)
        theta, omega = theta + T * omega + 0.5 * T * T * u, omega + T * u       # (M1)
        lam, lam_rate = lam + T * lam_rate + 0.5 * T * T * a, lam_rate + T * a   # (M2)
        x = A @ x + B[:, 0] * (u - a)                                            # (M3)
    assert np.allclose(x, [theta - lam, omega - lam_rate], atol=1e-12)


def test_unconstrained_mpc_equals_lqr():
    """Far from every constraint the MPC's u(0) is the LQR's, through OSQP and the shortcut."""
    loose = field_control_settings({'rate_limit_rad_per_s': [1e3, 1e3],
                                    'accel_limit_rad_per_s2': [1e5, 1e5]})
    rng = np.random.default_rng(1)
    lqr = make_field_controller('lqr', loose, 50)
    for shortcut in (True, False):
        mpc = make_field_controller(
            'mpc', field_control_settings({**{'rate_limit_rad_per_s': [1e3, 1e3],
                                              'accel_limit_rad_per_s2': [1e5, 1e5]},
                                           'mpc_shortcut': shortcut}), 50)
        error, error_rate, los_rate, _, accel = random_inputs(rng, 50)
        cone = np.full(50, 10.0)
        u_mpc = mpc.compute(error, error_rate, los_rate, cone, accel).command.copy()
        u_lqr = lqr.compute(error, error_rate, los_rate, cone, accel).command
        assert np.max(np.abs(u_mpc - u_lqr)) <= 1e-9
        assert mpc.fallback_count.sum() == 0
        assert (mpc.shortcut_count.sum() == 50) == shortcut
    # the QP's plan is the LQR closed loop (DARE terminal cost), in SI
    k, _ = axis_lqr(SETTINGS)
    mpc = make_field_controller('mpc', SETTINGS, 1)
    k_scaled = mpc.qp.axis_gain[0]
    assert np.allclose(k_scaled * [1.0 / T ** 2, 1.0 / T], k[0], rtol=1e-10, atol=0.0)


def test_mpc_never_exceeds_the_gimbal_limits():
    """Random states and disturbances (closed-loop sequences and single steps): 0 violations
    of |u| ≤ u_max and |ω₀ + T u| ≤ ω_max whenever the interval exists, no fallback."""
    rng = np.random.default_rng(2)
    runs = 25
    mpc = make_field_controller('mpc', SETTINGS, runs)
    violations = samples = unreachable = flagged = other = 0
    for step in range(40):
        error, error_rate, los_rate, cone, accel = random_inputs(rng, runs, scale=1.0 + step % 3)
        out = mpc.compute(error, error_rate, los_rate, cone, accel)
        rate_next = error_rate + los_rate + T * out.command
        violations += int(np.sum(np.abs(out.command) > U_MAX + 1e-12))
        reachable = np.abs(error_rate + los_rate) <= W_MAX + T * U_MAX
        violations += int(np.sum((np.abs(rate_next) > W_MAX + 1e-12) & reachable))
        samples += runs
        unreachable += int(np.sum(~reachable.all(axis=1)))
        flagged += sum(status.startswith('fallback:') for status in out.status)
        other += sum(status.startswith('fallback:') and status != 'fallback:rate_unreachable'
                     for status in out.status)
    assert samples >= 1000
    assert violations == 0
    # never silent: every fallback is flagged and counted; an estimated gimbal rate that no
    # command can bring inside the limit always is one; solver failures stay rare
    assert mpc.fallback_count.sum() == flagged == unreachable + other
    assert other <= samples // 200
    assert mpc.saturation_count.sum() == 0          # met by the QP, not by clipping
    # constraints were active on many steps (solved exactly by the batched active-set path,
    # OSQP for the rest)
    assert mpc.solve_count.sum() + mpc.active_set_count.sum() >= 200


def test_shortcut_equals_no_shortcut():
    """u0 with the shortcut (and the active-set step) = u0 of a cold-started, polished OSQP
    solve to 1e-9 (≥ 1000 states, both shortcut and OSQP steps present)."""
    rng = np.random.default_rng(3)
    runs = 50
    fast = make_field_controller('mpc', SETTINGS, runs)
    slow = make_field_controller('mpc', field_control_settings({'mpc_shortcut': False,
                                                                'mpc_active_set': False}), runs)
    worst = 0.0
    for step in range(24):
        inputs = random_inputs(rng, runs, scale=0.05 + 0.05 * (step % 8))
        fast.reset()
        slow.reset()
        u_fast = fast.compute(*inputs).command.copy()
        u_slow = slow.compute(*inputs).command
        worst = max(worst, float(np.max(np.abs(u_fast - u_slow))))
    assert fast.shortcut_count.sum() >= 300
    assert fast.solve_count.sum() + fast.active_set_count.sum() >= 100   # constrained steps
    assert slow.shortcut_count.sum() == 0
    assert worst <= 1e-9


def test_mpc_matches_a_cvxpy_model_of_the_same_qp():
    pytest.importorskip('cvxpy')
    from field_mpc_reference import FieldMpcReference

    reference = FieldMpcReference(SETTINGS)
    assert reference.problem.is_dcp(dpp=True)
    rng = np.random.default_rng(4)
    mpc = make_field_controller('mpc', SETTINGS, 1)
    worst, osqp_steps = 0.0, 0
    for _ in range(40):
        error, error_rate, los_rate, cone, accel = random_inputs(rng, 1, scale=1.5)
        mpc.reset()
        u_mpc = mpc.compute(error, error_rate, los_rate, cone, accel).command[0]
        u_ref = reference.solve(error[0], error_rate[0], los_rate[0], cone[0], accel[0],
                                tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12,
                                max_iter=500)
        u_ref = np.clip(u_ref, -U_MAX, U_MAX)      # the reference's own round-off at the bound
        worst = max(worst, float(np.max(np.abs(u_mpc - u_ref))))
        osqp_steps += int(not mpc.shortcut[0])
    assert osqp_steps >= 10
    assert worst <= 1e-6


def test_fallback_is_counted_and_within_limits():
    mpc = make_field_controller('mpc', SETTINGS, 2)
    rng = np.random.default_rng(5)
    error, error_rate, los_rate, cone, accel = random_inputs(rng, 2, scale=3.0)
    mpc.inject_failure(2)
    out = mpc.compute(error, error_rate, los_rate, cone, accel)
    solved = mpc.solve_count.copy()
    assert all(status.startswith('fallback:') for status, n in zip(out.status, solved) if n)
    assert mpc.fallback_count.sum() == solved.sum() >= 1
    assert np.all(np.abs(out.command) <= U_MAX + 1e-12)
    out = mpc.compute(error, error_rate, los_rate, cone, accel)
    assert out.status == ['ok', 'ok']


@pytest.mark.parametrize('name', FIELD_CONTROLLER_NAMES)
def test_every_controller_keeps_the_limits_and_counts_saturation(name):
    rng = np.random.default_rng(6)
    ctrl = make_field_controller(name, SETTINGS, 40)
    saturated = 0
    for _ in range(10):
        error, error_rate, los_rate, cone, accel = random_inputs(rng, 40, scale=2.0)
        out = ctrl.compute(error, error_rate, los_rate, cone, accel)
        lo, hi = ctrl._lo, ctrl._hi
        assert np.all(out.command >= lo - 1e-12) and np.all(out.command <= hi + 1e-12)
        assert np.all(np.abs(out.command) <= U_MAX + 1e-12)
        assert np.array_equal(out.saturated, np.abs(out.raw - out.command) > 1e-9)
        saturated += int(out.saturated.sum())
    assert ctrl.saturation_count.sum() == saturated
    if name != 'mpc':
        assert saturated > 0                  # these states drive the explicit laws past them


@pytest.mark.parametrize('name', ('p', 'lqr', 'pid'))
def test_switch_is_bumpless(name):
    rng = np.random.default_rng(7)
    error, error_rate, los_rate, cone, accel = random_inputs(rng, 3, scale=0.1)
    first = make_field_controller('p' if name != 'p' else 'lqr', SETTINGS, 3)
    before = first.compute(error, error_rate, los_rate, cone).command.copy()
    new = switch_field_controller(first, name, error, error_rate)
    after = new.compute(error, error_rate, los_rate, cone).command
    assert np.max(np.abs(after - before)) <= 1e-12
    fresh = make_field_controller(name, SETTINGS, 3).compute(error, error_rate, los_rate, cone)
    assert np.max(np.abs(fresh.command - before)) > 1e-6       # without the transfer: a bump


def test_nonfinite_input_gives_zero_and_status():
    ctrl = make_field_controller('mpc', SETTINGS, 2)
    error = np.array([[math.nan, 0.0], [0.001, 0.0]])
    zeros = np.zeros((2, 2))
    out = ctrl.compute(error, zeros, zeros, np.full(2, CONE_RAD))
    assert out.status[0] == 'nonfinite_input' and out.status[1] == 'ok'
    assert np.all(out.command[0] == 0.0) and np.all(np.isfinite(out.command))
    assert ctrl.nonfinite_count.tolist() == [1, 0]


def test_errors_name_the_key_and_the_shape():
    with pytest.raises(ValueError, match='field_control.rate_limit_rad_per_s'):
        field_control_settings({'field_control.rate_limit_rad_per_s': [0.0, 1.0]})
    with pytest.raises(ValueError, match='field_control.nope: unknown key'):
        field_control_settings({'nope': 1})
    with pytest.raises(ValueError, match='field_control.mpc_horizon'):
        field_control_settings({'mpc_horizon': 2.5})
    with pytest.raises(ValueError, match="unknown field controller 'lqg'"):
        make_field_controller('lqg', SETTINGS)
    ctrl = make_field_controller('lqr', SETTINGS, 2)
    with pytest.raises(ValueError, match=r'shape \(2, 2\)'):
        ctrl.compute(np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2))


def test_pid_state_restores():
    rng = np.random.default_rng(8)
    a = make_field_controller('pid', SETTINGS, 2)
    inputs = random_inputs(rng, 2, scale=0.1)
    a.compute(*inputs)
    b = make_field_controller('pid', SETTINGS, 2)
    b.restore(a.state())
    assert np.array_equal(a.compute(*inputs).command, b.compute(*inputs).command)
    with pytest.raises(ValueError, match='cannot restore'):
        make_field_controller('p', SETTINGS, 2).restore(a.state())


def test_active_set_step_equals_osqp():
    """Closed loops with transients (re-acquisition jumps): steps solved on the previous active
    set (verified KKT point) give OSQP's u0 (active set off, same inputs, run to 1e-10: at
    its default 1e-3 polished OSQP is itself only within 3e-7 here) to 1e-8."""
    rng = np.random.default_rng(9)
    runs, steps = 4, 60
    fast = make_field_controller('mpc', SETTINGS, runs)
    slow = make_field_controller('mpc', field_control_settings({
        'mpc_active_set': False, 'mpc_eps_abs': 1e-10, 'mpc_eps_rel': 1e-10,
        'mpc_refine_eps': 1e-10, 'mpc_max_iter': 200000}), runs)
    theta = rng.normal(0.0, 0.15, (runs, 2))
    omega = np.zeros((runs, 2))
    los_rate = np.full((runs, 2), math.radians(5.0))
    cone = np.full(runs, CONE_RAD)
    worst = 0.0
    for k in range(steps):
        if k == steps // 2:
            theta += rng.normal(0.0, 0.3, (runs, 2))           # the target jumps
        error = theta + rng.normal(0.0, 1e-3, (runs, 2))
        error_rate = omega - los_rate
        u_fast = fast.compute(error, error_rate, los_rate, cone).command.copy()
        u_slow = slow.compute(error, error_rate, los_rate, cone).command
        worst = max(worst, float(np.max(np.abs(u_fast - u_slow))))
        theta = theta + T * (omega - los_rate) + 0.5 * T * T * u_fast
        omega = omega + T * u_fast
    assert fast.active_set_count.sum() >= 10
    assert slow.active_set_count.sum() == 0
    assert fast.fallback_count.sum() == slow.fallback_count.sum() == 0
    assert worst <= 1e-8


def test_command_interval_keeps_both_limits():
    from uwoc_ros.core.control.field_model import command_interval

    rate = np.linspace(-2.0, 2.0, 401)[:, None] * np.ones((1, 2))
    lo, hi = np.zeros_like(rate), np.zeros_like(rate)
    command_interval(rate, W_MAX, U_MAX, T, lo, hi)
    assert np.all(lo <= hi)
    assert np.all(np.abs(lo) <= U_MAX) and np.all(np.abs(hi) <= U_MAX)
    inside = np.abs(rate) <= W_MAX + T * U_MAX
    for bound in (lo, hi):
        assert np.all((np.abs(rate + T * bound) <= W_MAX + 1e-12)[inside])
    beyond = rate > W_MAX + T * U_MAX
    assert np.all(lo[beyond] == -U_MAX[1]) and np.all(hi[beyond] == -U_MAX[1])


def test_unreachable_rate_falls_back_to_the_push_back():
    """An estimated gimbal rate beyond ω_max + T u_max: the QP is infeasible; the command is
    the full push back, flagged and counted."""
    mpc = make_field_controller('mpc', SETTINGS, 1)
    rate = W_MAX + T * U_MAX + 0.1
    out = mpc.compute(np.zeros((1, 2)), rate[None, :], np.zeros((1, 2)), np.array([CONE_RAD]))
    assert out.status == ['fallback:rate_unreachable']
    assert np.array_equal(out.command[0], -U_MAX)
    assert mpc.fallback_count.tolist() == [1] and mpc.solve_count.tolist() == [0]
