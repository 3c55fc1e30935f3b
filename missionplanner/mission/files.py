"""Mission files: QGroundControl ``.plan``, ``QGC WPL 110`` (``.waypoints``/``.txt``), GeoJSON, and KML
(written only, for viewing).

Every reader returns a `MissionPlan` in canonical form (real items numbered 0, 1, … per mission_type,
home kept apart in ``plan.home``); every writer takes one and writes atomically (temporary file in
the same folder, then rename), so a failed write never leaves a half-written file. Floats are written
with full (``repr``) precision, so reading a written file gives the same items, NaN params included.
A corrupt or schema-violating file raises `DataError` naming the file and the problem; a missing file
or unknown suffix raises `InputError`.

Format facts kept here:

* ``.plan`` (QGroundControl, JSON): fileType "Plan", version 1; mission version 2 with
  ``firmwareType`` (MAV_AUTOPILOT: 3 ArduPilot, 12 PX4), ``vehicleType`` (MAV_TYPE: we write 2
  quadrotor for ``"copter"`` and 22 ``VTOL_FIXEDROTOR`` — the standard quad-plane VTOL — for
  ``"vtol"``; on reading 19–25 are VTOL, anything else counts as copter), ``plannedHomePosition``
  [lat, lon, alt AMSL] ([0, 0, 0] when unknown), items of type SimpleItem with params[7] (null = NaN);
  geoFence version 2 (polygons version 1 from fence-vertex items, circles version 1); rallyPoints
  version 2 (points [lat, lon, alt above home]). The .plan keeps fence and rally geometry only: fence
  items come back in frame 0 with alt 0, rally items in frame 3, polygons before circles; the
  ``current`` flag is not stored (read as 0).
* ``QGC WPL 110``: one tab-separated line per item ``index current frame command p1 p2 p3 p4 x y z
  autocontinue``; line 0 is always home (the format's convention, as ArduPilot's seq 0). For PX4 the
  home line is not uploaded, so line k is wire seq k − 1; for ArduPilot line k is wire seq k. Either
  way line k is canonical item k − 1, so reading does not depend on the firmware. Mission items only
  (the format has no fence or rally). It has no item count either: a file cut at the end of a line
  reads as the shorter mission of its complete lines (a cut anywhere else is a `DataError`).
* JSON (.plan and GeoJSON) is read strictly: ``NaN``/``Infinity`` and numbers beyond the float range
  are a `DataError`, since no writer could write them back (unset params are null).
* GeoJSON: a FeatureCollection with a 3-D LineString of the mission path ([lon, lat, alt] in the
  items' altitude frame), a home Point, one Feature per item (Point geometry for items with a
  location, null for others such as DO_CHANGE_SPEED) whose properties carry seq, command, frame,
  params, current, autocontinue and mission_type, and Polygon features of the fence for display.
  Plan-wide values live in the foreign member ``"missionplanner"``; only such files can be read back.
* KML (through fastkml): the path LineString, a Placemark per located item, home, fence polygons and
  rally points (`kml_from_plan`); written only, for Google Earth and GIS tools.
"""

from __future__ import annotations

import builtins
import json
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, overload

from missionplanner.errors import DataError, InputError
from missionplanner.fileio import write_atomic
from missionplanner.mission.items import FIRMWARES, MAV_CMD, MAV_FRAME, MISSION_TYPE, MissionItem, MissionPlan

__all__ = [
    "MISSION_SUFFIXES",
    "export_mission",
    "read_geojson_file",
    "read_mission_file",
    "read_plan_file",
    "read_waypoints_file",
    "READABLE_SUFFIXES",
    "kml_from_plan",
    "write_geojson_file",
    "write_kml_file",
    "write_mission_file",
    "write_plan_file",
    "write_waypoints_file",
]

PathLike = str | os.PathLike[str]

#: MAV_AUTOPILOT value per firmware, as the .plan stores it.
FIRMWARE_TYPE = {"ardupilot": 3, "px4": 12}
#: MAV_TYPE value per vehicle kind: 2 quadrotor, 22 VTOL_FIXEDROTOR (standard VTOL / quad-plane).
VEHICLE_TYPE = {"copter": 2, "vtol": 22}
_VTOL_TYPES = range(19, 26)
#: QGroundControl's AltMode per MAV_FRAME (Relative 1, Absolute 2, TerrainFrame 4).
_ALTITUDE_MODE = {0: 2, 5: 2, 3: 1, 6: 1, 10: 4, 11: 4}
_POLYGON_CMDS = (MAV_CMD.NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV_CMD.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
_CIRCLE_CMDS = (MAV_CMD.NAV_FENCE_CIRCLE_INCLUSION, MAV_CMD.NAV_FENCE_CIRCLE_EXCLUSION)
WPL_HEADER = "QGC WPL 110"
GEOJSON_FORMAT = "missionplanner-mission"
GEOJSON_VERSION = 1


# --- shared helpers ---------------------------------------------------------------------------

def has_location(command: int) -> bool:
    """Whether a MAV_CMD's x, y, z are a position (NAV commands 16–95, fence and rally 5000–5199)."""
    return 16 <= int(command) <= 95 or 5000 <= int(command) < 5200


def _num(value: float) -> float | None:
    """A float for JSON: NaN becomes null."""
    value = float(value)
    return None if math.isnan(value) else value


def _write_atomic(path: PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically; a mission file never creates folders on its own."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {path}: folder {folder} does not exist")
    return write_atomic(path, text)


def _read_text(path: PathLike) -> str:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"mission file {path} does not exist (or is not a file)")
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as e:
        raise DataError(f"{path}: not a text file ({e})") from None


