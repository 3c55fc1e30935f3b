"""Start and goal of a planning run: ``LAT,LON[,ALT]`` text → checked local points.

ALT is metres above ground, default 0 (street level). A point inside a building footprint is refused
unless its altitude is at or above the roof (rooftop take-off or landing); points outside the box,
above its top, or equal to each other are refused too, each with a message saying which and where.

Default pairs per city are the public pairs of ``../shared/maps/scenarios.json``, hard-coded here so
the defaults work without that folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import InputError
from missionplanner.grids import MapSet
from missionplanner.settings import Settings

# name, start (lat, lon), goal (lat, lon): from ../shared/maps/scenarios.json
DEFAULT_PAIRS: dict[str, tuple[str, tuple[float, float], tuple[float, float]]] = {
    "helsinki": ("north-to-south-east", (60.17528, 24.94878), (60.17085, 24.95121)),
    "sf_downtown": ("soma-to-embarcadero", (37.78541, -122.39412), (37.79738, -122.39857)),
}

# two points closer than this are "the same point"
MIN_SEPARATION_M = 1.0


@dataclass(frozen=True)
class Endpoints:
    """Start and goal, geodetic (lat, lon, alt above ground) and local (x, y, z metres)."""

    start_geodetic: tuple[float, float, float]
    goal_geodetic: tuple[float, float, float]
    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    name: str | None = None


def parse_point(text: str, *, what: str = "point") -> tuple[float, float, float]:
    """``"LAT,LON"`` or ``"LAT,LON,ALT"`` → (lat, lon, alt); ALT defaults to 0.

    Raises
    ------
    InputError
        Wrong number of fields, non-numbers, latitude/longitude out of range, negative altitude.
    """
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) not in (2, 3):
        raise InputError(f"{what} {text!r}: expected LAT,LON or LAT,LON,ALT (degrees, metres above ground)")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{what} {text!r}: LAT, LON and ALT must be numbers") from None
    if not all(np.isfinite(values)):
        raise InputError(f"{what} {text!r}: values must be finite")
    lat, lon = values[0], values[1]
    alt = values[2] if len(values) == 3 else 0.0
    if not -90.0 <= lat <= 90.0:
        hint = " (swapped? LAT comes first, then LON)" if -90.0 <= lon <= 90.0 else ""
        raise InputError(f"{what} {text!r}: latitude {lat} is outside [-90, 90]{hint}")
    if not -180.0 <= lon <= 180.0:
        raise InputError(f"{what} {text!r}: longitude {lon} is outside [-180, 180]")
    if alt < 0:
        raise InputError(f"{what} {text!r}: altitude {alt} m is below the ground (must be ≥ 0)")
    return lat, lon, alt


def city_key(city: str | Path) -> str:
    """The key of `DEFAULT_PAIRS` for a ``--city`` value: ``helsinki`` or a file's stem."""
    s = str(city)
    return "helsinki" if s.lower() == "helsinki" else Path(s).stem.lower()


def default_pair(city: str | Path) -> tuple[str, tuple[float, float, float], tuple[float, float, float]]:
    """The default (name, start, goal) for a city.

    Raises
    ------
    InputError
        When the city has no default pair: pass ``--start`` and ``--goal``.
    """
    key = city_key(city)
    if key not in DEFAULT_PAIRS:
        raise InputError(f"no default start/goal for {str(city)!r} (defaults exist for "
                         f"{', '.join(sorted(DEFAULT_PAIRS))}): give --start LAT,LON[,ALT] and --goal")
    name, s, g = DEFAULT_PAIRS[key]
    return name, (s[0], s[1], 0.0), (g[0], g[1], 0.0)


