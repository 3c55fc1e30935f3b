"""The mission item, as MAVLink's MISSION_ITEM_INT carries it, with degrees kept as floats.

>>> item = MissionItem(seq=1, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, float("nan"), 60.17, 24.94, 50))
>>> item.lat, item.lon, item.alt, item.x_int
(60.17, 24.94, 50.0, 601700000)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum


class MAV_CMD(IntEnum):  # noqa: N801 - MAVLink's own name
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


class MAV_FRAME(IntEnum):  # noqa: N801
    GLOBAL = 0
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


class MISSION_TYPE(IntEnum):  # noqa: N801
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
    """

    seq: int
    command: int
    params: tuple[float, float, float, float, float, float, float] = (0.0,) * 7  # type: ignore[assignment]
    frame: int = MAV_FRAME.GLOBAL_RELATIVE_ALT
    current: int = 0
    autocontinue: int = 1
    mission_type: int = MISSION_TYPE.MISSION

    def __post_init__(self) -> None:
        if len(self.params) != 7:
            raise ValueError(f"mission item {self.seq}: need 7 params, got {len(self.params)}")
        object.__setattr__(self, "params", tuple(float(p) for p in self.params))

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
