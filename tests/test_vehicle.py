"""Simulated vehicle: firmware behaviours on the wire, item validation, all-or-nothing commits, kinematic flight."""

from __future__ import annotations

import json
import math
import time

import pytest
from pyproj import Geod

from ground_station.flight import LOCATION_FIX_SCHEMA, Flight, FlightProfile, write_track_mcap
from ground_station.link import VirtualClock, mavlink, memory_pair
from ground_station.protocol import MissionClient, MissionRejected, compare_items, encode_item
from ground_station.vehicle import SimVehicle, validate_item
from missionplanner.errors import InputError
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.settings import DEFAULT

FAST = DEFAULT.replace(heartbeat_timeout=3.0, transfer_attempts=1)  # real-clock flights (lossless)
HOME = (52.5163, 13.3777, 34.0)
GEOD = Geod(ellps="WGS84")


def wp(seq, lat, lon, alt, **kw):
    return MissionItem(seq=seq, command=16, params=(0, 0, 0, math.nan, lat, lon, alt), **kw)


def route(n=8):
    items = [MissionItem(seq=0, command=22, params=(0, 0, 0, math.nan, 0, 0, 40))]
    for k in range(1, n - 1):
        items.append(wp(k, HOME[0] + 6e-4 * k, HOME[1] + 4e-4 * (k % 3), 40 + 15 * (k % 3)))
    items.append(MissionItem(seq=n - 1, command=21, params=(0, 0, 0, math.nan, 0, 0, 0)))
    return items


def start(firmware, settings=FAST, **kw):
    gcs, vend = memory_pair()
    veh = SimVehicle(vend, firmware=firmware, settings=settings, home=HOME, **kw).start()
    client = MissionClient(gcs, settings=settings)
    client.wait_heartbeat()
    return client, veh


def wire(items, firmware):
    return MissionPlan(mission=items, home=HOME, firmware=firmware).wire_items(0)


def vstart(firmware, settings=DEFAULT, **kw):
    """Client and vehicle on a virtual clock, the vehicle with its firmware's own timings."""
    clock = VirtualClock()
    gcs, vend = memory_pair(clock=clock, latency=DEFAULT.link_latency)
    veh = SimVehicle(vend, firmware=firmware, settings=settings, home=HOME, log=False, **kw).start()
    client = MissionClient(gcs, settings=settings)
    client.wait_heartbeat()
    return client, veh


# --- validation ------------------------------------------------------------------------------------

