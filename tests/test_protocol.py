"""Mission protocol client against the simulated vehicles, scripted vehicles and lossy links."""

from __future__ import annotations

import math
import threading
import time

import pytest

from ground_station.link import FaultyLink, Link, mavlink, memory_pair, open_link
from ground_station.protocol import (
    CommandRejected,
    HeartbeatTimeout,
    MissionClient,
    MissionRejected,
    ProtocolError,
    TransferTimeout,
    VerifyError,
    compare_items,
    decode_item,
    encode_item,
    plan_from_wire,
    result_name,
)
from ground_station.vehicle import SimVehicle
from missionplanner.errors import InputError
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.settings import DEFAULT

FAST = DEFAULT.replace(item_timeout=0.01, transfer_timeout=0.2, heartbeat_timeout=3.0,
                       vehicle_upload_timeout=0.5, transfer_deadline=30.0)
UDP = FAST.replace(item_timeout=0.05, transfer_timeout=0.5)
HOME = (47.397742, 8.545594, 488.0)


def mission(n=10, *, lat=HOME[0], lon=HOME[1]):
    items = [MissionItem(seq=0, command=22, params=(0, 0, 0, math.nan, 0, 0, 30))]
    items += [MissionItem(seq=k, command=16, params=(0, 2.0, 0, math.nan, lat + k * 1.3e-4, lon + k * 0.7e-4,
                                                     30 + (k % 9) * 1.25)) for k in range(1, n - 2)]
    items += [MissionItem(seq=n - 2, command=178, frame=2, params=(1, 8.5, -1, 0, 0, 0, 0)),
              MissionItem(seq=n - 1, command=21, params=(0, 0, 0, math.nan, 0, 0, 0))]
    return items


def fence():
    pts = [(HOME[0] - 1e-3, HOME[1] - 1e-3), (HOME[0] - 1e-3, HOME[1] + 1e-3), (HOME[0] + 1e-3, HOME[1] + 1e-3),
           (HOME[0] + 1e-3, HOME[1] - 1e-3)]
    items = [MissionItem(seq=k, command=5001, frame=0, mission_type=1, params=(4, 0, 0, 0, la, lo, 0))
             for k, (la, lo) in enumerate(pts)]
    items.append(MissionItem(seq=4, command=5004, frame=0, mission_type=1,
                             params=(25.0, 0, 0, 0, HOME[0], HOME[1], 0)))
    return items


def rally():
    return [MissionItem(seq=k, command=5100, frame=3, mission_type=2,
                        params=(0, 0, 0, 0, HOME[0] + k * 2e-4, HOME[1], 15.0 + k)) for k in range(3)]


def plan(n=10, firmware="px4"):
    return MissionPlan(mission=mission(n), fence=fence(), rally=rally(), home=HOME, firmware=firmware)


def connected(firmware="px4", settings=FAST, vehicle_link=None, gcs_link=None, **kw):
    if vehicle_link is None:
        gcs_link, vehicle_link = memory_pair()
    veh = SimVehicle(vehicle_link, firmware=firmware, settings=settings, home=HOME, log=False, **kw).start()
    client = MissionClient(gcs_link, settings=settings)
    client.wait_heartbeat()
    return client, veh


def canonical(items):
    return [it.with_seq(k) for k, it in enumerate(items)]


# --- encoding and comparison --------------------------------------------------------------------

def test_encode_decode_keeps_1e7_degrees_float32_params_and_nan():
    gcs, _ = memory_pair()
    it = MissionItem(seq=4, command=16, params=(1.5, math.nan, 0.1, -2, 47.123456789, -122.987654321, 33.3),
                     frame=6, current=1, autocontinue=0, mission_type=0)
    msg = encode_item(gcs, it, target_system=1, target_component=1)
    assert (msg.x, msg.y) == (471234568, -1229876543)
    back = decode_item(msg)
    assert compare_items([it], [back]) == []
    assert math.isnan(back.params[1]) and back.frame == 6 and back.autocontinue == 0


