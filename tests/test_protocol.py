"""Mission protocol client against the firmware-true simulated vehicles, scripted vehicles and lossy links.

Most tests run on a `VirtualClock`: both ends in one thread, ArduPilot's and PX4's real timings (1 s and
0.25 s re-requests, 8 s and 5 s give-ups) in virtual seconds, so a seeded fault pattern gives one outcome
on any machine, however loaded. Real clocks are used only where a real transport is the point (UDP,
serial).
"""

from __future__ import annotations

import math

import pytest

from ground_station.link import REAL_CLOCK, FaultyLink, Link, VirtualClock, mavlink, memory_pair, open_link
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
    item_problem,
    plan_from_wire,
    result_name,
)
from ground_station.vehicle import SimVehicle
from missionplanner.errors import InputError
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.settings import DEFAULT

#: real-clock transports (UDP, serial): short periods on both ends, a lossless link
UDP = DEFAULT.replace(item_timeout=0.05, heartbeat_timeout=5.0, ardupilot_request_period=0.1,
                      px4_request_period=0.05, vehicle_upload_timeout=3.0, px4_protocol_timeout=3.0)
HOME = (47.397742, 8.545594, 488.0)
LATENCY = DEFAULT.link_latency


def mission(n=10, *, lat=HOME[0], lon=HOME[1]):
    """Items as the mission builder makes them: param4 NaN, altitudes that are not whole centimetres."""
    items = [MissionItem(seq=0, command=22, params=(0, 0, 0, math.nan, 0, 0, 30))]
    items += [MissionItem(seq=k, command=16, params=(0, 2.0, 0, math.nan, lat + k * 1.3e-4, lon + k * 0.7e-4,
                                                     30 + (k % 9) * 1.25 + 0.0137)) for k in range(1, n - 2)]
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


def wire(items, firmware):
    return MissionPlan(mission=items, home=HOME, firmware=firmware).wire_items(0)


def sim(firmware="px4", *, settings=DEFAULT, vehicle_cls=SimVehicle, wrap_vehicle=None, wrap_gcs=None, **kw):
    """(client, vehicle, clock) on a virtual clock, the vehicle with its firmware's own timings."""
    clock = VirtualClock()
    gcs, vend = memory_pair(clock=clock, latency=LATENCY)
    vlink = wrap_vehicle(vend) if wrap_vehicle else vend
    glink = wrap_gcs(gcs) if wrap_gcs else gcs
    veh = vehicle_cls(vlink, firmware=firmware, settings=settings, home=HOME, log=False, **kw).start()
    client = MissionClient(glink, settings=settings)
    client.wait_heartbeat()
    return client, veh, clock


def connected(firmware="px4", settings=UDP, vehicle_link=None, gcs_link=None, **kw):
    """A real-clock pair (threads)."""
    veh = SimVehicle(vehicle_link, firmware=firmware, settings=settings, home=HOME, log=False, **kw).start()
    client = MissionClient(gcs_link, settings=settings)
    client.wait_heartbeat()
    return client, veh


def canonical(items):
    return [it.with_seq(k) for k, it in enumerate(items)]


def sent(link, kind):
    """Count the frames of one message type that ``link`` sends from now on."""
    seen = []
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True

    def tap(direction, data, t):
        if direction == "tx":
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == kind:
                    seen.append(m)
    link.add_tap(tap)
    return seen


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


def test_the_wire_matches_pymavlinks_own_mavwp_loader(tmp_path):
    """A QGC WPL file read by pymavlink's MAVWPLoader and by us must give the same items on the wire
    (an independent reference for encode_item: a symmetric bug of ours would show here)."""
    from pymavlink import mavwp

    from missionplanner.mission.files import read_waypoints_file

    text = ("QGC WPL 110\n"
            "0\t1\t0\t16\t0\t0\t0\t0\t47.3977420\t8.5455940\t488.000000\t1\n"
            "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t30.000000\t1\n"
            "2\t0\t3\t16\t2.5\t1.5\t0\t45\t47.3990000\t8.5461234\t41.370000\t1\n"
            "3\t0\t3\t16\t0\t0\t0\t0\t-35.3632611\t149.1652299\t55.5\t0\n"
            "4\t0\t2\t178\t1\t8.5\t-1\t0\t0\t0\t0\t1\n"
            "5\t0\t3\t21\t0\t0\t0\t0\t47.3979\t8.5457\t0\t1\n")
    path = tmp_path / "m.waypoints"
    path.write_text(text)
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    reference = [loader.wp(k) for k in range(loader.count())]
    ours = MissionPlan(mission=read_waypoints_file(path, firmware="ardupilot").mission, home=HOME,
                       firmware="ardupilot").wire_items(0)
    gcs, _ = memory_pair()
    assert len(ours) == len(reference)
    for ref, it in zip(reference[1:], ours[1:], strict=True):  # seq 0 is home, overwritten by the vehicle
        msg = encode_item(gcs, it, target_system=1, target_component=1)
        packed = gcs.mav.parse_buffer(gcs.pack(msg))[0]  # what a receiver decodes off the wire
        assert (packed.seq, packed.command) == (ref.seq, ref.command)
        assert {packed.frame, ref.frame} <= {ref.frame, {0: 5, 3: 6, 10: 11}.get(ref.frame, ref.frame)}
        assert packed.autocontinue == ref.autocontinue
        for name in ("param1", "param2", "param3", "param4", "z"):
            assert getattr(packed, name) == pytest.approx(getattr(ref, name), rel=1e-7, abs=1e-6), name
        scale = 1e7 if ref.frame != 2 else 1
        assert (packed.x, packed.y) == (round(ref.x * scale), round(ref.y * scale))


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


