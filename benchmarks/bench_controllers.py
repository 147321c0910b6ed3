"""Per-step time of every controller in the paper's closed loop, against honest cvxpy baselines.

One process, one run, side by side on the same states (issue 17):

* **ours**: p, pid, lqr, mpc and the mpc with ``controller.mpc.shortcut`` off, each in a
  1200-step closed loop (``simulate``, seed 0). A step is timed as the controller node runs
  it (``uwoc_ros/nodes/controller.py``, ``process``): ``Controller.compute_one`` on the
  message's three floats and the schedule entry's two (kept as floats by the node), the
  command returned as a float.
* **the same QP in cvxpy**, the model of ``test/mpc_reference.py`` (the tests' exact
  reference, vectorised constraints, ``cp.Parameter`` for the state and the step's bounds:
  DPP, built once and re-solved), fed the MPC's own states of that run (x̂_k, r_k and its BER
  box decision), with OSQP (the MPC's tolerances, polishing on, cvxpy's warm start) and with
  Clarabel; and the same model rebuilt and solved every step (fewer steps: it is slow).
  Each baseline's u0 is compared with ours on every step.

Prints a table, the targets of issue 17 (target, measured, pass/fail, load average) and where
an MPC step goes; writes ``benchmarks/results/bench_controllers.json`` and ``.png`` (the
per-step time distributions). Before each run the objects alive are frozen out of the
garbage collector (``gc.freeze``), as a real-time node should do after start-up. Progress
goes to stderr.

Usage: ``python benchmarks/bench_controllers.py [--steps 1200] [--cvxpy-steps 1200]
[--rebuilt-steps 40]``
"""

from __future__ import annotations

import argparse
import gc
import json
import os
from pathlib import Path
import sys
import time

from bench_timing import progress, save_ecdf, summary  # benchmarks/bench_timing.py
import numpy as np

from uwoc_ros.core.control.controllers import Controller, make_controller
from uwoc_ros.core.sim import simulate
from uwoc_ros.params import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = Path(__file__).resolve().parent / 'results'
OURS = ('p', 'pid', 'lqr', 'mpc', 'mpc_no_shortcut')
# Targets of issue 17 (µs, ratio).
TARGET_EXPLICIT_MEDIAN_US = 5.0
TARGET_MPC_MEDIAN_US = 15.0
TARGET_MPC_P99_US = 300.0
TARGET_RATIO = 100.0


class NodePath(Controller):
    """Times each step as the controller node runs it (wall clock and thread CPU time).

    Delegates to ``inner``; ``simulate`` drives it like any controller.
    """

    def __init__(self, inner: Controller) -> None:          # no Controller.__init__: a proxy
        self.inner = inner
        self.name = inner.name
        self.batch = inner.batch
        self.wall_s: list[float] = []
        self.cpu_s: list[float] = []
        self.commands: list[float] = []

    def reset(self, estimate=None, setpoint=None, last_command=None) -> None:
        self.inner.reset(estimate, setpoint, last_command)

    def raw_command(self, estimate, setpoint, x_dev, raw):   # pragma: no cover (proxy)
        raise NotImplementedError

    def compute(self, estimate, setpoint):
        x, y, z = estimate.tolist()[0]       # the message's three floats
        r2, r3 = setpoint.tolist()[0]        # the schedule entry's floats (held by the node)
        inner = self.inner
        cpu_started = time.thread_time()
        started = time.perf_counter()
        command = inner.compute_one(x, y, z, r2, r3)
        self.wall_s.append(time.perf_counter() - started)
        self.cpu_s.append(time.thread_time() - cpu_started)
        self.commands.append(command)
        return inner.output