def test_compare_allows_only_the_listed_equivalences():
    base = MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 47.0, 8.0, 30.1), frame=3)

    def vary(**kw):
        d = {"seq": 1, "command": 16, "params": base.params, "frame": 3}
        d.update(kw)
        return MissionItem(**d)
    assert compare_items([base], [vary(frame=6)]) == []
    assert compare_items([vary(frame=0)], [vary(frame=5)]) == []
    assert compare_items([vary(frame=10)], [vary(frame=11)]) == []
    assert compare_items([base], [vary(params=(0, 0, 0, 0, 47.00000001, 8.0, 30.1000001))]) == []  # 1e7, f32
    assert compare_items([base], [vary(frame=0)])
    assert compare_items([base], [vary(frame=5)])
    assert compare_items([base], [vary(params=(0, 0, 0, 0, 47.0000002, 8.0, 30.1))])
    assert compare_items([base], [vary(params=(0, 0, 0, 0, 47.0, 8.0, 30.2))])
    assert compare_items([base], [vary(command=17)])
    assert compare_items([base], [])
    home = MissionItem(seq=0, command=16, frame=0, params=(0, 0, 0, 0, 1, 2, 3))
    other_home = MissionItem(seq=0, command=16, frame=0, params=(0, 0, 0, 0, 5, 6, 7))
    assert compare_items([home, base], [other_home, base], skip_home=True) == []
    assert compare_items([home, base], [other_home, base])


def test_every_result_code_has_a_clear_message():
    for code in range(1, 16):
        exc = MissionRejected(code, mission_type=1, operation="upload", seq=3)
        text = str(exc)
        assert result_name(code) in text and "fence upload at item 3" in text and exc.result == code
        assert exc.exit_code == 13


# --- round trips ---------------------------------------------------------------------------------

@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_memory_round_trip_mission_fence_rally(firmware):
    client, veh = connected(firmware)
    try:
        assert client.vehicle.firmware == firmware
        p = plan(12, firmware)
        reports = client.upload_plan(p, verify=True)
        assert set(reports) == {0, 1, 2}
        assert reports[0].count == 12 + (firmware == "ardupilot")
        back = client.download_plan()
        for t in (0, 1, 2):
            assert compare_items(canonical(p.items(t)), back.items(t)) == [], t
        if firmware == "ardupilot":
            assert veh.stored(0)[0].lat == HOME[0]  # seq 0 is the vehicle's home
        # ArduPilot: from seq 0; PX4: asked for by MAV_CMD_REQUEST_MESSAGE(HOME_POSITION)
        assert back.home == pytest.approx(HOME)
        assert len(veh.stored(0)) == 12 + (firmware == "ardupilot")
    finally:
        veh.stop()


def uploaded_and_downloaded(client, firmware, n):
    """Upload a plan of ``n`` mission items (with fence and rally) with verify, download it again, and
    check that every item came back; returns the downloaded plan."""
    p = plan(n, firmware)
    client.upload_plan(p, mission_types=(0, 1, 2), verify=True)
    back = client.download_plan()
    for t in (0, 1, 2):
        assert compare_items(canonical(p.items(t)), back.items(t)) == []
    return back


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_udp_loopback_round_trip(firmware):
    vlink = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    glink = open_link(f"udpout:127.0.0.1:{vlink.local_address[1]}")
    client, veh = connected(firmware, UDP, vehicle_link=vlink, gcs_link=glink)
    try:
        uploaded_and_downloaded(client, firmware, 40)
    finally:
        veh.stop()
        glink.close()
        vlink.close()


KEY = bytes(range(1, 33))


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_signed_round_trip_over_a_lossy_link(firmware):
    gcs_link, vehicle_link = memory_pair()
    gcs_link.sign(KEY)
    vehicle_link.sign(KEY)
    wire = []
    gcs_link.add_tap(lambda d, data, t: wire.append(data))
    lossy = FaultyLink(gcs_link, drop=0.1, duplicate=0.1, reorder=0.1, seed=5, direction="tx")
    client, veh = connected(firmware, FAST.replace(max_retries=10), vehicle_link=vehicle_link, gcs_link=lossy)
    try:
        uploaded_and_downloaded(client, firmware, 30)
        assert all(f[2] & 0x01 for f in wire)  # every frame both ways is signed
        assert vehicle_link.mav.signing.badsig_count > 0  # the duplicates were replays, dropped
    finally:
        veh.stop()


def test_signing_mismatch_is_explained():
    # the vehicle signs, we do not: heard, but our requests are ignored
    gcs_link, vehicle_link = memory_pair()
    vehicle_link.sign(KEY)
    client, veh = connected("px4", vehicle_link=vehicle_link, gcs_link=gcs_link)
    try:
        with pytest.raises(TransferTimeout) as info:
            client.upload(mission(4))
        assert "signs its frames" in str(info.value)
    finally:
        veh.stop()
    # both sign, with different keys: not even heard
    gcs_link, vehicle_link = memory_pair()
    vehicle_link.sign(KEY)
    gcs_link.sign(bytes(32))
    veh = SimVehicle(vehicle_link, firmware="px4", settings=FAST, home=HOME, log=False).start()
    try:
        with pytest.raises(HeartbeatTimeout) as info:
            MissionClient(gcs_link, settings=FAST).wait_heartbeat(timeout=0.5)
        assert "does not match our key" in str(info.value)
    finally:
        veh.stop()


