"""servoid reproduce: regression test of the paper studies at reduced length (full length: slow)."""

import json
import math
import re

import numpy as np
import pytest

from servoid.cli import main
from servoid.diagnostics import excitation, lyapunov_margin
from servoid.experiments.paper import run_paper_study
from servoid.experiments.report import README_BEGIN, README_END, paper_tables, report_outputs, update_readme, write_report

# one worker runs the module (CI's "-n 2 --dist loadgroup"): the quick study below is computed once, where spread
# over two workers each computed it (105 s apiece without the JIT)
pytestmark = pytest.mark.xdist_group("reproduce")


@pytest.fixture(scope="module")
def quick_study():
    return run_paper_study(quick=True)


def test_constant_reference_is_flagged_and_rich_references_are_not(quick_study):
    for variant, jobs in quick_study.table1.items():
        passed = [j.methods["proposed"].pe_passed for j in jobs]
        assert passed[0] is False, variant
        assert passed[3] and passed[4], variant
        assert "excitation too poor" in jobs[0].methods["proposed"].pe_message


def test_tables_have_every_method_and_parameter(quick_study):
    tables = {t.key: t for t in paper_tables(quick_study)}
    t2 = tables["table2-benchmark"]
    labels = [r[0] for r in t2.rows]
    assert labels[:5] == ["nominal", "LS (off-line batch)", "RLS (state-variable filter, interpretation)",
                          "RMC (reconstruction)", "Proposed"]
    assert t2.columns[1:5] == ["a", "b", "c", "beta"]
    assert len(tables["table1-paper"].rows) == 6
    claims = tables["claims"]
    assert len(claims.rows) == 8 and all(r[2] in ("yes", "partly", "no") for r in claims.rows)


#: Reduced-length (8 s) values of the documented benchmark and the literal paper set-up, pinned: final
#: errors (%) to 2 % of their value or 0.01 point, RMS errors to 2 %, times to the 2 % band to 10 ms
#: (NaN: not in the band at the end).  Identical with and without the JIT (to ~1e-10); a change in the
#: method, the simulation or the differentiator moves them.
PINNED = {
    # batch LS by model-corrected instrumental variables (was [-0.144785, -0.183597, -0.099959, -0.813926] with
    # the paper's low-pass preprocessing, which the literal paper set-up keeps; [-0.018385, 0.000515, -0.00156,
    # 0.004343] before the second pass through the sensor)
    ("benchmark", "batch-ls"): dict(err=[-0.003338, 0.001707, 0.000962, 0.004665]),
    # RLS with the state-variable filter discretised per signal hold (first-order hold on the position), its
    # start-up waited out to 1e-6 (was err [-0.478849, -0.263846, -0.178491, -0.182377], rms [0.37771, 15.600078,
    # 2.389533, 0.889848], band [1.712, 1.86, 1.942, 2.714] with five time constants)
    ("benchmark", "rls"): dict(err=[-0.22034, -0.30094, -0.183428, -0.176401],
                               rms=[1.364934, 21.26345, 3.142481, 4.227819], band=[4.417, 4.631, 4.216, 4.252]),
    ("benchmark", "rmc"): dict(err=[11.577014, 0.819354, 2.297888, -15.579149],
                               band=[np.nan, 4.626, np.nan, np.nan]),
    ("benchmark", "proposed"): dict(err=[2.286484, 0.456496, 0.598298, 5.453673],
                                    rms=[3.561024, 63.159255, 21.571632, 9.905447],
                                    band=[np.nan, 7.054, 5.384, np.nan]),
    ("paper", "batch-ls"): dict(err=[-0.134971, -0.022536, -0.025911, -2.926837]),
    ("paper", "proposed"): dict(err=[667.240831, 66.128763, 57.643956, -635.616381],
                                rms=[3.235819, 38.269398, 5.602911, 8.122843]),
}


@pytest.mark.parametrize("variant, method", sorted(PINNED))
def test_regression_values(quick_study, variant, method):
    r = quick_study.section6[variant].methods[method]
    want = PINNED[(variant, method)]
    assert list(r.error_percent) == pytest.approx(want["err"], rel=0.02, abs=0.01)
    if "rms" in want:
        assert list(r.rms) == pytest.approx(want["rms"], rel=0.02)
    if "band" in want:
        assert list(r.time_to_band) == pytest.approx(want["band"], abs=0.01, nan_ok=True)


