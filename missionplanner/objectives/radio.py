"""The radio disturbance map of III-C4 (eq. 7).

Each tower at x_R disturbs D(x) = D0 / (μ r + 1)² at distance r = |x_R − x| (D0 = −100 is the best
value, at the tower); the map is the minimum over all towers, then positive-shifted (F̃). Towers outside
the box count. All towers stand at the same antenna height z_R (paper Table 1: 80 m).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import DataError
from missionplanner.grids import GridMap, GridSpec, positive_shift
from missionplanner.settings import DEFAULT, Settings


def disturbance(r: NDArray[np.floating], *, settings: Settings = DEFAULT) -> NDArray[np.float64]:
    """Eq. 7: D0 / (μ r + 1)² at distances ``r`` (m)."""
    return settings.radio_d0 / (settings.radio_mu * np.asarray(r, dtype=np.float64) + 1.0) ** 2


def radio_raw(towers: NDArray[np.floating], spec: GridSpec, *, settings: Settings = DEFAULT,
              chunk: int = 64) -> NDArray[np.float32]:
    """Min over towers of eq. 7 at every node, before the shift.

    D is monotone in r, so the minimum over towers is D at the nearest tower (farthest when D0 > 0):
    the running minimum of the squared horizontal distance is taken over chunks of towers (one 2-D
    array per chunk), then each layer adds its vertical offset. Towers with different heights are
    grouped by height.

    Parameters
    ----------
    towers
        (n, 3) local x, y, z of the antennas, metres.
    """
    t = np.asarray(towers, dtype=np.float64).reshape(-1, 3)
    if len(t) == 0:
        raise DataError("radio map: no radio towers; give --towers FILE.csv (OpenCelliD)")
    nearest = settings.radio_d0 <= 0
    x = spec.axis(0).astype(np.float32)
    y = spec.axis(1).astype(np.float32)
    z = spec.axis(2)
    best = None
    for height in np.unique(t[:, 2]):
        group = t[t[:, 2] == height]
        acc = np.full((len(x), len(y)), np.inf if nearest else -np.inf, dtype=np.float32)
        for k in range(0, len(group), chunk):
            g = group[k:k + chunk].astype(np.float32)
            dx2 = (x[None, :] - g[:, 0:1]) ** 2                      # (c, nx)
            dy2 = (y[None, :] - g[:, 1:2]) ** 2                      # (c, ny)
            d2 = dx2[:, :, None] + dy2[:, None, :]                   # (c, nx, ny)
            acc = np.minimum(acc, d2.min(axis=0)) if nearest else np.maximum(acc, d2.max(axis=0))
        dz2 = ((z - height) ** 2).astype(np.float32)
        r = np.sqrt(acc[:, :, None] + dz2[None, None, :])
        d = (settings.radio_d0 / (settings.radio_mu * r + 1.0) ** 2).astype(np.float32)
        best = d if best is None else np.minimum(best, d)
    assert best is not None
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
    shift = abs(min(0.0, float(raw.min()) - 1.0))
    return GridMap(name="radio", spec=spec, data=positive_shift(raw),
                   metadata={"unit": "disturbance (shifted)", "source": "paper III-C4, eq. 7", "shift": shift,
                             "raw_min": float(raw.min()), "raw_max": float(raw.max()), "towers": int(len(towers))})
