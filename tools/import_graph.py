"""The internal import graph of ``servoid``: imports per module and cycles between units.

Usage: ``python tools/import_graph.py [src/servoid]``.  A *unit* is a top-level module or
sub-package of ``servoid`` (``servoid.io.config`` -> ``io``).  Prints the strongly connected
components with more than one unit and the imports made inside functions.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

__all__ = ["module_imports", "unit", "unit_graph", "strongly_connected", "function_imports"]


def _module_name(root: Path, path: Path) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(module: str, is_pkg: bool, node: ast.ImportFrom) -> list[str]:
    if node.level == 0:
        base = node.module or ""
    else:
        pkg = module.split(".") if is_pkg else module.split(".")[:-1]
        pkg = pkg[: len(pkg) - (node.level - 1)]
        base = ".".join(pkg + ([node.module] if node.module else []))
    if node.module is None:  # from . import x
        return [f"{base}.{a.name}" for a in node.names]
    return [base]


def module_imports(root: Path):
    """``{module: [(imported module, inside_function, lineno), ...]}`` for every module under ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        mod = _module_name(root, path)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_pkg = path.name == "__init__.py"
        found = []

        def visit(node, in_func):
            for child in ast.iter_child_nodes(node):
                f = in_func or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                if isinstance(child, ast.Import):
                    for a in child.names:
                        if a.name.startswith(root.name):
                            found.append((a.name, in_func, child.lineno))
                elif isinstance(child, ast.ImportFrom):
                    for target in _resolve(mod, is_pkg, child):
                        if target.split(".")[0] == root.name:
                            found.append((target, in_func, child.lineno))
                visit(child, f)

        visit(tree, False)
        out[mod] = found
    return out


def unit(module: str) -> str:
    """The unit of a module: ``servoid.io.config`` -> ``io``; the package itself is ``servoid``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def unit_graph(imports) -> dict:
    """``{unit: {unit it imports}}``, the package's ``__init__`` as the unit ``servoid``."""
    g: dict = {}
    for mod, targets in imports.items():
        u = unit(mod)
        g.setdefault(u, set())
        for target, _, _ in targets:
            v = unit(target)
            if v != u:
                g[u].add(v)
                g.setdefault(v, set())
    return g


def strongly_connected(graph: dict) -> list[list[str]]:
    """Tarjan's strongly connected components, largest first."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return sorted(comps, key=len, reverse=True)


def function_imports(imports) -> list[tuple[str, str, int]]:
    """Internal imports made inside functions: ``(module, imported, lineno)``."""
    return [(m, t, ln) for m, ts in imports.items() for t, f, ln in ts if f]


def main(argv=None):
    root = Path((argv or sys.argv[1:] or ["src/servoid"])[0]).resolve()
    imp = module_imports(root)
    comps = [c for c in strongly_connected(unit_graph(imp)) if len(c) > 1]
    print(f"cycles between units: {len(comps)}")
    for c in comps:
        print(f"  {len(c)} units: {', '.join(c)}")
    fi = function_imports(imp)
    print(f"internal imports inside functions: {len(fi)}")
    for m, t, ln in fi:
        print(f"  {m}:{ln} -> {t}")


if __name__ == "__main__":
    main()
