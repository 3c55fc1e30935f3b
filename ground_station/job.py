"""The main job, end to end: plan → select → mission → upload with verify → fly → logs.

`run_job` plans on a city (default: the embedded Helsinki extract) between the given or default start
and goal, selects a Pareto member (default: the knee), builds the mission, uploads it with verify to
``connect`` — or, without one, to a simulated vehicle it starts on UDP loopback, which then flies it —
and writes the run log (``sim_logs/runs/``), the flight log (``sim_logs/flights/``) and a picture of
the chosen path. ``dry_run`` stops before the upload. ``ground-station run`` (`ground_station.cli.run`)
is this function on the command line.

A real vehicle (``connect``) only receives and verifies the mission: the job never arms or starts
a real aircraft. Every MAVLink frame of the ground-station end is logged in the run log (``/mavlink``).
"""

from __future__ import annotations

import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ground_station.flight import FlightProfile
from ground_station.link import open_link
from ground_station.protocol import MissionClient
from ground_station.replay import compare_flight
from ground_station.vehicle import SimVehicle
from missionplanner.errors import InputError, MissionPlannerError, PlanningError
from missionplanner.objectives import OBJECTIVES
from missionplanner.planner.result import infeasible_reason
from missionplanner.progress import EtaWarning
from missionplanner.runlog import (
    FLIGHTS_DIR,
    RUNS_DIR,
    RunLogWriter,
    default_run_log_path,
    read_flight_log,
)
from missionplanner.scenario import check_flight_height
from missionplanner.selection import check_selection_index
from missionplanner.settings import DEFAULT, Settings

__all__ = ["DEFAULT_TIME_SCALE", "JobResult", "format_job", "run_job"]

# Simulated seconds per real second of the simulated flight: a 5-minute city flight takes 3 s.
DEFAULT_TIME_SCALE = 100.0


