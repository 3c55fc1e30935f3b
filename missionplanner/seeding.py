"""Seeds for the hybrid planner (paper IV-A): one grid Dijkstra path per objective, smoothed.

The Dijkstra grid is coarser than the evolutionary maps (paper Table 1: 10 × 10 × 10 m against
4 × 4 × 10 m). Its node costs are the evolutionary maps sampled trilinearly at the Dijkstra nodes;
cells below the minimum flight height and cells inside (slightly grown) obstacles are impassable.
scikit-image's ``MCP_Geometric`` charges an edge between nodes a and b ``(c_a + c_b) / 2 × length``
over the 26-neighbourhood, which is the discrete form of eq. 3.

Energy (eq. 5) is not a grid map, but its path-dependent part ``c_E (|Π_xy| + 10 |Π_z↑| + 15 |Π_z↓|)``
is separable into horizontal and vertical projections. Any 26-neighbour move therefore costs the same
as its horizontal part followed by its vertical part, so the energy seed is searched over the 8
horizontal neighbours plus straight up and down, with unit node cost and the z axis stretched by
``(10 + 15) / 2``. Between two end points at fixed heights, climbed and descended metres differ by a
constant, so the symmetric factor 12.5 ranks paths exactly as eq. 5 does: the energy seed is the exact
eq. 5 optimum over the Dijkstra grid, not an approximation of it.

The fit of each seed with a NURBS curve is `missionplanner.fit`; the adaptive number of control
points (ANCP), and how its error is compared with a threshold, is `missionplanner.ancp`.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import InputError, PlanningError
from missionplanner.grids import GridSpec, MapSet, for_each_tile, map_workers
from missionplanner.objectives import OBJECTIVES
from missionplanner.settings import DEFAULT, Settings

# the column-minima bound at the start below this fraction of a known path's cost (or no known path):
# the seed search builds the tighter column-pair bound first (`gridsearch.column_bounds`)
_PAIR_BOUND_BELOW = 0.9
# ... on grids of at least this many nodes: the extra pass (~50 ns a node, and 0.5 s to load its kernels)
# costs more than it saves on SF (1.2 M nodes: 0.42 against 0.24 s) and about breaks even at 5 km (7.8 M)
_PAIR_BOUND_MIN_NODES = 16_000_000

# horizontal 8-neighbourhood plus straight up and down: the move set of the energy seed
_ENERGY_OFFSETS = [(dx, dy, 0) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0)] + [
    (0, 0, 1), (0, 0, -1)]


@dataclass
class DijkstraGrid:
    """The coarse seed grid: node lattice, impassable nodes and per-objective node costs.

    Parameters
    ----------
    spec
        Node lattice (paper: 10 × 10 × 10 m) over the same box as the maps.
    blocked
        ``True`` where a node is below the minimum flight height or inside a grown obstacle.
    costs
        Node costs by grid objective name (``inf`` at blocked nodes), float64.
    """

    spec: GridSpec
    blocked: NDArray[np.bool_]
    costs: dict[str, NDArray[np.float64]]

    def node(self, point: NDArray[np.floating]) -> tuple[int, int, int]:
        """The index of the node nearest to a local point, metres."""
        idx = np.rint(np.asarray(point, dtype=float) / np.array(self.spec.resolution)).astype(int)
        ix, iy, iz = (int(np.clip(i, 0, n - 1)) for i, n in zip(idx, self.spec.shape, strict=True))
        return ix, iy, iz

    def position(self, index: NDArray[np.integer]) -> NDArray[np.float64]:
        """Metres of node indices ``(..., 3)``."""
        return np.asarray(index, dtype=float) * np.array(self.spec.resolution)


@dataclass
class Seed:
    """One seed path: the Dijkstra result for one objective and its NURBS fit.

    Parameters
    ----------
    objective
        Objective the Dijkstra path minimises.
    nodes
        The seed's grid path in metres, from start to goal: the vertical take-off leg, the Dijkstra
        nodes between the points above start and goal, the vertical landing leg.
    smoothed
        The flight part of ``nodes`` (from the point above the start to the point above the goal)
        after the [1 2 1]/4 kernel, its end points fixed; the target of the NURBS fit.
    grid_cost
        Cost of the Dijkstra path on the coarse grid (map units × metres; energy: metres of eq. 5's
        weighted length).
    control
        Fitted control points at the common ``n_p`` (after ANCP), metres.
    chamfer
        ANCP error of the fit at the common ``n_p`` (`ancp_error`: eq. 13 in Dijkstra cells² by
        default, per ``settings.ancp_normalisation``).
    own_n_control
        Smallest control-point count for which this seed alone meets τ.
    head, tail
        Number of take-off / landing leg nodes at the start / end of ``nodes`` (before / after the
        flight part that ``smoothed`` smooths, node for node).
    """

    @property
    def body(self) -> NDArray[np.float64]:
        """The raw flight part of ``nodes`` (same length as ``smoothed``)."""
        return self.nodes[self.head:len(self.nodes) - self.tail]

    def reference(self, kind: str) -> NDArray[np.float64]:
        """The nodes ANCP measures against: ``"grid"`` (raw) or ``"smoothed"`` (legs + smoothed)."""
        if kind == "grid":
            return self.nodes
        if kind == "smoothed":
            return np.vstack([self.nodes[:self.head], self.smoothed, self.nodes[len(self.nodes) - self.tail:]])
        raise ValueError(f"unknown ANCP reference {kind!r}: 'grid' or 'smoothed'")

    objective: str
    nodes: NDArray[np.float64]
    smoothed: NDArray[np.float64]
    grid_cost: float
    head: int = 0
    tail: int = 0
    control: NDArray[np.float64] | None = None
    chamfer: float = float("nan")
    own_n_control: int | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"objective": self.objective, "nodes": self.nodes.tolist(),
                "control": None if self.control is None else self.control.tolist(),
                "grid_cost": self.grid_cost, "chamfer": self.chamfer,
                "own_n_control": self.own_n_control}


def max_filter(data: NDArray[np.floating], *, size: Sequence[int]) -> NDArray[np.floating]:
    """The moving maximum over an odd ``size`` window per axis, edges repeated outward: what
    ``scipy.ndimage.maximum_filter(data, size=size, mode="nearest")`` gives, bit for bit (a maximum is
    exact and separable), without importing scipy.ndimage (~0.5 s CPU) on every planning run.

    Examples
    --------
    >>> import numpy as np
    >>> max_filter(np.array([[0.0, 3, 0, 0, 1]]), size=(1, 3)).tolist()
    [[3.0, 3.0, 3.0, 1.0, 1.0]]
    """
    out = np.asarray(data)
    for axis, k in enumerate(size):
        if k % 2 != 1 or k < 1:
            raise InputError(f"max_filter: window sizes must be odd and positive, got {tuple(size)}")
        if k == 1:
            continue
        pad = [(0, 0)] * out.ndim
        pad[axis] = (k // 2, k // 2)
        windows = np.lib.stride_tricks.sliding_window_view(np.pad(out, pad, mode="edge"), k, axis=axis)
        out = windows.max(axis=-1)
    return out


def dijkstra_grid(maps: MapSet, *, objectives: Sequence[str] | None = None,
                  settings: Settings = DEFAULT) -> DijkstraGrid:
    """Build the coarse seed grid over the maps' box.

    Parameters
    ----------
    maps
        The evolutionary maps.
    objectives
        Grid objectives to resample (default: every 3-D map in ``maps.objectives``).
    settings
        ``dijkstra_resolution`` and the minimum flight height come from here (and ``maps``).

    Returns
    -------
    DijkstraGrid
    """
    size = maps.spec.extent
    spec = GridSpec.from_size(size=size, resolution=settings.dijkstra_resolution)
    names = list(maps.objectives) if objectives is None else [n for n in objectives if n in maps.objectives]
    axes = [spec.axis(i) for i in range(3)]

    # obstacle heights grown by half a Dijkstra cell, so a node is blocked if anything within its
    # cell reaches its height: keeps straight edges between free nodes off building corners
    res = maps.height.spec.resolution
    half = 0.5 * max(settings.dijkstra_resolution[:2])
    size_x, size_y = (2 * int(np.ceil(half / r)) + 1 for r in res[:2])
    grown = max_filter(maps.height.data, size=(size_x, size_y))
    top = _resample(grown[..., None], maps.height.spec.resolution, axes[:2] + [np.zeros(1)])[..., 0]
    z = axes[2][None, None, :]
    blocked = (z < maps.min_flight_height - 1e-9) | (z <= top[..., None])

    costs: dict[str, NDArray[np.float64]] = {}
    if names:
        from missionplanner import gridsearch
    for name in names:
        grid = maps.objectives[name]
        c = np.empty(spec.shape, dtype=np.float64)
        weights = [_lerp_weights(axes[i], grid.spec.resolution[i], grid.data.shape[i]) for i in range(3)]

        def tile(t: slice, data: NDArray[np.float32] = grid.data, c: NDArray[np.float64] = c,
                 w: list[tuple[NDArray[np.int64], NDArray[np.float64]]] = weights) -> None:
            # the input rows this slab interpolates between, so the slab's values are the whole grid's
            # (`_resample`'s, in one compiled pass: no float64 copy of the whole 3-D map, no per-axis
            # temporaries)
            ix = w[0][0][t]
            lo, hi = (0, 1) if ix[0] < 0 else (int(ix.min()), int(ix.max()) + 2)
            gridsearch.trilinear_slab(np.asarray(data[lo:hi]), lo=lo, weights=[(ix, w[0][1][t]), w[1], w[2]],
                                      blocked=blocked[t], out=c[t])

        for_each_tile(tile, spec.shape[0])
        costs[name] = c
    return DijkstraGrid(spec=spec, blocked=blocked, costs=costs)


def _lerp_weights(coords: NDArray[np.float64], resolution: float, n: int
                  ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Per new coordinate the lower of the two input nodes `_resample` interpolates between and the
    fraction towards the upper one (index -1 when the axis has one input node)."""
    if n == 1:
        return np.full(len(coords), -1, dtype=np.int64), np.zeros(len(coords))
    u = np.clip(coords / resolution, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(u).astype(np.int64), n - 2)
    return i0, u - i0


