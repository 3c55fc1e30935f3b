"""MCAP logs of planning runs and simulated flights: JSON messages with JSON schemas, Foxglove-compatible.

One file per planning run (default ``sim_logs/runs/<UTC>_<scenario>.mcap``) and one per simulated
flight (``sim_logs/flights/<UTC>_<name>.mcap``). Files are chunked (zstd), carry message and chunk
indexes, statistics and the summary section, so any MCAP reader can seek; the data-section CRC is
written too, so a reader can tell a damaged file from a good one.

Topics of a run log (schema name in brackets; ``missionplanner.*`` schemas are this project's):

=====================  ================================  ===============================================
topic                  schema                            content
=====================  ================================  ===============================================
``/run/settings``      missionplanner.RunSettings        every `Settings` value and the scenario (city
                                                         source, bbox, start/goal, algorithm, seed)
``/run/maps``          missionplanner.MapSummary         local frame, grid spec, per-map value ranges,
                                                         counts
``/run/seeds``         missionplanner.Seeds              the Dijkstra seed paths, local metres
``/run/generations``   missionplanner.Generation         one per generation: index, evaluations so far,
                                                         F (6 significant digits)
``/run/pareto``        missionplanner.ParetoSet          control points, sampled paths, F, G, feasible
``/run/selection``     missionplanner.Selection          method, index (and weights, F of the choice)
``/run/mission``       missionplanner.Mission            mission, fence and rally items, home, firmware
``/run/status``        missionplanner.RunStatus          "ok" or "failed" with the error, written last
``/mavlink``           missionplanner.MavlinkFrame       raw frames (base64), direction tx/rx, msg name
``/geo/endpoints``     foxglove.LocationFix              start, then goal (frame_id "start"/"goal")
``/geo/waypoints``     foxglove.LocationFix              the mission's positional items, in order
``/geo/pareto``        foxglove.GeoJSON                  every Pareto path as a 3-D LineString
``/geo/chosen``        foxglove.GeoJSON                  the chosen path
``/geo/mission``       foxglove.GeoJSON                  mission legs and waypoints
``/geo/fence``         foxglove.GeoJSON                  fence polygons/circles and rally points
``/scene/paths``       foxglove.SceneUpdate              box, seeds, Pareto and chosen paths as
                                                         LINE_STRIPs in frame ``local``
``/tf``                foxglove.FrameTransform           ``world`` → ``local`` (identity: ``local`` is
                                                         the planning box's frame, SW ground corner 0)
=====================  ================================  ===============================================

A flight log has ``/vehicle/home`` and ``/vehicle/location`` (foxglove.LocationFix, altitude AMSL as
GLOBAL_POSITION_INT gives it), ``/vehicle/mission`` (missionplanner.MissionEvent: "current" and
"reached" with the item's seq), and optionally ``/vehicle/mission_plan`` (missionplanner.Mission) and
``/mavlink``.

Altitudes: GeoJSON path coordinates are [lon, lat, z] with z the local frame's height above the
ground at the start; mission items keep their own frame (3 = relative to home); LocationFix messages of
waypoints give the item's altitude relative to home (plus home AMSL when home is known).

Files are written under ``NAME.part`` and renamed when finished, so a crash never leaves a truncated
file under the final name.
"""

from __future__ import annotations

import base64
import io
import json
import math
import re
import struct
import sys
import time
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np
import orjson
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from missionplanner import __version__
from missionplanner.errors import DataError, InputError
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MissionItem, MissionPlan
from missionplanner.objectives import OBJECTIVES

__all__ = [
    "TOPICS", "SCHEMAS", "RunLogWriter", "FlightLogWriter", "RunLog", "FlightTrack", "MavlinkFrame",
    "RunLogError", "read_run_log", "read_flight_log", "read_messages", "mission_plan_from_log",
    "default_run_log_path", "default_flight_log_path",
]

RUNS_DIR = Path("sim_logs") / "runs"
FLIGHTS_DIR = Path("sim_logs") / "flights"
# Small chunks: a damaged chunk loses only its own messages, the reader recovers the others.
CHUNK_SIZE = 64 * 1024
_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 29  # opcode 1, length 8, summary start 8, summary offset start 8, CRC 4

# --------------------------------------------------------------------------------------------------
# Schemas. Foxglove's are reproduced with Foxglove's field names and types (foxglove/schemas,
# schemas/jsonschema); project schemas say what every field is. Copied, not imported: no Python package
# ships them as JSON schemas (foxglove-sdk 0.30's 48 schemas and foxglove-schemas-protobuf are protobuf,
# foxglove-schemas-flatbuffer is flatbuffers); the JSON ones come only in the npm package @foxglove/schemas,
# whose 2.1.0 has these four field for field (its LocationFix adds optional heading, velocity, metadata).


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
    "/scene/paths": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransform",
    "/vehicle/home": "foxglove.LocationFix",
    "/vehicle/location": "foxglove.LocationFix",
    "/vehicle/mission": "missionplanner.MissionEvent",
    "/vehicle/mission_plan": "missionplanner.Mission",
}
"""The schema every known topic carries; the reader rejects a known topic with another schema."""

# --------------------------------------------------------------------------------------------------
# JSON encoding. orjson writes numpy arrays natively (OPT_SERIALIZE_NUMPY): a Pareto set of 136 paths
# of 1000 points is 400 000 numbers, and any per-number Python step costs seconds (issue 16). Floats are
# written in their shortest round-trip form, as the standard library writes them, so a reader gets the same
# numbers; NaN and infinities become null, as the schemas say (orjson does that itself).

_JSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def _json_default(obj: Any) -> Any:
    """What orjson does not write by itself, as a value it does write (it calls this again on the result).

    Parameters
    ----------
    obj
        A value orjson refused: a numpy array it cannot take as it is (0-d, strided, object or big-endian
        dtype), a set, a non-dict mapping, a path, bytes, an object with ``as_dict``; anything else is
        written as its ``str``.

    Returns
    -------
    Any
        A JSON-ready stand-in: a contiguous copy or list of an array, a list, a dict, a str.
    """
    if isinstance(obj, np.ndarray):
        if obj.ndim == 0:
            return obj.item()
        flat = np.ascontiguousarray(obj)
        # a contiguous array that came here has a dtype orjson does not take: give it Python values
        return flat if flat is not obj else obj.tolist()
    if isinstance(obj, np.floating):  # float128: orjson takes floats up to 64 bits
        return float(obj)
    if isinstance(obj, (set, frozenset)):
        return list(obj)
    if isinstance(obj, Mapping):
        return dict(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return base64.b64encode(bytes(obj)).decode("ascii")
    if hasattr(obj, "as_dict"):
        return obj.as_dict()
    return str(obj)


def _dumps(obj: Any) -> bytes:
    """Compact JSON of a message: dicts, lists, tuples, numpy arrays and scalars, enums (their value),
    dataclasses (fields not starting with ``_``); NaN and infinities become null.

    Raises
    ------
    InputError
        The value cannot be JSON: an integer beyond 64 bits, a key that is not a str, number, bool or
        None, nesting deeper than 254 levels.
    """
    try:
        return orjson.dumps(obj, default=_json_default, option=_JSON_OPTIONS)
    except orjson.JSONEncodeError as exc:
        raise InputError(f"a log message cannot be written as JSON: {exc}") from exc


_POW10 = 10.0 ** np.arange(23)  # the powers of ten a float64 holds exactly


def _sig(values: Any, digits: int = 6) -> np.ndarray:
    """Values rounded to ``digits`` significant digits, the same numbers as ``float(f"{v:.{digits}g}")``
    (compact JSON for per-generation logs); NaN and infinities stay (written as null).

    Vectorised: ``v × 10^k`` (or ``v / 10^-k``) with an exact power of ten is one correctly rounded
    operation, so its nearest integer is the decimal rounding unless it lies within a hair of a half;
    those few values, and magnitudes beyond 10^±22, go through the string formatting instead.
    """
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    flat = arr.ravel()
    out = flat.copy()
    todo = np.flatnonzero(np.isfinite(flat) & (flat != 0.0))
    v = flat[todo]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        k = digits - 1 - np.floor(np.log10(np.abs(v))).astype(np.int64)
        scale = _POW10[np.minimum(np.abs(k), len(_POW10) - 1)]
        q = np.where(k >= 0, v * scale, v / scale)
        n = np.rint(q)
        rounded = np.where(k >= 0, n / scale, n * scale)
    aq = np.abs(q)
    exact = ((np.abs(k) < len(_POW10)) & (aq >= 10.0 ** (digits - 1)) & (aq < 10.0 ** digits)
             & (np.abs(aq - np.floor(aq) - 0.5) > 1e-6))
    for j in np.flatnonzero(~exact).tolist():
        rounded[j] = float(f"{v[j]:.{digits}g}")
    out[todo] = rounded
    return out.reshape(arr.shape)


def _stamp(t: float) -> dict[str, int]:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _fix(lat: float, lon: float, alt: float, t: float, frame_id: str) -> dict[str, Any]:
    return {"timestamp": _stamp(t), "frame_id": frame_id, "latitude": float(lat), "longitude": float(lon),
            "altitude": float(alt), "position_covariance": [0.0] * 9, "position_covariance_type": 0}


def _points3(arr: Any, decimals: int = 3) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"expected an (N, 3) array of points, got shape {a.shape}")
    return np.round(a, decimals)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "run"


def _utc_stamp(now: datetime | None = None) -> str:
    now = now or datetime.now(UTC)
    return now.strftime("%Y%m%dT%H%M%S") + f"{now.microsecond // 1000:03d}Z"


def default_run_log_path(scenario: str = "run", *, root: str | Path = RUNS_DIR,
                         now: datetime | None = None) -> Path:
    """``root/<UTC timestamp>_<scenario>.mcap``, e.g. ``sim_logs/runs/20261213T194604123Z_helsinki.mcap``."""
    return Path(root) / f"{_utc_stamp(now)}_{_slug(scenario)}.mcap"


def default_flight_log_path(name: str = "flight", *, root: str | Path = FLIGHTS_DIR,
                            now: datetime | None = None) -> Path:
    """``root/<UTC timestamp>_<name>.mcap``."""
    return Path(root) / f"{_utc_stamp(now)}_{_slug(name)}.mcap"


