"""Static obstacle constraints g2 (eq. 10) and g3 (eqs. 11–12) from two 2-D maps.

g2: a sample π_i is *unsafe* when it lies below the height map, π_i,z < F_H(π_i,x, π_i,y); the
violation is the summed depth ``Σ_i max(0, F_H − π_i,z)`` over all samples, metres. It pushes
unsafe samples up.

g3: the summed obstacle-map value ``Σ F_O(π×)`` over the unsafe samples, cells (F_O is the
distance to the nearest free cell, 0 outside buildings). It drifts unsafe samples sideways, out of
buildings. The height map is read at the nearest node (`PathBatch.surface`), the obstacle map bilinearly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from . import kernels

if TYPE_CHECKING:
    from .batch import PathBatch


def depth_below(z: NDArray[np.floating], height: NDArray[np.floating]) -> NDArray[np.float64]:
    """Per-sample depth below the height map, ``max(0, F_H − z)``, metres.

    Examples
    --------
    A sample 25 m and one 10 m below a 30 m roof; g2 of the path (`height_map`) is the sum:

    >>> import numpy as np
    >>> z = np.array([[5.0, 20.0, 40.0]])          # one path, three samples, metres above ground
    >>> roof = np.array([[30.0, 30.0, 30.0]])      # F_H under each sample
    >>> depth_below(z, roof).tolist(), float(depth_below(z, roof).sum())
    ([[25.0, 10.0, 0.0]], 35.0)
    """
    return np.clip(np.asarray(height, dtype=np.float64) - np.asarray(z, dtype=np.float64), 0.0, None)


def height_map(batch: PathBatch) -> NDArray[np.float64]:
    """g2 violation (eq. 10): summed depth of the samples below the height map, metres."""
    if kernels.ENABLED:
        return batch.path_sums()[1]
    height, _ = batch.surface
    return depth_below(batch.axes[2], height).sum(axis=1)


def obstacle_map(batch: PathBatch) -> NDArray[np.float64]:
    """g3 violation (eqs. 11–12): summed obstacle-map value at the unsafe samples, cells."""
    if kernels.ENABLED:
        return batch.path_sums()[2]
    height, obstacle = batch.surface
    unsafe = batch.axes[2] < height
    return np.where(unsafe, obstacle.astype(np.float64), 0.0).sum(axis=1)
