"""Maps from a city: the paper's definitions checked on the synthetic city, eq. 7 against its closed
form, the cache, bad boxes, and the real extracts (the 326 m tower in SF, the 324 m Eiffel Tower)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from test_city import BUILDINGS, MAST, PARK, STREET_Y, WATER, write_city

from missionplanner.city import load_city
from missionplanner.errors import DataError, InputError
from missionplanner.grids import distance_map
from missionplanner.maps import build_maps, cache_key, load_maps, load_or_build_maps, save_maps
from missionplanner.objectives.noise import noise_decay
from missionplanner.objectives.radio import disturbance, radio_raw
from missionplanner.plotting import plot_maps
from missionplanner.settings import DEFAULT

SETTINGS = DEFAULT.replace(top=100.0)


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    return load_city(write_city(tmp_path_factory.mktemp("city") / "three.osm"))


@pytest.fixture(scope="module")
def maps(city):
    return build_maps(city, settings=SETTINGS)


def node(x: float, y: float) -> tuple[int, int]:
    return int(round(x / 4)), int(round(y / 4))


def test_grid_and_frame(maps):
    assert maps.spec.resolution == (4.0, 4.0, 10.0)
    lx, ly, top = maps.frame.size
    assert lx % 4 == 0 and ly % 4 == 0 and top == 100.0
    assert maps.spec.shape == (int(lx / 4) + 1, int(ly / 4) + 1, 11)
    for g in maps.objectives.values():
        assert g.data.shape == maps.spec.shape and g.data.dtype == np.float32
        assert g.data.min() >= 1.0 - 1e-6                          # F̃: positive, min 1
    assert maps.height.data.shape == maps.buildings.shape == maps.spec.shape[:2]
    assert maps.min_flight_height == 50.0


def test_height_map_has_the_known_heights(maps):
    h = maps.height.data
    assert h[node(60, 60)] == 24.0                                   # height tag
    assert h[node(220, 70)] == 15.0                                  # 5 levels × 3 m
    assert h[node(330, 180)] == DEFAULT.default_building_height      # no height: default
    assert h[node(*MAST)] == 40.0                                    # the mast's height tag
    assert h[node(150, 250)] == 0.0                                  # open ground


def test_obstacle_map_is_delta_of_the_inverted_building_mask(maps):
    o, b = maps.obstacle.data, maps.buildings
    assert np.all(o[~b] == 0) and np.all(o[b] >= 1)
    np.testing.assert_array_equal(o, distance_map(~b))
    # centre of the 40 × 40 m block A: 5 cells to the nearest free cell (all-touched footprint adds one)
    assert o[node(60, 60)] == pytest.approx(6.0)


def test_risk_map_follows_iii_c1(maps):
    risk = maps.objectives["risk"]
    shift = risk.metadata["shift"]
    assert shift == 1.0                                             # δ is 0 over buildings
    layer0 = risk.data[:, :, 0] - shift
    assert layer0[node(60, 60)] == 0.0                              # over a normal building: lowest
    assert layer0[node(360, 260)] == DEFAULT.risk_low_value         # water: the low value
    top = layer0.max()
    assert layer0[node(330, 180)] == top                            # sensitive school: the maximum
    assert layer0[node(220, 70)] == top                             # worship point inside B
    assert 0 < layer0[node(150, 150)] < top                         # open ground in between
    # each layer is the 3 × 3 maximum filter of the one below: risk grows with altitude
    from scipy import ndimage
    np.testing.assert_array_equal(risk.data[:, :, 1],
                                  ndimage.maximum_filter(risk.data[:, :, 0], size=3, mode="nearest"))
    assert np.all(np.diff(risk.data, axis=2) >= 0)


def test_noise_map_follows_iii_c3_and_eq_6(maps):
    noise = maps.objectives["noise"]
    shift = noise.metadata["shift"]
    layer0 = noise.data[:, :, 0] - shift
    assert layer0[node(200, STREET_Y)] == 0.0                        # over the street
    assert layer0[node(360, 260)] == DEFAULT.noise_low_value         # water: minimum
    park = layer0[node(30, 240)]
    assert park == layer0.max() and park > 0                         # park: maximum
    # δ in cells: the 8 m residential street covers the nodes strictly within 4 m, its centre row here
    assert layer0[node(200, STREET_Y + 40)] == pytest.approx(40 / 4)
    # eq. 6: unchanged up to z_f,min = 50 m, then divided by (Δz + 1)²
    for k in range(6):
        np.testing.assert_allclose(noise.data[:, :, k], noise.data[:, :, 0])
    raw60 = noise.data[:, :, 6] - shift
    np.testing.assert_allclose(raw60, layer0 / 11.0 ** 2, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(noise_decay(np.array([0.0, 50.0, 51.0, 60.0]), min_flight_height=50.0),
                               [1.0, 1.0, 0.25, 1 / 121])


def test_radio_map_against_the_closed_form_of_eq_7(maps):
    radio = maps.objectives["radio"]
    spec = maps.spec
    x, y, z = np.meshgrid(spec.axis(0), spec.axis(1), spec.axis(2), indexing="ij")
    (tx, ty, tz), = maps.metadata["towers_local"]
    assert (tx, ty, tz) == pytest.approx((*MAST, DEFAULT.radio_tower_height), abs=0.01)
    r = np.sqrt((x - tx) ** 2 + (y - ty) ** 2 + (z - DEFAULT.radio_tower_height) ** 2)
    d = -100.0 / (0.01 * r + 1.0) ** 2
    expected = d + abs(min(0.0, d.min() - 1.0))
    # float32 maps: a few 1e-5 relative near the tower, where eq. 7 is steepest
    np.testing.assert_allclose(radio.data, expected, rtol=2e-5, atol=2e-4)


def test_radio_minimum_over_towers_and_chunks():
    from missionplanner.grids import GridSpec

    spec = GridSpec.from_size(size=(200.0, 120.0, 100.0), resolution=(4.0, 4.0, 10.0))
    towers = np.array([[0.0, 0.0, 80.0], [190.0, 100.0, 80.0], [500.0, -300.0, 80.0], [50.0, 60.0, 30.0]])
    x, y, z = np.meshgrid(spec.axis(0), spec.axis(1), spec.axis(2), indexing="ij")
    per_tower = [disturbance(np.sqrt((x - t[0]) ** 2 + (y - t[1]) ** 2 + (z - t[2]) ** 2)) for t in towers]
    expected = np.min(per_tower, axis=0)
    for chunk in (1, 2, 64):
        np.testing.assert_allclose(radio_raw(towers, spec, chunk=chunk), expected, rtol=1e-5)
    assert disturbance(np.array([0.0]))[0] == -100.0
    with pytest.raises(DataError, match="towers"):
        radio_raw(np.zeros((0, 3)), spec)


def test_box_without_buildings_and_box_outside_the_data(city):
    # a box inside the data but only over the park corner: no building
    lat0, lon0, _ = city_frame_geodetic(city, 0, 200)
    lat1, lon1, _ = city_frame_geodetic(city, 30, 230)
    with pytest.raises(DataError, match="no buildings"):
        build_maps(city, bbox=(lon0, lat0, lon1, lat1), settings=SETTINGS)
    with pytest.raises(DataError, match="does not overlap"):
        build_maps(city, bbox=(9.0, 48.0, 9.01, 48.01), settings=SETTINGS)


def city_frame_geodetic(city, x, y):
    from test_city import FRAME
    return FRAME.to_geodetic(x, y)


def test_partial_overlap_is_fine(city):
    w, s, e, n = city.bounds
    maps = build_maps(city, bbox=(w - 0.002, s, (w + e) / 2, n), settings=SETTINGS)
    assert maps.metadata["counts"]["buildings"] >= 1


@pytest.mark.parametrize("changes, match", [
    (dict(resolution=(0.0, 4.0, 10.0)), "resolution"),
    (dict(resolution=(4.0, -4.0, 10.0)), "resolution"),
    (dict(top=0.0), "positive"),
    (dict(top=5.0), "lower than one z cell"),
])
def test_non_positive_sizes_and_resolutions(city, changes, match):
    with pytest.raises(InputError, match=match):
        build_maps(city, settings=SETTINGS.replace(**changes))


@pytest.mark.parametrize("bbox", [(1, 2, 3), (8.51, 47.37, 8.50, 47.38), (8.5, 47.0, 8.6, 95.0),
                                  ("a", "b", "c", "d")])
def test_bad_bbox(city, bbox):
    with pytest.raises(InputError, match="bbox"):
        build_maps(city, bbox=bbox, settings=SETTINGS)


@pytest.mark.parametrize("name", ["m.npz", "m"])
def test_save_and_load_round_trip(maps, tmp_path, name):
    path = save_maps(maps, tmp_path / name)
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no temporary left beside it
    again = load_maps(path)
    assert again.frame == maps.frame and again.spec == maps.spec
    for k in ("risk", "radio", "noise"):
        np.testing.assert_array_equal(again.objectives[k].data, maps.objectives[k].data)
        assert again.objectives[k].metadata["shift"] == maps.objectives[k].metadata["shift"]
    np.testing.assert_array_equal(again.height.data, maps.height.data)
    np.testing.assert_array_equal(again.obstacle.data, maps.obstacle.data)
    np.testing.assert_array_equal(again.buildings, maps.buildings)
    assert again.metadata["counts"] == maps.metadata["counts"]
    assert again.metadata["settings"]["radio_mu"] == 0.01


def test_cache_folder_is_memory_mapped_and_read_only(maps, tmp_path):
    path = save_maps(maps, tmp_path / "m")
    assert sorted(p.name for p in path.iterdir()) == sorted(
        ["meta.json", "risk.npy", "radio.npy", "noise.npy", "height.npy", "obstacle.npy", "buildings.npy"])
    again = load_maps(path)
    data = again.objectives["radio"].data
    assert isinstance(data.base, np.memmap) or isinstance(data, np.memmap)
    assert not data.flags.writeable  # a worker cannot change the shared cache by accident
    # the layout the module docstring documents: plain .npy arrays any reader can map
    risk = np.load(path / "risk.npy", mmap_mode="r")
    assert risk.dtype == np.float32 and risk.shape == maps.spec.shape and risk.flags.c_contiguous
    np.testing.assert_array_equal(risk, maps.objectives["risk"].data)
    assert load_maps(path, mmap=False).objectives["radio"].data.flags.writeable


def test_old_compressed_cache_file_is_still_read(tmp_path):
    src = write_city(tmp_path / "c.osm")
    cache = tmp_path / "cache"
    first = load_or_build_maps(src, settings=SETTINGS, cache_dir=cache)
    folder = Path(first.metadata["cache_file"])
    # the same key as a compressed file of the earlier format, and no folder
    old = save_maps(load_maps(folder, mmap=False), folder.with_name(folder.name + ".npz"))
    shutil.rmtree(folder)
    again = load_or_build_maps(src, settings=SETTINGS, cache_dir=cache)
    assert again.metadata["cache"] == f"hit {old}"
    np.testing.assert_array_equal(again.objectives["noise"].data, first.objectives["noise"].data)


def test_incomplete_cache_folder_is_rebuilt(tmp_path):
    src = write_city(tmp_path / "c.osm")
    cache = tmp_path / "cache"
    first = load_or_build_maps(src, settings=SETTINGS, cache_dir=cache)
    folder = Path(first.metadata["cache_file"])
    (folder / "noise.npy").unlink()
    with pytest.raises(DataError, match="incomplete"):
        load_maps(folder)
    again = load_or_build_maps(src, settings=SETTINGS, cache_dir=cache)
    assert again.metadata["cache"].startswith("miss")
    assert (folder / "noise.npy").is_file()


def test_load_maps_rejects_garbage(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(DataError, match="not a map set"):
        load_maps(p)
    with pytest.raises(DataError, match="does not exist"):
        load_maps(tmp_path / "missing.npz")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "meta.json").write_text('{"format": "something else"}')
    with pytest.raises(DataError, match="not a map set"):
        load_maps(tmp_path / "folder")


def test_cache_hit_miss_and_key(tmp_path):
    src = write_city(tmp_path / "c.osm")
    cache = tmp_path / "cache"
    first = load_or_build_maps(src, settings=SETTINGS, cache_dir=cache)
    assert first.metadata["cache"].startswith("miss")
    files = [p for p in cache.iterdir() if not p.name.startswith(".")]
    assert len(files) == 1 and files[0].is_dir()
    second = load_or_build_maps(src, settings=SETTINGS, cache_dir=cache)
    assert second.metadata["cache"].startswith("hit")
    np.testing.assert_array_equal(second.objectives["risk"].data, first.objectives["risk"].data)
    # another setting or another box is another entry
    load_or_build_maps(src, settings=SETTINGS.replace(radio_mu=0.02), cache_dir=cache)
    assert len([p for p in cache.iterdir() if not p.name.startswith(".")]) == 2
    k1 = cache_key(source_hash="x", bbox=None, settings=SETTINGS)
    assert k1 != cache_key(source_hash="y", bbox=None, settings=SETTINGS)
    assert k1 != cache_key(source_hash="x", bbox=(8.5, 47.37, 8.503, 47.372), settings=SETTINGS)
    assert k1 == cache_key(source_hash="x", bbox=None, settings=SETTINGS.replace(population=7))
    # a damaged cache entry is rebuilt, not trusted
    (files[0] / "risk.npy").write_bytes(b"broken")
    third = load_or_build_maps(src, settings=SETTINGS, cache_dir=cache)
    assert third.metadata["cache"].startswith("miss")
    # the input file changed: its hash is in the key
    src.write_text(src.read_text().replace('v="24 m"', 'v="30 m"'))
    fourth = load_or_build_maps(src, settings=SETTINGS, cache_dir=cache)
    assert fourth.metadata["cache"].startswith("miss") and fourth.height.data.max() == 40.0


def test_plot_writes_a_png(maps, tmp_path):
    p = plot_maps(maps, tmp_path / "maps.png")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InputError, match="png"):
        plot_maps(maps, tmp_path / "maps.jpg")


def test_synthetic_areas_are_where_we_put_them(maps):
    counts = maps.metadata["counts"]
    park_cells = ((PARK[2] - PARK[0]) / 4) * ((PARK[3] - PARK[1]) / 4)
    assert abs(counts["park_cells"] - park_cells) <= 2 * (PARK[2] - PARK[0]) / 4 + 2 * (PARK[3] - PARK[1]) / 4 + 4
    assert counts["water_cells"] > 0.5 * ((WATER[2] - WATER[0]) / 4) * ((WATER[3] - WATER[1]) / 4)
    assert counts["buildings"] == len(BUILDINGS) and counts["sensitive_buildings"] == 2
    assert counts["towers"] == 1 and counts["towers_inside"] == 1


# --- real extracts ----------------------------------------------------------------------------------

def test_sf_maps_show_the_326_m_tower(sf_osm):
    maps = build_maps(load_city(sf_osm))
    assert maps.height.data.max() == 326.0
    nx, ny, nz = maps.spec.shape
    assert nz == 31 and 480 <= nx <= 501 and 480 <= ny <= 510
    c = maps.metadata["counts"]
    assert c["towers"] == 6 and c["towers_inside"] == 0         # masts south of the box still count
    radio = maps.objectives["radio"].data
    assert radio[nx // 2, 0, 8] < radio[nx // 2, -1, 8]          # nearer the masts, less disturbance


def test_paris_maps_show_the_eiffel_tower(paris_osm, paris_csv):
    city = load_city(paris_osm, towers=paris_csv)
    maps = build_maps(city, settings=DEFAULT.replace(resolution=(5.0, 5.0, 10.0)))
    assert maps.height.data.max() == 324.0
    assert maps.metadata["counts"]["towers"] == 6
    assert maps.metadata["counts"]["water_cells"] > 100          # the Seine lowers risk and noise


def test_helsinki_maps():
    city = load_city("helsinki")
    maps = build_maps(city)
    c = maps.metadata["counts"]
    assert c["buildings"] > 400 and c["sensitive_buildings"] > 20 and c["water_cells"] > 0
    # the height map peaks at the city model's tallest building or structure (large enough to cover a cell)
    tallest = max(city.buildings.height.max(), city.obstacles.height.max())
    assert maps.height.data.max() == pytest.approx(tallest)
