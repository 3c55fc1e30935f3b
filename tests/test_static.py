"""The linters as tests: ``ruff check`` on the repository and ``mypy`` on both packages, with the settings
committed in pyproject.toml.

Both tools are in the test extra; without them these tests skip. Neither writes into the work tree:
ruff runs with ``--no-cache``, and mypy keeps its cache in the system's temporary folder, so that
only the first run on a machine pays for analysing numpy, pandas and scipy's stubs (about a minute
of CPU; later runs take seconds).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = REPO / "pyproject.toml"
# generous: a cold mypy cache on a loaded 2-core machine takes a few minutes of wall time
TIMEOUT_S = 900


def _run(args: list[str], cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=TIMEOUT_S, check=False)


def _mypy_cache() -> Path:
    # shared across runs and work trees: mypy checks each cached module's source hash itself
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    return Path(tempfile.gettempdir()) / f"missionplanner-mypy-cache-py{version}"


def _ruff(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    pytest.importorskip("ruff", reason="ruff is in the test extra")
    return _run(["ruff", "check", "--no-cache", "--config", str(PYPROJECT), *args], cwd=cwd)


def _mypy(*args: str) -> subprocess.CompletedProcess[str]:
    pytest.importorskip("mypy", reason="mypy is in the test extra")
    return _run(["mypy", "--config-file", str(PYPROJECT), "--cache-dir", str(_mypy_cache()), *args])


def test_ruff_reports_nothing() -> None:
    res = _ruff(".")
    assert res.returncode == 0, f"ruff check:\n{res.stdout}{res.stderr}"


def test_mypy_reports_nothing() -> None:
    # no file arguments: mypy checks the `files` of [tool.mypy], both packages
    res = _mypy()
    assert res.returncode == 0, f"mypy:\n{res.stdout}{res.stderr}"
    assert "Success" in res.stdout, res.stdout


def test_the_configuration_covers_both_packages() -> None:
    import tomllib

    mypy = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["tool"]["mypy"]
    assert sorted(mypy["files"]) == ["ground_station", "missionplanner"]
    assert "ignore_missing_imports" not in mypy, "ignore missing imports per package, in an override"


def test_ruff_and_mypy_fail_on_a_bad_file(tmp_path: Path) -> None:
    # the two tests above can fail: the same invocations report a planted mistake
    bad = tmp_path / "bad.py"
    bad.write_text('import os\n\n\ndef f(x: int) -> int:\n    return "x"\n', encoding="utf-8")
    lint = _ruff(str(bad), cwd=tmp_path)
    assert lint.returncode != 0 and "F401" in lint.stdout, lint.stdout + lint.stderr
    types = _mypy(str(bad))
    assert types.returncode != 0 and "[return-value]" in types.stdout, types.stdout + types.stderr