def _resample(data: NDArray[np.floating], resolution: Sequence[float],
              axes: Sequence[NDArray[np.float64]], *, offset: int = 0, rows: int | None = None
              ) -> NDArray[np.float64]:
    """Separable linear interpolation of a node grid at new node coordinates (exactly trilinear
    sampling, one array pass per axis instead of eight gathers per point).

    ``data`` may be the rows ``offset, offset + 1, …`` of a grid of ``rows`` rows on axis 0 (default:
    the whole grid): the weights are the whole grid's, so a slab gives the whole grid's values.
    """
    out = np.asarray(data)
    for ax, coords in enumerate(axes):
        n = (out.shape[0] if rows is None else int(rows)) if ax == 0 else out.shape[ax]
        lo = offset if ax == 0 else 0
        if n == 1:
            out = np.repeat(out.astype(np.float64), len(coords), axis=ax) if len(coords) != 1 else out
            continue
        u = np.clip(coords / resolution[ax], 0.0, n - 1.0)
        i0 = np.minimum(np.floor(u).astype(np.int64), n - 2)
        t = u - i0
        shape = [1] * out.ndim
        shape[ax] = len(coords)
        t = t.reshape(shape)
        # float64 of the gathered rows only: the same values as converting the whole grid first
        a = np.take(out, i0 - lo, axis=ax).astype(np.float64, copy=False)
        b = np.take(out, i0 + 1 - lo, axis=ax).astype(np.float64, copy=False)
        out = a * (1.0 - t) + b * t
    return np.asarray(out, dtype=np.float64)


