"""The field MPC's figures do not depend on the BLAS thread count (issue 16).

The same sweep task run in two fresh processes, one with OpenBLAS on 1 thread and one on 2,
must give bit-identical scores (before the fix they differed in the last bits: LAPACK's
threaded LU of the unconstrained plan's KKT system, ``FieldQp.G``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CHILD = """
import json, sys
from uwoc_ros.analysis import sweep
from uwoc_ros.analysis.sweep_grid import load_grid
protocols = load_grid(sys.argv[1])
plan = sweep.plan_sweep(protocols, ['scanning_mpc'], 2, 12, {})
results = sweep.execute(plan.tasks, jobs=1)
print(json.dumps([{k: repr(v) for k, v in r.scores.items()} for r in results]))
"""
GRID = """
protocols:
  field:
    params: {config}/field.yaml
    distance_m: [2.0, 5.0]
    los_rate_deg_s: [0.0]
    fading: [0.1]
"""


def _scores(grid: Path, threads: int) -> list:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads),
               MKL_NUM_THREADS=str(threads))
    proc = subprocess.run([sys.executable, '-c', CHILD, str(grid)], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def test_scanning_mpc_is_identical_on_one_and_two_blas_threads(tmp_path):
    grid = tmp_path / 'grid.yaml'
    grid.write_text(GRID.format(config=ROOT / 'config'))
    one, two = _scores(grid, 1), _scores(grid, 2)
    assert len(one) == 2 and all(float(s['runs']) == 2 for s in one)
    assert one == two


def test_the_unconstrained_plan_is_identical_on_one_and_two_blas_threads():
    code = ('import hashlib; from uwoc_ros.core.control.field_model import FieldControlSettings;'
            'from uwoc_ros.core.control.field_mpc import FieldQp;'
            'print(hashlib.sha256(FieldQp(FieldControlSettings()).G.tobytes()).hexdigest())')
    digests = set()
    for threads in (1, 2):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
        proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                              cwd=ROOT, env=env, timeout=120)
        assert proc.returncode == 0, proc.stderr
        digests.add(proc.stdout.strip())
    assert len(digests) == 1


def _mpc_field_run(monkeypatch, solve_unused: bool):
    from uwoc_ros.analysis import sweep
    from uwoc_ros.analysis.sweep_grid import GridPoint
    from uwoc_ros.core.control.agent_pairs import make_agent_pair
    from uwoc_ros.core.control.field_mpc import FieldMpcController
    from uwoc_ros.core.field_loop import run_field

    monkeypatch.setattr(FieldMpcController, 'solve_unused', solve_unused)
    point = GridPoint('field', 0, 5.0, 5.0, 0.0, 'los_turn', 'clear_ocean', None, 0.0)
    path = ROOT / 'config' / 'field.yaml'
    config = sweep.load_field_config(sweep.scenario_params(str(path), {}, point), [path])[0]
    agents = make_agent_pair('scanning_mpc', config)
    record = run_field(config, agents, range(3), steps=120)
    counts = {key: sum(int(np.sum(getattr(a.controller, key))) for a in agents)
              for key in ('solve_count', 'active_set_count', 'skipped_count',
                          'saturation_count')}
    return record, counts


def test_held_runs_cost_no_solve_and_change_no_used_command(monkeypatch):
    """At 5 deg/s the loop loses the LOS and our agent holds its centre; the MPC then solves
    nothing for those runs. Against the reference that solves them too (and then clears their
    warm starts the same way), every figure is bit-identical, with fewer solves."""
    skipped, fast = _mpc_field_run(monkeypatch, False)
    solved, slow = _mpc_field_run(monkeypatch, True)
    assert np.array_equal(skipped.pointing_error_rad, solved.pointing_error_rad)
    assert np.array_equal(skipped.gimbal_angle_rad, solved.gimbal_angle_rad)
    assert fast['saturation_count'] == slow['saturation_count']
    assert fast['skipped_count'] == slow['skipped_count'] > 0
    work = fast['solve_count'] + fast['active_set_count']
    assert work < slow['solve_count'] + slow['active_set_count']
