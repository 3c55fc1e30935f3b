"""Replay a planning run from its MCAP log: summary, re-export, re-upload, planned vs flown.

``ground-station replay RUN.mcap`` prints the run's scenario, algorithm, Pareto size, the chosen path's
objectives and the mission's waypoint count; ``--export FILE.plan|.waypoints|.geojson|.kml`` writes the
chosen mission again, or with ``--select knee|weights:…|index:K`` the mission of another Pareto member,
built on the run's maps without planning again (`missionplanner.runlog.members`); ``--flight FLIGHT.mcap`` compares it with a flown track (max cross-track error,
max altitude error, duration) and ``--plot FILE.png`` draws both. ``ground-station upload RUN.mcap``
re-uploads the logged mission through `mission_plan_from_log`.

The planned path is the mission as an autopilot flies it: up from home on the ground, a vertical climb
for a takeoff, straight 3-D legs between waypoints, over the landing point at the current height and
then straight down. Cross-track error is the horizontal distance of each flown fix to that polyline,
in a local transverse-Mercator frame around home; altitude error is the fix's height above home minus
the planned height at its horizontally nearest point(s) (on a vertical leg, the nearest planned height
on it).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import DataError, InputError
from missionplanner.geo import LocalFrame
from missionplanner.mission.files import write_mission_file
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MissionItem, MissionPlan
from missionplanner.runlog import (
    FlightTrack,
    RunLog,
    mission_plan_from_log,
    read_flight_log,
    read_run_log,
)

__all__ = ["FlightComparison", "Replay", "planned_polyline", "compare_flight", "summarize_run", "format_summary",
           "planned_curve", "export_mission", "member_mission", "mission_plan_from_log", "replay_run"]

_TAKEOFF = {MAV_CMD.NAV_TAKEOFF, MAV_CMD.NAV_VTOL_TAKEOFF}
_LAND = {MAV_CMD.NAV_LAND, MAV_CMD.NAV_VTOL_LAND}
_AMSL = {MAV_FRAME.GLOBAL, MAV_FRAME.GLOBAL_INT}
# Fixes whose horizontal distance to several legs differs by less than this are "on" all of them
# (e.g. a vertical leg and the start of the next): the altitude error takes the best of them.
_TIE_TOLERANCE = 0.5  # m


@dataclass(frozen=True)
class FlightComparison:
    """Planned vs flown, in metres and seconds.

    Attributes
    ----------
    max_cross_track
        Largest horizontal distance of a flown fix to the planned polyline.
    mean_cross_track
        Its mean over all fixes.
    max_alt_error
        Largest |flown height above home − planned height|.
    duration
        First to last fix.
    planned_length, flown_length
        3-D lengths of the planned polyline and of the flown track.
    fixes
        Number of flown fixes.
    waypoints_planned, waypoints_reached
        Positional mission items, and distinct items the vehicle reported reached.
    max_curve_deviation
        Largest 3-D distance of a flown fix to the planned (dense) curve the mission was built from,
        when it is known (a run log's chosen path); the mission's legs stay within the builder's
        tolerance of it.
    """

    max_cross_track: float
    mean_cross_track: float
    max_alt_error: float
    duration: float
    planned_length: float
    flown_length: float
    fixes: int
    waypoints_planned: int
    waypoints_reached: int
    max_curve_deviation: float | None = None


def _rel_alt(item: MissionItem, home_alt: float) -> float:
    return item.alt - home_alt if int(item.frame) in _AMSL else item.alt


def _has_xy(item: MissionItem) -> bool:
    return not (math.isnan(item.lat) or math.isnan(item.lon) or (item.lat == 0.0 and item.lon == 0.0))


def planned_polyline(plan: MissionPlan) -> NDArray[np.float64]:
    """The mission as flown: ``(V, 3)`` vertices of latitude, longitude (degrees) and height above home (m).

    Raises
    ------
    DataError
        The mission has no item with a position, or no home and no positional first item.
    """
    home_alt = plan.home[2] if plan.home is not None else 0.0
    verts: list[tuple[float, float, float]] = []
    if plan.home is not None:
        verts.append((plan.home[0], plan.home[1], 0.0))
    for it in plan.mission:
        cmd = int(it.command)
        here = verts[-1] if verts else None
        if cmd in _TAKEOFF:  # a vertical climb where the vehicle is (autopilots ignore its lat/lon)
            if here is not None:
                verts.append((here[0], here[1], _rel_alt(it, home_alt)))
            elif _has_xy(it):
                verts.append((it.lat, it.lon, _rel_alt(it, home_alt)))
        elif cmd == MAV_CMD.NAV_WAYPOINT:
            if _has_xy(it):
                verts.append((it.lat, it.lon, _rel_alt(it, home_alt)))
            elif here is not None:  # lat/lon 0: where it is
                verts.append((here[0], here[1], _rel_alt(it, home_alt)))
        elif cmd in _LAND:
            if _has_xy(it):
                lat, lon = it.lat, it.lon
            elif here is not None:
                lat, lon = here[0], here[1]
            else:
                continue
            if here is not None:
                verts.append((lat, lon, here[2]))  # over the landing point at the current height
            verts.append((lat, lon, _rel_alt(it, home_alt) if _has_xy(it) else 0.0))
        elif cmd == MAV_CMD.NAV_RETURN_TO_LAUNCH and plan.home is not None and here is not None:
            verts.append((plan.home[0], plan.home[1], here[2]))
            verts.append((plan.home[0], plan.home[1], 0.0))
    if not verts:
        raise DataError("the mission has no item with a position: nothing to compare a flight with")
    out = np.asarray(verts, dtype=float)
    keep = np.ones(len(out), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(out, axis=0)) > 1e-12, axis=1)  # drop repeated vertices
    return out[keep]


def _frame_at(lat: float, lon: float) -> LocalFrame:
    # Transverse Mercator centred on home, origin at home: metric to well below 1e-4 over a city.
    return LocalFrame(lat0=float(lat), lon0=float(lon), x_offset=0.0, y_offset=0.0, size=(1.0, 1.0, 1.0))


def _errors(points: NDArray[np.float64], verts: NDArray[np.float64]
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per point: horizontal distance to the polyline, and signed height error at the nearest leg(s)."""
    a, b = verts[:-1], verts[1:]
    if len(a) == 0:  # a single planned point
        a = b = verts[:1]
    ab = b[:, :2] - a[:, :2]
    l2 = np.einsum("ij,ij->i", ab, ab)
    degenerate = l2 < 1e-12
    safe = np.where(degenerate, 1.0, l2)
    zlo, zhi = np.minimum(a[:, 2], b[:, 2]), np.maximum(a[:, 2], b[:, 2])
    xte = np.empty(len(points))
    dz = np.empty(len(points))
    for lo in range(0, len(points), 4096):  # bounded memory: block × legs
        p = points[lo:lo + 4096]
        ap = p[:, None, :2] - a[None, :, :2]
        u = np.clip(np.einsum("nsk,sk->ns", ap, ab) / safe, 0.0, 1.0)
        u = np.where(degenerate[None, :], 0.0, u)
        d = np.linalg.norm(ap - u[..., None] * ab[None], axis=2)
        z_plan = a[None, :, 2] + u * (b[None, :, 2] - a[None, :, 2])
        z_plan = np.where(degenerate[None, :], np.clip(p[:, None, 2], zlo, zhi), z_plan)
        dmin = d.min(axis=1)
        err = p[:, None, 2] - z_plan
        err = np.where(d <= dmin[:, None] + _TIE_TOLERANCE, err, np.inf)
        pick = np.argmin(np.abs(err), axis=1)
        xte[lo:lo + 4096] = dmin
        dz[lo:lo + 4096] = err[np.arange(len(p)), pick]
    return xte, dz


def _length(xyz: NDArray[np.float64]) -> float:
    return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()) if len(xyz) > 1 else 0.0


