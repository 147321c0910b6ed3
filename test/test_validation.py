"""Reliability rules without ROS: sample plausibility, scan phase, safe command, restart prior,
fault injection, re-acquisition time (uwoc_ros/core/safety.py, core/scoring.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwoc_ros.core.estimation.scanning_ekf import ScanningEkf
from uwoc_ros.core.safety import (
    REJECT_REASONS,
    FaultPlan,
    SampleLimits,
    ScanPhase,
    bearing_on_setpoint_branch,
    blind_restart_prior,
    check_command,
    check_sample,
    inject_vd,
    missing_command,
    positive_branch,
    restart_prior,
    safe_command,
    stale_command_stamp,
    untrusted_estimate,
)
from uwoc_ros.core.scoring import reacquire_steps
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.world.paper_plant import measure, scan_offsets_rad
from uwoc_ros.params import load_scenario

DT = 100_000_000
T0 = 1_000_000_000
OFFSETS = scan_offsets_rad(load_scenario().scan)


@pytest.mark.parametrize('vd, psi, stamp, last, reason', [
    (math.nan, OFFSETS[3], T0 + 3 * DT, T0 + 2 * DT, 'vd_nonfinite'),
    (math.inf, OFFSETS[3], T0 + 3 * DT, T0 + 2 * DT, 'vd_nonfinite'),
    (-math.inf, OFFSETS[3], T0 + 3 * DT, T0 + 2 * DT, 'vd_nonfinite'),
    (-50.0, OFFSETS[3], T0 + 3 * DT, T0 + 2 * DT, 'vd_negative'),
    (1e6, OFFSETS[3], T0 + 3 * DT, T0 + 2 * DT, 'vd_too_large'),
    (1.0, None, T0 + 3 * DT, T0 + 2 * DT, 'psi_missing'),
    (1.0, math.nan, T0 + 3 * DT, T0 + 2 * DT, 'psi_missing'),
    (1.0, OFFSETS[4], T0 + 3 * DT, T0 + 2 * DT, 'psi_mismatch'),
    (1.0, OFFSETS[3], T0 + 2 * DT, T0 + 2 * DT, 'stamp_duplicate'),
    (1.0, OFFSETS[3], T0 + 1 * DT, T0 + 2 * DT, 'stamp_out_of_order'),
    (1.0, OFFSETS[3], T0 + 3 * DT, T0 + 2 * DT, None),
    (-4.9, OFFSETS[3], T0 + 3 * DT, None, None),        # signed cos model: accepted
])
def test_check_sample_reasons(vd, psi, stamp, last, reason):
    """Each implausible sample is rejected with its own reason; plausible ones pass."""
    phase = ScanPhase(OFFSETS, DT, t0_ns=T0)
    assert check_sample(vd, psi, stamp, last, SampleLimits(), phase) == reason
    assert reason is None or reason in REJECT_REASONS


def test_scan_phase_learnt_without_t0():
    """Without t_0, the phase is learnt from accepted samples and then catches a wrong ψ."""
    phase = ScanPhase(OFFSETS, DT)
    start = T0 + 7 * DT
    assert phase.matches(start, OFFSETS[7])
    phase.accept(start, OFFSETS[7])
    assert len(phase.candidates) >= 1
    phase.accept(start + DT, OFFSETS[8])
    assert phase.candidates == {7}
    assert phase.matches(start + 5 * DT, OFFSETS[12])
    assert not phase.matches(start + 5 * DT, OFFSETS[13])
    assert phase.matches(start + 25 * DT, OFFSETS[12])   # cycles with the sequence length 20


def test_limits_are_validated():
    with pytest.raises(ValueError, match='vd_min_v'):
        SampleLimits(vd_min_v=1.0, vd_max_v=0.5)
    with pytest.raises(ValueError, match='dt_ns'):
        ScanPhase(OFFSETS, 0)


@pytest.mark.parametrize('x3, u_expected', [(0.3, -0.3), (-0.2, 0.2), (4.0, -1.5), (-9.0, 1.5),
                                            (math.nan, 0.0)])
def test_safe_command_damps_velocity_within_bounds(x3, u_expected):
    """u = −clip(x̂3, ±u_max): finite, within ±u_max; repeated, the velocity goes to 0."""
    u, x_next = safe_command([5.0, 0.1, x3], 1.5)
    assert u == pytest.approx(u_expected) and abs(u) <= 1.5 and math.isfinite(u)
    x = np.array([5.0, 0.1, 4.0])
    for _ in range(5):
        u, x = safe_command(x, 1.5)
        assert abs(u) <= 1.5
    assert x[2] == pytest.approx(0.0, abs=1e-12)
    assert np.isfinite(x_next).all()
    with pytest.raises(ValueError):
        safe_command([0, 0, 0], 0.0)


def test_stale_command_stamp():
    """Lockstep: t_{k+n} of the n-th safe command; real time: the sample current now."""
    assert stale_command_stamp(T0, 1, DT) == T0 + DT
    assert stale_command_stamp(T0, 3, DT) == T0 + 3 * DT
    assert stale_command_stamp(T0, 1, DT, now_ns=T0 + 7 * DT + DT // 2 + 10) == T0 + 7 * DT
    assert stale_command_stamp(T0, 1, DT, now_ns=T0 + 7 * DT + 10) == T0 + 6 * DT
    assert stale_command_stamp(T0, 1, DT, now_ns=T0) == T0 + DT


def test_restart_prior_grows_the_covariance():
    """The checkpoint predicted over the gap: trace of P grows with the gap."""
    cfg = load_scenario().estimator
    Q = np.diag(cfg.process_noise_cov_diag)
    P = np.eye(3) * 1e-3
    x0, P0 = restart_prior([5.0, 0.1, 0.01], P, 0, Q)
    assert np.array_equal(x0, [5.0, 0.1, 0.01]) and np.allclose(P0, P)
    x, P10 = restart_prior([5.0, 0.1, 0.01], P, 10, Q)
    assert x[1] == pytest.approx(0.2) and x[2] == pytest.approx(0.01)
    assert np.trace(P10) > np.trace(P) + 10 * np.trace(Q) * 0.99
    assert np.all(np.linalg.eigvalsh(P10) > 0)
    with pytest.raises(ValueError):
        restart_prior([math.nan, 0, 0], P, 1, Q)


def test_ekf_predict_only_step_grows_covariance():
    """The filter's predict-only step (both rows invalid) grows P and stays finite."""
    scenario = load_scenario()
    ekf = ScanningEkf(scenario.estimator)
    x = np.array([[5.0, 2.0, 3.0]])
    ekf.first_sample(measure(x, OFFSETS[0])[0], OFFSETS[0])
    for k in range(1, 40):
        ekf.step(0.0, measure(x, OFFSETS[k % 20])[0], OFFSETS[k % 20])
        x = np.array([[5.0, 2.0 + 3.0 * k, 3.0]])   # x2 advances by x3 = 3 rad per step
    before = np.trace(ekf.P[0])
    ekf.prev_vd[:] = np.nan       # what the estimator node does for a rejected sample
    report = ekf.step(0.0, math.nan, math.nan)
    assert report.predict_only[0] and np.trace(ekf.P[0]) > before
    assert np.isfinite(ekf.x).all()


