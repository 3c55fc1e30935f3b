"""Issue 20: the tiled, threaded, float32 map steps give the same maps as the whole-grid code before.

The reference functions below are the pre-issue-20 implementations (commit 055d256), kept here
verbatim in substance: one whole-grid pass, float64 for the shift, the 3 × 3 filter applied layer
after layer. Every map of a city is compared bit for bit, built with many small tiles on two threads.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from missionplanner import grids
from missionplanner import maps as maps_module
from missionplanner.city import load_city
from missionplanner.grids import GridSpec, layer_max_filter, positive_shift
from missionplanner.maps import build_maps
from missionplanner.objectives.noise import noise_decay, noise_map
from missionplanner.objectives.radio import radio_map, radio_raw
from missionplanner.objectives.risk import risk_map
from missionplanner.settings import DEFAULT

REPO = Path(__file__).resolve().parents[1]


# --- the whole-grid reference (before issue 20) -------------------------------------------------------

def ref_positive_shift(values):
    v = np.asarray(values, dtype=np.float64)
    return (v + abs(min(0.0, float(v.min()) - 1.0))).astype(np.float32)


def ref_layer_max_filter(base, n_layers):
    layers = np.empty(base.shape + (n_layers,), dtype=np.float32)
    layers[..., 0] = base
    for k in range(1, n_layers):
        layers[..., k] = ndimage.maximum_filter(layers[..., k - 1], size=3, mode="nearest")
    return layers


def ref_radio_raw(towers, spec, settings=DEFAULT, chunk=64):
    t = np.asarray(towers, dtype=np.float64).reshape(-1, 3)
    nearest = settings.radio_d0 <= 0
    x = spec.axis(0).astype(np.float32)
    y = spec.axis(1).astype(np.float32)
    z = spec.axis(2)
    best = None
    for height in np.unique(t[:, 2]):
        group = t[t[:, 2] == height]
        acc = np.full((len(x), len(y)), np.inf if nearest else -np.inf, dtype=np.float32)
        for k in range(0, len(group), chunk):
            g = group[k:k + chunk].astype(np.float32)
            dx2 = (x[None, :] - g[:, 0:1]) ** 2
            dy2 = (y[None, :] - g[:, 1:2]) ** 2
            d2 = dx2[:, :, None] + dy2[:, None, :]
            acc = np.minimum(acc, d2.min(axis=0)) if nearest else np.maximum(acc, d2.max(axis=0))
        dz2 = ((z - height) ** 2).astype(np.float32)
        r = np.sqrt(acc[:, :, None] + dz2[None, None, :])
        d = (settings.radio_d0 / (settings.radio_mu * r + 1.0) ** 2).astype(np.float32)
        best = d if best is None else np.minimum(best, d)
    return best


def ref_noise_raw(layer, spec, min_flight_height, settings=DEFAULT):
    f = noise_decay(spec.axis(2), min_flight_height=min_flight_height, settings=settings).astype(np.float32)
    return np.asarray(layer, dtype=np.float32)[:, :, None] * f[None, None, :]


@pytest.fixture
def small_tiles(monkeypatch):
    """Tiles of 3 x indices on two threads: many tile seams, run concurrently."""
    monkeypatch.setattr(grids, "TILE", 3)
    monkeypatch.setattr(grids, "WORKERS", 2)


def _equal(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)


# --- each step against its reference ------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(4))
def test_each_tiled_step_equals_the_whole_grid_step(small_tiles, seed):
    rng = np.random.default_rng(seed)
    nx, ny, nz = (int(v) for v in rng.integers(5, 40, size=3))
    spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(nx, ny, nz))
    base = (rng.random((nx, ny)) * rng.choice([1.0, 37.0, 1e4])).astype(np.float32)
    base[rng.random((nx, ny)) < 0.3] = 0.0
    assert _equal(layer_max_filter(base, nz), ref_layer_max_filter(base, nz))
    assert _equal(risk_map(base, spec).data, ref_positive_shift(ref_layer_max_filter(base, nz)))
    raw = ref_noise_raw(base, spec, 50.0)
    assert _equal(noise_map(base, spec, min_flight_height=50.0).data, ref_positive_shift(raw))
    # towers inside and outside the box, at two antenna heights, more than one chunk of them
    towers = np.column_stack([rng.uniform(-200, 4 * nx + 200, 150), rng.uniform(-200, 4 * ny + 200, 150),
                              rng.choice([30.0, 80.0], 150)])
    assert _equal(radio_raw(towers, spec, chunk=64), ref_radio_raw(towers, spec))
    assert _equal(radio_map(towers, spec).data, ref_positive_shift(ref_radio_raw(towers, spec)))
    # any float input, negative values (the radio map is all negative before the shift)
    v = (rng.standard_normal((nx, ny, nz)) * 100).astype(np.float32)
    assert _equal(positive_shift(v), ref_positive_shift(v))
    assert _equal(positive_shift(v.astype(np.float64)), ref_positive_shift(v.astype(np.float64)))


def test_in_place_shift_equals_the_copy(small_tiles):
    v = (np.random.default_rng(7).standard_normal((10, 6, 4)) * 50).astype(np.float32)
    want = ref_positive_shift(v)
    out = positive_shift(v, out=v)
    assert out is v and _equal(v, want)
    with pytest.raises(ValueError, match="float32"):
        positive_shift(np.zeros((3, 2)), out=np.zeros((3, 2)))


def test_tiles_cover_the_axis_once_and_errors_surface():
    for n in (1, 5, 64, 65, 130):
        for w in (1, 3, 64):
            covered = np.concatenate([np.arange(n)[s] for s in grids.tile_slices(n, width=w)])
            assert covered.tolist() == list(range(n))
    with pytest.raises(ValueError, match="positive"):
        grids.tile_slices(4, width=0)

    def boom(s):
        if s.start == 4:
            raise RuntimeError("tile 4")

    with pytest.raises(RuntimeError, match="tile 4"):
        grids.for_each_tile(boom, 10, width=2, workers=2)


# --- a whole city, every map ----------------------------------------------------------------------------

def _bench_scale():
    spec = importlib.util.spec_from_file_location("bench_scale", REPO / "benchmarks" / "bench_scale.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_scale", mod)
    spec.loader.exec_module(mod)
    return mod


def test_a_city_built_in_small_tiles_equals_the_whole_grid_build(tmp_path, monkeypatch):
    osm, towers, _ = _bench_scale().write_city(0.6, tmp_path, seed=3)
    city = load_city(osm, towers=towers)
    # one tile on one thread is the whole-grid pass
    monkeypatch.setattr(grids, "TILE", 10 ** 9)
    monkeypatch.setattr(grids, "WORKERS", 1)
    whole = build_maps(city)
    monkeypatch.setattr(grids, "TILE", 7)
    monkeypatch.setattr(grids, "WORKERS", 2)
    tiled = build_maps(city)
    for name in ("risk", "radio", "noise"):
        assert _equal(tiled.objectives[name].data, whole.objectives[name].data), name
        assert tiled.objectives[name].metadata == whole.objectives[name].metadata
    assert _equal(tiled.height.data, whole.height.data) and _equal(tiled.obstacle.data, whole.obstacle.data)
    assert _equal(tiled.buildings, whole.buildings)
    # and both equal the pre-issue-20 code, from the same 2-D layers (their code is unchanged)
    seen = {}

    def spy(name, fn):
        def wrapped(layer, spec, **kw):
            seen[name] = (np.array(layer), kw)
            return fn(layer, spec, **kw)
        return wrapped

    monkeypatch.setattr(maps_module, "risk_map", spy("risk", maps_module.risk_map))
    monkeypatch.setattr(maps_module, "noise_map", spy("noise", maps_module.noise_map))
    again = build_maps(city)
    spec = whole.spec
    assert _equal(again.objectives["risk"].data, ref_positive_shift(ref_layer_max_filter(seen["risk"][0],
                                                                                         spec.shape[2])))
    layer, kw = seen["noise"]
    assert _equal(again.objectives["noise"].data,
                  ref_positive_shift(ref_noise_raw(layer, spec, kw["min_flight_height"], kw["settings"])))
    towers_local = np.asarray(whole.metadata["towers_local"])
    assert _equal(again.objectives["radio"].data, ref_positive_shift(ref_radio_raw(towers_local, spec)))


@pytest.mark.parametrize("workers", [1, 2])
def test_an_error_of_a_background_map_reaches_the_caller(tmp_path, monkeypatch, workers):
    from missionplanner.errors import DataError

    osm, towers, _ = _bench_scale().write_city(0.3, tmp_path, seed=4)
    city = load_city(osm, towers=towers)
    monkeypatch.setattr(grids, "WORKERS", workers)

    def covered(*a, **kw):
        raise DataError("obstacle map: the whole box is covered by buildings, there is no free cell")

    monkeypatch.setattr(maps_module, "obstacle_map", covered)
    with pytest.raises(DataError, match="no free cell"):
        build_maps(city)
