"""The reproduction's scenarios: generated street-level pairs (`missionplanner.batch.generate_pairs`),
scenario files, and the maps they are planned on."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from missionplanner.errors import InputError

REPO = Path(__file__).resolve().parents[2]
SHARED_MAPS = Path(os.environ.get("MISSIONPLANNER_SHARED_MAPS", REPO.parent / "shared" / "maps"))
MAP_ALIASES = {"sf": "sf_downtown", "sf_downtown": "sf_downtown", "helsinki": "helsinki", "paris": "paris"}
#: start–goal distance of generated scenarios per map key (issue 8; Paris: issue 19, its box is 500 m)
MIN_DISTANCE = {"sf_downtown": 1000.0, "helsinki": 500.0, "paris": 200.0}
#: the authors' Paris extract (NikHoh/VIAS test scenario) and its scenario description
PARIS_DIR = SHARED_MAPS / "paris_vias"
PARIS_OSM = "paris_test_oLon_2_291_oLat_48_860_x_500_y_500.osm"
MIN_CLEARANCE = 12.0
INNER_FRACTION = 0.8


class ScenarioError(InputError):
    """A scenario file or generated scenario that cannot be used (what, where, why)."""



@dataclass(frozen=True)
class Scenario:
    """One start/goal pair: local metres (z above ground) and geodetic (lat, lon, alt)."""

    name: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    start_geodetic: tuple[float, float, float]
    goal_geodetic: tuple[float, float, float]
    clearance: tuple[float, float]
    seed: int

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(np.subtract(self.start[:2], self.goal[:2])))

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["distance_m"] = round(self.distance, 1)
        return d


def generated_scenarios(maps: Any, *, n: int, min_distance: float, seed: int) -> list[Scenario]:
    """``n`` street-level scenarios by the batch command's generator (`missionplanner.batch.generate_pairs`:
    grid nodes ≥ `MIN_CLEARANCE` m from buildings in the inner `INNER_FRACTION` of the box, ≥
    ``min_distance`` apart), named ``s00``, ``s01``, …, with one planner seed each (``1000 seed + k``).

    Raises
    ------
    ScenarioError
        No such pairs on these maps (the generator's `missionplanner.batch.PairsError`, reworded).
    """
    from missionplanner.batch.pairs import PairsError, clearance_map, generate_pairs

    try:
        pairs = generate_pairs(maps, n=n, min_distance=min_distance, seed=seed, min_clearance=MIN_CLEARANCE,
                               inner=INNER_FRACTION)
    except PairsError as exc:
        raise ScenarioError(str(exc)) from None
    res = np.asarray(maps.spec.resolution[:2], dtype=float)
    clear = clearance_map(maps.buildings, res)
    out = []
    for k, p in enumerate(pairs):
        ends = []
        for lat, lon, _ in (p.start, p.goal):
            # the generator's points are grid nodes at street level: back onto the node exactly, not
            # to the centimetre its rounded latitude and longitude put it
            x, y, _ = maps.frame.to_local(lat, lon, 0.0)
            ij = np.rint(np.array([x, y]) / res).astype(int)
            ends.append((ij, (float(ij[0] * res[0]), float(ij[1] * res[1]), 0.0)))
        (si, s), (gi, g) = ends
        out.append(Scenario(name=f"s{k:02d}", start=s, goal=g, start_geodetic=p.start, goal_geodetic=p.goal,
                            clearance=(round(float(clear[si[0], si[1]]), 1), round(float(clear[gi[0], gi[1]]), 1)),
                            seed=1000 * seed + k))
    return out


def read_scenario_file(path: Path, *, map_key: str) -> list[dict[str, Any]]:
    """The pairs of a JSON scenario file: ``{"pairs": [...]}`` or ``{MAP: {"pairs": [...]}, ...}`` as in
    ``../shared/maps/scenarios.json``; each pair has ``start`` and ``goal`` = [lat, lon(, alt)] and an
    optional ``name``.

    Raises
    ------
    ScenarioError
        Missing or unreadable file, invalid JSON, no pairs for the map, a malformed pair.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario file {path} cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"scenario file {path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {path}: expected a JSON object with 'pairs' or per-map entries")
    block = data if "pairs" in data else data.get(map_key)
    if not isinstance(block, dict) or "pairs" not in block:
        maps_named = sorted(k for k, v in data.items() if isinstance(v, dict) and "pairs" in v)
        raise ScenarioError(f"scenario file {path} has no pairs for map {map_key!r} "
                            f"(it has: {', '.join(maps_named) or 'none'})")
    pairs = block["pairs"]
    if not isinstance(pairs, list) or not pairs:
        raise ScenarioError(f"scenario file {path}: 'pairs' of {map_key!r} must be a non-empty list")
    out = []
    for i, p in enumerate(pairs):
        where = f"scenario file {path}, {map_key} pair {i}"
        if not isinstance(p, dict) or "start" not in p or "goal" not in p:
            raise ScenarioError(f"{where}: expected an object with 'start' and 'goal'")
        pts = []
        for key in ("start", "goal"):
            v = p[key]
            if (not isinstance(v, list) or len(v) not in (2, 3)
                    or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
                raise ScenarioError(f"{where}: {key} must be [lat, lon] or [lat, lon, alt], got {v!r}")
            if not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180) or (len(v) == 3 and v[2] < 0):
                raise ScenarioError(f"{where}: {key} {v!r} is not a latitude, longitude(, altitude ≥ 0)")
            pts.append((float(v[0]), float(v[1]), float(v[2]) if len(v) == 3 else 0.0))
        out.append({"name": str(p.get("name", f"pair{i}")), "start": pts[0], "goal": pts[1]})
    return out


