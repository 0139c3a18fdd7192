"""Figures of identification runs, written atomically as PNG."""

from __future__ import annotations

import io

import numpy as np

from ..io.atomic import atomic_write_bytes

__all__ = ["plot_identification", "save_figure", "pyplot"]


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, *, dpi: int = 110) -> None:
    """Save ``fig`` as PNG at ``path`` atomically and close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    pyplot().close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot_identification(result, path=None):
    """One panel per parameter: estimate over time, true value dashed."""
    plt = pyplot()
    p = len(result.parameters)
    cols = 2 if p > 1 else 1
    rows = int(np.ceil(p / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 2.4 * rows), squeeze=False, sharex=True)
    for i, name in enumerate(result.parameters):
        ax = axes.flat[i]
        ax.plot(result.t, result.history.theta[:, i], lw=1.2, label=result.label)
        std = getattr(result, "std", None)
        if std is not None and np.isfinite(std[i]):
            # the final estimate's 95 % interval, +/- 1.96 std, as an error bar at the end of the record
            ax.errorbar([result.t[-1]], [result.theta[i]], yerr=[1.96 * std[i]], fmt="o", ms=3, capsize=3,
                        color="C3", label="final, 95 % interval")
        if result.truth is not None:
            ax.axhline(result.truth[i], color="k", ls="--", lw=0.9, label="true")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    for ax in axes.flat[p:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes.flat[0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{result.label}: parameter estimates")
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
