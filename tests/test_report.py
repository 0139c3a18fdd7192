"""servoid reproduce's report as a reader sees it: figures and tables built from small inputs (no study run)."""

import numpy as np
import pytest

import servoid.plotting.paper as paper_plots


def _drawn(monkeypatch, draw):
    """The figure ``draw`` saves, drawn (its artists laid out as in the PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figs = []
    monkeypatch.setattr(paper_plots, "save_figure", lambda fig, path: figs.append(fig))
    draw()
    (fig,) = figs
    FigureCanvasAgg(fig).draw()
    return fig


def test_the_accuracy_figures_legend_hides_no_point(monkeypatch):
    # the eight-entry legend placed "best" inside the axes covered the RLS line at 0.3 % (ideal and 10000 ppr)
    # and the lowest differentiator line: the figure showed them nowhere
    worst = {("Proposed", "resetting algebraic, 0.7 s (paper)"): [6.0, 6.3, 5.9, 8.0],
             ("Proposed", "Jacobi 0.4 s, a=b=1.5, N=3, no delay"): [9.5, 9.5, 9.7, 8.0],
             ("Proposed", "Jacobi 0.04 s, a=b=2, N=0, 20 ms delay"): [29.0, 31.0, 35.0, 33.0],
             ("Proposed, derivative-free (variant)", "-"): [3.0, 3.0, 2.96, 3.1],
             ("RLS, state-variable filter (interpretation)", "-"): [0.3, 0.29, 0.3, 0.21],
             ("RLS on the differentiator (interpretation)", "resetting algebraic, 0.7 s (paper)"): [12.4, 12.1, 15.1, 69.0],
             ("RLS on the differentiator (interpretation)", "Jacobi 0.4 s, a=b=1.5, N=3, no delay"): [4.8, 4.8, 5.0, 6.0],
             ("RLS on the differentiator (interpretation)", "Jacobi 0.04 s, a=b=2, N=0, 20 ms delay"): [0.71, 0.81, 0.65, 1.3]}
    rows = [(ppr, label, dlabel, np.array([v[i], -0.1]), None, None)
            for (label, dlabel), v in worst.items() for i, ppr in enumerate((0, 10000, 2000, 500))]
    fig = _drawn(monkeypatch, lambda: paper_plots.figure_accuracy(rows, "unused.png"))
    (ax,) = fig.axes
    legend = ax.get_legend()
    assert len(legend.get_texts()) == len(worst)
    box = legend.get_window_extent()
    points = [(line.get_label(), x, y) for line in ax.get_lines() if line.get_marker() == "o"
              for x, y in line.get_transform().transform(line.get_xydata())]
    assert len(points) == 4 * len(worst)
    hidden = [p for p in points if box.contains(p[1], p[2])]
    assert not hidden, hidden
