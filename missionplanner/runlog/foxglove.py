"""Foxglove messages of the logs: location fixes, 3-D line strips and scene entities, GeoJSON views of
paths, missions and fences.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import orjson

from missionplanner.errors import InputError
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MissionItem, MissionPlan
from missionplanner.runlog.encoding import _dumps, _stamp


def _fix(lat: float, lon: float, alt: float, t: float, frame_id: str) -> dict[str, Any]:
    """A ``foxglove.LocationFix``: degrees, metres, the time ``t`` (epoch seconds) as sec/nsec.

    Examples
    --------
    >>> fix = _fix(60.17, 24.94, 20.0, 1.5, "start")
    >>> fix["timestamp"], fix["frame_id"], fix["altitude"]
    ({'sec': 1, 'nsec': 500000000}, 'start', 20.0)
    """
    return {"timestamp": _stamp(t), "frame_id": frame_id, "latitude": float(lat), "longitude": float(lon),
            "altitude": float(alt), "position_covariance": [0.0] * 9, "position_covariance_type": 0}



_POSITIONAL = {MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_TAKEOFF, MAV_CMD.NAV_LAND, MAV_CMD.NAV_VTOL_TAKEOFF,
               MAV_CMD.NAV_VTOL_LAND}
_AMSL_FRAMES = {MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_INT}


def _item_has_position(it: MissionItem) -> bool:
    return (int(it.command) in _POSITIONAL and not math.isnan(it.lat) and not math.isnan(it.lon)
            and not (it.lat == 0.0 and it.lon == 0.0))


_PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
            (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5)]


def _point3_array(points: np.ndarray) -> orjson.Fragment:
    """``[{"x": .., "y": .., "z": ..}, ...]`` of (N, 3) points, as a ready piece of JSON.

    Foxglove's Point3 is an object per point, and a Pareto set's scene has 140 000 of them: a Python dict
    per point, and orjson walking those dicts, cost most of the time of logging the set. Here orjson
    writes all the numbers of the array in one call (the same shortest round-trip text it gives a Python
    float, null for NaN) and list slicing puts the keys between them, without a per-number Python step.

    Examples
    --------
    >>> orjson.dumps({"points": _point3_array(np.array([[1.0, 2.5, -0.0], [3.0, np.nan, 1e-05]]))})
    b'{"points":[{"x":1.0,"y":2.5,"z":-0.0},{"x":3.0,"y":null,"z":0.00001}]}'
    """
    n = len(points)
    if n == 0:
        return orjson.Fragment(b"[]")
    numbers = orjson.dumps(np.ascontiguousarray(points, dtype=float).ravel(),
                           option=orjson.OPT_SERIALIZE_NUMPY)[1:-1].split(b",")
    parts = [b""] * (6 * n)
    parts[0::6] = [b'},{"x":'] * n
    parts[0] = b'[{"x":'
    parts[1::6] = numbers[0::3]
    parts[2::6] = [b',"y":'] * n
    parts[3::6] = numbers[1::3]
    parts[4::6] = [b',"z":'] * n
    parts[5::6] = numbers[2::3]
    parts.append(b"}]")
    return orjson.Fragment(b"".join(parts))


def _line(points: Any, color: tuple[float, float, float], *, thickness: float = 2.0, alpha: float = 1.0,
          line_type: int = 0) -> dict[str, Any]:
    pts = np.round(np.asarray(points, dtype=float), 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"expected an (N, 3) array of points, got shape {pts.shape}")
    return {"type": line_type, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "thickness": thickness, "scale_invariant": True,
            "points": _point3_array(pts),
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
