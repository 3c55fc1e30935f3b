"""``ground-station replay RUN.mcap``: a run log's summary, its mission (or another Pareto member's, with
``--select``) exported, planned vs flown (`ground_station.replay.replay_run`)."""

from __future__ import annotations

import argparse
from typing import Any

from ground_station.cli.options import epilog, finish
from missionplanner.cli import FIRMWARES, add_json_option, add_quiet_option, plain_help

__all__ = ["add_parser", "cmd_replay", "configure_parser"]

# The first line of ground_station.replay's docstring, spelled out so that building the parser does not
# import the replay library (numpy, pyproj, the MCAP reader); tests/test_import_cost.py checks it.
SUMMARY = "Replay a planning run from its MCAP log: summary, re-export, re-upload, planned vs flown."


def configure_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``replay`` options to a (sub)parser.

    Examples
    --------
    >>> args = configure_parser(argparse.ArgumentParser()).parse_args(["r.mcap", "--export", "m.plan"])
    >>> args.run, args.export, args.flight, args.select, args.func.__name__
    ('r.mcap', 'm.plan', None, None, 'cmd_replay')
    """
    parser.add_argument("run", metavar="RUN.mcap", help="run log written by ground-station run or missionplanner plan")
    parser.add_argument("--export", metavar="FILE", help="re-export the chosen mission (or, with --select, another "
                        "Pareto member's): .plan, .waypoints, .geojson or .kml")
    parser.add_argument("--select", metavar="knee|weights:NAME=W,...|index:K",
                        help="another Pareto member of the run (the rule of plan --select; weights:W1,W2,W3,W4 "
                             "too): shown, and with --export its mission built on the run's maps without "
                             "planning again")
    parser.add_argument("--firmware", choices=FIRMWARES,
                        help="with --select: the mission's firmware (default: the run's)")
    parser.add_argument("--cache-dir", metavar="DIR",
                        help="with --select: the map cache to look in first (default: the run's, then maps/cache)")
    parser.add_argument("--flight", metavar="FLIGHT.mcap", help="flight log to compare planned vs flown")
    parser.add_argument("--plot", metavar="FILE.png", help="with --flight: top view and altitude plot")
    add_json_option(parser)
    add_quiet_option(parser, "no progress output on stderr (replay has none; accepted like on every command)")
    parser.set_defaults(func=cmd_replay)
    return parser


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``replay`` on the ``ground-station`` subcommands."""
    return configure_parser(sub.add_parser(
        "replay", help="summarise a run log, re-export its mission, compare planned vs flown",
        description=plain_help(SUMMARY + " Re-upload a logged mission with `ground-station upload RUN.mcap "
                               "--connect URL`."), epilog=epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter))


def cmd_replay(args: argparse.Namespace) -> int:
    """``ground-station replay``: the text summary on stdout (or the ``--json`` object)."""
    from ground_station.replay import format_summary, replay_run, summarize_run
    from missionplanner.runlog import RunLogError

    try:
        result = replay_run(args.run, export=args.export, flight=args.flight, plot=args.plot, select=args.select,
                            firmware=args.firmware, cache_dir=args.cache_dir)
    except RunLogError as err:
        # what survived is still worth seeing (which run, which choice, how far it got); the error
        # and its exit code follow
        if err.recovered is not None and not args.json:
            print("PARTIAL — the log is damaged; what could be read:")
            print(format_summary(summarize_run(err.recovered)))
        raise
    if not args.json:
        print(format_summary(result.summary, result.comparison))
        for what, f in result.files.items():
            print(f"{what:<12} {f}")
    return finish(args, result.as_dict())
