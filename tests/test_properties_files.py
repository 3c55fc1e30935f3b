"""Property-based tests of the mission files (.plan, QGC WPL 110, GeoJSON, KML) with Hypothesis.

What each format keeps, as the properties below state it:

* ``.plan``: every mission item's command, frame, params (NaN as null), autocontinue; the fence as
  geometry (polygons before circles, frame 0, alt 0) and rally points (frame 3); home unless it is
  [0, 0, 0], the format's "unknown"; firmware, vehicle and both speeds. Not the ``current`` flag
  (QGroundControl does not store it; it reads as 0). JSON has no ±inf, so an infinite param is
  refused on writing.
* ``QGC WPL 110``: mission items only, every column exactly, ±inf and NaN included, because floats are
  written with ``repr`` (shortest round-tripping form) and read with ``float``; home on line 0 (again
  [0, 0, 0] = unknown). Not the fence, rally, vehicle or speeds; the firmware is the reader's argument.
* GeoJSON: everything the plan holds (current flags, fence and rally items in full, home [0, 0, 0]),
  except ±inf (JSON again).
* KML is written only: read back with fastkml, every located item is a Placemark at exactly its
  coordinates, with the altitude mode of its frame.

Bad input: any byte string, truncation or corruption of a valid file either raises `DataError` (exit
3 from ``ground-station upload``) or reads as a plan that writes back and reads again unchanged. A
truncated JSON file always fails; a WPL file has no item count, so a cut exactly at a line end reads
as the first lines' items (a shorter, valid mission: the format cannot tell) and any other cut fails.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import struct
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ground_station.cli import main as ground_station_main
from missionplanner.errors import DataError
from missionplanner.mission.files import (
    fence_items,
    fence_shapes,
    has_location,
    rally_items,
    read_mission_file,
    write_mission_file,
)
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MissionItem, MissionPlan

# derandomize: the same examples on every run and machine (CI stays stable); database=None: no
# .hypothesis folder. The counts keep this file at a few seconds on a loaded 2-core machine.
PROFILE = settings(deadline=None, derandomize=True, database=None, max_examples=20,
                   suppress_health_check=[HealthCheck.too_slow])
FEW = settings(PROFILE, max_examples=10)

NAN = math.nan
SUFFIXES = (".plan", ".waypoints", ".geojson")
JSON_SUFFIXES = (".plan", ".geojson")
POSITION_COMMANDS = (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LAND, MAV_CMD.NAV_TAKEOFF, MAV_CMD.NAV_VTOL_TAKEOFF,
                     MAV_CMD.NAV_VTOL_LAND)
MISSION_COMMANDS = [c for c in MAV_CMD if c < 5000]  # fence and rally come from fence_items/rally_items
assert set(MISSION_COMMANDS) == {*POSITION_COMMANDS, MAV_CMD.DO_CHANGE_SPEED, MAV_CMD.NAV_RETURN_TO_LAUNCH}
GLOBAL_FRAMES = (MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_RELATIVE_ALT, MAV_FRAME.GLOBAL_INT,
                 MAV_FRAME.GLOBAL_RELATIVE_ALT_INT, MAV_FRAME.GLOBAL_TERRAIN_ALT, MAV_FRAME.GLOBAL_TERRAIN_ALT_INT)


# --- strategies -----------------------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False)
lat = st.floats(-90, 90)
lon = st.floats(-180, 180)
alt = st.floats(-500, 10_000)


def param(*, infinite: bool) -> st.SearchStrategy[float]:
    """A float param: any finite value (subnormals, -0.0, 1e308 …), NaN ("unset"), ±inf if the format has it."""
    return st.one_of(finite, st.just(NAN), *( [st.sampled_from([math.inf, -math.inf])] if infinite else []))


@st.composite
def mission_item(draw: st.DrawFn, infinite: bool = False) -> MissionItem:
    """One mission item of a command kind the builder writes, with the frame that kind uses."""
    p = param(infinite=infinite)
    # sampled_from over the list: every command kind is reachable by construction, shrinking towards the first
    command = draw(st.sampled_from(MISSION_COMMANDS))
    if command in POSITION_COMMANDS:
        frame = draw(st.sampled_from(GLOBAL_FRAMES))
        params = (draw(p), draw(p), draw(p), draw(p), draw(lat), draw(lon), draw(st.one_of(alt, p)))
    elif command == MAV_CMD.DO_CHANGE_SPEED:
        frame = MAV_FRAME.MISSION
        params = (draw(st.sampled_from([0.0, 1.0, 2.0, 3.0])), draw(p), draw(p), draw(p), draw(p), draw(p), draw(p))
    else:  # RTL: every param empty
        frame = draw(st.sampled_from([MAV_FRAME.MISSION, MAV_FRAME.GLOBAL]))
        params = tuple(draw(p) for _ in range(7))
    return MissionItem(seq=0, command=command, frame=frame, params=params,  # type: ignore[arg-type]
                       current=draw(st.integers(0, 1)), autocontinue=draw(st.integers(0, 1)))


@st.composite
def fence(draw: st.DrawFn) -> list[MissionItem]:
    polygons = draw(st.lists(st.tuples(st.booleans(), st.lists(st.tuples(lat, lon), min_size=3, max_size=5)),
                             max_size=2))
    circles = draw(st.lists(st.tuples(st.booleans(), st.tuples(lat, lon), st.floats(0.1, 1e6)), max_size=2))
    return fence_items(polygons, circles)


home = st.one_of(st.none(), st.tuples(lat, lon, alt).filter(lambda h: any(v != 0 for v in h)))


@st.composite
def mission_plan(draw: st.DrawFn, infinite: bool = False, fence_and_rally: bool = True) -> MissionPlan:
    """A valid plan: items renumbered 0, 1, … per mission_type, as every reader returns them."""
    items = draw(st.lists(mission_item(infinite), max_size=6))
    return MissionPlan(
        mission=[it.with_seq(k) for k, it in enumerate(items)],
        fence=draw(fence()) if fence_and_rally else [],
        rally=rally_items(draw(st.lists(st.tuples(lat, lon, alt), max_size=4))) if fence_and_rally else [],
        home=draw(home), firmware=draw(st.sampled_from(["ardupilot", "px4"])),
        vehicle=draw(st.sampled_from(["copter", "vtol"])),
        cruise_speed=draw(finite), hover_speed=draw(finite))


# --- comparison -----------------------------------------------------------------------------------

def bits(v: float) -> bytes:
    """The float's 8 bytes: tells -0.0 from 0.0 (== does not); every NaN the same (the items share one)."""
    return b"nan" if math.isnan(v) else struct.pack("<d", v)


