"""``ground-station`` CLI: every subcommand against a simulated vehicle on UDP loopback, exit codes, --json."""

from __future__ import annotations

import json
import math
import socket
import threading

import pytest

from ground_station.cli import EXIT_CODES, build_parser, main
from ground_station.link import open_link
from ground_station.vehicle import SimVehicle
from missionplanner.mission.files import read_mission_file, write_plan_file, write_waypoints_file
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.settings import DEFAULT

HOME = (48.8606, 2.2935, 35.0)
FAST = DEFAULT.replace(item_timeout=0.05, transfer_timeout=0.5, heartbeat_timeout=3.0)
TIMING = ["--item-timeout", "0.05", "--transfer-timeout", "0.5", "--heartbeat-timeout", "3", "--no-progress"]


def the_plan(n=12):
    items = [MissionItem(seq=0, command=22, params=(0, 0, 0, math.nan, 0, 0, 30))]
    items += [MissionItem(seq=k, command=16, params=(0, 0, 0, math.nan, HOME[0] + k * 1e-4, HOME[1], 30 + k))
              for k in range(1, n - 1)]
    items.append(MissionItem(seq=n - 1, command=21, params=(0, 0, 0, math.nan, 0, 0, 0)))
    rally = [MissionItem(seq=0, command=5100, frame=3, mission_type=2, params=(0, 0, 0, 0, HOME[0], HOME[1], 20))]
    return MissionPlan(mission=items, rally=rally, home=HOME, firmware="px4")


@pytest.fixture(params=["ardupilot", "px4"])
def vehicle(request):
    link = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    veh = SimVehicle(link, firmware=request.param, settings=FAST, home=HOME, log=False).start()
    veh.url = f"udpout:127.0.0.1:{link.local_address[1]}"
    yield veh
    veh.stop()
    link.close()


LAST_ERR = {"text": ""}


def run_json(capsys, argv):
    """Exit code and the one JSON object on stdout; the run's stderr is kept in ``LAST_ERR``."""
    code = main(argv + ["--json"])
    captured = capsys.readouterr()
    LAST_ERR["text"] = captured.err
    out = captured.out.strip().splitlines()
    assert len(out) <= 1, out  # --json: one object, nothing else on stdout
    return code, json.loads(out[-1]) if out else None


def test_help_of_every_subcommand_lists_the_exit_codes(capsys):
    for cmd in ("upload", "download", "clear", "set-current", "vehicle"):
        assert main([cmd, "--help"]) == 0
        text = capsys.readouterr().out
        assert "exit codes" in text and "13" in text and "verification failed" in text
    assert main([]) == 2
    assert {13, 14, 11, 12} <= set(EXIT_CODES)
    assert build_parser().prog == "ground-station"


def test_upload_verify_download_clear_set_current(vehicle, tmp_path, capsys):
    plan_file = write_plan_file(the_plan(), tmp_path / "m.plan")
    code, out = run_json(capsys, ["upload", str(plan_file), "--connect", vehicle.url, "--verify", *TIMING])
    assert code == 0 and out["ok"] and out["verified"]
    assert out["vehicle"]["firmware"] == vehicle.firmware
    assert [t["mission_type"] for t in out["transfers"]] == [0, 2]
    ardu = vehicle.firmware == "ardupilot"
    assert len(vehicle.stored(0)) == 12 + ardu and len(vehicle.stored(2)) == 1

    out_file = tmp_path / "back.plan"
    code, out = run_json(capsys, ["download", "--connect", vehicle.url, "-o", str(out_file), *TIMING])
    assert code == 0 and out["mission"] == 12 and out["rally"] == 1
    back = read_mission_file(out_file)
    assert [(it.command, round(it.lat, 7)) for it in back.mission] == \
        [(it.command, round(it.lat, 7)) for it in the_plan().mission]

    code, out = run_json(capsys, ["set-current", "3", "--connect", vehicle.url, *TIMING])
    assert code == 0 and vehicle.current == 3
    code, out = run_json(capsys, ["set-current", "99", "--connect", vehicle.url, *TIMING])
    assert code == 15 and out["error"] == "CommandRejected"

    code, out = run_json(capsys, ["clear", "--connect", vehicle.url, "--type", "all", *TIMING])
    assert code == 0 and len(vehicle.stored(0)) == ardu and vehicle.stored(2) == []


def test_upload_waypoints_file(tmp_path, capsys):
    link = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    veh = SimVehicle(link, firmware="ardupilot", settings=FAST, home=HOME, log=False).start()
    try:
        wp_file = write_waypoints_file(the_plan(), tmp_path / "m.waypoints")
        assert main(["upload", str(wp_file), "--connect", f"udpout:127.0.0.1:{link.local_address[1]}",
                     "--verify", *TIMING[:-1]]) == 0
        assert len(veh.stored(0)) == 13
        err = capsys.readouterr().err
        assert "upload mission" in err and "verify mission" in err and "13/13" in err  # the progress bars
    finally:
        veh.stop()
        link.close()


