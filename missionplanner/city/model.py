"""`CityModel`, the city as the maps need it, and `finish_city`, which puts one together from the
classified frames with its load report and radio towers."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import geopandas as gpd
import pandas as pd

from missionplanner.city.towers import choose_towers
from missionplanner.errors import DataError
from missionplanner.settings import Settings

__all__ = ["CRS", "CityModel", "finish_city"]

CRS = "EPSG:4326"

@dataclass
class CityModel:
    """One city as the maps need it; geometries in lon/lat degrees (EPSG:4326).

    Parameters
    ----------
    name
        Where it came from, for messages (``"helsinki"``, a file name, a place).
    buildings
        Footprints: columns ``geometry`` (Polygon/MultiPolygon), ``height`` (m), ``height_rule``
        (``"height"``, ``"levels"`` or ``"default"``), ``use`` (building/amenity value), ``sensitive``
        (bool), ``sensitive_reason`` (the tag that made it sensitive, or ``""``), ``osm_id``.
    obstacles
        Tall ``man_made`` structures, ``building:part`` volumes with a height or levels of their
        own, and buildings mapped only as a node: ``geometry`` (Point or Polygon), ``height`` (m),
        ``height_rule``, ``kind`` (the ``man_made`` value, ``"building:part"`` or
        ``"building:node"``), ``osm_id``. They raise the height map; only footprints count for the
        risk map.
    streets
        ``geometry`` (LineString), ``highway`` (class), ``osm_id``.
    railways
        ``geometry`` (LineString), ``railway``, ``osm_id``.
    areas
        landuse/leisure/natural polygons: ``geometry``, ``kind`` (water, park, residential, industrial,
        other), ``tag`` (``key=value``), ``osm_id``.
    towers
        Radio towers: ``lon``, ``lat`` (degrees), ``height`` (m, from the data or NaN), ``source``.
        Towers outside the box count: their signal reaches in.
    bounds
        The data's declared box (W, S, E, N), degrees, or ``None``.
    report
        Counts: elements by kind, height rules used, sensitive reasons, dropped/repaired elements,
        tower source and fallbacks.
    source_hash
        sha256 of the input file(s), for the map cache; ``None`` for online data.

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.city import load_city
    >>> from missionplanner.samples import block_osm
    >>> tmp = tempfile.TemporaryDirectory()
    >>> city = load_city(block_osm(tmp.name))
    >>> print(city.summary())
    city block.osm: 2 buildings (height 1, levels 1, default 0), 1 sensitive, 1 tall obstacles (mast 1)
      1 streets, 0 railways, 0 areas ()
      1 radio towers from OSM man_made=mast|tower with tower:type=communication
    >>> city.extent()                      # W, S, E, N of the buildings
    (24.9405, 60.1706, 24.9435, 60.1712)
    >>> tmp.cleanup()
    """

    name: str
    buildings: gpd.GeoDataFrame
    obstacles: gpd.GeoDataFrame
    streets: gpd.GeoDataFrame
    railways: gpd.GeoDataFrame
    areas: gpd.GeoDataFrame
    towers: pd.DataFrame
    bounds: tuple[float, float, float, float] | None = None
    report: dict[str, Any] = field(default_factory=dict)
    source_hash: str | None = None

    def streets_by_class(self) -> dict[str, gpd.GeoDataFrame]:
        """The streets grouped by their ``highway`` class."""
        # pandas-stubs types the groups of a GeoDataFrame as plain DataFrames; they are GeoDataFrames
        return {str(k): g for k, g in self.streets.groupby("highway")}  # type: ignore[misc]

    def extent(self) -> tuple[float, float, float, float]:
        """The buildings' extent (W, S, E, N), degrees; the box when nothing else declares one."""
        if self.buildings.empty:
            raise DataError(f"{self.name}: no buildings, so no extent to plan in; give --bbox")
        w, s, e, n = self.buildings.total_bounds
        return float(w), float(s), float(e), float(n)

    def summary(self) -> str:
        """Counts in a few lines, for the CLI."""
        r = self.report
        rules = ", ".join(f"{k} {v}" for k, v in r.get("height_rules", {}).items())
        lines = [f"city {self.name}: {len(self.buildings)} buildings ({rules}), "
                 f"{int(self.buildings['sensitive'].sum()) if len(self.buildings) else 0} sensitive, "
                 f"{len(self.obstacles)} tall obstacles"
                 + (f" ({', '.join(f'{k} {v}' for k, v in r['obstacle_kinds'].items())})"
                    if r.get("obstacle_kinds") else ""),
                 f"  {len(self.streets)} streets, {len(self.railways)} railways, {len(self.areas)} areas "
                 f"({', '.join(f'{k} {v}' for k, v in r.get('area_kinds', {}).items())})",
                 f"  {len(self.towers)} radio towers from {r.get('tower_source', '?')}"]
        rep = r.get("repairs", {})
        if any(rep.values()):
            lines.append("  repaired clipped data: " + ", ".join(f"{k} {v}" for k, v in rep.items() if v))
        for msg in r.get("messages", []):
            lines.append(f"  note: {msg}")
        return "\n".join(lines)


def finish_city(name: str, parts: dict[str, Any], *, bounds: tuple[float, float, float, float] | None,
                towers: Path | None, settings: Settings, source_hash: str | None,
                repairs: dict[str, int]) -> CityModel:
    """A `CityModel` from the frames of `missionplanner.city.classify.city_frames`: counts the
    elements, height rules, sensitive reasons and repairs into the report and chooses the towers
    (`missionplanner.city.towers.choose_towers`)."""
    report: dict[str, Any] = {"messages": []}
    b = parts["buildings"]
    report["buildings"] = len(b)
    report["height_rules"] = {r: int((b["height_rule"] == r).sum()) for r in ("height", "levels", "default")}
    report["sensitive"] = int(b["sensitive"].sum()) if len(b) else 0
    reasons = Counter(b.loc[b["sensitive"], "sensitive_reason"]) if len(b) else Counter()
    report["sensitive_by"] = dict(reasons.most_common())
    report["obstacles"] = len(parts["obstacles"])
    report["obstacle_kinds"] = (dict(Counter(parts["obstacles"]["kind"]).most_common())
                                if len(parts["obstacles"]) else {})
    report["streets"] = len(parts["streets"])
    report["railways"] = len(parts["railways"])
    report["area_kinds"] = dict(Counter(parts["areas"]["kind"])) if len(parts["areas"]) else {}
    report["repairs"] = {k: int(v) for k, v in sorted(repairs.items())}
    tw = choose_towers(parts["osm_towers"], parts["any_masts"], towers, name=name, settings=settings,
                       report=report)
    report["towers"] = len(tw)
    return CityModel(name=name, buildings=b, obstacles=parts["obstacles"], streets=parts["streets"],
                     railways=parts["railways"], areas=parts["areas"], towers=tw, bounds=bounds,
                     report=report, source_hash=source_hash)

