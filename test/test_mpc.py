"""Tracking MPC (eq. 37): checked against an exact solver, in closed loop and under faults.

The reference (test/mpc_reference.py) is the same problem written independently in cvxpy
and solved by Clarabel (interior point, test-only dependency): once with the same inner
polygon as the OSQP problem (the solver's accuracy) and once with the exact quadratic disc
V(x̃) ≤ ρ of 37f (the polygon's error). When the exact-disc solution stays inside the disc of
radius √(2ρ)·cos(π/M) inscribed in the polygon, it is feasible for the polygon problem, whose
feasible set lies inside the disc problem's, so both have the same solution: there the
agreement is a proof, not a tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwoc_ros.core.control import mpc_qp, mpc_shortcut
from uwoc_ros.core.control.controllers import lqr_gain, make_controller
from uwoc_ros.core.control.mpc_settings import MPC_SPEC_BY_KEY, mpc_settings
from uwoc_ros.core.control.osqp_conventions import OSQP_INFINITY, OSQP_SOLVED
from uwoc_ros.core.schema import scenario_from_params
from uwoc_ros.core.scoring import convergence_steps, step_response
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.world.link import minimum_voltage_v
from uwoc_ros.params import load_scenario

cp = pytest.importorskip('cvxpy')
mpc = pytest.importorskip('uwoc_ros.core.control.mpc')
from mpc_reference import A_PLANT, B_PLANT, Reference  # noqa: E402  (test/mpc_reference.py)

U0_TOLERANCE = 1e-4          # OSQP vs the exact solver, same problem (rad/step²)
LQR_TOLERANCE = 1e-6         # every constraint off: u0 = −K x̃
SEEDS = list(range(20))


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


def random_states(count, seed):
    rng = np.random.default_rng(seed)
    states = []
    for index in range(count):
        r2 = (0.0, 5.0)[index % 2]
        x1 = 5.0 if index % 5 else 0.9          # 0.9 V < Vmin = 1 V: the box collapses
        x_dev = np.array([rng.uniform(-6.0, 6.0), rng.uniform(-3.0, 3.0)])
        if index % 3 == 0:                      # near the set-point: inside every constraint
            x_dev *= 0.1
        states.append((x1, x_dev, r2))
    return states


def mpc_u0(controller, x1, x_dev, r2):
    controller.reset()
    estimate = np.array([[x1, x_dev[0] + r2, x_dev[1]]])
    out = controller.compute(estimate, np.array([[r2, 0.0]]))
    assert out.status == ['ok'], out.status
    return float(out.raw[0]), out.diagnostics


CONFIGS = {
    'default': {},
    'no_ber_box': {'ber_box': False},
    'ber_soft_outside': {'ber_when_outside': 'soft', 'region': False},
    'contraction_lqr': {'contraction': True},
}


@pytest.mark.parametrize('name', sorted(CONFIGS))
def test_u0_matches_exact_solver(scenario, name):
    controller = mpc.MpcController(scenario, 1, overrides=CONFIGS[name])
    settings = controller.settings
    polygon = Reference(scenario, settings, disc=False)
    disc = Reference(scenario, settings, disc=True) if settings.region else None
    worst_same, worst_inactive, inactive = 0.0, 0.0, 0
    for x1, x_dev, r2 in random_states(50, seed=len(name)):
        u0, _ = mpc_u0(controller, x1, x_dev, r2)
        worst_same = max(worst_same, abs(u0 - polygon.solve(x1, x_dev, r2)))
        if disc is not None:
            u_disc = disc.solve(x1, x_dev, r2)
            if disc.disc_inactive():
                inactive += 1
                worst_inactive = max(worst_inactive, abs(u0 - u_disc))
    assert worst_same <= U0_TOLERANCE, worst_same
    assert worst_inactive <= U0_TOLERANCE, worst_inactive
    if disc is not None:
        assert inactive >= 10


def test_polygon_error_when_the_disc_is_active(scenario):
    """Where the exact disc binds or its slack is active, the polygon's error is ~1/M.

    Measured on 80 states: 0.096 (M = 16), 0.045 (32), 0.024 (64) rad/step², all with the
    region slack active (far outside Ω_ρ); the gauge of the M-gon tilts the penalty's gradient
    by up to π/M, a first-order effect. Bound asserted: 2/M.
    """
    controller = mpc.MpcController(scenario, 1, overrides={'ber_box': False})
    disc = Reference(scenario, controller.settings, disc=True)
    errors = []
    for x1, x_dev, r2 in random_states(40, seed=7):
        u0, _ = mpc_u0(controller, x1, x_dev, r2)
        u_disc = disc.solve(x1, x_dev, r2)
        if not disc.disc_inactive():
            errors.append(abs(u0 - u_disc))
    assert errors
    assert max(errors) <= 2.0 / controller.settings.region_facets, max(errors)


def test_slack_zero_whenever_the_hard_problem_is_feasible(scenario):
    controller = mpc.MpcController(scenario, 1, overrides={'ber_box': False})
    settings = controller.settings
    N = settings.horizon
    x = cp.Variable((N + 1, 2))
    u = cp.Variable(N)
    x0 = cp.Parameter(2)
    angles = 2.0 * math.pi * np.arange(settings.region_facets) / settings.region_facets
    normals = np.column_stack([np.cos(angles), np.sin(angles)])
    radius = math.sqrt(2.0 * settings.region_rho) * math.cos(math.pi / settings.region_facets)
    hard = cp.Problem(cp.Minimize(0), [
        x[0] == x0, x[1:] == x[:-1] @ A_PLANT.T + cp.reshape(u, (N, 1), order='C') @ B_PLANT[None],
        cp.abs(u) <= scenario.controller.u_max, x[1:] @ normals.T <= radius - 0.05])
    checked = 0
    for _, x_dev, _ in random_states(40, seed=3):
        x0.value = x_dev
        hard.solve(solver=cp.CLARABEL)
        if hard.status != 'optimal':
            continue
        checked += 1
        _, diagnostics = mpc_u0(controller, 5.0, x_dev, 0.0)
        assert diagnostics['slack'][0] <= 1e-6, (x_dev, diagnostics)
    assert checked >= 10


def test_every_constraint_off_is_lqr(scenario):
    off = {'input_bound': False, 'ber_box': False, 'region': False, 'contraction': False}
    controller = mpc.MpcController(scenario, 1, overrides=off)
    K, _ = lqr_gain(scenario.controller.lqr.q_diag, scenario.controller.lqr.r)
    rng = np.random.default_rng(11)
    for _ in range(50):
        x_dev = rng.uniform(-8.0, 8.0, 2)
        u0, _ = mpc_u0(controller, 5.0, x_dev, 0.0)
        assert abs(u0 - float(-(K[0] @ x_dev))) <= LQR_TOLERANCE


def test_terminal_cost_off_differs_from_lqr(scenario):
    off = {'input_bound': False, 'ber_box': False, 'region': False, 'terminal_cost': False,
           'horizon': 3}
    controller = mpc.MpcController(scenario, 1, overrides=off)
    K, _ = lqr_gain(scenario.controller.lqr.q_diag, scenario.controller.lqr.r)
    u0, _ = mpc_u0(controller, 5.0, np.array([2.0, 3.0]), 0.0)
    assert abs(u0 - float(-(K[0] @ [2.0, 3.0]))) > 1e-3


def _tracking_rmse(result):
    error = result.estimate[:, :-1, 1] - result.setpoint_rad[None, :-1]
    return float(np.mean(np.sqrt(np.mean(error ** 2, axis=1))))


def test_closed_loop_from_the_paper_start(scenario):
    steps = 1200
    result = simulate(scenario, 'mpc', seeds=SEEDS, steps=steps)
    clipped = simulate(scenario.with_overrides(**{'controller.clip_to_u_max': True}), 'lqr',
                       seeds=SEEDS, steps=steps)
    assert np.all(np.isfinite(result.command))
    assert np.max(np.abs(result.raw_command)) <= scenario.controller.u_max
    assert not result.violated.any()
    assert result.status_counts == {'ok': len(SEEDS) * steps}
    for row in range(len(SEEDS)):
        for column in (1, 2):
            settle = convergence_steps(result.estimate[row, :, column], 0.0)
            assert settle is not None and settle < 20, (row, column, settle)
    assert _tracking_rmse(result) <= _tracking_rmse(clipped)


def test_setpoint_change_no_slower_than_lqr(scenario):
    changed = scenario.with_overrides(**{'setpoint.steps': [0, 600],
                                         'setpoint.values_rad': [0.0, 5.0]})
    seeds = SEEDS[:5]
    responses = {}
    for name in ('mpc', 'lqr'):
        result = simulate(changed, name, seeds=seeds, steps=700)
        rows = [step_response(result.estimate[i, :-1, 1], result.setpoint_rad[:-1],
                              changed.sample_period_s)[0] for i in range(len(seeds))]
        responses[name] = (np.mean([r['settling_steps'] for r in rows]),
                           np.mean([r['overshoot'] for r in rows]), result)
    mpc_settle, mpc_overshoot, mpc_result = responses['mpc']
    lqr_settle, lqr_overshoot, _ = responses['lqr']
    assert mpc_settle <= lqr_settle
    assert mpc_overshoot <= lqr_overshoot + 1e-3
    assert np.max(np.abs(mpc_result.raw_command)) <= changed.controller.u_max


def test_batch_rows_are_independent(scenario):
    controller = make_controller('mpc', scenario, 3)
    estimate = np.array([[5.0, 2.0, 3.0], [5.0, 0.01, 0.0], [5.0, 2.0, 3.0]])
    out = controller.compute(estimate, np.zeros((3, 2)))
    assert out.status == ['ok'] * 3
    assert out.raw[0] == pytest.approx(out.raw[2], abs=1e-9)
    assert out.diagnostics['warm_start'][1] == 'unconstrained'
    assert set(out.diagnostics) >= {'solve_time_s', 'iterations', 'solver_status', 'active',
                                    'slack', 'fallback_count'}


@pytest.mark.parametrize('kind', ['max_iter', 'nonfinite'])
def test_injected_failure_falls_back_to_h(scenario, kind):
    controller = mpc.MpcController(scenario, 1)
    estimate = np.array([[5.0, 2.0, 3.0]])
    controller.inject_failure(1, kind)
    out = controller.compute(estimate, np.zeros((1, 2)))
    assert out.status[0] == f'fallback:{"max_iter" if kind == "max_iter" else "nonfinite"}'
    assert controller.fallback_count[0] == 1
    assert abs(out.raw[0]) <= scenario.controller.u_max and np.isfinite(out.raw[0])
    assert out.raw[0] == pytest.approx(-1.5)          # saturated LQR at x̂0
    again = controller.compute(estimate, np.zeros((1, 2)))
    assert again.status == ['ok']


def test_periodic_failure_parameter_in_closed_loop(scenario):
    faulty = scenario.with_overrides(**{'controller.mpc.inject_failure_every': 7})
    result = simulate(faulty, 'mpc', steps=70)
    assert result.status_counts.get('fallback:max_iter') == 10
    assert np.max(np.abs(result.command)) <= scenario.controller.u_max
    assert np.all(np.isfinite(result.command))


def test_nonfinite_estimate_gives_zero(scenario):
    controller = mpc.MpcController(scenario, 1)
    out = controller.compute(np.array([[5.0, np.nan, 0.0]]), np.zeros((1, 2)))
    assert out.status == ['nonfinite_input'] and out.command[0] == 0.0


def test_parameters_are_validated(scenario):
    with pytest.raises(ValueError, match='controller.mpc.horizon'):
        mpc_settings(scenario, {'horizon': 0})
    with pytest.raises(ValueError, match='controller.mpc.horizn'):
        mpc_settings(scenario, {'horizn': 10})
    with pytest.raises(ValueError, match='controller.mpc.lyapunov_controller'):
        mpc_settings(scenario, {'lyapunov_controller': 'pid'})
    settings = mpc_settings(scenario)
    assert settings.q_diag == scenario.controller.lqr.q_diag
    assert settings.r == scenario.controller.lqr.r
    assert set(scenario.controller.mpc_params) <= set(MPC_SPEC_BY_KEY)
    # the numbers live in config/paper.yaml only: without one the MPC says which
    params = {k: v for k, v in scenario.params.items() if k != 'controller.mpc.horizon'}
    with pytest.raises(ValueError, match=r'missing parameter\(s\) controller.mpc.horizon'):
        mpc_settings(scenario_from_params(params))


def test_ber_box_branch():
    a = math.acos(1.0 / 5.0)
    assert mpc_qp.ber_box_rad(5.0, 1.0, 0.0) == pytest.approx((-a, a))
    assert mpc_qp.ber_box_rad(5.0, 1.0, 5.0) == pytest.approx((2 * math.pi - a, 2 * math.pi + a))
    assert mpc_qp.ber_box_rad(0.5, 1.0, 0.0) == (0.0, 0.0)
    assert mpc_qp.ber_box_rad(5.0, 0.0, 0.0) == (-math.inf, math.inf)


def test_reset_clears_the_warm_start(scenario):
    controller = mpc.MpcController(scenario, 1)
    estimate = np.array([[5.0, 2.0, 3.0]])
    controller.compute(estimate, np.zeros((1, 2)))
    assert controller.last_solution[0] is not None
    controller.reset()
    assert controller.last_solution[0] is None
    out = controller.compute(estimate, np.zeros((1, 2)))
    assert out.diagnostics['warm_start'] == ['lqr_rollout']


def test_pi_lyapunov_controller_is_slower(scenario):
    """h = pi in 37g caps the first move at the PI's (NOTES item 4)."""
    controller = mpc.MpcController(scenario, 1, overrides={'contraction': True,
                                                            'lyapunov_controller': 'pi'})
    out = controller.compute(np.array([[5.0, 0.0, 0.0]]), np.array([[5.0, 0.0]]))
    kp, ki = np.asarray(scenario.controller.pid.kp), np.asarray(scenario.controller.pid.ki)
    x_dev = np.array([-5.0, 0.0])
    h = -(x_dev @ kp + (x_dev * scenario.sample_period_s) @ ki)
    assert out.raw[0] == pytest.approx(h, abs=1e-6)
    assert out.diagnostics['active'][0] == ('contraction',) or 'contraction' in \
        out.diagnostics['active'][0]


