"""Kinematic flight of a stored mission, within horizontal speed and climb/descent limits, and its MCAP track.

Each leg is a straight 3-D line flown at the largest constant velocity that keeps the horizontal speed
≤ the cruise speed, the climb rate ≤ the climb speed and the descent rate ≤ the descent speed (the
slowest axis sets the leg's duration). Positions live in a local east-north-up frame around home
(WGS 84 radii of curvature at home's latitude: exact to well below a millimetre per metre over a
city), the terrain is flat at home's altitude, and the vehicle starts on the ground at home.

Commands flown: NAV_WAYPOINT (param1 = hold seconds; lat/lon 0 = where it is), NAV_LOITER_TIME
(param1 seconds), NAV_TAKEOFF / NAV_VTOL_TAKEOFF (vertical climb), NAV_LAND / NAV_VTOL_LAND (fly over,
then descend), NAV_RETURN_TO_LAUNCH (home at the current height, then land) and DO_CHANGE_SPEED
(param1 0/1 horizontal, 2 climb, 3 descent; param2 m/s, capped by the profile's limits, −1 = back to
the profile). Other commands are passed over.

DO items run when the firmware runs them: PX4 after the preceding NAV item is reached, ArduPilot as
soon as the NAV item before them becomes active (so ArduPilot's speed for the leg to waypoint j sits
after j in the mission, as `missionplanner.mission.builder` places it).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from missionplanner.errors import InputError
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.runlog import SCHEMAS
from missionplanner.settings import DEFAULT, Settings

__all__ = [
    "FLIGHTS_DIR",
    "LOCATION_FIX_SCHEMA",
    "Flight",
    "FlightProfile",
    "TrackPoint",
    "default_flight_log",
    "write_track_mcap",
]

FLIGHTS_DIR = Path("sim_logs") / "flights"

_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3

NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME = 16, 17, 18, 19
NAV_RTL, NAV_LAND, NAV_TAKEOFF, NAV_VTOL_TAKEOFF, NAV_VTOL_LAND = 20, 21, 22, 84, 85
DO_CHANGE_SPEED = 178
NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_RTL,
                          NAV_LAND, NAV_TAKEOFF, NAV_VTOL_TAKEOFF, NAV_VTOL_LAND})


@dataclass(frozen=True)
class FlightProfile:
    """Speed limits of the simulated vehicle, m/s (defaults: the paper's v_xy, v_z,up, v_z,down)."""

    cruise_speed: float = DEFAULT.cruise_speed
    climb_speed: float = DEFAULT.climb_speed
    descent_speed: float = DEFAULT.descent_speed

    def __post_init__(self) -> None:
        for name in ("cruise_speed", "climb_speed", "descent_speed"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"flight profile: {name} must be a positive speed in m/s, got {v}")

    @classmethod
    def from_settings(cls, settings: Settings = DEFAULT) -> FlightProfile:
        return cls(settings.cruise_speed, settings.climb_speed, settings.descent_speed)


@dataclass(frozen=True)
class TrackPoint:
    """One sample of the flown track: time since start (s), position, velocity (m/s, east/north/up)."""

    t: float
    lat: float
    lon: float
    alt: float  # AMSL, m
    rel_alt: float  # above home, m
    ve: float
    vn: float
    vu: float
    seq: int  # current mission item


class _ENU:
    """Local east/north metres around a geodetic origin (tangent-plane approximation)."""

    def __init__(self, lat0: float, lon0: float) -> None:
        s = math.sin(math.radians(lat0))
        w = math.sqrt(1 - _WGS84_E2 * s * s)
        m = _WGS84_A * (1 - _WGS84_E2) / w**3  # meridional radius
        n = _WGS84_A / w  # prime-vertical radius
        self.lat0, self.lon0 = lat0, lon0
        self.kn = math.radians(1) * m
        self.ke = math.radians(1) * n * math.cos(math.radians(lat0))

    def to_en(self, lat: float, lon: float) -> tuple[float, float]:
        return (lon - self.lon0) * self.ke, (lat - self.lat0) * self.kn

    def to_latlon(self, e: float, n: float) -> tuple[float, float]:
        return self.lat0 + n / self.kn, self.lon0 + e / self.ke


class Flight:
    """A stepper that flies wire mission items from ``start`` (seq 1 for ArduPilot, whose 0 is home).

    Parameters
    ----------
    items
        The vehicle's stored wire items.
    home
        (lat, lon, alt AMSL) of home; the vehicle starts there on the ground.
    profile
        Speed limits.
    start
        Seq of the first item to fly.
    firmware
        ``"ardupilot"`` (the default, as everywhere in both packages: `MissionPlan`, the mission builder,
        `SimVehicle`, the commands) or ``"px4"``: when the DO items run (see the module doc).

    Examples
    --------
    A 20 m take-off, a waypoint 100 m north and a landing at 10 m/s:

    >>> from missionplanner.mission.items import MissionItem
    >>> items = [MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 0, 0, 20)),
    ...          MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 60.1709, 24.94, 20)),
    ...          MissionItem(seq=2, command=21, params=(0, 0, 0, 0, 0, 0, 0))]
    >>> flight = Flight(items, home=(60.17, 24.94, 10.0), profile=FlightProfile(cruise_speed=10))
    >>> track = flight.run(dt=0.1)
    >>> flight.reached, round(track[-1].rel_alt, 6), round(track[-1].t, 1)
    ([0, 1, 2], 0.0, 40.0)
    """

    def __init__(self, items: Sequence[MissionItem], *, home: tuple[float, float, float],
                 profile: FlightProfile = FlightProfile(), start: int = 0, firmware: str = "ardupilot") -> None:
        if firmware not in ("ardupilot", "px4"):
            raise InputError(f"unknown firmware {firmware!r}; use 'ardupilot' or 'px4'")
        self.firmware = firmware
        self._ran: set[int] = set()  # DO items already run ahead of their turn (ArduPilot)
        self.items = list(items)
        self.home = home
        self.profile = profile
        self.enu = _ENU(home[0], home[1])
        self.e = self.n = self.u = 0.0
        self.t = 0.0
        self.current = start
        self.reached: list[int] = []
        self.events: list[tuple[str, int]] = []
        self.speed_h, self.speed_up, self.speed_dn = profile.cruise_speed, profile.climb_speed, profile.descent_speed
        self._targets: list[tuple[float, float, float]] | None = None
        self._hold = 0.0
        self._pending_hold = 0.0
        self.track: list[TrackPoint] = []
        self._record(0.0, 0.0, 0.0)
        self.done = False
        self._advance_to_nav()

    # --- mission logic -----------------------------------------------------------------------
    def _alt_of(self, item: MissionItem) -> float:
        """Height above home of an item's z (flat terrain at home)."""
        if item.frame in (0, 5):
            return item.alt - self.home[2]
        return item.alt

    def _xy_of(self, item: MissionItem) -> tuple[float, float]:
        lat, lon = item.lat, item.lon
        if math.isnan(lat) or math.isnan(lon) or (lat == 0 and lon == 0):
            return self.e, self.n
        return self.enu.to_en(lat, lon)

    def _apply_do(self, item: MissionItem) -> None:
        if item.command == DO_CHANGE_SPEED:
            kind, speed = int(item.params[0]), item.params[1]
            reset = not math.isfinite(speed) or speed <= 0
            p = self.profile
            if kind in (0, 1):
                self.speed_h = p.cruise_speed if reset else min(speed, p.cruise_speed)
            elif kind == 2:
                self.speed_up = p.climb_speed if reset else min(speed, p.climb_speed)
            elif kind == 3:
                self.speed_dn = p.descent_speed if reset else min(speed, p.descent_speed)

    def _advance_to_nav(self) -> None:
        """Run DO commands up to the next NAV command and plan its targets."""
        while self.current < len(self.items) and self.items[self.current].command not in NAV_COMMANDS:
            if self.current not in self._ran:
                self._apply_do(self.items[self.current])
            self.current += 1
            self.events.append(("current", self.current))
        if self.current >= len(self.items):
            self.done = True
            self._targets = None
            return
        it = self.items[self.current]
        c = it.command
        if self.firmware == "ardupilot":
            k = self.current + 1
            while k < len(self.items) and self.items[k].command not in NAV_COMMANDS:
                if k not in self._ran:
                    self._apply_do(self.items[k])
                    self._ran.add(k)
                k += 1
        if c in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF):
            self._targets = [(self.e, self.n, max(self.u, self._alt_of(it)))]
        elif c in (NAV_LAND, NAV_VTOL_LAND):
            e, n = self._xy_of(it)
            self._targets = [(e, n, self.u), (e, n, 0.0)]
        elif c == NAV_RTL:
            self._targets = [(0.0, 0.0, self.u), (0.0, 0.0, 0.0)]
        else:
            e, n = self._xy_of(it)
            self._targets = [(e, n, self._alt_of(it))]
        self._pending_hold = it.params[0] if c in (NAV_WAYPOINT, NAV_LOITER_TIME) and it.params[0] > 0 else 0.0

    def _arrive(self) -> None:
        seq = self.current
        self.reached.append(seq)
        self.events.append(("reached", seq))
        self.current += 1
        self.events.append(("current", self.current))
        self._advance_to_nav()

    # --- kinematics ------------------------------------------------------------------------------
    def _record(self, ve: float, vn: float, vu: float, t: float | None = None) -> None:
        lat, lon = self.enu.to_latlon(self.e, self.n)
        self.track.append(TrackPoint(self.t if t is None else t, lat, lon, self.home[2] + self.u, self.u,
                                     ve, vn, vu, self.current))

    def step(self, dt: float) -> list[tuple[str, int]]:
        """Fly ``dt`` seconds; returns the events ("reached", seq) and ("current", seq) that happened."""
        self.events = []
        left = dt
        ve = vn = vu = 0.0
        while left > 1e-12 and not self.done:
            if self._hold > 0:
                used = min(self._hold, left)
                self._hold -= used
                left -= used
                ve = vn = vu = 0.0
                if self._hold > 0:
                    break
                continue
            assert self._targets is not None
            te, tn, tu = self._targets[0]
            de, dn, du = te - self.e, tn - self.n, tu - self.u
            dh = math.hypot(de, dn)
            need = max(dh / self.speed_h, du / self.speed_up if du > 0 else -du / self.speed_dn)
            if need <= left:
                if need > 0:
                    ve, vn, vu = de / need, dn / need, du / need
                self.e, self.n, self.u = te, tn, tu
                left -= need
                if left > 1e-9:  # the exact corner, so the track shows every waypoint it passed
                    self._record(ve, vn, vu, t=self.t + dt - left)
                self._targets.pop(0)
                if not self._targets:
                    if self._pending_hold > 0:
                        self._hold, self._pending_hold = self._pending_hold, 0.0
                        self._targets = [(te, tn, tu)]  # hold in place, then arrive
                        ve = vn = vu = 0.0
                        continue
                    self._arrive()
                continue
            f = left / need
            ve, vn, vu = de / need, dn / need, du / need
            self.e += de * f
            self.n += dn * f
            self.u += du * f
            left = 0.0
        self.t += dt - max(0.0, left) if self.done else dt
        self._record(ve, vn, vu)
        return self.events

    def run(self, *, dt: float = 0.1, max_time: float = 24 * 3600.0) -> list[TrackPoint]:
        """Fly to the end of the mission (or ``max_time`` seconds) and return the track."""
        while not self.done and self.t < max_time:
            self.step(dt)
        return self.track