def key(plan: MissionPlan) -> tuple[Any, ...]:
    def item(it: MissionItem) -> tuple[Any, ...]:
        return (it.seq, int(it.command), int(it.frame), int(it.current), int(it.autocontinue),
                int(it.mission_type), tuple(bits(p) for p in it.params))
    return (tuple(item(it) for it in plan.mission), tuple(item(it) for it in plan.fence),
            tuple(item(it) for it in plan.rally), None if plan.home is None else tuple(bits(h) for h in plan.home),
            plan.firmware, plan.vehicle, bits(plan.cruise_speed), bits(plan.hover_speed))


def assert_same(back: MissionPlan, want: MissionPlan) -> None:
    assert back == want  # the readable diff when it fails
    assert key(back) == key(want)  # and bit for bit (signed zeros)


def kept_by(plan: MissionPlan, suffix: str) -> MissionPlan:
    """What a format keeps of a valid plan (the module docstring says why)."""
    if suffix == ".plan":
        return dataclasses.replace(plan, mission=[dataclasses.replace(it, current=0) for it in plan.mission])
    if suffix == ".waypoints":
        return MissionPlan(mission=plan.mission, home=plan.home, firmware=plan.firmware)
    return plan


def read_back(path: Path, plan: MissionPlan) -> MissionPlan:
    # WPL says nothing about the firmware: tell the reader, as `ground-station upload` learns it from the vehicle
    return read_mission_file(path, firmware=plan.firmware if path.suffix == ".waypoints" else None)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # module-scoped: Hypothesis runs many examples in one test call, a function-scoped tmp_path is shared anyway
    return tmp_path_factory.mktemp("props")