def test_ber_box_holds_against_a_setpoint_beyond_it(scenario):
    """Set-point 1.5 rad > arccos(Vmin/x1) = 1.37 rad: the MPC stops at the box, LQR does not."""
    beyond = scenario.with_overrides(**{'setpoint.steps': [0, 100],
                                        'setpoint.values_rad': [0.0, 1.5]})
    edge = math.acos(minimum_voltage_v(scenario.link) / scenario.plant.initial_state[0])
    held = simulate(beyond, 'mpc', seeds=SEEDS[:3], steps=250)
    free = simulate(beyond, 'lqr', seeds=SEEDS[:3], steps=250)
    assert np.mean(held.estimate[:, -50:, 1]) == pytest.approx(edge, abs=0.01)
    assert np.mean(free.estimate[:, -50:, 1]) == pytest.approx(1.5, abs=0.01)


def test_deterministic_and_batch_rows_equal_single_runs(scenario):
    """Fixed rho-adaptation interval, one OSQP problem per row: reruns and rows reproduce."""
    changed = scenario.with_overrides(**{'setpoint.steps': [0, 60],
                                         'setpoint.values_rad': [0.0, 5.0]})
    batch = simulate(changed, 'mpc', seeds=[0, 1, 2], steps=100)
    again = simulate(changed, 'mpc', seeds=[0, 1, 2], steps=100)
    single = simulate(changed, 'mpc', seeds=[1], steps=100)
    assert np.array_equal(batch.command, again.command)
    assert np.array_equal(batch.command[1], single.command[0])


