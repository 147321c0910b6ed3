"""Core closed loop: EKF, controllers, simulator and scoring (no ROS graph)."""

import numpy as np
import pytest

from uwoc_ros.core.control.controllers import Controller, lqr_gain, make_controller
from uwoc_ros.core.estimation import scanning_ekf as ekf_mod
from uwoc_ros.core.scoring import (
    longest_run,
    overshoot_fraction,
    rmse,
    score_run,
    settling_step,
    step_response,
)
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.world.paper_plant import A_MATRIX, B_VECTOR
from uwoc_ros.params import load_scenario


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


def test_lqr_gain_from_dare_is_table_one():
    K, X = lqr_gain((30.0, 1.0), 1000.0)
    np.testing.assert_allclose(K[0].round(4), [0.1287, 0.5764], atol=0)
    assert np.all(np.linalg.eigvalsh(X) > 0)


def test_ekf_equals_filterpy(scenario):
    from filterpy.kalman import ExtendedKalmanFilter

    est = scenario.estimator
    rng = np.random.default_rng(3)
    ours = ekf_mod.ScanningEkf(est)
    ref = ExtendedKalmanFilter(dim_x=3, dim_z=2)
    ref.x = np.array(est.initial_estimate, dtype=float)
    ref.P = np.diag(est.initial_covariance_diag)
    ref.F, ref.B = A_MATRIX, B_VECTOR.reshape(3, 1)
    ref.Q, ref.R = np.diag(est.process_noise_cov_diag), np.diag(est.measurement_noise_cov_diag)

    def jacobian(x, u, psi, psi_prev):
        return ekf_mod.stacked_measurement(x[None], np.array([u]), np.array([psi]),
                                           np.array([psi_prev]))[1][0]

    def hx(x, u, psi, psi_prev):
        return ekf_mod.stacked_measurement(x[None], np.array([u]), np.array([psi]),
                                           np.array([psi_prev]))[0][0]

    vd_prev, psi_prev = 4.2, -2.0
    ours.first_sample(vd_prev, psi_prev)
    for _ in range(200):
        u, vd, psi = rng.normal(0, 0.5), rng.normal(3.0, 1.5), rng.choice([-2.0, 0.0, 4.0])
        ours.step(u, vd, psi)
        ref.predict(u=np.array([u]))
        ref.update(np.array([vd, vd_prev]), jacobian, hx, args=(u, psi, psi_prev),
                   hx_args=(u, psi, psi_prev))
        vd_prev, psi_prev = vd, psi
        np.testing.assert_allclose(ours.x[0], ref.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours.P[0], ref.P, rtol=0, atol=1e-9)


def test_ekf_locks_from_paper_start(scenario):
    result = simulate(scenario, 'lqr', seeds=range(5), steps=300)
    error = np.abs(result.estimate[:, 50:, :] - result.truth[:, 50:, :])
    assert error[..., 1].max() < 0.1 and error[..., 2].max() < 0.1
    assert np.abs(result.estimate[:, -1, 1:]).max() < 0.1


def test_first_commands_and_violations(scenario):
    first = {name: simulate(scenario, name, steps=5).raw_command[0] for name in
             ('lqr', 'pid', 'p')}
    assert abs(first['lqr'][0]) == pytest.approx(1.99, abs=0.005)
    assert abs(first['p'][0]) == pytest.approx(1.40, abs=0.005)
    # the PID's integral/derivative over Δ push its second command to ≈ 1.73 (NOTES item 8)
    assert np.abs(first['pid'][:3]).max() == pytest.approx(1.72, abs=0.015)
    u_max = scenario.controller.u_max
    assert abs(first['lqr'][0]) > u_max and np.abs(first['pid']).max() > u_max
    assert np.abs(simulate(scenario, 'p').raw_command).max() <= u_max


def test_lqr_reference_rmse_over_100_seeds(scenario):
    result = simulate(scenario, 'lqr', seeds=range(100))
    rows = [score_run(estimate=result.estimate[s], setpoint_rad=result.setpoint_rad,
                      command=result.command[s], sample_period_s=0.1, u_max=1.5)
            for s in range(100)]
    x2 = np.mean([row['tracking_rmse_x2'] for row in rows])
    x3 = np.mean([row['tracking_rmse_x3'] for row in rows])
    assert x2 == pytest.approx(0.353, abs=0.01)
    assert x3 == pytest.approx(0.113, abs=0.01)


