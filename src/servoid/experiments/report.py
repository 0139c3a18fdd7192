"""``servoid reproduce``: tables, figures and conclusions of the paper's studies.

Writes into ``out``: ``report.md``, a self-contained ``report.html`` (figures
embedded), the PNG figures and every table as CSV and JSON.
"""

from __future__ import annotations

import base64
import html
import os
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .._version import __version__
from ..atomic import atomic_paths, atomic_write_text, check_output, check_output_dir, ensure_writable_dir
from ..errors import ServoidError
from ..estimators.registry import display_label
from ..plotting.paper import figure_accuracy, figure_eigenvalues, figure_emps, figure_estimates, figure_omega1
from ..progress import Progress
from .accuracy import accuracy_tables, accuracy_trials, run_accuracy_study
from .differentiators import differentiators_seconds, run_benchmark
from .emps import emps_tables, run_emps_study
from .paper import (
    CLAIMS,
    EXTRA_METHODS,
    PAPER_RUNS,
    SECTION6_METHODS,
    VARIANTS_S6,
    VARIANTS_T1,
    PaperStudy,
    run_paper_study,
)
from ..tables import Table
from .zoo import run_zoo

__all__ = ["paper_tables", "write_report", "reproduce", "report_outputs", "README_BEGIN", "README_END", "update_readme",
           "check_readme"]

README_BEGIN = "<!-- reproduce:begin -->"
README_END = "<!-- reproduce:end -->"

_VARIANT_TITLE = {"paper": "literal paper configuration", "benchmark": "project benchmark configuration"}


def paper_tables(study: PaperStudy) -> list[Table]:
    tables = []
    for variant, jobs in study.table1.items():
        names = jobs[0].parameters
        rows = [["nominal", *jobs[0].truth, "", "", ""]]
        for i, job in enumerate(jobs):
            r = job.methods["proposed"]
            rows.append([f"x_d{i}", *r.theta, float(np.max(np.abs(r.error_percent))), r.pe_passed, r.pe_worst])
        tables.append(Table(f"table1-{variant}", f"Table 1 ({_VARIANT_TITLE[variant]}, {VARIANTS_T1[variant]}): "
                            f"final estimates after {study.duration:g} s, proposed method",
                            ["reference", *names, "max |error| %", "lambda-PE passed", "PE lambda_min (normalised)"],
                            rows, note="lambda-PE test (27): normalised smallest eigenvalue of the information over "
                                       "every 5 s window above 1e-3 (servoid.diagnostics.excitation)."))
    for variant, job in study.section6.items():
        names = job.parameters
        methods = [m for m in SECTION6_METHODS + EXTRA_METHODS if m in job.methods]
        rows = [["nominal", *job.truth, ""]]
        for m in methods:
            r = job.methods[m]
            rows.append([display_label(m, r.label), *r.theta, float(np.max(np.abs(r.error_percent)))])
        tables.append(Table(f"table2-{variant}", f"Table 2 ({_VARIANT_TITLE[variant]}, {VARIANTS_S6[variant]}): "
                            f"final estimates after {study.duration:g} s", ["method", *names, "max |error| %"], rows,
                            note="RMC is a reconstruction of ref. [25] (not available); the RLS state-variable filter "
                                 "is an interpretation of the paper's settings."))
        rows = []
        for m in methods:
            r = job.methods[m]
            rows.append([display_label(m, r.label), *r.rms, *r.time_to_band])
        tables.append(Table(f"table3-{variant}", f"Table 3 ({_VARIANT_TITLE[variant]}): RMS parameter error (60) "
                            "over the run and time to stay within 2 % (s)",
                            ["method", *[f"RMS {n}" for n in names], *[f"t2% {n}" for n in names]], rows,
                            note="RMS over every sample of the run, the initial estimates included, as (60), in "
                                 "each parameter's own units (not %, as Table 2's error); '-' = not within 2 % at "
                                 "the end. The off-line LS has one estimate for the whole record, so its RMS is its "
                                 "final error and its t2% 0 s, though the estimate exists only once the record is in."))
    rows = []
    for variant, claims in study.claims.items():
        for key, text in CLAIMS:
            verdict, evidence = claims[key]
            rows.append([_VARIANT_TITLE[variant], text, verdict, evidence])
    tables.append(Table("claims", "The paper's claims, answered from these runs", ["configuration", "claim", "holds?",
                        "evidence"], rows))
    return tables


#: What a quick run's tables, figures and page say of themselves: its short records are not the paper's.
QUICK_MARK = "quick run, short records: not the paper's numbers"
#: Tables whose study is the same in the quick and the full run (the real EMPS record, the full benchmark record).
_SAME_WHEN_QUICK = ("emps-identification", "emps-validation", "differentiators-servo-benchmark")


