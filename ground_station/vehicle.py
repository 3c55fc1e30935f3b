"""A SITL-free simulated vehicle: the vehicle side of the mission protocol as ArduPilot and PX4 play it,
then a kinematic flight of the stored mission.

The vehicle decodes the pymavlink messages itself and keeps each item the way its firmware stores it;
it shares no codec with the client under test (`ground_station.protocol`), so a symmetric codec bug
cannot hide. Each firmware's rules were read from its source (read to learn, not copied):

``firmware="ardupilot"`` — ArduPilot at
    ``libraries/GCS_MAVLink/MissionItemProtocol.cpp`` @ 018d33dc0d91ec808a87327d3947cfbe2154c907,
    ``MissionItemProtocol.h`` and ``MissionItemProtocol_Waypoints.cpp`` @ 08b63b03a3f4a52b792765e820b4a416adfec412,
    ``MissionItemProtocol_Rally.cpp`` @ 13c39969d86c5ae35965284f3427071daf5678c7,
    ``MissionItemProtocol_Fence.cpp`` @ 02841dc1ce1f553f206e43dacfcab048dcf8d684,
    ``GCS_Common.cpp`` @ 0009b323dc7083ac02f4d79fe4a5c78094f4e893 and
    ``libraries/AP_Mission/AP_Mission.cpp`` @ 000acc4618a23787aaa2493280acfe2f95b75e03 (a copter build):

    * heartbeat MAV_AUTOPILOT_ARDUPILOTMEGA; mission seq 0 is home (a download of seq 0 always gives
      the vehicle's home, an upload's seq 0 is written but never read back);
    * MISSION_COUNT truncates the stored mission to the count at once, and every item is written to
      storage as it arrives (``replace_item``/``append_item``): uploads are **not atomic**; a failed
      upload leaves new items at the front and old ones behind. Rally points likewise; only the fence
      is buffered and written on completion;
    * it requests with the deprecated MISSION_REQUEST, re-requests every ``ardupilot_request_period``
      (1 s + stream slowdown) and gives up after ``vehicle_upload_timeout`` (8 s) without an accepted
      item, with MISSION_ACK OPERATION_CANCELLED;
    * an item of the wrong seq gets INVALID_SEQUENCE and the transfer goes on; an item while no upload
      runs gets MAV_MISSION_ERROR (so a re-sent last item after the final ACK is answered with an
      *error*); a MISSION_COUNT from the same partner restarts the upload, from another DENIED;
    * while receiving, MISSION_REQUEST_LIST and MISSION_REQUEST_INT get DENIED and MISSION_CLEAR_ALL
      MAV_MISSION_ERROR; a ground station's MISSION_ACK (its cancel) is ignored; clear of type ALL is
      UNSUPPORTED; uploads are accepted in flight;
    * stored per command (AP_Mission ``mavlink_int_to_mission_cmd``): NAV_WAYPOINT keeps only param1 as
      a uint16 (hold seconds), the position as int32 1e-7 degrees and the altitude as int32 centimetres
      (float × 100, truncated); NAV_LAND keeps param1 and the sign of param4 (read back as ±1);
      DO_CHANGE_SPEED keeps param1 as uint8, param2 as float, param3 as uint8; commands without a
      position read back with x = y = z = 0 and frame 0; autocontinue reads back as 1; a NaN is allowed
      only where ``sanity_check_params`` allows it (param4 of waypoints, take-off and landing);
    * an item with ``current`` 2 or 3 is a guided-mode or altitude-change command, not a mission item.

``firmware="px4"`` — PX4 at ``src/modules/mavlink/mavlink_mission.cpp`` @ 002f10c56c1d5758f41534c588bcb1dfbd603cd2
    (and ``mavlink_mission.h``: MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT 250 ms,
    MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT 5 s):

    * heartbeat MAV_AUTOPILOT_PX4; seq 0 is the first item; requests with MISSION_REQUEST_INT every
      ``px4_request_period`` (0.25 s) and drops a transfer silently after ``px4_protocol_timeout``
      (5 s) without anything received;
    * uploads go to the inactive buffer and are committed only when the last item has arrived
      (double-buffered, atomic); an item of the wrong seq is ignored; a repeated MISSION_COUNT re-requests
      item 0 while none has arrived, and is answered MAV_MISSION_ERROR after that; the last item repeated
      after the commit is acknowledged ACCEPTED again; a ground station's cancel ends the upload;
    * a download serves only the expected seq or the one before it, and aborts with MAV_MISSION_ERROR on
      any other; MISSION_REQUEST_LIST restarts a download at seq 0 and is ignored during an upload;
    * stored per command (``parse_mavlink_mission_item`` / ``format_mavlink_mission_item``): position as
      double degrees (int × 1e-7), altitude as float, NAV_WAYPOINT's param1, param2 and param4 (yaw,
      wrapped to 0…360°), take-off only its yaw; frames 5/6 are read back (terrain frames are refused);
      commands in MAV_FRAME_MISSION keep params 1–7 as floats.

Both refuse more than ``vehicle_capacity`` items with NO_SPACE. Heartbeat and MISSION_CURRENT at 1 Hz.
MAV_CMD_DO_SET_MISSION_CURRENT and MISSION_SET_CURRENT set the current item. MAV_CMD_MISSION_START (or
``fly=True`` after each accepted mission upload) flies the stored mission (`ground_station.flight.Flight`),
sending GLOBAL_POSITION_INT, MISSION_CURRENT and MISSION_ITEM_REACHED, ``time_scale`` times faster than
real time, and writes the track to MCAP.

On a link of a `ground_station.link.VirtualClock`, `start` makes the vehicle an actor of the clock
instead of a thread, and every timer runs on virtual time.
"""

from __future__ import annotations

import math
import struct
import threading
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ground_station.flight import NAV_COMMANDS, Flight, FlightProfile, default_flight_log, write_track_mcap
from ground_station.link import Link, mavlink
from missionplanner.errors import InputError
from missionplanner.mission.items import MISSION_TYPE, MissionItem, MissionPlan
from missionplanner.settings import DEFAULT, Settings

__all__ = ["DEFAULT_HOMES", "FIRMWARE_SOURCES", "SimVehicle", "validate_item"]

#: Where each firmware's own SITL starts (ArduPilot: CMAC, Canberra; PX4: Zurich), lat, lon, alt AMSL.
DEFAULT_HOMES = {"ardupilot": (-35.363261, 149.165230, 584.0), "px4": (47.397742, 8.545594, 488.0)}

