"""The static noise map of III-C3 (eq. 6).

Drone noise is masked by traffic noise, so paths should lead over streets: the 2-D layer is the
distance map δ (eq. 4, cells) of the street mask; water and industrial land get a minimum value, parks
and residential land a maximum value (default: the layer's maximum). Street cells keep their zero
(our reading of the paper's Fig. 4, where streets stay low inside residential areas). The layer sits
at the minimum flight height; above it the inverse-square law of eq. 6 applies with
Δz = z − z_f,min, below it the layer is repeated. The map is positive-shifted (F̃) for eq. 3.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import DataError
from missionplanner.grids import GridMap, GridSpec, distance_map, for_each_tile, positive_shift
from missionplanner.settings import DEFAULT, Settings


def noise_layer(streets: NDArray[np.bool_], *, quiet: NDArray[np.bool_] | None = None,
                loud: NDArray[np.bool_] | None = None, settings: Settings = DEFAULT) -> NDArray[np.float32]:
    """The 2-D noise layer F_N^2D, cells.

    Parameters
    ----------
    streets
        Street mask (roads with motor traffic).
    quiet
        Water and industrial land: set to ``settings.noise_low_value``, also where ``loud`` overlaps.
    loud
        Parks and residential land: set to ``settings.noise_high_value`` (``None``: the layer's maximum).

    Raises
    ------
    DataError
        No street in the box.
    """
    s = np.asarray(streets, dtype=bool)
    if not s.any():
        raise DataError("noise map: no street in the box, so the distance map of III-C3 is undefined; "
                        "the data needs highway=* ways (see settings.noise_street_classes)")
    layer = distance_map(s)
    high = float(layer.max()) if settings.noise_high_value is None else float(settings.noise_high_value)
    # Where areas overlap, water and industrial land win (painted last): a river through a
    # residential polygon stays quiet (paper Fig. 4: water is low); OSM's residential multipolygons
    # often cover whole districts, rivers included.
    if loud is not None:
        layer[np.asarray(loud, dtype=bool) & ~s] = high
    if quiet is not None:
        layer[np.asarray(quiet, dtype=bool) & ~s] = settings.noise_low_value
    return layer


def noise_decay(z: NDArray[np.floating], *, min_flight_height: float,
                settings: Settings = DEFAULT) -> NDArray[np.float64]:
    """The factor of eq. 6 at heights ``z`` (m): 1 up to z_f,min, then 1 / (Δz + 1)², with Δz in units of
    ``settings.noise_decay_length`` (1 m: the paper as written)."""
    dz = (np.asarray(z, dtype=np.float64) - min_flight_height) / settings.noise_decay_length
    return np.where(dz <= 0, 1.0, 1.0 / (np.maximum(dz, 0.0) + 1.0) ** 2)


def noise_map(layer: NDArray[np.floating], spec: GridSpec, *, min_flight_height: float,
              settings: Settings = DEFAULT) -> GridMap:
    """The 3-D noise map F̃_N of eq. 6, positive-shifted.

    Examples
    --------
    The decay of eq. 6 above a 50 m minimum flight height, then the map of a street and three cells
    beside it:

    >>> import numpy as np
    >>> from missionplanner.grids import GridSpec
    >>> noise_decay(np.array([40.0, 50.0, 51.0, 60.0]), min_flight_height=50.0).round(4).tolist()
    [1.0, 1.0, 0.25, 0.0083]
    >>> spec = GridSpec(resolution=(4.0, 4.0, 10.0), shape=(4, 1, 8))
    >>> layer = noise_layer(np.array([[1], [0], [0], [0]], dtype=bool))   # a street in the first cell
    >>> layer[:, 0].tolist()
    [0.0, 1.0, 2.0, 3.0]
    >>> F_N = noise_map(layer, spec, min_flight_height=50.0)
    >>> [round(float(v), 3) for v in F_N.data[3, 0, [0, 5, 6]]]  # far from the street: 0 m, 50 m, 60 m
    [4.0, 4.0, 1.025]
    """
    f = noise_decay(spec.axis(2), min_flight_height=min_flight_height, settings=settings).astype(np.float32)
    base = np.asarray(layer, dtype=np.float32)
    raw = np.empty(base.shape + f.shape, dtype=np.float32)

    def tile(s: slice) -> None:
        # a product per node: slabs of x give the bits of the whole-grid product
        np.multiply(base[s, :, None], f[None, None, :], out=raw[s])

    for_each_tile(tile, base.shape[0])
    lo, hi = float(raw.min()), float(raw.max())
    shift = abs(min(0.0, lo - 1.0))
    return GridMap(name="noise", spec=spec, data=positive_shift(raw, out=raw),
                   metadata={"unit": "cells (shifted)", "source": "paper III-C3, eq. 6", "shift": shift,
                             "raw_min": lo, "raw_max": hi})
