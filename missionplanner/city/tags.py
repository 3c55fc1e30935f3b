"""What OSM tags mean for the maps: heights from ``height``/``building:levels``, the sensitive classes
of the risk map, water/park/industrial/residential land, railways, and what lies underground.

Every rule is a small function of one element's tags (a ``dict``), so the pyosmium reader and the
online osmnx path classify alike (`missionplanner.city.classify` applies them).
"""

from __future__ import annotations

import math
import re

from missionplanner.settings import DEFAULT, Settings

__all__ = ["AREA_KINDS", "AREA_KEYS", "POINT_KEYS", "RAILWAY_KINDS", "area_kind", "building_height",
           "is_underground", "parse_length", "sensitive_matchers", "sensitive_tag"]

#: area classes of the risk and noise maps (III-C1, III-C3) by OSM tag; the first match wins
AREA_KINDS: tuple[tuple[str, str, str], ...] = (
    ("natural", "water", "water"), ("natural", "bay", "water"), ("natural", "strait", "water"),
    ("waterway", "riverbank", "water"), ("waterway", "dock", "water"), ("landuse", "reservoir", "water"),
    ("landuse", "basin", "water"), ("water", "*", "water"), ("place", "sea", "water"),
    ("landuse", "industrial", "industrial"), ("landuse", "port", "industrial"),
    ("leisure", "park", "park"), ("leisure", "garden", "park"), ("leisure", "nature_reserve", "park"),
    ("landuse", "recreation_ground", "park"), ("landuse", "village_green", "park"),
    ("landuse", "residential", "residential"),
)
AREA_KEYS = ("landuse", "leisure", "natural", "waterway", "water", "amenity", "military", "place")
#: keys that make a node a point of interest: a tower or obstacle, a building mapped as a point, or a
#: sensitive amenity inside a building
POINT_KEYS = frozenset(("man_made", "amenity", "building", "military", "railway", "healthcare",
                        "public_transport"))
RAILWAY_KINDS = ("rail", "light_rail", "tram", "subway", "narrow_gauge", "monorail", "funicular")

_NUMBER = re.compile(r"[-+]?\d+(?:[.,]\d+)?")

def parse_length(value: str | None) -> float | None:
    """A length tag in metres: ``"12"``, ``"12 m"``, ``"12.5m"``, ``"40'"``, ``"40 ft"``, ``"12;15"`` (first);
    ``None`` when it is not a number.

    Examples
    --------
    >>> parse_length("12;15"), parse_length("12,5 m"), parse_length("tall")
    (12.0, 12.5, None)
    """
    if value is None:
        return None
    text = str(value).strip().lower()
    m = _NUMBER.search(text)
    if m is None:
        return None
    v = float(m.group(0).replace(",", "."))
    if "'" in text or "ft" in text or "feet" in text:
        v *= 0.3048
        inch = re.search(r"(\d+(?:\.\d+)?)\s*\"", text)
        if inch:
            v += float(inch.group(1)) * 0.0254
    if not math.isfinite(v):
        return None
    return v


def building_height(tags: dict[str, str], *, settings: Settings = DEFAULT) -> tuple[float, str]:
    """Height of a building and the rule that gave it: ``height``, else ``building:levels`` × level height,
    else the default height (settings).

    Examples
    --------
    >>> building_height({"building": "yes", "height": "40'"})          # feet are converted
    (12.192, 'height')
    >>> building_height({"building": "school", "building:levels": "4", "roof:levels": "1"})
    (15.0, 'levels')
    >>> building_height({"building": "yes", "height": "9999"})          # a typo: next rule, then default
    (10.0, 'default')
    """
    h = parse_length(tags.get("height"))
    if h is not None and 0 < h <= settings.max_building_height:
        return h, "height"
    lv = parse_length(tags.get("building:levels"))
    if lv is not None and 0 < lv * settings.level_height <= settings.max_building_height:
        roof = parse_length(tags.get("roof:levels")) or 0.0
        return (lv + max(roof, 0.0)) * settings.level_height, "levels"
    return settings.default_building_height, "default"


def is_underground(tags: dict[str, str]) -> bool:
    """Whether a building, part or structure lies below ground: ``location=underground`` or a
    negative ``layer`` (an underground station, a car park). Such elements are no obstacle to a
    flight and no sensitive roof, so the city model leaves them out."""
    if tags.get("location", "").strip().lower() in ("underground", "underwater"):
        return True
    try:
        return float(tags.get("layer", "0").split(";")[0]) < 0
    except ValueError:
        return False


def sensitive_matchers(settings: Settings) -> list[tuple[str, str]]:
    out = []
    for item in settings.sensitive_tags:
        key, _, value = item.partition("=")
        out.append((key.strip(), value.strip() or "*"))
    return out


def sensitive_tag(tags: dict[str, str], matchers: list[tuple[str, str]]) -> str:
    """The first ``key=value`` of the sensitive list that the tags carry, or ``""``."""
    for key, value in matchers:
        v = tags.get(key)
        if v is None or v == "no":
            continue
        if value == "*" or value in (x.strip() for x in v.split(";")):
            return f"{key}={v}"
    return ""


def area_kind(tags: dict[str, str]) -> str:
    """water, industrial, park, residential or other (see `AREA_KINDS`)."""
    for key, value, kind in AREA_KINDS:
        v = tags.get(key)
        if v is not None and (value == "*" or v == value):
            return kind
    return "other"

