"""What each command path imports (issue 16: ``plan`` within a second of the planner's own time, a quick
``--version``): the heavy third-party modules a path does not use stay out of ``sys.modules``.

Each check runs in a fresh interpreter, since the test session itself has imported everything long ago.
No timing: which modules are loaded is what the import cost follows, and it does not depend on the load
of the machine.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

# Heavy for an interpreter start (each costs 0.1 to 0.5 s of CPU to import, measured with -X importtime);
# tqdm.asyncio stands for tqdm.auto, which a disabled bar does not need.
HEAVY = ("scipy", "scipy.ndimage", "scipy.spatial", "skimage", "shapely", "pyproj", "matplotlib", "geopandas",
         "pandas", "osmnx", "pyrosm", "osmium", "pymoo", "mcap", "dask", "distributed", "pymavlink", "asyncio",
         "tqdm.asyncio", "plotly", "starlette", "uvicorn", "fastkml")


def loaded_after(code: str, names: tuple[str, ...] = HEAVY) -> list[str]:
    """The modules of ``names`` in ``sys.modules`` after ``code`` ran in a new interpreter (its stdout
    silenced; ``SystemExit`` of --help and --version caught)."""
    script = ("import contextlib, io, json, sys\n"
              "with contextlib.redirect_stdout(io.StringIO()):\n"
              "    try:\n" + "".join(f"        {line}\n" for line in code.strip().splitlines()) +
              "    except SystemExit:\n        pass\n"
              f"print(json.dumps([m for m in {names!r} if m in sys.modules]))\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out: list[str] = json.loads(done.stdout.strip().splitlines()[-1])
    return out


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["plan", "--help"], ["maps", "--help"],
                                  ["batch", "--help"]])
def test_missionplanner_help_and_version_import_none_of_the_heavy_modules(argv):
    assert loaded_after(f"from missionplanner.cli import main\nmain({argv!r})") == []


@pytest.fixture(scope="module")
def cached_block(tmp_path_factory) -> Path:
    """block.osm with its maps in the cache beside it."""
    from missionplanner.samples import block_maps

    folder = tmp_path_factory.mktemp("block")
    block_maps(folder)
    return folder


def test_maps_from_the_cache_import_no_scipy_shapely_or_city_reader(cached_block):
    code = (f"from missionplanner.maps import load_or_build_maps\n"
            f"maps = load_or_build_maps({str(cached_block / 'block.osm')!r}, cache_dir={str(cached_block)!r}, "
            "progress=False)\n"
            "assert maps.metadata['cache'].startswith('hit'), maps.metadata['cache']")
    # pyproj stays: the maps' LocalFrame is a projection
    assert loaded_after(code) == ["pyproj"]


def test_plan_quiet_from_cached_maps_imports_only_what_planning_needs(cached_block, tmp_path):
    argv = ["plan", "--city", str(cached_block / "block.osm"), "--cache-dir", str(cached_block),
            "--start", "60.1702,24.9402", "--goal", "60.1718,24.9438", "--evaluations", "40", "--population", "8",
            "--json", "--quiet", "--no-run-log"]
    # the algorithm not chosen, the run log not written and the bar not shown stay out as well
    unused = ("pymoo.algorithms.moo.rvea", "pymoo.algorithms.moo.sms", "missionplanner.runlog", "tqdm.auto")
    loaded = loaded_after(f"from missionplanner.cli import main\nassert main({argv!r}) == 0", HEAVY + unused)
    # at most what the planner itself uses: seeds (scipy.ndimage; skimage's MCP when the grid needs it),
    # NURBS fits (scipy.spatial), NSGA-III (pymoo), and the frame (pyproj)
    assert set(loaded) <= {"scipy", "scipy.ndimage", "scipy.spatial", "skimage", "pyproj", "pymoo"}, loaded
    assert "pymoo" in loaded  # it did plan


def test_mission_files_and_items_import_no_builder(tmp_path):
    # the ground station reads, writes and uploads missions: no map code (scipy), no pyproj
    code = ("from missionplanner.mission import MissionItem, MissionPlan, write_mission_file, read_mission_file\n"
            "import sys\n"
            "assert 'missionplanner.mission.builder' not in sys.modules")
    assert loaded_after(code) == []


def test_the_mission_package_still_exports_every_name():
    import missionplanner.mission as mission

    for name in mission.__all__:
        assert getattr(mission, name) is not None, name
    assert set(dir(mission)) >= set(mission.__all__)


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["upload", "--help"], ["download", "--help"],
                                  ["vehicle", "--help"], ["run", "--help"], ["replay", "--help"]])
def test_ground_station_help_and_version_import_no_mavlink(argv):
    # pymavlink and the protocol client load in the handlers that talk MAVLink, numpy in those that compute
    code = f"from ground_station.cli import main\nmain({argv!r})"
    assert loaded_after(code, HEAVY + ("numpy", "ground_station.link", "ground_station.transfer")) == []


def test_a_mavlink_command_still_imports_the_stack(tmp_path):
    missing = str(tmp_path / "missing.plan")
    code = f"from ground_station.cli import main\nassert main(['upload', {missing!r}, '--quiet']) == 2"
    assert "pymavlink" in loaded_after(code, ("pymavlink",))


def test_the_clis_spelled_out_values_are_the_librarys():
    import ground_station.cli as gs_cli
    import ground_station.job as job
    import ground_station.replay as replay_library
    import ground_station.transfer as transfer
    from ground_station.cli import options, replay, run

    assert options.DEFAULT_CONNECT == transfer.DEFAULT_CONNECT == gs_cli.DEFAULT_CONNECT
    assert options.MISSION_TYPES == tuple(transfer.TYPES)
    assert run.DEFAULT_TIME_SCALE == job.DEFAULT_TIME_SCALE
    assert replay.SUMMARY == (replay_library.__doc__ or "").split("\n\n")[0]
