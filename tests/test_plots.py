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


def test_estimate_plot_shows_the_warnings_and_a_std_that_is_not_finite():
    """A figure alone must not look like a clean result: the warnings under the panels, an infinite std said in
    its panel (no error bar to show it), an interval wider than the axes given as its half-width."""
    res = _result(spike=None)
    res.theta = np.array([2.0, -5.0])
    res.std = np.array([np.inf, 1.0])                 # a's twins diverged; b's interval +/- 1.96 >> the axes
    res.warnings = ["a twin diverged: the std of a is infinite", "b is still moving: " + "x" * 300]
    fig = plot_identification(res)
    texts = [t.get_text() for t in fig.texts if t is not fig._suptitle]
    assert any(t.startswith("2 warnings") and "a twin diverged" in t and "b is still moving" in t for t in texts)
    assert all(len(line) < 200 for t in texts for line in t.splitlines())
    a, b = fig.axes[:2]
    assert any("std inf" in t.get_text() for t in a.texts)
    assert any("+/- 1.96 reaches beyond the axes" in t.get_text() for t in b.texts)
    res.std, res.warnings = np.array([0.001, 0.001]), []
    fig = plot_identification(res)                     # a clean result: no note at all
    assert [t for t in fig.texts if t is not fig._suptitle] == [] and not any(ax.texts for ax in fig.axes)