# -- the exact shortcut (issue 17) ------------------------------------------------------------

SHORTCUT_TOLERANCE = 1e-9    # shortcut vs OSQP's certificate of the same point (round-off)
SHORTCUT_CONFIGS = {
    'default': ({}, 1000),
    'contraction_lqr': ({'contraction': True}, 300),
    'ber_soft_outside': ({'ber_when_outside': 'soft'}, 300),
    'slacks_max': ({'ber_slack': 'max', 'region_slack': 'max'}, 300),
    'no_input_bound': ({'input_bound': False}, 300),
}


def state_sequence(count, seed):
    """(x̂, r) pairs as a controller meets them: runs of nearby states around a set-point that
    changes now and then (the BER box released until x̂2 enters it), near and far from it."""
    rng = np.random.default_rng(seed)
    setpoints = (0.0, 5.0, -3.0, 2.0 * math.pi + 0.3, 1.2)
    r2, x_dev, steps = 0.0, np.zeros(2), []
    for index in range(count):
        if index % 25 == 0:                     # a set-point change or a jump of the state
            r2 = float(rng.choice(setpoints)) if rng.random() < 0.5 else r2
            scale = rng.choice([0.05, 0.5, 2.0, 6.0])
            x_dev = rng.uniform(-1.0, 1.0, 2) * scale
        else:                                   # the loop closing in, plus noise
            x_dev = 0.8 * x_dev + rng.normal(0.0, 0.02 + 0.05 * (index % 7 == 0), 2)
        x1 = (5.0, 0.9, rng.uniform(1.2, 6.0))[index % 3]
        steps.append((np.array([[x1, x_dev[0] + r2, x_dev[1]]]), np.array([[r2, 0.0]])))
    return steps


