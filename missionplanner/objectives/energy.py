"""Energy objective, eq. 5: ``f_E = ½ m v_xy² + c_E (|Π_xy| + 10 |Π_z↑| + 15 |Π_z↓|)``.

|Π_xy| is the length of the path projected on the ground plane, |Π_z↑| and |Π_z↓| the summed
climb and descent (the factors 10 and 15 are settings ``climb_factor`` and ``descent_factor``).
The kinetic term ½ m v_xy² is the same for every path; it is kept so the values match the paper.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..settings import DEFAULT, Settings
from .batch import PathBatch, path_components

__all__ = ["energy", "energy_from_components", "flight_time", "joules_to_wh", "path_components", "path_energy"]

JOULES_PER_WH = 3600.0


def energy_from_components(horizontal: NDArray[np.floating], climb: NDArray[np.floating],
                           descent: NDArray[np.floating], *, settings: Settings = DEFAULT
                           ) -> NDArray[np.float64]:
    """Eq. 5 in joules from the three projected lengths (metres)."""
    s = settings
    kinetic = 0.5 * s.mass * s.cruise_speed ** 2
    return kinetic + s.energy_per_metre * (np.asarray(horizontal, dtype=np.float64)
                                           + s.climb_factor * np.asarray(climb, dtype=np.float64)
                                           + s.descent_factor * np.asarray(descent, dtype=np.float64))


def path_energy(points: NDArray[np.floating], *, settings: Settings = DEFAULT) -> NDArray[np.float64]:
    """Eq. 5 for sampled paths ``(P, K, 3)`` → ``(P,)`` joules.

    Examples
    --------
    50 m up, 100 m across, 50 m down:

    >>> import numpy as np
    >>> path = np.array([[[0.0, 0, 0], [0, 0, 50], [100, 0, 50], [100, 0, 0]]])
    >>> round(float(path_energy(path)[0]), 1)  # 117.6 + 9.12 * (100 + 10*50 + 15*50)
    12429.6
    """
    c = path_components(points)
    return energy_from_components(c["horizontal"], c["climb"], c["descent"], settings=settings)


def joules_to_wh(energy: NDArray[np.floating] | float) -> NDArray[np.float64]:
    """Joules → watt-hours (for people; the optimiser works in joules)."""
    return np.asarray(energy, dtype=np.float64) / JOULES_PER_WH


def flight_time(points: NDArray[np.floating], *, settings: Settings = DEFAULT) -> NDArray[np.float64]:
    """Estimated flight time of sampled paths ``(P, K, 3)`` → ``(P,)`` seconds.

    Each segment takes as long as its slowest axis needs: horizontal distance at
    ``cruise_speed``, climb at ``climb_speed``, descent at ``descent_speed`` (the paper's v_xy,
    v_z↑, v_z↓), so a vertical leg is flown at the vertical rate limit. Accelerations are ignored.
    """
    s = settings
    d = np.diff(np.asarray(points, dtype=np.float64), axis=1)
    t_xy = np.hypot(d[..., 0], d[..., 1]) / s.cruise_speed
    dz = d[..., 2]
    t_z = np.where(dz > 0, dz / s.climb_speed, -dz / s.descent_speed)
    return np.maximum(t_xy, t_z).sum(axis=1)


def energy(batch: PathBatch) -> NDArray[np.float64]:
    """The energy objective (eq. 5, joules) of a batch of sampled paths."""
    c = batch.components
    return energy_from_components(c["horizontal"], c["climb"], c["descent"], settings=batch.settings)
