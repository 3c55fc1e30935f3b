"""The mission item codec: `MissionItem` ↔ MISSION_ITEM_INT, frames, what each firmware keeps of an
item (for verify), and the checks every item passes before anything is sent.

The client (`ground_station.protocol.client`) sends and receives what this module encodes and decodes;
the simulated vehicle (`ground_station.vehicle`) has its own decoder, so that a codec bug cannot cancel
itself out in the tests.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Callable, Sequence
from typing import Any

from ground_station.link import Link, mavlink
from missionplanner.errors import InputError
from missionplanner.mission.items import MISSION_TYPE, MissionItem, MissionPlan

__all__ = [
    "FRAME_CLASS",
    "GLOBAL_FRAMES",
    "LOCAL_FRAMES",
    "MISSION_TYPE_NAMES",
    "OPTIONAL_POSITION_COMMANDS",
    "PLANE_TYPES",
    "POSITION_COMMANDS",
    "check_items",
    "compare_items",
    "decode_item",
    "encode_item",
    "item_problem",
    "plan_from_wire",
]

MISSION_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally", 255: "all"}
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
# Local frames carry x/y in metres × 1e4 in the _INT messages.
LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 20, 21, 22, 23, 24})
#: The only frame substitutions a vehicle may make (the _INT variant of a float frame, and back).
FRAME_CLASS = {0: 0, 5: 0, 3: 3, 6: 3, 10: 10, 11: 10}



def _xy_scale(frame: int) -> float:
    if frame in GLOBAL_FRAMES:
        return 1e7
    if frame in LOCAL_FRAMES:
        return 1e4
    return 1.0  # MAV_FRAME_MISSION: params 5/6 travel as plain integers


def _to_int32(value: float, scale: float) -> int:
    """x or y as MISSION_ITEM_INT's int32: ``value × scale`` rounded; NaN as 0, an empty x/y's default."""
    if math.isnan(value):
        return 0
    scaled = value * scale
    v = int(round(scaled)) if math.isfinite(scaled) else None
    if v is None or not -(2**31) <= v < 2**31:
        raise InputError(f"{value} does not fit MISSION_ITEM_INT's int32 (× {scale:g})")
    return v


#: MISSION_ITEM_INT's unsigned fields and their largest values (uint16 seq and command, uint8 the rest).
_UINT_FIELDS = {"seq": 0xFFFF, "command": 0xFFFF, "frame": 0xFF, "current": 0xFF, "autocontinue": 0xFF,
                "mission_type": 0xFF}


@functools.cache
def _xy_unused(command: int) -> bool:
    """Whether the MAVLink spec marks a command's param5 and param6 (x, y) empty or reserved."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    if entry is None:
        return False  # unknown to the dialect: its x/y may be a position
    words = (entry.param.get(k, "").split(maxsplit=1) for k in (5, 6))
    return all(not w or w[0].strip(".").lower() in ("empty", "reserved") for w in words)


def _wire_xy(item: MissionItem, target_system: int, target_component: int) -> tuple[int, int]:
    """x and y as int32, after checking that every field of ``item`` fits MISSION_ITEM_INT.

    pymavlink checks nothing until it packs the frame, and then fails with struct.error or
    OverflowError deep inside `Link.send`; this names the item and the field instead.
    """
    where = f"mission item {item.seq} (command {int(item.command)})"
    for name, top in _UINT_FIELDS.items():
        value = int(getattr(item, name))
        if not 0 <= value <= top:
            raise InputError(f"{where}: {name} {value} is outside MISSION_ITEM_INT's 0…{top}")
    for name, value in (("target system", target_system), ("target component", target_component)):
        if not 0 <= int(value) <= 0xFF:
            raise InputError(f"{where}: {name} {value} is outside 0…255")
    for k in (0, 1, 2, 3, 6):
        try:
            struct.pack("<f", item.params[k])  # NaN and ±inf pack; finite values beyond float32 do not
        except OverflowError:
            raise InputError(f"{where}: param{k + 1} {item.params[k]!r} is beyond float32 (±3.4e38), "
                             "the type MISSION_ITEM_INT carries it in") from None
    scale = _xy_scale(int(item.frame))
    xy: list[int] = []
    for k, name in ((4, "x"), (5, "y")):
        coordinate = item.params[k]
        if math.isnan(coordinate) and scale != 1.0 and not _xy_unused(int(item.command)):
            raise InputError(f"{where}: {name} (param{k + 1}) is NaN, but it is a position and "
                             "MISSION_ITEM_INT's int32 has no 'unset' (0 would be 0°N 0°E); give the position")
        try:
            xy.append(_to_int32(coordinate, scale))
        except InputError as e:
            raise InputError(f"{where}: {name} (param{k + 1}) {e}") from None
    return xy[0], xy[1]


