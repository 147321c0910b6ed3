"""Re-run the estimator offline on a recorded bag with other parameters, and score both.

The recorded Vd_k, ψ_k and applied commands go through the core
:class:`~uwoc_ros.core.estimation.scanning_ekf.ScanningEkf` built from other estimator
parameters (``--params FILE``, ``-p estimator.xxx=VALUE`` of ``uwoc_replay --reestimate``); the
new estimate is scored against the recorded truth next to the recorded estimate (offline
estimator tuning, no ROS graph).
"""

from __future__ import annotations

from collections.abc import Sequence
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uwoc_ros.analysis.score.align import RunArrays
from uwoc_ros.analysis.score.bag_score import score_bag
from uwoc_ros.analysis.score.figures import parse_window, score_arrays
from uwoc_ros.core.estimation.scanning_ekf import ScanningEkf
from uwoc_ros.core.schema import EstimatorConfig
from uwoc_ros.core.units import round_trip_state
from uwoc_ros.params import load_scenario


def reestimate(vd: np.ndarray, psi: np.ndarray, applied: np.ndarray,
               config: EstimatorConfig) -> np.ndarray:
    """Run the scanning EKF over recorded samples, as the simulator's loop does.

    Parameters
    ----------
    vd, psi : ndarray, shape (N + 1,)
        Vd_k and ψ_k of samples 0 … N (NaN: missing, rejected by the filter).
    applied : ndarray, shape (N,)
        u_k applied between samples k and k + 1.
    config : EstimatorConfig

    Returns
    -------
    ndarray, shape (N + 1, 3)
        x̂_0 … x̂_N.
    """
    vd = np.asarray(vd, dtype=float)
    psi = np.asarray(psi, dtype=float)
    applied = np.asarray(applied, dtype=float)
    if not len(vd) == len(psi) == len(applied) + 1:
        raise ValueError(f'reestimate: need N + 1 samples and N commands, got {len(vd)}, '
                         f'{len(psi)}, {len(applied)}')
    ekf = ScanningEkf(config, 1)
    estimate = np.empty((len(vd), 3))
    ekf.first_sample(vd[:1], psi[:1])
    estimate[0] = ekf.x[0]
    for k in range(len(applied)):
        ekf.step(applied[k:k + 1], vd[k + 1:k + 2], psi[k + 1:k + 2])
        estimate[k + 1] = ekf.x[0]
    return estimate


def recorded_inputs(arrays: RunArrays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Vd, ψ, applied u) of aligned bag arrays for :func:`reestimate`.

    The applied command u_k is the photodiode's ``applied_command`` of sample k + 1 (what the
    channel applied), else the command topic.

    Raises
    ------
    ValueError
        If the bag has no photodiode topic.
    """
    if arrays.vd is None or arrays.psi is None:
        raise ValueError('re-estimation needs the photodiode topic (Vd, ψ, applied command)')
    applied = arrays.command.copy()
    if arrays.applied is not None:
        recorded = arrays.applied[1:arrays.steps + 1]
        applied = np.where(np.isfinite(recorded), recorded, applied)
    return arrays.vd, arrays.psi, applied


def parse_assignment(text: str) -> tuple[str, Any]:
    """``name=value`` with a YAML value (``-p estimator.process_noise_cov_diag=[1,1,1]``).

    Raises
    ------
    ValueError
        Without ``=``.
    """
    name, sep, value = text.partition('=')
    if not sep or not name:
        raise ValueError(f'-p {text!r}: expected name=value')
    name = name.strip()
    return name, yaml.safe_load(value)


def reestimate_bag(path: str | Path, params_files: Sequence[str] = (),
                   overrides: dict[str, Any] | None = None, *, namespace: str | None = None,
                   u_max: float | None = None, window_s: str | None = None
                   ) -> dict[str, Any]:
    """Re-run the estimator on a bag with other parameters and score both estimates.

    Returns a mapping with ``recorded`` and ``reestimated`` figures, the new ``estimate``
    (N + 1, 3), the aligned ``arrays``, the largest difference to the recorded estimate
    ``max_abs_difference``, and the ``scenario`` used.
    """
    scenario = load_scenario(params_files, overrides, overrides_source='-p')
    recorded = score_bag(path, u_max=u_max, window_s=window_s, namespace=namespace,
                         scenario=scenario)
    arrays = recorded.arrays
    vd, psi, applied = recorded_inputs(arrays)
    estimate = reestimate(vd, psi, applied, scenario.estimator)
    new_arrays = RunArrays(**{**vars(arrays), 'estimate': estimate})
    figures = score_arrays(new_arrays, recorded.figures['u_max'], recorded.figures['vmin_v'],
                           parse_window(window_s, arrays.sample_period_s))
    # the recording holds x̂ as the estimate topic carries it (SI): compare alike
    difference = np.abs(round_trip_state(estimate, arrays.sample_period_s) - arrays.estimate)
    return {'recorded': recorded.figures, 'reestimated': figures, 'estimate': estimate,
            'arrays': arrays, 'scenario': scenario, 'truncated': recorded.truncated,
            'max_abs_difference': float(np.nanmax(difference)) if difference.size else math.nan}


def format_reestimate(report: dict[str, Any]) -> str:
    """The recorded and re-estimated figures side by side."""
    keys = ('tracking_rmse_x2', 'tracking_rmse_x3', 'truth_tracking_rmse_x2',
            'estimation_rmse_x1', 'estimation_rmse_x2', 'estimation_rmse_x3',
            'window_estimation_rmse_x2', 'window_tracking_rmse_x2', 'convergence_steps_x2')
    lines = [f'{"figure":28s} {"recorded":>12s} {"re-estimated":>12s}']
    for key in keys:
        if key in report['reestimated'] or key in report['recorded']:
            lines.append(f'{key:28s} {report["recorded"].get(key, math.nan):12.6f} '
                         f'{report["reestimated"].get(key, math.nan):12.6f}')
    lines.append(f'max |x̂_new − x̂_recorded| = {report["max_abs_difference"]:.3g}')
    return '\n'.join(lines)