def test_a_long_validation_plot_draws_each_line_as_its_envelope():
    # a 10^6-sample validation plot drew every sample: 12 s (25 s beside a second job) and matplotlib's warning that
    # the legend's "best" place is slow with large amounts of data
    import warnings

    from servoid.plotting.figures import ENVELOPE_BUCKETS, envelope
    from servoid.plotting.validation import plot_validation

    rng = np.random.default_rng(7)
    n = 400_003
    t = np.arange(n) * 1e-3
    y = np.sin(2 * np.pi * 0.5 * t) + 0.1 * rng.standard_normal(n)
    y[123_457] = 9.0                                               # one spike: kept
    result = SimpleNamespace(t=t, measured={"position": y, "input": -y}, simulated={"position": 0.5 * y, "input": y},
                             errors_percent={"position": 1.0, "input": 2.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = plot_validation(result)
    for line, full in zip(fig.axes[0].get_lines(), (y, 0.5 * y)):
        ty, yy = line.get_data()
        assert len(yy) <= 2 * ENVELOPE_BUCKETS + 2
        assert np.all(np.diff(ty) > 0) and ty[0] == t[0] and ty[-1] == t[-1]
        assert yy.max() == full.max() and yy.min() == full.min()
        np.testing.assert_array_equal(yy, full[np.round(ty / 1e-3).astype(int)])
    # a short signal is drawn as it is
    short_t, short_y = envelope(t[:100], y[:100])
    assert short_y is not None and len(short_y) == 100


def test_a_long_estimate_plot_draws_each_trajectory_as_its_envelope():
    # a 10^6-sample estimate plot drew every sample: 8 to 16 s, half of it matplotlib's "best" legend place searching
    # the lines (the validation plot had been thinned, the estimate plot not)
    import warnings

    from servoid.plotting.figures import ENVELOPE_BUCKETS

    n = 400_003
    t = np.arange(n) * 1e-3
    theta = np.array([2.0, -5.0]) + 0.01 * np.sin(t)[:, None]
    theta[:5000] = np.linspace(0.0, 40.0, 5000)[:, None]            # start-up transient: its peak kept
    theta[234_567, 1] = -5.5                                         # one spike in the converged part: kept
    res = SimpleNamespace(parameters=("a", "b"), t=t, history=SimpleNamespace(theta=theta), truth=None,
                          label="Proposed")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = plot_identification(res)
    for i, ax in enumerate(fig.axes[:2]):
        ty, yy = ax.get_lines()[0].get_data()
        assert len(yy) <= 2 * ENVELOPE_BUCKETS + 2
        assert ty[0] == t[0] and ty[-1] == t[-1] and np.all(np.diff(ty) > 0)
        assert yy.max() == theta[:, i].max() and yy.min() == theta[:, i].min()
        np.testing.assert_array_equal(yy, theta[np.round(ty / 1e-3).astype(int), i])
    assert "start-up transients clipped" in fig._suptitle.get_text()  # read off the full trajectory, as before


def test_the_validation_plot_lists_the_warnings_its_verdict_points_to():
    # the title read "not explained: ...; the warnings say what to check" above a figure without them
    from servoid.plotting.validation import plot_validation

    t = np.arange(500) * 1e-3
    y = np.sin(t)
    warned = ["the log's force is 5.28 % off the re-simulation (both low-passed): " + "x" * 300,
              "the logged input fits kp = 6, kd = 0.3; the configuration has kp = 4, kd = 0.4"]
    result = SimpleNamespace(t=t, measured={"position": y, "force": y}, simulated={"position": y, "force": 0.9 * y},
                             errors_percent={"position": 0.0, "force": 10.0}, warnings=warned,
                             verdict=lambda: "not explained: ...; the warnings say what to check")
    fig = plot_validation(result)
    texts = [t.get_text() for t in fig.texts if t is not fig._suptitle]
    assert any(t.startswith("2 warnings") and "force is 5.28 % off" in t and "kp = 6" in t for t in texts)
    assert all(len(line) < 200 for t in texts for line in t.splitlines())
    result.warnings = []
    fig = plot_validation(result)
    assert [t for t in fig.texts if t is not fig._suptitle] == []        # no warning: nothing under the panels


def _sweep_result(noise, p=2):
    from servoid.experiments.montecarlo import SweepSpec

    cells = [{"noise_std": n, "encoder_ppr": None, "resolution": None} for n in noise]
    spec = SimpleNamespace(cells=lambda: cells)
    spec.cell_labels = lambda: SweepSpec.cell_labels(spec)
    spec.sensor_labels = lambda: SweepSpec.sensor_labels(spec)
    truth = np.arange(1.0, p + 1.0)
    trials = [SimpleNamespace(cell=c, theta=truth * (1 + 0.01 * k), theta_true=truth)
              for c in range(len(cells)) for k in range(3)]
    return SimpleNamespace(spec=spec, parameters=tuple(f"p{i}" for i in range(p)), trials=trials)


def test_the_sweep_plot_names_its_cells_as_the_table_does():
    # the table's 'noise 0' (%g) read '0.0' under the figure's box, beside '1e-06'
    from servoid.experiments.montecarlo import cell_label
    from servoid.plotting.sweep import plot_sweep

    res = _sweep_result([0.0, 1e-6, None])
    fig = plot_sweep(res)
    ticks = [lab.get_text() for lab in fig.axes[0].get_xticklabels()]
    assert ticks == [cell_label(c).replace(", ", "\n") for c in res.spec.cells()]
    assert ticks[0].splitlines()[0] == "noise 0" and ticks[1].splitlines()[0] == "noise 1e-06"


def test_the_sweep_plot_of_many_parameters_wraps_its_panels():
    # eight parameters were one row of eight panels, a 25.6 x 3.2-inch strip whose labels a page shrinks to nothing
    from servoid.plotting.sweep import SWEEP_COLUMNS, plot_sweep

    fig = plot_sweep(_sweep_result([0.0, 1e-6], p=8))
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title().split(":")[0] for ax in shown] == [f"p{i}" for i in range(8)]
    assert len({round(ax.get_position().x0, 3) for ax in shown}) == SWEEP_COLUMNS == 4
    width, height = fig.get_size_inches()
    assert width <= 3.2 * SWEEP_COLUMNS and height >= 2 * 3.2
    fig = plot_sweep(_sweep_result([0.0], p=3))                      # fewer: one row, as before
    assert len(fig.axes) == 3 and np.allclose(fig.get_size_inches(), (9.6, 3.2))


def test_a_figure_is_written_in_the_format_its_suffix_names(tmp_path):
    # result.plot("report.pdf") wrote PNG bytes under that name, which a PDF viewer does not open
    import pytest

    from servoid.errors import ServoidError

    res = _result(spike=None)
    magic = {"r.pdf": b"%PDF-", "r.png": b"\x89PNG", "r.PNG": b"\x89PNG", "r": b"\x89PNG"}
    for name, head in magic.items():
        plot_identification(res, tmp_path / name)
        assert (tmp_path / name).read_bytes()[:len(head)] == head, name
    plot_identification(res, tmp_path / "r.svg")
    assert b"<svg" in (tmp_path / "r.svg").read_bytes()[:1000]
    with pytest.raises(ServoidError, match=r"'.*r\.jpg': a figure is written as PNG, PDF or SVG.*\.png, \.pdf, \.svg "
                                           r"\(not \.jpg\)"):
        plot_identification(res, tmp_path / "r.jpg")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*magic, "r.svg"])      # no file, no temporary


