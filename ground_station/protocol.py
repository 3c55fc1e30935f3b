"""The MAVLink Mission Protocol micro-service, ground-station side: upload, download, clear, set current.

The client follows https://mavlink.io/en/services/mission.html for mission, fence and rally
(``mission_type`` 0, 1, 2; MAVLink 2 only):

* **upload**: MISSION_COUNT → the vehicle requests every item (MISSION_REQUEST_INT, or the deprecated
  MISSION_REQUEST; both are answered with MISSION_ITEM_INT, in whatever order and as often as asked)
  → MISSION_ACK. COUNT is re-sent while no request comes; once the last item has been served the
  last item is re-sent while the ACK does not come (vehicles re-acknowledge a duplicate last item).
  Only the ACK of our mission_type counts; INVALID_SEQUENCE is not final while the vehicle goes on
  requesting (ArduPilot sends it for every stray duplicate item); every other error code ends the
  transfer with `MissionRejected`. A transfer fails with `TransferTimeout` after ``max_retries``
  silent ``item_timeout`` periods, after ``transfer_timeout`` of silence, or at the overall
  ``transfer_deadline``, because vehicles may drop a transfer without any ACK. A stalled attempt is
  cancelled (MISSION_ACK OPERATION_CANCELLED to the vehicle) and restarted up to
  ``transfer_attempts`` times — safe, since a vehicle commits only complete uploads.
* **download**: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT per item (re-sent on
  timeout) → our MISSION_ACK.
* **clear**: MISSION_CLEAR_ALL → MISSION_ACK (never an upload of count 0).
* **set current**: MISSION_SET_CURRENT → MISSION_CURRENT with the new seq.
* **verify**: download and compare, allowing only the frame equivalences 0≡5, 3≡6, 10≡11, the 1e7
  integer encoding of latitude/longitude, float32 rounding of the other params and ArduPilot's home
  at seq 0.

Messages from other systems or addressed to another target are ignored.

>>> from ground_station.link import memory_pair
>>> from ground_station.vehicle import SimVehicle
>>> from missionplanner.mission.items import MissionItem
>>> gcs_end, vehicle_end = memory_pair()
>>> with SimVehicle(vehicle_end, firmware="px4"):
...     client = MissionClient(gcs_end)
...     info = client.wait_heartbeat()
...     items = [MissionItem(seq=k, command=16, params=(0, 0, 0, 0, 60.17 + k * 1e-4, 24.94, 50))
...              for k in range(3)]
...     report = client.upload(items)
...     [round(it.lat, 7) for it in client.download()]
[60.17, 60.1701, 60.1702]
"""

from __future__ import annotations

import dataclasses
import functools
import math
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

from ground_station.link import Link, mavlink
from missionplanner.errors import InputError, MissionPlannerError
from missionplanner.mission.items import MISSION_TYPE, MissionItem, MissionPlan
from missionplanner.settings import DEFAULT, Settings

__all__ = [
    "CommandRejected",
    "HeartbeatTimeout",
    "MissionClient",
    "MissionRejected",
    "ProtocolError",
    "TransferReport",
    "TransferTimeout",
    "VehicleInfo",
    "VerifyError",
    "compare_items",
    "decode_item",
    "encode_item",
    "firmware_of",
    "plan_from_wire",
    "result_name",
]

#: progress(done, total), called as items move.
Progress = Callable[[int, int], None]