def _local(frame: LocalFrame, lat: Any, lon: Any, alt: Any) -> NDArray[np.float64]:
    x, y, z = frame.to_local(lat, lon, alt)
    return np.column_stack([x, y, z])


def _curve_distance(points: NDArray[np.float64], curve: NDArray[np.float64]) -> NDArray[np.float64]:
    """3-D distance of each point to a polyline."""
    a, ab = curve[:-1], np.diff(curve, axis=0)
    l2 = np.einsum("ij,ij->i", ab, ab)
    safe = np.where(l2 > 0, l2, 1.0)
    out = np.empty(len(points))
    for lo in range(0, len(points), 1024):
        ap = points[lo:lo + 1024, None, :] - a[None]
        u = np.clip(np.einsum("nsk,sk->ns", ap, ab) / safe, 0.0, 1.0)
        out[lo:lo + 1024] = np.linalg.norm(ap - u[..., None] * ab[None], axis=2).min(axis=1)
    return out


def compare_flight(plan: MissionPlan, track: FlightTrack, *, curve: NDArray[np.floating] | None = None,
                   curve_frame: LocalFrame | None = None
                   ) -> tuple[FlightComparison, dict[str, NDArray[np.float64]]]:
    """Compare a flown track with the mission's planned polyline (and the planned curve, if given).

    Parameters
    ----------
    plan
        The mission the vehicle flew.
    track
        The flown fixes.
    curve, curve_frame
        The planned dense path (local x, y, z above the start's ground, metres) and its `LocalFrame`:
        adds ``max_curve_deviation``.

    Returns
    -------
    comparison
        The figures (`FlightComparison`).
    series
        Per-fix arrays for plots: ``planned`` (V, 3) and ``flown`` (N, 3) local x, y, height above home;
        ``cross_track``, ``alt_error``, ``distance`` (flown distance so far); with a curve, ``curve``
        (M, 3) in the same frame.

    Raises
    ------
    DataError
        Empty track or a mission without positions.

    Examples
    --------
    A PX4 mission of a 20 m take-off, one waypoint 100 m north and a landing, flown by the kinematic
    model of `ground_station.flight`, then the same track 5 m higher:

    >>> import numpy as np
    >>> from ground_station.flight import Flight, FlightProfile
    >>> from missionplanner.mission.items import MissionItem, MissionPlan
    >>> from missionplanner.runlog import FlightTrack
    >>> home = (60.17, 24.94, 10.0)
    >>> plan = MissionPlan(mission=[MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 0, 0, 20)),
    ...                             MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 60.1709, 24.94, 20)),
    ...                             MissionItem(seq=2, command=21, params=(0, 0, 0, 0, 0, 0, 0))],
    ...                    home=home, firmware="px4")
    >>> flight = Flight(plan.mission, home=home, profile=FlightProfile(cruise_speed=10))
    >>> fixes = flight.run(dt=0.5)
    >>> track = FlightTrack(t=np.array([p.t for p in fixes]), lat=np.array([p.lat for p in fixes]),
    ...                     lon=np.array([p.lon for p in fixes]), alt=np.array([p.alt for p in fixes]), home=home,
    ...                     reached=[(0.0, seq) for seq in flight.reached])
    >>> comparison, series = compare_flight(plan, track)
    >>> comparison.fixes, comparison.waypoints_reached, round(comparison.duration), round(comparison.planned_length)
    (85, 3, 40, 140)
    >>> round(comparison.max_cross_track, 6), round(comparison.max_alt_error, 6)   # flown as planned
    (0.0, 0.0)
    >>> high = FlightTrack(t=track.t, lat=track.lat, lon=track.lon, alt=track.alt + 5.0, home=home)
    >>> round(compare_flight(plan, high)[0].max_alt_error, 6)                       # 5 m too high throughout
    5.0
    >>> sorted(series)
    ['alt_error', 'cross_track', 'distance', 'flown', 'planned']
    """
    if len(track.t) == 0:
        raise DataError("the flight log holds no fixes")
    verts = planned_polyline(plan)
    origin = plan.home if plan.home is not None else (verts[0, 0], verts[0, 1], 0.0)
    frame = _frame_at(origin[0], origin[1])
    planned = _local(frame, verts[:, 0], verts[:, 1], verts[:, 2])
    flown = _local(frame, track.lat, track.lon, track.relative_alt)
    xte, dz = _errors(flown, planned)
    # The vehicle reports wire seqs: ArduPilot's home is seq 0, so the canonical item k is seq k + 1.
    offset = 1 if plan.firmware == "ardupilot" else 0
    wanted = {k + offset for k, it in enumerate(plan.mission)
              if int(it.command) in _TAKEOFF | _LAND | {MAV_CMD.NAV_WAYPOINT}}
    reached = {seq for _, seq in track.reached}
    curve_dev = None
    if curve is not None and curve_frame is not None and len(curve) >= 2:
        c = np.asarray(curve, dtype=float)
        # the curve's z is above the start's ground; the track's relative altitude is above home (the start)
        in_run = _local(curve_frame, track.lat, track.lon, track.relative_alt + c[0, 2])
        curve_dev = float(_curve_distance(in_run, c).max())
        clat, clon, _ = curve_frame.to_geodetic(c[:, 0], c[:, 1], c[:, 2])
        series_curve = _local(frame, clat, clon, c[:, 2] - c[0, 2])
    comp = FlightComparison(
        max_cross_track=float(xte.max()), mean_cross_track=float(xte.mean()),
        max_alt_error=float(np.abs(dz).max()), duration=track.duration,
        planned_length=_length(planned), flown_length=_length(flown), fixes=len(track.t),
        waypoints_planned=len(wanted), waypoints_reached=len(reached & wanted), max_curve_deviation=curve_dev)
    dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(flown, axis=0), axis=1))])
    series = {"planned": planned, "flown": flown, "cross_track": xte, "alt_error": dz, "distance": dist}
    if curve_dev is not None:
        series["curve"] = series_curve
    return comp, series


