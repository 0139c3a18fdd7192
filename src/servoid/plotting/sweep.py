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
        # each cell named as the table names it ("noise 0", not "0.0" beside "1e-06"), on two lines
        ax.set_xticks(range(1, len(cells) + 1), [c.replace(", ", "\n") for c in result.spec.cell_labels()], fontsize=7)
        ax.axhline(0.0, color="k", lw=0.7)
        ax.set_title(f"{name}: final error (%)", fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Monte Carlo, {len(result.trials)} trials (cells: sensor noise std / sensor step)")
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