def _not_json(name: str) -> Any:
    # Python's json reads NaN and Infinity, JSON (and QGroundControl) does not; the writers never write them
    raise ValueError(f"{name} is not a JSON value (an unset param is null)")


def _read_json(path: PathLike) -> Any:
    text = _read_text(path)
    try:
        return json.loads(text, parse_constant=_not_json)
    except ValueError as e:  # JSONDecodeError, or an integer beyond Python's 4300-digit conversion limit
        raise DataError(f"{path}: not valid JSON: {e}") from None
    except RecursionError:
        raise DataError(f"{path}: not a mission file: JSON nested deeper than Python can read") from None


def _dump_json(obj: Any, path: PathLike) -> str:
    # allow_nan=False: a NaN outside the params (where null stands for it) would make a file that
    # strict JSON readers, QGroundControl included, refuse.
    try:
        return json.dumps(obj, indent=2, allow_nan=False) + "\n"
    except ValueError as e:
        raise DataError(f"{path}: cannot write the plan: a value is NaN or infinite ({e})") from None


class _Schema:
    """Small checks that turn a schema violation into a `DataError` naming the file and the key path."""

    def __init__(self, path: PathLike) -> None:
        self.path = Path(path)

    def fail(self, where: str, problem: str) -> DataError:
        return DataError(f"{self.path}: {where}: {problem}")

    def obj(self, value: Any, where: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a JSON object, got {type(value).__name__}")
        return value

    def key(self, d: dict[str, Any], key: str, where: str, check: Callable[[Any, str], Any]) -> Any:
        if key not in d:
            raise self.fail(where, f"missing key {key!r}")
        return check(d[key], f"{where}.{key}")

    def list(self, value: Any, where: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(where, f"expected a list, got {type(value).__name__}")
        return value

    def int(self, value: Any, where: str) -> int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value  # JSON integers are exact however long; float() of a 400-digit one overflows
        if not isinstance(value, float) or not math.isfinite(value) or value != int(value):
            raise self.fail(where, f"expected an integer, got {value!r}")
        return int(value)

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, f"expected a number, got {value!r}")
        try:
            number = float(value)
        except OverflowError:  # a JSON integer beyond the float range
            raise self.fail(where, f"number {str(value)[:20]}… is out of range") from None
        if not math.isfinite(number):  # 1e999 reads as inf, which no JSON writer can write back
            raise self.fail(where, f"number {value!r} is out of range")
        return number

    def number_or_null(self, value: Any, where: str) -> float:
        return math.nan if value is None else self.number(value, where)

    def bool(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, f"expected true or false, got {value!r}")
        return value

    def equal(self, want: Any) -> Callable[[Any, str], Any]:
        def check(value: Any, where: str) -> Any:
            if value != want or isinstance(value, bool) != isinstance(want, bool):
                raise self.fail(where, f"expected {want!r}, got {value!r}")
            return value
        return check

    # builtins.int: the method `int` above shadows the type in this class's namespace
    def params(self, value: Any, where: str, n: builtins.int = 7) -> tuple[float, ...]:
        values = self.list(value, where)
        if len(values) != n:
            raise self.fail(where, f"expected {n} params, got {len(values)}")
        return tuple(self.number_or_null(v, f"{where}[{i}]") for i, v in enumerate(values))

    @overload
    def point(self, value: Any, where: str, n: Literal[2]) -> tuple[float, float]: ...

    @overload
    def point(self, value: Any, where: str, n: Literal[3]) -> tuple[float, float, float]: ...

    def point(self, value: Any, where: str, n: builtins.int) -> tuple[float, ...]:
        values = self.list(value, where)
        if len(values) != n:
            raise self.fail(where, f"expected {n} numbers, got {len(values)}")
        return tuple(self.number(v, f"{where}[{i}]") for i, v in enumerate(values))


def _home_or_none(home: tuple[float, ...]) -> tuple[float, float, float] | None:
    """[0, 0, 0] is how both formats say "no home"."""
    return None if all(h == 0 for h in home) else (float(home[0]), float(home[1]), float(home[2]))


def _check_firmware(firmware: str | None, default: str) -> str:
    firmware = default if firmware is None else firmware
    if firmware not in FIRMWARES:
        raise InputError(f"firmware {firmware!r} is not one of {', '.join(FIRMWARES)}")
    return firmware


def fence_shapes(items: list[MissionItem]) -> tuple[list[tuple[bool, list[tuple[float, float]]]],
                                                      list[tuple[bool, tuple[float, float], float]]]:
    """Split fence items into polygons ``(inclusion, [(lat, lon), …])`` and circles
    ``(inclusion, (lat, lon), radius)``; a broken vertex group raises `DataError`."""
    polygons: list[tuple[bool, list[tuple[float, float]]]] = []
    circles: list[tuple[bool, tuple[float, float], float]] = []
    for j, it in enumerate(items):
        # a vertex or centre without a position cannot be drawn, flown or written back (GeoJSON
        # coordinates and strict JSON have no NaN)
        if not (math.isfinite(it.lat) and math.isfinite(it.lon)):
            raise DataError(f"fence item {j}: latitude/longitude (param5/param6) must be numbers, "
                            f"got {it.lat}, {it.lon}")
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in _POLYGON_CMDS:
            n = it.params[0]
            if math.isnan(n) or n != int(n) or n < 3:
                raise DataError(f"fence item {k}: polygon vertex count (param1) must be an integer ≥ 3, "
                                f"got {n}")
            group = items[k:k + int(n)]
            if len(group) < n or any(g.command != it.command or g.params[0] != n for g in group):
                raise DataError(f"fence item {k}: polygon of {int(n)} vertices is incomplete or mixed "
                                f"with other items (items {k}–{k + int(n) - 1})")
            polygons.append((it.command == MAV_CMD.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                             [(g.lat, g.lon) for g in group]))
            k += int(n)
        elif it.command in _CIRCLE_CMDS:
            if not (math.isfinite(it.params[0]) and it.params[0] > 0):
                raise DataError(f"fence item {k}: circle radius (param1) must be a positive number of metres, "
                                f"got {it.params[0]}")
            circles.append((it.command == MAV_CMD.NAV_FENCE_CIRCLE_INCLUSION, (it.lat, it.lon), it.params[0]))
            k += 1
        else:
            raise DataError(f"fence item {k}: command {it.command} is not a fence polygon vertex or circle")
    return polygons, circles


def fence_items(polygons: list[tuple[bool, list[tuple[float, float]]]],
                circles: list[tuple[bool, tuple[float, float], float]] | None = None) -> list[MissionItem]:
    """Fence items (mission_type 1, frame 0) for polygons ``(inclusion, [(lat, lon), …])`` and circles
    ``(inclusion, (lat, lon), radius m)``: each polygon vertex carries the vertex count in param1."""
    out: list[MissionItem] = []
    for inclusion, points in polygons:
        cmd = _POLYGON_CMDS[0] if inclusion else _POLYGON_CMDS[1]
        for lat, lon in points:
            out.append(MissionItem(seq=len(out), command=cmd, frame=MAV_FRAME.GLOBAL,
                                   params=(len(points), 0, 0, 0, lat, lon, 0), mission_type=MISSION_TYPE.FENCE))
    for inclusion, (lat, lon), radius in circles or ():
        cmd = _CIRCLE_CMDS[0] if inclusion else _CIRCLE_CMDS[1]
        out.append(MissionItem(seq=len(out), command=cmd, frame=MAV_FRAME.GLOBAL,
                               params=(radius, 0, 0, 0, lat, lon, 0), mission_type=MISSION_TYPE.FENCE))
    return out


def rally_items(points: list[tuple[float, float, float]]) -> list[MissionItem]:
    """Rally items (mission_type 2, frame 3: altitude above home) at ``(lat, lon, alt)``."""
    return [MissionItem(seq=k, command=MAV_CMD.NAV_RALLY_POINT, frame=MAV_FRAME.GLOBAL_RELATIVE_ALT,
                        params=(0, 0, 0, 0, lat, lon, alt), mission_type=MISSION_TYPE.RALLY)
            for k, (lat, lon, alt) in enumerate(points)]


# --- QGroundControl .plan -----------------------------------------------------------------------

def _global_altitude_mode(items: list[MissionItem]) -> int:
    """QGroundControl's plan-wide AltMode: the items' common mode, else 0 (mixed)."""
    modes = {_ALTITUDE_MODE.get(int(it.frame), 1) for it in items if has_location(it.command)}
    return modes.pop() if len(modes) == 1 else (1 if not modes else 0)


def plan_to_json(plan: MissionPlan, *, ground_station: str = "missionplanner") -> dict[str, Any]:
    """The .plan document of ``plan`` as a JSON-ready dict."""
    items = []
    for k, it in enumerate(plan.mission):
        d: dict[str, Any] = {"type": "SimpleItem", "command": int(it.command), "frame": int(it.frame),
                             "params": [_num(p) for p in it.params], "autoContinue": bool(it.autocontinue),
                             "doJumpId": k + 1}
        if has_location(it.command):
            d["AltitudeMode"] = _ALTITUDE_MODE.get(int(it.frame), 1)
            d["Altitude"] = _num(it.alt)
            d["AMSLAltAboveTerrain"] = None
        items.append(d)
    polygons, circles = fence_shapes(plan.fence)
    home = plan.home if plan.home is not None else (0.0, 0.0, 0.0)
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": ground_station,
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_TYPE[plan.firmware],
            "vehicleType": VEHICLE_TYPE[plan.vehicle],
            "cruiseSpeed": float(plan.cruise_speed),
            "hoverSpeed": float(plan.hover_speed),
            "globalPlanAltitudeMode": _global_altitude_mode(plan.mission),
            "plannedHomePosition": [float(h) for h in home],
            "items": items,
        },
        "geoFence": {
            "version": 2,
            "polygons": [{"inclusion": inc, "polygon": [[lat, lon] for lat, lon in pts], "version": 1}
                         for inc, pts in polygons],
            "circles": [{"inclusion": inc, "circle": {"center": [c[0], c[1]], "radius": r}, "version": 1}
                        for inc, c, r in circles],
        },
        "rallyPoints": {"version": 2, "points": [[it.lat, it.lon, it.alt] for it in plan.rally]},
    }