def encode_item(link: Link, item: MissionItem, *, target_system: int, target_component: int) -> Any:
    """A MISSION_ITEM_INT message for ``item``; `InputError` for a field the message cannot carry."""
    x, y = _wire_xy(item, target_system, target_component)
    p = item.params
    return link.mav.mission_item_int_encode(
        target_system, target_component, int(item.seq), int(item.frame), int(item.command),
        int(item.current), int(item.autocontinue), p[0], p[1], p[2], p[3], x, y, p[6], int(item.mission_type))


def decode_item(msg: Any) -> MissionItem:
    """A `MissionItem` from MISSION_ITEM_INT (x/y scaled back to degrees) or MISSION_ITEM."""
    if msg.get_type() == "MISSION_ITEM_INT":
        scale = _xy_scale(int(msg.frame))
        x, y = msg.x / scale, msg.y / scale
    else:
        x, y = msg.x, msg.y
    return MissionItem(seq=int(msg.seq), command=int(msg.command),
                       params=(msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z),
                       frame=int(msg.frame), current=int(msg.current), autocontinue=int(msg.autocontinue),
                       mission_type=int(getattr(msg, "mission_type", 0)))


def _f32(v: float) -> float:
    try:
        return float(struct.unpack("<f", struct.pack("<f", v))[0])
    except OverflowError:
        return math.copysign(math.inf, v)