def map_underlay(log: RunLog, plan: MissionPlan) -> dict[str, Any] | None:
    """The buildings, streets and water of a run log's maps, placed in `compare_flight`'s home-centred
    frame: ``image`` (for ``imshow(origin="lower")``), ``extent``, the maps' ``frame`` and the home's
    position in it (``dx``, ``dy``). None when the log has no maps or no underlay (older logs)."""
    # imported for a picture only: `underlay` reads the masks with the map builder's stack (osmnx,
    # geopandas), which costs seconds to import
    from missionplanner.plotting import underlay, underlay_image

    m = log.maps or {}
    masks = underlay(m.get("metadata") or {})
    if not masks or not m.get("frame"):
        return None
    frame = LocalFrame.from_dict(m["frame"])
    verts = planned_polyline(plan)
    origin = plan.home if plan.home is not None else (verts[0, 0], verts[0, 1], 0.0)
    hx, hy, _ = (float(v) for v in frame.to_local(origin[0], origin[1], 0.0))
    lx, ly = float(frame.size[0]), float(frame.size[1])
    # both frames are transverse Mercator a city apart: between them a shift, well under a metre otherwise
    return {"image": underlay_image(masks), "extent": (-hx, lx - hx, -hy, ly - hy), "frame": frame,
            "dx": hx, "dy": hy}


