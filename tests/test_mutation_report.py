"""`benchmarks/mutation.py`'s report: a run of one module replaces that module's row and section and
keeps every other module's, also where that module's stored results are not on this machine."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def mutation(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    sys.modules.pop("mutation", None)
    import mutation

    monkeypatch.setattr(mutation, "RESULTS", tmp_path / "mutation")
    monkeypatch.setattr(mutation, "REPORT", tmp_path / "MUTATION.md")
    monkeypatch.setattr(mutation, "EQUIVALENTS", tmp_path / "none.toml")
    (tmp_path / "mutation").mkdir()
    yield mutation
    sys.modules.pop("mutation", None)


def _result(module: str, outcomes: list[str]) -> dict:
    return {"module": module, "tests": ["tests/test_x.py"], "generated": len(outcomes), "sample_seed": None,
            "functions": None, "baseline_s": 1.0, "timeout_s": 30.0, "wall_s": 60.0,
            "finished": "2026-12-17 12:00 UTC",
            "mutants": [{"module": module, "line": 3 + i, "line_text": f"x = {i}", "change": f"{i} → {i + 1}",
                         "operator": "number", "outcome": o} for i, o in enumerate(outcomes)]}


def test_a_run_of_one_module_keeps_the_others_and_replaces_its_own(mutation):
    store = mutation.RESULTS
    for module, outcomes in (("pkg/a.py", ["killed", "survived"]), ("pkg/c.py", ["killed"])):
        (store / (module.replace("/", "_")[:-3] + ".json")).write_text(json.dumps(_result(module, outcomes)))
    mutation.write_report()
    first = mutation.REPORT.read_text()
    assert "| `pkg/a.py` |" in first and "**50.0 %**" in first and "### `pkg/c.py`" in first
    # another machine: only a.py's results, now all killed; c.py's stay as the report said
    (store / "pkg_c.json").unlink()
    (store / "pkg_a.json").write_text(json.dumps(_result("pkg/a.py", ["killed", "killed"])))
    mutation.write_report()
    second = mutation.REPORT.read_text()
    assert second.count("| `pkg/a.py` |") == 1 and "**50.0 %**" not in second
    assert [line for line in second.splitlines() if "pkg/c.py" in line] == \
        [line for line in first.splitlines() if "pkg/c.py" in line]
    assert second.index("| `pkg/a.py` |") < second.index("| `pkg/c.py` |")
    assert second.index("### `pkg/a.py`") < second.index("### `pkg/c.py`")
    mutation.write_report()
    assert mutation.REPORT.read_text() == second      # the kept sections do not grow on each run
