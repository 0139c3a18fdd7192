"""servoid reproduce: regression test of the paper studies at reduced length (full length: slow)."""

import json

import numpy as np
import pytest

from servoid.cli import main
from servoid.diagnostics import excitation, lyapunov_margin
from servoid.experiments.paper import run_paper_study
from servoid.experiments.report import paper_tables, write_report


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


def test_benchmark_regression_values(quick_study):
    """Reduced-length (8 s) regression values of the documented benchmark; they change only with the method."""
    job = quick_study.section6["benchmark"]
    prop = job.methods["proposed"]
    assert np.max(np.abs(prop.error_percent)) < 10.0
    assert np.max(np.abs(job.methods["rls"].error_percent)) < 2.0
    # off-line LS on 8 s of quantized data
    assert np.max(np.abs(job.methods["batch-ls"].error_percent)) < 30.0


def test_report_files(tmp_path, quick_study):
    write_report(quick_study, tmp_path)
    for name in ("report.md", "report.html", "fig2-benchmark.png", "fig3-paper.png", "fig4-benchmark.png",
                 "table1-paper.csv", "table3-benchmark.json", "claims.csv"):
        assert (tmp_path / name).stat().st_size > 0, name
    html = (tmp_path / "report.html").read_text()
    assert "data:image/png;base64," in html and "RMC (reconstruction)" in html
    assert json.loads((tmp_path / "table2-paper.json").read_text())["columns"][0] == "method"
    assert not list(tmp_path.glob(".*.tmp"))


def test_excitation_flags_a_missing_direction(rng):
    t = np.arange(10000) * 1e-3
    phi = np.column_stack([np.sin(t), np.cos(3 * t), np.ones_like(t)])
    ok = excitation(phi, np.ones(t.size, bool), 1e-3, ("a", "b", "c"))
    assert ok.passed
    phi[:, 1] = 2 * phi[:, 2]
    bad = excitation(phi, np.ones(t.size, bool), 1e-3, ("a", "b", "c"))
    assert not bad.passed and set(bad.weak) == {"b", "c"}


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
