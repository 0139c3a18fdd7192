"""The code blocks of ``docs/*.md`` that a user copies run as written (``tests/test_readme.py`` does the README's).

* ``python`` blocks of :data:`PYTHON` are executed (each in a namespace of its own);
* ``toml`` blocks of :data:`TOML` are tables to merge into an example's configuration, as the page says
  (``docs/derivative-free.md``: the variant's section; ``docs/live.md``: ``lc.toml``'s changes to
  ``servo-benchmark``): the merged configuration must load (an unknown key is refused), with the block's method and
  gains;
* the command lines of the README and every page (fenced blocks, indented lines, inline spans): each
  ``servoid SUB --option`` names a subcommand and one of its options, as ``servoid.cli.build_parser`` has them.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import example_raw

import servoid
from servoid.io.config import tomllib   # tomli on Python 3.10

DOCS = Path(__file__).parents[1] / "docs"
#: pages whose python blocks are run (each takes well under a second)
PYTHON = ("batch-ls.md",)
#: pages whose toml blocks are merged into an example: {page: example}
TOML = {"derivative-free.md": "servo-benchmark", "live.md": "servo-benchmark"}


def blocks(page: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", (DOCS / page).read_text(encoding="utf-8"), re.S)


CASES = [pytest.param(page, i, id=f"{page}-{i}") for page in PYTHON for i in range(len(blocks(page, "python")))]


def test_the_pages_have_the_blocks_this_file_runs():
    assert all(blocks(page, "python") for page in PYTHON) and all(blocks(page, "toml") for page in TOML)


@pytest.mark.parametrize("page, index", CASES)
def test_python_block_runs(page, index, capsys):
    exec(compile(blocks(page, "python")[index], f"docs/{page}", "exec"), {})


def _merge(raw: dict, block: dict) -> None:
    for key, value in block.items():
        if isinstance(value, dict) and isinstance(raw.get(key), dict):
            _merge(raw[key], value)
        else:
            raw[key] = value


@pytest.mark.parametrize("page", sorted(TOML))
def test_toml_block_is_a_configuration_that_loads(page):
    # load_config refuses a key it does not know (a misspelt one in the page), naming it
    for text in blocks(page, "toml"):
        block = tomllib.loads(text)
        raw = example_raw(TOML[page])
        _merge(raw, block)
        cfg = servoid.load_config(raw)
        ident = block.get("identifier", {})
        if "method" in ident:
            assert cfg.identifier.method == ident["method"]
        for name, gains in ident.items():
            if name in cfg.identifier.gains:
                assert cfg.identifier.gains[name] == {**cfg.identifier.gains[name], **gains}, (page, name)


# -- the command lines the pages show --------------------------------------------------------------------------

README = DOCS.parent / "README.md"
_OPTION = re.compile(r"(?<![\w-])--?[A-Za-z][\w-]*")


def _command_texts(text: str) -> list[str]:
    """The command-line text of a page: its fenced blocks' lines (a ``\\``-continued or indented line joined to the
    one before), its indented ``servoid`` lines, and its inline code spans."""
    out = []
    for body in re.findall(r"```\w*\n(.*?)```", text, re.S):
        lines = []
        for line in body.replace("\\\n", " ").splitlines():
            if lines and line[:1].isspace() and line.strip():
                lines[-1] += " " + line.strip()
            else:
                lines.append(line)
        out += lines
    prose = re.sub(r"```\w*\n.*?```", "", text, flags=re.S)
    out += re.findall(r"^ {4}(servoid .*)$", prose, re.M)
    out += re.findall(r"`([^`\n]+)`", prose)
    return out


def _command_options(text: str, commands):
    """``(subcommand, options)`` of every ``servoid SUB ...`` in ``text`` (and of a span ``SUB --option ...`` of one of
    ``commands``, ``replay --to``), and the options of a span that is an option alone (``--budget N``), under None."""
    for chunk in _command_texts(text):
        for segment in re.split(r"&&|\|\||;| & |&$|\|(?=\s)", chunk):
            words = segment.split("#")[0].split()
            if not words:
                continue
            if words[0] == "servoid" and len(words) > 1:
                yield words[1], _OPTION.findall(" ".join(words[2:]))
            elif words[0] in commands and len(words) > 1 and words[1].startswith("-"):
                yield words[0], _OPTION.findall(" ".join(words[1:]))
            elif words[0].startswith("--"):
                yield None, _OPTION.findall(" ".join(words))


def _cli_options():
    import argparse

    from servoid.cli import build_parser

    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    options = {name: {o for a in sp._actions for o in a.option_strings} for name, sp in subs.items()}
    return {o for a in parser._actions for o in a.option_strings}, options


def test_every_command_line_the_pages_show_uses_the_clis_options():
    # an option renamed or removed in the CLI (or misspelt in a page) left a page telling users to type what
    # argparse refuses; every `servoid SUB --opt` (a fenced block, an indented line or an inline span) must be
    # an option of SUB, and a span that is an option alone one of some subcommand's
    top, options = _cli_options()
    every = set().union(*options.values())
    bad, checked = [], 0
    for page in [README, *sorted(DOCS.glob("*.md"))]:
        for sub, opts in _command_options(page.read_text(encoding="utf-8"), options):
            if sub is not None and sub.startswith("-"):
                known, opts = top, [sub, *opts]
            elif sub is not None:
                if sub not in options:
                    bad.append(f"{page.name}: servoid {sub}: no such command")
                    continue
                known = options[sub]
            else:
                known = every
            checked += len(opts)
            bad += [f"{page.name}: servoid {sub or '...'} {o}: no such option" for o in opts if o not in known]
    assert not bad, "\n".join(bad)
    assert checked > 300       # the pages' command lines were found (337 options on 2026-12-25)
