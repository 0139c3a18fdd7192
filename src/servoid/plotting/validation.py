"""Figure of a validation by re-simulation."""

from __future__ import annotations

from textwrap import fill

from .figures import add_warnings, envelope, save_figure, subplots

__all__ = ["plot_validation"]


def plot_validation(result, path=None):
    keys = list(result.measured)
    fig, axes = subplots(len(keys), 1, figsize=(10, 2.2 * len(keys)), sharex=True)
    for ax, k in zip(axes, keys):
        # a long record's lines as their envelopes: the same figure, drawn in a fraction of the time
        ax.plot(*envelope(result.t, result.measured[k]), lw=0.8, label="log")
        ax.plot(*envelope(result.t, result.simulated[k]), lw=0.8, ls="--", label="re-simulation")
        # the errors named as the table names them ("position (0.0512 %)" did not say what the number was), the
        # low-passed one beside the raw: the verdict reads it (acceleration: 50.6 % raw, 4.07 % low-passed)
        low = getattr(result, "filtered_percent", None) or {}
        ax.set_ylabel(f"{k}\nerror {result.errors_percent[k]:.3g} %"
                      + (f"\nlow-passed {low[k]:.3g} %" if k in low else ""), fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    verdict = getattr(result, "verdict", None)
    # the figure alone said nothing of whether the model is good: the verdict the table prints is its second line
    fig.suptitle("Validation by re-simulation in the known loop" + (f"\n{fill(verdict(), 120)}" if verdict else ""),
                 fontsize=10 if verdict else None)
    fig.tight_layout()
    # the verdict says "the warnings say what to check": they are under the panels, as in the estimate plot
    add_warnings(fig, getattr(result, "warnings", None))
    if path is not None:
        save_figure(fig, path)
    return fig
