"""The city of a run's box as GeoJSON (``/geo/city``): buildings with heights, streets, water and parks,
so that a run log is enough to draw the run in 3-D without the city data or the network.

`city_features` turns a `missionplanner.city.CityModel` into a FeatureCollection in lon/lat, cut to
the box of the run's frame; `city_layer` gets one for a run's maps: from the city model when the caller
has it (it was loaded to build the maps), else from a small file beside the maps' cache entry, else by
loading the city once (and writing that file). Coordinates are rounded to 1e-6 degrees (about 0.1 m),
which keeps the layer small; heights to 0.1 m.

Features (``properties``):

- buildings: Polygon or MultiPolygon, ``{"kind": "building", "height": m above ground}``; tall
  structures mapped as polygons (``building:part`` with a height of its own, towers) are buildings too,
  with ``"part": <their kind>``;
- streets: LineString or MultiLineString cut to the box, ``{"kind": "street", "class": <highway>}``;
- water and parks: Polygon or MultiPolygon cut to the box, ``{"kind": "water"}`` / ``{"kind": "park"}``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import orjson

from missionplanner.errors import MissionPlannerError

if TYPE_CHECKING:
    from missionplanner.city import CityModel
    from missionplanner.grids import MapSet

__all__ = ["CITY_DECIMALS", "CITY_LAYER_VERSION", "city_features", "city_layer", "city_layer_file", "city_layer_json"]

#: decimals of the layer's degrees: 1e-6° is 0.11 m of latitude, finer than the maps' 4 m cells
CITY_DECIMALS = 6
#: the layer's own version, in its cache file's name: bump when the features change
CITY_LAYER_VERSION = 1
_AREA_KINDS = ("water", "park")
#: how a layer's JSON text begins and ends, as `city_features` orders its keys and the cache file is written
_LAYER_HEAD, _LAYER_TAIL = b'{"type":"FeatureCollection",', b"]}"


def _features(geoms: Any, props: list[dict[str, Any]]) -> list[bytes]:
    """One GeoJSON Feature (as JSON bytes) per geometry, with shapely writing the geometries."""
    import shapely

    if not len(geoms):
        return []
    texts = shapely.to_geojson(np.asarray(geoms, dtype=object))
    return [b'{"type":"Feature","geometry":' + t.encode() + b',"properties":' + orjson.dumps(p) + b"}"
            for t, p in zip(texts, props, strict=True)]


def _rounded(geoms: Any, decimals: int) -> Any:
    import shapely

    return shapely.transform(np.asarray(geoms, dtype=object), lambda xy: np.round(xy, decimals))


def city_features(city: CityModel, frame: Any, *, decimals: int = CITY_DECIMALS) -> dict[str, Any]:
    """The buildings, streets, water and parks of ``city`` inside the box of ``frame`` as a GeoJSON
    FeatureCollection in lon/lat (see the module docstring for the features).

    Parameters
    ----------
    city
        The city model the maps were built from.
    frame
        The run's `missionplanner.geo.LocalFrame`: buildings that reach into its box are kept whole,
        lines and areas are cut to it.
    decimals
        Decimals of the degrees (default `CITY_DECIMALS`).

    Returns
    -------
    dict
        ``{"type": "FeatureCollection", "bbox": [W, S, E, N], "features": [...]}``.

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.city import load_city
    >>> from missionplanner.maps import frame_for
    >>> from missionplanner.samples import block_osm
    >>> tmp = tempfile.TemporaryDirectory()
    >>> city = load_city(block_osm(tmp.name))
    >>> layer = city_features(city, frame_for(city))
    >>> [(f["properties"]["kind"], f["properties"].get("height"), f["geometry"]["type"]) for f in layer["features"]]
    [('building', 30.0, 'Polygon'), ('building', 12.0, 'Polygon'), ('street', None, 'LineString')]
    >>> layer["features"][0]["geometry"]["coordinates"][0][0]
    [24.9405, 60.1706]
    >>> tmp.cleanup()
    """
    import shapely

    w, s, e, n = frame.bbox
    box = shapely.box(w, s, e, n)
    out: list[bytes] = []
    for frame_, part in ((city.buildings, None), (city.obstacles, "kind")):
        if not len(frame_):
            continue
        geoms = frame_.geometry.values
        keep = np.asarray(shapely.intersects(geoms, box)) & np.isin(shapely.get_type_id(geoms), (3, 6))
        if not keep.any():
            continue
        heights = np.round(frame_["height"].to_numpy(dtype=float)[keep], 1)
        parts = frame_[part].to_numpy()[keep] if part else [None] * int(keep.sum())
        props = [{"kind": "building", "height": float(h), **({"part": str(p)} if p is not None else {})}
                 for h, p in zip(heights, parts, strict=True)]
        out += _features(_rounded(geoms[keep], decimals), props)
    if len(city.streets):
        cut = shapely.clip_by_rect(city.streets.geometry.values, w, s, e, n)
        keep = ~np.asarray(shapely.is_empty(cut)) & np.isin(shapely.get_type_id(cut), (1, 5))
        out += _features(_rounded(cut[keep], decimals),
                         [{"kind": "street", "class": str(h)} for h in city.streets["highway"].to_numpy()[keep]])
    if len(city.areas):
        kinds = city.areas["kind"].to_numpy()
        sel = np.isin(kinds, _AREA_KINDS)
        cut = shapely.clip_by_rect(city.areas.geometry.values[sel], w, s, e, n)
        keep = ~np.asarray(shapely.is_empty(cut)) & np.isin(shapely.get_type_id(cut), (3, 6))
        out += _features(_rounded(cut[keep], decimals), [{"kind": str(k)} for k in kinds[sel][keep]])
    text = (b'{"type":"FeatureCollection","bbox":' + orjson.dumps([round(v, decimals) for v in (w, s, e, n)])
            + b',"features":[' + b",".join(out) + b"]}")
    result: dict[str, Any] = orjson.loads(text)
    return result


def city_layer_file(maps: MapSet) -> Path | None:
    """Where the city layer of ``maps`` is cached: beside their map cache entry
    (``<entry>.city-v1.json``), or None for maps that did not come through the cache."""
    meta = maps.metadata
    text = str(meta.get("cache", ""))
    entry = None
    if text.startswith("hit "):
        entry = text[len("hit "):]
    elif "saved " in text:
        entry = text.split("saved ", 1)[1]
    elif meta.get("cache_file"):
        entry = str(meta["cache_file"])
    if not entry:
        return None
    path = Path(entry)
    name = path.name.removesuffix(".npz")
    return path.with_name(f"{name}.city-v{CITY_LAYER_VERSION}.json")


def city_layer(source: str | Path | None, *, maps: MapSet, city: CityModel | None = None,
               settings: Any = None) -> dict[str, Any] | None:
    """The city layer of a run's box: from ``city`` when given, else the cache file beside the maps'
    cache entry (`city_layer_file`), else the city loaded from ``source`` (then cached there).

    Parameters
    ----------
    source
        The city source the maps were built from (a file or an embedded name; an online source is only
        used through ``city``, never queried again).
    maps
        The run's maps: their frame cuts the layer, their metadata finds the cache entry.
    city
        The city model, when the caller loaded it (a map cache miss, an online source).
    settings
        For loading the city (height rules); default `missionplanner.settings.DEFAULT`.

    Returns
    -------
    dict or None
        The FeatureCollection, or None when there is no way to have it (no city and no source file:
        maps built from arrays, an online source on a cache hit) or the source cannot be read.
    """
    cached = city_layer_file(maps)
    if city is None and cached is not None and cached.is_file():
        try:
            got: dict[str, Any] = orjson.loads(cached.read_bytes())
            return got
        except (OSError, orjson.JSONDecodeError):
            pass  # rebuilt below
    if city is None:
        if source is None:
            return None
        from missionplanner.city import load_city, resolve_source
        from missionplanner.settings import DEFAULT

        try:
            kind, path = resolve_source(source)
            if kind != "file":
                return None
            city = load_city(source, settings=settings if settings is not None else DEFAULT)
        except (MissionPlannerError, OSError):
            return None
    layer = city_features(city, maps.frame)
    if cached is not None and cached.parent.is_dir():
        from missionplanner.fileio import write_atomic

        try:
            write_atomic(cached, json.dumps(layer, separators=(",", ":")))
        except OSError:
            pass  # a read-only cache: the layer is still logged
    return layer


def is_layer_json(text: bytes) -> bool:
    """Whether ``text`` looks like a whole layer as this module writes it (its first key and its end):
    a cheap check, for text that was written atomically, not a parse."""
    return text.startswith(_LAYER_HEAD) and text.rstrip().endswith(_LAYER_TAIL)


def city_layer_json(source: str | Path | None, *, maps: MapSet, city: CityModel | None = None,
                    settings: Any = None) -> bytes | None:
    """`city_layer` as JSON text, for the run log: the cache file's bytes as they are when there is one,
    rather than parsed (about 1.7 MB on SF) to be encoded again.

    Parameters and the None case are those of `city_layer`.

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.maps import load_or_build_maps
    >>> from missionplanner.samples import block_osm
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = load_or_build_maps(block_osm(tmp.name), cache_dir=tmp.name, progress=False)
    >>> built = city_layer_json(block_osm(tmp.name), maps=maps)        # made once, cached beside the maps
    >>> again = city_layer_json(block_osm(tmp.name), maps=maps)        # the cached bytes
    >>> orjson.loads(again) == orjson.loads(built) == city_layer(None, maps=maps)
    True
    >>> tmp.cleanup()
    """
    cached = city_layer_file(maps)
    if city is None and cached is not None and cached.is_file():
        try:
            text = cached.read_bytes()
        except OSError:
            text = b""
        if is_layer_json(text):
            return text
    layer = city_layer(source, maps=maps, city=city, settings=settings)
    return None if layer is None else orjson.dumps(layer)
