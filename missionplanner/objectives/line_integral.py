"""Grid-based objectives: the trapezoidal line integral of eq. 3 over maps sampled trilinearly.

``f(Π) = Σ_i (F(π_{i-1}) + F(π_i)) / 2 · |π_i − π_{i-1}|``, computed for a population at once as
one weighted sum (each sample's weight is half of its two neighbouring segment lengths).

`GridStack` samples several maps that share one lattice in a single pass: the maps are
interleaved node by node and each node's channels are read as one wide element, so a population
of 100 paths × 2000 samples costs 8 gathers (4 for 2-D maps), not 8 per map.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..grids import GridMap

if TYPE_CHECKING:
    from ..evaluation import PathBatch


class GridStack:
    """Maps on one lattice (all 3-D or all 2-D), interpolated together (tri-/bilinear, clamped).

    Parameters
    ----------
    maps
        The maps; they must share ``spec`` and dimensionality. Their values are copied once into
        an interleaved float32 array (padded to 1, 2 or 4 channels so a node is one 4-, 8- or
        16-byte element).
    """

    def __init__(self, maps: Sequence[GridMap]) -> None:
        if not maps:
            raise InputError("GridStack needs at least one map")
        spec, nd = maps[0].spec, maps[0].ndim
        for m in maps:
            if m.ndim != nd or m.data.shape != maps[0].data.shape or m.spec.resolution != spec.resolution:
                raise InputError(f"map {m.name!r} does not share the lattice of {maps[0].name!r}")
        self.names = tuple(m.name for m in maps)
        self.ndim = nd
        self.shape = np.array(maps[0].data.shape, dtype=np.int64)
        self.inv_res = 1.0 / np.array(spec.resolution[:nd], dtype=np.float64)
        c = len(maps)
        width = 1 if c == 1 else 2 if c == 2 else 4 if c <= 4 else c
        inter = np.zeros((int(np.prod(self.shape)), width), dtype=np.float32)
        for k, m in enumerate(maps):
            inter[:, k] = m.data.reshape(-1)
        self._channels = c
        self._width = width
        self._data = inter
        wide = {1: np.float32, 2: np.float64, 4: np.complex128}.get(width, np.dtype((np.void, 4 * width)))
        self._wide = inter.view(wide).reshape(-1)
        strides = np.array([int(np.prod(self.shape[k + 1:])) for k in range(nd)], dtype=np.int64)
        self._strides = strides
        # An axis with a single node has no upper neighbour: its corner offset is 0.
        step = np.where(self.shape > 1, strides, 0)
        self._offsets = np.array([sum(step[k] for k in range(nd) if corner >> (nd - 1 - k) & 1)
                                  for corner in range(1 << nd)], dtype=np.int64)
        self._upper = np.maximum(self.shape - 2, 0)

    @property
    def nbytes(self) -> int:
        return int(self._data.nbytes)

    def sample(self, points: NDArray[np.floating]) -> NDArray[np.float32]:
        """Values of every map at ``points[..., :ndim]`` metres, shape ``points.shape[:-1] + (C,)``.

        Points outside the box are clamped to its edge, as `GridMap.sample` does.
        """
        pts = np.asarray(points)
        i0, t = self.locate(pts)
        return self.sample_located(i0, t).reshape(pts.shape[:-1] + (self._channels,))

    def locate(self, points: NDArray[np.floating]) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
        """Lower cell corner ``(N, ndim)`` and fractions ``(N, ndim)`` of flattened points (clamped)."""
        pts = np.asarray(points)
        q = pts.reshape(-1, pts.shape[-1])[:, :self.ndim] * self.inv_res
        np.clip(q, 0.0, self.shape - 1.0, out=q)
        i0 = q.astype(np.int64)                      # q ≥ 0, so truncation is floor
        np.minimum(i0, self._upper, out=i0)
        return i0, (q - i0).astype(np.float32)

    def shares_axes(self, other: GridStack) -> bool:
        """Whether this stack's axes are the leading axes of ``other`` (so its `locate` can be reused)."""
        nd = self.ndim
        return (nd <= other.ndim and bool((self.shape == other.shape[:nd]).all())
                and bool((self.inv_res == other.inv_res[:nd]).all()))

    def sample_located(self, i0: NDArray[np.int64], t: NDArray[np.float32]) -> NDArray[np.float32]:
        """``(N, C)`` values from `locate` output (of this stack, or of one it `shares_axes` with:
        the leading columns are used)."""
        nd = self.ndim
        base = i0[:, 0] * self._strides[0]
        for k in range(1, nd):
            base += i0[:, k] * self._strides[k]
        corners = [self._gather(base + off) for off in self._offsets]
        # Corner order is binary in (x, y[, z]) with the last axis fastest: lerp it away first.
        # The gathered arrays are fresh copies, so the lerps work in place.
        for k in range(nd - 1, -1, -1):
            tk = t[:, k:k + 1]
            nxt = []
            for a, b in zip(corners[0::2], corners[1::2], strict=True):
                b -= a
                b *= tk
                b += a
                nxt.append(b)
            corners = nxt
        out = corners[0]
        if self._width != self._channels:
            out = out[:, :self._channels]
        return out

    def _gather(self, idx: NDArray[np.int64]) -> NDArray[np.float32]:
        return np.take(self._wide, idx).view(np.float32).reshape(-1, self._width)


