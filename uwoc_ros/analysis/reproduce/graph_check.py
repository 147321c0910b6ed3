"""The reproduction's cross-check through the ROS graph: one seed per controller, run by the
graph's own executable (``uwoc_graph``, a subprocess: the analysis imports no graph code and
no rclpy), its bag scored offline and compared with the in-process simulator."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

import numpy as np

from uwoc_ros.analysis.reproduce.cells import LABELS
from uwoc_ros.analysis.score.bag_score import score_bag
from uwoc_ros.core.scoring import score_run
from uwoc_ros.core.sim import simulate
from uwoc_ros.core.units import round_trip_state
from uwoc_ros.core.world.link import minimum_voltage_v
from uwoc_ros.params import load_scenario

#: The graph runner's console script (``uwoc_graph``) and its module, if not on PATH.
GRAPH_EXECUTABLE = 'uwoc_graph'
GRAPH_MODULE = 'uwoc_ros.graph.runner'
#: Figures compared between the graph's bag and the in-process run.
COMPARED = ('tracking_rmse_x2', 'tracking_rmse_x3', 'max_abs_u', 'estimation_rmse_x2')


@dataclass
class GraphCheck:
    """One controller run through the ROS graph and scored from its bag."""

    controller: str
    status: str
    graph: dict[str, float] = field(default_factory=dict)
    in_process: dict[str, float] = field(default_factory=dict)
    max_abs_difference: float = math.nan
    wall_s: float = 0.0


def graph_command() -> list[str]:
    """The command that runs a pair's graph: ``uwoc_graph``, else ``python -m
    uwoc_ros.graph.runner`` (a colcon install keeps console scripts off PATH)."""
    executable = shutil.which(GRAPH_EXECUTABLE)
    return [executable] if executable else [sys.executable, '-m', GRAPH_MODULE]


def graph_runner_available() -> tuple[bool, str]:
    """Whether the graph runner's module is installed with this package (and why not)."""
    runner = Path(__file__).resolve().parents[2] / 'graph' / 'runner.py'
    if not runner.is_file():
        return False, f'graph runner not available ({runner} missing)'
    return True, ''


def run_graph(controller: str, params: Sequence[str], bag_dir: Path, log_dir: Path,
              env: dict[str, str], timeout_s: float = 300.0) -> tuple[int, str]:
    """Run one lockstep pair with ``uwoc_graph`` to completion; (exit code, its output)."""
    command = [*graph_command(), '--ns', f'/reproduce_{os.getpid()}', '--mode', 'lockstep',
               '--controller', controller, '--bag', str(bag_dir), '--log-dir', str(log_dir),
               '--timeout', str(timeout_s)]
    for path in params:
        command += ['--params', path]
    try:
        done = subprocess.run(command, env=env, capture_output=True, text=True,
                              timeout=timeout_s + 60.0)
    except subprocess.TimeoutExpired as error:
        raise RuntimeError(f'{GRAPH_EXECUTABLE} did not finish in {timeout_s + 60:.0f} s') \
            from error
    return done.returncode, done.stdout + done.stderr


def _check(controller: str, files: Sequence[str], work_dir: Path, env: dict[str, str]
           ) -> GraphCheck:
    """One controller: the graph's bag against the in-process simulator, same scenario."""
    started = time.perf_counter()
    scenario = load_scenario(files).with_overrides(**{'controller.name': controller})
    bag_dir = work_dir / f'graph_{controller}'
    shutil.rmtree(bag_dir, ignore_errors=True)
    try:
        code, output = run_graph(controller, files, bag_dir, work_dir / f'logs_{controller}',
                                 env)
        scored = score_bag(bag_dir, scenario=scenario)
    except (ValueError, RuntimeError, OSError) as error:
        return GraphCheck(controller, f'graph run failed: {error}')
    result = simulate(scenario, controller, seeds=[scenario.seed])
    reference = score_run(estimate=result.estimate[0], setpoint_rad=result.setpoint_rad,
                          command=result.command[0], sample_period_s=scenario.sample_period_s,
                          u_max=scenario.controller.u_max, truth=result.truth[0],
                          raw_command=result.raw_command[0], vd=result.vd[0],
                          vmin_v=minimum_voltage_v(scenario.link))
    arrays = scored.arrays
    samples = min(len(arrays.estimate), result.estimate.shape[1])
    # the bag holds x̂ in SI units: the simulator's x̂ as the estimate topic carries it
    carried = round_trip_state(result.estimate[0, :samples], scenario.sample_period_s)
    difference = float(np.nanmax(np.abs(arrays.estimate[:samples] - carried)))
    exits = ', '.join(line.strip() for line in output.splitlines() if ': exit ' in line)
    status = 'ok' if code == 0 and arrays.steps == result.steps else (
        f'{GRAPH_EXECUTABLE} exit {code} ({exits}), {arrays.steps} of {result.steps} steps')
    return GraphCheck(controller, status, {k: scored.figures[k] for k in COMPARED},
                      {k: reference[k] for k in COMPARED}, difference,
                      time.perf_counter() - started)


def run_graph_checks(params_files: Sequence[str], controllers: Sequence[str], steps: int,
                     work_dir: Path, domain_id: int = 67,
                     progress: Callable[[str], None] | None = None) -> list[GraphCheck]:
    """One seed per controller through the graph (lockstep, private ROS_DOMAIN_ID), the bag
    scored by :func:`uwoc_ros.analysis.score.bag_score.score_bag`, against the in-process run.

    Needs the graph runner (:func:`graph_command`); otherwise every check says why not.
    """
    available, why = graph_runner_available()
    if not available:
        return [GraphCheck(c, why) for c in controllers]
    work_dir.mkdir(parents=True, exist_ok=True)
    files = [str(Path(p).resolve()) for p in params_files]
    steps_file = work_dir / 'steps.yaml'
    steps_file.write_text(f'/**:\n  ros__parameters:\n    steps: {int(steps)}\n')
    files.append(str(steps_file))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    checks = []
    for controller in controllers:
        check = _check(controller, files, work_dir, env)
        checks.append(check)
        if progress:
            progress(f'graph {LABELS[controller]}: {check.status}, max |x̂_graph − x̂_sim| = '
                     f'{check.max_abs_difference:.3g} ({check.wall_s:.1f} s)')
    return checks