def _quick_marked(tables: list[Table]) -> list[Table]:
    """``tables`` with the title of each one a quick run shortened marked :data:`QUICK_MARK`: the marks go with
    a table into its CSV (a first line ``# TITLE``), its JSON and the README (``--update-readme``), where the
    page's header does not."""
    return [t if t.key in _SAME_WHEN_QUICK else replace(t, title=f"{t.title} ({QUICK_MARK})") for t in tables]


def _figures(study: PaperStudy, out: Path) -> list[tuple[str, str]]:
    figs = []
    for variant, job in study.section6.items():
        title = _VARIANT_TITLE[variant]
        short = title + (", quick run" if study.quick else "")         # the figure's own title: one line
        title += f" ({QUICK_MARK})" if study.quick else ""
        f2, f3, f4 = (out / f"fig{i}-{variant}.png" for i in (2, 3, 4))
        figure_estimates(job, SECTION6_METHODS, f2, f"Fig. 2, {short}: estimates")
        figure_omega1(job, f3, f"Fig. 3, {short}: region Omega1 (62)")
        figure_eigenvalues(job, f4, f"Fig. 4, {short}: lambda_min(P^-1), lambda_min(R)")
        figs += [(f2.name, f"Fig. 2 ({title}): estimates of LS, {display_label('rls', 'RLS')}, "
                           f"{display_label('rmc', 'RMC')} and the proposed method; nominal dashed"),
                 (f3.name, f"Fig. 3 ({title}): |theta_tilde^T phi2| against S(t)"),
                 (f4.name, f"Fig. 4 ({title}): smallest eigenvalues of P^-1 and R")]
    return figs


def _conclusions(study: PaperStudy) -> str:
    lines = ["## Conclusions (generated from the numbers above)", ""]
    for variant, claims in study.claims.items():
        lines.append(f"*{_VARIANT_TITLE[variant]}*")
        lines.append("")
        for key, text in CLAIMS:
            verdict, evidence = claims[key]
            lines.append(f"- **{text}: {verdict}.** {evidence}.")
        lines.append("")
    for variant, job in study.section6.items():
        s = job.methods["proposed"].series
        lines.append(f"- Theorem 2 margins ({_VARIANT_TITLE[variant]}, true parameters, Q = I, alpha1 = alpha2 = 1): "
                     f"s1 = {s['s1']:.4g} (needs > 0), beta1 = {s['beta1']:.3g}, beta2 = {s['beta2']:.3g}, "
                     f"beta3 = {s['beta3']:.3g}; |theta_tilde^T phi2| > S(t) on "
                     f"{100 * np.nanmean(s['theta_tilde_phi2'] > s['S']):.1f} % of the active samples.")
        for m, r in job.methods.items():
            for w in r.warnings:
                lines.append(f"- {display_label(m, r.label)}, {_VARIANT_TITLE[variant]}: {w}.")
    return "\n".join(lines)