def test_rejected_upload_exit_code_and_json_carry_the_nack(vehicle, tmp_path, capsys):
    p = the_plan()
    bad = p.mission[5]
    # a command no autopilot knows (param4 a number: ArduPilot checks NaN params before the command)
    p.mission[5] = MissionItem(seq=5, command=31000, params=(*bad.params[:3], 0.0, *bad.params[4:]))
    f = write_plan_file(p, tmp_path / "bad.plan")
    code, out = run_json(capsys, ["upload", str(f), "--connect", vehicle.url, *TIMING])
    assert code == 13 and out["result"] == 3 and out["result_name"] == "MAV_MISSION_UNSUPPORTED"
    assert "MAV_MISSION_UNSUPPORTED" in out["message"] and "MAV_MISSION_UNSUPPORTED" in LAST_ERR["text"]


def free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_no_vehicle_is_exit_11(tmp_path, capsys):
    f = write_plan_file(the_plan(), tmp_path / "m.plan")
    code, out = run_json(capsys, ["upload", str(f), "--connect", f"udpout:127.0.0.1:{free_udp_port()}",
                                  "--heartbeat-timeout", "0.3", "--no-progress"])
    assert code == 11 and out["error"] == "HeartbeatTimeout"


@pytest.mark.parametrize("argv,code", [
    (["upload", "missing.plan"], 2),
    (["upload", "mission.kml"], 2),
    (["download", "-o", "x.kmz"], 2),
    (["download", "-o", "/nonexistent-folder/x.plan"], 2),
    (["upload", "m.plan", "--connect", "udpin:127.0.0.1:notaport"], 10),
    (["vehicle", "--drop", "1.5"], 2),
    (["vehicle", "--home", "nowhere"], 2),
    (["vehicle", "--log", "track.txt"], 2),
    (["vehicle", "--time-scale", "0"], 2),
    (["vehicle", "--firmware", "inav"], 2),
    (["set-current", "-1"], 2),
])
def test_bad_input_exit_codes(tmp_path, monkeypatch, capsys, argv, code):
    monkeypatch.chdir(tmp_path)
    write_plan_file(the_plan(), tmp_path / "m.plan")
    assert main(argv + ["--heartbeat-timeout", "0.2"] if argv[0] != "vehicle" or "--firmware" in argv
                else argv) == code


def test_corrupt_file_is_exit_3(tmp_path, capsys):
    f = tmp_path / "broken.plan"
    f.write_text('{"fileType": "Plan", "version": 1, "mission": {"items": "nope"')
    assert main(["upload", str(f), "--no-progress"]) == 3
    assert "broken.plan" in capsys.readouterr().err


def test_vehicle_subcommand_flies_and_logs(tmp_path, capsys):
    port = free_udp_port()
    log = tmp_path / "flight.mcap"
    result = {}

    def serve():
        # flight on MAV_CMD_MISSION_START (upload --start), so the verify download is not racing a vehicle
        # that leaves after its flight
        result["code"] = main(["vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--firmware", "px4",
                               "--time-scale", "500", "--log", str(log), "--exit-after-flight", "--duration", "20",
                               "--drop", "0.1", "--seed", "4", "--item-timeout", "0.05", "--no-progress"])
    t = threading.Thread(target=serve, daemon=True)
    t.start()
    f = write_plan_file(the_plan(), tmp_path / "m.plan")
    assert main(["upload", str(f), "--connect", f"udpout:127.0.0.1:{port}", "--verify", "--start",
                 "--retries", "10", *TIMING]) == 0
    t.join(25)
    assert result.get("code") == 0 and log.exists()
    from mcap.reader import make_reader

    with open(log, "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert "/vehicle/location" in topics


def test_signed_vehicle_takes_only_the_right_key(tmp_path, capsys, monkeypatch):
    from ground_station.link import signing_key

    link = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1,
                     signing=signing_key("ground and air"))
    veh = SimVehicle(link, firmware="ardupilot", settings=FAST, home=HOME, log=False).start()
    url = f"udpout:127.0.0.1:{link.local_address[1]}"
    plan_file = write_plan_file(the_plan(), tmp_path / "m.plan")
    try:
        code, out = run_json(capsys, ["upload", str(plan_file), "--connect", url, "--verify",
                                      "--signing-key", "ground and air", *TIMING])
        assert code == 0 and out["verified"] and len(veh.stored(0)) == 13

        monkeypatch.setenv("MAVLINK_SIGNING_KEY", "ground and air")  # the key need not be on the command line
        code, out = run_json(capsys, ["download", "--connect", url, "-o", str(tmp_path / "b.plan"), *TIMING])
        assert code == 0 and out["mission"] == 12

        code, out = run_json(capsys, ["upload", str(plan_file), "--connect", url, "--signing-key", "guess",
                                      "--heartbeat-timeout", "2.5", "--no-progress"])
        assert code == 11 and "does not match our key" in out["message"]

        monkeypatch.delenv("MAVLINK_SIGNING_KEY")
        code, out = run_json(capsys, ["clear", "--connect", url, "--item-timeout", "0.05", "--retries", "1",
                                      "--no-progress"])
        assert code == 12 and "signs its frames" in out["message"]
        assert len(veh.stored(0)) == 13  # nothing unsigned got through
    finally:
        veh.stop()
        link.close()


