"""The mission item, as MAVLink's MISSION_ITEM_INT carries it, with degrees kept as floats."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import IntEnum

from missionplanner.errors import InputError

_NAN = float("nan")


class MAV_CMD(IntEnum):
    """The MAV_CMD values the project writes or reads."""

    NAV_WAYPOINT = 16
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_VTOL_TAKEOFF = 84
    NAV_VTOL_LAND = 85
    DO_CHANGE_SPEED = 178
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class MAV_FRAME(IntEnum):
    GLOBAL = 0
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


class MISSION_TYPE(IntEnum):
    MISSION = 0
    FENCE = 1
    RALLY = 2


@dataclass(frozen=True)
class MissionItem:
    """One mission item.

    Parameters
    ----------
    seq
        Position in the transfer (0-based; ArduPilot keeps home at 0).
    command
        MAV_CMD value.
    params
        param1–param4, then x = latitude (degrees), y = longitude (degrees), z = altitude (metres,
        in ``frame``). NaN means "unset / keep the vehicle's value", as in MAVLink.
    frame
        MAV_FRAME value; default 3, altitude relative to home.
    current, autocontinue
        MAVLink flags.
    mission_type
        0 mission, 1 fence, 2 rally.

    Examples
    --------
    >>> item = MissionItem(seq=1, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, float("nan"), 60.17, 24.94, 50))
    >>> item.lat, item.lon, item.alt, item.x_int
    (60.17, 24.94, 50.0, 601700000)
    """

    seq: int
    command: int
    params: tuple[float, float, float, float, float, float, float] = (0.0,) * 7
    frame: int = MAV_FRAME.GLOBAL_RELATIVE_ALT
    current: int = 0
    autocontinue: int = 1
    mission_type: int = MISSION_TYPE.MISSION

    def __post_init__(self) -> None:
        if len(self.params) != 7:
            raise InputError(f"mission item {self.seq}: need 7 params, got {len(self.params)}")
        # One shared NaN object: tuples compare items by identity first, so two items with unset
        # params compare (and hash) equal, which plain NaN != NaN would break.
        object.__setattr__(self, "params", tuple(_NAN if math.isnan(float(p)) else float(p)
                                                 for p in self.params))

    @property
    def lat(self) -> float:
        return self.params[4]

    @property
    def lon(self) -> float:
        return self.params[5]

    @property
    def alt(self) -> float:
        return self.params[6]

    @property
    def x_int(self) -> int:
        """Latitude as MISSION_ITEM_INT's x: degrees × 1e7, rounded (0 when unset)."""
        return 0 if math.isnan(self.lat) else int(round(self.lat * 1e7))

    @property
    def y_int(self) -> int:
        """Longitude as MISSION_ITEM_INT's y: degrees × 1e7, rounded (0 when unset)."""
        return 0 if math.isnan(self.lon) else int(round(self.lon * 1e7))

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)


FIRMWARES = ("ardupilot", "px4")


@dataclass
class MissionPlan:
    """A mission with its fence and rally points, in one canonical form.

    ``mission``, ``fence`` and ``rally`` hold only the real items, numbered 0, 1, … within their type;
    firmware conventions (ArduPilot's home at seq 0) are applied at the edge by `wire_items`.

    Parameters
    ----------
    mission, fence, rally
        Items of mission_type 0, 1 and 2.
    home
        (lat, lon, alt AMSL in m) where the vehicle takes off, or None if unknown.
    firmware
        ``"ardupilot"`` or ``"px4"`` (PX4 and other spec-compliant vehicles).
    vehicle
        ``"copter"`` or ``"vtol"``.
    cruise_speed, hover_speed
        m/s, as QGroundControl stores them.
    """

    mission: list[MissionItem] = field(default_factory=list)
    fence: list[MissionItem] = field(default_factory=list)
    rally: list[MissionItem] = field(default_factory=list)
    home: tuple[float, float, float] | None = None
    firmware: str = "ardupilot"
    vehicle: str = "copter"
    cruise_speed: float = 14.0
    hover_speed: float = 5.0

    def items(self, mission_type: int) -> list[MissionItem]:
        """The canonical items of one mission_type."""
        return {0: self.mission, 1: self.fence, 2: self.rally}[int(mission_type)]

    def wire_items(self, mission_type: int = MISSION_TYPE.MISSION) -> list[MissionItem]:
        """The items as they go on the wire to this plan's firmware: for an ArduPilot mission, seq 0 is
        home (the vehicle overwrites it) and the first real item is seq 1; otherwise seq 0 is the first."""
        items = self.items(mission_type)
        if self.firmware == "ardupilot" and int(mission_type) == MISSION_TYPE.MISSION:
            lat, lon, alt = self.home if self.home is not None else (0.0, 0.0, 0.0)
            home = MissionItem(seq=0, command=MAV_CMD.NAV_WAYPOINT, frame=MAV_FRAME.GLOBAL,
                               params=(0.0, 0.0, 0.0, 0.0, lat, lon, alt))
            return [home] + [it.with_seq(k + 1) for k, it in enumerate(items)]
        return [it.with_seq(k) for k, it in enumerate(items)]