MISSION_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally", 255: "all"}
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
# Local frames carry x/y in metres × 1e4 in the _INT messages.
LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 20, 21, 22, 23, 24})
#: The only frame substitutions a vehicle may make (the _INT variant of a float frame, and back).
FRAME_CLASS = {0: 0, 5: 0, 3: 3, 6: 3, 10: 10, 11: 10}
REQUEST_TYPES = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST"})
ITEM_TYPES = frozenset({"MISSION_ITEM_INT", "MISSION_ITEM"})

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
    """``MAV_MISSION_…`` name of a MAV_MISSION_RESULT code."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(int(code))
    return entry.name if entry is not None and code != 16 else f"MAV_MISSION_RESULT({code})"


def _result_text(code: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(int(code))
    text = entry.description.rstrip(".") if entry is not None and code != 16 else "unknown result"
    hint = _RESULT_HINTS.get(int(code))
    if hint is None and 6 <= int(code) <= 9:
        hint = f"param{int(code) - 5} of an item is invalid for its command"
    return f"{text}; {hint}" if hint else text


# --- errors -----------------------------------------------------------------------------------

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


def explain_signing(exc: ProtocolError, link: Link) -> None:
    """Add what ``link`` saw of a MAVLink 2 signing mismatch (wrong key, one end unsigned) to ``exc``,
    the likeliest cause of a vehicle that is heard but never answers, or is never heard."""
    problem = link.signing_problem()
    if problem and exc.args and problem not in str(exc.args[0]):
        exc.args = (f"{exc.args[0]}; {problem}", *exc.args[1:])


_Op = TypeVar("_Op", bound=Callable[..., Any])


def _signing_explained(op: _Op) -> _Op:
    """A `MissionClient` operation whose heartbeat and transfer timeouts name a signing mismatch."""
    @functools.wraps(op)
    def wrapper(self: MissionClient, *args: Any, **kwargs: Any) -> Any:
        try:
            return op(self, *args, **kwargs)
        except (HeartbeatTimeout, TransferTimeout) as exc:
            explain_signing(exc, self.link)
            raise
    return wrapper  # type: ignore[return-value]


# --- vehicle identity --------------------------------------------------------------------------

@dataclass(frozen=True)
class VehicleInfo:
    """What the vehicle's heartbeat tells: its MAVLink address and autopilot."""

    system: int
    component: int
    autopilot: int
    vehicle_type: int

    @property
    def firmware(self) -> str:
        """``"ardupilot"`` or ``"px4"`` (every non-ArduPilot autopilot follows the spec's numbering)."""
        return firmware_of(self.autopilot)

    def as_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "firmware": self.firmware}


def firmware_of(autopilot: int) -> str:
    """Mission numbering convention of a MAV_AUTOPILOT value."""
    return "ardupilot" if int(autopilot) == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else "px4"


@dataclass
class TransferReport:
    """How one transfer went."""

    operation: str
    mission_type: int
    count: int
    seconds: float = 0.0
    requests: int = 0
    duplicate_requests: int = 0
    resends: int = 0
    invalid_sequence_nacks: int = 0
    ignored: int = 0
    attempts: int = 1

    def as_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "mission_type_name": MISSION_TYPE_NAMES[self.mission_type]}


# --- item encoding ------------------------------------------------------------------------------

def _xy_scale(frame: int) -> float:
    if frame in GLOBAL_FRAMES:
        return 1e7
    if frame in LOCAL_FRAMES:
        return 1e4
    return 1.0  # MAV_FRAME_MISSION: params 5/6 travel as plain integers


def _to_int32(value: float, scale: float) -> int:
    if math.isnan(value):
        return 0
    v = int(round(value * scale))
    if not -(2**31) <= v < 2**31:
        raise InputError(f"value {value} does not fit MISSION_ITEM_INT's int32 x/y (× {scale:g})")
    return v


def encode_item(link: Link, item: MissionItem, *, target_system: int, target_component: int) -> Any:
    """A MISSION_ITEM_INT message for ``item``."""
    scale = _xy_scale(int(item.frame))
    p = item.params
    return link.mav.mission_item_int_encode(
        target_system, target_component, int(item.seq), int(item.frame), int(item.command),
        int(item.current), int(item.autocontinue), p[0], p[1], p[2], p[3],
        _to_int32(p[4], scale), _to_int32(p[5], scale), p[6], int(item.mission_type))


