"""A SITL-free simulated vehicle: the vehicle side of the mission protocol, then a kinematic flight.

Two behaviours, as the real autopilots show them on the wire:

``firmware="ardupilot"``
    Heartbeat autopilot MAV_AUTOPILOT_ARDUPILOTMEGA; mission seq 0 is home (an upload's seq 0 is
    overwritten with the vehicle's home, an empty mission downloads as home alone); requests items with
    the deprecated MISSION_REQUEST; an item out of sequence gets MISSION_ACK INVALID_SEQUENCE and the
    transfer goes on (the item is re-requested); a second MISSION_COUNT from the same partner restarts
    the upload; a stalled upload is cancelled with OPERATION_CANCELLED after
    ``settings.vehicle_upload_timeout``.
``firmware="px4"``
    Heartbeat autopilot MAV_AUTOPILOT_PX4; seq 0 is the first item; requests with MISSION_REQUEST_INT;
    a duplicate item is ignored, an item from the future re-requests the expected one; a stalled upload
    is dropped silently after ``settings.max_retries`` re-requests (as MAVSDK-based vehicles do).

Both re-request an unanswered item every ``settings.item_timeout``, validate every item (command
known for its mission_type → else MAV_MISSION_UNSUPPORTED; frame → UNSUPPORTED_FRAME; latitude,
longitude, altitude → INVALID_PARAM5_X / 6_Y / 7; params with a meaning → INVALID_PARAM1/2), refuse
more than ``settings.vehicle_capacity`` items with NO_SPACE, refuse a second partner mid-transfer and
mission changes while flying with DENIED, and commit an upload only when its last item has arrived,
so a failed upload leaves the previous mission untouched (never a partial one). A duplicate of the
last item after the ACK gets the ACK again, since the ground station cannot know the first one arrived;
a MISSION_ACK error from the uploading partner (its cancel) ends the upload the same way as a failure.
Fence and rally transfers work the same way. Heartbeat and MISSION_CURRENT at 1 Hz.

MAV_CMD_MISSION_START (COMMAND_LONG), or ``fly=True`` after each accepted mission upload, flies the
stored mission (`ground_station.flight.Flight`), sending GLOBAL_POSITION_INT, MISSION_CURRENT and
MISSION_ITEM_REACHED, ``time_scale`` times faster than real time, and writes the track to MCAP.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ground_station.flight import NAV_COMMANDS, Flight, FlightProfile, default_flight_log, write_track_mcap
from ground_station.link import Link, mavlink
from ground_station.protocol import decode_item, encode_item, plan_from_wire
from missionplanner.errors import InputError
from missionplanner.mission.items import MISSION_TYPE, MissionItem
from missionplanner.settings import DEFAULT, Settings

__all__ = ["DEFAULT_HOMES", "SimVehicle", "validate_item"]

#: Where each firmware's own SITL starts (ArduPilot: CMAC, Canberra; PX4: Zurich), lat, lon, alt AMSL.
DEFAULT_HOMES = {"ardupilot": (-35.363261, 149.165230, 584.0), "px4": (47.397742, 8.545594, 488.0)}

_MISSION_COMMANDS = frozenset(NAV_COMMANDS | {
    82,  # NAV_SPLINE_WAYPOINT
    93,  # NAV_DELAY
    112, 113, 114, 115,  # CONDITION_DELAY, _CHANGE_ALT, _DISTANCE, _YAW
    177, 178, 179, 181, 183, 189, 201, 203, 205, 206,  # DO_JUMP … DO_SET_CAM_TRIGG_DIST
})
_FENCE_COMMANDS = frozenset({5001, 5002, 5003, 5004})
_RALLY_COMMANDS = frozenset({5100})
_ARDUPILOT_FENCE_EXTRA = frozenset({5000})  # NAV_FENCE_RETURN_POINT
_POSITION_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
_OTHER_FRAMES = _POSITION_FRAMES | {2}  # MAV_FRAME_MISSION for DO/CONDITION commands


def _has_position(command: int) -> bool:
    return (16 <= command <= 95 and command not in (20, 93)) or 5000 <= command < 5200


def validate_item(item: MissionItem, *, firmware: str = "px4") -> int | None:
    """The MAV_MISSION_RESULT error a vehicle answers for ``item``, or None when it is acceptable."""
    c, f, p = int(item.command), int(item.frame), item.params
    allowed = {MISSION_TYPE.MISSION: _MISSION_COMMANDS,
               MISSION_TYPE.FENCE: _FENCE_COMMANDS | (_ARDUPILOT_FENCE_EXTRA if firmware == "ardupilot" else set()),
               MISSION_TYPE.RALLY: _RALLY_COMMANDS}.get(int(item.mission_type))
    if allowed is None or c not in allowed:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if f not in (_POSITION_FRAMES if _has_position(c) else _OTHER_FRAMES):
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if _has_position(c):
        if not (math.isfinite(p[4]) and -90.0 <= p[4] <= 90.0):
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not (math.isfinite(p[5]) and -180.0 <= p[5] <= 180.0):
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if not (math.isfinite(p[6]) and -1000.0 <= p[6] <= 20000.0):
            return mavlink.MAV_MISSION_INVALID_PARAM7
    if c in (16, 19) and p[0] < 0:
        return mavlink.MAV_MISSION_INVALID_PARAM1  # negative hold time
    if c == 178:
        if int(p[0]) not in (0, 1, 2, 3) or p[0] != int(p[0]):
            return mavlink.MAV_MISSION_INVALID_PARAM1
        if not math.isfinite(p[1]) or p[1] > 100.0 or (p[1] < 0 and p[1] != -1 and p[1] != -2):
            return mavlink.MAV_MISSION_INVALID_PARAM2
    if c in (5001, 5002) and (p[0] < 3 or p[0] != int(p[0])):
        return mavlink.MAV_MISSION_INVALID_PARAM1  # vertex count of the polygon
    if c in (5003, 5004) and not p[0] > 0:
        return mavlink.MAV_MISSION_INVALID_PARAM1  # circle radius
    return None


@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: tuple[int, int]
    items: list[MissionItem] = field(default_factory=list)
    last_rx: float = 0.0
    last_request: float = 0.0
    retries: int = 0

    @property
    def expected(self) -> int:
        return len(self.items)


class SimVehicle:
    """The vehicle end of a link; run it in a thread (`start`/`stop`, or ``with``) or blocking (`run`).

    Parameters
    ----------
    link
        The vehicle's end; its source system/component are the vehicle's MAVLink address.
    firmware
        ``"ardupilot"`` or ``"px4"``.
    settings
        ``item_timeout``, ``max_retries``, ``vehicle_upload_timeout``, ``vehicle_capacity``.
    home
        (lat, lon, alt AMSL). None: the firmware's SITL home until a mission arrives while on the ground,
        then where that mission starts (ArduPilot's planned home at seq 0, else its first position), so
        a mission planned anywhere can be flown.
    profile
        Flight speed limits; default from ``settings`` (cruise, climb, descent speed).
    fly
        Start flying after every accepted mission upload.
    time_scale
        Simulated seconds per real second while flying.
    log
        MCAP file for each flight's track; None = a new file under ``sim_logs/flights/`` per flight,
        False = no log.
    on_flight_end
        Called with the track-log path (or None) when a flight ends.
    """

    def __init__(self, link: Link, *, firmware: str = "ardupilot", settings: Settings = DEFAULT,
                 home: tuple[float, float, float] | None = None, profile: FlightProfile | None = None,
                 fly: bool = False, time_scale: float = 1.0, log: str | Path | bool | None = None,
                 on_flight_end: Callable[[Path | None], None] | None = None) -> None:
        if firmware not in DEFAULT_HOMES:
            raise InputError(f"unknown firmware {firmware!r}; use 'ardupilot' or 'px4'")
        if not (math.isfinite(time_scale) and time_scale > 0):
            raise InputError(f"time scale must be a positive number, got {time_scale}")
        self.link = link
        self.firmware = firmware
        self.settings = settings
        self.home = tuple(home) if home is not None else DEFAULT_HOMES[firmware]
        self._home_fixed = home is not None
        self.profile = profile or FlightProfile.from_settings(settings)
        self.fly_after_upload = fly
        self.time_scale = float(time_scale)
        self.log = log
        self.on_flight_end = on_flight_end
        self.autopilot = (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if firmware == "ardupilot"
                          else mavlink.MAV_AUTOPILOT_PX4)
        self.missions: dict[int, list[MissionItem]] = {0: [], 1: [], 2: []}
        if firmware == "ardupilot":
            self.missions[0] = [self._home_item()]
        self.current = 1 if firmware == "ardupilot" else 0
        self.upload: _Upload | None = None
        self._last_upload: tuple[int, int, tuple[int, int], int] | None = None  # type, count, partner, result
        self.flight: Flight | None = None
        self.last_flight: Flight | None = None
        self.flight_logs: list[Path] = []
        self.reached: list[int] = []
        self.counts: dict[str, int] = {}
        self._t_boot = time.monotonic()
        self._next_heartbeat = 0.0
        self._flight_wall0 = 0.0
        self._flight_unix0 = 0
        self._flight_events: list[tuple[float, str, int]] = []
        self._next_position = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    # --- identity and helpers --------------------------------------------------------------------
    @property
    def system(self) -> int:
        return self.link.source_system

    @property
    def component(self) -> int:
        return self.link.source_component

    def _home_item(self) -> MissionItem:
        lat, lon, alt = self.home
        return MissionItem(seq=0, command=16, frame=0, params=(0, 0, 0, 0, lat, lon, alt))

    def _place_at(self, items: list[MissionItem]) -> None:
        """Without a given home, stand where the mission starts, as a SITL started there would: the planned
        home (ArduPilot's seq 0) or else the first item with a position; the altitude stays."""
        for k, it in enumerate(items):
            home_slot = self.firmware == "ardupilot" and k == 0
            if not home_slot and not _has_position(it.command):
                continue
            if math.isfinite(it.lat) and math.isfinite(it.lon) and (it.lat, it.lon) != (0.0, 0.0):
                alt = it.alt if home_slot and it.frame in (0, 5) and it.alt != 0 else self.home[2]
                self.home = (it.lat, it.lon, alt)
                return

    def stored(self, mission_type: int = MISSION_TYPE.MISSION) -> list[MissionItem]:
        """The committed wire items of one mission_type (a copy)."""
        return list(self.missions[int(mission_type)])

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def _send(self, msg: Any) -> None:
        self.link.send(msg)

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int) -> None:
        self._count(f"ack_{result}")
        self._send(self.link.mav.mission_ack_encode(partner[0], partner[1], result, mission_type))

    def _request(self, up: _Upload) -> None:
        now = time.monotonic()
        up.last_request = now
        seq = up.expected
        ps, pc = up.partner
        if self.firmware == "ardupilot":
            self._send(self.link.mav.mission_request_encode(ps, pc, seq, up.mission_type))
        else:
            self._send(self.link.mav.mission_request_int_encode(ps, pc, seq, up.mission_type))
        self._count("requests")

    def _mission_current(self) -> None:
        total = len(self.missions[0])
        state = (mavlink.MISSION_STATE_ACTIVE if self.flight is not None else
                 mavlink.MISSION_STATE_NO_MISSION if total == 0 else mavlink.MISSION_STATE_NOT_STARTED)
        self._send(self.link.mav.mission_current_encode(self.current, total, state, 0))

    def _heartbeat(self) -> None:
        flying = self.flight is not None
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if flying else 0)
        status = mavlink.MAV_STATE_ACTIVE if flying else mavlink.MAV_STATE_STANDBY
        self._send(self.link.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, self.autopilot, mode, 0, status))

    # --- message handling -------------------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        """React to one received message."""
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, self.system):
            self._count("ignored")
            return
        tc = getattr(msg, "target_component", None)
        if tc is not None and tc not in (0, self.component):
            self._count("ignored")
            return
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is not None:
            handler(msg, partner)

    def _on_mission_count(self, msg: Any, partner: tuple[int, int]) -> None:
        mtype, count = int(msg.mission_type), int(msg.count)
        if mtype not in self.missions:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if mtype == MISSION_TYPE.MISSION and self.flight is not None:
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
            return
        up = self.upload
        if up is not None:
            if up.partner != partner:
                self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
                return
            if self.firmware == "px4" and up.mission_type == mtype and up.count == count:
                if up.expected == 0:
                    self._request(up)  # our first request was lost; ask again
                return  # PX4 ignores a repeated COUNT once the transfer runs
            self._count("restarts")  # ArduPilot lets the same partner start over
        if count == 0:  # what naive clients send to clear; both autopilots accept it
            self._clear(mtype)
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
            self.upload = None
            return
        if count > self.settings.vehicle_capacity:
            self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, mtype)
            self.upload = None
            return
        self.upload = _Upload(mission_type=mtype, count=count, partner=partner, last_rx=time.monotonic())
        self._last_upload = None
        self._request(self.upload)

    def _on_mission_item_int(self, msg: Any, partner: tuple[int, int]) -> None:
        self._on_item(decode_item(msg), partner)

    def _on_mission_item(self, msg: Any, partner: tuple[int, int]) -> None:
        self._on_item(decode_item(msg), partner)

    def _on_item(self, item: MissionItem, partner: tuple[int, int]) -> None:
        up = self.upload
        if up is None or up.partner != partner or up.mission_type != item.mission_type:
            last = self._last_upload
            if (last is not None and last[0] == item.mission_type and last[2] == partner
                    and item.seq == last[1] - 1):
                self._ack(partner, last[3], item.mission_type)  # our ACK was lost: repeat it
            return
        if item.seq != up.expected:
            self._count("out_of_sequence")
            if self.firmware == "ardupilot":
                self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, up.mission_type)
            elif item.seq > up.expected:
                self._request(up)
            return
        home_slot = self.firmware == "ardupilot" and up.mission_type == MISSION_TYPE.MISSION and item.seq == 0
        result = None if home_slot else validate_item(item, firmware=self.firmware)
        if result is not None:
            self.upload = None
            self._last_upload = (up.mission_type, up.count, partner, result)
            self._ack(partner, result, up.mission_type)
            return
        up.items.append(item)
        up.last_rx = time.monotonic()
        up.retries = 0
        if up.expected < up.count:
            self._request(up)
            return
        items = up.items
        if self.firmware == "ardupilot" and up.mission_type == MISSION_TYPE.MISSION:
            items = [self._home_item()] + items[1:]
        self.missions[up.mission_type] = items  # all or nothing: committed only now
        self.upload = None
        self._last_upload = (up.mission_type, up.count, partner, mavlink.MAV_MISSION_ACCEPTED)
        self._count("uploads")
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, up.mission_type)
        if up.mission_type == MISSION_TYPE.MISSION:
            if not self._home_fixed:
                self._place_at(up.items)
                if self.firmware == "ardupilot":
                    self.missions[0] = [self._home_item()] + self.missions[0][1:]
            self.current = 1 if self.firmware == "ardupilot" else 0
            self._mission_current()
            if self.fly_after_upload:
                self.start_flight()

    def _on_mission_ack(self, msg: Any, partner: tuple[int, int]) -> None:
        up = self.upload
        # the ground station cancels (or otherwise ends) its upload: drop it, keep the old mission
        if (up is not None and up.partner == partner and up.mission_type == int(msg.mission_type)
                and int(msg.type) != mavlink.MAV_MISSION_ACCEPTED):
            self.upload = None
            self._count("cancelled_by_gcs")

    def _on_mission_request_list(self, msg: Any, partner: tuple[int, int]) -> None:
        mtype = int(msg.mission_type)
        if mtype not in self.missions:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        self._send(self.link.mav.mission_count_encode(partner[0], partner[1], len(self.missions[mtype]), mtype))

    def _serve(self, msg: Any, partner: tuple[int, int], *, as_int: bool) -> None:
        mtype, seq = int(msg.mission_type), int(msg.seq)
        items = self.missions.get(mtype)
        if items is None:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if seq >= len(items):
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = items[seq]
        if as_int:
            self._send(encode_item(self.link, it, target_system=partner[0], target_component=partner[1]))
        else:
            p = it.params
            self._send(self.link.mav.mission_item_encode(
                partner[0], partner[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                p[0], p[1], p[2], p[3], p[4], p[5], p[6], it.mission_type))

    def _on_mission_request_int(self, msg: Any, partner: tuple[int, int]) -> None:
        self._serve(msg, partner, as_int=True)

    def _on_mission_request(self, msg: Any, partner: tuple[int, int]) -> None:
        self._serve(msg, partner, as_int=False)

    def _clear(self, mtype: int) -> None:
        for t in (self.missions if mtype == mavlink.MAV_MISSION_TYPE_ALL else [mtype]):
            self.missions[t] = [self._home_item()] if (self.firmware == "ardupilot" and t == 0) else []
        self.current = 1 if self.firmware == "ardupilot" else 0

    def _on_mission_clear_all(self, msg: Any, partner: tuple[int, int]) -> None:
        mtype = int(msg.mission_type)
        if mtype not in self.missions and mtype != mavlink.MAV_MISSION_TYPE_ALL:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if self.flight is not None and mtype in (0, mavlink.MAV_MISSION_TYPE_ALL):
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
            return
        self._clear(mtype)
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)

    def _on_mission_set_current(self, msg: Any, partner: tuple[int, int]) -> None:
        seq = int(msg.seq)
        if 0 <= seq < len(self.missions[0]) and not (self.firmware == "ardupilot" and seq == 0):
            self.current = seq
            if self.flight is not None:
                self.flight.current = seq
                self.flight._advance_to_nav()
        self._mission_current()

    def _on_command_long(self, msg: Any, partner: tuple[int, int]) -> None:
        if int(msg.command) == mavlink.MAV_CMD_REQUEST_MESSAGE:
            self._on_request_message(msg, partner)
            return
        if int(msg.command) != mavlink.MAV_CMD_MISSION_START:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        elif self.flight is not None:
            result = mavlink.MAV_RESULT_ACCEPTED
        else:
            result = mavlink.MAV_RESULT_ACCEPTED if self.start_flight() else mavlink.MAV_RESULT_DENIED
        self._send(self.link.mav.command_ack_encode(int(msg.command), result, 0, 0, partner[0], partner[1]))

    def _on_request_message(self, msg: Any, partner: tuple[int, int]) -> None:
        """MAV_CMD_REQUEST_MESSAGE: HOME_POSITION is served (ACK, then the message); others are not."""
        wanted = int(msg.param1)
        if wanted != mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            self._send(self.link.mav.command_ack_encode(int(msg.command), mavlink.MAV_RESULT_UNSUPPORTED, 0, 0,
                                                        partner[0], partner[1]))
            return
        self._send(self.link.mav.command_ack_encode(int(msg.command), mavlink.MAV_RESULT_ACCEPTED, 0, 0,
                                                    partner[0], partner[1]))
        lat, lon, alt = self.home
        self._send(self.link.mav.home_position_encode(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0))

    # --- flight -----------------------------------------------------------------------------------
    def start_flight(self) -> bool:
        """Fly the stored mission from the current item; False when there is nothing to fly."""
        items = self.missions[0]
        start = max(self.current, 1 if self.firmware == "ardupilot" else 0)
        if not any(it.command in NAV_COMMANDS for it in items[start:]):
            return False
        self.flight = Flight(items, home=self.home, profile=self.profile, start=start, firmware=self.firmware)
        self.reached = []
        self._flight_wall0 = time.monotonic()
        self._flight_unix0 = time.time_ns()
        self._flight_events = []
        self._next_position = 0.0
        return True

    def _position(self) -> None:
        f = self.flight
        assert f is not None
        p = f.track[-1]
        hdg = int(round(math.degrees(math.atan2(p.ve, p.vn)) % 360 * 100)) if (p.ve or p.vn) else 65535
        self._send(self.link.mav.global_position_int_encode(
            int((time.monotonic() - self._t_boot) * 1000) & 0xFFFFFFFF,
            int(round(p.lat * 1e7)), int(round(p.lon * 1e7)), int(round(p.alt * 1000)),
            int(round(p.rel_alt * 1000)), int(round(p.vn * 100)), int(round(p.ve * 100)),
            int(round(-p.vu * 100)), hdg))

    def _fly(self, now: float) -> None:
        f = self.flight
        assert f is not None
        target = (now - self._flight_wall0) * self.time_scale
        dt = 0.1
        while not f.done and f.t + dt <= target:
            for kind, seq in f.step(dt):
                self._flight_events.append((f.t, kind, seq))
                if kind == "reached":
                    self.reached.append(seq)
                    self._send(self.link.mav.mission_item_reached_encode(seq))
                else:
                    self.current = min(seq, max(len(self.missions[0]) - 1, 0))
                    self._mission_current()
        if now >= self._next_position or f.done:
            self._next_position = now + 0.1
            self._position()
        if f.done:
            path = self._write_track(f)
            self.last_flight = f
            self.flight = None
            self._mission_current()
            if self.on_flight_end is not None:
                self.on_flight_end(path)

    def _write_track(self, f: Flight) -> Path | None:
        if self.log is False:
            return None
        path = default_flight_log() if self.log is None or self.log is True else Path(self.log)
        write_track_mcap(f.track, path, start_ns=self._flight_unix0, events=self._flight_events, home=self.home,
                         plan=plan_from_wire(self.missions, firmware=self.firmware), metadata={
            "firmware": self.firmware, "home": ",".join(map(repr, self.home)),
            "cruise_speed": repr(self.profile.cruise_speed), "climb_speed": repr(self.profile.climb_speed),
            "descent_speed": repr(self.profile.descent_speed), "time_scale": repr(self.time_scale),
            "reached": ",".join(map(str, f.reached))})
        self.flight_logs.append(path)
        return path

    # --- timers and loop --------------------------------------------------------------------------
    def tick(self, now: float | None = None) -> None:
        """Periodic work: heartbeat, re-requests, stalled-transfer handling, flight."""
        now = time.monotonic() if now is None else now
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self._heartbeat()
            self._mission_current()
            if self.flight is None:  # on the ground at home: ground stations want a position anyway
                lat, lon, alt = self.home
                self._send(self.link.mav.global_position_int_encode(
                    int((now - self._t_boot) * 1000) & 0xFFFFFFFF, int(round(lat * 1e7)), int(round(lon * 1e7)),
                    int(round(alt * 1000)), 0, 0, 0, 0, 65535))
        up = self.upload
        if up is not None:
            if self.firmware == "ardupilot" and now - up.last_rx >= self.settings.vehicle_upload_timeout:
                self.upload = None
                self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            elif now - up.last_request >= self.settings.item_timeout:
                up.retries += 1
                if self.firmware == "px4" and up.retries > self.settings.max_retries:
                    self.upload = None  # dropped without a word, as MAVSDK-based vehicles do
                    self._count("dropped")
                else:
                    self._request(up)
        if self.flight is not None:
            self._fly(now)

    def poll(self, timeout: float = 0.02) -> None:
        """Handle what arrives within ``timeout`` seconds, then do the periodic work."""
        msg = self.link.recv(timeout=timeout)
        while msg is not None:
            self.handle(msg)
            msg = self.link.recv(timeout=0.0)
        self.tick()

    def run(self, *, until: Callable[[], bool] | None = None) -> None:
        """Serve the link until `stop` is called (or ``until()`` is true)."""
        while not self._stop.is_set() and not (until is not None and until()):
            self.poll(0.005 if self.flight is not None or self.upload is not None else 0.02)

    def _run_thread(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # surfaced by stop() so a test sees it
            self.error = exc

    def start(self) -> SimVehicle:
        """Run in a daemon thread."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._run_thread, name=f"SimVehicle-{self.firmware}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (and re-raise an error it hit)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        if self.error is not None:
            err, self.error = self.error, None
            raise err

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
