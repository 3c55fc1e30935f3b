"""``ground-station``: upload, download, clear and set the current item of missions over MAVLink, run a
simulated vehicle, run the main job end to end (``run``: plan → mission → upload → fly → MCAP logs) and
replay its logs (``replay``).

Every subcommand has ``--help``, a progress bar on stderr (``--quiet`` hides it; ``--no-progress`` is its
deprecated old name), ``--json`` (one JSON object on stdout, also on failure) and the exit codes below, so
scripts can tell failures apart.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from missionplanner.errors import InputError, MissionPlannerError
from missionplanner.settings import DEFAULT, Settings

EXIT_CODES = {
    0: "success",
    1: "other error",
    2: "bad command line or input (option, file name, empty mission)",
    3: "mission file or MCAP log corrupt or not valid for its format",
    4: "planning failed (no seed path between start and goal, mission cannot be built)",
    9: "other MAVLink protocol error",
    10: "connection cannot be opened (bad connection string, port in use, no device)",
    11: "no vehicle heartbeat (vehicle off, wrong address or system id)",
    12: "transfer timed out (vehicle stopped answering; PX4 keeps its previous mission, ArduPilot's may be "
        "partial: the message says what it holds)",
    13: "vehicle rejected the transfer (MISSION_ACK error code: see the message / --json 'result')",
    14: "verification failed (the vehicle holds something else than what was uploaded)",
    15: "vehicle refused a command (set-current, mission start)",
    130: "interrupted (Ctrl-C); logs written so far are finished, not left half-written",
    141: "stdout closed early (its reader, such as head, exited first)",
    143: "terminated (SIGTERM), as Ctrl-C",
}

TYPES = {"mission": 0, "fence": 1, "rally": 2}
# As QGroundControl and MAVProxy: the ground station listens on UDP 14550, where SITL and MAVProxy send
# (``--out udp:127.0.0.1:14550``); loopback only. 0.0.0.0 is needed for a vehicle or radio bridge on
# another host, and exposes the port to the whole network.
DEFAULT_CONNECT = "udpin:127.0.0.1:14550"
# The simulated vehicle sends to that port, as SITL does.
DEFAULT_LISTEN = "udpout:127.0.0.1:14550"
SIGNING_ENV = "MAVLINK_SIGNING_KEY"


def _epilog() -> str:
    return "exit codes:\n" + "\n".join(f"  {k:>3}  {v}" for k, v in EXIT_CODES.items())


# --- shared options -------------------------------------------------------------------------------

def _add_output_options(p: argparse.ArgumentParser) -> None:
    from missionplanner.cli import add_json_option, add_quiet_option

    add_json_option(p)
    add_quiet_option(p)


def _add_timing_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("timing (defaults from missionplanner.settings)")
    g.add_argument("--item-timeout", type=float, metavar="S",
                   help=f"wait for one request/item before retrying (default {DEFAULT.item_timeout})")
    g.add_argument("--transfer-timeout", type=float, metavar="S",
                   help=f"silence that ends a transfer (default {DEFAULT.transfer_timeout})")
    g.add_argument("--retries", type=int, metavar="N", help=f"re-sends of one message (default {DEFAULT.max_retries})")
    g.add_argument("--heartbeat-timeout", type=float, metavar="S",
                   help=f"wait for the vehicle's heartbeat (default {DEFAULT.heartbeat_timeout})")
    g.add_argument("--deadline", type=float, metavar="S",
                   help=f"overall bound of one transfer (default {DEFAULT.transfer_deadline})")
    from missionplanner.cli import add_set_option

    add_set_option(p)  # e.g. transfer_attempts, vehicle_capacity, vehicle_upload_timeout


def add_signing_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--signing-key", metavar="KEY", default=os.environ.get(SIGNING_ENV),
                   help="MAVLink 2 signing: 64 hex digits, or a passphrase (SHA-256, as MAVProxy's 'signing "
                        "setup'); we sign every frame and drop frames not signed with it (RADIO_STATUS "
                        f"excepted). Default ${SIGNING_ENV} (keeps the key out of the process list); unset: "
                        "unsigned")


def signing_from_args(args: argparse.Namespace) -> bytes | None:
    from ground_station.link import signing_key

    return signing_key(args.signing_key) if getattr(args, "signing_key", None) else None


def _add_client_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", "-c", default=DEFAULT_CONNECT, metavar="URL",
                   help="pymavlink connection string: udpin:HOST:PORT (listen), udpout:HOST:PORT, "
                        f"tcp:HOST:PORT, or a serial device (default {DEFAULT_CONNECT}, where SITL and "
                        "MAVProxy send; use udpin:0.0.0.0:14550 for a vehicle or radio bridge on another host, "
                        "which opens the port to the whole network)")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate (default 57600)")
    add_signing_option(p)
    p.add_argument("--target-system", type=int, metavar="ID", help="talk only to this system id")
    p.add_argument("--source-system", type=int, default=255, metavar="ID", help="our system id (default 255)")
    _add_timing_options(p)
    _add_output_options(p)


def _settings(args: argparse.Namespace) -> Settings:
    """The defaults, then ``--set``, then the timing options given."""
    from missionplanner.cli import set_settings

    base = set_settings(args)
    changes: dict[str, Any] = {}
    for opt, name in (("item_timeout", "item_timeout"), ("transfer_timeout", "transfer_timeout"),
                      ("retries", "max_retries"), ("heartbeat_timeout", "heartbeat_timeout"),
                      ("deadline", "transfer_deadline")):
        value = getattr(args, opt, None)
        if value is not None:
            if value < 0 or (name == "max_retries" and value > 1000):
                raise InputError(f"--{opt.replace('_', '-')} must be ≥ 0 (got {value})")
            changes[name] = value
    return base.replace(**changes)


def _types(value: str) -> list[int]:
    return list(TYPES.values()) if value == "all" else [TYPES[value]]


class _Bar:
    """A tqdm bar fed by the protocol's progress(done, total) callbacks."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.enabled = not args.quiet
        self.bar: Any = None

    def progress(self, desc: str) -> Callable[[int, int], None]:
        def update(done: int, total: int) -> None:
            if not self.enabled:
                return
            from tqdm import tqdm

            if self.bar is None or self.bar.desc != desc or self.bar.total != total:
                self.close()
                self.bar = tqdm(total=total, desc=desc, unit="item", file=sys.stderr, leave=True)
            self.bar.n = done
            self.bar.refresh()
        return update

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@contextmanager
def _client(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from ground_station.link import open_link
    from ground_station.protocol import MissionClient

    settings = _settings(args)  # a bad option fails before anything is opened
    link = open_link(args.connect, source_system=args.source_system, baud=args.baud, signing=signing_from_args(args))
    try:
        client = MissionClient(link, settings=settings, target_system=args.target_system)
        client.wait_heartbeat()
        yield client
    finally:
        link.close()


# --- subcommands ------------------------------------------------------------------------------------

def cmd_upload(args: argparse.Namespace) -> dict[str, Any]:
    from missionplanner.mission.files import read_mission_file

    path = Path(args.file)
    if path.suffix.lower() == ".mcap":  # re-upload the mission of a logged run (ground_station.replay)
        from missionplanner.runlog import mission_plan_from_log

        plan = mission_plan_from_log(path)
    elif path.suffix.lower() not in (".plan", ".waypoints", ".txt"):
        raise InputError(f"{path}: upload takes a .plan or .waypoints file, or a run log .mcap")
    else:
        plan = read_mission_file(path)
    kind = args.type or "all"
    types = _types(kind)
    if not any(plan.items(t) for t in types):
        raise InputError(f"{path}: no {kind} items to upload (to delete a mission use "
                         "`ground-station clear`)")
    _check_positions(plan, path, types)
    bar = _Bar(args)
    try:
        with _client(args) as client:
            reports = {}
            for t in types:
                if not plan.items(t):
                    continue
                name = next(k for k, v in TYPES.items() if v == t)
                reports[t] = client.upload_plan(plan, mission_types=(t,), progress=bar.progress(f"upload {name}"))[t]
                if args.verify:
                    import dataclasses

                    wire = dataclasses.replace(plan, firmware=client.vehicle.firmware).wire_items(t)
                    client.verify(wire, mission_type=t, progress=bar.progress(f"verify {name}"))
            if args.start:
                client.start_mission()
            vehicle = client.vehicle.as_dict()
    finally:
        bar.close()
    return {"file": str(path), "vehicle": vehicle, "verified": bool(args.verify), "started": bool(args.start),
            "transfers": [r.as_dict() for r in reports.values()],
            "summary": upload_summary(reports, vehicle["firmware"], verified=bool(args.verify))}


def upload_summary(reports: dict[int, Any], firmware: str, *, verified: bool) -> str:
    """One line: counts per type, firmware, time and retries, e.g. ``uploaded mission 13, rally 1 to
    ardupilot in 2.1 s, 3 retries, verified``."""
    names = {v: k for k, v in TYPES.items()}
    parts = ", ".join(f"{names[t]} {r.count}" for t, r in reports.items())
    seconds = sum(r.seconds for r in reports.values())
    retries = sum(r.resends + r.attempts - 1 for r in reports.values())
    unknown = sum(r.unknown_outcomes for r in reports.values())
    extra = f", {unknown} final ACK(s) lost and settled by download" if unknown else ""
    return (f"uploaded {parts} to {firmware} in {seconds:.1f} s, {retries} retr{'y' if retries == 1 else 'ies'}"
            f"{extra}{', verified' if verified else ''}")


def _check_positions(plan: Any, path: Path, types: Sequence[int]) -> None:
    """A file whose position-bearing item has no valid position (null, NaN, out of range) is corrupt
    (exit 3): it would upload, verify, and send the vehicle to latitude 0."""
    from ground_station.protocol import item_problem
    from missionplanner.errors import DataError

    names = {v: k for k, v in TYPES.items()}
    for t in types:
        for it in plan.items(t):
            problem = item_problem(it)
            if problem is not None:
                raise DataError(f"{path}: {names[t]} item {it.seq + 1} (command {it.command}): {problem}")


def cmd_download(args: argparse.Namespace) -> dict[str, Any]:
    from missionplanner.mission.files import MISSION_SUFFIXES, write_mission_file

    out = Path(args.output)
    if out.suffix.lower() not in MISSION_SUFFIXES:
        raise InputError(f"{out}: unknown mission file type; use one of {', '.join(MISSION_SUFFIXES)}")
    if not out.parent.is_dir():
        raise InputError(f"{out}: folder {out.parent} does not exist")
    kind = args.type or ("all" if out.suffix.lower() in (".plan", ".geojson") else "mission")
    bar = _Bar(args)
    try:
        with _client(args) as client:
            plan = client.download_plan(mission_types=_types(kind), progress=bar.progress(f"download {kind}"))
            vehicle = client.vehicle.as_dict()
    finally:
        bar.close()
    write_mission_file(plan, out)
    return {"file": str(out), "vehicle": vehicle, "mission": len(plan.mission), "fence": len(plan.fence),
            "rally": len(plan.rally), "home": plan.home}


def cmd_clear(args: argparse.Namespace) -> dict[str, Any]:
    from ground_station.link import mavlink

    mtype = mavlink.MAV_MISSION_TYPE_ALL if args.type == "all" else TYPES[args.type]
    bar = _Bar(args)
    try:
        with _client(args) as client:
            step = bar.progress(f"clear {args.type}")
            step(0, 1)
            client.clear(mission_type=mtype)
            step(1, 1)
            return {"cleared": args.type, "vehicle": client.vehicle.as_dict()}
    finally:
        bar.close()


def cmd_set_current(args: argparse.Namespace) -> dict[str, Any]:
    if args.seq < 0:
        raise InputError(f"set-current: seq must be ≥ 0, got {args.seq}")
    bar = _Bar(args)
    try:
        with _client(args) as client:
            step = bar.progress(f"set current {args.seq}")
            step(0, 1)
            client.set_current(args.seq)
            step(1, 1)
            return {"current": args.seq, "vehicle": client.vehicle.as_dict()}
    finally:
        bar.close()


def cmd_vehicle(args: argparse.Namespace) -> dict[str, Any]:
    from ground_station.flight import FlightProfile
    from ground_station.link import FaultyLink, Link, open_link
    from ground_station.vehicle import SimVehicle

    for name in ("drop", "dup", "reorder", "delay"):
        v = getattr(args, name)
        if not 0.0 <= v <= 1.0:
            raise InputError(f"--{name} must be a rate in [0, 1], got {v}")
    if args.time_scale <= 0:
        raise InputError(f"--time-scale must be > 0, got {args.time_scale}")
    home: tuple[float, float, float] | None = None
    if args.home:
        try:
            values = tuple(float(v) for v in args.home.split(","))
        except ValueError:
            values = ()
        if len(values) != 3 or not (-90 <= values[0] <= 90 and -180 <= values[1] <= 180):
            raise InputError(f"--home must be LAT,LON,ALT_AMSL in degrees and metres, got {args.home!r}")
        home = (values[0], values[1], values[2])
    base = FlightProfile.from_settings(DEFAULT)
    profile = FlightProfile(args.cruise_speed or base.cruise_speed, args.climb_speed or base.climb_speed,
                            args.descent_speed or base.descent_speed)
    if args.log is not None and Path(args.log).suffix.lower() != ".mcap":
        raise InputError(f"--log {args.log}: the flight log is an .mcap file")
    settings = _settings(args)
    link = open_link(args.listen, source_system=args.system_id, source_component=1, baud=args.baud,
                     signing=signing_from_args(args))
    vlink: Link = link
    if args.drop or args.dup or args.reorder or args.delay:
        vlink = FaultyLink(link, drop=args.drop, duplicate=args.dup, reorder=args.reorder, delay=args.delay,
                           seed=args.seed)
    flights: list[str | None] = []

    def flight_ended(path: Path | None) -> None:
        flights.append(None if path is None else str(path))
        # said when it happens: the vehicle usually runs until Ctrl-C, and nothing after that is printed
        if path is not None and not args.json:
            print(f"flight {len(flights)} ended: track written to {path}", file=sys.stderr)

    vehicle = SimVehicle(vlink, firmware=args.firmware, settings=settings, home=home, profile=profile,
                         fly=args.fly, time_scale=args.time_scale, log=args.log, on_flight_end=flight_ended)
    if not args.json:
        from missionplanner.runlog import FLIGHTS_DIR

        where = "listening on" if args.listen.startswith(("udpin:", "tcpin:")) else "on"
        print(f"simulated {args.firmware} vehicle (system {args.system_id}) {where} {args.listen}; "
              f"flight logs go to {args.log or Path(FLIGHTS_DIR) / 'flight-*.mcap'}", file=sys.stderr)
    bar: Any = None
    t_end = None if args.duration is None else time.monotonic() + args.duration
    vehicle.start()
    try:
        while t_end is None or time.monotonic() < t_end:
            time.sleep(0.05)
            if vehicle.error is not None:
                break
            f = vehicle.flight
            if f is not None and bar is None and not args.quiet:
                from tqdm import tqdm

                from ground_station.flight import NAV_COMMANDS
                bar = tqdm(total=sum(it.command in NAV_COMMANDS for it in f.items[f.current:]),
                           desc="flight", unit="wp", file=sys.stderr)
            if bar is not None:
                if bar.n != len(vehicle.reached):
                    bar.n = len(vehicle.reached)
                    bar.refresh()
                if f is None:
                    bar.close()
                    bar = None
            if args.exit_after_flight and flights:
                break
    finally:
        if bar is not None:
            bar.close()
        vehicle.stop()
        vlink.close()
    return {"firmware": args.firmware, "listen": args.listen, "flights": flights,
            "mission_items": len(vehicle.stored(0)), "counts": vehicle.counts,
            "faults": dict(getattr(vlink, "counts", {}))}


# --- parser -----------------------------------------------------------------------------------------

def _parser_upload(sub: Any) -> None:
    p = sub.add_parser("upload", help="upload a .plan or .waypoints file (or a run log's mission)", epilog=_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Upload a mission (and/or its fence and rally points) with the MAVLink "
                                   "mission protocol; items are numbered for the firmware the vehicle's "
                                   "heartbeat reports (ArduPilot: home at seq 0).")
    p.add_argument("file", help="mission file (.plan, .waypoints) or run log (.mcap, its chosen mission)")
    p.add_argument("--type", choices=[*TYPES, "all"],
                   help="what to upload (default: all that the file holds, as QGroundControl does: mission, "
                        "fence and rally of a .plan or run log; the mission of a .waypoints file)")
    p.add_argument("--verify", action="store_true", help="download again and compare after the upload")
    p.add_argument("--start", action="store_true", help="send MAV_CMD_MISSION_START after the upload")
    _add_client_options(p)
    p.set_defaults(func=cmd_upload)


def _parser_download(sub: Any) -> None:
    p = sub.add_parser("download", help="download the vehicle's mission to a file", epilog=_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Download mission, fence and rally points into a .plan, .waypoints or "
                                   ".geojson file (written atomically).")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="output file (.plan, .waypoints, .geojson)")
    p.add_argument("--type", choices=[*TYPES, "all"],
                   help="what to download (default: all for .plan/.geojson, mission for .waypoints)")
    _add_client_options(p)
    p.set_defaults(func=cmd_download)


