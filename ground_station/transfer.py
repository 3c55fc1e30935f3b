"""Missions to and from a vehicle in one call: `upload`, `download` and `verify`.

Each opens the connection (a pymavlink connection string, or a `Link` the caller already has), waits
for the vehicle's heartbeat, numbers the items for the firmware it reports (ArduPilot: home at seq 0),
runs the transfers of `ground_station.protocol.MissionClient` and closes what it opened. The
``ground-station upload`` and ``download`` commands are these functions on the command line.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ground_station.link import Link, open_link
from ground_station.protocol import MissionClient, TransferReport, item_problem
from missionplanner.errors import DataError, InputError
from missionplanner.mission.files import MISSION_SUFFIXES, read_mission_file, write_mission_file
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.progress import progress_bar
from missionplanner.runlog import mission_plan_from_log
from missionplanner.settings import DEFAULT, Settings

__all__ = ["DEFAULT_CONNECT", "TYPES", "DownloadResult", "ProgressBars", "UploadResult", "download", "mission_types",
           "open_client", "read_mission", "upload", "upload_summary", "verify"]

TYPES = {"mission": 0, "fence": 1, "rally": 2}
_NAMES = {v: k for k, v in TYPES.items()}
# As QGroundControl and MAVProxy: the ground station listens on UDP 14550, where SITL and MAVProxy send
# (``--out udp:127.0.0.1:14550``); loopback only. 0.0.0.0 is needed for a vehicle or radio bridge on
# another host, and exposes the port to the whole network.
DEFAULT_CONNECT = "udpin:127.0.0.1:14550"


def mission_types(kind: str) -> list[int]:
    """The mission_type numbers of ``"mission"``, ``"fence"``, ``"rally"`` or ``"all"``.

    Raises
    ------
    InputError
        Any other name.
    """
    if kind == "all":
        return list(TYPES.values())
    if kind not in TYPES:
        raise InputError(f"mission type {kind!r}: use mission, fence, rally or all")
    return [TYPES[kind]]


class ProgressBars:
    """Progress bars fed by the protocol's progress(done, total) callbacks: a new bar for each transfer;
    ``listener(desc, done, total)``, when given, hears every update too (the explorer's progress)."""

    def __init__(self, *, enabled: bool, listener: Callable[[str, int, int], None] | None = None) -> None:
        self.enabled = enabled
        self.listener = listener
        self.bar: Any = None

    def progress(self, desc: str) -> Callable[[int, int], None]:
        def update(done: int, total: int) -> None:
            if self.listener is not None:
                self.listener(desc, done, total)
            if not self.enabled:
                return
            if self.bar is None or self.bar.desc != desc or self.bar.total != total:
                self.close()
                self.bar = progress_bar(total=total, desc=desc, unit="item", leave=True)
            self.bar.n = done
            self.bar.refresh()
        return update

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@contextmanager
def open_client(connect: str | Link = DEFAULT_CONNECT, *, settings: Settings = DEFAULT,
                target_system: int | None = None, source_system: int = 255, baud: int = 57600,
                signing: bytes | None = None) -> Iterator[MissionClient]:
    """A `MissionClient` that has heard the vehicle's heartbeat, for a ``with`` block.

    Parameters
    ----------
    connect
        A pymavlink connection string (``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, a
        serial device), opened here and closed after the block; or an open `Link`, which stays open.
    settings
        The protocol's timings (``item_timeout``, ``heartbeat_timeout``, …).
    target_system
        Talk only to this system id; None = the first autopilot heard.
    source_system, baud, signing
        Our system id, the serial baud rate, the MAVLink 2 signing key (`ground_station.link.signing_key`)
        of a link opened here.

    Raises
    ------
    LinkError
        The connection cannot be opened.
    HeartbeatTimeout
        No vehicle was heard within ``settings.heartbeat_timeout``.
    """
    link = connect if isinstance(connect, Link) else open_link(connect, source_system=source_system, baud=baud,
                                                               signing=signing)
    try:
        client = MissionClient(link, settings=settings, target_system=target_system)
        client.wait_heartbeat()
        yield client
    finally:
        if link is not connect:
            link.close()


def read_mission(path: str | Path) -> MissionPlan:
    """The mission of a ``.plan`` or ``.waypoints`` file, or the chosen mission of a run log (``.mcap``).

    Raises
    ------
    InputError
        Another file type, or no such file.
    DataError
        A corrupt file.
    """
    path = Path(path)
    if path.suffix.lower() == ".mcap":  # re-upload the mission of a logged run (ground_station.replay)
        return mission_plan_from_log(path)
    if path.suffix.lower() not in (".plan", ".waypoints", ".txt"):
        raise InputError(f"{path}: upload takes a .plan or .waypoints file, or a run log .mcap")
    return read_mission_file(path)


def _check_positions(plan: MissionPlan, where: str, types: Sequence[int]) -> None:
    """A plan whose position-bearing item has no valid position (null, NaN, out of range) is corrupt
    (exit 3): it would upload, verify, and send the vehicle to latitude 0."""
    for t in types:
        for it in plan.items(t):
            problem = item_problem(it)
            if problem is not None:
                raise DataError(f"{where}: {_NAMES[t]} item {it.seq + 1} (command {it.command}): {problem}")


def _plan_and_types(mission: MissionPlan | str | Path, mission_type: str, what: str
                    ) -> tuple[MissionPlan, list[int], str | None]:
    """The plan, the types it holds of ``mission_type``, and its file name; checked before any link opens."""
    types = mission_types(mission_type)
    file = None if isinstance(mission, MissionPlan) else str(mission)
    plan = mission if isinstance(mission, MissionPlan) else read_mission(mission)
    where = file or "the plan"
    if not any(plan.items(t) for t in types):
        raise InputError(f"{where}: no {mission_type} items to {what}"
                         + (" (to delete a mission use `ground-station clear`)" if what == "upload" else ""))
    _check_positions(plan, where, types)
    return plan, [t for t in types if plan.items(t)], file


def upload_summary(reports: dict[int, TransferReport], firmware: str, *, verified: bool) -> str:
    """One line: counts per type, firmware, time and retries.

    Examples
    --------
    >>> reports = {0: TransferReport(operation="upload", mission_type=0, count=13, seconds=2.1, resends=3),
    ...            2: TransferReport(operation="upload", mission_type=2, count=1, seconds=0.04)}
    >>> upload_summary(reports, "ardupilot", verified=True)
    'uploaded mission 13, rally 1 to ardupilot in 2.1 s, 3 retries, verified'
    """
    parts = ", ".join(f"{_NAMES[t]} {r.count}" for t, r in reports.items())
    seconds = sum(r.seconds for r in reports.values())
    retries = sum(r.resends + r.attempts - 1 for r in reports.values())
    unknown = sum(r.unknown_outcomes for r in reports.values())
    extra = f", {unknown} final ACK(s) lost and settled by download" if unknown else ""
    return (f"uploaded {parts} to {firmware} in {seconds:.1f} s, {retries} retr{'y' if retries == 1 else 'ies'}"
            f"{extra}{', verified' if verified else ''}")


@dataclass(frozen=True)
class UploadResult:
    """What `upload` did.

    Attributes
    ----------
    file
        The file uploaded from, or None for a `MissionPlan`.
    vehicle
        Its heartbeat: ``system``, ``component``, ``autopilot``, ``vehicle_type``, ``firmware``.
    transfers
        Per mission_type (0 mission, 1 fence, 2 rally), how its transfer went.
    verified, started
        Whether the upload was read back and matched, and whether the mission was started.
    summary
        One line, as `upload_summary`.
    """

    file: str | None
    vehicle: dict[str, Any]
    transfers: dict[int, TransferReport]
    verified: bool
    started: bool
    summary: str

    def as_dict(self) -> dict[str, Any]:
        """Plain values, as ``ground-station upload --json`` prints them."""
        return {"file": self.file, "vehicle": self.vehicle, "verified": self.verified, "started": self.started,
                "transfers": [r.as_dict() for r in self.transfers.values()], "summary": self.summary}


def upload(mission: MissionPlan | str | Path, *, connect: str | Link = DEFAULT_CONNECT,
           mission_type: str = "all", verify: bool = False, start: bool = False, settings: Settings = DEFAULT,
           target_system: int | None = None, source_system: int = 255, baud: int = 57600,
           signing: bytes | None = None, progress: bool = False,
           on_progress: Callable[[str, int, int], None] | None = None) -> UploadResult:
    """Upload a mission (and its fence and rally points) to a vehicle.

    Parameters
    ----------
    mission
        A `MissionPlan`, a ``.plan`` or ``.waypoints`` file, or a run log (``.mcap``, its chosen mission).
    connect
        Where the vehicle is: a pymavlink connection string (default ``udpin:127.0.0.1:14550``, where
        SITL and MAVProxy send) or an open `Link` (left open); see `open_client`.
    mission_type
        ``"mission"``, ``"fence"``, ``"rally"`` or ``"all"`` (default: every part the plan holds, as
        QGroundControl does).
    verify
        Download each part again and compare it with what was sent, as the vehicle's firmware keeps it.
    start
        Send MAV_CMD_MISSION_START after the upload.
    settings
        The protocol's timings and retries.
    target_system, source_system, baud, signing
        As `open_client`.
    progress
        Show a progress bar per transfer on stderr.
    on_progress
        Called with (``"upload mission"``/``"verify mission"``/…, items done, items in all) as each
        transfer goes on, from the calling thread.

    Returns
    -------
    UploadResult
        The vehicle, the transfer reports and a one-line summary.

    Raises
    ------
    InputError
        An unknown file type or ``mission_type``, or nothing of that type in the plan.
    DataError
        A corrupt file, or an item whose position is missing or out of range (nothing is sent).
    ProtocolError
        No heartbeat (`HeartbeatTimeout`), a stalled transfer (`TransferTimeout`), a rejection
        (`MissionRejected`), a read-back that differs (`VerifyError`), a refused start.

    Examples
    --------
    A take-off, a waypoint and a landing to a simulated ArduPilot, in-process on a virtual clock
    (a connection string such as ``udpout:127.0.0.1:14551`` works the same way). ArduPilot keeps home at
    seq 0, so four items go over the wire:

    >>> from ground_station.link import VirtualClock, memory_pair
    >>> from ground_station.vehicle import SimVehicle
    >>> plan = MissionPlan(mission=[MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 60.1701, 24.9402, 60)),
    ...                             MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 60.1718, 24.9438, 60)),
    ...                             MissionItem(seq=2, command=21, params=(0, 0, 0, 0, 60.1718, 24.9438, 0))])
    >>> gcs_end, vehicle_end = memory_pair(clock=VirtualClock())
    >>> with SimVehicle(vehicle_end, firmware="ardupilot", log=False) as vehicle:
    ...     result = upload(plan, connect=gcs_end, verify=True)
    >>> result.vehicle["firmware"], result.verified, [(r.mission_type, r.count) for r in result.transfers.values()]
    ('ardupilot', True, [(0, 4)])
    >>> [(i.seq, i.command) for i in vehicle.stored()]
    [(0, 16), (1, 22), (2, 16), (3, 21)]
    >>> upload(plan, connect=gcs_end, mission_type="fence")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: the plan: no fence items to upload (to delete a mission use `ground-station clear`)
    """
    plan, types, file = _plan_and_types(mission, mission_type, "upload")
    bars = ProgressBars(enabled=progress, listener=on_progress)
    try:
        with open_client(connect, settings=settings, target_system=target_system, source_system=source_system,
                         baud=baud, signing=signing) as client:
            reports: dict[int, TransferReport] = {}
            for t in types:
                reports[t] = client.upload_plan(plan, mission_types=(t,),
                                                progress=bars.progress(f"upload {_NAMES[t]}"))[t]
                if verify:
                    wire = dataclasses.replace(plan, firmware=client.firmware).wire_items(t)
                    client.verify(wire, mission_type=t, progress=bars.progress(f"verify {_NAMES[t]}"))
            if start:
                client.start_mission()
            assert client.vehicle is not None  # open_client has heard its heartbeat
            vehicle = client.vehicle.as_dict()
    finally:
        bars.close()
    return UploadResult(file=file, vehicle=vehicle, transfers=reports, verified=verify, started=start,
                        summary=upload_summary(reports, vehicle["firmware"], verified=verify))


def verify(mission: MissionPlan | str | Path, *, connect: str | Link = DEFAULT_CONNECT,
           mission_type: str = "all", settings: Settings = DEFAULT, target_system: int | None = None,
           source_system: int = 255, baud: int = 57600, signing: bytes | None = None,
           progress: bool = False) -> dict[int, list[MissionItem]]:
    """Check that a vehicle holds a mission: download each part and compare it with the plan, as the
    vehicle's firmware keeps it (`ground_station.protocol.compare_items`).

    Parameters are those of `upload`.

    Returns
    -------
    dict
        Per mission_type, the wire items the vehicle holds.

    Raises
    ------
    VerifyError
        The vehicle holds something else; its ``differences`` list every one.

    Examples
    --------
    A simulated PX4 holds the plan after an upload, not one with another landing point:

    >>> from ground_station.link import VirtualClock, memory_pair
    >>> from ground_station.vehicle import SimVehicle
    >>> plan = MissionPlan(mission=[MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 60.1701, 24.9402, 60)),
    ...                             MissionItem(seq=1, command=21, params=(0, 0, 0, 0, 60.1718, 24.9438, 0))])
    >>> gcs_end, vehicle_end = memory_pair(clock=VirtualClock())
    >>> with SimVehicle(vehicle_end, firmware="px4", log=False) as vehicle:
    ...     _ = upload(plan, connect=gcs_end)
    ...     held = verify(plan, connect=gcs_end)
    ...     plan.mission[1] = MissionItem(seq=1, command=21, params=(0, 0, 0, 0, 60.1720, 24.9438, 0))
    ...     verify(plan, connect=gcs_end)
    Traceback (most recent call last):
        ...
    ground_station.protocol.errors.VerifyError: mission on the vehicle differs from the upload: ...
    >>> [len(items) for items in held.values()]
    [2]
    """
    plan, types, _ = _plan_and_types(mission, mission_type, "verify")
    bars = ProgressBars(enabled=progress)
    held: dict[int, list[MissionItem]] = {}
    try:
        with open_client(connect, settings=settings, target_system=target_system, source_system=source_system,
                         baud=baud, signing=signing) as client:
            for t in types:
                wire = dataclasses.replace(plan, firmware=client.firmware).wire_items(t)
                held[t] = client.verify(wire, mission_type=t, progress=bars.progress(f"verify {_NAMES[t]}"))
    finally:
        bars.close()
    return held


@dataclass(frozen=True)
class DownloadResult:
    """What `download` read, and where it wrote it.

    Attributes
    ----------
    plan
        Mission, fence and rally points as a canonical `MissionPlan` (home from the vehicle).
    vehicle
        Its heartbeat, as `UploadResult.vehicle`.
    file
        The file written, or None.
    """

    plan: MissionPlan
    vehicle: dict[str, Any]
    file: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """Plain values, as ``ground-station download --json`` prints them."""
        return {"file": self.file, "vehicle": self.vehicle, "mission": len(self.plan.mission),
                "fence": len(self.plan.fence), "rally": len(self.plan.rally), "home": self.plan.home}


def download(output: str | Path | None = None, *, connect: str | Link = DEFAULT_CONNECT,
             mission_type: str | None = None, settings: Settings = DEFAULT, target_system: int | None = None,
             source_system: int = 255, baud: int = 57600, signing: bytes | None = None,
             progress: bool = False) -> DownloadResult:
    """Download a vehicle's mission, fence and rally points, and write them to a file.

    Parameters
    ----------
    output
        A ``.plan``, ``.waypoints`` or ``.geojson`` file to write (atomically); None = write nothing.
    mission_type
        ``"mission"``, ``"fence"``, ``"rally"`` or ``"all"``; default all, but only the mission for a
        ``.waypoints`` file, which holds nothing else.
    connect, settings, target_system, source_system, baud, signing, progress
        As `upload`.

    Returns
    -------
    DownloadResult
        The plan, the vehicle and the file written.

    Raises
    ------
    InputError
        An unknown file type, a folder that does not exist, an unknown ``mission_type``.
    ProtocolError
        As `upload`.

    Examples
    --------
    >>> from ground_station.link import VirtualClock, memory_pair
    >>> from ground_station.vehicle import SimVehicle
    >>> plan = MissionPlan(mission=[MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 60.1701, 24.9402, 60)),
    ...                             MissionItem(seq=1, command=21, params=(0, 0, 0, 0, 60.1718, 24.9438, 0))])
    >>> gcs_end, vehicle_end = memory_pair(clock=VirtualClock())
    >>> with SimVehicle(vehicle_end, firmware="ardupilot", home=(60.17, 24.94, 5.0), log=False):
    ...     _ = upload(plan, connect=gcs_end)
    ...     got = download(connect=gcs_end)
    >>> [i.command for i in got.plan.mission], got.plan.home, got.as_dict()["rally"]
    ([22, 21], (60.17, 24.94, 5.0), 0)
    """
    out = None if output is None else Path(output)
    if out is not None:
        if out.suffix.lower() not in MISSION_SUFFIXES:
            raise InputError(f"{out}: unknown mission file type; use one of {', '.join(MISSION_SUFFIXES)}")
        if not out.parent.is_dir():
            raise InputError(f"{out}: folder {out.parent} does not exist")
    if mission_type is None:
        mission_type = "mission" if out is not None and out.suffix.lower() not in (".plan", ".geojson") else "all"
    types = mission_types(mission_type)
    bars = ProgressBars(enabled=progress)
    try:
        with open_client(connect, settings=settings, target_system=target_system, source_system=source_system,
                         baud=baud, signing=signing) as client:
            plan = client.download_plan(mission_types=types, progress=bars.progress(f"download {mission_type}"))
            assert client.vehicle is not None  # open_client has heard its heartbeat
            vehicle = client.vehicle.as_dict()
    finally:
        bars.close()
    if out is not None:
        write_mission_file(plan, out)
    return DownloadResult(plan=plan, vehicle=vehicle, file=None if out is None else str(out))

