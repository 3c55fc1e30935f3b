"""Compiled exact shortest paths on an implicit node-cost lattice: A* with ``MCP_Geometric``'s edge cost.

An edge between neighbouring nodes a and b of a 2-D or 3-D cost grid costs ``|ab| (c_a + c_b) / 2``
(the trapezoidal rule of eq. 3, exactly as scikit-image's ``MCP_Geometric`` charges it); a node whose
cost is ``inf``, ``nan`` or negative cannot be entered. The lattice is never built: the moves are a
list of offsets (components -1, 0, 1), so a search touches only the nodes it settles.

`astar` is A* from one node to another with a consistent heuristic, so the first time the goal is
settled its cost is the optimum over the whole grid (the same as a Dijkstra over every node):

``h(n) = max(column[n_xy], c_min · D(n, g))``

- ``c_min · D``: every edge costs at least ``c_min`` per metre and no move sequence from n to g is
  shorter than ``D``, the shortest move sequence with no obstacle (`astar`'s ``metric``).
- ``column``: a lower bound per column of the cost from any node of that column to the goal, e.g. the
  2-D distances to the goal's column on the grid of column minima (`distances`): a move's cost is at
  least its horizontal length times the mean of its two columns' minima, the 2-D edge between them.

Both terms satisfy ``h(a) ≤ cost(a, b) + h(b)`` for every move, and so does their maximum. Nodes whose
``g + h`` exceeds a known path's cost (``limit``) are never queued: no path that cheap passes them.

`trilinear_slab` samples a map at the seed grid's nodes in one compiled pass (the seed grid's costs,
`missionplanner.seeding.dijkstra_grid`), with the arithmetic of the per-axis passes it replaces.

The kernels are numba functions compiled on their first call and cached on disk (``cache=True``), so
only the first process after an install pays the compile; import this module only where a search runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from .grids import read_only
from .prefetch import prefetch

# heuristic metrics D(n, g) of `astar`, by the moves they are exact for on an empty lattice
EUCLID = 0        # any move set: the straight line
OCTILE_3D = 1     # the 26-neighbourhood with equal spacing on all three axes
OCTILE_XY_Z = 2   # 8 horizontal neighbours plus straight up and down, equal x and y spacing

_njit = numba.njit(cache=True, nogil=True)
_CLOSED = 32      # added to a node's move code in `_search` once it is settled (26 moves fit below)
_START = 31       # the start's move code: reached by no move
# queue entries whose columns `_search` prefetches: the top and its four children (0: none, the
# reference `benchmarks/bench_astar.py` times against)
LOOK_AHEAD = 5


def neighbourhood(kind: int) -> NDArray[np.int64]:
    """Offsets of the 3-D 26-neighbourhood (``26``), or of the 8 horizontal neighbours plus straight up
    and down (``10``), the move set of the energy seed."""
    moves = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1) if (dx, dy, dz) != (0, 0, 0)]
    if kind == 26:
        return np.array(moves, dtype=np.int64)
    if kind == 10:
        return np.array([m for m in moves if m[2] == 0] + [(0, 0, 1), (0, 0, -1)], dtype=np.int64)
    raise ValueError(f"neighbourhood is 26 or 10, got {kind}")


@_njit
def _less(fa: float, ga: float, fb: float, gb: float) -> bool:
    # ties on f: the deeper node first (fewer nodes settled among equal-cost paths)
    return fa < fb or (fa == fb and ga > gb)


@_njit
def _push(heap: Any, n: int, f: float, g: float, item: int) -> Any:
    # one (f, g, item) row per entry: a sift step touches one cache line, not three
    if n == heap.shape[0]:
        bigger = np.empty((2 * n, 3), np.float64)
        bigger[:n] = heap
        heap = bigger
    k = n
    while k > 0:
        p = (k - 1) >> 2
        if _less(f, g, heap[p, 0], heap[p, 1]):
            heap[k, 0], heap[k, 1], heap[k, 2] = heap[p, 0], heap[p, 1], heap[p, 2]
            k = p
        else:
            break
    heap[k, 0], heap[k, 1], heap[k, 2] = f, g, float(item)
    return heap


@_njit
def _pop(heap: Any, n: int) -> tuple[float, int]:
    # a 4-ary heap: half the depth of a binary one, and the four children share a cache line or two
    g_top, top = heap[0, 1], int(heap[0, 2])
    n -= 1
    f, g, item = heap[n, 0], heap[n, 1], heap[n, 2]
    k = 0
    while True:
        c = 4 * k + 1
        if c >= n:
            break
        best = c
        for d in range(c + 1, min(c + 4, n)):
            if _less(heap[d, 0], heap[d, 1], heap[best, 0], heap[best, 1]):
                best = d
        if _less(heap[best, 0], heap[best, 1], f, g):
            heap[k, 0], heap[k, 1], heap[k, 2] = heap[best, 0], heap[best, 1], heap[best, 2]
            k = best
        else:
            break
    if n > 0:
        heap[k, 0], heap[k, 1], heap[k, 2] = f, g, item
    return g_top, top


@_njit
def _heuristic(i: int, j: int, k: int, goal: Any, h: Any, metric: int, column: Any, c_min: float) -> float:
    dx = abs(i - goal[0]) * h[0]
    dy = abs(j - goal[1]) * h[1]
    dz = abs(k - goal[2]) * h[2]
    if metric == 1:
        a, b, c = dx, dy, dz
        if a < b:
            a, b = b, a
        if b < c:
            b, c = c, b
        if a < b:
            a, b = b, a
        d = c * math.sqrt(3.0) + (b - c) * math.sqrt(2.0) + (a - b)
    elif metric == 2:
        lo, hi = min(dx, dy), max(dx, dy)
        d = lo * math.sqrt(2.0) + (hi - lo) + dz
    else:
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
    est = c_min * d
    if column.shape[0] > 0:
        col = column[i, j]
        if col > est:
            est = col
    return est

@_njit
def _search(costs: Any, start: Any, goal: Any, offsets: Any, sampling: Any, metric: int,
           column: Any, c_min: float, limit: float, look: int = LOOK_AHEAD) -> tuple[Any, Any, float, int]:
    nx, ny, nz = costs.shape
    n_nodes = nx * ny * nz
    n_moves = offsets.shape[0]
    lengths = np.empty(n_moves, np.float64)
    steps = np.empty(n_moves, np.int64)
    for m in range(n_moves):
        ox, oy, oz = offsets[m, 0] * sampling[0], offsets[m, 1] * sampling[1], offsets[m, 2] * sampling[2]
        lengths[m] = math.sqrt(ox * ox + oy * oy + oz * oz)
        steps[m] = (offsets[m, 0] * ny + offsets[m, 1]) * nz + offsets[m, 2]
    flat = costs.ravel()
    g = np.full(n_nodes, np.inf)
    # the move that reached each node (-1: none yet), + _CLOSED once settled: one byte read per neighbour
    came = np.full(n_nodes, -1, np.int8)
    heap = np.empty((1 << 16, 3), np.float64)
    s = (start[0] * ny + start[1]) * nz + start[2]
    t = -1 if goal[0] < 0 else (goal[0] * ny + goal[1]) * nz + goal[2]
    g[s] = 0.0
    came[s] = _START
    h0 = 0.0 if t < 0 else _heuristic(start[0], start[1], start[2], goal, sampling, metric, column, c_min)
    heap = _push(heap, 0, h0, 0.0, s)
    n_heap = 1
    settled = 0
    while n_heap > 0:
        g_a, a = _pop(heap, n_heap)
        n_heap -= 1
        if came[a] >= _CLOSED or g_a > g[a]:
            continue
        came[a] += _CLOSED
        settled += 1
        if a == t:
            break
        # The queue's top and its four children are the next nodes to be settled: their 3 × 3 columns
        # in g, came and the costs are fetched now, while this node's moves are relaxed (each
        # x neighbour lies a plane away, beyond the hardware prefetchers; 10 km risk seed 1.3x)
        for r in range(min(n_heap, look)):
            nxt = int(heap[r, 2])
            for d in range(9):
                q = min(max(nxt + (d // 3 - 1) * ny * nz + (d % 3 - 1) * nz - 1, 0), n_nodes - 1)
                prefetch(g, q)
                prefetch(came, q)
                prefetch(flat, q)
        ai = a // (ny * nz)
        aj = (a // nz) % ny
        ak = a % nz
        c_a = flat[a]
        # away from the faces no move leaves the grid: the bounds test only runs next to them
        inner = 0 < ai < nx - 1 and 0 < aj < ny - 1 and 0 < ak < nz - 1
        for m in range(n_moves):
            bi, bj, bk = ai + offsets[m, 0], aj + offsets[m, 1], ak + offsets[m, 2]
            if not inner and (bi < 0 or bi >= nx or bj < 0 or bj >= ny or bk < 0 or bk >= nz):
                continue
            b = a + steps[m]
            if came[b] >= _CLOSED:
                continue
            c_b = flat[b]
            if not (c_b >= 0.0) or c_b == np.inf:
                continue
            g_b = g_a + lengths[m] * 0.5 * (c_a + c_b)
            if g_b >= g[b]:
                continue
            f_b = g_b
            if t >= 0:
                f_b += _heuristic(bi, bj, bk, goal, sampling, metric, column, c_min)
            if f_b > limit:
                continue
            g[b] = g_b
            came[b] = m
            heap = _push(heap, n_heap, f_b, g_b, b)
            n_heap += 1
    return g, came, (g[t] if t >= 0 else 0.0), settled

# the four column directions of `_pair_weights`; each also stands for its reverse
_DIRECTIONS = np.array([(1, 0), (0, 1), (1, 1), (1, -1)], dtype=np.int64)


@_njit
def _pair_weights(costs: Any, offsets: Any, sampling: Any, directions: Any) -> Any:
    # w[i, j, d]: the cheapest single move between column (i, j) and its neighbour in direction d, over
    # every height and every move of that direction (a lower bound of any path's step between the two)
    nx, ny, nz = costs.shape
    w = np.full((nx, ny, directions.shape[0]), np.inf)
    for m in range(offsets.shape[0]):
        dx, dy, dz = offsets[m, 0], offsets[m, 1], offsets[m, 2]
        d = -1
        for q in range(directions.shape[0]):
            if directions[q, 0] == dx and directions[q, 1] == dy:
                d = q
        if d < 0:
            continue          # vertical, or the reverse of a direction (a symmetric set has its twin)
        ox, oy, oz = dx * sampling[0], dy * sampling[1], dz * sampling[2]
        length = math.sqrt(ox * ox + oy * oy + oz * oz)
        for i in range(0, nx - dx):
            for j in range(max(0, -dy), ny - max(0, dy)):
                best = w[i, j, d]
                for k in range(max(0, -dz), nz - max(0, dz)):
                    ca = costs[i, j, k]
                    cb = costs[i + dx, j + dy, k + dz]
                    if ca >= 0.0 and cb >= 0.0:
                        v = length * 0.5 * (ca + cb)
                        if v < best:
                            best = v
                w[i, j, d] = best
    return w


@_njit
def _pair_distances(w: Any, directions: Any, source: Any, limit: float) -> Any:
    # Dijkstra over the columns with the symmetric weights w, from `source`; inf beyond `limit`
    nx, ny = w.shape[0], w.shape[1]
    g = np.full((nx, ny), np.inf)
    done = np.zeros((nx, ny), np.bool_)
    heap = np.empty((1 << 12, 3), np.float64)
    g[source[0], source[1]] = 0.0
    heap = _push(heap, 0, 0.0, 0.0, source[0] * ny + source[1])
    n = 1
    while n > 0:
        g_a, a = _pop(heap, n)
        n -= 1
        ai, aj = a // ny, a % ny
        if done[ai, aj] or g_a > g[ai, aj]:
            continue
        done[ai, aj] = True
        for q in range(directions.shape[0]):
            for sign in (1, -1):
                bi, bj = ai + sign * directions[q, 0], aj + sign * directions[q, 1]
                if bi < 0 or bi >= nx or bj < 0 or bj >= ny or done[bi, bj]:
                    continue
                weight = w[ai, aj, q] if sign == 1 else w[bi, bj, q]
                g_b = g_a + weight
                if g_b >= g[bi, bj] or g_b > limit:
                    continue
                g[bi, bj] = g_b
                heap = _push(heap, n, g_b, g_b, bi * ny + bj)
                n += 1
    return g


@_njit
def _trace(came: Any, shape: Any, offsets: Any, goal: Any) -> Any:
    ny, nz = shape[1], shape[2]
    i, j, k = goal[0], goal[1], goal[2]
    out = [(i, j, k)]
    while True:
        m = came[(i * ny + j) * nz + k]
        if m < 0:
            break
        m %= _CLOSED
        if m == _START:
            break
        i, j, k = i - offsets[m, 0], j - offsets[m, 1], k - offsets[m, 2]
        out.append((i, j, k))
    arr = np.empty((len(out), 3), np.int64)
    for r in range(len(out)):
        arr[len(out) - 1 - r, 0] = out[r][0]
        arr[len(out) - 1 - r, 1] = out[r][1]
        arr[len(out) - 1 - r, 2] = out[r][2]
    return arr

@_njit
def _column_minima(costs: Any) -> Any:
    nx, ny, nz = costs.shape
    out = np.full((nx, ny, 1), np.inf)
    for i in range(nx):
        for j in range(ny):
            best = np.inf
            for k in range(nz):
                c = costs[i, j, k]
                if c >= 0.0 and c < best:
                    best = c
            out[i, j, 0] = best
    return out


@_njit
def _lerp_x(data: Any, i0: int, wx: float, j: int, k: int) -> float:
    if i0 < 0:
        return np.float64(data[0, j, k])
    return np.float64(data[i0, j, k]) * (1.0 - wx) + np.float64(data[i0 + 1, j, k]) * wx


@_njit
def _lerp_xy(data: Any, i0: int, wx: float, j0: int, wy: float, k: int) -> float:
    if j0 < 0:
        return _lerp_x(data, i0, wx, 0, k)
    return _lerp_x(data, i0, wx, j0, k) * (1.0 - wy) + _lerp_x(data, i0, wx, j0 + 1, k) * wy


@_njit
def _trilinear_slab(data: Any, lo: int, ix: Any, tx: Any, iy: Any, ty: Any, iz: Any, tz: Any, blocked: Any,
                    out: Any) -> None:
    # per output node the three separable passes of `seeding._resample` (x, then y, then z; each
    # a * (1 - t) + b * t in float64), so the values are its bits; an index < 0 marks an axis of one
    # input node, whose values are taken as they are
    for i in range(out.shape[0]):
        i0 = ix[i] - lo if ix[i] >= 0 else -1
        wx = tx[i]
        for j in range(out.shape[1]):
            j0, wy = iy[j], ty[j]
            for k in range(out.shape[2]):
                if blocked[i, j, k]:
                    out[i, j, k] = np.inf
                    continue
                k0, wz = iz[k], tz[k]
                if k0 < 0:
                    out[i, j, k] = _lerp_xy(data, i0, wx, j0, wy, 0)
                else:
                    out[i, j, k] = (_lerp_xy(data, i0, wx, j0, wy, k0) * (1.0 - wz)
                                    + _lerp_xy(data, i0, wx, j0, wy, k0 + 1) * wz)


def trilinear_slab(data: NDArray[np.floating], *, lo: int, weights: Sequence[tuple[NDArray[np.int64], NDArray[np.float64]]],
                   blocked: NDArray[np.bool_], out: NDArray[np.float64]) -> None:
    """Fill ``out`` with a node grid sampled trilinearly at new nodes, ``inf`` where ``blocked``.

    ``data`` holds rows ``lo, lo + 1, …`` of the input on axis 0; ``weights`` gives per axis the lower
    input index and the fraction towards the next (index -1: the axis has one input node). One
    compiled pass without the float64 temporaries of a pass per axis; the same arithmetic, so the
    same values as `missionplanner.seeding._resample`.
    """
    (ix, tx), (iy, ty), (iz, tz) = weights
    _trilinear_slab(read_only(data), int(lo), ix, tx, iy, ty, iz, tz, blocked, out)


def _as_grid(costs: NDArray[np.floating]) -> NDArray[np.float64]:
    c = np.asarray(costs)
    if c.dtype != np.float64 or not c.flags.c_contiguous:
        c = np.ascontiguousarray(c, dtype=np.float64)
    return c


def astar(costs: NDArray[np.floating], start: Sequence[int], goal: Sequence[int], *,
          offsets: NDArray[np.integer], sampling: Sequence[float], metric: int = EUCLID,
          column: NDArray[np.float64] | None = None, c_min: float = 0.0, limit: float = math.inf
          ) -> tuple[NDArray[np.int64], float, int]:
    """Cheapest node path from ``start`` to ``goal`` on a 3-D node-cost grid, by A*.

    Parameters
    ----------
    costs
        ``(nx, ny, nz)`` node costs per metre; ``inf``, ``nan`` or negative cannot be entered.
    start, goal
        Node indices.
    offsets
        ``(K, 3)`` moves, components -1, 0 or 1 (`neighbourhood`).
    sampling
        Node spacing per axis, metres.
    metric
        The obstacle-free move distance in the heuristic: `EUCLID` (any moves), `OCTILE_3D` (the
        26-neighbourhood, equal spacings) or `OCTILE_XY_Z` (8 horizontal moves and straight up and down,
        equal x and y spacing). A metric the moves can beat makes the heuristic inadmissible.
    column
        ``(nx, ny)`` lower bounds of the cost from each column to the goal (``inf``: no path that way),
        or ``None``.
    c_min
        A lower bound of every node's passable cost (0 turns the distance term off).
    limit
        Nodes whose ``g + h`` exceeds this are not queued (the cost of a known path, with slack for
        rounding).

    Returns
    -------
    nodes
        ``(M, 3)`` node indices from start to goal (empty when the goal cannot be reached within
        ``limit``).
    cost
        The path's cost, summed from the start as ``MCP_Geometric`` sums it; ``inf`` when unreachable.
    settled
        Nodes settled (the work done).

    Raises
    ------
    ValueError
        When ``costs`` is not 3-D, the moves are not neighbour moves, or a node lies outside the grid.

    Examples
    --------
    A 3 × 3 × 1 grid of unit cost with the centre blocked: from one corner to the opposite one the path
    goes round the centre, two straight moves of 10 m and one diagonal, as ``MCP_Geometric`` finds it.

    >>> import numpy as np
    >>> from missionplanner.gridsearch import astar, neighbourhood
    >>> costs = np.ones((3, 3, 1)); costs[1, 1, 0] = np.inf
    >>> offsets = neighbourhood(26)
    >>> nodes, cost, settled = astar(costs, (0, 0, 0), (2, 2, 0), offsets=offsets, sampling=(10.0, 10.0, 10.0))
    >>> nodes.tolist(), round(cost, 6)
    ([[0, 0, 0], [1, 0, 0], [2, 1, 0], [2, 2, 0]], 34.142136)
    """
    c = _as_grid(costs)
    off = np.ascontiguousarray(offsets, dtype=np.int64)
    h = np.asarray(sampling, dtype=np.float64)
    if c.ndim != 3 or h.shape != (3,) or off.ndim != 2 or off.shape[1] != 3 or np.abs(off).max(initial=0) > 1:
        raise ValueError(f"need a 3-D grid, three spacings and (K, 3) neighbour moves, got shapes {c.shape}, "
                         f"{h.shape} and {off.shape}")
    s = np.asarray(start, dtype=np.int64)
    t = np.asarray(goal, dtype=np.int64)
    for what, p in (("start", s), ("goal", t)):
        if p.shape != (3,) or not all(0 <= int(i) < n for i, n in zip(p, c.shape, strict=True)):
            raise ValueError(f"{what} node {p.tolist()} lies outside the grid {c.shape}")
    col = np.zeros((0, 0)) if column is None else np.ascontiguousarray(column, dtype=np.float64)
    if column is not None and col.shape != c.shape[:2]:
        raise ValueError(f"column bounds of shape {col.shape} for a grid of {c.shape}")
    _, came, cost, settled = _search(c, s, t, off, h, int(metric), col, float(c_min), float(limit))
    if not np.isfinite(cost):
        return np.empty((0, 3), dtype=np.int64), math.inf, int(settled)
    return _trace(came, np.array(c.shape, dtype=np.int64), off, t), float(cost), int(settled)


def distances(costs: NDArray[np.floating], source: Sequence[int], *, offsets: NDArray[np.integer],
              sampling: Sequence[float], limit: float = math.inf) -> NDArray[np.float64]:
    """Cost from ``source`` to every node of a 3-D node-cost grid (Dijkstra, edge cost as in `astar`;
    symmetric, so also the cost to ``source``); ``inf`` beyond ``limit`` and where unreachable."""
    c = _as_grid(costs)
    g, _, _, _ = _search(c, np.asarray(source, dtype=np.int64), np.full(3, -1, dtype=np.int64),
                             np.ascontiguousarray(offsets, dtype=np.int64), np.asarray(sampling, dtype=np.float64),
                             EUCLID, np.zeros((0, 0)), 0.0, float(limit))
    return np.asarray(g, dtype=np.float64).reshape(c.shape)


def column_minima(costs: NDArray[np.floating]) -> NDArray[np.float64]:
    """``(nx, ny, 1)`` least passable cost of each column (``inf`` where none), without a temporary copy
    of the grid."""
    return np.asarray(_column_minima(_as_grid(costs)), dtype=np.float64)


@_njit
def _heuristic_grid(shape: Any, goal: Any, sampling: Any, metric: int, column: Any, c_min: float) -> Any:
    out = np.empty((shape[0], shape[1], shape[2]), np.float64)
    for i in range(shape[0]):
        for j in range(shape[1]):
            for k in range(shape[2]):
                out[i, j, k] = _heuristic(i, j, k, goal, sampling, metric, column, c_min)
    return out


def heuristic(shape: Sequence[int], goal: Sequence[int], *, sampling: Sequence[float], metric: int = EUCLID,
              column: NDArray[np.float64] | None = None, c_min: float = 0.0) -> NDArray[np.float64]:
    """`astar`'s heuristic at every node of a grid of ``shape`` (the same code the search runs), to check
    that it is admissible and consistent."""
    col = np.zeros((0, 0)) if column is None else np.ascontiguousarray(column, dtype=np.float64)
    return np.asarray(_heuristic_grid(np.asarray(shape, dtype=np.int64), np.asarray(goal, dtype=np.int64),
                                      np.asarray(sampling, dtype=np.float64), int(metric), col, float(c_min)))


def column_bounds(costs: NDArray[np.floating], goal: Sequence[int], *, offsets: NDArray[np.integer],
                  sampling: Sequence[float], limit: float = math.inf) -> NDArray[np.float64]:
    """``(nx, ny)`` lower bounds of the cost from each column to the goal's, for `astar`'s ``column``.

    Each pair of neighbouring columns gets the cheapest single move between them over every height and
    every move of that direction; the bound is the Dijkstra distance over those weights. A path's moves
    between columns each cost at least their pair's weight and its vertical moves at least 0, so no path
    from a column costs less; and ``bound(a) ≤ cost(a → b) + bound(b)`` for every move, which keeps the
    heuristic consistent. It is at least the distance over the column minima, and tighter where
    neighbouring columns' cheapest nodes lie at different heights. The moves must be symmetric (each
    move's reverse is a move); ``inf`` beyond ``limit``.
    """
    c = _as_grid(costs)
    off = np.ascontiguousarray(offsets, dtype=np.int64)
    have = {tuple(int(v) for v in m) for m in off}
    if any((-a, -b, -z) not in have for a, b, z in have):
        raise ValueError("column_bounds needs a symmetric move set (each move's reverse a move)")
    w = _pair_weights(c, off, np.asarray(sampling, dtype=np.float64), _DIRECTIONS)
    return np.asarray(_pair_distances(w, _DIRECTIONS, np.asarray(goal[:2], dtype=np.int64), float(limit)))