def test_set_tunes_the_client_and_the_vehicle(capsys):
    from ground_station.cli import settings_from_args as _settings

    args = build_parser().parse_args(["upload", "m.plan", "--set", "transfer_attempts=1", "--set",
                                      "item_timeout=0.9", "--item-timeout", "0.1"])
    s = _settings(args)
    assert s.transfer_attempts == 1 and s.item_timeout == 0.1  # the option of its own wins
    assert _settings(build_parser().parse_args(["vehicle", "--set", "vehicle_capacity=20"])).vehicle_capacity == 20
    code, out = run_json(capsys, ["download", "-o", "x.plan", "--set", "transfer_attempts=some", "--no-progress"])
    assert code == 2 and "whole number" in out["message"]


def test_a_handler_returns_its_exit_code_and_writes_its_own_output(vehicle, capsys):
    # one convention with missionplanner: the handler prints (JSON here), main only maps errors to codes
    args = build_parser().parse_args(["clear", "--connect", vehicle.url, *TIMING, "--json"])
    assert args.func(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and doc["command"] == "clear" and doc["cleared"] == "mission"
    assert doc["vehicle"]["firmware"] == vehicle.firmware


def test_upload_sends_everything_in_the_file_and_prints_one_summary_line(vehicle, tmp_path, capsys):
    plan_file = write_plan_file(the_plan(), tmp_path / "m.plan")  # mission and rally, as QGroundControl
    assert main(["upload", str(plan_file), "--connect", vehicle.url, *TIMING]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    ardu = vehicle.firmware == "ardupilot"
    assert len(vehicle.stored(0)) == 12 + ardu and len(vehicle.stored(2)) == 1
    assert err[-1].startswith(f"uploaded mission {12 + ardu}, rally 1 to {vehicle.firmware} in ")
    assert "retr" in err[-1]
    code, out = run_json(capsys, ["upload", str(plan_file), "--connect", vehicle.url, "--type", "mission",
                                  *TIMING])
    assert code == 0 and [t["mission_type"] for t in out["transfers"]] == [0]


@pytest.mark.parametrize("lat", [None, "NaN", 95.0])
def test_a_plan_with_a_missing_or_bad_position_is_corrupt(tmp_path, capsys, lat):
    f = write_plan_file(the_plan(), tmp_path / "m.plan")
    doc = json.loads(f.read_text())
    doc["mission"]["items"][3]["params"][4] = lat  # a NAV_WAYPOINT's latitude
    f.write_text(json.dumps(doc).replace('"NaN"', "NaN"))
    code, out = run_json(capsys, ["upload", str(f), "--no-progress"])
    assert code == 3 and ("NaN" in out["message"] if lat == "NaN" else  # the reader refuses bare NaN
                          "latitude" in out["message"] and "item 4" in out["message"])


def test_a_stray_exception_is_reported_with_an_exit_code(monkeypatch, capsys, tmp_path):
    import ground_station.cli as cli

    def broken(args):
        raise RuntimeError("boom")
    f = write_plan_file(the_plan(), tmp_path / "m.plan")
    monkeypatch.setattr(cli.mission, "cmd_upload", broken)
    code, out = run_json(capsys, ["upload", str(f)])
    assert code == 1 and out["error"] == "RuntimeError" and "boom" in out["message"]
    assert "Traceback" not in LAST_ERR["text"]


def test_the_usual_sitl_direction_is_the_default():
    from ground_station.cli import DEFAULT_CONNECT, DEFAULT_LISTEN

    assert DEFAULT_CONNECT == "udpin:127.0.0.1:14550" and DEFAULT_LISTEN == "udpout:127.0.0.1:14550"
    text = build_parser()._subparsers._group_actions[0].choices["upload"].format_help()
    assert "0.0.0.0" in text and "14550" in text


@pytest.mark.parametrize("url", ["udpout:127.0.0.1:99999", "udpout:no-such-host.invalid:14550"])
def test_bad_addresses_are_exit_10(tmp_path, capsys, url):
    f = write_plan_file(the_plan(), tmp_path / "m.plan")
    code, out = run_json(capsys, ["upload", str(f), "--connect", url, "--heartbeat-timeout", "0.3"])
    assert code == 10 and out["error"] == "LinkError"


def test_clear_all_on_ardupilot_clears_each_type(tmp_path, capsys):
    link = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    veh = SimVehicle(link, firmware="ardupilot", settings=FAST, home=HOME, log=False).start()
    url = f"udpout:127.0.0.1:{link.local_address[1]}"
    try:
        assert main(["upload", str(write_plan_file(the_plan(), tmp_path / "m.plan")), "--connect", url, *TIMING]) == 0
        code, out = run_json(capsys, ["clear", "--type", "all", "--connect", url, *TIMING])
        assert code == 0 and len(veh.stored(0)) == 1 and veh.stored(2) == []
    finally:
        veh.stop()
        link.close()