def test_fault_plan_and_inject_vd():
    plan = FaultPlan(vd_nan_steps=(5,), fade_start_step=10, fade_steps=3, fade_gain=0.01)
    assert plan.active
    assert math.isnan(inject_vd(2.0, 5, plan)[0]) and inject_vd(2.0, 5, plan)[1] == 'nan'
    assert inject_vd(2.0, 11, plan) == (pytest.approx(0.02), 'fade')
    assert inject_vd(2.0, 13, plan) == (2.0, None)
    assert not FaultPlan().active
    with pytest.raises(ValueError, match='fade_gain'):
        FaultPlan(fade_gain=-1.0)


def test_reacquire_steps():
    """Both x̂2 and x2 must be back in the band and stay; NaN (a gap) counts as outside."""
    e = np.r_[np.zeros(10), np.ones(5), np.zeros(10)]
    assert reacquire_steps(e, e, 0.0, 10, 0.1) == 5
    truth = e.copy()
    truth[16] = 0.5
    assert reacquire_steps(e, truth, 0.0, 10, 0.1) == 7
    gap = e.copy()
    gap[18] = math.nan
    assert reacquire_steps(gap, e, 0.0, 10, 0.1) == 9
    assert reacquire_steps(e, e, np.zeros(25), 0, 0.1) == 15
    assert reacquire_steps(np.r_[e, 1.0], np.r_[e, 1.0], 0.0, 10, 0.1) is None


