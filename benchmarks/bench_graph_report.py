"""The graph benchmark's report: its targets, the table (Markdown) and the plot.

Imported by ``bench_graph.py`` (run as a script from this folder).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

EXPLICIT = ('p', 'pid', 'lqr')
# Targets of issue 7 on the 2-core machine.
TARGET_P99_MPC_10HZ_S = 5e-3
TARGET_LOCKSTEP_STEPS_PER_S = 300.0
TARGET_PAIRS_SINGLE_PROCESS = 8
TARGET_MC_STEPS_PER_S = 50_000.0


def ms(value: float) -> str:
    """Seconds as milliseconds text."""
    return 'n/a' if value is None or value != value else f'{value * 1e3:.2f} ms'


def verdict(ok: bool | None) -> str:
    """pass / FAIL / info."""
    return 'info' if ok is None else ('pass' if ok else 'FAIL')


def table_row(measurement: str, measured: str, load: float, target: str = '-',
              ok: bool | None = None) -> tuple[str, str, str, str, str]:
    """One printed row: (measurement, target, measured, pass/FAIL/info, load)."""
    return (measurement, target, measured, verdict(ok), f'{load:.2f}')


def table_rows(results: dict[str, Any]) -> list[tuple[str, str, str, str, str]]:
    """(measurement, target, measured, pass/fail, load) per row."""
    rows = []
    for r in results.get('latency', []):
        hz = f'{1 / r["dt_s"]:.0f} Hz, {r.get("kind", "processes")}' + (
            f', SCHED_FIFO {r["rt_priority"]}' if r.get('rt_priority') else '')
        target, ok = '-', None
        if r['controller'] == 'mpc' and r['dt_s'] == 0.1:
            target, ok = 'p99 ≤ 5 ms', r['p99_s'] <= TARGET_P99_MPC_10HZ_S
        elif r['dt_s'] == 0.01 and r['controller'] in ('lqr', 'mpc'):
            target, ok = '0 misses', r['done'] and r['deadline_misses'] == 0
        rows.append(table_row(f'loop latency, {r["controller"]}, {hz}',
                              f'p50 {ms(r["p50_s"])}, p99 {ms(r["p99_s"])} (max '
                              f'{ms(r["max_s"])}); {r["deadline_misses"]} misses / {r["steps"]}',
                              r['load'], target, ok))
    for r in results.get('lockstep', []):
        target, ok = '-', None
        if r['kind'] in ('processes', 'single process') and r['controller'] == 'lqr':
            target, ok = '≥ 300 steps/s', r['steps_per_s'] >= TARGET_LOCKSTEP_STEPS_PER_S
        rows.append(table_row(f'lockstep, {r["controller"]}, {r["kind"]}',
                              f'{r["steps_per_s"]:.0f} steps/s = {r["ratio_to_simulate"]:.3f} × '
                              f'simulate() ({r["simulate_steps_per_s"]:.0f})', r['load'],
                              target, ok))
    for kind in ('processes', 'single process'):
        trials = [r for r in results.get('pairs', []) if r['kind'] == kind]
        if not trials:
            continue
        good = [r for r in trials if r.get('passed')]
        best = max((r['pairs'] for r in good), default=0)
        tried = max(r['pairs'] for r in trials)
        capped = best == tried
        target, ok = '-', None
        if kind == 'single process':
            target, ok = f'≥ {TARGET_PAIRS_SINGLE_PROCESS}', best >= TARGET_PAIRS_SINGLE_PROCESS
        rss = next((r['rss_mib_per_pair'] for r in good if r['pairs'] == best),
                   trials[0]['rss_mib_per_pair'])
        tried_text = ', '.join(f'{r["pairs"]}' + ('' if r.get('passed') else ' ✗')
                               for r in trials)
        worst = next((r['worst_p99_latency_s'] for r in good if r['pairs'] == best),
                     float('nan'))
        rows.append(table_row(f'pairs at 10 Hz, 0 misses, p99 latency < Δ, {kind}',
                              f'{best}{"+" if capped else ""} (tried {tried_text}); worst p99 '
                              f'{ms(worst)}; RSS {rss:.0f} MiB/pair', trials[-1]['load'],
                              target, ok))
    for r in results.get('montecarlo', []):
        target, ok = '-', None
        if r['controller'] in EXPLICIT:
            target, ok = '≥ 50 000 steps/s', r['steps_per_s'] >= TARGET_MC_STEPS_PER_S
        rows.append(table_row(f'Monte Carlo S={r["seeds"]}, {r["controller"]} ({r["steps"]} '
                              'steps)', f'{r["steps_per_s"]:,.0f} steps/s = '
                              f'{r["ratio_to_one_seed"]:.0f} × one seed', r['load'], target, ok))
    return rows


def format_table(results: dict[str, Any]) -> str:
    """The printed table (Markdown) with the machine line."""
    m = results['machine']
    lines = [f'machine: nproc {m["nproc"]}, {m["cpu_model"]}, {m["mem_total_gib"]} GiB, '
             f'Python {m["python"]}, {m["rmw"]}; load average at start '
             f'{m["load_average_start"]}, at end {results.get("load_average_end")}',
             '', '| measurement | target | measured | result | load |', '|---|---|---|---|---|']
    for row in table_rows(results):
        lines.append('| ' + ' | '.join(row) + ' |')
    for section, error in results.get('errors', {}).items():
        lines.append(f'| {section} | - | failed: {error} | FAIL | - |')
    return '\n'.join(lines)


def plot(results: dict[str, Any], path: Path) -> None:
    """Latency, lockstep, pairs and Monte Carlo panels."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    ax = axes[0, 0]
    lat = results.get('latency', [])
    for i, dt in enumerate((0.1, 0.01)):
        rows = [r for r in lat if r['dt_s'] == dt and not r.get('rt_priority')
                and r.get('kind', 'processes') == 'processes']
        x = np.arange(len(rows)) + i * 0.4
        ax.bar(x, [r['p99_s'] * 1e3 for r in rows], 0.4, label=f'p99, Δ = {dt} s')
        ax.scatter(x, [r['p50_s'] * 1e3 for r in rows], color='k', zorder=3,
                   label='median' if i == 0 else None)
        ax.set_xticks(np.arange(len(rows)) + 0.2, [r['controller'] for r in rows])
    ax.axhline(TARGET_P99_MPC_10HZ_S * 1e3, color='r', ls='--', label='target (mpc, 10 Hz)')
    ax.set_ylabel('loop latency (ms)')
    ax.set_title('loop latency (real time)')
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    lock = results.get('lockstep', [])
    ax.bar([f'{r["controller"]}\n{r["kind"]}' for r in lock], [r['steps_per_s'] for r in lock])
    ax.axhline(TARGET_LOCKSTEP_STEPS_PER_S, color='r', ls='--', label='target')
    ax.set_ylabel('steps/s')
    ax.set_title('lockstep throughput')
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    for kind in ('processes', 'single process'):
        rows = [r for r in results.get('pairs', []) if r['kind'] == kind]
        if rows:
            ax.plot([r['pairs'] for r in rows],
                    [r['deadline_misses'] if r['deadline_misses'] is not None else np.nan
                     for r in rows], 'o-', label=f'{kind}: misses')
    ax.set_xlabel('pairs at 10 Hz')
    ax.set_ylabel('deadline misses (sum)')
    ax.set_title('pairs')
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    mc = results.get('montecarlo', [])
    ax.bar([r['controller'] for r in mc], [r['steps_per_s'] for r in mc])
    ax.set_yscale('log')
    ax.axhline(TARGET_MC_STEPS_PER_S, color='r', ls='--', label='target (explicit)')
    ax.set_ylabel('steps/s (S = 1000)')
    ax.set_title('Monte Carlo')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
