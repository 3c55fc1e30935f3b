"""Links: real MAVLink 2 frames through the in-memory pair and UDP loopback; the fault injector's rates."""

from __future__ import annotations

import time

import pytest

from ground_station.link import FaultyLink, LinkError, VirtualClock, mavlink, memory_pair, open_link


def _heartbeat(link):
    return link.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def _drain(link, timeout=0.05):
    out = []
    while (m := link.recv(timeout=timeout)) is not None:
        out.append(m)
    return out


def test_memory_pair_moves_real_mavlink2_frames_and_taps_see_them():
    gcs, veh = memory_pair()
    seen = []
    gcs.add_tap(lambda d, data, t: seen.append(("gcs", d, data)))
    veh.add_tap(lambda d, data, t: seen.append(("veh", d, data)))
    gcs.send(gcs.mav.mission_count_encode(1, 1, 7, 2))
    msg = veh.recv(timeout=0.5)
    assert msg.get_type() == "MISSION_COUNT" and msg.count == 7 and msg.mission_type == 2
    assert msg.get_srcSystem() == 255 and msg.get_srcComponent() == 190
    (_, d1, tx), (_, d2, rx) = seen
    assert (d1, d2) == ("tx", "rx") and tx == rx
    assert tx[0] == 0xFD  # MAVLink 2 magic: mission_type only exists there
    assert veh.recv(timeout=0.01) is None


def test_recv_timeout_is_bounded():
    clock = VirtualClock()  # exact on the virtual clock, whatever the machine's load
    gcs, _ = memory_pair(clock=clock)
    assert gcs.recv(timeout=0.1) is None
    assert clock.monotonic() == pytest.approx(0.1)
    real, _ = memory_pair()  # on the wall clock only the lower bound is a property of recv
    t = time.monotonic()
    assert real.recv(timeout=0.1) is None
    assert time.monotonic() - t >= 0.1 - 1e-3


def test_virtual_links_deliver_after_their_latency_and_in_order():
    clock = VirtualClock()
    a, b = memory_pair(clock=clock, latency=0.25)
    for k in range(3):
        a.send(a.mav.mission_request_int_encode(1, 1, k, 0))
    assert b.recv(timeout=0.2) is None
    assert [b.recv(timeout=1.0).seq for _ in range(3)] == [0, 1, 2]
    assert clock.monotonic() == pytest.approx(0.25)


def test_udp_loopback_both_ways_on_a_free_port():
    veh = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    port = veh.local_address[1]
    gcs = open_link(f"udpout:127.0.0.1:{port}")
    try:
        gcs.send(_heartbeat(gcs))
        m = veh.recv(timeout=2.0)
        assert m is not None and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 255
        veh.send(veh.mav.mission_request_int_encode(255, 190, 3, 0))  # udpin answers the address it learnt
        m = gcs.recv(timeout=2.0)
        assert m is not None and m.get_type() == "MISSION_REQUEST_INT" and m.seq == 3
    finally:
        gcs.close()
        veh.close()


def test_tcp_loopback():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    server = open_link(f"tcpin:127.0.0.1:{port}", source_system=1, source_component=1)
    client = open_link(f"tcp:127.0.0.1:{port}")
    try:
        client.send(_heartbeat(client))
        m = server.recv(timeout=2.0)
        assert m is not None and m.get_type() == "HEARTBEAT"
    finally:
        client.close()
        server.close()


@pytest.mark.parametrize("url", ["", "udpin:127.0.0.1:notaport", "udpout:nohost", "/dev/no-such-serial-port",
                                 "udpout:127.0.0.1:99999", "udpout:no-such-host.invalid:14550",
                                 "tcp:127.0.0.1:0"])
def test_bad_connection_string_is_a_link_error(url):
    with pytest.raises(LinkError, match="connection"):
        open_link(url)


def test_closed_link_refuses_to_send():
    gcs, _ = memory_pair()
    gcs.close()
    with pytest.raises(LinkError, match="closed"):
        gcs.send(_heartbeat(gcs))


def _counted(drop=0.0, duplicate=0.0, reorder=0.0, delay=0.0, seed=3, n=2000):
    # a virtual clock: a held frame is released by the next frame or after its hold, never by the
    # machine being slow, so the counts depend on the seed alone
    gcs, veh = memory_pair(clock=VirtualClock())
    faulty = FaultyLink(veh, drop=drop, duplicate=duplicate, reorder=reorder, delay=delay, seed=seed,
                        direction="rx", delay_s=0.02, reorder_s=0.02)
    for k in range(n):
        gcs.send(gcs.mav.mission_request_int_encode(1, 1, k, 0))
    return [m.seq for m in _drain(faulty)], faulty


def test_fault_rates_match_within_binomial_bounds():
    n = 2000
    seqs, faulty = _counted(drop=0.2, duplicate=0.05, reorder=0.05, n=n)
    dropped = n - len(set(seqs))
    assert abs(dropped / n - 0.2) < 4 * (0.2 * 0.8 / n) ** 0.5
    dups = len(seqs) - len(set(seqs))
    assert abs(dups / (n - dropped) - 0.05) < 4 * (0.05 * 0.95 / (n - dropped)) ** 0.5
    inversions = sum(1 for a, b in zip(seqs, seqs[1:], strict=False) if b < a)
    assert inversions > 0.02 * n
    assert faulty.counts["rx_drop"] == dropped


