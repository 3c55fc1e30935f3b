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
    from .batch import PathBatch


def shortfall(z: NDArray[np.floating], min_height: float) -> NDArray[np.float64]:
    """Summed shortfall below ``min_height`` along the last axis: ``(P, m)`` → ``(P,)`` metres.

    Examples
    --------
    The first path's middle points sit 10 m and 5 m below a 50 m minimum; the second is feasible:

    >>> import numpy as np
    >>> z = np.array([[60.0, 40.0, 45.0], [50.0, 80.0, 55.0]])   # two paths, three free control points each
    >>> shortfall(z, 50.0).tolist()
    [15.0, 0.0]
    """
    return np.clip(min_height - np.asarray(z, dtype=np.float64), 0.0, None).sum(axis=-1)


def min_height(batch: PathBatch) -> NDArray[np.float64]:
    """g1 violation of a batch (eq. 9), metres."""
    return shortfall(batch.control[:, batch.free, 2], batch.min_flight_height)