def write_report(study: PaperStudy, out, *, elapsed: float | None = None, emps=None, accuracy=None,
                 extra=(), zoo=None, runs: str | None = None, started: float | None = None) -> list[Table]:
    """The report's tables, figures, ``report.md`` and ``report.html`` into ``out``.

    ``runs`` says what each study simulated (the header; default: the paper studies' length); ``started``, a
    ``time.perf_counter()`` reading, gives the header's wall time up to the page itself (the studies, the
    tables and the figures; ``elapsed`` instead states a given number of seconds).  Every file or none: they are
    written into a temporary folder inside ``out`` and renamed into place together
    (:class:`~servoid.atomic.atomic_paths`); a Ctrl-C while the figures were drawn left the tables' files, which
    ``servoid reproduce`` without ``--force`` then refused to overwrite.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".report-", suffix=".tmp", dir=out))
    try:
        tables = _write_report(study, stage, elapsed=elapsed, emps=emps, accuracy=accuracy, extra=extra, zoo=zoo,
                               runs=runs, started=started)
        names = sorted(f.name for f in stage.iterdir())
        with atomic_paths([out / n for n in names]) as tmps:
            for name, tmp in zip(names, tmps):
                os.replace(stage / name, tmp)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return tables


def _write_report(study, out: Path, *, elapsed, emps, accuracy, extra, zoo, runs, started) -> list[Table]:
    """:func:`write_report`'s files, written into the folder ``out``."""
    tables = (paper_tables(study) + (emps_tables(emps) if emps is not None else [])
              + (accuracy_tables(accuracy) if accuracy is not None else []) + list(extra)
              + ([zoo.summary(), zoo.family_table()] if zoo is not None else []))
    quick = f" ({QUICK_MARK})" if study.quick else ""
    if quick:
        tables = _quick_marked(tables)
    for t in tables:
        # a CSV has no title: a quick run's marked one opens with it as a comment line (pandas: comment="#")
        mark = f"# {t.title}\n" if quick and QUICK_MARK in t.title else ""
        atomic_write_text(out / f"{t.key}.csv", mark + t.to_csv())
        atomic_write_text(out / f"{t.key}.json", t.to_json())
    figs = _figures(study, out)
    if emps is not None:
        figure_emps(emps, out / "fig-emps.png")
        figs.append(("fig-emps.png", "EMPS: deviation of the on-line estimates from IDIM-LS over the record"))
    if accuracy is not None:
        figure_accuracy(accuracy, out / "fig-accuracy.png")
        figs.append(("fig-accuracy.png", f"Accuracy study{quick}: worst final error against encoder resolution"))
    if zoo is not None:
        zoo.plot(out / "fig-zoo.png")
        figs.append(("fig-zoo.png", f"Plant zoo (seed {zoo.seed}, docs/zoo.md){quick}: worst final error per plant "
                                    "and method, every method with its defaults; crosses warned"))
    if started is not None:
        elapsed = time.perf_counter() - started
    runs = runs or f"{'quick' if study.quick else 'full'} run, {study.duration:g} s per simulation"
    head = ["# servoid reproduction of Miranda-Colorado (2018)", "",
            f"servoid {__version__}; {runs}"
            + (f"; {elapsed:.1f} s wall time, the studies, tables and figures (all but writing this page)"
               if elapsed is not None else "") + ".",
            "Configurations: the shipped examples `paper-table1`, `benchmark-table1`, `paper-section6` and "
            "`servo-benchmark` (`servoid examples` lists their files). RMC is a *reconstruction* of the "
            "paper's ref. [25]; the RLS filter reading is an *interpretation*. The EMPS tables use the real record "
            "of A. Janot, M. Gautier and M. Brunot, \"Data Set and Reference Models of EMPS\", 2019 Workshop on "
            "Nonlinear System Identification Benchmarks (the example `emps`).", ""]
    if quick:
        head += [f"**{QUICK_MARK[0].upper()}{QUICK_MARK[1:]}.** Every study but the EMPS and the differentiator ones ran on "
                     f"shortened records (the paper studies {study.duration:g} s instead of 20 s); its tables and "
                     "figures say so. `servoid reproduce` without `--quick` gives the numbers to quote.", ""]
    body = []
    for t in tables:
        body += [t.to_markdown(), ""]
    md = "\n".join(head + body + [_conclusions(study), ""] + [f"![{c}]({f})\n\n*{c}*\n" for f, c in figs])
    atomic_write_text(out / "report.md", md)
    atomic_write_text(out / "report.html", _html(md, out, title=f"servoid reproduction{quick}"))
    return tables