# --- write → read ---------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", SUFFIXES)
@PROFILE
@given(plan=mission_plan())
def test_write_then_read_keeps_what_the_format_holds(folder: Path, suffix: str, plan: MissionPlan) -> None:
    path = write_mission_file(plan, folder / f"m{suffix}")
    assert_same(read_back(path, plan), kept_by(plan, suffix))


@FEW
@given(plan=mission_plan(infinite=True, fence_and_rally=False))
def test_waypoints_keep_infinite_params_exactly(folder: Path, plan: MissionPlan) -> None:
    path = write_mission_file(plan, folder / "inf.waypoints")
    assert_same(read_back(path, plan), kept_by(plan, ".waypoints"))


@FEW
@given(items=st.lists(st.builds(MissionItem, seq=st.just(0), command=st.integers(0, 65535),
                                frame=st.integers(0, 255), current=st.integers(0, 255),
                                autocontinue=st.integers(0, 255),
                                params=st.tuples(*[param(infinite=True)] * 7)), max_size=5))
def test_waypoints_keep_every_integer_column(folder: Path, items: list[MissionItem]) -> None:
    """Any MAVLink uint8/uint16 in the integer columns, not only the commands the builder writes."""
    plan = MissionPlan(mission=[it.with_seq(k) for k, it in enumerate(items)])
    path = write_mission_file(plan, folder / "ints.waypoints")
    assert_same(read_back(path, plan), plan)


def test_waypoints_read_integer_columns_exactly(folder: Path) -> None:
    """float() reads 9007199254740993 as …992: another command, silently (the codec then refuses either)."""
    plan = MissionPlan(mission=[MissionItem(seq=0, command=2**53 + 1, frame=2**60 + 1)])
    back = read_mission_file(write_mission_file(plan, folder / "big.waypoints"))
    assert (back.mission[0].command, back.mission[0].frame) == (2**53 + 1, 2**60 + 1)
    path = folder / "float.waypoints"  # integer columns written as floats, as some tools do, still read
    path.write_text("QGC WPL 110\n0 1 0 16 0 0 0 0 0 0 0 1\n1.0 0.0 3.0 16.0 0 0 0 0 47 8 50 1.0\n")
    assert read_mission_file(path).mission[0].command == 16


@pytest.mark.parametrize("suffix", JSON_SUFFIXES)
@FEW
@given(plan=mission_plan(infinite=True, fence_and_rally=False))
def test_json_formats_refuse_infinite_params_and_leave_the_old_file(folder: Path, suffix: str,
                                                                    plan: MissionPlan) -> None:
    assume(any(math.isinf(p) for it in plan.mission for p in it.params))
    path = folder / f"keep{suffix}"
    path.write_text("old")
    with pytest.raises(DataError, match="NaN or infinite"):
        write_mission_file(plan, path)
    assert path.read_text() == "old"  # atomic: a failed write leaves no half-written file


@pytest.mark.parametrize("suffix,kept", [(".plan", False), (".waypoints", False), (".geojson", True)])
def test_home_at_zero_is_unknown_except_in_geojson(folder: Path, suffix: str, kept: bool) -> None:
    """[0, 0, 0] is how .plan and WPL write "no home", so a real home there cannot survive them."""
    plan = MissionPlan(home=(0.0, 0.0, 0.0))
    back = read_mission_file(write_mission_file(plan, folder / f"zero{suffix}"))
    assert back.home == ((0.0, 0.0, 0.0) if kept else None)