def test_regression_values_ideal_sensor_and_table1(quick_study):
    ideal = quick_study.ideal["benchmark"].methods["proposed"].error_percent
    assert list(ideal) == pytest.approx([2.484528, 0.394506, 0.514581, 6.002114], rel=0.02, abs=0.01)
    t1 = [float(np.max(np.abs(j.methods["proposed"].error_percent))) for j in quick_study.table1["benchmark"]]
    assert t1 == pytest.approx([4239.19, 71.732, 19.545, 56.024, 192.333], rel=0.02)
    verdicts = {v: {k: c[0] for k, c in quick_study.claims[v].items()} for v in quick_study.claims}
    assert verdicts == {"benchmark": {"faster": "no", "offline": "no", "quantization": "partly", "sines": "no"},
                        "paper": {"faster": "no", "offline": "no", "quantization": "no", "sines": "no"}}


def _pipes(line: str) -> int:
    return len(re.findall(r"(?<!\\)\|", line))


def markdown_tables(text: str) -> list[list[str]]:
    """Every Markdown table of ``text`` (runs of lines starting with '|')."""
    tables, cur = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            tables.append(cur)
            cur = []
    return tables


def assert_tables_well_formed(text: str, where: str, expect: int) -> None:
    tables = markdown_tables(text)
    assert len(tables) >= expect, where
    for tab in tables:
        assert len(tab) >= 2 and re.fullmatch(r"\|(---\|)+", tab[1]), (where, tab[:2])
        counts = {_pipes(line) for line in tab}
        assert len(counts) == 1, (where, tab[0], [(_pipes(x), x[:60]) for x in tab if _pipes(x) != _pipes(tab[0])][:3])


def test_generated_markdown_tables_have_one_cell_count(tmp_path, quick_study):
    tables = paper_tables(quick_study)
    assert any("|" in c for t in tables for c in t.columns)     # 'max |error| %': the case that broke
    write_report(quick_study, tmp_path)
    assert_tables_well_formed((tmp_path / "report.md").read_text(), "report.md", len(tables))
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{README_BEGIN}\nold\n{README_END}\n\ntail\n")
    update_readme(readme, tables)
    assert_tables_well_formed(readme.read_text(), "README (generated)", len(tables))


def test_shipped_readme_tables_are_well_formed():
    from pathlib import Path

    text = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    assert_tables_well_formed(text, "README.md", 2)


def test_report_html_is_rendered_markdown_and_self_contained(tmp_path, quick_study):
    write_report(quick_study, tmp_path)
    page = (tmp_path / "report.html").read_text()
    assert page.count("<table>") == len(markdown_tables((tmp_path / "report.md").read_text()))
    assert "<ul>" in page and re.search(r"<ul>\s*<li>", page) and "<li>" in page
    assert not re.search(r"<li>(?:(?!</li>).)*$", page.split("<ul>")[0], re.S)   # no list item outside a list
    assert "<th>max |error| %</th>" in page                     # the escaped pipe renders as a pipe, in one cell
    assert not re.search(r"""(?:src|href)\s*=\s*["']?(?:https?:)?//""", page)    # no outside assets
    imgs = re.findall(r"<img [^>]*src=\"([^\"]+)\"", page)
    assert imgs and all(s.startswith("data:image/png;base64,") for s in imgs)


def test_report_outputs_lists_every_file_written(tmp_path, quick_study):
    from servoid.experiments.emps import run_emps_study  # noqa: F401  (the list covers the full report)

    write_report(quick_study, tmp_path)
    written = {p.name for p in tmp_path.iterdir()}
    listed = {p.name for p in report_outputs(tmp_path)}
    assert written <= listed


