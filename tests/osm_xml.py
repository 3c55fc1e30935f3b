"""Writes small synthetic cities as OSM XML in a local metric frame (for the city and map tests)."""

from __future__ import annotations

from pathlib import Path

from missionplanner.geo import LocalFrame


class OsmXml:
    """Nodes, ways and relations placed in local metres of ``frame``, written as one OSM file."""

    def __init__(self, frame: LocalFrame) -> None:
        self.frame = frame
        self.nodes: list[str] = []
        self.ways: list[str] = []
        self.relations: list[str] = []

    @staticmethod
    def _tags(tags: dict[str, str] | None) -> str:
        return "".join(f'<tag k="{k}" v="{v}"/>' for k, v in (tags or {}).items())

    def node(self, x: float, y: float, tags: dict[str, str] | None = None) -> int:
        nid = len(self.nodes) + 1
        lat, lon, _ = self.frame.to_geodetic(x, y)
        self.nodes.append(f'<node id="{nid}" version="1" lat="{float(lat):.8f}" lon="{float(lon):.8f}">'
                          f"{self._tags(tags)}</node>")
        return nid

    def way(self, wid: int, refs: list[int], tags: dict[str, str]) -> None:
        nd = "".join(f'<nd ref="{r}"/>' for r in refs)
        self.ways.append(f'<way id="{wid}" version="1">{nd}{self._tags(tags)}</way>')

    def rect(self, wid: int, box: tuple[float, float, float, float], tags: dict[str, str]) -> None:
        """A closed way around the axis-aligned box ``(x0, y0, x1, y1)``."""
        x0, y0, x1, y1 = box
        ids = [self.node(x0, y0), self.node(x1, y0), self.node(x1, y1), self.node(x0, y1)]
        self.way(wid, ids + ids[:1], tags)

    def write(self, path: Path, bounds: tuple[float, float, float, float]) -> Path:
        """The file at ``path``, with ``<bounds>`` from ``bounds`` = (W, S, E, N) in degrees."""
        w, s, e, n = bounds
        xml = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="test">',
               f'<bounds minlat="{s}" minlon="{w}" maxlat="{n}" maxlon="{e}"/>',
               *self.nodes, *self.ways, *self.relations, "</osm>"]
        path.write_text("\n".join(xml))
        return path
