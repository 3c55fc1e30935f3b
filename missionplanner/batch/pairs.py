"""The start/goal pairs of a batch: read from a file, drawn at random, and checked before any planning.

A PAIRS file is one of

- a JSON list of ``{"name", "start": [lat, lon(, alt)], "goal": [...]}``;
- the shared ``scenarios.json`` form ``{MAP: {"map": ..., "pairs": [...]}, ...}``, whose entry is the one
  named by ``pairs_key``, or else the one whose key or ``map`` file matches the city;
- a CSV with the columns ``name, start_lat, start_lon, start_alt, goal_lat, goal_lon, goal_alt`` (the alt
  columns optional, 0 m above ground when missing or empty).

Every problem of every row is collected and reported in one `PairsError`, so a user fixes a file in
one go rather than one error per run.
"""

from __future__ import annotations

import csv
import io
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import InputError
from missionplanner.grids import MapSet

__all__ = ["Pair", "PairsError", "read_pairs", "check_pairs", "generate_pairs", "clearance_map", "MIN_CLEARANCE",
           "INNER_FRACTION"]

# The reproduction's rule for random street-level pairs (benchmarks/reproduce.py): this far from every
# footprint, inside the middle 80 % of the box, so that a pair is neither in a building's shadow nor
# on the box's edge where the maps are clipped.
MIN_CLEARANCE = 12.0
INNER_FRACTION = 0.8

# a pair's name becomes its log's file name: keep it portable
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")
CSV_COLUMNS = ("name", "start_lat", "start_lon", "start_alt", "goal_lat", "goal_lon", "goal_alt")


class PairsError(InputError):
    """A PAIRS file or generated pair set that cannot be used; ``problems`` lists every bad row."""

    def __init__(self, message: str, problems: Sequence[str] = ()) -> None:
        self.problems = list(problems)
        text = message if not self.problems else message + ":\n  " + "\n  ".join(self.problems)
        super().__init__(text)


@dataclass(frozen=True)
class Pair:
    """One start/goal pair: geodetic (lat, lon in degrees, alt in metres above ground)."""

    name: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {"name": self.name, "start": list(self.start), "goal": list(self.goal)}


def _point(value: Any, where: str, problems: list[str]) -> tuple[float, float, float] | None:
    """[lat, lon(, alt)] → (lat, lon, alt), or None with the problem appended."""
    if (not isinstance(value, (list, tuple)) or len(value) not in (2, 3)
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in value)):
        problems.append(f"{where} must be [lat, lon] or [lat, lon, alt] numbers, got {value!r}")
        return None
    return _checked(tuple(float(c) for c in value), where, problems)


def _checked(values: Sequence[float], where: str, problems: list[str]) -> tuple[float, float, float] | None:
    lat, lon = values[0], values[1]
    alt = values[2] if len(values) == 3 else 0.0
    if not all(np.isfinite([lat, lon, alt])):
        problems.append(f"{where} {list(values)}: values must be finite")
    elif not -90.0 <= lat <= 90.0:
        hint = " (swapped? LAT comes first)" if -90.0 <= lon <= 90.0 else ""
        problems.append(f"{where}: latitude {lat:g} is outside [-90, 90]{hint}")
    elif not -180.0 <= lon <= 180.0:
        problems.append(f"{where}: longitude {lon:g} is outside [-180, 180]")
    elif alt < 0:
        problems.append(f"{where}: altitude {alt:g} m is below the ground (must be ≥ 0)")
    else:
        return lat, lon, alt
    return None


def _names(pairs: list[tuple[int, str, Any, Any]], problems: list[str], what: str) -> None:
    seen: dict[str, int] = {}
    for row, name, _, _ in pairs:
        if not _NAME.match(name):
            problems.append(f"{what} {row}: name {name!r} must be 1-100 letters, digits, '.', '_' or '-' "
                            "(it names the pair's log file), starting with a letter or digit")
        elif name in seen:
            problems.append(f"{what} {row}: name {name!r} is used by {what} {seen[name]} too "
                            "(each pair has its own log)")
        else:
            seen[name] = row


