"""The scorer's outputs: the printed table, comparisons, details; JSON, CSV and a PNG."""

from __future__ import annotations

from collections.abc import Sequence
import csv
import json
import math
from pathlib import Path

from uwoc_ros.analysis.score.bag_score import BagScore, _json_number

# Columns of the printed table (figure key, header, format).
TABLE_COLUMNS = (
    ('tracking_rmse_x2', 'rmse x̂2', '.4f'),
    ('tracking_rmse_x3', 'rmse x̂3', '.4f'),
    ('truth_tracking_rmse_x2', 'rmse x2', '.4f'),
    ('estimation_rmse_x2', 'est x2', '.4f'),
    ('window_tracking_rmse_x2', 'win x̂2', '.4f'),
    ('window_tracking_rmse_x3', 'win x̂3', '.4f'),
    ('max_abs_u', 'max|u|', '.3f'),
    ('u_violations', 'viol', '.0f'),
    ('control_energy', 'Σu²', '.2f'),
    ('change1_settling_time_s', 'settle s', '.2f'),
    ('change1_overshoot', 'overshoot', '.3f'),
    ('ber_met_fraction', 'BER met', '.3f'),
    ('longest_outage_s', 'outage s', '.1f'),
    ('deadline_misses', 'deadl', '.0f'),
    ('late_commands', 'late', '.0f'),
    ('estimator_rejections', 'rej', '.0f'),
    ('mpc_fallbacks', 'fallb', '.0f'),
    ('solve_time_p99_ms', 'p99 ms', '.3f'),
    ('missing_messages', 'missing', '.0f'),
    ('reacquire_time_s', 'reacq s', '.1f'),
    ('setpoint_mismatch_steps', 'sp≠', '.0f'),
)


def _format(value: float | None, spec: str, key: str = '') -> str:
    """A figure as printed: n/a when not available, ``never`` for a time never reached."""
    shown = _json_number(value, key)
    if shown is None:
        return 'n/a'
    return shown if isinstance(shown, str) else format(value, spec)


def run_label(path: str) -> str:
    """Short name of a run: the bag directory's name."""
    return Path(path).name or str(path)


def format_table(scores: Sequence[BagScore]) -> str:
    """One row per run, the key figures as columns (n/a where not available)."""
    columns = [c for c in TABLE_COLUMNS
               if any(c[0] in s.figures for s in scores)]
    header = ['run'] + [c[1] for c in columns]
    rows = [[run_label(s.bag) + (' (cut)' if s.truncated else '')]
            + [_format(s.figures.get(key), spec, key) for key, _, spec in columns]
            for s in scores]
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    lines = ['  '.join(cell.rjust(w) if i else cell.ljust(w)
                       for i, (cell, w) in enumerate(zip(row, widths)))
             for row in [header] + rows]
    lines.insert(1, '-' * len(lines[0]))
    return '\n'.join(lines)


def format_comparison(scores: Sequence[BagScore]) -> str:
    """Tracking RMSE of every run relative to the first (ratio), when several are scored."""
    if len(scores) < 2:
        return ''
    base = scores[0].figures
    lines = [f'relative to {run_label(scores[0].bag)}:']
    for score in scores[1:]:
        parts = []
        for key in ('tracking_rmse_x2', 'tracking_rmse_x3', 'max_abs_u', 'control_energy'):
            a, b = score.figures.get(key, math.nan), base.get(key, math.nan)
            parts.append(f'{key} ×{_format(a / b if b else math.nan, ".3f")}')
        lines.append(f'  {run_label(score.bag)}: ' + ', '.join(parts))
    return '\n'.join(lines)


def format_details(score: BagScore) -> str:
    """Notes, sources and per-topic gaps of one run."""
    lines = [f'{run_label(score.bag)}: {score.figures["steps"]:.0f} steps, '
             f'Δ = {score.figures["sample_period_s"]:g} s, u_max = {score.figures["u_max"]:g} '
             f'({score.sources.get("u_max")}), Vmin = {_format(score.figures["vmin_v"], ".4g")} '
             f'V ({score.sources.get("vmin_v")}), set-point from '
             f'{score.sources.get("setpoint")}, scored in {score.elapsed_s:.2f} s']
    lines += [f'  note: {note}' for note in score.notes]
    for topic, gaps in score.topic_gaps.items():
        lines.append(f'  {topic}: {gaps["count"]} msgs, steps {gaps["first_step"]}–'
                     f'{gaps["last_step"]}, missing {gaps["missing"]} in {gaps["gaps"]} gap(s) '
                     f'(longest {gaps["longest_gap"]}), duplicates {gaps["duplicates"]}'
                     + (f', after the run {gaps["after_run"]}' if gaps.get('after_run') else '')
                     + (f', foreign stamps {gaps["foreign_stamps"]}'
                        if gaps.get('foreign_stamps') else ''))
    for key in ('estimator_predict_only', 'solve_time_median_ms'):
        lines.append(f'  {key}: {_format(score.figures.get(key), ".4g")}')
    return '\n'.join(lines)


def _csv_value(value: float, key: str) -> str:
    """A figure in the CSV: empty when not available, ``never`` for a time never reached."""
    shown = _json_number(value, key)
    if shown is None:
        return ''
    return shown if isinstance(shown, str) else repr(value)


def write_outputs(scores: Sequence[BagScore], out_dir: str | Path) -> list[Path]:
    """``scores.json`` (everything), ``scores.csv`` (one flat row per run) and a PNG."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path = out_dir / 'scores.json'
    json_path.write_text(json.dumps([s.as_json() for s in scores], indent=2) + '\n')
    keys: list[str] = []
    for score in scores:
        keys += [k for k in score.figures if k not in keys]
    csv_path = out_dir / 'scores.csv'
    with csv_path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['bag', 'truncated', 'reacquire'] + keys)
        for score in scores:
            writer.writerow([score.bag, int(score.truncated), score.reacquire]
                            + [_csv_value(score.figures.get(k, math.nan), k) for k in keys])
    written = [json_path, csv_path]
    from uwoc_ros.analysis.plots import plot_bag_runs

    written.append(plot_bag_runs(
        [(run_label(s.bag), s.arrays, s.figures['u_max']) for s in scores if s.arrays],
        out_dir / 'runs.png'))
    return written
