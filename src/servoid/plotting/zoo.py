"""The zoo's error-distribution figure: worst final error per plant, one row per method."""

from __future__ import annotations

import numpy as np

from ..estimators.registry import display_label
from .figures import save_figure, subplots

__all__ = ["plot_zoo"]


def plot_zoo(result, path=None):
    """Strip plot of each method's worst |final error| (log scale), the 1 % success line marked."""
    methods = list(result.by_method())
    fig, ax = subplots(figsize=(8.5, 0.45 * len(methods) + 1.6))
    rng = np.random.default_rng(0)  # jitter only, for legibility
    for i, m in enumerate(methods):
        rows = result.by_method()[m]
        w = np.array([r.worst_percent for r in rows], dtype=float)
        raised = ~np.isfinite(w)
        w = np.clip(np.where(raised, 1e4, w), 1e-4, 1e4)
        y = i + rng.uniform(-0.18, 0.18, w.size)
        warned = np.array([r.warned for r in rows])
        ax.scatter(w[~warned], y[~warned], s=14, color="C0", label="no warning" if i == 0 else None)
        ax.scatter(w[warned], y[warned], s=14, marker="x", color="C3", label="warned" if i == 0 else None)
    # named in the legend: a dashed line at 1 % said nothing of what it marks
    ax.axvline(1.0, color="k", lw=0.8, ls="--", label="success: worst error <= 1 %")
    ax.set_xscale("log")
    ax.set_yticks(range(len(methods)), [display_label(m, m) for m in methods])
    ax.invert_yaxis()
    ax.set_xlabel("worst |final error| over the parameters (%), clipped to [1e-4, 1e4]; raised = 1e4")
    ax.set_title(f"Plant zoo, seed {result.seed}: {len(result.plants)} plants")
    ax.legend(loc="lower right", fontsize=8)
    if path is not None:
        save_figure(fig, path)
    return fig
