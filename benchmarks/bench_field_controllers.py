"""Per-step time of the two-axis field MPC in a closed loop, beside LQR/PID/P and cvxpy models.

One process, one run, side by side (issue 16, issue 17 target "two-axis MPC: median ≤ 200 µs,
p99 ≤ 1 ms"):

* **the loop**: one robot's gimbal (both axes, the double integrator (M1) of
  ``core/control/field_model.py``, the field gimbal's limits 60 °/s and 300 °/s², T = 0.1 s)
  tracking a line of sight that turns at 5 °/s in pan and swings ±5 °/s (period 8 s) in tilt,
  from an initial error of (10°, −5°), with a 25° re-acquisition jump of the target at the
  middle of the run; the controller sees the error, its rate and the LOS rate with Gaussian
  noise (0.05°, 0.2 °/s, 0.2 °/s: an estimator's, assumed) and a BER cone of 1.5° (assumed).
  Each of mpc, mpc_osqp_only (shortcut and active-set step off: every step through OSQP),
  lqr, pid, p runs its own closed loop on the same
  noise draws; a step is timed around ``compute`` (the command copied out as the node would).
* **cvxpy**: the tests' model of the same QP (``test/field_mpc_reference.py``: SI units,
  vectorised constraints, ``cp.Parameter`` for the state, the LOS rate and acceleration and the
  cone: DPP, built once, re-solved), fed the MPC's own inputs of its run, with OSQP (polished,
  cvxpy's warm start) and Clarabel; its u0 is compared with ours on every step.

Prints a table, the targets (target, measured, pass/fail, load average) and the MPC's
OSQP-step figures; writes ``benchmarks/results/bench_field_controllers.{json,png}`` (the
per-step time distributions). Progress on stderr.

Usage: ``python benchmarks/bench_field_controllers.py [--steps 1200] [--cvxpy-steps 1200]``
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
from pathlib import Path
import sys
import time

from bench_timing import progress, save_ecdf, summary  # benchmarks/bench_timing.py
import numpy as np

from uwoc_ros.core.control.field_controllers import make_field_controller
from uwoc_ros.core.control.field_model import field_control_settings

RESULTS_DIR = Path(__file__).resolve().parent / 'results'
OURS = ('mpc', 'mpc_osqp_only', 'lqr', 'pid', 'p')
TARGET_MEDIAN_US = 200.0
TARGET_P99_US = 1000.0
DEG = math.pi / 180.0
LOS_PAN_RATE = 5.0 * DEG                 # rad/s
LOS_TILT_PEAK_RATE = 5.0 * DEG           # rad/s
LOS_TILT_PERIOD_S = 8.0
INITIAL_ERROR = np.array([10.0, -5.0]) * DEG
JUMP = np.array([25.0, 0.0]) * DEG       # target re-acquisition at the middle of the run
NOISE = (0.05 * DEG, 0.2 * DEG, 0.2 * DEG)   # σ of e, ė, λ̇
CONE_RAD = 1.5 * DEG


def los(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LOS angle, rate, acceleration [pan, tilt] at times t (shape (K, 2) each)."""
    w = 2.0 * math.pi / LOS_TILT_PERIOD_S
    angle = np.stack((LOS_PAN_RATE * t_s, LOS_TILT_PEAK_RATE / w * np.sin(w * t_s)), axis=1)
    rate = np.stack((np.full_like(t_s, LOS_PAN_RATE), LOS_TILT_PEAK_RATE * np.cos(w * t_s)),
                    axis=1)
    accel = np.stack((np.zeros_like(t_s), -LOS_TILT_PEAK_RATE * w * np.sin(w * t_s)), axis=1)
    return angle, rate, accel