def _free_node(grid: DijkstraGrid, point: NDArray[np.float64], what: str) -> tuple[int, int, int]:
    """The free node nearest above ``point``: the node itself, else up its column, else its
    horizontal neighbours (a start close to a wall lands in the grown obstacle)."""
    i, j, k = grid.node(point)
    nx, ny, nz = grid.spec.shape
    for radius in range(0, 3):
        best: tuple[float, tuple[int, int, int]] | None = None
        for di in range(-radius, radius + 1):
            for dj in range(-radius, radius + 1):
                if max(abs(di), abs(dj)) != radius:
                    continue
                a, b = i + di, j + dj
                if not (0 <= a < nx and 0 <= b < ny):
                    continue
                free = np.flatnonzero(~grid.blocked[a, b, k:])
                if free.size:
                    cand = (a, b, k + int(free[0]))
                    d = float(np.linalg.norm(grid.position(np.array(cand)) - point))
                    if best is None or d < best[0]:
                        best = (d, cand)
        if best is not None:
            return best[1]
    raise PlanningError(f"no free Dijkstra node above the {what} at {np.round(point, 1).tolist()} m: "
                        "it is enclosed by obstacles up to the top of the box")


def _mcp_path(costs: NDArray[np.float64], start: tuple[int, int, int], goal: tuple[int, int, int],
              sampling: Sequence[float], offsets: Sequence[tuple[int, int, int]] | None
              ) -> tuple[NDArray[np.int64], float]:
    """One ``MCP_Geometric`` search on ``costs`` that stops once the goal is settled."""
    from skimage.graph import MCP_Geometric

    if offsets is None:
        mcp = MCP_Geometric(costs, fully_connected=True, sampling=tuple(sampling))
    else:
        mcp = MCP_Geometric(costs, offsets=np.asarray(offsets), sampling=tuple(sampling))
    # With one end, scikit-image (0.26) already stops when it pops the goal, whatever find_all_ends
    # says; it is passed to make the early stop explicit rather than a side effect of "all ends found".
    cumulative, _ = mcp.find_costs([start], [goal], find_all_ends=False)
    cost = float(cumulative[goal])
    if not np.isfinite(cost):
        return np.empty((0, 3), dtype=np.int64), float("inf")
    return np.asarray(mcp.traceback(goal), dtype=np.int64), cost