_HTML_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; line-height: 1.4; }}
table {{ border-collapse: collapse; margin: 1em 0; font-size: 0.85em; }}
td, th {{ border: 1px solid #bbb; padding: 3px 6px; text-align: right; }}
th {{ background: #f3f3f3; }}
td:first-child, th:first-child {{ text-align: left; }}
img {{ max-width: 100%; }}
code {{ background: #f3f3f3; padding: 0 2px; }}
</style>
</head>
<body>
{body}
</body>
</html>
"""


def _html(md: str, out: Path, title: str = "servoid reproduction") -> str:
    """``report.md`` as one self-contained HTML page: markdown-it-py (CommonMark with tables), figures
    embedded as base64 data URIs, no outside assets."""
    from markdown_it import MarkdownIt

    parser = MarkdownIt("commonmark", {"html": False}).enable("table")
    default_image = parser.renderer.rules["image"]

    def image(tokens, idx, options, env):
        token = tokens[idx]
        src = token.attrGet("src") or ""
        local = out / src
        if src and "://" not in src and local.is_file():
            mime = "image/svg+xml" if local.suffix.lower() == ".svg" else f"image/{local.suffix.lower().lstrip('.')}"
            token.attrSet("src", f"data:{mime};base64," + base64.b64encode(local.read_bytes()).decode("ascii"))
        return default_image(tokens, idx, options, env)

    parser.renderer.rules["image"] = image
    return _HTML_TEMPLATE.format(title=html.escape(title), body=parser.render(md))


def check_readme(readme, begin: str = README_BEGIN, end: str = README_END) -> str:
    """The text of ``--update-readme``'s file, or a :class:`ServoidError` when it is no file or lacks a marker.

    Run before the work as well as before the rewrite: a README without the markers (a user's own, in their
    folder, not servoid's checkout) was refused only after the whole run.
    """
    path = Path(readme)
    if not path.is_file():
        raise ServoidError(f"--update-readme {str(path)!r}: no such file; it rewrites the generated section of a "
                           f"Markdown file, between the markers {begin} ... {end} (servoid's own README.md in a "
                           "checkout); give such a file, or leave the option out")
    text = path.read_text(encoding="utf-8")
    if begin not in text or end not in text:
        raise ServoidError(f"{path}: markers {begin} ... {end} not found; add them where the tables belong")
    return text


def update_readme(readme, tables: list[Table], begin: str = README_BEGIN, end: str = README_END) -> None:
    """Replace the README's generated section (between ``begin`` and ``end``) with ``tables``."""
    path = Path(readme)
    text = check_readme(path, begin, end)
    body = "\n\n".join(t.to_markdown() for t in tables)
    new = text.split(begin)[0] + begin + "\n" + body + "\n" + end + text.split(end)[1]
    atomic_write_text(path, new)


#: Files of ``reproduce`` besides one CSV and one JSON per table (see :func:`report_outputs`).
_REPORT_FILES = ("report.md", "report.html", "fig-emps.png", "fig-accuracy.png", "fig-zoo.png")
_TABLE_KEYS = (*(f"table{i}-{v}" for i in (1, 2, 3) for v in ("paper", "benchmark")), "claims", "emps-identification",
               "emps-validation", "accuracy", "differentiators-servo-benchmark", "zoo",
               "zoo-families")


def report_outputs(out) -> list[Path]:
    """Every file :func:`reproduce` writes into ``out`` (report, figures, tables as CSV and JSON)."""
    out = Path(out)
    names = list(_REPORT_FILES) + [f"fig{i}-{v}.png" for i in (2, 3, 4) for v in ("paper", "benchmark")]
    names += [f"{k}.{ext}" for k in _TABLE_KEYS for ext in ("csv", "json")]
    return [out / n for n in names]


def reproduce(out, *, quick: bool = False, cores: int | None = None, readme=None, echo=print, force: bool = True,
              progress=None) -> PaperStudy:
    """Run every study and write the report into ``out``.

    ``force=False`` refuses (before any work) when ``out`` already holds one of the report's files, and a folder
    ``out`` that cannot be written is refused before any work too; ``progress`` is a stream (e.g. ``sys.stderr``) for progress lines, or None.
    """
    check_output_dir(out, option="--out")
    for p in report_outputs(out):
        check_output(p)                 # a directory or a device where a file goes: refused even with force
    if readme is not None:
        check_readme(readme)
    if not force:
        for p in report_outputs(out):
            if p.exists():
                raise ServoidError(f"output {str(p)!r} exists; pass --force to overwrite the report in {str(out)!r} "
                                   "or choose another --out")
    # a folder that cannot be written is named before the studies run (a read-only --out ran them all, then failed)
    ensure_writable_dir(out, option="--out")
    t0 = time.perf_counter()
    plants, span = (8, (10.0, 10.0)) if quick else (48, (20.0, 30.0))
    # one step per zoo plant: the zoo, the longest stage (about 130 of 200 s), was one step, silent to the end
    bar = Progress(PAPER_RUNS + 1 + accuracy_trials(quick) + 1 + plants + 1, "reproduce", unit="steps",
                   stream=progress)
    try:
        bar.stage(f"paper studies ({PAPER_RUNS} runs, {'8' if quick else '20'} s each)")
        study = run_paper_study(quick=quick, cores=cores, progress=bar)
        bar.stage("EMPS real record")
        emps = run_emps_study()
        bar.advance()
        bar.stage(f"accuracy study ({accuracy_trials(quick)} trials)")
        accuracy = run_accuracy_study(quick=quick, cores=cores, progress=bar)
        bar.stage("differentiators")
        differentiators = run_benchmark()
        bar.advance()
        runs = (f"{'quick' if quick else 'full'} run: the paper studies and the accuracy study "
                f"{study.duration:g} s per simulation; the differentiator study the servo benchmark's full "
                f"{differentiators_seconds():g} s record; the EMPS study the real record; the plant zoo {plants} "
                f"plants of {span[0]:g}" + (f"-{span[1]:g}" if span[1] != span[0] else "") + " s")
        bar.stage(f"plant zoo ({plants} plants, seed 2)")
        zoo = run_zoo(plants=plants, seed=2, duration=span, cores=cores, progress=bar.advance)
        bar.stage("writing the report")
        tables = write_report(study, out, started=t0, emps=emps, accuracy=accuracy, extra=[differentiators],
                              zoo=zoo, runs=runs)
        bar.advance()
    finally:
        bar.close()
    for t in tables:
        if t.key != "claims":
            echo(t.to_text())
            echo("")
    for variant, claims in study.claims.items():
        echo(f"Claims ({_VARIANT_TITLE[variant]}):")
        for key, text in CLAIMS:
            echo(f"  {text}: {claims[key][0]}")
    if readme is not None:
        update_readme(readme, tables)
        echo(f"updated {readme}")
    echo(f"wrote {Path(out) / 'report.md'} and report.html, figures, tables as CSV and JSON "
         f"({time.perf_counter() - t0:.1f} s)")
    return study
