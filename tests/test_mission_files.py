"""Mission files: .plan, QGC WPL 110 and GeoJSON round trips, KML read back with fastkml, and every kind of
bad file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from missionplanner.errors import DataError, InputError
from missionplanner.mission.files import (
    fence_items,
    kml_from_plan,
    rally_items,
    read_geojson_file,
    read_mission_file,
    read_plan_file,
    read_waypoints_file,
    write_geojson_file,
    write_mission_file,
    write_plan_file,
    write_waypoints_file,
)
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MissionItem, MissionPlan

NAN = float("nan")
# Coordinates with more digits than 1e-7 degrees and than mavwp's 6 decimals, to prove full precision.
LAT, LON = 48.860123456789012, 2.291987654321098


def sample_plan(firmware: str = "ardupilot", vehicle: str = "copter") -> MissionPlan:
    takeoff = MAV_CMD.NAV_VTOL_TAKEOFF if vehicle == "vtol" else MAV_CMD.NAV_TAKEOFF
    land = MAV_CMD.NAV_VTOL_LAND if vehicle == "vtol" else MAV_CMD.NAV_LAND
    mission = [
        MissionItem(seq=0, command=takeoff, params=(0, 0, 0, NAN, LAT, LON, 50.123456789)),
        MissionItem(seq=1, command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION,
                    params=(1, 7.123456789, -1, 0, 0, 0, 0)),
        MissionItem(seq=2, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, LAT + 1e-3 / 3, LON - 1e-3 / 7, 61.1)),
        MissionItem(seq=3, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, LAT + 2e-3 / 3, LON, 0.1 + 0.2)),
        MissionItem(seq=4, command=land, params=(0, 0, 0, NAN, LAT + 2e-3 / 3, LON, 0)),
    ]
    box = [(LAT, LON), (LAT + 0.01, LON), (LAT + 0.01, LON + 0.01), (LAT, LON + 0.01)]
    hole = [(LAT + 0.004, LON + 0.004), (LAT + 0.005, LON + 0.004), (LAT + 0.005, LON + 0.005)]
    fence = fence_items([(True, box), (False, hole)], [(False, (LAT + 0.002, LON + 0.002), 12.5)])
    rally = rally_items([(LAT, LON, 30.0), (LAT + 2e-3 / 3, LON, 30.0)])
    return MissionPlan(mission=mission, fence=fence, rally=rally, home=(LAT, LON, 35.987654321),
                       firmware=firmware, vehicle=vehicle, cruise_speed=14.0, hover_speed=5.0)


def same_items(a: list[MissionItem], b: list[MissionItem]) -> bool:
    return len(a) == len(b) and all(x == y for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("vehicle", ["copter", "vtol"])
def test_plan_round_trip_is_exact(tmp_path: Path, firmware: str, vehicle: str) -> None:
    plan = sample_plan(firmware, vehicle)
    write_plan_file(plan, tmp_path / "m.plan")
    back = read_plan_file(tmp_path / "m.plan")
    assert back == plan  # NaN params, fence, rally, home, firmware, vehicle, speeds
    assert math.isnan(back.mission[0].params[3])


def test_plan_document_follows_qgc_schema(tmp_path: Path) -> None:
    write_plan_file(sample_plan("px4", "vtol"), tmp_path / "m.plan")
    doc = json.loads((tmp_path / "m.plan").read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1 and doc["groundStation"]
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 12, 22)
    assert m["plannedHomePosition"] == [LAT, LON, 35.987654321]
    first = m["items"][0]
    assert first["type"] == "SimpleItem" and first["params"][3] is None and first["doJumpId"] == 1
    assert first["AltitudeMode"] == 1 and first["Altitude"] == 50.123456789 and "AMSLAltAboveTerrain" in first
    assert "Altitude" not in m["items"][1]  # DO_CHANGE_SPEED has no position
    fence = doc["geoFence"]
    assert fence["version"] == 2 and [p["inclusion"] for p in fence["polygons"]] == [True, False]
    assert all(p["version"] == 1 for p in fence["polygons"]) and len(fence["polygons"][0]["polygon"]) == 4
    assert fence["circles"][0]["circle"]["radius"] == 12.5 and fence["circles"][0]["inclusion"] is False
    assert doc["rallyPoints"] == {"version": 2, "points": [[LAT, LON, 30.0], [LAT + 2e-3 / 3, LON, 30.0]]}
    assert json.loads(json.dumps(doc)) == doc


def test_plan_reads_qgc_example(tmp_path: Path) -> None:
    # The near-minimal example of QGroundControl's "Plan File Format" page (ArduPilot firmware).
    doc = {"fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "rallyPoints": {"points": [], "version": 2},
           "mission": {"cruiseSpeed": 15, "firmwareType": 3, "globalPlanAltitudeMode": 1, "hoverSpeed": 5,
                       "plannedHomePosition": [47.3977419, 8.545594, 487.989], "vehicleType": 2, "version": 2,
                       "items": [{"AMSLAltAboveTerrain": None, "Altitude": 50, "AltitudeMode": 0,
                                  "autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3,
                                  "params": [15, 0, 0, None, 47.3985099, 8.5451002, 50],
                                  "type": "SimpleItem"}]}}
    (tmp_path / "q.plan").write_text(json.dumps(doc))
    plan = read_plan_file(tmp_path / "q.plan")
    assert plan.firmware == "ardupilot" and plan.vehicle == "copter" and plan.home == (47.3977419, 8.545594, 487.989)
    assert plan.mission[0].command == 22 and plan.mission[0].lat == 47.3985099
    wire = plan.wire_items()
    assert [it.seq for it in wire] == [0, 1] and wire[1].command == 22


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_waypoints_round_trip_keeps_full_precision(tmp_path: Path, firmware: str) -> None:
    plan = sample_plan(firmware)
    write_waypoints_file(plan, tmp_path / "m.waypoints")
    back = read_waypoints_file(tmp_path / "m.waypoints", firmware=firmware)
    assert same_items(back.mission, plan.mission) and back.home == plan.home and back.firmware == firmware
    assert back.mission[2].lat == LAT + 1e-3 / 3  # bit-exact, not 6 decimals
    lines = (tmp_path / "m.waypoints").read_text().splitlines()
    assert lines[0] == "QGC WPL 110" and lines[1].split("\t")[:4] == ["0", "1", "0", "16"]
    assert len(lines) == 2 + len(plan.mission) and all(len(line.split("\t")) == 12 for line in lines[1:])
    # line k is canonical item k-1; on the wire: ArduPilot seq k (home at 0), PX4 seq k-1
    wire = back.wire_items()
    assert wire[0].seq == 0
    if firmware == "ardupilot":
        assert wire[0].command == 16 and wire[1].command == MAV_CMD.NAV_TAKEOFF and len(wire) == 6
    else:
        assert wire[0].command == MAV_CMD.NAV_TAKEOFF and len(wire) == 5


def test_waypoints_reader_is_robust(tmp_path: Path) -> None:
    # mavwp-style 6-decimal file with spaces, CRLF, a BOM and blank lines still reads
    text = ("\ufeffQGC WPL 110\r\n0 1 0 16 0 0 0 0 -35.363262 149.165237 584.090000 1\r\n\r\n"
            "1 0 3 22 0.000000 0.000000 0.000000 nan -35.361354 149.163857 20.000000 1\r\n")
    (tmp_path / "m.txt").write_text(text, encoding="utf-8", newline="")
    plan = read_mission_file(tmp_path / "m.txt")
    assert plan.home == (-35.363262, 149.165237, 584.09) and plan.mission[0].frame == 3
    assert math.isnan(plan.mission[0].params[3]) and plan.firmware == "ardupilot"


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_geojson_round_trip_and_shape(tmp_path: Path, firmware: str) -> None:
    plan = sample_plan(firmware)
    write_geojson_file(plan, tmp_path / "m.geojson")
    assert read_geojson_file(tmp_path / "m.geojson") == plan
    doc = json.loads((tmp_path / "m.geojson").read_text())
    assert doc["type"] == "FeatureCollection"
    line = [f for f in doc["features"] if f["geometry"] and f["geometry"]["type"] == "LineString"]
    assert len(line) == 1 and all(len(c) == 3 for c in line[0]["geometry"]["coordinates"])
    # GeoJSON is lon, lat; the line starts on the ground at home (relative altitude 0), then the take-off
    assert line[0]["geometry"]["coordinates"][:2] == [[LON, LAT, 0.0], [LON, LAT, 50.123456789]]
    items = [f for f in doc["features"] if f["properties"].get("role") == "item"]
    assert len(items) == len(plan.mission) + len(plan.fence) + len(plan.rally)
    speed = next(f for f in items if f["properties"]["command"] == MAV_CMD.DO_CHANGE_SPEED)
    assert speed["geometry"] is None and set(speed["properties"]) >= {"seq", "command", "frame", "params"}


@pytest.mark.parametrize("suffix", [".plan", ".waypoints", ".txt", ".geojson"])
def test_dispatch_by_suffix(tmp_path: Path, suffix: str) -> None:
    plan = sample_plan("px4")
    path = write_mission_file(plan, tmp_path / f"m{suffix}")
    back = read_mission_file(path, firmware="px4")
    assert same_items(back.mission, plan.mission) and back.firmware == "px4"
    assert [p.name for p in tmp_path.iterdir()] == [f"m{suffix}"]  # no temp file left


def test_unknown_suffix_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="unknown mission file type"):
        write_mission_file(sample_plan(), tmp_path / "m.kmz")
    with pytest.raises(InputError, match="cannot be read back"):
        read_mission_file(write_mission_file(sample_plan(), tmp_path / "m.kml"))
    with pytest.raises(InputError, match="does not exist"):
        read_mission_file(tmp_path / "absent.plan")
    with pytest.raises(InputError, match="folder"):
        write_mission_file(sample_plan(), tmp_path / "nope" / "m.plan")
    with pytest.raises(InputError, match="firmware"):
        read_waypoints_file(write_waypoints_file(sample_plan(), tmp_path / "m.waypoints"), firmware="inav")


def _plan_doc() -> dict:
    return json.loads(json.dumps({"fileType": "Plan", "version": 1, "groundStation": "x", "mission": {
        "version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 5, "hoverSpeed": 5,
        "plannedHomePosition": [1, 2, 3], "items": [{"type": "SimpleItem", "command": 16, "frame": 3,
                                                     "params": [0, 0, 0, None, 1, 2, 3], "autoContinue": True}]}}))


def _broken(mutate) -> dict:
    doc = _plan_doc()
    mutate(doc)
    return doc


BAD_PLANS = {
    "fileType": (lambda d: d.update(fileType="Mission"), "fileType"),
    "version": (lambda d: d.update(version=2), "top level.version"),
    "mission version": (lambda d: d["mission"].update(version=1), "mission.version"),
    "no mission": (lambda d: d.pop("mission"), "missing key 'mission'"),
    "no items": (lambda d: d["mission"].pop("items"), "missing key 'items'"),
    "no home": (lambda d: d["mission"].pop("plannedHomePosition"), "plannedHomePosition"),
    "six params": (lambda d: d["mission"]["items"][0].update(params=[0] * 6), "expected 7 params, got 6"),
    "string param": (lambda d: d["mission"]["items"][0]["params"].__setitem__(0, "x"), r"params\[0\]"),
    "no command": (lambda d: d["mission"]["items"][0].pop("command"), "missing key 'command'"),
    "float command": (lambda d: d["mission"]["items"][0].update(command=16.5), "integer"),
    "complex": (lambda d: d["mission"]["items"][0].update(type="ComplexItem", complexItemType="survey"),
                "survey"),
    "fence version": (lambda d: d.update(geoFence={"version": 1, "polygons": [], "circles": []}), "geoFence"),
    "short polygon": (lambda d: d.update(geoFence={"version": 2, "circles": [], "polygons": [
        {"inclusion": True, "polygon": [[0, 0], [1, 1]], "version": 1}]}), "at least 3"),
    "rally point": (lambda d: d.update(rallyPoints={"version": 2, "points": [[1, 2]]}), "3 numbers"),
    "not object": (lambda d: d["mission"].update(items=[5]), "JSON object"),
}


@pytest.mark.parametrize("case", sorted(BAD_PLANS))
def test_bad_plan_files_raise_data_error(tmp_path: Path, case: str) -> None:
    mutate, message = BAD_PLANS[case]
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(_broken(mutate)))
    with pytest.raises(DataError, match=message) as err:
        read_plan_file(path)
    assert str(path) in str(err.value)


def test_plan_not_json(tmp_path: Path) -> None:
    (tmp_path / "bad.plan").write_text('{"fileType": "Plan", ')
    with pytest.raises(DataError, match="not valid JSON"):
        read_mission_file(tmp_path / "bad.plan")
    (tmp_path / "bin.plan").write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(DataError, match="not a text file"):
        read_plan_file(tmp_path / "bin.plan")


BAD_WPL = {
    "header": ("QGC WPL 120\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "header"),
    "no header": ("0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "header"),
    "empty": ("", "empty"),
    "no home": ("QGC WPL 110\n", "no home line"),
    "columns": ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "12 columns"),
    "number": ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\tx\t1\t2\t3\t1\n", "not a number"),
    "int": ("QGC WPL 110\n0\t1\t0\t16.5\t0\t0\t0\t0\t1\t2\t3\t1\n", "integers"),
    "order": ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n2\t0\t3\t16\t0\t0\t0\t0\t1\t2\t3\t1\n",
              "out of order"),
}


@pytest.mark.parametrize("case", sorted(BAD_WPL))
def test_bad_waypoints_files_raise_data_error(tmp_path: Path, case: str) -> None:
    text, message = BAD_WPL[case]
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(DataError, match=message) as err:
        read_waypoints_file(path)
    assert str(path) in str(err.value)


def test_bad_geojson_files(tmp_path: Path) -> None:
    path = tmp_path / "bad.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": []}))
    with pytest.raises(DataError, match="missionplanner"):
        read_geojson_file(path)
    write_geojson_file(sample_plan(), path)
    doc = json.loads(path.read_text())
    items = [f for f in doc["features"] if f["properties"].get("role") == "item"]
    items[1]["properties"]["seq"] = 7
    path.write_text(json.dumps(doc))
    with pytest.raises(DataError, match="not numbered"):
        read_geojson_file(path)
    items[1]["properties"]["params"] = [0, 0]
    path.write_text(json.dumps(doc))
    with pytest.raises(DataError, match="expected 7 params"):
        read_geojson_file(path)


def test_broken_fence_is_refused_and_nothing_written(tmp_path: Path) -> None:
    plan = sample_plan()
    plan.fence = plan.fence[:2]  # a 4-vertex polygon cut after 2 vertices
    with pytest.raises(DataError, match="incomplete"):
        write_plan_file(plan, tmp_path / "m.plan")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("param, value, match", [
    (4, None, "latitude/longitude"),   # a vertex without a position: GeoJSON has no NaN coordinate
    (5, None, "latitude/longitude"),
])
def test_fence_vertex_without_position_is_refused_on_reading(tmp_path: Path, param: int, value: None,
                                                             match: str) -> None:
    doc = json.loads(write_mission_file(sample_plan(), tmp_path / "f.geojson").read_text())
    vertex = next(f for f in doc["features"] if f["properties"].get("role") == "item"
                  and f["properties"]["mission_type"] == 1)
    vertex["properties"]["params"][param] = value
    (tmp_path / "edit.geojson").write_text(json.dumps(doc))
    with pytest.raises(DataError, match=match):
        read_geojson_file(tmp_path / "edit.geojson")


def test_fence_circle_needs_a_positive_radius(tmp_path: Path) -> None:
    plan = sample_plan()
    plan.fence = fence_items([], [(True, (60.17, 24.94), float("nan"))])
    with pytest.raises(DataError, match="radius"):
        write_plan_file(plan, tmp_path / "m.plan")
    assert not list(tmp_path.iterdir())


def test_failed_write_keeps_previous_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write_plan_file(sample_plan(), tmp_path / "m.plan")
    before = path.read_text()
    broken = sample_plan()
    broken.cruise_speed = NAN  # not representable in strict JSON
    with pytest.raises(DataError, match="NaN"):
        write_plan_file(broken, path)

    def disk_full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("os.fsync", disk_full)
    with pytest.raises(OSError):
        write_waypoints_file(sample_plan(), path)
    assert path.read_text() == before and [p.name for p in tmp_path.iterdir()] == ["m.plan"]


# --- found by mutation testing (benchmarks/mutation.py) ---------------------------------------------

@pytest.mark.parametrize("command, located", [
    (15, False), (MAV_CMD.NAV_WAYPOINT, True), (MAV_CMD.NAV_TAKEOFF, True), (95, True), (96, False),
    (MAV_CMD.DO_CHANGE_SPEED, False), (4999, False), (5000, True), (MAV_CMD.NAV_RALLY_POINT, True),
    (5199, True), (5200, False),
])
def test_which_commands_carry_a_position(command: int, located: bool) -> None:
    # MAVLink: NAV commands are 16..95 (16 is NAV_WAYPOINT), fence and rally items 5000..5199
    from missionplanner.mission.files import has_location

    assert has_location(command) is located


def test_fence_and_rally_items_leave_reserved_params_zero() -> None:
    square = [(LAT, LON), (LAT + 1e-3, LON), (LAT + 1e-3, LON + 1e-3), (LAT, LON + 1e-3)]
    items = fence_items([(True, square), (False, square[:3])], [(True, (LAT, LON), 250.0)])
    assert [it.seq for it in items] == list(range(8))
    assert [it.params[0] for it in items] == [4] * 4 + [3] * 3 + [250.0]
    assert [it.command for it in items] == ([MAV_CMD.NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4
                                            + [MAV_CMD.NAV_FENCE_POLYGON_VERTEX_EXCLUSION] * 3
                                            + [MAV_CMD.NAV_FENCE_CIRCLE_INCLUSION])
    for it in items:
        # param2..4 and z are reserved for fence items (MAVLink), so the wire carries 0
        assert it.params[1:4] == (0, 0, 0) and it.params[6] == 0 and it.frame == MAV_FRAME.GLOBAL
    rally = rally_items([(LAT, LON, 30.0), (LAT + 1e-3, LON, 40.0)])
    assert [it.seq for it in rally] == [0, 1] and [it.params[6] for it in rally] == [30.0, 40.0]
    assert all(it.params[:4] == (0, 0, 0, 0) and it.frame == MAV_FRAME.GLOBAL_RELATIVE_ALT for it in rally)


@pytest.mark.parametrize("frames, items_mode, plan_mode", [
    # QGroundControl's AltMode: 1 relative to home, 2 absolute (AMSL), 4 above terrain; 0 = mixed
    ([MAV_FRAME.GLOBAL_RELATIVE_ALT, MAV_FRAME.GLOBAL_RELATIVE_ALT_INT], [1, 1], 1),
    ([MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_INT], [2, 2], 2),
    ([MAV_FRAME.GLOBAL_TERRAIN_ALT, MAV_FRAME.GLOBAL_TERRAIN_ALT_INT], [4, 4], 4),
    ([MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_RELATIVE_ALT], [2, 1], 0),
    ([], [], 1),                                   # nothing positioned: QGC's default, relative
    ([1, 1], [1, 1], 1),                           # MAV_FRAME_LOCAL_NED has no AltMode: QGC's default
])
def test_plan_altitude_modes_follow_the_frames(tmp_path: Path, frames: list[int], items_mode: list[int],
                                                plan_mode: int) -> None:
    mission = [MissionItem(seq=k, command=MAV_CMD.NAV_WAYPOINT, frame=f, params=(0, 0, 0, NAN, LAT, LON, 20.0 + k))
               for k, f in enumerate(frames)]
    mission.append(MissionItem(seq=len(mission), command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION,
                               params=(1, 5.0, -1, 0, 0, 0, 0)))
    plan = MissionPlan(mission=mission, fence=[], rally=[], home=(LAT, LON, 10.0), firmware="ardupilot",
                       vehicle="copter", cruise_speed=14.0, hover_speed=5.0)
    write_plan_file(plan, tmp_path / "m.plan")
    m = json.loads((tmp_path / "m.plan").read_text())["mission"]
    assert [it["AltitudeMode"] for it in m["items"] if "AltitudeMode" in it] == items_mode
    assert m["globalPlanAltitudeMode"] == plan_mode
    assert read_plan_file(tmp_path / "m.plan") == plan


@pytest.mark.parametrize("change", [
    lambda doc: doc.update(type="Feature"),
    lambda doc: doc["missionplanner"].update(format="someone-elses-mission"),
    lambda doc: doc["missionplanner"].update(version=99),
])
def test_geojson_header_is_checked(tmp_path: Path, change) -> None:
    # a GeoJSON of another kind or writer must not be read as a mission, even if its features fit
    path = write_geojson_file(sample_plan(), tmp_path / "m.geojson")
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(DataError):
        read_geojson_file(path)


@pytest.mark.parametrize("home", [None, (LAT, LON, 35.0)])
def test_geojson_path_skips_items_without_a_place(tmp_path: Path, home: tuple[float, float, float] | None) -> None:
    # lat = lon = 0 means "where the vehicle is" (e.g. a take-off in place): not a point to draw
    mission = [MissionItem(seq=0, command=MAV_CMD.NAV_TAKEOFF, params=(0, 0, 0, NAN, 0, 0, 30.0)),
               MissionItem(seq=1, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, LAT, LON, 40.0)),
               MissionItem(seq=2, command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION, params=(1, 5, -1, 0, 0, 0, 0)),
               MissionItem(seq=3, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, LAT + 1e-3, LON, 45.0))]
    plan = MissionPlan(mission=mission, fence=[], rally=[], home=home, firmware="ardupilot", vehicle="copter",
                       cruise_speed=14.0, hover_speed=5.0)
    doc = json.loads(write_geojson_file(plan, tmp_path / "m.geojson").read_text())
    assert doc["missionplanner"]["version"] == 1            # the format's documented version
    paths = [f["geometry"]["coordinates"] for f in doc["features"] if f["properties"].get("role") == "path"]
    want = [[LON, LAT, 40.0], [LON, LAT + 1e-3, 45.0]]
    if home is not None:                                     # the climb from the ground at home first
        want.insert(0, [LON, LAT, 0.0])
    assert paths == [want]
    assert read_geojson_file(tmp_path / "m.geojson") == plan


def test_geojson_has_no_path_for_a_single_point(tmp_path: Path) -> None:
    mission = [MissionItem(seq=0, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, LAT, LON, 40.0))]
    plan = MissionPlan(mission=mission, fence=[], rally=[], home=None, firmware="px4", vehicle="copter",
                       cruise_speed=14.0, hover_speed=5.0)
    doc = json.loads(write_geojson_file(plan, tmp_path / "m.geojson").read_text())
    assert not [f for f in doc["features"] if f["properties"].get("role") == "path"]


def test_geojson_path_keeps_points_on_the_equator_and_the_prime_meridian(tmp_path: Path) -> None:
    # only lat = lon = 0 together means "no place"; either alone is a real place
    mission = [MissionItem(seq=0, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, 0.0, 10.0, 40.0)),
               MissionItem(seq=1, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, 10.0, 0.0, 40.0))]
    plan = MissionPlan(mission=mission, fence=[], rally=[], home=None, firmware="px4", vehicle="copter",
                       cruise_speed=14.0, hover_speed=5.0)
    doc = json.loads(write_geojson_file(plan, tmp_path / "m.geojson").read_text())
    paths = [f["geometry"]["coordinates"] for f in doc["features"] if f["properties"].get("role") == "path"]
    assert paths == [[[10.0, 0.0, 40.0], [0.0, 10.0, 40.0]]]


def test_geojson_geometries_are_valid_and_in_lon_lat_order(tmp_path: Path) -> None:
    # RFC 7946: positions are [lon, lat, alt] and a polygon's ring is closed; a NaN altitude is drawn at 0
    plan = sample_plan()
    nan_alt = MissionItem(seq=len(plan.mission), command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, LAT, LON, NAN))
    plan.mission.append(nan_alt)
    doc = json.loads(write_geojson_file(plan, tmp_path / "m.geojson").read_text())
    home = [f for f in doc["features"] if f["properties"].get("role") == "home"]
    assert [f["geometry"]["coordinates"] for f in home] == [[LON, LAT, 35.987654321]]
    rings = [f["geometry"]["coordinates"][0] for f in doc["features"] if f["properties"].get("role") == "fence"]
    assert [len(r) for r in rings] == [5, 4]                  # 4 and 3 vertices, closed
    assert all(r[0] == r[-1] for r in rings)
    assert rings[0][0] == [LON, LAT]
    last = [f for f in doc["features"] if f["properties"].get("role") == "item"
            and f["properties"]["mission_type"] == 0][-1]
    assert last["geometry"]["coordinates"] == [LON, LAT, 0.0]


# --- KML (written only; read back with fastkml) -------------------------------------------------------

def _kml_placemarks(text: str) -> dict[str, list]:
    """The document's placemarks by folder ("" for the top level), read with fastkml."""
    from fastkml import Folder, kml

    doc = kml.KML.from_string(text.encode()).features[0]
    out: dict[str, list] = {"": []}
    for f in doc.features:
        if isinstance(f, Folder):
            out[f.name] = list(f.features)
        else:
            out[""].append(f)
    return out


