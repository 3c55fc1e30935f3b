"""Another Pareto member of a logged run (missionplanner.runlog.members): its index by rule, the run's
maps back from the cache or the source, its mission; and every way the source can be gone."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from missionplanner import cli
from missionplanner.errors import DataError, InputError, PlanningError
from missionplanner.runlog import RunLogWriter, read_run_log
from missionplanner.runlog.members import (
    STILL_WORKS,
    maps_from_run_log,
    member_index,
    mission_for_member,
    settings_from_run_log,
)
from missionplanner.samples import block_maps, block_osm
from missionplanner.selection import select
from missionplanner.settings import DEFAULT

START, GOAL = "60.1701,24.9402", "60.1716,24.9437"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """A real ``missionplanner plan`` run over the sample block, its mission exported for PX4."""
    folder = tmp_path_factory.mktemp("planned")
    osm = block_osm(folder)
    code = cli.main(["plan", "--city", str(osm), "--start", START, "--goal", GOAL, "--evaluations", "200",
                     "--population", "20", "--quiet", "--cache-dir", str(folder / "cache"),
                     "--run-log", str(folder / "run.mcap"), "--export", str(folder / "m.plan"),
                     "--firmware", "px4", "--profile", "arducopter"])
    assert code == 0
    return read_run_log(folder / "run.mcap")


def _path(z: float) -> np.ndarray:
    return np.vstack([np.linspace([10.0, 10, 0], [10, 10, z], 61), np.linspace([10.0, 10, z], [210, 210, z], 284),
                      np.linspace([210.0, 210, z], [210, 210, 0], 61)])


def _log(folder, *, city=None, cache_dir=None, pareto=True, **extra):
    """A hand-written run log over the sample block's maps (cached in ``folder/cache``)."""
    cache = folder / "cache"
    cache.mkdir(exist_ok=True)
    osm = block_osm(folder)
    maps = block_maps(cache)
    # block_maps wrote its own copy of the block into the cache folder: the same content, so the same
    # hash and cache entry as the folder's copy, which the log names as the source
    path = folder / "run.mcap"
    with RunLogWriter(path, frame=maps.frame) as log:
        log.log_settings(DEFAULT, city=str(osm) if city is None else city, start=(60.1701, 24.9402),
                         goal=(60.1718, 24.9437), algorithm="nsga3", seed=1,
                         cache_dir=None if cache_dir is None else str(cache_dir), **extra)
        log.log_maps(maps)
        if pareto:
            paths = [_path(60.0), _path(80.0), _path(100.0)]
            log.log_pareto(control_points=[p[::40] for p in paths], paths=paths,
                           F=[[1, 9, 3, 4], [5, 5, 3, 4], [9, 1, 3, 4]], G=[[0, 0, 0]] * 3,
                           feasible=[True, True, False])
            log.log_selection(method="knee", index=1)
    return read_run_log(path), maps


# --- member_index --------------------------------------------------------------------------------------

def test_rules_pick_as_at_planning_time(planned):
    F, feasible = np.asarray(planned.pareto["F"]), np.asarray(planned.pareto["feasible"])
    assert member_index(planned, "knee") == planned.chosen_index == select(F, "knee", feasible=feasible)
    for rule in ("weights:risk=1", "weights:noise=2,energy=1", "weights:0,1,0,0"):
        assert member_index(planned, rule) == select(F, rule, feasible=feasible)
    assert member_index(planned, "weights:1,0,0,0") == member_index(planned, "weights:risk=1")
    assert member_index(planned, f"index:{len(F) - 1}") == len(F) - 1


def test_feasible_members_only_for_knee_and_weights(tmp_path):
    run, _ = _log(tmp_path)
    assert member_index(run, "weights:radio=1") == 1      # member 2 is best in radio but infeasible
    assert member_index(run, "index:2") == 2               # an index is an index


@pytest.mark.parametrize(("rule", "message"), [
    ("best", "unknown selection"),
    ("weights:1,2", "2 weights for 4 objectives"),
    ("weights:safety=1", "unknown objective"),
    ("index:-1", "≥ 0"),
    ("index:3", "out of range"),
])
def test_bad_rules(tmp_path, rule, message):
    run, _ = _log(tmp_path)
    with pytest.raises(InputError, match=message):
        member_index(run, rule)


