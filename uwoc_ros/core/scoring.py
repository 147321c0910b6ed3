"""Scores of one closed-loop run, shared by the in-process simulator and the bag scorer.

Conventions (docs/interpretation.md):

* *tracking RMSE* is the RMSE of the estimate x̂ against the set-point over the steps the
  controller acted on (x̂_0 … x̂_{N−1}); it is the metric of the paper's Tables II–IV (NOTES
  item 11). The same figure of the truth is ``truth_tracking_rmse``.
* *estimation RMSE* is x̂ against the truth over the same steps.
* a signal has *settled* at the first step after which it stays within ``band`` of its target
  until the end of the segment; settling is reported in steps and seconds.

Arrays are indexed by step; a window ``(start, stop)`` is a half-open step range.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

import numpy as np

DEFAULT_SETTLING_BAND = 0.05  # fraction of the set-point step (or of the initial deviation)


def _window(length: int, window: tuple[int, int] | None) -> slice:
    if window is None:
        return slice(0, length)
    start, stop = window
    if not 0 <= start < stop:
        raise ValueError(f'window must satisfy 0 <= start < stop, got {window!r}')
    return slice(start, min(stop, length))


def rmse(values, reference, window: tuple[int, int] | None = None) -> np.ndarray:
    """Root-mean-square of ``values − reference`` over steps (axis 0), ignoring NaN samples.

    Parameters
    ----------
    values, reference : array_like, shape (N, ...)
    window : (int, int), optional
        Half-open step range.
    """
    values = np.asarray(values, dtype=float)
    reference = np.broadcast_to(np.asarray(reference, dtype=float), values.shape)
    part = _window(len(values), window)
    error = values[part] - reference[part]
    if error.size == 0:
        return np.full(values.shape[1:], np.nan)
    with np.errstate(invalid='ignore'):
        return np.sqrt(np.nanmean(error ** 2, axis=0))


def settling_step(signal, target: float, band: float, start: int = 0,
                  stop: int | None = None) -> int | None:
    """Steps after ``start`` until ``signal`` stays within ``band`` of ``target`` up to ``stop``.

    Returns ``None`` when it never settles inside the segment.
    """
    signal = np.asarray(signal, dtype=float)
    stop = len(signal) if stop is None else min(stop, len(signal))
    segment = signal[start:stop]
    if segment.size == 0:
        return None
    outside = ~(np.abs(segment - target) <= band)
    if not outside.any():
        return 0
    last_outside = int(np.flatnonzero(outside)[-1])
    if last_outside == len(segment) - 1:
        return None
    return last_outside + 1


def overshoot_fraction(signal, initial: float, target: float, start: int = 0,
                       stop: int | None = None) -> float:
    """Largest excursion beyond ``target`` away from ``initial``, as a fraction of the step."""
    step_size = target - initial
    if step_size == 0.0:
        return 0.0
    signal = np.asarray(signal, dtype=float)
    segment = signal[start:stop]
    if segment.size == 0:
        return math.nan
    beyond = (segment - target) * math.copysign(1.0, step_size)
    return max(0.0, float(np.nanmax(beyond)) / abs(step_size))


def longest_run(mask) -> int:
    """Length of the longest run of True in a 1-D boolean array."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return 0
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return int(np.max(edges[1::2] - edges[::2]))


def setpoint_segments(setpoint) -> list[tuple[int, float, float]]:
    """(step, old value, new value) for every change of a set-point series."""
    setpoint = np.asarray(setpoint, dtype=float)
    changes = np.flatnonzero(np.diff(setpoint) != 0.0) + 1
    return [(int(k), float(setpoint[k - 1]), float(setpoint[k])) for k in changes]


def step_response(signal, setpoint, sample_period_s: float,
                  band_fraction: float = DEFAULT_SETTLING_BAND) -> list[dict[str, float]]:
    """Settling and overshoot after each set-point change.

    Returns one dict per change: ``step``, ``from``, ``to``, ``settling_steps``,
    ``settling_time_s`` (NaN when it never settles before the next change), ``overshoot``.
    """
    signal = np.asarray(signal, dtype=float)
    changes = setpoint_segments(setpoint)
    results = []
    for index, (step, old, new) in enumerate(changes):
        stop = changes[index + 1][0] if index + 1 < len(changes) else len(signal)
        band = band_fraction * abs(new - old)
        settle = settling_step(signal, new, band, step, stop)
        results.append({
            'step': float(step), 'from': old, 'to': new,
            'settling_steps': math.nan if settle is None else float(settle),
            'settling_time_s': math.nan if settle is None else settle * sample_period_s,
            'overshoot': overshoot_fraction(signal, old, new, step, stop),
        })
    return results


def convergence_steps(signal, target: float, band_fraction: float = DEFAULT_SETTLING_BAND,
                      stop: int | None = None) -> int | None:
    """Steps until ``signal`` stays within ``band_fraction`` × |signal[0] − target| of target."""
    signal = np.asarray(signal, dtype=float)
    band = band_fraction * abs(signal[0] - target)
    return settling_step(signal, target, band, 0, stop)