@dataclass
class JobResult:
    """What `run_job` did.

    Attributes
    ----------
    scenario
        Name of the start/goal pair (or "custom").
    start, goal
        (lat, lon, alt above ground).
    selected, method
        Index into the Pareto set and the selection rule.
    objectives
        The chosen path's objective values by name (energy in J), plus ``energy_wh``, ``length_m``,
        ``flight_time_s``.
    pareto_size, feasible
        Members of the Pareto set and how many are feasible.
    waypoints, items
        Positional waypoints and all mission items of the mission.
    upload
        Per mission type, the transfer reports (None on ``dry_run``); ``verified`` tells if the
        download after the upload matched.
    flight
        The planned-vs-flown comparison of the simulated flight (`FlightComparison` as a dict), or None.
    files
        ``run_log``, ``flight_log``, ``picture``.
    timings
        Wall seconds per stage.
    warnings
        The mission builder's warnings.
    """

    scenario: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    selected: int
    method: str
    objectives: dict[str, float]
    pareto_size: int
    feasible: int
    waypoints: int
    items: int
    upload: dict[str, Any] | None = None
    verified: bool = False
    flight: dict[str, Any] | None = None
    files: dict[str, str | None] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _upload_and_fly(plan: Any, *, log: RunLogWriter, connect: str | None, settings: Settings,
                    time_scale: float, flight_log: Path, say: Callable[[str], None], baud: int = 57600,
                    signing: bytes | None = None) -> tuple[dict[str, Any], Path | None]:
    """Upload with verify (and fly, on the simulated vehicle). Returns the transfer reports and the
    flight log path (None for a real vehicle). With ``signing`` the simulated vehicle signs too."""
    vehicle = None
    vehicle_link = None
    done = threading.Event()
    written: list[Path | None] = []
    if connect is None:
        # port 0: the OS picks a free port at bind time (no race with other processes)
        vehicle_link = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1, signing=signing)
        address = vehicle_link.local_address
        if address is None:  # pragma: no cover - a UDP socket always has one
            raise MissionPlannerError("the simulated vehicle's UDP socket has no local address")
        port = int(address[1])
        home = plan.home if plan.home is not None else None
        profile = FlightProfile(cruise_speed=plan.cruise_speed, climb_speed=settings.climb_speed,
                                descent_speed=settings.descent_speed)

        def ended(p: Path | None) -> None:
            written.append(p)
            done.set()

        vehicle = SimVehicle(vehicle_link, firmware=plan.firmware, settings=settings, home=home,
                             profile=profile, time_scale=time_scale, log=flight_log, on_flight_end=ended)
        vehicle.start()
        connect = f"udpout:127.0.0.1:{port}"
        say(f"simulated {plan.firmware} vehicle on udp 127.0.0.1:{port}")
    link = open_link(connect, baud=baud, signing=signing)
    link.add_tap(lambda direction, raw, t: log.log_mavlink(raw, direction, t))
    try:
        client = MissionClient(link, settings=settings)
        info = client.wait_heartbeat()
        say(f"vehicle {info.system}/{info.component} ({info.firmware}) heard")
        reports = client.upload_plan(plan, verify=True)
        out = {str(k): r.as_dict() for k, r in reports.items()}
        # the wire count of an ArduPilot mission includes its home at seq 0: say so, or the user sees
        # "21 items" for the mission and "22 items" uploaded
        home = plan.firmware == "ardupilot"
        say("uploaded and verified: " + ", ".join(
            f"{r['mission_type_name']} {r['count']} items"
            + (f" (home at seq 0 + the {r['count'] - 1} mission items)"
               if home and r['mission_type_name'] == "mission" and r['count'] > 0 else "")
            + f" in {r['seconds']:.2f} s" for r in out.values()))
        if vehicle is None:
            return out, None
        client.start_mission()
        # the flight's simulated length is unknown here: wait while the vehicle still reports progress
        limit = time.monotonic() + max(60.0, 3 * 3600.0 / time_scale)
        while not done.is_set():
            link.recv(timeout=0.05)  # keeps the telemetry flowing into the log
            if time.monotonic() > limit:
                raise MissionPlannerError(f"the simulated flight did not end within {limit:.0f} s")
        return out, written[0] if written else None
    finally:
        link.close()
        if vehicle is not None:
            vehicle.stop()
        if vehicle_link is not None:
            vehicle_link.close()


def _chain(first: Callable[[dict[str, Any]], None], then: Callable[[dict[str, Any]], None] | None
           ) -> Callable[[dict[str, Any]], None]:
    if then is None:
        return first

    def both(entry: dict[str, Any]) -> None:
        first(entry)
        then(entry)
    return both


def _runtime_warning(text: str) -> None:
    # the library's way to say it: a caller can filter it, turn it into an error, or record it
    warnings.warn(text, RuntimeWarning, stacklevel=2)