@pytest.mark.parametrize('name', sorted(SHORTCUT_CONFIGS))
def test_shortcut_gives_the_solvers_u0(scenario, name):
    """With and without the shortcut, along the same sequence of states (warm starts, box
    release and set-point changes carried over): u0 equal to 1e-9, the same statuses, the
    shortcut taken where the plan is feasible and nowhere else."""
    overrides, count = SHORTCUT_CONFIGS[name]
    fast = mpc.MpcController(scenario, 1, overrides={**overrides, 'shortcut': True})
    full = mpc.MpcController(scenario, 1, overrides={**overrides, 'shortcut': False})
    worst, shortcuts, released, solved = 0.0, 0, 0, 0
    for estimate, setpoint in state_sequence(count, seed=len(name)):
        u_fast = fast.compute(estimate, setpoint).raw[0]
        fast_figures = fast.diagnostics()
        u_full = full.compute(estimate, setpoint).raw[0]
        full_figures = full.diagnostics()
        assert fast.output.status == full.output.status == ['ok']
        worst = max(worst, abs(u_fast - u_full))
        if fast_figures['shortcut'][0]:
            shortcuts += 1
            released += fast_figures['ber_released'][0]
            assert full_figures['warm_start'] == ['unconstrained']      # OSQP: 1 iteration
            assert fast_figures['iterations'] == [0]
            assert fast_figures['solver_status'] == ['shortcut']
        else:
            solved += 1
            assert full_figures['warm_start'] == fast_figures['warm_start']
            assert u_fast == u_full                   # the same OSQP solve, bit for bit
    assert worst <= SHORTCUT_TOLERANCE, worst
    assert fast.shortcut_count[0] == shortcuts and full.shortcut_count[0] == 0
    assert fast.solve_count[0] == full.solve_count[0] == count
    assert shortcuts >= count // 5 and solved >= count // 10, (shortcuts, solved)
    if name == 'default':
        assert released >= 20           # shortcuts with the box released after a change