@pytest.fixture
def serial_cable():
    """Two serial devices joined like a null-modem cable: each end is a pseudo-terminal that pyserial
    opens as it would a telemetry radio; a thread copies bytes between the two masters."""
    pty = pytest.importorskip("pty", reason="pseudo-terminals need a POSIX system")
    import os
    import select
    import tty

    ends = []
    for _ in range(2):
        master, slave = pty.openpty()
        tty.setraw(slave)
        ends.append((master, slave))
    (m1, s1), (m2, s2) = ends
    done = threading.Event()

    def copy():
        while not done.is_set():
            ready, _, _ = select.select([m1, m2], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    return
                os.write(m2 if fd == m1 else m1, data)

    t = threading.Thread(target=copy, daemon=True)
    t.start()
    yield os.ttyname(s1), os.ttyname(s2)
    done.set()
    t.join(timeout=1.0)
    for fd in (m1, s1, m2, s2):
        os.close(fd)


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_serial_round_trip(firmware, serial_cable):
    vehicle_dev, gcs_dev = serial_cable
    vlink = open_link(vehicle_dev, source_system=1, source_component=1, baud=57600)
    glink = open_link(gcs_dev, baud=57600)
    client, veh = connected(firmware, UDP, vehicle_link=vlink, gcs_link=glink)
    try:
        assert uploaded_and_downloaded(client, firmware, 20).home == pytest.approx(HOME)
    finally:
        veh.stop()
        glink.close()
        vlink.close()


@pytest.mark.parametrize("firmware,request_type", [("ardupilot", "MISSION_REQUEST"), ("px4", "MISSION_REQUEST_INT")])
def test_both_request_message_types_are_served(firmware, request_type):
    client, veh = connected(firmware)
    try:
        client.upload(MissionPlan(mission=mission(6), firmware=firmware, home=HOME).wire_items(0))
        assert client.stats.by_type.get(request_type, 0) >= 6
        other = ({"MISSION_REQUEST", "MISSION_REQUEST_INT"} - {request_type}).pop()
        assert other not in client.stats.by_type
    finally:
        veh.stop()


def test_clear_set_current_and_start():
    client, veh = connected("px4")
    try:
        client.upload(mission(6))
        client.set_current(3)
        assert veh.current == 3
        with pytest.raises(CommandRejected, match="stayed at item 3"):
            client.set_current(50)
        client.clear()
        assert veh.stored(0) == [] and client.download() == []
        with pytest.raises(CommandRejected, match="MISSION_START"):
            client.start_mission()  # nothing to fly
        with pytest.raises(InputError, match="count 0"):
            client.upload([])
        with pytest.raises(InputError, match="seq"):
            client.upload([it.with_seq(it.seq + 1) for it in mission(3)])
    finally:
        veh.stop()


# --- lossy links -----------------------------------------------------------------------------------

# a loaded test machine may stall a thread for tens of ms: more retries, same protocol
LOSSY = FAST.replace(max_retries=10, transfer_timeout=0.5)


@pytest.mark.slow
def test_lossy_100_items_20_seeds_end_verified_or_clear_error_never_partial():
    outcomes = []
    for seed in range(20):
        firmware = ("ardupilot", "px4")[seed % 2]
        gcs, vend = memory_pair()
        lossy = FaultyLink(vend, drop=0.2, duplicate=0.05, reorder=0.05, seed=seed, delay_s=0.02, reorder_s=0.02)
        veh = SimVehicle(lossy, firmware=firmware, settings=LOSSY, home=HOME, log=False)
        # the vehicle holds an older mission: a failed upload must leave exactly that one
        old = MissionPlan(mission=mission(5, lat=HOME[0] + 0.01), firmware=firmware, home=HOME).wire_items(0)
        veh.missions[0] = list(old) if firmware == "px4" else [veh._home_item()] + list(old[1:])
        before = veh.stored(0)
        veh.start()
        new = MissionPlan(mission=mission(100), firmware=firmware, home=HOME).wire_items(0)
        try:
            client = MissionClient(gcs, settings=LOSSY)
            client.wait_heartbeat(timeout=10)
            client.upload(new)
            client.verify(new)
            outcomes.append("verified")
            stored = veh.stored(0)
            assert compare_items(new, stored, skip_home=firmware == "ardupilot") == []
        except ProtocolError as exc:
            outcomes.append(type(exc).__name__)
            assert str(exc)
            stored = veh.stored(0)
            assert stored == before or compare_items(new, stored, skip_home=firmware == "ardupilot") == []
        finally:
            veh.stop()
    assert len(outcomes) == 20
    assert outcomes.count("verified") >= 10, outcomes  # the protocol works, not just fails cleanly


# --- failures surface as specific errors ------------------------------------------------------------

class Scripted:
    """A minimal vehicle: heartbeats, and ``react(msg, link)`` for everything else."""

    def __init__(self, react, *, autopilot=mavlink.MAV_AUTOPILOT_PX4, system=1):
        self.gcs, self.link = memory_pair(vehicle=(system, 1))
        self.react = react
        self.autopilot = autopilot
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        next_hb = 0.0
        while not self.stop.is_set():
            if time.monotonic() >= next_hb:
                next_hb = time.monotonic() + 0.2
                self.link.send(self.link.mav.heartbeat_encode(2, self.autopilot, 0, 0, 3))
            msg = self.link.recv(timeout=0.005)
            if msg is not None and msg.get_type() != "HEARTBEAT":
                self.react(msg, self.link)

    def close(self):
        self.stop.set()
        self.thread.join(2)


@pytest.mark.parametrize("code", [c for c in range(1, 16) if c != 13])
def test_each_final_nack_code_surfaces(code):
    def react(msg, link: Link):
        if msg.get_type() == "MISSION_COUNT":
            link.send(link.mav.mission_request_int_encode(255, 190, 0, msg.mission_type))
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.send(link.mav.mission_ack_encode(255, 190, code, msg.mission_type))
    v = Scripted(react)
    try:
        client = MissionClient(v.gcs, settings=FAST)
        client.wait_heartbeat()
        with pytest.raises(MissionRejected) as info:
            client.upload(mission(4))
        assert info.value.result == code and result_name(code) in str(info.value)
        assert info.value.seq == 0
    finally:
        v.close()


def test_invalid_sequence_is_final_only_when_the_vehicle_stops_requesting():
    def react(msg, link):
        if msg.get_type() == "MISSION_COUNT":
            link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_INVALID_SEQUENCE, 0))
    v = Scripted(react)
    try:
        client = MissionClient(v.gcs, settings=FAST.replace(transfer_attempts=1))
        client.wait_heartbeat()
        with pytest.raises(MissionRejected) as info:
            client.upload(mission(4))
        assert info.value.result == mavlink.MAV_MISSION_INVALID_SEQUENCE
    finally:
        v.close()
    # and with a vehicle that NACKs stray items but keeps requesting (ArduPilot), the upload succeeds
    client, veh = connected("ardupilot")
    try:
        dup_link = FaultyLink(client.link, duplicate=0.5, seed=2, direction="tx")
        client.link = dup_link
        report = client.upload(MissionPlan(mission=mission(30), firmware="ardupilot", home=HOME).wire_items(0))
        assert report.invalid_sequence_nacks > 0
        assert len(veh.stored(0)) == 31
    finally:
        veh.stop()


