"""What ``missionplanner plan`` imports from cached maps (issue 16: its wall time, imports included, stays
within a second of the planner's own): no geopandas and no pandas, which only reading a city needs."""

from __future__ import annotations

import subprocess
import sys


def test_the_plan_path_imports_no_geopandas_or_pandas():
    # a fresh interpreter: the test session itself has imported everything long ago
    code = ("import sys, missionplanner.cli, missionplanner.maps, missionplanner.planner, missionplanner.runlog, "
            "missionplanner.selection, missionplanner.mission; "
            "print(sorted(m for m in ('geopandas', 'pandas') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert done.stdout.strip() == "[]", done.stdout + done.stderr


def test_a_cache_hit_reads_no_city_and_imports_no_geopandas(tmp_path):
    from missionplanner.samples import block_maps

    block_maps(tmp_path)  # block.osm and its cache entry in tmp_path
    code = ("import sys; from missionplanner.maps import load_or_build_maps; "
            f"maps = load_or_build_maps({str(tmp_path / 'block.osm')!r}, cache_dir={str(tmp_path)!r}, progress=False); "
            "print(maps.metadata['cache'].split()[0], sorted(m for m in ('geopandas', 'pandas') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert done.stdout.strip() == "hit []", done.stdout + done.stderr


def test_the_city_names_still_import_from_the_package():
    code = ("import sys; from missionplanner.city import CityModel, load_city, read_towers; "
            "print(CityModel.__module__, load_city.__module__, 'geopandas' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert done.stdout.split() == ["missionplanner.city.model", "missionplanner.city.load", "True"], done.stderr


def test_read_run_log_is_public_api_imported_on_first_use():
    code = ("import sys, missionplanner as mp; before = 'missionplanner.runlog' in sys.modules; "
            "from missionplanner.runlog import reader; "
            "print(before, mp.read_run_log is reader.read_run_log, 'read_run_log' in mp.__all__)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert done.stdout.split() == ["False", "True", "True"], done.stderr
