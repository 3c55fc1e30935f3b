"""The city package: one job per module, no import cycles, and every name importable from
``missionplanner.city`` as it was from the single module before the split."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import missionplanner.city as city

#: names other modules, tests and benchmarks import from missionplanner.city
USED = ("CityModel", "building_height", "city_from_features", "file_hash", "is_underground", "load_city",
        "parse_length", "read_towers", "repair_osm_file", "resolve_source")
#: what the city may import from the rest of the project: it is the first stage of the pipeline
ALLOWED = {"missionplanner.errors", "missionplanner.fileio", "missionplanner.progress", "missionplanner.settings"}


def _imports() -> dict[str, set[str]]:
    """Module → the missionplanner modules its code imports (at any level)."""
    out: dict[str, set[str]] = {}
    for info in pkgutil.iter_modules(city.__path__):
        name = f"missionplanner.city.{info.name}"
        tree = ast.parse(Path(city.__path__[0], f"{info.name}.py").read_text())
        out[name] = {n.module for n in ast.walk(tree)
                     if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("missionplanner")}
    return out


def test_every_name_in_use_is_exported_from_the_package():
    for name in USED:
        assert name in city.__all__ and getattr(city, name).__module__.startswith("missionplanner.city.")
    for name in city.__all__:
        assert hasattr(city, name), name


def test_the_city_modules_import_no_cycle_and_nothing_downstream():
    graph = _imports()
    assert len(graph) >= 8
    for name, deps in graph.items():
        outside = {d for d in deps if not d.startswith("missionplanner.city")}
        assert outside <= ALLOWED, f"{name} imports {outside - ALLOWED}"
        assert "missionplanner.city" not in deps, f"{name} imports the package, not a module"
    # depth-first search for a back edge among the submodules
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in graph.get(node, ()):
            assert state.get(dep) != 1, "import cycle: " + " -> ".join([*path, node, dep])
            if dep in graph and dep not in state:
                visit(dep, [*path, node])
        state[node] = 2

    for node in graph:
        if node not in state:
            visit(node, [])


def test_each_module_imports_on_its_own():
    for info in pkgutil.iter_modules(city.__path__):
        module = importlib.import_module(f"missionplanner.city.{info.name}")
        assert module.__doc__ and module.__all__, info.name
