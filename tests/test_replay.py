"""Replay: run summary, re-export, and planned-vs-flown comparison on synthetic tracks with known offsets."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ground_station import cli, replay
from ground_station.replay import compare_flight, planned_polyline
from missionplanner import plotting
from missionplanner.errors import DataError
from missionplanner.mission.files import read_mission_file, write_mission_file
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MissionItem, MissionPlan
from missionplanner.runlog import FlightLogWriter, FlightTrack, RunLogWriter, read_flight_log
from missionplanner.settings import DEFAULT

NAN = math.nan
HOME = (60.17, 24.94, 10.0)
FRAME = replay._frame_at(HOME[0], HOME[1])
T0 = 1_800_000_000.0


def _geo(x: float, y: float) -> tuple[float, float]:
    lat, lon, _ = FRAME.to_geodetic(x, y, 0.0)
    return float(lat), float(lon)


def _plan(firmware: str = "px4", *, amsl: bool = False) -> MissionPlan:
    a, b = _geo(300.0, 0.0), _geo(300.0, 400.0)
    frame, base = (MAV_FRAME.GLOBAL, HOME[2]) if amsl else (MAV_FRAME.GLOBAL_RELATIVE_ALT, 0.0)
    items = [MissionItem(0, MAV_CMD.NAV_TAKEOFF, (0, 0, 0, NAN, 0.0, 0.0, 50.0 + base), frame=frame),
             MissionItem(1, MAV_CMD.NAV_WAYPOINT, (0, 0, 0, NAN, *a, 50.0 + base), frame=frame),
             MissionItem(2, MAV_CMD.DO_CHANGE_SPEED, (1, 5, -1, 0, 0, 0, 0), frame=MAV_FRAME.MISSION),
             MissionItem(3, MAV_CMD.NAV_WAYPOINT, (0, 0, 0, NAN, *b, 70.0 + base), frame=frame),
             MissionItem(4, MAV_CMD.NAV_LAND, (0, 0, 0, NAN, *b, 0.0 + base), frame=frame)]
    return MissionPlan(mission=items, home=HOME, firmware=firmware)


def _flown(step: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Local x, y, height along the plan, with a 3 m northward offset on the east leg (x in 100..200) and
    +2 m height on the sloped leg (y in 150..250); times 0.1 s apart."""
    legs = [((0, 0, 0), (0, 0, 50)), ((0, 0, 50), (300, 0, 50)), ((300, 0, 50), (300, 400, 70)),
            ((300, 400, 70), (300, 400, 0))]
    pts = []
    for a, b in legs:
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(int(np.linalg.norm(b - a) / step), 1)
        pts.append(a + np.linspace(0, 1, n, endpoint=False)[:, None] * (b - a))
    pts.append(np.array([[300.0, 400.0, 0.0]]))
    p = np.concatenate(pts)
    east = (p[:, 1] == 0) & (p[:, 2] == 50) & (p[:, 0] >= 100) & (p[:, 0] <= 200)
    p[east, 1] += 3.0
    sloped = (p[:, 0] == 300) & (p[:, 1] >= 150) & (p[:, 1] <= 250)
    p[sloped, 2] += 2.0
    return p, np.arange(len(p)) * 0.1


def _track(p: np.ndarray, t: np.ndarray, reached=()) -> FlightTrack:
    lat, lon, _ = FRAME.to_geodetic(p[:, 0], p[:, 1], 0.0)
    return FlightTrack(t=T0 + t, lat=lat, lon=lon, alt=p[:, 2] + HOME[2], home=HOME,
                       reached=[(T0, s) for s in reached])


def test_planned_polyline_follows_autopilot_semantics():
    verts = planned_polyline(_plan())
    x, y, _ = FRAME.to_local(verts[:, 0], verts[:, 1])
    got = np.column_stack([x, y, verts[:, 2]])
    assert np.allclose(got, [[0, 0, 0], [0, 0, 50], [300, 0, 50], [300, 400, 70], [300, 400, 0]], atol=1e-6)
    assert np.allclose(planned_polyline(_plan(amsl=True)), verts)