def write_plan_file(plan: MissionPlan, path: PathLike) -> Path:
    """Write ``plan`` as a QGroundControl ``.plan`` file; returns the path."""
    try:
        doc = plan_to_json(plan)
    except DataError as e:
        raise DataError(f"{path}: cannot write the plan: {e}") from None
    return _write_atomic(path, _dump_json(doc, path))


def plan_from_json(doc: Any, *, path: PathLike = "<plan>") -> MissionPlan:
    """Parse a .plan document (already decoded JSON); schema violations raise `DataError`."""
    s = _Schema(path)
    doc = s.obj(doc, "top level")
    s.key(doc, "fileType", "top level", s.equal("Plan"))
    s.key(doc, "version", "top level", s.equal(1))
    mission = s.key(doc, "mission", "top level", s.obj)
    s.key(mission, "version", "mission", s.equal(2))
    firmware_type = s.key(mission, "firmwareType", "mission", s.int)
    vehicle_type = s.int(mission.get("vehicleType", 2), "mission.vehicleType")
    cruise = s.number(mission.get("cruiseSpeed", 15.0), "mission.cruiseSpeed")
    hover = s.number(mission.get("hoverSpeed", 5.0), "mission.hoverSpeed")
    home = s.key(mission, "plannedHomePosition", "mission", lambda v, w: s.point(v, w, 3))
    raw_items = s.key(mission, "items", "mission", s.list)
    items: list[MissionItem] = []
    for k, raw in enumerate(raw_items):
        where = f"mission.items[{k}]"
        raw = s.obj(raw, where)
        kind = s.key(raw, "type", where, lambda v, w: v)
        if kind == "ComplexItem":
            raise s.fail(where, f"complex item {raw.get('complexItemType', '?')!r} is not supported; "
                                "convert it to simple items in QGroundControl first")
        s.equal("SimpleItem")(kind, f"{where}.type")
        params = s.key(raw, "params", where, s.params)
        items.append(MissionItem(seq=k, command=s.key(raw, "command", where, s.int),
                                 frame=s.key(raw, "frame", where, s.int), params=params,
                                 autocontinue=int(s.key(raw, "autoContinue", where, s.bool)),
                                 mission_type=MISSION_TYPE.MISSION))
    polygons: list[tuple[bool, list[tuple[float, float]]]] = []
    circles: list[tuple[bool, tuple[float, float], float]] = []
    if "geoFence" in doc:
        fence = s.obj(doc["geoFence"], "geoFence")
        s.key(fence, "version", "geoFence", s.equal(2))
        for k, raw in enumerate(s.key(fence, "polygons", "geoFence", s.list)):
            where = f"geoFence.polygons[{k}]"
            raw = s.obj(raw, where)
            pts = s.key(raw, "polygon", where, s.list)
            if len(pts) < 3:
                raise s.fail(where, f"a polygon needs at least 3 points, got {len(pts)}")
            polygons.append((s.key(raw, "inclusion", where, s.bool),
                             [s.point(p, f"{where}.polygon[{i}]", 2) for i, p in enumerate(pts)]))
        for k, raw in enumerate(s.key(fence, "circles", "geoFence", s.list)):
            where = f"geoFence.circles[{k}]"
            raw = s.obj(raw, where)
            circle = s.key(raw, "circle", where, s.obj)
            centre = s.key(circle, "center", f"{where}.circle", lambda v, w: s.point(v, w, 2))
            radius = s.key(circle, "radius", f"{where}.circle", s.number)
            circles.append((s.key(raw, "inclusion", where, s.bool), centre, radius))
    rally: list[tuple[float, float, float]] = []
    if "rallyPoints" in doc:
        rp = s.obj(doc["rallyPoints"], "rallyPoints")
        s.key(rp, "version", "rallyPoints", s.equal(2))
        rally = [s.point(p, f"rallyPoints.points[{i}]", 3)
                 for i, p in enumerate(s.key(rp, "points", "rallyPoints", s.list))]
    return MissionPlan(mission=items, fence=fence_items(polygons, circles), rally=rally_items(rally),
                       home=_home_or_none(home), firmware="ardupilot" if firmware_type == 3 else "px4",
                       vehicle="vtol" if vehicle_type in _VTOL_TYPES else "copter",
                       cruise_speed=cruise, hover_speed=hover)