def test_reproduce_and_demo_refuse_to_overwrite(tmp_path, capsys):
    (tmp_path / "report.md").write_text("edited by hand")
    assert main(["reproduce", "--out", str(tmp_path), "--quick", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "report.md" in err and "--force" in err
    assert (tmp_path / "report.md").read_text() == "edited by hand"
    (tmp_path / "servo-benchmark.png").write_text("old")
    assert main(["demo", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "servo-benchmark" in err and "--force" in err and (tmp_path / "servo-benchmark.png").read_text() == "old"


def test_report_files(tmp_path, quick_study):
    write_report(quick_study, tmp_path)
    for name in ("report.md", "report.html", "fig2-benchmark.png", "fig3-paper.png", "fig4-benchmark.png",
                 "table1-paper.csv", "table3-benchmark.json", "claims.csv"):
        assert (tmp_path / name).stat().st_size > 0, name
    html = (tmp_path / "report.html").read_text()
    assert "data:image/png;base64," in html and "RMC (reconstruction)" in html
    assert json.loads((tmp_path / "table2-paper.json").read_text())["columns"][0] == "method"
    assert not list(tmp_path.glob(".*.tmp"))


def test_report_interrupted_while_its_figures_are_drawn_leaves_none_of_its_files(tmp_path, quick_study, monkeypatch):
    # Ctrl-C while the figures were drawn left the tables' CSV and JSON files (and the figures drawn so far), and
    # `servoid reproduce` without --force then refused them as existing outputs
    import servoid.experiments.report as report

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "figure_eigenvalues", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_report(quick_study, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    monkeypatch.undo()
    write_report(quick_study, tmp_path)
    assert (tmp_path / "report.md").is_file() and (tmp_path / "fig4-paper.png").is_file()
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_excitation_flags_a_missing_direction(rng):
    t = np.arange(10000) * 1e-3
    phi = np.column_stack([np.sin(t), np.cos(3 * t), np.ones_like(t)])
    ok = excitation(phi, np.ones(t.size, bool), 1e-3, ("a", "b", "c"))
    assert ok.passed
    phi[:, 1] = 2 * phi[:, 2]
    bad = excitation(phi, np.ones(t.size, bool), 1e-3, ("a", "b", "c"))
    assert not bad.passed and set(bad.weak) == {"b", "c"}


def test_excitation_names_the_common_scale_when_the_forces_nearly_cancel(rng):
    """x'' = theta . phi with two large forces that nearly cancel (the acceleration 1 % of them): the weakest
    direction is theta itself, the inertia, and the message says so; a plain collinearity is not called that."""
    t = np.arange(20000) * 1e-3
    f = np.sin(1.3 * t) + 0.5 * np.sin(3.1 * t)
    acc = 0.01 * np.cos(2.2 * t)
    # theta = (2, 4): 2 phi_1 + 4 phi_2 = acc with 2 phi_1 = f + acc and 4 phi_2 = -f
    phi = np.column_stack([(f + acc) / 2.0, -f / 4.0])
    phi += 1e-4 * rng.standard_normal(phi.shape)
    ex = excitation(phi, np.ones(t.size, bool), 1e-3, ("a", "b"), theta=[2.0, 4.0])
    assert not ex.passed and ex.scale_cos > 0.99 and 0.005 < ex.rho < 0.02
    assert "common scale of every parameter" in ex.message() and "the inertia" in ex.message()
    # the same columns with estimates across the weak direction: a collinearity, not the scale
    other = excitation(phi, np.ones(t.size, bool), 1e-3, ("a", "b"), theta=[2.0, -4.0])
    assert not other.passed and other.scale_cos < 0.1 and "common scale" not in other.message()
    assert math.isnan(excitation(phi, np.ones(t.size, bool), 1e-3, ("a", "b")).scale_cos)


def test_lyapunov_margin_solves_36():
    from servoid.models import Regressor

    reg = Regressor.parse(["-velocity", "input", "-sin(position)", "1"])
    m = lyapunov_margin(reg, [0.35, 87.0, 13.2, 0.5], kp=1.0, kd=0.1, mu=(7.83, 0.4525, 0.02))
    A = np.array([[0.0, 1.0], [-87.0, -(0.35 + 8.7)]])
    np.testing.assert_allclose(0.5 * (A.T @ m.P1 + m.P1 @ A), -np.eye(2), atol=1e-12)
    assert m.beta2 == pytest.approx(13.2) and m.s1 == pytest.approx(1 - 1.5 * m.beta1 * 13.2)


@pytest.mark.slow
def test_full_reproduce_command(tmp_path):
    assert main(["reproduce", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "report.html").exists()


def test_every_table_and_legend_of_the_report_labels_rls_and_rmc(tmp_path, quick_study, monkeypatch):
    # RMC is a reconstruction, the RLS filter reading an interpretation: every row and legend entry says so
    # (the zoo tables said bare 'rmc', 'rls'; the EMPS tables, fig-emps and the fig2 legend 'RLS'; the accuracy
    # study 'RLS, state-variable filter')
    import servoid.plotting.paper as paper_plots
    import servoid.plotting.zoo as zoo_plots
    from servoid.estimators.registry import display_label
    from servoid.experiments.accuracy import run_accuracy_study
    from servoid.experiments.emps import run_emps_study
    from servoid.experiments.zoo import run_zoo

    shown = []

    def recording(save):
        def save_figure(fig, path):
            for ax in fig.axes:
                if ax.get_legend() is not None:
                    shown.extend(t.get_text() for t in ax.get_legend().get_texts())
                shown.extend(t.get_text() for t in ax.get_yticklabels())
            save(fig, path)
        return save_figure

    for mod in (paper_plots, zoo_plots):
        monkeypatch.setattr(mod, "save_figure", recording(mod.save_figure))
    # the studies' rls rows only (and the zoo's rmc): their labels are what is checked, the other methods' rows
    # cost minutes without the JIT
    from servoid.experiments.accuracy import METHODS as ACCURACY_METHODS
    accuracy = run_accuracy_study(quick=True, cores=1, seeds=1, methods=[m for m in ACCURACY_METHODS if m[1] == "rls"])
    zoo = run_zoo(plants=1, seed=2, methods=("rls", "rmc", "proposed"), duration=(3.0, 3.0), cores=1)
    tables = write_report(quick_study, tmp_path, emps=run_emps_study(methods=("rls",)), accuracy=accuracy, zoo=zoo)
    assert {t.key for t in tables} >= {"zoo", "zoo-families", "emps-identification", "emps-validation", "accuracy",
                                       "table2-paper", "table3-benchmark"}
    tags = {"rls": "interpretation", "rmc": "reconstruction"}
    named = [(t.key, c) for t in tables for row in t.rows for c in row
             if isinstance(c, str) and re.match(r"(rls|rmc)\b", c.lower())]
    assert {k for k, _ in named} >= {"zoo", "zoo-families", "emps-identification", "emps-validation", "accuracy",
                                     "table2-paper", "table3-paper"}
    assert all(tags[c[:3].lower()] in c for _, c in named), [x for x in named if tags[x[1][:3].lower()] not in x[1]]
    legends = [x for x in shown if re.match(r"(rls|rmc)\b", x.lower())]
    assert len(legends) >= 6 and all(tags[x[:3].lower()] in x for x in legends), legends
    assert display_label("rls") == "RLS (interpretation)" and display_label("rmc") == "RMC (reconstruction)"


def test_the_quick_reports_header_says_what_each_study_ran_and_times_the_figures(tmp_path, quick_study, monkeypatch):
    # the header said "quick run, 8 s per simulation" while the differentiator table is the full 20 s record,
    # and its wall time was taken before the tables and figures were written
    import time

    import servoid.experiments.report as report
    from servoid.tables import Table

    slow = report.figure_estimates

    def figure_estimates(*args, **kwargs):
        time.sleep(0.4)
        return slow(*args, **kwargs)

    monkeypatch.setattr(report, "run_paper_study", lambda **kw: quick_study)
    monkeypatch.setattr(report, "run_emps_study", lambda: None)
    monkeypatch.setattr(report, "run_accuracy_study", lambda **kw: None)
    monkeypatch.setattr(report, "run_zoo", lambda **kw: None)
    monkeypatch.setattr(report, "run_benchmark", lambda: Table("differentiators-servo-benchmark", "d", ["a"], [[1]]))
    monkeypatch.setattr(report, "figure_estimates", figure_estimates)
    report.reproduce(tmp_path, quick=True, echo=lambda *a: None)
    head = (tmp_path / "report.md").read_text().splitlines()[2]
    assert "quick run: the paper studies and the accuracy study 8 s per simulation" in head, head
    assert "the differentiator study the servo benchmark's full 20 s record" in head, head
    assert "the plant zoo 8 plants of 10 s" in head, head
    seconds = float(re.search(r"; ([0-9.]+) s wall time, the studies, tables and figures", head).group(1))
    assert seconds >= 0.4 * len(quick_study.section6), head
