"""Property-based tests of the MAVLink mission item codec (`encode_item`, `decode_item`) with Hypothesis.

Every item goes through real frames: encoded, packed by pymavlink on one end of an in-memory link,
parsed on the other, decoded. What MISSION_ITEM_INT carries (the MAVLink spec of the message):

* seq and command as uint16; frame, current, autocontinue, mission_type as uint8;
* param1–4 and z as float32: rounded to the nearest float32, NaN ("unset / use the current value",
  e.g. param4 yaw) and ±inf kept; a finite value beyond float32's range cannot travel;
* x/y as int32: degrees × 1e7 in global frames, metres × 1e4 in local ones, plain integers otherwise,
  rounded to the nearest step. ±inf cannot travel. NaN cannot either where x/y are a position: the
  int32 would have to be 0, a real place (0°N 0°E, or "here" on ArduPilot). Where the spec marks
  x/y empty or reserved (NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED), NaN travels as their default 0.

The codec checks what the wire can carry, not what a vehicle accepts: a latitude of 91° fits the
int32 and goes out, and the vehicle answers MAV_MISSION_INVALID_PARAM5_X (tests/test_vehicle.py).
"""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ground_station.link import mavlink, memory_pair
from ground_station.protocol import compare_items, decode_item, encode_item
from missionplanner.errors import InputError
from missionplanner.mission.items import MAV_CMD, MissionItem

# derandomize + no database: the same examples on every run, no .hypothesis folder
PROFILE = settings(deadline=None, derandomize=True, database=None, max_examples=30,
                   suppress_health_check=[HealthCheck.too_slow])

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
FLT_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
GLOBAL, LOCAL, PLAIN = (0, 3, 5, 6, 10, 11), (1, 4, 7, 8, 9, 20, 21), (2,)
SCALE = {**{f: 1e7 for f in GLOBAL}, **{f: 1e4 for f in LOCAL}, 2: 1.0}
# the project's commands whose x/y the spec marks empty/reserved, and those where they are a position
XY_UNUSED = (MAV_CMD.NAV_RETURN_TO_LAUNCH, MAV_CMD.DO_CHANGE_SPEED)
XY_POSITION = tuple(c for c in MAV_CMD if c not in XY_UNUSED)


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def bits(v: float) -> bytes:
    return b"nan" if math.isnan(v) else struct.pack("<d", v)


def over_the_wire(item: MissionItem, *, target: tuple[int, int] = (1, 1)) -> tuple[Any, MissionItem]:
    """The MISSION_ITEM_INT as the other end parses it from the frame, and its decoded item."""
    gcs, vehicle = memory_pair()
    gcs.send(encode_item(gcs, item, target_system=target[0], target_component=target[1]))
    msg = vehicle.recv(timeout=5.0)
    assert msg is not None and msg.get_type() == "MISSION_ITEM_INT"
    return msg, decode_item(msg)


# --- strategies -----------------------------------------------------------------------------------

# param1–4 and z: anything float32 holds (exact float32 values, NaN, ±inf) and doubles that round into it
float32_param = st.one_of(st.floats(width=32), st.floats(-FLT_MAX, FLT_MAX))


@st.composite
def wire_item(draw: st.DrawFn) -> MissionItem:
    """Any item MISSION_ITEM_INT can carry."""
    frame = draw(st.sampled_from(GLOBAL + LOCAL + PLAIN))
    command = draw(st.one_of(st.sampled_from(list(MAV_CMD)), st.integers(0, 65535)))
    scale = SCALE[frame]
    # x/y: the whole int32 range (beyond ±90/±180 too: the vehicle judges), ±half a step for the rounding
    xy = st.floats((INT32_MIN - 0.49) / scale, (INT32_MAX + 0.49) / scale)
    if command in XY_UNUSED or scale == 1.0:
        xy = st.one_of(xy, st.just(math.nan))
    p = [draw(float32_param) for _ in range(4)]
    return MissionItem(seq=draw(st.integers(0, 65535)), command=command, frame=frame,
                       params=(*p, draw(xy), draw(xy), draw(float32_param)),  # type: ignore[arg-type]
                       current=draw(st.integers(0, 255)), autocontinue=draw(st.integers(0, 255)),
                       mission_type=draw(st.integers(0, 255)))


# --- round trip -----------------------------------------------------------------------------------

