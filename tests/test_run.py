"""The main job end to end on a small box of the embedded Helsinki city: plan → select → mission →
upload with verify to the simulated vehicle on UDP loopback → fly → run and flight logs; replay's
re-export and re-upload of the logged mission."""

from __future__ import annotations

import dataclasses
import json
import socket

import pytest
from schema_check import iter_schema_violations

from ground_station import cli
from ground_station.job import run_job
from ground_station.link import open_link
from ground_station.protocol import HeartbeatTimeout
from ground_station.vehicle import SimVehicle
from missionplanner.errors import InputError
from missionplanner.mission.files import read_mission_file
from missionplanner.runlog import read_flight_log, read_run_log
from missionplanner.settings import DEFAULT

# ~500 × 900 m around the city's default pair, small budget: the pipeline, not the optimiser, is tested
SMALL = dict(city="helsinki", bbox=(24.945, 60.169, 24.954, 60.177), evaluations=300, population=20, seed=3)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory):
    """One map cache for the module: the small box is built once."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def job(tmp_path_factory: pytest.TempPathFactory, cache):
    root = tmp_path_factory.mktemp("job")
    lines: list[str] = []
    generations: list[dict] = []
    result = run_job(**SMALL, time_scale=400.0, runs_dir=root / "runs", flights_dir=root / "flights",
                     cache_dir=cache, say=lines.append, on_generation=generations.append)
    result.generations_seen = generations  # what on_generation was given, beside what the log holds
    return result, root, lines


def test_job_plans_uploads_flies_and_logs(job):
    result, root, lines = job
    assert result.scenario == "north-to-south-east" and result.method == "knee"
    assert result.verified and set(result.upload) == {"0", "1", "2"}
    assert result.pareto_size >= 2 and 0 <= result.selected < result.pareto_size
    assert result.waypoints >= 2 and result.items > result.waypoints
    assert set(result.objectives) >= {"risk", "radio", "energy", "noise", "energy_wh"}
    files = {k: root / "x" if v is None else v for k, v in result.files.items()}
    assert files["run_log"].startswith(str(root / "runs")) and files["run_log"].endswith("_north-to-south-east.mcap")
    assert files["flight_log"].startswith(str(root / "flights"))
    assert files["picture"].endswith(".png")
    flight = result.flight
    assert flight["waypoints_reached"] == flight["waypoints_planned"] == result.waypoints
    assert flight["max_cross_track"] < 0.5 and flight["max_alt_error"] < 0.5
    # the mission's legs stay within the builder's tolerance of the planned curve, and so does the flight
    assert flight["max_curve_deviation"] <= DEFAULT.waypoint_tolerance + 0.5
    assert any("uploaded and verified" in line for line in lines)


def test_run_log_of_the_job_is_complete_and_valid(job):
    result, root, _ = job
    path = result.files["run_log"]
    assert list(iter_schema_violations(path)) == []
    log = read_run_log(path)
    assert log.status["status"] == "ok"
    for topic in ("/run/settings", "/run/maps", "/run/seeds", "/run/generations", "/run/pareto", "/run/selection",
                  "/run/mission", "/mavlink", "/geo/pareto", "/geo/chosen", "/geo/fence", "/scene/paths", "/tf"):
        assert log.topics.get(topic, 0) > 0, topic
    assert log.scenario["city"] == "helsinki" and log.scenario["seed"] == 3
    assert log.settings["evaluations"] == 300
    assert log.chosen_index == result.selected
    assert list(log.chosen_objectives.values()) == pytest.approx([result.objectives[n] for n in
                                                                   ("risk", "radio", "energy", "noise")])
    assert log.generations[-1]["evaluations"] <= 300 and len(log.generations) >= 2
    # the caller's per-generation callback saw every generation the log holds
    assert [g["evaluations"] for g in result.generations_seen] == [g["evaluations"] for g in log.generations]
    assert log.pareto["summary"]["energy_wh"][result.selected] == pytest.approx(result.objectives["energy_wh"])
    directions = {f.direction for f in log.mavlink}
    names = {f.msg for f in log.mavlink}
    assert directions == {"tx", "rx"} and {"MISSION_COUNT", "MISSION_ACK", "HEARTBEAT"} <= names
    track = read_flight_log(result.files["flight_log"])
    assert track.home is not None and track.duration > 0
    held = track.mission  # the vehicle's own copy, logged with the flight
    assert [(i.command, i.x_int, i.y_int) for i in held.mission] == [(i.command, i.x_int, i.y_int)
                                                                     for i in log.mission.mission]
    assert len(held.fence) == len(log.mission.fence)


def test_the_command_has_the_job_warn_on_stderr(monkeypatch, capsys):
    import ground_station.job
    from missionplanner.progress import warn_on_stderr

    seen = {}

    def fake_job(**kwargs):
        seen.update(kwargs)
        raise InputError("stop here")
    monkeypatch.setattr(ground_station.job, "run_job", fake_job)
    assert cli.main(["run", "--evaluations", "300", "--quiet"]) == 2
    assert seen["warn"] is warn_on_stderr and seen["evaluations"] == 300
    assert "on_generation" not in seen  # the ETA warning is the job's own now, for library callers too
    assert "stop here" in capsys.readouterr().err


@pytest.fixture
def eta_always(monkeypatch):
    """The job's ETA warning with a limit of 0 s, so that any run passes it; the budgets it was given."""
    import ground_station.job
    from missionplanner.progress import EtaWarning

    budgets: list[int] = []

    def eager(budget, inner=None, **kwargs):
        budgets.append(budget)
        return EtaWarning(budget, inner, **{**kwargs, "limit": 0.0})
    monkeypatch.setattr(ground_station.job, "EtaWarning", eager)
    return budgets