def read_plan_file(path: PathLike) -> MissionPlan:
    """Read a QGroundControl ``.plan`` file (SimpleItems only)."""
    return plan_from_json(_read_json(path), path=path)


# --- QGC WPL 110 ----------------------------------------------------------------------------------

def _wpl_row(index: int, current: int, frame: int, command: int, params: tuple[float, ...],
             autocontinue: int) -> str:
    # repr keeps every bit of a float (pymavlink's mavwp keeps 6 decimals, ~0.1 m); "nan" reads back.
    cols = [str(index), str(int(current)), str(int(frame)), str(int(command))]
    cols += [repr(float(p)) for p in params] + [str(int(autocontinue))]
    return "\t".join(cols)


def waypoints_text(plan: MissionPlan) -> str:
    """The ``QGC WPL 110`` text of ``plan``'s mission items, home on line 0."""
    lat, lon, alt = plan.home if plan.home is not None else (0.0, 0.0, 0.0)
    rows = [WPL_HEADER, _wpl_row(0, 1, MAV_FRAME.GLOBAL, MAV_CMD.NAV_WAYPOINT, (0, 0, 0, 0, lat, lon, alt), 1)]
    rows += [_wpl_row(k + 1, it.current, it.frame, it.command, it.params, it.autocontinue)
             for k, it in enumerate(plan.mission)]
    return "\n".join(rows) + "\n"


