"""``ground-station vehicle``: a simulated vehicle (`ground_station.vehicle.SimVehicle`) served on a
connection, optionally over a lossy link, until Ctrl-C, ``--duration`` or its first flight's end."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from ground_station.cli.options import (
    add_output_options,
    add_signing_option,
    add_timing_options,
    epilog,
    settings_from_args,
    signing_from_args,
)
from missionplanner.errors import InputError
from missionplanner.progress import progress_bar
from missionplanner.settings import DEFAULT

__all__ = ["DEFAULT_LISTEN", "add_parser", "cmd_vehicle", "parse_home"]

# The simulated vehicle sends to the ground station's port (`ground_station.transfer.DEFAULT_CONNECT`),
# as SITL does.
DEFAULT_LISTEN = "udpout:127.0.0.1:14550"


def parse_home(text: str) -> tuple[float, float, float]:
    """``--home LAT,LON,ALT_AMSL``.

    Examples
    --------
    >>> parse_home("47.397742,8.545594,488")
    (47.397742, 8.545594, 488.0)
    >>> parse_home("147.4,8.5,488")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: --home must be LAT,LON,ALT_AMSL in degrees and metres, got '147.4,8.5,488'
    """
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not (-90 <= values[0] <= 90 and -180 <= values[1] <= 180):
        raise InputError(f"--home must be LAT,LON,ALT_AMSL in degrees and metres, got {text!r}")
    return values[0], values[1], values[2]


def cmd_vehicle(args: argparse.Namespace) -> int:
    """Serve the simulated vehicle until ``--duration``, ``--exit-after-flight`` or Ctrl-C."""
    # the MAVLink stack and the flight log writer load here, not when the parser is built (--help,
    # --version and the other commands do not need them: ground_station.cli.options)
    from ground_station.flight import NAV_COMMANDS, FlightProfile
    from ground_station.link import FaultyLink, Link, open_link
    from ground_station.vehicle import SimVehicle
    from missionplanner.runlog import FLIGHTS_DIR

    for name in ("drop", "dup", "reorder", "delay"):
        v = getattr(args, name)
        if not 0.0 <= v <= 1.0:
            raise InputError(f"--{name} must be a rate in [0, 1], got {v}")
    if args.time_scale <= 0:
        raise InputError(f"--time-scale must be > 0, got {args.time_scale}")
    home = parse_home(args.home) if args.home else None
    base = FlightProfile.from_settings(DEFAULT)
    profile = FlightProfile(args.cruise_speed or base.cruise_speed, args.climb_speed or base.climb_speed,
                            args.descent_speed or base.descent_speed)
    if args.log is not None and Path(args.log).suffix.lower() != ".mcap":
        raise InputError(f"--log {args.log}: the flight log is an .mcap file")
    settings = settings_from_args(args)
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
                bar = progress_bar(total=sum(it.command in NAV_COMMANDS for it in f.items[f.current:]),
                                   desc="flight", unit="wp", leave=True)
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
    if args.json:  # no summary line otherwise: what happened was said while it happened
        print(json.dumps({"ok": True, "command": args.command, "firmware": args.firmware, "listen": args.listen,
                          "flights": flights, "mission_items": len(vehicle.stored(0)), "counts": vehicle.counts,
                          "faults": dict(getattr(vlink, "counts", {}))}, default=str))
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``vehicle`` on the subcommands.

    Examples
    --------
    >>> parser = argparse.ArgumentParser()
    >>> _ = add_parser(parser.add_subparsers(dest="command"))
    >>> args = parser.parse_args(["vehicle", "--firmware", "px4", "--drop", "0.2"])
    >>> args.listen, args.firmware, args.drop, args.time_scale
    ('udpout:127.0.0.1:14550', 'px4', 0.2, 1.0)
    """
    p: argparse.ArgumentParser = sub.add_parser(
        "vehicle", help="run a simulated vehicle (ArduPilot- or PX4-like)", epilog=epilog(),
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
    add_timing_options(p)
    add_output_options(p)
    p.set_defaults(func=cmd_vehicle)
    return p
