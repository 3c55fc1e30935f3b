"""From the chosen path to a flyable MAVLink mission (issue 5).

`build_mission` turns a dense, equidistant local path (start on the ground or a roof, a vertical climb
to the minimum flight height, the cruise, a vertical descent over the goal) into a `MissionPlan`:

* a vertical take-off (NAV_TAKEOFF, or NAV_VTOL_TAKEOFF for a VTOL) over the start to the first cruise
  altitude, cruise NAV_WAYPOINTs, a last waypoint straight above the goal and NAV_LAND / NAV_VTOL_LAND;
* altitude relative to home (frame 3, the default; home is where the vehicle takes off, so the
  altitude is z − ``start_alt``) or AMSL (frame 0) given ``home_amsl``;
* first every cruise point is raised, by at most the tolerance, to the floor its two adjacent legs
  need (z_f,min — the curve only approaches its locked control points — and the height map under
  those legs, sampled at every grid-line crossing: planner samples can sit a few dm inside a roof
  edge); a deeper dip is a `PlanningError` saying where;
* as few waypoints as possible: greedy farthest reach (galloping then binary search) along the dense
  path, accepting a straight leg only if every dense point it replaces lies within
  ``settings.waypoint_tolerance`` (3-D) **and** the leg itself, sampled every
  ``settings.sample_spacing`` height-map cells and at every grid-line crossing, stays above the
  minimum flight height, above the height map F_H (eq. 10, bilinear as the planner samples it) and
  under the ceiling;
* speeds within the profile: a sloped leg's vertical speed at the commanded ground speed is
  ``v · |dz| / horizontal length``; where that exceeds the climb or descent rate the leg gets a lower
  ground speed through DO_CHANGE_SPEED (speed type 1), and a leg that would need less than
  ``settings.min_leg_speed`` is split into a vertical and a level part. ArduPilot also gets speed types
  2 and 3 (climb, descent) so its vertical legs fly at the profile's rates; PX4 ignores those, so its
  vertical legs fly at MPC_* parameters, and the report says which to set;
* firmware conventions: DO items run at different moments — ArduPilot starts the DO items that follow
  a NAV item as soon as that NAV item becomes active (so the speed for the leg ending at waypoint j is
  placed after j), PX4 runs them after the preceding waypoint is reached (placed before j).
  `MissionPlan.wire_items` adds ArduPilot's home at seq 0;
* an inclusion fence of the operating box, optional exclusion boxes around the tallest buildings the
  path does not cross, and rally points over start and goal.

`check_rate_limits` re-derives every leg's speeds from the items alone (as the firmware would fly
them) and is run on every build; `px4_feasibility` lists what PX4's mission checks would reject.

The steps live in `missionplanner.mission.reduce` (columns, lift, waypoint reduction),
`missionplanner.mission.rates` (speed limits and their check), `missionplanner.mission.firmware`
(item order per firmware, the PX4 checks) and `missionplanner.mission.fence`; this module composes
them and re-exports their public names.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import InputError, PlanningError
from missionplanner.grids import MapSet
from missionplanner.mission.fence import fence_and_rally
from missionplanner.mission.files import export_mission, has_location
from missionplanner.mission.firmware import PX4_VERTICAL_DEFAULTS, VEHICLES, mission_items, px4_feasibility
from missionplanner.mission.items import FIRMWARES, MAV_FRAME, MissionPlan
from missionplanner.mission.profiles import VehicleProfile, vehicle_profile
from missionplanner.mission.rates import (
    SPEED_CLIMB,
    SPEED_DESCENT,
    SPEED_GROUND,
    LegRate,
    check_rate_limits,
    leg_speeds,
)
from missionplanner.mission.reduce import _polyline_distance, _where, cruise_points, leg_samples, reduce_path
from missionplanner.settings import DEFAULT, Settings

__all__ = [
    "ALTITUDE_FRAMES",
    "PX4_VERTICAL_DEFAULTS",
    "SPEED_CLIMB",
    "SPEED_DESCENT",
    "SPEED_GROUND",
    "VEHICLES",
    "LegRate",
    "MissionBuild",
    "MissionReport",
    "build_mission",
    "check_rate_limits",
    "export_mission",
    "leg_samples",
    "mission_from_path",
    "px4_feasibility",
]

ALTITUDE_FRAMES = ("relative", "amsl")


@dataclass
class MissionReport:
    """What the builder did and what the operator should know."""

    waypoint_count: int
    item_count: int
    dense_points: int
    max_deviation: float
    tolerance: float
    max_height: float
    legs: list[LegRate]
    firmware: str
    vehicle: str
    profile: VehicleProfile
    altitude_frame: str
    split_legs: int = 0
    slowed_legs: int = 0
    warnings: list[str] = field(default_factory=list)
    px4_flags: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """Plain values for logs and ``--json``; NaN (a vertical leg's ground speed) becomes None."""
        d = asdict(self)
        d["legs"] = [{k: (None if isinstance(v, float) and math.isnan(v) else v)
                      for k, v in dict(asdict(leg), ok=leg.ok).items()} for leg in self.legs]
        return d


@dataclass
class MissionBuild:
    """A built mission: the plan, its report and the flown polyline in local metres.

    ``waypoints`` runs start, take-off top, cruise waypoints, landing top, goal, shape (M, 3).
    """

    plan: MissionPlan
    report: MissionReport
    waypoints: NDArray[np.float64]


def _check_path(path: Any, frame: Any, start_alt: float) -> NDArray[np.float64]:
    try:
        p = np.array(path, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"path must be a (K, 3) array of local x, y, z metres: {e}") from None
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise InputError(f"path must be a (K, 3) array with K ≥ 2 local points, got shape {p.shape}")
    if not np.isfinite(p).all():
        k = int(np.argmax(~np.isfinite(p).all(axis=1)))
        raise InputError(f"path point {k} is not finite: {p[k].tolist()}")
    out = ~frame.contains(p[:, 0], p[:, 1])
    if out.any():
        k = int(np.argmax(out))
        raise InputError(f"path point {k} at local x {p[k, 0]:.1f}, y {p[k, 1]:.1f} m is outside the box "
                         f"0…{frame.size[0]:.0f} × 0…{frame.size[1]:.0f} m")
    if not math.isfinite(start_alt):
        raise InputError(f"start altitude must be finite, got {start_alt}")
    return p


def build_mission(path: NDArray[np.floating], *, maps: MapSet, start_alt: float = 0.0, vehicle: str = "copter",
                  firmware: str = "ardupilot", profile: str | VehicleProfile = "paper",
                  home_amsl: float | None = None, altitude_frame: str = "relative",
                  settings: Settings = DEFAULT) -> MissionBuild:
    """Turn a dense chosen path into a mission with fence and rally points.

    Parameters
    ----------
    path
        (K, 3) local points (x east, y north, z above ground, m), equidistant and dense (the planner's
        sampled curve): start, vertical climb, cruise, vertical descent, goal.
    maps
        The `MapSet` the path was planned on: frame, height map F_H, building mask, z_f,min.
    start_alt
        z of the start (0 on the ground, the roof height on a roof): home, where altitudes are relative.
    vehicle
        ``"copter"`` (NAV_TAKEOFF / NAV_LAND) or ``"vtol"`` (NAV_VTOL_TAKEOFF / NAV_VTOL_LAND).
    firmware
        ``"ardupilot"`` or ``"px4"``: where DO_CHANGE_SPEED goes, which speed types, seq numbering.
    profile
        Preset name (``paper``, ``arducopter``, ``px4``) or a `VehicleProfile`.
    home_amsl
        Altitude of home above mean sea level, m; needed for ``altitude_frame="amsl"``.
    altitude_frame
        ``"relative"`` (MAV_FRAME 3, altitude above home) or ``"amsl"`` (MAV_FRAME 0).
    settings
        ``waypoint_tolerance``, ``sample_spacing``, ``mission_ceiling``, ``legal_ceiling``,
        ``takeoff_min_climb``, ``min_leg_speed``, ``fence_exclusions``, ``fence_exclusion_margin``,
        ``px4_max_first_waypoint_distance``.

    Raises
    ------
    InputError
        Bad arguments: path shape or box, unknown vehicle/firmware/frame/profile, non-positive rates,
        AMSL without ``home_amsl``.
    PlanningError
        A start or goal inside a building, a path that breaks the minimum height outside the vertical
        legs, exceeds the ceiling, or cannot be made into valid legs even at full density (says where).

    Examples
    --------
    A straight path at 60 m over the maps of a two-building block
    (`missionplanner.samples.block_osm`): 60 m up, 283 m across, 60 m down. It needs one waypoint;
    the speed items follow the take-off:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> up = np.linspace([10.0, 10, 0], [10, 10, 60], 61)
    >>> cruise = np.linspace([10.0, 10, 60], [210, 210, 60], 284)
    >>> down = np.linspace([210.0, 210, 60], [210, 210, 0], 61)
    >>> path = np.vstack([up, cruise[1:], down[1:]])        # dense: about 1 m apart
    >>> build = build_mission(path, maps=maps, firmware="ardupilot")
    >>> for item in build.plan.mission:      # climb, descent, ground speed (m/s)
    ...     print(item.seq, item.command.name, item.params[:2], round(item.alt))
    0 NAV_TAKEOFF (0.0, 0.0) 60
    1 DO_CHANGE_SPEED (2.0, 2.0) 0
    2 DO_CHANGE_SPEED (3.0, 1.0) 0
    3 DO_CHANGE_SPEED (1.0, 14.0) 0
    4 NAV_WAYPOINT (0.0, 0.0) 60
    5 NAV_LAND (0.0, 0.0) 0
    >>> build.waypoints.round().tolist()           # start, take-off top, landing top, goal
    [[10.0, 10.0, 0.0], [10.0, 10.0, 60.0], [210.0, 210.0, 60.0], [210.0, 210.0, 0.0]]
    >>> len(build.plan.fence), len(build.plan.rally)   # the box's corners; over start and goal
    (4, 2)
    >>> tmp.cleanup()
    """
    prof = vehicle_profile(profile)
    _check_options(vehicle=vehicle, firmware=firmware, altitude_frame=altitude_frame, home_amsl=home_amsl)
    frame = maps.frame
    p = _check_path(path, frame, start_alt)
    tol = float(settings.waypoint_tolerance)
    if tol <= 0:
        raise InputError(f"waypoint tolerance must be positive, got {tol}")
    if abs(p[0, 2] - start_alt) > tol:
        raise InputError(f"the path starts at z {p[0, 2]:.1f} m but the start altitude is {start_alt:g} m")
    z_min = float(maps.min_flight_height)
    ceiling = float(frame.size[2] if settings.mission_ceiling is None else settings.mission_ceiling)
    spacing = float(settings.sample_spacing) * min(maps.height.spec.resolution[:2])
    _check_ends(p, maps=maps, tol=tol)

    orig, pts, lift = cruise_points(p, maps=maps, tol=tol, z_min=z_min, min_climb=settings.takeoff_min_climb,
                                    spacing=spacing)
    over = p[:, 2] > ceiling + 1e-6
    if over.any():
        raise PlanningError(f"the path exceeds the ceiling {ceiling:g} m at {_where(frame, p[int(np.argmax(over))])}")
    kept, splits = reduce_path(orig, pts, maps=maps, z_min=z_min, ceiling=ceiling, tol=tol, spacing=spacing,
                               profile=prof, min_speed=settings.min_leg_speed)
    flown = np.vstack([p[0], *kept, p[-1]])
    deviation = float(_polyline_distance(p, flown).max())

    # --- items -------------------------------------------------------------------------------------
    lat, lon, _ = frame.to_geodetic(flown[:, 0], flown[:, 1], flown[:, 2])
    rel = flown[:, 2] - start_alt
    if altitude_frame == "amsl" and home_amsl is not None:  # None was refused above
        alt, mframe = rel + float(home_amsl), MAV_FRAME.GLOBAL
    else:
        alt, mframe = rel, MAV_FRAME.GLOBAL_RELATIVE_ALT
    speeds, slowed = leg_speeds(flown, prof)
    items = mission_items(lat=lat, lon=lon, alt=alt, frame=mframe, speeds=speeds, vehicle=vehicle,
                          firmware=firmware, profile=prof)
    fence, rally = fence_and_rally(maps, flown, lat=lat, lon=lon, rel=rel, count=int(settings.fence_exclusions),
                                   margin=float(settings.fence_exclusion_margin), spacing=spacing)
    home = (float(lat[0]), float(lon[0]), float(home_amsl) if home_amsl is not None else 0.0)
    plan = MissionPlan(mission=items, fence=fence, rally=rally, home=home, firmware=firmware, vehicle=vehicle,
                       cruise_speed=prof.cruise_speed, hover_speed=prof.cruise_speed)

    legs = check_rate_limits(plan, profile=prof)
    bad = [leg for leg in legs if not leg.ok]
    if bad:  # a bug, not bad input: the builder must never emit a leg outside the limits
        raise PlanningError(f"internal: {len(bad)} legs exceed the rate limits, first {bad[0]}")
    max_height = float(flown[:, 2].max())
    report = MissionReport(
        waypoint_count=sum(has_location(it.command) for it in items), item_count=len(items), dense_points=len(p),
        max_deviation=deviation, tolerance=tol, max_height=max_height, legs=legs, firmware=firmware,
        vehicle=vehicle, profile=prof, altitude_frame=altitude_frame, split_legs=splits, slowed_legs=int(slowed),
        warnings=_warnings(flown, frame=frame, settings=settings, home_amsl=home_amsl, lift=lift,
                           deviation=deviation, tol=tol),
        px4_flags=px4_feasibility(plan, profile=prof, settings=settings) if firmware == "px4" else [])
    return MissionBuild(plan=plan, report=report, waypoints=flown)


def _check_options(*, vehicle: str, firmware: str, altitude_frame: str, home_amsl: float | None) -> None:
    if vehicle not in VEHICLES:
        raise InputError(f"vehicle {vehicle!r} is not one of {', '.join(VEHICLES)}")
    if firmware not in FIRMWARES:
        raise InputError(f"firmware {firmware!r} is not one of {', '.join(FIRMWARES)}")
    if altitude_frame not in ALTITUDE_FRAMES:
        raise InputError(f"altitude frame {altitude_frame!r} is not one of {', '.join(ALTITUDE_FRAMES)}")
    if altitude_frame == "amsl" and (home_amsl is None or not math.isfinite(home_amsl)):
        raise InputError("altitude frame 'amsl' needs the home altitude above mean sea level (home_amsl)")


def _check_ends(p: NDArray[np.float64], *, maps: MapSet, tol: float) -> None:
    """The ground (or roof) contact points must not be inside a building taller than themselves."""
    ends = p[[0, -1]]
    tops = maps.height.sample(ends)
    for name, pt, top in zip(("start", "goal"), ends, tops, strict=True):
        if top > pt[2] + tol:
            raise PlanningError(f"the {name} is inside a building: height map {top:.1f} m above its z "
                                f"{pt[2]:.1f} m at {_where(maps.frame, pt)} (give the roof height as its altitude)")


def _warnings(flown: NDArray[np.float64], *, frame: Any, settings: Settings, home_amsl: float | None,
              lift: NDArray[np.float64], deviation: float, tol: float) -> list[str]:
    """What the operator should know about a built mission."""
    warnings: list[str] = []
    max_height = float(flown[:, 2].max())
    if max_height > settings.legal_ceiling:
        k = int(np.argmax(flown[:, 2]))
        warnings.append(f"the mission reaches {max_height:.0f} m above ground, more than the usual legal "
                        f"limit of {settings.legal_ceiling:g} m, at {_where(frame, flown[k])}")
    if home_amsl is None:
        # OSM extracts carry no terrain elevation, so this is the usual case; say what it means
        warnings.append("home altitude AMSL unknown (the map data has no elevation): "
                        "the file's home altitude is written as 0. Every item's altitude is relative to home, "
                        "so the flight is unaffected; only a ground station's AMSL display is")
    lifted = lift > 1e-9
    if lifted.any() and float(lift.max()) >= 0.005:  # below that the message would read "0.00 m": noise
        warnings.append(f"{int(lifted.sum())} path points raised by up to {float(lift.max()):.2f} m (within "
                        f"the tolerance) so that every leg clears the minimum height and the height map")
    if deviation > tol + 1e-6:
        warnings.append(f"max deviation {deviation:.2f} m exceeds the tolerance {tol:g} m")
    return warnings


def mission_from_path(path: NDArray[np.floating], *, maps: MapSet, start_alt: float | None = None,
                      vehicle: str = "copter", firmware: str = "ardupilot",
                      profile: str | VehicleProfile = "paper", home_amsl: float | None = None,
                      altitude_frame: str = "relative", settings: Settings = DEFAULT) -> MissionBuild:
    """Turn one planned path into a flyable mission: the public entry point of `build_mission`.

    Parameters
    ----------
    path
        ``(K, 3)`` dense local points of the chosen path, e.g. ``result.points[i]`` of a
        `missionplanner.plan` result and a `missionplanner.select` index.
    maps
        The maps the path was planned on.
    start_alt
        z of the start, where altitudes are relative to (default: the path's first point, 0 on the
        ground, the roof height on a roof).
    vehicle, firmware, profile, home_amsl, altitude_frame, settings
        As for `build_mission`.

    Returns
    -------
    MissionBuild
        ``plan`` (write it with `missionplanner.mission.files.write_mission_file`), ``report``
        (warnings, PX4 flags, leg rates) and the flown ``waypoints``.

    Raises
    ------
    InputError, PlanningError
        As `build_mission`.

    Examples
    --------
    A path over the maps of a two-building block (`missionplanner.samples.block_osm`), up, across at
    60 m and down, as a PX4 mission:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> path = np.vstack([np.linspace([10.0, 10, 0], [10, 10, 60], 61),
    ...                   np.linspace([10.0, 10, 60], [210, 210, 60], 284)[1:],
    ...                   np.linspace([210.0, 210, 60], [210, 210, 0], 61)[1:]])
    >>> build = mission_from_path(path, maps=maps, firmware="px4")
    >>> [item.command.name for item in build.plan.mission]
    ['NAV_TAKEOFF', 'DO_CHANGE_SPEED', 'NAV_WAYPOINT', 'NAV_LAND']
    >>> build.report.waypoint_count, len(build.report.px4_flags) > 0   # PX4 flies its vertical legs at MPC_*
    (3, True)
    >>> tmp.cleanup()
    """
    if start_alt is None:
        try:
            start_alt = float(np.asarray(path, dtype=np.float64)[0, 2])
        except (TypeError, ValueError, IndexError):
            start_alt = 0.0  # not a (K, 3) path: build_mission says what is wrong with it
    return build_mission(path, maps=maps, start_alt=start_alt, vehicle=vehicle, firmware=firmware, profile=profile,
                         home_amsl=home_amsl, altitude_frame=altitude_frame, settings=settings)