def path_cost(costs: NDArray[np.floating], nodes: NDArray[np.integer], sampling: Sequence[float]) -> float:
    """Cost of a node path under ``MCP_Geometric``'s edge cost ``length × (c_a + c_b) / 2`` (eq. 3
    discrete), summed from the start as the search sums it; ``inf`` if a node is impassable."""
    idx = np.asarray(nodes, dtype=np.int64)
    if len(idx) < 2:
        return 0.0
    c = np.asarray(costs, dtype=np.float64)[tuple(idx.T)]
    if not (np.isfinite(c).all() and (c >= 0).all()):
        return float("inf")
    lengths = np.sqrt(((np.diff(idx, axis=0) * np.asarray(sampling, dtype=float)) ** 2).sum(axis=1))
    return float(np.sum(lengths * 0.5 * (c[:-1] + c[1:])))


def min_passable_cost(costs: NDArray[np.floating]) -> float:
    """The smallest cost per metre of a node ``MCP_Geometric`` can enter (finite and ≥ 0); ``inf`` when
    there is none."""
    c = np.asarray(costs)
    ok = np.isfinite(c) & (c >= 0)
    return float(c[ok].min()) if ok.any() else float("inf")


def grid_path(costs: NDArray[np.float64], start: tuple[int, int, int], goal: tuple[int, int, int], *,
              sampling: Sequence[float], offsets: Sequence[tuple[int, int, int]] | None = None,
              bound: float | None = None, c_min: float | None = None
              ) -> tuple[NDArray[np.int64], float]:
    """Cheapest node path between two nodes of a 3-D cost grid (``MCP_Geometric``'s edge cost, eq. 3
    discrete), by an A* that settles only nodes a path that cheap can use.

    The heuristic (`missionplanner.gridsearch`) is the larger of two lower bounds of the cost from a
    node n to the goal: (1) ``c_min`` times the shortest obstacle-free move sequence from n to g, as
    every edge costs at least ``c_min`` per metre; (2) the 8-connected distance from n's column to the
    goal's on the grid of column minima, as a path's horizontal shadow is no dearer than the path. Both
    are consistent, so the goal's cost when it is settled is the optimum of the search over the whole
    grid (ties may pick another path of the same cost). Nodes whose bound exceeds ``bound`` are never
    queued. On grids of ``_PAIR_BOUND_MIN_NODES`` or more, when (2) at the start is below
    ``_PAIR_BOUND_BELOW`` (90 %) of ``bound`` or there is no bound, (2) is replaced by the tighter `gridsearch.column_bounds` (the cheapest single move between
    neighbouring columns instead of the mean of their minima; symmetric move sets only).

    Parameters
    ----------
    costs
        Node costs per metre; ``inf`` or negative is impassable (as in ``MCP_Geometric``).
    start, goal
        Node indices.
    sampling
        Node spacing per axis, metres.
    offsets
        Moves (default: the 26-neighbourhood); every move must go to a neighbour (components -1, 0, 1).
    bound
        Cost of a known start–goal path on ``costs`` with these moves (e.g. `path_cost` of another
        seed); ``inf`` runs scikit-image's ``MCP_Geometric`` over the whole grid instead (the method
        before the bounds, kept to compare with).
    c_min
        A lower bound of the passable node costs (default: their minimum).

    Returns
    -------
    nodes
        ``(M, 3)`` node indices from ``start`` to ``goal``.
    cost
        Accumulated cost; ``inf`` when the goal cannot be reached.

    Raises
    ------
    ValueError
        When ``costs`` is not 3-D, ``sampling`` does not have one positive spacing per axis, or start
        or goal lies outside the grid.
    """
    costs = np.asarray(costs, dtype=np.float64)
    h = np.asarray(sampling, dtype=float)
    if costs.ndim != 3 or h.shape != (3,) or not (np.isfinite(h).all() and (h > 0).all()):
        raise ValueError(f"need a 3-D cost grid and three positive spacings, got shape {costs.shape} "
                         f"and sampling {list(np.atleast_1d(h))}")
    for what, p in (("start", start), ("goal", goal)):
        if len(p) != 3 or not all(0 <= int(i) < n for i, n in zip(p, costs.shape, strict=True)):
            raise ValueError(f"{what} node {tuple(p)} lies outside the grid {costs.shape}")
    start = (int(start[0]), int(start[1]), int(start[2]))
    goal = (int(goal[0]), int(goal[1]), int(goal[2]))
    if start == goal:
        return np.array([start], dtype=np.int64), 0.0
    if bound is not None and not np.isfinite(bound):
        return _mcp_path(costs, start, goal, sampling, offsets)
    from missionplanner import gridsearch

    moves = gridsearch.neighbourhood(26) if offsets is None else np.asarray(offsets, dtype=np.int64)
    column = gridsearch.column_minima(costs)
    if c_min is None:
        finite = column[np.isfinite(column)]
        c_min = float(finite.min()) if finite.size else float("inf")
    if not np.isfinite(c_min):
        return np.empty((0, 3), dtype=np.int64), float("inf")      # no passable node at all
    # a known path's cost, with slack for summation order: the bounds add the same edges in other orders
    limit = float("inf") if bound is None else float(bound) * (1.0 + 1e-9) + 1e-9
    # (2): Dijkstra from the goal's column over the column minima (the edge cost is symmetric)
    to_goal = gridsearch.distances(column, (goal[0], goal[1], 0), offsets=gridsearch.neighbourhood(10)[:8],
                                   sampling=(h[0], h[1], 1.0), limit=limit)[..., 0]
    del column
    have = {tuple(int(v) for v in m) for m in moves}
    symmetric = all((-a, -b, -z) in have for a, b, z in have)
    if (symmetric and costs.size >= _PAIR_BOUND_MIN_NODES
            and not float(to_goal[start[:2]]) >= _PAIR_BOUND_BELOW * limit):
        # a loose column bound (risk at 10 km: 82 % of the optimum) leaves a wide band to settle; the
        # bound over neighbouring columns' cheapest moves is tighter (86 %) for one more grid pass
        to_goal = gridsearch.column_bounds(costs, goal, offsets=moves, sampling=tuple(h), limit=limit)
    nodes, cost, _ = gridsearch.astar(costs, start, goal, offsets=moves, sampling=tuple(h), metric=_metric(moves, h),
                                      column=to_goal, c_min=max(float(c_min), 0.0), limit=limit)
    if not np.isfinite(cost) and np.isfinite(limit):
        # the known path was not a path on these costs: search without its bound
        return grid_path(costs, start, goal, sampling=sampling, offsets=offsets, c_min=c_min)
    return nodes, cost


