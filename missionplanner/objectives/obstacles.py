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
    """F_H of eq. 10 from local footprints (polygons or points) and their heights (m).

    Examples
    --------
    A 25 m block and a 60 m mast (a point buffered to a disc) on a 4 m grid; every touched node gets the
    height:

    >>> from shapely.geometry import Point, box
    >>> from missionplanner.grids import GridSpec
    >>> spec = GridSpec.from_size(size=(40.0, 20.0, 10.0), resolution=(4.0, 4.0, 10.0))
    >>> F_H = height_map([box(8, 4, 20, 12), Point(32, 16).buffer(2)], [25.0, 60.0], spec)
    >>> F_H.data.shape, float(F_H.data.max()), int((F_H.data == 25.0).sum())
    ((11, 6), 60.0, 12)
    """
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

    Examples
    --------
    Inside a five-cell building the value is the distance to the nearest free cell:

    >>> import numpy as np
    >>> from missionplanner.grids import GridSpec
    >>> spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(7, 1, 1))
    >>> obstacle_map(np.array([[0], [1], [1], [1], [1], [1], [0]], dtype=bool), spec).data[:, 0].tolist()
    [0.0, 1.0, 2.0, 3.0, 2.0, 1.0, 0.0]
    """
    b = np.asarray(buildings, dtype=bool)
    if b.all():
        raise DataError("obstacle map: the whole box is covered by buildings, there is no free cell")
    return GridMap(name="obstacle", spec=spec, data=distance_map(~b),
                   metadata={"unit": "cells", "source": "paper III-D2, eq. 11"})