def test_compare_per_firmware_is_what_each_keeps():
    sent_wp = MissionItem(seq=1, command=16, params=(2.7, 1.5, 3.0, math.nan, 47.0, 8.0, 51.367), frame=3)
    # ArduPilot (copter): param1 as whole seconds, params 2–4 dropped, whole centimetres (51.367 → 51.36)
    ap = MissionItem(seq=1, command=16, params=(2.0, 0.0, 0.0, 0.0, 47.0, 8.0, 51.36), frame=3)
    assert compare_items([sent_wp], [ap], firmware="ardupilot") == []
    assert compare_items([sent_wp], [ap])  # a strict comparison fails on what ArduPilot cannot keep
    wrong_alt = MissionItem(seq=1, command=16, params=(2.0, 0, 0, 0, 47.0, 8.0, 51.34), frame=3)
    assert any("param7" in d for d in compare_items([sent_wp], [wrong_alt], firmware="ardupilot"))
    wrong_hold = MissionItem(seq=1, command=16, params=(3.0, 0, 0, 0, 47.0, 8.0, 51.36), frame=3)
    assert any("param1" in d for d in compare_items([sent_wp], [wrong_hold], firmware="ardupilot"))
    land = MissionItem(seq=2, command=21, params=(0, 0, 0, math.nan, 0, 0, 0))
    assert compare_items([land], [land.with_seq(2).__class__(seq=2, command=21, params=(0, 0, 0, 1.0, 0, 0, 0))],
                         firmware="ardupilot") == []  # param4 kept as its sign: NaN reads back as 1
    # PX4: params 1, 2 and the yaw (mod 360°) kept, param3 dropped, altitude as float
    yawed = MissionItem(seq=0, command=16, params=(2.7, 1.5, 3.0, -90.0, 47.0, 8.0, 51.37), frame=3)
    px4 = MissionItem(seq=0, command=16, params=(2.7, 1.5, 0.0, 270.0, 47.0, 8.0, 51.37), frame=6)
    assert compare_items([yawed], [px4], firmware="px4") == []
    assert compare_items([yawed], [MissionItem(seq=0, command=16, params=(2.7, 1.5, 0.0, 260.0, 47.0, 8.0, 51.37),
                                               frame=6)], firmware="px4")


def test_arduplane_keeps_a_waypoints_acceptance_radius_and_pass_by_as_bytes():
    sent_wp = MissionItem(seq=1, command=16, params=(5.0, 300.0, 12.6, 0, 47.0, 8.0, 80.0), frame=3)
    plane = MissionItem(seq=1, command=16, params=(0.0, 255.0, 12.0, 0.0, 47.0, 8.0, 80.0), frame=3)
    assert compare_items([sent_wp], [plane], firmware="ardupilot", plane=True) == []
    assert compare_items([sent_wp], [plane], firmware="ardupilot")  # a copter keeps param1 instead


def test_every_result_code_has_a_clear_message():
    for code in range(1, 16):
        exc = MissionRejected(code, mission_type=1, operation="upload", seq=3)
        text = str(exc)
        assert result_name(code) in text and "fence upload at item 3" in text and exc.result == code
        assert exc.exit_code == 13


# --- round trips ---------------------------------------------------------------------------------

@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_round_trip_mission_fence_rally_verifies_against_the_firmware(firmware):
    client, veh, _ = sim(firmware)
    p = plan(12, firmware)
    reports = client.upload_plan(p, verify=True)  # the builder's NaN param4 and odd altitudes verify
    assert set(reports) == {0, 1, 2}
    assert reports[0].count == 12 + (firmware == "ardupilot")
    back = client.download_plan()
    for t in (0, 1, 2):
        assert compare_items(canonical(p.items(t)), back.items(t), firmware=firmware) == [], t
    if firmware == "ardupilot":
        assert veh.stored(0)[0].lat == pytest.approx(HOME[0])  # seq 0 is the vehicle's home
        assert back.mission[1].alt == pytest.approx(31.26, abs=1e-6)  # 31.2637 kept in whole centimetres
    # ArduPilot: from seq 0; PX4: asked for by MAV_CMD_REQUEST_MESSAGE(HOME_POSITION)
    assert back.home == pytest.approx(HOME, abs=1e-2)
    assert len(veh.stored(0)) == 12 + (firmware == "ardupilot")


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_udp_loopback_round_trip(firmware):
    vlink = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    glink = open_link(f"udpout:127.0.0.1:{vlink.local_address[1]}")
    client, veh = connected(firmware, UDP, vehicle_link=vlink, gcs_link=glink)
    try:
        p = plan(40, firmware)
        client.upload_plan(p, verify=True)
        back = client.download_plan()
        assert compare_items(canonical(p.mission), back.mission, firmware=firmware) == []
    finally:
        veh.stop()
        glink.close()
        vlink.close()


KEY = bytes(range(1, 33))


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_signed_round_trip_over_a_lossy_link(firmware):
    frames = []

    def sign_gcs(g):
        g.sign(KEY)
        g.add_tap(lambda d, data, t: frames.append(data))
        return FaultyLink(g, drop=0.1, duplicate=0.1, reorder=0.1, seed=5, direction="tx")

    def sign_vehicle(v):
        v.sign(KEY)
        return v
    client, veh, _ = sim(firmware, wrap_gcs=sign_gcs, wrap_vehicle=sign_vehicle)
    p = plan(30, firmware)
    client.upload_plan(p, verify=True)
    assert all(f[2] & 0x01 for f in frames)  # every frame both ways is signed
    assert veh.link.mav.signing.badsig_count > 0  # the duplicates were replays, dropped