def run_job(*, city: str | Path = "helsinki", start: str | Sequence[float] | None = None,
            goal: str | Sequence[float] | None = None, bbox: Sequence[float] | None = None,
            towers: Path | None = None, select: str = "knee", algorithm: str | None = None,
            evaluations: int | None = None, population: int | None = None, seed: int | None = None,
            top: float | None = None, resolution: Sequence[float] | None = None, standard: bool = False, vehicle: str = "copter", firmware: str = "ardupilot", profile: str = "paper",
            connect: str | None = None, baud: int = 57600, signing: bytes | None = None,
            dry_run: bool = False, time_scale: float = DEFAULT_TIME_SCALE,
            run_log: str | Path | None = None, flight_log: str | Path | None = None,
            picture: str | Path | None = None, runs_dir: str | Path = RUNS_DIR,
            flights_dir: str | Path = FLIGHTS_DIR, cache_dir: str | Path = Path("maps/cache"),
            settings: Settings = DEFAULT, progress: bool = False,
            say: Callable[[str], None] = lambda _msg: None,
            on_generation: Callable[[dict[str, Any]], None] | None = None,
            warn: Callable[[str], None] | None = None) -> JobResult:
    """Plan, select, build, upload (with verify), fly on the simulated vehicle, log; see the module doc.

    Parameters
    ----------
    city
        ``helsinki`` (embedded), an ``.osm``/``.pbf`` file or ``place:NAME``.
    start, goal
        ``"LAT,LON[,ALT]"`` (or tuples); both None = the city's default pair.
    select
        ``knee``, ``weights:risk=2,...`` or ``index:K``.
    algorithm, evaluations, population, seed, top, resolution
        Override the settings' planner and map values.
    vehicle, firmware, profile
        Mission builder options.
    connect
        A pymavlink connection string of a real vehicle (upload and verify only); None = the simulated
        vehicle on UDP loopback, which flies the mission.
    baud
        Serial baud rate when ``connect`` is a serial device.
    signing
        MAVLink 2 signing key (32 bytes, `ground_station.link.signing_key`) for the link; None = unsigned.
    dry_run
        Stop after the run log is written (no upload).
    time_scale
        Simulated seconds per wall second of the simulated flight.
    run_log, flight_log, picture
        Output files; defaults under ``runs_dir`` / ``flights_dir`` named by UTC time and scenario.
    say
        Called with one line per stage (the CLI prints them).
    on_generation
        Called with each generation's history entry (evaluations so far, …) after the run log has it.
    warn
        Called once with a warning when, at the evolution's rate, the whole budget would take over an
        hour (`missionplanner.progress.EtaWarning`); default `warnings.warn` with a ``RuntimeWarning``.
        The CLI prints it on stderr.

    Raises
    ------
    MissionPlannerError
        Any failure (bad input, data, planning, link, protocol), with its own exit code. The run log
        is still written, with status "failed" and the error.

    Examples
    --------
    ``run_job(city="helsinki")`` runs the whole job: maps, planning, upload, simulated flight, logs and
    a picture. Even on a two-building city with 40 evaluations that takes seconds (the picture alone
    takes most of them), too slow for an example. Its cheap checks come first, so a typo fails before
    anything is loaded or planned:

    >>> run_job(city="helsinki", select="best")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: unknown selection 'best': use knee, weights:NAME=W,... or index:K
    >>> run_job(city="helsinki", time_scale=0)
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: --time-scale 0: must be a positive number
    """
    # imported when a job runs: the planner's stack costs a second of import time, which the other
    # ground-station commands (and `import ground_station`) should not pay
    from missionplanner.maps import load_or_build_maps, settings_with
    from missionplanner.mission.builder import build_mission
    from missionplanner.planner import ALGORITHMS, plan_path
    from missionplanner.plotting import plot_plan
    from missionplanner.scenario import resolve_endpoints
    from missionplanner.selection import parse_selection
    from missionplanner.selection import select as choose

    # cheap checks first: nothing is loaded or planned for a typo
    if not (time_scale > 0 and np.isfinite(time_scale)):
        raise InputError(f"--time-scale {time_scale}: must be a positive number")
    rule = parse_selection(select)
    changes: dict[str, Any] = {}
    if algorithm is not None:
        changes["algorithm"] = str(algorithm).lower().replace("-", "").replace("_", "")
        if changes["algorithm"] not in ALGORITHMS:
            raise InputError(f"--algorithm {algorithm!r}: choose one of {', '.join(ALGORITHMS)}")
    if evaluations is not None:
        if evaluations < 1:
            raise InputError(f"--evaluations {evaluations}: the budget must be at least 1 evaluation")
        changes["evaluations"] = int(evaluations)
    if population is not None:
        if population < 2:
            raise InputError(f"--population {population}: need at least 2 paths")
        changes["population"] = int(population)
    if seed is not None:
        changes["random_seed"] = int(seed)
    if top is not None:
        if not top > 0:
            raise InputError(f"--top {top}: the box height must be a positive number of metres")
        changes["top"] = float(top)
    if resolution is not None:
        changes["resolution"] = tuple(float(r) for r in resolution)
    for what, f, suffix in (("--run-log", run_log, ".mcap"), ("--flight-log", flight_log, ".mcap"),
                            ("--plot", picture, ".png")):
        if f is not None and Path(f).suffix.lower() != suffix:
            raise InputError(f"{what} {f}: expected a {suffix} file name")
    settings = settings_with(settings, **changes) if changes else settings
    check_flight_height(settings)
    check_selection_index(rule, settings)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    loaded: list[Any] = []  # the city model, when the maps had to be built: the run log draws it
    maps = load_or_build_maps(city, bbox=bbox, towers=towers, settings=settings, cache_dir=Path(cache_dir),
                              progress=progress, on_city=loaded.append)
    timings["maps"] = time.perf_counter() - t0
    say(f"maps {maps.spec.shape[0]}×{maps.spec.shape[1]}×{maps.spec.shape[2]} nodes "
        f"({maps.metadata.get('cache', 'built')}) in {timings['maps']:.1f} s")
    ends = resolve_endpoints(maps, start=start, goal=goal, city=city)
    name = ends.name or "custom"
    stamp_path = default_run_log_path(name, root=runs_dir)
    run_path = Path(run_log) if run_log is not None else stamp_path
    flight_path = Path(flight_log) if flight_log is not None else Path(flights_dir) / stamp_path.name
    picture_path = Path(picture) if picture is not None else run_path.with_suffix(".png")
    with RunLogWriter(run_path, frame=maps.frame) as log:
        log.log_settings(settings, city=str(city), start=ends.start_geodetic, goal=ends.goal_geodetic,
                         algorithm=settings.algorithm, seed=settings.random_seed, bbox=bbox, name=name,
                         select=str(rule), standard=standard, vehicle=vehicle, firmware=firmware, profile=profile,
                         connect=connect, dry_run=dry_run, towers=towers, cache_dir=cache_dir)
        log.log_maps(maps)
        from missionplanner.runlog.city import city_layer

        layer = city_layer(city, maps=maps, city=loaded[-1] if loaded else None, settings=settings)
        if layer is not None:
            log.log_city(layer)
        t1 = time.perf_counter()
        result = plan_path(maps, start=ends.start, goal=ends.goal, settings=settings, standard=standard,
                           progress=progress,
                           callback=_chain(log.log_history, EtaWarning(settings.evaluations, on_generation,
                                                                       warn=warn or _runtime_warning)))
        timings["plan"] = time.perf_counter() - t1
        log.log_plan_result(result)
        index = choose(result.F, rule, feasible=result.feasible)
        log.log_selection(method=rule.kind, index=index, weights=rule.named_weights)
        if not result.feasible.any():  # the run log keeps the infeasible set (status failed)
            raise PlanningError(infeasible_reason(result))
        say(f"planned {len(result)} Pareto paths ({int(result.feasible.sum())} feasible) with "
            f"{result.evaluations} evaluations in {timings['plan']:.1f} s; chosen #{index} ({rule})")
        t2 = time.perf_counter()
        build = build_mission(result.points[index], maps=maps, start_alt=float(ends.start[2]), vehicle=vehicle,
                              firmware=firmware, profile=profile, settings=settings)
        timings["mission"] = time.perf_counter() - t2
        plan = build.plan
        log.log_mission(plan)
        rep = build.report
        say(f"mission: {rep.waypoint_count} waypoints, {rep.item_count} items, max deviation "
            f"{rep.max_deviation:.2f} m" + "".join(f"\n  warning: {w}" for w in rep.warnings))
        objectives = {n: float(v) for n, v in zip(OBJECTIVES, result.F[index], strict=True)}
        for key in ("energy_wh", "length_m", "flight_time_s"):
            if key in result.summary:
                objectives[key] = float(result.summary[key][index])
        job = JobResult(scenario=name, start=ends.start_geodetic, goal=ends.goal_geodetic,
                        selected=int(index), method=str(rule), objectives=objectives, pareto_size=len(result),
                        feasible=int(result.feasible.sum()), waypoints=rep.waypoint_count, items=rep.item_count,
                        timings=timings, warnings=list(rep.warnings))
        job.files["picture"] = str(plot_plan(result, maps, picture_path, selected=index,
                                             title=f"{Path(str(city)).stem}: {name}, chosen #{index} ({rule})"))
        if not dry_run:
            t3 = time.perf_counter()
            upload, flown = _upload_and_fly(plan, log=log, connect=connect, settings=settings,
                                            time_scale=time_scale, flight_log=flight_path, say=say, baud=baud,
                                            signing=signing)
            timings["upload_fly"] = time.perf_counter() - t3
            job.upload, job.verified = upload, True
            if flown is not None:
                job.files["flight_log"] = str(flown)
                comparison, _ = compare_flight(plan, read_flight_log(flown), curve=result.points[index],
                                               curve_frame=maps.frame)
                job.flight = asdict(comparison)
                say(f"flown in {comparison.duration:.0f} s simulated: max cross-track "
                    f"{comparison.max_cross_track:.2f} m, max altitude error {comparison.max_alt_error:.2f} m, "
                    f"max distance to the planned curve {comparison.max_curve_deviation:.2f} m, "
                    f"{comparison.waypoints_reached}/{comparison.waypoints_planned} waypoints reached")
    job.files["run_log"] = str(log.path)
    timings["total"] = time.perf_counter() - t0
    return job


