"""No import cycles among the modules of both packages (issue 16, "No import cycles").

The graph is read from the source with `ast`: every import that runs when a module is imported counts
(module level, including ``if TYPE_CHECKING:`` blocks, which a type checker and a reader follow
too), imports inside functions do not. ``from package import name`` is an edge to the submodule
``package.name`` when that is a module, else to ``package``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("missionplanner", "ground_station")

# Edges of cycles known to remain, each to be removed by the module's owner (leave this empty when
# they are). An edge listed here that no longer exists fails the test, so the list cannot go stale.
KNOWN: set[tuple[str, str]] = set()


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def _module_level(body: list[ast.stmt]) -> list[ast.Import | ast.ImportFrom]:
    """Imports run at import time: the body and its if/try/with blocks, not def or class bodies."""
    found: list[ast.Import | ast.ImportFrom] = []
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        elif isinstance(node, ast.If | ast.With):
            found += _module_level(node.body) + _module_level(getattr(node, "orelse", []))
        elif isinstance(node, ast.Try):
            found += _module_level(node.body) + _module_level(node.orelse) + _module_level(node.finalbody)
            for handler in node.handlers:
                found += _module_level(handler.body)
    return found


def _edges(modules: dict[str, Path]) -> set[tuple[str, str]]:
    edges = set()
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _module_level(ast.parse(path.read_text(encoding="utf-8")).body):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - (node.level - 1)]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in modules else source
                           for a in node.names]
            for target in targets:
                # `import a.b.c` of a module outside the packages, or of a name below a module
                while target and target not in modules and "." in target:
                    target = target.rpartition(".")[0]
                if target in modules and target != name:
                    edges.add((name, target))
    return edges


def _cycles(edges: set[tuple[str, str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    graph: dict[str, list[str]] = {}
    for a, b in sorted(edges):
        graph.setdefault(a, []).append(b)
        graph.setdefault(b, [])
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read() -> None:
    edges = _edges(_modules())
    # a few edges that must be seen: module level, relative, TYPE_CHECKING-free
    assert ("missionplanner.evaluation", "missionplanner.objectives.batch") in edges
    assert ("missionplanner.objectives.energy", "missionplanner.objectives.batch") in edges


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")}) == [["a", "b", "c"]]
    assert _cycles({("a", "b"), ("b", "c")}) == []


def test_no_import_cycles() -> None:
    edges = _edges(_modules())
    stale = sorted(KNOWN - edges)
    assert not stale, f"known cycle edges that are gone: remove them from KNOWN: {stale}"
    cycles = _cycles(edges - KNOWN)
    assert not cycles, "import cycles (module-level or TYPE_CHECKING imports): " + "; ".join(
        " ↔ ".join(c) + " via " + ", ".join(f"{a} → {b}" for a, b in sorted(edges) if a in c and b in c)
        for c in cycles)


def test_the_objective_terms_do_not_import_the_evaluator() -> None:
    edges = _edges(_modules())
    bad = sorted(a for a, b in edges if a.startswith("missionplanner.objectives") and b == "missionplanner.evaluation")
    assert not bad, f"objective modules import missionplanner.evaluation: {bad}"


def test_path_batch_is_still_importable_from_evaluation() -> None:
    from missionplanner.evaluation import PathBatch
    from missionplanner.objectives.batch import PathBatch as Moved
    assert PathBatch is Moved


@pytest.mark.parametrize("source, want", [
    ("from .batch import PathBatch", ("missionplanner.objectives.energy", "missionplanner.objectives.batch")),
    ("from .. import curve", ("missionplanner.objectives.energy", "missionplanner.curve")),
])
def test_relative_imports_resolve(tmp_path: Path, source: str, want: tuple[str, str]) -> None:
    modules = {"missionplanner.objectives.energy": tmp_path / "energy.py",
               "missionplanner.objectives.batch": tmp_path / "batch.py",
               "missionplanner.curve": tmp_path / "curve.py"}
    for p in modules.values():
        p.write_text("")
    modules["missionplanner.objectives.energy"].write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    " + source + "\n"
        "def f():\n    from ..curve import x\n")
    edges = _edges(modules)
    assert edges == {want}
