"""Start/goal parsing and checks against the box and the buildings (synthetic city)."""

from __future__ import annotations

import numpy as np
import pytest
from planner_city import GOAL, START, synthetic_maps

from missionplanner.errors import InputError
from missionplanner.scenario import DEFAULT_PAIRS, check_point, default_pair, parse_point, resolve_endpoints


@pytest.fixture(scope="module")
def maps():
    return synthetic_maps()


def geo(maps, p):
    lat, lon, alt = maps.frame.to_geodetic(*p)
    return f"{float(lat):.8f},{float(lon):.8f},{float(alt):g}"


def test_parse_point():
    assert parse_point("60.1,24.9") == (60.1, 24.9, 0.0)
    assert parse_point(" 60.1 , 24.9 , 35 ") == (60.1, 24.9, 35.0)


@pytest.mark.parametrize("text, match", [
    ("60.1", "LAT,LON"), ("1,2,3,4", "LAT,LON"), ("a,b", "numbers"), ("91,0", "latitude"),
    ("0,181", "longitude"), ("60,24,-5", "below the ground"), ("nan,1", "finite"),
])
def test_parse_point_errors(text, match):
    with pytest.raises(InputError, match=match):
        parse_point(text)


def test_round_trip_to_local(maps):
    ends = resolve_endpoints(maps, start=geo(maps, START), goal=geo(maps, GOAL))
    np.testing.assert_allclose(ends.start, START, atol=1e-3)
    np.testing.assert_allclose(ends.goal, GOAL, atol=1e-3)


def test_outside_the_box(maps):
    w, s, e, n = maps.frame.bbox
    with pytest.raises(InputError, match="outside the planning box"):
        check_point(maps, (s - 0.01, w, 0.0), what="start")


def test_above_the_top(maps):
    lat, lon, _ = maps.frame.to_geodetic(*START)
    with pytest.raises(InputError, match="above the box top"):
        check_point(maps, (float(lat), float(lon), 500.0), what="goal")


def test_inside_a_building_below_the_roof(maps):
    inside = np.array([200.0, 160.0, 0.0])       # the 140 m tower block
    lat, lon, _ = maps.frame.to_geodetic(*inside)
    with pytest.raises(InputError, match="inside a building footprint below its roof"):
        check_point(maps, (float(lat), float(lon), 20.0), what="start")
    # rooftop take-off at or above the roof is fine
    p = check_point(maps, (float(lat), float(lon), 140.0), what="start")
    assert p[2] == pytest.approx(140.0)


def test_equal_points(maps):
    with pytest.raises(InputError, match="same point"):
        resolve_endpoints(maps, start=geo(maps, START), goal=geo(maps, START))


def test_one_point_only(maps):
    with pytest.raises(InputError, match="both"):
        resolve_endpoints(maps, start=geo(maps, START), goal=None)


def test_default_pairs():
    name, s, g = default_pair("helsinki")
    assert name == "north-to-south-east" and s[2] == 0.0
    name, _, _ = default_pair("/some/where/sf_downtown.osm")
    assert name == "soma-to-embarcadero"
    with pytest.raises(InputError, match="no default start/goal"):
        default_pair("atlantis.osm")


def test_default_pairs_match_the_shared_scenarios(scenarios):
    for key, (name, s, g) in DEFAULT_PAIRS.items():
        pair = next(p for p in scenarios[key]["pairs"] if p["name"] == name)
        assert tuple(pair["start"]) == s and tuple(pair["goal"]) == g
