"""The evaluator's fast paths give the same bits as the plain formulas they replaced (issue 19 §7).

The references below are the straightforward versions (as the evaluator had them before it was
sped up): the stations, the parameters, the curve points and the map readings must match them
exactly, not merely closely, so that a planner run is unchanged by the speed-up.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from planner_city import synthetic_maps

from missionplanner import curve
from missionplanner.errors import InputError
from missionplanner.evaluation import PathEvaluator
from missionplanner.grids import GridMap, GridSpec
from missionplanner.objectives.batch import GridStack, PathBatch
from missionplanner.settings import DEFAULT


def _ref_positions(cum: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    p, m = cum.shape
    cum = cum - cum[:, :1]
    total = cum[:, -1:]
    norm = np.divide(cum, total, out=np.zeros_like(cum), where=total > 0)
    degenerate = total[:, 0] <= 0.0
    if degenerate.any():
        norm[degenerate] = np.linspace(0.0, 1.0, m)
    before = np.ceil(norm * (k - 1)).astype(np.int64)
    per = np.diff(before, axis=1)
    per[:, -1] += 1
    local = np.repeat(np.tile(np.arange(m - 1), p), per.reshape(-1)).reshape(p, k)
    flat = norm.reshape(-1)
    g = local + (np.arange(p) * m)[:, None]
    lo, hi = flat[g], flat[g + 1]
    span = hi - lo
    targets = np.broadcast_to(np.linspace(0.0, 1.0, k), lo.shape)
    frac = np.divide(targets - lo, span, out=np.zeros_like(lo), where=span > 0)
    return local, np.clip(frac, 0.0, 1.0)


def _ref_parameters(ud: np.ndarray, cum: np.ndarray, k: int, speed: np.ndarray | None) -> np.ndarray:
    seg, frac = _ref_positions(cum, k)
    p, m = cum.shape
    g = seg + (np.arange(p) * m)[:, None]
    lo, hi = (ud[seg], ud[seg + 1]) if ud.ndim == 1 else (ud.reshape(-1)[g], ud.reshape(-1)[g + 1])
    h_u = hi - lo
    if speed is None:
        return lo + frac * h_u
    c, v = cum.reshape(-1), speed.reshape(-1)
    h_s = c[g + 1] - c[g]
    mean = np.divide(h_s, h_u, out=np.zeros_like(h_s), where=h_u > 0)
    v0, v1 = v[g], v[g + 1]
    m0 = np.clip(np.divide(mean, v0, out=np.full_like(mean, 3.0), where=v0 > 0), 0.0, 3.0)
    m1 = np.clip(np.divide(mean, v1, out=np.full_like(mean, 3.0), where=v1 > 0), 0.0, 3.0)
    t = frac
    return lo + (t + t * (1.0 - t) * ((m0 - 1.0) * (1.0 - t) - (m1 - 1.0) * t)) * h_u


def _ref_points(control: np.ndarray, weights: np.ndarray, u: np.ndarray) -> np.ndarray:
    coef = curve.span_polynomials(control, weights)
    p, n, _ = control.shape
    spans = n - curve.DEGREE
    x = u * spans
    j = np.minimum(x.astype(np.int64), spans - 1)
    t = (x - j)[..., None]
    j += (np.arange(p) * spans)[:, None]
    c = np.take(coef.reshape(-1, curve.DEGREE + 1, 4), j, axis=0)
    acc = c[..., curve.DEGREE, :].copy()
    for k in range(curve.DEGREE - 1, -1, -1):
        acc *= t
        acc += c[..., k, :]
    return acc[..., :3] / acc[..., 3:]


def _cumulative(rng: np.random.Generator, p: int, m: int) -> np.ndarray:
    steps = rng.exponential(1.0, (p, m - 1))
    steps[rng.random((p, m - 1)) < 0.1] = 0.0          # repeated vertices
    steps[0] = 0.0                                      # a zero-length polyline
    return np.concatenate([np.zeros((p, 1)), np.cumsum(steps, axis=1)], axis=1) + rng.uniform(0, 5, (p, 1))


@pytest.mark.parametrize("k", [2, 7, 300])
def test_stations_are_the_reference_bits(k: int) -> None:
    rng = np.random.default_rng(k)
    cum = _cumulative(rng, 6, 40)
    seg, frac = curve.arc_length_positions(cum, k)
    want_seg, want_frac = _ref_positions(cum, k)
    assert np.array_equal(seg, want_seg) and np.array_equal(frac, want_frac)


@pytest.mark.parametrize("zero_speed", [False, True])
def test_parameters_are_the_reference_bits(zero_speed: bool) -> None:
    rng = np.random.default_rng(3)
    cum = _cumulative(rng, 5, 30)
    ud = np.sort(rng.random(30))
    ud[0], ud[-1] = 0.0, 1.0
    speed = rng.uniform(0.1, 10.0, cum.shape)
    if zero_speed:
        speed[1, ::3] = 0.0
    for s in (None, speed):
        got = curve.resample_parameters(ud, cum, 101, speed=s)
        assert np.array_equal(got, _ref_parameters(ud, cum, 101, s))
    per_curve = np.tile(ud, (5, 1))
    assert np.array_equal(curve.resample_parameters(per_curve, cum, 50, speed=speed),
                          _ref_parameters(per_curve, cum, 50, speed))


def test_curve_points_are_the_reference_bits() -> None:
    rng = np.random.default_rng(4)
    control = rng.uniform(0, 500, (4, 12, 3))
    weights = np.ones(12)
    weights[[1, 10]] = 100.0
    u = np.sort(rng.random((4, 257)), axis=1)
    u[:, 0], u[:, -1] = 0.0, 1.0
    assert np.array_equal(curve.evaluate_curves_at(control, weights, u), _ref_points(control, weights, u))


def test_stations_reject_a_flat_array() -> None:
    with pytest.raises(InputError, match=r"\(P, M\)"):
        curve.arc_length_positions(np.arange(5.0), 3)


def _ref_trilinear(stack_maps: list[GridMap], pts: np.ndarray) -> np.ndarray:
    """The stacked reading as it was: (N, C) corner gathers, lerps over a trailing channel axis."""
    s = GridStack(stack_maps)
    q = pts[:, :s.ndim] * s.inv_res
    np.clip(q, 0.0, s.shape - 1.0, out=q)
    i0 = np.minimum(q.astype(np.int64), s._upper)
    t = (q - i0).astype(np.float32)
    base = (i0 * s._strides).sum(axis=1)
    corners = [s._data[base + off].copy() for off in s._offsets]
    for k in range(s.ndim - 1, -1, -1):
        corners = [a + (b - a) * t[:, k:k + 1] for a, b in zip(corners[0::2], corners[1::2], strict=True)]
    return corners[0][:, :len(stack_maps)]


def test_grid_stack_and_its_planar_channel_are_the_reference_bits() -> None:
    rng = np.random.default_rng(5)
    spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(20, 15, 7))
    cube = [GridMap(name=f"m{k}", spec=spec, data=rng.random(spec.shape, dtype=np.float32)) for k in range(3)]
    flat = GridMap(name="flat", spec=spec, data=rng.random(spec.shape[:2], dtype=np.float32) * 7)
    pts = rng.uniform([-5, -5, -5], [80, 60, 70], (3000, 3))
    got = GridStack(cube, planar=[flat]).sample(pts)
    assert np.array_equal(got[:, :3], _ref_trilinear(cube, pts))
    # constant in z, the planar channel is the bilinear reading exactly
    assert np.array_equal(got[:, 3], _ref_trilinear([flat], pts)[:, 0])


def _ref_interleaved(maps: list[GridMap], planar: list[GridMap], width: int) -> np.ndarray:
    """The stack's nodes as `GridStack` built them before issue 20: a zeroed array, one whole-array
    copy per channel, the planar maps repeated along z."""
    out = np.zeros((maps[0].data.size, width), dtype=np.float32)
    for k, m in enumerate(maps):
        out[:, k] = m.data.reshape(-1)
    for k, m in enumerate(planar, start=len(maps)):
        out[:, k] = np.repeat(m.data.reshape(-1), m.spec.shape[2])
    return out


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize(("n_maps", "n_planar", "width"), [(1, 0, 1), (2, 0, 2), (3, 0, 4), (3, 1, 4), (1, 1, 2),
                                                           (2, 1, 4), (5, 0, 5)])
def test_the_stack_is_built_block_by_block_to_the_same_bits(monkeypatch: pytest.MonkeyPatch, compiled: bool,
                                                            n_maps: int, n_planar: int, width: int) -> None:
    from missionplanner.objectives import batch, kernels

    monkeypatch.setattr(kernels, "ENABLED", compiled)
    # blocks and tiles smaller than the lattice, of sizes that do not divide it: the last ones are partial
    monkeypatch.setattr(batch, "_BUILD_NODES", 50)
    monkeypatch.setattr(batch, "_BUILD_TILE", 170)
    rng = np.random.default_rng(n_maps * 10 + n_planar)
    spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(13, 11, 7))
    cube = [GridMap(name=f"m{k}", spec=spec, data=rng.standard_normal(spec.shape).astype(np.float32))
            for k in range(n_maps)]
    flat = [GridMap(name=f"p{k}", spec=spec, data=rng.standard_normal(spec.shape[:2]).astype(np.float32))
            for k in range(n_planar)]
    stack = GridStack(cube, planar=flat)
    assert stack._data.shape == (spec.shape[0] * spec.shape[1] * spec.shape[2], width)
    assert stack._data.tobytes() == _ref_interleaved(cube, flat, width).tobytes()
    # a 2-D stack (the surface: height, obstacle)
    planes = [GridMap(name=f"s{k}", spec=spec, data=cube[0].data[..., k]) for k in range(2)]
    assert GridStack(planes)._data.tobytes() == np.stack([p.data.reshape(-1) for p in planes], axis=1).tobytes()


def test_a_stack_from_memory_mapped_maps_drops_their_pages_and_keeps_the_bits(tmp_path: Path) -> None:
    from missionplanner.objectives import batch

    rng = np.random.default_rng(11)
    spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(64, 64, 32))   # 512 kB per map: many pages
    arrays = [rng.standard_normal(spec.shape).astype(np.float32) for _ in range(3)]
    for k, a in enumerate(arrays):
        np.save(tmp_path / f"m{k}.npy", a)
    np.save(tmp_path / "p.npy", arrays[0][..., 0])
    mapped = [np.load(tmp_path / f"m{k}.npy", mmap_mode="r") for k in range(3)]
    cube = [GridMap(name=f"m{k}", spec=spec, data=m) for k, m in enumerate(mapped)]
    flat = GridMap(name="p", spec=spec, data=np.load(tmp_path / "p.npy", mmap_mode="r"))
    release = batch._page_release(cube[0].data.reshape(-1))
    if release is None:
        pytest.skip("no madvise(MADV_DONTNEED) on this platform")
    for m in cube:
        float(m.data.sum())                             # every page resident
    stack = GridStack(cube, planar=[flat])
    mem = [GridMap(name=f"m{k}", spec=spec, data=a) for k, a in enumerate(arrays)]
    assert stack._data.tobytes() == _ref_interleaved(mem, [GridMap(name="p", spec=spec, data=arrays[0][..., 0])],
                                                      4).tobytes()
    # the maps read the same after their pages were dropped (the file is still there)
    for m, a in zip(cube, arrays, strict=True):
        assert np.array_equal(m.data, a)
    # only read-only file mappings are released: a copy, a writable or a private mapping is left alone
    assert batch._page_release(arrays[0].reshape(-1)) is None
    assert batch._page_release(np.load(tmp_path / "m0.npy", mmap_mode="c").reshape(-1)) is None
    assert batch._page_release(np.load(tmp_path / "m0.npy", mmap_mode="r+").reshape(-1)) is None


def _resident_kb(address: int) -> int:
    """Rss of the mapping of this process that holds ``address`` (``/proc/self/smaps``)."""
    inside = False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        head = line.split()[0]
        if "-" in head and not head.endswith(":"):
            lo, hi = (int(v, 16) for v in head.split("-"))
            inside = lo <= address < hi
        elif inside and head == "Rss:":
            return int(line.split()[1])
    raise AssertionError(f"no mapping holds {address:#x}")


def test_released_pages_leave_the_resident_set(tmp_path: Path) -> None:
    from missionplanner.objectives import batch

    if not Path("/proc/self/smaps").exists():
        pytest.skip("no /proc/self/smaps on this platform")
    spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(128, 128, 64))  # 4 MB
    np.save(tmp_path / "m.npy", np.ones(spec.shape, dtype=np.float32))
    data = np.load(tmp_path / "m.npy", mmap_mode="r").reshape(-1)
    release = batch._page_release(data)
    if release is None:
        pytest.skip("no madvise(MADV_DONTNEED) on this platform")
    float(data.sum())
    assert _resident_kb(data.ctypes.data) >= 4096
    release(0, data.size // 2)
    assert 2000 <= _resident_kb(data.ctypes.data) <= 2100         # the first half's pages are gone
    release(data.size // 2, data.size)
    assert _resident_kb(data.ctypes.data) == 0
    assert float(data.sum()) == data.size                          # read back from the file


def test_a_planar_map_off_the_lattice_raises() -> None:
    spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(20, 15, 7))
    cube = [GridMap(name="m", spec=spec, data=np.ones(spec.shape, dtype=np.float32))]
    wrong = GridMap(name="w", spec=GridSpec(resolution=(4.0, 4.0, 10.0), shape=(19, 15, 7)), data=np.ones((19, 15), dtype=np.float32))
    with pytest.raises(InputError, match="planar map 'w'"):
        GridStack(cube, planar=[wrong])
    with pytest.raises(InputError, match="planar map"):
        GridStack([GridMap(name="f", spec=spec, data=np.ones(spec.shape[:2], dtype=np.float32))], planar=[wrong])


@pytest.mark.parametrize("sampling", ["nearest", "bilinear"])
def test_the_obstacle_channel_reads_as_the_surface_stack(sampling: str) -> None:
    maps = synthetic_maps()
    settings = DEFAULT.replace(height_sampling=sampling)
    ev = PathEvaluator(maps, start=np.array([20.0, 40, 0]), goal=np.array([380.0, 280, 0]), n_control=9,
                       settings=settings)
    assert ev._grid_stack is not None and ev._grid_stack.planar == ("obstacle",)
    X = np.random.default_rng(6).uniform(ev.xl, ev.xu, (5, ev.n_var))
    fast = ev.batch(X)
    plain = GridStack([maps.objectives[n] for n in ev.grid_names])       # no planar channel
    slow = PathBatch(control=fast.control, free=fast.free, points=fast.points, maps=maps, settings=settings,
                     grid_stack=plain, surface_stack=ev._surface_stack)
    for a, b in zip(fast.surface, slow.surface, strict=True):
        assert np.array_equal(a, b)
    for name in ev.grid_names:
        assert np.array_equal(fast.grid_values(name), slow.grid_values(name))
    ref = _ref_trilinear([maps.height, maps.obstacle], fast.points.reshape(-1, 3))
    assert np.array_equal(fast.surface[1].reshape(-1), ref[:, 1])
