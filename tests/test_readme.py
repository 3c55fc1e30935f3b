"""The README is part of the interface: its quick start and settings table must match the code."""

from __future__ import annotations

import re
import tomllib

import pytest
from conftest import REPO
from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from missionplanner.settings import settings_table

README = (REPO / "README.md").read_text()


def test_first_bash_block_is_two_self_contained_lines():
    block = re.search(r"```bash\n(.*?)```", README, re.S)
    assert block is not None, "README has no fenced bash block"
    lines = block.group(1).strip().splitlines()
    assert len(lines) == 2
    run_line, test_line = lines
    assert "ground-station run" in run_line and "pip install" in run_line
    assert "pytest" in test_line and ".[test]" in test_line


def test_ci_runs_the_readme_test_line():
    ci = (REPO / ".ci" / "run").read_text()
    assert "README.md" in ci and "sed -n 2p" in ci


def test_settings_table_matches_the_code():
    assert settings_table() in README, "README settings table is stale: paste settings_table() output"


def _lock(name: str) -> dict[str, list[tuple[str, str]]]:
    """Pinned name → [(version, marker)] of a committed lock file."""
    pins: dict[str, list[tuple[str, str]]] = {}
    for line in (REPO / "requirements" / name).read_text().splitlines():
        m = re.match(r"([A-Za-z0-9_.\-]+)==([^\s;]+)\s*(?:;\s*(.*))?$", line)
        if m:
            pins.setdefault(canonicalize_name(m.group(1)), []).append((m.group(2), m.group(3) or ""))
    return pins


def test_both_quick_start_lines_install_through_the_lock():
    block = re.search(r"```bash\n(.*?)```", README, re.S)
    assert block is not None
    run_line, test_line = block.group(1).strip().splitlines()
    assert "-r requirements/runtime.lock" in run_line
    assert "-r requirements/test.lock" in test_line


@pytest.mark.parametrize("lock, extras", [("runtime.lock", ()), ("test.lock", ("test",))])
def test_the_lock_pins_every_declared_dependency_within_its_bounds(lock, extras):
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    declared = [Requirement(r) for r in project["dependencies"]]
    for extra in extras:
        declared += [Requirement(r) for r in project["optional-dependencies"][extra]]
    pins = _lock(lock)
    for req in declared:
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is declared but not in requirements/{lock}: run requirements/lock.sh"
        for version, marker in pins[name]:
            env = {"python_full_version": "3.11.0", "python_version": "3.11"}
            if marker and not Marker(marker).evaluate(env):
                continue
            assert req.specifier.contains(version, prereleases=True), (
                f"requirements/{lock} pins {name}=={version}, outside pyproject's {req.specifier}")
    # every pin is upper-bounded in pyproject: the lock is the first defence, the bounds the second
    for req in declared:
        assert any(s.operator in ("<", "<=", "==", "~=") for s in req.specifier), f"{req.name} has no upper bound"


def test_the_python_session_runs(tmp_path, monkeypatch):
    """The README's "In Python" block, as written, except a small budget (the default 5000 evaluations
    cost 10-20 s; every call of the session is still made)."""
    block = README.split("## In Python", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    call = 'mp.plan(maps, start='
    assert block.count(call) == 1, "the session's plan call changed: update this test"
    code = block.replace(call, "mp.plan(maps, settings=DEFAULT.replace(evaluations=300, population=20), start=")
    monkeypatch.chdir(tmp_path)  # the maps cache goes under tmp_path/maps/cache
    printed: list[str] = []
    from missionplanner.settings import DEFAULT

    exec(compile(code, "README.md", "exec"), {"DEFAULT": DEFAULT, "print": printed.append})
    assert len(printed) == 1 and printed[0].startswith("uploaded mission ") and printed[0].endswith("verified")