def test_scorer_reacquire_figures_merge_and_never():
    """The scorer's re-acquisition figures: per fault, the worst one, close faults merged, a
    fault never re-acquired gives inf."""
    from uwoc_ros.analysis.score.align import RunArrays
    from uwoc_ros.analysis.score.figures import reacquire_figures

    n = 100
    x2 = np.zeros(n + 1)
    x2[20:25] = 0.3          # a fault 20–22, back at 25
    x2[80:84] = 0.3          # another 80–81 (and a gap 82–83), back at 84
    estimate = np.zeros((n + 1, 3))
    estimate[:, 1] = x2
    estimate[82:84, 1] = np.nan
    arrays = RunArrays(steps=n, sample_period_s=0.1, start_ns=0, estimate=estimate,
                       command=np.zeros(n), raw_command=None, setpoint_rad=np.zeros(n + 1),
                       truth=estimate.copy())
    arrays.truth[82:84, 1] = 0.0
    figures, notes = reacquire_figures(arrays, [('fade', 20, 23), ('nan', 80, 82),
                                                ('estimate_gap', 82, 84)])
    assert figures['reacquire_events'] == 2 and len(notes) == 2
    assert figures['reacquire_time_s'] == pytest.approx(0.2)    # 25 − 23 steps
    assert 'nan+estimate_gap' in notes[1]
    x2[95:] = 0.3            # never back
    estimate[:, 1] = x2
    arrays.estimate, arrays.truth = estimate, estimate.copy()
    figures, notes = reacquire_figures(arrays, [('bearing_step', 95, 95)])
    assert figures['reacquire_time_s'] == math.inf and 'never' in notes[0]


def test_scan_phase_relearns_after_repeated_mismatches():
    """A wrong first sample (or a shifted sender) must not make every later ψ a mismatch."""
    phase = ScanPhase(OFFSETS, DT)
    phase.accept(T0, OFFSETS[10])           # wrong: the sender is really at index 0
    phase.accept(T0 + DT, OFFSETS[11])
    assert not phase.matches(T0 + 2 * DT, OFFSETS[2])
    assert phase.mismatch() is False and phase.mismatch() is False
    assert phase.mismatch() is True and phase.candidates is None and phase.relearned == 1
    assert phase.matches(T0 + 5 * DT, OFFSETS[5])     # unknown again: learnt anew
    phase.accept(T0 + 5 * DT, OFFSETS[5])
    phase.accept(T0 + 6 * DT, OFFSETS[6])
    assert phase.matches(T0 + 7 * DT, OFFSETS[7]) and not phase.matches(T0 + 7 * DT, OFFSETS[8])
    phase.mismatch()
    phase.accept(T0 + 7 * DT, OFFSETS[7])           # an accepted sample resets the streak
    assert phase.mismatch_streak == 0


def test_covariance_gate_and_restart_priors():
    """The gate: P0 = 1000 I or x̂1 ≤ 0 is not trusted, a converged paper estimate is; the
    mid-run prior has x̂3 = 0; the mirror branch measures the same Vd with x̂1 > 0."""
    scn = load_scenario()
    sim = simulate(scn)
    P0 = np.diag(scn.estimator.initial_covariance_diag)
    assert untrusted_estimate([5.0, 2.0, 3.0], P0, 10.0, 100.0) == 'uncertain_rate'
    assert untrusted_estimate([5.0, 2.0, 3.0], np.diag([1.0, 1e3, 1.0]), 10.0, 100.0) == \
        'uncertain_bearing'
    assert untrusted_estimate([-5.0, 2.0, 0.0], np.eye(3), 10.0, 100.0) == \
        'nonpositive_amplitude'
    assert untrusted_estimate([5.0, math.nan, 0.0], np.eye(3), 10.0, 100.0) == 'nonfinite'
    # the paper run: once trusted (step 3), every later estimate is trusted (cold start kept)
    verdicts = [untrusted_estimate(sim.estimate[0, k], sim.covariance[0, k], 10.0, 100.0)
                for k in range(scn.steps + 1)]
    first = verdicts.index(None)
    assert 0 < first <= 5 and all(v is None for v in verdicts[first:]), verdicts[:8]
    x, P = blind_restart_prior([5.0, 2.0, 3.0], [1e3, 1e3, 1e3], 1.0)
    assert list(x) == [5.0, 2.0, 0.0] and np.allclose(np.diag(P), [1e3, 1e3, 1.0])
    with pytest.raises(ValueError):
        blind_restart_prior([5.0, 2.0, 3.0], [1e3, 1e3, 1e3], 0.0)
    cov = np.array([[2.0, 0.3, 0.1], [0.3, 1.0, 0.2], [0.1, 0.2, 0.5]])
    x, P, flipped = positive_branch([-4.0, 2.5, 0.1], cov)
    assert flipped and x[0] == 4.0 and x[1] == pytest.approx(2.5 - math.pi)
    for psi in (0.0, 1.0, -2.0):
        assert x[0] * math.cos(x[1] + psi) == pytest.approx(-4.0 * math.cos(2.5 + psi))
    J = np.diag([-1.0, 1.0, 1.0])
    assert np.allclose(P, J @ cov @ J)
    same = positive_branch([4.0, 2.5, 0.1], cov)
    assert not same[2] and np.array_equal(same[1], cov)


