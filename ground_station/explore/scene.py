"""The run's city as 3-D geometry for the explorer page, in the local metres of the run's frame.

The run log holds the box's city as a GeoJSON FeatureCollection in lon/lat (``RunLog.city``):
buildings (Polygon/MultiPolygon with a ``height``), streets (LineString), water and parks
(Polygon). `city_scene` turns it into what Plotly draws without further work in the browser: one
triangle mesh of all extruded buildings (walls and roofs) and the streets, water and park outlines as
polylines joined by null separators. Everything is done per array, not per building: one projection
call for every coordinate of the city, one triangulation call for every roof.

Roofs are triangulated with GEOS's constrained Delaunay triangulation
(`shapely.constrained_delaunay_triangles`), which keeps the footprint's edges, so concave outlines
and courtyards (holes) get roofs that cover exactly the footprint. It adds no points, so every roof
corner is a wall-top vertex and the mesh shares them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, cast

import numpy as np
import shapely
from numpy.typing import NDArray

from missionplanner.geo import LocalFrame

__all__ = ["CityScene", "city_scene"]

# A footprint without a usable height is drawn at the planner's default building height.
_DEFAULT_HEIGHT = 10.0
# Coordinates go to the page with 0.1 m precision: finer is invisible and costs JSON bytes.
_DECIMALS = 1


def _rounded(values: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.round(values, _DECIMALS) + 0.0  # + 0.0: no "-0.0" in the JSON


def _round_list(values: NDArray[np.float64]) -> list[float | None]:
    """Rounded floats, NaN (a polyline separator) as None, which JSON writes as null."""
    out = _rounded(values).astype(object)
    out[np.isnan(values)] = None
    return list(out.tolist())


def _empty_lines() -> dict[str, list[float | None]]:
    return {"x": [], "y": []}


@dataclass(frozen=True)
class CityScene:
    """The city's 3-D geometry, local metres.

    Attributes
    ----------
    buildings
        One triangle mesh of every extruded building: ``x``, ``y``, ``z`` (vertices) and ``i``, ``j``,
        ``k`` (the vertex indices of each triangle), Plotly ``mesh3d``'s fields.
    streets, water, parks
        Polylines ``x``, ``y`` (drawn at z = 0) with None between two lines.
    footprints, heights
        The building footprints (shapely polygons, local metres) and their heights, for `roof_below`.
    """

    buildings: dict[str, list[Any]] = field(default_factory=lambda: {k: [] for k in "xyzijk"})
    streets: dict[str, list[float | None]] = field(default_factory=_empty_lines)
    water: dict[str, list[float | None]] = field(default_factory=_empty_lines)
    parks: dict[str, list[float | None]] = field(default_factory=_empty_lines)
    footprints: NDArray[np.object_] = field(default_factory=lambda: np.empty(0, dtype=object))
    heights: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))

    @property
    def zmax(self) -> float:
        """The tallest building, metres (0 without buildings)."""
        return float(self.heights.max()) if len(self.heights) else 0.0

    def as_dict(self) -> dict[str, Any]:
        """``buildings``, ``streets``, ``water`` and ``parks`` as the page's ``/api/city`` sends them."""
        return {"buildings": self.buildings, "streets": self.streets, "water": self.water, "parks": self.parks}

    @cached_property
    def _tree(self) -> shapely.STRtree:
        """The footprints' search tree, built on first use (cached_property writes past the frozen
        dataclass's __setattr__, into the instance's __dict__)."""
        return shapely.STRtree(self.footprints)

    def roof_below(self, x: Sequence[float] | NDArray[np.float64], y: Sequence[float] | NDArray[np.float64]
                   ) -> NDArray[np.float64]:
        """The height of what is under each point: the tallest roof whose footprint holds it, else 0
        (the ground; the planning box's ground is flat at z = 0).

        Examples
        --------
        >>> frame = LocalFrame.from_bbox(west=24.940, south=60.170, east=24.942, north=60.171)
        >>> (lat0, lat1), (lon0, lon1) = frame.to_geodetic([40, 60], [40, 60])[:2]
        >>> box = [[lon0, lat0], [lon1, lat0], [lon1, lat1], [lon0, lat1], [lon0, lat0]]
        >>> city = {"type": "FeatureCollection", "features": [{"type": "Feature",
        ...         "geometry": {"type": "Polygon", "coordinates": [box]},
        ...         "properties": {"kind": "building", "height": 25.0}}]}
        >>> city_scene(city, frame=frame).roof_below([50.0, 10.0], [50.0, 10.0]).round(1).tolist()
        [25.0, 0.0]
        """
        pts = cast(NDArray[np.object_], shapely.points(np.asarray(x, dtype=float), np.asarray(y, dtype=float)))
        out = np.zeros(len(pts))
        if not len(self.footprints) or not len(pts):
            return out
        point_i, poly_i = self._tree.query(pts, predicate="intersects")
        np.maximum.at(out, point_i, self.heights[poly_i])
        return out