def _same_float(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return _f32(a) == _f32(b)


# --- what each firmware keeps of an item (for verify) ----------------------------------------------
#
# A firmware does not give back what it was sent: it stores each item in its own structure and rebuilds
# a MISSION_ITEM_INT from that. Verify compares only what the firmware keeps, in the form it keeps it
# (the simulated vehicle, `ground_station.vehicle`, implements the same sources independently):
#
# ArduPilot (copter; AP_Mission::mavlink_int_to_mission_cmd / mission_cmd_to_mavlink_int): a position as
# int32 1e-7 degrees and the altitude as int32 centimetres (float × 100, truncated); of the params only
# those of `_AP_KEPT`, converted to the integer type of its storage; commands without a position lose
# x/y/z and the frame; autocontinue is always read back as 1. Rally points keep x/y and the altitude in
# whole metres; fence items x/y and param1 (vertex count as uint8, radius as float).
# ArduPlane packs NAV_WAYPOINT's param2/param3 (acceptance radius, pass-by distance) into one 16-bit
# field as two bytes; this client does not claim to verify Plane missions beyond x/y/z.
#
# PX4 (mavlink_mission.cpp parse/format_mavlink_mission_item): position as double degrees (exact after
# the int32 round trip), altitude as float; the params of `_PX4_KEPT`; yaw (param4) wrapped to 0…360°;
# commands in MAV_FRAME_MISSION keep params 1–7 as floats; autocontinue kept (not for fence points).

def _u16(v: float) -> float:
    return 0.0 if math.isnan(v) else float(max(0, min(65535, int(v)))) if math.isfinite(v) else (
        65535.0 if v > 0 else 0.0)


def _u8(v: float) -> float:
    return 0.0 if math.isnan(v) else float(max(0, min(255, int(v)))) if math.isfinite(v) else (
        255.0 if v > 0 else 0.0)


def _i16(v: float) -> float:
    return 0.0 if not math.isfinite(v) else float(max(-32768, min(32767, int(v))))


def _i8(v: float) -> float:
    return 0.0 if not math.isfinite(v) else float(max(-128, min(127, int(v))))


def _sign1(v: float) -> float:
    return -1.0 if v < 0 else 1.0


def _positive(v: float) -> float:
    return 1.0 if v > 0 else 0.0


def _signed_u16(v: float) -> float:
    return math.copysign(_u16(abs(v)), -1.0 if v < 0 else 1.0) if math.isfinite(v) else 0.0


_KEEP = Callable[[float], float]
_AP_LOCATION = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 92, 94, 179, 189, 191, 201})
_AP_KEPT: dict[int, dict[int, _KEEP]] = {
    16: {0: _u16}, 22: {0: _u16}, 82: {0: _u16}, 30: {0: _u16}, 179: {0: _u16}, 201: {0: _u16},
    176: {0: _u16}, 207: {0: _u16}, 208: {0: _u16},
    17: {2: _signed_u16}, 19: {0: _u16, 2: _sign1, 3: _positive}, 21: {0: _u16, 3: _sign1},
    18: {0: lambda v: float(int(_u16(v)) & 0xFF), 2: lambda v: _signed_u16(float(int(_u16(abs(v))) & 0xFF)),
         3: _positive},
    31: {1: _signed_u16, 3: _positive},
    20: {}, 84: {}, 85: {}, 189: {}, 191: {},
    93: {0: _f32, 1: _u8, 2: _u8, 3: _u8}, 112: {0: _f32}, 114: {0: _f32}, 206: {0: _f32},
    115: {0: _f32, 1: _f32, 2: _i8, 3: _u8}, 177: {0: _u16, 1: _i16}, 178: {0: _u8, 1: _f32, 2: _u8},
    181: {0: _u8, 1: _u8}, 211: {0: _u8, 1: _u8}, 182: {0: _u8, 1: _i16, 2: _f32}, 183: {0: _u8, 1: _u16},
    184: {0: _u8, 1: _u16, 2: _i16, 3: _f32}, 205: {0: _f32, 1: _f32, 2: _f32},
}
_YAW = "yaw"
_PX4_KEPT: dict[int, dict[int, Any]] = {
    16: {0: _f32, 1: _f32, 3: _YAW}, 17: {2: _f32, 3: _YAW}, 19: {0: _f32, 1: _positive, 2: _f32, 3: _positive},
    21: {1: _f32, 3: _YAW}, 22: {3: _YAW}, 84: {3: _YAW}, 85: {3: _YAW}, 31: {0: _positive, 1: _f32, 3: _positive},
    5001: {0: lambda v: float(int(_u16(_f32(v + 0.5))))}, 5002: {0: lambda v: float(int(_u16(_f32(v + 0.5))))},
    5003: {0: _f32}, 5004: {0: _f32}, 5000: {}, 5100: {}, 201: {}, 80: {}, 195: {}, 4501: {},
}


def _ap_alt(z: float) -> float:
    """ArduPilot's int32 centimetres of an altitude, as it reads it back (float32 metres)."""
    if not math.isfinite(z):
        return z
    cm = int(_f32(_f32(z) * _f32(100.0)))
    return _f32(cm / 100.0)


