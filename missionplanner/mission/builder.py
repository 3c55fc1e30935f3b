"""From the chosen path to a flyable MAVLink mission (issue 5).

`build_mission` turns a dense, equidistant local path (start on the ground or a roof, a vertical climb
to the minimum flight height, the cruise, a vertical descent over the goal) into a `MissionPlan`:

* a vertical take-off (NAV_TAKEOFF, or NAV_VTOL_TAKEOFF for a VTOL) over the start to the first cruise
  altitude, cruise NAV_WAYPOINTs, a last waypoint straight above the goal and NAV_LAND / NAV_VTOL_LAND;
* altitude relative to home (frame 3, the default; home is where the vehicle takes off, so the
  altitude is z − ``start_alt``) or AMSL (frame 0) given ``home_amsl``;
* first every cruise point is raised, by at most the tolerance, to the floor its two adjacent legs
  need (z_f,min — the curve only approaches its locked control points — and the height map under
  those legs, sampled at every grid-line crossing: planner samples can sit a few dm inside a roof
  edge); a deeper dip is a `PlanningError` saying where;
* as few waypoints as possible: greedy farthest reach (galloping then binary search) along the dense
  path, accepting a straight leg only if every dense point it replaces lies within
  ``settings.waypoint_tolerance`` (3-D) **and** the leg itself, sampled every
  ``settings.sample_spacing`` height-map cells and at every grid-line crossing, stays above the
  minimum flight height, above the height map F_H (eq. 10, bilinear as the planner samples it) and
  under the ceiling;
* speeds within the profile: a sloped leg's vertical speed at the commanded ground speed is
  ``v · |dz| / horizontal length``; where that exceeds the climb or descent rate the leg gets a lower
  ground speed through DO_CHANGE_SPEED (speed type 1), and a leg that would need less than
  ``settings.min_leg_speed`` is split into a vertical and a level part. ArduPilot also gets speed types
  2 and 3 (climb, descent) so its vertical legs fly at the profile's rates; PX4 ignores those, so its
  vertical legs fly at MPC_* parameters, and the report says which to set;
* firmware conventions: DO items run at different moments — ArduPilot starts the DO items that follow
  a NAV item as soon as that NAV item becomes active (so the speed for the leg ending at waypoint j is
  placed after j), PX4 runs them after the preceding waypoint is reached (placed before j).
  `MissionPlan.wire_items` adds ArduPilot's home at seq 0;
* an inclusion fence of the operating box, optional exclusion boxes around the tallest buildings the
  path does not cross, and rally points over start and goal.

`check_rate_limits` re-derives every leg's speeds from the items alone (as the firmware would fly
them) and is run on every build; `px4_feasibility` lists what PX4's mission checks would reject.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pyproj import Geod
from scipy import ndimage

from missionplanner.errors import InputError, PlanningError
from missionplanner.grids import MapSet
from missionplanner.mission.files import export_mission, fence_items, has_location, rally_items
from missionplanner.mission.items import FIRMWARES, MAV_CMD, MAV_FRAME, MissionItem, MissionPlan
from missionplanner.mission.profiles import VehicleProfile, vehicle_profile
from missionplanner.settings import DEFAULT, Settings

__all__ = [
    "LegRate",
    "MissionBuild",
    "MissionReport",
    "build_mission",
    "check_rate_limits",
    "export_mission",
    "px4_feasibility",
]

VEHICLES = ("copter", "vtol")
ALTITUDE_FRAMES = ("relative", "amsl")
_TAKEOFF = {"copter": MAV_CMD.NAV_TAKEOFF, "vtol": MAV_CMD.NAV_VTOL_TAKEOFF}
_LAND = {"copter": MAV_CMD.NAV_LAND, "vtol": MAV_CMD.NAV_VTOL_LAND}
_TAKEOFFS = (MAV_CMD.NAV_TAKEOFF, MAV_CMD.NAV_VTOL_TAKEOFF)
_LANDS = (MAV_CMD.NAV_LAND, MAV_CMD.NAV_VTOL_LAND)
#: DO_CHANGE_SPEED param1 values.
SPEED_GROUND, SPEED_CLIMB, SPEED_DESCENT = 1, 2, 3
#: PX4 defaults that fly the vertical legs (PX4 ignores speed types 2 and 3): take-off speed, climb and
#: descent in missions, landing speed near the ground.
PX4_VERTICAL_DEFAULTS = {"MPC_TKO_SPEED": 1.5, "MPC_Z_V_AUTO_UP": 3.0, "MPC_Z_V_AUTO_DN": 1.5,
                         "MPC_LAND_SPEED": 0.7}
# Allowance for the wire encoding (lat/lon × 1e7 ≈ 1 cm, float32 altitude): speeds are computed as if
# each leg were this much shorter horizontally and taller vertically, then floored to cm/s.
_WIRE_H, _WIRE_Z = 0.05, 0.01
_VERTICAL = 1e-3  # m: a leg with less horizontal length than this is vertical
_GEOD = Geod(ellps="WGS84")


@dataclass(frozen=True)
class LegRate:
    """One leg between two positional mission items, as the firmware flies it.

    ``ground_speed`` is the commanded horizontal speed (NaN for a vertical leg, flown at the vehicle's
    vertical limit ``vertical_rate``); ``limit`` is the profile's climb or descent rate.
    """

    index: int
    kind: str
    start_seq: int
    end_seq: int
    horizontal: float
    vertical: float
    ground_speed: float
    vertical_rate: float
    limit: float
    note: str = ""

    @property
    def ok(self) -> bool:
        return self.vertical_rate <= self.limit * (1 + 1e-9)


@dataclass
class MissionReport:
    """What the builder did and what the operator should know."""

    waypoint_count: int
    item_count: int
    dense_points: int
    max_deviation: float
    tolerance: float
    max_height: float
    legs: list[LegRate]
    firmware: str
    vehicle: str
    profile: VehicleProfile
    altitude_frame: str
    split_legs: int = 0
    slowed_legs: int = 0
    warnings: list[str] = field(default_factory=list)
    px4_flags: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """Plain values for logs and ``--json``; NaN (a vertical leg's ground speed) becomes None."""
        d = asdict(self)
        d["legs"] = [{k: (None if isinstance(v, float) and math.isnan(v) else v)
                      for k, v in dict(asdict(leg), ok=leg.ok).items()} for leg in self.legs]
        return d


@dataclass
class MissionBuild:
    """A built mission: the plan, its report and the flown polyline in local metres.

    ``waypoints`` runs start, take-off top, cruise waypoints, landing top, goal, shape (M, 3).
    """

    plan: MissionPlan
    report: MissionReport
    waypoints: NDArray[np.float64]


# --- geometry helpers ------------------------------------------------------------------------------

def _segment_distance(points: NDArray[np.float64], a: NDArray[np.float64],
                      b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of each point to the segment a–b (3-D)."""
    ab = b - a
    den = float(ab @ ab)
    t = np.zeros(len(points)) if den == 0 else np.clip((points - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _polyline_distance(points: NDArray[np.float64], poly: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of each point to the nearest segment of a polyline, one vectorised pass (K × M)."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    rel = points[:, None, :] - a[None, :, :]
    t = np.where(den > 0, np.einsum("kij,ij->ki", rel, ab) / np.where(den > 0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(rel - t[..., None] * ab[None], axis=2)
    return d.min(axis=1)


def _where(frame: Any, p: NDArray[np.float64]) -> str:
    lat, lon, _ = frame.to_geodetic(p[0], p[1], p[2])
    return f"lat {float(lat):.6f}, lon {float(lon):.6f}, z {p[2]:.1f} m (local x {p[0]:.1f}, y {p[1]:.1f})"


def _floor_speed(v: float) -> float:
    return math.floor(v * 100.0 + 1e-9) / 100.0


def _allowed_speed(h: float, dz: float, profile: VehicleProfile) -> float:
    """Largest ground speed (cm/s resolution) that keeps a leg's vertical speed within the profile."""
    if abs(dz) < 1e-9:
        return profile.cruise_speed
    v = profile.vertical_limit(dz) * max(h - _WIRE_H, 0.0) / (abs(dz) + _WIRE_Z)
    return min(profile.cruise_speed, _floor_speed(v))


def leg_samples(a: NDArray[np.float64], b: NDArray[np.float64], *, spacing: float,
                resolution: tuple[float, float]) -> NDArray[np.float64]:
    """Points along each leg a[i]–b[i] (shapes (n, 3) → (n, L, 3)): every ``spacing`` m, where the leg
    crosses a grid line of the 2-D maps (the kinks of the bilinear height map, so a roof edge between
    two samples is not missed), and halfway between those (a bilinear cell can bulge inside)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    d = b - a
    n_lin = max(int(math.ceil(float(np.linalg.norm(d, axis=1).max(initial=0.0)) / spacing)), 1) + 1
    parts = [np.broadcast_to(np.linspace(0.0, 1.0, n_lin), (len(a), n_lin))]
    for axis, res in zip((0, 1), resolution, strict=True):
        lo = np.minimum(a[:, axis], b[:, axis])
        n_cross = int(np.ceil(float(np.abs(d[:, axis]).max(initial=0.0)) / res)) + 1
        k = np.floor(lo / res)[:, None] + 1 + np.arange(n_cross)[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (k * res - a[:, axis, None]) / d[:, axis, None]
        parts.append(np.where(np.isfinite(t) & (t > 0) & (t < 1), t, 0.0))
    t = np.sort(np.concatenate(parts, axis=1), axis=1)
    t = np.concatenate([t, (t[:, 1:] + t[:, :-1]) / 2], axis=1)
    return a[:, None, :] + t[..., None] * d[:, None, :]


class _LegChecker:
    """The leg test of the waypoint reduction: deviation from the dense path, minimum height, height
    map, ceiling and the slowest speed, each vectorised over the leg's samples."""

    def __init__(self, *, orig: NDArray[np.float64], pts: NDArray[np.float64], maps: Any, z_min: float,
                 ceiling: float, tol: float, spacing: float, profile: VehicleProfile,
                 min_speed: float) -> None:
        self.orig, self.pts, self.maps = orig, pts, maps
        self.z_min, self.ceiling, self.tol, self.spacing = z_min, ceiling, tol, spacing
        self.profile, self.min_speed = profile, min_speed

    def samples(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        s = leg_samples(a, b, spacing=self.spacing, resolution=self.maps.height.spec.resolution[:2])[0]
        return s[np.argsort(np.linalg.norm(s - a, axis=1), kind="stable")]

    def straight(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> str | None:
        """Why the straight leg a–b breaks a map constraint (None if it does not)."""
        s = self.samples(a, b)
        low = s[:, 2] < self.z_min - 1e-6
        if low.any():
            return f"below the minimum flight height {self.z_min:g} m at {_where(self.maps.frame, s[low][0])}"
        top = self.maps.height.sample(s)
        hit = s[:, 2] < top - 1e-6
        if hit.any():
            k = int(np.argmax(hit))
            return (f"inside a building (height map {top[k]:.1f} m) at {_where(self.maps.frame, s[k])}")
        high = s[:, 2] > self.ceiling + 1e-6
        if high.any():
            return f"above the ceiling {self.ceiling:g} m at {_where(self.maps.frame, s[high][0])}"
        return None

    def too_steep(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
        h = float(np.hypot(*(b - a)[:2]))
        return h > _VERTICAL and _allowed_speed(h, float(b[2] - a[2]), self.profile) < self.min_speed

    def valid(self, i: int, j: int) -> bool:
        a, b = self.pts[i], self.pts[j]
        if j > i + 1 and _segment_distance(self.orig[i + 1:j], a, b).max() > self.tol:
            return False
        return not self.too_steep(a, b) and self.straight(a, b) is None


def _vertical_column(path: NDArray[np.float64], *, tol: float, z_min: float, min_climb: float,
                     frame: Any, what: str) -> tuple[int, float]:
    """The vertical take-off (or, on the reversed path, landing) column: the last index still within
    ``tol`` horizontally of the end point, and the column's top (lifted to z_min when the end point is
    below it, at least ``min_climb`` above the end point)."""
    h = np.hypot(path[:, 0] - path[0, 0], path[:, 1] - path[0, 1])
    out = np.nonzero(h > tol)[0]
    i = int(out[0]) - 1 if out.size else len(path) - 1
    top = float(path[: i + 1, 2].max())
    if path[0, 2] < z_min:
        if top < z_min - tol:
            raise PlanningError(
                f"the path leaves the vertical {what} column at z {top:.1f} m, below the minimum flight "
                f"height {z_min:g} m minus the tolerance {tol:g} m, at {_where(frame, path[i])}; "
                "plan with locked take-off/landing control points (paper III-D1)")
        top = max(top, z_min)
    return i, max(top, float(path[0, 2]) + min_climb)


def _clearance_floor(pts: NDArray[np.float64], *, maps: Any, z_min: float, spacing: float
                     ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Per point, the lowest z at which both legs to its neighbours clear z_min and the height map
    (sampled every ``spacing`` m along the legs, all legs in one call), and whether a building sets it."""
    seg = leg_samples(pts[:-1], pts[1:], spacing=spacing, resolution=maps.height.spec.resolution[:2])
    seg_top = maps.height.sample(seg).max(axis=1)
    near = np.full(len(pts), -np.inf)
    near[:-1] = seg_top
    near[1:] = np.maximum(near[1:], seg_top)
    return np.maximum(near, z_min), near > z_min


def _reduce(checker: _LegChecker, frame: Any) -> tuple[list[NDArray[np.float64]], int]:
    """Greedy farthest reach over ``checker.pts``: returns the kept points (with vertical/level corners
    where a leg is too steep to fly slowly enough) and the number of split legs."""
    n = len(checker.pts)
    kept = [checker.pts[0]]
    splits = 0
    a = 0
    while a < n - 1:
        if not checker.valid(a, a + 1):
            p, q = checker.pts[a], checker.pts[a + 1]
            reason = checker.straight(p, q)
            if reason is None and checker.too_steep(p, q):
                # climb first, or fly level first when descending: the corner is the higher one
                corner = np.array([p[0], p[1], q[2]]) if q[2] > p[2] else np.array([q[0], q[1], p[2]])
                dev = float(_segment_distance(corner[None], checker.orig[a], checker.orig[a + 1])[0])
                reason = (checker.straight(p, corner) or checker.straight(corner, q)
                          or (f"a leg too steep to fly at {checker.min_speed:g} m/s cannot be split within "
                              f"the tolerance ({dev:.2f} m) at {_where(frame, p)}"
                              if dev > checker.tol else None))
                if reason is None:
                    kept += [corner, q]
                    splits += 1
                    a += 1
                    continue
            raise PlanningError(f"the path cannot be turned into valid mission legs even at full density: "
                                f"leg {a}→{a + 1} is {reason or 'invalid'}")
        lo, step = a + 1, 2
        hi = None
        while hi is None:
            probe = a + step
            if probe >= n - 1:
                probe = n - 1
                if checker.valid(a, probe):
                    lo = probe
                else:
                    hi = probe
                break
            if checker.valid(a, probe):
                lo, step = probe, step * 2
            else:
                hi = probe
        if hi is not None:
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if checker.valid(a, mid):
                    lo = mid
                else:
                    hi = mid
        kept.append(checker.pts[lo])
        a = lo
    return kept, splits


# --- fence ------------------------------------------------------------------------------------------

def _exclusion_boxes(maps: Any, flown: NDArray[np.float64], count: int, margin: float,
                     spacing: float) -> list[tuple[float, float, float, float]]:
    """Footprint boxes (x0, y0, x1, y1, local m) of the ``count`` tallest buildings whose box, grown by
    ``margin``, the flown path never crosses (a fence excludes every altitude)."""
    if count <= 0:
        return []
    labels, n = ndimage.label(np.asarray(maps.buildings, dtype=bool))
    if n == 0:
        return []
    heights = ndimage.maximum(maps.height.data, labels, index=np.arange(1, n + 1))
    slices = ndimage.find_objects(labels)
    rx, ry = maps.height.spec.resolution[:2]
    lx, ly = maps.frame.size[:2]
    seg = [flown[k] + np.linspace(0, 1, max(int(np.linalg.norm(flown[k + 1] - flown[k]) / spacing), 1) + 1)[:, None]
           * (flown[k + 1] - flown[k]) for k in range(len(flown) - 1)]
    xy = np.concatenate(seg)[:, :2]
    boxes = []
    for k in np.argsort(-np.asarray(heights), kind="stable"):
        sx, sy = slices[k]
        box = (max(sx.start * rx - rx / 2 - margin, 0.0), max(sy.start * ry - ry / 2 - margin, 0.0),
               min((sx.stop - 1) * rx + rx / 2 + margin, lx), min((sy.stop - 1) * ry + ry / 2 + margin, ly))
        inside = ((xy[:, 0] >= box[0]) & (xy[:, 0] <= box[2]) & (xy[:, 1] >= box[1]) & (xy[:, 1] <= box[3]))
        if not inside.any():
            boxes.append(box)
        if len(boxes) == count:
            break
    return boxes


def _box_polygon(frame: Any, box: tuple[float, float, float, float]) -> list[tuple[float, float]]:
    """Corners of a local box as (lat, lon), clockwise seen from above (QGroundControl's winding)."""
    x0, y0, x1, y1 = box
    lat, lon, _ = frame.to_geodetic(np.array([x0, x0, x1, x1]), np.array([y0, y1, y1, y0]), 0.0)
    return [(float(a), float(b)) for a, b in zip(lat, lon, strict=True)]


# --- rate check and PX4 flags ------------------------------------------------------------------------

def _speed_item(seq: int, speed_type: int, speed: float) -> MissionItem:
    return MissionItem(seq=seq, command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION,
                       params=(speed_type, speed, -1, 0, 0, 0, 0))


def check_rate_limits(plan: MissionPlan, *, profile: str | VehicleProfile = "paper") -> list[LegRate]:
    """Every leg's vertical speed as the firmware flies the plan, against the profile's limits.

    The legs are derived from the items alone: positions from lat/lon (WGS84 geodesic) and altitude,
    the commanded ground speed from DO_CHANGE_SPEED type 1 (``plan.cruise_speed`` before the first),
    applied when the firmware applies it (ArduPilot: DO items after NAV item j, PX4: before it, take
    effect for the leg ending at j). A leg with no horizontal length flies at the vehicle's vertical
    limit: for ArduPilot the last speed type 2/3 value, else (and always for PX4, which ignores
    types 2/3) the vehicle is assumed to be configured to the profile — the leg's ``note`` says so.
    A ``LegRate`` whose ``ok`` is False breaks the limits.
    """
    prof = vehicle_profile(profile)
    items = plan.mission
    home_alt = plan.home[2] if plan.home is not None else 0.0
    nav = [k for k, it in enumerate(items) if has_location(it.command)]
    groups: dict[int, list[MissionItem]] = {}
    for pos, k in enumerate(nav):
        if plan.firmware == "ardupilot":
            end = nav[pos + 1] if pos + 1 < len(nav) else len(items)
            groups[k] = [it for it in items[k + 1:end] if it.command == MAV_CMD.DO_CHANGE_SPEED]
        else:
            start = nav[pos - 1] + 1 if pos > 0 else 0
            groups[k] = [it for it in items[start:k] if it.command == MAV_CMD.DO_CHANGE_SPEED]

    def amsl(it: MissionItem) -> float:
        return it.alt if it.frame in (MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_INT) else home_alt + it.alt

    speed = float(plan.cruise_speed)
    vlim: dict[int, float | None] = {SPEED_CLIMB: None, SPEED_DESCENT: None}
    if plan.home is not None:
        prev = (plan.home[0], plan.home[1], home_alt)
    else:
        prev = (items[nav[0]].lat, items[nav[0]].lon, home_alt) if nav else (math.nan, math.nan, home_alt)
    prev_seq = -1
    legs: list[LegRate] = []
    for k in nav:
        it = items[k]
        for do in groups[k]:
            speed_type, value = int(do.params[0]), do.params[1]
            if math.isnan(value) or value < 0:
                continue  # -1 / NaN: no change
            if speed_type in (0, SPEED_GROUND):
                speed = value
            elif speed_type in vlim and plan.firmware == "ardupilot":
                vlim[speed_type] = value
        lat = prev[0] if math.isnan(it.lat) else it.lat
        lon = prev[1] if math.isnan(it.lon) else it.lon
        alt = amsl(it)
        h = float(_GEOD.inv(prev[1], prev[0], lon, lat)[2]) if (lat, lon) != prev[:2] else 0.0
        dz = alt - prev[2]
        limit = prof.vertical_limit(dz)
        kind = "takeoff" if it.command in _TAKEOFFS else "land" if it.command in _LANDS else "cruise"
        vertical = kind != "cruise" or h < _VERTICAL
        note = ""
        if abs(dz) < 1e-9:
            rate, gs = 0.0, speed
        elif vertical:
            gs = math.nan
            set_limit = vlim[SPEED_CLIMB if dz > 0 else SPEED_DESCENT]
            if set_limit is None:
                rate, note = limit, "vertical: assumes the vehicle's vertical speed limit is the profile's"
            else:
                rate, note = set_limit, "vertical: at the DO_CHANGE_SPEED climb/descent rate"
            if kind != "cruise" and h >= 0.5:
                note += f"; flies {h:.1f} m level first"
        else:
            gs = speed
            rate = speed * abs(dz) / h
        legs.append(LegRate(index=len(legs), kind=kind, start_seq=prev_seq, end_seq=k, horizontal=h,
                            vertical=dz, ground_speed=gs, vertical_rate=rate, limit=limit, note=note))
        prev, prev_seq = (lat, lon, alt), k
    return legs


def px4_feasibility(plan: MissionPlan, *, profile: str | VehicleProfile = "paper",
                    home: tuple[float, float] | None = None, settings: Settings = DEFAULT) -> list[str]:
    """What PX4's mission feasibility checks would reject (or what PX4 flies differently).

    ``home`` (lat, lon) is the vehicle's actual home when known, else ``plan.home``. The first-waypoint
    distance uses PX4's MIS_DIST_1WP default (``settings.px4_max_first_waypoint_distance``, 900 m).
    """
    prof = vehicle_profile(profile)
    flags: list[str] = []
    nav = [it for it in plan.mission if has_location(it.command)]
    if not nav or nav[0].command not in _TAKEOFFS:
        flags.append("no take-off as the first navigation item (PX4 rejects it when MIS_TKO_LAND_REQ "
                     "requires a take-off)")
    if not nav or nav[-1].command not in _LANDS:
        flags.append("no landing as the last navigation item (PX4 rejects it when MIS_TKO_LAND_REQ "
                     "requires a landing)")
    ref = home if home is not None else (plan.home[:2] if plan.home is not None else None)
    if ref is None:
        flags.append("home unknown: PX4 checks the first waypoint's distance against the vehicle's home")
    else:
        first = next((it for it in nav if not math.isnan(it.lat)), None)
        if first is not None:
            d = float(_GEOD.inv(ref[1], ref[0], first.lon, first.lat)[2])
            if d > settings.px4_max_first_waypoint_distance:
                flags.append(f"first waypoint is {d:.0f} m from home, more than MIS_DIST_1WP "
                             f"{settings.px4_max_first_waypoint_distance:g} m: PX4 rejects the mission")
    if any(it.command == MAV_CMD.DO_CHANGE_SPEED and int(it.params[0]) in (SPEED_CLIMB, SPEED_DESCENT)
           for it in plan.mission):
        flags.append("DO_CHANGE_SPEED climb/descent (speed types 2/3) items: PX4 ignores them")
    for name, value in PX4_VERTICAL_DEFAULTS.items():
        limit = prof.climb_rate if name in ("MPC_TKO_SPEED", "MPC_Z_V_AUTO_UP") else prof.descent_rate
        if value > limit:
            flags.append(f"vertical legs fly at {name} (default {value:g} m/s), faster than the profile's "
                         f"{limit:g} m/s: set {name} ≤ {limit:g}")
    return flags


# --- the builder ---------------------------------------------------------------------------------------

def _check_path(path: Any, frame: Any, start_alt: float) -> NDArray[np.float64]:
    try:
        p = np.array(path, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"path must be a (K, 3) array of local x, y, z metres: {e}") from None
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise InputError(f"path must be a (K, 3) array with K ≥ 2 local points, got shape {p.shape}")
    if not np.isfinite(p).all():
        k = int(np.argmax(~np.isfinite(p).all(axis=1)))
        raise InputError(f"path point {k} is not finite: {p[k].tolist()}")
    out = ~frame.contains(p[:, 0], p[:, 1])
    if out.any():
        k = int(np.argmax(out))
        raise InputError(f"path point {k} at local x {p[k, 0]:.1f}, y {p[k, 1]:.1f} m is outside the box "
                         f"0…{frame.size[0]:.0f} × 0…{frame.size[1]:.0f} m")
    if not math.isfinite(start_alt):
        raise InputError(f"start altitude must be finite, got {start_alt}")
    return p


def build_mission(path: NDArray[np.floating], *, maps: MapSet, start_alt: float = 0.0, vehicle: str = "copter",
                  firmware: str = "ardupilot", profile: str | VehicleProfile = "paper",
                  home_amsl: float | None = None, altitude_frame: str = "relative",
                  settings: Settings = DEFAULT) -> MissionBuild:
    """Turn a dense chosen path into a mission with fence and rally points.

    Parameters
    ----------
    path
        (K, 3) local points (x east, y north, z above ground, m), equidistant and dense (the planner's
        sampled curve): start, vertical climb, cruise, vertical descent, goal.
    maps
        The `MapSet` the path was planned on: frame, height map F_H, building mask, z_f,min.
    start_alt
        z of the start (0 on the ground, the roof height on a roof): home, where altitudes are relative.
    vehicle
        ``"copter"`` (NAV_TAKEOFF / NAV_LAND) or ``"vtol"`` (NAV_VTOL_TAKEOFF / NAV_VTOL_LAND).
    firmware
        ``"ardupilot"`` or ``"px4"``: where DO_CHANGE_SPEED goes, which speed types, seq numbering.
    profile
        Preset name (``paper``, ``arducopter``, ``px4``) or a `VehicleProfile`.
    home_amsl
        Altitude of home above mean sea level, m; needed for ``altitude_frame="amsl"``.
    altitude_frame
        ``"relative"`` (MAV_FRAME 3, altitude above home) or ``"amsl"`` (MAV_FRAME 0).
    settings
        ``waypoint_tolerance``, ``sample_spacing``, ``mission_ceiling``, ``legal_ceiling``,
        ``takeoff_min_climb``, ``min_leg_speed``, ``fence_exclusions``, ``fence_exclusion_margin``,
        ``px4_max_first_waypoint_distance``.

    Raises
    ------
    InputError
        Bad arguments: path shape or box, unknown vehicle/firmware/frame/profile, non-positive rates,
        AMSL without ``home_amsl``.
    PlanningError
        A start or goal inside a building, a path that breaks the minimum height outside the vertical
        legs, exceeds the ceiling, or cannot be made into valid legs even at full density (says where).

    Examples
    --------
    A straight path at 60 m over the maps of a two-building block
    (`missionplanner.samples.block_osm`): 60 m up, 283 m across, 60 m down. It needs one waypoint;
    the speed items follow the take-off:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> up = np.linspace([10.0, 10, 0], [10, 10, 60], 61)
    >>> cruise = np.linspace([10.0, 10, 60], [210, 210, 60], 284)
    >>> down = np.linspace([210.0, 210, 60], [210, 210, 0], 61)
    >>> path = np.vstack([up, cruise[1:], down[1:]])        # dense: about 1 m apart
    >>> build = build_mission(path, maps=maps, firmware="ardupilot")
    >>> for item in build.plan.mission:      # climb, descent, ground speed (m/s)
    ...     print(item.seq, item.command.name, item.params[:2], round(item.alt))
    0 NAV_TAKEOFF (0.0, 0.0) 60
    1 DO_CHANGE_SPEED (2.0, 2.0) 0
    2 DO_CHANGE_SPEED (3.0, 1.0) 0
    3 DO_CHANGE_SPEED (1.0, 14.0) 0
    4 NAV_WAYPOINT (0.0, 0.0) 60
    5 NAV_LAND (0.0, 0.0) 0
    >>> build.waypoints.round().tolist()           # start, take-off top, landing top, goal
    [[10.0, 10.0, 0.0], [10.0, 10.0, 60.0], [210.0, 210.0, 60.0], [210.0, 210.0, 0.0]]
    >>> len(build.plan.fence), len(build.plan.rally)   # the box's corners; over start and goal
    (4, 2)
    >>> tmp.cleanup()
    """
    prof = vehicle_profile(profile)
    if vehicle not in VEHICLES:
        raise InputError(f"vehicle {vehicle!r} is not one of {', '.join(VEHICLES)}")
    if firmware not in FIRMWARES:
        raise InputError(f"firmware {firmware!r} is not one of {', '.join(FIRMWARES)}")
    if altitude_frame not in ALTITUDE_FRAMES:
        raise InputError(f"altitude frame {altitude_frame!r} is not one of {', '.join(ALTITUDE_FRAMES)}")
    if altitude_frame == "amsl" and (home_amsl is None or not math.isfinite(home_amsl)):
        raise InputError("altitude frame 'amsl' needs the home altitude above mean sea level (home_amsl)")
    frame = maps.frame
    p = _check_path(path, frame, start_alt)
    tol = float(settings.waypoint_tolerance)
    if tol <= 0:
        raise InputError(f"waypoint tolerance must be positive, got {tol}")
    if abs(p[0, 2] - start_alt) > tol:
        raise InputError(f"the path starts at z {p[0, 2]:.1f} m but the start altitude is {start_alt:g} m")
    z_min = float(maps.min_flight_height)
    ceiling = float(frame.size[2] if settings.mission_ceiling is None else settings.mission_ceiling)
    spacing = float(settings.sample_spacing) * min(maps.height.spec.resolution[:2])

    # the ground (or roof) contact points must not be inside a building taller than themselves
    ends = p[[0, -1]]
    tops = maps.height.sample(ends)
    for name, pt, top in zip(("start", "goal"), ends, tops, strict=True):
        if top > pt[2] + tol:
            raise PlanningError(f"the {name} is inside a building: height map {top:.1f} m above its z "
                                f"{pt[2]:.1f} m at {_where(frame, pt)} (give the roof height as its altitude)")

    i_up, z_up = _vertical_column(p, tol=tol, z_min=z_min, min_climb=settings.takeoff_min_climb,
                                  frame=frame, what="take-off")
    j, z_down = _vertical_column(p[::-1], tol=tol, z_min=z_min, min_climb=settings.takeoff_min_climb,
                                 frame=frame, what="landing")
    i_down = len(p) - 1 - j
    if i_down <= i_up:
        raise PlanningError(f"start and goal are within the tolerance {tol:g} m of each other horizontally "
                            f"({_where(frame, p[0])}): nothing to cruise")
    orig = p[i_up:i_down + 1]
    pts = orig.copy()
    pts[0] = (p[0, 0], p[0, 1], z_up)
    pts[-1] = (p[-1, 0], p[-1, 1], z_down)
    # Lift, by at most the tolerance, every point to the floor its two adjacent legs need: z_min (the
    # curve only approaches its locked control points) and the height map under those legs (samples a
    # few dm inside a building edge between or at the planner's points). After that even the densest
    # legs are valid; a deeper dip is refused.
    floor, building = _clearance_floor(pts, maps=maps, z_min=z_min, spacing=spacing)
    lift = floor - pts[:, 2]
    if lift.max() > tol:
        k = int(np.argmax(lift))
        what = (f"inside a building (height map {floor[k]:.1f} m)" if building[k]
                else f"below the minimum flight height {z_min:g} m")
        raise PlanningError(f"the path is {lift[k]:.1f} m {what} outside the vertical take-off/landing legs, "
                            f"more than the tolerance {tol:g} m, at {_where(frame, orig[k])}")
    lifted = lift > 1e-9
    pts[:, 2] = np.maximum(pts[:, 2], floor)
    over = p[:, 2] > ceiling + 1e-6
    if over.any():
        raise PlanningError(f"the path exceeds the ceiling {ceiling:g} m at {_where(frame, p[int(np.argmax(over))])}")

    checker = _LegChecker(orig=orig, pts=pts, maps=maps, z_min=z_min, ceiling=ceiling, tol=tol,
                          spacing=spacing, profile=prof, min_speed=settings.min_leg_speed)
    kept, splits = _reduce(checker, frame)
    flown = np.vstack([p[0], *kept, p[-1]])
    deviation = float(_polyline_distance(p, flown).max())

    # --- items -------------------------------------------------------------------------------------
    lat, lon, _ = frame.to_geodetic(flown[:, 0], flown[:, 1], flown[:, 2])
    rel = flown[:, 2] - start_alt
    if altitude_frame == "amsl" and home_amsl is not None:  # None was refused above
        alt, mframe = rel + float(home_amsl), MAV_FRAME.GLOBAL
    else:
        alt, mframe = rel, MAV_FRAME.GLOBAL_RELATIVE_ALT
    m = len(flown)
    speeds = [math.nan] * m  # commanded ground speed of the leg ending at flown[k] (k ≥ 2)
    slowed = 0
    for k in range(2, m - 1):
        d = flown[k] - flown[k - 1]
        h = float(np.hypot(d[0], d[1]))
        if h >= _VERTICAL:
            speeds[k] = _allowed_speed(h, float(d[2]), prof)
            slowed += speeds[k] < prof.cruise_speed
    nan = math.nan

    def nav(k: int, command: int) -> MissionItem:
        return MissionItem(seq=0, command=command, frame=mframe,
                           params=(0, 0, 0, nan, float(lat[k]), float(lon[k]), float(alt[k])))

    takeoff = nav(1, _TAKEOFF[vehicle])  # over the start, to the column top
    if vehicle == "vtol":  # param2 VTOL_TRANSITION_HEADING_NEXT_WAYPOINT: transition towards the route
        takeoff = MissionItem(seq=0, command=takeoff.command, frame=takeoff.frame,
                              params=(0, 1, 0, nan, *takeoff.params[4:]))
    items: list[MissionItem] = [takeoff]
    first = next((s for s in speeds if not math.isnan(s)), prof.cruise_speed)
    if firmware == "ardupilot":
        items += [_speed_item(0, SPEED_CLIMB, prof.climb_rate), _speed_item(0, SPEED_DESCENT, prof.descent_rate)]
    items.append(_speed_item(0, SPEED_GROUND, first))
    current = first
    for k in range(2, m - 1):
        change = not math.isnan(speeds[k]) and speeds[k] != current
        if change and firmware == "px4":
            items.append(_speed_item(0, SPEED_GROUND, speeds[k]))
        items.append(nav(k, MAV_CMD.NAV_WAYPOINT))
        if change and firmware == "ardupilot":
            items.append(_speed_item(0, SPEED_GROUND, speeds[k]))
        if change:
            current = speeds[k]
    land = nav(m - 1, _LAND[vehicle])
    land = MissionItem(seq=0, command=land.command, frame=land.frame,
                       params=(0, 0, nan if vehicle == "vtol" else 0, nan, *land.params[4:]))
    items.append(land)
    items = [it.with_seq(k) for k, it in enumerate(items)]

    boxes = [(0.0, 0.0, float(frame.size[0]), float(frame.size[1]))]
    exclusions = _exclusion_boxes(maps, flown, int(settings.fence_exclusions),
                                  float(settings.fence_exclusion_margin), spacing)
    fence = fence_items([(True, _box_polygon(frame, boxes[0]))] + [(False, _box_polygon(frame, b))
                                                                    for b in exclusions])
    rally = rally_items([(float(lat[1]), float(lon[1]), float(rel[1])),
                         (float(lat[-2]), float(lon[-2]), float(rel[-2]))])
    home = (float(lat[0]), float(lon[0]), float(home_amsl) if home_amsl is not None else 0.0)
    plan = MissionPlan(mission=items, fence=fence, rally=rally, home=home, firmware=firmware, vehicle=vehicle,
                       cruise_speed=prof.cruise_speed, hover_speed=prof.cruise_speed)

    legs = check_rate_limits(plan, profile=prof)
    bad = [leg for leg in legs if not leg.ok]
    if bad:  # a bug, not bad input: the builder must never emit a leg outside the limits
        raise PlanningError(f"internal: {len(bad)} legs exceed the rate limits, first {bad[0]}")
    warnings: list[str] = []
    max_height = float(flown[:, 2].max())
    if max_height > settings.legal_ceiling:
        k = int(np.argmax(flown[:, 2]))
        warnings.append(f"the mission reaches {max_height:.0f} m above ground, more than the usual legal "
                        f"limit of {settings.legal_ceiling:g} m, at {_where(frame, flown[k])}")
    if home_amsl is None:
        # OSM extracts carry no terrain elevation, so this is the usual case; say what it means
        warnings.append("home altitude AMSL unknown (the map data has no elevation): "
                        "the file's home altitude is written as 0. Every item's altitude is relative to home, "
                        "so the flight is unaffected; only a ground station's AMSL display is")
    if lifted.any() and float(lift.max()) >= 0.005:  # below that the message would read "0.00 m": noise
        warnings.append(f"{int(lifted.sum())} path points raised by up to {float(lift.max()):.2f} m (within "
                        f"the tolerance) so that every leg clears the minimum height and the height map")
    if deviation > tol + 1e-6:
        warnings.append(f"max deviation {deviation:.2f} m exceeds the tolerance {tol:g} m")
    report = MissionReport(
        waypoint_count=sum(has_location(it.command) for it in items), item_count=len(items), dense_points=len(p),
        max_deviation=deviation, tolerance=tol, max_height=max_height, legs=legs, firmware=firmware,
        vehicle=vehicle, profile=prof, altitude_frame=altitude_frame, split_legs=splits, slowed_legs=int(slowed),
        warnings=warnings,
        px4_flags=px4_feasibility(plan, profile=prof, settings=settings) if firmware == "px4" else [])
    return MissionBuild(plan=plan, report=report, waypoints=flown)