def _from_objects(items: list[Any], *, where: str, problems: list[str]) -> list[Pair]:
    rows: list[tuple[int, str, Any, Any]] = []
    for i, item in enumerate(items):
        label = f"{where} pair {i}"
        if not isinstance(item, dict) or "start" not in item or "goal" not in item:
            problems.append(f"{label}: expected an object with 'start' and 'goal' (and 'name'), got {item!r:.60}")
            continue
        name = item.get("name", f"pair{i:03d}")
        if not isinstance(name, str):
            problems.append(f"{label}: 'name' must be a string, got {name!r}")
            continue
        s = _point(item["start"], f"{label} ({name}) start", problems)
        g = _point(item["goal"], f"{label} ({name}) goal", problems)
        rows.append((i, name, s, g))
    _names(rows, problems, f"{where} pair")
    return [Pair(name, s, g) for _, name, s, g in rows if s is not None and g is not None]


def _city_matches(key: str, entry: dict[str, Any], city: str | Path | None) -> bool:
    if city is None:
        return False
    from missionplanner.scenario import city_key

    c = city_key(city)
    mapped = Path(str(entry.get("map", ""))).name.split(".")[0].lower()
    return key.lower() == c or (bool(mapped) and mapped == c)


def _from_json(data: Any, *, path: Path, city: str | Path | None, pairs_key: str | None,
               problems: list[str]) -> list[Pair]:
    if isinstance(data, list):
        if pairs_key is not None:
            raise PairsError(f"--pairs-key {pairs_key}: {path} is a plain list of pairs, it has no keys")
        return _from_objects(data, where=str(path), problems=problems)
    if not isinstance(data, dict):
        raise PairsError(f"{path}: expected a JSON list of pairs or a scenarios.json object {{MAP: {{pairs}}}}")
    entries = {k: v for k, v in data.items() if isinstance(v, dict) and "pairs" in v}
    if pairs_key is not None:
        if pairs_key not in entries:
            raise PairsError(f"--pairs-key {pairs_key}: {path} has no such entry "
                             f"(it has: {', '.join(sorted(entries)) or 'none'})")
        key = pairs_key
    else:
        matching = [k for k, v in entries.items() if _city_matches(k, v, city)]
        if len(matching) != 1:
            how = "none matches" if not matching else f"{', '.join(matching)} all match"
            raise PairsError(f"{path}: {how} the city {str(city)!r}; name the entry with --pairs-key "
                             f"(it has: {', '.join(sorted(entries)) or 'none'})")
        key = matching[0]
    pairs = entries[key]["pairs"]
    if not isinstance(pairs, list):
        raise PairsError(f"{path}: 'pairs' of {key!r} must be a list")
    return _from_objects(pairs, where=f"{path} [{key}]", problems=problems)


def _from_csv(text: str, *, path: Path, problems: list[str]) -> list[Pair]:
    reader = csv.DictReader(io.StringIO(text))
    header = [h.strip() for h in reader.fieldnames or []]
    missing = [c for c in CSV_COLUMNS if c not in header and not c.endswith("_alt")]
    if missing:
        raise PairsError(f"{path}: the CSV has no column {', '.join(missing)} "
                         f"(columns: {', '.join(CSV_COLUMNS)}; the alt columns are optional)")
    rows: list[tuple[int, str, Any, Any]] = []
    for line, raw in enumerate(reader, start=2):  # line 1 is the header
        rec = {str(k).strip(): (v or "").strip() for k, v in raw.items() if k is not None}
        name = rec.get("name", "")
        label = f"{path} line {line} ({name or 'no name'})"
        ends: list[tuple[float, float, float] | None] = []
        for end in ("start", "goal"):
            cells = [rec.get(f"{end}_lat", ""), rec.get(f"{end}_lon", ""), rec.get(f"{end}_alt", "") or "0"]
            try:
                values = [float(c) for c in cells]
            except ValueError:
                problems.append(f"{label} {end}: {cells[:2]} (alt {cells[2]!r}) are not all numbers")
                ends.append(None)
                continue
            ends.append(_checked(values, f"{label} {end}", problems))
        rows.append((line, name, ends[0], ends[1]))
    _names(rows, problems, f"{path} line")
    return [Pair(name, s, g) for _, name, s, g in rows if s is not None and g is not None]


