"""The online path: a city from the Overpass API through osmnx (``place:NAME``, ``bbox:W,S,E,N``).

It needs the internet; offline, or when the query fails, it raises `DataError` saying so and naming
the offline sources (``--city helsinki``, a local file). `city_from_features` also converts a features
frame that osmnx read from a local file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import geopandas as gpd
import numpy as np
from shapely.geometry import LineString, MultiPolygon, Point, Polygon

from missionplanner.city.classify import city_frames
from missionplanner.city.model import CityModel, finish_city
from missionplanner.city.osm import Collector
from missionplanner.city.tags import RAILWAY_KINDS
from missionplanner.errors import DataError, InputError
from missionplanner.settings import DEFAULT, Settings

__all__ = ["city_from_features", "load_online"]


def load_online(source: str, *, bbox: tuple[float, float, float, float] | None, towers: Path | None,
                settings: Settings) -> CityModel:
    """A city from the Overpass API through osmnx (needs the internet)."""
    import osmnx as ox

    tags: dict[str, Any] = {"building": True, "building:part": True, "highway": True, "railway": list(RAILWAY_KINDS),
                            "landuse": True, "leisure": True, "natural": True, "waterway": True,
                            "man_made": list(settings.obstacle_kinds), "amenity": True, "military": True}
    try:
        if source.startswith("place:"):
            gdf = ox.features_from_place(source[len("place:"):].strip(), tags)
        else:
            box: tuple[float, ...] | None = bbox
            if box is None and source.startswith("bbox:"):
                try:
                    box = tuple(float(v) for v in source[len("bbox:"):].split(","))
                except ValueError as exc:
                    raise InputError(f"city {source!r}: expected bbox:W,S,E,N in degrees") from exc
            if box is None or len(box) != 4:
                raise InputError("an online city needs --bbox W,S,E,N (or use place:NAME or bbox:W,S,E,N)")
            w, s, e, n = box
            gdf = ox.features_from_bbox((w, s, e, n), tags)
    except InputError:
        raise
    except Exception as exc:  # osmnx raises requests/HTTP/its own errors offline
        raise DataError(f"online OSM query for {source!r} failed ({type(exc).__name__}: {exc}); "
                        "are you offline? use --city helsinki or a local .osm/.pbf file") from exc
    return city_from_features(gdf, name=source, towers=towers, settings=settings)


def city_from_features(gdf: gpd.GeoDataFrame, *, name: str, towers: Path | None = None,
                       settings: Settings = DEFAULT) -> CityModel:
    """A city model from an osmnx features GeoDataFrame (tags as columns), e.g. from
    ``osmnx.features_from_place`` or ``features_from_xml``.

    Examples
    --------
    A school of four levels and a communication mast, as osmnx would give them:

    >>> from shapely.geometry import Point, Polygon
    >>> gdf = gpd.GeoDataFrame(
    ...     {"building": ["school", None], "building:levels": ["4", None], "man_made": [None, "mast"],
    ...      "tower:type": [None, "communication"]},
    ...     geometry=[Polygon([(24.9425, 60.1706), (24.9435, 60.1706), (24.9435, 60.1712), (24.9425, 60.1712)]),
    ...               Point(24.942, 60.1716)], crs="EPSG:4326")
    >>> city = city_from_features(gdf, name="block")
    >>> city.buildings[["use", "height", "sensitive_reason"]].values.tolist(), len(city.towers)
    ([['school', 12.0, 'building=school']], 1)
    """
    col = Collector()
    tag_cols = [c for c in gdf.columns if c != "geometry"]
    rows = gdf.reset_index()
    id_col = "id" if "id" in rows.columns else ("osmid" if "osmid" in rows.columns else None)
    for i, geom in enumerate(rows.geometry.values):
        if geom is None or geom.is_empty:
            continue
        rec = rows.iloc[i]
        tags = {str(k): str(rec[k]) for k in tag_cols if k in rec.index and isinstance(rec[k], str)}
        oid = int(rec[id_col]) if id_col is not None else i
        if isinstance(geom, Point):
            col.points.append((geom.x, geom.y, tags, oid))
        elif isinstance(geom, (Polygon, MultiPolygon)):
            col.polygons.append((f"w{oid}", tags, geom))
        elif isinstance(geom, LineString) and len(geom.coords) >= 2:
            col.ways.append((oid, tags, np.asarray(geom.coords), False))
    parts = city_frames(col, settings=settings)
    return finish_city(name, parts, bounds=None, towers=towers, settings=settings, source_hash=None,
                       repairs=dict(col.repairs))

