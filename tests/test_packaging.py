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

def test_the_version_is_written_once():
    # before: version = "0.1.0" in pyproject.toml and __version__ = "0.1.0" in _version.py, two numbers to keep equal
    # by hand; now the wheel's metadata reads the module (setuptools' attr:, parsed without importing the package)
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project.get("dynamic", []), (
        "pyproject.toml writes the version itself; read it from servoid._version (dynamic = [\"version\"])")
    attr = PYPROJECT["tool"]["setuptools"]["dynamic"]["version"]["attr"]
    module, name = attr.rsplit(".", 1)
    path = ROOT / "src" / Path(*module.split(".")).with_suffix(".py")
    text = path.read_text(encoding="utf-8")
    assert re.search(rf'^{name} = "\d+\.\d+\.\d+[^"]*"$', text, re.M), f"{path} assigns no literal {name}"
    import servoid
    assert getattr(servoid, name) == re.search(rf'^{name} = "([^"]+)"', text, re.M).group(1)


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


def _requirement_names(requirements: list[str]) -> set[str]:
    """The normalized distribution names (PEP 503) that a list of requirement strings declares."""
    names = set()
    for req in requirements:
        m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", req)
        if m:
            names.add(re.sub(r"[-_.]+", "-", m.group(1)).lower())
    return names


def _third_party_imports(folders: list[Path], local: set[str]) -> dict[str, set[str]]:
    """Top-level modules that the files under ``folders`` import (``import``, ``from``, ``pytest.importorskip``),
    other than the standard library's and ``local``, each with the files that import it."""
    import ast

    found: dict[str, set[str]] = {}
    for folder in folders:
        for path in sorted(folder.rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    modules = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    modules = [node.module]
                elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                      and node.func.attr == "importorskip" and node.args
                      and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
                    modules = [node.args[0].value]
                else:
                    continue
                for module in modules:
                    top = module.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in local:
                        found.setdefault(top, set()).add(path.relative_to(ROOT).as_posix())
    return found


def test_every_module_the_tests_import_is_declared_by_the_test_extra():
    # before: tests/test_packaging.py imported setuptools, which no extra declared; a venv of Python 3.12 or later
    # has none, and `pip install -e ".[test]" && python -m pytest` (the README's) ended in ModuleNotFoundError
    from importlib.metadata import packages_distributions

    project = PYPROJECT["project"]
    declared = _requirement_names(project["dependencies"] + project["optional-dependencies"]["test"])
    local = {p.stem for folder in ("tests", "tools") for p in (ROOT / folder).glob("*.py")}
    local |= {"tests", "tools", "servoid"}
    installed = packages_distributions()
    undeclared = {}
    for module, files in _third_party_imports([ROOT / "tests", ROOT / "tools"], local).items():
        # a module installed: by its distribution's name (AlgDiff is algdiff's); one not installed (tomli on 3.11+):
        # by its own name
        names = _requirement_names(installed.get(module, [module]))
        if not names & declared:
            undeclared[module] = sorted(files)
    assert undeclared == {}, (f"the tests import modules that neither project.dependencies nor the test extra "
                              f"declares (a fresh `pip install -e \".[test]\"` lacks them): {undeclared}")