def run_ours(scenario, name: str, steps: int):
    """One closed loop through :class:`NodePath`: (row, per-step wall times, result)."""
    if name == 'mpc_no_shortcut':
        scenario = scenario.with_overrides(**{'controller.mpc.shortcut': False})
    timed = NodePath(make_controller(name.removesuffix('_no_shortcut'), scenario, 1))
    gc.collect()
    gc.freeze()
    result = simulate(scenario, timed, seeds=[scenario.seed], steps=steps,
                      keep_diagnostics=name.startswith('mpc'))
    gc.unfreeze()
    row = summary(timed.wall_s, timed.cpu_s)
    row['max_abs_u'] = float(np.max(np.abs(result.raw_command)))
    row['status'] = result.status_counts
    if result.diagnostics:
        shortcut = np.array([d['shortcut'][0] for d in result.diagnostics])
        iterations = np.array([d['iterations'][0] for d in result.diagnostics])
        wall = np.asarray(timed.wall_s)
        row['shortcut_fraction'] = float(shortcut.mean())
        row['osqp_steps'] = summary(wall[~shortcut]) if (~shortcut).any() else None
        row['iterations_median_osqp'] = (float(np.median(iterations[~shortcut]))
                                         if (~shortcut).any() else 0.0)
        row['iterations_max'] = int(iterations.max())
        row['slowest_steps'] = [int(k) for k in np.argsort(wall)[-5:][::-1]]
    return row, timed.wall_s, result


def mpc_states(result, steps: int):
    """(x̂1, x̃0, r2, BER box released, our u0) of the first ``steps`` steps of an MPC run."""
    states = []
    for k in range(min(steps, result.steps)):
        estimate, r2 = result.estimate[0, k], float(result.setpoint_rad[k])
        states.append((float(estimate[0]), np.array([estimate[1] - r2, estimate[2]]), r2,
                       bool(result.diagnostics[k]['ber_released'][0]),
                       float(result.raw_command[0, k])))
    return states


def run_cvxpy(scenario, states, solver: str, rebuilt: bool):
    """Replay ``states`` into the cvxpy model: (row, per-step wall times)."""
    import cvxpy as cp

    sys.path.insert(0, str(ROOT / 'test'))
    from mpc_reference import Reference  # the tests' model (test/mpc_reference.py)

    from uwoc_ros.core.control.mpc import mpc_settings

    settings = mpc_settings(scenario)
    options = {}
    if solver == 'OSQP':     # the MPC's accuracy: its tolerances and polishing (docs/mpc.md)
        options = {'eps_abs': settings.eps_abs, 'eps_rel': settings.eps_rel, 'polish': True,
                   'max_iter': settings.max_iter}
    model = None
    if not rebuilt:          # built once; its first solve compiles the DPP map: not timed
        model = Reference(scenario, settings, disc=False)
        x1, x_dev, r2, released, _ = states[0]
        model.solve(x1, x_dev, r2, getattr(cp, solver), released, **options)
    wall, cpu, solver_s, worst = [], [], [], 0.0
    gc.collect()
    gc.freeze()
    for x1, x_dev, r2, released, ours in states:
        cpu_started = time.thread_time()
        started = time.perf_counter()
        if rebuilt:
            model = Reference(scenario, settings, disc=False)
        u0 = model.solve(x1, x_dev, r2, getattr(cp, solver), released, **options)
        wall.append(time.perf_counter() - started)
        cpu.append(time.thread_time() - cpu_started)
        solver_s.append(model.problem.solver_stats.solve_time or 0.0)
        worst = max(worst, abs(u0 - ours))
    gc.unfreeze()
    row = summary(wall, cpu)
    row.update(max_abs_du0=worst, solver_median_us=float(np.median(solver_s) * 1e6),
               solver=solver, rebuilt=rebuilt)
    return row, wall


def time_call(function, repeat=2000) -> float:
    """Mean µs of ``function()`` over ``repeat`` calls (after one warm-up call)."""
    function()
    started = time.perf_counter()
    for _ in range(repeat):
        function()
    return (time.perf_counter() - started) / repeat * 1e6