def comparison_title(summary: dict[str, Any], run: str | Path) -> str:
    """``plan vs flight: SCENARIO on CITY, FIRMWARE, chosen #K by RULE (RUN.mcap)``."""
    city = summary.get("city")
    sel = summary.get("selection") or {}
    where = f"{summary.get('scenario') or 'custom pair'}" + (f" on {Path(str(city)).stem}" if city else "")
    chosen = f", chosen #{sel['index']} by {sel.get('method')}" if sel.get("index") is not None else ""
    return f"planned vs flown: {where}, {summary.get('firmware') or '?'}{chosen} ({Path(run).name})"


def _positional_count(plan: MissionPlan) -> int:
    return sum(1 for it in plan.mission if int(it.command) in _TAKEOFF | _LAND | {MAV_CMD.NAV_WAYPOINT})


def summarize_run(log: RunLog) -> dict[str, Any]:
    """The run's essentials as plain values: scenario, algorithm, Pareto size, choice, mission."""
    sc = log.scenario
    pareto = log.pareto or {}
    out: dict[str, Any] = {
        "file": str(log.path), "scenario": sc.get("name") or None, "city": sc.get("city"),
        "start": sc.get("start"), "goal": sc.get("goal"), "algorithm": sc.get("algorithm"), "seed": sc.get("seed"),
        "pareto_size": len(pareto.get("F", [])), "feasible": int(sum(pareto.get("feasible", []))),
        "selection": None if log.selection is None else {k: log.selection.get(k) for k in ("method", "index", "weights")},
        "chosen_objectives": log.chosen_objectives,
        "mission_items": None if log.mission is None else len(log.mission.mission),
        "waypoints": None if log.mission is None else _positional_count(log.mission),
        "fence_items": None if log.mission is None else len(log.mission.fence),
        "rally_items": None if log.mission is None else len(log.mission.rally),
        "firmware": None if log.mission is None else log.mission.firmware,
        "mavlink_frames": len(log.mavlink), "status": None if log.status is None else log.status.get("status"),
        "error": None if log.status is None else log.status.get("error"),
    }
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x) for x in v)
    return str(v)


