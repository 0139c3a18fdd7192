"""Every command the README shows runs as written (in short form), in order, in the test's own install.

How the lines are found: every ``servoid ...`` command in the README's ```bash blocks (the
segments of a ``&&`` chain that start with ``servoid``; comments after ``#`` dropped), and the
```python blocks.  The ``python3 -m venv``/``pip install``/``pytest`` parts are the environment
this test already runs in and are not repeated.

How they are shortened, without changing what a line means:

* simulated examples (those with a ``[simulation]`` section, e.g. ``servo-benchmark``) resolve
  to copies with a 2 s simulation (``SHORT_DURATION``); the EMPS record is used as shipped;
* per command, :data:`SHORTEN` sets the options that scale the work (``--trials 2``, ``--quick``,
  ``--budget 2 --twins 1``); an option the line already has gets the short value;
* commands in :data:`SLOW` (full studies, Dask start-up, compile timing) are marked ``slow``
  (run with ``-m slow``); the rest run in the default suite.

A command this file does not know (e.g. one added to the README later) is run as written, with
the short examples; if that is too slow, add it to ``SHORTEN`` or ``SLOW``.  Each line must exit 0.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

import servoid
import servoid.cli
from conftest import JIT_DISABLED, example_raw

README = Path(__file__).parents[1] / "README.md"
SHORT_DURATION = 2.0

#: per command: {option: short value}; a value of None is a flag to add
SHORTEN = {
    "reproduce": {"--quick": None},
    "sweep": {"--trials": "2"},
    "tune": {"--budget": "2", "--twins": "1"},
    "bench": {"--trials": "2"},
    "zoo": {"--plants": "2", "--duration": "2,2"},
    "load-change": {"--plants": "0", "--methods": "rls"},
}
#: commands (or a command with one of these options) that take more than a few seconds even when short
SLOW = {"reproduce": (), "bench": (), "tune": (), "sweep": ("--dask",), "zoo": ("--dask",)}
#: without the JIT the pure-Python kernels make these slow as well
SLOW_WITHOUT_JIT = {"validate": (), "demo": (), "sweep": (), "python": (), "zoo": (), "load-change": ()}


def readme_commands(text: str) -> list[list[str]]:
    """The README's commands, in order: ``servoid`` argument lists, and ``["python", code]`` blocks."""
    out = []
    for lang, body in re.findall(r"```(\w*)\n(.*?)```", text, re.S):
        if lang == "python":
            out.append(["python", body])
            continue
        if lang not in ("bash", "sh", "console", ""):
            continue
        for line in body.splitlines():
            for part in line.split("&&"):
                words = shlex.split(part, comments=True)
                if words and words[0] == "servoid":
                    out.append(words[1:])
    return out


def shorten(args: list[str]) -> list[str]:
    args = list(args)
    for opt, value in SHORTEN.get(args[0], {}).items():
        if opt in args:
            if value is not None:
                args[args.index(opt) + 1] = value
        else:
            args += [opt] + ([value] if value is not None else [])
    return args


def _slow(args) -> bool:
    for table, on in ((SLOW, True), (SLOW_WITHOUT_JIT, JIT_DISABLED)):
        if on and args[0] in table and (not table[args[0]] or any(o in args for o in table[args[0]])):
            return True
    return False


COMMANDS = readme_commands(README.read_text(encoding="utf-8"))
CASES = [pytest.param(i, marks=[pytest.mark.slow] if _slow(c) else [],
                      id=f"{i:02d}-{c[0]}" + ("" if c[0] == "python" else "-" + "-".join(c[1:3]).replace("/", "_")))
         for i, c in enumerate(COMMANDS)]


def test_readme_has_the_commands_it_documents():
    names = {c[0] for c in COMMANDS}
    assert {"reproduce", "demo", "simulate", "identify", "validate", "sweep", "tune", "bench", "examples",
            "python"} <= names
    assert not any("cfg.toml" in " ".join(c) or "[" in " ".join(c[1:]) for c in COMMANDS if c[0] != "python")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """One folder for the whole README, as for a user who types the lines one after the other."""
    d = tmp_path_factory.mktemp("readme")
    import tomli_w

    short = d / "_examples"
    short.mkdir()
    paths = {}
    for name in servoid.examples():
        raw = example_raw(name)
        if "simulation" in raw and "log" not in raw:
            raw["simulation"]["duration"] = SHORT_DURATION
            p = short / f"{name}.toml"
            p.write_text(tomli_w.dumps(raw))
            paths[name] = p
    return d, paths


# one worker runs every case, in order (CI's "-n 2 --dist loadgroup"): a case reads what the one before it wrote
@pytest.mark.xdist_group("readme")
@pytest.mark.parametrize("index", CASES)
def test_readme_command_runs(index, workdir, monkeypatch, capsys):
    d, short = workdir
    original = servoid.example_path
    monkeypatch.setattr(servoid.cli, "example_path", lambda name: short.get(name) or original(name))
    monkeypatch.setattr(servoid, "example_path", lambda name: short.get(name) or original(name))
    monkeypatch.chdir(d)
    cmd = COMMANDS[index]
    if cmd[0] == "python":
        exec(compile(cmd[1], "README.md", "exec"), {})
        return
    args = shorten(cmd)
    code = servoid.cli.main(args)
    captured = capsys.readouterr()
    assert code == 0, f"servoid {' '.join(args)}: exit {code}\n{captured.err}"
    assert "Traceback" not in captured.err