DRY = ["--bbox", "24.945,60.169,24.954,60.177", "--evaluations", "100", "--population", "10", "--dry-run"]


def test_run_job_itself_warns_of_a_long_budget(tmp_path, cache, eta_always):
    # called as a library, without the CLI: a RuntimeWarning, once, on the settings' whole budget
    generations: list[dict] = []
    with pytest.warns(RuntimeWarning, match="at the current rate the remaining") as caught:
        run_job(city="helsinki", bbox=(24.945, 60.169, 24.954, 60.177), evaluations=100, population=10,
                dry_run=True, cache_dir=cache, run_log=tmp_path / "r.mcap", picture=tmp_path / "r.png",
                on_generation=generations.append)
    assert eta_always == [100] and len([w for w in caught if "current rate" in str(w.message)]) == 1
    assert len(generations) >= 2  # the caller's callback still sees every generation


def test_the_command_prints_the_jobs_eta_warning(tmp_path, cache, eta_always, capsys):
    code = cli.main(["run", *DRY, "--cache-dir", str(cache), "--run-log", str(tmp_path / "r.mcap"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 0 and err.count("warning: at the current rate the remaining") == 1, err


def test_logged_mission_equals_the_exported_one_and_reuploads_with_verify(job, tmp_path):
    result, _, _ = job
    run_path = result.files["run_log"]
    plan = read_run_log(run_path).mission
    exported = tmp_path / "again.plan"
    assert cli.main(["replay", run_path, "--export", str(exported), "--json"]) == 0
    assert read_mission_file(exported) == plan
    port = _free_port()
    vehicle_link = open_link(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
    vehicle = SimVehicle(vehicle_link, firmware="px4", home=plan.home, log=False).start()
    try:
        code = cli.main(["upload", run_path, "--connect", f"udpout:127.0.0.1:{port}", "--type", "all",
                         "--verify", "--no-progress", "--json"])
    finally:
        vehicle.stop()
        vehicle_link.close()
    assert code == 0
    stored = vehicle.stored(0)
    px4 = dataclasses.replace(plan, firmware="px4").wire_items(0)  # the vehicle's numbering: seq 0 = first item
    assert [(i.command, i.x_int, i.y_int) for i in stored] == [(i.command, i.x_int, i.y_int) for i in px4]
    assert len(vehicle.stored(1)) == len(plan.fence) and len(vehicle.stored(2)) == len(plan.rally)


def test_dry_run_stops_before_upload(tmp_path, cache, capsys):
    code = cli.main(["run", "--bbox", "24.945,60.169,24.954,60.177", "--evaluations", "100", "--population", "10",
                     "--cache-dir", str(cache), "--run-log", str(tmp_path / "dry.mcap"),
                     "--dry-run", "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0 and "not uploaded (dry run)" in out and "flight_log" not in out
    log = read_run_log(tmp_path / "dry.mcap")
    assert log.mission is not None and log.mavlink == [] and log.scenario["dry_run"] is True
    assert (tmp_path / "dry.png").stat().st_size > 0


def test_bad_input_fails_early_without_a_log(tmp_path, capsys):
    base = ["run", "--cache-dir", str(tmp_path / "cache"), "--run-log", str(tmp_path / "r.mcap"), "--no-progress"]
    assert cli.main([*base, "--select", "best"]) == 2
    assert "unknown selection" in capsys.readouterr().err
    assert cli.main([*base, "--time-scale", "0"]) == 2
    assert cli.main([*base, "--algorithm", "ga"]) == 2
    assert cli.main([*base, "--evaluations", "0"]) == 2
    assert cli.main([*base, "--plot", str(tmp_path / "p.jpg")]) == 2
    assert cli.main([*base, "--bbox", "24.945,60.169,24.954,60.177", "--start", "60.0,24.0", "--goal", "60.17,24.95"]) == 2
    assert "outside the planning box" in capsys.readouterr().err
    assert not (tmp_path / "r.mcap").exists() and not list(tmp_path.glob("*.part"))
    with pytest.raises(InputError):
        run_job(city="helsinki", select="knee", time_scale=-1)


def test_no_vehicle_fails_clearly_and_the_log_says_so(tmp_path, cache):
    settings = DEFAULT.replace(heartbeat_timeout=0.3)
    with pytest.raises(HeartbeatTimeout):  # how fast is for benchmarks; that it fails, and how, is tested
        run_job(**{**SMALL, "evaluations": 100, "population": 10}, connect=f"udpout:127.0.0.1:{_free_port()}",
                settings=settings, run_log=tmp_path / "r.mcap", cache_dir=cache)
    log = read_run_log(tmp_path / "r.mcap")
    assert log.status["status"] == "failed" and "heartbeat" in log.status["error"]
    assert log.mission is not None  # everything up to the upload is kept
    assert json.loads(json.dumps(log.scenario))["connect"].startswith("udpout:")


def test_connect_to_a_vehicle_uploads_and_verifies_without_flying(tmp_path, cache):
    key = bytes(range(32))  # a vehicle with MAVLink 2 signing on: the job signs too
    port = _free_port()
    vehicle_link = open_link(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1, signing=key)
    vehicle = SimVehicle(vehicle_link, firmware="px4", log=False).start()
    try:
        result = run_job(**{**SMALL, "evaluations": 100, "population": 10}, firmware="px4",
                         connect=f"udpout:127.0.0.1:{port}", signing=key, run_log=tmp_path / "r.mcap",
                         cache_dir=cache)
    finally:
        vehicle.stop()
        vehicle_link.close()
    assert result.verified and result.flight is None and "flight_log" not in result.files
    log = read_run_log(tmp_path / "r.mcap")
    assert log.mavlink and all(f.data[2] & 0x01 for f in log.mavlink)  # logged as sent: signed
    plan = log.mission
    assert [(i.command, i.x_int, i.y_int) for i in vehicle.stored(0)] == \
        [(i.command, i.x_int, i.y_int) for i in plan.wire_items(0)]
    assert vehicle.flight is None and vehicle.reached == []  # a real aircraft is never started


def test_cli_help_and_json(tmp_path, cache, capsys):
    assert cli.main(["run", "--help"]) == 0 and "--dry-run" in capsys.readouterr().out
    assert cli.main(["replay", "--help"]) == 0 and "--flight" in capsys.readouterr().out
    code = cli.main(["run", "--bbox", "24.945,60.169,24.954,60.177", "--set", "evaluations=300",
                     "--evaluations", "100", "--set", "population=10", "--set", "niching=false",
                     "--cache-dir", str(cache), "--run-log", str(tmp_path / "j.mcap"), "--dry-run", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["ok"] and doc["command"] == "run" and doc["upload"] is None
    assert doc["files"]["run_log"] == str(tmp_path / "j.mcap") and set(doc["objectives"]) >= {"risk", "noise"}
    logged = read_run_log(tmp_path / "j.mcap").settings  # --set reached the planner; --evaluations won
    assert logged["niching"] is False and logged["population"] == 10 and logged["evaluations"] == 100
    assert cli.main(["run", "--set", "niching=perhaps", "--dry-run", "--json"]) == 2
    assert "true or false" in json.loads(capsys.readouterr().out)["message"]
