"""The seed search (`seeding.grid_path`, an A* in `missionplanner.gridsearch`) finds the full-grid
Dijkstra optimum.

The full-grid search is ``grid_path(..., bound=inf)``: one scikit-image ``MCP_Geometric`` pass over the
whole grid that stops at the goal, which is what the seeds ran before the search was bounded.
"""

from __future__ import annotations

import numpy as np
import pytest
from planner_city import GOAL, START, synthetic_maps

from missionplanner import gridsearch, seeding
from missionplanner.settings import DEFAULT

RES = (10.0, 10.0, 10.0)
ENERGY_SAMPLING = (10.0, 10.0, 10.0 * 0.5 * (DEFAULT.climb_factor + DEFAULT.descent_factor))


def _city(seed: int, shape: tuple[int, int, int] = (36, 28, 12), *, smooth: bool = False
          ) -> tuple[np.ndarray, np.ndarray]:
    """A small synthetic city as a Dijkstra grid: blocks of random height on a street grid, the two
    lowest layers below the minimum flight height; node costs either rough (uniform 1–6, a distinct
    optimum) or smooth (a distance-to-street gradient as the risk and noise maps have, many ties)."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = shape
    x, y = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    street = (x % 6 < 2) | (y % 6 < 2)
    heights = rng.integers(2, nz + 1, size=(nx // 6 + 1, ny // 6 + 1))
    heights[rng.random(heights.shape) < 0.15] = 0                     # empty lots
    top = np.where(street, 0, heights[x // 6, y // 6])
    z = np.arange(nz)[None, None, :]
    blocked = (z < 2) | (z < top[..., None])
    if smooth:
        base = np.minimum(x % 6, y % 6).astype(float) + 1.0
        costs = np.broadcast_to(base[..., None] * (1.0 + 0.1 * z), shape).copy()
    else:
        costs = rng.uniform(1.0, 6.0, size=shape)
    costs[blocked] = np.inf
    return costs, blocked


def _free_pair(blocked: np.ndarray, rng: np.random.Generator) -> tuple[tuple[int, int, int], ...]:
    free = np.argwhere(~blocked)
    a, b = free[rng.choice(len(free), size=2, replace=False)]
    return tuple(int(v) for v in a), tuple(int(v) for v in b)


def _check_path(costs: np.ndarray, nodes: np.ndarray, start: tuple, goal: tuple,
                offsets: list[tuple[int, int, int]] | None) -> None:
    assert tuple(nodes[0]) == start and tuple(nodes[-1]) == goal
    assert np.isfinite(costs[tuple(nodes.T)]).all()
    steps = {tuple(int(v) for v in s) for s in np.diff(nodes, axis=0)}
    allowed = ({(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)} - {(0, 0, 0)}
               if offsets is None else set(offsets))
    assert steps <= allowed


@pytest.mark.parametrize("pairs", [False, True], ids=["column-minima", "column-pairs"])
@pytest.mark.parametrize("smooth", [False, True], ids=["rough", "ties"])
@pytest.mark.parametrize("city", range(4))
def test_bounded_search_equals_the_full_grid_search(monkeypatch, city, smooth, pairs):
    # the column-pair bound only runs on large grids: forced here on small ones
    monkeypatch.setattr(seeding, "_PAIR_BOUND_MIN_NODES", 0 if pairs else 10**12)
    costs, blocked = _city(city, smooth=smooth)
    rng = np.random.default_rng(100 + city)
    for _ in range(5):
        s, g = _free_pair(blocked, rng)
        full_nodes, full = seeding.grid_path(costs, s, g, sampling=RES, bound=np.inf)
        nodes, cost = seeding.grid_path(costs, s, g, sampling=RES)
        assert np.isfinite(full)
        assert cost == pytest.approx(full, rel=1e-9, abs=0.0)
        _check_path(costs, nodes, s, g, None)
        # the path returned is worth what the search says it is, on the whole grid's costs
        assert seeding.path_cost(costs, nodes, RES) == pytest.approx(full, rel=1e-9, abs=0.0)
        if not smooth:
            # rough costs have one optimum: the same path, node for node
            np.testing.assert_array_equal(nodes, full_nodes)


@pytest.mark.parametrize("city", range(3))
def test_bounded_energy_search_equals_the_full_grid_search(city):
    # the energy seed's move set (8 horizontal + up/down) and stretched z: unit costs, ties everywhere
    costs, blocked = _city(city)
    unit = np.where(blocked, np.inf, 1.0)
    offsets = seeding._ENERGY_OFFSETS
    rng = np.random.default_rng(200 + city)
    for _ in range(5):
        s, g = _free_pair(blocked, rng)
        _, full = seeding.grid_path(unit, s, g, sampling=ENERGY_SAMPLING, offsets=offsets, bound=np.inf)
        nodes, cost = seeding.grid_path(unit, s, g, sampling=ENERGY_SAMPLING, offsets=offsets, c_min=1.0)
        assert cost == pytest.approx(full, rel=1e-9, abs=0.0)
        _check_path(unit, nodes, s, g, offsets)


def test_a_known_path_bounds_the_search_to_the_same_optimum():
    costs, blocked = _city(7)
    rng = np.random.default_rng(7)
    s, g = _free_pair(blocked, rng)
    _, full = seeding.grid_path(costs, s, g, sampling=RES, bound=np.inf)
    # any feasible path bounds the optimum; a poor one (the optimum of other costs) still gives it
    other = np.where(np.isfinite(costs), rng.uniform(1.0, 6.0, size=costs.shape), np.inf)
    detour, _ = seeding.grid_path(other, s, g, sampling=RES, bound=np.inf)
    bound = seeding.path_cost(costs, detour, RES)
    assert bound > full
    _, cost = seeding.grid_path(costs, s, g, sampling=RES, bound=bound)
    assert cost == pytest.approx(full, rel=1e-9, abs=0.0)
    # the optimum itself as the bound (the tightest band, every node of the optimum on its rim or inside)
    _, cost = seeding.grid_path(costs, s, g, sampling=RES, bound=full)
    assert cost == pytest.approx(full, rel=1e-9, abs=0.0)


def test_a_bound_below_the_optimum_loses_it_in_the_kernel_and_only_costs_time_in_grid_path():
    # what the equality tests guard against: pruning tighter than the proof allows misses the optimum
    costs, blocked = _city(3)
    s, g = _free_pair(blocked, np.random.default_rng(3))
    _, full = seeding.grid_path(costs, s, g, sampling=RES, bound=np.inf)
    _, cost, _ = gridsearch.astar(costs, s, g, offsets=gridsearch.neighbourhood(26), sampling=RES,
                                  metric=gridsearch.OCTILE_3D, c_min=1.0, limit=0.5 * full)
    assert not cost <= full * (1 + 1e-9)
    # grid_path takes a bound that is no path's cost as a wrong hint and searches without it
    _, cost = seeding.grid_path(costs, s, g, sampling=RES, bound=0.5 * full)
    assert cost == pytest.approx(full, rel=1e-9, abs=0.0)


def test_cut_off_pair_is_inf_both_ways():
    costs, _ = _city(1)
    costs[15:17, :, :] = np.inf
    s, g = (2, 2, 11), (30, 20, 11)
    assert seeding.grid_path(costs, s, g, sampling=RES)[1] == np.inf
    assert seeding.grid_path(costs, s, g, sampling=RES, bound=np.inf)[1] == np.inf


def test_zero_cost_nodes_fall_back_to_the_full_grid():
    costs, blocked = _city(2)
    costs[np.isfinite(costs)] = 0.0
    costs[5, 5, 5] = 1.0
    s, g = _free_pair(blocked, np.random.default_rng(2))
    nodes, cost = seeding.grid_path(costs, s, g, sampling=RES)
    assert cost == 0.0 and tuple(nodes[-1]) == g


@pytest.mark.parametrize("costs, start, goal, sampling, match", [
    (np.ones((4, 4)), (0, 0, 0), (1, 1, 1), RES, "3-D cost grid"),
    (np.ones((4, 4, 4)), (0, 0, 0), (1, 1, 1), (10.0, 10.0), "three positive spacings"),
    (np.ones((4, 4, 4)), (0, 0, 0), (1, 1, 1), (10.0, 0.0, 10.0), "three positive spacings"),
    (np.ones((4, 4, 4)), (0, 0, 0), (4, 1, 1), RES, "goal node .* outside the grid"),
    (np.ones((4, 4, 4)), (-1, 0, 0), (1, 1, 1), RES, "start node .* outside the grid"),
])
def test_bad_input_is_a_clear_error(costs, start, goal, sampling, match):
    with pytest.raises(ValueError, match=match):
        seeding.grid_path(costs, start, goal, sampling=sampling)


@pytest.mark.parametrize("large", [False, True], ids=["small-grid", "large-grid"])
@pytest.mark.parametrize("workers", [1, 2])
def test_seeds_equal_the_full_grid_seeds(monkeypatch, workers, large):
    # the grid objectives' searches run on the map threads when there are two; on a large grid the
    # first one starts beside the energy search, without the energy path's bound
    from missionplanner import grids

    monkeypatch.setattr(grids, "WORKERS", workers)
    if large:
        monkeypatch.setattr(seeding, "_PAIR_BOUND_MIN_NODES", 0)
    maps = synthetic_maps()
    grid = seeding.dijkstra_grid(maps)
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL, grid=grid)
    zmin = maps.min_flight_height
    ns = seeding._free_node(grid, np.array([*START[:2], max(START[2], zmin)]), "start")
    ng = seeding._free_node(grid, np.array([*GOAL[:2], max(GOAL[2], zmin)]), "goal")
    for s in seeds:
        if s.objective == "energy":
            unit = np.where(grid.blocked, np.inf, 1.0)
            _, full = seeding.grid_path(unit, ns, ng, sampling=ENERGY_SAMPLING,
                                        offsets=seeding._ENERGY_OFFSETS, bound=np.inf)
        else:
            _, full = seeding.grid_path(grid.costs[s.objective], ns, ng, sampling=RES, bound=np.inf)
        assert s.grid_cost == pytest.approx(full, rel=1e-9, abs=0.0), s.objective


def _column_bound(costs: np.ndarray, goal: tuple, sampling: tuple, offsets: np.ndarray, pairs: bool) -> np.ndarray:
    """Either column bound of `seeding.grid_path`: distances over the column minima, or over the column pairs."""
    column = gridsearch.column_minima(costs)
    to_goal = gridsearch.distances(column, (goal[0], goal[1], 0), offsets=gridsearch.neighbourhood(10)[:8],
                                   sampling=(sampling[0], sampling[1], 1.0))[..., 0]
    if not pairs:
        return to_goal
    tighter = gridsearch.column_bounds(costs, goal, offsets=offsets, sampling=sampling)
    assert (tighter[np.isfinite(to_goal)] >= to_goal[np.isfinite(to_goal)] * (1 - 1e-12)).all()
    return tighter


def _heuristic(costs: np.ndarray, goal: tuple, sampling: tuple, offsets: np.ndarray, pairs: bool) -> np.ndarray:
    """The heuristic `seeding.grid_path` hands to the A*, on the whole grid, with either column bound."""
    column = gridsearch.column_minima(costs)
    c_min = float(column[np.isfinite(column)].min())
    return gridsearch.heuristic(costs.shape, goal, sampling=sampling,
                                metric=seeding._metric(offsets, np.array(sampling)),
                                column=_column_bound(costs, goal, sampling, offsets, pairs), c_min=c_min)


@pytest.mark.parametrize("pairs", [False, True], ids=["column-minima", "column-pairs"])
@pytest.mark.parametrize("energy", [False, True], ids=["26", "energy"])
@pytest.mark.parametrize("smooth", [False, True], ids=["rough", "ties"])
@pytest.mark.parametrize("city", range(3))
def test_the_heuristic_is_admissible_and_consistent(city, smooth, energy, pairs):
    # what makes the A* exact: h never exceeds the exact cost to the goal (admissible), and across
    # every move h(a) ≤ cost(a, b) + h(b) (consistent), so a settled node's cost is final
    from skimage.graph import MCP_Geometric

    costs, blocked = _city(city, smooth=smooth)
    sampling = ENERGY_SAMPLING if energy else RES
    offsets = np.array(seeding._ENERGY_OFFSETS) if energy else gridsearch.neighbourhood(26)
    if energy:
        costs = np.where(blocked, np.inf, 1.0)
    _, g = _free_pair(blocked, np.random.default_rng(300 + city))
    h = _heuristic(costs, g, sampling, offsets, pairs)
    exact = MCP_Geometric(costs, offsets=offsets, sampling=sampling).find_costs([g])[0]
    reached = np.isfinite(exact)
    assert (h[reached] <= exact[reached] * (1 + 1e-12) + 1e-9).all()
    n = costs.shape
    for off in offsets:
        a = tuple(slice(max(0, -o), n[k] - max(0, o)) for k, o in enumerate(off))
        b = tuple(slice(max(0, o), n[k] - max(0, -o)) for k, o in enumerate(off))
        edge = np.sqrt(((off * np.array(sampling)) ** 2).sum()) * 0.5 * (costs[a] + costs[b])
        ok = np.isfinite(edge)
        assert (h[a][ok] <= edge[ok] + h[b][ok] + 1e-9 * (1 + h[a][ok])).all()
    # and a bound worth having: within a factor of two of the exact cost at the farthest reached node
    far = np.unravel_index(np.argmax(np.where(reached, exact, -1)), n)
    assert exact[far] <= 2.0 * h[far]


@pytest.mark.parametrize("smooth", [False, True], ids=["rough", "ties"])
def test_the_search_settles_a_fraction_of_the_grid_and_the_column_bound_helps(smooth):
    costs, blocked = _city(4, shape=(60, 50, 12), smooth=smooth)
    s, g = (18, 12, 11), (42, 36, 11)
    _, full = seeding.grid_path(costs, s, g, sampling=RES, bound=np.inf)
    column = gridsearch.column_minima(costs)
    to_goal = gridsearch.distances(column, (g[0], g[1], 0), offsets=gridsearch.neighbourhood(10)[:8],
                                   sampling=(10.0, 10.0, 1.0))[..., 0]
    settled = {}
    for name, col in (("distance only", None), ("with columns", to_goal)):
        _, cost, settled[name] = gridsearch.astar(costs, s, g, offsets=gridsearch.neighbourhood(26), sampling=RES,
                                                  metric=gridsearch.OCTILE_3D, column=col,
                                                  c_min=float(column[np.isfinite(column)].min()))
        assert cost == pytest.approx(full, rel=1e-9, abs=0.0)
    assert settled["with columns"] < settled["distance only"]
    assert settled["with columns"] < 0.25 * (~blocked).sum()


def test_the_column_pair_bound_needs_a_symmetric_move_set():
    with pytest.raises(ValueError, match="symmetric"):
        gridsearch.column_bounds(np.ones((4, 4, 3)), (3, 3, 1), offsets=np.array([(1, 0, 0), (0, 1, 0)]),
                                 sampling=RES)


@pytest.mark.parametrize("smooth", [False, True], ids=["rough", "ties"])
def test_the_column_pair_bound_settles_fewer_nodes_for_the_same_optimum(smooth):
    costs, blocked = _city(4, shape=(60, 50, 12), smooth=smooth)
    s, g = (18, 12, 11), (42, 36, 11)
    _, full = seeding.grid_path(costs, s, g, sampling=RES, bound=np.inf)
    settled = {}
    for pairs in (False, True):
        column = gridsearch.column_minima(costs)
        _, cost, settled[pairs] = gridsearch.astar(
            costs, s, g, offsets=gridsearch.neighbourhood(26), sampling=RES, metric=gridsearch.OCTILE_3D,
            column=_column_bound(costs, g, RES, gridsearch.neighbourhood(26), pairs),
            c_min=float(column[np.isfinite(column)].min()))
        assert cost == pytest.approx(full, rel=1e-9, abs=0.0)
    assert settled[True] < settled[False]


def test_an_impassable_start_node_is_unreachable_both_ways():
    # its column stays passable above it, and a walled-off pocket is unreachable
    costs, _ = _city(5)
    costs[:, :, 11] = 2.0
    costs[30:34, 20:24, :] = np.inf
    costs[31:33, 21:23, 11] = 1.0                       # a pocket no column path reaches
    s, g = (3, 3, 11), (25, 20, 11)
    costs[s] = np.inf
    assert seeding.grid_path(costs, s, g, sampling=RES, bound=np.inf)[1] == np.inf
    assert seeding.grid_path(costs, s, g, sampling=RES)[1] == np.inf


def test_the_installed_mcp_stops_at_the_goal_and_never_enters_inf_or_negative_nodes():
    # what the band relies on, checked on the installed scikit-image rather than taken from its docs
    from skimage.graph import MCP_Geometric

    rng = np.random.default_rng(0)
    costs = rng.uniform(1.0, 3.0, size=(60, 60, 6))
    s, g = (5, 5, 2), (15, 15, 2)
    cumulative, _ = MCP_Geometric(costs, sampling=RES).find_costs([s], [g], find_all_ends=False)
    assert np.isfinite(cumulative[g])
    assert np.isfinite(cumulative).mean() < 0.5             # stopped long before settling the grid
    walled = costs.copy()
    walled[:, 10, :] = np.inf
    walled[30, 10, 3] = -1.0                                 # a negative "hole" in the wall
    cumulative, _ = MCP_Geometric(walled, sampling=RES).find_costs([s], [g], find_all_ends=False)
    assert cumulative[g] == np.inf


def _whole_grid_resample(data, resolution, axes):
    """`seeding._resample` before issue 20: the whole grid converted to float64 first."""
    out = np.asarray(data, dtype=np.float64)
    for ax, coords in enumerate(axes):
        n = out.shape[ax]
        if n == 1:
            out = np.repeat(out, len(coords), axis=ax) if len(coords) != 1 else out
            continue
        u = np.clip(coords / resolution[ax], 0.0, n - 1.0)
        i0 = np.minimum(np.floor(u).astype(np.int64), n - 2)
        t = u - i0
        shape = [1] * out.ndim
        shape[ax] = len(coords)
        t = t.reshape(shape)
        out = np.take(out, i0, axis=ax) * (1.0 - t) + np.take(out, i0 + 1, axis=ax) * t
    return out


@pytest.mark.parametrize("dijkstra_resolution", [(10.0, 10.0, 10.0), (6.0, 14.0, 10.0), (3.0, 3.0, 10.0)])
def test_the_dijkstra_grid_in_slabs_equals_the_whole_grid_resampling(monkeypatch, dijkstra_resolution):
    from missionplanner import grids

    monkeypatch.setattr(grids, "TILE", 3)
    monkeypatch.setattr(grids, "WORKERS", 2)
    maps = synthetic_maps()
    settings = DEFAULT.replace(dijkstra_resolution=dijkstra_resolution)
    grid = seeding.dijkstra_grid(maps, settings=settings)
    axes = [grid.spec.axis(i) for i in range(3)]
    for name, m in maps.objectives.items():
        want = _whole_grid_resample(m.data, m.spec.resolution, axes)
        want[grid.blocked] = np.inf
        assert grid.costs[name].dtype == np.float64 and np.array_equal(grid.costs[name], want), name


@pytest.mark.parametrize("shape", [(1, 4, 1), (3, 1, 5), (4, 5, 1), (2, 2, 2)])
def test_the_compiled_slab_resampling_equals_the_per_axis_passes_also_on_axes_of_one_node(shape):
    from missionplanner import gridsearch

    rng = np.random.default_rng(3)
    data = rng.uniform(1.0, 9.0, shape).astype(np.float32)
    resolution = (4.0, 4.0, 10.0)
    axes = [np.linspace(0.0, 4.0 * (n - 1) + 3.0, 2 * n + 1) for n in shape]    # past the last node too
    weights = [seeding._lerp_weights(a, r, n) for a, r, n in zip(axes, resolution, shape, strict=True)]
    blocked = np.zeros([len(a) for a in axes], dtype=bool)
    blocked[0, 0, 0] = True
    out = np.empty(blocked.shape)
    gridsearch.trilinear_slab(data, lo=0, weights=weights, blocked=blocked, out=out)
    want = _whole_grid_resample(data, resolution, axes)
    want[blocked] = np.inf
    assert np.array_equal(out, want)