def breakdown(scenario) -> dict[str, float]:
    """Where a steady-state MPC step goes (µs, mean of repeated calls)."""
    from uwoc_ros.core.control.mpc import MpcController

    estimate, setpoint = np.array([[5.0, 0.002, -0.001]]), np.zeros((1, 2))
    fast = MpcController(scenario, 1)
    full = MpcController(scenario, 1, overrides={'shortcut': False})
    lqr = make_controller('lqr', scenario, 1)
    for controller in (fast, full):
        for _ in range(20):
            controller.compute(estimate, setpoint)
    x_dev = estimate[0, 1:]
    bounds = fast._row_bounds(0, 5.0, 0.0, float(x_dev[0]), float(x_dev[1]), 0.0)
    engine = full.solvers[0]._solver
    x_warm, y_warm, _ = full._warm_start(0, x_dev, True)

    def perturbed():                   # an arbitrary warm start: ADMM has to iterate
        engine.warm_start(x_warm * 1.01, y_warm)
        engine.solve()

    rows = {
        'compute, lqr (for scale)': time_call(lambda: lqr.compute(estimate, setpoint)),
        'compute, mpc, shortcut taken': time_call(lambda: fast.compute(estimate, setpoint)),
        '  plan check (PlanCheck.feasible)': time_call(
            lambda: fast.plan_check.feasible(float(x_dev[0]), float(x_dev[1]), *bounds)),
        '  diagnostics() (when published)': time_call(fast.diagnostics),
        'compute, mpc, shortcut off (OSQP, 1 iteration)': time_call(
            lambda: full.compute(estimate, setpoint)),
        'OSQP warm_start + solve, perturbed start': time_call(perturbed, 300),
    }
    perturbed()
    rows['  (perturbed start: iterations)'] = float(engine.info.iter)
    return rows


def print_table(rows: dict, ours_mpc: float) -> None:
    header = (f'{"row":24s} {"steps":>6s} {"median µs":>11s} {"p99 µs":>10s} {"max µs":>10s} '
              f'{"cpu med":>9s} {"cpu p99":>9s} {"max|Δu0|":>9s} {"× mpc":>7s}')
    print(header)
    print('-' * len(header))
    for name, row in rows.items():
        du0 = f'{row["max_abs_du0"]:9.1e}' if 'max_abs_du0' in row else ' ' * 9
        ratio = f'{row["median_us"] / ours_mpc:7.0f}' if name.startswith('cvxpy') else ''
        print(f'{name:24s} {row["steps"]:6d} {row["median_us"]:11.1f} {row["p99_us"]:10.1f} '
              f'{row["max_us"]:10.1f} {row["cpu_median_us"]:9.1f} {row["cpu_p99_us"]:9.1f} '
              f'{du0} {ratio}'.rstrip())
    print("(ours: a step as the controller node runs it, closed loop; cvxpy: the MPC's states "
          'of the same run replayed;\n max|Δu0|: largest |u0 − ours| over those steps; × mpc: '
          "median over our MPC's median)")