def test_shortcut_closed_loop_equals_the_solver(scenario):
    """The paper run and a set-point change 0 → 5: the same commands with and without it."""
    changed = scenario.with_overrides(**{'setpoint.steps': [0, 600],
                                         'setpoint.values_rad': [0.0, 5.0]})
    for scn, steps in ((scenario, 1200), (changed, 800)):
        off = scn.with_overrides(**{'controller.mpc.shortcut': False})
        fast = mpc.MpcController(scn, 2)
        full = mpc.MpcController(off, 2)
        with_it = simulate(scn, fast, seeds=[0, 1], steps=steps)
        without = simulate(off, full, seeds=[0, 1], steps=steps)
        assert np.max(np.abs(with_it.command - without.command)) <= SHORTCUT_TOLERANCE
        assert with_it.status_counts == without.status_counts == {'ok': 2 * steps}
        assert np.all(fast.shortcut_count >= 0.9 * steps) and not full.shortcut_count.any()


def full_plan_check(controller, x_dev, bounds):
    """Every inequality row of the QP at the plan z = G x̃0 (no reduction): max violation."""
    controller._write_bounds(0, (float(x_dev[0]), float(x_dev[1])), bounds)
    rows = controller._rows_ineq
    AG = controller.layout.A[rows] @ controller._G
    live = np.any(AG != 0.0, axis=1)        # the slack rows, 0 ≤ s = 0, hold whatever x̃0
    ax = (AG @ x_dev)[live]
    low, high = controller._l[0, rows][live], controller._u[0, rows][live]
    low = np.where(low <= -OSQP_INFINITY, -np.inf, low)
    high = np.where(high >= OSQP_INFINITY, np.inf, high)
    return float(max(np.max(low - ax), np.max(ax - high)))


@pytest.mark.parametrize('overrides', [{}, {'contraction': True}, {'ber_slack': 'max'},
                                       {'region_slack': 'max', 'region_facets': 32},
                                       {'region': False}, {'input_bound': False},
                                       {'ber_box': False}, {'horizon': 5}])
