"""The README is part of the interface: its quick start and settings table must match the code."""

from __future__ import annotations

import re

from conftest import REPO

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