def test_comparison_finds_known_offsets():
    p, t = _flown()
    comp, series = compare_flight(_plan(), _track(p, t, reached=[0, 1, 3, 4]))
    assert comp.max_cross_track == pytest.approx(3.0, abs=1e-6)
    assert comp.max_alt_error == pytest.approx(2.0, abs=1e-6)
    assert comp.duration == pytest.approx(t[-1])
    assert comp.fixes == len(p)
    assert comp.planned_length == pytest.approx(50 + 300 + math.hypot(400, 20) + 70, rel=1e-6)
    assert comp.waypoints_planned == 4 and comp.waypoints_reached == 4  # PX4: seq 0 is the takeoff
    on_plan = (series["cross_track"] < 1e-6)
    assert on_plan.sum() > 0.8 * len(p)  # only the offset stretch is off the line
    assert np.all(np.abs(series["alt_error"][(p[:, 0] < 300) & (p[:, 1] < 1)]) < 1e-6)  # climb and east leg


def test_comparison_with_the_planned_curve():
    p, t = _flown()
    legs = np.array([[0, 0, 0], [0, 0, 50], [300, 0, 50], [300, 400, 70], [300, 400, 0]], float)
    curve = np.concatenate([a + np.linspace(0, 1, 50, endpoint=False)[:, None] * (b - a)
                            for a, b in zip(legs[:-1], legs[1:], strict=True)] + [legs[-1:]])
    comp, _ = compare_flight(_plan(), _track(p, t), curve=curve, curve_frame=FRAME)
    assert comp.max_curve_deviation == pytest.approx(3.0, abs=1e-3)  # the lateral offset; the 2 m one is smaller
    series = compare_flight(_plan(), _track(p, t), curve=curve, curve_frame=FRAME)[1]
    assert np.allclose(series["curve"], curve, atol=1e-6)  # FRAME is also home's frame here
    raised = curve.copy()  # a curve 6 m higher along the east leg: the offset stretch is 3 m aside, 6 m below
    raised[(raised[:, 1] == 0) & (raised[:, 0] > 20) & (raised[:, 0] < 280), 2] += 6.0
    comp, _ = compare_flight(_plan(), _track(p, t), curve=raised, curve_frame=FRAME)
    assert comp.max_curve_deviation == pytest.approx(math.hypot(3, 6), abs=1e-3)
    assert compare_flight(_plan(), _track(p, t))[0].max_curve_deviation is None


def test_comparison_on_an_exact_flight_is_zero_and_counts_ardupilot_seqs():
    legs = np.array([[0, 0, 0], [0, 0, 50], [300, 0, 50], [300, 400, 70], [300, 400, 0]], float)
    p = np.concatenate([a + np.linspace(0, 1, 200, endpoint=False)[:, None] * (b - a)
                        for a, b in zip(legs[:-1], legs[1:], strict=True)] + [legs[-1:]])
    comp, _ = compare_flight(_plan("ardupilot"), _track(p, np.arange(len(p)) * 0.5, reached=[1, 2, 4]))
    assert comp.max_cross_track < 1e-6 and comp.max_alt_error < 1e-6
    # ArduPilot wire seqs: home 0, takeoff 1, waypoints 2 and 4 (3 is DO_CHANGE_SPEED), land 5
    assert comp.waypoints_planned == 4 and comp.waypoints_reached == 3


def test_comparison_bad_input():
    with pytest.raises(DataError, match="no fixes"):
        compare_flight(_plan(), FlightTrack(t=np.array([]), lat=np.array([]), lon=np.array([]), alt=np.array([])))
    speed_only = MissionPlan(mission=[MissionItem(0, MAV_CMD.DO_CHANGE_SPEED, (1, 5, -1, 0, 0, 0, 0))])
    with pytest.raises(DataError, match="no item with a position"):
        planned_polyline(speed_only)