def write_waypoints_file(plan: MissionPlan, path: PathLike) -> Path:
    """Write ``plan``'s mission as ``QGC WPL 110`` (home on line 0, full float precision).

    The format holds mission items only: write fence and rally to a ``.plan`` or GeoJSON file.
    """
    return _write_atomic(path, waypoints_text(plan))


_WPL_HEADER_RE = re.compile(r"^QGC\s+WPL\s+(\S+)$")


def _wpl_integer(text: str) -> int | float:
    """An integer column: exact as an int (float() rounds beyond 2**53), else a float such as "16.0"."""
    try:
        return int(text)
    except ValueError:
        return float(text)


def waypoints_from_text(text: str, *, path: PathLike = "<waypoints>", firmware: str | None = None,
                        vehicle: str = "copter") -> MissionPlan:
    """Parse ``QGC WPL 110`` text; any whitespace separates columns, blank lines are skipped."""
    firmware = _check_firmware(firmware, "ardupilot")
    lines = [(n + 1, line.strip()) for n, line in enumerate(text.splitlines()) if line.strip()]
    if not lines:
        raise DataError(f"{path}: empty file, expected the header {WPL_HEADER!r}")
    m = _WPL_HEADER_RE.match(lines[0][1])
    if m is None or m.group(1) != "110":
        raise DataError(f"{path}: line {lines[0][0]}: expected the header {WPL_HEADER!r}, "
                        f"got {lines[0][1][:40]!r}")
    if len(lines) < 2:
        raise DataError(f"{path}: no home line (line 0 of a QGC WPL file is always home)")
    home: tuple[float, ...] = (0.0, 0.0, 0.0)
    items: list[MissionItem] = []
    for k, (lineno, line) in enumerate(lines[1:]):
        cols = line.split()
        if len(cols) != 12:
            raise DataError(f"{path}: line {lineno}: expected 12 columns (index, current, frame, command, "
                            f"param1–4, x, y, z, autocontinue), got {len(cols)}")
        try:
            ints = [_wpl_integer(cols[i]) for i in (0, 1, 2, 3, 11)]
            p1, p2, p3, p4, x, y, z = (float(c) for c in cols[4:11])
            params = (p1, p2, p3, p4, x, y, z)
        except ValueError as e:
            raise DataError(f"{path}: line {lineno}: not a number ({e})") from None
        if any(not isinstance(v, int) and (not math.isfinite(v) or v != int(v)) for v in ints):
            raise DataError(f"{path}: line {lineno}: index, current, frame, command and autocontinue "
                            f"must be integers, got {[cols[i] for i in (0, 1, 2, 3, 11)]}")
        index, current, frame, command, autocontinue = (int(v) for v in ints)
        if index != k:
            raise DataError(f"{path}: line {lineno}: index {index} out of order, expected {k}")
        if k == 0:
            home = params[4:7]
        else:
            items.append(MissionItem(seq=k - 1, command=command, params=params, frame=frame,
                                     current=current, autocontinue=autocontinue))
    return MissionPlan(mission=items, home=_home_or_none(home), firmware=firmware, vehicle=vehicle)


def read_waypoints_file(path: PathLike, *, firmware: str | None = None) -> MissionPlan:
    """Read a ``QGC WPL 110`` file; line 0 becomes ``plan.home`` and line k item k − 1.

    Parameters
    ----------
    path
        The ``.waypoints`` / ``.txt`` file.
    firmware
        ``"ardupilot"`` (default: the format's home-at-0 convention is ArduPilot's) or ``"px4"``;
        it only decides how `MissionPlan.wire_items` numbers the upload.
    """
    return waypoints_from_text(_read_text(path), path=path, firmware=firmware)


# --- GeoJSON ---------------------------------------------------------------------------------------

def _position(it: MissionItem) -> list[float] | None:
    if not has_location(it.command) or math.isnan(it.lat) or math.isnan(it.lon):
        return None
    return [it.lon, it.lat, 0.0 if math.isnan(it.alt) else it.alt]


def geojson_from_plan(plan: MissionPlan) -> dict[str, Any]:
    """The GeoJSON FeatureCollection of ``plan`` as a JSON-ready dict."""
    features: list[dict[str, Any]] = []
    located = [it for it in plan.mission if (p := _position(it)) is not None and (p[0], p[1]) != (0, 0)]
    path = [_position(it) for it in located]
    if path and plan.home is not None:
        # the flight starts on the ground at home: show the vertical take-off leg too
        ground = plan.home[2] if located[0].frame in (MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_INT) else 0.0
        path.insert(0, [plan.home[1], plan.home[0], ground])
    if len(path) >= 2:
        features.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": path},
                         "properties": {"role": "path"}})
    if plan.home is not None:
        features.append({"type": "Feature", "properties": {"role": "home", "frame": int(MAV_FRAME.GLOBAL)},
                         "geometry": {"type": "Point",
                                      "coordinates": [plan.home[1], plan.home[0], plan.home[2]]}})
    for mtype in MISSION_TYPE:
        for k, it in enumerate(plan.items(mtype)):
            pos = _position(it)
            features.append({
                "type": "Feature",
                "geometry": None if pos is None else {"type": "Point", "coordinates": pos},
                "properties": {"role": "item", "mission_type": int(mtype), "seq": k, "command": int(it.command),
                               "frame": int(it.frame), "params": [_num(p) for p in it.params],
                               "current": int(it.current), "autocontinue": int(it.autocontinue)}})
    polygons, circles = fence_shapes(plan.fence)
    for inclusion, pts in polygons:
        ring = [[lon, lat] for lat, lon in pts]
        features.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]},
                         "properties": {"role": "fence", "inclusion": inclusion}})
    return {
        "type": "FeatureCollection",
        "missionplanner": {"format": GEOJSON_FORMAT, "version": GEOJSON_VERSION, "firmware": plan.firmware,
                           "vehicle": plan.vehicle, "cruise_speed": float(plan.cruise_speed),
                           "hover_speed": float(plan.hover_speed),
                           "home": None if plan.home is None else [float(h) for h in plan.home]},
        "features": features,
    }


