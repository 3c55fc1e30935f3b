"""Repairing clipped OSM data: polygons from the member ways a multipolygon still has (open chains
closed along the cut), valid rings, and `repair_osm_file`, a copy of a file that osmnx's readers accept.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon

from missionplanner.errors import DataError, InputError
from missionplanner.fileio import atomic_path

__all__ = ["assemble_relation", "polygonal", "repair_osm_file", "ring_polygon"]


def assemble_relation(members: list[tuple[int, str]], way_coords: dict[int, np.ndarray]
                       ) -> tuple[Polygon | MultiPolygon | None, int]:
    """Polygon of a multipolygon relation from the member ways present, and how many members are
    missing (≥ 1 also when open chains had to be closed at the cut). Closed rings come from
    polygonizing the member lines, open ones from `_close_open_chains`."""
    outer: list[LineString] = []
    inner: list[LineString] = []
    missing = 0
    for ref, role in members:
        c = way_coords.get(ref)
        if c is None:
            missing += 1
            continue
        (inner if role == "inner" else outer).append(LineString(c))
    if not outer:
        return None, missing
    polys = list(shapely.polygonize(outer).geoms)
    # clipping either leaves member refs to absent ways or removes the members: both leave open chains
    closed_at_cut = _close_open_chains(outer)
    if closed_at_cut:
        polys += closed_at_cut
        missing = max(missing, 1)
    if not polys:
        return None, missing
    shape = shapely.union_all([shapely.make_valid(p) for p in polys])
    if inner:
        holes = list(shapely.polygonize(inner).geoms)
        if holes:
            shape = shape.difference(shapely.union_all(holes))
    return polygonal(shape), missing


def _close_open_chains(lines: list[LineString]) -> list[Polygon]:
    """Rings from the open chains a clipped multipolygon leaves: merge the member lines into chains,
    then walk from each chain's end to the nearest free end of another chain until the walk returns to
    its start (a river's two banks become one polygon cut at the extract's edge)."""
    merged = shapely.line_merge(shapely.union_all(lines))
    chains = [np.asarray(g.coords) for g in getattr(merged, "geoms", [merged])
              if isinstance(g, LineString) and not g.is_closed and len(g.coords) >= 2]
    polys: list[Polygon] = []
    used = [False] * len(chains)
    for start in range(len(chains)):
        if used[start]:
            continue
        used[start] = True
        ring = [chains[start]]
        while True:
            end = ring[-1][-1]
            best, best_d, flip = -1, np.inf, False
            for k, c in enumerate(chains):
                if used[k]:
                    continue
                d0, d1 = np.hypot(*(c[0] - end)), np.hypot(*(c[-1] - end))
                if min(d0, d1) < best_d:
                    best, best_d, flip = k, min(d0, d1), d1 < d0
            # close when the ring's own start is nearer than any other free chain end
            if best < 0 or np.hypot(*(ring[0][0] - end)) <= best_d:
                break
            used[best] = True
            ring.append(chains[best][::-1] if flip else chains[best])
        pts = np.vstack(ring)
        if len(pts) >= 3:
            poly = ring_polygon(np.vstack([pts, pts[:1]]))
            if poly is not None:
                polys.extend(getattr(poly, "geoms", [poly]))
    return polys


def polygonal(geom: Any) -> Polygon | MultiPolygon | None:
    """The polygonal part of a geometry (make_valid may return collections), or None."""
    if geom is None or geom.is_empty:
        return None
    if isinstance(geom, (Polygon, MultiPolygon)):
        return geom
    parts = [g for g in getattr(geom, "geoms", []) if isinstance(g, (Polygon, MultiPolygon))]
    if not parts:
        return None
    # the union of polygonal parts is polygonal; shapely types every union as BaseGeometry
    return cast(Polygon | MultiPolygon, shapely.union_all(parts))


def ring_polygon(coords: np.ndarray) -> Polygon | MultiPolygon | None:
    if len(coords) < 4:
        return None
    ring = Polygon(coords)
    poly = ring if ring.is_valid else polygonal(shapely.make_valid(ring))
    if poly is None or poly.is_empty or poly.area == 0:
        return None
    return poly



def repair_osm_file(source: str | Path, target: str | Path) -> dict[str, int]:
    """Write a copy of an OSM file that osmnx's readers accept: the pyosmium pre-filter of
    ``../shared/maps/PROVENANCE.md``. Drops ways with fewer than two node refs or with a ref to a node
    not in the file, then relations with a member not in the file (repeated until stable, since
    dropping a relation can orphan a parent). The target is written atomically; its format follows
    its suffix (``.osm`` XML, ``.pbf``).

    `load_city` does not need this (it repairs on the fly); it is for osmnx's ``features_from_xml`` and
    ``graph_from_xml``, which fail on clipped extracts.

    Returns
    -------
    dict
        ``ways_dropped``, ``relations_dropped`` and what was kept.

    Examples
    --------
    An extract clipped through way 11 (its node 3 is outside), and a multipolygon made of it:

    >>> import tempfile
    >>> from pathlib import Path
    >>> tmp = tempfile.TemporaryDirectory()
    >>> clipped = Path(tmp.name) / "clipped.osm"
    >>> _ = clipped.write_text(
    ...     '<osm version="0.6"><node id="1" lat="60.17" lon="24.94"/><node id="2" lat="60.171" lon="24.94"/>'
    ...     '<way id="10"><nd ref="1"/><nd ref="2"/><tag k="highway" v="path"/></way>'
    ...     '<way id="11"><nd ref="1"/><nd ref="3"/><tag k="natural" v="water"/></way>'
    ...     '<relation id="20"><member type="way" ref="11" role="outer"/><tag k="type" v="multipolygon"/>'
    ...     '</relation></osm>')
    >>> repair_osm_file(clipped, Path(tmp.name) / "fixed.osm")
    {'ways_dropped': 1, 'ways_kept': 1, 'relations_dropped': 1, 'relations_kept': 0}
    >>> tmp.cleanup()
    """
    import osmium

    src, dst = Path(source), Path(target)
    if not src.is_file():
        raise InputError(f"OSM file {src} does not exist")
    nodes: set[int] = set()
    ways: dict[int, bool] = {}
    rels: dict[int, list[tuple[str, int]]] = {}

    def node(n: Any) -> None:
        nodes.add(n.id)

    def way(w: Any) -> None:
        refs = [r.ref for r in w.nodes]
        ways[w.id] = len(refs) >= 2 and all(r in nodes for r in refs)

    def relation(r: Any) -> None:
        rels[r.id] = [(m.type, m.ref) for m in r.members]

    try:
        osmium.make_simple_handler(node=node, way=way, relation=relation).apply_file(str(src))
    except RuntimeError as exc:
        raise DataError(f"{src}: not a readable OSM file ({exc})") from exc
    keep_rel = dict.fromkeys(rels, True)
    changed = True
    while changed:
        changed = False
        for rid, members in rels.items():
            if not keep_rel[rid]:
                continue
            ok = all((t == "n" and ref in nodes) or (t == "w" and ways.get(ref, False))
                     or (t == "r" and keep_rel.get(ref, False)) for t, ref in members)
            if not ok:
                keep_rel[rid] = False
                changed = True
    with atomic_path(dst) as tmp:
        writer = osmium.SimpleWriter(str(tmp))
        try:
            for obj in osmium.FileProcessor(str(src)):
                # pyosmium's stubs include changesets, which FileProcessor yields only when asked to
                if obj.is_way() and not ways.get(obj.id, False):  # type: ignore[union-attr]
                    continue
                if obj.is_relation() and not keep_rel.get(obj.id, False):  # type: ignore[union-attr]
                    continue
                writer.add(obj)
        finally:
            writer.close()
    return {"ways_dropped": sum(not v for v in ways.values()), "ways_kept": sum(ways.values()),
            "relations_dropped": sum(not v for v in keep_rel.values()), "relations_kept": sum(keep_rel.values())}
