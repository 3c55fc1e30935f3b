"""Firmware rules: how ArduPilot and PX4 run a mission's items, and what PX4's mission checks reject.

DO items run at different moments: ArduPilot starts the DO items that follow a NAV item as soon as that
NAV item becomes active (so the speed for the leg ending at waypoint j is placed after j), PX4 runs them
after the preceding waypoint is reached (placed before j). ArduPilot also gets speed types 2 and 3
(climb, descent) so its vertical legs fly at the profile's rates; PX4 ignores those, so its vertical
legs fly at MPC_* parameters, and `px4_feasibility` says which to set.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from missionplanner.mission.files import has_location
from missionplanner.mission.items import MAV_CMD, MissionItem, MissionPlan
from missionplanner.mission.profiles import VehicleProfile, vehicle_profile
from missionplanner.mission.rates import (
    _GEOD,
    _LANDS,
    _TAKEOFFS,
    SPEED_CLIMB,
    SPEED_DESCENT,
    SPEED_GROUND,
    _speed_item,
)
from missionplanner.settings import DEFAULT, Settings

VEHICLES = ("copter", "vtol")
_TAKEOFF = {"copter": MAV_CMD.NAV_TAKEOFF, "vtol": MAV_CMD.NAV_VTOL_TAKEOFF}
_LAND = {"copter": MAV_CMD.NAV_LAND, "vtol": MAV_CMD.NAV_VTOL_LAND}
#: PX4 defaults that fly the vertical legs (PX4 ignores speed types 2 and 3): take-off speed, climb and
#: descent in missions, landing speed near the ground.
PX4_VERTICAL_DEFAULTS = {"MPC_TKO_SPEED": 1.5, "MPC_Z_V_AUTO_UP": 3.0, "MPC_Z_V_AUTO_DN": 1.5,
                         "MPC_LAND_SPEED": 0.7}


def px4_feasibility(plan: MissionPlan, *, profile: str | VehicleProfile = "paper",
                    home: tuple[float, float] | None = None, settings: Settings = DEFAULT) -> list[str]:
    """What PX4's mission feasibility checks would reject (or what PX4 flies differently).

    ``home`` (lat, lon) is the vehicle's actual home when known, else ``plan.home``. The first-waypoint
    distance uses PX4's MIS_DIST_1WP default (``settings.px4_max_first_waypoint_distance``, 900 m).
    """
    prof = vehicle_profile(profile)
    flags: list[str] = []
    nav = [it for it in plan.mission if has_location(it.command)]
    if not nav or nav[0].command not in _TAKEOFFS:
        flags.append("no take-off as the first navigation item (PX4 rejects it when MIS_TKO_LAND_REQ "
                     "requires a take-off)")
    if not nav or nav[-1].command not in _LANDS:
        flags.append("no landing as the last navigation item (PX4 rejects it when MIS_TKO_LAND_REQ "
                     "requires a landing)")
    ref = home if home is not None else (plan.home[:2] if plan.home is not None else None)
    if ref is None:
        flags.append("home unknown: PX4 checks the first waypoint's distance against the vehicle's home")
    else:
        first = next((it for it in nav if not math.isnan(it.lat)), None)
        if first is not None:
            d = float(_GEOD.inv(ref[1], ref[0], first.lon, first.lat)[2])
            if d > settings.px4_max_first_waypoint_distance:
                flags.append(f"first waypoint is {d:.0f} m from home, more than MIS_DIST_1WP "
                             f"{settings.px4_max_first_waypoint_distance:g} m: PX4 rejects the mission")
    if any(it.command == MAV_CMD.DO_CHANGE_SPEED and int(it.params[0]) in (SPEED_CLIMB, SPEED_DESCENT)
           for it in plan.mission):
        flags.append("DO_CHANGE_SPEED climb/descent (speed types 2/3) items: PX4 ignores them")
    for name, value in PX4_VERTICAL_DEFAULTS.items():
        limit = prof.climb_rate if name in ("MPC_TKO_SPEED", "MPC_Z_V_AUTO_UP") else prof.descent_rate
        if value > limit:
            flags.append(f"vertical legs fly at {name} (default {value:g} m/s), faster than the profile's "
                         f"{limit:g} m/s: set {name} ≤ {limit:g}")
    return flags


def mission_items(*, lat: NDArray[np.float64], lon: NDArray[np.float64], alt: NDArray[np.float64], frame: int,
                  speeds: list[float], vehicle: str, firmware: str, profile: VehicleProfile) -> list[MissionItem]:
    """The mission items of a flown polyline (start, take-off top, cruise waypoints, landing top, goal),
    numbered from 0: the take-off over the start, the speed items where the firmware runs them, the
    waypoints and the landing.

    Parameters
    ----------
    lat, lon, alt
        The polyline's points: degrees, and altitude in ``frame``.
    frame
        MAV_FRAME of the positional items.
    speeds
        Ground speed of the leg ending at each point (`missionplanner.mission.rates.leg_speeds`).
    vehicle
        One of `VEHICLES`.
    firmware
        ``"ardupilot"`` or ``"px4"``.
    profile
        Cruise speed and the climb and descent rates.

    Examples
    --------
    Start, take-off top, one cruise point, landing top, goal: the take-off, two waypoints (the second
    straight above the goal) and the landing. ArduPilot gets the climb and descent rates (speed types
    2, 3) before the ground speed, PX4 only the ground speed:

    >>> import numpy as np
    >>> from missionplanner.mission.items import MAV_CMD, MAV_FRAME
    >>> from missionplanner.mission.profiles import vehicle_profile
    >>> lat, lon = np.full(5, 60.0), np.array([24.0, 24.0, 24.001, 24.002, 24.002])
    >>> alt = np.array([0.0, 60, 60, 60, 0])
    >>> for fw in ("ardupilot", "px4"):
    ...     items = mission_items(lat=lat, lon=lon, alt=alt, frame=MAV_FRAME.GLOBAL_RELATIVE_ALT,
    ...                           speeds=[np.nan, np.nan, 5.0, np.nan, np.nan], vehicle="copter", firmware=fw,
    ...                           profile=vehicle_profile("paper"))
    ...     speed_types = [int(it.params[0]) for it in items if it.command == MAV_CMD.DO_CHANGE_SPEED]
    ...     print(fw, [it.command.name for it in items if it.command != MAV_CMD.DO_CHANGE_SPEED], speed_types)
    ardupilot ['NAV_TAKEOFF', 'NAV_WAYPOINT', 'NAV_WAYPOINT', 'NAV_LAND'] [2, 3, 1]
    px4 ['NAV_TAKEOFF', 'NAV_WAYPOINT', 'NAV_WAYPOINT', 'NAV_LAND'] [1]
    """
    prof = profile
    m = len(lat)
    nan = math.nan

    def nav(k: int, command: int) -> MissionItem:
        return MissionItem(seq=0, command=command, frame=frame,
                           params=(0, 0, 0, nan, float(lat[k]), float(lon[k]), float(alt[k])))

    takeoff = nav(1, _TAKEOFF[vehicle])  # over the start, to the column top
    if vehicle == "vtol":  # param2 VTOL_TRANSITION_HEADING_NEXT_WAYPOINT: transition towards the route
        takeoff = MissionItem(seq=0, command=takeoff.command, frame=takeoff.frame,
                              params=(0, 1, 0, nan, *takeoff.params[4:]))
    items: list[MissionItem] = [takeoff]
    first = next((s for s in speeds if not math.isnan(s)), prof.cruise_speed)
    if firmware == "ardupilot":
        items += [_speed_item(0, SPEED_CLIMB, prof.climb_rate), _speed_item(0, SPEED_DESCENT, prof.descent_rate)]
    items.append(_speed_item(0, SPEED_GROUND, first))
    current = first
    for k in range(2, m - 1):
        change = not math.isnan(speeds[k]) and speeds[k] != current
        if change and firmware == "px4":
            items.append(_speed_item(0, SPEED_GROUND, speeds[k]))
        items.append(nav(k, MAV_CMD.NAV_WAYPOINT))
        if change and firmware == "ardupilot":
            items.append(_speed_item(0, SPEED_GROUND, speeds[k]))
        if change:
            current = speeds[k]
    land = nav(m - 1, _LAND[vehicle])
    land = MissionItem(seq=0, command=land.command, frame=land.frame,
                       params=(0, 0, nan if vehicle == "vtol" else 0, nan, *land.params[4:]))
    items.append(land)
    return [it.with_seq(k) for k, it in enumerate(items)]