# --- bad input --------------------------------------------------------------------------------------

def read_or_data_error(path: Path) -> MissionPlan | None:
    """The reader's answer: a plan, or None for `DataError`. Anything else propagates and fails the test."""
    try:
        return read_mission_file(path)
    except DataError as e:
        assert str(path) in str(e)  # the message names the file
        return None


def assert_consistent(path: Path, plan: MissionPlan) -> None:
    """What a reader accepts, the same format writes back and reads again unchanged."""
    again = path.with_name("again" + path.suffix)
    write_mission_file(plan, again)
    assert_same(read_mission_file(again, firmware=plan.firmware), plan)


@pytest.mark.parametrize("suffix", SUFFIXES)
@PROFILE
@given(data=st.binary(max_size=300))
def test_any_bytes_read_as_a_plan_or_data_error(folder: Path, suffix: str, data: bytes) -> None:
    path = folder / f"bytes{suffix}"
    path.write_bytes(data)
    plan = read_or_data_error(path)
    if plan is not None:
        assert_consistent(path, plan)


@pytest.mark.parametrize("suffix", SUFFIXES)
@FEW
@given(plan=mission_plan(), data=st.data())
def test_a_truncated_file_fails_or_is_a_line_prefix(folder: Path, suffix: str, plan: MissionPlan,
                                                   data: st.DataObject) -> None:
    good = write_mission_file(plan, folder / f"whole{suffix}").read_bytes()
    cut = data.draw(st.integers(0, len(good) - 1), label="cut")
    assume(good[:cut].strip() != good.strip())  # cutting trailing whitespace changes nothing
    path = folder / f"cut{suffix}"
    path.write_bytes(good[:cut])
    back = read_or_data_error(path)
    if suffix in JSON_SUFFIXES or back is None:
        assert back is None
        return
    # WPL: no count in the format, so only a cut at the end of a line reads, as exactly those lines
    lines = good[:cut].decode().splitlines(keepends=True)
    assert lines[-1].endswith("\n") or lines[-1].count("\t") == 11  # at most the line end was cut
    whole = read_mission_file(folder / f"whole{suffix}")
    assert_same(back, dataclasses.replace(whole, mission=whole.mission[:len(lines) - 2]))


@pytest.mark.parametrize("suffix", SUFFIXES)
@PROFILE
@given(plan=mission_plan(), data=st.data())
def test_a_corrupted_file_fails_or_reads_consistently(folder: Path, suffix: str, plan: MissionPlan,
                                                     data: st.DataObject) -> None:
    good = bytearray(write_mission_file(plan, folder / f"base{suffix}").read_bytes())
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        at = data.draw(st.integers(0, len(good) - 1), label="at")
        edit = data.draw(st.sampled_from(["replace", "delete", "insert"]), label="edit")
        byte = data.draw(st.sampled_from(b'0123456789-.eE+,:[]{}"\t\n \xff' + bytes(range(1))), label="byte")
        if edit == "replace":
            good[at] = byte
        elif edit == "delete":
            del good[at]
        else:
            good.insert(at, byte)
    path = folder / f"corrupt{suffix}"
    path.write_bytes(bytes(good))
    back = read_or_data_error(path)
    if back is not None:
        assert_consistent(path, back)


# json.dumps writes a float NaN/inf as the non-JSON NaN/Infinity, which Python's reader would take;
# JSON integers have no size limit, so some are beyond any float
json_scalar = (st.none() | st.booleans() | st.integers() | st.sampled_from([10**400, -(10**400)]) | st.floats()
               | st.text(max_size=5))
# scalars half the time: st.recursive alone draws mostly containers
json_value = json_scalar | st.recursive(
    json_scalar,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=6)


