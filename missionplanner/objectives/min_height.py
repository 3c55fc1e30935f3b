"""Constraint g1, eq. 9: inner control points stay at or above the minimum flight height.

The violation is the summed shortfall ``Σ_i max(0, z_f,min − z_i)`` over the free inner control
points, metres (0 when satisfied). Locked take-off/landing points sit at z_f,min by construction,
and the convex hull property keeps the curve above z_f,min wherever its control points are.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ..evaluation import PathBatch


def shortfall(z: NDArray[np.floating], min_height: float) -> NDArray[np.float64]:
    """Summed shortfall below ``min_height`` along the last axis: ``(P, m)`` → ``(P,)`` metres."""
    return np.clip(min_height - np.asarray(z, dtype=np.float64), 0.0, None).sum(axis=-1)


def min_height(batch: PathBatch) -> NDArray[np.float64]:
    """g1 violation of a batch (eq. 9), metres."""
    return shortfall(batch.control[:, batch.free, 2], batch.min_flight_height)