def test_signing_mismatch_is_explained():
    # the vehicle signs, we do not: heard, but our requests are ignored
    client, veh, _ = sim("px4", wrap_vehicle=lambda v: (v.sign(KEY), v)[1])
    with pytest.raises(TransferTimeout) as info:
        client.upload(mission(4))
    assert "signs its frames" in str(info.value)
    # both sign, with different keys: not even heard
    clock = VirtualClock()
    gcs_link, vehicle_link = memory_pair(clock=clock, latency=LATENCY)
    vehicle_link.sign(KEY)
    gcs_link.sign(bytes(32))
    SimVehicle(vehicle_link, firmware="px4", home=HOME, log=False).start()
    with pytest.raises(HeartbeatTimeout) as info:
        MissionClient(gcs_link).wait_heartbeat(timeout=3)
    assert "does not match our key" in str(info.value)


@pytest.fixture
def serial_cable():
    """Two serial devices joined like a null-modem cable: each end is a pseudo-terminal that pyserial
    opens as it would a telemetry radio; a thread copies bytes between the two masters."""
    pty = pytest.importorskip("pty", reason="pseudo-terminals need a POSIX system")
    import os
    import select
    import threading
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
        p = plan(20, firmware)
        client.upload_plan(p, verify=True)
        assert client.download_plan().home == pytest.approx(HOME, abs=1e-2)
    finally:
        veh.stop()
        glink.close()
        vlink.close()


@pytest.mark.parametrize("firmware,request_type", [("ardupilot", "MISSION_REQUEST"), ("px4", "MISSION_REQUEST_INT")])
def test_both_request_message_types_are_served(firmware, request_type):
    client, veh, _ = sim(firmware)
    client.upload(wire(mission(6), firmware))
    assert client.stats.by_type.get(request_type, 0) >= 6
    other = ({"MISSION_REQUEST", "MISSION_REQUEST_INT"} - {request_type}).pop()
    assert other not in client.stats.by_type


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_clear_set_current_and_start(firmware):
    client, veh, _ = sim(firmware)
    commands = sent(client.link, "COMMAND_LONG")
    client.upload(wire(mission(6), firmware))
    client.set_current(3)
    assert veh.current == 3
    assert [int(m.command) for m in commands] == [mavlink.MAV_CMD_DO_SET_MISSION_CURRENT]  # preferred
    with pytest.raises(CommandRejected, match="beyond its mission"):
        client.set_current(50)
    client.clear()
    assert len(client.download()) == (1 if firmware == "ardupilot" else 0)
    with pytest.raises(CommandRejected, match="MISSION_START"):
        client.start_mission()  # nothing to fly
    with pytest.raises(InputError, match="count 0"):
        client.upload([])
    with pytest.raises(InputError, match="seq"):
        client.upload([it.with_seq(it.seq + 1) for it in mission(3)])


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_clear_all_clears_every_type(firmware):
    client, veh, _ = sim(firmware)
    client.upload_plan(plan(8, firmware))
    client.clear(mission_type=mavlink.MAV_MISSION_TYPE_ALL)  # ArduPilot: UNSUPPORTED, so type by type
    assert veh.stored(1) == [] and veh.stored(2) == [] and len(veh.stored(0)) == (firmware == "ardupilot")


def test_set_current_falls_back_to_mission_set_current():
    def react(msg, link):
        if msg.get_type() == "COMMAND_LONG":
            link.send(link.mav.command_ack_encode(msg.command, mavlink.MAV_RESULT_UNSUPPORTED, 0, 0, 255, 190))
        elif msg.get_type() == "MISSION_SET_CURRENT":
            link.send(link.mav.mission_current_encode(msg.seq, 5, 0, 0))
    client, v = scripted(react)
    client.set_current(2)
    assert v.seen == ["COMMAND_LONG", "MISSION_SET_CURRENT"]


def test_items_are_sent_with_current_0():
    """ArduPilot takes current 2 as a guided-mode command and 3 as an altitude change, not as items."""
    client, veh, _ = sim("ardupilot")
    items = wire(mission(5), "ardupilot")
    items[2] = MissionItem(seq=2, command=16, current=2, params=items[2].params)
    client.upload(items, mission_type=0)
    client.verify(items)
    assert veh.counts.get("guided_requests", 0) == 0


# --- lossy links -----------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_lossy_100_items_seeded_uploads_all_verify_and_never_corrupt(firmware):
    """20 % drop, 10 % duplication, 10 % reordering both ways. On the virtual clock each seed has one
    outcome, so the expected outcome is exact: every upload verifies."""
    for seed in range(8):
        lossy = {}

        def wrap(v, seed=seed, lossy=lossy):
            lossy["link"] = FaultyLink(v, drop=0.2, duplicate=0.1, reorder=0.1, seed=seed)
            return lossy["link"]
        client, veh, clock = sim(firmware, wrap_vehicle=wrap)
        old = wire(mission(5, lat=HOME[0] + 0.01), firmware)
        veh.preload(0, old)
        new = wire(mission(100), firmware)
        report = client.upload(new)
        client.verify(new)
        assert compare_items(new, veh.stored(0), skip_home=firmware == "ardupilot", firmware=firmware) == []
        assert lossy["link"].counts["rx_drop"] > 10 and report.requests + report.resends >= 100
        assert clock.monotonic() < client.deadline_for(100)