@pytest.fixture()
def logs(tmp_path):
    plan = _plan("ardupilot")
    run = tmp_path / "run.mcap"
    with RunLogWriter(run) as log:
        log.log_settings(DEFAULT, city="synthetic", start=(HOME[0], HOME[1]), goal=_geo(300, 400),
                         algorithm="nsga3", seed=4, name="square")
        log.log_pareto(control_points=np.zeros((2, 5, 3)), paths=[np.zeros((3, 3))] * 2, F=[[1, 2, 3, 4], [4, 3, 2, 1]],
                       G=np.zeros((2, 3)), feasible=[True, False])
        log.log_selection(method="knee", index=1)
        log.log_mission(plan)
    flight = tmp_path / "flight.mcap"
    p, t = _flown()
    lat, lon, _ = FRAME.to_geodetic(p[:, 0], p[:, 1], 0.0)
    with FlightLogWriter(flight) as fl:
        fl.log_home(*HOME, T0)
        for k in range(len(p)):
            fl.log_fix(lat[k], lon[k], p[k, 2] + HOME[2], T0 + t[k])
        for seq in (1, 2, 4, 5):
            fl.log_mission_reached(seq, T0 + t[-1])
    return run, flight, plan


def test_replay_cli_summary_export_compare_plot(logs, tmp_path, capsys):
    run, flight, plan = logs
    out_plan, png = tmp_path / "again.plan", tmp_path / "cmp.png"
    code = cli.main(["replay", str(run), "--export", str(out_plan), "--flight", str(flight), "--plot", str(png)])
    text = capsys.readouterr().out
    assert code == 0
    assert "square on synthetic" in text and "nsga3" in text and "2 paths, 1 feasible" in text
    assert "#1 by knee" in text and "risk 4" in text and "4 waypoints" in text
    assert "max cross-track 3.00 m" in text and "max altitude 2.00 m" in text and "4 of 4 reached" in text
    assert read_mission_file(out_plan) == plan
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert cli.main(["replay", str(run), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["pareto_size"] == 2 and doc["waypoints"] == 4 and doc["chosen_objectives"]["noise"] == 1
    assert doc["flight"] is None and read_flight_log(flight).home == HOME


def test_replay_cli_errors(logs, tmp_path, capsys):
    run, flight, _ = logs
    assert cli.main(["replay", str(run), "--plot", str(tmp_path / "x.png")]) == 2
    assert "--plot needs --flight" in capsys.readouterr().err
    assert cli.main(["replay", str(tmp_path / "absent.mcap")]) == 2
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(run.read_bytes()[: run.stat().st_size // 2])
    assert cli.main(["replay", str(bad)]) == 3
    out, err = capsys.readouterr()
    assert "truncated or corrupt" in err and "Recovered" in err
    # the part that survived is summarised before the error
    assert out.startswith("PARTIAL") and "scenario" in out and "run log" in out
    assert cli.main(["replay", str(run), "--flight", str(run)]) == 3
    assert "not a flight log" in capsys.readouterr().err
    assert cli.main(["replay", str(run), "--export", str(tmp_path / "x.kmz")]) == 2
    assert "file name" in capsys.readouterr().err and not (tmp_path / "x.kmz").exists()


def test_the_simulated_vehicles_track_log_replays(tmp_path):
    from ground_station.flight import Flight, FlightProfile, write_track_mcap

    plan = _plan("px4")
    flight = Flight(plan.wire_items(0), home=HOME, profile=FlightProfile(cruise_speed=10.0))
    track = flight.run(dt=0.1)
    events = [(track[-1].t, "reached", s) for s in flight.reached]
    path = write_track_mcap(track, tmp_path / "sim.mcap", start_ns=int(T0 * 1e9), events=events, home=HOME,
                            metadata={"firmware": "px4"})
    flown = read_flight_log(path)
    assert flown.home == HOME and len(flown.t) == len(track)
    assert flown.relative_alt.max() == pytest.approx(70.0, abs=1e-3)
    comp, _ = compare_flight(plan, flown)
    assert comp.max_cross_track < 0.01 and comp.max_alt_error < 0.01
    assert comp.waypoints_reached == comp.waypoints_planned == 4
    assert comp.duration == pytest.approx(track[-1].t - track[0].t)


def _maps_frame():
    from missionplanner.geo import LocalFrame

    # a 600 × 600 m box whose south-west corner lies 100 m west and 100 m south of home
    lat0, lon0 = _geo(-100.0, -100.0)
    lat1, lon1 = _geo(500.0, 500.0)
    return LocalFrame.from_bbox(west=lon0, south=lat0, east=lon1, north=lat1, top=150.0)


def test_map_underlay_puts_the_buildings_where_they_stand(tmp_path):
    from missionplanner.maps import pack_mask
    from missionplanner.runlog import read_run_log

    frame = _maps_frame()
    nx, ny = int(frame.size[0] // 4) + 1, int(frame.size[1] // 4) + 1
    mask = np.zeros((nx, ny), dtype=bool)
    mask[50, 30] = True  # a building node at (200, 120) m in the maps' frame
    run = tmp_path / "run.mcap"
    with RunLogWriter(run) as log:
        log.log_maps({"frame": frame.as_dict(), "metadata": {"underlay": {"buildings": pack_mask(mask)}}})
        log.log_mission(_plan("ardupilot"))
    rl = read_run_log(run)
    bg = replay.map_underlay(rl, rl.mission)
    assert bg is not None and bg["image"].shape == (ny, nx, 3)
    x0, x1, y0, y1 = bg["extent"]
    # where the building node lands in the home-centred frame of compare_flight ...
    bx = x0 + 50 * (x1 - x0) / (nx - 1)
    by = y0 + 30 * (y1 - y0) / (ny - 1)
    # ... is where it is on the ground, within a metre
    lat, lon, _ = frame.to_geodetic(50 * frame.size[0] / (nx - 1), 30 * frame.size[1] / (ny - 1), 0.0)
    hx, hy, _ = FRAME.to_local(lat, lon, 0.0)
    assert abs(bx - float(hx)) < 1.0 and abs(by - float(hy)) < 1.0
    assert bg["image"][30, 50].tolist() != [1.0, 1.0, 1.0]  # drawn (row = y, column = x)
    assert bg["image"][0, 0].tolist() == [1.0, 1.0, 1.0]
    without = tmp_path / "old.mcap"  # a log from before the underlay: plain picture, no error
    with RunLogWriter(without) as log:
        log.log_maps({"frame": frame.as_dict(), "metadata": {}})
        log.log_mission(_plan("ardupilot"))
    old = read_run_log(without)
    assert replay.map_underlay(old, old.mission) is None


def test_comparison_picture_has_the_map_and_a_real_title(logs, monkeypatch, tmp_path):
    run, flight, plan = logs
    figures = []
    monkeypatch.setattr(plotting, "save_figure", lambda fig, path, **kw: figures.append(fig))
    comp, series = compare_flight(plan, read_flight_log(flight))
    image = np.ones((10, 10, 3))
    bg = {"image": image, "extent": (-100.0, 500.0, -100.0, 500.0), "frame": _maps_frame(), "dx": 100.0,
          "dy": 100.0}
    title = replay.comparison_title(replay.summarize_run(replay.read_run_log(run)), run)
    assert title == "planned vs flown: square on synthetic, ardupilot, chosen #1 by knee (run.mcap)"
    plotting.plot_comparison(series, tmp_path / "cmp.png", title=title, background=bg)
    fig = figures[0]
    top = fig.axes[0]
    assert fig._suptitle.get_text() == title
    assert top.images and top.images[0].get_array().shape == image.shape
    labels = [a.get_xlabel() for a in top.child_axes] + [a.get_ylabel() for a in top.child_axes]
    assert "longitude (°)" in labels and "latitude (°)" in labels


# --- --select: another Pareto member, without planning again ---------------------------------------------

@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """A real ``missionplanner plan`` run over the sample block with its PX4 mission exported and logged."""
    from missionplanner import cli as planner_cli
    from missionplanner.samples import block_osm

    folder = tmp_path_factory.mktemp("planned")
    osm = block_osm(folder)
    code = planner_cli.main(["plan", "--city", str(osm), "--start", "60.1701,24.9402", "--goal", "60.1716,24.9437",
                             "--evaluations", "200", "--population", "20", "--quiet",
                             "--cache-dir", str(folder / "cache"), "--run-log", str(folder / "run.mcap"),
                             "--export", str(folder / "m.plan"), "--firmware", "px4"])
    assert code == 0
    return folder


def _other_member(run):
    """A feasible member that is not the logged choice."""
    feasible = run.pareto["feasible"]
    return next(k for k in range(len(feasible)) if feasible[k] and k != run.chosen_index)


def test_select_exports_another_members_mission(planned, tmp_path, capsys):
    from missionplanner.runlog import read_run_log
    from missionplanner.runlog.members import maps_from_run_log, mission_for_member

    run = read_run_log(planned / "run.mcap")
    k = _other_member(run)
    out = tmp_path / "other.plan"
    assert cli.main(["replay", str(planned / "run.mcap"), "--select", f"index:{k}", "--export", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"selected     #{k} by index:{k}" in text and "its mission" in text and "for px4" in text
    want = mission_for_member(run, k, maps=maps_from_run_log(run)).plan
    assert read_mission_file(out) == read_mission_file(write_mission_file(want, tmp_path / "want.plan"))
    assert read_mission_file(out).mission != run.mission.mission     # another path, another mission
    # the logged choice exports the logged mission itself, KML too
    kml = tmp_path / "chosen.kml"
    assert cli.main(["replay", str(planned / "run.mcap"), "--select", "knee", "--export", str(kml), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["member"]["index"] == run.chosen_index and doc["member"]["chosen"] is True
    assert kml.read_text().startswith("<kml") and doc["files"]["export"] == str(kml)
    assert cli.main(["replay", str(planned / "run.mcap"), "--select", "weights:0,0,1,0", "--export",
                     str(tmp_path / "ardu.waypoints"), "--firmware", "ardupilot"]) == 0
    assert "for ardupilot" in capsys.readouterr().out
    assert read_mission_file(tmp_path / "ardu.waypoints").firmware == "ardupilot"


def test_select_without_export_shows_the_member(planned, capsys):
    assert cli.main(["replay", str(planned / "run.mcap"), "--select", "weights:risk=1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["member"]) >= {"index", "objectives", "feasible", "rule"} and doc["files"] == {}


def test_select_errors(planned, logs, tmp_path, capsys):
    run = str(planned / "run.mcap")
    assert cli.main(["replay", run, "--select", "index:999", "--export", str(tmp_path / "x.plan")]) == 2
    err = capsys.readouterr().err
    assert "out of range" in err and "members" in err and not (tmp_path / "x.plan").exists()
    assert cli.main(["replay", run, "--select", "best"]) == 2
    assert "unknown selection" in capsys.readouterr().err
    assert cli.main(["replay", run, "--select", "knee", "--flight", str(logs[1])]) == 2
    assert "leave out --select" in capsys.readouterr().err
    assert cli.main(["replay", run, "--firmware", "px4", "--export", str(tmp_path / "x.plan")]) == 2
    assert "go with --select" in capsys.readouterr().err
    # a run that ended before its Pareto set
    bare = tmp_path / "bare.mcap"
    with RunLogWriter(bare) as log:
        log.log_mission(_plan())
    assert cli.main(["replay", str(bare), "--select", "knee", "--export", str(tmp_path / "y.plan")]) == 3
    assert "no Pareto set" in capsys.readouterr().err


def test_select_when_the_maps_are_gone(planned, tmp_path, capsys, monkeypatch):
    import shutil

    monkeypatch.chdir(tmp_path)  # no maps/cache of another test's in reach
    # a copy of the run whose city file and map cache are both gone
    folder = tmp_path / "moved"
    shutil.copytree(planned, folder)
    log_copy = folder / "run.mcap"
    shutil.rmtree(planned / "cache", ignore_errors=True)
    (planned / "block.osm").rename(tmp_path / "elsewhere.osm")
    try:
        from missionplanner.runlog import read_run_log

        run = read_run_log(log_copy)
        k = _other_member(run)
        code = cli.main(["replay", str(log_copy), "--select", f"index:{k}", "--export", str(tmp_path / "x.plan"),
                         "--cache-dir", str(tmp_path / "empty")])
        err = capsys.readouterr().err
        assert code == 3 and "block.osm is gone" in err and "--export FILE, without --select" in err
        assert not (tmp_path / "x.plan").exists()
        # what still works: the logged mission exports without --select
        assert cli.main(["replay", str(log_copy), "--export", str(tmp_path / "logged.plan")]) == 0
        assert read_mission_file(tmp_path / "logged.plan") == run.mission
    finally:
        (tmp_path / "elsewhere.osm").rename(planned / "block.osm")
        shutil.copytree(folder / "cache", planned / "cache")
