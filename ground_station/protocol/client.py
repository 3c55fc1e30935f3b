"""The MAVLink Mission Protocol micro-service, ground-station side: upload, download, clear, set current.

The client follows https://mavlink.io/en/services/mission.html for mission, fence and rally
(``mission_type`` 0, 1, 2; MAVLink 2 only):

* **upload**: every item is checked first (`item_problem`: encodable, positions given and in range),
  so nothing crashes half-way; then MISSION_COUNT → the vehicle requests every item
  (MISSION_REQUEST_INT, or the deprecated MISSION_REQUEST; both are answered with MISSION_ITEM_INT, in
  whatever order and as often as asked) → MISSION_ACK. The vehicle drives the transfer, so a stall
  continues from where its requests are; while it is silent the client re-sends COUNT (before the first
  request), the last requested item and the next one, or the last item (until the ACK). It gives up
  after `MissionClient.silence_limit` — never less than the vehicle's own give-up time (ArduPilot 8 s,
  PX4 5 s), which spans many of its re-request periods (1 s, 0.25 s) — or at the deadline, which grows
  with the item count (`MissionClient.deadline_for`). Only the ACK of our mission_type counts;
  INVALID_SEQUENCE is not final while the vehicle goes on requesting (ArduPilot sends it for every
  stray item); ERROR or CANCELLED before the first request may answer an earlier operation and is
  passed over. When every item was sent but no ACCEPTED came — lost, or MAV_MISSION_ERROR in reply to a
  re-sent last item, which is how ArduPilot answers once it has committed — the outcome is unknown and
  a download settles it. A stalled attempt is cancelled (MISSION_ACK OPERATION_CANCELLED) and
  restarted up to ``transfer_attempts`` times; any other abort sends the cancel too. After a failure,
  PX4 (double-buffered) keeps its previous mission; ArduPilot writes mission and rally items as they
  arrive, so the error says the stored items may be partial and what the vehicle now holds.
* **download**: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT per item (re-sent every
  ``item_timeout``) → our MISSION_ACK. PX4 aborts a download on a request it does not expect; the
  client then starts over from seq 0, as PX4 requires (ArduPilot: resumes at the first missing item).
* **clear**: MISSION_CLEAR_ALL → MISSION_ACK (never an upload of count 0); "all" is cleared type by
  type on ArduPilot, which has no MAV_MISSION_TYPE_ALL.
* **set current**: MAV_CMD_DO_SET_MISSION_CURRENT → COMMAND_ACK; MISSION_SET_CURRENT → MISSION_CURRENT
  where the command is unsupported.
* **verify**: download and compare what the vehicle's firmware keeps of each item (`compare_items`
  with ``firmware``): ArduPilot keeps altitudes in whole centimetres and, of a copter waypoint's
  params, only param1; PX4 keeps a waypoint's params 1, 2 and its yaw modulo 360°.

Messages from other systems or addressed to another target are ignored.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

from ground_station.link import REAL_CLOCK, Link, mavlink
from ground_station.protocol.codec import (
    MISSION_TYPE_NAMES,
    PLANE_TYPES,
    check_items,
    compare_items,
    decode_item,
    encode_item,
    plan_from_wire,
)
from ground_station.protocol.errors import (
    CommandRejected,
    HeartbeatTimeout,
    MissionRejected,
    ProtocolError,
    TransferTimeout,
    VerifyError,
    result_name,
)
from missionplanner.errors import InputError
from missionplanner.mission.items import MISSION_TYPE, MissionItem, MissionPlan
from missionplanner.settings import DEFAULT, Settings

__all__ = [
    "ITEM_TYPES",
    "REQUEST_TYPES",
    "MissionClient",
    "Progress",
    "TransferReport",
    "VehicleInfo",
    "explain_signing",
    "firmware_of",
]

#: progress(done, total), called as items move.
Progress = Callable[[int, int], None]

REQUEST_TYPES = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST"})
ITEM_TYPES = frozenset({"MISSION_ITEM_INT", "MISSION_ITEM"})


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
    stale_acks: int = 0
    unknown_outcomes: int = 0
    confirmed_by_download: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "mission_type_name": MISSION_TYPE_NAMES[self.mission_type]}




#: what a reply handler returns to keep waiting (``None`` can be an answer)
_WAIT = object()


@dataclass
class _Stats:
    ignored: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


class _Unknown(Exception):
    """Every item was sent, but no final ACCEPTED came (lost, or an error in reply to a re-sent last
    item): only a download can tell what the vehicle holds."""

    def __init__(self, why: str) -> None:
        super().__init__(why)
        self.why = why


class MissionClient:
    """Ground-station side of the mission protocol over one `Link`.

    Parameters
    ----------
    link
        The link to the vehicle; this client's MAVLink identity is the link's, and its clock
        (``link.clock``) times every wait.
    settings
        ``item_timeout``, ``transfer_timeout``, ``max_retries``, ``heartbeat_timeout``,
        ``transfer_deadline``, ``transfer_seconds_per_item``, ``transfer_attempts`` and the firmware
        timings ``ardupilot_request_period``, ``vehicle_upload_timeout``, ``px4_request_period``,
        ``px4_protocol_timeout`` are used.
    target_system, target_component
        Talk only to this vehicle; None = the first autopilot heard.

    Examples
    --------
    Three waypoints up to a simulated PX4 and back, on a virtual clock:

    >>> from ground_station.link import VirtualClock, memory_pair
    >>> from ground_station.vehicle import SimVehicle
    >>> from missionplanner.mission.items import MissionItem
    >>> gcs_end, vehicle_end = memory_pair(clock=VirtualClock(), latency=0.03)
    >>> with SimVehicle(vehicle_end, firmware="px4"):
    ...     client = MissionClient(gcs_end)
    ...     info = client.wait_heartbeat()
    ...     items = [MissionItem(seq=k, command=16, params=(0, 0, 0, 0, 60.17 + k * 1e-4, 24.94, 50))
    ...              for k in range(3)]
    ...     report = client.upload(items)
    ...     [round(it.lat, 7) for it in client.download()]
    [60.17, 60.1701, 60.1702]
    """

    def __init__(self, link: Link, *, settings: Settings = DEFAULT, target_system: int | None = None,
                 target_component: int | None = None) -> None:
        self.link = link
        self.clock = getattr(link, "clock", REAL_CLOCK)
        self.settings = settings
        self.target_system = target_system
        self.target_component = target_component
        self.vehicle: VehicleInfo | None = None
        self.stats = _Stats()
        self._last_heartbeat = -1e18

    def _now(self) -> float:
        return self.clock.monotonic()

    # --- low-level receive ------------------------------------------------------------------
    def _gcs_heartbeat(self, *, force: bool = False) -> None:
        # udpin vehicles learn our address from what we send; 1 Hz as a GCS should
        now = self._now()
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
        deadline = self._now() + timeout
        while True:
            self._gcs_heartbeat()
            remaining = deadline - self._now()
            msg = self.link.recv(timeout=max(0.0, min(remaining, 1.0)))
            if msg is None:
                if self._now() >= deadline:
                    return None
                continue
            kind = msg.get_type()
            if (msg.get_srcSystem() != vehicle.system or msg.get_srcComponent() != vehicle.component
                    or kind not in types or not self._addressed_to_us(msg)):
                self.stats.ignored += 1
                continue
            self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
            return msg

    def _drain(self) -> int:
        """Drop what has already arrived: a reply to an earlier operation cannot answer the next one."""
        n = 0
        while self.link.recv(timeout=0.0) is not None:
            n += 1
        self.stats.ignored += n
        return n

    def _need_vehicle(self) -> VehicleInfo:
        if self.vehicle is None:
            raise ProtocolError("no vehicle yet: call wait_heartbeat() first")
        return self.vehicle

    def _target(self) -> tuple[int, int]:
        v = self._need_vehicle()
        return v.system, v.component

    @property
    def firmware(self) -> str:
        return self._need_vehicle().firmware

    def silence_limit(self) -> float:
        """How long a transfer waits without hearing the vehicle before it gives up: ``transfer_timeout``,
        but never less than the vehicle's own give-up time (ArduPilot: ``vehicle_upload_timeout``, 8 s
        without an accepted item; PX4: ``px4_protocol_timeout``, 5 s) plus one ``item_timeout``, which
        spans many of its re-request periods (1 s; 0.25 s). Until then the vehicle keeps the transfer
        open, so giving up earlier would throw away a transfer that can still finish."""
        s = self.settings
        own = s.vehicle_upload_timeout if self.firmware == "ardupilot" else s.px4_protocol_timeout
        period = s.ardupilot_request_period if self.firmware == "ardupilot" else s.px4_request_period
        return max(s.transfer_timeout, own + s.item_timeout, 2 * period + s.item_timeout)

    def deadline_for(self, count: int) -> float:
        """The overall bound of a transfer of ``count`` items: ``transfer_deadline`` plus
        ``transfer_seconds_per_item`` per item."""
        s = self.settings
        return s.transfer_deadline + max(0, count) * s.transfer_seconds_per_item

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
        deadline = self._now() + timeout
        self._gcs_heartbeat(force=True)
        while self._now() < deadline:
            self._gcs_heartbeat()
            msg = self.link.recv(timeout=min(0.5, max(0.0, deadline - self._now())))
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
        """Tell the vehicle we gave up (MISSION_ACK OPERATION_CANCELLED), so it stops waiting for us
        (PX4 ends the transfer; ArduPilot ignores it and times out by itself)."""
        ts, tc = self._target()
        try:
            self.link.send(self.link.mav.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_OPERATION_CANCELLED,
                                                            int(mission_type)))
        except Exception:  # noqa: BLE001 - a cancel is best effort (the link may be gone)
            pass

    def _keeps_previous(self, mtype: int) -> bool:
        """Whether a failed upload of ``mtype`` leaves the vehicle's previous items untouched: PX4
        double-buffers every type; ArduPilot buffers only the fence and writes mission and rally items
        through as they arrive."""
        return self.firmware != "ardupilot" or mtype == MISSION_TYPE.FENCE

    def _what_it_holds(self, items: list[MissionItem], mtype: int) -> str:
        """After a failed ArduPilot upload: download what the vehicle now holds and say how much of it
        is the new upload."""
        name = MISSION_TYPE_NAMES.get(mtype, str(mtype))
        try:
            held = self.download(mission_type=mtype, deadline=self.deadline_for(len(items)))
        except ProtocolError as exc:
            return f"; reading it back failed too ({exc.__class__.__name__})"
        same = 0
        first = 1 if mtype == MISSION_TYPE.MISSION else 0
        for exp, act in zip(items[first:], held[first:], strict=False):
            if compare_items([exp], [act], firmware="ardupilot"):
                break
            same += 1
        n = len(held) - first
        return (f"; it now holds {n} {name} item(s), the first {same} of them from this upload "
                f"({len(items) - first} sent): upload again, or delete it with `ground-station clear "
                f"--type {name}`")

    # --- upload -------------------------------------------------------------------------------
    @_signing_explained
    def upload(self, items: Sequence[MissionItem], *, mission_type: int | None = None,
               progress: Progress | None = None, deadline: float | None = None) -> TransferReport:
        """Upload wire items (seq 0, 1, …; for ArduPilot missions seq 0 is home, see
        `MissionPlan.wire_items`). Every item is checked (`item_problem`) before MISSION_COUNT.

        The vehicle drives the transfer: every request is answered, in whatever order and as often as it
        comes, so a stalled transfer continues from where the vehicle's requests are. While the vehicle is
        silent the client re-sends what nobody else will: MISSION_COUNT before the first request, the last
        requested item and the one after it (ArduPilot accepts the item it waits for and answers any other
        with INVALID_SEQUENCE; PX4 ignores items of the wrong seq), and the last item until the ACK comes.
        When every item was sent but no ACCEPTED came — the ACK lost, or MAV_MISSION_ERROR in reply to a
        re-sent last item, which is how ArduPilot answers once it has committed — the outcome is unknown
        and a download settles it. A stalled attempt is cancelled and restarted up to
        ``transfer_attempts`` times.

        Raises
        ------
        InputError
            Empty list (use `clear`), seq not 0…n−1, mixed mission types, an item that cannot be sent.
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
        check_items(items)
        # current = 0 on every item: ArduPilot takes current 2 and 3 as guided-mode commands
        items = [dataclasses.replace(it, current=0) if it.current else it for it in items]
        s = self.settings
        count = len(items)
        report = TransferReport(operation="upload", mission_type=mtype, count=count)
        ignored0 = self.stats.ignored
        t0 = self._now()
        end = t0 + (self.deadline_for(count) if deadline is None else deadline)
        n_attempts = max(1, s.transfer_attempts)
        name = MISSION_TYPE_NAMES.get(mtype, str(mtype))
        started = False
        done = False
        try:
            for attempt in range(1, n_attempts + 1):
                report.attempts = attempt
                try:
                    started = True
                    self._upload_once(items, mtype, report, end, progress)
                except _Unknown as unknown:
                    report.unknown_outcomes += 1
                    if self._settle_by_download(items, mtype, end):
                        report.confirmed_by_download = True
                        done = True
                        break
                    if attempt >= n_attempts or self._now() >= end:
                        raise TransferTimeout(f"{name} upload: {unknown.why}, and the {name} read back "
                                              "differs from the upload") from None
                    continue
                except (TransferTimeout, MissionRejected) as exc:
                    self._cancel(mtype)
                    # a stall (silence, cancel, INVALID_SEQUENCE, an ERROR for a dropped transfer) may be
                    # retried; a real NACK (bad item, no space, denied, unsupported) is final
                    retryable = isinstance(exc, TransferTimeout) or exc.result in (
                        mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_INVALID_SEQUENCE,
                        mavlink.MAV_MISSION_ERROR)
                    if not retryable or attempt >= n_attempts or self._now() >= end:
                        if retryable and attempt > 1:
                            exc.args = (f"{exc} (attempt {attempt} of {n_attempts})",)
                        raise
                    continue
                done = True
                break
        except ProtocolError as exc:
            if started:
                if self._keeps_previous(mtype):
                    exc.args = (f"{exc}; the vehicle keeps its previous {name}",)
                else:
                    exc.args = (f"{exc}; ArduPilot writes {name} items as they arrive, so the stored {name} may "
                                f"now be partial" + self._what_it_holds(items, mtype),)
                exc.vehicle_keeps_previous = self._keeps_previous(mtype)  # type: ignore[attr-defined]
            raise
        except BaseException:
            if started and not done:
                self._cancel(mtype)  # Ctrl-C, a broken link, a bug: never leave the vehicle waiting
            raise
        report.seconds = self._now() - t0
        report.ignored = self.stats.ignored - ignored0
        return report

    def _settle_by_download(self, items: list[MissionItem], mtype: int, end: float) -> bool:
        """Whether the vehicle holds ``items`` (after an upload whose outcome is unknown)."""
        try:
            held = self.download(mission_type=mtype, deadline=max(1.0, end - self._now()))
        except ProtocolError:
            return False
        skip_home = self.firmware == "ardupilot" and mtype == MISSION_TYPE.MISSION
        return not compare_items(items, held, skip_home=skip_home, firmware=self.firmware)

    def _upload_once(self, items: list[MissionItem], mtype: int, report: TransferReport, end: float,
                     progress: Progress | None) -> None:
        """One attempt: COUNT, serve requests, until the ACK. Raises on failure, `_Unknown` when every
        item was sent but the outcome is not known."""
        s = self.settings
        ts, tc = self._target()
        count = len(items)
        name = MISSION_TYPE_NAMES.get(mtype, str(mtype))
        self._drain()
        count_msg = self.link.mav.mission_count_encode(ts, tc, count, mtype)
        self.link.send(count_msg)
        served: set[int] = set()
        last_seq: int | None = None  # the last seq the vehicle asked for
        sent_last = False  # the last item has gone out at least once
        heard = self._now()
        nacked_sequence = False
        limit = self.silence_limit()
        if progress:
            progress(0, count)

        def encode(seq: int) -> Any:
            return encode_item(self.link, items[seq], target_system=ts, target_component=tc)

        while True:
            now = self._now()
            if now >= end:
                if sent_last:
                    raise _Unknown("the deadline passed after the last item was sent")
                raise TransferTimeout(
                    f"{name} upload did not finish within its deadline ({len(served)}/{count} items requested)")
            msg = self._recv(min(s.item_timeout, end - now), {*REQUEST_TYPES, "MISSION_ACK"})
            if msg is None:
                silence = self._now() - heard
                if silence >= limit:
                    if sent_last:
                        raise _Unknown(f"no ACK within {silence:.1f} s after the last item")
                    if nacked_sequence:
                        raise MissionRejected(mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type=mtype,
                                              operation="upload", seq=last_seq)
                    stage = ("no item request after MISSION_COUNT" if last_seq is None else
                             f"no request after item {last_seq} ({len(served)}/{count} served)")
                    raise TransferTimeout(f"{name} upload: vehicle silent for {silence:.2f} s ({stage})")
                # the vehicle drives the transfer; we repeat only what nobody else will
                if last_seq is None:
                    self.link.send(count_msg)
                    report.resends += 1
                else:
                    for seq in (last_seq, last_seq + 1):
                        if seq < count:
                            self.link.send(encode(seq))
                            report.resends += 1
                            sent_last = sent_last or seq == count - 1
                continue
            if msg.mission_type != mtype:
                continue
            if msg.get_type() in REQUEST_TYPES:
                seq = int(msg.seq)
                if seq >= count:
                    continue  # a request beyond our count is stale (an earlier transfer); ignore it
                # only requests count as the vehicle going on: a stream of NACKs must still end the transfer
                heard = self._now()
                nacked_sequence = False
                report.requests += 1
                if seq in served:
                    report.duplicate_requests += 1
                self.link.send(encode(seq))
                served.add(seq)
                last_seq = seq
                sent_last = sent_last or seq == count - 1
                if progress:
                    progress(len(served), count)
                continue
            result = int(msg.type)
            if result == mavlink.MAV_MISSION_ACCEPTED:
                if not sent_last:
                    report.stale_acks += 1
                    continue  # stale ACK of an earlier transfer: the vehicle cannot have our items yet
                if progress:
                    progress(count, count)
                return
            if result == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                # ArduPilot NACKs a stray duplicate item and goes on requesting: not final
                report.invalid_sequence_nacks += 1
                nacked_sequence = True
                continue
            if last_seq is None and result in (mavlink.MAV_MISSION_ERROR, mavlink.MAV_MISSION_OPERATION_CANCELLED):
                # before the first request these may answer an earlier operation (a late or repeated ACK)
                report.stale_acks += 1
                continue
            if sent_last and result in (mavlink.MAV_MISSION_ERROR, mavlink.MAV_MISSION_OPERATION_CANCELLED):
                # ArduPilot answers a re-sent last item with ERROR once it has committed (no longer
                # receiving); only a download tells whether it has our mission
                raise _Unknown(f"{result_name(result)} in reply to the last item")
            raise MissionRejected(result, mission_type=mtype, operation="upload", seq=last_seq)

    # --- download -----------------------------------------------------------------------------
    @_signing_explained
    def download(self, *, mission_type: int = MISSION_TYPE.MISSION, progress: Progress | None = None,
                 deadline: float | None = None) -> list[MissionItem]:
        """Download the vehicle's wire items of one mission_type (ArduPilot missions include home at seq 0).

        Each request is re-sent every ``item_timeout`` until the vehicle answers or `silence_limit` passes.
        PX4 serves only the seq it expects or the one before, and aborts with MAV_MISSION_ERROR otherwise
        (a duplicated request arriving late does it): the download then starts over with
        MISSION_REQUEST_LIST from seq 0, as PX4 requires. ArduPilot serves any seq, so there a restart
        resumes at the first missing item. DENIED (ArduPilot is receiving an upload) is retried until
        the silence limit; ACKs that cannot answer a download (a late ACK of the last upload) are ignored.

        Raises
        ------
        MissionRejected, TransferTimeout
        """
        s = self.settings
        ts, tc = self._target()
        mtype = int(mission_type)
        name = MISSION_TYPE_NAMES.get(mtype, str(mtype))
        t0 = self._now()
        end = [t0 + (s.transfer_deadline if deadline is None else deadline)]
        limit = self.silence_limit()
        px4 = self.firmware != "ardupilot"

        class _Restart(Exception):
            pass

        def exchange(request: Any, want: set[str], accept: Callable[[Any], bool], what: str,
                     in_items: bool) -> Any:
            self.link.send(request)
            heard = self._now()
            denied = False
            while True:
                now = self._now()
                if now >= end[0]:
                    raise TransferTimeout(f"{name} download did not finish within its {end[0] - t0:g} s deadline")
                msg = self._recv(min(s.item_timeout, end[0] - now), want | {"MISSION_ACK"})
                if msg is None:
                    if self._now() - heard >= limit:
                        if denied:
                            raise MissionRejected(mavlink.MAV_MISSION_DENIED, mission_type=mtype,
                                                  operation="download")
                        raise TransferTimeout(f"{name} download: no answer to {what} within {limit:g} s")
                    self.link.send(request)
                    continue
                if getattr(msg, "mission_type", 0) != mtype:
                    continue
                if msg.get_type() == "MISSION_ACK":
                    code = int(msg.type)
                    if code == mavlink.MAV_MISSION_UNSUPPORTED:
                        raise MissionRejected(code, mission_type=mtype, operation="download")
                    if code == mavlink.MAV_MISSION_DENIED:
                        denied = True  # ArduPilot is receiving an upload: alive, ask again
                        heard = self._now()
                        continue
                    if code == mavlink.MAV_MISSION_ERROR and in_items:
                        raise _Restart()  # PX4 aborted (an unexpected seq), or ArduPilot's count changed
                    continue  # a late ACK of an earlier operation cannot answer this download
                if accept(msg):
                    return msg

        got: list[MissionItem | None] = []
        n_attempts = max(1, s.transfer_attempts)
        restarts = 0
        self._drain()
        attempt = 1
        while True:
            try:
                count_msg = exchange(self.link.mav.mission_request_list_encode(ts, tc, mtype), {"MISSION_COUNT"},
                                     lambda m: True, "MISSION_REQUEST_LIST", False)
                count = int(count_msg.count)
                if deadline is None:
                    end[0] = max(end[0], t0 + self.deadline_for(count))
                if len(got) != count or px4:
                    got = [None] * count  # PX4 serves from 0 again; ArduPilot resumes if the count held
                if progress:
                    progress(sum(it is not None for it in got), count)
                for seq in range(count):
                    if got[seq] is None:
                        def is_seq(m: Any, seq: int = seq) -> bool:
                            return int(m.seq) == seq
                        msg = exchange(self.link.mav.mission_request_int_encode(ts, tc, seq, mtype),
                                       set(ITEM_TYPES), is_seq, f"MISSION_REQUEST_INT {seq}", True)
                        got[seq] = decode_item(msg)
                        if progress:
                            progress(sum(it is not None for it in got), count)
                break
            except _Restart:
                restarts += 1
                if self._now() >= end[0]:
                    raise TransferTimeout(f"{name} download: the vehicle aborted it {restarts} time(s) "
                                          "(MAV_MISSION_ERROR) before the deadline") from None
                continue
            except TransferTimeout as exc:
                self._cancel(mtype)
                if attempt >= n_attempts or self._now() >= end[0]:
                    if attempt > 1:
                        exc.args = (f"{exc} (attempt {attempt} of {n_attempts})",)
                    raise
                attempt += 1
        self.link.send(self.link.mav.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mtype))
        self.last_download_restarts = restarts
        return [it for it in got if it is not None]

    # --- clear, set current, start ---------------------------------------------------------------
    def _exchange(self, request: Callable[[int], Any], *, types: set[str], handle: Callable[[Any], Any]) -> Any:
        """Send ``request(attempt)`` (attempt 0, 1, …, ``max_retries``), each time waiting one item
        timeout, until ``handle`` returns something other than `_WAIT` for a reply of ``types``;
        `_WAIT` when every attempt went unanswered."""
        s = self.settings
        self._drain()
        for attempt in range(s.max_retries + 1):
            self.link.send(request(attempt))
            end = self._now() + s.item_timeout
            while (remaining := end - self._now()) > 0:
                msg = self._recv(remaining, types)
                if msg is None:
                    continue
                out = handle(msg)
                if out is not _WAIT:
                    return out
        return _WAIT

    @_signing_explained
    def clear(self, *, mission_type: int = MISSION_TYPE.MISSION) -> None:
        """Delete the vehicle's items of one mission_type (255 = all) with MISSION_CLEAR_ALL. ArduPilot
        has no MAV_MISSION_TYPE_ALL (it answers UNSUPPORTED), so "all" clears each type in turn there."""
        ts, tc = self._target()
        mtype = int(mission_type)
        if mtype == mavlink.MAV_MISSION_TYPE_ALL and self.firmware == "ardupilot":
            for t in (MISSION_TYPE.MISSION, MISSION_TYPE.FENCE, MISSION_TYPE.RALLY):
                self.clear(mission_type=t)
            return
        request = self.link.mav.mission_clear_all_encode(ts, tc, mtype)

        def handle(msg: Any) -> Any:
            if int(msg.mission_type) != mtype:
                return _WAIT
            if int(msg.type) == mavlink.MAV_MISSION_ACCEPTED:
                return True
            raise MissionRejected(int(msg.type), mission_type=mtype, operation="clear")

        try:
            out = self._exchange(lambda _: request, types={"MISSION_ACK"}, handle=handle)
        except MissionRejected as exc:
            if mtype == mavlink.MAV_MISSION_TYPE_ALL and exc.result == mavlink.MAV_MISSION_UNSUPPORTED:
                for t in (MISSION_TYPE.MISSION, MISSION_TYPE.FENCE, MISSION_TYPE.RALLY):
                    self.clear(mission_type=t)
                return
            raise
        if out is _WAIT:
            raise TransferTimeout(f"clear {MISSION_TYPE_NAMES.get(mtype, mtype)}: no MISSION_ACK after "
                                  f"{self.settings.max_retries} retries")

    @_signing_explained
    def set_current(self, seq: int) -> None:
        """Make mission item ``seq`` the current one: MAV_CMD_DO_SET_MISSION_CURRENT (acknowledged by
        COMMAND_ACK), which supersedes MISSION_SET_CURRENT; a vehicle that answers UNSUPPORTED or not at
        all gets MISSION_SET_CURRENT, confirmed by its MISSION_CURRENT."""
        if seq < 0 or seq > 65535:
            raise InputError(f"set-current: seq {seq} is outside 0…65535")
        cmd = mavlink.MAV_CMD_DO_SET_MISSION_CURRENT

        def on_ack(msg: Any) -> Any:
            if int(msg.command) != cmd:
                return _WAIT
            return int(msg.result)

        result = self._command_long(cmd, float(seq), types={"COMMAND_ACK"}, handle=on_ack)
        if result in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
            return
        if result is not _WAIT and result != mavlink.MAV_RESULT_UNSUPPORTED:
            name = mavlink.enums["MAV_RESULT"][int(result)].name
            raise CommandRejected(f"set-current {seq}: the vehicle refused MAV_CMD_DO_SET_MISSION_CURRENT: "
                                  f"{name} (is {seq} beyond its mission?)")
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
        firmware = self.firmware
        skip_home = firmware == "ardupilot" and mtype == MISSION_TYPE.MISSION
        plane = firmware == "ardupilot" and self._need_vehicle().vehicle_type in PLANE_TYPES
        diffs = compare_items(expected, actual, skip_home=skip_home, firmware=firmware, plane=plane)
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
