"""A population of sampled paths and what the objective terms read from it.

`PathBatch` is what every registered term (`missionplanner.objectives.registry`) receives: the
control points, the samples π_i of every path (``(P, K, 3)``, equidistant in arc length) and, computed
once on demand and shared by the terms, their segment lengths, their lengths per axis, and the maps
read at every sample. `GridStack` does the map reading: the grid-objective maps and the obstacle map
are interleaved node by node, so one lookup of a sample's cell and one set of corner gathers serve all
of them.

This module imports no term module, so the terms can import it (no import cycle).

"""

from __future__ import annotations

import mmap
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DataError, InputError
from ..grids import GridMap, MapSet, for_each_tile, memmap_mode, read_only
from ..settings import Settings
from . import kernels

# Samples per block of the map pass: the corner values and fractions of one block (≈ 1 MB) stay in
# the core's cache between the gathers and the seven lerps.
_BLOCK = 8192
# Nodes per block of the stack's build (`_interleave`): the block's rows (256 kB at four channels) and
# its slice of each map stay in the core's cache while the channels are filled one after the other.
# A thread takes a tile of blocks at a time.
_BUILD_NODES = 1 << 14
_BUILD_TILE = 1 << 20


class GridStack:
    """Maps on one lattice (all 3-D or all 2-D), interpolated together (tri-/bilinear, clamped).

    Parameters
    ----------
    maps
        The maps; they must share ``spec`` and dimensionality. Their values are copied once into
        an interleaved float32 array (padded to 1, 2 or 4 channels so a node is one 4-, 8- or
        16-byte element).
    planar
        2-D maps on the first two axes of 3-D ``maps``, stored as channels that are constant in z
        (after the maps'). Interpolated in z, a constant channel is its bilinear value exactly (the
        z step adds 0), so e.g. the obstacle map rides along in the padding channel of three grid maps.

    Examples
    --------
    A ramp in x and a 2-D map of fives riding along as a planar channel, read half-way between nodes:

    >>> import numpy as np
    >>> from missionplanner.grids import GridMap, GridSpec
    >>> spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(3, 3, 3))
    >>> ramp = GridMap(name="ramp", spec=spec, data=np.arange(27.0).reshape(3, 3, 3) // 9)
    >>> five = GridMap(name="five", spec=spec, data=np.full((3, 3), 5.0))
    >>> stack = GridStack([ramp], planar=[five])
    >>> path = np.array([[[0.0, 0, 0], [0.5, 1, 1], [2, 2, 2]]])     # one path, three samples
    >>> stack.names, stack.sample(path)[0].tolist()
    (('ramp', 'five'), [[0.0, 5.0], [0.5, 5.0], [2.0, 5.0]])
    >>> segment_lengths(path).round(3).tolist(), path_components(path)["climb"].tolist()
    ([[1.5, 2.062]], [2.0])
    """

    def __init__(self, maps: Sequence[GridMap], *, planar: Sequence[GridMap] = ()) -> None:
        if not maps:
            raise InputError("GridStack needs at least one map")
        spec, nd = maps[0].spec, maps[0].ndim
        for m in maps:
            if m.ndim != nd or m.data.shape != maps[0].data.shape or m.spec.resolution != spec.resolution:
                raise InputError(f"map {m.name!r} does not share the lattice of {maps[0].name!r}")
        for m in planar:
            if nd != 3 or m.ndim != 2 or m.data.shape != maps[0].data.shape[:2] \
                    or m.spec.resolution[:2] != spec.resolution[:2]:
                raise InputError(f"planar map {m.name!r} does not lie on the x-y lattice of {maps[0].name!r}")
        self.planar = tuple(m.name for m in planar)
        self.names = tuple(m.name for m in maps) + self.planar
        self.ndim = nd
        self.shape = np.array(maps[0].data.shape, dtype=np.int64)
        self.inv_res = 1.0 / np.array(spec.resolution[:nd], dtype=np.float64)
        c = len(self.names)
        width = 1 if c == 1 else 2 if c == 2 else 4 if c <= 4 else c
        inter = _interleave([m.data for m in maps], [m.data for m in planar], width=width,
                            depth=int(self.shape[2]) if nd == 3 else 1)
        self._channels = c
        self._width = width
        self._data = inter
        wide = {1: np.float32, 2: np.float64, 4: np.complex128}.get(width, np.dtype((np.void, 4 * width)))
        self._wide = inter.view(wide).reshape(-1)
        strides = np.array([int(np.prod(self.shape[k + 1:])) for k in range(nd)], dtype=np.int64)
        self._strides = strides
        # An axis with a single node has no upper neighbour: its corner offset is 0.
        step = np.where(self.shape > 1, strides, 0)
        self._offsets = [int(sum(step[k] for k in range(nd) if corner >> (nd - 1 - k) & 1))
                         for corner in range(1 << nd)]
        self._upper = np.maximum(self.shape - 2, 0)

    @property
    def nbytes(self) -> int:
        return int(self._data.nbytes)

    def sample(self, points: NDArray[np.floating]) -> NDArray[np.float32]:
        """Values of every map at ``points[..., :ndim]`` metres, shape ``points.shape[:-1] + (C,)``.

        Points outside the box are clamped to its edge, as `GridMap.sample` does.
        """
        pts = np.asarray(points, dtype=np.float64)
        flat = pts.reshape(-1, pts.shape[-1])
        cells, fractions = self.locate([flat[:, a] for a in range(self.ndim)])
        return self.interpolate(cells, fractions)[:, :self._channels].reshape(pts.shape[:-1] + (self._channels,))

    def locate(self, coords: Sequence[NDArray[np.float64]]
               ) -> tuple[list[NDArray[np.int64]], list[NDArray[np.float32]]]:
        """Lower cell corner and float32 fraction per axis of points given as one array per axis
        (metres, clamped to the box)."""
        cells, fractions = [], []
        for a in range(self.ndim):
            q = coords[a] * self.inv_res[a]
            np.maximum(q, 0.0, out=q)                  # clamp to the box (np.clip, minus its overhead)
            np.minimum(q, float(self.shape[a]) - 1.0, out=q)
            # the cell in float first: q − cell is then a float loop, not a mixed float/int one
            low = np.floor(q)
            np.minimum(low, float(self._upper[a]), out=low)
            q -= low
            cells.append(low.astype(np.int64))
            fractions.append(q.astype(np.float32))
        return cells, fractions

    def shares_axes(self, other: GridStack) -> bool:
        """Whether this stack's axes are the leading axes of ``other`` (so its `locate` can be reused)."""
        nd = self.ndim
        return (nd <= other.ndim and bool((self.shape == other.shape[:nd]).all())
                and bool((self.inv_res == other.inv_res[:nd]).all()))

    def interpolate(self, cells: Sequence[NDArray[np.int64]], fractions: Sequence[NDArray[np.float32]]
                    ) -> NDArray[np.float32]:
        """``(N, width)`` values (channels, then padding) from `locate` output of this stack or of
        one it `shares_axes` with (the leading axes are used)."""
        nd, w = self.ndim, self._width
        base = cells[0] * self._strides[0]
        for k in range(1, nd):
            base += cells[k] * self._strides[k]
        # The cells are clamped to the lattice, so every index is valid: the gathers skip the bounds
        # check (mode="wrap").
        corners = [self._wide.take(base + off, mode="wrap").view(np.float32) for off in self._offsets]
        # Corner order is binary in (x, y[, z]) with the last axis fastest: lerp it away first. The
        # gathered arrays are fresh copies, so the lerps work in place; each fraction is repeated
        # per channel so every step is one flat float32 loop.
        for k in range(nd - 1, -1, -1):
            tk = fractions[k] if w == 1 else fractions[k].repeat(w)
            nxt = []
            for a, b in zip(corners[0::2], corners[1::2], strict=True):
                b -= a
                b *= tk
                b += a
                nxt.append(b)
            corners = nxt
        return corners[0].reshape(-1, w)


