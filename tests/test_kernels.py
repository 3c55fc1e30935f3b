"""The compiled evaluation (objectives.kernels) against the numpy formulation it replaces (issue 19 §7).

`kernels.ENABLED = False` runs the evaluator's numpy pipeline; both must agree on random populations:
the sample parameters and points to the bit (same arithmetic in the same order), the map readings to
the bit, F and G to the rounding of the per-path sums (sequential in the kernel, pairwise in numpy).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from planner_city import GOAL, START, synthetic_maps

from missionplanner.evaluation import PathEvaluator
from missionplanner.grids import read_only
from missionplanner.objectives import kernels

MAPS = synthetic_maps()


@contextmanager
def numpy_path() -> Iterator[None]:
    kernels.ENABLED = False
    try:
        yield
    finally:
        kernels.ENABLED = True


def both(ev: PathEvaluator, X: np.ndarray) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """(F, G, u, points) compiled and with numpy."""
    fast = (*ev.evaluate(X), ev.sample_parameters(X), ev.sample(X))
    with numpy_path():
        slow = (*ev.evaluate(X), ev.sample_parameters(X), ev.sample(X))
    return fast, slow


def assert_same(fast: tuple[np.ndarray, ...], slow: tuple[np.ndarray, ...]) -> None:
    (F, G, u, pts), (F0, G0, u0, pts0) = fast, slow
    np.testing.assert_array_equal(u, u0)
    np.testing.assert_array_equal(pts, pts0)
    np.testing.assert_allclose(F, F0, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(G, G0, rtol=1e-12, atol=1e-9)
    assert np.array_equal(G > 0, G0 > 0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n_control=st.integers(5, 40), size=st.integers(1, 12), spread=st.floats(0.0, 0.4),
       low=st.floats(0.0, 140.0), seed=st.integers(0, 2**32 - 1))
def test_compiled_evaluation_equals_numpy_on_random_populations(n_control: int, size: int, spread: float, low: float,
                                                                seed: int) -> None:
    ev = PathEvaluator(MAPS, start=START, goal=GOAL, n_control=n_control)
    rng = np.random.default_rng(seed)
    line = np.linspace(START, GOAL, n_control)[ev.free]
    X = line[None] + rng.normal(0.0, spread, (size, ev.free.size, 3)) * ev.extent
    X[..., 2] = rng.uniform(low, 150.0, (size, ev.free.size))    # some paths through the blocks
    X = np.clip(X.reshape(size, -1), ev.xl, ev.xu)
    assert_same(*both(ev, X))


def test_a_point_like_path_takes_the_numpy_sampler_and_still_agrees() -> None:
    # every control point on the start: zero length, which the compiled sampler leaves to numpy
    start = np.array([200.0, 160.0, 60.0])
    ev = PathEvaluator(MAPS, start=start, goal=start, n_control=6)
    X = np.vstack([np.tile(start, ev.free.size), np.tile(start + [40.0, 10.0, 20.0], ev.free.size)])
    assert_same(*both(ev, X))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), height64=st.booleans())
def test_one_map_pass_equals_the_stack_interpolation_to_the_bit(seed: int, height64: bool) -> None:
    ev = PathEvaluator(MAPS, start=START, goal=GOAL, n_control=5)
    stack = ev._grid_stack
    assert stack is not None and stack.names == ("risk", "radio", "noise", "obstacle")
    rng = np.random.default_rng(seed)
    n = 500
    # inside and outside the box (clamped), and exactly on nodes and the upper faces
    pts = rng.uniform(-20.0, 1.1, (n, 3)) * np.array(MAPS.spec.extent) * 1.05
    pts[: n // 5] = np.round(pts[: n // 5] / MAPS.spec.resolution) * MAPS.spec.resolution
    pts[n // 5: n // 4] = MAPS.spec.extent
    x, y, z = (np.ascontiguousarray(pts[:, a]) for a in range(3))
    h_map: np.ndarray = np.asarray(MAPS.height.data, dtype=np.float64 if height64 else np.float32)
    values, obstacle = np.empty((3, n), dtype=np.float32), np.empty(n, dtype=np.float32)
    height = np.empty(n, dtype=h_map.dtype)
    kernels.read_maps(x, y, z, stack._data, stack.shape, stack.inv_res, read_only(h_map.reshape(-1)), values, obstacle,
                      height)
    cells, fractions = stack.locate([x.copy(), y.copy(), z.copy()])
    want = stack.interpolate(cells, fractions)
    np.testing.assert_array_equal(values, want[:, :3].T)
    np.testing.assert_array_equal(obstacle, want[:, 3])
    ny = h_map.shape[1]
    nearest = (cells[0] + (fractions[0] >= 0.5)) * ny + cells[1] + (fractions[1] >= 0.5)
    np.testing.assert_array_equal(height, h_map.reshape(-1)[nearest])


@pytest.mark.parametrize("n_control", [5, 56])
def test_the_compiled_sums_equal_the_terms_per_path(n_control: int) -> None:
    ev = PathEvaluator(MAPS, start=START, goal=GOAL, n_control=n_control)
    rng = np.random.default_rng(n_control)
    X = rng.uniform(ev.xl, ev.xu, (7, ev.n_var))
    batch = ev.batch(X)
    integrals, depth, unsafe = batch.path_sums()
    with numpy_path():
        ref = ev.batch(X)
        from missionplanner.objectives import collision, line_integral
        for c, name in enumerate(("risk", "radio", "noise")):
            np.testing.assert_allclose(integrals[c], line_integral.grid_objective(name)(ref), rtol=1e-12)
        np.testing.assert_allclose(depth, collision.height_map(ref), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(unsafe, collision.obstacle_map(ref), rtol=1e-12, atol=1e-9)


def test_writable_and_read_only_maps_share_one_compiled_variant(monkeypatch: pytest.MonkeyPatch) -> None:
    # numba types read-only arrays apart: maps from the memory-mapped cache or a Dask worker's
    # scatter are read-only, maps built in the process are not; without one variant a batch worker
    # compiled a second set of kernels on its first pair (issue 18). The calls' numba types are
    # compared, not the kernels' signature lists, which every earlier caller in the process adds to.
    import numba

    from missionplanner import gridsearch, seeding

    calls: dict[str, list[tuple[object, ...]]] = {}

    def spy(module: object, name: str) -> None:
        kernel = getattr(module, name)

        def typed(*args: object) -> object:
            calls.setdefault(name, []).append(tuple(numba.typeof(a) for a in args))
            return kernel(*args)
        monkeypatch.setattr(module, name, typed)

    spy(kernels, "read_maps")
    spy(gridsearch, "_trilinear_slab")
    frozen = copy.deepcopy(MAPS)
    for m in [frozen.height, frozen.obstacle, *frozen.objectives.values()]:
        m.data.flags.writeable = False
    results, types = [], []
    for maps in (MAPS, frozen):
        calls.clear()
        ev = PathEvaluator(maps, start=START, goal=GOAL, n_control=5)
        X = np.linspace(START, GOAL, 5)[ev.free].reshape(1, -1)
        results.append(ev.evaluate(X))
        seeding.dijkstra_grid(maps)
        types.append({name: set(sigs) for name, sigs in calls.items()})
    np.testing.assert_array_equal(results[0][0], results[1][0])
    assert set(types[0]) == {"read_maps", "_trilinear_slab"}, types[0]
    assert types[0] == types[1]
    for name, arg in (("read_maps", 6), ("_trilinear_slab", 0)):
        assert all(not sig[arg].mutable for sig in types[0][name]), (name, types[0][name])