def _rings(geometry: Mapping[str, Any]) -> list[list[list[list[float]]]]:
    """A Polygon's or MultiPolygon's polygons, each a list of rings (shell first)."""
    kind, coords = geometry.get("type"), geometry.get("coordinates") or []
    if kind == "Polygon":
        return [coords]
    if kind == "MultiPolygon":
        return list(coords)
    return []


def _lines(geometry: Mapping[str, Any]) -> list[list[list[float]]]:
    """A line's or area's coordinate lists: LineString, MultiLineString, and polygon rings (outlines)."""
    kind, coords = geometry.get("type"), geometry.get("coordinates") or []
    if kind == "LineString":
        return [coords]
    if kind == "MultiLineString":
        return list(coords)
    return [ring for polygon in _rings(geometry) for ring in polygon]


def _height(properties: Mapping[str, Any]) -> float:
    try:
        h = float(properties.get("height"))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return _DEFAULT_HEIGHT
    return h if np.isfinite(h) and h > 0 else _DEFAULT_HEIGHT


def _polylines(lines: list[list[list[float]]], frame: LocalFrame) -> dict[str, list[float | None]]:
    """Lines in lon/lat → local x, y with a NaN (null) row between two lines, in one projection call."""
    lines = [line for line in lines if len(line) >= 2]
    if not lines:
        return _empty_lines()
    sizes = np.array([len(line) for line in lines])
    lonlat = np.full((int(sizes.sum()) + len(lines) - 1, 2), np.nan)
    # each line's rows, then one separator row: line k starts after the k rows of separators before it
    starts = np.concatenate([[0], np.cumsum(sizes[:-1] + 1)])
    rows = np.concatenate([np.arange(s, s + n) for s, n in zip(starts, sizes, strict=True)])
    lonlat[rows] = np.concatenate([np.asarray(line, dtype=float)[:, :2] for line in lines])
    x, y, _ = frame.to_local(lonlat[:, 1], lonlat[:, 0])
    x[np.isnan(lonlat[:, 0])] = np.nan
    y[np.isnan(lonlat[:, 0])] = np.nan
    return {"x": _round_list(x), "y": _round_list(y)}


def _mesh(polygons: list[list[list[list[float]]]], heights: NDArray[np.float64], frame: LocalFrame
          ) -> tuple[dict[str, list[Any]], NDArray[np.object_]]:
    """The extruded buildings as one mesh, and their footprints in local metres."""
    rings = [np.asarray(ring, dtype=float)[:, :2] for polygon in polygons for ring in polygon]
    ring_polygon = np.repeat(np.arange(len(polygons)), [len(p) for p in polygons])
    sizes = np.array([len(r) for r in rings])
    keep = sizes >= 4  # a closed ring needs three corners and the repeated first one
    if not keep.all():
        rings = [r for r, k in zip(rings, keep, strict=True) if k]
        ring_polygon, sizes = ring_polygon[keep], sizes[keep]
    if not rings:
        return {k: [] for k in "xyzijk"}, np.empty(0, dtype=object)
    lonlat = np.concatenate(rings)
    vx, vy, _ = frame.to_local(lonlat[:, 1], lonlat[:, 0])
    ring_of = np.repeat(np.arange(len(rings)), sizes)
    vertex_polygon = ring_polygon[ring_of]
    n = len(vx)
    top = heights[vertex_polygon]
    # walls: the edge g → g+1 of a ring is two triangles over its bottom (g) and top (n + g) corners
    g = np.flatnonzero(ring_of[:-1] == ring_of[1:])
    # Every face is wound counter-clockwise seen from outside the building, so that a viewer can skip
    # the faces turned away from it (back-face culling: software WebGL pays for every triangle it
    # rasterises). The walls above face the right of the ring's direction: outwards for a
    # counter-clockwise shell and into the courtyard for a clockwise hole; OSM rings go either way.
    twice_area = np.bincount(ring_of[g], weights=vx[g] * vy[g + 1] - vx[g + 1] * vy[g], minlength=len(rings))
    is_shell = np.r_[True, ring_polygon[1:] != ring_polygon[:-1]]  # a polygon's first ring
    flip = ((twice_area > 0) != is_shell)[ring_of[g]]
    walls = np.concatenate([np.stack([g, g + 1, n + g + 1], axis=1), np.stack([g, n + g + 1, n + g], axis=1)])
    walls[np.r_[flip, flip]] = walls[np.r_[flip, flip]][:, [0, 2, 1]]
    # footprints: shell first, then its holes, grouped by polygon; repaired where OSM outlines cross
    ring_geoms = cast(NDArray[np.object_], shapely.linearrings(np.stack([vx, vy], axis=1), indices=ring_of))
    first = np.r_[True, ring_polygon[1:] != ring_polygon[:-1]]
    present = ring_polygon[first]
    footprints = np.empty(len(present), dtype=object)
    shapely.polygons(ring_geoms, indices=np.cumsum(first) - 1, out=footprints)
    bad = ~shapely.is_valid(footprints)
    if bad.any():
        footprints[bad] = shapely.make_valid(footprints[bad], method="structure", keep_collapsed=False)
    # roofs: each triangle's corners are footprint corners, i.e. wall-top vertices of that polygon
    triangles, owner = shapely.get_parts(shapely.constrained_delaunay_triangles(footprints), return_index=True)
    tri_xy = shapely.get_coordinates(shapely.get_exterior_ring(triangles)).reshape(-1, 4, 2)[:, :3]
    tri_polygon = np.repeat(present[owner], 3)
    keys = np.concatenate([np.column_stack([vertex_polygon, vx, vy]),
                           np.column_stack([tri_polygon, tri_xy.reshape(-1, 2)])])
    _, first_of, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    corner = first_of[inverse.reshape(-1)[n:]]
    extra = corner >= n  # a corner the repair added: a vertex of its own
    extra_xy = tri_xy.reshape(-1, 2)[extra]
    roof_index = np.where(extra, 2 * n + np.cumsum(extra) - 1, n + corner)
    x = np.concatenate([vx, vx, extra_xy[:, 0]])
    y = np.concatenate([vy, vy, extra_xy[:, 1]])
    z = np.concatenate([np.zeros(n), top, heights[tri_polygon[extra]]])
    roofs = roof_index.reshape(-1, 3)
    a, b, c = tri_xy[:, 0], tri_xy[:, 1], tri_xy[:, 2]
    down = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) < 0
    roofs[down] = roofs[down][:, [0, 2, 1]]  # roofs face up
    faces = np.concatenate([walls, roofs])
    mesh = {"x": _rounded(x).tolist(), "y": _rounded(y).tolist(), "z": _rounded(z).tolist(), "i": faces[:, 0].tolist(), "j": faces[:, 1].tolist(),
            "k": faces[:, 2].tolist()}
    return mesh, footprints