@pytest.mark.parametrize(("frame", "mode"), [(MAV_FRAME.GLOBAL_RELATIVE_ALT, "relativeToGround"),
                                             (MAV_FRAME.GLOBAL, "absolute"),
                                             (MAV_FRAME.GLOBAL_TERRAIN_ALT, "relativeToGround")])
def test_kml_holds_the_path_items_home_fence_and_rally(tmp_path: Path, frame: int, mode: str) -> None:
    import dataclasses

    plan = sample_plan("px4")
    plan = dataclasses.replace(plan, mission=[dataclasses.replace(it, frame=frame)
                                              if it.frame != MAV_FRAME.MISSION else it for it in plan.mission])
    path = write_mission_file(plan, tmp_path / "m.kml")
    assert path.read_text() == kml_from_plan(plan)
    marks = _kml_placemarks(path.read_text())
    located = [it for it in plan.mission if it.command != MAV_CMD.DO_CHANGE_SPEED]
    items = marks["mission items"]
    assert [m.name for m in items] == [f"{it.seq} {MAV_CMD(it.command).name}" for it in located]
    for m, it in zip(items, located, strict=True):
        assert m.geometry.coords[0] == (it.lon, it.lat, it.alt)          # full precision, lon/lat order
        assert m.kml_geometry.altitude_mode.value == mode
    line = next(m for m in marks[""] if m.name == "path")
    assert line.kml_geometry.altitude_mode.value == mode
    ground = plan.home[2] if mode == "absolute" else 0.0
    assert list(line.geometry.coords) == [(LON, LAT, ground), *[(it.lon, it.lat, it.alt) for it in located]]
    home = next(m for m in marks[""] if m.name == "home")
    assert home.geometry.coords[0] == (LON, LAT, plan.home[2]) and home.kml_geometry.altitude_mode.value == "absolute"
    fence = marks["fence"]
    assert [m.name for m in fence] == ["inclusion", "exclusion", "exclusion circle 12.5 m"]
    box = fence[0].geometry.exterior.coords
    assert box[0] == box[-1] == (LON, LAT) and len(box) == 5
    circle = fence[2].geometry.exterior.coords
    centre = (LON + 0.002, LAT + 0.002)
    # a 12.5 m circle: every vertex 12.5 m from the centre (metres per degree at this latitude)
    dist = [math.hypot((x - centre[0]) * 111_320 * math.cos(math.radians(centre[1])), (y - centre[1]) * 111_320)
            for x, y in circle]
    assert max(abs(d - 12.5) for d in dist) < 1e-3 and circle[0] == circle[-1]
    assert [m.geometry.coords[0] for m in marks["rally points"]] == [(it.lon, it.lat, it.alt) for it in plan.rally]


def test_kml_of_a_plan_without_a_place(tmp_path: Path) -> None:
    plan = MissionPlan(mission=[MissionItem(seq=0, command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION,
                                            params=(1, 5, -1, 0, 0, 0, 0))])
    marks = _kml_placemarks(write_mission_file(plan, tmp_path / "m.kml").read_text())
    assert marks == {"": []}                                      # a valid, empty document