def paths_in(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path of a JSON document, the root excluded."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        out.append((*prefix, k))
        out += paths_in(v, (*prefix, k))
    return out


@pytest.mark.parametrize("suffix", JSON_SUFFIXES)
@PROFILE
@given(plan=mission_plan(), data=st.data())
def test_any_json_value_anywhere_fails_or_reads_consistently(folder: Path, suffix: str, plan: MissionPlan,
                                                             data: st.DataObject) -> None:
    """Schema corruption: one value of a valid document replaced by any JSON value (huge integers too)."""
    doc = json.loads(write_mission_file(plan, folder / f"doc{suffix}").read_text())
    where = data.draw(st.sampled_from(paths_in(doc)), label="where")
    node = doc
    for k in where[:-1]:
        node = node[k]
    node[where[-1]] = data.draw(json_value, label="value")
    path = folder / f"schema{suffix}"
    path.write_text(json.dumps(doc))
    back = read_or_data_error(path)
    if back is not None:
        assert_consistent(path, back)


@FEW
@given(plan=mission_plan(), data=st.data())
def test_geojson_fence_params_replaced_fail_or_read_consistently(folder: Path, plan: MissionPlan,
                                                                 data: st.DataObject) -> None:
    """GeoJSON carries fence items in full, so their params (vertex counts, radii) can be broken by hand."""
    assume(plan.fence)
    doc = json.loads(write_mission_file(plan, folder / "fence.geojson").read_text())
    fence = [f for f in doc["features"] if f["properties"].get("role") == "item"
             and f["properties"]["mission_type"] == 1]
    feature = data.draw(st.sampled_from(fence), label="feature")
    feature["properties"]["params"][data.draw(st.integers(0, 6), label="param")] = data.draw(
        st.one_of(st.none(), st.integers(-3, 8), finite), label="value")
    path = folder / "fence-edit.geojson"
    path.write_text(json.dumps(doc))
    back = read_or_data_error(path)
    if back is not None:
        assert_consistent(path, back)


PLAN_DOC = ('{"fileType": "Plan", "version": 1, "mission": {"version": 2, "firmwareType": %s, "items": [],'
            ' "plannedHomePosition": %s}}')
GEOJSON_DOC = ('{"type": "FeatureCollection", "features": [], "missionplanner": {"format": "missionplanner-mission",'
               ' "version": 1, "firmware": "px4", "vehicle": "copter", "cruise_speed": %s}}')
HUGE = "9" * 400  # a valid JSON integer far beyond any float


@pytest.mark.parametrize("suffix,text", [
    *[(s, "[" * 100_000) for s in JSON_SUFFIXES],  # nesting beyond Python's recursion limit
    *[(s, "[" + "9" * 5000 + "]") for s in JSON_SUFFIXES],  # beyond Python's 4300-digit int conversion limit
    (".plan", PLAN_DOC % (f"3, \"cruiseSpeed\": {HUGE}", "[0, 0, 0]")),
    (".plan", PLAN_DOC % (3, f"[{HUGE}, 0, 0]")),
    (".plan", PLAN_DOC % ("1e999", "[0, 0, 0]")),
    (".plan", PLAN_DOC % (3, "[NaN, 0, 0]")),  # not JSON: Python reads it, QGroundControl refuses it
    (".geojson", GEOJSON_DOC % HUGE),
    (".geojson", GEOJSON_DOC % "Infinity"),
    (".geojson", GEOJSON_DOC % "1e999"),  # JSON, but read as inf, which the writer cannot write back
])
def test_json_extremes_give_data_error(folder: Path, suffix: str, text: str) -> None:
    path = folder / f"extreme{suffix}"
    path.write_text(text)
    with pytest.raises(DataError, match=str(path)):
        read_mission_file(path)


# --- through the CLI --------------------------------------------------------------------------------

CORRUPT = {
    ".plan": '{"fileType": "Plan", "version": 1, "mission": {"version": 2, "firmwareType": 3, "items": [',
    ".waypoints": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t48.1\t11.5\t500.0\t1\n1\t0\t3\t16\t0\t0\t0\t0\t48.1\n",
    ".txt": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t48.1\t11.5\t500.0\t1\n2\t0\t3\t16\t0\t0\t0\t0\t48.1\t11.5\t9\t1\n",
}


def run_upload(path: Path, *extra: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        # port 9 (discard): the file is read before any link opens, so nothing is ever sent there
        code = ground_station_main(["upload", str(path), "--connect", "udpout:127.0.0.1:9", *extra])
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("suffix", list(CORRUPT))
def test_upload_of_a_corrupt_file_exits_3_with_the_reason(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"bad{suffix}"
    path.write_text(CORRUPT[suffix])
    code, out, err = run_upload(path)
    assert code == 3
    assert str(path) in err and ("not valid JSON" in err or "line 3" in err)
    assert "Traceback" not in err and out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # nothing written next to it
    code, out, _ = run_upload(path, "--json")
    assert code == 3 and json.loads(out)["exit_code"] == 3 and json.loads(out)["error"] == "DataError"


def test_upload_refuses_geojson_before_reading_it(tmp_path: Path) -> None:
    """GeoJSON is for display and re-reading by the library; `upload` takes .plan/.waypoints (exit 2)."""
    path = tmp_path / "bad.geojson"
    path.write_text('{"type": "FeatureCollection"')
    code, _, err = run_upload(path)
    assert code == 2 and ".plan or .waypoints" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


# --- KML (written only) ---------------------------------------------------------------------------

def _located(plan: MissionPlan) -> list[MissionItem]:
    """The mission items KML places: a NAV command (its x, y are a position), lat/lon set and not both 0."""
    return [it for it in plan.mission if has_location(it.command) and not math.isnan(it.lat)
            and not math.isnan(it.lon) and (it.lon, it.lat) != (0, 0)]


@FEW
@given(plan=mission_plan())
def test_kml_reads_back_with_fastkml_at_full_precision(folder: Path, plan: MissionPlan) -> None:
    """Every located item is a Placemark at exactly its lon, lat, alt (NaN alt as 0), in the altitude mode
    of its frame; the path runs through them in order; home, every fence shape and rally point are there."""
    from fastkml import Folder, kml

    path = write_mission_file(plan, folder / "m.kml")
    doc = kml.KML.from_string(path.read_bytes()).features[0]
    folders = {f.name: list(f.features) for f in doc.features if isinstance(f, Folder)}
    top = {f.name: f for f in doc.features if not isinstance(f, Folder)}
    located = _located(plan)

    def where(it: MissionItem) -> tuple[float, float, float]:
        return (it.lon, it.lat, 0.0 if math.isnan(it.alt) else it.alt)

    marks = folders.get("mission items", [])
    assert [bits(c) for m in marks for c in m.geometry.coords[0]] == [bits(c) for it in located for c in where(it)]
    amsl = (MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_INT)
    assert [m.kml_geometry.altitude_mode.value for m in marks] == [
        "absolute" if it.frame in amsl else "relativeToGround" for it in located]
    line = [where(it) for it in located]
    if located and plan.home is not None:
        line.insert(0, (plan.home[1], plan.home[0], plan.home[2] if located[0].frame in amsl else 0.0))
    if len(line) >= 2:
        assert list(top["path"].geometry.coords) == line
    else:
        assert "path" not in top
    assert ("home" in top) == (plan.home is not None)
    polygons, circles = fence_shapes(plan.fence)
    assert len(folders.get("fence", [])) == len(polygons) + len(circles)
    rally = [(it.lon, it.lat, it.alt) for it in plan.rally]
    assert [m.geometry.coords[0] for m in folders.get("rally points", [])] == rally