@pytest.mark.slow
@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_700_items_at_20_percent_loss_finish_by_continuing(firmware):
    """The vehicle's capacity at 20 % loss: a stall continues where the vehicle's requests are, within
    a deadline sized to the item count."""
    client, veh, clock = sim(firmware, wrap_vehicle=lambda v: FaultyLink(v, drop=0.2, seed=11))
    items = [MissionItem(seq=k, command=16, params=(0, 0, 0, math.nan, HOME[0] + k * 1e-5, HOME[1], 40))
             for k in range(700)]
    if firmware == "ardupilot":
        items = [MissionItem(seq=0, command=16, frame=0, params=(0, 0, 0, 0, *HOME))] + [
            it.with_seq(k + 1) for k, it in enumerate(items[:699])]
    report = client.upload(items)
    assert report.attempts == 1 and report.seconds > DEFAULT.transfer_deadline  # more than the old fixed bound
    assert report.seconds < client.deadline_for(700)
    assert compare_items(items, veh.stored(0), skip_home=firmware == "ardupilot", firmware=firmware) == []


class DropMatching(FaultyLink):
    """Drops the frames for which ``drop_if(msg)`` is true (then counts them), passes the rest."""

    def __init__(self, inner, drop_if):
        super().__init__(inner)
        self.drop_if = drop_if
        self.dropped = []
        self._parser = mavlink.MAVLink(None)

    def send_bytes(self, frame):
        msgs = self._parser.parse_buffer(frame) or []
        if msgs and self.drop_if(msgs[0]):
            self.dropped.append(msgs[0])
            return
        super().send_bytes(frame)


def _is_accepted_ack(m):
    return m.get_type() == "MISSION_ACK" and m.type == mavlink.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_lost_final_ack_is_settled_by_download(firmware):
    links = {}

    def wrap(v):
        state = {"n": 0}

        def drop(m):  # the first final ACK of the vehicle is lost
            if _is_accepted_ack(m) and state["n"] == 0:
                state["n"] += 1
                return True
            return False
        links["v"] = DropMatching(v, drop)
        return links["v"]
    client, veh, _ = sim(firmware, wrap_vehicle=wrap)
    items = wire(mission(10), firmware)
    report = client.upload(items)
    assert len(links["v"].dropped) == 1
    assert compare_items(items, veh.stored(0), skip_home=firmware == "ardupilot", firmware=firmware) == []
    if firmware == "ardupilot":
        # ArduPilot answers the re-sent last item with MAV_MISSION_ERROR: outcome unknown, settled
        assert veh.counts["item_not_receiving"] >= 1 and report.unknown_outcomes == 1
        assert report.confirmed_by_download
    else:
        assert veh.counts["reacked_last_item"] >= 1 and not report.confirmed_by_download  # PX4 re-ACKs


class Cut(FaultyLink):
    """A ground-station end that stops delivering mission items after the first ``n`` (a radio that
    fades mid-upload), and passes everything else."""

    def __init__(self, inner, n):
        super().__init__(inner)
        self.n = n
        self.items = 0
        self._parser = mavlink.MAVLink(None)

    def send_bytes(self, frame):
        msgs = self._parser.parse_buffer(frame) or []
        if msgs and msgs[0].get_type() == "MISSION_ITEM_INT" and msgs[0].mission_type == 0:
            self.items += 1
            if self.items > self.n:
                return
        super().send_bytes(frame)


def test_failed_ardupilot_upload_says_the_mission_may_be_partial_and_shows_it():
    links = {}
    client, veh, _ = sim("ardupilot", settings=DEFAULT.replace(transfer_attempts=1),
                         wrap_gcs=lambda g: links.setdefault("g", Cut(g, 10)))
    old = wire(mission(30, lat=HOME[0] + 0.01), "ardupilot")
    veh.preload(0, old)
    new = wire(mission(20), "ardupilot")
    with pytest.raises(ProtocolError) as info:
        client.upload(new)
    text = str(info.value)
    assert "may now be partial" in text and "it now holds" in text and "first 9 of them" in text
    assert "ground-station clear" in text and info.value.vehicle_keeps_previous is False
    held = veh.stored(0)
    # truncated to the new count, new items written through at the front, old ones behind them
    assert len(held) == len(new)
    assert compare_items(new[1:10], held[1:10], firmware="ardupilot") == []
    assert compare_items(old[10:20], held[10:20], firmware="ardupilot") == []


def test_failed_px4_upload_keeps_the_previous_mission():
    client, veh, _ = sim("px4", settings=DEFAULT.replace(transfer_attempts=1),
                         wrap_gcs=lambda g: Cut(g, 10))
    old = mission(30, lat=HOME[0] + 0.01)
    veh.preload(0, old)
    before = veh.stored(0)
    with pytest.raises(ProtocolError, match="keeps its previous mission") as info:
        client.upload(mission(20))
    assert info.value.vehicle_keeps_previous is True
    assert veh.stored(0) == before


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_silence_limit_covers_the_vehicles_retry_periods_and_survives_lost_re_requests(firmware):
    """Item 3 cannot get through for 2.5 s (requests and items both lost): two and a half of
    ArduPilot's re-request periods, ten of PX4's. The client must still be waiting when it can."""
    window = {}

    def lost(m, kinds):
        if m.get_type() in kinds and m.seq == 3:
            now = clock["c"].monotonic()
            start = window.setdefault("t", now)
            if now - start < 2.5:
                window["n"] = window.get("n", 0) + 1
                return True
        return False
    clock = {}
    client, veh, c = sim(firmware, wrap_vehicle=lambda v: DropMatching(
        v, lambda m: lost(m, ("MISSION_REQUEST", "MISSION_REQUEST_INT"))),
        wrap_gcs=lambda g: DropMatching(g, lambda m: lost(m, ("MISSION_ITEM_INT",))))
    clock["c"] = c
    period = DEFAULT.ardupilot_request_period if firmware == "ardupilot" else DEFAULT.px4_request_period
    assert client.silence_limit() >= 2 * period + DEFAULT.item_timeout
    items = wire(mission(8), firmware)
    report = client.upload(items)
    assert window["n"] >= 4 and report.attempts == 1
    assert compare_items(items, veh.stored(0), skip_home=firmware == "ardupilot", firmware=firmware) == []


