"""Grid maps over the planning box and the operators of the paper (eq. 4, the shift of III-C, the
layer-wise maximum filter of III-C1), plus vectorised trilinear sampling.

Convention: node k of an axis sits at ``k * resolution`` (edges included), arrays are indexed
``[x, y, z]`` (or ``[x, y]`` for 2-D maps), data are float32, sampling clamps to the box.

The 3-D map steps run tile by tile: slabs of `TILE` x indices (`tile_slices`), in a pool of threads
(`for_each_tile`; numpy's element-wise loops, scipy's filters and the compiled maximum filter
release the GIL), each slab writing
into the float32 result, so no step holds a whole-grid float64 temporary. Every tiled step is
element-wise per node (or, for the maximum filter, exact per layer), so its values do not depend on
the tiling: the same bits as one whole-grid pass.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class GridSpec:
    """A lattice of nodes over the box: ``shape[i]`` nodes spaced ``resolution[i]`` metres from 0."""

    resolution: tuple[float, float, float]
    shape: tuple[int, int, int]

    @classmethod
    def from_size(cls, *, size: tuple[float, float, float],
                  resolution: tuple[float, float, float]) -> GridSpec:
        """The node lattice covering a box of ``size`` metres, edges included."""
        if any(r <= 0 for r in resolution):
            raise ValueError(f"resolution must be positive in x, y and z, got {resolution}")
        if any(s <= 0 for s in size):
            raise ValueError(f"box size must be positive in x, y and z, got {size}")
        nx, ny, nz = (int(np.floor(s / r + 1e-9)) + 1 for s, r in zip(size, resolution, strict=True))
        rx, ry, rz = (float(r) for r in resolution)
        return cls(resolution=(rx, ry, rz), shape=(nx, ny, nz))

    @property
    def extent(self) -> tuple[float, float, float]:
        """Coordinates of the last node on each axis, metres."""
        ex, ey, ez = ((n - 1) * r for n, r in zip(self.shape, self.resolution, strict=True))
        return ex, ey, ez

    def axis(self, i: int) -> NDArray[np.float64]:
        """Node coordinates along axis ``i`` (0 = x, 1 = y, 2 = z), metres."""
        return np.arange(self.shape[i], dtype=np.float64) * self.resolution[i]

    def as_dict(self) -> dict[str, Any]:
        return {"resolution": list(self.resolution), "shape": list(self.shape)}


@dataclass
class GridMap:
    """Values at the nodes of a `GridSpec`: 3-D ``[x, y, z]`` or 2-D ``[x, y]`` (one layer).

    Parameters
    ----------
    name
        What the values are (``"risk"``, ``"height"``, ...).
    spec
        The node lattice; a 2-D map uses its x and y axes only.
    data
        float32 values, shape ``spec.shape`` or ``spec.shape[:2]``.
    metadata
        Free-form facts worth keeping with the map (unit, source counts, settings used).

    Examples
    --------
    A 2 × 2 × 2 ramp sampled at the centre of its cell, trilinearly:

    >>> import numpy as np
    >>> spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(2, 2, 2))
    >>> m = GridMap(name="ramp", spec=spec, data=np.arange(8, dtype=np.float32).reshape(2, 2, 2))
    >>> float(m.sample(np.array([[0.5, 0.5, 0.5]]))[0])
    3.5
    """

    name: str
    spec: GridSpec
    data: NDArray[np.float32]
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.data = np.ascontiguousarray(self.data, dtype=np.float32)
        want = self.spec.shape[: self.data.ndim]
        if self.data.ndim not in (2, 3) or self.data.shape != want:
            raise ValueError(f"map {self.name!r}: data shape {self.data.shape} does not match grid {want}")

    @property
    def ndim(self) -> int:
        return int(self.data.ndim)

    def sample(self, points: NDArray[np.floating]) -> NDArray[np.float64]:
        """Trilinear (bilinear for 2-D maps) interpolation at ``points[..., :ndim]`` metres.

        Points outside the box are clamped to its edge. One vectorised call for any batch shape.
        """
        pts = np.asarray(points, dtype=np.float64)
        nd = self.ndim
        lead = pts.shape[:-1]
        flat = pts.reshape(-1, pts.shape[-1])[:, :nd]
        shape = np.array(self.data.shape)
        u = flat / np.array(self.spec.resolution[:nd])
        u = np.clip(u, 0.0, shape - 1.0)
        i0 = np.minimum(np.floor(u).astype(np.int64), np.maximum(shape - 2, 0))
        t = u - i0
        i1 = np.minimum(i0 + 1, shape - 1)
        d = self.data.reshape(-1)
        strides = np.array([int(np.prod(shape[k + 1:])) for k in range(nd)], dtype=np.int64)
        out = np.zeros(flat.shape[0], dtype=np.float64)
        for corner in range(1 << nd):
            idx = np.zeros(flat.shape[0], dtype=np.int64)
            w = np.ones(flat.shape[0], dtype=np.float64)
            for k in range(nd):
                if corner >> k & 1:
                    idx += i1[:, k] * strides[k]
                    w *= t[:, k]
                else:
                    idx += i0[:, k] * strides[k]
                    w *= 1.0 - t[:, k]
            out += w * d[idx]
        return out.reshape(lead)


def distance_map(mask: NDArray[np.bool_]) -> NDArray[np.float32]:
    """δ of eq. 4: Euclidean distance, in cells, from every cell to the nearest ``True`` cell.

    Cells that are ``True`` get 0. A mask with no ``True`` cell has no distances: ``ValueError``.

    >>> import numpy as np
    >>> distance_map(np.array([[1, 0, 0]], dtype=bool)).tolist()
    [[0.0, 1.0, 2.0]]
    """
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        raise ValueError("distance map of an empty mask: nothing to measure the distance to")
    # imported here: scipy.ndimage costs ~0.5 s CPU to import and only building maps needs it, not
    # loading them from the cache nor the ground station's mission code (issue 16)
    from scipy import ndimage

    return ndimage.distance_transform_edt(~mask).astype(np.float32)


#: x indices per tile of the tiled map steps: a 10 km box (2501 × 2501 × 31 nodes at 4 × 4 × 10 m)
#: then has 40 slabs of ~80 MB float32 each, small enough for two threads and a float64 slab copy
TILE = 64


def read_only(a: NDArray[Any]) -> NDArray[Any]:
    """``a`` as a read-only view without a copy (``a`` itself when it is read-only already).

    numba compiles a separate variant of a kernel for read-only arrays, and a map's array is
    read-only or not by where it came from: memory-mapped from the cache or received by a Dask
    worker, it is; built in the process, it is not. Kernels that read maps get them through this,
    so one variant serves every source and a batch worker does not compile a second one on its
    first pair (≈ 3 s, issue 18).

    >>> a = np.zeros(3)
    >>> read_only(a).flags.writeable, a.flags.writeable
    (False, True)
    """
    if not a.flags.writeable:
        return a
    view = a.view()
    view.flags.writeable = False
    return view


def memmap_mode(a: Any) -> str | None:
    """The mode (``"r"``, ``"r+"``, ``"c"``, …) of the `numpy.memmap` that ``a`` is a view of, or
    ``None`` when it is not memory-mapped (a map read with ``np.load(..., mmap_mode="r")`` is ``"r"``).

    >>> memmap_mode(np.zeros(3)) is None
    True
    """
    mode = None
    while isinstance(a, np.ndarray):
        if isinstance(a, np.memmap):
            mode = a.mode
        a = a.base
    return mode


def tile_slices(n: int, *, width: int | None = None) -> list[slice]:
    """Consecutive slices of ``width`` (default `TILE`) indices covering ``range(n)``.

    >>> tile_slices(5, width=2)
    [slice(0, 2, None), slice(2, 4, None), slice(4, 5, None)]
    """
    w = TILE if width is None else int(width)
    if w < 1:
        raise ValueError(f"tile width must be positive, got {w}")
    return [slice(i, min(i + w, n)) for i in range(0, n, w)]


#: threads of the tiled map steps; ``None``: `map_workers` decides
WORKERS: int | None = None
# serialises shapely's prepare + contains_xy across the map threads (see `rasterize_polygons`)
_GEOS_LOCK = threading.Lock()


def map_workers() -> int:
    """Threads for the tiled map steps: `WORKERS` if set, else the CPUs this process may use, at most 2
    (the target machine)."""
    if WORKERS is not None:
        return max(1, int(WORKERS))
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(2, cpus))


def for_each_tile(fn: Callable[[slice], Any], n: int, *, width: int | None = None,
                  workers: int | None = None) -> None:
    """Call ``fn(tile)`` for every slice of `tile_slices` ``(n, width)``, on ``workers`` threads (default
    `map_workers`); the first exception a tile raises is raised here."""
    tiles = tile_slices(n, width=width)
    w = map_workers() if workers is None else int(workers)
    if w <= 1 or len(tiles) <= 1:
        for t in tiles:
            fn(t)
        return
    with ThreadPoolExecutor(max_workers=w) as pool:
        for _ in pool.map(fn, tiles):
            pass


def positive_shift(values: NDArray[np.floating], *, out: NDArray[np.float32] | None = None,
                   workers: int | None = None) -> NDArray[np.float32]:
    """F̃ = F + |min(0, min(F) − 1)| of III-C: leaves maps whose minimum is ≥ 1 as they are and lifts
    any other so that its minimum becomes 1.

    The sum is taken in float64 and rounded to float32, slab by slab along the first axis; ``out``
    (float32, the shape of ``values``, may be ``values`` itself) receives it.

    >>> positive_shift(np.array([-2.0, 0.5, 3.0])).tolist()
    [1.0, 3.5, 6.0]
    """
    v = np.asarray(values)
    shift = abs(min(0.0, float(v.min()) - 1.0))
    res = np.empty(v.shape, dtype=np.float32) if out is None else out
    if res.shape != v.shape or res.dtype != np.float32:
        raise ValueError(f"positive_shift: out must be float32 of shape {v.shape}, got {res.dtype} {res.shape}")
    if v.ndim == 0:
        res[...] = np.float64(v) + shift
        return res

    def tile(t: slice) -> None:
        res[t] = v[t].astype(np.float64) + shift

    for_each_tile(tile, v.shape[0], workers=workers)
    return res


def layer_max_filter(base: NDArray[np.floating], n_layers: int, *, workers: int | None = None
                     ) -> NDArray[np.float32]:
    """Stack ``n_layers`` layers: layer 0 is ``base``, layer k is the 3×3 maximum filter of layer k−1
    (III-C1: risk grows with altitude).

    k passes of the 3×3 filter (edges repeated) equal one (2k+1)×(2k+1) filter: the maximum over a
    window clipped to the grid, of windows clipped to the grid, is the maximum over the larger clipped
    window. So a slab of x rows gets every layer from the base rows within ``n_layers − 1`` of it
    (compiled 3×3 passes, numba), the slabs shared among threads; a maximum is exact, so the layers
    are those of ``scipy.ndimage.maximum_filter(base, size=2k+1, mode="nearest")``.
    """
    if n_layers < 1:
        raise ValueError(f"need at least one layer, got {n_layers}")
    b = np.ascontiguousarray(base, dtype=np.float32)
    if b.ndim != 2:
        raise ValueError(f"layer_max_filter needs a 2-D base layer, got shape {b.shape}")
    layers = np.empty(b.shape + (n_layers,), dtype=np.float32)
    if b.size * n_layers < COMPILED_MAX_FILTER_MIN:
        # small boxes: scipy's filter per layer, as fast there as the kernel and without numba's
        # import (~0.6 s) in a process that only builds maps
        from scipy import ndimage  # only building maps filters (see distance_map)

        def layer(ks: slice) -> None:
            for k in range(ks.start, ks.stop):
                if k == 0:
                    layers[..., 0] = b
                else:
                    ndimage.maximum_filter(b, size=2 * k + 1, mode="nearest", output=layers[..., k])

        for_each_tile(layer, n_layers, width=1, workers=workers)
        return layers
    kernel = _max3_stack_kernel()

    def slab(xs: slice) -> None:
        kernel(b, layers, xs.start, xs.stop)

    # slabs of x rows, each computing every layer of its rows: the layers of a slab stay in cache
    # (one (2k+1)-window filter per layer wrote each layer across the whole 3-D array, and its 1-D
    # passes cost ~20 ns a cell: 8 s CPU at 10 km against ~1 s)
    for_each_tile(slab, b.shape[0], workers=workers)
    return layers


def _max3_stack(base: Any, out: Any, x0: int, x1: int) -> None:  # pragma: no cover - compiled by numba
    # rows x0 .. x1 of every layer: layer k is the 3x3 maximum (clipped to the grid) of layer k - 1,
    # iterated on the rows within n - 1 of the slab; a row that far from a cut edge is not reached by
    # the cut before the last layer, so the slab's rows are the whole grid's
    nx, ny = base.shape
    n = out.shape[2]
    lo, hi = max(0, x0 - (n - 1)), min(nx, x1 + (n - 1))
    m = hi - lo
    prev = base[lo:hi].copy()
    tmp = np.empty((m, ny), np.float32)
    cur = np.empty((m, ny), np.float32)
    for x in range(x0, x1):
        for y in range(ny):
            out[x, y, 0] = base[x, y]
    for k in range(1, n):
        # layer k is needed only within n - 1 - k rows of the slab (the rows the later layers read),
        # and those read layer k - 1 within one row more, which the pass before computed
        reach = n - 1 - k
        a, b = max(0, x0 - reach - 1 - lo), min(m, x1 + reach + 1 - lo)
        for x in range(a, b):
            for y in range(ny):
                v = prev[x, y]
                if y > 0 and prev[x, y - 1] > v:
                    v = prev[x, y - 1]
                if y + 1 < ny and prev[x, y + 1] > v:
                    v = prev[x, y + 1]
                tmp[x, y] = v
        a, b = max(0, x0 - reach - lo), min(m, x1 + reach - lo)
        for x in range(a, b):
            for y in range(ny):
                v = tmp[x, y]
                if x > 0 and tmp[x - 1, y] > v:
                    v = tmp[x - 1, y]
                if x + 1 < m and tmp[x + 1, y] > v:
                    v = tmp[x + 1, y]
                cur[x, y] = v
        for x in range(x0, x1):
            for y in range(ny):
                out[x, y, k] = cur[x - lo, y]
        prev, cur = cur, prev


_MAX3_KERNEL: list[Any] = []
#: nodes (base cells × layers) from which `layer_max_filter` runs its compiled kernel: SF (7.7 M) stays
#: on scipy, the 5 km grid city (48 M) and up use the kernel (10 km: 11.8 → 3.0 s CPU)
COMPILED_MAX_FILTER_MIN = 20_000_000


def _max3_stack_kernel() -> Any:
    """`_max3_stack` compiled (numba, cached on disk): numba is imported only when maps are built."""
    if not _MAX3_KERNEL:
        import numba

        _MAX3_KERNEL.append(numba.njit(cache=True, nogil=True)(_max3_stack))
    return _MAX3_KERNEL[0]


@dataclass
class MapSet:
    """Everything the planner reads about one box: objective maps and constraint maps.

    Parameters
    ----------
    frame
        The local frame (`missionplanner.geo.LocalFrame`) the maps live in.
    spec
        The evolutionary-algorithm grid (paper: 4 × 4 × 10 m).
    objectives
        3-D maps by objective name, already positive-shifted (F̃ of III-C), ready for eq. 3.
    height
        2-D F_H of eq. 10: tallest obstacle top per cell, metres above ground.
    obstacle
        2-D F_O of eq. 11: δ of the inverted building mask, cells (0 outside buildings).
    buildings
        2-D boolean building (and tall obstacle) footprint mask.
    min_flight_height
        z_f,min, metres.
    metadata
        Source file hash, settings, counts, timings.
    """

    frame: Any
    spec: GridSpec
    objectives: dict[str, GridMap]
    height: GridMap
    obstacle: GridMap
    buildings: NDArray[np.bool_]
    min_flight_height: float
    metadata: dict[str, Any] = field(default_factory=dict)


# --- rasterising (cells are node-centred: node (i, j) covers [i·rx ± rx/2] × [j·ry ± ry/2]) ----------

def _cell_index(coords: NDArray[np.float64], spec: GridSpec) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Node-centred cell of each local (x, y) coordinate, and whether it falls inside the grid."""
    res = np.array(spec.resolution[:2])
    ij = np.floor(coords[:, :2] / res + 0.5).astype(np.int64)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < spec.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < spec.shape[1])
    return ij, inside


