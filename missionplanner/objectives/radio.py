"""The radio disturbance map of III-C4 (eq. 7).

Each tower at x_R disturbs D(x) = D0 / (μ r + 1)² at distance r = |x_R − x| (D0 = −100 is the best
value, at the tower); the map is the minimum over all towers, then positive-shifted (F̃). Towers outside
the box count. All towers stand at the same antenna height z_R (paper Table 1: 80 m).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import DataError
from missionplanner.grids import GridMap, GridSpec, for_each_tile, positive_shift
from missionplanner.settings import DEFAULT, Settings


def disturbance(r: NDArray[np.floating], *, settings: Settings = DEFAULT) -> NDArray[np.float64]:
    """Eq. 7: D0 / (μ r + 1)² at distances ``r`` (m)."""
    return settings.radio_d0 / (settings.radio_mu * np.asarray(r, dtype=np.float64) + 1.0) ** 2


def radio_raw(towers: NDArray[np.floating], spec: GridSpec, *, settings: Settings = DEFAULT,
              chunk: int = 64, workers: int | None = None) -> NDArray[np.float32]:
    """Min over towers of eq. 7 at every node, before the shift.

    D is monotone in r, so the minimum over towers is D at the nearest tower (farthest when D0 > 0):
    the running minimum of the squared horizontal distance is taken over chunks of towers, then each
    layer adds its vertical offset. Towers with different heights are grouped by height. The work runs
    in slabs of x (`missionplanner.grids.for_each_tile`), all in float32: every value is computed
    node by node, so the slabs give the same bits as one whole-grid pass.

    Parameters
    ----------
    towers
        (n, 3) local x, y, z of the antennas, metres.
    chunk
        Towers per step of the running minimum (bounds the ``(chunk, slab, ny)`` temporary).
    workers
        Threads (default `missionplanner.grids.map_workers`).
    """
    t = np.asarray(towers, dtype=np.float64).reshape(-1, 3)
    if len(t) == 0:
        raise DataError("radio map: no radio towers; give --towers FILE.csv (OpenCelliD)")
    nearest = settings.radio_d0 <= 0
    x = spec.axis(0).astype(np.float32)
    y = spec.axis(1).astype(np.float32)
    z = spec.axis(2)
    heights = np.unique(t[:, 2])
    groups = [t[t[:, 2] == h].astype(np.float32) for h in heights]
    dz2s = [((z - h) ** 2).astype(np.float32) for h in heights]
    best = np.empty(spec.shape, dtype=np.float32)

    def tile(s: slice) -> None:
        xs = x[s]
        for n, (group, dz2) in enumerate(zip(groups, dz2s, strict=True)):
            acc = np.full((len(xs), len(y)), np.inf if nearest else -np.inf, dtype=np.float32)
            for k in range(0, len(group), chunk):
                g = group[k:k + chunk]
                dx2 = (xs[None, :] - g[:, 0:1]) ** 2                     # (c, slab)
                dy2 = (y[None, :] - g[:, 1:2]) ** 2                      # (c, ny)
                d2 = dx2[:, :, None] + dy2[:, None, :]                   # (c, slab, ny)
                acc = np.minimum(acc, d2.min(axis=0)) if nearest else np.maximum(acc, d2.max(axis=0))
            r = np.sqrt(acc[:, :, None] + dz2[None, None, :])
            d = (settings.radio_d0 / (settings.radio_mu * r + 1.0) ** 2).astype(np.float32)
            best[s] = d if n == 0 else np.minimum(best[s], d)

    for_each_tile(tile, spec.shape[0], workers=workers)
    return best


def radio_map(towers: NDArray[np.floating], spec: GridSpec, *, settings: Settings = DEFAULT) -> GridMap:
    """The 3-D radio disturbance map F̃_D: eq. 7, min over towers, positive-shifted.

    Examples
    --------
    One tower at the south-west corner of a 400 m box: D0 = −100 at the antenna becomes 1 after the
    shift:

    >>> import numpy as np
    >>> from missionplanner.grids import GridSpec
    >>> spec = GridSpec.from_size(size=(400.0, 400.0, 100.0), resolution=(100.0, 100.0, 10.0))
    >>> tower = np.array([[0.0, 0.0, 80.0]])        # local x, y and antenna height, metres
    >>> F_D = radio_map(tower, spec)
    >>> F_D.data.shape, F_D.metadata["raw_min"], round(F_D.metadata["shift"], 1)
    ((5, 5, 11), -100.0, 101.0)
    >>> round(float(F_D.data[0, 0, 8]), 1), round(float(F_D.data[4, 4, 0]), 1)   # at the antenna, far corner
    (1.0, 98.8)
    """
    raw = radio_raw(towers, spec, settings=settings)
    lo, hi = float(raw.min()), float(raw.max())
    shift = abs(min(0.0, lo - 1.0))
    # shifted in place: the raw values are not kept, and a second whole-grid array is not needed
    return GridMap(name="radio", spec=spec, data=positive_shift(raw, out=raw),
                   metadata={"unit": "disturbance (shifted)", "source": "paper III-C4, eq. 7", "shift": shift,
                             "raw_min": lo, "raw_max": hi, "towers": int(len(towers))})