def _parser_clear(sub: Any) -> None:
    p = sub.add_parser("clear", help="delete the vehicle's mission (MISSION_CLEAR_ALL)", epilog=_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Delete mission, fence, rally or all with MISSION_CLEAR_ALL.")
    p.add_argument("--type", choices=[*TYPES, "all"], default="mission", help="what to delete (default mission)")
    _add_client_options(p)
    p.set_defaults(func=cmd_clear)


def _parser_set_current(sub: Any) -> None:
    p = sub.add_parser("set-current", help="make item SEQ the current mission item", epilog=_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="MISSION_SET_CURRENT, confirmed by the vehicle's MISSION_CURRENT.")
    p.add_argument("seq", type=int, help="wire seq of the item (ArduPilot: 1 is the first item)")
    _add_client_options(p)
    p.set_defaults(func=cmd_set_current)


def _parser_vehicle(sub: Any) -> None:
    p = sub.add_parser("vehicle", help="run a simulated vehicle (ArduPilot- or PX4-like)", epilog=_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="A SITL-free vehicle that speaks the mission protocol like ArduPilot or PX4, "
                                   "optionally over a lossy link, and flies its mission kinematically on "
                                   "MAV_CMD_MISSION_START (or --fly), logging the track to MCAP.")
    p.add_argument("--listen", "-l", default=DEFAULT_LISTEN, metavar="URL",
                   help=f"pymavlink connection string to serve (default {DEFAULT_LISTEN}: sends to a ground "
                        "station listening on 14550, as SITL does; udpin:HOST:PORT to wait for one instead)")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate")
    add_signing_option(p)
    p.add_argument("--firmware", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument("--system-id", type=int, default=1, help="MAVLink system id (default 1)")
    p.add_argument("--home", metavar="LAT,LON,ALT", help="home position (AMSL); default the firmware's SITL home")
    g = p.add_argument_group("lossy link (rates per frame, both directions)")
    g.add_argument("--drop", type=float, default=0.0, help="drop rate")
    g.add_argument("--dup", type=float, default=0.0, help="duplicate rate")
    g.add_argument("--reorder", type=float, default=0.0, help="reorder rate")
    g.add_argument("--delay", type=float, default=0.0, help="delay rate (50 ms)")
    g.add_argument("--seed", type=int, default=0, help="fault RNG seed")
    f = p.add_argument_group("flight")
    f.add_argument("--fly", action="store_true", help="fly every accepted mission upload right away")
    f.add_argument("--log", metavar="FILE.mcap", help="flight track log (default sim_logs/flights/flight-*.mcap)")
    f.add_argument("--time-scale", type=float, default=1.0, metavar="N", help="fly N times faster than real time")
    f.add_argument("--cruise-speed", type=float, help=f"m/s (default {DEFAULT.cruise_speed})")
    f.add_argument("--climb-speed", type=float, help=f"m/s (default {DEFAULT.climb_speed})")
    f.add_argument("--descent-speed", type=float, help=f"m/s (default {DEFAULT.descent_speed})")
    f.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: run until Ctrl-C)")
    f.add_argument("--exit-after-flight", action="store_true", help="stop when the first flight has ended")
    _add_timing_options(p)
    _add_output_options(p)
    p.set_defaults(func=cmd_vehicle)


def build_parser() -> argparse.ArgumentParser:
    from missionplanner import __version__
    from missionplanner.cli import Parser, plain_help

    parser = Parser(prog="ground-station", description=plain_help(__doc__ or ""), epilog=_epilog(),
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    from ground_station import replay, run  # the main job and its replay (MCAP run logs)

    for add in (_parser_upload, _parser_download, _parser_clear, _parser_set_current, _parser_vehicle,
                run.add_parser, replay.add_parser):
        add(sub)
    return parser


def _error_payload(exc: BaseException, code: int) -> dict[str, Any]:
    payload: dict[str, Any] = {"ok": False, "error": type(exc).__name__, "message": str(exc), "exit_code": code}
    for attr in ("result", "result_name", "mission_type", "seq", "differences"):
        if hasattr(exc, attr):
            payload[attr] = getattr(exc, attr)
    return payload


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``ground-station`` command; returns the exit code.

    Examples
    --------
    ``ground-station upload --verify`` to a simulated PX4 on UDP loopback (``download``, ``clear`` and
    ``set-current`` take the same ``--connect``):

    >>> import contextlib, io, json, pathlib, tempfile
    >>> from ground_station.link import open_link
    >>> from ground_station.vehicle import SimVehicle
    >>> from missionplanner.mission.files import write_mission_file
    >>> from missionplanner.mission.items import MissionItem, MissionPlan
    >>> tmp = tempfile.TemporaryDirectory()
    >>> plan = MissionPlan(mission=[MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 60.1701, 24.9402, 60)),
    ...                             MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 60.1718, 24.9438, 60)),
    ...                             MissionItem(seq=2, command=21, params=(0, 0, 0, 0, 60.1718, 24.9438, 0))],
    ...                    firmware="px4")
    >>> sent = write_mission_file(plan, pathlib.Path(tmp.name) / "m.plan")
    >>> vehicle_end = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    >>> url = f"udpout:127.0.0.1:{vehicle_end.local_address[1]}"    # the port the OS gave the vehicle
    >>> vehicle = SimVehicle(vehicle_end, firmware="px4", log=False)
    >>> with vehicle, contextlib.redirect_stdout(io.StringIO()) as out:
    ...     code = main(["upload", str(sent), "--connect", url, "--verify", "--json", "--quiet"])
    >>> doc = json.loads(out.getvalue())
    >>> code, doc["verified"], [(t["mission_type_name"], t["count"]) for t in doc["transfers"]]
    (0, True, [('mission', 3)])
    >>> doc["vehicle"]["firmware"], [(i.command, i.lat, i.alt) for i in vehicle.stored()]
    ('px4', [(22, 60.1701, 60.0), (16, 60.1718, 60.0), (21, 60.1718, 0.0)])
    >>> [i.frame for i in vehicle.stored()]   # PX4 keeps frame 3 (relative altitude) as its _INT variant 6
    [6, 6, 6]
    >>> vehicle_end.close()
    >>> tmp.cleanup()
    """
    from missionplanner.cli import (
        UsageExit,
        error_object,
        report_interrupt,
        sigterm_as_interrupt,
        stdout_gone,
    )

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageExit as exc:  # the message is on stderr already; --json still gets its one object
        if "--json" in argv:
            print(json.dumps(error_object(exc, 2, argv[0] if argv and not argv[0].startswith("-") else None)))
        return 2
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0)
    try:
        with sigterm_as_interrupt():
            result = args.func(args)
    except MissionPlannerError as exc:
        code = int(getattr(exc, "exit_code", 1))
        if getattr(args, "json", False):
            print(json.dumps(_error_payload(exc, code)))
        print(f"ground-station {args.command}: error: {exc}", file=sys.stderr)
        return code
    except KeyboardInterrupt as exc:
        return report_interrupt(exc, prog="ground-station", command=args.command,
                                as_json=getattr(args, "json", False))
    except BrokenPipeError:  # before Exception: stdout's reader left (| head), the run itself is fine
        return stdout_gone()
    except Exception as exc:  # a bug, not the user's fault: still one error and an exit code, no traceback
        code = 1
        message = f"internal error: {type(exc).__name__}: {exc} (please report it)"
        if getattr(args, "json", False):
            print(json.dumps({"ok": False, "error": type(exc).__name__, "message": message, "exit_code": code}))
        print(f"ground-station {args.command}: {message}", file=sys.stderr)
        return code
    try:
        if args.json:
            print(json.dumps({"ok": True, "command": args.command, **result}, default=str))
        elif args.command != "vehicle":
            print(result.get("summary") or f"{args.command}: ok", file=sys.stderr)
    except BrokenPipeError:
        return stdout_gone()
    return 0


if __name__ == "__main__":
    sys.exit(main())