# (item, ArduPilot's answer, PX4's answer) as each firmware's parse step gives it
@pytest.mark.parametrize("item,ardupilot,px4", [
    (MissionItem(seq=0, command=999), mavlink.MAV_MISSION_UNSUPPORTED, mavlink.MAV_MISSION_UNSUPPORTED),
    (MissionItem(seq=0, command=5100), mavlink.MAV_MISSION_UNSUPPORTED, mavlink.MAV_MISSION_ERROR),  # rally in a mission
    (wp(0, 10, 10, 10, frame=1), mavlink.MAV_MISSION_UNSUPPORTED_FRAME, mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (wp(0, 10, 10, 10, frame=2), None, mavlink.MAV_MISSION_UNSUPPORTED),  # AP: MISSION frame = absolute
    (wp(0, 10, 10, 10, frame=10), None, mavlink.MAV_MISSION_UNSUPPORTED_FRAME),  # PX4 has no terrain frame
    (wp(0, 91, 10, 10), mavlink.MAV_MISSION_INVALID_PARAM5_X, None),  # PX4 checks positions on activation
    (wp(0, 10, -181, 10), mavlink.MAV_MISSION_INVALID_PARAM6_Y, None),
    (wp(0, 10, 10, math.nan), mavlink.MAV_MISSION_INVALID_PARAM7, None),
    (wp(0, 10, 10, 90000), mavlink.MAV_MISSION_INVALID_PARAM7, None),
    (MissionItem(seq=0, command=16, params=(math.nan, 0, 0, 0, 10, 10, 10)), mavlink.MAV_MISSION_INVALID_PARAM1, None),
    (MissionItem(seq=0, command=16, params=(0, math.inf, 0, 0, 10, 10, 10)), mavlink.MAV_MISSION_INVALID_PARAM2, None),
    (MissionItem(seq=0, command=178, frame=2, params=(1, 5, -1, math.nan, 0, 0, 0)),
     mavlink.MAV_MISSION_INVALID_PARAM4, None),  # NaN is allowed only in a waypoint's, take-off's, landing's param4
    (MissionItem(seq=0, command=5001, frame=0, mission_type=1, params=(2, 0, 0, 0, 1, 1, 0)), None,
     mavlink.MAV_MISSION_ERROR),  # PX4: too few vertices
    (MissionItem(seq=0, command=5001, frame=0, mission_type=1, params=(300, 0, 0, 0, 1, 1, 0)),
     mavlink.MAV_MISSION_INVALID_PARAM1, None),
    (MissionItem(seq=0, command=16, mission_type=1, params=(0, 0, 0, 0, 1, 1, 0)), mavlink.MAV_MISSION_UNSUPPORTED,
     None),
    (MissionItem(seq=0, command=5100, frame=0, mission_type=2, params=(0, 0, 0, 0, 1, 1, 0)),
     mavlink.MAV_MISSION_UNSUPPORTED_FRAME, None),  # ArduPilot rally points are relative only
    (wp(0, 10, 10, 10), None, None),
    (MissionItem(seq=0, command=178, frame=2, params=(1, 8, -1, 0, 0, 0, 0)), None, None),
    (MissionItem(seq=0, command=5003, frame=0, mission_type=1, params=(30, 0, 0, 0, 1, 1, 0)), None, None),
])
def test_validate_item_per_firmware(item, ardupilot, px4):
    assert validate_item(item, firmware="ardupilot") == ardupilot
    assert validate_item(item, firmware="px4") == px4


@pytest.mark.parametrize("bad,code", [
    (MissionItem(seq=0, command=31000), mavlink.MAV_MISSION_UNSUPPORTED),
    (wp(0, 47, 8, 30, frame=4), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
])
def test_a_rejected_px4_upload_keeps_the_previous_mission(bad, code):
    client, veh = vstart("px4")
    good = wire(route(8), "px4")
    client.upload(good)
    before = veh.stored(0)
    items = route(30)
    items[17] = bad.with_seq(17)
    with pytest.raises(MissionRejected) as info:
        client.upload(wire(items, "px4"))
    assert info.value.result == code and info.value.seq == 17
    assert veh.stored(0) == before and "keeps its previous mission" in str(info.value)


def test_a_rejected_ardupilot_upload_has_written_the_items_before_it():
    client, veh = vstart("ardupilot")
    old = wire(route(40), "ardupilot")
    client.upload(old)
    items = route(30)
    items[17] = MissionItem(seq=17, command=31000)
    new = wire(items, "ardupilot")
    with pytest.raises(MissionRejected, match="may now be partial") as info:
        client.upload(new)
    assert info.value.result == mavlink.MAV_MISSION_UNSUPPORTED and info.value.seq == 18
    held = veh.stored(0)
    assert len(held) == 31  # truncated at MISSION_COUNT
    assert compare_items(new[1:18], held[1:18], firmware="ardupilot") == []  # written through
    assert compare_items(old[18:31], held[18:31], firmware="ardupilot") == []  # the old tail
    assert "first 17 of them from this upload" in str(info.value)


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_no_space_and_uploads_are_accepted_in_flight(firmware):
    client, veh = vstart(firmware, settings=DEFAULT.replace(vehicle_capacity=20))
    with pytest.raises(MissionRejected, match="NO_SPACE"):
        client.upload(wire(route(21), firmware))
    client.upload(wire(route(8), firmware))
    client.start_mission()
    assert veh.flight is not None
    client.upload(wire(route(6), firmware))  # both autopilots take a new mission in flight
    assert len(veh.stored(0)) == 6 + (firmware == "ardupilot")
    client.upload([MissionItem(seq=0, command=5100, mission_type=2, params=(0, 0, 0, 0, HOME[0], HOME[1], 20))])


# --- firmware behaviours on the wire -----------------------------------------------------------------

def raw(firmware, settings=DEFAULT):
    """A bare ground-station end, the vehicle and their clock."""
    clock = VirtualClock()
    gcs, vend = memory_pair(clock=clock, latency=DEFAULT.link_latency)
    veh = SimVehicle(vend, firmware=firmware, settings=settings, home=HOME, log=False).start()
    return gcs, veh, clock


def next_of(link, kinds, timeout=30.0):
    """The next message of ``kinds`` within ``timeout`` virtual seconds, or None."""
    clock = link.clock
    end = clock.monotonic() + timeout
    while clock.monotonic() < end:
        m = link.recv(timeout=end - clock.monotonic())
        if m is not None and m.get_type() in kinds:
            return m
    return None


def collect(link, kinds, seconds):
    """(virtual time, message) of every message of ``kinds`` for ``seconds``."""
    clock = link.clock
    end = clock.monotonic() + seconds
    out = []
    while clock.monotonic() < end:
        m = link.recv(timeout=end - clock.monotonic())
        if m is not None and m.get_type() in kinds:
            out.append((clock.monotonic(), m))
    return out


def send_item(gcs, it):
    gcs.send(encode_item(gcs, it, target_system=1, target_component=1))


def test_ardupilot_nacks_out_of_sequence_goes_on_and_answers_a_late_last_item_with_error():
    gcs, veh, _ = raw("ardupilot")
    assert next_of(gcs, {"HEARTBEAT"}).autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    items = wire(route(4), "ardupilot")
    gcs.send(gcs.mav.mission_count_encode(1, 1, len(items), 0))
    req = next_of(gcs, {"MISSION_REQUEST", "MISSION_REQUEST_INT"})
    assert req.get_type() == "MISSION_REQUEST" and req.seq == 0
    send_item(gcs, items[2])  # out of order
    ack = next_of(gcs, {"MISSION_ACK"})
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    req = next_of(gcs, {"MISSION_REQUEST"})
    assert req.seq == 0  # and it keeps asking for what it needs
    for it in items:
        send_item(gcs, it)
        m = next_of(gcs, {"MISSION_REQUEST", "MISSION_ACK"})
    assert m.get_type() == "MISSION_ACK" and m.type == mavlink.MAV_MISSION_ACCEPTED
    assert len(veh.stored(0)) == len(items)
    # a re-sent last item (our ACK lost): ArduPilot is no longer receiving and answers MAV_MISSION_ERROR
    send_item(gcs, items[-1])
    assert next_of(gcs, {"MISSION_ACK"}).type == mavlink.MAV_MISSION_ERROR


def test_px4_reacks_a_late_last_item_ignores_out_of_sequence_and_refuses_a_second_count():
    gcs, veh, _ = raw("px4")
    items = route(4)
    gcs.send(gcs.mav.mission_count_encode(1, 1, 4, 0))
    assert next_of(gcs, {"MISSION_REQUEST_INT"}).seq == 0
    send_item(gcs, items[2])  # ignored: no answer, and item 0 is asked for again
    assert next_of(gcs, {"MISSION_REQUEST_INT", "MISSION_ACK"}).seq == 0
    send_item(gcs, items[0])
    assert next_of(gcs, {"MISSION_REQUEST_INT"}).seq == 1
    gcs.send(gcs.mav.mission_count_encode(1, 1, 4, 0))  # busy, already receiving
    assert next_of(gcs, {"MISSION_ACK"}).type == mavlink.MAV_MISSION_ERROR
    for it in items[1:]:
        send_item(gcs, it)
    m = next_of(gcs, {"MISSION_ACK"})
    assert m.type == mavlink.MAV_MISSION_ACCEPTED and len(veh.stored(0)) == 4
    send_item(gcs, items[-1])
    assert next_of(gcs, {"MISSION_ACK"}).type == mavlink.MAV_MISSION_ACCEPTED  # "did not receive the last ack"


def test_ardupilot_re_requests_every_second_and_cancels_after_8_s():
    gcs, veh, clock = raw("ardupilot")
    gcs.send(gcs.mav.mission_count_encode(1, 1, 5, 0))
    t0 = clock.monotonic()
    seen = collect(gcs, {"MISSION_REQUEST", "MISSION_ACK"}, 10.0)
    reqs = [t - t0 for t, m in seen if m.get_type() == "MISSION_REQUEST"]
    acks = [(t - t0, m.type) for t, m in seen if m.get_type() == "MISSION_ACK"]
    gaps = [b - a for a, b in zip(reqs, reqs[1:], strict=False)]
    assert all(DEFAULT.ardupilot_request_period <= g <= DEFAULT.ardupilot_request_period + 0.01 for g in gaps)
    assert len(acks) == 1 and acks[0][1] == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert DEFAULT.vehicle_upload_timeout <= acks[0][0] <= DEFAULT.vehicle_upload_timeout + 0.1
    assert veh.upload is None and len(veh.stored(0)) == 1  # home only: truncated to the count at once


def test_px4_re_requests_every_250_ms_and_drops_a_transfer_silently_after_5_s():
    gcs, veh, clock = raw("px4")
    assert next_of(gcs, {"HEARTBEAT"}).autopilot == mavlink.MAV_AUTOPILOT_PX4
    gcs.send(gcs.mav.mission_count_encode(1, 1, 5, 0))
    t0 = clock.monotonic()
    seen = collect(gcs, {"MISSION_REQUEST_INT", "MISSION_ACK"}, 7.0)
    assert seen and {m.get_type() for _, m in seen} == {"MISSION_REQUEST_INT"}
    last = seen[-1][0] - t0
    assert DEFAULT.px4_protocol_timeout - DEFAULT.px4_request_period <= last <= DEFAULT.px4_protocol_timeout
    assert len(seen) == pytest.approx(DEFAULT.px4_protocol_timeout / DEFAULT.px4_request_period, abs=1)
    assert veh.upload is None and veh.counts["dropped"] == 1


def test_ardupilot_denies_downloads_while_receiving_and_ignores_cancels():
    gcs, veh, _ = raw("ardupilot")
    gcs.send(gcs.mav.mission_count_encode(1, 1, 5, 0))
    assert next_of(gcs, {"MISSION_REQUEST"}).seq == 0
    gcs.send(gcs.mav.mission_request_list_encode(1, 1, 0))
    assert next_of(gcs, {"MISSION_ACK", "MISSION_COUNT"}).type == mavlink.MAV_MISSION_DENIED
    gcs.send(gcs.mav.mission_request_int_encode(1, 1, 0, 0))
    assert next_of(gcs, {"MISSION_ACK", "MISSION_ITEM_INT"}).type == mavlink.MAV_MISSION_DENIED
    gcs.send(gcs.mav.mission_ack_encode(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0))
    assert next_of(gcs, {"MISSION_REQUEST"}).seq == 0  # still receiving: the cancel was ignored
    assert veh.upload is not None and veh.counts["gcs_ack_ignored"] == 1
    gcs.send(gcs.mav.mission_clear_all_encode(1, 1, 0))
    assert next_of(gcs, {"MISSION_ACK"}).type == mavlink.MAV_MISSION_ERROR


def test_px4_download_serves_only_the_expected_seq_or_the_one_before():
    gcs, veh, _ = raw("px4")
    veh.preload(0, route(6))
    gcs.send(gcs.mav.mission_request_list_encode(1, 1, 0))
    assert next_of(gcs, {"MISSION_COUNT"}).count == 6
    for seq in (0, 1, 1, 2):  # 1 again is served
        gcs.send(gcs.mav.mission_request_int_encode(1, 1, seq, 0))
        assert next_of(gcs, {"MISSION_ITEM_INT"}).seq == seq
    gcs.send(gcs.mav.mission_request_int_encode(1, 1, 1, 0))  # two back: abort
    assert next_of(gcs, {"MISSION_ACK", "MISSION_ITEM_INT"}).type == mavlink.MAV_MISSION_ERROR
    assert veh.download is None and veh.counts["download_aborted"] == 1
    gcs.send(gcs.mav.mission_request_int_encode(1, 1, 3, 0))  # no transfer: silently ignored
    assert next_of(gcs, {"MISSION_ACK", "MISSION_ITEM_INT"}, timeout=2.0) is None
    gcs.send(gcs.mav.mission_request_list_encode(1, 1, 0))  # a new list starts at 0
    assert next_of(gcs, {"MISSION_COUNT"}).count == 6


def test_px4_ignores_a_download_request_during_an_upload():
    gcs, veh, _ = raw("px4")
    gcs.send(gcs.mav.mission_count_encode(1, 1, 3, 0))
    assert next_of(gcs, {"MISSION_REQUEST_INT"}).seq == 0
    gcs.send(gcs.mav.mission_request_list_encode(1, 1, 0))
    assert next_of(gcs, {"MISSION_COUNT", "MISSION_ACK"}, timeout=2.0) is None
    assert veh.counts["request_list_ignored"] >= 1


def test_what_each_firmware_stores_of_an_item():
    item = MissionItem(seq=1, command=16, params=(2.7, 1.5, 3.0, math.nan, 47.123456789, 8.5, 51.367), frame=3)
    land = MissionItem(seq=2, command=21, params=(0, 0, 0, math.nan, 0, 0, 0))
    gcs, veh, _ = raw("ardupilot")
    veh.preload(0, [wp(0, *HOME), item, land])
    back = veh.stored(0)
    assert back[1].params[:4] == (2.0, 0.0, 0.0, 0.0)  # param1 as uint16 seconds; params 2–4 not kept
    assert back[1].alt == pytest.approx(51.36, abs=1e-6) and back[1].frame == 3  # whole centimetres
    assert back[1].lat == pytest.approx(47.1234568, abs=1e-9)  # int32 1e-7 degrees
    assert back[2].params[3] == 1.0 and back[2].autocontinue == 1  # the sign of param4; NaN is not negative
    gcs, veh, _ = raw("px4")
    veh.preload(0, [item.with_seq(0), MissionItem(seq=1, command=16, params=(0, 0, 0, -90, 47.1, 8.5, 20))])
    back = veh.stored(0)
    assert back[0].params[0] == pytest.approx(2.7) and back[0].params[1] == 1.5 and back[0].params[2] == 0.0
    assert math.isnan(back[0].params[3]) and back[0].frame == 6
    assert back[0].alt == pytest.approx(51.367, rel=1e-7)  # float
    assert back[1].params[3] == pytest.approx(270.0, abs=1e-4)  # yaw wrapped to 0…360°


def test_ardupilot_home_at_seq0_and_empty_download():
    client, veh = vstart("ardupilot")
    got = client.download()
    assert len(got) == 1 and (got[0].lat, got[0].lon) == pytest.approx(HOME[:2])
    client.upload(wire(route(5), "ardupilot"))
    got = client.download()
    assert len(got) == 6 and got[0].alt == pytest.approx(HOME[2])
    client.clear()
    assert len(client.download()) == 1


def test_bad_vehicle_options():
    _, vend = memory_pair()
    with pytest.raises(InputError, match="firmware"):
        SimVehicle(vend, firmware="inav")
    with pytest.raises(InputError, match="time scale"):
        SimVehicle(vend, time_scale=0)
    with pytest.raises(InputError, match="climb_speed"):
        FlightProfile(climb_speed=-1)


def test_the_vehicle_does_not_import_the_client_codec():
    import ast

    import ground_station.vehicle as vehicle

    source = open(vehicle.__file__, encoding="utf-8").read()
    # the code's own imports, anywhere in the module (docstring examples may use the client: they show
    # the two sides talking)
    imported = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module)
        elif isinstance(node, ast.Import):
            imported.update(a.name for a in node.names)
    assert not any(m == "ground_station.protocol" or m.startswith("ground_station.protocol.") for m in imported)
    assert "ground_station" not in imported
    assert "FIRMWARE_SOURCES" in source and all(v for v in vehicle.FIRMWARE_SOURCES.values())


# --- kinematic flight ------------------------------------------------------------------------------

def check_track(track, profile, tol=1e-3):
    for a, b in zip(track, track[1:], strict=False):
        dt = b.t - a.t
        if dt <= 0:
            continue
        _, _, dist = GEOD.inv(a.lon, a.lat, b.lon, b.lat)
        assert dist / dt <= profile.cruise_speed * (1 + tol) + 1e-6, (a, b)
        vz = (b.rel_alt - a.rel_alt) / dt
        assert vz <= profile.climb_speed * (1 + tol) + 1e-6
        assert -vz <= profile.descent_speed * (1 + tol) + 1e-6


def visits_in_order(track, items, home, tol=0.05):
    k = 0
    for it in items:
        if it.command != 16:
            continue
        while k < len(track):
            p = track[k]
            _, _, d = GEOD.inv(p.lon, p.lat, it.lon, it.lat)
            if d < tol and abs(p.rel_alt - it.alt) < tol:
                break
            k += 1
        else:
            return False
    return True


def test_flight_visits_every_waypoint_in_order_within_limits():
    profile = FlightProfile(cruise_speed=12.0, climb_speed=2.5, descent_speed=1.5)
    items = route(12)
    flight = Flight(items, home=HOME, profile=profile)
    track = flight.run(dt=0.1)
    assert flight.done and flight.reached == list(range(12))
    assert visits_in_order(track, items, HOME)
    check_track(track, profile)
    assert track[-1].rel_alt == pytest.approx(0.0, abs=1e-9)
    speeds = [math.hypot(p.ve, p.vn) for p in track]
    assert max(speeds) == pytest.approx(12.0, rel=1e-6)  # flies at the limit where the leg allows
    # a leg's duration is set by its slowest axis: steep legs are flown slower than cruise
    assert min(s for s in speeds if s > 0) < 12.0


def test_change_speed_and_hold_time():
    profile = FlightProfile(cruise_speed=14.0, climb_speed=2.0, descent_speed=1.0)
    lat2 = HOME[0] + 0.0018  # ≈ 200 m north
    items = [MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 0, 0, 20)),
             MissionItem(seq=1, command=178, frame=2, params=(1, 5.0, -1, 0, 0, 0, 0)),
             MissionItem(seq=2, command=16, params=(3.0, 0, 0, 0, lat2, HOME[1], 20)),
             MissionItem(seq=3, command=178, frame=2, params=(1, 99.0, -1, 0, 0, 0, 0))]
    flight = Flight(items, home=HOME, profile=profile, firmware="px4")  # the change after waypoint 2 is reached
    track = flight.run(dt=0.05)
    _, _, d = GEOD.inv(HOME[1], HOME[0], HOME[1], lat2)
    assert flight.t == pytest.approx(10.0 + d / 5.0 + 3.0, abs=0.06)
    assert max(math.hypot(p.ve, p.vn) for p in track) <= 5.0 + 1e-9
    assert flight.speed_h == 14.0  # DO_CHANGE_SPEED above the limit is capped at it


