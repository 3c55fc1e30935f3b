"""A small synthetic city for the planner tests: a MapSet built straight from numpy arrays.

400 × 320 × 150 m at 4 × 4 × 10 m; a 140 m tower block sits between the default start and goal (no
path over it below the box top would be cheap), lower blocks around it, one street, one radio tower.
The maps follow the paper's recipes (δ of eq. 4, 3×3 layer max filter, eq. 6, eq. 7, F̃) so the
objectives disagree the way they do in a real city.
"""

from __future__ import annotations

import numpy as np

from missionplanner.geo import LocalFrame
from missionplanner.grids import GridMap, GridSpec, MapSet, distance_map, layer_max_filter, positive_shift

START = np.array([20.0, 40.0, 0.0])
GOAL = np.array([380.0, 280.0, 0.0])


def synthetic_maps(*, top: float = 150.0, min_flight_height: float = 50.0,
                   wall: bool = False) -> MapSet:
    """The synthetic city; ``wall=True`` adds a wall to the top of the box that cuts start from goal."""
    frame = LocalFrame.from_bbox(west=24.930, south=60.160, east=24.937, north=60.163, top=top)
    size = (400.0, 320.0, top)
    frame = LocalFrame(lat0=frame.lat0, lon0=frame.lon0, x_offset=-size[0] / 2, y_offset=-size[1] / 2,
                       size=size)
    spec = GridSpec.from_size(size=size, resolution=(4.0, 4.0, 10.0))
    nx, ny, nz = spec.shape
    x, y = np.meshgrid(spec.axis(0), spec.axis(1), indexing="ij")
    height = np.zeros((nx, ny), dtype=np.float32)

    def block(x0: float, x1: float, y0: float, y1: float, h: float) -> None:
        height[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)] = h

    block(160, 240, 110, 210, top - 10.0)   # tower block in the middle
    block(60, 110, 150, 220, 40.0)
    block(260, 330, 60, 120, 70.0)
    block(250, 300, 230, 290, 35.0)
    block(90, 140, 40, 90, 90.0)
    if wall:
        block(196, 204, 0, 320, top + 10.0)
    buildings = height > 0
    z = spec.axis(2)

    risk2d = distance_map(buildings)
    risk = positive_shift(layer_max_filter(risk2d, nz))
    street = np.abs(y - 0.6 * x - 20.0) < 6.0
    noise2d = distance_map(street)
    dz = np.maximum(z - min_flight_height, 0.0)
    noise = positive_shift(noise2d[..., None] / (dz[None, None, :] + 1.0) ** 2)
    tower = np.array([330.0, 40.0, 80.0])
    r = np.sqrt((x[..., None] - tower[0]) ** 2 + (y[..., None] - tower[1]) ** 2
                + (z[None, None, :] - tower[2]) ** 2)
    radio = positive_shift(-100.0 / (0.01 * r + 1.0) ** 2)
    obstacle = distance_map(~buildings) if (~buildings).any() else np.zeros_like(height)
    objectives = {
        "risk": GridMap("risk", spec, risk),
        "radio": GridMap("radio", spec, radio),
        "noise": GridMap("noise", spec, noise),
    }
    return MapSet(frame=frame, spec=spec, objectives=objectives,
                  height=GridMap("height", spec, height), obstacle=GridMap("obstacle", spec, obstacle),
                  buildings=buildings, min_flight_height=min_flight_height,
                  metadata={"source": "synthetic planner test city"})
