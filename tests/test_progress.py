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


@slow_without_jit
def test_sweep_progress_on_stderr_and_quiet(capsys):
    assert main(["sweep", "duffing", "--trials", "2", "--cores", "1"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("sweep: started, 2 trials") and "2/2 trials" in err
    assert main(["sweep", "duffing", "--trials", "2", "--cores", "1", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