def test_do_items_run_when_each_firmware_runs_them():
    # the same items: take-off, waypoint 1, DO_CHANGE_SPEED 5 m/s, waypoint 2
    profile = FlightProfile(cruise_speed=10.0, climb_speed=2.0, descent_speed=1.0)
    lat1, lat2 = HOME[0] + 0.0018, HOME[0] + 0.0036
    items = [MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 0, 0, 20)),
             MissionItem(seq=1, command=16, params=(0, 0, 0, 0, lat1, HOME[1], 20)),
             MissionItem(seq=2, command=178, frame=2, params=(1, 5.0, -1, 0, 0, 0, 0)),
             MissionItem(seq=3, command=16, params=(0, 0, 0, 0, lat2, HOME[1], 20))]
    _, _, d1 = GEOD.inv(HOME[1], HOME[0], HOME[1], lat1)
    _, _, d2 = GEOD.inv(HOME[1], lat1, HOME[1], lat2)
    px4 = Flight(items, home=HOME, profile=profile, firmware="px4")
    px4.run(dt=0.05)
    ardupilot = Flight(items, home=HOME, profile=profile, firmware="ardupilot")
    ardupilot.run(dt=0.05)
    # PX4: the change waits until waypoint 1 is reached; ArduPilot: it starts with waypoint 1's leg
    assert px4.t == pytest.approx(10.0 + d1 / 10.0 + d2 / 5.0, abs=0.06)
    assert ardupilot.t == pytest.approx(10.0 + d1 / 5.0 + d2 / 5.0, abs=0.06)
    assert ardupilot.reached == px4.reached == [0, 1, 3]
    with pytest.raises(InputError, match="firmware"):
        Flight(items, home=HOME, firmware="inav")