def test_px4_download_restarts_from_0_after_an_unexpected_request():
    """A duplicated request that arrives after the next one makes PX4 abort the download with
    MAV_MISSION_ERROR; PX4 then serves only from seq 0 again, so the client starts over."""

    class LateDuplicate(FaultyLink):
        def __init__(self, inner):
            super().__init__(inner)
            self.done = False

        def send(self, msg):
            super().send(msg)
            if msg.get_type() == "MISSION_REQUEST_INT" and msg.seq == 4 and not self.done:
                self.done = True
                super().send(self.mav.mission_request_int_encode(msg.target_system, msg.target_component, 2,
                                                                 msg.mission_type))
    client, veh, _ = sim("px4", wrap_gcs=LateDuplicate)
    items = mission(10)
    client.upload(items)
    got = client.download()
    assert veh.counts["download_aborted"] == 1 and client.last_download_restarts == 1
    assert compare_items(items, got, firmware="px4") == []


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_stale_error_acks_do_not_fail_the_next_operation(firmware):
    client, veh, _ = sim(firmware)
    items = wire(mission(6), firmware)
    client.upload(items)
    stale = veh.link.mav  # the vehicle's own identity: a late or repeated ACK of what came before
    for code in (mavlink.MAV_MISSION_ERROR, mavlink.MAV_MISSION_OPERATION_CANCELLED):
        veh.link.send(stale.mission_ack_encode(255, 190, code, 0))
    assert compare_items(items, client.download(), firmware=firmware,
                         skip_home=firmware == "ardupilot") == []
    veh.link.send(stale.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ERROR, 0))
    report = client.upload(items)  # the error arrives right after MISSION_COUNT
    assert report.attempts == 1


def test_ardupilot_download_during_an_upload_is_denied_then_served():
    client, veh, clock = sim("ardupilot")
    other = memory_pair(gcs=(254, 190))[0].mav  # a second ground station starts an upload and vanishes
    veh.handle(_from(other.mission_count_encode(1, 1, 5, 0), other))
    assert veh.upload is not None
    got = client.download()  # DENIED while ArduPilot waits for the other partner, until its 8 s give-up
    assert len(got) == 1 and veh.counts.get(f"ack_{mavlink.MAV_MISSION_DENIED}", 0) >= 1
    assert clock.monotonic() > DEFAULT.vehicle_upload_timeout


def _from(msg, mav):
    """A message as received from ``mav``'s identity (packed and parsed again)."""
    return mav.parse_buffer(msg.pack(mav))[0]


# --- nothing bad goes on the wire ------------------------------------------------------------------

@pytest.mark.parametrize("bad,match", [
    (MissionItem(seq=1, command=16, params=(0, 0, 0, 0, math.inf, 8.5, 30)), "latitude"),
    (MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 1e10, 8.5, 30)), "latitude"),
    (MissionItem(seq=1, command=16, params=(0, 0, 0, 0, math.nan, 8.5, 30)), "missing"),
    (MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 47.4, math.nan, 30)), "missing"),
    (MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 47.4, 8.5, math.nan)), "altitude"),
    (MissionItem(seq=1, command=-5, params=(0, 0, 0, 0, 47.4, 8.5, 30)), "command"),
    (MissionItem(seq=1, command=70000, params=(0, 0, 0, 0, 47.4, 8.5, 30)), "command"),
    (MissionItem(seq=1, command=16, frame=300, params=(0, 0, 0, 0, 47.4, 8.5, 30)), "frame"),
    (MissionItem(seq=1, command=178, frame=2, params=(1, 1e39, 0, 0, 0, 0, 0)), "float32"),
    # the encoder refuses a NaN take-off position (0,0 is Null Island on PX4): refused before the count too
    (MissionItem(seq=1, command=22, params=(0, 0, 0, 0, math.nan, math.nan, 30)), "NaN"),
])
@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_every_item_is_checked_before_mission_count(firmware, bad, match):
    client, veh, _ = sim(firmware)
    counts = sent(client.link, "MISSION_COUNT")
    items = wire(mission(6), firmware)
    items[3] = bad.with_seq(3)
    before = veh.stored(0)
    with pytest.raises(InputError, match=match):
        client.upload(items)
    assert counts == [] and veh.stored(0) == before
    assert item_problem(bad) is not None


def test_item_problem_accepts_what_the_builder_makes():
    for it in mission(8) + fence() + rally():
        assert item_problem(it) is None, it


def test_an_aborted_upload_sends_a_cancel():
    client, veh, _ = sim("px4")
    cancels = sent(client.link, "MISSION_ACK")

    def interrupt(done, total):
        if done == 3:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        client.upload(mission(8), progress=interrupt)
    assert [m.type for m in cancels] == [mavlink.MAV_MISSION_OPERATION_CANCELLED]
    client.clock.sleep(0.5)  # virtual time: the cancel has arrived and been handled
    assert veh.upload is None and veh.counts["cancelled_by_gcs"] == 1


# --- failures surface as specific errors ------------------------------------------------------------