def check_point(maps: MapSet, point: tuple[float, float, float], *, what: str) -> NDArray[np.float64]:
    """A geodetic point → local metres, checked against the box and the buildings.

    Raises
    ------
    InputError
        Outside the box's footprint, above its top, or inside a building footprint below the roof.
    """
    lat, lon, alt = point
    x, y, z = (float(v) for v in maps.frame.to_local(lat, lon, alt))
    ex, ey, top = maps.spec.extent
    label = f"{what} {lat:.6f},{lon:.6f},{alt:g}"
    if not (0.0 <= x <= ex and 0.0 <= y <= ey):
        w, s, e, n = maps.frame.bbox
        sx, sy, _ = (float(v) for v in maps.frame.to_local(lon, lat, alt)) if abs(lon) <= 90 else (-1.0, -1.0, 0)
        swapped = (f"; swapped? {lon:.6f},{lat:.6f} (LAT first) lies in the box"
                   if 0.0 <= sx <= ex and 0.0 <= sy <= ey else "")
        raise InputError(f"{label} lies outside the planning box W,S,E,N = {w:.5f},{s:.5f},{e:.5f},{n:.5f} "
                         f"(local {x:.0f}, {y:.0f} m; the box is {ex:g} x {ey:g} m){swapped}")
    if z > top:
        raise InputError(f"{label}: altitude {z:g} m is above the box top {top:g} m")
    rx, ry = maps.height.spec.resolution[:2]
    i = int(np.clip(round(x / rx), 0, maps.buildings.shape[0] - 1))
    j = int(np.clip(round(y / ry), 0, maps.buildings.shape[1] - 1))
    roof = float(maps.height.data[i, j])
    if bool(maps.buildings[i, j]) and z < roof:
        # a roof at or above the box top cannot be a take-off or landing point: ALT ≥ roof is refused above
        rooftop = (f"give ALT ≥ {roof:g} for a rooftop take-off" if roof < top else
                   f"its roof is not below the box top {top:g} m, so a rooftop point needs --top above "
                   f"{roof:g} m as well as ALT ≥ {roof:g}")
        raise InputError(f"{label} is inside a building footprint below its roof ({roof:g} m above ground): "
                         f"move the point to the street, or {rooftop}")
    return np.array([x, y, z])


def _as_point(point: str | Sequence[float], *, what: str) -> tuple[float, float, float]:
    """Text through `parse_point`; a (lat, lon) or (lat, lon, alt) sequence with ALT defaulting to 0."""
    if isinstance(point, str):
        return parse_point(point, what=what)
    values = tuple(map(float, point))
    if len(values) == 2:
        return values[0], values[1], 0.0
    lat, lon, alt = values
    return lat, lon, alt


def resolve_endpoints(maps: MapSet, *, start: str | Sequence[float] | None,
                      goal: str | Sequence[float] | None,
                      city: str | Path | None = None) -> Endpoints:
    """Start and goal from text (or tuples), or the city's default pair when both are ``None``.

    Raises
    ------
    InputError
        Only one of start/goal given, a malformed or misplaced point, or start equal to goal.

    Examples
    --------
    On the maps of a two-building block (`missionplanner.samples.block_osm`): a start
    on the ground and a goal on the 30 m roof of the apartment house; the same goal at 10 m is refused:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> ends = resolve_endpoints(maps, start="60.1701,24.9402", goal="60.1709,24.9410,30")  # on the roof
    >>> ends.start.round().tolist(), ends.goal.round().tolist()                  # local x, y, z metres
    ([10.0, 10.0, 0.0], [54.0, 99.0, 30.0])
    >>> resolve_endpoints(maps, start="60.1701,24.9402", goal="60.1709,24.9410,10")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: goal ... is inside a building footprint below its roof (30 m...
    >>> tmp.cleanup()
    """
    name = None
    if start is None and goal is None:
        if city is None:
            raise InputError("give --start and --goal (no city to take a default pair from)")
        name, s, g = default_pair(city)
    elif start is None or goal is None:
        raise InputError("give both --start and --goal, or neither for the city's default pair")
    else:
        s = _as_point(start, what="start")
        g = _as_point(goal, what="goal")
    ls = check_point(maps, s, what="start")
    lg = check_point(maps, g, what="goal")
    if float(np.linalg.norm(ls - lg)) < MIN_SEPARATION_M:
        raise InputError(f"start and goal are the same point ({np.linalg.norm(ls - lg):.2f} m apart, "
                         f"need ≥ {MIN_SEPARATION_M:g} m)")
    return Endpoints(start_geodetic=s, goal_geodetic=g, start=ls, goal=lg, name=name)


def check_flight_height(settings: Settings) -> None:
    """Refuse a box lower than the minimum flight height: no path could cruise in it.

    Raises
    ------
    InputError
        ``top`` ≤ ``min_flight_height``.
    """
    if settings.top <= settings.min_flight_height:
        raise InputError(f"--top {settings.top:g}: the box is not higher than the minimum flight height "
                         f"{settings.min_flight_height:g} m, so no path can cruise in it; raise --top, or lower "
                         f"the minimum with --set min_flight_height=M")