def test_flight_and_mission_plan_default_to_the_same_firmware():
    import inspect

    default = MissionPlan().firmware
    assert default == "ardupilot"
    assert Flight(route(2), home=HOME).firmware == default
    for fn in (SimVehicle.__init__, Flight.__init__):
        assert inspect.signature(fn).parameters["firmware"].default == default, fn


def test_vehicle_flies_on_mission_start_and_logs_mcap(tmp_path):
    from mcap.reader import make_reader

    log = tmp_path / "flight.mcap"
    ended = []
    client, veh = start("ardupilot", log=log, time_scale=400.0, on_flight_end=ended.append)
    try:
        items = route(8)
        client.upload(wire(items, "ardupilot"))
        client.start_mission()
        reached, positions, currents = [], 0, []
        end = time.monotonic() + 60  # a deadline for a loaded machine, not a timing assertion
        while not ended and time.monotonic() < end:
            m = client.link.recv(timeout=0.05)
            if m is None:
                continue
            if m.get_type() == "MISSION_ITEM_REACHED":
                reached.append(m.seq)
            elif m.get_type() == "GLOBAL_POSITION_INT":
                positions += 1
            elif m.get_type() == "MISSION_CURRENT":
                currents.append(m.seq)
        assert ended == [log]
        assert reached == list(range(1, 9))  # ArduPilot: seq 0 is home, the mission starts at 1
        # positions go out every 0.1 s of wall time, so how many arrive depends on how fast the machine
        # runs the 400x flight; the track's own density is checked in the log below
        assert positions >= 1 and currents
        assert veh.last_flight is not None and veh.last_flight.reached == reached
        assert visits_in_order(veh.last_flight.track, items, HOME)
    finally:
        veh.stop()
    import jsonschema

    with open(log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert {s.name for s in summary.schemas.values()} >= {"foxglove.LocationFix"}
        fixes = []
        for schema, channel, message in reader.iter_messages(topics=["/vehicle/location"]):
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            fixes.append(json.loads(message.data))
    assert len(fixes) > 3
    jsonschema.validate(fixes[0], LOCATION_FIX_SCHEMA)
    from ground_station.flight import TrackPoint

    logged = [TrackPoint(f["timestamp"]["sec"] + f["timestamp"]["nsec"] * 1e-9, f["latitude"], f["longitude"],
                         f["altitude"], f["altitude"] - HOME[2], 0, 0, 0, 0) for f in fixes]
    check_track(logged, veh.profile, tol=1e-2)  # the logged track itself keeps the limits
    assert fixes[0]["latitude"] == pytest.approx(HOME[0]) and fixes[0]["altitude"] == pytest.approx(HOME[2])
    assert len(fixes) > 100


def test_track_writer_is_atomic(tmp_path):
    flight = Flight(route(4), home=HOME)
    flight.run()
    path = write_track_mcap(flight.track, tmp_path / "a" / "t.mcap", start_ns=0)
    assert path.exists() and not list(path.parent.glob(".*tmp"))


def test_vehicle_without_home_stands_where_the_mission_starts():
    gcs, vend = memory_pair()
    veh = SimVehicle(vend, firmware="px4", settings=FAST, log=False).start()
    try:
        client = MissionClient(gcs, settings=FAST)
        client.wait_heartbeat()
        client.upload(route(5))
        assert veh.home[:2] == pytest.approx((HOME[0] + 6e-4, HOME[1] + 4e-4))
    finally:
        veh.stop()


def test_ground_station_cancel_ends_a_px4_upload_and_keeps_the_old_mission():
    gcs, veh, clock = raw("px4")
    gcs.send(gcs.mav.mission_count_encode(1, 1, 5, 0))
    assert next_of(gcs, {"MISSION_REQUEST_INT"}).seq == 0
    gcs.send(gcs.mav.mission_ack_encode(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0))
    clock.sleep(0.5)  # virtual time: the cancel has arrived and been handled
    assert veh.upload is None and veh.counts["cancelled_by_gcs"] == 1 and veh.stored(0) == []


def test_fly_after_upload():
    ended = []
    client, veh = start("px4", log=False, fly=True, time_scale=1000.0, on_flight_end=ended.append)
    try:
        client.upload(route(5))
        end = time.monotonic() + 60  # a deadline for a loaded machine, not a timing assertion
        while not ended and time.monotonic() < end:
            time.sleep(0.02)
        assert ended == [None] and veh.last_flight.reached == [0, 1, 2, 3, 4]
    finally:
        veh.stop()