def format_summary(summary: dict[str, Any], comparison: FlightComparison | None = None) -> str:
    """Human-readable lines of `summarize_run` (and a flight comparison)."""
    s = summary
    lines = [f"run log      {s['file']}"]
    lines.append(f"scenario     {s['scenario'] or '-'} on {s['city'] or '?'}: start {_fmt(s['start'])} → goal {_fmt(s['goal'])}")
    lines.append(f"algorithm    {s['algorithm'] or '?'} (seed {s['seed']})")
    lines.append(f"pareto set   {s['pareto_size']} paths, {s['feasible']} feasible")
    if s["selection"] is not None:
        sel = s["selection"]
        w = f" {sel['weights']}" if sel.get("weights") else ""
        lines.append(f"chosen       #{sel['index']} by {sel['method']}{w}")
    if s["chosen_objectives"]:
        lines.append("objectives   " + ", ".join(f"{k} {_fmt(v)}" for k, v in s["chosen_objectives"].items()))
    if s["mission_items"] is not None:
        lines.append(f"mission      {s['waypoints']} waypoints ({s['mission_items']} items, {s['fence_items']} fence, "
                     f"{s['rally_items']} rally) for {s['firmware']}")
    else:
        lines.append("mission      none logged")
    member = s.get("member")
    if member is not None:
        lines.append(f"selected     #{member['index']} by {member['rule']}"
                     + (" (the logged choice)" if member["chosen"] else "")
                     + ("" if member["feasible"] else ", INFEASIBLE") + ": "
                     + ", ".join(f"{k} {_fmt(v)}" for k, v in member["objectives"].items()))
        if member.get("mission_items") is not None:
            lines.append(f"its mission  {member['waypoints']} waypoints ({member['mission_items']} items) for "
                         f"{member['firmware']}" + "".join(f"\n  warning: {w}" for w in member["warnings"]))
    lines.append(f"mavlink      {s['mavlink_frames']} frames logged")
    lines.append(f"status       {s['status'] or 'unknown'}" + (f": {s['error']}" if s.get("error") else ""))
    if comparison is not None:
        c = comparison
        lines.append(f"flight       {c.fixes} fixes over {c.duration:.1f} s, flown {c.flown_length:.1f} m "
                     f"of {c.planned_length:.1f} m planned")
        lines.append(f"errors       max cross-track {c.max_cross_track:.2f} m (mean {c.mean_cross_track:.2f} m), "
                     f"max altitude {c.max_alt_error:.2f} m"
                     + ("" if c.max_curve_deviation is None else
                        f", max 3-D distance to the planned curve {c.max_curve_deviation:.2f} m"))
        lines.append(f"waypoints    {c.waypoints_reached} of {c.waypoints_planned} reached")
    return "\n".join(lines)