def _interleave(volumes: Sequence[NDArray[np.floating]], planes: Sequence[NDArray[np.floating]], *,
                width: int, depth: int) -> NDArray[np.float32]:
    """``(nodes, width)`` float32: the ``volumes`` in the first channels, the ``planes`` (one value
    per column of ``depth`` nodes) after them, zero padding last.

    Built block by block on the map threads (`grids.for_each_tile`), each block's rows filled one
    channel after the other while they are in the cache: the whole-array alternative wrote every
    row once per channel (≈ 7 s at 10 km, issue 20) and spread a 2-D map along z through a full-size
    temporary. A source memory-mapped read-only (a cached map set) has its pages dropped from the
    process once its block is copied: they stay in the page cache, and a later read maps them again,
    so the stack does not hold the maps resident a second time.
    """
    # read-only views, so that one compiled `fill_channel` serves cached, scattered and built maps
    sources = [read_only(np.ascontiguousarray(v, dtype=np.float32).reshape(-1)) for v in volumes]
    spread = [read_only(np.ascontiguousarray(p, dtype=np.float32).reshape(-1)) for p in planes]
    columns = sources[0].size // depth
    inter = np.empty((columns * depth, width), dtype=np.float32)
    pad = len(sources) + len(spread)
    release = [_page_release(a) for a in sources + spread]
    compiled = kernels.ENABLED

    block = max(1, _BUILD_NODES // depth)

    def fill(tile: slice) -> None:
        lo, hi = int(tile.start), int(tile.stop)
        for b0 in range(lo, hi, block):
            b1 = min(hi, b0 + block)
            n0, n1 = b0 * depth, b1 * depth
            for k, a in enumerate(sources):
                if compiled:
                    kernels.fill_channel(a, 1, inter, k, n0, n1)
                else:
                    inter[n0:n1, k] = a[n0:n1]
            for k, a in enumerate(spread, start=len(sources)):
                if compiled:
                    kernels.fill_channel(a, depth, inter, k, b0, b1)
                else:
                    inter[n0:n1, k] = np.repeat(a[b0:b1], depth)
            if pad < width:
                inter[n0:n1, pad:] = 0.0
        # the pages of a tile at once: each release is a system call and a TLB flush on both cores
        n0, n1 = lo * depth, hi * depth
        for k, done in enumerate(release):
            if done is not None and k < len(sources):
                done(n0, n1)
            elif done is not None:
                done(lo, hi)

    for_each_tile(fill, columns, width=max(1, _BUILD_TILE // depth))
    return inter


def _page_release(a: NDArray[np.float32]) -> Callable[[int, int], None] | None:
    """For a flat array memory-mapped read-only from a file (``np.load(..., mmap_mode="r")``): a
    function that drops the pages of ``a[lo:hi]`` from the process (``MADV_DONTNEED``; the file's
    pages stay in the page cache, a later read faults them back in). ``None`` for any other array,
    where dropping pages would lose data (private or anonymous memory)."""
    if not hasattr(mmap.mmap, "madvise") or not hasattr(mmap, "MADV_DONTNEED"):
        return None
    owner: Any = a
    while isinstance(owner, np.ndarray):
        owner = owner.base
    if (memmap_mode(a) != "r" or not isinstance(owner, mmap.mmap) or a.flags.writeable
            or not a.flags.c_contiguous):
        return None
    mapped: mmap.mmap = owner
    try:
        offset = int(a.ctypes.data) - int(np.frombuffer(mapped, dtype=np.uint8).ctypes.data)
    except (ValueError, BufferError):   # a closed or empty mapping
        return None
    size, item, page = len(mapped), a.itemsize, mmap.PAGESIZE
    if offset < 0 or offset + a.nbytes > size:
        return None

    def release(lo: int, hi: int) -> None:
        # whole pages from the one holding a[lo] to the one before a[hi]'s: a page shared with the
        # next block goes with that block (or, at the end, with this one)
        start = (offset + lo * item) // page * page
        stop = size if hi >= a.size else (offset + hi * item) // page * page
        if stop > start:
            try:
                mapped.madvise(mmap.MADV_DONTNEED, start, stop - start)
            except (OSError, ValueError):   # only a memory saving: a refusal changes no value
                pass
    return release


def segment_lengths(points: NDArray[np.floating]) -> NDArray[np.float64]:
    """``(P, K, 3)`` sampled paths → ``(P, K − 1)`` Euclidean segment lengths |π_i − π_{i−1}|."""
    pts = np.asarray(points, dtype=np.float64)
    return segment_parts([pts[..., a] for a in range(3)])[0]


def segment_parts(axes: Sequence[NDArray[np.floating]]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Segment lengths, horizontal segment lengths and height steps ``(P, K − 1)`` each of paths given
    as their x, y, z ``(P, K)``.

    The lengths are √((Δx² + Δy²) + Δz²) and √(Δx² + Δy²), in that order of summation everywhere
    (the evaluator, `segment_lengths`, `path_components`), so they agree to the bit.
    """
    dx, dy, dz = (np.diff(np.asarray(a, dtype=np.float64), axis=-1) for a in axes)
    dx *= dx
    dy *= dy
    dx += dy                                           # Δx² + Δy²
    seg = np.square(dz)
    seg += dx
    np.sqrt(seg, out=seg)
    return seg, np.sqrt(dx, out=dx), dz


def components_from_parts(seg: NDArray[np.float64], horizontal: NDArray[np.float64],
                          dz: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """`path_components` from `segment_parts` output (``dz`` is left unchanged)."""
    climb = np.maximum(dz, 0.0)
    fall = np.minimum(dz, 0.0)                         # Σ max(−dz, 0) = −Σ min(dz, 0), exactly
    return {"length": seg.sum(axis=-1), "horizontal": horizontal.sum(axis=-1),
            "climb": climb.sum(axis=-1), "descent": 0.0 - fall.sum(axis=-1)}   # 0.0 − : no −0.0


def path_components(points: NDArray[np.floating]) -> dict[str, NDArray[np.float64]]:
    """Lengths of a population of sampled paths ``(P, K, 3)``, metres, each ``(P,)``.

    Returns
    -------
    dict
        ``length`` (3-D), ``horizontal`` (|Π_xy|), ``climb`` (|Π_z↑|), ``descent`` (|Π_z↓|).
    """
    pts = np.asarray(points, dtype=np.float64)
    return components_from_parts(*segment_parts([pts[..., a] for a in range(3)]))


@dataclass
class PathBatch:
    """A population of sampled paths and what the terms read from it (computed once, on demand).

    Parameters
    ----------
    control
        ``(P, n, 3)`` control points, metres.
    free
        Indices of the free inner control points (the decision variables).
    points
        ``(P, K, 3)`` samples equidistant in arc length, metres.
    maps
        The map set.
    settings
        The run's settings.
    grid_stack, surface_stack
        Samplers of the grid-objective maps (the obstacle map may ride along as a planar channel) and
        of (height, obstacle).
    """

    control: NDArray[np.float64]
    free: NDArray[np.int64]
    points: NDArray[np.float64]
    maps: MapSet
    settings: Settings
    grid_stack: GridStack | None
    surface_stack: GridStack
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def min_flight_height(self) -> float:
        return float(self.maps.min_flight_height)

    def cached(self, key: str, compute: Callable[[], Any]) -> Any:
        """``compute()`` once per batch under ``key`` (for quantities several terms share)."""
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    @property
    def axes(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """x, y, z of every sample, ``(P, K)`` each and contiguous (the evaluator hands its own in)."""
        return self.cached("axes", lambda: tuple(np.ascontiguousarray(self.points[..., a], dtype=np.float64)
                                                 for a in range(3)))

    @property
    def segments(self) -> NDArray[np.float64]:
        """``(P, K − 1)`` segment lengths |π_i − π_{i−1}|, metres."""
        return self.cached("seg", lambda: segment_lengths(self.points))

    @property
    def components(self) -> dict[str, NDArray[np.float64]]:
        """Path length, horizontal length, summed climb and descent, metres, each ``(P,)``."""
        return self.cached("components", lambda: path_components(self.points))

    def grid_values(self, name: str) -> NDArray[np.float32]:
        """``(P, K)`` values of the 3-D grid map ``name`` at every sample (all grid maps read at once)."""
        stack = self.grid_stack
        if stack is None:
            raise DataError("no grid-objective maps were stacked for this evaluator")
        if name not in stack.names or name in stack.planar:
            raise DataError(f"map {name!r} is not among the evaluator's grid maps")
        self._read_maps()
        return self._cache["grid"][stack.names.index(name)]

    @property
    def surface(self) -> tuple[NDArray[np.floating], NDArray[np.float32]]:
        """Height map (m) and obstacle map (cells) at every sample, each ``(P, K)``.

        The height map is read at the nearest node (``settings.height_sampling="nearest"``): its
        nodes hold the tallest roof touching their cell, so a sample inside a footprint is tested
        against that roof's full height, and a sample in the street only against a roof that
        touches its own cell (bilinear reading lowers a roof within one cell of its wall and
        raises the street beside it). The obstacle map, which only steers unsafe samples sideways,
        stays bilinear.
        """
        self._read_maps()
        return self._cache["surface"]

    def path_sums(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Compiled per-path sums (`kernels.path_sums`): eq. 3's line integral of every grid map
        ``(C, P)`` in `GridStack` order, and the g2 and g3 sums ``(P,)`` each."""
        def compute() -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
            self._read_maps()
            grid = self._cache["grid"]
            height, obstacle = self._cache["surface"]
            p = self.points.shape[0]
            out = (np.empty((grid.shape[0], p)), np.empty(p), np.empty(p))
            kernels.path_sums(grid, self.segments, self.axes[2], height, obstacle, *out)
            return out
        return self.cached("path_sums", compute)

    def _read_maps(self) -> None:
        """One pass over the samples, block by block: grid values ``(C, P, K)`` and the surface."""
        if "surface" in self._cache:
            return
        p, k = self.points.shape[:2]
        n = p * k
        axes = [a.reshape(n) for a in self.axes]
        grid, surface = self.grid_stack, self.surface_stack
        nearest = self.settings.height_sampling == "nearest"
        n_grid = 0 if grid is None else len(grid.names) - len(grid.planar)
        in_grid = grid is not None and "obstacle" in grid.planar and surface.shares_axes(grid)
        separate = not (in_grid and nearest)            # read (height, obstacle) from the surface stack
        values = np.empty((n_grid, n), dtype=np.float32)
        height = np.empty(n, dtype=self.maps.height.data.dtype if nearest else np.float32)
        obstacle = np.empty(n, dtype=np.float32)
        h_data = read_only(np.asarray(self.maps.height.data).reshape(-1))
        ny = int(self.maps.height.data.shape[1])
        # the compiled pass covers the evaluator's stack: three grid maps and the obstacle map in channel 3
        compiled = (kernels.ENABLED and grid is not None and not separate and grid.ndim == 3 and grid._width == 4
                    and n_grid == 3 and grid.names.index("obstacle") == 3)
        if compiled and grid is not None:
            # one pass: each sample's cell and weights once, then every channel and the height
            kernels.read_maps(axes[0], axes[1], axes[2], grid._data, grid.shape, grid.inv_res, h_data, values, obstacle, height)
        else:   # numpy, block by block: the reference, and every stack the compiled pass does not cover
            for lo in range(0, n, _BLOCK):
                hi = min(n, lo + _BLOCK)
                coords = [a[lo:hi] for a in axes]
                if grid is not None:
                    cells, fractions = grid.locate(coords)
                    v = grid.interpolate(cells, fractions)
                    for c in range(n_grid):
                        values[c, lo:hi] = v[:, c]
                    if in_grid and not separate:
                        obstacle[lo:hi] = v[:, grid.names.index("obstacle")]
                if separate:
                    if grid is None or not surface.shares_axes(grid):
                        cells, fractions = surface.locate(coords)
                    s = surface.interpolate(cells, fractions)
                    height[lo:hi] = s[:, 0]
                    obstacle[lo:hi] = s[:, 1]
                if nearest:
                    nx = cells[0] + (fractions[0] >= 0.5)
                    nx *= ny
                    nx += cells[1] + (fractions[1] >= 0.5)
                    height[lo:hi] = h_data.take(nx, mode="wrap")   # a node of the lattice
        self._cache["grid"] = values.reshape(n_grid, p, k)
        self._cache["surface"] = (height.reshape(p, k), obstacle.reshape(p, k))
