"""`missionplanner.gridsearch` on its own, against references that share none of its code.

- The A* against scikit-image's ``MCP_Geometric`` (the edge cost it copies) on small random grids: nodes
  on every face, zero-cost and impassable nodes, unequal spacings, both move sets, with and without
  the column bound.
- The heuristic's metrics: exact on an empty lattice, for the moves each is made for.
- The column-pair bound against a brute-force Dijkstra over the columns (scipy).
- Every kernel inside its arrays: numba does not check indices unless asked, so one test runs the
  kernels again with its bounds checks on, in a process of its own.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from skimage.graph import MCP_Geometric

from missionplanner import gridsearch, seeding

MOVES = {"26": gridsearch.neighbourhood(26), "energy": gridsearch.neighbourhood(10)}


def _mcp_cost(costs: np.ndarray, start: tuple, goal: tuple, moves: np.ndarray, sampling: tuple) -> float:
    cumulative, _ = MCP_Geometric(costs, offsets=moves, sampling=sampling).find_costs([start])
    return float(cumulative[goal])


def _path_cost(costs: np.ndarray, nodes: np.ndarray, sampling: tuple) -> float:
    steps = np.diff(nodes, axis=0) * np.asarray(sampling)
    c = costs[tuple(nodes.T)]
    return float(np.sum(np.linalg.norm(steps, axis=1) * 0.5 * (c[:-1] + c[1:])))


def _search(costs: np.ndarray, start: tuple, goal: tuple, moves: np.ndarray, sampling: tuple, *,
            bound: str, limit: float = math.inf) -> tuple[np.ndarray, float, int]:
    passable = costs[(costs >= 0) & np.isfinite(costs)]
    c_min = float(passable.min()) if bound == "c_min" else 0.0
    column = (gridsearch.column_bounds(costs, goal, offsets=moves, sampling=sampling)
              if bound == "column" else None)
    metric = seeding._metric(moves, np.asarray(sampling, dtype=float))
    return gridsearch.astar(costs, start, goal, offsets=moves, sampling=sampling, metric=metric,
                            column=column, c_min=c_min, limit=limit)


def _check(costs: np.ndarray, start: tuple, goal: tuple, moves: np.ndarray, sampling: tuple, bound: str) -> None:
    want = _mcp_cost(costs, start, goal, moves, sampling)
    nodes, cost, _ = _search(costs, start, goal, moves, sampling, bound=bound)
    if not math.isfinite(want):
        assert cost == math.inf and nodes.shape == (0, 3)
        return
    assert cost == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert tuple(nodes[0]) == start and tuple(nodes[-1]) == goal
    allowed = {tuple(int(v) for v in m) for m in moves}
    assert {tuple(int(v) for v in s) for s in np.diff(nodes, axis=0)} <= allowed
    c = costs[tuple(nodes.T)]
    assert ((c >= 0) & np.isfinite(c)).all()
    assert _path_cost(costs, nodes, sampling) == pytest.approx(cost, rel=1e-9, abs=1e-12)


@st.composite
def _grids(draw: st.DrawFn) -> tuple[np.ndarray, tuple, tuple, str, tuple, str]:
    shape = tuple(draw(st.integers(1, 5)) for _ in range(3))
    values = draw(st.lists(st.sampled_from([0.0, 0.4, 1.0, 2.5, 6.0, math.inf, -1.0]),
                           min_size=math.prod(shape), max_size=math.prod(shape)))
    costs = np.array(values).reshape(shape)
    start, goal = (tuple(draw(st.integers(0, n - 1)) for n in shape) for _ in range(2))
    costs[start] = costs[goal] = 1.0
    moves = draw(st.sampled_from(sorted(MOVES)))
    sampling = tuple(draw(st.sampled_from([3.0, 6.0, 10.0, 14.0])) for _ in range(3))
    return costs, start, goal, moves, sampling, draw(st.sampled_from(["none", "c_min", "column"]))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_grids())
def test_astar_equals_mcp_geometric_on_small_random_grids(case):
    costs, start, goal, moves, sampling, bound = case
    _check(costs, start, goal, MOVES[moves], sampling, bound)


# A node on a face has moves that would leave the grid; a flat index step taken there would land on
# the far face (x, y) or in the neighbouring column (z). Each goal below is one such wrong step away
# from its start, and farther by every real path.
@pytest.mark.parametrize("start, goal", [
    ((0, 1, 1), (2, 1, 1)),     # x = 0, a step to -x
    ((1, 2, 1), (2, 0, 1)),     # y = ny - 1, a step to +y
    ((1, 1, 0), (1, 0, 2)),     # z = 0, a step down
    ((1, 1, 2), (1, 2, 0)),     # z = nz - 1, a step up
    ((2, 2, 2), (0, 0, 0)),     # the goal at node 0
    ((0, 0, 0), (2, 2, 2)),     # the goal at the last node
])
@pytest.mark.parametrize("bound", ["none", "c_min", "column"])
def test_no_move_leaves_the_grid_through_a_face(start, goal, bound):
    costs = np.ones((3, 3, 3))
    _check(costs, start, goal, MOVES["26"], (10.0, 10.0, 10.0), bound)


@pytest.mark.parametrize("seed", range(4))
def test_a_limit_equal_to_the_optimum_keeps_it(seed):
    # continuous costs: one optimum, found by the same additions with and without the limit
    costs = np.random.default_rng(seed).uniform(1.0, 6.0, size=(7, 6, 5))
    start, goal = (0, 5, 1), (6, 0, 3)
    nodes, cost, settled = _search(costs, start, goal, MOVES["26"], (10.0, 10.0, 10.0), bound="column")
    limited, same, fewer = _search(costs, start, goal, MOVES["26"], (10.0, 10.0, 10.0), bound="column",
                                   limit=cost)
    assert same == cost and np.array_equal(limited, nodes) and fewer <= settled
    assert _search(costs, start, goal, MOVES["26"], (10.0, 10.0, 10.0), bound="column",
                   limit=np.nextafter(cost, 0.0))[1] == math.inf


@pytest.mark.parametrize("shape, goal", [((6, 4, 3), (4, 1, 2)), ((3, 7, 4), (0, 5, 1))])
def test_the_metrics_are_exact_on_an_empty_lattice(shape, goal):
    # with every node at cost 1 the cheapest path is the shortest move sequence, which each metric
    # gives in closed form for the moves it is made for; a looser or tighter formula fails here
    ones = np.ones(shape)
    for moves, sampling, metric in ((MOVES["26"], (10.0, 10.0, 10.0), gridsearch.OCTILE_3D),
                                    (MOVES["energy"], (10.0, 10.0, 7.0), gridsearch.OCTILE_XY_Z)):
        exact = gridsearch.distances(ones, goal, offsets=moves, sampling=sampling)
        h = gridsearch.heuristic(shape, goal, sampling=sampling, metric=metric, c_min=1.0)
        np.testing.assert_allclose(h, exact, rtol=1e-12)
        np.testing.assert_allclose(gridsearch.heuristic(shape, goal, sampling=sampling, metric=metric, c_min=2.5),
                                   2.5 * exact, rtol=1e-12)
    sampling = (3.0, 7.0, 5.0)
    index = np.indices(shape).reshape(3, -1).T
    straight = np.linalg.norm((index - np.array(goal)) * np.array(sampling), axis=1).reshape(shape)
    h = gridsearch.heuristic(shape, goal, sampling=sampling, metric=gridsearch.EUCLID, c_min=2.5)
    np.testing.assert_allclose(h, 2.5 * straight, rtol=1e-12)


def _brute_force_column_bounds(costs: np.ndarray, goal: tuple, moves: np.ndarray, sampling: tuple) -> np.ndarray:
    nx, ny, nz = costs.shape
    weight: dict[tuple[int, int], float] = {}
    for (i, j, k), (dx, dy, dz) in itertools.product(np.ndindex(costs.shape), moves.tolist()):
        b = (i + dx, j + dy, k + dz)
        if (dx, dy) == (0, 0) or not all(0 <= v < n for v, n in zip(b, costs.shape, strict=True)):
            continue
        ca, cb = costs[i, j, k], costs[b]
        if ca >= 0 and cb >= 0:
            v = math.hypot(dx * sampling[0], dy * sampling[1], dz * sampling[2]) * 0.5 * (ca + cb)
            key = (i * ny + j, b[0] * ny + b[1])
            weight[key] = min(weight.get(key, math.inf), v)
    finite = {key: v for key, v in weight.items() if math.isfinite(v)}
    rows, cols = zip(*finite, strict=True) if finite else ((), ())
    # an explicit zero weight would be no edge to scipy: lifted by a tiny amount and subtracted below
    graph = coo_matrix((np.array(list(finite.values())) + 1e-300, (rows, cols)), shape=(nx * ny, nx * ny))
    return dijkstra(graph.tocsr(), indices=goal[0] * ny + goal[1]).reshape(nx, ny)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("moves", sorted(MOVES))
def test_the_column_pair_bound_equals_a_brute_force_dijkstra_over_the_columns(seed, moves):
    rng = np.random.default_rng(seed)
    costs = rng.choice([0.0, 0.3, 0.8, 2.0, 5.0, math.inf, -1.0], size=(5, 4, 3))
    goal = (int(rng.integers(5)), int(rng.integers(4)), 1)
    sampling = (3.0, 7.0, 5.0)
    got = gridsearch.column_bounds(costs, goal, offsets=MOVES[moves], sampling=sampling)
    np.testing.assert_allclose(got, _brute_force_column_bounds(costs, goal, MOVES[moves], sampling),
                               rtol=1e-12, atol=1e-200)


def test_the_column_pair_bound_takes_the_cheapest_height_and_move():
    # two columns whose cheap nodes lie one level apart: the climbing diagonal is the cheapest step
    costs = np.array([[[1.0, 100.0]], [[100.0, 1.0]]])
    got = gridsearch.column_bounds(costs, (1, 0, 1), offsets=MOVES["26"], sampling=(10.0, 10.0, 7.0))
    assert got[0, 0] == pytest.approx(math.hypot(10.0, 7.0), rel=1e-15) and got[1, 0] == 0.0


@pytest.mark.parametrize("move", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, -1)])
def test_the_column_pair_bound_refuses_a_move_without_its_reverse(move):
    with pytest.raises(ValueError, match="symmetric move set"):
        gridsearch.column_bounds(np.ones((3, 3, 3)), (1, 1, 1), offsets=np.array([move]), sampling=(10.0,) * 3)


@pytest.mark.parametrize("start, goal, where", [
    ((3, 0, 0), (0, 0, 0), "start"), ((0, 0, 0), (0, 3, 0), "goal"), ((0, 0, 0), (0, 0, 3), "goal"),
    ((0, -1, 0), (0, 0, 0), "start"), ((0, 0), (1, 1, 1), "start"),
])
def test_a_node_outside_the_grid_is_refused(start, goal, where):
    with pytest.raises(ValueError, match=f"{where} node .* outside the grid"):
        gridsearch.astar(np.ones((3, 3, 3)), start, goal, offsets=MOVES["26"], sampling=(10.0,) * 3)


_BOUNDS_CHECKED = """
import numpy as np
from missionplanner import gridsearch