class CurveArguments(TypedDict, total=False):
    """The keyword arguments of `compare_flight` that `planned_curve` supplies."""

    curve: NDArray[np.floating]
    curve_frame: LocalFrame


def planned_curve(log: RunLog) -> CurveArguments:
    """``curve`` and ``curve_frame`` keyword arguments of `compare_flight` from a run log (empty if the
    log lacks the chosen path or the map frame)."""
    frame = (log.maps or {}).get("frame")
    if log.chosen_path is None or not frame:
        return {}
    return {"curve": log.chosen_path, "curve_frame": LocalFrame.from_dict(frame)}


def export_mission(log_path: str | Path, out: str | Path) -> Path:
    """Write the chosen mission of a run log as ``.plan``, ``.waypoints``, ``.geojson`` or ``.kml``."""
    return write_mission_file(mission_plan_from_log(log_path), out)


def member_mission(log: RunLog, index: int, *, firmware: str | None = None,
                   cache_dir: str | Path | None = None) -> tuple[MissionPlan, list[str]]:
    """The mission of Pareto member ``index`` of a run log and the builder's warnings: the logged mission
    when it is the logged choice in the same firmware, else built on the run's maps
    (`missionplanner.runlog.members`).

    Raises
    ------
    InputError
        An index outside the Pareto set.
    DataError
        The maps cannot be had (their source is gone; the message says what still works).
    PlanningError
        The member's path cannot become a mission.
    """
    from missionplanner.runlog.members import maps_from_run_log, mission_for_member

    if (index == log.chosen_index and log.mission is not None
            and (firmware is None or firmware == log.mission.firmware)):
        return log.mission, []
    build = mission_for_member(log, index, maps=maps_from_run_log(log, cache_dir=cache_dir), firmware=firmware)
    return build.plan, list(build.report.warnings)


