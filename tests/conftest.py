"""Shared fixtures: the real OSM extracts in ../shared/maps (read in place, never copied)."""

from __future__ import annotations

import importlib.util
import json
import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
SHARED_MAPS = Path(os.environ.get("MISSIONPLANNER_SHARED_MAPS", REPO.parent / "shared" / "maps"))


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"test data {path} is absent (set MISSIONPLANNER_SHARED_MAPS to ../shared/maps)")
    return path


@pytest.fixture(scope="session")
def shared_maps() -> Path:
    """The folder of real OSM extracts; skips the test when it is absent."""
    return _need(SHARED_MAPS)


@pytest.fixture(scope="session")
def sf_osm(shared_maps: Path) -> Path:
    return _need(shared_maps / "sf_downtown" / "sf_downtown.osm")


@pytest.fixture(scope="session")
def paris_osm(shared_maps: Path) -> Path:
    return _need(shared_maps / "paris_vias" / "paris_test_oLon_2_291_oLat_48_860_x_500_y_500.osm")


@pytest.fixture(scope="session")
def paris_csv(shared_maps: Path) -> Path:
    return _need(shared_maps / "paris_vias" / "paris_test_oLon_2_291_oLat_48_860_x_500_y_500.csv")


@pytest.fixture(scope="session")
def scenarios(shared_maps: Path) -> dict:
    return json.loads(_need(shared_maps / "scenarios.json").read_text())


@pytest.fixture(scope="module")
def rp():
    """benchmarks/reproduce.py as a module (it is a script, not part of the packages)."""
    spec = importlib.util.spec_from_file_location("reproduce", REPO / "benchmarks" / "reproduce.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["reproduce"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def synthetic(monkeypatch, tmp_path):
    """Replace the map loader by the synthetic city (the walled one for a source named ``walled…``);
    the list it returns records every call (source and keyword arguments), so that tests can check
    what a command passed on."""
    from planner_city import cli_maps

    import missionplanner.maps as maps_mod

    monkeypatch.chdir(tmp_path)  # the default run log goes to ./sim_logs/runs
    calls = []

    def fake(source, **kw):
        calls.append((source, kw))
        return cli_maps(wall="walled" in str(source))

    monkeypatch.setattr(maps_mod, "load_or_build_maps", fake)
    return calls
