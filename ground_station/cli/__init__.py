"""``ground-station``: upload, download, clear and set the current item of missions over MAVLink, run a
simulated vehicle, run the main job end to end (``run``: plan → mission → upload → fly → MCAP logs),
replay its logs (``replay``) and choose among a run's Pareto paths in the browser (``explore``).

Every subcommand has ``--help``, a progress bar on stderr (``--quiet`` hides it; ``--no-progress`` is its
deprecated old name), ``--json`` (one JSON object on stdout, also on failure) and the exit codes below, so
scripts can tell failures apart.
"""

# One module per command group: `ground_station.cli.mission` (upload, download, clear, set-current),
# `.vehicle`, `.run` and `.replay`, on the shared options of `.options`. Each handler takes the parsed
# arguments, calls the library (`ground_station.transfer`, `.job`, `.replay`), writes its output and
# returns the exit code; `main` turns errors into exit codes. (The docstring above is the --help text.)

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from ground_station.cli import explore, mission, replay, run, vehicle
from ground_station.cli.options import (
    DEFAULT_CONNECT,
    EXIT_CODES,
    epilog,
    settings_from_args,
    signing_from_args,
)
from ground_station.cli.vehicle import DEFAULT_LISTEN
from missionplanner import __version__
from missionplanner.cli import (
    Parser,
    UsageExit,
    console_exit,
    error_object,
    plain_help,
    report_interrupt,
    sigterm_as_interrupt,
    stdout_gone,
)
from missionplanner.errors import MissionPlannerError

__all__ = ["DEFAULT_CONNECT", "DEFAULT_LISTEN", "EXIT_CODES", "build_parser", "console_main", "main",
           "settings_from_args", "signing_from_args"]


def build_parser() -> argparse.ArgumentParser:
    """The ``ground-station`` parser: one subparser per command, each with its handler as ``func``."""
    parser = Parser(prog="ground-station", description=plain_help(__doc__ or ""),
                    epilog=epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    mission.add_parsers(sub)
    vehicle.add_parser(sub)
    run.add_parser(sub)
    replay.add_parser(sub)
    explore.add_parser(sub)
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
            return int(args.func(args))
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


def console_main() -> NoReturn:
    """The ``ground-station`` console script: `main` with `missionplanner.cli.console_exit`."""
    console_exit(main)