def test_a_run_without_a_pareto_set(tmp_path):
    run, maps = _log(tmp_path, pareto=False)
    with pytest.raises(DataError, match="no Pareto set"):
        member_index(run, "knee")
    with pytest.raises(DataError, match="no Pareto set"):
        mission_for_member(run, 0, maps=maps)


# --- mission_for_member ----------------------------------------------------------------------------------

def test_the_logged_choice_becomes_the_logged_mission(planned):
    maps = maps_from_run_log(planned)
    assert maps.metadata["cache"].startswith("hit")
    build = mission_for_member(planned, planned.chosen_index, maps=maps)
    logged = planned.mission
    assert build.plan.firmware == logged.firmware == "px4" and build.plan.vehicle == logged.vehicle
    assert [int(i.command) for i in build.plan.mission] == [int(i.command) for i in logged.mission]
    # the log keeps paths to the millimetre: the same waypoints to a centimetre
    ours = np.array([[i.lat, i.lon] for i in build.plan.mission])
    theirs = np.array([[i.lat, i.lon] for i in logged.mission])
    np.testing.assert_allclose(ours, theirs, atol=1e-7)
    np.testing.assert_allclose([i.alt for i in build.plan.mission], [i.alt for i in logged.mission], atol=0.01)
    # the run's profile (arducopter: 10 m/s cruise) is kept
    assert build.plan.cruise_speed == logged.cruise_speed


def test_every_member_builds_or_says_why(planned):
    maps = maps_from_run_log(planned)
    for k in range(len(planned.pareto["F"])):
        try:
            build = mission_for_member(planned, k, maps=maps, firmware="ardupilot")
        except PlanningError as exc:
            assert str(exc)
        else:
            assert build.plan.firmware == "ardupilot" and build.report.waypoint_count >= 2


@pytest.mark.parametrize("index", [-1, 3, 1.0, True])
def test_members_that_do_not_exist(tmp_path, index):
    run, maps = _log(tmp_path)
    with pytest.raises(InputError, match="3 members"):
        mission_for_member(run, index, maps=maps)


def test_mission_options_come_from_the_run(tmp_path):
    run, maps = _log(tmp_path, vehicle="vtol", firmware="px4", profile="px4")
    build = mission_for_member(run, 0, maps=maps)
    assert (build.plan.vehicle, build.plan.firmware) == ("vtol", "px4")
    assert mission_for_member(run, 0, maps=maps, firmware="ardupilot").plan.firmware == "ardupilot"


def test_settings_come_back_typed(planned):
    s = settings_from_run_log(planned)
    assert s.evaluations == 200 and s.population == 20 and s.resolution == DEFAULT.resolution
    assert isinstance(s.street_widths, tuple)


# --- maps_from_run_log: cache, source, and the source gone ---------------------------------------------

def test_maps_from_the_cache_need_no_city_file(tmp_path):
    run, maps = _log(tmp_path, cache_dir=tmp_path / "cache")
    (tmp_path / "block.osm").unlink()
    (tmp_path / "cache" / "block.osm").unlink()
    got = maps_from_run_log(run)
    assert got.metadata["cache"].startswith("hit") and got.frame.as_dict() == maps.frame.as_dict()


def test_maps_rebuilt_from_the_source_when_the_cache_is_gone(tmp_path):
    run, maps = _log(tmp_path, cache_dir=tmp_path / "cache")
    shutil.rmtree(tmp_path / "cache")
    got = maps_from_run_log(run, cache_dir=tmp_path / "new-cache")
    assert got.metadata["cache"].startswith("miss") and (tmp_path / "new-cache").is_dir()
    assert got.frame.as_dict() == maps.frame.as_dict()
    np.testing.assert_array_equal(got.height.data, maps.height.data)


def test_a_relative_city_name_is_found_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run, _ = _log(tmp_path, city="block.osm")
    shutil.rmtree(tmp_path / "cache")
    other = tmp_path / "elsewhere"
    other.mkdir()
    monkeypatch.chdir(other)
    assert run.scenario["city_file"] == str(tmp_path / "block.osm")
    assert maps_from_run_log(run, cache_dir=other / "c").metadata["cache"].startswith("miss")


def test_the_city_file_gone(tmp_path):
    run, _ = _log(tmp_path, cache_dir=tmp_path / "cache")
    shutil.rmtree(tmp_path / "cache")
    (tmp_path / "block.osm").unlink()
    with pytest.raises(DataError) as err:
        maps_from_run_log(run, cache_dir=tmp_path / "new-cache")
    text = str(err.value).lower()
    assert "block.osm is gone" in text and "exporting the mission it logged" in text and "viewing" in text