def decode_item(msg: Any) -> MissionItem:
    """A `MissionItem` from MISSION_ITEM_INT (x/y scaled back to degrees) or MISSION_ITEM."""
    if msg.get_type() == "MISSION_ITEM_INT":
        scale = _xy_scale(int(msg.frame))
        x, y = msg.x / scale, msg.y / scale
    else:
        x, y = msg.x, msg.y
    return MissionItem(seq=int(msg.seq), command=int(msg.command),
                       params=(msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z),
                       frame=int(msg.frame), current=int(msg.current), autocontinue=int(msg.autocontinue),
                       mission_type=int(getattr(msg, "mission_type", 0)))


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def _same_float(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return _f32(a) == _f32(b)


def compare_items(expected: Sequence[MissionItem], actual: Sequence[MissionItem], *,
                  skip_home: bool = False) -> list[str]:
    """Differences between uploaded and downloaded wire items, allowing only the legitimate ones.

    Allowed: frames 0≡5, 3≡6, 10≡11; latitude/longitude equal after the int32 encoding of the frame;
    params 1–4 and z equal in float32 (NaN equals NaN); the ``current`` flag; and, with
    ``skip_home`` (ArduPilot missions), anything at seq 0, which the vehicle overwrites with home.

    Returns
    -------
    list of str
        One line per difference; empty when the vehicle holds what was uploaded.
    """
    diffs: list[str] = []
    if len(expected) != len(actual):
        diffs.append(f"{len(actual)} items on the vehicle, {len(expected)} uploaded")
    for exp, act in zip(expected, actual, strict=False):
        if skip_home and exp.seq == 0:
            continue
        where = f"item {exp.seq}"
        if act.seq != exp.seq:
            diffs.append(f"{where}: came back as seq {act.seq}")
        if act.command != exp.command:
            diffs.append(f"{where}: command {act.command} ≠ {exp.command}")
        if FRAME_CLASS.get(act.frame, act.frame) != FRAME_CLASS.get(exp.frame, exp.frame):
            diffs.append(f"{where}: frame {act.frame} ≠ {exp.frame}")
        if act.mission_type != exp.mission_type:
            diffs.append(f"{where}: mission_type {act.mission_type} ≠ {exp.mission_type}")
        if act.autocontinue != exp.autocontinue:
            diffs.append(f"{where}: autocontinue {act.autocontinue} ≠ {exp.autocontinue}")
        for k in (0, 1, 2, 3, 6):
            if not _same_float(exp.params[k], act.params[k]):
                diffs.append(f"{where}: param{k + 1} {act.params[k]!r} ≠ {exp.params[k]!r}")
        scale = _xy_scale(int(exp.frame))
        for k, name in ((4, "x"), (5, "y")):
            if _to_int32(exp.params[k], scale) != _to_int32(act.params[k], scale):
                diffs.append(f"{where}: {name} {act.params[k]!r} ≠ {exp.params[k]!r}")
    return diffs


def plan_from_wire(items: dict[int, list[MissionItem]], *, firmware: str) -> MissionPlan:
    """A canonical `MissionPlan` from downloaded wire items per mission_type (the inverse of
    `MissionPlan.wire_items`): ArduPilot's seq 0 becomes ``plan.home``."""
    mission = list(items.get(MISSION_TYPE.MISSION, []))
    home = None
    if firmware == "ardupilot" and mission:
        h = mission.pop(0)
        home = (h.lat, h.lon, h.alt)
    return MissionPlan(
        mission=[it.with_seq(k) for k, it in enumerate(mission)],
        fence=[it.with_seq(k) for k, it in enumerate(items.get(MISSION_TYPE.FENCE, []))],
        rally=[it.with_seq(k) for k, it in enumerate(items.get(MISSION_TYPE.RALLY, []))],
        home=home, firmware=firmware)


# --- the client -----------------------------------------------------------------------------------

#: what a reply handler returns to keep waiting (``None`` can be an answer)
_WAIT = object()


@dataclass
class _Stats:
    ignored: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


class MissionClient:
    """Ground-station side of the mission protocol over one `Link`.

    Parameters
    ----------
    link
        The link to the vehicle; this client's MAVLink identity is the link's.
    settings
        ``item_timeout``, ``transfer_timeout``, ``max_retries``, ``heartbeat_timeout`` and
        ``transfer_deadline`` are used.
    target_system, target_component
        Talk only to this vehicle; None = the first autopilot heard.
    """

    def __init__(self, link: Link, *, settings: Settings = DEFAULT, target_system: int | None = None,
                 target_component: int | None = None) -> None:
        self.link = link
        self.settings = settings
        self.target_system = target_system
        self.target_component = target_component
        self.vehicle: VehicleInfo | None = None
        self.stats = _Stats()
        self._last_heartbeat = 0.0

    # --- low-level receive ------------------------------------------------------------------
    def _gcs_heartbeat(self, *, force: bool = False) -> None:
        # udpin vehicles learn our address from what we send; 1 Hz as a GCS should
        now = time.monotonic()
        if force or now - self._last_heartbeat >= 1.0:
            self._last_heartbeat = now
            self.link.send(self.link.mav.heartbeat_encode(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE))

    def _addressed_to_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.link.source_system) and tc in (0, self.link.source_component)

    def _recv(self, timeout: float, types: frozenset[str] | set[str]) -> Any | None:
        """The next message of ``types`` from our vehicle and addressed to us, within ``timeout``."""
        vehicle = self._need_vehicle()
        deadline = time.monotonic() + timeout
        while True:
            self._gcs_heartbeat()
            remaining = deadline - time.monotonic()
            msg = self.link.recv(timeout=max(0.0, remaining))
            if msg is None:
                if time.monotonic() >= deadline:
                    return None
                continue
            kind = msg.get_type()
            if (msg.get_srcSystem() != vehicle.system or msg.get_srcComponent() != vehicle.component
                    or kind not in types or not self._addressed_to_us(msg)):
                self.stats.ignored += 1
                continue
            self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
            return msg

    def _need_vehicle(self) -> VehicleInfo:
        if self.vehicle is None:
            raise ProtocolError("no vehicle yet: call wait_heartbeat() first")
        return self.vehicle

    def _target(self) -> tuple[int, int]:
        v = self._need_vehicle()
        return v.system, v.component

    # --- heartbeat ------------------------------------------------------------------------------
    @_signing_explained
    def wait_heartbeat(self, *, timeout: float | None = None) -> VehicleInfo:
        """Wait for an autopilot's heartbeat and learn its system, component and autopilot.

        Raises
        ------
        HeartbeatTimeout
            When none arrives within ``timeout`` (default ``settings.heartbeat_timeout``).
        """
        timeout = self.settings.heartbeat_timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        self._gcs_heartbeat(force=True)
        while time.monotonic() < deadline:
            self._gcs_heartbeat()
            msg = self.link.recv(timeout=min(0.5, max(0.0, deadline - time.monotonic())))
            if msg is None or msg.get_type() != "HEARTBEAT":
                continue
            if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                continue  # another ground station, a camera, a gimbal…
            if self.target_system is not None and msg.get_srcSystem() != self.target_system:
                continue
            if self.target_component is not None and msg.get_srcComponent() != self.target_component:
                continue
            self.vehicle = VehicleInfo(system=msg.get_srcSystem(), component=msg.get_srcComponent(),
                                       autopilot=int(msg.autopilot), vehicle_type=int(msg.type))
            return self.vehicle
        who = "" if self.target_system is None else f" from system {self.target_system}"
        raise HeartbeatTimeout(f"no vehicle heartbeat{who} within {timeout:g} s on {self.link!r}; check the "
                               "connection string, that the vehicle is on, and its system id")

    def _cancel(self, mission_type: int) -> None:
        """Tell the vehicle we gave up (MISSION_ACK OPERATION_CANCELLED), so it stops waiting for us."""
        ts, tc = self._target()
        self.link.send(self.link.mav.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_OPERATION_CANCELLED,
                                                        int(mission_type)))

    # --- upload -------------------------------------------------------------------------------
    @_signing_explained
    def upload(self, items: Sequence[MissionItem], *, mission_type: int | None = None,
               progress: Progress | None = None, deadline: float | None = None) -> TransferReport:
        """Upload wire items (seq 0, 1, …; for ArduPilot missions seq 0 is home, see
        `MissionPlan.wire_items`).

        Raises
        ------
        InputError
            Empty list (use `clear`), seq not 0…n−1, mixed mission types.
        MissionRejected
            The vehicle sent a final error ACK (the code is on the exception).
        TransferTimeout
            The vehicle went silent, or the overall deadline passed.
        """
        items = list(items)
        if not items:
            raise InputError("nothing to upload: an upload of count 0 is not a clear; use clear()")
        mtype = int(items[0].mission_type if mission_type is None else mission_type)
        for k, it in enumerate(items):
            if it.seq != k:
                raise InputError(f"upload: item {k} has seq {it.seq}; wire items must be numbered 0…{len(items) - 1}")
            if it.mission_type != mtype:
                raise InputError(f"upload: item {k} is of mission_type {it.mission_type}, not {mtype}")
        if len(items) > 65535:
            raise InputError(f"upload: {len(items)} items exceed MAVLink's 65535")
        s = self.settings
        count = len(items)
        report = TransferReport(operation="upload", mission_type=mtype, count=count)
        ignored0 = self.stats.ignored
        t0 = time.monotonic()
        end = t0 + (s.transfer_deadline if deadline is None else deadline)
        n_attempts = max(1, s.transfer_attempts)
        for attempt in range(1, n_attempts + 1):
            report.attempts = attempt
            try:
                self._upload_once(items, mtype, report, end, progress)
            except (TransferTimeout, MissionRejected) as exc:
                if isinstance(exc, TransferTimeout):
                    self._cancel(mtype)
                # a stall (silence, cancel, final INVALID_SEQUENCE) leaves the old mission on the vehicle,
                # so starting over is safe; a real NACK (bad item, no space, denied) is final
                retryable = isinstance(exc, TransferTimeout) or exc.result in (
                    mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_INVALID_SEQUENCE)
                if not retryable or attempt >= n_attempts or time.monotonic() >= end:
                    if retryable and attempt > 1:
                        exc.args = (f"{exc} (attempt {attempt} of {n_attempts})",)
                    raise
                continue
            report.seconds = time.monotonic() - t0
            report.ignored = self.stats.ignored - ignored0
            return report
        raise AssertionError("unreachable")

    def _upload_once(self, items: list[MissionItem], mtype: int, report: TransferReport, end: float,
                     progress: Progress | None) -> None:
        """One attempt: COUNT, serve requests, until the ACK. Raises on failure."""
        s = self.settings
        ts, tc = self._target()
        count = len(items)
        name = MISSION_TYPE_NAMES.get(mtype, str(mtype))
        count_msg = self.link.mav.mission_count_encode(ts, tc, count, mtype)
        self.link.send(count_msg)
        last_sent: Any = count_msg
        served: set[int] = set()
        last_requested = False
        last_heard = time.monotonic()
        silent_periods = 0
        last_seq: int | None = None
        nacked_sequence = False
        if progress:
            progress(0, count)
        while True:
            now = time.monotonic()
            if now >= end:
                raise TransferTimeout(
                    f"{name} upload did not finish within its deadline "
                    f"({len(served)}/{count} items requested); the vehicle keeps its previous {name}")
            msg = self._recv(min(s.item_timeout, end - now), {*REQUEST_TYPES, "MISSION_ACK"})
            if msg is None:
                silent_periods += 1
                silence = time.monotonic() - last_heard
                if silent_periods > s.max_retries or silence >= s.transfer_timeout:
                    if nacked_sequence:
                        raise MissionRejected(mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type=mtype,
                                              operation="upload", seq=last_seq)
                    stage = ("no item request after MISSION_COUNT" if not served else
                             "no ACK after the last item" if last_requested else
                             f"no request after item {last_seq} ({len(served)}/{count} served)")
                    raise TransferTimeout(
                        f"{name} upload: vehicle silent for {silence:.2f} s ({stage}); "
                        f"gave up after {s.max_retries} retries")
                # the vehicle drives the transfer; we repeat only what nobody else will repeat
                if not served or last_requested:
                    self.link.send(last_sent)
                    report.resends += 1
                continue
            if msg.mission_type != mtype:
                continue
            if msg.get_type() in REQUEST_TYPES:
                seq = int(msg.seq)
                if seq >= count:
                    continue  # a request beyond our count is stale (an earlier transfer); ignore it
                # only requests count as the vehicle going on: a stream of NACKs must still end the transfer
                last_heard = time.monotonic()
                silent_periods = 0
                nacked_sequence = False
                report.requests += 1
                if seq in served:
                    report.duplicate_requests += 1
                last_sent = encode_item(self.link, items[seq], target_system=ts, target_component=tc)
                self.link.send(last_sent)
                served.add(seq)
                last_seq = seq
                if seq == count - 1:
                    last_requested = True
                if progress:
                    progress(len(served), count)
                continue
            result = int(msg.type)
            if result == mavlink.MAV_MISSION_ACCEPTED:
                if not last_requested:
                    continue  # stale ACK of an earlier transfer: the vehicle cannot have our items yet
                if progress:
                    progress(count, count)
                return
            if result == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                # ArduPilot NACKs a stray duplicate item and goes on requesting: not final
                report.invalid_sequence_nacks += 1
                nacked_sequence = True
                continue
            raise MissionRejected(result, mission_type=mtype, operation="upload", seq=last_seq)

    # --- download -----------------------------------------------------------------------------
    @_signing_explained
    def download(self, *, mission_type: int = MISSION_TYPE.MISSION, progress: Progress | None = None,
                 deadline: float | None = None) -> list[MissionItem]:
        """Download the vehicle's wire items of one mission_type (ArduPilot missions include home at seq 0).

        Raises
        ------
        MissionRejected, TransferTimeout
        """
        s = self.settings
        ts, tc = self._target()
        mtype = int(mission_type)
        name = MISSION_TYPE_NAMES.get(mtype, str(mtype))
        t0 = time.monotonic()
        end = t0 + (s.transfer_deadline if deadline is None else deadline)

        def exchange(request: Any, want: set[str], accept: Callable[[Any], bool], what: str) -> Any:
            self.link.send(request)
            tries = 0
            while True:
                now = time.monotonic()
                if now >= end:
                    raise TransferTimeout(f"{name} download did not finish within its {end - t0:g} s deadline")
                msg = self._recv(min(s.item_timeout, end - now), want | {"MISSION_ACK"})
                if msg is None:
                    tries += 1
                    if tries > s.max_retries:
                        raise TransferTimeout(f"{name} download: no answer to {what} after "
                                              f"{s.max_retries} retries")
                    self.link.send(request)
                    continue
                if getattr(msg, "mission_type", 0) != mtype:
                    continue
                if msg.get_type() == "MISSION_ACK":
                    if int(msg.type) in (mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_INVALID_SEQUENCE):
                        # late ACK/NACK of the preceding upload (we only request seqs below the count)
                        continue
                    raise MissionRejected(int(msg.type), mission_type=mtype, operation="download")
                if accept(msg):
                    return msg

        got: list[MissionItem | None] = []
        n_attempts = max(1, s.transfer_attempts)
        for attempt in range(1, n_attempts + 1):
            try:
                count_msg = exchange(self.link.mav.mission_request_list_encode(ts, tc, mtype), {"MISSION_COUNT"},
                                     lambda m: True, "MISSION_REQUEST_LIST")
                count = int(count_msg.count)
                if len(got) != count:
                    got = [None] * count  # a resumed download keeps what it has only if the count held
                if progress:
                    progress(sum(it is not None for it in got), count)
                for seq in range(count):
                    if got[seq] is None:
                        msg = exchange(self.link.mav.mission_request_int_encode(ts, tc, seq, mtype),
                                       set(ITEM_TYPES), lambda m, seq=seq: int(m.seq) == seq,
                                       f"MISSION_REQUEST_INT {seq}")
                        got[seq] = decode_item(msg)
                        if progress:
                            progress(sum(it is not None for it in got), count)
                break
            except TransferTimeout as exc:
                self._cancel(mtype)
                if attempt >= n_attempts or time.monotonic() >= end:
                    if attempt > 1:
                        exc.args = (f"{exc} (attempt {attempt} of {n_attempts})",)
                    raise
        self.link.send(self.link.mav.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mtype))
        return [it for it in got if it is not None]

    # --- clear, set current, start ---------------------------------------------------------------
    def _exchange(self, request: Callable[[int], Any], *, types: set[str], handle: Callable[[Any], Any]) -> Any:
        """Send ``request(attempt)`` (attempt 0, 1, …, ``max_retries``), each time waiting one item
        timeout, until ``handle`` returns something other than `_WAIT` for a reply of ``types``;
        `_WAIT` when every attempt went unanswered."""
        s = self.settings
        for attempt in range(s.max_retries + 1):
            self.link.send(request(attempt))
            end = time.monotonic() + s.item_timeout
            while (remaining := end - time.monotonic()) > 0:
                msg = self._recv(remaining, types)
                if msg is None:
                    continue
                out = handle(msg)
                if out is not _WAIT:
                    return out
        return _WAIT

    @_signing_explained
    def clear(self, *, mission_type: int = MISSION_TYPE.MISSION) -> None:
        """Delete the vehicle's items of one mission_type (255 = all) with MISSION_CLEAR_ALL."""
        ts, tc = self._target()
        mtype = int(mission_type)
        request = self.link.mav.mission_clear_all_encode(ts, tc, mtype)

        def handle(msg: Any) -> Any:
            if int(msg.mission_type) != mtype:
                return _WAIT
            if int(msg.type) == mavlink.MAV_MISSION_ACCEPTED:
                return True
            raise MissionRejected(int(msg.type), mission_type=mtype, operation="clear")

        if self._exchange(lambda _: request, types={"MISSION_ACK"}, handle=handle) is _WAIT:
            raise TransferTimeout(f"clear {MISSION_TYPE_NAMES.get(mtype, mtype)}: no MISSION_ACK after "
                                  f"{self.settings.max_retries} retries")

    @_signing_explained
    def set_current(self, seq: int) -> None:
        """Make mission item ``seq`` the current one (MISSION_SET_CURRENT → MISSION_CURRENT)."""
        if seq < 0 or seq > 65535:
            raise InputError(f"set-current: seq {seq} is outside 0…65535")
        ts, tc = self._target()
        request = self.link.mav.mission_set_current_encode(ts, tc, int(seq))
        seen: list[int] = []

        def handle(msg: Any) -> Any:
            if int(msg.seq) == seq:
                return True
            seen.append(int(msg.seq))  # a vehicle that stays elsewhere keeps reporting it
            return _WAIT

        if self._exchange(lambda _: request, types={"MISSION_CURRENT"}, handle=handle) is not _WAIT:
            return
        if seen:
            raise CommandRejected(f"set-current {seq}: the vehicle stayed at item {seen[-1]} (is {seq} beyond "
                                  "its mission?)")
        raise TransferTimeout(f"set-current {seq}: no MISSION_CURRENT after {self.settings.max_retries} retries")

    def _command_long(self, command: int, *params: float, types: set[str],
                      handle: Callable[[Any], Any]) -> Any:
        """`_exchange` of COMMAND_LONG ``command``, its confirmation field counting the resends."""
        ts, tc = self._target()
        args = (list(params) + [0.0] * 7)[:7]
        return self._exchange(
            lambda attempt: self.link.mav.command_long_encode(ts, tc, command, min(attempt, 255), *args),
            types=types, handle=handle)

    @_signing_explained
    def start_mission(self) -> None:
        """Send MAV_CMD_MISSION_START and wait for its COMMAND_ACK."""
        cmd = mavlink.MAV_CMD_MISSION_START

        def handle(msg: Any) -> Any:
            if int(msg.command) != cmd:
                return _WAIT
            if int(msg.result) in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
                return True
            name = mavlink.enums["MAV_RESULT"][int(msg.result)].name
            raise CommandRejected(f"vehicle refused MAV_CMD_MISSION_START: {name} (is a mission stored?)")

        if self._command_long(cmd, types={"COMMAND_ACK"}, handle=handle) is _WAIT:
            raise TransferTimeout(f"MAV_CMD_MISSION_START: no COMMAND_ACK after {self.settings.max_retries} "
                                  "retries")

    def request_home(self) -> tuple[float, float, float] | None:
        """The vehicle's home (lat, lon in degrees, altitude AMSL in metres) by MAV_CMD_REQUEST_MESSAGE
        for HOME_POSITION; ``None`` when the vehicle refuses or stays silent (home is then unknown, which
        a download must not fail on)."""
        cmd = mavlink.MAV_CMD_REQUEST_MESSAGE

        def handle(msg: Any) -> Any:
            if msg.get_type() == "HOME_POSITION":
                return (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
            if int(msg.command) == cmd and int(msg.result) not in (
                    mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
                return None
            return _WAIT

        out = self._command_long(cmd, mavlink.MAVLINK_MSG_ID_HOME_POSITION,
                                 types={"HOME_POSITION", "COMMAND_ACK"}, handle=handle)
        return None if out is _WAIT else out

    # --- verify and whole plans ----------------------------------------------------------------
    def verify(self, expected: Sequence[MissionItem], *, mission_type: int | None = None,
               progress: Progress | None = None) -> list[MissionItem]:
        """Download and compare with the uploaded wire items (see `compare_items`).

        Raises
        ------
        VerifyError
            With the list of differences.
        """
        expected = list(expected)
        if mission_type is None:
            mission_type = expected[0].mission_type if expected else MISSION_TYPE.MISSION
        mtype = int(mission_type)
        actual = self.download(mission_type=mtype, progress=progress)
        skip_home = self._need_vehicle().firmware == "ardupilot" and mtype == MISSION_TYPE.MISSION
        diffs = compare_items(expected, actual, skip_home=skip_home)
        if diffs:
            raise VerifyError(diffs, mission_type=mtype)
        return actual

    def upload_plan(self, plan: MissionPlan, *, mission_types: Sequence[int] = (0, 1, 2), verify: bool = False,
                    progress: Progress | None = None) -> dict[int, TransferReport]:
        """Upload the non-empty parts of a plan, numbered for the vehicle's firmware (from its heartbeat)."""
        fw_plan = dataclasses.replace(plan, firmware=self._need_vehicle().firmware)
        reports: dict[int, TransferReport] = {}
        for mtype in mission_types:
            if not plan.items(mtype):
                continue
            wire = fw_plan.wire_items(mtype)
            reports[int(mtype)] = self.upload(wire, mission_type=mtype, progress=progress)
            if verify:
                self.verify(wire, mission_type=mtype)
        if not reports:
            raise InputError("the plan has no items of the requested type(s) to upload; use clear to delete")
        return reports

    def download_plan(self, *, mission_types: Sequence[int] = (0, 1, 2),
                      progress: Progress | None = None) -> MissionPlan:
        """Download mission, fence and rally as a canonical `MissionPlan`; a type the vehicle does not
        support (UNSUPPORTED) is left empty."""
        got: dict[int, list[MissionItem]] = {}
        for mtype in mission_types:
            try:
                got[int(mtype)] = self.download(mission_type=mtype, progress=progress)
            except MissionRejected as exc:
                if exc.result != mavlink.MAV_MISSION_UNSUPPORTED or len(mission_types) == 1:
                    raise
        plan = plan_from_wire(got, firmware=self._need_vehicle().firmware)
        if plan.home is None and MISSION_TYPE.MISSION in got:
            # PX4 keeps home out of the mission list; ask for it so an exported .plan has one
            plan.home = self.request_home()
        return plan
