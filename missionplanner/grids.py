"""Grid maps over the planning box and the operators of the paper (eq. 4, the shift of III-C, the
layer-wise maximum filter of III-C1), plus vectorised trilinear sampling.

Convention: node k of an axis sits at ``k * resolution`` (edges included), arrays are indexed
``[x, y, z]`` (or ``[x, y]`` for 2-D maps), data are float32, sampling clamps to the box.

>>> import numpy as np
>>> spec = GridSpec(resolution=(1.0, 1.0, 1.0), shape=(2, 2, 2))
>>> m = GridMap(name="ramp", spec=spec, data=np.arange(8, dtype=np.float32).reshape(2, 2, 2))
>>> float(m.sample(np.array([[0.5, 0.5, 0.5]]))[0])
3.5
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage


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
        shape = tuple(int(np.floor(s / r + 1e-9)) + 1 for s, r in zip(size, resolution, strict=True))
        return cls(resolution=tuple(float(r) for r in resolution), shape=shape)  # type: ignore[arg-type]

    @property
    def extent(self) -> tuple[float, float, float]:
        """Coordinates of the last node on each axis, metres."""
        return tuple((n - 1) * r for n, r in zip(self.shape, self.resolution, strict=True))  # type: ignore[return-value]

    def axis(self, i: int) -> NDArray[np.float64]:
        """Node coordinates along axis ``i`` (0 = x, 1 = y, 2 = z), metres."""
        return np.arange(self.shape[i]) * self.resolution[i]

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
    return ndimage.distance_transform_edt(~mask).astype(np.float32)


def positive_shift(values: NDArray[np.floating]) -> NDArray[np.float32]:
    """F̃ = F + |min(0, min(F) − 1)| of III-C: leaves maps whose minimum is ≥ 1 as they are and lifts
    any other so that its minimum becomes 1."""
    v = np.asarray(values, dtype=np.float64)
    return (v + abs(min(0.0, float(v.min()) - 1.0))).astype(np.float32)


def layer_max_filter(base: NDArray[np.floating], n_layers: int) -> NDArray[np.float32]:
    """Stack ``n_layers`` layers: layer 0 is ``base``, layer k is the 3×3 maximum filter of layer k−1
    (III-C1: risk grows with altitude)."""
    if n_layers < 1:
        raise ValueError(f"need at least one layer, got {n_layers}")
    layers = np.empty(base.shape + (n_layers,), dtype=np.float32)
    layers[..., 0] = base
    for k in range(1, n_layers):
        layers[..., k] = ndimage.maximum_filter(layers[..., k - 1], size=3, mode="nearest")
    return layers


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
