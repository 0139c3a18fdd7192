"""Figure of a Monte Carlo sweep: final error distributions per cell and parameter."""

from __future__ import annotations

import numpy as np

from .figures import save_figure, subplots

__all__ = ["plot_sweep"]


def plot_sweep(result, path=None):
    cells = result.spec.cells()
    p = len(result.parameters)
    fig, axes = subplots(1, p, figsize=(3.2 * p, 3.2), squeeze=False)
    for i, name in enumerate(result.parameters):
        ax = axes[0, i]
        # a true value of 0 has no relative error: left out (NaN), without a RuntimeWarning
        data = [[100.0 * (r.theta[i] - r.theta_true[i]) / r.theta_true[i] for r in result.trials
                 if r.cell == c and r.theta_true[i] != 0] for c in range(len(cells))]
        data = [[v for v in d if np.isfinite(v)] for d in data]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(cells) + 1),
                      [f"{c['noise_std'] if c['noise_std'] is not None else 'cfg'}\n{q}"
                       for c, q in zip(cells, result.spec.sensor_labels())], fontsize=7)
        ax.axhline(0.0, color="k", lw=0.7)
        ax.set_title(f"{name}: final error (%)", fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Monte Carlo, {len(result.trials)} trials (cells: noise std / sensor)")
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
