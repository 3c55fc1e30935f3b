"""Climb, descent and speed limits: the ground speed each leg may fly, and the check of a finished plan.

A sloped leg flown at ground speed v climbs or descends at ``v · |dz| / horizontal length``. Where that
exceeds the profile's climb or descent rate the leg gets a lower ground speed (DO_CHANGE_SPEED speed
type 1); `check_rate_limits` re-derives every leg's rates from the items alone, as the firmware flies
them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pyproj import Geod

from missionplanner.mission.files import has_location
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MissionItem, MissionPlan
from missionplanner.mission.profiles import VehicleProfile, vehicle_profile

#: DO_CHANGE_SPEED param1 values.
SPEED_GROUND, SPEED_CLIMB, SPEED_DESCENT = 1, 2, 3
_TAKEOFFS = (MAV_CMD.NAV_TAKEOFF, MAV_CMD.NAV_VTOL_TAKEOFF)
_LANDS = (MAV_CMD.NAV_LAND, MAV_CMD.NAV_VTOL_LAND)
# Allowance for the wire encoding (lat/lon × 1e7 ≈ 1 cm, float32 altitude): speeds are computed as if
# each leg were this much shorter horizontally and taller vertically, then floored to cm/s.
_WIRE_H, _WIRE_Z = 0.05, 0.01
_VERTICAL = 1e-3  # m: a leg with less horizontal length than this is vertical
_GEOD = Geod(ellps="WGS84")


@dataclass(frozen=True)
class LegRate:
    """One leg between two positional mission items, as the firmware flies it.

    ``ground_speed`` is the commanded horizontal speed (NaN for a vertical leg, flown at the vehicle's
    vertical limit ``vertical_rate``); ``limit`` is the profile's climb or descent rate.
    """

    index: int
    kind: str
    start_seq: int
    end_seq: int
    horizontal: float
    vertical: float
    ground_speed: float
    vertical_rate: float
    limit: float
    note: str = ""

    @property
    def ok(self) -> bool:
        return self.vertical_rate <= self.limit * (1 + 1e-9)


def _floor_speed(v: float) -> float:
    return math.floor(v * 100.0 + 1e-9) / 100.0


def _allowed_speed(h: float, dz: float, profile: VehicleProfile) -> float:
    """Largest ground speed (cm/s resolution) that keeps a leg's vertical speed within the profile."""
    if abs(dz) < 1e-9:
        return profile.cruise_speed
    v = profile.vertical_limit(dz) * max(h - _WIRE_H, 0.0) / (abs(dz) + _WIRE_Z)
    return min(profile.cruise_speed, _floor_speed(v))


def leg_speeds(flown: NDArray[np.float64], profile: VehicleProfile) -> tuple[list[float], int]:
    """The commanded ground speed of each cruise leg of a flown polyline, and how many are slowed.

    ``flown`` runs start, take-off top, cruise waypoints, landing top, goal; entry k of the list is the
    speed of the leg ending at ``flown[k]`` (NaN for the take-off, the landing and vertical legs).

    Examples
    --------
    A level leg flies at the cruise speed; one that climbs 20 m over 40 m is slowed to keep within the
    climb rate:

    >>> import numpy as np
    >>> from missionplanner.mission.profiles import vehicle_profile
    >>> prof = vehicle_profile("paper")
    >>> flown = np.array([[0.0, 0, 0], [0, 0, 60], [100, 0, 60], [140, 0, 80], [140, 0, 80], [140, 0, 0]])
    >>> speeds, slowed = leg_speeds(flown, prof)
    >>> speeds[2] == prof.cruise_speed, speeds[3] < prof.cruise_speed, slowed
    (True, True, 1)
    """
    prof = profile
    m = len(flown)
    speeds = [math.nan] * m  # commanded ground speed of the leg ending at flown[k] (k ≥ 2)
    slowed = 0
    for k in range(2, m - 1):
        d = flown[k] - flown[k - 1]
        h = float(np.hypot(d[0], d[1]))
        if h >= _VERTICAL:
            speeds[k] = _allowed_speed(h, float(d[2]), prof)
            slowed += speeds[k] < prof.cruise_speed
    return speeds, slowed