def _metric(moves: NDArray[np.int64], h: NDArray[np.float64]) -> int:
    """The tightest obstacle-free distance of `gridsearch` that these moves cannot beat."""
    from missionplanner import gridsearch

    # fewer moves only lengthen the shortest obstacle-free sequence, so a subset keeps the metric
    have = {tuple(int(v) for v in m) for m in moves}
    if have <= {tuple(int(v) for v in m) for m in gridsearch.neighbourhood(10)} and h[0] == h[1]:
        return gridsearch.OCTILE_XY_Z
    if h[0] == h[1] == h[2]:
        return gridsearch.OCTILE_3D
    return gridsearch.EUCLID


def smooth_path(points: NDArray[np.floating], *, passes: int = 3) -> NDArray[np.float64]:
    """The [1 2 1]/4 kernel applied ``passes`` times along a polyline, its end points fixed (IV-B)."""
    p = np.asarray(points, dtype=np.float64).copy()
    if len(p) < 3:
        return p
    for _ in range(passes):
        p[1:-1] = 0.25 * p[:-2] + 0.5 * p[1:-1] + 0.25 * p[2:]
    return p


def _column(x: float, y: float, z_from: float, z_to: float, dz: float) -> NDArray[np.float64]:
    """Points strictly between two heights on a vertical line, on the multiples of ``dz``."""
    lo, hi = sorted((z_from, z_to))
    ks = np.arange(np.floor(lo / dz) + 1, np.ceil(hi / dz)) * dz
    ks = ks[(ks > lo + 1e-6) & (ks < hi - 1e-6)]
    if z_from > z_to:
        ks = ks[::-1]
    return np.column_stack([np.full(ks.shape, x), np.full(ks.shape, y), ks])


