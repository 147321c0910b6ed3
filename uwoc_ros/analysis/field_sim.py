"""The field world in-process: run agents over many runs, print and plot the field figures.

``uwoc_sim --params config/field.yaml`` dispatches here (``world.model: field``). Every agent
runs on the same runs, hence the same random draws (fading, bubbles, noise), side by side.
Writes, with ``--out DIR``: ``field_scores.json``, ``field_scores.csv`` (one column per agent)
and ``field_timeseries.png`` (pointing error, Vd and window BER over time of the first run,
both robots, every agent).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import csv
import json
import math
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

from uwoc_ros.core.control.agent_pairs import get_agent_pair, make_agent_pair
from uwoc_ros.core.control.field_agents import estimator_tuning
from uwoc_ros.core.field_loop import FieldRecord, merge_records, run_field
from uwoc_ros.core.field_scoring import score_field
from uwoc_ros.core.world.field_schema import (
    HARDWARE_GROUPS,
    ROBOT_NAMES,
    FieldConfig,
    field_config_from_params,
)

#: (key, label, format) of the printed table; {r} is a robot, {l} a link.
TABLE_ROWS = (
    ('availability_{l}', 'availability {l}', '{:.4%}'),
    ('availability_{l}_after_lock', 'availability {l}, after lock', '{:.4%}'),
    ('error_{r}_mean_deg', 'error {r}: mean of last 20 % [°]', '{:.3f}'),
    ('error_{r}_rms_deg', 'error {r}: RMS [°]', '{:.3f}'),
    ('error_{r}_p95_deg', 'error {r}: p95 [°]', '{:.3f}'),
    ('centre_error_{r}_mean_deg', 'scan-centre error {r}: mean [°]', '{:.3f}'),
    ('locked_fraction', 'runs locked', '{:.1%}'),
    ('acquisition_median_s', 'acquisition median [s]', '{:.2f}'),
    ('acquisition_p99_s', 'acquisition p99 [s]', '{:.2f}'),
    ('diverged_runs', 'diverged runs', '{:.0f}'),
    ('ber_{d}', 'measured BER {d}', '{:.3e}'),
    ('ber_{d}_after_lock', 'measured BER {d}, after lock', '{:.3e}'),
    ('outages_{l}_per_run', 'outages {l} per run', '{:.2f}'),
    ('outage_{l}_longest_s', 'longest outage {l} [s]', '{:.2f}'),
    ('outage_{l}_total_s_per_run', 'outage time {l} per run [s]', '{:.2f}'),
    ('effort_{r}_rms_accel_deg_s2', 'gimbal {r}: RMS accel [°/s²]', '{:.2f}'),
    ('effort_{r}_travel_deg_per_run', 'gimbal {r}: travel per run [°]', '{:.1f}'),
    ('effort_{r}_limited_fraction', 'gimbal {r}: samples at a limit', '{:.2%}'),
)

#: The rows of the main job's field table (``uwoc_main``, README): a short cut of the above.
MAIN_JOB_ROWS = tuple(row for row in TABLE_ROWS if row[0] in (
    'availability_{l}', 'availability_{l}_after_lock', 'error_{r}_mean_deg', 'locked_fraction',
    'acquisition_median_s', 'acquisition_p99_s', 'ber_{d}', 'outage_{l}_longest_s'))
#: The agents of the main job's field table: the oracle (true pointing error: the ceiling)
#: and frozen gimbals (no control), until the estimator and controllers of issues 15/16 land.
MAIN_JOB_AGENTS = ('oracle', 'frozen')


def read_waypoints(path_text: str, search_dirs: Sequence[Path]) -> np.ndarray:
    """Rows (t, x, y, z[, roll, pitch, yaw]) of a waypoint CSV (header line optional).

    Raises
    ------
    ValueError
        Naming the file if it cannot be found or read.
    """
    candidates = [Path(path_text)] + [directory / path_text for directory in search_dirs]
    for candidate in candidates:
        if candidate.is_file():
            try:
                table = np.genfromtxt(candidate, delimiter=',', dtype=float,
                                      skip_header=_header_lines(candidate))
            except ValueError as error:
                raise ValueError(f'{candidate}: cannot read waypoints: {error}') from error
            table = np.atleast_2d(table)
            if table.shape[1] not in (4, 7) or not np.all(np.isfinite(table)):
                raise ValueError(f'{candidate}: waypoints need 4 or 7 numeric columns '
                                 f'(t, x, y, z[, roll, pitch, yaw])')
            return table
    raise ValueError(f'waypoints file {path_text!r} not found (looked in '
                     f'{", ".join(str(c) for c in candidates)})')


def _header_lines(path: Path) -> int:
    first = path.read_text().splitlines()[:1]
    try:
        [float(cell) for cell in first[0].split(',')] if first else None
    except ValueError:
        return 1
    return 0


def load_field_config(params: Mapping[str, Any], sources: Sequence[str | Path] = ()
                      ) -> tuple[FieldConfig, tuple[np.ndarray | None, np.ndarray | None]]:
    """The validated field scenario of a flat parameter mapping and its waypoint tables (the
    ``field.estimator.*`` keys checked against each other here too, whatever the agents)."""
    source = ', '.join(str(s) for s in sources)
    config = field_config_from_params(params, source)
    estimator_tuning(config)
    dirs = [Path(s).resolve().parent for s in sources]
    waypoints = tuple(read_waypoints(robot.motion.waypoints_csv, dirs)
                      if robot.motion.kind == 'waypoints' else None for robot in config.robots)
    return config, waypoints  # type: ignore[return-value]


def make_agents(name: str, config: FieldConfig) -> list:
    """Robot A's and robot B's agent of a registered pair (``core/control/agent_pairs.py``)."""
    return list(make_agent_pair(name, config))


class ProgressBar:
    """A one-line progress bar on stderr (the one of the moment the bar is made, not of the
    import: a captured stderr may be closed since): bar, percent, rate and time left."""

    def __init__(self, label: str, total: int, work_per_step: int, stream=None,
                 unit: str = 'steps') -> None:
        self.label, self.total, self.work, self.unit = label, total, work_per_step, unit
        self.stream = sys.stderr if stream is None else stream
        self.started = time.perf_counter()
        self._last = -1.0

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if done < total and now - self._last < 0.2:
            return
        self._last = now
        elapsed = now - self.started
        fraction = done / total
        bar = '#' * int(30 * fraction)
        left = elapsed / fraction - elapsed if fraction > 0 else math.inf
        rate = self.work * done / elapsed if elapsed > 0 else 0.0
        self.stream.write(f'\r{self.label}: [{bar:<30}] {fraction:4.0%} {done}/{total} '
                          f'{self.unit}, {rate:,.0f} robot-steps/s, {left:4.1f} s left ')
        if done == total:
            self.stream.write('\n')
        self.stream.flush()


#: Fewest runs per chunk of a parallel run (the world at R = 100 does half the robot-steps/s
#: of R = 1000: docs/field.md "Throughput").
PARALLEL_MIN_CHUNK_RUNS = 500


def _run_chunk(config: FieldConfig, name: str, run_indices: list[int], waypoints,
               steps: int) -> FieldRecord:
    """One agent on some runs (a worker process's share)."""
    return run_field(config, make_agents(name, config), run_indices, steps=steps,
                     waypoints=waypoints, agent_name=name)


def run_agents(config: FieldConfig, agent_names: Sequence[str], runs: int,
               waypoints=(None, None), steps: int | None = None, show_progress: bool = True,
               first_run: int = 0, jobs: int = 1) -> dict[str, FieldRecord]:
    """Run every agent on the same runs (same random draws).

    With ``jobs`` > 1 the runs are split into chunks run by that many worker processes; the
    records are identical to one process's (every run draws from its own streams).
    """
    records = {}
    n_steps = config.steps if steps is None else steps
    if jobs > 1:
        return _run_parallel(config, agent_names, runs, waypoints, n_steps, show_progress,
                             first_run, jobs)
    for name in agent_names:
        progress: Callable[[int, int], None] | None = (
            ProgressBar(f'{name} ({runs} runs)', n_steps, 2 * runs) if show_progress else None)
        records[name] = run_field(config, make_agents(name, config),
                                  range(first_run, first_run + runs), steps=n_steps,
                                  waypoints=waypoints, progress=progress, agent_name=name)
    return records


def _run_parallel(config, agent_names, runs, waypoints, n_steps, show_progress, first_run,
                  jobs) -> dict[str, FieldRecord]:
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing

    indices = list(range(first_run, first_run + runs))
    # chunks of >= PARALLEL_MIN_CHUNK_RUNS runs (the world's per-step cost falls with R),
    # up to 4 per process for progress
    count = max(jobs, min(4 * jobs, runs // PARALLEL_MIN_CHUNK_RUNS))
    chunks = [chunk.tolist() for chunk in np.array_split(indices, min(runs, count))]
    records = {}
    context = multiprocessing.get_context('spawn')   # no forked BLAS/thread state
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        for name in agent_names:
            started = time.perf_counter()
            futures = [pool.submit(_run_chunk, config, name, chunk, waypoints, n_steps)
                       for chunk in chunks]
            bar = ProgressBar(f'{name} ({runs} runs, {jobs} processes)', len(chunks),
                              2 * runs * n_steps // len(chunks), unit='chunks') \
                if show_progress else None
            parts = []
            for done, future in enumerate(futures, start=1):
                parts.append(future.result())
                if bar is not None:
                    bar(done, len(chunks))
            record = merge_records(parts)
            record.elapsed_s = time.perf_counter() - started
            records[name] = record
    return records


def _expand(key: str) -> list[str]:
    if '{r}' in key:
        return [key.format(r=r) for r in ('a', 'b')]
    if '{l}' in key:
        return [key.format(l=link) for link in ('a_to_b', 'b_to_a', 'both')]
    if '{d}' in key:
        return [key.format(d=d) for d in ('a_to_b', 'b_to_a')]
    return [key]


def table_rows(scores: Mapping[str, Mapping[str, float]], which=TABLE_ROWS
               ) -> list[list[str]]:
    """[label, value per agent] rows of the field table (``which``: its rows)."""
    rows = []
    for key, label, fmt in which:
        for concrete, text in zip(_expand(key), _expand(label)):
            cells = [text]
            for figures in scores.values():
                value = figures.get(concrete, math.nan)
                cells.append('n/a' if value is None or (isinstance(value, float)
                                                         and math.isnan(value))
                             else fmt.format(value))
            rows.append(cells)
    return rows


def format_field_table(scores: Mapping[str, Mapping[str, float]], which=TABLE_ROWS) -> str:
    """The field table: one row per figure (``which``), one column per agent."""
    header = ['figure', *scores]
    rows = table_rows(scores, which)
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    lines = ['  '.join(cell.ljust(width) if i == 0 else cell.rjust(width)
                       for i, (cell, width) in enumerate(zip(row, widths)))
             for row in [header, *rows]]
    lines.insert(1, '  '.join('-' * width for width in widths))
    return '\n'.join(lines)


def write_field_outputs(out_dir: Path, scores: Mapping[str, Mapping[str, float]],
                        records: Mapping[str, FieldRecord], summary: Mapping[str, Any]) -> None:
    """field_scores.json, field_scores.csv and field_timeseries.png."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'field_scores.json').write_text(json.dumps(
        {'scenario': dict(summary), 'scores': scores}, indent=1, default=float))
    keys = sorted({key for figures in scores.values() for key in figures})
    with open(out_dir / 'field_scores.csv', 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['figure', *scores])
        for key in keys:
            writer.writerow([key, *(scores[name].get(key, '') for name in scores)])
    plot_timeseries(out_dir / 'field_timeseries.png', records)


def plot_timeseries(path: Path, records: Mapping[str, FieldRecord], run: int = 0) -> None:
    """Pointing error, Vd and window BER over time of one run, both robots, every agent."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True)
    styles = ['-', '--', ':', '-.']
    colours = ('tab:blue', 'tab:orange')
    fec = None
    for index, (name, record) in enumerate(records.items()):
        style = styles[index % len(styles)]
        t = record.time_s[1:]
        fec = record.fec_ber_limit
        for i, robot in enumerate(ROBOT_NAMES):
            label = f'{name}, {robot}'
            axes[0].plot(t, np.rad2deg(record.pointing_error_rad[1:, i, run]), style,
                         color=colours[i], lw=1.0, label=label)
            axes[1].plot(t, record.vd_v[1:, i, run], style, color=colours[i], lw=1.0,
                         label=label)
            ber = np.maximum(record.bit_errors[1:, 1 - i, run] / record.bits_per_sample, 1e-7)
            axes[2].plot(t, ber, style, color=colours[i], lw=0.8,
                         label=f'{name}, received by {robot}')
    axes[0].set_yscale('symlog', linthresh=0.1)
    axes[0].set_ylabel('pointing error [°]')
    axes[1].set_ylabel('Vd (window mean) [V]')
    axes[2].set_yscale('log')
    if fec is not None:
        axes[2].axhline(fec, color='r', ls=':', lw=0.9, label='HD-FEC limit')
    axes[2].set_ylabel('counted BER (floor 1e-7)')
    axes[2].set_xlabel('time [s]')
    for axis in axes:
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7, ncol=2, loc='best')
    axes[0].set_title(f'field world, run {run}')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def field_main(params: Mapping[str, Any], sources: Sequence[str], agent_names: Sequence[str],
               runs: int, steps: int | None, out_dir: Path | None, jobs: int = 1) -> int:
    """Run, print the field table, write the outputs; the exit code of ``uwoc_sim``."""
    try:
        config, waypoints = load_field_config(params, sources)
        for name in agent_names:
            reason = get_agent_pair(name).not_applicable(config)   # unknown: ValueError
            if reason is not None:
                raise ValueError(f'agent {name!r} does not apply to {", ".join(sources)}: '
                                 f'{reason}')
        if runs < 1:
            raise ValueError(f'--runs must be >= 1, got {runs}')
        if jobs < 1:
            raise ValueError(f'--jobs must be >= 1, got {jobs}')
    except ValueError as error:
        print(f'uwoc_sim: {error}', file=sys.stderr)
        return 2
    records = run_agents(config, agent_names, runs, waypoints, steps, jobs=jobs)
    scores = {name: score_field(record, config.scoring) for name, record in records.items()}
    n_steps = next(iter(records.values())).samples - 1
    throughput = {name: 2 * runs * n_steps / record.elapsed_s
                  for name, record in records.items()}
    print(f'scenario: {", ".join(sources)} (world.model: field); {runs} runs × {n_steps} steps '
          f'of {config.sample_period_s} s; seed {config.seed}; water {config.water_type} '
          f'(c = {config.attenuation_per_m:g} 1/m)')
    print(format_field_table(scores))
    print(f'world + agents throughput ({jobs} process{"es" if jobs > 1 else ""}): ' + ', '.join(
        f'{name} {rate:,.0f} robot-steps/s' for name, rate in throughput.items()))
    if out_dir is not None:
        summary = {'sources': list(sources), 'runs': runs, 'steps': n_steps,
                   'seed': config.seed, 'throughput_robot_steps_per_s': throughput}
        write_field_outputs(out_dir, scores, records, summary)
        print(f'wrote {out_dir}/field_scores.json, field_scores.csv, field_timeseries.png')
    return 0


def main_job_field_table(path: str | Path, runs: int,
                         agent_names: Sequence[str] = MAIN_JOB_AGENTS) -> str:
    """The main job's field table: ``runs`` runs of the scenario at ``path`` in-process, the
    short rows (:data:`MAIN_JOB_ROWS`), with a heading line that says what was run.

    Raises
    ------
    ValueError
        For a bad scenario or ``runs`` < 1 (naming the file or the figure).
    """
    from uwoc_ros.params import load_params

    if runs < 1:
        raise ValueError(f'--field-runs must be >= 1, got {runs}')
    config, waypoints = load_field_config(load_params([path]), [path])
    records = run_agents(config, agent_names, runs, waypoints, show_progress=False)
    scores = {name: score_field(record, config.scoring) for name, record in records.items()}
    return (f'field scenario: {Path(path).name}, {runs} runs × {config.steps} steps of '
            f'{config.sample_period_s} s, seed {config.seed}, in-process world '
            f'(oracle: fed the true pointing error, the ceiling; frozen: no control)\n'
            + format_field_table(scores, MAIN_JOB_ROWS))


DOCS_BEGIN = '<!-- BEGIN GENERATED FIELD PARAMETERS (uwoc_ros.analysis.field_sim) -->'
DOCS_END = '<!-- END GENERATED FIELD PARAMETERS -->'


def parameter_table_markdown() -> str:
    """Markdown table of every ``field.*`` key (type, unit, range, description), generated
    from :data:`FIELD_SCHEMA` for docs/field.md (a test keeps the page current)."""
    from uwoc_ros.core.control.field_agents import estimator_defaults
    from uwoc_ros.core.world.field_schema import ESTIMATOR_SCHEMA, FIELD_SCHEMA

    def row(spec, suffix: str = '', note: str = '') -> str:
        parts = []
        if spec.choices:
            parts.append(' \\| '.join(spec.choices))
        if spec.min_value is not None:
            parts.append(('> ' if spec.exclusive_min else '≥ ') + f'{spec.min_value:g}')
        if spec.max_value is not None:
            parts.append(f'≤ {spec.max_value:g}')
        if spec.length:
            parts.append(f'{spec.length} elements')
        return (f'| `{spec.name}`{suffix} | {spec.type} | {spec.unit} | {", ".join(parts)} | '
                f'{spec.description}{note} |')

    lines = ['| parameter | type | unit | range | description |', '|---|---|---|---|---|']
    lines.extend(row(spec) for spec in FIELD_SCHEMA)
    groups = ', '.join(f'`{group}`' for group in HARDWARE_GROUPS)
    lines.append(f'| `field.robot_a.<group>.<key>`, `field.robot_b.<group>.<key>` (optional) | '
                 f'as `field.<group>.<key>` | as it | as it | that robot alone: its own value of '
                 f'a hardware key (<group>: {groups}); default: the shared key |')
    defaults = estimator_defaults()
    lines.extend(row(spec, ' (optional)',
                     f'; default {_default_text(defaults[spec.name], spec.unit)}')
                 for spec in ESTIMATOR_SCHEMA)
    return '\n'.join(lines) + '\n'


def _default_text(value, unit: str) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, tuple):
        text = '[' + ', '.join(f'{item:g}' for item in value) + ']'
        if unit == 'rad/s':
            text += ' (' + ', '.join(f'{math.degrees(item):.3g}' for item in value) + ' °/s)'
        return text
    return f'{value:.6g}' + (f' ({math.degrees(value):.3g}°)' if unit == 'rad' else '')


def update_parameter_docs(path: str | Path) -> bool:
    """Rewrite the generated parameter table of docs/field.md; return whether it changed."""
    path = Path(path)
    text = path.read_text()
    head, rest = text.split(DOCS_BEGIN, 1)
    _, tail = rest.split(DOCS_END, 1)
    new = f'{head}{DOCS_BEGIN}\n{parameter_table_markdown()}{DOCS_END}{tail}'
    if new != text:
        path.write_text(new)
    return new != text
