"""``docs/configuration.md`` against the parser: every key a section (and each method's table) accepts is in that
section of the reference, and every key a reference table lists is accepted (a key added without its line fails
here, not in a user's file)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from servoid.derivatives.config import DifferentiatorConfig
from servoid.estimators.change import ChangeConfig
from servoid.estimators.registry import METHODS
from servoid.io import config as parser

PAGE = Path(__file__).parents[1] / "docs" / "configuration.md"


def _sections() -> dict[str, str]:
    """``{"plant": text, "identifier.rls": text, ...}``: each ``##``/``###`` heading's tables by name, with the text
    up to the next heading (one heading may name two tables: ``[identifier.gradient]``, ``[identifier.normalized-gradient]``)."""
    parts = re.split(r"^(#{2,3} .*)$", PAGE.read_text(encoding="utf-8"), flags=re.M)
    out = {}
    for heading, body in zip(parts[1::2], parts[2::2]):
        for name in re.findall(r"`\[([a-z.\-]+)\]`", heading):
            out[name] = body
    return out


def _accepted() -> dict[str, set]:
    """The keys the parser accepts, per table (``[log]``: the fields it maps, named in the page's prose, and the
    options of its table)."""
    out = {name: set(keys) for name, keys in parser._SECTIONS.items()}
    out["identifier"] -= {"differentiator"}  # a table of its own, below (as is change, also a row of [identifier])
    out["identifier.differentiator"] = {f.name for f in dataclasses.fields(DifferentiatorConfig)}
    out["identifier.change"] = {f.name for f in dataclasses.fields(ChangeConfig)}
    for method, entry in METHODS.items():
        out[f"identifier.{method}"] = {f.name for f in dataclasses.fields(entry.config)}
    return out


DOC, ACCEPTED = _sections(), _accepted()


@pytest.mark.parametrize("table", sorted(ACCEPTED))
def test_every_key_the_parser_accepts_is_in_the_reference(table):
    assert table in DOC, f"docs/configuration.md has no heading for [{table}]"
    named = set(re.findall(r"`([A-Za-z_][A-Za-z_0-9]*)`", DOC[table]))
    missing = sorted(ACCEPTED[table] - named)
    assert not missing, f"[{table}] accepts {missing}, which docs/configuration.md's [{table}] does not name"


@pytest.mark.parametrize("table", sorted(t for t in ACCEPTED if t in DOC))
def test_every_key_a_reference_table_lists_is_accepted(table):
    listed = set()
    for line in DOC[table].splitlines():
        if line.startswith("| `"):
            listed |= set(re.findall(r"`([A-Za-z_][A-Za-z_0-9]*)`", line.split("|")[1]))
    unknown = sorted(listed - ACCEPTED[table])
    assert not unknown, f"docs/configuration.md's [{table}] lists {unknown}, which the parser refuses"
