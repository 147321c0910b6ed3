"""Our scanning agent beside the anchor and the oracle in OUR field world (issue 15).

Two experiments, every agent through the field agent registry
(``core.control.field_agents``) and on the same runs (same draws):

* ``tan``: ``config/tan.yaml`` with the anchor's protocol: their start draws
  (``anchor_reference.initial_pointing``, seed 2021, reused at every distance), bodies fixed
  to the world frame, 0.92, 2.30, 3.68, 5.06 m, 300 iterations; error = net angle (scan
  included), mean over the last 20 % (iterations 241-300) per run and robot, then over both
  robots and the runs; scan-centre error likewise. ``anchor`` and ``scanning`` on the same
  draws and noise; the issue-15 static targets with verdicts.
* ``acquisition``: ``config/field.yaml`` with robot B static (no LOS motion), 10 deg and 30 deg
  start errors on both robots: acquisition time (docs/field.md: first 1 s with both robots
  under 1 deg and both directions delivering) median and p99, ``scanning`` beside the
  ``oracle`` ceiling on the same runs.

Usage: ``python benchmarks/ours_in_world.py [--runs 1000] [--only tan|acquisition]
[--figure PATH] [--acquisition-figure PATH]``; prints progress, the tables and the load average.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from anchor_reference import initial_pointing, save_figure  # noqa: E402

from uwoc_ros.analysis.field_sim import ProgressBar  # noqa: E402
from uwoc_ros.core.control.field_agents import make_field_agents  # noqa: E402
from uwoc_ros.core.field_loop import run_field  # noqa: E402
from uwoc_ros.core.field_scoring import acquisition_samples, score_field  # noqa: E402
from uwoc_ros.core.world.field_schema import field_config_from_params  # noqa: E402
from uwoc_ros.params import load_params  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TAN = ROOT / 'config' / 'tan.yaml'
FIELD = ROOT / 'config' / 'field.yaml'
#: Their distance sweep: scale x 2.3 m (docs/anchor.md §4), the four points of the issue.
SCALES = (0.4, 1.0, 1.6, 2.2)
DRAW_SEED = 2021
OFFSET_AMPLITUDE_DEG = 10.0
FINAL_FIRST_ITERATION = 241            # iterations 241..300: the last 20 % (their DataLog)
NEAR_LIMIT_M, NET_LIMIT_NEAR_DEG, NET_LIMIT_ALL_DEG = 2.3, 0.5, 1.0
ACQ_MEDIAN_10_S, ACQ_P99_10_S, ACQ_MEDIAN_30_S = 3.0, 5.0, 10.0
TAN_AGENTS = ('anchor', 'scanning')
ACQ_AGENTS = ('scanning', 'oracle')


def _tan_start(scale: float, runs: int):
    """Their start draws at one distance: (positions (2, R, 3), start gimbal angles (2, R, 2),
    d)."""
    theta = np.random.default_rng(DRAW_SEED).uniform(0.0, 360.0, size=(2, runs))
    positions, angles = initial_pointing(np.full(runs, scale), theta, OFFSET_AMPLITUDE_DEG,
                                         'published')
    return positions, angles, float(np.linalg.norm(positions[1, 0] - positions[0, 0]))


def tan_point(scale: float, runs: int):
    """tan.yaml at one distance of their sweep: (config, start gimbal angles (2, R, 2), d)."""
    positions, angles, distance = _tan_start(scale, runs)
    params = load_params([TAN], {
        'field.robot_a.motion.position_m': positions[0, 0].tolist(),
        'field.robot_b.motion.position_m': positions[1, 0].tolist(),
        'field.robot_a.motion.attitude_rpy_rad': [0.0, 0.0, 0.0],
        'field.robot_b.motion.attitude_rpy_rad': [0.0, 0.0, 0.0]})
    config = field_config_from_params(params, str(TAN))
    return config, angles, distance


def tan_batch(runs: int, scales=SCALES):
    """Every distance of their sweep as runs of one batch: (config, run indices, start gimbal
    angles (2, P R, 2), start positions (2, P R, 3), distances (P,)); distance j is runs
    j R ... (j + 1) R - 1, whose run indices are 0 ... R - 1 again (the same draws and noise
    at every distance, as a sweep of separate worlds: test_batch_throughput). The config is
    the first distance's (the params are read once: the others differ in the start
    positions only, given per run)."""
    config = tan_point(scales[0], runs)[0]
    starts = [_tan_start(scale, runs) for scale in scales]
    return (config, np.tile(np.arange(runs), len(scales)),
            np.concatenate([s[1] for s in starts], axis=1),
            np.concatenate([s[0] for s in starts], axis=1), [s[2] for s in starts])


def run_tan_batch(name: str, runs: int, progress: bool = False, steps: int | None = None,
                  scales=SCALES, agents=None, part: tuple[int, int] = (0, 1)):
    """One agent pair over the tan sweep (``scales``) in one batch; returns (record,
    distances). ``agents``: the pair to run (default ``make_field_agents(name, config)``).
    ``part=(j, parts)``: only share j of ``parts`` of every distance's runs (run indices
    j, j + parts, ...: the same draws as those runs of the whole batch), so that ``parts``
    processes share the sweep evenly."""
    config, indices, angles, starts, distances = tan_batch(runs, scales)
    j, parts = part
    if not 0 <= j < parts:
        raise ValueError(f'part must be (j, parts) with 0 <= j < parts, got {part}')
    if parts > 1:
        keep = indices % parts == j
        indices, angles, starts = indices[keep], angles[:, keep], starts[:, keep]
    bar = ProgressBar(f'{name}, {len(distances)} distances ({runs} runs each)',
                      config.steps if steps is None else steps, 2 * len(indices)) \
        if progress else None
    agents = make_field_agents(name, config) if agents is None else agents
    record = run_field(config, agents, indices, steps=steps,
                       initial_gimbal_rad=(angles[0], angles[1]), progress=bar,
                       agent_name=name, start_positions_m=(starts[0], starts[1]))
    return record, distances


def tan_sweep(runs: int) -> list[dict]:
    """Per distance: net and scan-centre error of both agents (their protocol), every
    distance in one batch of runs."""
    rows = [{} for _ in SCALES]
    for name in TAN_AGENTS:
        record, distances = run_tan_batch(name, runs, progress=True)
        for j, distance in enumerate(distances):
            row = rows[j]
            row['distance_m'] = distance
            part = slice(j * runs, (j + 1) * runs)
            final = slice(FINAL_FIRST_ITERATION, None)
            error = record.pointing_error_rad[final][:, :, part]
            net = np.degrees(error.mean(axis=0))     # (2, R)
            centre = np.degrees(record.scan_centre_error_rad[final][:, :, part].mean(axis=0))
            row[name] = {
                'net_deg': float(net.mean()),
                'net_se_deg': float(net.mean(axis=0).std(ddof=1) / math.sqrt(runs)),
                'centre_deg': float(centre.mean()),
                'diverged': int(np.sum((np.degrees(error) > 20.0).all(axis=0).any(axis=0))),
                'robot_steps_per_s': 2 * record.runs * (record.samples - 1) / record.elapsed_s}
    return rows


def acquisition(runs: int) -> list[dict]:
    """Acquisition on the static field.yaml geometry from 10 and 30 deg."""
    rows = []
    for offset_deg in (10.0, 30.0):
        params = load_params([FIELD], {'field.robot_b.motion.kind': 'static',
                                       'field.gimbal.initial_error_rad':
                                       math.radians(offset_deg)})
        config = field_config_from_params(params, str(FIELD))
        row = {'offset_deg': offset_deg}
        for name in ACQ_AGENTS:
            bar = ProgressBar(f'{name} from {offset_deg:.0f} deg ({runs} runs)', config.steps,
                              2 * runs)
            record = run_field(config, make_field_agents(name, config), range(runs),
                               progress=bar, agent_name=name)
            scores = score_field(record, config.scoring)
            row[name] = {key: scores[key] for key in (
                'acquisition_median_s', 'acquisition_p99_s', 'locked_fraction',
                'availability_both_after_lock', 'error_a_mean_deg', 'centre_error_a_mean_deg')}
            row[name]['robot_steps_per_s'] = 2 * runs * config.steps / record.elapsed_s
            first = acquisition_samples(record, config.scoring)
            row[name]['times_s'] = np.where(first >= 1, record.time_s[np.maximum(first, 0)],
                                            np.inf)
        rows.append(row)
    return rows


def print_tan(rows: list[dict]) -> list[tuple[str, bool]]:
    """The tan table and the issue-15 verdicts."""
    print("\ntan.yaml in our world, the anchor's protocol (their draws; net = scan included, "
          'mean of iterations 241-300, both robots) [deg]')
    print('| d (m) | anchor net | ours net (± SE) | anchor centre | ours centre | '
          'diverged (anchor / ours) |')
    print('|---|---|---|---|---|---|')
    for row in rows:
        a, o = row['anchor'], row['scanning']
        print(f'| {row["distance_m"]:.2f} | {a["net_deg"]:.3f} | {o["net_deg"]:.3f} ± '
              f'{o["net_se_deg"]:.3f} | {a["centre_deg"]:.3f} | {o["centre_deg"]:.3f} | '
              f'{a["diverged"]} / {o["diverged"]} |')
    near = [r['scanning']['net_deg'] for r in rows if r['distance_m'] <= NEAR_LIMIT_M + 1e-6]
    verdicts = [
        (f'net <= {NET_LIMIT_NEAR_DEG} deg up to {NEAR_LIMIT_M} m (worst {max(near):.3f})',
         max(near) <= NET_LIMIT_NEAR_DEG),
        (f'net <= {NET_LIMIT_ALL_DEG} deg to 5.06 m (worst '
         f'{max(r["scanning"]["net_deg"] for r in rows):.3f})',
         all(r['scanning']['net_deg'] <= NET_LIMIT_ALL_DEG for r in rows)),
        ("scan-centre error <= the anchor's at every distance",
         all(r['scanning']['centre_deg'] <= r['anchor']['centre_deg'] for r in rows)),
        ('0 divergences', all(r['scanning']['diverged'] == 0 for r in rows))]
    return verdicts


def print_acquisition(rows: list[dict]) -> list[tuple[str, bool]]:
    """The acquisition table and the issue-15 verdicts."""
    print('\nfield.yaml, robot B static: acquisition (first 1 s with both robots < 1 deg and '
          'both directions delivering)')
    print('| start error | agent | median (s) | p99 (s) | runs locked | both ways after lock '
          '| error A last 20 % (deg) |')
    print('|---|---|---|---|---|---|---|')
    for row in rows:
        for name in ACQ_AGENTS:
            s = row[name]
            print(f'| {row["offset_deg"]:.0f}° | {name} | {s["acquisition_median_s"]:.2f} | '
                  f'{s["acquisition_p99_s"]:.2f} | {s["locked_fraction"]:.1%} | '
                  f'{s["availability_both_after_lock"]:.2%} | {s["error_a_mean_deg"]:.3f} |')
    ours10, ours30 = rows[0]['scanning'], rows[1]['scanning']
    return [(f'10°: median <= {ACQ_MEDIAN_10_S} s ({ours10["acquisition_median_s"]:.2f})',
             ours10['acquisition_median_s'] <= ACQ_MEDIAN_10_S),
            (f'10°: p99 <= {ACQ_P99_10_S} s ({ours10["acquisition_p99_s"]:.2f})',
             ours10['acquisition_p99_s'] <= ACQ_P99_10_S),
            (f'30°: median <= {ACQ_MEDIAN_30_S} s ({ours30["acquisition_median_s"]:.2f})',
             ours30['acquisition_median_s'] <= ACQ_MEDIAN_30_S)]


def plot(rows: list[dict], path: Path) -> None:
    """Net and scan-centre error against distance, both agents."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    d = [r['distance_m'] for r in rows]
    fig, axis = plt.subplots(figsize=(7, 4.5))
    for name, colour in zip(TAN_AGENTS, ('tab:red', 'tab:blue')):
        axis.plot(d, [r[name]['net_deg'] for r in rows], 'o-', color=colour,
                  label=f'{name}: net (scan included)')
        axis.plot(d, [r[name]['centre_deg'] for r in rows], 's--', color=colour,
                  label=f'{name}: scan centre')
    axis.set_yscale('log')
    axis.set_xlabel('distance [m]')
    axis.set_ylabel('mean error, last 20 % [°]')
    axis.set_title("tan.yaml in the field world, the anchor's draws")
    axis.grid(alpha=0.3, which='both')
    axis.legend(fontsize=8)
    save_figure(fig, [path])