def test_bearing_on_setpoint_branch_keeps_the_direction_within_half_a_turn():
    """x̂2 moved by whole turns onto the set-point's branch: the same Vd for every ψ, within π
    of r; a bearing already within π of r is unchanged; non-finite passes through."""
    for bearing, setpoint in ((4 * math.pi + 0.3, 0.0), (-13.0, 0.5), (2.0, 1.0),
                              (7.0, -20.0), (math.pi - 1e-9, 0.0)):
        wrapped = bearing_on_setpoint_branch(bearing, setpoint)
        assert abs(wrapped - setpoint) <= math.pi + 1e-12, (bearing, setpoint, wrapped)
        turns = (bearing - wrapped) / (2 * math.pi)
        assert turns == pytest.approx(round(turns), abs=1e-9)
        for psi in (0.0, 0.7, -2.0):
            assert math.cos(wrapped + psi) == pytest.approx(math.cos(bearing + psi))
    assert bearing_on_setpoint_branch(2.0, 1.0) == 2.0
    assert bearing_on_setpoint_branch(4 * math.pi + 0.3, 0.0) == pytest.approx(0.3)
    assert math.isnan(bearing_on_setpoint_branch(math.nan, 0.0))
    assert bearing_on_setpoint_branch(3.0, math.inf) == 3.0


def test_check_command_rejects_nonfinite_and_beyond_the_hard_limit():
    """The actuator applies a finite command within ±hard_limit (a u_max violation below the
    hard limit included), never NaN, ±Inf or beyond."""
    assert check_command(0.0, 5.0) is None and check_command(-5.0, 5.0) is None
    assert check_command(2.0, 5.0) is None                     # beyond u_max 1.5: applied
    for value in (math.nan, math.inf, -math.inf):
        assert check_command(value, 5.0) == 'nonfinite'
    assert check_command(5.0 + 1e-9, 5.0) == 'over_hard_limit'
    assert check_command(-1e300, 5.0) == 'over_hard_limit'


def test_missing_command_holds_then_applies_the_policy():
    state = [5.0, 0.2, 0.4]
    for policy in ('hold', 'zero', 'brake'):
        for missed in (1, 2, 3):
            assert missing_command(policy, missed, 3, 0.7, state, 1.5) == 0.7
    assert missing_command('hold', 4, 3, 0.7, state, 1.5) == 0.7
    assert missing_command('zero', 4, 3, 0.7, state, 1.5) == 0.0
    assert missing_command('brake', 4, 3, 0.7, state, 1.5) == -0.4
    assert missing_command('brake', 1, 0, 0.7, [5.0, 0.0, -3.0], 1.5) == 1.5   # clipped
    assert missing_command('brake', 9, 3, 0.7, [5.0, 0.0, math.nan], 1.5) == 0.0
    with pytest.raises(ValueError, match='one of hold, zero, brake'):
        missing_command('coast', 4, 3, 0.7, state, 1.5)
    with pytest.raises(ValueError, match='missed_in_a_row'):
        missing_command('zero', 0, 3, 0.7, state, 1.5)


# ---- uwoc_sim: bad command lines are one-line errors (issue 12 item 13) ----------------------

@pytest.mark.parametrize('args, message', [
    (['--steps', '-3'], '--steps must be >= 1'),
    (['--steps', '0'], '--steps must be >= 1'),
    (['--set', 'steps=abc'], "(in --set steps='abc')"),
    (['--set', 'controler.name=pid'], "did you mean 'controller.name'"),
])
def test_sim_cli_rejects_bad_arguments(args, message, capsys):
    from uwoc_ros.analysis import sim_cli

    assert sim_cli.main(['-c', 'p', *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert 'paper.yaml' not in err


def test_sim_cli_out_must_be_a_writable_directory(tmp_path, capsys):
    from uwoc_ros.analysis import sim_cli

    afile = tmp_path / 'scores.txt'
    afile.write_text('x')
    for out, message in ((afile, 'exists and is not a directory'),
                         (afile / 'sub', 'cannot create the directory')):
        assert sim_cli.main(['-c', 'p', '--steps', '5', '--out', str(out)]) == 2
        err = capsys.readouterr().err
        assert message in err and str(out) in err and len(err.strip().splitlines()) == 1, err


def test_sim_cli_params_must_be_a_ros_params_file(tmp_path, capsys):
    """A YAML that is not a ROS 2 params file (no ``/**: ros__parameters:``) is not ignored."""
    from uwoc_ros.analysis import sim_cli

    flat = tmp_path / 'flat.yaml'
    flat.write_text('steps: 5\nseed: 3\n')
    assert sim_cli.main(['-c', 'p', '--params', str(flat)]) == 2
    err = capsys.readouterr().err
    assert 'not a ROS 2 params file' in err and 'flat.yaml' in err
