"""``ground-station upload``, ``download``, ``clear`` and ``set-current``: missions, fences and rally
points to and from a vehicle (`ground_station.transfer`)."""

from __future__ import annotations

import argparse
from typing import Any

from ground_station.cli.options import (
    MISSION_TYPES,
    add_client_options,
    epilog,
    finish,
    settings_from_args,
    signing_from_args,
)
from missionplanner.errors import InputError

# The handlers import ground_station.transfer (pymavlink, the protocol client) when they run, so that
# building the parser for --help or another command does not (see ground_station.cli.options).

__all__ = ["add_parsers", "cmd_clear", "cmd_download", "cmd_set_current", "cmd_upload"]


def _connection(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of `ground_station.transfer.open_client` given on the command line; the
    settings first, so that a bad option fails before anything is opened."""
    return {"settings": settings_from_args(args), "connect": args.connect, "target_system": args.target_system,
            "source_system": args.source_system, "baud": args.baud, "signing": signing_from_args(args)}


def cmd_upload(args: argparse.Namespace) -> int:
    """``ground-station upload FILE``: `ground_station.transfer.upload`."""
    from ground_station.transfer import upload

    result = upload(args.file, mission_type=args.type or "all", verify=bool(args.verify), start=bool(args.start),
                    progress=not args.quiet, **_connection(args))
    return finish(args, result.as_dict(), summary=result.summary)


def cmd_download(args: argparse.Namespace) -> int:
    """``ground-station download -o FILE``: `ground_station.transfer.download`."""
    from ground_station.transfer import download

    result = download(args.output, mission_type=args.type, progress=not args.quiet, **_connection(args))
    return finish(args, result.as_dict())


def cmd_clear(args: argparse.Namespace) -> int:
    """``ground-station clear``: MISSION_CLEAR_ALL of one type, or all."""
    from ground_station.link import mavlink
    from ground_station.transfer import TYPES, ProgressBars, open_client

    mtype = mavlink.MAV_MISSION_TYPE_ALL if args.type == "all" else TYPES[args.type]
    bars = ProgressBars(enabled=not args.quiet)
    try:
        with open_client(**_connection(args)) as client:
            step = bars.progress(f"clear {args.type}")
            step(0, 1)
            client.clear(mission_type=mtype)
            step(1, 1)
            doc = {"cleared": args.type, "vehicle": client.vehicle.as_dict() if client.vehicle else None}
    finally:
        bars.close()
    return finish(args, doc)


def cmd_set_current(args: argparse.Namespace) -> int:
    """``ground-station set-current SEQ``."""
    if args.seq < 0:
        raise InputError(f"set-current: seq must be ≥ 0, got {args.seq}")
    from ground_station.transfer import ProgressBars, open_client

    bars = ProgressBars(enabled=not args.quiet)
    try:
        with open_client(**_connection(args)) as client:
            step = bars.progress(f"set current {args.seq}")
            step(0, 1)
            client.set_current(args.seq)
            step(1, 1)
            doc = {"current": args.seq, "vehicle": client.vehicle.as_dict() if client.vehicle else None}
    finally:
        bars.close()
    return finish(args, doc)


def _parser(sub: Any, name: str, **kwargs: Any) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = sub.add_parser(name, epilog=epilog(),
                                                     formatter_class=argparse.RawDescriptionHelpFormatter, **kwargs)
    return parser


def add_parsers(sub: Any) -> None:
    """Register ``upload``, ``download``, ``clear`` and ``set-current`` on the subcommands.

    Examples
    --------
    >>> parser = argparse.ArgumentParser()
    >>> add_parsers(parser.add_subparsers(dest="command"))
    >>> args = parser.parse_args(["upload", "m.plan", "--verify", "--connect", "udpout:127.0.0.1:14551"])
    >>> args.func.__name__, args.type, args.verify, args.connect
    ('cmd_upload', None, True, 'udpout:127.0.0.1:14551')
    """
    p = _parser(sub, "upload", help="upload a .plan or .waypoints file (or a run log's mission)",
                description="Upload a mission (and/or its fence and rally points) with the MAVLink "
                            "mission protocol; items are numbered for the firmware the vehicle's "
                            "heartbeat reports (ArduPilot: home at seq 0).")
    p.add_argument("file", help="mission file (.plan, .waypoints) or run log (.mcap, its chosen mission)")
    p.add_argument("--type", choices=[*MISSION_TYPES, "all"],
                   help="what to upload (default: all that the file holds, as QGroundControl does: mission, "
                        "fence and rally of a .plan or run log; the mission of a .waypoints file)")
    p.add_argument("--verify", action="store_true", help="download again and compare after the upload")
    p.add_argument("--start", action="store_true", help="send MAV_CMD_MISSION_START after the upload")
    add_client_options(p)
    p.set_defaults(func=cmd_upload)

    p = _parser(sub, "download", help="download the vehicle's mission to a file",
                description="Download mission, fence and rally points into a .plan, .waypoints, "
                            ".geojson or .kml file (written atomically).")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="output file (.plan, .waypoints, .geojson, .kml)")
    p.add_argument("--type", choices=[*MISSION_TYPES, "all"],
                   help="what to download (default: all for .plan/.geojson, mission for .waypoints)")
    add_client_options(p)
    p.set_defaults(func=cmd_download)

    p = _parser(sub, "clear", help="delete the vehicle's mission (MISSION_CLEAR_ALL)",
                description="Delete mission, fence, rally or all with MISSION_CLEAR_ALL.")
    p.add_argument("--type", choices=[*MISSION_TYPES, "all"], default="mission", help="what to delete (default mission)")
    add_client_options(p)
    p.set_defaults(func=cmd_clear)

    p = _parser(sub, "set-current", help="make item SEQ the current mission item",
                description="MISSION_SET_CURRENT, confirmed by the vehicle's MISSION_CURRENT.")
    p.add_argument("seq", type=int, help="wire seq of the item (ArduPilot: 1 is the first item)")
    add_client_options(p)
    p.set_defaults(func=cmd_set_current)
