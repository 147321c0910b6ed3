"""Bad parameters at start (issue 6): every node exits with code 2 and a message naming the key.

Complements ``test_nodes_params.py::test_controller_node_rejects_bad_start_parameters`` (the
controller's name, u_max, steps, MPC horizon) with the other nodes, the reliability parameters,
types, positive-definite matrices and params files. The nodes start in parallel.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    # (node, ros args, text the error names)
    ('estimator', ['-p', 'validation.vd_max_v:=-1.0'], 'validation.vd_max_v'),
    ('estimator', ['-p', 'validation.vd_min_v:=200.0'], 'validation.vd_min_v'),
    ('estimator', ['-p', 'validation.psi_tolerance_rad:=-1e-3'],
     'validation.psi_tolerance_rad'),
    ('estimator', ['-p', 'checkpoint_max_gap_steps:=1.5'], 'checkpoint_max_gap_steps'),
    ('estimator', ['-p', 'estimator.initial_covariance_diag:=[1.0, -1.0, 1.0]'],
     'estimator.initial_covariance_diag'),                      # P0 not positive definite
    ('channel', ['-p', 'fault.fade_gain:=-1.0'], 'fault.fade_gain'),
    ('channel', ['-p', 'fault.vd_nan_steps:=-3'], 'fault.vd_nan_steps'),
    ('channel', ['-p', 'command_timeout_s:=0.0'], 'command_timeout_s'),
    ('channel', ['-p', 'actuator.hard_limit:=1.0'], 'actuator.hard_limit'),   # < u_max 1.5
    ('channel', ['-p', 'channel_checkpoint_max_age_s:=-1.0'], 'channel_checkpoint_max_age_s'),
    ('estimator', ['-p', 'restart_rate_variance:=0.0'], 'restart_rate_variance'),
    ('controller', ['-p', 'covariance_gate.max_rate_variance:=0.0'],
     'covariance_gate.max_rate_variance'),
    ('channel', ['-p', 'steps:=abc'], "'steps'"),               # wrong type
    ('controller', ['-p', 'stale_estimate_timeout_s:=0.0'], 'stale_estimate_timeout_s'),
    ('controller', ['-p', 'controller.lqr.q_diag:=[1.0]'], 'controller.lqr.q_diag'),
    ('controller', ['-p', 'controller.lqr.r:=-5.0'], 'controller.lqr.r'),
    ('recorder', ['-p', 'chunk_size:=0'], 'chunk_size'),
    ('transmitter', ['-p', 'motion.kind:=wobble'], 'motion.kind'),
    ('estimator', ['FILE:estimator:\n      measurement_noise_cov_diag: [100.0, 0.0]'],
     'estimator.measurement_noise_cov_diag'),                   # R not positive definite
    ('controller', ['FILE:controller:\n      u_max: -2.0'], 'controller.u_max'),
    # unknown to the whole schema (a typo): named, whether the node would use it or not
    ('estimator', ['-p', 'validation.vd_max:=1.0'], 'validation.vd_max'),
    ('recorder', ['FILE:plant:\n      initial_stat: [1.0, 2.0, 3.0]'], 'plant.initial_stat'),
]


def test_bad_start_parameters_name_the_key(tmp_path):
    """Each case: exit code 2, ``configuration error`` and the key in stderr."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(102 + os.getpid() % 19),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', UWOC_SKIP_SETUP='1')
    processes = []
    for index, (node, args, _) in enumerate(CASES):
        if args[0].startswith('FILE:'):
            path = tmp_path / f'bad{index}.yaml'
            path.write_text('/**:\n  ros__parameters:\n    ' + args[0][len('FILE:'):] + '\n')
            args = ['--params-file', str(path)]
        processes.append(subprocess.Popen(
            [sys.executable, '-m', f'uwoc_ros.nodes.{node}', '--ros-args', *args], env=env,
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    failures = []
    for (node, args, key), process in zip(CASES, processes):
        try:
            _, stderr = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            _, stderr = process.communicate()
        if process.returncode != 2 or 'configuration error' not in stderr or key not in stderr:
            failures.append((node, args, process.returncode, stderr[-400:]))
    assert not failures, failures
