"""Plots of closed-loop runs: overhead paths (like Fig. 5) and end-effector statistics
(like Fig. 6)."""
from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

from slq_mpc.experiments.metrics import TARGET_EE_MINMAX_MM
from slq_mpc.experiments.scenarios import Experiment

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the file backend)


def plot_overhead(row: dict, exp: Experiment, path: Path) -> None:
    """Every Nth replanned base path (red -> blue) and the executed path (black), Fig. 5."""
    fig, ax = plt.subplots(figsize=(6, 5))
    paths = row['_paths']
    cmap = plt.get_cmap('coolwarm_r')
    for i, (_, xy) in enumerate(paths):
        if len(xy):
            c = cmap(i / max(1, len(paths) - 1))
            ax.plot(xy[:, 0], xy[:, 1], '-', color=c, lw=0.8)
            ax.plot(xy[0, 0], xy[0, 1], 'o', color=c, ms=3, mfc='none')
    tr = np.array(row['_truth'])
    if len(tr):
        ax.plot(tr[:, 0], tr[:, 1], 'k-', lw=2, label='executed (ground truth)')
    wp = exp.waypoints
    ax.plot(wp[:, 0], wp[:, 1], 'g*', ms=12, label='goal / waypoints')
    ax.plot(*exp.ee_hold[:2], 'mx', ms=10, label='end-effector hold point')
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(f'Experiment {exp.name}, seed {exp.seed}: every 100th plan')
    ax.legend(fontsize=8, loc='best')
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_ee_stats(rows: list[dict], path: Path) -> None:
    """Min-max and standard deviation of the end-effector position per run, Fig. 6."""
    n = len(rows)
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.5))
    w = 0.25
    idx = np.arange(n)
    for k, ax_name in enumerate('xyz'):
        axs[0].bar(idx + (k - 1) * w, [r['ee_minmax_mm'][k] for r in rows], w, label=ax_name)
        axs[1].bar(idx + (k - 1) * w, [r['ee_std_mm'][k] for r in rows], w, label=ax_name)
    axs[0].axhline(TARGET_EE_MINMAX_MM, color='r', ls='--', lw=1, label='target')
    axs[0].set_title('end-effector min-max [mm]')
    axs[1].set_title('end-effector std [mm]')
    for ax in axs:
        ax.set_xlabel('run (seed)')
        ax.set_xticks(idx, [str(r['seed']) for r in rows])
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis='y')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