def file_scenarios(maps: Any, pairs: Sequence[dict[str, Any]], *, seed: int, where: str) -> list[Scenario]:
    """Scenarios from `read_scenario_file` pairs, each point checked against the box and buildings."""
    from missionplanner.batch.pairs import clearance_map
    from missionplanner.scenario import check_point

    clear = clearance_map(maps.buildings, maps.spec.resolution)
    res = np.asarray(maps.spec.resolution[:2])
    out = []
    for k, p in enumerate(pairs):
        try:
            s = check_point(maps, p["start"], what=f"{where} {p['name']} start")
            g = check_point(maps, p["goal"], what=f"{where} {p['name']} goal")
        except InputError as exc:
            raise ScenarioError(str(exc)) from None
        if np.linalg.norm(s - g) < 1.0:
            raise ScenarioError(f"{where} {p['name']}: start and goal are the same point")
        cl = []
        for q in (s, g):
            i, j = np.clip(np.rint(q[:2] / res).astype(int), 0, np.array(clear.shape) - 1)
            cl.append(round(float(clear[i, j]), 1))
        out.append(Scenario(name=p["name"], start=tuple(map(float, s)), goal=tuple(map(float, g)),
                            start_geodetic=p["start"], goal_geodetic=p["goal"], clearance=(cl[0], cl[1]),
                            seed=1000 * seed + k))
    return out



def map_options(overrides: dict[str, Any], *, bbox: Sequence[float] | None = None,
                towers: str | Path | None = None) -> dict[str, Any]:
    """Keyword arguments of `load_or_build_maps` for a run: the box, the tower file and the map
    settings among the ``--set`` overrides (e.g. ``min_flight_height=60`` for the Paris scenario)."""
    from missionplanner.maps import MAP_SETTINGS
    from missionplanner.settings import DEFAULT

    return {"bbox": None if bbox is None else tuple(float(v) for v in bbox),
            "towers": None if towers is None else Path(towers),
            "settings": DEFAULT.replace(**{k: v for k, v in overrides.items() if k in MAP_SETTINGS})}


def resolve_map(name: str) -> tuple[str, str]:
    """``--map`` → (key, source for `load_or_build_maps`).

    Raises
    ------
    InputError
        An unknown name that is no existing file.
    """
    key = MAP_ALIASES.get(name.lower())
    if key == "sf_downtown":
        return key, str(SHARED_MAPS / "sf_downtown" / "sf_downtown.osm")
    if key == "helsinki":
        return key, "helsinki"
    if key == "paris":
        return key, str(PARIS_DIR / PARIS_OSM)
    p = Path(name)
    if p.is_file():
        return p.name.split(".")[0].lower(), str(p)
    raise InputError(f"--map {name!r}: use sf, helsinki, paris or the path of an OSM/PBF file")


def box_from_nw_origin(*, lon: float, lat: float, x_length: float, y_length: float, decimals: int = 6
                       ) -> tuple[float, float, float, float]:
    """W, S, E, N (degrees) of the box whose north-west corner is (``lon``, ``lat``) and whose local
    frame (`LocalFrame.from_bbox`: width along the centre parallel, depth along the centre meridian)
    measures ``x_length`` × ``y_length`` metres; E and S are rounded outwards to ``decimals``, so the
    frame is never smaller (the map grid then trims it to whole cells).

    The authors' scenario files give the box this way (``map_NW_origin_lon/lat``, ``x_length``,
    ``y_length``); their own square lies in a transverse Mercator on the 0° meridian, so it is turned
    by that projection's meridian convergence (about 1.7° in Paris) against this north-aligned one.

    Examples
    --------
    >>> box_from_nw_origin(lon=2.291197, lat=48.860349, x_length=500, y_length=500)
    (2.291197, 48.855852, 2.298011, 48.860349)
    """
    from missionplanner.geo import LocalFrame

    if x_length <= 0 or y_length <= 0:
        raise InputError(f"the box must have a positive size, got {x_length} x {y_length} m")
    east, south = lon + x_length / (111320.0 * math.cos(math.radians(lat))), lat - y_length / 111200.0
    for _ in range(50):  # Newton-like steps on the frame's own measure; converges to < 1e-6 m
        lx, ly, _ = LocalFrame.from_bbox(west=lon, south=south, east=east, north=lat).size
        east += (x_length - lx) / (111320.0 * math.cos(math.radians(0.5 * (south + lat))))
        south -= (y_length - ly) / 111200.0
        if abs(lx - x_length) < 1e-6 and abs(ly - y_length) < 1e-6:
            break
    k = 10.0 ** decimals
    return (lon, math.floor(south * k) / k, math.ceil(east * k) / k, lat)
