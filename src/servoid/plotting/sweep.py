"""Figure of a Monte Carlo sweep: final error distributions per cell and parameter."""

from __future__ import annotations


from .figures import pyplot, save_figure

__all__ = ["plot_sweep"]


def plot_sweep(result, path=None):
    plt = pyplot()
    cells = result.spec.cells()
    p = len(result.parameters)
    fig, axes = plt.subplots(1, p, figsize=(3.2 * p, 3.2), squeeze=False)
    for i, name in enumerate(result.parameters):
        ax = axes[0, i]
        data = [[100.0 * (r.theta[i] - r.theta_true[i]) / r.theta_true[i] for r in result.trials if r.cell == c]
                for c in range(len(cells))]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(cells) + 1),
                      [f"{c['noise_std'] if c['noise_std'] is not None else 'cfg'}\n"
                       f"{c['encoder_ppr'] if c['encoder_ppr'] is not None else 'cfg'}" for c in cells], fontsize=7)
        ax.axhline(0.0, color="k", lw=0.7)
        ax.set_title(f"{name}: final error (%)", fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Monte Carlo, {len(result.trials)} trials (cells: noise std / encoder ppr)")
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
