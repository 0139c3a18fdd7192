"""The code blocks of ``docs/*.md`` that a user copies run as written (``tests/test_readme.py`` does the README's).

* ``python`` blocks of :data:`PYTHON` are executed (each in a namespace of its own);
* ``toml`` blocks of :data:`TOML` are tables to merge into an example's configuration, as the page says
  (``docs/derivative-free.md``: the variant's section; ``docs/live.md``: ``lc.toml``'s changes to
  ``servo-benchmark``): the merged configuration must load (an unknown key is refused), with the block's method and
  gains.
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