def _burn(out: NDArray[np.float32], cells: tuple[NDArray[np.int64], NDArray[np.int64]],
          values: NDArray[np.float32] | None) -> None:
    """The largest value per cell into ``out``; ``None``: a mask's 1, where a plain assignment is the
    same result as ``np.maximum.at`` (every value 1 over 0) at a fifth of its time."""
    if values is None:
        out[cells] = 1.0
    else:
        np.maximum.at(out, cells, values)


def rasterize_polygons(geometries: Any, spec: GridSpec, *, values: Any = None, all_touched: bool = False,
                       fill: float = 0.0) -> NDArray[Any]:
    """Burn geometries in local metres into a 2-D ``[x, y]`` grid of ``spec``.

    A polygon covers the nodes inside it; with ``all_touched`` also every node-centred cell its outline
    passes through (sampled every quarter cell), so no building thinner than a cell is lost. Points and
    lines cover the cells they lie in. Where geometries overlap the largest value wins.

    Parameters
    ----------
    geometries
        Sequence (or array) of shapely geometries, local metres.
    spec
        The grid; its x and y axes are used.
    values
        One value per geometry; ``None`` returns a boolean mask.
    all_touched
        Also burn the cells that the outline touches.
    fill
        Value of cells no geometry covers (ignored for masks).

    Examples
    --------
    >>> from shapely.geometry import box
    >>> spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(4, 3, 1))
    >>> rasterize_polygons([box(0.6, 0.6, 2.4, 1.4)], spec).astype(int).T.tolist()
    [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]
    """
    import shapely

    geoms = np.asarray(list(geometries) if not isinstance(geometries, np.ndarray) else geometries,
                       dtype=object)
    mask_only = values is None
    vals = np.ones(len(geoms), dtype=np.float32) if mask_only else np.asarray(values, dtype=np.float32)
    if vals.shape != (len(geoms),):
        raise ValueError(f"need one value per geometry: {len(geoms)} geometries, {vals.shape} values")
    out = np.full(spec.shape[:2], -np.inf if not mask_only else 0.0, dtype=np.float32)
    if len(geoms):
        rx, ry = spec.resolution[:2]
        nx, ny = spec.shape[:2]
        # interiors: node centres inside each polygon, tested on the polygon's own bounding window
        bounds = shapely.bounds(geoms)
        # np.asarray: numpy's stubs type .any(axis=1) as "bool or array"
        nonempty = np.asarray(~np.isnan(bounds).any(axis=1))  # empty geometries (a zero-width band) burn nothing
        bounds = np.where(nonempty[:, None], bounds, 0.0)
        polygonal = np.isin(shapely.get_type_id(geoms), (3, 6)) & nonempty  # Polygon, MultiPolygon
        i0 = np.clip(np.ceil(bounds[:, 0] / rx - 1e-9), 0, nx).astype(np.int64)
        i1 = np.clip(np.floor(bounds[:, 2] / rx + 1e-9), -1, nx - 1).astype(np.int64)
        j0 = np.clip(np.ceil(bounds[:, 1] / ry - 1e-9), 0, ny).astype(np.int64)
        j1 = np.clip(np.floor(bounds[:, 3] / ry + 1e-9), -1, ny - 1).astype(np.int64)
        sel = np.flatnonzero(polygonal & (i1 >= i0) & (j1 >= j0))
        # every candidate node of every window at once; one broadcast contains_xy call per batch
        ni, nj = (i1 - i0 + 1)[sel], (j1 - j0 + 1)[sel]
        counts = ni * nj
        batch = 4_000_000
        start = 0
        while start < len(sel):
            stop = start + max(1, int(np.searchsorted(np.cumsum(counts[start:]), batch)))
            part = slice(start, stop)
            owner = np.repeat(np.arange(start, stop), counts[part])
            first = np.repeat(np.cumsum(counts[part]) - counts[part], counts[part])
            k = np.arange(len(owner)) - first
            ii = i0[sel][owner] + k // nj[owner]
            jj = j0[sel][owner] + k % nj[owner]
            g = geoms[sel[owner]]
            # GEOS prepares a geometry in place and builds its index on first use: the map slabs'
            # threads share the city's geometries, so concurrent calls corrupted the heap (issue 20)
            with _GEOS_LOCK:
                shapely.prepare(geoms[sel[part]])
                inside = shapely.contains_xy(g, ii * rx, jj * ry)
            _burn(out, (ii[inside], jj[inside]), None if mask_only else vals[sel[owner[inside]]])
            start = stop
        # outlines (all_touched), lines and points: the cells their densified coordinates fall in
        edge_like = ~polygonal
        if all_touched or edge_like.any():
            pick = np.ones(len(geoms), dtype=bool) if all_touched else edge_like
            parts = geoms[pick]
            parts = np.where(np.isin(shapely.get_type_id(parts), (3, 6)), shapely.boundary(parts), parts)
            parts = shapely.segmentize(parts, max_segment_length=min(rx, ry) / 4.0)
            coords, owner = shapely.get_coordinates(parts, return_index=True)
            if len(coords):
                ij, ok = _cell_index(coords, spec)
                owner_vals = None if mask_only else vals[np.flatnonzero(pick)][owner[ok]]
                _burn(out, (ij[ok, 0], ij[ok, 1]), owner_vals)
    if mask_only:
        return out > 0
    out[np.isneginf(out)] = fill
    return out


def rasterize_lines(lines: Any, spec: GridSpec, *, width: Any, values: Any = None) -> NDArray[Any]:
    """Burn lines of a given width (metres, one value or one per line) into a 2-D grid: the nodes
    within ``width / 2`` of a line, plus every cell the centre line passes through (so a line narrower
    than a cell stays connected). ``values=None`` returns a boolean mask, else the largest value per cell.
    """
    import shapely

    geoms = np.asarray(list(lines) if not isinstance(lines, np.ndarray) else lines, dtype=object)
    w = np.broadcast_to(np.asarray(width, dtype=np.float64), (len(geoms),))
    if np.any(w < 0):
        raise ValueError("line width must not be negative")
    vals = None if values is None else np.asarray(values, dtype=np.float32)
    if not len(geoms):
        return rasterize_polygons([], spec, values=vals)
    bands = shapely.buffer(geoms, w / 2.0, cap_style="flat", join_style="round", quad_segs=2)
    both = np.concatenate([bands, geoms])
    both_vals = None if vals is None else np.concatenate([vals, vals])
    return rasterize_polygons(both, spec, values=both_vals)
