"""The package as a user installs it (a wheel, an sdist, ``pip install git+...``), not as a checkout."""

from __future__ import annotations

import re
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))

#: the first setuptools whose pyproject.toml reader takes ``project.license`` as an SPDX string (PEP 639):
#: 76.1 refuses it ("`project.license` must be valid exactly by one definition"), 77.0.3 builds the wheel
SETUPTOOLS_SPDX_LICENSE = 77


def _floor(requirement_list: list[str], name: str) -> int | None:
    for req in requirement_list:
        m = re.fullmatch(rf"\s*{name}\s*>=\s*(\d+)(?:\.\d+)*\s*", req)
        if m:
            return int(m.group(1))
    return None


def test_the_build_requirement_admits_only_setuptools_that_read_this_pyproject():
    # before: requires = ["setuptools>=68"] with license = "MIT"; a build without isolation on setuptools 68-76
    # (a distribution's, `pip install --no-build-isolation`) stopped on the licence field
    requires = PYPROJECT["build-system"]["requires"]
    floor = _floor(requires, "setuptools")
    assert floor is not None, f"build-system requires {requires}: name a lowest setuptools"
    if isinstance(PYPROJECT["project"].get("license"), str):
        assert floor >= SETUPTOOLS_SPDX_LICENSE, (
            f"project.license is an SPDX string, which setuptools < {SETUPTOOLS_SPDX_LICENSE} refuses; "
            f"build-system requires setuptools>={floor}")
