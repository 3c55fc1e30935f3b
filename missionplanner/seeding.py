"""Seeds for the hybrid planner (paper IV-A, IV-B): one grid Dijkstra path per objective, smoothed,
fitted with a NURBS curve, and the adaptive number of control points (ANCP).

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

Units of the adjusted Chamfer distance (eq. 13): Dijkstra-grid cells (coordinates divided by the
Dijkstra resolution per axis), so τ = 7 means "7 squared cells summed over the path", independent of
metres, as in the paper, whose τ is stated for its 10 m Dijkstra grid. The curve points are "as many
as the seed has nodes", one per node: ``C(u_k)`` at the fit's parameter of flight node k and, on the
vertical legs, the curve point at the node's distance from start or goal (equidistant points would be
charged for the sampling phase against 10/14/17 m grid steps, up to ~0.5 cell² per node).

How the error is compared with a threshold is the setting ``ancp_normalisation``:

- ``"none"`` (default) is eq. 13 as printed: the sum over the seed's nodes of squared distances in
  Dijkstra cells², both directions, the larger of the two, against τ = 7. Every node can add error,
  so n_p grows with path length (SF, 1.1–2 km seeds: n_p about 30–55, above the paper's Fig. 8
  range of 5–30). This is the reading with which the reproduction matched Table 2 (commit 29e148d).
- ``"vias"`` is the criterion of the authors' released code (VIAS ``Preprocessor.get_optimal_num_cp``),
  ported: the fitted curve sampled at points ``0.5 × min(resolution)`` apart in arc length (VIAS's
  ``waypoint_resolution``, from the map resolution), the larger of the two directed sums of
  *unsquared* nearest-neighbour distances in metres between those points and the smoothed seed's
  nodes, accepted when ``≤ ancp_vias_threshold × length`` of the smoothed seed (threshold 1.0, so a
  mean deviation of about ``0.5 × min(resolution)``), with VIAS's own search (`vias_control_points`).
- ``"length"`` divides eq. 13, taken in metres², by the reference polyline's length in metres and
  compares that with τ. It mixes the two (squared distances as the paper, per metre as VIAS) and is
  neither; it was the default between commits e493c89 and this one and is kept to compare with.

What eq. 13 is measured against is the setting ``ancp_reference``: ``"smoothed"`` (default) uses the
seed's nodes after the paper's smoothing, the polyline the fit approximates; ``"grid"`` uses the raw
Dijkstra nodes. The raw nodes put a floor under eq. 13 that no number of control points removes (the
three [1 2 1]/4 passes themselves move staircase nodes by ~0.3 cells, ~0.1 cell² per node), so with
τ = 7 they cap ANCP for any seed longer than ~70 nodes (SF soma-to-embarcadero: 144–172 nodes).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.spatial import cKDTree

from missionplanner.errors import PlanningError
from missionplanner.grids import GridSpec, MapSet
from missionplanner.objectives import OBJECTIVES
from missionplanner.settings import DEFAULT, Settings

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
        return tuple(int(np.clip(i, 0, n - 1)) for i, n in zip(idx, self.spec.shape, strict=True))  # type: ignore[return-value]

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


@dataclass
class ControlLayout:
    """Which control points are fixed (start, goal, locked take-off/landing points) and the weights.

    Parameters
    ----------
    template
        ``(n_control, 3)`` control points with the fixed ones filled in (free ones are zero).
    weights
        ``(n_control,)`` NURBS weights.
    free
        Indices of the free (decision) control points.
    lower, upper
        ``(3,)`` bounds of a free control point, metres.
    """

    template: NDArray[np.float64]
    weights: NDArray[np.float64]
    free: NDArray[np.int64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    @property
    def n_control(self) -> int:
        return int(self.weights.shape[0])

    @property
    def fixed(self) -> NDArray[np.int64]:
        return np.setdiff1d(np.arange(self.n_control), self.free)


@dataclass
class AncpResult:
    """Outcome of ANCP (IV-B): the common number of control points and the search trace.

    ``per_seed`` holds each seed's own smallest count meeting τ; for the seeds named in ``bounded``
    it is an upper bound (they met τ at the running maximum, so were not scanned below it).
    ``reached`` is False when some seed missed τ up to ``ancp_max_points`` (with the VIAS search:
    when its threshold had to rise; ``threshold`` is then the one finally met).
    """

    n_control: int
    per_seed: dict[str, int]
    trace: list[dict[str, Any]] = field(default_factory=list)
    reached: bool = True
    bounded: list[str] = field(default_factory=list)
    threshold: float | None = None


def layout_from_evaluator(evaluator: Any) -> ControlLayout:
    """The fixed/free layout of a `missionplanner.evaluation.PathEvaluator`, the one source of truth
    for III-D1 (locked take-off and landing points) once the planner has built it."""
    template = np.asarray(evaluator.control_points(np.zeros((1, evaluator.n_var))))[0].astype(float)
    free = np.asarray(evaluator.free, dtype=np.int64)
    xl = np.asarray(evaluator.xl, dtype=float).reshape(-1, 3)
    xu = np.asarray(evaluator.xu, dtype=float).reshape(-1, 3)
    template[free] = 0.0
    return ControlLayout(template=template, weights=np.asarray(evaluator.weights, dtype=float).copy(),
                         free=free, lower=xl.min(axis=0), upper=xu.max(axis=0))


def control_layout(*, start: NDArray[np.floating], goal: NDArray[np.floating], n_control: int,
                   size: Sequence[float], min_height: float, settings: Settings = DEFAULT
                   ) -> ControlLayout:
    """The layout of III-D1 without maps: P0 = start, P(n-1) = goal; a start (goal) below the minimum
    flight height locks P1 (P(n-2)) straight above it at that height with weight ``locked_weight``.

    Raises
    ------
    PlanningError
        When ``n_control`` leaves no free control point.
    """
    start = np.asarray(start, dtype=float).reshape(3)
    goal = np.asarray(goal, dtype=float).reshape(3)
    need = min_control_points(start=start, goal=goal, min_height=min_height)
    if n_control < need:
        raise PlanningError(f"{n_control} control points leave no free one (need at least {need})")
    template = np.zeros((n_control, 3))
    weights = np.ones(n_control)
    template[0], template[-1] = start, goal
    fixed = [0, n_control - 1]
    if start[2] < min_height:
        template[1] = (start[0], start[1], min_height)
        weights[1] = settings.locked_weight
        fixed.append(1)
    if goal[2] < min_height:
        template[-2] = (goal[0], goal[1], min_height)
        weights[-2] = settings.locked_weight
        fixed.append(n_control - 2)
    free = np.setdiff1d(np.arange(n_control), fixed)
    return ControlLayout(template=template, weights=weights, free=free.astype(np.int64),
                         lower=np.zeros(3), upper=np.asarray(size, dtype=float))


def min_control_points(*, start: NDArray[np.floating], goal: NDArray[np.floating],
                       min_height: float) -> int:
    """Smallest control-point count that leaves one free point: 3, plus one per locked end."""
    return 3 + int(np.asarray(start)[2] < min_height) + int(np.asarray(goal)[2] < min_height)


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
    grown = ndimage.maximum_filter(maps.height.data, size=(size_x, size_y), mode="nearest")
    top = _resample(grown[..., None], maps.height.spec.resolution, axes[:2] + [np.zeros(1)])[..., 0]
    z = axes[2][None, None, :]
    blocked = (z < maps.min_flight_height - 1e-9) | (z <= top[..., None])

    costs: dict[str, NDArray[np.float64]] = {}
    for name in names:
        grid = maps.objectives[name]
        c = _resample(grid.data, grid.spec.resolution, axes)
        c[blocked] = np.inf
        costs[name] = c
    return DijkstraGrid(spec=spec, blocked=blocked, costs=costs)


def _resample(data: NDArray[np.floating], resolution: Sequence[float],
              axes: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    """Separable linear interpolation of a node grid at new node coordinates (exactly trilinear
    sampling, one array pass per axis instead of eight gathers per point)."""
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


def grid_path(costs: NDArray[np.float64], start: tuple[int, int, int], goal: tuple[int, int, int], *,
              sampling: Sequence[float], offsets: Sequence[tuple[int, int, int]] | None = None
              ) -> tuple[NDArray[np.int64], float]:
    """Cheapest node path between two nodes of a 3-D cost grid (``MCP_Geometric``, eq. 3 discrete).

    Returns
    -------
    nodes
        ``(M, 3)`` node indices from ``start`` to ``goal``.
    cost
        Accumulated cost; ``inf`` when the goal cannot be reached.
    """
    from skimage.graph import MCP_Geometric

    if offsets is None:
        mcp = MCP_Geometric(costs, fully_connected=True, sampling=tuple(sampling))
    else:
        mcp = MCP_Geometric(costs, offsets=np.asarray(offsets), sampling=tuple(sampling))
    cumulative, _ = mcp.find_costs([start], [goal])
    cost = float(cumulative[goal])
    if not np.isfinite(cost):
        return np.empty((0, 3), dtype=np.int64), float("inf")
    return np.asarray(mcp.traceback(goal), dtype=np.int64), cost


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

    seeds: list[Seed] = []
    for name in objectives:
        if name == "energy":
            unit = np.where(grid.blocked, np.inf, 1.0)
            stretch = 0.5 * (settings.climb_factor + settings.descent_factor)
            sampling = (*grid.spec.resolution[:2], grid.spec.resolution[2] * stretch)
            idx, cost = grid_path(unit, ns, ng, sampling=sampling, offsets=_ENERGY_OFFSETS)
        else:
            if name not in grid.costs:
                if name not in maps.objectives:
                    raise PlanningError(f"no grid map for objective {name!r}: the maps hold "
                                        f"{sorted(maps.objectives)}")
                grid.costs.update(dijkstra_grid(maps, objectives=[name], settings=settings).costs)
            idx, cost = grid_path(grid.costs[name], ns, ng, sampling=grid.spec.resolution)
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


def chord_parameters(points: NDArray[np.floating]) -> NDArray[np.float64]:
    """Chord-length curve parameters in [0, 1] of a polyline's points (Piegl & Tiller 9.2)."""
    d = np.linalg.norm(np.diff(points, axis=0), axis=1)
    u = np.concatenate([[0.0], np.cumsum(d)])
    return u / u[-1] if u[-1] > 0 else np.linspace(0.0, 1.0, len(points))


