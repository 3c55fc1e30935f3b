"""Grid-based objectives: the trapezoidal line integral of eq. 3 over maps sampled trilinearly.

``f(Π) = Σ_i (F(π_{i-1}) + F(π_i)) / 2 · |π_i − π_{i-1}|``, computed for a population at once as
one weighted sum (each sample's weight is half of its two neighbouring segment lengths).

The maps are read at the samples by `missionplanner.objectives.batch.GridStack` (all maps of one
lattice in one pass; re-exported here with `segment_lengths`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from . import kernels
from .batch import GridStack, PathBatch, segment_lengths

__all__ = ["GridStack", "grid_objective", "line_integral", "segment_lengths", "trapezoid_weights"]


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
    return _weighted_sum(values, trapezoid_weights(seg))


def _weighted_sum(values: NDArray[np.floating], w: NDArray[np.float64]) -> NDArray[np.float64]:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 2:
        return np.einsum("pk,pk->p", v, w)
    return np.einsum("pkc,pk->pc", v, w)


def grid_objective(map_name: str) -> Callable[[PathBatch], NDArray[np.float64]]:
    """The eq. 3 objective over ``MapSet.objectives[map_name]`` (one registry row per map)."""

    def evaluate(batch: PathBatch) -> NDArray[np.float64]:
        if kernels.ENABLED and batch.grid_stack is not None and map_name in batch.grid_stack.names:
            # one compiled pass sums every grid map (and the collision terms) of the batch
            return batch.path_sums()[0][batch.grid_stack.names.index(map_name)]
        # the trapezoid weights are shared by every grid objective of the batch
        w = batch.cached("trapezoid_weights", lambda: trapezoid_weights(batch.segments))
        return _weighted_sum(batch.grid_values(map_name), w)

    evaluate.__name__ = f"{map_name}_line_integral"
    evaluate.__doc__ = f"Trapezoidal line integral (eq. 3) of the shifted {map_name!r} map along each path."
    return evaluate