def test_the_city_file_changed(tmp_path):
    run, _ = _log(tmp_path, cache_dir=tmp_path / "cache")
    shutil.rmtree(tmp_path / "cache")
    osm = tmp_path / "block.osm"
    osm.write_text(osm.read_text().replace('v="30"', 'v="45"'))
    with pytest.raises(DataError, match="changed since the run"):
        maps_from_run_log(run, cache_dir=tmp_path / "new-cache")


def test_the_towers_file_gone(tmp_path):
    towers = tmp_path / "towers.csv"
    towers.write_text("radio,mcc,net,area,cell,unit,lon,lat,range,samples\n")
    run, _ = _log(tmp_path, cache_dir=tmp_path / "cache", towers=str(towers))
    shutil.rmtree(tmp_path / "cache")
    towers.unlink()
    with pytest.raises(DataError, match="towers file .* is gone"):
        maps_from_run_log(run, cache_dir=tmp_path / "new-cache")


def test_an_online_source_without_network(tmp_path, monkeypatch):
    import missionplanner.city.load as load_mod

    def offline(*args, **kwargs):
        raise OSError("network is unreachable")

    monkeypatch.setattr(load_mod, "load_online", offline)
    run, _ = _log(tmp_path, city="place:Kamppi, Helsinki")
    shutil.rmtree(tmp_path / "cache")
    with pytest.raises(DataError) as err:
        maps_from_run_log(run, cache_dir=tmp_path / "new-cache")
    assert "place:Kamppi, Helsinki" in str(err.value) and STILL_WORKS in str(err.value)


def test_a_log_without_a_city(tmp_path):
    path = tmp_path / "bare.mcap"
    with RunLogWriter(path) as log:
        log.log_selection(method="knee", index=0)
    with pytest.raises(DataError, match="records no city source"):
        maps_from_run_log(read_run_log(path), cache_dir=tmp_path)


@pytest.mark.slow
def test_the_embedded_helsinki_city(tmp_path):
    from missionplanner.maps import load_or_build_maps

    maps = load_or_build_maps("helsinki", cache_dir=tmp_path / "cache")
    path = tmp_path / "hel.mcap"
    with RunLogWriter(path, frame=maps.frame) as log:
        log.log_settings(DEFAULT, city="helsinki", start=(60.1650, 24.9300), goal=(60.1700, 24.9400),
                         algorithm="nsga3", seed=1, cache_dir=str(tmp_path / "cache"))
        log.log_maps(maps)
    run = read_run_log(path)
    assert "city_file" not in run.scenario                    # a name, not a file
    got = maps_from_run_log(run)
    assert got.metadata["cache"].startswith("hit") and got.spec.shape == maps.spec.shape


def test_an_older_log_without_the_new_scenario_fields(tmp_path):
    """Logs written before the city file, cache folder and mission options were recorded still work:
    the maps' own metadata names the cache entry, the scenario the city."""
    from missionplanner.runlog.encoding import _stamp

    osm = block_osm(tmp_path)
    (tmp_path / "cache").mkdir()
    maps = block_maps(tmp_path / "cache")
    path = tmp_path / "old.mcap"
    with RunLogWriter(path, frame=maps.frame) as log:
        log.write("/run/settings", "missionplanner.RunSettings", {
            "timestamp": _stamp(0.0), "settings": DEFAULT.as_dict(),
            "scenario": {"name": "", "city": str(osm), "bbox": None, "start": [60.1701, 24.9402, 0.0],
                         "goal": [60.1718, 24.9437, 0.0], "algorithm": "nsga3", "seed": 1}})
        log.log_maps(maps)
        log.log_pareto(control_points=[_path(60.0)[::40]], paths=[_path(60.0)], F=[[1, 2, 3, 4]], G=[[0, 0, 0]],
                       feasible=[True])
        log.log_selection(method="knee", index=0)
    run = read_run_log(path)
    assert "cache_dir" not in run.scenario and "city_file" not in run.scenario and run.city is None
    got = maps_from_run_log(run)
    assert got.metadata["cache"].startswith("hit")
    build = mission_for_member(run, 0, maps=got)
    assert (build.plan.vehicle, build.plan.firmware) == ("copter", "ardupilot")   # the defaults
    shutil.rmtree(tmp_path / "cache")
    assert maps_from_run_log(run, cache_dir=tmp_path / "again").metadata["cache"].startswith("miss")
