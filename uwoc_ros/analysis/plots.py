"""Figures (matplotlib, Agg): the paper's Fig. 3–6 analogues and the scorer's run overview.

Every function takes plain arrays and a path, writes one PNG and returns its path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

# One colour and style per controller, the same in every figure.
CONTROLLER_STYLE = {
    'mpc': {'color': 'tab:red', 'linestyle': '-', 'label': 'MPC'},
    'lqr': {'color': 'tab:blue', 'linestyle': '--', 'label': 'LQR'},
    'pid': {'color': 'tab:green', 'linestyle': '-.', 'label': 'PID'},
    'p': {'color': 'tab:purple', 'linestyle': ':', 'label': 'P'},
    'lqr_clipped': {'color': 'tab:gray', 'linestyle': '--', 'label': 'LQR clipped'},
}


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: str | Path, dpi: int = 110) -> Path:
    """Lay ``fig`` out, write it to ``path`` (its folder made), close it; the path."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _style(name: str) -> dict[str, Any]:
    return dict(CONTROLLER_STYLE.get(name, {'label': name}))


def plot_profiles(time_s: np.ndarray, profiles: Mapping[str, np.ndarray], path: str | Path,
                  *, ylabel: str, title: str, setpoint: np.ndarray | None = None,
                  bounds: float | None = None, t_max_s: float | None = None,
                  inset_t_max_s: float | None = None) -> Path:
    """One signal per controller against time (Fig. 3–6 analogues).

    Parameters
    ----------
    time_s : ndarray, shape (T,)
    profiles : mapping of controller name to ndarray, shape (T,) (or shorter: plotted on
        its own length)
    path : path-like
        PNG to write.
    setpoint : ndarray, optional
        Drawn as a thin black line.
    bounds : float, optional
        Draw ±bounds (the input constraint of Fig. 6).
    t_max_s : float, optional
        Right limit of the time axis.
    inset_t_max_s : float, optional
        Add a second panel zoomed on the first seconds.
    """
    plt = _pyplot()
    panels = 2 if inset_t_max_s else 1
    fig, axes = plt.subplots(1, panels, figsize=(6.5 * panels, 4.0), squeeze=False)
    for panel, ax in enumerate(axes[0]):
        right = inset_t_max_s if panel == 1 else t_max_s
        for name, values in profiles.items():
            values = np.asarray(values, dtype=float)
            ax.plot(time_s[:len(values)], values, linewidth=1.2, **_style(name))
        if setpoint is not None:
            ax.plot(time_s[:len(setpoint)], setpoint, color='black', linewidth=0.8,
                    label='set-point')
        if bounds is not None:
            for sign in (1.0, -1.0):
                ax.axhline(sign * bounds, color='black', linestyle='--', linewidth=0.8,
                           label='±u_max' if sign > 0 else None)
        if right is not None:
            ax.set_xlim(0.0, right)
        ax.set_xlabel('time (s)')
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.set_title(title if panel == 0 else f'first {right:g} s')
    axes[0][0].legend(loc='best', fontsize=8)
    return _save(plt, fig, path)


def plot_rmse_bars(table: Mapping[str, Mapping[float, Mapping[str, float]]],
                   paper: Mapping[str, Mapping[float, tuple[float, float]]],
                   path: str | Path) -> Path:
    """Measured vs paper tracking RMSE of x̂2 and x̂3, per controller and noise level.

    ``table[controller][w]`` holds ``x2_mean``, ``x2_std``, ``x3_mean``, ``x3_std``;
    ``paper[controller][w]`` the paper's (x̂2, x̂3).
    """
    plt = _pyplot()
    controllers = [c for c in table if table[c]]
    levels = sorted({w for c in controllers for w in table[c]})
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.0))
    width = 0.8 / max(1, len(controllers))
    for axis_index, state in enumerate(('x2', 'x3')):
        ax = axes[axis_index]
        for index, name in enumerate(controllers):
            xs = np.arange(len(levels)) + index * width
            means = [table[name].get(w, {}).get(f'{state}_mean', np.nan) for w in levels]
            stds = [table[name].get(w, {}).get(f'{state}_std', np.nan) for w in levels]
            style = _style(name)
            ax.bar(xs, means, width, yerr=stds, color=style.get('color'),
                   label=f'{style["label"]} (ours)', alpha=0.8)
            published = [paper.get(name, {}).get(w, (np.nan, np.nan))[axis_index]
                         for w in levels]
            ax.scatter(xs, published, marker='x', color='black', zorder=3,
                       label='paper' if index == 0 else None)
        ax.set_xticks(np.arange(len(levels)) + width * (len(controllers) - 1) / 2)
        ax.set_xticklabels([f'w = {w:g}' for w in levels])
        ax.set_ylabel(f'tracking RMSE of x̂{state[1]}')
        ax.grid(True, axis='y', alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle('Tables II–IV: measured (bars, mean ± std over seeds) vs paper (×)')
    return _save(plt, fig, path)


def plot_bag_runs(runs: Sequence[tuple[str, Any, float]], path: str | Path) -> Path:
    """Scorer overview: x̂2 vs set-point, x̂3 and u (with ±u_max) of every scored bag.

    ``runs`` holds (label, :class:`uwoc_ros.analysis.score.RunArrays`, u_max).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    u_max = None
    for label, arrays, bound in runs:
        time_s = np.arange(arrays.steps + 1) * arrays.sample_period_s
        axes[0].plot(time_s, arrays.estimate[:, 1], linewidth=1.0, label=label)
        axes[1].plot(time_s, arrays.estimate[:, 2], linewidth=1.0, label=label)
        axes[2].plot(time_s[:-1], arrays.command, linewidth=1.0, label=label)
        u_max = bound
    if runs:
        first = runs[0][1]
        axes[0].plot(np.arange(first.steps + 1) * first.sample_period_s, first.setpoint_rad,
                     color='black', linewidth=0.8, label='set-point')
    if u_max is not None:
        for sign in (1.0, -1.0):
            axes[2].axhline(sign * u_max, color='black', linestyle='--', linewidth=0.8)
    for ax, ylabel in zip(axes, ('x̂2 (rad)', 'x̂3 (rad/step)', 'u (rad/step²)')):
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[2].set_xlabel('time (s)')
    return _save(plt, fig, path, dpi=100)
