"""The JSON schemas of the run and flight logs, and the schema each topic carries.

Foxglove's schemas (``foxglove.LocationFix``, ``foxglove.GeoJSON``, ``foxglove.SceneUpdate``,
``foxglove.FrameTransform``) are reproduced with Foxglove's field names and types, so that Foxglove draws
the messages; the ``missionplanner.*`` schemas are this project's and say what every field is.

Why they are written out here and not imported: no Python package ships Foxglove's schemas as JSON
schemas. foxglove-sdk (0.30) carries its 48 schemas as protobuf only, foxglove-schemas-protobuf is
protobuf and foxglove-schemas-flatbuffer flatbuffers; the JSON schemas come only in the npm package
``@foxglove/schemas``, whose 2.1.0 has these four field for field (its LocationFix adds the optional
heading, velocity and metadata, which these logs do not write). The logs are JSON-encoded, so JSON
schemas are what their channels need.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["SCHEMAS", "TOPICS"]


def _obj(title: str, props: dict[str, Any], required: Sequence[str] = (), desc: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"title": title, "type": "object", "properties": props}
    if desc:
        out["description"] = desc
    if required:
        out["required"] = list(required)
    return out


def _num(desc: str = "") -> dict[str, Any]:
    return {"type": "number", "description": desc} if desc else {"type": "number"}


_TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0},
    "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_DURATION = {"type": "object", "title": "duration", "properties": {
    "sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_VEC3 = _obj("foxglove.Vector3", {"x": _num("x coordinate length"), "y": _num("y coordinate length"),
                                  "z": _num("z coordinate length")})
_POINT3 = _obj("foxglove.Point3", {"x": _num("x coordinate position"), "y": _num("y coordinate position"),
                                   "z": _num("z coordinate position")})
_QUAT = _obj("foxglove.Quaternion", {"x": _num("x value"), "y": _num("y value"), "z": _num("z value"),
                                     "w": _num("w value")})
_POSE = _obj("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT})
_COLOR = _obj("foxglove.Color", {"r": _num("Red value between 0 and 1"), "g": _num("Green value between 0 and 1"),
                                 "b": _num("Blue value between 0 and 1"), "a": _num("Alpha value between 0 and 1")})
_KV = _obj("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}})
_INDICES = {"type": "array", "items": {"type": "integer", "minimum": 0}}


def _enum(title: str, names: Sequence[str]) -> dict[str, Any]:
    """An enumeration the way Foxglove's JSON schemas write one: each name a ``const`` of its index.

    Examples
    --------
    >>> _enum("foxglove.LineType", ["LINE_STRIP", "LINE_LOOP", "LINE_LIST"])["oneOf"][1]
    {'title': 'LINE_LOOP', 'const': 1}
    >>> SCHEMAS[TOPICS["/scene/paths"]]["title"]
    'foxglove.SceneUpdate'
    """
    return {"title": title, "oneOf": [{"title": n, "const": k} for k, n in enumerate(names)]}


_LINE = _obj("foxglove.LinePrimitive", {
    "type": _enum("foxglove.LineType", ["LINE_STRIP", "LINE_LOOP", "LINE_LIST"]),
    "pose": _POSE, "thickness": _num("Line thickness"), "scale_invariant": {"type": "boolean"},
    "points": {"type": "array", "items": _POINT3}, "color": _COLOR,
    "colors": {"type": "array", "items": _COLOR}, "indices": _INDICES})
_SCENE_ENTITY = _obj("foxglove.SceneEntity", {
    "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": _DURATION,
    "frame_locked": {"type": "boolean"}, "metadata": {"type": "array", "items": _KV},
    "arrows": {"type": "array", "items": _obj("foxglove.ArrowPrimitive", {
        "pose": _POSE, "shaft_length": _num(), "shaft_diameter": _num(), "head_length": _num(),
        "head_diameter": _num(), "color": _COLOR})},
    "cubes": {"type": "array", "items": _obj("foxglove.CubePrimitive", {
        "pose": _POSE, "size": _VEC3, "color": _COLOR})},
    "spheres": {"type": "array", "items": _obj("foxglove.SpherePrimitive", {
        "pose": _POSE, "size": _VEC3, "color": _COLOR})},
    "cylinders": {"type": "array", "items": _obj("foxglove.CylinderPrimitive", {
        "pose": _POSE, "size": _VEC3, "bottom_scale": _num(), "top_scale": _num(), "color": _COLOR})},
    "lines": {"type": "array", "items": _LINE},
    "triangles": {"type": "array", "items": _obj("foxglove.TriangleListPrimitive", {
        "pose": _POSE, "points": {"type": "array", "items": _POINT3}, "color": _COLOR,
        "colors": {"type": "array", "items": _COLOR}, "indices": _INDICES})},
    "texts": {"type": "array", "items": _obj("foxglove.TextPrimitive", {
        "pose": _POSE, "billboard": {"type": "boolean"}, "font_size": _num(),
        "scale_invariant": {"type": "boolean"}, "color": _COLOR, "text": {"type": "string"}})},
    "models": {"type": "array", "items": _obj("foxglove.ModelPrimitive", {
        "pose": _POSE, "scale": _VEC3, "color": _COLOR, "override_color": {"type": "boolean"},
        "url": {"type": "string"}, "media_type": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"}})},
})

_FOXGLOVE: dict[str, dict[str, Any]] = {
    "foxglove.LocationFix": _obj("foxglove.LocationFix", {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "latitude": _num("Latitude in degrees"), "longitude": _num("Longitude in degrees"),
        "altitude": _num("Altitude in meters"),
        "position_covariance": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
        "position_covariance_type": _enum("foxglove.PositionCovarianceType",
                                          ["UNKNOWN", "APPROXIMATED", "DIAGONAL_KNOWN", "KNOWN"]),
        "color": _COLOR,
    }, desc="A navigation satellite fix for any Global Navigation Satellite System"),
    "foxglove.GeoJSON": _obj("foxglove.GeoJSON", {
        "geojson": {"type": "string", "description": "GeoJSON data encoded as a UTF-8 string"}},
        desc="GeoJSON data for annotating maps"),
    "foxglove.SceneUpdate": _obj("foxglove.SceneUpdate", {
        "deletions": {"type": "array", "items": _obj("foxglove.SceneEntityDeletion", {
            "timestamp": _TIME, "type": _enum("foxglove.SceneEntityDeletionType", ["MATCHING_ID", "ALL"]),
            "id": {"type": "string"}})},
        "entities": {"type": "array", "items": _SCENE_ENTITY},
    }, desc="An update to the entities displayed in a 3D scene"),
    "foxglove.FrameTransform": _obj("foxglove.FrameTransform", {
        "timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _VEC3, "rotation": _QUAT,
    }, desc="A transform between two reference frames in 3D space"),
}

_NUMS = {"type": "array", "items": {"type": "number"}}
_NUMS_OR_NULL = {"type": "array", "items": {"type": ["number", "null"]}}
_POINTS = {"type": "array", "items": {"type": "array", "items": {"type": "number"}, "minItems": 3,
                                       "maxItems": 3}}
_LATLONALT = {"type": ["array", "null"], "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
_ITEM = _obj("missionplanner.MissionItem", {
    "seq": {"type": "integer", "minimum": 0}, "command": {"type": "integer"}, "frame": {"type": "integer"},
    "params": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 7, "maxItems": 7,
               "description": "param1-4, x = lat deg, y = lon deg, z = alt m; null = unset (NaN)"},
    "current": {"type": "integer"}, "autocontinue": {"type": "integer"},
    "mission_type": {"type": "integer", "enum": [0, 1, 2]},
}, required=["seq", "command", "frame", "params", "current", "autocontinue", "mission_type"])
_MISSION = _obj("missionplanner.Mission", {
    "timestamp": _TIME,
    "firmware": {"type": "string", "enum": ["ardupilot", "px4"]}, "vehicle": {"type": "string"},
    "home": _LATLONALT | {"description": "lat, lon deg, alt AMSL m; null if unknown"},
    "cruise_speed": _num("m/s"), "hover_speed": _num("m/s"),
    "mission": {"type": "array", "items": _ITEM}, "fence": {"type": "array", "items": _ITEM},
    "rally": {"type": "array", "items": _ITEM},
}, required=["firmware", "vehicle", "home", "mission", "fence", "rally"],
    desc="Canonical mission plan: items numbered from 0 within each type (ArduPilot home not included)")

_PROJECT: dict[str, dict[str, Any]] = {
    "missionplanner.RunSettings": _obj("missionplanner.RunSettings", {
        "timestamp": _TIME, "version": {"type": "string"},
        "versions": {"type": "object", "additionalProperties": {"type": ["string", "null"]},
                     "description": "python and the libraries that shape the result, for reproducing it"},
        "settings": {"type": "object", "description": "every Settings field by name"},
        "scenario": _obj("missionplanner.Scenario", {
            "name": {"type": "string"}, "city": {"type": "string", "description": "city source: name or file"},
            "bbox": {"type": ["array", "null"], "items": {"type": "number"}, "minItems": 4, "maxItems": 4,
                     "description": "W, S, E, N degrees"},
            "start": _LATLONALT | {"description": "lat, lon deg, alt m above ground"},
            "goal": _LATLONALT | {"description": "lat, lon deg, alt m above ground"},
            "algorithm": {"type": "string"}, "seed": {"type": ["integer", "null"]},
            "city_file": {"type": "string", "description": "absolute path of a city given as a file"},
            "towers": {"type": ["string", "null"], "description": "absolute path of the towers CSV, if any"},
            "cache_dir": {"type": ["string", "null"], "description": "absolute path of the map cache folder"},
            "vehicle": {"type": "string", "enum": ["copter", "vtol"]},
            "firmware": {"type": "string", "enum": ["ardupilot", "px4"]},
            "profile": {"type": "string", "description": "speed/climb/descent preset of the mission"},
            "altitude_frame": {"type": "string", "enum": ["relative", "amsl"]},
        }, required=["city", "start", "goal", "algorithm", "seed"]),
    }, required=["settings", "scenario"]),
    "missionplanner.MapSummary": _obj("missionplanner.MapSummary", {
        "timestamp": _TIME,
        "frame": {"type": ["object", "null"], "description": "LocalFrame.as_dict()"},
        "spec": {"type": ["object", "null"], "description": "GridSpec.as_dict(): resolution m, shape"},
        "min_flight_height": {"type": ["number", "null"]},
        "maps": {"type": "object", "additionalProperties": _obj("missionplanner.MapRange", {
            "min": _num(), "max": _num(), "mean": _num()})},
        "counts": {"type": "object", "additionalProperties": {"type": "integer"}},
        "metadata": {"type": "object"},
    }, required=["frame", "spec", "maps", "counts"]),
    "missionplanner.Seeds": _obj("missionplanner.Seeds", {
        "timestamp": _TIME, "frame_id": {"const": "local"},
        "seeds": {"type": "array", "items": _obj("missionplanner.Seed", {
            "name": {"type": "string"}, "points": _POINTS}, required=["name", "points"])},
    }, required=["seeds"]),
    "missionplanner.Generation": _obj("missionplanner.Generation", {
        "timestamp": _TIME, "generation": {"type": "integer", "minimum": 0},
        "evaluations": {"type": "integer", "minimum": 0},
        "objectives": {"type": "array", "items": {"type": "string"}},
        "F": {"type": "array", "items": _NUMS, "description": "population objective values, 6 digits"},
        "n_feasible": {"type": ["integer", "null"]}, "niched": {"type": ["boolean", "null"]},
    }, required=["generation", "evaluations", "F"]),
    "missionplanner.ParetoSet": _obj("missionplanner.ParetoSet", {
        "timestamp": _TIME, "frame_id": {"const": "local"},
        "objectives": {"type": "array", "items": {"type": "string"}},
        "n_p": {"type": ["integer", "null"], "description": "control points per path"},
        "control_points": {"type": "array", "items": _POINTS, "description": "per member, local m"},
        "weights": {"type": ["array", "null"], "items": _NUMS},
        "paths": {"type": "array", "items": _POINTS, "description": "sampled points per member, local m"},
        "F": {"type": "array", "items": _NUMS}, "G": {"type": "array", "items": _NUMS},
        "feasible": {"type": "array", "items": {"type": "boolean"}},
        "summary": {"type": ["object", "null"], "additionalProperties": _NUMS_OR_NULL,
                    "description": "per-member figures by name, e.g. length_m, energy_wh, flight_time_s"},
    }, required=["objectives", "control_points", "paths", "F", "G", "feasible"]),
    "missionplanner.Selection": _obj("missionplanner.Selection", {
        "timestamp": _TIME, "method": {"type": "string"}, "index": {"type": "integer", "minimum": 0},
        "weights": {"type": ["object", "null"], "additionalProperties": {"type": "number"}},
        "F": {"type": ["array", "null"], "items": {"type": "number"}},
    }, required=["method", "index"]),
    "missionplanner.Mission": _MISSION,
    "missionplanner.RunStatus": _obj("missionplanner.RunStatus", {
        "timestamp": _TIME, "status": {"type": "string", "enum": ["ok", "failed"]},
        "error": {"type": ["string", "null"]},
    }, required=["status"]),
    "missionplanner.MavlinkFrame": _obj("missionplanner.MavlinkFrame", {
        "timestamp": _TIME, "direction": {"type": "string", "enum": ["tx", "rx"]},
        "msg": {"type": "string", "description": "message name, e.g. MISSION_ITEM_INT"},
        "msgid": {"type": "integer"}, "sysid": {"type": "integer"}, "compid": {"type": "integer"},
        "data": {"type": "string", "contentEncoding": "base64", "description": "the whole frame"},
    }, required=["timestamp", "direction", "msg", "data"]),
    "missionplanner.MissionEvent": _obj("missionplanner.MissionEvent", {
        "timestamp": _TIME, "event": {"type": "string", "enum": ["current", "reached"]},
        "seq": {"type": "integer", "minimum": 0},
    }, required=["timestamp", "event", "seq"]),
}

SCHEMAS: dict[str, dict[str, Any]] = {**_FOXGLOVE, **_PROJECT}
"""JSON schema (as a dict) by schema name."""

TOPICS: dict[str, str] = {
    "/run/settings": "missionplanner.RunSettings",
    "/run/maps": "missionplanner.MapSummary",
    "/run/seeds": "missionplanner.Seeds",
    "/run/generations": "missionplanner.Generation",
    "/run/pareto": "missionplanner.ParetoSet",
    "/run/selection": "missionplanner.Selection",
    "/run/mission": "missionplanner.Mission",
    "/run/status": "missionplanner.RunStatus",
    "/mavlink": "missionplanner.MavlinkFrame",
    "/geo/endpoints": "foxglove.LocationFix",
    "/geo/waypoints": "foxglove.LocationFix",
    "/geo/pareto": "foxglove.GeoJSON",
    "/geo/chosen": "foxglove.GeoJSON",
    "/geo/mission": "foxglove.GeoJSON",
    "/geo/fence": "foxglove.GeoJSON",
    "/geo/city": "foxglove.GeoJSON",
    "/scene/paths": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransform",
    "/vehicle/home": "foxglove.LocationFix",
    "/vehicle/location": "foxglove.LocationFix",
    "/vehicle/mission": "missionplanner.MissionEvent",
    "/vehicle/mission_plan": "missionplanner.Mission",
}