# --- MCAP track log ------------------------------------------------------------------------------

#: JSON schema of foxglove.LocationFix, as the run and flight logs write it (`missionplanner.runlog`).
LOCATION_FIX_SCHEMA: dict[str, Any] = SCHEMAS["foxglove.LocationFix"]


def default_flight_log(folder: os.PathLike[str] | str = FLIGHTS_DIR) -> Path:
    """``sim_logs/flights/flight-YYYYmmdd-HHMMSS-ffffff.mcap`` (relative to the working directory)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime()) + f"-{int(time.time() * 1e6) % 1_000_000:06d}"
    return Path(folder) / f"flight-{stamp}.mcap"


def write_track_mcap(track: Sequence[TrackPoint], path: os.PathLike[str] | str, *, start_ns: int,
                     events: Sequence[tuple[float, str, int]] = (), metadata: dict[str, str] | None = None,
                     home: tuple[float, float, float] | None = None,
                     plan: MissionPlan | None = None) -> Path:
    """Write a flown track as a flight log (`missionplanner.runlog.FlightLogWriter`): ``/vehicle/home``
    and ``/vehicle/location`` (foxglove.LocationFix, JSON, altitude AMSL) and ``/vehicle/mission``
    (reached/current events), chunked with indexes and a summary.

    Parameters
    ----------
    track
        Track points; their ``t`` is added to ``start_ns`` for the log time.
    path
        Output file; written to a temporary name in the same folder, then renamed.
    start_ns
        Unix time of t = 0, nanoseconds.
    events
        (t, "reached" | "current", seq).
    metadata
        Written as an MCAP metadata record ``flight``.
    home
        (lat, lon, alt AMSL) of home, so readers get heights above home.
    plan
        The mission the vehicle held (``/vehicle/mission_plan``), so the log replays on its own.
    """
    from missionplanner.runlog import FlightLogWriter  # mcap only when a log is written

    t0 = start_ns * 1e-9
    rows: list[tuple[float, int, Any]] = [(p.t, 0, p) for p in track]
    rows += [(t, 1, (kind, seq)) for t, kind, seq in events]
    rows.sort(key=lambda r: (r[0], r[1]))
    with FlightLogWriter(Path(path)) as log:
        if metadata:
            log.metadata("flight", {k: str(v) for k, v in metadata.items()})
        if home is not None:
            log.log_home(*home, t=t0)
        if plan is not None:
            log.log_mission(plan, t0)
        for t, kind, row in rows:
            if kind == 0:
                log.log_fix(row.lat, row.lon, row.alt, t0 + t)
            elif row[0] == "reached":
                log.log_mission_reached(row[1], t0 + t)
            else:
                log.log_mission_current(row[1], t0 + t)
    return Path(path)