@PROFILE
@given(item=wire_item())
def test_every_carriable_item_survives_the_wire(item: MissionItem) -> None:
    msg, back = over_the_wire(item)
    assert (back.seq, back.command, back.frame, back.current, back.autocontinue, back.mission_type) == (
        item.seq, item.command, item.frame, item.current, item.autocontinue, item.mission_type)
    for k in (0, 1, 2, 3, 6):  # float32: nearest value, NaN and ±inf kept
        assert bits(back.params[k]) == bits(f32(item.params[k])), f"param{k + 1}"
    scale = SCALE[item.frame]
    for k, raw in ((4, msg.x), (5, msg.y)):
        v = item.params[k]
        if math.isnan(v):
            assert raw == 0 and back.params[k] == 0.0  # the spec's default for an empty x/y
        else:
            assert INT32_MIN <= raw <= INT32_MAX
            assert abs(raw - v * scale) <= 0.5 + 1e-6  # the nearest step (× 1e7 degrees, × 1e4 m, 1)
            assert back.params[k] == raw / scale
    assert compare_items([item], [back]) == []  # what `upload --verify` relies on
    _, again = over_the_wire(back)
    assert again == back  # decoded items are fixed points: a re-upload changes nothing


@pytest.mark.parametrize("lat,lon,x,y", [
    (90.0, 180.0, 900_000_000, 1_800_000_000),
    (-90.0, -180.0, -900_000_000, -1_800_000_000),
    (89.99999996, -179.99999996, 900_000_000, -1_800_000_000),  # rounds up to the limit
    (90.00000004, 180.00000004, 900_000_000, 1_800_000_000),  # rounds down to the limit
    (90.0000001, 180.0000001, 900_000_001, 1_800_000_001),  # just beyond: carried, the vehicle refuses it
    (INT32_MAX / 1e7, INT32_MIN / 1e7, INT32_MAX, INT32_MIN),  # the int32 limits themselves
    (47.123456789, 8.5000000499, 471_234_568, 85_000_000),
])
def test_latitude_and_longitude_at_the_limits(lat: float, lon: float, x: int, y: int) -> None:
    item = MissionItem(seq=1, command=MAV_CMD.NAV_WAYPOINT, frame=3, params=(0, 0, 0, math.nan, lat, lon, 50))
    msg, back = over_the_wire(item)
    assert (msg.x, msg.y) == (x, y)
    assert (back.lat, back.lon) == (x / 1e7, y / 1e7)
    assert math.isnan(back.params[3])  # yaw NaN: "keep the current heading", as the spec allows


@pytest.mark.parametrize("frame,value", [
    (3, (INT32_MAX + 0.5) / 1e7), (3, (INT32_MIN - 0.51) / 1e7), (3, 1e300),
    (1, (INT32_MAX + 0.5) / 1e4), (2, 2.0**31), (2, -(2.0**31) - 1),
])
@pytest.mark.parametrize("k", [4, 5])
def test_x_or_y_beyond_int32_is_a_clear_error(frame: int, value: float, k: int) -> None:
    params = [0.0, 0.0, 0.0, 0.0, 10.0, 10.0, 50.0]
    params[k] = value
    item = MissionItem(seq=3, command=MAV_CMD.NAV_WAYPOINT, frame=frame, params=tuple(params))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="item 3.*int32"):
        over_the_wire(item)


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan])
@pytest.mark.parametrize("command", XY_POSITION)
@pytest.mark.parametrize("k", [4, 5])
def test_x_or_y_of_a_position_must_be_a_number(command: int, value: float, k: int) -> None:
    params = [0.0, 0.0, 0.0, math.nan, 47.0, 8.0, 50.0]
    params[k] = value
    item = MissionItem(seq=2, command=command, frame=3, params=tuple(params))  # type: ignore[arg-type]
    with pytest.raises(InputError, match=f"item 2.*{'x' if k == 4 else 'y'}"):
        over_the_wire(item)


@pytest.mark.parametrize("command,frame", [(MAV_CMD.NAV_RETURN_TO_LAUNCH, 3), (MAV_CMD.DO_CHANGE_SPEED, 2),
                                           (MAV_CMD.NAV_WAYPOINT, 2)])
