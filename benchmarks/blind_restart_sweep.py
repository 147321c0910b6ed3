"""The estimator's blind restart (no checkpoint) mid-run, in process, over restart steps, gaps
and seeds: how far the receiver is turned before it is re-acquired, with the controller acting
on x̂2 as it is and with x̂2 on the set-point's whole-turn branch (nodes/controller.py after the
covariance gate).

Mirrors the lockstep graph of test_faults_loop.py's blind restart: paper scenario, LQR, the
estimator down for G steps (the controller's stale safe commands drive them), then
:func:`uwoc_ros.core.safety.blind_restart_prior` and the covariance gate (10 (rad/step)²,
100 rad², config/graph.yaml). Prints max / median |x2 − r| after the kill and how many restarts
turned the receiver by more than π and 4π.

    python benchmarks/blind_restart_sweep.py
"""

from __future__ import annotations

import math
import sys

import numpy as np

from uwoc_ros.core.control.controllers import make_controller
from uwoc_ros.core.estimation.scanning_ekf import ScanningEkf
from uwoc_ros.core.safety import (
    bearing_on_setpoint_branch,
    blind_restart_prior,
    positive_branch,
    safe_command,
    untrusted_estimate,
)
from uwoc_ros.core.world.paper_plant import (
    measure,
    noise_table,
    propagate,
    scan_offset_rad,
    scan_offsets_rad,
)
from uwoc_ros.params import load_scenario

STEPS = 1500
MAX_RATE_VAR, MAX_BEARING_VAR, RESTART_RATE_VAR = 10.0, 100.0, 1.0   # config/graph.yaml


def run(scn, kill: int, gap: int, seed: int, on_branch: bool) -> float:
    """max |x2 − r| from the kill on, for one restart."""
    offsets = scan_offsets_rad(scn.scan)
    psi = [scan_offset_rad(offsets, k) for k in range(STEPS + 1)]
    setpoint = [scn.setpoint.value_at(k) for k in range(STEPS + 1)]
    v0, w, v = noise_table(np.random.default_rng(seed), scn.plant, STEPS)
    ctrl = make_controller('lqr', scn, 1)
    ctrl.reset()
    ekf = ScanningEkf(scn.estimator, 1)
    x = np.asarray(scn.plant.initial_state, dtype=float)[None]
    ekf.first_sample(measure(x, psi[0], np.array([v0])), psi[0])
    alive, wrap, gated, trusted, stale, worst = True, False, None, None, None, 0.0
    for k in range(STEPS):
        if alive:
            xh, P = ekf.x[0].copy(), ekf.P[0]
            if untrusted_estimate(xh, P, MAX_RATE_VAR, MAX_BEARING_VAR) is None or k < kill:
                wrap = wrap or (gated is not None and on_branch)
                gated, trusted = None, xh
                if wrap:
                    xh[1] = bearing_on_setpoint_branch(xh[1], setpoint[k])
                u = float(ctrl.compute(xh[None], np.array([[setpoint[k], 0.0]])).command[0])
            else:
                gated = trusted.copy() if gated is None else gated
                u, gated = safe_command(gated, scn.controller.u_max)
        else:
            stale = trusted.copy() if stale is None else stale
            u, stale = safe_command(stale, scn.controller.u_max)
        x = propagate(x, np.array([u]), w[k][None])
        vd = measure(x, psi[k + 1], np.array([v[k]]))
        if k + 1 > kill:
            worst = max(worst, abs(float(x[0, 1]) - setpoint[k + 1]))
        if k + 1 == kill:
            alive = False
        elif k + 1 == kill + gap:
            alive = True
            ekf.reset(*blind_restart_prior(scn.estimator.initial_estimate,
                                           scn.estimator.initial_covariance_diag,
                                           RESTART_RATE_VAR))
            ekf.first_sample(vd, psi[k + 1])
        elif alive:
            ekf.step(np.array([u]), vd, psi[k + 1])
            if ekf.x[0, 0] < 0.0:
                ekf.x[0], ekf.P[0], _ = positive_branch(ekf.x[0], ekf.P[0])
    return worst


def main() -> int:
    scn = load_scenario(overrides={'steps': STEPS})
    cases = [(kill, gap, seed) for seed in (scn.seed, 1, 2) for kill in range(580, 620, 3)
             for gap in (3, 4, 5, 6, 8, 11, 16, 23)]
    print(f'{len(cases)} blind restarts (kill steps 580-619, gaps 3-23 steps, 3 seeds)')
    for on_branch in (False, True):
        worst = []
        for index, case in enumerate(cases):
            worst.append(run(scn, *case, on_branch))
            if (index + 1) % 48 == 0:
                print(f'  {index + 1}/{len(cases)}', file=sys.stderr, flush=True)
        worst = np.array(worst)
        label = 'x̂2 on the set-point branch' if on_branch else 'x̂2 as it is      '
        print(f'{label}: |x2 - r| after the kill max {worst.max():.2f} rad, median '
              f'{np.median(worst):.2f}; > pi in {(worst > math.pi).sum()}, > 4 pi in '
              f'{(worst > 4 * math.pi).sum()}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