def test_plan_check_equals_every_row(scenario, overrides):
    """The reduced check (hull vertices, disc tests) decides as all 630 rows do."""
    controller = mpc.MpcController(scenario, 1, overrides=overrides)
    check = controller.plan_check
    rng = np.random.default_rng(5)
    agree, feasible = 0, 0
    for _ in range(3000):
        x_dev = rng.uniform(-1.0, 1.0, 2) * rng.choice([0.05, 0.5, 2.0, 5.0])
        u_lo, u_hi = -controller._input_bound, controller._input_bound
        if rng.random() < 0.3:
            u_lo, u_hi = max(u_lo, rng.uniform(-2.0, 0.0)), min(u_hi, rng.uniform(0.0, 2.0))
        centre = rng.uniform(-1.0, 1.0)
        half = rng.choice([rng.uniform(0.0, 2.0), mpc_qp.RELEASED_BOUND])
        bounds = (u_lo, u_hi, centre - half, centre + half)
        violation = full_plan_check(controller, x_dev, bounds)
        if abs(violation) < 1e-7:
            continue                             # on the boundary, within round-off
        ok, u_plan = check.feasible(float(x_dev[0]), float(x_dev[1]), *bounds)
        assert ok == (violation <= mpc_shortcut.FEASIBILITY_TOLERANCE), (x_dev, bounds, violation)
        assert u_plan == pytest.approx(float(controller._G[controller.layout.n_x] @ x_dev),
                                       abs=1e-12)
        agree += 1
        feasible += ok
    assert agree >= 2900 and 300 <= feasible <= agree - 300, (agree, feasible)
    assert check.rows_kept <= 80 < check.rows_total or check.rows_total <= 80


def test_osqp_conventions_match_the_installed_osqp():
    """The constants both MPCs take from OSQP (core/control/osqp_conventions.py) are osqp's."""
    osqp = pytest.importorskip('osqp')
    assert osqp.constant('OSQP_INFTY') == OSQP_INFINITY
    assert osqp.constant('OSQP_SOLVED') == OSQP_SOLVED


def test_hull_vertices():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5],
                       [0.5, 0.0], [0.2, 0.7], [1.0, 1.0]])
    assert sorted(mpc_shortcut.hull_vertices(square).tolist()) == [0, 1, 2, 3] or \
        sorted(mpc_shortcut.hull_vertices(square).tolist()) == [0, 1, 3, 7]
    line = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    assert sorted(mpc_shortcut.hull_vertices(line).tolist()) == [0, 2]
    rng = np.random.default_rng(0)
    points = rng.normal(size=(200, 2))
    vertices = points[mpc_shortcut.hull_vertices(points)]
    for direction in rng.normal(size=(50, 2)):
        assert np.max(points @ direction) == pytest.approx(np.max(vertices @ direction))
    with pytest.raises(ValueError, match='shape'):
        mpc_shortcut.hull_vertices(np.zeros((3, 3)))


def test_shortcut_diagnostics_and_parameter(scenario):
    controller = mpc.MpcController(scenario, 1)
    assert controller.settings.shortcut is True
    estimate, setpoint = np.array([[5.0, 0.01, 0.0]]), np.zeros((1, 2))
    for step in range(1, 4):
        out = controller.compute(estimate, setpoint)
        figures = controller.diagnostics()
        assert out.status == ['ok'] and figures['shortcut'] == [True]
        assert figures['shortcut_count'] == [step] and figures['iterations'] == [0]
        assert figures['warm_start'] == ['unconstrained'] and figures['active'] == [()]
    K, _ = lqr_gain(scenario.controller.lqr.q_diag, scenario.controller.lqr.r)
    assert out.raw[0] == pytest.approx(float(-(K[0] @ [0.01, 0.0])), abs=1e-12)
    far = controller.compute(np.array([[5.0, 2.0, 3.0]]), setpoint)      # input bound active
    assert far.raw[0] == pytest.approx(-1.5) and controller.diagnostics()['shortcut'] == [False]
    off = simulate(scenario.with_overrides(**{'controller.mpc.shortcut': False}), 'mpc',
                   steps=20, keep_diagnostics=True)
    assert not any(d['shortcut'][0] for d in off.diagnostics)
    assert off.diagnostics[-1]['shortcut_count'] == [0]