def test_clear_nack_surfaces_and_acks_of_other_types_are_ignored():
    def react(msg, link: Link):
        if msg.get_type() == "MISSION_CLEAR_ALL":
            link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 2))  # rally, not ours
            link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_DENIED, msg.mission_type))
    v = Scripted(react)
    try:
        client = MissionClient(v.gcs, settings=FAST)
        client.wait_heartbeat()
        with pytest.raises(MissionRejected, match="clear") as info:
            client.clear(mission_type=1)
        assert info.value.result == mavlink.MAV_MISSION_DENIED
    finally:
        v.close()


def test_silent_vehicle_times_out_inside_the_deadline():
    v = Scripted(lambda msg, link: None)
    try:
        client = MissionClient(v.gcs, settings=FAST)
        client.wait_heartbeat()
        bound = FAST.transfer_attempts * (FAST.max_retries + 1) * FAST.item_timeout + 1.0
        for op in (lambda: client.upload(mission(5)), client.download, client.clear, lambda: client.set_current(1)):
            t = time.monotonic()
            with pytest.raises(TransferTimeout, match="retr"):
                op()
            assert time.monotonic() - t < bound
        # a vehicle that keeps half-talking is bounded by the overall deadline
        t = time.monotonic()
        with pytest.raises(TransferTimeout):
            client.upload(mission(5), deadline=0.05)
        assert time.monotonic() - t < 0.5
    finally:
        v.close()


