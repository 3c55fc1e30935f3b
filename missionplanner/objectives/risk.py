"""The static risk map of III-C1.

Low risk lies over (non-sensitive) buildings and water: the 2-D layer is the distance map δ (eq. 4, in
cells) of the building mask, water is set to a low value, and sensitive buildings (education,
hospitals, military, railway buildings, places of worship) to a high value (default: the layer's
maximum, our reading of the paper's Fig. 3). Risk grows with altitude: layer k of the 3-D map is the
3 × 3 maximum filter of layer k − 1. The map is positive-shifted (F̃) for eq. 3.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import DataError
from missionplanner.grids import GridMap, GridSpec, distance_map, layer_max_filter, positive_shift
from missionplanner.settings import DEFAULT, Settings


def risk_layer(buildings: NDArray[np.bool_], *, sensitive: NDArray[np.bool_] | None = None,
               water: NDArray[np.bool_] | None = None, settings: Settings = DEFAULT) -> NDArray[np.float32]:
    """The 2-D risk layer F_R^2D, cells: δ of the (non-sensitive) building mask, water set to
    ``settings.risk_low_value``, sensitive buildings to ``settings.risk_sensitive_value`` (``None``: the
    layer's maximum).

    Raises
    ------
    DataError
        No non-sensitive building in the box, so δ has nothing to measure to.
    """
    b = np.asarray(buildings, dtype=bool)
    if not b.any():
        raise DataError("risk map: no (non-sensitive) building in the box, so the distance map of "
                        "III-C1 is undefined; choose a box with buildings")
    layer = distance_map(b)
    high = float(layer.max()) if settings.risk_sensitive_value is None else float(settings.risk_sensitive_value)
    if water is not None:
        layer[np.asarray(water, dtype=bool)] = settings.risk_low_value
    if sensitive is not None:
        layer[np.asarray(sensitive, dtype=bool)] = high
    return layer


def risk_map(layer: NDArray[np.floating], spec: GridSpec) -> GridMap:
    """The 3-D risk map F̃_R: the layer stacked upward with the 3 × 3 maximum filter, then shifted.

    Examples
    --------
    Two houses at the ends of a row of six cells and a school next to the first:

    >>> import numpy as np
    >>> from missionplanner.grids import GridSpec
    >>> spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(6, 1, 2))
    >>> houses = np.array([[1], [0], [0], [0], [0], [1]], dtype=bool)
    >>> school = np.array([[0], [1], [0], [0], [0], [0]], dtype=bool)
    >>> layer = risk_layer(houses, sensitive=school)
    >>> layer[:, 0].tolist()               # δ to the nearest house; the school at the layer's maximum
    [0.0, 2.0, 2.0, 2.0, 1.0, 0.0]
    >>> risk_map(layer, spec).data[:, 0, :].T.tolist()   # shifted by +1; the layer above is the 3×3 maximum
    [[1.0, 3.0, 3.0, 3.0, 2.0, 1.0], [3.0, 3.0, 3.0, 3.0, 3.0, 2.0]]
    """
    raw = layer_max_filter(layer, spec.shape[2])
    lo, hi = float(raw.min()), float(raw.max())
    shift = abs(min(0.0, lo - 1.0))
    return GridMap(name="risk", spec=spec, data=positive_shift(raw, out=raw),
                   metadata={"unit": "cells (shifted)", "source": "paper III-C1", "shift": shift,
                             "raw_min": lo, "raw_max": hi})
