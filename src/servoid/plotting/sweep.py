"""Figure of a Monte Carlo sweep: final error distributions per cell and parameter."""

from __future__ import annotations

import numpy as np

from .figures import save_figure, subplots

__all__ = ["plot_sweep"]

#: Panels (parameters) a row of the sweep figure holds at most.
SWEEP_COLUMNS = 4


def plot_sweep(result, path=None):
    """Box plots of the final errors (%) per cell, one panel per parameter, at most :data:`SWEEP_COLUMNS` a row; a
    cell without a finite error (its trials failed) says so in red where its box would be."""
    cells = result.spec.cells()
    p = len(result.parameters)
    # at most SWEEP_COLUMNS panels a row: eight parameters in one row made a 25.6-inch strip, unreadable in a report
    cols = min(p, SWEEP_COLUMNS)
    rows = -(-p // cols)
    fig, axes = subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    for ax in axes.flat[p:]:
        ax.set_visible(False)
    for i, name in enumerate(result.parameters):
        ax = axes.flat[i]
        # a true value of 0 has no relative error: left out (NaN), without a RuntimeWarning
        data = [[100.0 * (r.theta[i] - r.theta_true[i]) / r.theta_true[i] for r in result.trials
                 if r.cell == c and r.theta_true[i] != 0] for c in range(len(cells))]
        data = [[v for v in d if np.isfinite(v)] for d in data]
        ax.boxplot(data)
        for c, d in enumerate(data):
            if not d:
                # a cell without one finite error (every trial failed, or a true value of 0) drew nothing, as if absent
                ax.text(c + 1, 0.5, "no finite\nerror", transform=ax.get_xaxis_transform(), ha="center", va="center",
                        fontsize=7, color="C3")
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