#: The sources each firmware mode was read from (file @ commit), as the README cites them.
FIRMWARE_SOURCES = {
    "ardupilot": (
        "ArduPilot/ardupilot libraries/GCS_MAVLink/MissionItemProtocol.cpp@018d33dc0d91ec808a87327d3947cfbe2154c907",
        "ArduPilot/ardupilot libraries/GCS_MAVLink/MissionItemProtocol_Waypoints.cpp@08b63b03a3f4a52b792765e820b4a416adfec412",
        "ArduPilot/ardupilot libraries/GCS_MAVLink/MissionItemProtocol_Rally.cpp@13c39969d86c5ae35965284f3427071daf5678c7",
        "ArduPilot/ardupilot libraries/GCS_MAVLink/MissionItemProtocol_Fence.cpp@02841dc1ce1f553f206e43dacfcab048dcf8d684",
        "ArduPilot/ardupilot libraries/GCS_MAVLink/GCS_Common.cpp@0009b323dc7083ac02f4d79fe4a5c78094f4e893",
        "ArduPilot/ardupilot libraries/AP_Mission/AP_Mission.cpp@000acc4618a23787aaa2493280acfe2f95b75e03",
    ),
    "px4": ("PX4/PX4-Autopilot src/modules/mavlink/mavlink_mission.cpp@002f10c56c1d5758f41534c588bcb1dfbd603cd2",),
}

_MISSION, _FENCE, _RALLY = 0, 1, 2
_ERR = mavlink.MAV_MISSION_ERROR
_OK = mavlink.MAV_MISSION_ACCEPTED


# --- C conversions, as the firmware's float → integer fields do them -----------------------------

def _f32(v: float) -> float:
    """The float32 nearest ``v`` (what a C float field holds)."""
    try:
        return float(struct.unpack("<f", struct.pack("<f", v))[0])
    except OverflowError:
        return math.copysign(math.inf, v)


def _c_int(v: float, bits: int, *, signed: bool) -> int:
    """C float → integer conversion: truncation toward zero; out of range saturates (as ARM's VCVT
    does; C leaves it undefined), NaN gives 0."""
    if math.isnan(v):
        return 0
    lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signed else (0, 2**bits - 1)
    if math.isinf(v):
        return hi if v > 0 else lo
    return max(lo, min(hi, int(v)))


def _u8(v: float) -> int:
    return _c_int(v, 8, signed=False)


def _u16(v: float) -> int:
    return _c_int(v, 16, signed=False)


def _i16(v: float) -> int:
    return _c_int(v, 16, signed=True)


def _i32(v: float) -> int:
    return _c_int(v, 32, signed=True)