def plot_acquisition(rows: list[dict], path: Path) -> None:
    """Fraction of runs locked against time, per start error and agent."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axis = plt.subplots(figsize=(7, 4.5))
    for row, style in zip(rows, ('-', '--')):
        for name, colour in zip(ACQ_AGENTS, ('tab:blue', 'tab:green')):
            times = np.sort(row[name]['times_s'])
            locked = np.arange(1, times.size + 1) / times.size
            finite = np.isfinite(times)
            axis.step(times[finite], locked[finite], style, color=colour, where='post',
                      label=f'{name} from {row["offset_deg"]:.0f}°')
    for target in (ACQ_MEDIAN_10_S, ACQ_P99_10_S, ACQ_MEDIAN_30_S):
        axis.axvline(target, color='grey', lw=0.8, alpha=0.5)
    axis.set_xscale('log')
    axis.set_xlabel('acquisition time [s]')
    axis.set_ylabel('fraction of runs locked')
    axis.set_title('field.yaml, robot B static: acquisition (targets: grey)')
    axis.grid(alpha=0.3, which='both')
    axis.legend(fontsize=8)
    save_figure(fig, [path])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=1000)
    parser.add_argument('--only', choices=('tan', 'acquisition'))
    parser.add_argument('--figure', type=Path, help='PNG of the tan sweep')
    parser.add_argument('--acquisition-figure', type=Path,
                        help='PNG of the acquisition times (fraction locked against time)')
    args = parser.parse_args(argv)
    if args.runs < 2:
        print('ours_in_world: --runs must be >= 2', file=sys.stderr)
        return 2
    load = os.getloadavg()
    verdicts = []
    if args.only in (None, 'tan'):
        rows = tan_sweep(args.runs)
        verdicts += print_tan(rows)
        if args.figure is not None:
            plot(rows, args.figure)
            print(f'wrote {args.figure}')
    if args.only in (None, 'acquisition'):
        acq = acquisition(args.runs)
        verdicts += print_acquisition(acq)
        if args.acquisition_figure is not None:
            plot_acquisition(acq, args.acquisition_figure)
            print(f'wrote {args.acquisition_figure}')
    print('\n| issue-15 target | met |\n|---|---|')
    for text, met in verdicts:
        print(f'| {text} | {"yes" if met else "NO"} |')
    print(f'\n{args.runs} runs per point; load average {load[0]:.1f} at the start, '
          f'{os.getloadavg()[0]:.1f} at the end (2 cores)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