def test_an_unset_empty_x_or_y_travels_as_zero(command: int, frame: int) -> None:
    item = MissionItem(seq=0, command=command, frame=frame, params=(1, 5, -1, math.nan, math.nan, math.nan, 0))
    msg, back = over_the_wire(item)
    assert (msg.x, msg.y) == (0, 0) and (back.params[4], back.params[5]) == (0.0, 0.0)
    assert math.isnan(back.params[3])


@pytest.mark.parametrize("value", [math.inf, -math.inf])
@pytest.mark.parametrize("k", [0, 1, 2, 3, 6])
def test_infinite_float_params_travel_as_float32_infinity(k: int, value: float) -> None:
    params = [0.0, 0.0, 0.0, 0.0, 47.0, 8.0, 50.0]
    params[k] = value
    _, back = over_the_wire(MissionItem(seq=0, command=MAV_CMD.NAV_WAYPOINT, params=tuple(params)))  # type: ignore[arg-type]
    assert back.params[k] == value


@pytest.mark.parametrize("value,ok", [
    (FLT_MAX, True), (-FLT_MAX, True), (3.4028235677973362e38, True),  # rounds to FLT_MAX
    (3.4028235677973366e38, False), (-3.5e38, False), (1e300, False),
])
@pytest.mark.parametrize("k", [0, 3, 6])
def test_float_params_beyond_float32_are_a_clear_error(k: int, value: float, ok: bool) -> None:
    params = [0.0, 0.0, 0.0, 0.0, 47.0, 8.0, 50.0]
    params[k] = value
    item = MissionItem(seq=5, command=MAV_CMD.NAV_WAYPOINT, params=tuple(params))  # type: ignore[arg-type]
    if ok:
        assert abs(over_the_wire(item)[1].params[k]) == FLT_MAX
    else:
        with pytest.raises(InputError, match=f"item 5.*(param{k + 1}|z).*float32"):
            over_the_wire(item)


@pytest.mark.parametrize("field,value", [
    ("seq", -1), ("seq", 65536), ("command", 65536), ("command", -5), ("frame", 256), ("current", 256),
    ("autocontinue", -1), ("mission_type", 256),
])
def test_integer_fields_beyond_their_wire_type_are_a_clear_error(field: str, value: int) -> None:
    fields: dict[str, Any] = {"seq": 7, "command": 16, "frame": 3, "params": (0, 0, 0, 0, 47, 8, 50)}
    fields[field] = value
    with pytest.raises(InputError, match=f"{field} {value}"):
        over_the_wire(MissionItem(**fields))


@pytest.mark.parametrize("target", [(256, 1), (1, -1)])
def test_a_target_beyond_uint8_is_a_clear_error(target: tuple[int, int]) -> None:
    with pytest.raises(InputError, match="target"):
        over_the_wire(MissionItem(seq=0, command=16, params=(0, 0, 0, 0, 47, 8, 50)), target=target)


any_float = st.floats()  # every double: NaN, ±inf, beyond float32, beyond int32 × scale
any_int = st.integers(-(2**40), 2**40)


@PROFILE
@given(item=st.builds(MissionItem, seq=any_int, command=st.one_of(st.sampled_from(list(MAV_CMD)), any_int),
                      frame=st.one_of(st.sampled_from(GLOBAL + LOCAL + PLAIN), any_int),
                      params=st.tuples(*[any_float] * 7), current=any_int, autocontinue=any_int,
                      mission_type=any_int))
def test_any_item_travels_or_is_refused_with_input_error(item: MissionItem) -> None:
    """Never an OverflowError or struct.error from deep inside pymavlink: the item goes, or InputError says why."""
    try:
        _, back = over_the_wire(item)
    except InputError as e:
        assert f"item {item.seq}" in str(e)
        return
    assert compare_items([item], [back]) == []


@PROFILE
@given(item=wire_item())
def test_mission_item_float_message_decodes_as_float32(item: MissionItem) -> None:
    """The deprecated MISSION_ITEM (float x/y) that some vehicles still send on download."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    p = item.params
    frame = mav.mission_item_encode(255, 190, item.seq, item.frame, item.command, item.current, item.autocontinue,
                                    *p, item.mission_type).pack(mav)
    back = decode_item(mavlink.MAVLink(None).decode(bytearray(frame)))
    assert all(bits(b) == bits(f32(v)) for b, v in zip(back.params, p, strict=True))