def _same_yaw(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    d = (a - b) % 360.0
    return min(d, 360.0 - d) < 1e-3


def _ap_frame(frame: int) -> int:
    """ArduPilot's altitude mode of a frame: absolute (0, 2, 5), relative (3, 6), terrain (10, 11)."""
    return {2: 0, 5: 0, 6: 3, 11: 10}.get(frame, frame)


def _frame_class(frame: int) -> int:
    return FRAME_CLASS.get(frame, frame)


def _byte_capped(v: float) -> float:
    return min(255.0, _u16(v))


# ArduPlane (AP_Mission, APM_BUILD_ArduPlane): p1 = pass-by << 8 | acceptance radius, each capped at 255
_AP_PLANE_KEPT: dict[int, dict[int, _KEEP]] = {**_AP_KEPT, 16: {1: _byte_capped, 2: _byte_capped}}

#: MAV_TYPE values of fixed-wing and VTOL aircraft (ArduPlane)
PLANE_TYPES = frozenset({1, 19, 20, 21, 22, 23, 24, 25})


def _diff_kept(exp: MissionItem, act: MissionItem, firmware: str, where: str, diffs: list[str], *,
               plane: bool = False) -> None:
    """The differences between what ``firmware`` keeps of ``exp`` and ``act``, its read-back."""
    c, mt = int(exp.command), int(exp.mission_type)
    p, q = exp.params, act.params
    scale = _xy_scale(int(exp.frame))

    def xy() -> None:
        for k, name in ((4, "x"), (5, "y")):
            if _to_int32(p[k], scale) != int(round(q[k] * scale)) if math.isfinite(q[k]) else True:
                diffs.append(f"{where}: {name} {q[k]!r} ≠ {p[k]!r}")

    def params(table: dict[int, Any], default_all: bool) -> None:
        for k in range(4):
            keep = table.get(k) if not default_all else _f32
            if keep is None:
                continue
            if keep == _YAW:
                if not _same_yaw(p[k], q[k]):
                    diffs.append(f"{where}: param{k + 1} (yaw) {q[k]!r} ≠ {p[k]!r}")
            elif not _same_float(keep(p[k]), q[k]):
                diffs.append(f"{where}: param{k + 1} {q[k]!r} ≠ {p[k]!r} (kept as {keep(p[k])!r})")

    if firmware == "ardupilot":
        if mt == MISSION_TYPE.RALLY:
            xy()
            if _i16(p[6]) != _i16(q[6]) or not math.isfinite(q[6]):
                diffs.append(f"{where}: z {q[6]!r} ≠ {p[6]!r} (kept in whole metres)")
            if _frame_class(act.frame) != _frame_class(exp.frame):
                diffs.append(f"{where}: frame {act.frame} ≠ {exp.frame}")
            return
        if mt == MISSION_TYPE.FENCE:
            xy()
            keep = _u8 if c in (5001, 5002) else _f32
            if not _same_float(keep(p[0]), q[0]):
                diffs.append(f"{where}: param1 {q[0]!r} ≠ {p[0]!r}")
            return
        table = (_AP_PLANE_KEPT if plane else _AP_KEPT).get(c)
        params(table or {}, default_all=table is None)
        if c in _AP_LOCATION:
            xy()
            if not _same_float(_ap_alt(p[6]), q[6]):
                diffs.append(f"{where}: param7 {q[6]!r} ≠ {p[6]!r} (kept as {_ap_alt(p[6])!r} m, whole cm)")
            if _ap_frame(act.frame) != _ap_frame(exp.frame):
                diffs.append(f"{where}: frame {act.frame} ≠ {exp.frame}")
        return
    # PX4
    if exp.frame == 2:
        params({}, default_all=True)
        for k, name in ((4, "x"), (5, "y")):
            if _f32(float(_to_int32(p[k], 1.0))) != _f32(q[k]):
                diffs.append(f"{where}: {name} {q[k]!r} ≠ {p[k]!r}")
        if not _same_float(p[6], q[6]):
            diffs.append(f"{where}: param7 {q[6]!r} ≠ {p[6]!r}")
        if act.frame != 2:
            diffs.append(f"{where}: frame {act.frame} ≠ {exp.frame}")
    else:
        params(_PX4_KEPT.get(c, {}), default_all=False)
        xy()
        if not _same_float(p[6], q[6]):
            diffs.append(f"{where}: param7 {q[6]!r} ≠ {p[6]!r}")
        if mt != MISSION_TYPE.FENCE and _frame_class(act.frame) != _frame_class(exp.frame):
            diffs.append(f"{where}: frame {act.frame} ≠ {exp.frame}")
    if mt != MISSION_TYPE.FENCE and act.autocontinue != exp.autocontinue:
        diffs.append(f"{where}: autocontinue {act.autocontinue} ≠ {exp.autocontinue}")


def compare_items(expected: Sequence[MissionItem], actual: Sequence[MissionItem], *,
                  skip_home: bool = False, firmware: str | None = None, plane: bool = False) -> list[str]:
    """Differences between uploaded and downloaded wire items, allowing only the legitimate ones.

    With ``firmware`` (``"ardupilot"`` or ``"px4"``), only what that firmware keeps of each item is
    compared, in the form it keeps it (see the table above `compare_items` in the source): ArduPilot's
    whole centimetres of altitude, a copter waypoint's param1 as a whole number of seconds, PX4's yaw
    modulo 360°, and so on; ``plane`` (ArduPlane) keeps a waypoint's params 2 and 3 as bytes (capped
    at 255) instead of param1. Without it, the strict comparison of a vehicle that keeps everything:
    frames 0≡5, 3≡6, 10≡11; latitude/longitude equal after the int32 encoding of the frame; params 1–4
    and z equal in float32 (NaN equals NaN). Always: command, seq, mission_type; never the ``current``
    flag; with ``skip_home`` (ArduPilot missions), anything at seq 0, which the vehicle overwrites
    with home.

    Returns
    -------
    list of str
        One line per difference; empty when the vehicle holds what was uploaded.

    Examples
    --------
    ArduPilot keeps a copter waypoint's hold time as whole seconds and its altitude in whole centimetres:

    >>> sent = MissionItem(seq=1, command=16, params=(2.7, 1.5, 0, float("nan"), 47.0, 8.0, 51.367))
    >>> held = MissionItem(seq=1, command=16, params=(2.0, 0, 0, 0, 47.0, 8.0, 51.36))
    >>> compare_items([sent], [held], firmware="ardupilot")
    []
    >>> compare_items([sent], [held])[0]
    'item 1: param1 2.0 ≠ 2.7'
    """
    diffs: list[str] = []
    if len(expected) != len(actual):
        diffs.append(f"{len(actual)} items on the vehicle, {len(expected)} uploaded")
    for exp, act in zip(expected, actual, strict=False):
        if skip_home and exp.seq == 0:
            continue
        where = f"item {exp.seq}"
        if act.seq != exp.seq:
            diffs.append(f"{where}: came back as seq {act.seq}")
        if act.command != exp.command:
            diffs.append(f"{where}: command {act.command} ≠ {exp.command}")
            continue
        if act.mission_type != exp.mission_type:
            diffs.append(f"{where}: mission_type {act.mission_type} ≠ {exp.mission_type}")
        if firmware is not None:
            _diff_kept(exp, act, firmware, where, diffs, plane=plane)
            continue
        if FRAME_CLASS.get(act.frame, act.frame) != FRAME_CLASS.get(exp.frame, exp.frame):
            diffs.append(f"{where}: frame {act.frame} ≠ {exp.frame}")
        if act.autocontinue != exp.autocontinue:
            diffs.append(f"{where}: autocontinue {act.autocontinue} ≠ {exp.autocontinue}")
        for k in (0, 1, 2, 3, 6):
            if not _same_float(exp.params[k], act.params[k]):
                diffs.append(f"{where}: param{k + 1} {act.params[k]!r} ≠ {exp.params[k]!r}")
        scale = _xy_scale(int(exp.frame))
        for k, name in ((4, "x"), (5, "y")):
            if _to_int32(exp.params[k], scale) != _to_int32(act.params[k], scale):
                diffs.append(f"{where}: {name} {act.params[k]!r} ≠ {exp.params[k]!r}")
    return diffs


# --- checks before anything is sent --------------------------------------------------------------

#: Commands whose x/y is a position that must be given (NaN, null or out of range is refused).
POSITION_COMMANDS = frozenset({16, 17, 18, 19, 31, 82, 5001, 5002, 5003, 5004, 5100})
#: Commands whose x/y need not be in range when given; NaN only where the spec's param5/6 are unused.
OPTIONAL_POSITION_COMMANDS = frozenset({21, 22, 84, 85, 201, 5000})


def item_problem(item: MissionItem) -> str | None:
    """Why ``item`` cannot go on the wire (or must not: a position-bearing command without a valid
    position), or None. Checked for every item before MISSION_COUNT, so nothing crashes mid-transfer.

    Examples
    --------
    >>> nan = float("nan")
    >>> item_problem(MissionItem(seq=1, command=16, params=(0, 0, 0, nan, 47.4, 8.5, 30)))  # None: fine
    >>> item_problem(MissionItem(seq=1, command=16, params=(0, 0, 0, 0, nan, 8.5, 30)))
    'latitude is missing (null/NaN) on command 16, which needs a position'
    >>> item_problem(MissionItem(seq=1, command=70000))
    'command 70000 is outside 0…65535'
    """
    c, f = item.command, item.frame
    for name, field_value, hi in (("command", c, 65535), ("frame", f, 255),
                                  ("autocontinue", item.autocontinue, 255),
                                  ("mission_type", item.mission_type, 255), ("seq", item.seq, 65535)):
        if not isinstance(field_value, int) or not 0 <= field_value <= hi:
            return f"{name} {field_value!r} is outside 0…{hi}"
    p = item.params
    for k in (0, 1, 2, 3, 6):
        if math.isfinite(p[k]) and abs(p[k]) > 3.4028234663852886e38:
            return f"param{k + 1} {p[k]!r} does not fit a float32"
    scale = _xy_scale(int(f))
    global_frame = f in GLOBAL_FRAMES
    for k, name, lim in ((4, "latitude", 90.0), (5, "longitude", 180.0)):
        v: float = p[k]
        if math.isnan(v):
            if global_frame and c in POSITION_COMMANDS:
                return f"{name} is missing (null/NaN) on command {c}, which needs a position"
            continue
        if not math.isfinite(v):
            return f"{name} {v!r} is not a number"
        if global_frame and (c in POSITION_COMMANDS or c in OPTIONAL_POSITION_COMMANDS) and abs(v) > lim:
            return f"{name} {v!r} is outside ±{lim:g}°"
        if not -(2**31) <= round(v * scale) < 2**31:
            return f"{'x' if k == 4 else 'y'} {v!r} does not fit MISSION_ITEM_INT's int32 (× {scale:g})"
    if global_frame and c in POSITION_COMMANDS | OPTIONAL_POSITION_COMMANDS and not math.isfinite(p[6]):
        return f"altitude {p[6]!r} is not a number on command {c}"
    # whatever the encoder would refuse mid-transfer (e.g. NaN x/y on a take-off: 0,0 is "here" only on
    # ArduPilot, Null Island on PX4) is refused here, before MISSION_COUNT, by the same rule
    try:
        _wire_xy(item, 1, 1)
    except InputError as e:
        return str(e)
    return None


def check_items(items: Sequence[MissionItem]) -> None:
    """Raise `InputError` naming the first item that `item_problem` refuses."""
    for it in items:
        problem = item_problem(it)
        if problem is not None:
            raise InputError(f"item {it.seq} ({MISSION_TYPE_NAMES.get(it.mission_type, it.mission_type)}): "
                             f"{problem}; nothing was sent")


def plan_from_wire(items: dict[int, list[MissionItem]], *, firmware: str) -> MissionPlan:
    """A canonical `MissionPlan` from downloaded wire items per mission_type (the inverse of
    `MissionPlan.wire_items`): ArduPilot's seq 0 becomes ``plan.home``."""
    mission = list(items.get(MISSION_TYPE.MISSION, []))
    home = None
    if firmware == "ardupilot" and mission:
        h = mission.pop(0)
        home = (h.lat, h.lon, h.alt)
    return MissionPlan(
        mission=[it.with_seq(k) for k, it in enumerate(mission)],
        fence=[it.with_seq(k) for k, it in enumerate(items.get(MISSION_TYPE.FENCE, []))],
        rally=[it.with_seq(k) for k, it in enumerate(items.get(MISSION_TYPE.RALLY, []))],
        home=home, firmware=firmware)


# --- the client -----------------------------------------------------------------------------------