def _speed_item(seq: int, speed_type: int, speed: float) -> MissionItem:
    return MissionItem(seq=seq, command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION,
                       params=(speed_type, speed, -1, 0, 0, 0, 0))


def check_rate_limits(plan: MissionPlan, *, profile: str | VehicleProfile = "paper") -> list[LegRate]:
    """Every leg's vertical speed as the firmware flies the plan, against the profile's limits.

    The legs are derived from the items alone: positions from lat/lon (WGS84 geodesic) and altitude,
    the commanded ground speed from DO_CHANGE_SPEED type 1 (``plan.cruise_speed`` before the first),
    applied when the firmware applies it (ArduPilot: DO items after NAV item j, PX4: before it, take
    effect for the leg ending at j). A leg with no horizontal length flies at the vehicle's vertical
    limit: for ArduPilot the last speed type 2/3 value, else (and always for PX4, which ignores
    types 2/3) the vehicle is assumed to be configured to the profile — the leg's ``note`` says so.
    A ``LegRate`` whose ``ok`` is False breaks the limits.
    """
    prof = vehicle_profile(profile)
    items = plan.mission
    home_alt = plan.home[2] if plan.home is not None else 0.0
    nav = [k for k, it in enumerate(items) if has_location(it.command)]
    groups: dict[int, list[MissionItem]] = {}
    for pos, k in enumerate(nav):
        if plan.firmware == "ardupilot":
            end = nav[pos + 1] if pos + 1 < len(nav) else len(items)
            groups[k] = [it for it in items[k + 1:end] if it.command == MAV_CMD.DO_CHANGE_SPEED]
        else:
            start = nav[pos - 1] + 1 if pos > 0 else 0
            groups[k] = [it for it in items[start:k] if it.command == MAV_CMD.DO_CHANGE_SPEED]

    def amsl(it: MissionItem) -> float:
        return it.alt if it.frame in (MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_INT) else home_alt + it.alt

    speed = float(plan.cruise_speed)
    vlim: dict[int, float | None] = {SPEED_CLIMB: None, SPEED_DESCENT: None}
    if plan.home is not None:
        prev = (plan.home[0], plan.home[1], home_alt)
    else:
        prev = (items[nav[0]].lat, items[nav[0]].lon, home_alt) if nav else (math.nan, math.nan, home_alt)
    prev_seq = -1
    legs: list[LegRate] = []
    for k in nav:
        it = items[k]
        for do in groups[k]:
            speed_type, value = int(do.params[0]), do.params[1]
            if math.isnan(value) or value < 0:
                continue  # -1 / NaN: no change
            if speed_type in (0, SPEED_GROUND):
                speed = value
            elif speed_type in vlim and plan.firmware == "ardupilot":
                vlim[speed_type] = value
        lat = prev[0] if math.isnan(it.lat) else it.lat
        lon = prev[1] if math.isnan(it.lon) else it.lon
        alt = amsl(it)
        h = float(_GEOD.inv(prev[1], prev[0], lon, lat)[2]) if (lat, lon) != prev[:2] else 0.0
        dz = alt - prev[2]
        limit = prof.vertical_limit(dz)
        kind = "takeoff" if it.command in _TAKEOFFS else "land" if it.command in _LANDS else "cruise"
        vertical = kind != "cruise" or h < _VERTICAL
        note = ""
        if abs(dz) < 1e-9:
            rate, gs = 0.0, speed
        elif vertical:
            gs = math.nan
            set_limit = vlim[SPEED_CLIMB if dz > 0 else SPEED_DESCENT]
            if set_limit is None:
                rate, note = limit, "vertical: assumes the vehicle's vertical speed limit is the profile's"
            else:
                rate, note = set_limit, "vertical: at the DO_CHANGE_SPEED climb/descent rate"
            if kind != "cruise" and h >= 0.5:
                note += f"; flies {h:.1f} m level first"
        else:
            gs = speed
            rate = speed * abs(dz) / h
        legs.append(LegRate(index=len(legs), kind=kind, start_seq=prev_seq, end_seq=k, horizontal=h,
                            vertical=dz, ground_speed=gs, vertical_rate=rate, limit=limit, note=note))
        prev, prev_seq = (lat, lon, alt), k
    return legs
