"""Grid operators on small hand-checked arrays: δ (eq. 4), F̃, layer max filter, trilinear sampling,
rasterising."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage
from shapely.geometry import LineString, Point, box

from missionplanner.grids import (
    GridMap,
    GridSpec,
    distance_map,
    layer_max_filter,
    positive_shift,
    rasterize_lines,
    rasterize_polygons,
)


def test_spec_from_size_has_the_papers_node_count():
    spec = GridSpec.from_size(size=(2000.0, 2000.0, 300.0), resolution=(4.0, 4.0, 10.0))
    assert spec.shape == (501, 501, 31)
    assert spec.extent == (2000.0, 2000.0, 300.0)
    assert spec.axis(2)[-1] == 300.0


@pytest.mark.parametrize("size, res", [((10, 10, 10), (0, 1, 1)), ((10, -1, 10), (1, 1, 1))])
def test_spec_rejects_non_positive(size, res):
    with pytest.raises(ValueError, match="positive"):
        GridSpec.from_size(size=size, resolution=res)


def test_distance_map_by_hand():
    mask = np.zeros((4, 5), dtype=bool)
    mask[0, 0] = True
    mask[3, 4] = True
    d = distance_map(mask)
    assert d.dtype == np.float32
    assert d[0, 0] == 0 and d[3, 4] == 0
    assert d[0, 1] == 1 and d[1, 1] == pytest.approx(np.sqrt(2))
    assert d[0, 4] == pytest.approx(3.0)           # 3 cells from (3, 4), 4 from (0, 0)
    assert d[2, 2] == pytest.approx(np.sqrt(5))    # from (3, 4): (1, 2)
    with pytest.raises(ValueError, match="empty"):
        distance_map(np.zeros((3, 3), dtype=bool))


def test_positive_shift_cases():
    # min ≥ 1: untouched; min < 1: lifted so that min is 1
    np.testing.assert_array_equal(positive_shift(np.array([1.0, 5.0])), [1.0, 5.0])
    np.testing.assert_array_equal(positive_shift(np.array([0.0, 2.0])), [1.0, 3.0])
    np.testing.assert_allclose(positive_shift(np.array([-100.0, -1.0])), [1.0, 100.0])
    np.testing.assert_allclose(positive_shift(np.array([0.5, 1.5])), [1.0, 2.0])


def test_layer_max_filter_by_hand():
    base = np.zeros((5, 5), dtype=np.float32)
    base[2, 2] = 7.0
    stack = layer_max_filter(base, 3)
    assert stack.shape == (5, 5, 3)
    np.testing.assert_array_equal(stack[..., 0], base)
    assert stack[1:4, 1:4, 1].min() == 7 and stack[..., 1].sum() == 7 * 9
    assert stack[..., 2].min() == 7                    # 5×5 neighbourhood after two passes
    assert np.all(np.diff(stack, axis=2) >= 0)         # grows with altitude
    with pytest.raises(ValueError):
        layer_max_filter(base, 0)


@pytest.mark.parametrize("tile", [1, 3, 64])
@pytest.mark.parametrize(("shape", "n_layers"), [((37, 11), 9), ((8, 8), 12), ((1, 9), 3), ((9, 1), 5), ((100, 7), 31)])
def test_the_compiled_layer_stack_equals_scipys_filter_per_layer(monkeypatch, tile, shape, n_layers):
    from scipy import ndimage

    from missionplanner import grids

    monkeypatch.setattr(grids, "COMPILED_MAX_FILTER_MIN", 0)     # the kernel also on small grids
    monkeypatch.setattr(grids, "TILE", tile)
    monkeypatch.setattr(grids, "WORKERS", 2)
    base = np.random.default_rng(sum(shape) + n_layers).uniform(-3, 9, shape).astype(np.float32)
    want = np.empty(shape + (n_layers,), dtype=np.float32)
    want[..., 0] = base
    for k in range(1, n_layers):
        ndimage.maximum_filter(base, size=2 * k + 1, mode="nearest", output=want[..., k])
    assert np.array_equal(layer_max_filter(base, n_layers), want)
    with pytest.raises(ValueError, match="2-D"):
        layer_max_filter(base[None], n_layers)


def test_trilinear_sampling_by_hand_and_clamped():
    spec = GridSpec(resolution=(2.0, 1.0, 10.0), shape=(2, 2, 2))
    data = np.zeros((2, 2, 2), dtype=np.float32)
    data[1, 1, 1] = 8.0
    data[1, 0, 0] = 4.0
    m = GridMap(name="t", spec=spec, data=data)
    pts = np.array([[1.0, 0.5, 5.0],      # centre: mean of the corners
                    [2.0, 1.0, 10.0],     # a corner
                    [2.0, 0.0, 0.0],
                    [99.0, 99.0, 99.0],   # clamped to the far corner
                    [1.0, 0.0, 0.0]])     # half way along x at y=z=0
    np.testing.assert_allclose(m.sample(pts), [1.5, 8.0, 4.0, 8.0, 2.0])
    assert m.sample(pts.reshape(5, 1, 3)).shape == (5, 1)


def test_bilinear_sampling_of_a_2d_map():
    spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(2, 2, 1))
    m = GridMap(name="h", spec=spec, data=np.array([[0.0, 2.0], [4.0, 6.0]], dtype=np.float32))
    np.testing.assert_allclose(m.sample(np.array([[0.5, 0.5, 123.0], [0.0, 1.0, 0.0]])), [3.0, 2.0])


def test_gridmap_rejects_a_wrong_shape():
    with pytest.raises(ValueError, match="does not match"):
        GridMap(name="x", spec=GridSpec(resolution=(1.0, 1.0, 1.0), shape=(2, 2, 2)),
                data=np.zeros((3, 2, 2)))


def test_rasterize_polygon_centres_and_all_touched():
    spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(6, 5, 1))
    poly = box(0.6, 0.6, 2.4, 1.4)            # covers node centres (1,1) and (2,1) only
    centres = rasterize_polygons([poly], spec)
    assert centres.dtype == bool
    assert set(zip(*np.nonzero(centres), strict=True)) == {(1, 1), (2, 1)}
    touched = rasterize_polygons([poly], spec, all_touched=True)
    # node-centred cells [i ± 0.5]: x 0.6..2.4 touches cells 1..2, y 0.6..1.4 touches cell 1 only
    assert set(zip(*np.nonzero(touched), strict=True)) == {(1, 1), (2, 1)}
    thin = box(3.1, 0.1, 3.3, 3.9)            # thinner than a cell: no centre inside
    assert not rasterize_polygons([thin], spec).any()
    cells = set(zip(*np.nonzero(rasterize_polygons([thin], spec, all_touched=True)), strict=True))
    assert cells == {(3, 0), (3, 1), (3, 2), (3, 3), (3, 4)}


def test_rasterize_values_take_the_maximum_and_points():
    spec = GridSpec(resolution=(2.0, 2.0, 1.0), shape=(5, 5, 1))
    h = rasterize_polygons([box(0, 0, 8, 8), box(3, 3, 5, 5), Point(8.1, 0.4)], spec,
                           values=[10.0, 30.0, 99.0], fill=-1.0)
    assert h.dtype == np.float32
    assert h[2, 2] == 30.0 and h[1, 1] == 10.0 and h[4, 0] == 99.0
    none = rasterize_polygons([box(100, 100, 110, 110)], spec, values=[5.0], fill=-1.0)
    assert np.all(none == -1.0)                # outside the grid: nothing burnt
    with pytest.raises(ValueError, match="one value per geometry"):
        rasterize_polygons([box(0, 0, 1, 1)], spec, values=[1.0, 2.0])


def test_rasterize_lines_with_width():
    spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(11, 11, 1))
    line = LineString([(0.0, 5.0), (10.0, 5.0)])
    wide = rasterize_lines([line], spec, width=4.2)
    assert wide[1:10, 3:8].all() and not wide[:, :3].any() and not wide[:, 8:].any()
    narrow = rasterize_lines([line], spec, width=0.1)
    assert narrow[:, 5].all() and narrow.sum() == 11     # the centre line stays connected
    diag = rasterize_lines([LineString([(0.0, 0.0), (10.0, 10.0)])], spec, width=0.0)
    assert all(diag[i, i] for i in range(11))


# --- properties (several found by mutation testing, benchmarks/mutation.py) -------------------------

few = settings(max_examples=40, deadline=None)
small_values = st.floats(-50, 50, allow_nan=False, width=32)


@few
@given(arrays(np.float32, st.tuples(st.integers(1, 7), st.integers(1, 7)), elements=small_values),
       st.integers(1, 4))
def test_layer_k_is_the_max_over_a_2k_plus_1_square(base, n):
    # k passes of a 3×3 maximum filter are one (2k+1)×(2k+1) maximum filter: each layer reads the
    # one below it, not the base
    stack = layer_max_filter(base, n)
    assert stack.shape == base.shape + (n,) and stack.dtype == np.float32
    for k in range(n):
        np.testing.assert_array_equal(stack[..., k], ndimage.maximum_filter(base, size=2 * k + 1, mode="nearest"))


def test_layer_max_filter_each_layer_spreads_one_cell_further():
    base = np.zeros((9, 9), dtype=np.float32)
    base[4, 4] = 1.0
    stack = layer_max_filter(base, 4)
    assert [int(stack[..., k].sum()) for k in range(4)] == [1, 9, 25, 49]


@few
@given(st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(1, 4)),
       st.tuples(st.floats(0.5, 4.0), st.floats(0.5, 4.0), st.floats(0.5, 4.0)),
       st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3)),
       arrays(np.float64, (6, 3), elements=st.floats(-0.2, 1.2)))
def test_trilinear_sampling_reproduces_an_affine_field(shape, res, coef, frac):
    # interpolation of an affine function is exact inside the box, and clamps outside it
    spec = GridSpec(resolution=res, shape=shape)
    gx, gy, gz = np.meshgrid(spec.axis(0), spec.axis(1), spec.axis(2), indexing="ij")
    a, bx, by, bz = coef
    m = GridMap(name="affine", spec=spec, data=(a + bx * gx + by * gy + bz * gz).astype(np.float32))
    pts = frac * np.array(spec.extent)
    inside = np.clip(pts, 0.0, spec.extent)
    want = a + inside @ np.array([bx, by, bz])
    np.testing.assert_allclose(m.sample(pts), want, atol=1e-4 * (1 + np.abs(want).max()))
    # at the nodes the samples are the data themselves
    nodes = np.stack([gx, gy, gz], axis=-1)
    np.testing.assert_allclose(m.sample(nodes), m.data, rtol=1e-6, atol=1e-5)
    # a 2-D map of the same field's bottom layer ignores z
    m2 = GridMap(name="affine2d", spec=spec, data=m.data[..., 0])
    lifted = pts + np.array([0.0, 0.0, 99.0])
    np.testing.assert_allclose(m2.sample(lifted), a + inside[:, :2] @ np.array([bx, by]),
                               atol=1e-4 * (1 + np.abs(want).max()))


@few
@given(st.tuples(st.integers(1, 5), st.integers(1, 5), st.integers(1, 5)).flatmap(
    lambda shape: st.tuples(arrays(np.float32, shape, elements=small_values),
                            arrays(np.float64, (8, 3), elements=st.floats(-0.3, 1.3)))))
def test_samples_are_weighted_means_of_their_cell(case):
    # every sample is a convex combination of its cell's corners, so it stays within the data's range
    # (an index or weight off by one extrapolates); at a node it is the node's value
    data, frac = case
    spec = GridSpec(resolution=(2.0, 1.0, 10.0), shape=data.shape)
    m = GridMap(name="random", spec=spec, data=data)
    s = m.sample(frac * np.array(spec.extent))
    assert np.all(s >= data.min() - 1e-4) and np.all(s <= data.max() + 1e-4)
    idx = np.round(np.clip(frac, 0, 1) * (np.array(data.shape) - 1)).astype(int)
    nodes = idx * np.array(spec.resolution)
    np.testing.assert_allclose(m.sample(nodes), data[tuple(idx.T)], atol=1e-5)


@few
@given(st.tuples(st.floats(0.5, 500.0), st.floats(0.5, 500.0), st.floats(0.5, 300.0)),
       st.tuples(st.floats(0.25, 20.0), st.floats(0.25, 20.0), st.floats(0.25, 20.0)))
def test_spec_from_size_covers_the_box_with_whole_cells(size, res):
    spec = GridSpec.from_size(size=size, resolution=res)
    for i in range(3):
        axis = spec.axis(i)
        assert len(axis) == spec.shape[i] >= 1 and axis[0] == 0.0
        np.testing.assert_allclose(np.diff(axis), res[i])
        assert spec.extent[i] == pytest.approx(axis[-1])
        # the last node lies in the box, one more would not
        assert spec.extent[i] <= size[i] * (1 + 1e-9) + 1e-9 < spec.extent[i] + res[i]
    assert spec.as_dict() == {"resolution": list(spec.resolution), "shape": list(spec.shape)}


@few
@given(arrays(np.bool_, st.tuples(st.integers(1, 6), st.integers(1, 6))))
def test_distance_map_is_the_distance_to_the_nearest_true_cell(mask):
    if not mask.any():
        with pytest.raises(ValueError):
            distance_map(mask)
        return
    d = distance_map(mask)
    cells = np.argwhere(mask)
    for ij in np.ndindex(mask.shape):
        assert d[ij] == pytest.approx(np.min(np.linalg.norm(cells - np.array(ij), axis=1)), rel=1e-6)


@few
@given(arrays(np.float64, st.integers(1, 8), elements=st.floats(-1e3, 1e3)))
def test_positive_shift_lifts_the_minimum_to_at_least_one(v):
    out = positive_shift(v)
    lift = out.astype(np.float64) - v
    # one constant lift: none when the minimum is ≥ 1, else exactly enough to make it 1
    np.testing.assert_allclose(lift, lift[0], atol=1e-3)
    assert float(out.min()) == pytest.approx(max(1.0, float(v.min())), rel=1e-6, abs=1e-4)
    assert lift[0] >= -1e-3


def _lattice(r: float, lo: int, hi: int) -> st.SearchStrategy[float]:
    # multiples of r/8 plus r/64: never on a node (k·r) nor on a cell edge ((k + ½)·r), so no ties
    return st.integers(lo * 8, hi * 8).map(lambda k: (k / 8 + 1 / 64) * r)


def _reference(boxes, values, spec, all_touched):
    """Brute force over the nodes: a node inside a box, or (all_touched) a cell meeting its outline."""
    (nx, ny), (rx, ry) = spec.shape[:2], spec.resolution[:2]
    out = np.full((nx, ny), -np.inf)
    for (x0, y0, x1, y1), v in zip(boxes, values, strict=True):
        for i, j in np.ndindex(nx, ny):
            inside = x0 < i * rx < x1 and y0 < j * ry < y1
            cx0, cx1, cy0, cy1 = (i - 0.5) * rx, (i + 0.5) * rx, (j - 0.5) * ry, (j + 0.5) * ry
            meets = cx0 <= x1 and cx1 >= x0 and cy0 <= y1 and cy1 >= y0
            within = x0 < cx0 and cx1 < x1 and y0 < cy0 and cy1 < y1
            if inside or (all_touched and meets and not within):
                out[i, j] = max(out[i, j], v)
    return out


@st.composite
def boxes_on_a_grid(draw):
    nx, ny = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    rx, ry = draw(st.sampled_from([0.5, 1.0, 2.0])), draw(st.sampled_from([0.5, 1.0, 2.0]))
    boxes = []
    for _ in range(draw(st.integers(1, 3))):
        xs = sorted(draw(st.lists(_lattice(rx, -2, nx + 1), min_size=2, max_size=2, unique=True)))
        ys = sorted(draw(st.lists(_lattice(ry, -2, ny + 1), min_size=2, max_size=2, unique=True)))
        boxes.append((xs[0], ys[0], xs[1], ys[1]))
    values = draw(st.lists(st.floats(1.0, 100.0, width=32), min_size=len(boxes), max_size=len(boxes)))
    return GridSpec(resolution=(rx, ry, 1.0), shape=(nx, ny, 1)), boxes, values


@settings(max_examples=60, deadline=None)
@given(boxes_on_a_grid(), st.booleans())
def test_rasterized_boxes_match_brute_force(case, all_touched):
    # boxes partly or wholly outside the grid included: what lies outside is dropped, never wrapped
    spec, boxes, values = case
    want = _reference(boxes, values, spec, all_touched)
    polys = [box(*b) for b in boxes]
    got = rasterize_polygons(polys, spec, values=values, all_touched=all_touched, fill=-7.0)
    np.testing.assert_array_equal(got, np.where(np.isinf(want), -7.0, want).astype(np.float32))
    mask = rasterize_polygons(np.array(polys, dtype=object), spec, all_touched=all_touched)
    np.testing.assert_array_equal(mask, ~np.isinf(want))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(1, 6), st.data())
def test_rasterized_axis_lines_match_brute_force(nx, ny, data):
    spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(nx, ny, 1))
    x0, x1 = sorted(data.draw(st.lists(_lattice(1.0, -2, nx + 1), min_size=2, max_size=2, unique=True)))
    c = data.draw(_lattice(1.0, -1, ny))
    half = data.draw(st.integers(0, 16).map(lambda k: k / 8))
    horizontal = data.draw(st.booleans())
    # the band of a straight line with flat caps is a rectangle; the centre line adds the cells it crosses
    want = ~np.isinf(_reference([(x0, c - half, x1, c + half)], [1.0], spec, False)) if half else \
        np.zeros((nx, ny), dtype=bool)
    j, i0, i1 = (int(np.floor(v + 0.5)) for v in (c, x0, x1))
    if 0 <= j < ny:
        want[max(i0, 0):max(i1 + 1, 0), j] = True
    if not horizontal:                     # the same case turned by 90° on the transposed grid
        spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(ny, nx, 1))
        line, want = LineString([(c, x0), (c, x1)]), want.T
    else:
        line = LineString([(x0, c), (x1, c)])
    np.testing.assert_array_equal(rasterize_lines([line], spec, width=2 * half), want)


def test_nodes_just_inside_an_edge_are_not_lost_to_rounding():
    spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(5, 5, 1))
    eps = 1e-12
    got = rasterize_polygons([box(1 - eps, 1 - eps, 3 + eps, 3 + eps)], spec)
    want = np.zeros((5, 5), dtype=bool)
    want[1:4, 1:4] = True
    np.testing.assert_array_equal(got, want)


def test_uncovered_cells_default_to_zero():
    spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(4, 4, 1))
    h = rasterize_polygons([box(0.5, 0.5, 1.5, 1.5)], spec, values=[9.0])
    assert h[1, 1] == 9.0 and h.sum() == 9.0 and h.dtype == np.float32


@pytest.mark.slow
def test_a_polygon_larger_than_one_batch_is_burnt_whole():
    # the interior test runs in batches of 4 million candidate nodes; one polygon with more than that
    # must still be burnt (and the loop must advance), as must the polygon after it
    spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(2101, 2001, 1))
    got = rasterize_polygons([box(0.5, 0.5, 2099.5, 1999.5), box(2099.6, 1999.6, 2100.4, 2000.4)], spec,
                             values=[1.0, 2.0])
    assert got[1:2100, 1:2000].min() == 1.0 and got[2100, 2000] == 2.0
    assert got.sum() == 2099 * 1999 + 2.0