@dataclass(frozen=True)
class Replay:
    """What `replay_run` found and wrote.

    Attributes
    ----------
    summary
        `summarize_run` of the run log.
    comparison
        Planned vs flown (`compare_flight`), when a flight log was given.
    files
        ``export`` and ``plot``: the files written, by what they are.
    """

    summary: dict[str, Any]
    comparison: FlightComparison | None = None
    files: dict[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The summary's keys, ``flight`` (the comparison's figures, or None) and ``files``."""
        return {**self.summary, "flight": None if self.comparison is None else asdict(self.comparison),
                "files": dict(self.files)}


def replay_run(run: str | Path, *, export: str | Path | None = None, flight: str | Path | None = None,
               plot: str | Path | None = None, select: str | None = None, firmware: str | None = None,
               cache_dir: str | Path | None = None) -> Replay:
    """Read a run log: its summary, and on request its chosen mission re-exported and a flown track
    compared with it (``ground-station replay``).

    Parameters
    ----------
    run
        The run log (``.mcap``) of ``ground-station run`` or ``missionplanner plan``.
    export
        Write the chosen mission to this ``.plan``, ``.waypoints``, ``.geojson`` or ``.kml`` file.
    select
        ``knee``, ``weights:…`` or ``index:K`` (``--select``): another Pareto member instead of the logged
        choice; the summary gets a ``member`` entry, and ``export`` writes that member's mission, built
        on the run's maps (from the map cache, or rebuilt from the city source the log records).
    firmware
        With ``select``: the mission's firmware (default the run's).
    cache_dir
        With ``select``: the map cache folder to look in first (`maps_from_run_log`).
    flight
        A flight log (``.mcap``) to compare with the chosen mission (`compare_flight`).
    plot
        With ``flight``: draw planned vs flown into this ``.png`` (`missionplanner.plotting.plot_comparison`).

    Returns
    -------
    Replay
        The summary, the comparison and the files written.

    Raises
    ------
    InputError
        ``plot`` without ``flight``, ``select`` with ``flight``, a bad rule or index, an unknown file type.
    DataError
        The log holds no mission to export or compare, or (with ``select``) no Pareto set, or the maps'
        source is gone (then the logged mission still exports without ``select``); a damaged flight log.
    RunLogError
        A damaged run log; what could be read is on its ``recovered``.

    Examples
    --------
    A run log of a planning run whose mission was built for PX4, then its summary and the mission
    written again as a ``.waypoints`` file:

    >>> import tempfile, pathlib
    >>> from missionplanner.runlog import RunLogWriter
    >>> folder = tempfile.TemporaryDirectory()
    >>> tmp = pathlib.Path(folder.name)
    >>> plan = MissionPlan(mission=[MissionItem(seq=0, command=22, params=(0, 0, 0, 0, 60.1701, 24.9402, 60)),
    ...                             MissionItem(seq=1, command=16, params=(0, 0, 0, 0, 60.1718, 24.9438, 60)),
    ...                             MissionItem(seq=2, command=21, params=(0, 0, 0, 0, 60.1718, 24.9438, 0))],
    ...                    home=(60.1701, 24.9402, 12.0), firmware="px4")
    >>> with RunLogWriter(tmp / "run.mcap") as log:
    ...     log.log_mission(plan)
    >>> result = replay_run(tmp / "run.mcap", export=tmp / "again.waypoints")
    >>> result.summary["waypoints"], result.summary["firmware"], sorted(result.files)
    (3, 'px4', ['export'])
    >>> replay_run(tmp / "run.mcap", plot=tmp / "cmp.png")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: --plot needs --flight FLIGHT.mcap (it draws planned vs flown)
    >>> folder.cleanup()
    """
    if plot and not flight:
        raise InputError("--plot needs --flight FLIGHT.mcap (it draws planned vs flown)")
    if select is not None and flight:
        raise InputError("--flight compares the flight with the logged mission: leave out --select")
    if select is None and (firmware is not None or cache_dir is not None):
        raise InputError("--firmware and --cache-dir go with --select (the logged mission keeps its own)")
    if export:
        from missionplanner.mission.files import MISSION_SUFFIXES

        if Path(export).suffix.lower() not in MISSION_SUFFIXES:  # before the maps are loaded for nothing
            raise InputError(f"--export {export}: expected a {', '.join(MISSION_SUFFIXES)} file name")
    log = read_run_log(run)
    summary = summarize_run(log)
    comparison = None
    files: dict[str, str] = {}
    if select is not None:
        from missionplanner.runlog.members import member_index

        k = member_index(log, select)
        pareto = log.pareto or {}
        summary["member"] = {"rule": select, "index": k, "chosen": k == log.chosen_index,
                             "feasible": bool(pareto["feasible"][k]),
                             "objectives": dict(zip(pareto["objectives"], pareto["F"][k], strict=False)),
                             "warnings": []}
        if export:
            plan, warnings = member_mission(log, k, firmware=firmware, cache_dir=cache_dir)
            summary["member"].update(warnings=warnings, mission_items=len(plan.mission),
                                     waypoints=_positional_count(plan), firmware=plan.firmware)
            files["export"] = str(write_mission_file(plan, export))
    elif export:
        if log.mission is None:
            raise DataError(f"{run}: the log holds no mission to export")
        files["export"] = str(export_mission(run, export))
    if flight:
        if log.mission is None:
            raise DataError(f"{run}: the log holds no mission to compare the flight with")
        track = read_flight_log(flight)
        comparison, series = compare_flight(log.mission, track, **planned_curve(log))
        if plot:
            from missionplanner.plotting import plot_comparison

            files["plot"] = str(plot_comparison(series, plot, title=comparison_title(summary, run),
                                                background=map_underlay(log, log.mission)))
    return Replay(summary=summary, comparison=comparison, files=files)


def __getattr__(name: str) -> Any:
    # plot_comparison moved to missionplanner.plotting (issue 16); the old name still works for one
    # release, with a DeprecationWarning
    from missionplanner.plotting import moved_attribute

    return moved_attribute(__name__, name)
