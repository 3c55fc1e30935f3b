"""The main job, end to end: plan → select → mission → upload with verify → fly → logs.

``ground-station run`` plans on ``--city`` (default: the embedded Helsinki extract) between the given
or default start and goal, selects a Pareto member (``--select``, default knee), builds the mission,
uploads it with verify to ``--connect URL`` — or, without a URL, to a simulated vehicle it starts on
UDP loopback, which then flies it — and writes the run log (``sim_logs/runs/``), the flight log
(``sim_logs/flights/``) and a picture of the chosen path. ``--dry-run`` stops before the upload.

A real vehicle (``--connect``) only receives and verifies the mission: the job never arms or starts
a real aircraft. Every MAVLink frame of the ground-station end is logged in the run log (``/mavlink``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ground_station.cli.options import add_signing_option, epilog, finish, signing_from_args
from missionplanner.cli import (
    FIRMWARES,
    PROFILES,
    VEHICLES,
    add_json_option,
    add_quiet_option,
    add_set_option,
    parse_bbox,
    parse_resolution,
    plain_help,
    set_settings,
)
from missionplanner.progress import warn_on_stderr
from missionplanner.settings import DEFAULT

__all__ = ["add_parser", "cmd_run", "configure_parser"]

# ground_station.job's, spelled out so that building the parser does not import the job (the planner
# and the MAVLink stack); tests/test_import_cost.py checks it against the job's.
DEFAULT_TIME_SCALE = 100.0


def configure_parser(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``run`` options to a (sub)parser.

    Examples
    --------
    >>> args = configure_parser(argparse.ArgumentParser()).parse_args(["--dry-run", "--select", "index:3"])
    >>> args.city, args.select, args.dry_run, args.time_scale, args.func.__name__
    ('helsinki', 'index:3', True, 100.0, 'cmd_run')
    """
    p.add_argument("--city", default="helsinki", metavar="helsinki|FILE|place:NAME",
                   help="city: 'helsinki' (embedded sample, default), an .osm/.pbf file, or place:NAME (online)")
    p.add_argument("--start", metavar="LAT,LON[,ALT]", help="take-off point, ALT m above ground (default: the "
                                                           "city's default pair)")
    p.add_argument("--goal", metavar="LAT,LON[,ALT]", help="landing point")
    p.add_argument("--bbox", metavar="W,S,E,N", help="planning box in degrees (default: the data's extent)")
    p.add_argument("--top", type=float, metavar="M", help=f"box height in metres (default {DEFAULT.top:g})")
    p.add_argument("--resolution", metavar="X,Y,Z",
                   help="map cell size in metres (default " + ",".join(f"{r:g}" for r in DEFAULT.resolution) + ")")
    p.add_argument("--towers", type=Path, metavar="CSV", help="OpenCelliD CSV of radio towers")
    p.add_argument("--cache-dir", type=Path, default=Path("maps/cache"), help="map cache (default %(default)s)")
    p.add_argument("--select", default="knee", metavar="knee|weights:NAME=W,...|index:K",
                   help="which Pareto path to fly (default knee)")
    p.add_argument("--algorithm", metavar="nsga3|rvea|smsemoa", help=f"default {DEFAULT.algorithm}")
    p.add_argument("--evaluations", type=int, metavar="N", help=f"evaluation budget (default {DEFAULT.evaluations})")
    p.add_argument("--population", type=int, metavar="N", help=f"population (default {DEFAULT.population})")
    p.add_argument("--seed", type=int, metavar="N", help=f"random seed (default {DEFAULT.random_seed})")
    add_set_option(p)
    p.add_argument("--standard", action="store_true", help="the paper's baseline: no seeds, straight initial paths")
    p.add_argument("--vehicle", choices=VEHICLES, default="copter", help="mission vehicle type (default %(default)s)")
    p.add_argument("--firmware", choices=FIRMWARES, default="ardupilot",
                   help="mission dialect and simulated firmware (default %(default)s)")
    p.add_argument("--profile", default="paper", choices=PROFILES,
                   help="speed/climb/descent preset: paper 14/2/1 m/s, arducopter 10/2.5/1.5, px4 5/3/1.5 "
                        "(default %(default)s)")
    p.add_argument("--connect", metavar="URL",
                   help="a real vehicle (udpin:/udpout:/tcp:/serial): upload and verify only, never started; "
                        "default: a simulated vehicle on UDP loopback that also flies the mission")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate of --connect (default 57600)")
    add_signing_option(p)
    p.add_argument("--dry-run", action="store_true", help="stop before the upload (plan, mission, run log, picture)")
    p.add_argument("--time-scale", type=float, default=DEFAULT_TIME_SCALE, metavar="X",
                   help="simulated flight speed-up (default %(default)g)")
    p.add_argument("--run-log", type=Path, metavar="FILE.mcap", help="default sim_logs/runs/<UTC>_<scenario>.mcap")
    p.add_argument("--flight-log", type=Path, metavar="FILE.mcap", help="default sim_logs/flights/<same name>")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="picture of the run (default: beside the run log)")
    p.add_argument("--explore", action="store_true",
                   help="then open the Pareto explorer on the run log (ground-station explore) until Ctrl-C; "
                        "its uploads go to --connect, or to a new simulated vehicle")
    p.add_argument("--no-browser", dest="browser", action="store_false", help="with --explore: print the URL only")
    add_json_option(p)
    add_quiet_option(p, "no progress bar or stage lines on stderr")
    p.set_defaults(func=cmd_run)
    return p


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``run`` on the ``ground-station`` subcommands."""
    return configure_parser(sub.add_parser(
        "run", help="the main job: plan, select, build the mission, upload with verify, fly, log",
        description=plain_help(__doc__ or ""), epilog=epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter))


def cmd_run(args: argparse.Namespace) -> int:
    """``ground-station run``: `ground_station.job.run_job` with the parsed arguments; the summary on
    stdout (or the ``--json`` object)."""
    from ground_station.job import format_job, run_job  # the planner and the MAVLink stack: see above

    bbox = parse_bbox(args.bbox) if args.bbox else None
    resolution = parse_resolution(args.resolution) if args.resolution else None
    quiet = args.quiet or args.json
    say = (lambda _m: None) if quiet else (lambda m: print(m, file=sys.stderr))
    settings = set_settings(args)
    job = run_job(city=args.city, start=args.start, goal=args.goal, bbox=bbox, towers=args.towers,
                  select=args.select, algorithm=args.algorithm, evaluations=args.evaluations,
                  population=args.population, seed=args.seed, top=args.top, resolution=resolution,
                  standard=args.standard, vehicle=args.vehicle, firmware=args.firmware, profile=args.profile,
                  connect=args.connect, baud=args.baud, signing=signing_from_args(args), dry_run=args.dry_run,
                  time_scale=args.time_scale, run_log=args.run_log,
                  flight_log=args.flight_log, picture=args.plot, cache_dir=args.cache_dir, progress=not quiet,
                  settings=settings, say=say, warn=warn_on_stderr)
    if args.explore:
        return _explore(args, job.as_dict(), format_job(job))
    if not args.json:
        print(format_job(job))
    return finish(args, job.as_dict())


def _explore(args: argparse.Namespace, doc: dict[str, Any], summary: str) -> int:
    """``run --explore``: the explorer on the run log just written. The job's simulated vehicle stops
    with the job (`run_job` owns it), so without --connect the page uploads to a new simulated vehicle
    of the same firmware and home; with --connect, to the same vehicle."""
    from ground_station.cli.explore import serve_until_stopped
    from ground_station.explore.app import serve_explorer

    vehicle: Any = None
    vehicle_link: Any = None
    connect = args.connect
    signing = signing_from_args(args)
    try:
        if connect is None:
            from ground_station.link import open_link
            from ground_station.vehicle import SimVehicle
            from missionplanner.runlog import read_run_log

            logged = read_run_log(doc["files"]["run_log"]).mission
            vehicle_link = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1, signing=signing)
            vehicle = SimVehicle(vehicle_link, firmware=args.firmware, log=False,
                                 home=None if logged is None else logged.home)
            vehicle.start()
            connect = f"udpout:127.0.0.1:{vehicle_link.local_address[1]}"
        server = serve_explorer(doc["files"]["run_log"], connect=connect, firmware=args.firmware, port=0,
                                cache_dir=args.cache_dir, baud=args.baud, signing=signing)
        if args.json:
            first = json.dumps({"ok": True, "command": args.command, **doc, "explore_url": server.url}, default=str)
        else:
            first = f"{summary}\nexplorer   {server.url}"
        return serve_until_stopped(server, first_line=first, browser=args.browser, quiet=args.quiet or args.json,
                                   what=str(doc["files"]["run_log"]))
    finally:
        if vehicle is not None:
            vehicle.stop()
        if vehicle_link is not None:
            vehicle_link.close()