def closed_loop(name: str, settings, steps: int, noise: np.ndarray) -> dict:
    """One closed loop of controller ``name``: per-step times, its inputs, commands, errors."""
    base = name.removesuffix('_osqp_only')
    if name.endswith('_osqp_only'):                  # the ablation: every step through OSQP
        settings = field_control_settings({**settings.__dict__, 'mpc_shortcut': False,
                                           'mpc_active_set': False})
    ctrl = make_field_controller(base, settings, 1)
    T = settings.sample_period_s
    t = T * np.arange(steps + 1)
    lam, lam_rate, _ = los(t)
    lam = lam.copy()
    lam[steps // 2:] += JUMP
    theta = (lam[0] + INITIAL_ERROR).copy()
    omega = np.zeros(2)
    error = np.zeros((1, 2))
    error_rate = np.zeros((1, 2))
    los_rate = np.zeros((1, 2))
    cone = np.array([CONE_RAD])
    wall = np.zeros(steps)
    cpu = np.zeros(steps)
    inputs = np.zeros((steps, 6))
    commands = np.zeros((steps, 2))
    true_error = np.zeros((steps, 2))
    status: dict[str, int] = {}
    kind = np.zeros(steps, dtype=int)          # 0 shortcut, 1 active set, 2 OSQP, 3 fallback
    iterations = np.zeros(steps, dtype=int)
    is_mpc = base == 'mpc'
    previous = (0, 0, 0)
    gc.collect()
    gc.freeze()
    for k in range(steps):
        true_error[k] = theta - lam[k]
        error[0] = true_error[k] + noise[k, 0:2]
        error_rate[0] = omega - lam_rate[k] + noise[k, 2:4]
        los_rate[0] = lam_rate[k] + noise[k, 4:6]
        started, started_cpu = time.perf_counter(), time.thread_time()
        out = ctrl.compute(error, error_rate, los_rate, cone)
        u = out.command.copy()
        wall[k] = time.perf_counter() - started
        cpu[k] = time.thread_time() - started_cpu
        status[out.status[0]] = status.get(out.status[0], 0) + 1
        inputs[k] = (*error[0], *error_rate[0], *los_rate[0])
        commands[k] = u
        if is_mpc:
            counts = (ctrl.shortcut_count[0], ctrl.active_set_count[0], ctrl.solve_count[0])
            kind[k] = ([a != b for a, b in zip(counts, previous)] + [True]).index(True)
            previous = counts
            iterations[k] = ctrl.iterations[0]
        theta = theta + T * omega + 0.5 * T * T * u[0]                   # (M1)
        omega = omega + T * u[0]
    gc.unfreeze()
    # the limits as the controller is given them: ω̂₁ = ė̂ + λ̇̂ + T u (M4) ...
    rate_next = inputs[:, 2:4] + inputs[:, 4:6] + T * commands
    rate_violations = int(np.sum(np.abs(rate_next) > settings.rate_limit + 1e-9))
    accel_violations = int(np.sum(np.abs(commands) > settings.accel_limit + 1e-9))
    # ... and the true gimbal rate, which differs from the estimate by its noise
    true_rate = np.cumsum(commands * T, axis=0)                            # ω_{k+1}
    excess = np.abs(true_rate) - settings.rate_limit
    row = summary(wall, cpu)
    row.update(status=status, rate_violations=rate_violations,
               accel_violations=accel_violations,
               true_rate_exceedances=int(np.sum(excess > 1e-9)),
               true_rate_max_excess_deg_per_s=float(max(0.0, excess.max()) / DEG),
               saturations=int(ctrl.saturation_count.sum()),
               rms_error_last_20pct_deg=float(np.sqrt(np.mean(np.sum(
                   true_error[int(0.8 * steps):] ** 2, axis=1))) / DEG))
    if base == 'mpc':
        row.update(shortcut_fraction=float(ctrl.shortcut_count.sum() / steps),
                   active_set_steps=int(ctrl.active_set_count.sum()),
                   osqp_solves=int(ctrl.solve_count.sum()),
                   fallbacks=int(ctrl.fallback_count.sum()),
                   refines=int(ctrl.refine_count.sum()))
    return {'row': row, 'wall': wall, 'cpu': cpu, 'inputs': inputs, 'commands': commands,
            'kind': kind, 'iterations': iterations}


def run_cvxpy(settings, inputs: np.ndarray, ours: np.ndarray, solver: str) -> dict:
    """The cvxpy model fed the MPC's inputs: per-step times and max |u0 − ours|."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
    from field_mpc_reference import FieldMpcReference

    reference = FieldMpcReference(settings)
    # SI units: OSQP's residuals are in rad, so a cvxpy user tightens its tolerances
    options = ({'eps_abs': 1e-6, 'eps_rel': 1e-6, 'polish': True, 'max_iter': 20000}
               if solver == 'OSQP' else {})
    reference.solve(inputs[0, 0:2], inputs[0, 2:4], inputs[0, 4:6], CONE_RAD, solver=solver,
                    accept_inaccurate=True, **options)          # compile (not timed)
    wall = np.zeros(len(inputs))
    cpu = np.zeros(len(inputs))
    worst = 0.0
    inaccurate = 0
    gc.collect()
    gc.freeze()
    for k, row in enumerate(inputs):
        started, started_cpu = time.perf_counter(), time.thread_time()
        u = reference.solve(row[0:2], row[2:4], row[4:6], CONE_RAD, solver=solver,
                            accept_inaccurate=True, **options)
        wall[k] = time.perf_counter() - started
        cpu[k] = time.thread_time() - started_cpu
        inaccurate += reference.problem.status != 'optimal'
        u = np.clip(u, -settings.accel_limit, settings.accel_limit)
        worst = max(worst, float(np.max(np.abs(u - ours[k]))))
    gc.unfreeze()
    result = summary(wall, cpu)
    result['max_abs_du0'] = worst
    result['inaccurate'] = int(inaccurate)
    return {'row': result, 'wall': wall}


def print_table(rows: dict) -> None:
    mpc = rows['mpc']['median_us']
    lqr = rows['lqr']['median_us']
    print(f'{"row":18s} {"steps":>6s} {"median µs":>10s} {"p99 µs":>9s} {"max µs":>9s} '
          f'{"cpu med":>8s} {"cpu p99":>8s} '
          f'{"× lqr":>7s} {"/ mpc":>7s} {"max|Δu0|":>9s} {"viol":>5s} {"sat":>5s} '
          f'{"rms° last20%":>12s}')
    print('-' * 128)
    for name, row in rows.items():
        du = f'{row["max_abs_du0"]:.1e}' if 'max_abs_du0' in row else ''
        viol = (str(row['rate_violations'] + row['accel_violations'])
                if 'rate_violations' in row else '')
        sat = str(row['saturations']) if 'saturations' in row else ''
        rms = f'{row["rms_error_last_20pct_deg"]:.3f}' if 'rms_error_last_20pct_deg' in row \
            else ''
        print(f'{name:18s} {row["steps"]:6d} {row["median_us"]:10.1f} {row["p99_us"]:9.1f} '
              f'{row["max_us"]:9.1f} {row["cpu_median_us"]:8.1f} {row["cpu_p99_us"]:8.1f} '
              f'{row["median_us"] / lqr:7.1f} '
              f'{row["median_us"] / mpc:7.1f} {du:>9s} {viol:>5s} {sat:>5s} {rms:>12s}')
    print("(× lqr: median over the LQR's median; / mpc: median over the MPC's; viol: steps "
          'beyond the rate limit (on the rate estimate the controller is given) or the\n'
          ' acceleration limit; sat: clipped axis-steps; rms: true pointing error over the '
          'last 20 %;\n cpu: thread CPU time per step, insensitive to other processes)')
    for name, row in rows.items():
        if row.get('inaccurate'):
            print(f'{name}: {row["inaccurate"]} of {row["steps"]} solves not "optimal" '
                  f'(optimal_inaccurate or max_iter: the SI-scaled QP is hard for ADMM); '
                  f'max|Δu0| includes them')
        if row.get('true_rate_exceedances'):
            print(f'{name}: the true gimbal rate exceeds the limit on '
                  f'{row["true_rate_exceedances"]} axis-steps by up to '
                  f'{row["true_rate_max_excess_deg_per_s"]:.3f} °/s (the estimate\'s noise)')


def print_solve_paths(run: dict, mpc: dict) -> None:
    """Print the MPC's per-step times by solve path (shortcut, active set, OSQP); adds
    each path's summary to the ``mpc`` row as ``<path>_steps``."""
    kind = run['kind']
    for code, label in ((0, 'shortcut'), (1, 'active-set'), (2, 'OSQP')):
        chosen = kind == code
        if chosen.any():
            part = summary(run['wall'][chosen], run['cpu'][chosen])
            mpc[f'{label}_steps'] = part
            extra = ''
            if code == 2:
                its = run['iterations'][chosen]
                extra = (f'; ADMM iterations median {np.median(its):.0f}, max {its.max()}; '
                         f'at steps {np.flatnonzero(chosen).tolist()}')
            print(f'  {label:10s} steps {part["steps"]:5d}: median {part["median_us"]:8.1f} µs, '
                  f'p99 {part["p99_us"]:8.1f} µs, max {part["max_us"]:8.1f} µs (cpu median '
                  f'{part["cpu_median_us"]:.1f} µs){extra}')


def check_targets(mpc: dict, load: float) -> list[dict]:
    """The issue 16/17 targets against the ``mpc`` row, printed as a table; returns the
    checks (target, limit, measured, pass)."""
    checks = [
        {'target': 'mpc median per step', 'limit_us': TARGET_MEDIAN_US,
         'measured_us': mpc['median_us'], 'pass': mpc['median_us'] <= TARGET_MEDIAN_US},
        {'target': 'mpc p99 per step', 'limit_us': TARGET_P99_US,
         'measured_us': mpc['p99_us'], 'pass': mpc['p99_us'] <= TARGET_P99_US},
        {'target': 'mpc p99 per step (cpu)', 'limit_us': TARGET_P99_US,
         'measured_us': mpc['cpu_p99_us'], 'pass': mpc['cpu_p99_us'] <= TARGET_P99_US},
        {'target': 'mpc limit violations (est.)', 'limit_us': 0,
         'measured_us': mpc['rate_violations'] + mpc['accel_violations'],
         'pass': mpc['rate_violations'] + mpc['accel_violations'] == 0},
    ]
    print('\n# targets (issue 16 / 17)')
    print(f'{"target":28s} {"target":>10s} {"measured":>10s}  result  load')
    for check in checks:
        unit = '' if 'violations' in check['target'] else ' µs'
        print(f'{check["target"]:28s} {"≤ " + format(check["limit_us"], "g") + unit:>10s} '
              f'{format(check["measured_us"], ".1f") + unit:>10s}  '
              f'{"pass" if check["pass"] else "FAIL":6s}  {load:.2f}')
    return checks


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=1200, help='closed-loop steps per run')
    parser.add_argument('--cvxpy-steps', type=int, default=1200,
                        help='MPC steps replayed into each cvxpy model')
    parser.add_argument('--no-cvxpy', action='store_true')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--out', type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    settings = field_control_settings()
    noise = np.random.default_rng(args.seed).normal(size=(args.steps, 6)) \
        * np.repeat(NOISE, 2)
    load_before = os.getloadavg()[0]
    print(f'# two-axis closed loop: LOS 5°/s pan, ±5°/s tilt ({LOS_TILT_PERIOD_S:g} s), '
          f'initial error {np.round(INITIAL_ERROR / DEG, 1).tolist()}°, 25° jump at step '
          f'{args.steps // 2}, cone {CONE_RAD / DEG:g}°, {args.steps} steps, seed {args.seed}; '
          f'horizon {settings.mpc_horizon}, {settings.mpc_cone_facets} facets; load average '
          f'{load_before:.2f} on {os.cpu_count()} CPUs', flush=True)
    rows, walls, runs = {}, {}, {}
    for name in OURS:
        progress(f'  {name} ...')
        runs[name] = closed_loop(name, settings, args.steps, noise)
        rows[name], walls[name] = runs[name]['row'], runs[name]['wall']
    if not args.no_cvxpy:
        steps = min(args.cvxpy_steps, args.steps)
        for solver in ('OSQP', 'CLARABEL'):
            name = f'cvxpy_{solver.lower()}'
            progress(f'  {name} ({steps} steps) ...')
            result = run_cvxpy(settings, runs['mpc']['inputs'][:steps],
                               runs['mpc']['commands'][:steps], solver)
            rows[name], walls[name] = result['row'], result['wall']
    load_after = os.getloadavg()[0]
    print()
    print_table(rows)
    mpc = rows['mpc']
    print(f'\nmpc: shortcut on {100 * mpc["shortcut_fraction"]:.1f} % of the steps, '
          f'{mpc["active_set_steps"]} steps solved on the last active set (verified), '
          f'{mpc["osqp_solves"]} OSQP solves ({mpc["refines"]} refined after polishing), '
          f'{mpc["fallbacks"]} fallbacks; status {mpc["status"]}')
    print_solve_paths(runs['mpc'], mpc)
    load = max(load_before, load_after)
    checks = check_targets(mpc, load)
    load_end = os.getloadavg()[0]
    print(f'\nload average: {load_before:.2f} before, {load_after:.2f} after the runs, '
          f'{load_end:.2f} at the end ({os.cpu_count()} CPUs)')
    args.out.mkdir(parents=True, exist_ok=True)
    report = {'rows': rows, 'targets': checks,
              'load_average': [load_before, load_after, load_end], 'cpus': os.cpu_count()}
    (args.out / 'bench_field_controllers.json').write_text(json.dumps(report, indent=2))
    save_ecdf(walls, rows, ((TARGET_MEDIAN_US, 'median target', 'tab:green'),
                            (TARGET_P99_US, 'p99 target', 'tab:orange')),
              'Two-axis field controllers, closed loop at 5°/s', (load_before, load_after),
              args.out / 'bench_field_controllers.png')
    print(f'wrote {args.out / "bench_field_controllers.json"} and '
          f'{args.out / "bench_field_controllers.png"}')
    return 0 if all(check['pass'] for check in checks) else 1


if __name__ == '__main__':
    sys.exit(main())