@dataclass
class CurveFit:
    """A least-squares NURBS fit: control points and the curve parameter of every target point."""

    control: NDArray[np.float64]
    u: NDArray[np.float64]


def fit_curve(points: NDArray[np.floating], layout: ControlLayout, *,
              min_height: float | None = None, iterations: int = 3) -> CurveFit:
    """Least-squares NURBS fit of a polyline with the fixed control points held (IV-B).

    The rational basis is linear in the control points for fixed weights, so the free points solve
    one linear least-squares problem at given parameters. The parameters start as chord lengths and
    are then corrected ``iterations`` times by projecting every target point onto the fitted curve
    (Hoschek's parameter correction): a weight-100 locked point holds the curve near itself over much
    of its basis support, where chord-length parameters would pull target points onto it. The free
    points are finally clipped to the decision bounds (and z to ``min_height``: eq. 9 holds).

    Parameters
    ----------
    points
        ``(M, 3)`` target polyline from the first to the last non-leg point (locked point or start).
    layout
        Fixed points, weights and bounds.
    min_height
        Lower bound of the free points' z.
    iterations
        Parameter-correction rounds.
    """
    from missionplanner.curve import evaluate_curves, rational_basis

    q = np.asarray(points, dtype=np.float64)
    n = layout.n_control
    u = chord_parameters(q)
    # The polyline starts at a locked point or the start; their rows are exact by construction and
    # the curve reaches a locked point only approximately, so they are left out of the fit.
    fit_rows = np.ones(len(q), dtype=bool)
    fit_rows[0] = fit_rows[-1] = False
    if fit_rows.sum() == 0:
        fit_rows[:] = True
    fixed, free = layout.fixed, layout.free
    lower = layout.lower.copy()
    if min_height is not None:
        lower[2] = max(lower[2], min_height)
    dense_u = _dense_u(max(20 * len(q), 2000))
    control = layout.template.copy()
    for it in range(iterations + 1):
        basis = rational_basis(n, u[fit_rows], layout.weights)
        rhs = q[fit_rows] - basis[:, fixed] @ layout.template[fixed]
        sol, *_ = np.linalg.lstsq(basis[:, free], rhs, rcond=None)
        control = layout.template.copy()
        control[free] = np.clip(sol, lower, layout.upper)
        if it == iterations:
            break
        dense = evaluate_curves(control[None], layout.weights, dense_u)[0]
        new_u = dense_u[cKDTree(dense).query(q)[1]]
        new_u[0], new_u[-1] = u[0], u[-1]
        u = np.maximum.accumulate(new_u)  # the order along the path is kept
    return CurveFit(control=control, u=u)