def format_job(job: JobResult) -> str:
    """The job's summary: chosen path's objectives, waypoint count, upload, flight, files written.

    Examples
    --------
    The summary of a dry run (no upload, no flight):

    >>> job = JobResult(scenario="custom", start=(60.1701, 24.9402, 0.0), goal=(60.1718, 24.9438, 0.0),
    ...                 selected=5, method="knee", pareto_size=17, feasible=17, waypoints=9, items=18,
    ...                 objectives={"risk": 1513.2, "radio": 27587.0, "energy": 14402.5, "noise": 7820.1})
    >>> print(format_job(job))
    scenario   custom: 60.170100,24.940200 → 60.171800,24.943800
    chosen     #5 of 17 Pareto paths (17 feasible) by knee
    objectives risk 1513.2, radio 27587, energy 14402, noise 7820.1
    mission    9 waypoints, 18 items, not uploaded (dry run)
    """
    o = job.objectives
    lines = [f"scenario   {job.scenario}: {job.start[0]:.6f},{job.start[1]:.6f} → {job.goal[0]:.6f},{job.goal[1]:.6f}",
             f"chosen     #{job.selected} of {job.pareto_size} Pareto paths ({job.feasible} feasible) by {job.method}",
             "objectives " + ", ".join(f"{n} {o[n]:.5g}" for n in OBJECTIVES)
             + (f"; {o['energy_wh']:.2f} Wh, {o['length_m']:.0f} m, {o['flight_time_s']:.0f} s"
                if "energy_wh" in o else ""),
             f"mission    {job.waypoints} waypoints, {job.items} items"
             + (", not uploaded (dry run)" if job.upload is None else ", uploaded and verified")]
    if job.flight is not None:
        f = job.flight
        lines.append(f"flight     {f['duration']:.0f} s simulated, max cross-track {f['max_cross_track']:.2f} m, "
                     f"max altitude error {f['max_alt_error']:.2f} m, "
                     + ("" if f.get("max_curve_deviation") is None
                        else f"planned curve within {f['max_curve_deviation']:.2f} m, ")
                     + f"{f['waypoints_reached']}/"
                     f"{f['waypoints_planned']} waypoints reached")
    lines += [f"{key:<10} {value}" for key, value in job.files.items() if value]
    return "\n".join(lines)