def seed_paths(maps: MapSet, *, start: NDArray[np.floating], goal: NDArray[np.floating],
               objectives: Sequence[str] = OBJECTIVES, grid: DijkstraGrid | None = None,
               settings: Settings = DEFAULT) -> list[Seed]:
    """One Dijkstra seed per objective between the points above start and goal (IV-A).

    Parameters
    ----------
    maps
        Evolutionary maps; their objective maps are resampled to the Dijkstra grid.
    start, goal
        Local points, metres (z above ground).
    objectives
        Objectives to seed; grid objectives need a map in ``maps.objectives``, ``"energy"`` uses
        eq. 5's weighted length.
    grid
        A prebuilt `DijkstraGrid` (built here when ``None``).
    settings
        Resolutions, minimum flight height, smoothing passes, eq. 5 factors.

    Returns
    -------
    list of Seed
        In the order of ``objectives``.

    Raises
    ------
    PlanningError
        When start and goal are cut off from each other in the flight band, or an objective has no map.

    Examples
    --------
    On the maps of a two-building block (`missionplanner.samples.block_osm`), between
    ground points near two corners of the box, 283 m apart; each seed climbs to the minimum flight height
    (50 m) in 10 m steps, and the energy seed is the shortest such path:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> seeds = seed_paths(maps, start=np.array([10.0, 10, 0]), goal=np.array([210.0, 210, 0]))
    >>> [s.objective for s in seeds], all(s.body[:, 2].min() >= 50 for s in seeds)   # flight part above 50 m
    (['risk', 'radio', 'energy', 'noise'], True)
    >>> energy = seeds[2]
    >>> energy.nodes[0].tolist(), energy.nodes[-1].tolist(), energy.head, energy.tail
    ([10.0, 10.0, 0.0], [210.0, 210.0, 0.0], 5, 5)
    >>> round(float(np.linalg.norm(np.diff(energy.nodes, axis=0), axis=1).sum()))  # 50 up, 283 across, 50 down
    383
    >>> tmp.cleanup()
    """
    start = np.asarray(start, dtype=np.float64).reshape(3)
    goal = np.asarray(goal, dtype=np.float64).reshape(3)
    if grid is None:
        grid = dijkstra_grid(maps, objectives=[o for o in objectives if o != "energy"], settings=settings)
    zmin = maps.min_flight_height
    above_s = np.array([start[0], start[1], max(start[2], zmin)])
    above_g = np.array([goal[0], goal[1], max(goal[2], zmin)])
    ns = _free_node(grid, above_s, "start")
    ng = _free_node(grid, above_g, "goal")
    dz = grid.spec.resolution[2]

    found: dict[str, tuple[NDArray[np.int64], float]] = {}
    names = [o for o in dict.fromkeys(objectives) if o != "energy"]
    # the compiled searches release the GIL, so the objectives overlap on the map threads
    workers = min(map_workers(), len(names))
    pool = ThreadPoolExecutor(max_workers=workers) if workers > 1 else None
    early: dict[str, Future[tuple[NDArray[np.int64], float]]] = {}
    try:
        if (pool is not None and "energy" in objectives and names[0] in grid.costs
                and grid.costs[names[0]].size >= _PAIR_BOUND_MIN_NODES):
            # On a large grid the first objective (risk: the longest search) starts now, beside the
            # energy search, without its bound: there it takes the column-pair bound anyway, and the
            # bound only keeps out of the queue nodes that are never settled before the goal (the
            # same path). Should energy find no path, this search is waited for and discarded.
            early[names[0]] = pool.submit(grid_path, grid.costs[names[0]], ns, ng, sampling=grid.spec.resolution)
        if "energy" in objectives:
            # Energy first: its path (horizontal and vertical moves, a subset of the 26-neighbourhood)
            # prices on every grid objective, a bound that keeps their searches' queues short
            unit = np.where(grid.blocked, np.inf, 1.0)
            stretch = 0.5 * (settings.climb_factor + settings.descent_factor)
            sampling = (*grid.spec.resolution[:2], grid.spec.resolution[2] * stretch)
            found["energy"] = grid_path(unit, ns, ng, sampling=sampling, offsets=_ENERGY_OFFSETS, c_min=1.0)
            del unit
        if "energy" not in found or np.isfinite(found["energy"][1]):
            # one objective cut off means all are (they share the blocked nodes): then no grid search runs
            for name in names:
                if name not in grid.costs:
                    if name not in maps.objectives:
                        raise PlanningError(f"no grid map for objective {name!r}: the maps hold "
                                            f"{sorted(maps.objectives)}")
                    grid.costs.update(dijkstra_grid(maps, objectives=[name], settings=settings).costs)
            priced = {name: path_cost(grid.costs[name], found["energy"][0], grid.spec.resolution)
                      for name in names if "energy" in found and name not in early}

            def search(name: str) -> tuple[NDArray[np.int64], float]:
                known = priced.get(name, float("inf"))
                return grid_path(grid.costs[name], ns, ng, sampling=grid.spec.resolution,
                                 bound=known if np.isfinite(known) else None)

            rest = [name for name in names if name not in early]
            if pool is not None:
                found.update(zip(rest, pool.map(search, rest), strict=True))
            else:
                found.update((name, search(name)) for name in rest)
            found.update((name, job.result()) for name, job in early.items())
    finally:
        if pool is not None:
            pool.shutdown(wait=True)

    seeds: list[Seed] = []
    for name in objectives:
        idx, cost = found.get(name, (np.empty((0, 3), dtype=np.int64), float("inf")))
        if not np.isfinite(cost):
            raise PlanningError(
                f"start {np.round(start, 1).tolist()} and goal {np.round(goal, 1).tolist()} m are cut off "
                f"from each other: no {name} path above the minimum flight height {zmin:g} m avoids "
                "the obstacles (raise the box top or move the points)")
        inner = grid.position(idx)
        # the exact points above start and goal replace the nearest nodes (the locked control points
        # sit on them); a column joins them when the free node had to move up out of an obstacle
        body = np.vstack([above_s, _column(above_s[0], above_s[1], above_s[2], inner[0, 2], dz),
                          inner[1:-1] if len(inner) > 2 else np.empty((0, 3)),
                          _column(above_g[0], above_g[1], inner[-1, 2], above_g[2], dz), above_g])
        body = _dedupe(body)
        # a leg point may coincide with the body's end; dedupe keeps node-for-node correspondence
        take_off = _column(start[0], start[1], start[2], above_s[2], dz)
        landing = _column(goal[0], goal[1], above_g[2], goal[2], dz)
        head = np.vstack([start[None], take_off]) if start[2] < zmin else np.empty((0, 3))
        tail = np.vstack([landing, goal[None]]) if goal[2] < zmin else np.empty((0, 3))
        nodes = np.vstack([head, body, tail])
        smoothed = smooth_path(body, passes=settings.smoothing_passes)
        seeds.append(Seed(objective=name, nodes=nodes, smoothed=smoothed, grid_cost=cost,
                          head=len(head), tail=len(tail)))
    return seeds


def _dedupe(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop consecutive repeated points (zero-length chords break the chord-length parameters)."""
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9
    return points[keep]


# Names that lived here until the seeds, the fit and ANCP became three modules; one release of warnings.
_MOVED = {"fit": ("ControlLayout", "layout_from_evaluator", "control_layout", "min_control_points",
                  "chord_parameters", "CurveFit", "fit_curve", "chamfer_distance", "curve_correspondents",
                  "fit_error", "vias_error", "ancp_error"),
          "ancp": ("AncpResult", "max_without_outliers", "vias_control_points", "adaptive_control_points")}


def __getattr__(name: str) -> Any:
    import importlib
    import warnings

    for module, names in _MOVED.items():
        if name in names:
            warnings.warn(f"missionplanner.seeding.{name} moved to missionplanner.{module}.{name}; the old name "
                          "goes in the next release", DeprecationWarning, stacklevel=2)
            return getattr(importlib.import_module(f"missionplanner.{module}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