def read_pairs(path: str | Path, *, city: str | Path | None = None, pairs_key: str | None = None) -> list[Pair]:
    """The pairs of a PAIRS file (JSON list, ``scenarios.json`` form, or CSV by its ``.csv`` suffix).

    Parameters
    ----------
    path : str or Path
        The file.
    city : str or Path, optional
        The ``--city`` value: picks the ``scenarios.json`` entry whose key or map file matches it.
    pairs_key : str, optional
        The ``scenarios.json`` entry to take, whatever the city.

    Returns
    -------
    list of Pair

    Raises
    ------
    PairsError
        Missing or unreadable file, not JSON/CSV of pairs, no entry for the city, or bad rows (all of them
        listed: malformed or out-of-range coordinates, missing, unusable or repeated names).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (tmp / "p.csv").write_text("name,start_lat,start_lon,goal_lat,goal_lon,goal_alt\\n"
    ...                                 "a,60.1701,24.9402,60.1709,24.9410,30\\n")
    >>> read_pairs(tmp / "p.csv")
    [Pair(name='a', start=(60.1701, 24.9402, 0.0), goal=(60.1709, 24.941, 30.0))]
    >>> _ = (tmp / "bad.json").write_text('[{"name": "a", "start": [60.2, 24.9], "goal": [24.9, 200.2]},'
    ...                                   ' {"name": "a", "start": [60.2], "goal": [60.1, 24.9]}]')
    >>> read_pairs(tmp / "bad.json")
    Traceback (most recent call last):
        ...
    missionplanner.batch.pairs.PairsError: 3 bad pairs in .../bad.json:
      .../bad.json pair 0 (a) goal: longitude 200.2 is outside [-180, 180]
      .../bad.json pair 1 (a) start must be [lat, lon] or [lat, lon, alt] numbers, got [60.2]
      .../bad.json pair 1: name 'a' is used by .../bad.json pair 0 too (each pair has its own log)
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PairsError(f"pairs file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PairsError(f"pairs file {path} cannot be read: {exc}") from None
    problems: list[str] = []
    if path.suffix.lower() == ".csv":
        pairs = _from_csv(text, path=path, problems=problems)
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise PairsError(f"pairs file {path} is neither valid JSON ({exc}) nor named .csv") from None
        pairs = _from_json(data, path=path, city=city, pairs_key=pairs_key, problems=problems)
    if problems:
        raise PairsError(f"{len(problems)} bad pair{'s' if len(problems) > 1 else ''} in {path}", problems)
    if not pairs:
        raise PairsError(f"pairs file {path} holds no pairs")
    return pairs


def check_pairs(maps: MapSet, pairs: Sequence[Pair]) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Every pair against the maps' box and buildings (`missionplanner.scenario.check_point`): the
    local (start, goal) metres of each, or one `PairsError` listing every pair that cannot be planned.

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.samples import block_maps
    >>> maps = block_maps(tempfile.mkdtemp())
    >>> [(s.round().tolist(), g.round().tolist()) for s, g in
    ...  check_pairs(maps, [Pair("a", (60.1701, 24.9402, 0), (60.1709, 24.9410, 30))])]
    [([10.0, 10.0, 0.0], [54.0, 99.0, 30.0])]
    >>> check_pairs(maps, [Pair("a", (60.1701, 24.9402, 0), (60.1701, 24.9402, 0)),
    ...                    Pair("b", (60.1701, 24.9402, 0), (60.18, 24.9402, 0))])
    Traceback (most recent call last):
        ...
    missionplanner.batch.pairs.PairsError: 2 of 2 pairs cannot be planned on these maps:
      a: start and goal are the same point (0.00 m apart)
      b: goal 60.180000,24.940200,0 lies outside the planning box ...
    """
    from missionplanner.scenario import MIN_SEPARATION_M, check_point

    problems, out = [], []
    for p in pairs:
        try:
            s = check_point(maps, p.start, what="start")
            g = check_point(maps, p.goal, what="goal")
        except InputError as exc:
            problems.append(f"{p.name}: {exc}")
            continue
        gap = float(np.linalg.norm(s - g))
        if gap < MIN_SEPARATION_M:
            problems.append(f"{p.name}: start and goal are the same point ({gap:.2f} m apart)")
            continue
        out.append((s, g))
    if problems:
        raise PairsError(f"{len(problems)} of {len(pairs)} pairs cannot be planned on these maps", problems)
    return out