class Scripted:
    """A minimal vehicle on a virtual clock: heartbeats, and ``react(msg, link)`` for everything else."""

    def __init__(self, react, clock, *, autopilot=mavlink.MAV_AUTOPILOT_PX4, system=1):
        self.gcs, self.link = memory_pair(vehicle=(system, 1), clock=clock, latency=LATENCY)
        self.react = react
        self.autopilot = autopilot
        self.next_hb = 0.0
        self.seen = []
        clock.add_actor(self)

    def step(self, now):
        if now >= self.next_hb:
            self.next_hb = now + 1.0
            self.link.send(self.link.mav.heartbeat_encode(2, self.autopilot, 0, 0, 3))
        while (msg := self.link.recv(timeout=0.0)) is not None:
            if msg.get_type() != "HEARTBEAT":
                self.seen.append(msg.get_type())
                self.react(msg, self.link)

    def next_wakeup(self):
        return self.next_hb


def scripted(react, **kw):
    clock = VirtualClock()
    v = Scripted(react, clock, **kw)
    client = MissionClient(v.gcs)
    client.wait_heartbeat()
    return client, v


@pytest.mark.parametrize("code", [c for c in range(1, 16) if c not in (1, 13, 15)])
def test_each_final_nack_code_surfaces(code):
    def react(msg, link: Link):
        if msg.get_type() == "MISSION_COUNT":
            link.send(link.mav.mission_request_int_encode(255, 190, 0, msg.mission_type))
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.send(link.mav.mission_ack_encode(255, 190, code, msg.mission_type))
    client, _ = scripted(react)
    with pytest.raises(MissionRejected) as info:
        client.upload(mission(4))
    assert info.value.result == code and result_name(code) in str(info.value)
    assert info.value.seq == 0


@pytest.mark.parametrize("code", [mavlink.MAV_MISSION_ERROR, mavlink.MAV_MISSION_OPERATION_CANCELLED])
def test_error_and_cancel_mid_upload_are_retried_then_final(code):
    def react(msg, link: Link):
        if msg.get_type() == "MISSION_COUNT":
            link.send(link.mav.mission_request_int_encode(255, 190, 0, msg.mission_type))
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.send(link.mav.mission_ack_encode(255, 190, code, msg.mission_type))
    client, v = scripted(react)
    with pytest.raises(MissionRejected) as info:
        client.upload(mission(4))
    assert info.value.result == code and v.seen.count("MISSION_COUNT") >= DEFAULT.transfer_attempts


def test_invalid_sequence_is_final_only_when_the_vehicle_stops_requesting():
    def react(msg, link):
        if msg.get_type() == "MISSION_COUNT":
            link.send(link.mav.mission_request_int_encode(255, 190, 0, 0))
        elif msg.get_type() == "MISSION_ITEM_INT":
            link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_INVALID_SEQUENCE, 0))
    client, _ = scripted(react)
    client.settings = DEFAULT.replace(transfer_attempts=1)
    with pytest.raises(MissionRejected) as info:
        client.upload(mission(4))
    assert info.value.result == mavlink.MAV_MISSION_INVALID_SEQUENCE
    # and with a vehicle that NACKs stray items but keeps requesting (ArduPilot), the upload succeeds
    client, veh, _ = sim("ardupilot", wrap_gcs=lambda g: FaultyLink(g, duplicate=0.5, reorder=0.3, seed=2,
                                                                    direction="tx"))
    report = client.upload(wire(mission(30), "ardupilot"))
    assert report.invalid_sequence_nacks > 0
    assert len(veh.stored(0)) == 31


def test_clear_nack_surfaces_and_acks_of_other_types_are_ignored():
    def react(msg, link: Link):
        if msg.get_type() == "MISSION_CLEAR_ALL":
            link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 2))  # rally, not ours
            link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_DENIED, msg.mission_type))
    client, _ = scripted(react)
    with pytest.raises(MissionRejected, match="clear") as info:
        client.clear(mission_type=1)
    assert info.value.result == mavlink.MAV_MISSION_DENIED


def test_silent_vehicle_times_out_inside_the_derived_bound():
    client, v = scripted(lambda msg, link: None)
    clock = client.clock
    s = DEFAULT
    # upload: each attempt ends at the silence limit; download likewise; clear/set-current after retries
    bounds = [(lambda: client.upload(mission(5)), s.transfer_attempts * (client.silence_limit() + s.item_timeout)),
              (client.download, s.transfer_attempts * (client.silence_limit() + s.item_timeout)),
              (client.clear, (s.max_retries + 1) * s.item_timeout + 1e-6),
              (lambda: client.set_current(1), 2 * (s.max_retries + 1) * s.item_timeout + 1e-6)]
    for op, bound in bounds:
        t = clock.monotonic()
        with pytest.raises(TransferTimeout):
            op()
        assert client.silence_limit() * 0 <= clock.monotonic() - t <= bound
    # the overall deadline bounds a vehicle that keeps half-talking
    t = clock.monotonic()
    with pytest.raises(TransferTimeout, match="deadline"):
        client.upload(mission(5), deadline=2.0)
    assert clock.monotonic() - t <= 2.0 + s.item_timeout


def test_no_heartbeat_is_a_heartbeat_timeout():
    clock = VirtualClock()
    gcs, _ = memory_pair(clock=clock)
    client = MissionClient(gcs)
    with pytest.raises(HeartbeatTimeout, match="no vehicle heartbeat"):
        client.wait_heartbeat(timeout=0.3)
    assert clock.monotonic() == pytest.approx(0.3)
    with pytest.raises(ProtocolError, match="wait_heartbeat"):
        client.download()