def write_geojson_file(plan: MissionPlan, path: PathLike) -> Path:
    """Write ``plan`` as GeoJSON (path LineString, home and item Points, fence Polygons)."""
    try:
        doc = geojson_from_plan(plan)
    except DataError as e:
        raise DataError(f"{path}: cannot write the plan: {e}") from None
    return _write_atomic(path, _dump_json(doc, path))


def plan_from_geojson(doc: Any, *, path: PathLike = "<geojson>") -> MissionPlan:
    """Parse a GeoJSON document written by `write_geojson_file`."""
    s = _Schema(path)
    doc = s.obj(doc, "top level")
    s.key(doc, "type", "top level", s.equal("FeatureCollection"))
    if "missionplanner" not in doc:
        raise s.fail("top level", "no 'missionplanner' member: only GeoJSON missions written by "
                                  "missionplanner can be read back (use a .plan or .waypoints file)")
    meta = s.obj(doc["missionplanner"], "missionplanner")
    s.key(meta, "format", "missionplanner", s.equal(GEOJSON_FORMAT))
    s.key(meta, "version", "missionplanner", s.equal(GEOJSON_VERSION))
    firmware = s.key(meta, "firmware", "missionplanner", lambda v, w: v)
    vehicle = s.key(meta, "vehicle", "missionplanner", lambda v, w: v)
    if firmware not in FIRMWARES:
        raise s.fail("missionplanner.firmware", f"expected one of {FIRMWARES}, got {firmware!r}")
    if vehicle not in VEHICLE_TYPE:
        raise s.fail("missionplanner.vehicle", f"expected one of {tuple(VEHICLE_TYPE)}, got {vehicle!r}")
    home_raw = meta.get("home")
    home = None if home_raw is None else s.point(home_raw, "missionplanner.home", 3)
    by_type: dict[int, dict[int, MissionItem]] = {int(t): {} for t in MISSION_TYPE}
    for k, feat in enumerate(s.key(doc, "features", "top level", s.list)):
        where = f"features[{k}]"
        feat = s.obj(feat, where)
        props = s.key(feat, "properties", where, s.obj)
        if props.get("role") != "item":
            continue
        w = f"{where}.properties"
        mtype = s.key(props, "mission_type", w, s.int)
        seq = s.key(props, "seq", w, s.int)
        if mtype not in by_type:
            raise s.fail(f"{w}.mission_type", f"expected 0, 1 or 2, got {mtype}")
        if seq in by_type[mtype]:
            raise s.fail(f"{w}.seq", f"item {seq} of mission_type {mtype} appears twice")
        by_type[mtype][seq] = MissionItem(
            seq=seq, command=s.key(props, "command", w, s.int), frame=s.key(props, "frame", w, s.int),
            params=s.key(props, "params", w, s.params), current=s.key(props, "current", w, s.int),
            autocontinue=s.key(props, "autocontinue", w, s.int), mission_type=mtype)
    lists: dict[int, list[MissionItem]] = {}
    for mtype, items in by_type.items():
        if sorted(items) != list(range(len(items))):
            raise s.fail("features", f"items of mission_type {mtype} are not numbered 0…{len(items) - 1}")
        lists[mtype] = [items[i] for i in range(len(items))]
    try:  # the same fence check as on writing, so that what reads also writes back
        fence_shapes(lists[1])
    except DataError as e:
        raise s.fail("features", str(e)) from None
    return MissionPlan(mission=lists[0], fence=lists[1], rally=lists[2],
                       home=None if home is None else (home[0], home[1], home[2]), firmware=firmware,
                       vehicle=vehicle, cruise_speed=s.number(meta.get("cruise_speed", 14.0), "cruise_speed"),
                       hover_speed=s.number(meta.get("hover_speed", 5.0), "hover_speed"))


def read_geojson_file(path: PathLike) -> MissionPlan:
    """Read a GeoJSON mission written by `write_geojson_file`."""
    return plan_from_geojson(_read_json(path), path=path)


# --- KML -------------------------------------------------------------------------------------------

#: KML altitude mode per MAV_FRAME of the located items. KML has no "relative to home": relative
#: frames become relativeToGround, which is the same over flat ground at the height of home (a
#: viewer shows the path that far above the terrain under each point).
_KML_ALTITUDE = {0: "absolute", 5: "absolute", 3: "relativeToGround", 6: "relativeToGround",
                 10: "relativeToGround", 11: "relativeToGround"}
#: vertices of the polygon that stands for a fence circle (KML has no circle)
_KML_CIRCLE_VERTICES = 36


