"""The constraint maps of III-D2: the height map F_H (eq. 10) and the obstacle map F_O (eq. 11).

F_H holds, per cell, the top of the tallest building or tall obstacle touching it, metres above ground
(every touched cell, so a thin building is never lost). F_O = δ(inverted building mask), cells: inside
a footprint, the distance to the nearest free cell; 0 outside.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import DataError
from missionplanner.grids import GridMap, GridSpec, distance_map, rasterize_polygons


def height_map(footprints: Any, heights: Any, spec: GridSpec) -> GridMap:
    """F_H of eq. 10 from local footprints (polygons or points) and their heights (m)."""
    h = rasterize_polygons(footprints, spec, values=np.asarray(heights, dtype=np.float32), all_touched=True,
                           fill=0.0)
    return GridMap(name="height", spec=spec, data=np.maximum(h, 0.0),
                   metadata={"unit": "m", "source": "paper III-D2, eq. 10"})


def obstacle_map(buildings: NDArray[np.bool_], spec: GridSpec) -> GridMap:
    """F_O of eq. 11: δ of the inverted building mask, cells (0 outside buildings).

    Raises
    ------
    DataError
        The box is covered by buildings entirely: no free cell to drift to.
    """
    b = np.asarray(buildings, dtype=bool)
    if b.all():
        raise DataError("obstacle map: the whole box is covered by buildings, there is no free cell")
    return GridMap(name="obstacle", spec=spec, data=distance_map(~b),
                   metadata={"unit": "cells", "source": "paper III-D2, eq. 11"})