def clearance_map(buildings: NDArray[np.bool_], resolution: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    """Metres from each node to the nearest footprint, a lower bound: footprints are node-centred, so
    their edge lies up to half a cell before the nearest building node."""
    from scipy.ndimage import distance_transform_edt

    b = np.asarray(buildings, dtype=bool)
    if not b.any():
        return np.full(b.shape, np.inf)
    cell = tuple(float(r) for r in resolution[:2])
    return np.where(b, 0.0, np.maximum(distance_transform_edt(~b, sampling=cell) - 0.5 * max(cell), 0.0))


def generate_pairs(maps: MapSet, *, n: int, min_distance: float, seed: int = 0,
                   min_clearance: float = MIN_CLEARANCE, inner: float = INNER_FRACTION,
                   max_tries: int = 1000) -> list[Pair]:
    """``n`` random street-level pairs (names ``g000``, ``g001``, …), by the reproduction's rule.

    Both points are grid nodes at z = 0 in the middle ``inner`` fraction of the box, at least
    ``min_clearance`` metres from every footprint, and ``min_distance`` metres or more apart. Each draw
    takes a start uniformly among such nodes and a goal uniformly among those far enough from it; a
    repeated (start, goal) draw is drawn again. With the same maps and seed the pairs are those of
    ``benchmarks/reproduce.py``'s generator.

    Raises
    ------
    PairsError
        ``n`` < 1, ``inner`` outside (0, 1], no usable node, or fewer than ``n`` pairs in
        ``max_tries × n`` draws.

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.samples import block_maps
    >>> maps = block_maps(tempfile.mkdtemp())
    >>> pairs = generate_pairs(maps, n=2, min_distance=100, seed=1, min_clearance=4)
    >>> [p.name for p in pairs], all(p.start[2] == p.goal[2] == 0 for p in pairs)
    (['g000', 'g001'], True)
    >>> generate_pairs(maps, n=1, min_distance=500, seed=1)
    Traceback (most recent call last):
        ...
    missionplanner.batch.pairs.PairsError: found only 0 of 1 pairs ≥ 500 m apart with 12 m clearance ...
    """
    if n < 1:
        raise PairsError(f"--generate {n}: the number of pairs must be at least 1")
    if not 0 < inner <= 1:
        raise PairsError(f"the inner fraction of the box must lie in (0, 1], got {inner}")
    cell = np.asarray(maps.spec.resolution[:2], dtype=float)
    clear = clearance_map(maps.buildings, cell)
    size = (np.array(clear.shape) - 1) * cell
    lo, hi = 0.5 * (1 - inner) * size, 0.5 * (1 + inner) * size
    ii, jj = np.nonzero(clear >= min_clearance)
    xy = np.column_stack([ii, jj]) * cell
    inside = np.all((xy >= lo) & (xy <= hi), axis=1)
    xy = xy[inside]
    if len(xy) < 2:
        raise PairsError(f"no street-level point at least {min_clearance:g} m from buildings in the inner "
                         f"{inner:.0%} of the {size[0]:g} x {size[1]:g} m box")
    rng = np.random.default_rng(seed)
    drawn: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    for _ in range(max_tries * n):
        if len(drawn) == n:
            break
        a = int(rng.integers(len(xy)))
        far = np.flatnonzero(np.linalg.norm(xy - xy[a], axis=1) >= min_distance)
        if far.size == 0:
            continue
        b = int(far[rng.integers(far.size)])
        if (a, b) not in seen:
            seen.add((a, b))
            drawn.append((a, b))
    if len(drawn) < n:
        raise PairsError(f"found only {len(drawn)} of {n} pairs ≥ {min_distance:g} m apart with "
                         f"{min_clearance:g} m clearance in the inner {inner:.0%} of the box; lower "
                         "--min-distance or --generate")

    def geodetic(p: NDArray[np.float64]) -> tuple[float, float, float]:
        lat, lon, _ = maps.frame.to_geodetic(p[0], p[1], 0.0)
        return float(np.round(lat, 7)), float(np.round(lon, 7)), 0.0

    return [Pair(f"g{k:03d}", geodetic(xy[a]), geodetic(xy[b])) for k, (a, b) in enumerate(drawn)]