def test_batch_equals_single_run(scenario):
    batch = simulate(scenario, 'pid', seeds=[1, 3, 5], steps=100)
    single = simulate(scenario, 'pid', seeds=[3], steps=100)
    # batched BLAS kernels may round differently in the last bits; the figures agree to 1e-9
    np.testing.assert_allclose(batch.estimate[1], single.estimate[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(batch.command[1], single.command[0], rtol=0, atol=1e-9)


def test_nonfinite_measurements_rejected_and_counted(scenario):
    bad_steps = {10: np.nan, 11: np.inf, 40: -np.inf, 41: np.nan, 42: np.nan}

    def fault(k, vd):
        return np.full_like(vd, bad_steps[k]) if k in bad_steps else vd

    result = simulate(scenario, 'lqr', steps=120, vd_fault=fault)
    assert result.ekf_rejections[0] == len(bad_steps)
    # 11, 41, 42 have no usable row (this and the previous sample bad): predict-only;
    # 10, 12, 40 and 43 keep one row of the stacked measurement
    assert result.ekf_predict_only[0] == 3
    assert np.all(np.isfinite(result.estimate)) and np.all(np.isfinite(result.command))
    trace = np.trace(result.covariance[0], axis1=1, axis2=2)
    assert trace[42] > trace[40] > trace[39]
    for P in result.covariance[0]:
        np.testing.assert_allclose(P, P.T, atol=1e-12)
        assert np.linalg.eigvalsh(P).min() > 0


def test_nonfinite_estimate_gives_zero_command(scenario):
    ctrl = make_controller('lqr', scenario)
    out = ctrl.compute(np.array([[np.nan, 1.0, 0.0]]), np.zeros((1, 2)))
    assert out.command[0] == 0.0 and out.status == ['nonfinite_input']


def test_clipping_flags_and_antiwindup(scenario):
    clipped = scenario.with_overrides(**{'controller.clip_to_u_max': True})
    result = simulate(clipped, 'pid', steps=50)
    assert np.abs(result.command).max() <= 1.5
    assert result.clipped[0, :3].any() and np.array_equal(result.clipped, result.violated)
    free = simulate(scenario, 'pid', steps=50)
    assert not free.clipped.any() and free.violated.any()


def test_pid_reset_is_bumpless(scenario):
    pid = make_controller('pid', scenario)
    estimate, setpoint = np.array([[5.0, 0.3, -0.1]]), np.array([[0.0, 0.0]])
    pid.reset(estimate, setpoint, last_command=np.array([0.42]))
    assert pid.compute(estimate, setpoint).command[0] == pytest.approx(0.42, abs=1e-12)


@pytest.mark.parametrize('name', ['lqr', 'p'])
def test_static_gain_switch_is_bumpless(scenario, name):
    ctrl = make_controller(name, scenario)
    estimate, setpoint = np.array([[5.0, 0.3, -0.1]]), np.array([[0.0, 0.0]])
    law = ctrl.compute(estimate, setpoint).command[0]
    ctrl.reset(estimate, setpoint, last_command=np.array([law + 0.5]))
    first = ctrl.compute(estimate, setpoint).command[0]
    assert first == pytest.approx(law + 0.5, abs=1e-12)
    tau = scenario.controller.switch_transfer_steps
    for _ in range(int(5 * tau)):
        later = ctrl.compute(estimate, setpoint).command[0]
    assert abs(later - law) < 0.5 * np.exp(-4.0)
    off = make_controller(name, scenario.with_overrides(
        **{'controller.switch_transfer_steps': 0.0}))
    off.reset(estimate, setpoint, last_command=np.array([law + 0.5]))
    assert off.compute(estimate, setpoint).command[0] == pytest.approx(law, abs=1e-12)


def test_unknown_controller_lists_known(scenario):
    with pytest.raises(ValueError, match='known: mpc, lqr, pid, p'):
        make_controller('foo', scenario)


def test_setpoint_change_tracked(scenario):
    change = scenario.with_overrides(**{'setpoint.steps': [0, 600],
                                        'setpoint.values_rad': [0.0, 5.0]})
    result = simulate(change, 'lqr')
    assert abs(result.estimate[0, 1199, 1] - 5.0) < 0.1
    response = step_response(result.estimate[0, :1200, 1], result.setpoint_rad[:1200], 0.1)
    assert len(response) == 1 and 0 < response[0]['settling_time_s'] < 10


def test_scoring_known_answers():
    assert rmse(np.full((10, 2), 0.5), 0.0).tolist() == [0.5, 0.5]
    assert rmse(np.arange(10.0)[:, None], 0.0, window=(2, 4))[0] == pytest.approx(
        np.sqrt((4 + 9) / 2))
    signal = np.array([0, 2, 6, 5.5, 5.1, 5.0, 5.0])
    assert settling_step(signal, 5.0, 0.25, 0) == 4
    assert settling_step(np.array([0.0, 1.0]), 5.0, 0.1) is None
    assert overshoot_fraction(signal, 0.0, 5.0) == pytest.approx(0.2)
    assert longest_run([0, 1, 1, 0, 1, 1, 1, 0]) == 3 and longest_run([0, 0]) == 0
    scores = score_run(estimate=np.zeros((4, 3)), setpoint_rad=np.zeros(4),
                       command=np.array([2.0, -1.0, 0.0, 0.0]), sample_period_s=0.1,
                       u_max=1.5, vd=np.array([2.0, 0.5, 0.5, 2.0]), vmin_v=1.0)
    assert scores['u_violations'] == 1 and scores['control_energy'] == 5.0
    assert scores['ber_met_fraction'] == 0.5 and scores['longest_outage_s'] == pytest.approx(0.2)


@pytest.mark.parametrize('name', ['mpc', 'pid', 'lqr', 'p'])
def test_controller_state_restores_a_restarted_controller(scenario, name):
    """state() → JSON → restore() on a new instance: the next commands equal those of the
    controller that ran on (a restarted node continues); a fresh PID does not."""
    import json

    run = simulate(scenario, 'lqr', steps=200)
    estimate = run.estimate[0]
    setpoint = np.column_stack([run.setpoint_rad, np.zeros_like(run.setpoint_rad)])
    wobble = 0.02 * np.sin(np.arange(200))[:, None]
    ran = make_controller(name, scenario)
    ran.reset(estimate[:1], setpoint[:1], [0.3])          # a bumpless start: a transfer offset
    for k in range(100):
        ran.compute(estimate[k:k + 1] + wobble[k], setpoint[k:k + 1])
    saved = json.loads(json.dumps(ran.state()))
    expected = [ran.compute(estimate[k:k + 1], setpoint[k:k + 1]).command[0]
                for k in range(100, 150)]
    restarted = make_controller(name, scenario)
    restarted.reset()
    restarted.restore(saved)
    got = [restarted.compute(estimate[k:k + 1], setpoint[k:k + 1]).command[0]
           for k in range(100, 150)]
    assert np.max(np.abs(np.subtract(got, expected))) <= 1e-9
    if name == 'pid':
        fresh = make_controller(name, scenario)
        fresh.reset()
        cold = [fresh.compute(estimate[k:k + 1], setpoint[k:k + 1]).command[0]
                for k in range(100, 150)]
        assert np.max(np.abs(np.subtract(cold, expected))) > 0.1


def test_controller_state_mismatch_is_refused(scenario):
    pid = make_controller('pid', scenario)
    pid.reset()
    state = pid.state()
    with pytest.raises(ValueError, match="state of controller 'pid'"):
        make_controller('lqr', scenario).restore(state)
    with pytest.raises(ValueError, match='batch'):
        make_controller('pid', scenario, batch=2).restore(state)
    broken = dict(state, values={'integral': state['values']['integral']})
    with pytest.raises(ValueError, match='lacks previous_error'):
        make_controller('pid', scenario).restore(broken)
    wrong = dict(state, values=dict(state['values'], integral={
        'array': [[0.0, 0.0, 0.0]], 'dtype': 'float64'}))
    other = make_controller('pid', scenario)
    other.reset()
    with pytest.raises(ValueError, match='shape'):
        other.restore(wrong)


class _Mirror(Controller):
    """A law with only the batch form (the registry's contract for new controllers)."""

    name = 'mirror'

    def raw_command(self, estimate, setpoint, x_dev, raw):
        np.multiply(x_dev[:, 0], -0.5, out=raw)
        for row in np.flatnonzero(raw > 1.0):
            self.output.status[row] = 'far'


def _loop_inputs(steps, seed):
    """Estimates and set-points along a rough trajectory, with non-finite samples."""
    rng = np.random.default_rng(seed)
    estimate = np.column_stack([np.full(steps, 5.0), 4.0 * np.sin(np.arange(steps) / 5.0),
                                rng.normal(0.0, 3.0, steps)])
    setpoint = np.zeros((steps, 2))
    setpoint[steps // 2:, 0] = 1.0
    estimate[7, 1] = np.nan
    setpoint[11, 1] = np.inf
    return estimate, setpoint


@pytest.mark.parametrize('clip', [False, True])
@pytest.mark.parametrize('name', ['p', 'pid', 'lqr', 'mpc', 'mirror'])
def test_one_row_path_equals_the_batch_path(scenario, name, clip):
    """A controller of one row gives what each row of a batch gives (arrays), through its
    arrays (``compute``) and through floats (``compute_one``, the node's path): commands,
    flags and statuses, after a bumpless start and through non-finite inputs, with and
    without clipping (PID anti-windup)."""
    scn = scenario.with_overrides(**{'controller.clip_to_u_max': clip})

    def build(batch):
        return _Mirror(scn, batch) if name == 'mirror' else make_controller(name, scn, batch)

    steps = 60
    inputs = [_loop_inputs(steps, seed) for seed in range(3)]
    batch = build(3)
    singles = [build(1) for _ in inputs]
    floats = [build(1) for _ in inputs]
    start = np.array([[5.0, 1.0, 0.5]] * 3), np.zeros((3, 2)), np.array([0.3, -0.2, 0.1])
    batch.reset(*start)
    for row, (single, by_floats) in enumerate(zip(singles, floats)):
        single.reset(start[0][row:row + 1], start[1][row:row + 1], start[2][row:row + 1])
        by_floats.reset(start[0][row:row + 1], start[1][row:row + 1], start[2][row:row + 1])
    worst, clipped, statuses = 0.0, 0, set()
    for k in range(steps):
        estimate = np.array([e[k] for e, _ in inputs])
        setpoint = np.array([s[k] for _, s in inputs])
        out = batch.compute(estimate, setpoint)
        for row, single in enumerate(singles):
            one = single.compute(estimate[row:row + 1], setpoint[row:row + 1])
            worst = max(worst, abs(one.command[0] - out.command[row]),
                        abs(one.raw[0] - out.raw[row]))
            assert one.status[0] == out.status[row], (k, row)
            assert one.violated[0] == out.violated[row] and one.clipped[0] == out.clipped[row]
            command = floats[row].compute_one(*estimate[row].tolist(), *setpoint[row].tolist())
            again = floats[row].output
            assert type(command) is float and command == one.command[0], (k, row)
            assert again.raw[0] == one.raw[0] and again.command[0] == command
            assert again.status[0] == one.status[0] and again.violated[0] == one.violated[0]
            assert again.clipped[0] == one.clipped[0]
        clipped += int(out.clipped.sum())
        statuses.update(out.status)
    assert worst <= 1e-12
    assert statuses >= {'ok', 'nonfinite_input'}
    assert (clipped > 0) == clip or name == 'mpc'          # the MPC never asks beyond u_max
    if name == 'mirror':
        assert 'far' in statuses


def test_compute_output_is_preallocated_and_inputs_are_checked(scenario):
    lqr = make_controller('lqr', scenario)
    estimate, setpoint = np.array([[5.0, 0.3, -0.1]]), np.zeros((1, 2))
    first = lqr.compute(estimate, setpoint)
    command = first.command.copy()
    second = lqr.compute(estimate * 2.0, setpoint)
    assert second is first and second.command is first.command     # owned, overwritten
    assert second.command[0] == pytest.approx(2.0 * command[0])
    assert first.diagnostics == {}
    for bad in (np.array([5.0, 0.3, -0.1]), [[5.0, 0.3, -0.1]], np.zeros((2, 3))):
        with pytest.raises(ValueError, match=r'lqr controller \(batch 1\).*\(1, 3\)'):
            lqr.compute(bad, setpoint)
    with pytest.raises(ValueError, match='batch must be >= 1'):
        make_controller('pid', scenario, batch=0)
