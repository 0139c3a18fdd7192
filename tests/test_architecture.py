"""The package's structure: its units import each other as a DAG, and only optional or heavy
dependencies are imported inside functions (``docs/architecture.md``).

The graph is built with ``ast`` from the sources (``tools/import_graph.py``), every import
counted, those inside functions included.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
SRC = ROOT / "src" / "servoid"

_spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools" / "import_graph.py")
graph = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(graph)

#: (importing module prefix, imported module prefix) allowed inside a function: the plotting
#: modules (matplotlib) from anywhere, the experiments from the CLI (its start-up time).
ALLOWED_FUNCTION_IMPORTS = (
    ("servoid", "servoid.plotting"),
    ("servoid.cli", "servoid.experiments"),
)

#: The concepts: they know nothing of files, pipelines or studies.
CONCEPTS = ("models", "control", "sensing", "derivatives", "estimators", "simulation", "faults")
#: What a concept may import.
BELOW_CONCEPTS = {"errors", "validators", "_version", "_jit", "atomic", "record", "tables", "state", "equality", *CONCEPTS}


def _imports():
    return graph.module_imports(SRC)


def test_units_form_a_dag():
    cycles = [c for c in graph.strongly_connected(graph.unit_graph(_imports())) if len(c) > 1]
    assert cycles == [], f"units import each other in a cycle: {cycles}"


def test_no_module_level_cycle():
    # the module graph of module-level imports: a cycle there works only by import order
    imp = _imports()
    g = {m: {t for t, f, _ in ts if not f and t in imp and t != m} for m, ts in imp.items()}
    # a package importing its own submodules (its __init__) is not a cycle of concern
    for m in g:
        g[m] = {t for t in g[m] if not t.startswith(m + ".")}
    cycles = [c for c in graph.strongly_connected(g) if len(c) > 1]
    assert cycles == [], f"modules import each other in a cycle: {cycles}"


def test_function_level_imports_only_for_heavy_dependencies():
    bad = [(m, t, ln) for m, t, ln in graph.function_imports(_imports())
           if not any((m == a or m.startswith(a + ".")) and (t == b or t.startswith(b + "."))
                      for a, b in ALLOWED_FUNCTION_IMPORTS)]
    assert bad == [], "internal imports inside functions (move them to the top, or break the cycle they dodge): " \
                      + ", ".join(f"{m}:{ln} -> {t}" for m, t, ln in bad)


def test_concepts_do_not_import_the_layers_above():
    g = graph.unit_graph(_imports())
    bad = {u: sorted(g[u] - BELOW_CONCEPTS) for u in CONCEPTS if g[u] - BELOW_CONCEPTS}
    assert bad == {}, f"a concept imports a layer above it: {bad}"


def test_io_does_not_build_the_concepts():
    # io reads and writes files and maps sections to configurations; it builds no differentiator
    for path in (SRC / "io").glob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert ".build(" not in text, f"{path.name} builds a concept"


def test_a_registration_is_all_a_method_needs():
    # a method registered under a new name is accepted by the configuration and runs in the pipeline
    import copy

    import numpy as np

    import servoid
    from servoid.estimators.gradient import NormalizedGradient, NormalizedGradientConfig
    from servoid.estimators.registry import METHODS, Method, register
    from servoid.io.config import parse_config

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("servo-benchmark")).raw)
    raw["simulation"]["duration"] = 1.0
    raw["identifier"].update(method="toy", uncertainty="none", toy={"filter": "none"})
    raw["identifier"]["normalized-gradient"] = {"filter": "none"}
    register(Method("toy", "a registered copy of the normalised gradient", NormalizedGradientConfig,
                    NormalizedGradient, "toy", regression=True))
    try:
        cfg = parse_config(raw)
        log = servoid.simulate(cfg)
        res = servoid.identify(log, cfg)
        ref = servoid.identify(log, cfg, "normalized-gradient")
        assert res.method == "toy" and np.array_equal(res.theta, ref.theta)
    finally:
        del METHODS["toy"]


def test_only_the_command_line_imports_the_live_path():
    # the live path sits at the top, beside the CLI: no layer below imports it
    g = graph.unit_graph(_imports())
    assert "live" in g["cli"]
    bad = sorted(u for u, targets in g.items() if "live" in targets and u not in ("cli", "live"))
    assert bad == [], f"units below the live path import it: {bad}"


def test_no_file_holds_an_unresolved_merge():
    """A merge's conflict markers left in a committed file (two versions of a document, one of them stale)."""
    marker = re.compile(r"^(<{7}|>{7}) ", re.M)
    files = [p for d in ("src", "docs", "tests", "examples", "tools", ".ci") for p in (ROOT / d).rglob("*")
             if p.is_file() and p.suffix in {".py", ".md", ".toml", ".txt", ".html", ".js", ".css", ""}]
    files += [ROOT / "README.md", ROOT / "pyproject.toml"]
    bad = [str(p.relative_to(ROOT)) for p in files if marker.search(p.read_text(errors="replace"))]
    assert not bad, f"conflict markers in {bad}"
