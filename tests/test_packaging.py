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



def test_the_declared_licence_ships_its_text():
    # before: license = "MIT" with no licence file; neither the wheel nor the sdist held the text MIT asks to go with
    # every copy
    project = PYPROJECT["project"]
    files = project.get("license-files")
    assert files, "project.license-files names no file: the wheel and the sdist carry no licence text"
    for name in files:
        text = (ROOT / name).read_text(encoding="utf-8")
        if project.get("license") == "MIT":
            assert text.startswith("MIT License") and "Permission is hereby granted, free of charge" in text
            assert re.search(r"Copyright \(c\) \d{4}", text), f"{name} names no copyright"

#: caches that a run leaves beside the tests and tools (pytest's byte code, numba's index and data of a test kernel)
CACHES = ("tests/__pycache__/conftest.cpython-311.pyc", "tests/__pycache__/test_fused.kernel-12.py311.nbi",
          "tests/__pycache__/test_fused.kernel-12.py311.1.nbc", "tools/__pycache__/import_graph.cpython-311.pyc")


def _is_cache(path: str) -> bool:
    return "__pycache__" in path.split("/") or path.endswith((".pyc", ".pyo", ".pyd", ".nbi", ".nbc"))


def test_the_sdist_holds_what_its_test_suite_reads_and_no_cache(monkeypatch):
    # before: no MANIFEST.in; the sdist held tests/test_*.py (setuptools adds them) but not conftest.py or naive.py,
    # which every test module imports, nor docs/ and tools/, which the tests read: its suite could not run
    from setuptools.command.egg_info import FileList

    manifest = ROOT / "MANIFEST.in"
    assert manifest.is_file(), "no MANIFEST.in: the sdist holds tests/test*.py without their helpers"
    monkeypatch.chdir(ROOT)                     # setuptools reads MANIFEST.in's commands from the project's root
    files = FileList()
    files.files = list(CACHES)                  # as if a graft had taken them in from a tree that has run
    for line in manifest.read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            files.process_template_line(line)
    included = set(files.files)
    needed = {"tests/conftest.py", "tests/naive.py", "tools/import_graph.py"}
    needed |= {p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md")}
    assert needed - included == set(), f"the sdist lacks {sorted(needed - included)}"
    shipped_caches = sorted(p for p in included if _is_cache(p))
    assert shipped_caches == [], f"the sdist would ship caches: {shipped_caches}"


def test_the_test_extra_installs_what_this_file_imports():
    # a Python 3.12+ virtual environment has no setuptools: after pip install -e ".[test]" the sdist test above
    # failed there with "No module named 'setuptools'"
    extra = PYPROJECT["project"]["optional-dependencies"]["test"]
    names = {re.match(r"\s*([A-Za-z0-9_.-]+)", r).group(1).lower() for r in extra}
    assert {"setuptools", "pytest"} <= names, f"the test extra lacks {sorted({'setuptools', 'pytest'} - names)}"