def _versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for dist in ("numpy", "scipy", "pymoo", "scikit-image", "pyproj", "osmium", "pymavlink", "mcap"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = None
    return out


def _item_dict(it: MissionItem) -> dict[str, Any]:
    return {"seq": int(it.seq), "command": int(it.command), "frame": int(it.frame),
            "params": [None if math.isnan(p) else float(p) for p in it.params], "current": int(it.current),
            "autocontinue": int(it.autocontinue), "mission_type": int(it.mission_type)}


def _item_from_dict(d: Mapping[str, Any]) -> MissionItem:
    return MissionItem(seq=int(d["seq"]), command=int(d["command"]), frame=int(d["frame"]),
                       # a tuple of any length: MissionItem refuses all but seven params
                       params=tuple(math.nan if p is None else float(p) for p in d["params"]),  # type: ignore[arg-type]
                       current=int(d["current"]), autocontinue=int(d["autocontinue"]),
                       mission_type=int(d["mission_type"]))


def _plan_dict(plan: MissionPlan, t: float) -> dict[str, Any]:
    return {"timestamp": _stamp(t), "firmware": plan.firmware, "vehicle": plan.vehicle,
            "home": None if plan.home is None else [float(v) for v in plan.home],
            "cruise_speed": float(plan.cruise_speed), "hover_speed": float(plan.hover_speed),
            "mission": [_item_dict(i) for i in plan.mission], "fence": [_item_dict(i) for i in plan.fence],
            "rally": [_item_dict(i) for i in plan.rally]}


def _plan_from_dict(d: Mapping[str, Any]) -> MissionPlan:
    home = d.get("home")
    return MissionPlan(mission=[_item_from_dict(i) for i in d["mission"]],
                       fence=[_item_from_dict(i) for i in d["fence"]],
                       rally=[_item_from_dict(i) for i in d["rally"]],
                       # the three numbers _plan_dict wrote
                       home=None if home is None else tuple(float(v) for v in home),  # type: ignore[arg-type]
                       firmware=d["firmware"], vehicle=d["vehicle"],
                       cruise_speed=float(d.get("cruise_speed", 14.0)),
                       hover_speed=float(d.get("hover_speed", 5.0)))


_POSITIONAL = {MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_TAKEOFF, MAV_CMD.NAV_LAND, MAV_CMD.NAV_VTOL_TAKEOFF,
               MAV_CMD.NAV_VTOL_LAND}
_AMSL_FRAMES = {MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_INT}


def _item_has_position(it: MissionItem) -> bool:
    return (int(it.command) in _POSITIONAL and not math.isnan(it.lat) and not math.isnan(it.lon)
            and not (it.lat == 0.0 and it.lon == 0.0))


# --------------------------------------------------------------------------------------------------
# Writing


class _JsonMcapWriter:
    """An MCAP file of JSON messages: schemas and channels registered on first use, ``.part`` until
    closed."""

    kind = "log"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise InputError(f"log file {self.path}: the name must end in .mcap")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._part = self.path.with_name(self.path.name + ".part")
        self._file = open(self._part, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD,
                              enable_data_crcs=True)
        self._writer.start(profile="", library=f"missionplanner {__version__}")
        self._writer.add_metadata("missionplanner", {"kind": self.kind, "version": __version__,
                                                     "created": datetime.now(UTC).isoformat()})
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence: dict[str, int] = {}
        self._closed = False
        self.messages = 0

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is not None:
            self.close(error=f"{type(exc).__name__}: {exc}")
        else:
            self.close()

    def write(self, topic: str, schema_name: str, obj: Any, t: float | None = None, *,
              schema: Mapping[str, Any] | None = None) -> None:
        """Log one JSON message.

        Parameters
        ----------
        topic
            Channel topic; a topic keeps the schema of its first message.
        schema_name
            A name in `SCHEMAS`, or a new name given with ``schema``.
        obj
            Message: dicts, lists, numpy arrays and scalars, dataclasses, enums (written as JSON;
            NaN becomes null).
        t
            Log time, seconds since the Unix epoch; default now.
        schema
            JSON schema for a ``schema_name`` not in `SCHEMAS`.

        Raises
        ------
        InputError
            The topic carries another schema, the schema is unknown, or ``obj`` cannot be JSON (see
            `_dumps`).
        """
        if self._closed:
            raise RuntimeError(f"{self.path}: log already closed")
        if t is None:
            t = time.time()
        if topic in self._channels:
            channel_id, known = self._channels[topic]
            if known != schema_name:
                raise InputError(f"topic {topic} carries {known}, not {schema_name}")
        else:
            expected = TOPICS.get(topic)
            if expected is not None and expected != schema_name:
                raise InputError(f"topic {topic} carries {expected}, not {schema_name}")
            if schema_name not in self._schema_ids:
                body = schema if schema is not None else SCHEMAS.get(schema_name)
                if body is None:
                    raise InputError(f"unknown schema {schema_name!r} for topic {topic}: pass schema=")
                self._schema_ids[schema_name] = self._writer.register_schema(
                    name=schema_name, encoding="jsonschema", data=json.dumps(body).encode())
            channel_id = self._writer.register_channel(topic=topic, message_encoding="json",
                                                       schema_id=self._schema_ids[schema_name])
            self._channels[topic] = (channel_id, schema_name)
        data = _dumps(obj)
        ns = int(round(t * 1e9))
        seq = self._sequence.get(topic, 0)
        self._sequence[topic] = seq + 1
        self._writer.add_message(channel_id=channel_id, log_time=ns, publish_time=ns, data=data, sequence=seq)
        self.messages += 1

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        """An MCAP metadata record (string key-value pairs)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def log_mission(self, plan: MissionPlan, t: float | None = None, *, topic: str = "/run/mission") -> None:
        """The mission plan (all item types, home, firmware)."""
        t = time.time() if t is None else t
        self.write(topic, "missionplanner.Mission", _plan_dict(plan, t), t)

    def log_mavlink(self, raw: bytes, direction: str, t: float | None = None, *,
                    name: str | None = None) -> None:
        """Raw MAVLink bytes as they went over the link (``direction`` "tx" sent, "rx" received), one
        message per frame (a UDP datagram may carry several). Fits `ground_station.link.Link.add_tap`:
        ``link.add_tap(lambda d, raw, t: log.log_mavlink(raw, d, t))``."""
        if direction not in ("tx", "rx"):
            raise InputError(f"MAVLink direction must be 'tx' or 'rx', got {direction!r}")
        t = time.time() if t is None else t
        for frame in _split_frames(bytes(raw)):
            msgid, sysid, compid = _mavlink_header(frame)
            self.write("/mavlink", "missionplanner.MavlinkFrame",
                       {"timestamp": _stamp(t), "direction": direction,
                        "msg": name or _mavlink_name(msgid), "msgid": msgid, "sysid": sysid, "compid": compid,
                        "data": base64.b64encode(frame).decode("ascii")}, t)

    def close(self, *, error: str | None = None) -> Path:
        """Finish the file (summary, indexes, statistics) and move it to its final name."""
        if self._closed:
            return self.path
        try:
            self._before_close(error)
            self._writer.finish()
        finally:
            self._file.close()
            self._closed = True
        self._part.replace(self.path)
        return self.path

    def _before_close(self, error: str | None) -> None:
        pass


def _split_frames(raw: bytes) -> list[bytes]:
    """MAVLink 1/2 frames of a buffer, by their length bytes; bytes that do not start a frame stay
    together as one (logged as they came, never dropped).

    Not pymavlink's parser, on purpose: it drops what is not a good frame (line noise, a frame with a bad
    CRC or one it cannot unsign, a frame cut by a short read) and only hands back the messages it decoded.
    This log is the raw traffic, kept to find out afterwards what went wrong on a link, so every byte
    goes in as it came; the replay and the reader decode the frames with pymavlink.
    """
    frames: list[bytes] = []
    pos = 0
    while pos < len(raw):
        if raw[pos] == 0xFD and pos + 3 <= len(raw):
            n = 12 + raw[pos + 1] + (13 if raw[pos + 2] & 0x01 else 0)  # header 10, CRC 2, signature 13
        elif raw[pos] == 0xFE and pos + 2 <= len(raw):
            n = 8 + raw[pos + 1]
        else:
            n = len(raw) - pos
        frames.append(raw[pos:pos + n])
        pos += n
    return frames


def _mavlink_header(raw: bytes) -> tuple[int, int, int]:
    """(msgid, sysid, compid) from a MAVLink 1 or 2 frame header; -1 where the frame is too short."""
    if len(raw) >= 10 and raw[0] == 0xFD:
        return raw[7] | (raw[8] << 8) | (raw[9] << 16), raw[5], raw[6]
    if len(raw) >= 6 and raw[0] == 0xFE:
        return raw[5], raw[3], raw[4]
    return -1, -1, -1


_MAV_NAMES: dict[int, str] | None = None


def _mavlink_name(msgid: int) -> str:
    global _MAV_NAMES
    if _MAV_NAMES is None:
        try:
            from pymavlink.dialects.v20 import ardupilotmega  # common's messages and ArduPilot's own

            _MAV_NAMES = {k: v.msgname for k, v in ardupilotmega.mavlink_map.items()}
        except Exception:  # pragma: no cover - pymavlink is a dependency; names are a convenience
            _MAV_NAMES = {}
    return _MAV_NAMES.get(msgid, f"MSG_{msgid}")


_PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
            (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5)]


def _line(points: Any, color: tuple[float, float, float], *, thickness: float = 2.0, alpha: float = 1.0,
          line_type: int = 0) -> dict[str, Any]:
    pts = np.round(np.asarray(points, dtype=float), 3)
    return {"type": line_type, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "thickness": thickness, "scale_invariant": True,
            "points": [{"x": p[0], "y": p[1], "z": p[2]} for p in pts.tolist()],
            "color": {"r": color[0], "g": color[1], "b": color[2], "a": alpha}, "colors": [], "indices": []}


def _entity(entity_id: str, lines: list[dict[str, Any]], t: float,
            metadata: Mapping[str, Any] | None = None) -> dict[str, Any]:
    return {"timestamp": _stamp(t), "frame_id": "local", "id": entity_id, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False,
            "metadata": [{"key": str(k), "value": str(v)} for k, v in (metadata or {}).items()],
            "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": lines, "triangles": [],
            "texts": [], "models": []}


def _feature(geometry: dict[str, Any], **properties: Any) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _geojson(features: list[dict[str, Any]]) -> dict[str, Any]:
    return {"geojson": _dumps({"type": "FeatureCollection", "features": features}).decode()}


class RunLogWriter(_JsonMcapWriter):
    """The MCAP log of one planning run (see the module docstring for topics and schemas).

    Use as a context manager: the file is finished (summary, indexes) and renamed from ``.part`` on exit,
    with a ``/run/status`` message saying "ok", or "failed" and the error when the block raised.

    Parameters
    ----------
    path
        Output file (``.mcap``); default `default_run_log_path` (``scenario``) under ``root``.
    scenario
        Name used in the default file name.
    frame
        The run's `LocalFrame`, needed for the geodetic (GeoJSON) views of local paths; `log_maps`
        sets it too.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> tmp = tempfile.TemporaryDirectory()
    >>> p = pathlib.Path(tmp.name) / "r.mcap"
    >>> with RunLogWriter(p) as log:
    ...     _ = log.log_selection(method="knee", index=2)
    >>> read_run_log(p).selection["index"]
    2
    >>> tmp.cleanup()
    """

    kind = "run"

    def __init__(self, path: str | Path | None = None, *, scenario: str = "run", root: str | Path = RUNS_DIR,
                 frame: Any = None) -> None:
        super().__init__(default_run_log_path(scenario, root=root) if path is None else path)
        self.frame = frame
        self._pareto_paths: list[np.ndarray] | None = None
        self._pareto_F: np.ndarray | None = None
        self._objectives: list[str] = list(OBJECTIVES)
        if frame is not None:
            self._log_transform(time.time())

    def _log_transform(self, t: float) -> None:
        self.write("/tf", "foxglove.FrameTransform", {
            "timestamp": _stamp(t), "parent_frame_id": "world", "child_frame_id": "local",
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}, t)

    def _geodetic(self, points: np.ndarray) -> np.ndarray | None:
        if self.frame is None:
            return None
        lat, lon, _ = self.frame.to_geodetic(points[:, 0], points[:, 1], points[:, 2])
        return np.column_stack([np.round(lon, 8), np.round(lat, 8), np.round(points[:, 2], 3)])

    def log_settings(self, settings: Any, *, city: str, start: Sequence[float], goal: Sequence[float],
                     algorithm: str, seed: int | None, bbox: Sequence[float] | None = None,
                     name: str | None = None, t: float | None = None, **extra: Any) -> None:
        """Every setting and the scenario.

        Parameters
        ----------
        settings
            A `Settings` (or a dict of values).
        city
            The city source: embedded name, file path or "online".
        start, goal
            (lat, lon[, alt]) degrees and metres above ground (alt default 0).
        algorithm, seed
            Planner algorithm name and random seed.
        bbox
            (W, S, E, N) degrees, if given.
        name
            Scenario name (e.g. a ``scenarios.json`` key).
        extra
            More scenario fields (select method, standard run, ...).
        """
        t = time.time() if t is None else t

        def point(p: Sequence[float], what: str) -> list[float]:
            if len(p) not in (2, 3):
                raise InputError(f"{what} must be (lat, lon[, alt]), got {p!r}")
            return [float(p[0]), float(p[1]), float(p[2]) if len(p) == 3 else 0.0]

        s, g = point(start, "start"), point(goal, "goal")
        scenario = {"name": name or "", "city": str(city), "bbox": None if bbox is None else [float(v) for v in bbox],
                    "start": s, "goal": g, "algorithm": str(algorithm), "seed": None if seed is None else int(seed),
                    **extra}
        values = settings.as_dict() if hasattr(settings, "as_dict") else dict(settings)
        self.write("/run/settings", "missionplanner.RunSettings",
                   {"timestamp": _stamp(t), "version": __version__, "versions": _versions(), "settings": values,
                    "scenario": scenario}, t)
        for fid, p in (("start", s), ("goal", g)):
            self.write("/geo/endpoints", "foxglove.LocationFix", _fix(p[0], p[1], p[2], t, fid), t)

    def log_maps(self, maps: Any, t: float | None = None) -> None:
        """The map summary of a `MapSet` (frame, spec, value ranges, counts), or a ready dict."""
        t = time.time() if t is None else t
        if isinstance(maps, Mapping):
            body = dict(maps)
        else:
            grids = {name: m.data for name, m in maps.objectives.items()}
            grids["height"] = maps.height.data
            grids["obstacle"] = maps.obstacle.data
            ranges = {name: {"min": float(np.min(d)), "max": float(np.max(d)), "mean": float(np.mean(d))}
                      for name, d in grids.items()}
            body = {"frame": maps.frame.as_dict() if hasattr(maps.frame, "as_dict") else None,
                    "spec": maps.spec.as_dict(), "min_flight_height": float(maps.min_flight_height),
                    "maps": ranges,
                    "counts": {"nodes": int(np.prod(maps.spec.shape)),
                               "building_cells": int(np.count_nonzero(maps.buildings)),
                               "footprint_cells": int(np.size(maps.buildings))},
                    "metadata": maps.metadata}
            if self.frame is None:
                self.frame = maps.frame
                self._log_transform(t)
        body.setdefault("maps", {})
        body.setdefault("counts", {})
        body.setdefault("frame", None)
        body.setdefault("spec", None)
        self.write("/run/maps", "missionplanner.MapSummary", {"timestamp": _stamp(t), **body}, t)
        if self.frame is not None:
            lx, ly, top = self.frame.size
            corners = np.array([[0, 0, 0], [lx, 0, 0], [lx, ly, 0], [0, ly, 0]], dtype=float)
            box = [_line(corners, (0.6, 0.6, 0.6), line_type=1),
                   _line(corners + [0, 0, top], (0.6, 0.6, 0.6), line_type=1, alpha=0.4)]
            self.write("/scene/paths", "foxglove.SceneUpdate",
                       {"deletions": [], "entities": [_entity("box", box, t, {"size_m": f"{lx:.0f}x{ly:.0f}x{top:.0f}"})]},
                       t)

    def log_seeds(self, seeds: Mapping[str, Any] | Sequence[Any], t: float | None = None) -> None:
        """The Dijkstra seed paths: name → (N, 3) local points, or a list of arrays."""
        t = time.time() if t is None else t
        items = list(seeds.items()) if isinstance(seeds, Mapping) else [(f"seed{k}", s) for k, s in enumerate(seeds)]
        self.write("/run/seeds", "missionplanner.Seeds",
                   {"timestamp": _stamp(t), "frame_id": "local",
                    "seeds": [{"name": str(n), "points": _points3(p)} for n, p in items]}, t)
        entities = [_entity(f"seed/{n}", [_line(p, _PALETTE[k % len(_PALETTE)], thickness=1.5, alpha=0.6)], t)
                    for k, (n, p) in enumerate(items)]
        self.write("/scene/paths", "foxglove.SceneUpdate", {"deletions": [], "entities": entities}, t)

    def log_generation(self, generation: int, evaluations: int, F: Any, *, n_feasible: int | None = None,
                       niched: bool | None = None, t: float | None = None) -> None:
        """One generation's population objective values (rounded to 6 significant digits)."""
        t = time.time() if t is None else t
        Fa = np.atleast_2d(np.asarray(F, dtype=float))
        self.write("/run/generations", "missionplanner.Generation",
                   {"timestamp": _stamp(t), "generation": int(generation), "evaluations": int(evaluations),
                    "objectives": self._objectives[:Fa.shape[1]], "F": _sig(Fa),
                    "n_feasible": None if n_feasible is None else int(n_feasible), "niched": niched}, t)

    def log_history(self, entry: Mapping[str, Any]) -> None:
        """One planner history entry (`plan_path`'s ``callback`` argument) as a generation."""
        feas = entry.get("feasible")
        self.log_generation(int(entry["generation"]), int(entry["evaluations"]), entry["F"],
                            n_feasible=None if feas is None else int(np.count_nonzero(feas)),
                            niched=entry.get("niched"))

    def log_plan_result(self, result: Any) -> None:
        """The seeds and the Pareto set of a `missionplanner.planner.PlanResult`."""
        self.log_seeds({s.objective: s.nodes for s in result.seeds})
        self.log_pareto(control_points=result.control, paths=result.points, F=result.F, G=result.G,
                        feasible=result.feasible, objectives=OBJECTIVES, n_p=result.n_control,
                        weights=[result.weights] * len(result.F), summary=result.summary)

    def log_pareto(self, *, control_points: Any, paths: Any, F: Any, G: Any, feasible: Any,
                   objectives: Sequence[str] = OBJECTIVES, weights: Any = None, n_p: int | None = None,
                   summary: Mapping[str, Any] | None = None, t: float | None = None) -> None:
        """The final Pareto set, and its GeoJSON and 3-D scene views.

        Parameters
        ----------
        control_points
            Per member, (n_p, 3) local control points (an (P, n_p, 3) array or a list).
        paths
            Per member, (M, 3) sampled local points.
        F, G
            (P, n_obj) objective values, (P, n_con) constraint values (G ≤ 0 feasible).
        feasible
            (P,) booleans.
        weights, n_p
            NURBS weights per member, control points per path.
        summary
            Per-member figures by name, each (P,) (length, energy in Wh, flight time, ...).
        """
        t = time.time() if t is None else t
        cps = [np.asarray(c, dtype=float) for c in control_points]
        pts = [np.asarray(p, dtype=float) for p in paths]
        Fa = np.atleast_2d(np.asarray(F, dtype=float))
        Ga = np.asarray(G, dtype=float).reshape(len(Fa), -1)
        fe = np.asarray(feasible, dtype=bool).reshape(-1)
        if not (len(cps) == len(pts) == len(Fa) == len(fe)):
            raise InputError(f"Pareto set sizes differ: {len(cps)} control point sets, {len(pts)} paths, "
                             f"{len(Fa)} rows of F, {len(fe)} feasibility flags")
        self._objectives = list(objectives)
        self._pareto_paths, self._pareto_F = pts, Fa
        self.write("/run/pareto", "missionplanner.ParetoSet", {
            "timestamp": _stamp(t), "frame_id": "local", "objectives": list(objectives),
            "n_p": None if n_p is None else int(n_p), "control_points": [_points3(c, 4) for c in cps],
            "weights": None if weights is None else [np.asarray(w, dtype=float) for w in weights],
            "paths": [_points3(p) for p in pts], "F": Fa, "G": Ga, "feasible": fe.tolist(),
            "summary": None if summary is None else {str(k): np.asarray(v, dtype=float).reshape(-1)
                                                     for k, v in summary.items()}}, t)
        entities = [_entity(f"pareto/{k}", [_line(p, _PALETTE[k % len(_PALETTE)], thickness=1.0, alpha=0.5)], t,
                            {"feasible": bool(fe[k]), **dict(zip(objectives, np.round(Fa[k], 4).tolist(), strict=False))})
                    for k, p in enumerate(pts)]
        self.write("/scene/paths", "foxglove.SceneUpdate", {"deletions": [], "entities": entities}, t)
        if self.frame is not None:
            feats = [_feature({"type": "LineString", "coordinates": self._geodetic(p)}, index=k, feasible=bool(fe[k]),
                              **dict(zip(objectives, Fa[k].tolist(), strict=False)))
                     for k, p in enumerate(pts)]
            self.write("/geo/pareto", "foxglove.GeoJSON", _geojson(feats), t)

    def log_selection(self, *, method: str, index: int, weights: Mapping[str, float] | None = None,
                      t: float | None = None) -> None:
        """The operator's choice: method ("knee", "weights", "index") and the Pareto index."""
        t = time.time() if t is None else t
        index = int(index)
        if index < 0 or (self._pareto_F is not None and index >= len(self._pareto_F)):
            raise InputError(f"selected index {index} is outside the Pareto set "
                             f"of {0 if self._pareto_F is None else len(self._pareto_F)}")
        F = None if self._pareto_F is None else self._pareto_F[index]
        self.write("/run/selection", "missionplanner.Selection",
                   {"timestamp": _stamp(t), "method": str(method), "index": index,
                    "weights": None if weights is None else {str(k): float(v) for k, v in weights.items()},
                    "F": F}, t)
        if self._pareto_paths is not None and F is not None:
            path = self._pareto_paths[index]
            self.write("/scene/paths", "foxglove.SceneUpdate",
                       {"deletions": [], "entities": [_entity("chosen", [_line(path, (0.9, 0.1, 0.1), thickness=4.0)],
                                                              t, {"index": index, "method": method})]}, t)
            if self.frame is not None:
                feat = _feature({"type": "LineString", "coordinates": self._geodetic(path)}, index=index,
                                method=method, **dict(zip(self._objectives, F.tolist(), strict=False)))
                self.write("/geo/chosen", "foxglove.GeoJSON", _geojson([feat]), t)

    def log_mission(self, plan: MissionPlan, t: float | None = None, *, topic: str = "/run/mission") -> None:
        """The mission plan, plus its waypoints (LocationFix), legs and fence (GeoJSON)."""
        t = time.time() if t is None else t
        super().log_mission(plan, t, topic=topic)
        home_alt = plan.home[2] if plan.home is not None else 0.0
        coords = []
        for it in plan.mission:
            if not _item_has_position(it):
                continue
            alt = it.alt if int(it.frame) in _AMSL_FRAMES else it.alt + home_alt
            self.write("/geo/waypoints", "foxglove.LocationFix", _fix(it.lat, it.lon, alt, t, f"item{it.seq}"), t)
            coords.append([it.lon, it.lat, it.alt])
        feats = [_feature({"type": "Point", "coordinates": c}, seq=k) for k, c in enumerate(coords)]
        if len(coords) >= 2:
            feats.insert(0, _feature({"type": "LineString", "coordinates": coords}, kind="mission"))
        self.write("/geo/mission", "foxglove.GeoJSON", _geojson(feats), t)
        fence = _fence_features(plan)
        if fence:
            self.write("/geo/fence", "foxglove.GeoJSON", _geojson(fence), t)

    def _before_close(self, error: str | None) -> None:
        t = time.time()
        self.write("/run/status", "missionplanner.RunStatus",
                   {"timestamp": _stamp(t), "status": "failed" if error else "ok", "error": error}, t)