def targets(rows: dict, load: float) -> list[dict]:
    """The targets of issue 17: (name, target, measured, pass)."""
    checks = [(f'{name} median per step', f'≤ {TARGET_EXPLICIT_MEDIAN_US:g} µs',
               rows[name]['median_us'], rows[name]['median_us'] <= TARGET_EXPLICIT_MEDIAN_US,
               'µs') for name in ('p', 'pid', 'lqr')]
    mpc = rows['mpc']
    checks.append(('mpc median per step', f'≤ {TARGET_MPC_MEDIAN_US:g} µs', mpc['median_us'],
                   mpc['median_us'] <= TARGET_MPC_MEDIAN_US, 'µs'))
    checks.append(('mpc p99 per step', f'≤ {TARGET_MPC_P99_US:g} µs', mpc['p99_us'],
                   mpc['p99_us'] <= TARGET_MPC_P99_US, 'µs'))
    parametrised = [name for name, row in rows.items()
                    if name.startswith('cvxpy') and not row['rebuilt']]
    if parametrised:
        fastest = min(parametrised, key=lambda name: rows[name]['median_us'])
        ratio = rows[fastest]['median_us'] / mpc['median_us']
        checks.append((f'{fastest} median / mpc median', f'≥ {TARGET_RATIO:g}×', ratio,
                       ratio >= TARGET_RATIO, '×'))
    result = [{'name': name, 'target': target, 'measured': measured, 'pass': bool(ok),
               'unit': unit, 'load': load} for name, target, measured, ok, unit in checks]
    print(f'{"target":34s} {"target":>10s} {"measured":>11s}  result  load')
    for row in result:
        print(f'{row["name"]:34s} {row["target"]:>10s} {row["measured"]:9.1f} {row["unit"]:2s} '
              f' {"pass" if row["pass"] else "FAIL":6s}  {row["load"]:.2f}')
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=1200, help='closed-loop steps per run')
    parser.add_argument('--cvxpy-steps', type=int, default=1200,
                        help='steps replayed into the parametrised cvxpy models')
    parser.add_argument('--rebuilt-steps', type=int, default=40,
                        help='steps replayed into the rebuilt-every-step cvxpy model (slow)')
    parser.add_argument('--no-cvxpy', action='store_true', help='skip the cvxpy baselines')
    parser.add_argument('--out', type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    scenario = load_scenario()
    load_before = os.getloadavg()[0]
    print(f'# paper closed loop from x̂0 = {list(scenario.estimator.initial_estimate)}, '
          f'{args.steps} steps, seed {scenario.seed}; load average {load_before:.2f} on '
          f'{os.cpu_count()} CPUs', flush=True)
    rows, times = {}, {}
    mpc_result = None
    for name in OURS:
        progress(f'  {name} ...')
        rows[name], times[name], result = run_ours(scenario, name, args.steps)
        if name == 'mpc':
            mpc_result = result
    if not args.no_cvxpy:
        for solver, rebuilt, steps in (('OSQP', False, args.cvxpy_steps),
                                       ('CLARABEL', False, args.cvxpy_steps),
                                       ('OSQP', True, args.rebuilt_steps),
                                       ('CLARABEL', True, args.rebuilt_steps)):
            name = f'cvxpy_{"rebuilt_" if rebuilt else ""}{solver.lower()}'
            progress(f'  {name} ({steps} steps) ...')
            rows[name], times[name] = run_cvxpy(scenario, mpc_states(mpc_result, steps),
                                                solver, rebuilt)
    load_after = os.getloadavg()[0]
    print()
    print_table(rows, rows['mpc']['median_us'])
    mpc = rows['mpc']
    osqp = mpc['osqp_steps']
    print(f'\nmpc: shortcut on {100 * mpc["shortcut_fraction"]:.1f} % of the steps; the '
          f'{mpc["steps"] - round(mpc["shortcut_fraction"] * mpc["steps"])} OSQP steps: median '
          f'{osqp["median_us"]:.0f} µs, p99 {osqp["p99_us"]:.0f} µs, iterations median '
          f'{mpc["iterations_median_osqp"]:.0f}, max {mpc["iterations_max"]}; slowest steps '
          f'{mpc["slowest_steps"]}; status {mpc["status"]}')
    print('\n# targets (issue 17)')
    checks = targets(rows, max(load_before, load_after))
    print('\n# one steady-state MPC step, µs (mean of repeated calls)')
    parts = breakdown(scenario)
    for label, value in parts.items():
        print(f'  {label:48s} {value:8.1f}')
    load_end = os.getloadavg()[0]
    print(f'\nload average: {load_before:.2f} before, {load_after:.2f} after the runs, '
          f'{load_end:.2f} at the end ({os.cpu_count()} CPUs)')
    args.out.mkdir(parents=True, exist_ok=True)
    report = {'rows': rows, 'targets': checks, 'breakdown_us': parts,
              'load_average': [load_before, load_after, load_end], 'cpus': os.cpu_count()}
    (args.out / 'bench_controllers.json').write_text(json.dumps(report, indent=2))
    save_ecdf(times, rows, ((TARGET_EXPLICIT_MEDIAN_US, 'p/pid/lqr median target', 'tab:gray'),
                            (TARGET_MPC_MEDIAN_US, 'mpc median target', 'tab:green'),
                            (TARGET_MPC_P99_US, 'mpc p99 target', 'tab:orange')),
              'Per-step controller time, paper closed loop', (load_before, load_after),
              args.out / 'bench_controllers.png')
    print(f'wrote {args.out / "bench_controllers.json"} and {args.out / "bench_controllers.png"}')
    return 0 if all(check['pass'] for check in checks) else 1


if __name__ == '__main__':
    sys.exit(main())
