"""Classifying OSM elements: which way or relation is a building, a tall obstacle, a street, a
railway or a land-use area, which buildings are sensitive, and the frames of a `CityModel` they make.

The tag rules are in `missionplanner.city.tags`; polygons of clipped rings and relations come from
`missionplanner.city.repair`.
"""

from __future__ import annotations

from typing import Any, cast

import geopandas as gpd
import numpy as np
import shapely
from shapely.geometry import LineString, Point

from missionplanner.city.model import CRS
from missionplanner.city.osm import Collector
from missionplanner.city.repair import assemble_relation, polygonal, ring_polygon
from missionplanner.city.tags import (
    AREA_KEYS,
    RAILWAY_KINDS,
    area_kind,
    building_height,
    is_underground,
    parse_length,
    sensitive_matchers,
    sensitive_tag,
)
from missionplanner.settings import Settings

__all__ = ["city_frames"]


def city_frames(col: Collector, *, settings: Settings) -> dict[str, Any]:
    """Turn raw OSM elements into the frames of a city model.

    Returns
    -------
    dict
        GeoDataFrames ``buildings``, ``obstacles``, ``streets``, ``railways``, ``areas`` (columns as in
        `CityModel`), and the tower candidates ``osm_towers`` (communication towers) and ``any_masts``
        (other masts and towers) as lists of records. Elements left out are counted in ``col.repairs``.

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.city.osm import read_osm_file
    >>> from missionplanner.samples import block_osm
    >>> from missionplanner.settings import DEFAULT
    >>> tmp = tempfile.TemporaryDirectory()
    >>> frames = city_frames(read_osm_file(block_osm(tmp.name)), settings=DEFAULT)
    >>> frames["buildings"][["use", "height", "height_rule", "sensitive_reason"]].values.tolist()
    [['apartments', 30.0, 'height', ''], ['school', 12.0, 'levels', 'building=school']]
    >>> frames["obstacles"]["kind"].tolist(), len(frames["osm_towers"]), len(frames["any_masts"])
    (['mast'], 1, 0)
    >>> tmp.cleanup()
    """
    s = settings
    buildings: list[dict[str, Any]] = []
    obstacles: list[dict[str, Any]] = []
    streets: list[dict[str, Any]] = []
    railways: list[dict[str, Any]] = []
    areas: list[dict[str, Any]] = []
    osm_towers: list[dict[str, Any]] = []
    any_masts: list[dict[str, Any]] = []
    repairs = col.repairs
    matchers = sensitive_matchers(settings)
    obstacle_kinds = set(settings.obstacle_kinds)

    def addpolygonal(osm_id: str, tags: dict[str, str], poly: Any) -> None:
        if poly is None:
            return
        b = tags.get("building")
        mm = tags.get("man_made")
        if (b is not None or "building:part" in tags or mm is not None) and is_underground(tags):
            repairs["underground_left_out"] += 1
            return
        if mm in obstacle_kinds:
            h = parse_length(tags.get("height"))
            rule = "height" if h is not None and 0 < h <= s.max_building_height else "default"
            obstacles.append({"geometry": poly, "height": h if rule == "height" else s.default_obstacle_height,
                              "height_rule": rule, "kind": mm, "osm_id": osm_id})
            _maybe_tower(osm_id, tags, poly.centroid.x, poly.centroid.y)
            return
        if b is not None and b != "no":
            h, rule = building_height(tags, settings=s)
            reason = sensitive_tag(tags, matchers)
            use = tags.get("amenity") or (b if b != "yes" else "") or tags.get("building:use", "")
            buildings.append({"geometry": poly, "height": h, "height_rule": rule, "use": use,
                              "sensitive": bool(reason), "sensitive_reason": reason, "osm_id": osm_id})
            return
        part = tags.get("building:part")
        if part is not None and part != "no":
            # a part (tower on a podium, spire) can rise above its outline's tagged height; without a
            # height of its own it says nothing the outline does not
            h, rule = building_height(tags, settings=s)
            if rule == "default":
                repairs["building_parts_without_height"] += 1
                return
            obstacles.append({"geometry": poly, "height": h, "height_rule": rule, "kind": "building:part",
                              "osm_id": osm_id})
            return
        if any(k in tags for k in AREA_KEYS):
            kind = area_kind(tags)
            reason = sensitive_tag(tags, matchers)
            if kind == "other" and not reason:
                return
            key = next(k for k in AREA_KEYS if k in tags)
            areas.append({"geometry": poly, "kind": kind, "tag": f"{key}={tags[key]}",
                          "sensitive_reason": reason, "osm_id": osm_id})

    def _maybe_tower(osm_id: str, tags: dict[str, str], lon: float, lat: float) -> None:
        if tags.get("man_made") not in ("mast", "tower", "communications_tower"):
            return
        rec = {"lon": lon, "lat": lat, "height": parse_length(tags.get("height")) or np.nan,
               "source": "osm", "osm_id": osm_id}
        ttype = tags.get("tower:type", "") + ";" + tags.get("communication:mobile_phone", "")
        if "communication" in ttype or tags.get("man_made") == "communications_tower" \
                or tags.get("communication:mobile_phone") == "yes":
            osm_towers.append(rec)
        else:
            any_masts.append(rec)

    for osm_id, tags, coords, closed in col.ways:
        wid = f"w{osm_id}"
        hw, rw = tags.get("highway"), tags.get("railway")
        is_area_way = closed and ("building" in tags or "building:part" in tags
                                  or tags.get("man_made") in obstacle_kinds
                                  or (any(k in tags for k in AREA_KEYS) and hw is None
                                      and tags.get("area") != "no"))
        if is_area_way:
            poly = ring_polygon(coords)
            if poly is None:
                repairs["ways_invalid_ring"] += 1
            addpolygonal(wid, tags, poly)
            continue
        if "building" in tags and tags["building"] != "no" and not closed:
            repairs["buildings_open_ring_dropped"] += 1
            continue
        if hw is not None and tags.get("area") != "yes":
            streets.append({"geometry": LineString(coords), "highway": hw, "osm_id": wid})
        elif rw in RAILWAY_KINDS:
            railways.append({"geometry": LineString(coords), "railway": rw, "osm_id": wid})
        elif tags.get("man_made") in obstacle_kinds:
            obstacles.append({"geometry": LineString(coords).centroid, "height": parse_length(tags.get("height"))
                              or s.default_obstacle_height, "height_rule": "height" if tags.get("height")
                              else "default", "kind": tags["man_made"], "osm_id": wid})

    for osm_id, tags, members in col.relations:
        poly, missing = assemble_relation(members, col.way_coords)
        if missing:
            repairs["relations_missing_members"] += 1
        if poly is None:
            repairs["relations_dropped"] += 1
            continue
        if missing:
            repairs["relations_repaired"] += 1
        addpolygonal(f"r{osm_id}", tags, poly)

    for poly_id, tags, poly in col.polygons:
        addpolygonal(poly_id, tags, polygonal(poly))

    sensitive_points = []
    for lon, lat, tags, nid in col.points:
        if is_underground(tags):
            # an underground station's node marks no building above it as sensitive
            repairs["underground_left_out"] += 1
            continue
        mm = tags.get("man_made")
        if mm in obstacle_kinds:
            h = parse_length(tags.get("height"))
            rule = "height" if h is not None and 0 < h <= s.max_building_height else "default"
            obstacles.append({"geometry": Point(lon, lat), "height": h if rule == "height"
                              else s.default_obstacle_height, "height_rule": rule, "kind": mm,
                              "osm_id": f"n{nid}"})
        elif tags.get("building", "no") != "no":
            # a building mapped as a point (no outline yet): an obstacle on its cell, at its tagged or
            # default height; it has no area, so it is no roof for the risk map
            h, rule = building_height(tags, settings=s)
            obstacles.append({"geometry": Point(lon, lat), "height": h, "height_rule": rule,
                              "kind": "building:node", "osm_id": f"n{nid}"})
        if mm in ("mast", "tower", "communications_tower"):
            _maybe_tower(f"n{nid}", tags, lon, lat)
        reason = sensitive_tag(tags, matchers)
        if reason:
            sensitive_points.append((lon, lat, reason))

    bdf = gpd.GeoDataFrame(buildings or None, columns=["geometry", "height", "height_rule", "use", "sensitive",
                                                       "sensitive_reason", "osm_id"], geometry="geometry", crs=CRS)
    adf = gpd.GeoDataFrame(areas or None, columns=["geometry", "kind", "tag", "sensitive_reason", "osm_id"],
                           geometry="geometry", crs=CRS)
    _mark_sensitive_inside(bdf, sensitive_points, adf)
    return {
        "buildings": bdf,
        "obstacles": gpd.GeoDataFrame(obstacles or None, columns=["geometry", "height", "height_rule", "kind",
                                                                  "osm_id"], geometry="geometry", crs=CRS),
        "streets": gpd.GeoDataFrame(streets or None, columns=["geometry", "highway", "osm_id"],
                                    geometry="geometry", crs=CRS),
        "railways": gpd.GeoDataFrame(railways or None, columns=["geometry", "railway", "osm_id"],
                                     geometry="geometry", crs=CRS),
        "areas": adf,
        "osm_towers": osm_towers,
        "any_masts": any_masts,
    }


