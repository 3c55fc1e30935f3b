"""What every ``ground-station`` command shares: its exit codes, the connection, timing, signing and
output options, and how a command ends (`finish`)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from missionplanner.cli import add_json_option, add_quiet_option, add_set_option, set_settings
from missionplanner.errors import InputError
from missionplanner.settings import DEFAULT, Settings

__all__ = ["DEFAULT_CONNECT", "EXIT_CODES", "MISSION_TYPES", "SIGNING_ENV", "add_client_options", "add_output_options",
           "add_signing_option", "add_timing_options", "epilog", "finish", "settings_from_args", "signing_from_args"]

# The library's values, spelled out so that building the parser (--help, --version) needs no import of
# the MAVLink stack: pymavlink and the protocol client take ~0.5 s of CPU to import, and only the commands
# that talk MAVLink need them (issue 16). tests/test_import_cost.py checks them against
# ground_station.transfer's DEFAULT_CONNECT and TYPES.
DEFAULT_CONNECT = "udpin:127.0.0.1:14550"
MISSION_TYPES = ("mission", "fence", "rally")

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

SIGNING_ENV = "MAVLINK_SIGNING_KEY"


def epilog() -> str:
    """The ``exit codes:`` block of every ``--help``."""
    return "exit codes:\n" + "\n".join(f"  {k:>3}  {v}" for k, v in EXIT_CODES.items())


def add_output_options(p: argparse.ArgumentParser) -> None:
    """``--json`` and ``--quiet``."""
    add_json_option(p)
    add_quiet_option(p)


def add_timing_options(p: argparse.ArgumentParser) -> None:
    """The protocol's timeouts and retries, and ``--set``."""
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
    add_set_option(p)  # e.g. transfer_attempts, vehicle_capacity, vehicle_upload_timeout


def add_signing_option(p: argparse.ArgumentParser) -> None:
    """``--signing-key``, by default from ``$MAVLINK_SIGNING_KEY``."""
    p.add_argument("--signing-key", metavar="KEY", default=os.environ.get(SIGNING_ENV),
                   help="MAVLink 2 signing: 64 hex digits, or a passphrase (SHA-256, as MAVProxy's 'signing "
                        "setup'); we sign every frame and drop frames not signed with it (RADIO_STATUS "
                        f"excepted). Default ${SIGNING_ENV} (keeps the key out of the process list); unset: "
                        "unsigned")


def signing_from_args(args: argparse.Namespace) -> bytes | None:
    """The 32-byte key of ``--signing-key``, or None (unsigned)."""
    if not getattr(args, "signing_key", None):
        return None
    from ground_station.link import signing_key  # the MAVLink stack, only for a command that signs

    return signing_key(args.signing_key)


def add_client_options(p: argparse.ArgumentParser) -> None:
    """Where the vehicle is and who we are, then the timing and output options."""
    p.add_argument("--connect", "-c", default=DEFAULT_CONNECT, metavar="URL",
                   help="pymavlink connection string: udpin:HOST:PORT (listen), udpout:HOST:PORT, "
                        f"tcp:HOST:PORT, or a serial device (default {DEFAULT_CONNECT}, where SITL and "
                        "MAVProxy send; use udpin:0.0.0.0:14550 for a vehicle or radio bridge on another host, "
                        "which opens the port to the whole network)")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate (default 57600)")
    add_signing_option(p)
    p.add_argument("--target-system", type=int, metavar="ID", help="talk only to this system id")
    p.add_argument("--source-system", type=int, default=255, metavar="ID", help="our system id (default 255)")
    add_timing_options(p)
    add_output_options(p)


def settings_from_args(args: argparse.Namespace) -> Settings:
    """The defaults, then ``--set``, then the timing options given.

    Examples
    --------
    >>> p = argparse.ArgumentParser()
    >>> add_timing_options(p)
    >>> s = settings_from_args(p.parse_args(["--set", "item_timeout=0.9", "--retries", "2"]))
    >>> s.item_timeout, s.max_retries
    (0.9, 2)
    >>> settings_from_args(p.parse_args(["--deadline", "-1"]))
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: --deadline must be ≥ 0 (got -1.0)
    """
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


def finish(args: argparse.Namespace, doc: dict[str, Any], *, summary: str | None = None) -> int:
    """A command's last step: with ``--json`` its one object on stdout, otherwise ``summary`` (or
    ``COMMAND: ok``) on stderr; exit code 0."""
    if args.json:
        print(json.dumps({"ok": True, "command": args.command, **doc}, default=str))
    else:
        print(summary or f"{args.command}: ok", file=sys.stderr)
    return 0
