"""Simulated vehicle: firmware behaviours on the wire, item validation, all-or-nothing commits, kinematic flight."""

from __future__ import annotations

import json
import math
import time

import pytest
from pyproj import Geod

from ground_station.flight import LOCATION_FIX_SCHEMA, Flight, FlightProfile, write_track_mcap
from ground_station.link import mavlink, memory_pair
from ground_station.protocol import MissionClient, MissionRejected, encode_item
from ground_station.vehicle import SimVehicle, validate_item
from missionplanner.errors import InputError
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.settings import DEFAULT

FAST = DEFAULT.replace(item_timeout=0.01, transfer_timeout=0.2, heartbeat_timeout=3.0,
                       vehicle_upload_timeout=0.3, transfer_deadline=20.0, transfer_attempts=1)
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


# --- validation ------------------------------------------------------------------------------------

@pytest.mark.parametrize("item,code", [
    (MissionItem(seq=0, command=999), mavlink.MAV_MISSION_UNSUPPORTED),
    (MissionItem(seq=0, command=5100), mavlink.MAV_MISSION_UNSUPPORTED),  # rally point in a mission
    (wp(0, 10, 10, 10, frame=1), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (wp(0, 10, 10, 10, frame=2), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (wp(0, 91, 10, 10), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    (wp(0, math.nan, 10, 10), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    (wp(0, 10, -181, 10), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
    (wp(0, 10, 10, math.nan), mavlink.MAV_MISSION_INVALID_PARAM7),
    (MissionItem(seq=0, command=16, params=(-1, 0, 0, 0, 10, 10, 10)), mavlink.MAV_MISSION_INVALID_PARAM1),
    (MissionItem(seq=0, command=178, frame=2, params=(7, 5, -1, 0, 0, 0, 0)), mavlink.MAV_MISSION_INVALID_PARAM1),
    (MissionItem(seq=0, command=178, frame=2, params=(1, 500, -1, 0, 0, 0, 0)), mavlink.MAV_MISSION_INVALID_PARAM2),
    (MissionItem(seq=0, command=5001, frame=0, mission_type=1, params=(2, 0, 0, 0, 1, 1, 0)),
     mavlink.MAV_MISSION_INVALID_PARAM1),
    (MissionItem(seq=0, command=16, mission_type=1, params=(0, 0, 0, 0, 1, 1, 0)), mavlink.MAV_MISSION_UNSUPPORTED),
    (wp(0, 10, 10, 10), None),
    (MissionItem(seq=0, command=178, frame=2, params=(1, 8, -1, 0, 0, 0, 0)), None),
    (MissionItem(seq=0, command=5003, frame=0, mission_type=1, params=(30, 0, 0, 0, 1, 1, 0)), None),
])
def test_validate_item(item, code):
    assert validate_item(item) == code


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("bad,code", [
    (MissionItem(seq=0, command=31000), mavlink.MAV_MISSION_UNSUPPORTED),
    (wp(0, 47, 8, 30, frame=4), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (wp(0, 95, 8, 30), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    (wp(0, 47, 190, 30), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
])
def test_a_rejected_upload_keeps_the_previous_mission(firmware, bad, code):
    client, veh = start(firmware, log=False)
    try:
        good = wire(route(8), firmware)
        client.upload(good)
        before = veh.stored(0)
        items = route(30)
        items[17] = bad.with_seq(17)
        with pytest.raises(MissionRejected) as info:
            client.upload(wire(items, firmware))
        assert info.value.result == code
        assert info.value.seq == 17 + (firmware == "ardupilot")
        assert veh.stored(0) == before
    finally:
        veh.stop()


def test_no_space_and_denied_while_flying():
    client, veh = start("px4", settings=FAST.replace(vehicle_capacity=20), log=False, time_scale=1.0)
    try:
        with pytest.raises(MissionRejected, match="NO_SPACE"):
            client.upload(route(21))
        client.upload(route(8))
        client.start_mission()
        with pytest.raises(MissionRejected, match="DENIED"):
            client.upload(route(6))
        with pytest.raises(MissionRejected, match="DENIED"):
            client.clear()
        assert len(veh.stored(0)) == 8
        # fence and rally may still change in flight
        client.upload([MissionItem(seq=0, command=5100, mission_type=2, params=(0, 0, 0, 0, HOME[0], HOME[1], 20))])
    finally:
        veh.stop()


# --- firmware behaviours on the wire -----------------------------------------------------------------

def raw_client(firmware, settings=FAST):
    gcs, vend = memory_pair()
    veh = SimVehicle(vend, firmware=firmware, settings=settings, home=HOME, log=False).start()
    return gcs, veh


def next_of(link, kinds, timeout=1.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = link.recv(timeout=0.05)
        if m is not None and m.get_type() in kinds:
            return m
    return None


def test_ardupilot_nacks_out_of_sequence_and_goes_on():
    gcs, veh = raw_client("ardupilot")
    try:
        assert next_of(gcs, {"HEARTBEAT"}).autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        items = wire(route(4), "ardupilot")
        gcs.send(gcs.mav.mission_count_encode(1, 1, len(items), 0))
        req = next_of(gcs, {"MISSION_REQUEST", "MISSION_REQUEST_INT"})
        assert req.get_type() == "MISSION_REQUEST" and req.seq == 0
        gcs.send(encode_item(gcs, items[2], target_system=1, target_component=1))  # out of order
        ack = next_of(gcs, {"MISSION_ACK"})
        assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
        req = next_of(gcs, {"MISSION_REQUEST"})
        assert req.seq == 0  # and it keeps asking for what it needs
        for it in items:
            gcs.send(encode_item(gcs, it, target_system=1, target_component=1))
            m = next_of(gcs, {"MISSION_REQUEST", "MISSION_ACK"})
        assert m.get_type() == "MISSION_ACK" and m.type == mavlink.MAV_MISSION_ACCEPTED
        assert len(veh.stored(0)) == len(items)
        # a duplicate of the last item (our ACK lost) is acknowledged again
        gcs.send(encode_item(gcs, items[-1], target_system=1, target_component=1))
        assert next_of(gcs, {"MISSION_ACK"}).type == mavlink.MAV_MISSION_ACCEPTED
    finally:
        veh.stop()


def test_ardupilot_cancels_a_stalled_upload_px4_drops_it_silently():
    gcs, veh = raw_client("ardupilot")
    try:
        gcs.send(gcs.mav.mission_count_encode(1, 1, 5, 0))
        t = time.monotonic()
        ack = next_of(gcs, {"MISSION_ACK"}, timeout=3.0)
        assert ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
        assert time.monotonic() - t >= FAST.vehicle_upload_timeout * 0.9
        assert veh.upload is None and len(veh.stored(0)) == 1  # home only
    finally:
        veh.stop()
    gcs, veh = raw_client("px4")
    try:
        assert next_of(gcs, {"HEARTBEAT"}).autopilot == mavlink.MAV_AUTOPILOT_PX4
        gcs.send(gcs.mav.mission_count_encode(1, 1, 5, 0))
        seen = []
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            m = gcs.recv(timeout=0.02)
            if m is not None and m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK"):
                seen.append(m.get_type())
        assert seen and set(seen) == {"MISSION_REQUEST_INT"}
        assert len(seen) == FAST.max_retries + 1 and veh.upload is None and veh.counts["dropped"] == 1
    finally:
        veh.stop()


def test_ardupilot_home_at_seq0_and_empty_download():
    client, veh = start("ardupilot", log=False)
    try:
        got = client.download()
        assert len(got) == 1 and (got[0].lat, got[0].lon) == pytest.approx(HOME[:2])
        client.upload(wire(route(5), "ardupilot"))
        got = client.download()
        assert len(got) == 6 and got[0].alt == pytest.approx(HOME[2])
        client.clear()
        assert len(client.download()) == 1
    finally:
        veh.stop()


def test_bad_vehicle_options():
    _, vend = memory_pair()
    with pytest.raises(InputError, match="firmware"):
        SimVehicle(vend, firmware="inav")
    with pytest.raises(InputError, match="time scale"):
        SimVehicle(vend, time_scale=0)
    with pytest.raises(InputError, match="climb_speed"):
        FlightProfile(climb_speed=-1)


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
    flight = Flight(items, home=HOME, profile=profile)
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
        end = time.monotonic() + 10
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
        assert positions > 3 and currents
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


def test_ground_station_cancel_ends_the_upload_and_keeps_the_old_mission():
    gcs, veh = raw_client("px4")
    try:
        gcs.send(gcs.mav.mission_count_encode(1, 1, 5, 0))
        assert next_of(gcs, {"MISSION_REQUEST_INT"}).seq == 0
        gcs.send(gcs.mav.mission_ack_encode(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0))
        time.sleep(0.05)
        assert veh.upload is None and veh.counts["cancelled_by_gcs"] == 1 and veh.stored(0) == []
    finally:
        veh.stop()


def test_fly_after_upload():
    ended = []
    client, veh = start("px4", log=False, fly=True, time_scale=1000.0, on_flight_end=ended.append)
    try:
        client.upload(route(5))
        end = time.monotonic() + 10
        while not ended and time.monotonic() < end:
            time.sleep(0.02)
        assert ended == [None] and veh.last_flight.reached == [0, 1, 2, 3, 4]
    finally:
        veh.stop()
