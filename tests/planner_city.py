"""A small synthetic city for the planner tests: a MapSet built straight from numpy arrays.

400 × 320 × 150 m at 4 × 4 × 10 m; a 140 m tower block sits between the default start and goal (no
path over it below the box top would be cheap), lower blocks around it, one street, one radio tower.
The maps follow the paper's recipes (δ of eq. 4, 3×3 layer max filter, eq. 6, eq. 7, F̃) so the
objectives disagree the way they do in a real city.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.ancp import AncpResult
from missionplanner.fit import ControlLayout
from missionplanner.geo import LocalFrame
from missionplanner.grids import GridMap, GridSpec, MapSet, distance_map, layer_max_filter, positive_shift
from missionplanner.seeding import Seed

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


# --- seeds whose feasibility is known by construction ------------------------------------------------
# Corners (x, y) of polylines from START to GOAL and a cruise altitude, metres. Every one keeps clear
# of the tower block's footprint and, at 10 control points, flies at least 20 m above every other roof
# it passes (the tallest is 90 m), so a path on it and its copies perturbed by a metre are feasible
# whatever the optimiser does. The four differ in length or altitude, so their objective values differ.
ROUTES: tuple[tuple[tuple[tuple[float, float], ...], float], ...] = (
    (((20.0, 40.0), (380.0, 40.0), (380.0, 280.0)), 110.0),     # east along the south edge, then north
    (((20.0, 40.0), (20.0, 280.0), (380.0, 280.0)), 100.0),     # north along the west edge, then east
    (((20.0, 40.0), (300.0, 60.0), (380.0, 280.0)), 120.0),     # south of the tower block
    (((20.0, 40.0), (100.0, 260.0), (380.0, 280.0)), 130.0),    # north of the tower block
)
# The straight line at 60 m crosses the tower block's footprint for about 95 m, 80 m below its roof and
# up to 40 m from its walls: no perturbation of a metre or so gets a path on it out of the block.
THROUGH_THE_TOWER: tuple[tuple[tuple[float, float], ...], float] = (((20.0, 40.0), (380.0, 280.0)), 60.0)


def route_control(layout: ControlLayout, corners: Sequence[tuple[float, float]],
                  altitude: float) -> NDArray[np.float64]:
    """Control points of ``layout`` whose free points climb straight to ``altitude`` above the first
    corner, follow the polyline ``corners`` there (evenly spaced by arc length) and end straight above
    the last corner; the fixed points (start, goal, locked legs) are the layout's.

    Raises
    ------
    ValueError
        When the layout has fewer than three free points (no room for climb, cruise and descent).
    """
    if layout.free.size < 3:
        raise ValueError(f"a route needs at least 3 free control points, the layout has {layout.free.size}")
    xy = np.asarray(corners, dtype=float)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    t = np.linspace(0.0, cum[-1], layout.free.size)
    control = layout.template.copy()
    control[layout.free, 0] = np.interp(t, cum, xy[:, 0])
    control[layout.free, 1] = np.interp(t, cum, xy[:, 1])
    control[layout.free, 2] = altitude
    return control


def routes_as_seeds(routes: Sequence[tuple[Sequence[tuple[float, float]], float]], *,
                    n_control: int = 10) -> Callable[..., AncpResult]:
    """A stand-in for `missionplanner.ancp.adaptive_control_points` (patch it into
    `missionplanner.planner`) that gives the i-th Dijkstra seed the control points of ``routes[i]``
    at ``n_control`` points instead of its fit: the planner's seeds are then known paths."""

    def ancp(seeds: Sequence[Seed], *, layout_for: Callable[[int], ControlLayout], **_: Any) -> AncpResult:
        if len(routes) != len(seeds):
            raise ValueError(f"{len(routes)} routes for {len(seeds)} seeds")
        layout = layout_for(n_control)
        for seed, (corners, altitude) in zip(seeds, routes, strict=True):
            seed.control = route_control(layout, corners, altitude)
        return AncpResult(n_control=n_control, per_seed={}, reached=True)

    return ancp


@functools.cache
def cli_maps(*, wall: bool = False) -> MapSet:
    """`synthetic_maps` (with or without the wall), built once per process for the CLI tests, which
    only read it."""
    return synthetic_maps(wall=wall)


def geo(p: Sequence[float], maps: MapSet | None = None) -> str:
    """A local point of the synthetic city as the CLI's ``LAT,LON,ALT``."""
    lat, lon, alt = (maps or cli_maps()).frame.to_geodetic(*p)
    return f"{float(lat):.8f},{float(lon):.8f},{float(alt):g}"