def segment_lengths(points: NDArray[np.floating]) -> NDArray[np.float64]:
    """``(P, K, 3)`` sampled paths → ``(P, K − 1)`` Euclidean segment lengths |π_i − π_{i−1}|."""
    d = np.diff(np.asarray(points, dtype=np.float64), axis=1)
    return np.sqrt(np.einsum("pkc,pkc->pk", d, d))


def trapezoid_weights(seg: NDArray[np.floating]) -> NDArray[np.float64]:
    """Weight of each sample in eq. 3: half of each adjacent segment, ``(P, K − 1)`` → ``(P, K)``."""
    s = np.asarray(seg, dtype=np.float64)
    w = np.zeros((s.shape[0], s.shape[1] + 1))
    w[:, :-1] += s
    w[:, 1:] += s
    w *= 0.5
    return w


def line_integral(values: NDArray[np.floating], seg: NDArray[np.floating]) -> NDArray[np.float64]:
    """Eq. 3 for a population: ``values`` ``(P, K)`` or ``(P, K, C)`` at the samples, ``seg`` the
    ``(P, K − 1)`` segment lengths; returns ``(P,)`` or ``(P, C)``, accumulated in float64.

    Examples
    --------
    A map of ones integrates to the path's length:

    >>> import numpy as np
    >>> from missionplanner.grids import GridMap, GridSpec
    >>> spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(3, 3, 3))
    >>> stack = GridStack([GridMap(name="one", spec=spec, data=np.ones((3, 3, 3)))])
    >>> path = np.array([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]])
    >>> float(line_integral(stack.sample(path)[..., 0], segment_lengths(path))[0])
    2.0
    """
    v = np.asarray(values, dtype=np.float64)
    w = trapezoid_weights(seg)
    if v.ndim == 2:
        return np.einsum("pk,pk->p", v, w)
    return np.einsum("pkc,pk->pc", v, w)


def grid_objective(map_name: str) -> Callable[[PathBatch], NDArray[np.float64]]:
    """The eq. 3 objective over ``MapSet.objectives[map_name]`` (one registry row per map)."""

    def evaluate(batch: PathBatch) -> NDArray[np.float64]:
        return batch.grid_integral(map_name)

    evaluate.__name__ = f"{map_name}_line_integral"
    evaluate.__doc__ = f"Trapezoidal line integral (eq. 3) of the shifted {map_name!r} map along each path."
    return evaluate