def score_run(*, estimate, setpoint_rad, command, sample_period_s: float, u_max: float,
              truth=None, raw_command=None, vd=None, vmin_v: float | None = None,
              window: tuple[int, int] | None = None,
              band_fraction: float = DEFAULT_SETTLING_BAND) -> dict[str, float]:
    """All the scores of one run as a flat mapping of named figures.

    Parameters
    ----------
    estimate : array_like, shape (N, 3) or (N + 1, 3)
        x̂_k; only the first N rows (those the controller acted on) are scored.
    setpoint_rad : array_like, shape (N,) or longer
        x2 set-point r_k (the x3 set-point is 0).
    command : array_like, shape (N,)
        Applied u_k.
    sample_period_s : float
        Δ.
    u_max : float
        Input bound.
    truth : array_like, shape (N, 3), optional
    raw_command : array_like, shape (N,), optional
        Requested command (before clipping); violations are counted on it.
    vd : array_like, shape (N,), optional
        Measured Vd_k for the link-quality figures.
    vmin_v : float, optional
        Vmin of the BER target.
    window : (int, int), optional
        Half-open step range for the RMSE figures.
    """
    command = np.asarray(command, dtype=float)
    n_steps = len(command)
    estimate = np.asarray(estimate, dtype=float)[:n_steps]
    reference = np.zeros((n_steps, 2))
    reference[:, 0] = np.asarray(setpoint_rad, dtype=float)[:n_steps]
    requested = command if raw_command is None else np.asarray(raw_command, dtype=float)
    scores: dict[str, float] = {'steps': float(n_steps)}
    tracking = rmse(estimate[:, 1:3], reference, window)
    scores['tracking_rmse_x2'], scores['tracking_rmse_x3'] = map(float, tracking)
    if truth is not None:
        truth = np.asarray(truth, dtype=float)[:n_steps]
        truth_tracking = rmse(truth[:, 1:3], reference, window)
        scores['truth_tracking_rmse_x2'], scores['truth_tracking_rmse_x3'] = map(
            float, truth_tracking)
        estimation = rmse(estimate, truth, window)
        for index in range(3):
            scores[f'estimation_rmse_x{index + 1}'] = float(estimation[index])
    violations = np.abs(requested) > u_max + 1e-9
    scores['max_abs_u'] = float(np.nanmax(np.abs(requested))) if n_steps else math.nan
    scores['u_violations'] = float(np.count_nonzero(violations))
    scores['u_violation_fraction'] = float(np.mean(violations)) if n_steps else math.nan
    scores['control_energy'] = float(np.nansum(command ** 2))
    for state, column in (('x2', 1), ('x3', 2)):
        converged = convergence_steps(estimate[:, column], reference[0, column - 1],
                                      band_fraction)
        scores[f'convergence_steps_{state}'] = math.nan if converged is None else converged
    for index, response in enumerate(step_response(estimate[:, 1], reference[:, 0],
                                                   sample_period_s, band_fraction)):
        for key in ('step', 'to', 'settling_steps', 'settling_time_s', 'overshoot'):
            scores[f'change{index + 1}_{key}'] = response[key]
    if vd is not None and vmin_v is not None:
        # The photodiode's own samples include the scan offset ψ: with ψ read as radians the
        # scan itself breaks the link much of the time (docs/interpretation.md).
        vd = np.asarray(vd, dtype=float)[:n_steps]
        met = vd >= vmin_v
        scores['ber_met_fraction'] = float(np.mean(met)) if n_steps else math.nan
        scores['longest_outage_steps'] = float(longest_run(~met))
        scores['longest_outage_s'] = scores['longest_outage_steps'] * sample_period_s
        if truth is not None:
            # The same target for the aligned beam, x1 cos(x2) (eq. 19 without ψ and noise).
            aligned = truth[:, 0] * np.cos(truth[:, 1]) >= vmin_v
            scores['aligned_ber_met_fraction'] = float(np.mean(aligned)) if n_steps else math.nan
            scores['aligned_longest_outage_s'] = longest_run(~aligned) * sample_period_s
    return scores


def summarize(rows: Sequence[dict[str, float]]) -> dict[str, tuple[float, float]]:
    """Mean and standard deviation of every figure over runs (e.g. over seeds)."""
    keys = [key for key in rows[0] if all(key in row for row in rows)]
    summary = {}
    for key in keys:
        values = np.array([row[key] for row in rows], dtype=float)
        finite = values[np.isfinite(values)]
        summary[key] = ((float(finite.mean()), float(finite.std()))
                        if finite.size else (math.nan, math.nan))
    return summary


def reacquire_steps(estimate_x2, truth_x2, setpoint_rad, fault_end: int, band_rad: float,
                    stop: int | None = None) -> int | None:
    """Steps from ``fault_end`` until the alignment is re-acquired (issue 6).

    Re-acquired at the first step from which both |x̂2 − r| and |x2 − r| stay within
    ``band_rad`` up to ``stop`` (a missing sample, NaN, counts as outside). Returns ``None``
    when it never happens inside the segment.
    """
    estimate_x2 = np.asarray(estimate_x2, dtype=float)
    truth_x2 = np.asarray(truth_x2, dtype=float)
    n = min(len(estimate_x2), len(truth_x2))
    setpoint = np.asarray(setpoint_rad, dtype=float)
    setpoint = np.full(n, float(setpoint)) if setpoint.ndim == 0 else setpoint[:n]
    with np.errstate(invalid='ignore'):
        deviation = np.maximum(np.abs(estimate_x2[:n] - setpoint),
                               np.abs(truth_x2[:n] - setpoint))
    deviation = np.where(np.isfinite(estimate_x2[:n]) & np.isfinite(truth_x2[:n]), deviation,
                         np.inf)
    settle = settling_step(deviation, 0.0, band_rad, fault_end, stop)
    return settle
