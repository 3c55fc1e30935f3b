"""Map semantics found against the authors' maps (issue 19, item 2), on a tiny synthetic city: noise
precedence where areas overlap, the paper's sensitive classes, underground buildings, and how the
collision terms read the height map at roof edges."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from osm_xml import OsmXml
from test_city import BOUNDS, FRAME

from missionplanner.city import is_underground, load_city
from missionplanner.evaluation import PathBatch, PathEvaluator
from missionplanner.grids import GridMap, GridSpec, MapSet
from missionplanner.maps import build_maps
from missionplanner.settings import DEFAULT

SETTINGS = DEFAULT.replace(top=100.0)
STREET_Y = 140.0
RIVER = (180.0, 0.0, 220.0, 300.0)                  # natural=water across the whole box
RESIDENTIAL = (0.0, 0.0, 400.0, 300.0)              # landuse=residential over everything, river included
PARK = (280.0, 180.0, 400.0, 300.0)
INDUSTRIAL = (300.0, 200.0, 380.0, 280.0)           # inside the park
FERRY = (40.0, 40.0, 80.0, 80.0)
STATION = (260.0, 40.0, 300.0, 80.0)
UNDERGROUND = (100.0, 200.0, 140.0, 240.0)
BASEMENT = (40.0, 200.0, 80.0, 240.0)
OFFICE = (320.0, 40.0, 360.0, 80.0)


def write_overlap_city(path: Path) -> Path:
    osm = OsmXml(FRAME)
    node, rect = osm.node, osm.rect
    a, b = node(0, STREET_Y), node(400, STREET_Y)
    osm.way(1, [a, b], {"highway": "residential"})
    rect(10, RESIDENTIAL, {"landuse": "residential"})
    rect(11, RIVER, {"natural": "water", "water": "river"})
    rect(12, PARK, {"leisure": "park"})
    rect(13, INDUSTRIAL, {"landuse": "industrial"})
    rect(20, FERRY, {"building": "transportation", "amenity": "ferry_terminal", "public_transport": "station",
                     "height": "12"})
    rect(21, STATION, {"building": "train_station", "height": "15"})
    rect(22, UNDERGROUND, {"building": "train_station", "location": "underground", "layer": "-2"})
    rect(23, BASEMENT, {"building": "yes", "layer": "-1"})
    rect(24, OFFICE, {"building": "office", "height": "20"})
    node(340.0, 60.0, {"railway": "station", "station": "subway", "location": "underground"})
    node(380.0, 20.0, {"man_made": "mast", "tower:type": "communication", "height": "40"})   # the radio map's
    return osm.write(path, BOUNDS)


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    return load_city(write_overlap_city(tmp_path_factory.mktemp("overlap") / "overlap.osm"))


@pytest.fixture(scope="module")
def maps(city):
    return build_maps(city, settings=SETTINGS)


def _node(x: float, y: float) -> tuple[int, int]:
    return int(round(x / 4)), int(round(y / 4))


def test_water_and_industrial_win_over_residential_and_park(maps):
    noise = maps.objectives["noise"]
    layer0 = noise.data[:, :, 0] - noise.metadata["shift"]
    high = layer0.max()
    assert high > 0
    assert layer0[_node(200, 250)] == DEFAULT.noise_low_value      # river inside the residential polygon
    assert layer0[_node(200, 20)] == DEFAULT.noise_low_value
    assert layer0[_node(340, 240)] == DEFAULT.noise_low_value      # industrial inside the park
    assert layer0[_node(100, 60)] == high                          # residential, off the street
    assert layer0[_node(290, 190)] == high                         # park outside the industrial area
    assert layer0[_node(100, STREET_Y)] == 0.0                     # the street through it all


def test_sensitive_buildings_keep_to_the_papers_classes(city):
    b = city.buildings
    by_height = {float(h): (bool(s), r) for h, s, r in zip(b.height, b.sensitive, b.sensitive_reason, strict=True)}
    assert by_height[12.0] == (False, "")                          # ferry terminal: no railway building
    assert by_height[15.0] == (True, "building=train_station")
    assert by_height[20.0] == (False, "")                          # an underground station's node below it
    assert "public_transport=station" not in DEFAULT.sensitive_tags


def test_underground_buildings_are_left_out(city, maps):
    assert len(city.buildings) == 3
    assert city.report["repairs"]["underground_left_out"] == 3     # two buildings and the station node
    h = maps.height.data
    assert h[_node(120, 220)] == 0.0 and h[_node(60, 220)] == 0.0
    assert h[_node(280, 60)] == 15.0
    assert not maps.buildings[_node(120, 220)]


@pytest.mark.parametrize(("tags", "below"), [({"location": "underground"}, True), ({"layer": "-1"}, True),
                                             ({"layer": "1"}, False), ({"layer": "bridge"}, False),
                                             ({"building": "yes"}, False)])
def test_is_underground(tags, below):
    assert is_underground(tags) is below


def _block_maps() -> MapSet:
    # one 80 m block on the nodes 20..30 × 15..25 of a 4 m grid: x 80..120 m, y 60..100 m
    shape = (51, 41, 11)
    spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=shape)
    b = np.zeros(shape[:2], dtype=bool)
    b[20:31, 15:26] = True
    from scipy import ndimage

    from missionplanner.geo import LocalFrame
    frame = LocalFrame.from_bbox(west=BOUNDS[0], south=BOUNDS[1], east=BOUNDS[2], north=BOUNDS[3],
                                 multiple_of=(4.0, 4.0))
    ones = {n: GridMap(name=n, spec=spec, data=np.ones(shape, dtype=np.float32)) for n in ("risk", "radio", "noise")}
    return MapSet(frame=frame, spec=spec, objectives=ones,
                  height=GridMap(name="height", spec=spec, data=np.where(b, 80.0, 0.0).astype(np.float32)),
                  obstacle=GridMap(name="obstacle", spec=spec,
                                   data=ndimage.distance_transform_edt(b).astype(np.float32)),
                  buildings=b, min_flight_height=50.0, metadata={})


@pytest.mark.parametrize(("sampling", "inside_edge", "street"), [("nearest", 80.0, 0.0),
                                                                 ("bilinear", 60.0, 80.0 * (1 - 2.1 / 4))])
def test_roof_edges_are_read_at_the_nearest_node(sampling, inside_edge, street):
    maps = _block_maps()
    settings = DEFAULT.replace(height_sampling=sampling)
    ev = PathEvaluator(maps, start=np.array([10.0, 80, 60]), goal=np.array([190.0, 80, 60]), n_control=5,
                       settings=settings)
    # 79 m: inside the outer cell of the block (its node at 80 m carries the roof); 77.9 m: the street
    pts = np.array([[[79.0, 80.0, 70.0], [77.9, 80.0, 30.0], [100.0, 80.0, 70.0], [60.0, 80.0, 5.0]]])
    batch = PathBatch(control=np.zeros((1, 5, 3)), free=ev.free, points=pts, maps=maps, settings=settings,
                      grid_stack=ev._grid_stack, surface_stack=ev._surface_stack)
    height, _ = batch.surface
    np.testing.assert_allclose(height[0], [inside_edge, street, 80.0, 0.0], atol=1e-4)