@dataclass
class _Wire:
    """The fields of one MISSION_ITEM(_INT) as this vehicle reads them off the wire (x/y as int32
    1e-7 degrees: a float MISSION_ITEM's are multiplied by 1e7 the way the firmware does it)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    p: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    mission_type: int

    @classmethod
    def of(cls, msg: Any, *, firmware: str) -> _Wire:
        if msg.get_type() == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        elif firmware == "ardupilot" and int(msg.command) not in (202, 203):
            # AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT: float × 1.0e7f
            x, y = _i32(_f32(_f32(msg.x) * _f32(1e7))), _i32(_f32(_f32(msg.y) * _f32(1e7)))
        else:
            x, y = _i32(round(msg.x * 1e7)), _i32(round(msg.y * 1e7))
        return cls(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command), current=int(msg.current),
                   autocontinue=int(msg.autocontinue),
                   p=(float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)),
                   x=x, y=y, z=float(msg.z), mission_type=int(getattr(msg, "mission_type", 0)))


@dataclass
class _Out:
    """An item as the vehicle sends it back (MISSION_ITEM_INT fields)."""

    frame: int
    command: int
    p: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1
    current: int = 0


# --- ArduPilot's storage (AP_Mission, AP_Rally, AC_PolyFence) ---------------------------------------

# AP_Mission::stored_in_location
_AP_LOCATION = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 92, 179, 189, 191, 201, 84, 85, 94})
# sanity_check_params: which params may be NaN
_AP_NAN_OK = {16: {3}, 21: {3}, 22: {3}, 84: {3}, 85: {2, 3}}
_AP_ALT_MAX_M = 83000.0  # LOCATION_ALT_MAX_M
_AP_COMMANDS = frozenset({16, 17, 18, 19, 20, 21, 22, 30, 31, 82, 84, 85, 93, 112, 114, 115, 176, 177, 178,
                          179, 181, 182, 183, 184, 189, 191, 201, 205, 206, 207, 208, 211})


@dataclass(frozen=True)
class _APCommand:
    """AP_Mission::Mission_Command, as stored: id, the 16-bit p1, the packed content, the location."""

    id: int
    p1: int = 0
    content: tuple[float, ...] = ()
    lat: int = 0
    lng: int = 0
    alt_cm: int = 0
    relative: bool = False
    terrain: bool = False
    ccw: bool = False
    xtrack: bool = False


def _ap_parse_mission(w: _Wire) -> _APCommand | int:
    """AP_Mission::mavlink_int_to_mission_cmd (copter build): the stored command or a MAV_MISSION_RESULT."""
    c, p = w.command, w.p
    nan_ok = _AP_NAN_OK.get(c, set())
    for k in range(4):
        if (math.isnan(p[k]) and k not in nan_ok) or math.isinf(p[k]):
            return mavlink.MAV_MISSION_INVALID_PARAM1 + k
    if c == 0:
        return mavlink.MAV_MISSION_INVALID
    if c not in _AP_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    p1, ccw, xtrack = 0, False, False
    content: tuple[float, ...] = ()
    if c in (16, 19, 22, 82, 30):
        p1 = _u16(p[0])
        if c == 19:
            ccw, xtrack = p[2] < 0, p[3] > 0
    elif c == 17:
        p1, ccw = _u16(abs(p[2])), p[2] < 0
    elif c == 18:
        p1 = (_u16(abs(p[2])) << 8 | (_u16(p[0]) & 0xFF)) & 0xFFFF
        ccw, xtrack = p[2] < 0, p[3] > 0
    elif c == 21:
        p1, ccw = _u16(p[0]), p[3] < 0  # is_negative(NaN) is false
    elif c == 31:
        p1, ccw, xtrack = _u16(abs(p[1])), p[1] < 0, p[3] > 0
    elif c in (176, 179, 201, 207, 208):
        p1 = _u16(p[0])
    elif c == 93:
        content = (_f32(p[0]), _u8(p[1]), _u8(p[2]), _u8(p[3]))
    elif c in (112, 114, 206):
        content = (_f32(p[0]),)
    elif c == 115:
        content = (_f32(p[0]), _f32(p[1]), _c_int(p[2], 8, signed=True), _u8(p[3]))
    elif c == 177:
        content = (_u16(p[0]), _i16(p[1]))
        if _u16(p[0]) == 0:
            return mavlink.MAV_MISSION_ERROR  # MissionItemProtocol_Waypoints: jump to 0
    elif c == 178:
        content = (_u8(p[0]), _f32(p[1]), _u8(p[2]))
    elif c in (181, 211):
        content = (_u8(p[0]), _u8(p[1]))
    elif c == 182:
        content = (_u8(p[0]), _i16(p[1]), _f32(p[2]))
    elif c == 183:
        content = (_u8(p[0]), _u16(p[1]))
    elif c == 184:
        content = (_u8(p[0]), _u16(p[1]), _i16(p[2]), _f32(p[3]))
    elif c == 205:
        content = (_f32(p[0]), _f32(p[1]), _f32(p[2]))
    if c not in _AP_LOCATION:
        return _APCommand(id=c, p1=p1, content=content, ccw=ccw, xtrack=xtrack)
    if abs(w.x) > 90 * 10**7:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X
    if abs(w.y) > 180 * 10**7:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if math.isnan(w.z) or abs(w.z) >= _AP_ALT_MAX_M:
        return mavlink.MAV_MISSION_INVALID_PARAM7
    if w.frame in (0, 2, 5):
        relative, terrain = False, False
    elif w.frame in (3, 6):
        relative, terrain = True, False
    elif w.frame in (10, 11):
        relative, terrain = True, True
    else:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    alt_cm = _i32(_f32(_f32(w.z) * _f32(100.0)))  # packet.z * 100.0f into int32 (24 bits stored)
    return _APCommand(id=c, p1=p1, content=content, lat=w.x, lng=w.y, alt_cm=alt_cm, relative=relative,
                      terrain=terrain, ccw=ccw, xtrack=xtrack)


def _ap_format_mission(cmd: _APCommand) -> _Out:
    """AP_Mission::mission_cmd_to_mavlink_int (copter build), as MissionItemProtocol_Waypoints sends it."""
    c, p1, k = cmd.id, float(cmd.p1), cmd.content
    p = [0.0, 0.0, 0.0, 0.0]
    if c in (16, 22, 82, 30, 176, 179, 201, 207, 208):
        p[0] = p1
    elif c == 17:
        p[2] = -p1 if cmd.ccw else p1
    elif c == 18:
        p[0], p[2] = float(cmd.p1 & 0xFF), float(cmd.p1 >> 8) * (-1 if cmd.ccw else 1)
        p[3] = float(cmd.xtrack)
    elif c == 19:
        p[0], p[2], p[3] = p1, -1.0 if cmd.ccw else 1.0, float(cmd.xtrack)
    elif c == 21:
        p[0], p[3] = p1, -1.0 if cmd.ccw else 1.0
    elif c == 31:
        p[1], p[3] = -p1 if cmd.ccw else p1, float(cmd.xtrack)
    else:
        for i, v in enumerate(k[:4]):
            p[i] = float(v)
    if c not in _AP_LOCATION:
        return _Out(frame=0, command=c, p=(p[0], p[1], p[2], p[3]))
    z = _f32(cmd.alt_cm / 100.0)
    frame = 10 if cmd.terrain else 3 if cmd.relative else 0
    return _Out(frame=frame, command=c, p=(p[0], p[1], p[2], p[3]), x=cmd.lat, y=cmd.lng, z=z)


@dataclass(frozen=True)
class _APRally:
    lat: int
    lng: int
    alt: int  # metres, int16


def _ap_parse_rally(w: _Wire) -> _APRally | int:
    """MissionItemProtocol_Rally::convert_MISSION_ITEM_INT_to_RallyLocation."""
    if w.command != 5100:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if w.frame not in (3, 6):
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if abs(w.x) > 90 * 10**7:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X
    if abs(w.y) > 180 * 10**7:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if not (-32768 <= w.z <= 32767):  # also refuses NaN
        return mavlink.MAV_MISSION_INVALID_PARAM7
    return _APRally(w.x, w.y, _i16(w.z))


def _ap_format_rally(r: _APRally) -> _Out:
    return _Out(frame=3, command=5100, x=r.lat, y=r.lng, z=float(r.alt), autocontinue=0)


@dataclass(frozen=True)
class _APFence:
    command: int
    p1: float
    lat: int
    lng: int


def _ap_parse_fence(w: _Wire) -> _APFence | int:
    """MissionItemProtocol_Fence::convert_MISSION_ITEM_INT_to_AC_PolyFenceItem."""
    if w.frame not in (0, 5, 3, 6, 10, 11):
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if not math.isfinite(w.p[0]):
        return mavlink.MAV_MISSION_INVALID_PARAM1
    c = w.command
    if c in (5001, 5002):
        if not 0 <= w.p[0] <= 255:
            return mavlink.MAV_MISSION_INVALID_PARAM1
        p1 = float(_u8(w.p[0]))
    elif c == 5000:
        p1 = 0.0
    elif c in (5003, 5004):
        p1 = _f32(w.p[0])
    else:
        return mavlink.MAV_MISSION_UNSUPPORTED
    return _APFence(c, p1, w.x, w.y)


def _ap_format_fence(f: _APFence) -> _Out:
    return _Out(frame=0, command=f.command, p=(f.p1, 0.0, 0.0, 0.0), x=f.lat, y=f.lng, autocontinue=0)


# --- PX4's storage (mission_item_s, mission_fence_point_s) -------------------------------------------

_PX4_GLOBAL_COMMANDS = frozenset({16, 17, 19, 21, 22, 31, 80, 201, 195, 84, 85, 4501, 5000, 5001, 5002, 5003,
                                  5004, 5100})
_PX4_MISSION_FRAME_COMMANDS = frozenset({177, 80, 201, 42600, 211, 178, 179, 189, 2003, 203, 204, 205, 1000,
                                         531, 1001, 2000, 2001, 2500, 2501, 200, 206, 260, 214, 530, 534, 3000,
                                         93, 20, 195, 197, 112, 114, 187})


@dataclass(frozen=True)
class _PX4Item:
    """mission_item_s as PX4 stores it (the fields format_mavlink_mission_item reads back)."""

    command: int
    frame: int
    lat: float = 0.0
    lon: float = 0.0
    altitude: float = 0.0
    relative: bool = False
    params: tuple[float, ...] = (0.0,) * 7  # MAV_FRAME_MISSION items and the per-command fields below
    autocontinue: int = 1


def _wrap_2pi(a: float) -> float:
    if not math.isfinite(a):
        return a
    return _f32(a % (2 * math.pi))


def _px4_parse(w: _Wire, *, mission_type: int) -> _PX4Item | int:
    """MavlinkMissionManager::parse_mavlink_mission_item in int mode, plus the fence/rally checks of
    handle_mission_item_both."""
    p, c = w.p, w.command
    if w.frame in (0, 3, 5, 6):
        if c not in _PX4_GLOBAL_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
        f = [0.0] * 7
        yaw = _wrap_2pi(_f32(math.radians(p[3])))
        if c == 16:
            f[0], f[1], f[3] = _f32(p[0]), _f32(p[1]), yaw
        elif c == 17:
            f[2], f[3] = _f32(p[2]), yaw
        elif c == 19:
            f[0], f[1], f[2], f[3] = _f32(p[0]), float(p[1] > 0), _f32(p[2]), float(p[3] > 0)
        elif c == 21:
            f[1], f[3] = _f32(p[1]), yaw
        elif c in (22, 84, 85):
            f[3] = yaw
        elif c == 31:
            f[0], f[1], f[3] = float(p[0] > 0), _f32(p[1]), float(p[3] > 0)
        elif c in (5001, 5002):
            f[0] = float(_u16(_f32(p[0] + 0.5)))
        elif c in (5003, 5004):
            f[0] = _f32(p[0])
        item = _PX4Item(command=c, frame=w.frame, lat=w.x * 1e-7, lon=w.y * 1e-7, altitude=_f32(w.z),
                        relative=w.frame in (3, 6), params=tuple(f),
                        autocontinue=w.autocontinue if mission_type != _FENCE else 0)
    elif w.frame == 2:
        if c not in _PX4_MISSION_FRAME_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
        item = _PX4Item(command=c, frame=2, params=(_f32(p[0]), _f32(p[1]), _f32(p[2]), _f32(p[3]),
                                                    _f32(float(w.x)), _f32(float(w.y)), _f32(w.z)),
                        autocontinue=w.autocontinue)
    else:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    fence_cmds, rally_cmds = {5001, 5002, 5003, 5004}, {5100}
    if mission_type == _MISSION and c in fence_cmds | rally_cmds:
        return _ERR  # "check that we don't get a wrong item"
    if mission_type == _FENCE and c in (5001, 5002) and item.params[0] < 3:
        return _ERR  # "Fence: too few vertices"
    return item


def _px4_format(it: _PX4Item, *, mission_type: int) -> _Out:
    """MavlinkMissionManager::format_mavlink_mission_item in int mode."""
    f = it.params
    if it.frame == 2:
        return _Out(frame=2, command=it.command, p=(f[0], f[1], f[2], f[3]), x=int(round(f[4])),
                    y=int(round(f[5])), z=f[6], autocontinue=it.autocontinue)
    p = [0.0, 0.0, 0.0, 0.0]
    deg = _f32(math.degrees(f[3])) if math.isfinite(f[3]) else f[3]
    c = it.command
    if c == 16:
        p = [f[0], f[1], 0.0, deg]
    elif c == 17:
        p = [0.0, 0.0, f[2], deg]
    elif c == 19:
        p = [f[0], f[1], f[2], f[3]]
    elif c == 21:
        p = [0.0, f[1], 0.0, deg]
    elif c in (22, 84, 85):
        p[3] = deg
    elif c == 31:
        p = [f[0], f[1], 0.0, f[3]]
    elif c in (5001, 5002, 5003, 5004):
        p[0] = f[0]
    relative = it.relative and mission_type != _FENCE  # a fence point keeps no altitude mode
    return _Out(frame=6 if relative else 5, command=c, p=(p[0], p[1], p[2], p[3]),
                x=int(round(it.lat * 1e7)), y=int(round(it.lon * 1e7)), z=it.altitude,
                autocontinue=it.autocontinue)


def _out_to_item(o: _Out, seq: int, mission_type: int) -> MissionItem:
    """A `MissionItem` (degrees as floats) of what the vehicle sends back, for tests and the flight."""
    scale = 1e7 if o.frame in (0, 3, 5, 6, 10, 11) else 1.0
    return MissionItem(seq=seq, command=o.command, params=(*o.p, o.x / scale, o.y / scale, o.z), frame=o.frame,
                       current=o.current, autocontinue=o.autocontinue, mission_type=mission_type)


# --- checks the old simulated vehicle made, kept for callers that validate items ---------------------

def _has_position(command: int) -> bool:
    return (16 <= command <= 95 and command not in (20, 93)) or 5000 <= command < 5200


def validate_item(item: MissionItem, *, firmware: str = "ardupilot") -> int | None:
    """The MAV_MISSION_RESULT error ``firmware`` answers for ``item`` when it arrives at seq 1 of a
    mission_type's upload, or None when it is stored (PX4 checks positions only when a mission is
    activated, so it accepts what ArduPilot refuses as INVALID_PARAM5_X…7).

    Examples
    --------
    >>> far_north = MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 91.0, 8.5, 30))
    >>> validate_item(far_north, firmware="ardupilot") == mavlink.MAV_MISSION_INVALID_PARAM5_X
    True
    >>> validate_item(far_north, firmware="px4") is None  # PX4's feasibility check comes later
    True
    """
    lat, lon = item.params[4], item.params[5]
    scale = 1.0 if int(item.frame) == 2 else 1e7
    xy = []
    for v, code in ((lat, mavlink.MAV_MISSION_INVALID_PARAM5_X), (lon, mavlink.MAV_MISSION_INVALID_PARAM6_Y)):
        if math.isnan(v):
            xy.append(0)
        elif not math.isfinite(v) or not -(2**31) <= round(v * scale) < 2**31:
            return code  # not even encodable as MISSION_ITEM_INT's int32
        else:
            xy.append(int(round(v * scale)))
    w = _Wire(seq=1, frame=int(item.frame), command=int(item.command), current=0,
              autocontinue=int(item.autocontinue), p=(item.params[0], item.params[1], item.params[2],
                                                       item.params[3]),
              x=xy[0], y=xy[1], z=item.params[6], mission_type=int(item.mission_type))
    out = _parse(firmware, w)
    return out if isinstance(out, int) else None


_AP_PARSE: dict[int, Callable[[_Wire], Any]] = {_MISSION: _ap_parse_mission, _FENCE: _ap_parse_fence,
                                                _RALLY: _ap_parse_rally}
_AP_FORMAT: dict[int, Callable[[Any], _Out]] = {_MISSION: _ap_format_mission, _FENCE: _ap_format_fence,
                                               _RALLY: _ap_format_rally}


def _parse(firmware: str, w: _Wire) -> Any:
    if firmware == "ardupilot":
        return _AP_PARSE[w.mission_type](w)
    return _px4_parse(w, mission_type=w.mission_type)


def _format(firmware: str, record: Any, mission_type: int) -> _Out:
    if firmware == "ardupilot":
        return _AP_FORMAT[mission_type](record)
    return _px4_format(record, mission_type=mission_type)


def _crc(records: list[Any]) -> int:
    """An opaque id of a stored list (PX4 sends one; this dialect has no field for it)."""
    return zlib.crc32(repr(records).encode()) & 0xFFFFFFFF


# --- the vehicle ---------------------------------------------------------------------------------------

@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: tuple[int, int]
    expected: int = 0  # ArduPilot request_i / PX4 _transfer_seq
    buffer: list[Any] = field(default_factory=list)  # PX4's inactive storage, ArduPilot's fence
    last_rx: float = 0.0
    last_request: float = 0.0


@dataclass
class _Download:
    mission_type: int
    partner: tuple[int, int]
    count: int
    seq: int = 0  # PX4 _transfer_seq
    last_rx: float = 0.0


class SimVehicle:
    """The vehicle end of a link; run it in a thread or on a virtual clock (`start`/`stop`, or
    ``with``), or blocking (`run`).

    Parameters
    ----------
    link
        The vehicle's end; its source system/component are the vehicle's MAVLink address.
    firmware
        ``"ardupilot"`` or ``"px4"``: whose rules and timings it plays (module doc).
    settings
        ``ardupilot_request_period``, ``vehicle_upload_timeout``, ``px4_request_period``,
        ``px4_protocol_timeout``, ``vehicle_capacity``.
    home
        (lat, lon, alt AMSL). None: the firmware's SITL home until a mission arrives while on the ground,
        then where that mission starts (ArduPilot's planned home at seq 0, else its first position), so
        a mission planned anywhere can be flown.
    profile
        Flight speed limits; default from ``settings`` (cruise, climb, descent speed).
    fly
        Start flying after every accepted mission upload.
    time_scale
        Simulated seconds per real second while flying.
    log
        MCAP file for each flight's track; None = a new file under ``sim_logs/flights/`` per flight,
        False = no log.
    on_flight_end
        Called with the track-log path (or None) when a flight ends.

    Examples
    --------
    ArduPilot on a virtual-clock link pair (no thread, no wall time spent waiting): seq 0 reads back as
    the vehicle's home, a waypoint keeps only param1 (hold seconds) and its altitude in whole
    centimetres:

    >>> from ground_station.link import VirtualClock, memory_pair
    >>> from ground_station.protocol import MissionClient
    >>> from missionplanner.mission.items import MissionItem
    >>> gcs_end, vehicle_end = memory_pair(clock=VirtualClock(), latency=0.03)
    >>> hold = MissionItem(seq=1, command=16, params=(5, 2.5, 0, 0, 60.1701, 24.9402, 50.005))
    >>> with SimVehicle(vehicle_end, firmware="ardupilot", home=(60.17, 24.94, 12.0)) as vehicle:
    ...     client = MissionClient(gcs_end)
    ...     info = client.wait_heartbeat()
    ...     report = client.upload([MissionItem(seq=0, command=16), hold])
    ...     kept = vehicle.stored()
    >>> info.firmware, report.count
    ('ardupilot', 2)
    >>> [(it.seq, it.params[:2], round(it.lat, 7), round(it.alt, 3)) for it in kept]
    [(0, (0.0, 0.0), 60.17, 12.0), (1, (5.0, 0.0), 60.1701, 50.0)]
    """

    def __init__(self, link: Link, *, firmware: str = "ardupilot", settings: Settings = DEFAULT,
                 home: tuple[float, float, float] | None = None, profile: FlightProfile | None = None,
                 fly: bool = False, time_scale: float = 1.0, log: str | Path | bool | None = None,
                 on_flight_end: Callable[[Path | None], None] | None = None) -> None:
        if firmware not in DEFAULT_HOMES:
            raise InputError(f"unknown firmware {firmware!r}; use 'ardupilot' or 'px4'")
        if not (math.isfinite(time_scale) and time_scale > 0):
            raise InputError(f"time scale must be a positive number, got {time_scale}")
        self.link = link
        self.clock = link.clock
        self.firmware = firmware
        self.settings = settings
        self.home: tuple[float, float, float] = tuple(home) if home is not None else DEFAULT_HOMES[firmware]  # type: ignore[assignment]
        self._home_fixed = home is not None
        self.profile = profile or FlightProfile.from_settings(settings)
        self.fly_after_upload = fly
        self.time_scale = float(time_scale)
        self.log = log
        self.on_flight_end = on_flight_end
        self.autopilot = (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if firmware == "ardupilot"
                          else mavlink.MAV_AUTOPILOT_PX4)
        # firmware records per mission_type; ArduPilot's mission list includes the home slot 0
        self._store: dict[int, list[Any]] = {0: [], 1: [], 2: []}
        if firmware == "ardupilot":
            self._store[0] = [_APCommand(id=16)]  # slot 0: read back as home, whatever it holds
        self.current = 1 if firmware == "ardupilot" else 0
        self.upload: _Upload | None = None
        self.download: _Download | None = None
        self._px4_done: tuple[int, tuple[int, int], int] | None = None  # type, partner, _transfer_seq of the last upload
        self.flight: Flight | None = None
        self.last_flight: Flight | None = None
        self.flight_logs: list[Path] = []
        self.reached: list[int] = []
        self.counts: dict[str, int] = {}
        self._t_boot = self.clock.monotonic()
        self._next_heartbeat = 0.0
        self._flight_wall0 = 0.0
        self._flight_unix0 = 0
        self._flight_events: list[tuple[float, str, int]] = []
        self._next_position = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    # --- identity and helpers --------------------------------------------------------------------
    @property
    def system(self) -> int:
        return self.link.source_system

    @property
    def component(self) -> int:
        return self.link.source_component

    @property
    def missions(self) -> dict[int, list[MissionItem]]:
        """What a download of each mission_type gives now (``stored``), by type."""
        return {t: self.stored(t) for t in (0, 1, 2)}

    def _home_out(self) -> _Out:
        lat, lon, alt = self.home
        return _Out(frame=0, command=16, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)),
                    z=_f32(_i32(_f32(alt * 100.0)) / 100.0))

    def _out(self, mtype: int, seq: int) -> _Out:
        """Item ``seq`` of ``mtype`` as a download gives it."""
        if self.firmware == "ardupilot" and mtype == _MISSION and seq == 0:
            o = self._home_out()
        else:
            o = _format(self.firmware, self._store[mtype][seq], mtype)
        if mtype == _MISSION:
            if self.firmware == "ardupilot":
                rec = self._store[0][seq]
                o.current = int(rec.id == self.current)  # as get_item compares cmd.id with the nav index
            else:
                o.current = int(seq == self.current)
        return o

    def stored(self, mission_type: int = MISSION_TYPE.MISSION) -> list[MissionItem]:
        """The items of one mission_type as a download would give them now (ArduPilot: home at 0)."""
        mtype = int(mission_type)
        return [_out_to_item(self._out(mtype, k), k, mtype) for k in range(len(self._store[mtype]))]

    def preload(self, mission_type: int, items: list[MissionItem]) -> None:
        """Store wire items as if uploaded (no protocol): a vehicle that already holds a mission."""
        recs = []
        for it in items:
            lat, lon = it.params[4], it.params[5]
            x = 0 if math.isnan(lat) else int(round(lat * (1e7 if it.frame != 2 else 1)))
            y = 0 if math.isnan(lon) else int(round(lon * (1e7 if it.frame != 2 else 1)))
            w = _Wire(seq=it.seq, frame=it.frame, command=it.command, current=0, autocontinue=it.autocontinue,
                      p=(it.params[0], it.params[1], it.params[2], it.params[3]), x=x, y=y, z=it.params[6],
                      mission_type=int(mission_type))
            rec = _parse(self.firmware, w)
            if isinstance(rec, int):
                raise InputError(f"preload: item {it.seq} refused with {rec}")
            recs.append(rec)
        self._store[int(mission_type)] = recs

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def _send(self, msg: Any) -> None:
        self.link.send(msg)

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int) -> None:
        self._count(f"ack_{result}")
        self._send(self.link.mav.mission_ack_encode(partner[0], partner[1], result, mission_type))

    def _request(self, up: _Upload) -> None:
        up.last_request = self.clock.monotonic()
        ps, pc = up.partner
        if self.firmware == "ardupilot":
            self._send(self.link.mav.mission_request_encode(ps, pc, up.expected, up.mission_type))
        else:
            self._send(self.link.mav.mission_request_int_encode(ps, pc, up.expected, up.mission_type))
        self._count("requests")

    def _mission_total(self) -> int:
        n = len(self._store[0])
        return max(n - 1, 0) if self.firmware == "ardupilot" else n

    def _mission_current(self) -> None:
        total = self._mission_total()
        state = (mavlink.MISSION_STATE_ACTIVE if self.flight is not None else
                 mavlink.MISSION_STATE_NO_MISSION if total == 0 else mavlink.MISSION_STATE_NOT_STARTED)
        self._send(self.link.mav.mission_current_encode(self.current, total, state, 0))

    def _heartbeat(self) -> None:
        flying = self.flight is not None
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if flying else 0)
        status = mavlink.MAV_STATE_ACTIVE if flying else mavlink.MAV_STATE_STANDBY
        self._send(self.link.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, self.autopilot, mode, 0, status))

    # --- message handling -------------------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        """React to one received message."""
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, self.system):
            self._count("ignored")
            return
        tc = getattr(msg, "target_component", None)
        if tc is not None and tc not in (0, self.component, 190):  # PX4 also takes MISSIONPLANNER's id
            self._count("ignored")
            return
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is not None:
            handler(msg, partner)

    def _capacity_ok(self, mtype: int, count: int) -> bool:
        return count <= self.settings.vehicle_capacity + (1 if self.firmware == "ardupilot" and mtype == 0 else 0)

    def _on_mission_count(self, msg: Any, partner: tuple[int, int]) -> None:
        mtype, count = int(msg.mission_type), int(msg.count)
        if mtype not in self._store:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        now = self.clock.monotonic()
        if self.firmware == "ardupilot":
            up = self.upload
            if up is not None and up.mission_type == mtype:
                if up.partner != partner:
                    self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
                    return
                self._count("restarts")  # the same partner may start over
                self.upload = None
            if not self._capacity_ok(mtype, count):
                self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, mtype)
                return
            if mtype in (_MISSION, _RALLY):
                keep = max(count, 1) if mtype == _MISSION else count
                del self._store[mtype][keep:]  # truncate(packet): the old mission is cut at once
            if count == 0:
                if mtype == _FENCE:
                    self._store[_FENCE] = []
                self._ack(partner, _OK, mtype)
                return
            self.upload = _Upload(mission_type=mtype, count=count, partner=partner, last_rx=now)
            self._request(self.upload)
            return
        # PX4
        up = self.upload
        if self.download is not None:
            self._ack(partner, _ERR, mtype)  # "IGN MISSION_COUNT: Busy"
            return
        if up is not None:
            if up.partner != partner:
                self._ack(partner, _ERR, mtype)
                return
            up.last_rx = now
            if up.expected == 0:
                self._request(up)  # "looks like our MISSION_REQUEST was lost, try again"
            else:
                self._ack(partner, _ERR, mtype)  # busy, already receiving; the transfer goes on
            return
        if not self._capacity_ok(mtype, count):
            self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, mtype)
            return
        if count == 0:
            self._store[mtype] = []
            self._ack(partner, _OK, mtype)
            return
        self.upload = _Upload(mission_type=mtype, count=count, partner=partner, last_rx=now)
        self._px4_done = None
        self._request(self.upload)

    def _on_mission_item_int(self, msg: Any, partner: tuple[int, int]) -> None:
        self._on_item(_Wire.of(msg, firmware=self.firmware), partner)

    def _on_mission_item(self, msg: Any, partner: tuple[int, int]) -> None:
        self._on_item(_Wire.of(msg, firmware=self.firmware), partner)

    def _on_item(self, w: _Wire, partner: tuple[int, int]) -> None:
        if self.firmware == "ardupilot":
            self._ap_item(w, partner)
        else:
            self._px4_item(w, partner)

    def _ap_item(self, w: _Wire, partner: tuple[int, int]) -> None:
        mtype = w.mission_type
        if mtype not in self._store:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if mtype == _MISSION and w.current in (2, 3):
            # GCS_Common handle_mission_item: a guided-mode waypoint or an altitude change, not an item
            cmd = _ap_parse_mission(w)
            result = cmd if isinstance(cmd, int) else (_OK if w.current == 3 or self.flight is not None else _ERR)
            self._count("guided_requests")
            self._ack(partner, result, mtype)
            return
        up = self.upload
        if up is None or up.mission_type != mtype:
            self._count("item_not_receiving")
            self._ack(partner, _ERR, mtype)  # "if (!prot->receiving) send MAV_MISSION_ERROR"
            return
        if w.seq != up.expected:
            self._count("out_of_sequence")
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        if partner != up.partner:
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
            return
        rec = _AP_PARSE[mtype](w)
        if isinstance(rec, int):
            self.upload = None
            self._ack(partner, rec, mtype)
            return
        store = self._store[mtype]
        if mtype == _FENCE:
            up.buffer.append(rec)  # AC_PolyFence: written on completion
        elif w.seq < len(store):
            store[w.seq] = rec  # replace_item: written through
        else:
            store.append(rec)  # append_item
        up.last_rx = self.clock.monotonic()
        up.expected += 1
        if up.expected < up.count:
            self._request(up)
            return
        if mtype == _FENCE:
            self._store[_FENCE] = list(up.buffer)
        self.upload = None
        self._count("uploads")
        self._ack(partner, _OK, mtype)
        self._after_mission_upload(mtype)

    def _px4_item(self, w: _Wire, partner: tuple[int, int]) -> None:
        up = self.upload
        mtype = w.mission_type
        if up is not None and partner != up.partner:
            return  # "REJ. MIS ITEM: partner id mismatch"
        if up is not None:
            if mtype != up.mission_type:
                self._ack(partner, _ERR, mtype)
                return
            up.last_rx = self.clock.monotonic()
            if w.seq != up.expected:
                self._count("out_of_sequence")
                return  # "Item sequence not expected, ignore item"
        else:
            done = self._px4_done
            if self.download is None and done is not None and done[0] == mtype and done[1] == partner \
                    and done[2] == w.seq + 1:
                self._count("reacked_last_item")
                self._ack(partner, _OK, mtype)  # the GCS did not receive the last ACK
            else:
                self._count("item_not_receiving")
                self._ack(partner, _ERR, mtype)
            return
        rec = _px4_parse(w, mission_type=mtype)
        if isinstance(rec, int):
            self.upload = None
            self._ack(partner, rec, mtype)
            return
        up.buffer.append(rec)
        up.expected = w.seq + 1
        if up.expected < up.count:
            self._request(up)
            return
        self._store[mtype] = list(up.buffer)  # committed only now: double-buffered
        self.upload = None
        self._px4_done = (mtype, partner, up.count)
        self._count("uploads")
        self._ack(partner, _OK, mtype)
        self._after_mission_upload(mtype)

    def _after_mission_upload(self, mtype: int) -> None:
        if mtype != _MISSION:
            return
        if not self._home_fixed and self.flight is None:
            self._place_at(self.stored(_MISSION))
        self.current = 1 if self.firmware == "ardupilot" else 0
        self._mission_current()
        if self.fly_after_upload and self.flight is None:
            self.start_flight()

    def _place_at(self, items: list[MissionItem]) -> None:
        """Without a given home, stand where the mission starts, as a SITL started there would: the
        first item with a position; the altitude stays."""
        first = 1 if self.firmware == "ardupilot" else 0
        for it in items[first:]:
            if not _has_position(it.command) or it.frame == 2:
                continue
            if math.isfinite(it.lat) and math.isfinite(it.lon) and (it.lat, it.lon) != (0.0, 0.0):
                self.home = (it.lat, it.lon, self.home[2])
                return

    def _on_mission_ack(self, msg: Any, partner: tuple[int, int]) -> None:
        if self.firmware == "ardupilot":
            self._count("gcs_ack_ignored")  # GCS_Common has no handler for a ground station's ACK
            return
        mtype = int(msg.mission_type)
        dl = self.download
        if dl is not None and dl.partner == partner and dl.mission_type == mtype:
            self.download = None
            return
        up = self.upload
        if (up is not None and up.partner == partner and up.mission_type == mtype
                and int(msg.type) == mavlink.MAV_MISSION_OPERATION_CANCELLED):
            self.upload = None
            self._count("cancelled_by_gcs")

    def _on_mission_request_list(self, msg: Any, partner: tuple[int, int]) -> None:
        mtype = int(msg.mission_type)
        if mtype not in self._store:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        count = len(self._store[mtype])
        if self.firmware == "ardupilot":
            if self.upload is not None and self.upload.mission_type == mtype:
                self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
                return
            self._send(self.link.mav.mission_count_encode(partner[0], partner[1], count, mtype))
            return
        dl = self.download
        if dl is not None and dl.seq == dl.count:
            self.download = dl = None  # "maybe completed": a new list may start without the ACK
        if self.upload is not None or (dl is not None and (dl.partner != partner or dl.mission_type != mtype)):
            self._count("request_list_ignored")  # "Mission download request ignored, already active"
            return
        self.download = _Download(mission_type=mtype, partner=partner, count=count,
                                  last_rx=self.clock.monotonic())
        self._send(self.link.mav.mission_count_encode(partner[0], partner[1], count, mtype))

    def _serve(self, msg: Any, partner: tuple[int, int], *, as_int: bool) -> None:
        mtype, seq = int(msg.mission_type), int(msg.seq)
        if mtype not in self._store:
            if self.firmware == "px4":
                return
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        n = len(self._store[mtype])
        if self.firmware == "ardupilot":
            if as_int and self.upload is not None and self.upload.mission_type == mtype:
                self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
                return
            if seq >= n and not (mtype == _MISSION and seq == 0):
                if mtype == _MISSION:
                    self._send(self.link.mav.mission_count_encode(partner[0], partner[1], n, mtype))
                    self._ack(partner, _ERR, mtype)
                else:
                    self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
                return
        else:
            dl = self.download
            if dl is None or dl.partner != partner:
                return  # no transfer: silently ignored
            if dl.mission_type != mtype:
                return
            dl.last_rx = self.clock.monotonic()
            if seq == dl.seq and dl.seq < dl.count:
                dl.seq += 1
            elif seq != dl.seq - 1 or seq >= n:
                self.download = None
                self._count("download_aborted")
                self._ack(partner, _ERR, mtype)  # "Req. WP was unexpected"
                return
        o = self._out(mtype, seq)
        if as_int:
            self._send(self.link.mav.mission_item_int_encode(
                partner[0], partner[1], seq, o.frame, o.command, o.current, o.autocontinue,
                o.p[0], o.p[1], o.p[2], o.p[3], o.x, o.y, o.z, mtype))
        else:
            scale = 1e-7 if o.frame in (0, 3, 5, 6, 10, 11) else 1.0
            self._send(self.link.mav.mission_item_encode(
                partner[0], partner[1], seq, o.frame, o.command, o.current, o.autocontinue,
                o.p[0], o.p[1], o.p[2], o.p[3], o.x * scale, o.y * scale, o.z, mtype))

    def _on_mission_request_int(self, msg: Any, partner: tuple[int, int]) -> None:
        self._serve(msg, partner, as_int=True)

    def _on_mission_request(self, msg: Any, partner: tuple[int, int]) -> None:
        self._serve(msg, partner, as_int=False)

    def _clear(self, mtype: int) -> None:
        self._store[mtype] = [_APCommand(id=16)] if (self.firmware == "ardupilot" and mtype == 0) else []
        if mtype == 0:
            self.current = 1 if self.firmware == "ardupilot" else 0

    def _on_mission_clear_all(self, msg: Any, partner: tuple[int, int]) -> None:
        mtype = int(msg.mission_type)
        if self.firmware == "ardupilot":
            if mtype not in self._store:
                self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)  # also MAV_MISSION_TYPE_ALL
                return
            if self.upload is not None and self.upload.mission_type == mtype:
                self._ack(partner, _ERR, mtype)
                return
            self._clear(mtype)
            self._ack(partner, _OK, mtype)
            return
        if self.upload is not None or self.download is not None:
            self._count("clear_ignored")  # "IGN CLEAR CMD: Busy"
            return
        if mtype == mavlink.MAV_MISSION_TYPE_ALL:
            for t in self._store:
                self._clear(t)
        elif mtype in self._store:
            self._clear(mtype)
        else:
            self._ack(partner, _ERR, mtype)
            return
        self._ack(partner, _OK, mtype)

    def _set_current(self, seq: int) -> bool:
        n = len(self._store[0])
        if self.firmware == "ardupilot":
            if seq >= n or n == 1:
                return False
            seq = max(seq, 1)
        elif not 0 <= seq < n or self.upload is not None or self.download is not None:
            return False
        self.current = seq
        if self.flight is not None:
            self.flight.current = seq
            self.flight._advance_to_nav()
        return True

    def _on_mission_set_current(self, msg: Any, partner: tuple[int, int]) -> None:
        seq = int(msg.seq)
        if self._set_current(seq):
            if self.firmware == "ardupilot":
                total = self._mission_total()
                self._send(self.link.mav.mission_current_encode(seq, total, 0, 0))  # echoes the asked seq
            else:
                self._mission_current()

    def _on_command_long(self, msg: Any, partner: tuple[int, int]) -> None:
        cmd = int(msg.command)
        if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            self._on_request_message(msg, partner)
            return
        if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self._set_current(_u16(msg.param1))
            result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED
            self._send(self.link.mav.command_ack_encode(cmd, result, 0, 0, partner[0], partner[1]))
            if ok:
                self._mission_current()
            return
        if cmd != mavlink.MAV_CMD_MISSION_START:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        elif self.flight is not None:
            result = mavlink.MAV_RESULT_ACCEPTED
        else:
            result = mavlink.MAV_RESULT_ACCEPTED if self.start_flight() else mavlink.MAV_RESULT_DENIED
        self._send(self.link.mav.command_ack_encode(cmd, result, 0, 0, partner[0], partner[1]))

    def _on_request_message(self, msg: Any, partner: tuple[int, int]) -> None:
        """MAV_CMD_REQUEST_MESSAGE: HOME_POSITION is served (ACK, then the message); others are not."""
        wanted = int(msg.param1)
        if wanted != mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            self._send(self.link.mav.command_ack_encode(int(msg.command), mavlink.MAV_RESULT_UNSUPPORTED, 0, 0,
                                                        partner[0], partner[1]))
            return
        self._send(self.link.mav.command_ack_encode(int(msg.command), mavlink.MAV_RESULT_ACCEPTED, 0, 0,
                                                    partner[0], partner[1]))
        lat, lon, alt = self.home
        self._send(self.link.mav.home_position_encode(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0))

    # --- flight -----------------------------------------------------------------------------------
    def start_flight(self) -> bool:
        """Fly the stored mission from the current item; False when there is nothing to fly."""
        items = self.stored(0)
        start = max(self.current, 1 if self.firmware == "ardupilot" else 0)
        if not any(it.command in NAV_COMMANDS for it in items[start:]):
            return False
        self.flight = Flight(items, home=self.home, profile=self.profile, start=start, firmware=self.firmware)
        self.reached = []
        self._flight_wall0 = self.clock.monotonic()
        import time

        self._flight_unix0 = time.time_ns()
        self._flight_events = []
        self._next_position = 0.0
        return True

    def _position(self) -> None:
        f = self.flight
        assert f is not None
        p = f.track[-1]
        hdg = int(round(math.degrees(math.atan2(p.ve, p.vn)) % 360 * 100)) if (p.ve or p.vn) else 65535
        self._send(self.link.mav.global_position_int_encode(
            int((self.clock.monotonic() - self._t_boot) * 1000) & 0xFFFFFFFF,
            int(round(p.lat * 1e7)), int(round(p.lon * 1e7)), int(round(p.alt * 1000)),
            int(round(p.rel_alt * 1000)), int(round(p.vn * 100)), int(round(p.ve * 100)),
            int(round(-p.vu * 100)), hdg))

    def _fly(self, now: float) -> None:
        f = self.flight
        assert f is not None
        target = (now - self._flight_wall0) * self.time_scale
        dt = 0.1
        while not f.done and f.t + dt <= target:
            for kind, seq in f.step(dt):
                self._flight_events.append((f.t, kind, seq))
                if kind == "reached":
                    self.reached.append(seq)
                    self._send(self.link.mav.mission_item_reached_encode(seq))
                else:
                    self.current = min(seq, max(len(self._store[0]) - 1, 0))
                    self._mission_current()
        if now >= self._next_position or f.done:
            self._next_position = now + 0.1
            self._position()
        if f.done:
            path = self._write_track(f)
            self.last_flight = f
            self.flight = None
            self._mission_current()
            if self.on_flight_end is not None:
                self.on_flight_end(path)

    def _write_track(self, f: Flight) -> Path | None:
        if self.log is False:
            return None
        path = default_flight_log() if self.log is None or self.log is True else Path(self.log)
        mission = self.stored(0)[1:] if self.firmware == "ardupilot" else self.stored(0)
        plan = MissionPlan(mission=[it.with_seq(k) for k, it in enumerate(mission)], fence=self.stored(1),
                           rally=self.stored(2), home=self.home if self.firmware == "ardupilot" else None,
                           firmware=self.firmware)
        write_track_mcap(f.track, path, start_ns=self._flight_unix0, events=self._flight_events, home=self.home,
                         plan=plan, metadata={
            "firmware": self.firmware, "home": ",".join(map(repr, self.home)),
            "cruise_speed": repr(self.profile.cruise_speed), "climb_speed": repr(self.profile.climb_speed),
            "descent_speed": repr(self.profile.descent_speed), "time_scale": repr(self.time_scale),
            "reached": ",".join(map(str, f.reached))})
        self.flight_logs.append(path)
        return path

    # --- timers and loop --------------------------------------------------------------------------
    def _request_period(self) -> float:
        s = self.settings
        return s.ardupilot_request_period if self.firmware == "ardupilot" else s.px4_request_period

    def tick(self, now: float | None = None) -> None:
        """Periodic work: heartbeat, re-requests, stalled-transfer handling, flight."""
        now = self.clock.monotonic() if now is None else now
        s = self.settings
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self._heartbeat()
            self._mission_current()
            if self.flight is None:  # on the ground at home: ground stations want a position anyway
                lat, lon, alt = self.home
                self._send(self.link.mav.global_position_int_encode(
                    int((now - self._t_boot) * 1000) & 0xFFFFFFFF, int(round(lat * 1e7)), int(round(lon * 1e7)),
                    int(round(alt * 1000)), 0, 0, 0, 0, 65535))
        up = self.upload
        if up is not None:
            if self.firmware == "ardupilot":
                if now - up.last_rx > s.vehicle_upload_timeout:
                    self.upload = None
                    self._count("timed_out")
                    self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
                elif now - up.last_request > s.ardupilot_request_period:
                    self._request(up)
            else:
                if now - up.last_rx > s.px4_protocol_timeout:
                    self.upload = None  # "Operation timeout": dropped without a word
                    self._count("dropped")
                elif now - up.last_request > s.px4_request_period:
                    self._request(up)
        dl = self.download
        if dl is not None and now - dl.last_rx > s.px4_protocol_timeout:
            self.download = None
        if self.flight is not None:
            self._fly(now)

    def next_wakeup(self) -> float | None:
        """When `tick` next has something to do (for a virtual clock)."""
        s = self.settings
        times = [self._next_heartbeat]
        up = self.upload
        if up is not None:
            timeout = s.vehicle_upload_timeout if self.firmware == "ardupilot" else s.px4_protocol_timeout
            times += [up.last_rx + timeout + 1e-9, up.last_request + self._request_period() + 1e-9]
        if self.download is not None:
            times.append(self.download.last_rx + s.px4_protocol_timeout + 1e-9)
        if self.flight is not None:
            times.append(self.clock.monotonic() + min(0.1, 0.1 / self.time_scale))
        held = self.link.next_event()
        if held is not None:
            times.append(held)
        return min(times)

    def step(self, now: float) -> None:
        """Virtual-clock actor: handle what has arrived, then the periodic work."""
        msg = self.link.recv(timeout=0.0)
        while msg is not None:
            self.handle(msg)
            msg = self.link.recv(timeout=0.0)
        self.tick(now)

    def poll(self, timeout: float = 0.02) -> None:
        """Handle what arrives within ``timeout`` seconds, then do the periodic work."""
        msg = self.link.recv(timeout=timeout)
        while msg is not None:
            self.handle(msg)
            msg = self.link.recv(timeout=0.0)
        self.tick()

    def run(self, *, until: Callable[[], bool] | None = None) -> None:
        """Serve the link until `stop` is called (or ``until()`` is true)."""
        while not self._stop.is_set() and not (until is not None and until()):
            self.poll(0.005 if self.flight is not None or self.upload is not None else 0.02)

    def _run_thread(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # surfaced by stop() so a test sees it
            self.error = exc

    def start(self) -> SimVehicle:
        """Run in a daemon thread, or as an actor of the link's virtual clock."""
        clock = self.clock
        if getattr(clock, "virtual", False):
            clock.add_actor(self)  # type: ignore[attr-defined]
            return self
        self._stop.clear()
        self._thread = threading.Thread(target=self._run_thread, name=f"SimVehicle-{self.firmware}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread or leave the clock (and re-raise an error it hit)."""
        if getattr(self.clock, "virtual", False):
            self.clock.remove_actor(self)  # type: ignore[attr-defined]
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        if self.error is not None:
            err, self.error = self.error, None
            raise err

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