def _kml_mode(frame: int) -> Any:
    from fastkml.enums import AltitudeMode

    return AltitudeMode(_KML_ALTITUDE.get(int(frame), "relativeToGround"))


def _command_name(command: int) -> str:
    try:
        return MAV_CMD(int(command)).name
    except ValueError:
        return f"MAV_CMD {int(command)}"


def _circle_ring(lat: float, lon: float, radius: float) -> list[tuple[float, float]]:
    """A fence circle as a closed ring of (lon, lat), on a sphere (metres to degrees at ``lat``)."""
    dlat = radius / 111_320.0
    dlon = radius / (111_320.0 * max(math.cos(math.radians(lat)), 1e-6))
    ring = [(lon + dlon * math.cos(a), lat + dlat * math.sin(a))
            for a in (2 * math.pi * k / _KML_CIRCLE_VERTICES for k in range(_KML_CIRCLE_VERTICES))]
    return [*ring, ring[0]]


def kml_from_plan(plan: MissionPlan) -> str:
    """The mission as a KML document (for Google Earth and GIS tools), through fastkml.

    The document holds the flight path as a 3-D LineString (from home on the ground, as the GeoJSON
    file draws it), one Placemark per located mission item (``"<seq> <command>"``, a Point at the
    item's lat, lon and altitude), home, and, when the plan has them, the fence (inclusion and exclusion
    polygons; circles as polygons of 36 vertices) and the rally points. Altitudes keep the items' frame:
    ``absolute`` for AMSL frames (0, 5), ``relativeToGround`` for relative and terrain frames (3, 6,
    10, 11) — relative to home in the mission, which a viewer draws over the terrain. KML is written
    only; nothing reads it back into a plan.

    Examples
    --------
    >>> from fastkml import kml
    >>> from missionplanner.mission.items import MAV_CMD, MissionItem, MissionPlan
    >>> nan = float("nan")
    >>> plan = MissionPlan(mission=[
    ...     MissionItem(seq=0, command=MAV_CMD.NAV_TAKEOFF, params=(0, 0, 0, nan, 60.1701, 24.9402, 60)),
    ...     MissionItem(seq=1, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, nan, 60.1718, 24.9438, 60)),
    ...     MissionItem(seq=2, command=MAV_CMD.NAV_LAND, params=(0, 0, 0, nan, 60.1718, 24.9438, 0))],
    ...     home=(60.1701, 24.9402, 12.0))
    >>> doc = kml.KML.from_string(kml_from_plan(plan).encode())
    >>> path = next(p for p in doc.features[0].features if p.name == "path")
    >>> path.kml_geometry.altitude_mode.value, [c[2] for c in path.geometry.coords]
    ('relativeToGround', [0.0, 60.0, 60.0, 0.0])
    """
    from fastkml import Document, Folder, Placemark, kml
    from fastkml.data import Data, ExtendedData
    from fastkml.enums import AltitudeMode
    from fastkml.geometry import LineString, Point, Polygon
    from pygeoif import geometry as geo

    def placemark(name: str, geometry: Any, *, description: str | None = None,
                  data: dict[str, Any] | None = None) -> Any:
        extended = None if not data else ExtendedData(
            elements=[Data(name=k, value=str(v)) for k, v in data.items()])
        return Placemark(name=name, description=description, kml_geometry=geometry, extended_data=extended)

    features: list[Any] = []
    located = [it for it in plan.mission if (p := _position(it)) is not None and (p[0], p[1]) != (0, 0)]
    if located:
        mode = _kml_mode(located[0].frame)
        coords: list[tuple[float, float, float]] = [(p[0], p[1], p[2]) for it in located
                                                    if (p := _position(it)) is not None]
        if plan.home is not None:
            ground = plan.home[2] if mode == AltitudeMode.absolute else 0.0
            coords.insert(0, (plan.home[1], plan.home[0], ground))
        if len(coords) >= 2:
            features.append(placemark("path", LineString(geometry=geo.LineString(coords), altitude_mode=mode),
                                      description=f"{plan.firmware} {plan.vehicle} mission, "
                                                  f"{len(plan.mission)} items"))
    items = []
    for it in plan.mission:
        pos = _position(it)
        if pos is None or (pos[0], pos[1]) == (0, 0):
            continue
        items.append(placemark(f"{it.seq} {_command_name(it.command)}",
                               Point(geometry=geo.Point(*pos), altitude_mode=_kml_mode(it.frame)),
                               data={"seq": it.seq, "command": int(it.command), "frame": int(it.frame)}))
    if items:
        features.append(Folder(name="mission items", features=items))
    if plan.home is not None:
        features.append(placemark("home", Point(geometry=geo.Point(plan.home[1], plan.home[0], plan.home[2]),
                                                altitude_mode=AltitudeMode.absolute),
                                  description="home, altitude above mean sea level"))
    polygons, circles = fence_shapes(plan.fence)
    fence = []
    for inclusion, pts in polygons:
        ring = [(lon, lat) for lat, lon in pts]
        fence.append(placemark("inclusion" if inclusion else "exclusion",
                               Polygon(geometry=geo.Polygon([*ring, ring[0]]),
                                       altitude_mode=AltitudeMode.clamp_to_ground)))
    for inclusion, (lat, lon), radius in circles:
        fence.append(placemark(f"{'inclusion' if inclusion else 'exclusion'} circle {radius:g} m",
                               Polygon(geometry=geo.Polygon(_circle_ring(lat, lon, radius)),
                                       altitude_mode=AltitudeMode.clamp_to_ground),
                               data={"radius_m": radius, "lat": lat, "lon": lon}))
    if fence:
        features.append(Folder(name="fence", features=fence))
    rally = [placemark(f"rally {it.seq}", Point(geometry=geo.Point(it.lon, it.lat, 0.0 if math.isnan(it.alt)
                                                                   else it.alt),
                                                  altitude_mode=_kml_mode(it.frame)))
             for it in plan.rally if not (math.isnan(it.lat) or math.isnan(it.lon))]
    if rally:
        features.append(Folder(name="rally points", features=rally))
    document = Document(name="mission", features=features)
    return kml.KML(features=[document]).to_string(prettyprint=True)


