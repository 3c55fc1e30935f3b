"""``ground-station explore RUN.mcap``: choose a path of a logged run by looking at it, in the browser.

Serves the Pareto explorer (`ground_station.explore`) on this machine and opens it in the browser.
The first line on stdout is the page's address with the session's token (with --json: one JSON
object with "url"); the command runs until Ctrl-C. The page shows the city in 3-D with every Pareto
path, the parallel coordinates of the four objectives, preference weights and the selected path's
mission, and exports it (.plan, .waypoints, .geojson, .kml) or uploads it with verify to the vehicle
of --connect.

It listens on 127.0.0.1 only. Another --host needs --allow-remote: whoever can reach the port and
has the URL can upload missions to the vehicle.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import webbrowser
from pathlib import Path
from typing import Any

from ground_station.cli.options import add_output_options, add_signing_option, epilog, signing_from_args
from missionplanner.cli import FIRMWARES, plain_help

__all__ = ["add_parser", "cmd_explore", "serve_until_stopped", "start_explorer"]

DEFAULT_PORT = 8050


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``explore`` on the ``ground-station`` subcommands.

    Examples
    --------
    >>> parser = argparse.ArgumentParser()
    >>> _ = add_parser(parser.add_subparsers(dest="command"))
    >>> args = parser.parse_args(["explore", "run.mcap", "--port", "0", "--no-browser"])
    >>> args.func.__name__, args.host, args.port, args.browser, args.connect
    ('cmd_explore', '127.0.0.1', 0, False, None)
    """
    p: argparse.ArgumentParser = sub.add_parser(
        "explore", help="choose a path of a logged run in the browser, export or upload it",
        description=plain_help(__doc__ or ""), epilog=epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_log", type=Path, metavar="RUN.mcap",
                   help="run log of missionplanner plan, ground-station run or the batch runner")
    p.add_argument("--connect", "-c", metavar="URL",
                   help="the vehicle for uploads (udpin:/udpout:/tcp:/serial); default none: uploads are off")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate of --connect (default 57600)")
    add_signing_option(p)
    p.add_argument("--firmware", choices=FIRMWARES,
                   help="mission dialect of the missions built for other paths (default: the run's)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="port to listen on, 0 = any free port "
                                                                  "(default %(default)s)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default %(default)s, this machine)")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow a --host other than loopback (anyone with the URL can upload to the vehicle)")
    p.add_argument("--no-browser", dest="browser", action="store_false", help="do not open a browser")
    p.add_argument("--cache-dir", type=Path, help="map cache to look in first for the run's maps")
    add_output_options(p)
    p.set_defaults(func=cmd_explore)
    return p


def start_explorer(args: argparse.Namespace) -> Any:
    """The started `ExplorerServer` of parsed ``explore`` arguments (checks first, then the run log)."""
    from ground_station.explore.app import serve_explorer
    from ground_station.explore.security import check_bind
    from missionplanner.errors import InputError

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port {args.port}: use 0..65535 (0 = any free port)")
    warning = check_bind(args.host, allow_remote=args.allow_remote)
    if warning:
        print(warning, file=sys.stderr)
    return serve_explorer(args.run_log, connect=args.connect, firmware=args.firmware, host=args.host,
                          port=args.port, allow_remote=args.allow_remote, cache_dir=args.cache_dir, baud=args.baud,
                          signing=signing_from_args(args))


def _open_browser(url: str, *, quiet: bool) -> None:
    """Open the page in a graphical browser. Without a display (a Linux server, SSH) webbrowser would
    start a text browser in this terminal, so the URL is left to the user there."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        if not quiet:
            print("no display: open the URL above in a browser (or use --no-browser)", file=sys.stderr)
        return
    if not webbrowser.open(url) and not quiet:
        print("could not start a browser: open the URL above yourself", file=sys.stderr)


def serve_until_stopped(server: Any, *, first_line: str, browser: bool, quiet: bool, what: str) -> int:
    """Print ``first_line`` (the URL, or the --json object) on stdout, open the browser, and serve until
    Ctrl-C (or SIGTERM); the server is stopped on the way out. Returns exit code 0."""
    try:
        print(first_line, flush=True)
        if not quiet:
            print(f"explorer of {what} at {server.url} (Ctrl-C stops it)", file=sys.stderr)
        if browser:
            _open_browser(server.url, quiet=quiet)
        server.wait()
    except KeyboardInterrupt:
        if not quiet:
            print("explorer stopped", file=sys.stderr)
    finally:
        server.stop()
    return 0


def cmd_explore(args: argparse.Namespace) -> int:
    """``ground-station explore RUN.mcap``: serve the explorer until Ctrl-C; the URL first on stdout."""
    server = start_explorer(args)
    first = server.url
    if args.json:
        first = json.dumps({"ok": True, "command": "explore", "url": server.url, "port": server.port,
                            "run_log": str(args.run_log)})
    return serve_until_stopped(server, first_line=first, browser=args.browser, quiet=args.quiet,
                               what=str(args.run_log))