def _fence_features(plan: MissionPlan) -> list[dict[str, Any]]:
    """Fence polygons (consecutive vertex items, param1 = vertex count), circles and rally points."""
    feats: list[dict[str, Any]] = []
    items = list(plan.fence)
    k = 0
    while k < len(items):
        it = items[k]
        cmd = int(it.command)
        if cmd in (MAV_CMD.NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV_CMD.NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            n = max(int(it.params[0]) if not math.isnan(it.params[0]) else 1, 1)
            ring = [[v.lon, v.lat] for v in items[k:k + n]]
            ring.append(ring[0])
            kind = "inclusion" if cmd == MAV_CMD.NAV_FENCE_POLYGON_VERTEX_INCLUSION else "exclusion"
            feats.append(_feature({"type": "Polygon", "coordinates": [ring]}, fence=kind))
            k += n
            continue
        if cmd in (MAV_CMD.NAV_FENCE_CIRCLE_INCLUSION, MAV_CMD.NAV_FENCE_CIRCLE_EXCLUSION):
            kind = "inclusion" if cmd == MAV_CMD.NAV_FENCE_CIRCLE_INCLUSION else "exclusion"
            feats.append(_feature({"type": "Point", "coordinates": [it.lon, it.lat]}, fence=kind,
                                  radius=it.params[0]))
        k += 1
    for it in plan.rally:
        feats.append(_feature({"type": "Point", "coordinates": [it.lon, it.lat, it.alt]}, rally=it.seq))
    return feats


class FlightLogWriter(_JsonMcapWriter):
    """The MCAP log of one (simulated) flight: home and fixes as ``foxglove.LocationFix``, mission
    current/reached events, optionally the stored mission and the MAVLink traffic.

    Parameters
    ----------
    path
        Output file; default `default_flight_log_path` (``name``) under ``root``.
    """

    kind = "flight"

    def __init__(self, path: str | Path | None = None, *, name: str = "flight",
                 root: str | Path = FLIGHTS_DIR) -> None:
        super().__init__(default_flight_log_path(name, root=root) if path is None else path)

    def log_home(self, lat: float, lon: float, alt: float, t: float | None = None) -> None:
        """Home position: degrees, altitude AMSL metres."""
        t = time.time() if t is None else t
        self.write("/vehicle/home", "foxglove.LocationFix", _fix(lat, lon, alt, t, "home"), t)

    def log_fix(self, lat: float, lon: float, alt: float, t: float | None = None) -> None:
        """One position of the vehicle: degrees, altitude AMSL metres (GLOBAL_POSITION_INT.alt)."""
        t = time.time() if t is None else t
        self.write("/vehicle/location", "foxglove.LocationFix", _fix(lat, lon, alt, t, "wgs84"), t)

    def log_mission_current(self, seq: int, t: float | None = None) -> None:
        """The vehicle's current mission item changed (MISSION_CURRENT)."""
        t = time.time() if t is None else t
        self.write("/vehicle/mission", "missionplanner.MissionEvent",
                   {"timestamp": _stamp(t), "event": "current", "seq": int(seq)}, t)

    def log_mission_reached(self, seq: int, t: float | None = None) -> None:
        """The vehicle reached a mission item (MISSION_ITEM_REACHED)."""
        t = time.time() if t is None else t
        self.write("/vehicle/mission", "missionplanner.MissionEvent",
                   {"timestamp": _stamp(t), "event": "reached", "seq": int(seq)}, t)

    def log_mission(self, plan: MissionPlan, t: float | None = None, *, topic: str = "/vehicle/mission_plan") -> None:
        """The mission the vehicle holds."""
        super().log_mission(plan, t, topic=topic)


# --------------------------------------------------------------------------------------------------
# Reading


@dataclass(frozen=True)
class MavlinkFrame:
    """One logged MAVLink frame."""

    t: float
    direction: str
    msg: str
    data: bytes
    msgid: int = -1


@dataclass
class FlightTrack:
    """A flown track: times (s, epoch), positions (deg), altitude AMSL (m), home (lat, lon, alt AMSL)."""

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    home: tuple[float, float, float] | None = None
    current: list[tuple[float, int]] = field(default_factory=list)
    reached: list[tuple[float, int]] = field(default_factory=list)
    mission: MissionPlan | None = None

    @property
    def relative_alt(self) -> np.ndarray:
        """Altitude above home, metres (home = the first fix when the log has no home)."""
        base = self.home[2] if self.home is not None else (float(self.alt[0]) if len(self.alt) else 0.0)
        return self.alt - base

    @property
    def duration(self) -> float:
        """Seconds from the first to the last fix."""
        return float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0


@dataclass
class RunLog:
    """What a run log holds, decoded. Absent channels are None / empty."""

    path: Path
    settings: dict[str, Any] = field(default_factory=dict)
    scenario: dict[str, Any] = field(default_factory=dict)
    maps: dict[str, Any] | None = None
    seeds: list[dict[str, Any]] = field(default_factory=list)
    generations: list[dict[str, Any]] = field(default_factory=list)
    pareto: dict[str, Any] | None = None
    selection: dict[str, Any] | None = None
    mission: MissionPlan | None = None
    mavlink: list[MavlinkFrame] = field(default_factory=list)
    track: FlightTrack | None = None
    status: dict[str, Any] | None = None
    topics: dict[str, int] = field(default_factory=dict)

    @property
    def chosen_index(self) -> int | None:
        return None if self.selection is None else int(self.selection["index"])

    @property
    def chosen_objectives(self) -> dict[str, float] | None:
        """The chosen member's objective values by name."""
        if self.pareto is None or self.chosen_index is None:
            return None
        return dict(zip(self.pareto["objectives"], self.pareto["F"][self.chosen_index], strict=False))

    @property
    def chosen_path(self) -> np.ndarray | None:
        """The chosen member's sampled path, (M, 3) local metres."""
        if self.pareto is None or self.chosen_index is None:
            return None
        return np.asarray(self.pareto["paths"][self.chosen_index], dtype=float)


class RunLogError(DataError):
    """An MCAP log that is truncated or corrupt. ``recovered`` holds what could be read (a `RunLog`,
    channels present as far as they were readable) and ``counts`` the messages per topic."""

    def __init__(self, message: str, *, recovered: RunLog | None = None,
                 counts: dict[str, int] | None = None) -> None:
        super().__init__(message)
        self.recovered = recovered
        self.counts = counts or {}


_Decoded = dict[str, list[tuple[int, Any]]]


class _NotOurs(ValueError):
    """An intact file whose channels are not what this project writes (not damage)."""


def _decode(schema: Schema | None, channel: Channel, message: Message, out: _Decoded) -> None:
    expected = TOPICS.get(channel.topic)
    if expected is not None and (schema is None or schema.name != expected):
        got = None if schema is None else schema.name
        raise _NotOurs(f"topic {channel.topic} has schema {got}, expected {expected}")
    if channel.message_encoding != "json":
        raise _NotOurs(f"topic {channel.topic} has message encoding {channel.message_encoding!r}, not json")
    out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))