def test_no_heartbeat_is_a_heartbeat_timeout():
    gcs, _ = memory_pair()
    client = MissionClient(gcs, settings=FAST)
    t = time.monotonic()
    with pytest.raises(HeartbeatTimeout, match="no vehicle heartbeat"):
        client.wait_heartbeat(timeout=0.3)
    assert time.monotonic() - t < 1.0
    with pytest.raises(ProtocolError, match="wait_heartbeat"):
        client.download()


def test_messages_for_another_target_or_type_are_ignored():
    client, veh = connected("px4")
    stop = threading.Event()
    impostor = memory_pair(gcs=(1, 1))[0].mav  # an encoder with the vehicle's own identity

    def inject():
        while not stop.is_set():
            for msg in (impostor.mission_ack_encode(99, 190, mavlink.MAV_MISSION_DENIED, 0),
                        impostor.mission_ack_encode(255, 42, mavlink.MAV_MISSION_ERROR, 0),
                        impostor.mission_ack_encode(255, 190, mavlink.MAV_MISSION_NO_SPACE, 2),
                        impostor.mission_request_int_encode(99, 190, 0, 0),
                        impostor.mission_count_encode(98, 0, 0, 0)):
                veh.link.send(msg)
            time.sleep(0.002)
    for _ in range(10):  # a burst the client has to wade through before the first request
        for msg in (impostor.mission_ack_encode(99, 190, mavlink.MAV_MISSION_DENIED, 0),
                    impostor.mission_request_int_encode(255, 190, 0, 1),
                    impostor.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 1)):
            veh.link.send(msg)
    t = threading.Thread(target=inject, daemon=True)
    t.start()
    try:
        items = mission(20)
        client.upload(items)
        client.verify(items)
        assert client.stats.ignored >= 20
        # and the vehicle ignores what is addressed to another vehicle
        client.link.send(client.link.mav.mission_clear_all_encode(7, 1, 0))
        time.sleep(0.05)
        assert len(veh.stored(0)) == 20
    finally:
        stop.set()
        t.join(2)
        veh.stop()


def test_other_vehicles_heartbeats_are_not_mistaken():
    gcs, vend = memory_pair(vehicle=(7, 1))
    other = memory_pair(gcs=(3, 1))[0].mav
    vend.send(other.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    veh = SimVehicle(vend, firmware="px4", settings=FAST, home=HOME, log=False).start()
    try:
        client = MissionClient(gcs, settings=FAST, target_system=7)
        assert client.wait_heartbeat().system == 7
    finally:
        veh.stop()


class LossyStore(SimVehicle):
    """A vehicle that stores latitudes rounded to 1e-5 degrees (as some firmwares' float storage would)."""

    def _on_item(self, item, partner):
        p = list(item.params)
        p[4] = round(p[4], 5)
        super()._on_item(MissionItem(seq=item.seq, command=item.command, params=tuple(p), frame=item.frame,
                                     current=item.current, autocontinue=item.autocontinue,
                                     mission_type=item.mission_type), partner)


def test_verify_catches_a_vehicle_that_changes_items():
    gcs, vend = memory_pair()
    veh = LossyStore(vend, firmware="px4", settings=FAST, home=HOME, log=False).start()
    try:
        client = MissionClient(gcs, settings=FAST)
        client.wait_heartbeat()
        items = mission(8)
        client.upload(items)
        with pytest.raises(VerifyError, match="item 1: x") as info:
            client.verify(items)
        assert info.value.exit_code == 14 and info.value.differences
    finally:
        veh.stop()


def test_plan_from_wire_strips_ardupilot_home():
    wire = MissionPlan(mission=mission(4), home=HOME, firmware="ardupilot").wire_items(0)
    p = plan_from_wire({0: wire}, firmware="ardupilot")
    assert p.home == HOME and [it.seq for it in p.mission] == [0, 1, 2, 3]
    assert plan_from_wire({0: wire[1:]}, firmware="px4").home is None


@pytest.mark.parametrize("answer", ["silent", "unsupported"])
def test_px4_download_without_a_home_answer_still_succeeds(answer):
    class NoHome(SimVehicle):
        def _on_request_message(self, msg, partner):
            if answer == "unsupported":
                self._send(self.link.mav.command_ack_encode(int(msg.command), 3, 0, 0, partner[0], partner[1]))

    gcs, vend = memory_pair()
    veh = NoHome(vend, firmware="px4", settings=FAST, home=HOME, log=False).start()
    try:
        client = MissionClient(gcs, settings=FAST)
        client.wait_heartbeat()
        p = plan(5, "px4")
        client.upload_plan(p)
        back = client.download_plan()
        assert back.home is None
        assert compare_items(canonical(p.items(0)), back.items(0)) == []
    finally:
        veh.stop()