def test_messages_for_another_target_or_type_are_ignored():
    client, veh, clock = sim("px4")
    impostor = memory_pair(gcs=(1, 1))[0].mav  # an encoder with the vehicle's own identity

    class Injector:
        def __init__(self):
            self.next = 0.0

        def step(self, now):
            if now >= self.next:
                self.next = now + 0.01
                for msg in (impostor.mission_ack_encode(99, 190, mavlink.MAV_MISSION_DENIED, 0),
                            impostor.mission_ack_encode(255, 42, mavlink.MAV_MISSION_ERROR, 0),
                            impostor.mission_ack_encode(255, 190, mavlink.MAV_MISSION_NO_SPACE, 2),
                            impostor.mission_request_int_encode(99, 190, 0, 0),
                            impostor.mission_count_encode(98, 0, 0, 0)):
                    veh.link.send(msg)

        def next_wakeup(self):
            return self.next
    for _ in range(10):  # a burst the client has to wade through before the first request
        for msg in (impostor.mission_ack_encode(99, 190, mavlink.MAV_MISSION_DENIED, 0),
                    impostor.mission_request_int_encode(255, 190, 0, 1),
                    impostor.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 1)):
            veh.link.send(msg)
    clock.add_actor(Injector())
    items = mission(20)
    client.upload(items)
    client.verify(items)
    assert client.stats.ignored >= 20
    # and the vehicle ignores what is addressed to another vehicle
    ignored = veh.counts.get("ignored", 0)
    client.link.send(client.link.mav.mission_clear_all_encode(7, 1, 0))
    clock.sleep(0.5)  # virtual time: the frame has arrived and been handled, not skipped
    assert veh.counts.get("ignored", 0) == ignored + 1 and len(veh.stored(0)) == 20


def test_other_vehicles_heartbeats_are_not_mistaken():
    clock = VirtualClock()
    gcs, vend = memory_pair(vehicle=(7, 1), clock=clock, latency=LATENCY)
    other = memory_pair(gcs=(3, 1))[0].mav
    vend.send(other.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    SimVehicle(vend, firmware="px4", home=HOME, log=False).start()
    client = MissionClient(gcs, target_system=7)
    assert client.wait_heartbeat().system == 7


class ChangesItems(SimVehicle):
    """A vehicle that stores latitudes rounded to 1e-5 degrees (a storage bug verify must catch)."""

    def _on_item(self, w, partner):
        w.x = int(round(w.x, -2))
        super()._on_item(w, partner)


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_verify_catches_a_vehicle_that_changes_items(firmware):
    client, veh, _ = sim(firmware, vehicle_cls=ChangesItems)
    items = wire(mission(8), firmware)
    client.upload(items)
    with pytest.raises(VerifyError, match=r"item \d: x") as info:
        client.verify(items)
    assert info.value.exit_code == 14 and info.value.differences


def test_plan_from_wire_strips_ardupilot_home():
    w = MissionPlan(mission=mission(4), home=HOME, firmware="ardupilot").wire_items(0)
    p = plan_from_wire({0: w}, firmware="ardupilot")
    assert p.home == HOME and [it.seq for it in p.mission] == [0, 1, 2, 3]
    assert plan_from_wire({0: w[1:]}, firmware="px4").home is None


@pytest.mark.parametrize("answer", ["silent", "unsupported"])
def test_px4_download_without_a_home_answer_still_succeeds(answer):
    class NoHome(SimVehicle):
        def _on_request_message(self, msg, partner):
            if answer == "unsupported":
                self._send(self.link.mav.command_ack_encode(int(msg.command), 3, 0, 0, partner[0], partner[1]))

    client, veh, _ = sim("px4", vehicle_cls=NoHome)
    p = plan(5, "px4")
    client.upload_plan(p)
    back = client.download_plan()
    assert back.home is None
    assert compare_items(canonical(p.items(0)), back.items(0), firmware="px4") == []


def test_real_links_use_the_wall_clock():
    gcs, _ = memory_pair()
    assert gcs.clock is REAL_CLOCK and MissionClient(gcs).clock is REAL_CLOCK


# --- retry, sequence, ACK and deadline logic (mutants of the targeted set, issue 13) ------------------

def test_the_deadline_grows_per_item_from_the_base_bound():
    client, _ = scripted(lambda msg, link: None)
    s = DEFAULT
    assert client.deadline_for(0) == s.transfer_deadline  # an empty transfer gets the base bound only
    assert client.deadline_for(-3) == s.transfer_deadline
    assert client.deadline_for(10) == pytest.approx(s.transfer_deadline + 10 * s.transfer_seconds_per_item)


def _serves_items_but_never_acks(held_count=0):
    """A vehicle that requests every item, never ACKs the last one, and reports ``held_count`` items."""
    def react(msg, link):
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            react.count = msg.count
            link.send(link.mav.mission_request_int_encode(255, 190, 0, msg.mission_type))
        elif kind == "MISSION_ITEM_INT" and msg.seq + 1 < react.count:
            link.send(link.mav.mission_request_int_encode(255, 190, msg.seq + 1, msg.mission_type))
        elif kind == "MISSION_REQUEST_LIST":
            link.send(link.mav.mission_count_encode(255, 190, held_count, msg.mission_type))
    react.count = 0
    return react


def test_an_unknown_outcome_the_download_does_not_confirm_fails_on_the_last_attempt():
    # every attempt sends all items, no ACK comes, and the read-back holds nothing: never a success
    client, v = scripted(_serves_items_but_never_acks())
    with pytest.raises(TransferTimeout):
        client.upload(mission(4))
    assert v.seen.count("MISSION_COUNT") == DEFAULT.transfer_attempts
    assert v.seen.count("MISSION_REQUEST_LIST") == DEFAULT.transfer_attempts  # each outcome was read back
    assert client.clock.monotonic() < client.deadline_for(4)  # ended by the attempts, not the deadline


def test_the_error_names_the_attempt_only_when_the_retries_ran_out():
    def nack(*codes):  # the NACK of each attempt in turn (the last one repeats)
        def react(msg, link):
            if msg.get_type() == "MISSION_COUNT":
                react.attempt += 1
                link.send(link.mav.mission_request_int_encode(255, 190, 0, msg.mission_type))
            elif msg.get_type() == "MISSION_ITEM_INT":
                code = codes[min(react.attempt, len(codes)) - 1]
                link.send(link.mav.mission_ack_encode(255, 190, code, msg.mission_type))
        react.attempt = 0
        return react
    n = DEFAULT.transfer_attempts
    client, v = scripted(nack(mavlink.MAV_MISSION_ERROR))  # a stall every time: retried until the attempts run out
    with pytest.raises(MissionRejected) as info:
        client.upload(mission(4))
    assert v.seen.count("MISSION_COUNT") == n and f"attempt {n} of {n}" in str(info.value)
    # a final NACK on the retry is the vehicle's refusal, not retries running out: no attempt count
    client, v = scripted(nack(mavlink.MAV_MISSION_ERROR, mavlink.MAV_MISSION_NO_SPACE))
    with pytest.raises(MissionRejected) as info:
        client.upload(mission(4))
    assert info.value.result == mavlink.MAV_MISSION_NO_SPACE and v.seen.count("MISSION_COUNT") == 2
    assert "attempt" not in str(info.value)


def test_a_re_sent_mission_count_is_counted_as_a_resend():
    def react(msg, link):
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            react.counts += 1
            if react.counts > 1:  # the first MISSION_COUNT is lost
                link.send(link.mav.mission_request_int_encode(255, 190, 0, msg.mission_type))
        elif kind == "MISSION_ITEM_INT":
            nxt = msg.seq + 1
            if nxt < 4:
                link.send(link.mav.mission_request_int_encode(255, 190, nxt, msg.mission_type))
            else:
                link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type))
    react.counts = 0
    client, v = scripted(react)
    report = client.upload(mission(4))
    assert v.seen.count("MISSION_COUNT") >= 2
    assert report.resends == v.seen.count("MISSION_COUNT") - 1  # no item needed re-sending
    assert v.seen.count("MISSION_ITEM_INT") == 4


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_a_stale_accepted_before_the_last_item_does_not_end_the_upload(firmware):
    client, veh, _ = sim(firmware)
    client.upload(wire(mission(6), firmware))
    # a late or repeated ACCEPTED of that upload, arriving right after the next MISSION_COUNT
    veh.link.send(veh.link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0))
    items = wire(mission(9, lat=HOME[0] + 0.01), firmware)
    report = client.upload(items)
    assert report.stale_acks == 1
    assert compare_items(items, veh.stored(0), skip_home=firmware == "ardupilot", firmware=firmware) == []


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_a_stale_error_while_waiting_for_the_count_does_not_restart_the_download(firmware):
    client, veh, _ = sim(firmware)
    items = wire(mission(6), firmware)
    client.upload(items)
    lists = sent(client.link, "MISSION_REQUEST_LIST")
    veh.link.send(veh.link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ERROR, 0))  # a late ACK
    got = client.download()
    assert compare_items(items, got, skip_home=firmware == "ardupilot", firmware=firmware) == []
    assert client.last_download_restarts == 0 and len(lists) == 1


