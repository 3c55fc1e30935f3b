"""The layout the README promises (issue 16): its architecture table names every module of both
packages, and only command modules parse arguments."""

from __future__ import annotations

import ast
import re

import pytest
from conftest import REPO

README = (REPO / "README.md").read_text()
SECTION = README.split("## Architecture", 1)[1].split("\n## ", 1)[0]
ROWS = [line for line in SECTION.splitlines() if line.startswith("| `")]
PACKAGES = ("missionplanner", "ground_station")


def _entries() -> list[tuple[str, str]]:
    """(package, entry) for each top-level module (``name.py``) and subpackage (``name/``)."""
    out = []
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).iterdir()):
            if path.suffix == ".py" and path.name != "__init__.py":
                out.append((pkg, path.name))
            elif path.is_dir() and (path / "__init__.py").is_file():
                out.append((pkg, path.name + "/"))
    return out


def _row_of(pkg: str, entry: str) -> str | None:
    for row in ROWS:
        first = row.split("|")[1]
        names = re.findall(r"`([^`]+)`", first)
        if f"{pkg}/{entry}" in names or (entry in names and any(n.startswith(f"{pkg}/") for n in names)):
            return row
    return None


@pytest.mark.parametrize("pkg, entry", _entries())
def test_the_architecture_table_names_every_module(pkg: str, entry: str) -> None:
    assert _row_of(pkg, entry) is not None, f"README's architecture table has no row for {pkg}/{entry}"


@pytest.mark.parametrize("pkg, entry", [e for e in _entries() if e[1].endswith("/")])
def test_each_package_row_names_its_modules(pkg: str, entry: str) -> None:
    row = _row_of(pkg, entry)
    assert row is not None
    subs = sorted(p.stem for p in (REPO / pkg / entry).glob("*.py") if p.name != "__init__.py")
    missing = [s for s in subs if f"`{s}`" not in row]
    assert not missing, f"the README row of {pkg}/{entry} does not name {missing}"


def test_the_table_names_nothing_that_is_gone() -> None:
    for row in ROWS:
        for name in re.findall(r"`((?:missionplanner|ground_station)/[^`]+)`", row.split("|")[1]):
            assert (REPO / name.rstrip("/")).exists() or (REPO / name).exists(), f"README names {name}"


def _imports_argparse(path) -> bool:
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import) and any(a.name == "argparse" for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and node.module == "argparse":
            return True
    return False


def test_library_modules_do_not_parse_arguments() -> None:
    commands = {REPO / "missionplanner" / "cli.py", *(REPO / "ground_station" / "cli").glob("*.py")}
    offenders = [str(p.relative_to(REPO)) for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))
                 if p not in commands and _imports_argparse(p)]
    assert not offenders, f"argparse outside the command modules: {offenders}"