def _read_clean(data: bytes) -> _Decoded:
    """All messages of an intact file, after checking every CRC it carries.

    The library's stream reader checks the data-section CRC (in DataEnd) and each chunk's CRC; it reads
    the footer but does not check the summary section's CRC (mcap 1.6, and its seeking reader checks
    neither), so that one is ours. A file without DataEnd would skip the data-section check silently, so
    its absence is damage too.
    """
    if len(data) < 2 * len(_MAGIC) + _FOOTER_SIZE or not data.startswith(_MAGIC):
        raise ValueError("not an MCAP file (bad magic at the start)")
    if not data.endswith(_MAGIC):
        raise ValueError("no MCAP magic at the end: the file is truncated (not finished)")
    out: _Decoded = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    statistics: Statistics | None = None
    footer: Footer | None = None
    data_end = False
    n = 0
    for rec in StreamReader(io.BytesIO(data), validate_crcs=True).records:
        if isinstance(rec, Message):
            _decode(schemas.get(channels[rec.channel_id].schema_id), channels[rec.channel_id], rec, out)
            n += 1
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, DataEnd):
            data_end = True
        elif isinstance(rec, Statistics):
            statistics = rec
        elif isinstance(rec, Footer):
            footer = rec
    if not data_end:
        raise ValueError("no DataEnd record: the data section CRC cannot be checked")
    if footer is None or footer.summary_start == 0:
        raise ValueError("no summary section: the file is not seekable")
    # the summary CRC covers the summary section and the footer up to (not including) the CRC itself
    if footer.summary_crc and zlib.crc32(data[footer.summary_start:len(data) - len(_MAGIC) - 4]) != footer.summary_crc:
        raise ValueError("summary section CRC mismatch")
    if statistics is not None and statistics.message_count != n:
        raise ValueError(f"statistics say {statistics.message_count} messages, read {n}")
    return out