def test_download_reports_progress_per_item():
    client, veh, _ = sim("px4")
    client.upload(mission(6))
    calls = []
    client.download(progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, 6) for k in range(7)]


def test_a_reply_already_waiting_cannot_answer_the_next_clear():
    def react(msg, link):
        if msg.get_type() == "MISSION_CLEAR_ALL":
            link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_DENIED, msg.mission_type))
    client, v = scripted(react)
    # a duplicated ACCEPTED of an earlier clear has arrived and waits in the input
    v.link.send(v.link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0))
    client.clock.sleep(0.5)
    with pytest.raises(MissionRejected) as info:
        client.clear()
    assert info.value.result == mavlink.MAV_MISSION_DENIED


def test_clear_is_sent_once_plus_max_retries_times():
    n = DEFAULT.max_retries + 1

    def react(msg, link):  # answers only the last re-send
        if msg.get_type() == "MISSION_CLEAR_ALL" and v.seen.count("MISSION_CLEAR_ALL") == n:
            link.send(link.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type))
    client, v = scripted(react)
    client.clear()
    assert v.seen.count("MISSION_CLEAR_ALL") == n
    client, v = scripted(lambda msg, link: None)  # a silent vehicle: given up after exactly max_retries re-sends
    with pytest.raises(TransferTimeout):
        client.clear()
    assert v.seen.count("MISSION_CLEAR_ALL") == n


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_replies_already_waiting_cannot_answer_the_next_upload(firmware):
    client, veh, clock = sim(firmware)
    client.upload(wire(mission(6), firmware))
    # a radio repeats the last request and the final ACK of that upload; both arrive before the next one
    mav = veh.link.mav
    veh.link.send(mav.mission_request_int_encode(255, 190, 6 if firmware == "ardupilot" else 5, 0))
    veh.link.send(mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0))
    clock.sleep(0.5)
    items = wire(mission(6, lat=HOME[0] + 0.01), firmware)
    client.upload(items)
    assert compare_items(items, veh.stored(0), skip_home=firmware == "ardupilot", firmware=firmware) == []


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_a_count_already_waiting_cannot_answer_the_next_download(firmware):
    client, veh, clock = sim(firmware)
    items = wire(mission(9), firmware)
    client.upload(items)
    # a repeated MISSION_COUNT of an earlier, shorter download has arrived and waits in the input
    veh.link.send(veh.link.mav.mission_count_encode(255, 190, 4, 0))
    clock.sleep(0.5)
    assert compare_items(items, client.download(), skip_home=firmware == "ardupilot", firmware=firmware) == []