def city_scene(city: Mapping[str, Any] | None, *, frame: LocalFrame) -> CityScene:
    """The 3-D scene of a run's city: building mesh, street, water and park lines, local metres.

    Parameters
    ----------
    city
        A GeoJSON FeatureCollection in lon/lat whose features carry ``kind`` (``building`` with a
        ``height`` in metres above ground, ``street``, ``water``, ``park``), as ``RunLog.city``; None
        (a log without a city) gives an empty scene. Features of other kinds are left out.
    frame
        The run's local frame (its ``/run/maps`` summary).

    Returns
    -------
    CityScene

    Examples
    --------
    An L-shaped building (concave: its roof needs a real triangulation) and a street:

    >>> frame = LocalFrame.from_bbox(west=24.940, south=60.170, east=24.943, north=60.172)
    >>> def geo(xy):
    ...     lat, lon, _ = frame.to_geodetic(*zip(*xy))
    ...     return [[float(a), float(b)] for a, b in zip(lon, lat)]
    >>> ell = geo([(10, 10), (50, 10), (50, 20), (20, 20), (20, 50), (10, 50), (10, 10)])
    >>> city = {"type": "FeatureCollection", "features": [
    ...     {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ell]},
    ...      "properties": {"kind": "building", "height": 12.0}},
    ...     {"type": "Feature", "geometry": {"type": "LineString", "coordinates": geo([(0, 60), (100, 60)])},
    ...      "properties": {"kind": "street", "class": "residential"}}]}
    >>> scene = city_scene(city, frame=frame)
    >>> len(scene.buildings["i"]), max(scene.buildings["z"])   # 6 walls × 2 + 4 roof triangles
    (16, 12.0)
    >>> scene.streets["x"]
    [0.0, 100.0]
    >>> scene.roof_below([15.0, 40.0], [40.0, 40.0]).tolist()   # inside the L, and in its notch
    [12.0, 0.0]
    """
    if not city:
        return CityScene()
    polygons: list[list[list[list[float]]]] = []
    heights: list[float] = []
    lines: dict[str, list[list[list[float]]]] = {"street": [], "water": [], "park": []}
    for feature in city.get("features") or []:
        geometry = feature.get("geometry") or {}
        properties = feature.get("properties") or {}
        kind = properties.get("kind")
        if kind == "building":
            parts = [[ring for ring in polygon if len(ring) >= 4] for polygon in _rings(geometry)]
            parts = [p for p in parts if p]
            polygons += parts
            heights += [_height(properties)] * len(parts)
        elif kind in lines:
            lines[kind] += _lines(geometry)
    mesh, footprints = _mesh(polygons, np.asarray(heights, dtype=float), frame)
    return CityScene(buildings=mesh, streets=_polylines(lines["street"], frame),
                     water=_polylines(lines["water"], frame), parks=_polylines(lines["park"], frame),
                     footprints=footprints, heights=np.asarray(heights, dtype=float))
