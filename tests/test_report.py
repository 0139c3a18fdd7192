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


def _result(method, t, truth, offset, pe=True):
    """One method's result whose estimates move from ``truth * (1 + offset)`` to within 1 % of ``truth``."""
    from servoid.experiments.metrics import final_error_percent, rms_error, time_to_band
    from servoid.experiments.runner import MethodResult

    k = np.exp(-t / 2.0)[:, None]
    traj = truth * (1.0 + offset * k + 0.004)
    theta = traj[-1]
    series = {"s1": -1.2, "beta1": 0.11, "beta2": 13.2, "beta3": -0.27, "S": 1.0 + k[:, 0],
              "theta_tilde_phi2": 2.0 * k[:, 0], "info_min": 1.0 + t, "R_min": 0.5 + t}
    return MethodResult(method, method, theta, final_error_percent(theta, truth), rms_error(traj, truth),
                        time_to_band(t, traj, truth), t, traj, [], pe, 0.1, "", series)


def small_study(quick: bool):
    """A :class:`~servoid.experiments.paper.PaperStudy` of one configuration from made-up 2 s trajectories."""
    from servoid.experiments.paper import SECTION6_METHODS, PaperStudy, judge_claims
    from servoid.experiments.runner import JobResult

    t = np.linspace(0.0, 2.0, 201)
    truth = np.array([0.35, 87.0, 13.2, 0.5])
    names = ("a", "b", "c", "beta")

    def job(name, methods, offset):
        return JobResult(name, names, truth, {m: _result(m, t, truth, offset) for m in methods})

    study = PaperStudy(quick, 2.0)
    study.table1["benchmark"] = [job(f"xd{i}", ("proposed",), 0.5 / (i + 1)) for i in range(5)]
    study.section6["benchmark"] = job("s6", SECTION6_METHODS, 0.5)
    study.ideal["benchmark"] = job("ideal", ("proposed",), 0.5)
    study.claims["benchmark"] = judge_claims(study.section6["benchmark"], study.ideal["benchmark"],
                                             study.table1["benchmark"])
    return study


@pytest.mark.parametrize("quick", [True, False])
def test_a_quick_runs_tables_say_so_in_every_file_they_go_to(tmp_path, quick):
    # the quick run's tables were titled as the full run's ("final estimates after 8 s"): its CSV, JSON and the
    # README section --update-readme wrote gave short-record numbers nothing marked as not the paper's (the CSV,
    # which has no title, kept nothing of it until 2026-12-25)
    import csv
    import html
    import json

    from servoid.experiments.report import QUICK_MARK, update_readme, write_report
    from servoid.tables import Table

    same = Table("emps-identification", "EMPS: on-line estimates", ["method", "M"], [["Proposed", 95.0]])
    tables = write_report(small_study(quick), tmp_path, extra=[same])
    md = (tmp_path / "report.md").read_text()
    page = (tmp_path / "report.html").read_text()
    readme = tmp_path / "README.md"
    readme.write_text("<!-- reproduce:begin -->\n<!-- reproduce:end -->\n")
    update_readme(readme, tables)
    shortened = [t for t in tables if t.key != "emps-identification"]
    assert {t.key for t in shortened} >= {"table1-benchmark", "table2-benchmark", "table3-benchmark", "claims"}
    for t in shortened:
        title = json.loads((tmp_path / f"{t.key}.json").read_text())["title"]
        assert (QUICK_MARK in title) is quick, title
        # the CSV has no title of its own: a quick one opens with it as a comment, then the columns and rows
        lines = (tmp_path / f"{t.key}.csv").read_text().splitlines()
        assert (lines[0] == f"# {title}") is quick, lines[0]
        assert next(csv.reader(lines[quick:])) == list(t.columns), t.key
        assert (f"**{title}**" in md) and (f"**{title}**" in readme.read_text()), title
    # the EMPS record and the differentiator benchmark are the same in both runs: not marked
    assert QUICK_MARK not in json.loads((tmp_path / "emps-identification.json").read_text())["title"]
    assert not (tmp_path / "emps-identification.csv").read_text().startswith("#")
    assert ("**Quick run, short records" in md) is quick and "**Quick run (quick run" not in md and (html.escape(QUICK_MARK) in page.split("</title>")[0]) is quick
    captions = [line for line in md.splitlines() if line.startswith("*Fig.")]
    assert len(captions) == 3 and all((QUICK_MARK in c) is quick for c in captions), captions


def test_every_caption_naming_rls_or_rmc_says_interpretation_or_reconstruction(tmp_path):
    # Fig. 2's caption read "estimates of LS, RLS, RMC (reconstruction) and the proposed method": the RLS
    # state-variable filter, an interpretation of the paper, shown as the paper's RLS
    import re

    from servoid.experiments.report import write_report

    write_report(small_study(False), tmp_path)
    captions = [line for line in (tmp_path / "report.md").read_text().splitlines()
                if line.startswith("*") and line.endswith("*") and not line.startswith("**")]
    named = [c for c in captions if re.search(r"\b(RLS|RMC)\b", c)]
    assert named
    for c in named:
        assert not re.search(r"\bRLS\b(?! \(interpretation\))", c), c
        assert not re.search(r"\bRMC\b(?! \(reconstruction\))", c), c