def _mark_sensitive_inside(buildings: gpd.GeoDataFrame, points: list[tuple[float, float, str]],
                           areas: gpd.GeoDataFrame) -> None:
    """Buildings with a sensitive amenity point inside, or inside a sensitive area (a school's grounds,
    a hospital campus, military land), become sensitive too (III-C1)."""
    if buildings.empty:
        return
    geoms = buildings.geometry.values
    # a unique column's get_loc is its position (a slice or mask only for duplicated names)
    sensitive = cast(int, buildings.columns.get_loc("sensitive"))
    reason = cast(int, buildings.columns.get_loc("sensitive_reason"))
    if points:
        pts = shapely.points(np.array([(p[0], p[1]) for p in points]))
        tree = shapely.STRtree(geoms)
        pi, bi = tree.query(pts, predicate="within")
        for p, b in zip(pi, bi, strict=True):
            if not buildings.iat[b, sensitive]:
                buildings.iat[b, sensitive] = True
                buildings.iat[b, reason] = "point " + points[p][2]
    sens_areas = areas[areas["sensitive_reason"] != ""] if not areas.empty else areas
    if len(sens_areas):
        area_reason = cast(int, sens_areas.columns.get_loc("sensitive_reason"))
        cents = shapely.point_on_surface(geoms)
        tree = shapely.STRtree(sens_areas.geometry.values)
        ci, ai = tree.query(cents, predicate="within")
        for c, a in zip(ci, ai, strict=True):
            if not buildings.iat[c, sensitive]:
                buildings.iat[c, sensitive] = True
                buildings.iat[c, reason] = "area " + str(sens_areas.iat[a, area_reason])