def chamfer_distance(a: NDArray[np.floating], b: NDArray[np.floating]) -> float:
    """Adjusted Chamfer distance of eq. 13: the larger of the two directed sums of squared
    nearest-neighbour distances, in the points' units (squared)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ab = cKDTree(b).query(a)[0]
    ba = cKDTree(a).query(b)[0]
    return float(max(np.square(ab).sum(), np.square(ba).sum()))


def _dense_u(n_points: int) -> NDArray[np.float64]:
    """Curve parameters dense enough for arc length: uniform, plus geometric clusters at both ends,
    where a weight-100 locked point packs the whole vertical leg into u < 1e-3."""
    ends = np.geomspace(1e-8, 2e-2, 400)
    return np.unique(np.concatenate([np.linspace(0.0, 1.0, n_points), ends, 1.0 - ends]))


def curve_correspondents(seed: Seed, fit: CurveFit, weights: NDArray[np.floating]) -> NDArray[np.float64]:
    """One curve point per seed node: ``C(u_k)`` at the fit's (corrected) parameter of each flight
    node, and for the vertical legs the curve point at the node's distance from start (goal).

    These are "the same number of curve points" of eq. 13; pairing them with the nodes the fit was
    made for keeps the sampling phase out of the error (equidistant points would be charged up to
    half a 14–17 m diagonal step per node, a floor far above τ for long paths).
    """
    from missionplanner.curve import evaluate_curves

    ctrl = np.asarray(fit.control, dtype=float)
    w = np.asarray(weights, dtype=float)
    body = evaluate_curves(ctrl[None], w, fit.u)[0]
    parts = [body]
    if seed.head or seed.tail:
        dense = evaluate_curves(ctrl[None], w, _dense_u(2000))[0]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
        if seed.head:
            legs = seed.nodes[:seed.head + 1]
            d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(legs, axis=0), axis=1))])[:-1]
            parts.insert(0, np.column_stack([np.interp(d, s, dense[:, k]) for k in range(3)]))
        if seed.tail:
            legs = seed.nodes[len(seed.nodes) - seed.tail - 1:][::-1]
            d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(legs, axis=0), axis=1))])[:-1]
            back = s[-1] - d
            parts.append(np.column_stack([np.interp(back, s, dense[:, k]) for k in range(3)])[::-1])
    return np.vstack(parts)


def fit_error(seed: Seed, fit: CurveFit, weights: NDArray[np.floating], *,
              cell: Sequence[float], reference: str = "smoothed") -> float:
    """Eq. 13 between the seed's nodes and as many curve points (`curve_correspondents`), in
    Dijkstra cells (coordinates divided by the Dijkstra resolution per axis)."""
    scale = np.asarray(cell, dtype=float)
    pts = curve_correspondents(seed, fit, weights)
    return chamfer_distance(pts / scale, seed.reference(reference) / scale)


def vias_error(seed: Seed, fit: CurveFit, weights: NDArray[np.floating], *,
               settings: Settings = DEFAULT) -> float:
    """The authors' ANCP error (VIAS ``get_optimal_num_cp``) per metre of the reference polyline.

    The curve is sampled at ``ceil(L_c / h)`` points equally spaced in arc length (L_c its length,
    h = ``0.5 × min(settings.resolution)``, VIAS's ``waypoint_resolution``); the error is the larger
    of the two directed sums of unsquared nearest-neighbour distances between those points and the
    reference nodes (``settings.ancp_reference``), metres, divided by the reference's length.
    """
    from missionplanner.curve import evaluate_curves, resample_equidistant

    ref = seed.reference(settings.ancp_reference)
    dense = evaluate_curves(np.asarray(fit.control, dtype=float)[None], np.asarray(weights, dtype=float),
                            _dense_u(4000))
    curve_length = float(np.linalg.norm(np.diff(dense[0], axis=0), axis=1).sum())
    spacing = 0.5 * float(min(settings.resolution))
    pts = resample_equidistant(dense, max(2, int(np.ceil(curve_length / spacing))))[0]
    ab = cKDTree(ref).query(pts)[0]
    ba = cKDTree(pts).query(ref)[0]
    length = float(np.linalg.norm(np.diff(ref, axis=0), axis=1).sum())
    return float(max(ab.sum(), ba.sum())) / max(length, 1e-9)


def ancp_error(seed: Seed, fit: CurveFit, weights: NDArray[np.floating], *,
               settings: Settings = DEFAULT) -> float:
    """The error ANCP compares with its threshold, by ``settings.ancp_normalisation``.

    ``"none"``: eq. 13 in Dijkstra cells² (against ``ancp_tau``); ``"vias"``: `vias_error` (against
    ``ancp_vias_threshold``); ``"length"``: eq. 13 in metres² divided by the reference polyline's
    length in metres (against ``ancp_tau``).
    """
    reference = settings.ancp_reference
    mode = settings.ancp_normalisation
    if mode == "none":
        return fit_error(seed, fit, weights, cell=settings.dijkstra_resolution, reference=reference)
    if mode == "vias":
        return vias_error(seed, fit, weights, settings=settings)
    # "length" (`Settings` admits no other value)
    ref = seed.reference(reference)
    length = float(np.linalg.norm(np.diff(ref, axis=0), axis=1).sum())
    return fit_error(seed, fit, weights, cell=(1.0, 1.0, 1.0), reference=reference) / max(length, 1e-9)


class _NoSuitableApproximation(Exception):
    """A VIAS search passed its largest control-point count without meeting the threshold."""


def max_without_outliers(counts: Sequence[int], *, z: float = 3.0) -> int:
    """The largest count whose z-score (population standard deviation) is below ``z``, as VIAS
    chooses n_p over the seeds (``max_without_outliers_zscore``).

    With all counts equal the z-scores are undefined (0 / 0, which makes VIAS's filter empty and its
    ``np.max`` fail); the common count is returned. With fewer than 11 seeds no |z| reaches 3, so the
    filter only acts on larger seed sets.
    """
    c = np.asarray(counts, dtype=float)
    if c.size == 0:
        raise PlanningError("no control-point counts to choose from")
    sd = c.std()
    if sd == 0:
        return int(c[0])
    return int(c[np.abs((c - c.mean()) / sd) < z].max())


def vias_control_points(seeds: Sequence[Seed], *, layout_for: Any, min_n_control: int,
                        settings: Settings = DEFAULT, min_height: float | None = None
                        ) -> AncpResult:
    """ANCP as the authors' code searches it (VIAS ``Preprocessor.get_optimal_num_cp``), on our fits.

    Per seed: start at the smallest count, step up by 5 until `vias_error` ≤ threshold, then down by
    1 while it still holds (stopping when it fails, when the smallest count is passed, or when the
    count below the next one was already tried, as VIAS does); the seed's count is the smallest
    tried one with error < threshold. n_p is `max_without_outliers` of the seeds' counts. When a
    seed passes the largest count without meeting the threshold, the threshold rises by 0.1 and all
    seeds are searched again.

    The largest count is VIAS's ``2.5 × max(box size) / min(resolution)``, lowered per seed to the
    count our least-squares fit can determine (free points ≤ target points; VIAS densifies the
    polyline instead).

    Parameters
    ----------
    seeds, layout_for, min_n_control, min_height
        As for `adaptive_control_points`.
    settings
        ``ancp_vias_threshold``, ``resolution``, ``top`` and ``ancp_reference``.

    Returns
    -------
    AncpResult
        ``trace`` also records the threshold of each try; ``reached`` is False when the threshold
        had to rise.
    """
    layouts: dict[int, ControlLayout] = {}

    def layout(n: int) -> ControlLayout:
        if n not in layouts:
            layouts[n] = layout_for(n)
        return layouts[n]

    n_fixed = layout(min_n_control).fixed.size
    size = np.asarray(layout(min_n_control).upper, dtype=float)
    vias_cap = int(2.5 * float(size.max()) / float(min(settings.resolution)))
    trace: list[dict[str, Any]] = []
    threshold = float(settings.ancp_vias_threshold)
    errors: dict[tuple[int, int], float] = {}   # (seed, n) -> error: the fits do not depend on the threshold

    def error_at(i: int, seed: Seed, n: int) -> float:
        if (i, n) not in errors:
            lay = layout(n)
            errors[i, n] = vias_error(seed, fit_curve(seed.smoothed, lay, min_height=min_height),
                                      lay.weights, settings=settings)
        trace.append({"seed": i, "objective": seed.objective, "n_control": n, "chamfer": errors[i, n],
                      "threshold": threshold})
        return errors[i, n]

    def search(i: int, seed: Seed) -> int:
        cap = min(vias_cap, max(min_n_control, len(seed.smoothed) + n_fixed - 2))
        tried: dict[int, float] = {}
        filling = False
        n = min_n_control
        while True:
            tried[n] = error_at(i, seed, n)
            if tried[n] <= threshold:
                filling = True
                n -= 1
                if n < min_n_control or n - 1 in tried:
                    break
            else:
                if filling:
                    break
                n += 5
            if n > cap:
                raise _NoSuitableApproximation
        ok = sorted(k for k, e in tried.items() if e < threshold)
        if not ok:
            raise _NoSuitableApproximation
        return ok[0]

    for _ in range(1000):
        try:
            counts = [search(i, seed) for i, seed in enumerate(seeds)]
            break
        except _NoSuitableApproximation:
            threshold = round(threshold + 0.1, 10)
    else:
        raise PlanningError(f"VIAS ANCP found no approximation up to threshold {threshold:g}")
    per_seed = {f"{i}:{seed.objective}": c for i, (seed, c) in enumerate(zip(seeds, counts, strict=True))}
    for seed, c in zip(seeds, counts, strict=True):
        seed.own_n_control = c
    n_p = max_without_outliers(counts)
    lay = layout(n_p)
    for seed in seeds:
        fit = fit_curve(seed.smoothed, lay, min_height=min_height)
        seed.control = fit.control
        seed.chamfer = vias_error(seed, fit, lay.weights, settings=settings)
    return AncpResult(n_control=int(n_p), per_seed=per_seed, trace=trace,
                      reached=threshold == float(settings.ancp_vias_threshold), threshold=threshold)


def adaptive_control_points(seeds: Sequence[Seed], *, layout_for: Any, min_n_control: int,
                            settings: Settings = DEFAULT, min_height: float | None = None
                            ) -> AncpResult:
    """ANCP (IV-B): per seed the smallest control-point count whose fit meets τ, common n_p = the
    maximum over seeds; every seed is then fitted with n_p (stored in ``seed.control``).

    Parameters
    ----------
    seeds
        Seeds from `seed_paths`.
    layout_for
        ``n_control -> ControlLayout`` (the planner passes the evaluator's layout).
    min_n_control
        Smallest count that leaves at least one free control point.
    settings
        ``ancp_tau``, ``ancp_max_points``, ``ancp_normalisation``, ``ancp_reference``,
        ``dijkstra_resolution``.
    min_height
        Lower bound of the free control points' z (eq. 9).
    """
    if not seeds:
        raise PlanningError("ANCP needs at least one seed")
    if settings.ancp_normalisation == "vias":
        return vias_control_points(seeds, layout_for=layout_for, min_n_control=min_n_control,
                                   settings=settings, min_height=min_height)
    tau, cap = settings.ancp_tau, max(settings.ancp_max_points, min_n_control)
    layouts: dict[int, ControlLayout] = {}

    def layout(n: int) -> ControlLayout:
        if n not in layouts:
            layouts[n] = layout_for(n)
        return layouts[n]

    trace: list[dict[str, Any]] = []
    per_seed: dict[str, int] = {}
    bounded: list[str] = []
    reached = True
    n_p = min_n_control
    n_fixed = layout(min_n_control).fixed.size

    def error_at(i: int, seed: Seed, n: int) -> float:
        lay = layout(n)
        err = ancp_error(seed, fit_curve(seed.smoothed, lay, min_height=min_height), lay.weights,
                         settings=settings)
        trace.append({"seed": i, "objective": seed.objective, "n_control": n, "chamfer": err})
        return err

    for i, seed in enumerate(seeds):
        key = f"{i}:{seed.objective}"
        # more free points than target points would make the fit underdetermined
        seed_cap = max(min_n_control, min(cap, len(seed.smoothed) + n_fixed - 2))
        first = min_n_control
        if i > 0 and n_p > min_n_control:
            # n_p is a maximum: a seed that meets τ at the current n_p has its own count ≤ n_p and
            # cannot raise it, so only seeds that fail there are scanned further (from n_p + 1)
            if error_at(i, seed, n_p) < tau:
                seed.own_n_control = n_p
                per_seed[key] = n_p
                bounded.append(key)
                continue
            first = n_p + 1
        best: tuple[float, int] | None = None
        n = first
        for n in range(first, max(first, seed_cap) + 1):
            err = error_at(i, seed, n)
            if best is None or err < best[0]:
                best = (err, n)
            if err < tau:
                break
        assert best is not None
        if best[0] >= tau:
            # τ out of reach below the cap: the best fit found stands
            reached = False
        seed.own_n_control = n if best[0] < tau else best[1]
        per_seed[key] = seed.own_n_control
        n_p = max(n_p, seed.own_n_control)
    lay = layout(n_p)
    for seed in seeds:
        fit = fit_curve(seed.smoothed, lay, min_height=min_height)
        seed.control = fit.control
        seed.chamfer = ancp_error(seed, fit, lay.weights, settings=settings)
    return AncpResult(n_control=int(n_p), per_seed=per_seed, trace=trace, reached=reached, bounded=bounded)


def timed(fn: Any, *args: Any, **kwargs: Any) -> tuple[Any, float]:
    """``fn(*args, **kwargs)`` and its wall time in seconds."""
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0
