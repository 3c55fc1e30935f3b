"""Errors of the mission protocol, each with its own exit code (`ground_station.cli.EXIT_CODES`).

A rejection names the vehicle's MAV_MISSION_RESULT and what to do about it (`MissionRejected`).
"""

from __future__ import annotations

from ground_station.link import mavlink
from ground_station.protocol.codec import MISSION_TYPE_NAMES
from missionplanner.errors import MissionPlannerError

__all__ = [
    "CommandRejected",
    "HeartbeatTimeout",
    "MissionRejected",
    "ProtocolError",
    "TransferTimeout",
    "VerifyError",
    "result_name",
]

# What to do about each final MAV_MISSION_RESULT, after the spec's own description.
_RESULT_HINTS = {
    1: "the vehicle is not accepting mission commands now; check its state and retry",
    2: "use a frame the vehicle supports (3 relative, 0 AMSL, 10 terrain)",
    3: "remove or replace the command the vehicle does not support",
    4: "the mission is longer than the vehicle can store; shorten it",
    5: "check the item's parameters",
    10: "latitude out of range or invalid for this command",
    11: "longitude out of range or invalid for this command",
    12: "altitude invalid for this command",
    13: "the vehicle stopped after an out-of-sequence item; retry the upload",
    14: "the vehicle refuses mission commands from this ground station now (busy with another"
        " partner, or flying); retry later",
    15: "the vehicle cancelled the transfer (it stalled); retry on a better link",
}


def result_name(code: int) -> str:
    """``MAV_MISSION_…`` name of a MAV_MISSION_RESULT code.

    Examples
    --------
    >>> result_name(13), result_name(99)
    ('MAV_MISSION_INVALID_SEQUENCE', 'MAV_MISSION_RESULT(99)')
    """
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(int(code))
    return entry.name if entry is not None and code != 16 else f"MAV_MISSION_RESULT({code})"


def _result_text(code: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(int(code))
    text = entry.description.rstrip(".") if entry is not None and code != 16 else "unknown result"
    hint = _RESULT_HINTS.get(int(code))
    if hint is None and 6 <= int(code) <= 9:
        hint = f"param{int(code) - 5} of an item is invalid for its command"
    return f"{text}; {hint}" if hint else text


class ProtocolError(MissionPlannerError):
    """A MAVLink exchange with the vehicle failed."""

    exit_code = 9


class HeartbeatTimeout(ProtocolError):
    """No vehicle heartbeat arrived: wrong connection string, vehicle off, or wrong target system."""

    exit_code = 11


class TransferTimeout(ProtocolError):
    """The vehicle stopped answering during a transfer (or the overall deadline passed)."""

    exit_code = 12


class MissionRejected(ProtocolError):
    """The vehicle ended a transfer with a MAV_MISSION_RESULT error code.

    Attributes
    ----------
    result
        The MAV_MISSION_RESULT code; ``result_name`` its enum name.
    mission_type
        0 mission, 1 fence, 2 rally.
    seq
        The last item sent or requested before the NACK, or None.
    """

    exit_code = 13

    def __init__(self, result: int, *, mission_type: int, operation: str, seq: int | None = None) -> None:
        self.result = int(result)
        self.result_name = result_name(result)
        self.mission_type = int(mission_type)
        self.seq = seq
        where = f" at item {seq}" if seq is not None else ""
        super().__init__(
            f"vehicle rejected the {MISSION_TYPE_NAMES.get(mission_type, mission_type)} {operation}{where}: "
            f"{self.result_name} ({self.result}) — {_result_text(self.result)}")


class VerifyError(ProtocolError):
    """The mission read back from the vehicle differs from the one uploaded."""

    exit_code = 14

    def __init__(self, differences: list[str], *, mission_type: int) -> None:
        self.differences = differences
        self.mission_type = int(mission_type)
        shown = "; ".join(differences[:5]) + (f"; … {len(differences) - 5} more" if len(differences) > 5 else "")
        super().__init__(
            f"{MISSION_TYPE_NAMES.get(mission_type, mission_type)} on the vehicle differs from the "
            f"upload: {shown}")


class CommandRejected(ProtocolError):
    """The vehicle refused a command (set current, mission start)."""

    exit_code = 15