def write_kml_file(plan: MissionPlan, path: PathLike) -> Path:
    """Write ``plan`` as KML (`kml_from_plan`); export only."""
    try:
        text = kml_from_plan(plan)
    except DataError as e:
        raise DataError(f"{path}: cannot write the plan: {e}") from None
    return _write_atomic(path, text)


# --- dispatch --------------------------------------------------------------------------------------

_READERS: dict[str, Callable[..., MissionPlan]] = {
    ".plan": lambda p, fw: read_plan_file(p),
    ".waypoints": lambda p, fw: read_waypoints_file(p, firmware=fw),
    ".txt": lambda p, fw: read_waypoints_file(p, firmware=fw),
    ".geojson": lambda p, fw: read_geojson_file(p),
}
_WRITERS: dict[str, Callable[[MissionPlan, PathLike], Path]] = {
    ".plan": write_plan_file,
    ".waypoints": write_waypoints_file,
    ".txt": write_waypoints_file,
    ".geojson": write_geojson_file,
    ".kml": write_kml_file,
}
MISSION_SUFFIXES = tuple(_WRITERS)
#: the suffixes that also read back (KML is written only)
READABLE_SUFFIXES = tuple(_READERS)


def _suffix(path: PathLike) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in _WRITERS:
        raise InputError(f"{path}: unknown mission file type {suffix or '(none)'!r}; "
                         f"use one of {', '.join(MISSION_SUFFIXES)}")
    return suffix


def read_mission_file(path: PathLike, *, firmware: str | None = None) -> MissionPlan:
    """Read a ``.plan``, ``.waypoints``/``.txt`` or ``.geojson`` mission, chosen by suffix (``.kml`` is
    written only: `InputError`).

    ``firmware`` (``"ardupilot"`` or ``"px4"``), when given, overrides what the file says (a WPL file
    says nothing; its default is ArduPilot).
    """
    suffix = _suffix(path)
    if suffix not in _READERS:
        raise InputError(f"{path}: a {suffix} file is written for viewing only and cannot be read back as a "
                         f"mission; use one of {', '.join(READABLE_SUFFIXES)}")
    fw = None if firmware is None else _check_firmware(firmware, "ardupilot")
    plan = _READERS[suffix](path, fw)
    if fw is not None:
        plan.firmware = fw
    return plan


def write_mission_file(plan: MissionPlan, path: PathLike) -> Path:
    """Write ``plan`` as ``.plan``, ``.waypoints``/``.txt``, ``.geojson`` or ``.kml``, chosen by suffix.

    Examples
    --------
    A take-off, a waypoint and a landing, written in each format and read back unchanged (NaN params
    included):

    >>> import pathlib, tempfile
    >>> from missionplanner.mission.items import MAV_CMD, MissionItem, MissionPlan
    >>> nan = float("nan")
    >>> plan = MissionPlan(mission=[
    ...     MissionItem(seq=0, command=MAV_CMD.NAV_TAKEOFF, params=(0, 0, 0, nan, 60.1701, 24.9402, 60)),
    ...     MissionItem(seq=1, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, nan, 60.1718, 24.9438, 60)),
    ...     MissionItem(seq=2, command=MAV_CMD.NAV_LAND, params=(0, 0, 0, nan, 60.1718, 24.9438, 0))],
    ...     home=(60.1701, 24.9402, 12.0))
    >>> tmp = tempfile.TemporaryDirectory()
    >>> for name in ("m.plan", "m.waypoints", "m.geojson"):
    ...     back = read_mission_file(write_mission_file(plan, pathlib.Path(tmp.name) / name))
    ...     print(name, back.mission == plan.mission, back.home)
    m.plan True (60.1701, 24.9402, 12.0)
    m.waypoints True (60.1701, 24.9402, 12.0)
    m.geojson True (60.1701, 24.9402, 12.0)
    >>> for line in (pathlib.Path(tmp.name) / "m.waypoints").read_text().splitlines():   # home is line 0
    ...     print(*line.split())
    QGC WPL 110
    0 1 0 16 0.0 0.0 0.0 0.0 60.1701 24.9402 12.0 1
    1 0 3 22 0.0 0.0 0.0 nan 60.1701 24.9402 60.0 1
    2 0 3 16 0.0 0.0 0.0 nan 60.1718 24.9438 60.0 1
    3 0 3 21 0.0 0.0 0.0 nan 60.1718 24.9438 0.0 1
    >>> tmp.cleanup()
    """
    return _WRITERS[_suffix(path)](plan, path)


#: The builder's export entry point (``missionplanner plan --export FILE``).
export_mission = write_mission_file
