"""What the controller benchmarks share: per-step time summaries and their ECDF plot.

Imported by ``bench_controllers.py`` and ``bench_field_controllers.py`` (run as scripts from
this folder, which is then on ``sys.path``).
"""

from __future__ import annotations

import os
from pathlib import Path
import sys

import numpy as np


def progress(message: str) -> None:
    """A progress line on stderr (stdout carries the tables)."""
    print(message, file=sys.stderr, flush=True)


def summary(wall_s, cpu_s=None) -> dict:
    """Median, p99, max (µs) of per-step wall times (and thread CPU times)."""
    wall = np.asarray(wall_s) * 1e6
    row = {'steps': int(wall.size), 'median_us': float(np.median(wall)),
           'p99_us': float(np.percentile(wall, 99)), 'max_us': float(wall.max())}
    if cpu_s is not None:
        cpu = np.asarray(cpu_s) * 1e6
        row.update(cpu_median_us=float(np.median(cpu)), cpu_p99_us=float(np.percentile(cpu, 99)))
    return row


def save_ecdf(walls: dict, rows: dict, targets, title: str, load: tuple[float, float],
              path: Path) -> None:
    """Per-step time distributions (ECDF, log time axis) with the targets.

    Parameters
    ----------
    walls : dict
        Name → per-step wall times (s); names starting with ``cvxpy`` are drawn dashed.
    rows : dict
        Name → :func:`summary` (the legend shows the median).
    targets : iterable of (float, str, str)
        (µs, label, colour) of each vertical target line.
    title : str
        Followed by the load before → after and the CPU count.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 4.8))
    for name, wall in walls.items():
        values = np.sort(np.asarray(wall) * 1e6)
        ax.step(values, np.arange(1, values.size + 1) / values.size, where='post',
                linestyle='--' if name.startswith('cvxpy') else '-',
                label=f'{name} (median {rows[name]["median_us"]:.3g} µs)')
    for value, label, color in targets:
        ax.axvline(value, color=color, linestyle=':', linewidth=1)
        ax.text(value, 0.02, f' {label}', rotation=90, fontsize=7, color=color, va='bottom')
    ax.set_xscale('log')
    ax.set_xlabel('time per step (µs)')
    ax.set_ylabel('fraction of steps')
    ax.set_title(f'{title} (load {load[0]:.2f} → {load[1]:.2f}, {os.cpu_count()} CPUs)',
                 fontsize=10)
    ax.legend(fontsize=7, loc='lower right')
    ax.grid(True, which='both', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
