"""Estimate plots of identify/demo: y-limits from the converged part, start-up spikes clipped and said so."""

from types import SimpleNamespace

import numpy as np

from servoid.plotting.figures import converged_limits, plot_identification


def _result(spike: float):
    t = np.arange(1000) * 0.01
    conv = np.array([2.0, -5.0]) + 0.01 * np.sin(t)[:, None]
    if spike is not None:
        conv[:50] = spike                                         # start-up transient
    return SimpleNamespace(parameters=("a", "b"), t=t, history=SimpleNamespace(theta=conv), truth=np.array([2.0, -5.0]),
                           label="Proposed")


def test_limits_come_from_the_converged_half():
    lo, hi = converged_limits(np.r_[np.full(10, 1e6), np.linspace(0.9, 1.1, 90)], 1.0)
    assert 0.9 < lo < 1.0 and 1.1 < hi < 1.2      # last half: 1.0 .. 1.1, padded by half its range


def test_estimate_plot_clips_start_up_spikes_and_says_so():
    fig = plot_identification(_result(spike=1e4))
    a, b = fig.axes[:2]
    assert 1.9 < a.get_ylim()[0] < 2.0 - 0.01 and 2.0 + 0.01 < a.get_ylim()[1] < 2.1
    assert -5.2 < b.get_ylim()[0] < -5.01 and -4.99 < b.get_ylim()[1] < -4.8
    assert "start-up transients clipped" in fig._suptitle.get_text()
    fig = plot_identification(_result(spike=None))            # nothing outside: no note
    assert "clipped" not in fig._suptitle.get_text()


def test_every_column_shows_its_time_axis_with_an_odd_number_of_parameters():
    """Five parameters: the right column ends above a hidden panel; its lowest panel carries the tick labels."""
    t = np.arange(1000) * 0.01
    theta = np.array([2.0, 0.8, 30.0, 4.0, 25.0]) + 0.01 * np.sin(t)[:, None]
    res = SimpleNamespace(parameters=("a", "fc", "g1", "g2", "b"), t=t, history=SimpleNamespace(theta=theta),
                          truth=None, label="Proposed")
    fig = plot_identification(res)
    fig.canvas.draw()
    shown = [ax for ax in fig.axes if ax.get_visible()]
    labelled = [ax for ax in shown if any(lab.get_visible() and lab.get_text() for lab in ax.get_xticklabels())]
    assert [ax.get_ylabel() for ax in labelled] == ["g2", "b"]
    assert all(ax.get_xlabel() == "t [s]" for ax in labelled)
