"""Progress of long commands on stderr: from the start, a bar on a terminal, plain lines elsewhere, --quiet."""

import io

import pytest
from conftest import slow_without_jit

import servoid.experiments.report as report
from servoid.cli import main
from servoid.progress import Progress


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_plain_lines_off_a_terminal():
    s = io.StringIO()
    p = Progress(20, "work", unit="trials", stream=s)
    assert s.getvalue().startswith("work: started, 20 trials (")      # before any step is done
    p.stage("phase one")
    for _ in range(20):
        p.advance()
    p.close()
    lines = s.getvalue().splitlines()
    assert "\r" not in s.getvalue() and "\x1b" not in s.getvalue()
    assert lines[1].startswith("work: phase one [0/20 trials]")
    assert [ln.split(": ", 1)[1].split(" ")[0] for ln in lines[2:]] == [f"{k}/20" for k in range(2, 21, 2)]


def test_bar_on_a_terminal_and_nothing_when_quiet():
    s = _Tty()
    with Progress(5, "work", unit="runs", stream=s) as p:
        p.stage("x")
        p.advance(5)
    out = s.getvalue()
    assert "\r" in out and "5/5" in out and "work: x" in out        # tqdm redraws the line in place
    quiet = Progress(5, "work", stream=None)
    quiet.stage("x")
    quiet.advance(5)
    quiet.close()


def test_reproduce_reports_progress_before_the_first_study_ends(tmp_path, monkeypatch):
    seen = {}

    class Stop(Exception):
        pass

    stream = io.StringIO()

    def fake_study(**kw):
        seen["stderr"] = stream.getvalue()
        raise Stop

    monkeypatch.setattr(report, "run_paper_study", fake_study)
    with pytest.raises(Stop):
        report.reproduce(tmp_path, quick=True, progress=stream)
    assert seen["stderr"].startswith("reproduce: started")
    assert "paper studies (14 runs, 8 s each)" in seen["stderr"]


def test_reproduce_reports_the_zoo_plant_by_plant(tmp_path, monkeypatch):
    # the zoo, the longest stage of reproduce (about 130 of 200 s), was one step: nothing on stderr from its start
    # to its end
    from types import SimpleNamespace

    stream = io.StringIO()
    during = []

    def fake_zoo(*, plants, progress=None, **kw):
        assert callable(progress), "the zoo is given no progress"
        for _ in range(plants):
            progress()
            during.append(stream.getvalue().splitlines()[-1])
        return None

    def steps(n, out=None):
        return lambda *, progress, **kw: (progress.advance(n), out)[1]

    monkeypatch.setattr(report, "run_paper_study", steps(report.PAPER_RUNS, SimpleNamespace(claims={}, duration=8.0)))
    monkeypatch.setattr(report, "run_emps_study", lambda: None)
    monkeypatch.setattr(report, "run_accuracy_study", steps(report.accuracy_trials(True)))
    monkeypatch.setattr(report, "run_benchmark", lambda: None)
    monkeypatch.setattr(report, "run_zoo", fake_zoo)
    monkeypatch.setattr(report, "write_report", lambda *a, **kw: [])
    report.reproduce(tmp_path, quick=True, progress=stream, echo=lambda *a: None)
    total = report.PAPER_RUNS + 1 + report.accuracy_trials(True) + 1 + 8 + 1
    assert len(set(during)) > 1 and all("plant zoo (8 plants, seed 2)" in ln for ln in during)
    assert stream.getvalue().splitlines()[-1].startswith(f"reproduce: {total}/{total} steps (writing the report)")


@slow_without_jit
def test_sweep_progress_on_stderr_and_quiet(capsys):
    assert main(["sweep", "duffing", "--trials", "2", "--cores", "1"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("sweep: started, 2 trials") and "2/2 trials" in err
    assert main(["sweep", "duffing", "--trials", "2", "--cores", "1", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