def test_the_claims_evidence_names_rls_and_rmc_with_what_they_are(tmp_path):
    # the 'faster' evidence compared the proposed method with bare "rls 0.0776, rmc 1.59e+04" in the claims table
    # and the conclusions: the interpretation and the reconstruction read as the paper's RLS and RMC
    import re

    from servoid.experiments.paper import CLAIMS
    from servoid.experiments.report import paper_tables, write_report

    study = small_study(False)
    (claims,) = [t for t in paper_tables(study) if t.key == "claims"]
    write_report(study, tmp_path)
    conclusions = (tmp_path / "report.md").read_text().split("## Conclusions")[1]
    for _, claim in CLAIMS:                      # the paper's own words, about the paper's methods
        conclusions = conclusions.replace(claim, "")
    texts = [r[3] for r in claims.rows] + [conclusions]
    tags = {"rls": "interpretation", "rmc": "reconstruction"}
    mentions = [(m.group(1), text[m.end():]) for text in texts for m in re.finditer(r"\b(rls|rmc)\b", text, re.I)]
    assert len(mentions) >= 4
    for name, after in mentions:
        assert re.match(rf"\s*\([^)]*\b{tags[name.lower()]}\b", after), (name, after[:40])


def test_every_axis_of_the_papers_figures_is_named(tmp_path, monkeypatch):
    # Figs 3 and 4 had a logarithmic y axis with no name: |theta_tilde^T phi2| and S(t) in what, eigenvalues of what
    import servoid.experiments.report as report

    drawn = []
    monkeypatch.setattr(paper_plots, "save_figure", lambda fig, path: drawn.append((path.name, fig)))
    study = small_study(False)
    job = study.section6["benchmark"]
    report.figure_estimates(job, ("rls", "proposed"), tmp_path / "fig2.png", "Fig. 2")
    report.figure_omega1(job, tmp_path / "fig3.png", "Fig. 3")
    report.figure_eigenvalues(job, tmp_path / "fig4.png", "Fig. 4")
    assert [name for name, _ in drawn] == ["fig2.png", "fig3.png", "fig4.png"]
    for name, fig in drawn:
        for ax in fig.axes:
            if ax.get_visible():
                assert ax.get_ylabel().strip(), (name, ax.get_title())
        assert any(ax.get_xlabel().startswith("t [s]") for ax in fig.axes), name


def test_the_differentiator_tables_note_gives_its_scales_with_units():
    # the note read "Errors in percent of the RMS of the true signal (v: 2.951, a: 5.739)": the scale of every
    # percentage in the table with no unit
    import re
    from types import SimpleNamespace

    from servoid.derivatives.compare import compare_differentiators

    h = 1e-3
    t = np.arange(3000) * h
    w = 20.0                                     # eight periods after the settling time: RMS = amplitude / sqrt 2
    log = SimpleNamespace(position=np.sin(w * t), true_velocity=w * np.cos(w * t),
                          true_acceleration=-w * w * np.sin(w * t), sample_time=h, t=t)
    specs = [{"kind": "dirty", "tau": 0.01}]
    for unit, want in (("rad", ("rad/s", "rad/s^2")), ("mm", ("mm/s", "mm/s^2")),
                       (None, ("position units/s", "position units/s^2"))):
        note = compare_differentiators(log, specs, settle=0.5, unit=unit).note
        scales = re.search(r"\(v: ([0-9.e+-]+) ([^,]+), a: ([0-9.e+-]+) ([^)]+)\)", note)
        assert scales, note
        assert (scales.group(2), scales.group(4)) == want, note
        assert float(scales.group(1)) == pytest.approx(w / np.sqrt(2.0), rel=0.02)
        assert float(scales.group(3)) == pytest.approx(w * w / np.sqrt(2.0), rel=0.02)


def test_table3_says_what_unit_its_rms_is_in():
    # Table 3's "RMS a" beside the accuracy table's "RMS error (% of the true value)": Table 3's is in the
    # parameter's units (0.0776 for a = 0.35 is 22 %), and nothing said so
    from servoid.experiments.report import paper_tables

    tables = [t for t in paper_tables(small_study(False)) if t.key.startswith("table3-")]
    assert tables
    for t in tables:
        assert any(c.startswith("RMS ") for c in t.columns)
        assert "each parameter's own units" in t.note and "not %" in t.note, t.note
        assert "t2% 0 s" in t.note and "only once the record is in" in t.note, t.note


def test_the_report_names_its_configurations_as_an_installed_package_finds_them(tmp_path):
    # before: "Configurations: `examples/paper-table1.toml`, ...", paths of a checkout that a user who installed
    # servoid, running reproduce in their own folder, does not have
    import re

    from servoid import example_path
    from servoid.experiments.report import write_report

    write_report(small_study(False), tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert "examples/" not in md
    head = next(line for line in md.splitlines() if line.startswith("Configurations:"))
    named = re.findall(r"`([a-z0-9-]+)`", head.split("(`servoid examples`")[0]) + re.findall(r"the example `([a-z0-9-]+)`", md)
    assert {"paper-table1", "benchmark-table1", "paper-section6", "servo-benchmark", "emps"} <= set(named), named
    assert all(example_path(name).is_file() for name in named), named