def test_the_validation_panels_name_their_errors_as_the_table_does():
    # "acceleration\n(50.6 %)": a number without its name, and not the low-passed error the verdict reads
    from servoid.plotting.validation import plot_validation

    t = np.arange(500) * 1e-3
    y = np.sin(t)
    result = SimpleNamespace(t=t, measured={"position": y, "acceleration": y}, simulated={"position": y,
                             "acceleration": y}, errors_percent={"position": 0.0512, "acceleration": 50.61},
                             filtered_percent={"position": 0.0021, "acceleration": 4.072}, warnings=[])
    fig = plot_validation(result)
    assert [ax.get_ylabel() for ax in fig.axes] == ["position\nerror 0.0512 %\nlow-passed 0.0021 %",
                                                    "acceleration\nerror 50.6 %\nlow-passed 4.07 %"]
    del result.filtered_percent                                      # a result without them: the raw error alone
    assert plot_validation(result).axes[0].get_ylabel() == "position\nerror 0.0512 %"


def test_the_zoo_plot_names_its_success_line():
    # the dashed line at 1 % was in no legend: the figure did not say it is the success threshold
    from servoid.plotting.zoo import plot_zoo

    rows = [SimpleNamespace(worst_percent=w, warned=k) for w, k in ((0.1, False), (5.0, True), (np.inf, True))]
    result = SimpleNamespace(by_method=lambda: {"proposed": rows, "rls": rows}, seed=2, plants=[0, 1, 2])
    fig = plot_zoo(result)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["no warning", "warned", "success: worst error <= 1 %"]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == labels[-1]]
    assert np.all(np.asarray(line.get_xdata()) == 1.0)


def test_an_estimate_plot_of_a_result_that_was_not_assessed_says_so():
    # uncertainty = "none": no error bar and no warning, a figure that passed for a checked result (its table said
    # "not assessed")
    from servoid.result import Identification

    fake = _result(spike=None)
    res = Identification(method="proposed", label="Proposed", parameters=fake.parameters, theta=np.array([2.0, -5.0]),
                         theta0=np.array([1.0, -2.5]), truth=fake.truth, t=fake.t, history=fake.history,
                         settings={"assessment": {"uncertainty": "none"}})
    fig = plot_identification(res)
    texts = [t.get_text() for t in fig.texts if t is not fig._suptitle]
    assert texts == [res.table().splitlines()[-1]] and texts[0].startswith("not assessed: no std and no checks")
    res.settings = {"assessment": {"uncertainty": "twins"}}
    fig = plot_identification(res)
    assert [t for t in fig.texts if t is not fig._suptitle] == []


def test_a_one_parameter_estimate_plot_leaves_its_panel_most_of_the_figure():
    # a 5.2 x 2.4-inch figure: the two-line title took the top, the panel was 1.3 inches high and the legend covered
    # a third of it
    t = np.arange(1000) * 0.01
    theta = (2.0 + 0.01 * np.sin(t))[:, None]
    theta[:50] = 1e4                                               # a clipped transient: the title's second line
    res = SimpleNamespace(parameters=("inertia",), t=t, history=SimpleNamespace(theta=theta), truth=np.array([2.0]),
                          label="RLS (state-variable filter, interpretation)")
    fig = plot_identification(res)
    fig.canvas.draw()
    height = fig.axes[0].get_position().height * fig.get_size_inches()[1]
    assert "clipped" in fig._suptitle.get_text() and height >= 2.0              # 1.1 inches before
    box = fig.axes[0].get_legend().get_window_extent()
    panel = fig.axes[0].get_window_extent()
    assert box.height * box.width < 0.25 * panel.height * panel.width


def test_a_sweep_cell_whose_trials_all_failed_says_so_where_its_box_would_be():
    # a cell whose trials all failed (NaN estimates) drew no box and nothing else: the figure read as if it were absent
    from servoid.plotting.sweep import plot_sweep

    res = _sweep_result([0.0, 1e-6, 1e-5])
    for trial in res.trials:
        if trial.cell == 1:
            trial.theta = np.full(2, np.nan)
    fig = plot_sweep(res)
    for ax in fig.axes:
        notes = [t for t in ax.texts if "no finite" in t.get_text()]
        assert len(notes) == 1 and notes[0].get_position()[0] == 2          # at the second cell's box
    assert not any(ax.texts for ax in plot_sweep(_sweep_result([0.0, 1e-6])).axes)