rng = np.random.default_rng(5)
for moves in (gridsearch.neighbourhood(26), gridsearch.neighbourhood(10)):
    for shape in ((3, 3, 3), (1, 4, 2), (4, 1, 1), (2, 3, 1)):
        costs = rng.choice([0.0, 1.0, 3.0, np.inf], size=shape)
        last = tuple(n - 1 for n in shape)
        for start, goal in (((0, 0, 0), last), (last, (0, 0, 0))):
            costs[start] = costs[goal] = 1.0
            column = gridsearch.column_bounds(costs, goal, offsets=moves, sampling=(10.0, 6.0, 3.0))
            for col, c_min in ((None, 0.0), (column, 0.0), (None, 1e-3)):
                gridsearch.astar(costs, start, goal, offsets=moves, sampling=(10.0, 6.0, 3.0), column=col,
                                 c_min=c_min)
            gridsearch.heuristic(shape, goal, sampling=(10.0, 6.0, 3.0), column=column, c_min=1.0)
            gridsearch.distances(costs, start, offsets=moves, sampling=(10.0, 6.0, 3.0))
print("in bounds")
"""


def test_every_kernel_stays_inside_its_arrays(tmp_path: Path):
    # numba reads and writes past an array's end silently unless NUMBA_BOUNDSCHECK is set, and its
    # disk cache would hand back the unchecked build: a private cache folder compiles them checked
    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path)}
    run = subprocess.run([sys.executable, "-c", textwrap.dedent(_BOUNDS_CHECKED)], env=env,
                         capture_output=True, text=True, timeout=600, check=False)
    assert run.returncode == 0 and run.stdout.strip() == "in bounds", run.stderr[-3000:]