def _read_salvage(data: bytes) -> tuple[_Decoded, list[str], dict[str, int] | None]:
    """Every message that can still be read, record by record; a damaged chunk is skipped by its length.
    Returns the messages, the problems met (with byte offsets) and, when the summary is intact, the
    message count per topic the file should hold."""
    from mcap.data_stream import ReadDataStream

    out: _Decoded = {}
    problems: list[str] = []
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    expected: dict[str, int] | None = None
    if not data.startswith(_MAGIC):
        return out, ["bad magic at byte 0"], None
    try:  # an intact summary repeats every schema and channel, whichever chunk held them
        summary = make_reader(io.BytesIO(data)).get_summary()
        if summary is not None:
            schemas.update(summary.schemas)
            channels.update(summary.channels)
            if summary.statistics is not None:
                expected = {summary.channels[cid].topic: n
                            for cid, n in summary.statistics.channel_message_counts.items()
                            if cid in summary.channels}
    except Exception:  # noqa: BLE001 - no usable summary: rely on the records met in the data section
        pass
    orphans = 0

    def take(rec: Any, target: _Decoded) -> None:
        nonlocal orphans
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None:
                orphans += 1  # its channel record sat in a damaged chunk
                return
            _decode(schemas.get(ch.schema_id), ch, rec, target)

    readers = {0x01: Header.read, 0x03: Schema.read, 0x04: Channel.read, 0x06: Chunk.read, 0x0F: DataEnd.read}
    pos = len(_MAGIC)
    while True:
        if pos + 9 > len(data):
            problems.append(f"file ends at byte {len(data)} before the data section end (truncated)")
            break
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body_at, end = pos + 9, pos + 9 + length
        if end > len(data):
            problems.append(f"record at byte {pos} (opcode 0x{opcode:02x}) runs past the end of the file "
                            "(truncated, or a corrupt length)")
            break
        body = ReadDataStream(io.BytesIO(data[body_at:end]))
        try:
            if opcode == 0x05:  # a message outside chunks
                take(Message.read(body, length), out)
            elif opcode in readers:
                rec = readers[opcode](body)
                if isinstance(rec, Chunk):
                    found: _Decoded = {}  # all of a chunk or none of it
                    for inner in breakup_chunk(rec, validate_crc=True):
                        take(inner, found)
                    for topic, msgs in found.items():
                        out.setdefault(topic, []).extend(msgs)
                elif isinstance(rec, DataEnd):
                    if rec.data_section_crc and zlib.crc32(data[:pos]) != rec.data_section_crc:
                        problems.append("data section CRC mismatch")
                    break  # the rest is the summary: copies and indexes only
                else:
                    take(rec, out)
            elif opcode == 0x00 or opcode > 0x10:
                raise ValueError("unknown record type")
        except Exception as exc:  # noqa: BLE001 - damage inside one record: note it, go on
            problems.append(f"damaged record at byte {pos} (opcode 0x{opcode:02x}): {exc or type(exc).__name__}")
        pos = end
    if orphans:
        problems.append(f"{orphans} messages of channels whose definition was lost")
    return out, problems, expected