def test_faults_are_seeded():
    assert _counted(drop=0.3, reorder=0.1, seed=5, n=300)[0] == _counted(drop=0.3, reorder=0.1, seed=5, n=300)[0]
    assert _counted(drop=0.3, seed=5, n=300)[0] != _counted(drop=0.3, seed=6, n=300)[0]


def test_duplicates_are_byte_identical_on_the_tx_side():
    gcs, veh = memory_pair()
    frames = []
    veh.add_tap(lambda d, data, t: frames.append(data) if d == "rx" else None)
    faulty = FaultyLink(gcs, duplicate=1.0, direction="tx")
    faulty.send(faulty.mav.mission_count_encode(1, 1, 5, 0))
    msgs = _drain(veh)
    assert len(msgs) == 2 and frames[0] == frames[1]


def test_delay_holds_a_frame_then_releases_it():
    gcs, veh = memory_pair()
    faulty = FaultyLink(veh, delay=1.0, delay_s=0.15, direction="rx")
    gcs.send(_heartbeat(gcs))
    assert faulty.recv(timeout=0.05) is None
    m = faulty.recv(timeout=0.5)
    assert m is not None and m.get_type() == "HEARTBEAT"


def test_held_tx_frames_leave_while_the_owner_only_listens():
    gcs, veh = memory_pair()
    faulty = FaultyLink(veh, delay=1.0, delay_s=0.05, direction="tx")
    faulty.send(_heartbeat(faulty))
    assert gcs.recv(timeout=0.01) is None
    faulty.recv(timeout=0.2)  # the vehicle loop listening is what flushes its held frames
    assert gcs.recv(timeout=0.1) is not None


@pytest.mark.parametrize("kwargs", [{"drop": 1.5}, {"reorder": -0.1}, {"direction": "sideways"}])
def test_bad_fault_options(kwargs):
    _, veh = memory_pair()
    with pytest.raises(ValueError, match="FaultyLink"):
        FaultyLink(veh, **kwargs)


# --- MAVLink 2 signing ------------------------------------------------------------------------------

KEY = bytes(range(32))


def test_signing_key_from_hex_or_passphrase():
    from ground_station.link import signing_key

    assert signing_key(KEY.hex()) == KEY
    assert signing_key(KEY.hex().upper()) == KEY
    import hashlib

    assert signing_key("correct horse") == hashlib.sha256(b"correct horse").digest()
    assert signing_key("z" * 64) == hashlib.sha256(b"z" * 64).digest()  # not hex: a passphrase
    with pytest.raises(LinkError, match="empty"):
        signing_key("")


def test_signed_frames_carry_a_signature_and_unsigned_or_foreign_ones_are_dropped():
    gcs, veh = memory_pair()
    wire = []
    gcs.add_tap(lambda d, data, t: wire.append(data) if d == "tx" else None)
    gcs.sign(KEY)
    veh.sign(KEY)
    gcs.send(_heartbeat(gcs))
    m = veh.recv(timeout=0.5)
    assert m is not None and m.get_type() == "HEARTBEAT" and m._signed
    frame = wire[-1]
    assert frame[2] & 0x01 and len(frame) == 10 + frame[1] + 2 + 13  # IFLAG_SIGNED, 13-byte signature
    assert veh.signing_problem() is None

    gcs.send_bytes(frame)  # a replay (or a radio's duplicate) repeats the timestamp: dropped
    gcs.send(_heartbeat(gcs))
    assert len(_drain(veh)) == 1

    intruder, target = memory_pair()
    target.sign(KEY)
    intruder.send(_heartbeat(intruder))  # unsigned
    intruder.send(intruder.mav.radio_status_encode(200, 180, 50, 40, 30, 0, 0))  # radios inject these
    assert [m.get_type() for m in _drain(target)] == ["RADIO_STATUS"]
    assert "do" in target.signing_problem() and "not sign" in target.signing_problem()

    intruder.sign(bytes(32))  # another key
    intruder.send(_heartbeat(intruder))
    assert _drain(target) == []
    assert "does not match" in target.signing_problem()


def test_unsigned_end_notices_a_signing_peer():
    gcs, veh = memory_pair()
    veh.sign(KEY)
    veh.send(_heartbeat(veh))
    assert gcs.recv(timeout=0.5) is not None  # an unsigned end takes signed frames
    assert "signs its frames" in gcs.signing_problem()


@pytest.mark.parametrize("key,match", [(b"short", "32 bytes"), (KEY, "link id")])
def test_bad_signing_setup_is_a_link_error(key, match):
    gcs, _ = memory_pair()
    with pytest.raises(LinkError, match=match):
        gcs.sign(key, link_id=300 if key == KEY else 0)


def test_pymavlinks_retry_lines_never_reach_stdout(capsys):
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there: pymavlink prints "[Errno 111] Connection refused sleeping"
    with pytest.raises(LinkError, match="refused"):
        open_link(f"tcp:127.0.0.1:{port}")
    out = capsys.readouterr()
    assert out.out == "" and "sleeping" in out.err