def read_messages(path: str | Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of a JSON MCAP log by topic, as (log_time ns, decoded JSON), in file order.

    Raises
    ------
    InputError
        The file does not exist.
    RunLogError
        The file is truncated or corrupt; the message says what was recovered.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such log file")
    data = path.read_bytes()
    try:
        return _read_clean(data)
    except _NotOurs as exc:
        raise DataError(f"{path}: not a log of this project's format: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - every failure of the clean path is reported below
        reason = str(exc) or type(exc).__name__
    salvaged, problems, expected = _read_salvage(data)
    counts = {topic: len(msgs) for topic, msgs in salvaged.items()}
    recovered = ", ".join(f"{topic} ×{n}" for topic, n in sorted(counts.items())) or "nothing"
    damage = list(dict.fromkeys([reason, *problems]))[:4]
    text = (f"{path}: MCAP log is truncated or corrupt: {'; '.join(damage)}. "
            f"Recovered {sum(counts.values())} messages: {recovered}.")
    if expected is not None:
        lost = {t: n - counts.get(t, 0) for t, n in expected.items() if n > counts.get(t, 0)}
        if lost:
            text += " Lost: " + ", ".join(f"{t} ×{n}" for t, n in sorted(lost.items())) + "."
    err = RunLogError(text, counts=counts)
    err.recovered = _build_run_log(path, salvaged, strict=False)
    raise err


def _bad(path: Path, topic: str, exc: Exception) -> DataError:
    return DataError(f"{path}: message on {topic} is malformed ({type(exc).__name__}: {exc})")


def _track(path: Path, msgs: _Decoded, strict: bool) -> FlightTrack | None:
    fixes = msgs.get("/vehicle/location", [])
    if not fixes:
        return None
    try:
        arr = np.array([[ns * 1e-9, m["latitude"], m["longitude"], m["altitude"]] for ns, m in fixes], dtype=float)
        home_msgs = msgs.get("/vehicle/home", [])
        home = None
        if home_msgs:
            h = home_msgs[-1][1]
            home = (float(h["latitude"]), float(h["longitude"]), float(h["altitude"]))
        events: dict[str, list[tuple[float, int]]] = {"current": [], "reached": []}
        for ns, m in msgs.get("/vehicle/mission", []):
            events[m["event"]].append((ns * 1e-9, int(m["seq"])))
        plans = msgs.get("/vehicle/mission_plan")
        plan = _plan_from_dict(plans[-1][1]) if plans else None
    except (KeyError, TypeError, ValueError) as exc:
        if strict:
            raise _bad(path, "/vehicle/...", exc) from exc
        return None
    return FlightTrack(t=arr[:, 0], lat=arr[:, 1], lon=arr[:, 2], alt=arr[:, 3], home=home,
                       current=events["current"], reached=events["reached"], mission=plan)


def _build_run_log(path: Path, msgs: _Decoded, *, strict: bool = True) -> RunLog:
    log = RunLog(path=path, topics={t: len(m) for t, m in msgs.items()})

    def last(topic: str) -> Any:
        got = msgs.get(topic)
        return got[-1][1] if got else None

    def guarded(topic: str, fn: Any) -> None:
        try:
            fn()
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            if strict:
                raise _bad(path, topic, exc) from exc

    def settings() -> None:
        s = last("/run/settings")
        if s is not None:
            log.settings, log.scenario = dict(s["settings"]), dict(s["scenario"])

    def mission() -> None:
        m = last("/run/mission")
        if m is not None:
            log.mission = _plan_from_dict(m)

    def mavlink() -> None:
        log.mavlink = [MavlinkFrame(t=ns * 1e-9, direction=m["direction"], msg=m["msg"],
                                    data=base64.b64decode(m["data"]), msgid=int(m.get("msgid", -1)))
                       for ns, m in msgs.get("/mavlink", [])]

    def selection() -> None:
        log.selection = last("/run/selection")
        if log.selection is not None and log.pareto is not None:
            if not 0 <= int(log.selection["index"]) < len(log.pareto["F"]):
                raise ValueError(f"selected index {log.selection['index']} outside the Pareto set")

    guarded("/run/settings", settings)
    log.maps = last("/run/maps")
    guarded("/run/seeds", lambda: setattr(log, "seeds", list(last("/run/seeds")["seeds"]) if last("/run/seeds") else []))
    log.generations = [m for _, m in msgs.get("/run/generations", [])]
    log.pareto = last("/run/pareto")
    guarded("/run/selection", selection)
    guarded("/run/mission", mission)
    guarded("/mavlink", mavlink)
    log.status = last("/run/status")
    log.track = _track(path, msgs, strict)
    return log


def read_run_log(path: str | Path) -> RunLog:
    """Read a run (or flight) log written by `RunLogWriter` / `FlightLogWriter`.

    Raises
    ------
    InputError
        The file does not exist.
    RunLogError
        (a `DataError`) The file is truncated or corrupt: the message names the damage and the messages
        recovered per topic; ``err.recovered`` is a `RunLog` of what could be read.
    DataError
        A message does not have the fields its schema promises.
    """
    path = Path(path)
    return _build_run_log(path, read_messages(path))


def read_flight_log(path: str | Path) -> FlightTrack:
    """The track of a flight log (``/vehicle/location`` etc.); `DataError` if it holds no fixes."""
    path = Path(path)
    track = _track(path, read_messages(path), strict=True)
    if track is None:
        raise DataError(f"{path}: no /vehicle/location messages: not a flight log")
    return track


def mission_plan_from_log(path: str | Path) -> MissionPlan:
    """The chosen mission of a run log (``/run/mission``), or the vehicle's mission of a flight log
    (``/vehicle/mission_plan``),
    e.g. for re-upload; `DataError` if it has none."""
    log = read_run_log(path)
    if log.mission is not None:
        return log.mission
    if log.track is not None and log.track.mission is not None:
        return log.track.mission
    raise DataError(f"{path}: the log holds no mission (/run/mission or /vehicle/mission_plan)")

