"""The ``missionplanner`` command.

    missionplanner maps --city helsinki|FILE [--bbox W,S,E,N] [--top 300] [--resolution 4,4,10]
                        [--towers CSV] [--plot FILE.png] [--cache-dir maps/cache] [--no-cache]
    missionplanner plan --city helsinki|FILE [--start LAT,LON[,ALT] --goal LAT,LON[,ALT]]
                        [--algorithm nsga3|rvea|smsemoa] [--standard] [--evaluations N] [--seed N]
                        [--select knee|weights:NAME=W,...|index:K] [--plot FILE.png] [--json]
                        [--export FILE.plan|.waypoints|.geojson]

Each subcommand has one ``add_<name>_parser`` function that declares its options and one
``run_<name>`` function that does the work; `build_parser` collects them. Errors the user can fix are
`missionplanner.errors.MissionPlannerError`s: printed as one line on stderr, exit code ≠ 0.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from missionplanner.errors import InputError, MissionPlannerError
from missionplanner.settings import DEFAULT, Settings, parse_overrides


def parse_floats(text: str, *, n: int, what: str) -> tuple[float, ...]:
    """``"4,4,10"`` → (4.0, 4.0, 10.0), exactly ``n`` finite numbers, or `InputError`."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError as exc:
        raise InputError(f"{what} {text!r}: expected {n} comma-separated numbers") from exc
    if len(values) != n or any(v != v or v in (float("inf"), float("-inf")) for v in values):
        raise InputError(f"{what} {text!r}: expected {n} comma-separated finite numbers")
    return values


def parse_resolution(text: str) -> tuple[float, float, float]:
    """``--resolution x,y,z`` in metres, all positive (one number means the same on every axis)."""
    parts = str(text).split(",")
    vals = parse_floats(text, n=1, what="--resolution") * 3 if len(parts) == 1 \
        else parse_floats(text, n=3, what="--resolution")
    if any(v <= 0 for v in vals):
        raise InputError(f"--resolution {text!r}: cell sizes must be positive metres")
    return vals  # type: ignore[return-value]


def parse_bbox(text: str) -> tuple[float, float, float, float]:
    """``--bbox W,S,E,N`` in degrees."""
    from missionplanner.maps import check_bbox

    return check_bbox(parse_floats(text, n=4, what="--bbox"))


# --- settings ---------------------------------------------------------------------------------------

_RESOLUTION = ",".join(f"{r:g}" for r in DEFAULT.resolution)


def add_set_option(p: argparse.ArgumentParser) -> None:
    """``--set NAME=VALUE`` (repeatable): any setting of the README's settings table."""
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="overrides",
                   help="change any setting of the README's settings table, VALUE as JSON (true, 5, [4,4,10]); "
                        "repeatable; an option of its own (--top, --evaluations, ...) wins over it")


def set_settings(args: argparse.Namespace) -> Settings:
    """The defaults with the ``--set`` overrides of ``args`` (none if the command has no ``--set``).

    Raises
    ------
    InputError
        A bad ``--set`` (`missionplanner.settings.parse_overrides`).
    """
    return DEFAULT.replace(**parse_overrides(getattr(args, "overrides", None) or []))


def resolved_settings(args: argparse.Namespace, *, top: float | None = None, resolution: str | None = None,
                      **options: Any) -> Settings:
    """The defaults, then ``--set``, then the options given on the command line (those not None).

    Raises
    ------
    InputError
        A bad ``--set``, a box height that is not positive, a resolution that is not three numbers.
    """
    from missionplanner.maps import settings_with

    settings = set_settings(args)
    given = {k: v for k, v in options.items() if v is not None}
    if top is not None:
        given["top"] = float(top)
    if resolution is not None:
        given["resolution"] = parse_resolution(resolution)
    settings = settings_with(settings, **given) if given else settings
    if not settings.top > 0:
        raise InputError(f"--top {settings.top}: the box height must be a positive number of metres")
    return settings


# --- maps ---------------------------------------------------------------------------------------------

def add_maps_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``missionplanner maps``."""
    p = sub.add_parser("maps", help="build (or load from the cache) the objective and constraint maps of a city",
                       description="Build the paper's risk, noise and radio-disturbance maps and the height and "
                                   "obstacle maps of a box, cache them under maps/cache, print a summary.")
    p.add_argument("--city", required=True, metavar="helsinki|FILE|place:NAME",
                   help="'helsinki' (embedded sample), an .osm/.xml/.pbf file, or place:NAME (online)")
    p.add_argument("--bbox", metavar="W,S,E,N", help="planning box in degrees (default: the file's bounds)")
    p.add_argument("--top", type=float, metavar="M", help=f"box height in metres (default {DEFAULT.top:g})")
    p.add_argument("--resolution", metavar="X,Y,Z", help=f"cell size in metres (default {_RESOLUTION})")
    p.add_argument("--towers", type=Path, metavar="CSV", help="OpenCelliD CSV of radio towers")
    add_set_option(p)
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="write a picture of the maps")
    p.add_argument("--cache-dir", type=Path, default=Path("maps/cache"), help="cache folder (default %(default)s)")
    p.add_argument("--no-cache", action="store_true", help="build even if cached, and do not write the cache")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run_maps)
    return p


def run_maps(args: argparse.Namespace) -> int:
    """``missionplanner maps``: build or load the maps, print the summary, optionally plot."""
    from missionplanner.city import load_city
    from missionplanner.maps import build_maps, load_or_build_maps, plot_maps

    settings = resolved_settings(args, top=args.top, resolution=args.resolution)
    bbox = parse_bbox(args.bbox) if args.bbox else None
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise InputError(f"--plot {args.plot}: expected a .png file name")
    progress = not args.quiet
    t0 = time.perf_counter()
    if args.no_cache:
        city = load_city(args.city, bbox=bbox, towers=args.towers, settings=settings, progress=progress)
        print(city.summary())
        maps = build_maps(city, bbox=bbox, settings=settings, progress=progress)
        maps.metadata["cache"] = "off"
    else:
        maps = load_or_build_maps(args.city, bbox=bbox, towers=args.towers, settings=settings,
                                  cache_dir=args.cache_dir, progress=progress,
                                  on_city=lambda c: print(c.summary()))
    elapsed = time.perf_counter() - t0
    print(summarize_maps(maps))
    print(f"  {elapsed:.2f} s ({maps.metadata.get('cache', '')})")
    if args.plot is not None:
        plot_maps(maps, args.plot)
        print(f"  picture: {args.plot}")
    return 0


def summarize_maps(maps: object) -> str:
    """A few lines about a `MapSet`."""
    m = maps  # a MapSet; typed loosely to keep the CLI import-light
    spec, frame, meta = m.spec, m.frame, m.metadata  # type: ignore[attr-defined]
    c = meta.get("counts", {})
    w, s, e, n = frame.bbox
    lines = [f"maps of {meta.get('city', '?')}: box W,S,E,N = {w:.6f},{s:.6f},{e:.6f},{n:.6f}",
             f"  {frame.size[0]:.0f} × {frame.size[1]:.0f} × {frame.size[2]:.0f} m, cells "
             f"{' × '.join(f'{r:g}' for r in spec.resolution)} m, nodes {' × '.join(map(str, spec.shape))}",
             f"  in the box: {c.get('buildings', 0)} buildings ({c.get('sensitive_buildings', 0)} sensitive), "
             f"{c.get('obstacles', 0)} tall obstacles, {c.get('streets', 0)} streets, tallest {c.get('max_height', 0):.0f} m; "
             f"{c.get('towers', 0)} radio towers ({c.get('towers_inside', 0)} inside)"]
    cr = meta.get("city_report", {})
    if cr:
        rules = ", ".join(f"{k} {v}" for k, v in cr.get("height_rules", {}).items())
        lines.append(f"  city data: {cr.get('buildings', 0)} buildings (height rule: {rules}), "
                     f"{cr.get('sensitive', 0)} sensitive; towers from {cr.get('tower_source', '?')}")
    for name, g in m.objectives.items():  # type: ignore[attr-defined]
        lines.append(f"  {name:6s} F̃ in [{float(g.data.min()):.3g}, {float(g.data.max()):.3g}] "
                     f"(shift {g.metadata.get('shift', 0):.3g})")
    lines.append(f"  height F_H max {float(m.height.data.max()):.0f} m, obstacle F_O max "  # type: ignore[attr-defined]
                 f"{float(m.obstacle.data.max()):.1f} cells, min flight height {m.min_flight_height:g} m")  # type: ignore[attr-defined]
    return "\n".join(lines)


# --- plan ---------------------------------------------------------------------------------------------

def add_plan_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``missionplanner plan``."""
    p = sub.add_parser("plan", help="plan a Pareto set of 3-D paths between two points and pick one",
                       description="Hybrid many-objective planning (Dijkstra seeds, ANCP, niching, NSGA-III/"
                                   "RVEA/SMS-EMOA) over the maps of a city; prints the Pareto set and the "
                                   "selected path, optionally as JSON, a picture or a mission file.")
    p.add_argument("--city", required=True, metavar="helsinki|FILE", help="'helsinki' or an .osm/.pbf file")
    p.add_argument("--bbox", metavar="W,S,E,N", help="planning box in degrees (default: the file's bounds)")
    p.add_argument("--top", type=float, metavar="M", help=f"box height in metres (default {DEFAULT.top:g})")
    p.add_argument("--resolution", metavar="X,Y,Z", help=f"map cell size in metres (default {_RESOLUTION})")
    p.add_argument("--towers", type=Path, metavar="CSV", help="OpenCelliD CSV of radio towers")
    p.add_argument("--cache-dir", type=Path, default=Path("maps/cache"), help="map cache folder")
    p.add_argument("--start", metavar="LAT,LON[,ALT]", help="start, ALT metres above ground (default 0)")
    p.add_argument("--goal", metavar="LAT,LON[,ALT]", help="goal (default: the city's public pair)")
    p.add_argument("--algorithm", metavar="nsga3|rvea|smsemoa",
                   help=f"many-objective algorithm (default {DEFAULT.algorithm})")
    p.add_argument("--standard", action="store_true",
                   help="the paper's baseline: no seeds, straight-line initial paths")
    p.add_argument("--evaluations", type=int, metavar="N", help=f"evaluation budget (default {DEFAULT.evaluations})")
    p.add_argument("--population", type=int, metavar="N", help=f"population size (default {DEFAULT.population})")
    p.add_argument("--seed", type=int, metavar="N", help=f"random seed (default {DEFAULT.random_seed})")
    add_set_option(p)
    p.add_argument("--select", default="knee", metavar="knee|weights:NAME=W,...|index:K",
                   help="which Pareto path to pick (default knee)")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="write a picture of the run")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.add_argument("--export", type=Path, metavar="FILE.plan|.waypoints|.geojson",
                   help="write the selected path as a mission file")
    p.add_argument("--vehicle", default="copter", help="mission vehicle type for --export (copter|vtol)")
    p.add_argument("--firmware", default="ardupilot", help="mission dialect for --export (ardupilot|px4)")
    p.add_argument("--profile", default="paper", help="vehicle speed profile for --export")
    p.add_argument("--run-log", type=Path, metavar="FILE.mcap",
                   help="MCAP log of the run (default: sim_logs/runs/<UTC time>_<scenario>.mcap)")
    p.add_argument("--no-run-log", action="store_true", help="do not write the MCAP run log")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run_plan)
    return p


def run_plan(args: argparse.Namespace) -> int:
    """``missionplanner plan``: maps → endpoints → plan → select → report (text or JSON), plot, export."""
    import json

    from missionplanner.maps import load_or_build_maps
    from missionplanner.planner import ALGORITHMS, plan_path, plot_plan
    from missionplanner.scenario import resolve_endpoints
    from missionplanner.selection import parse_selection, select

    # cheap checks first: nothing is loaded or planned for a typo
    algorithm = None if args.algorithm is None else str(args.algorithm).lower().replace("-", "").replace("_", "")
    settings = resolved_settings(args, top=args.top, resolution=args.resolution, evaluations=args.evaluations,
                                 population=args.population, random_seed=args.seed, algorithm=algorithm)
    if settings.algorithm not in ALGORITHMS:
        raise InputError(f"--algorithm {settings.algorithm!r}: choose one of {', '.join(ALGORITHMS)}")
    if settings.evaluations < 1:
        raise InputError(f"--evaluations {settings.evaluations}: the budget must be at least 1 evaluation")
    if settings.population < 2:
        raise InputError(f"--population {settings.population}: need at least 2 paths")
    rule = parse_selection(args.select)
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise InputError(f"--plot {args.plot}: expected a .png file name")
    if args.export is not None and args.export.suffix.lower() not in (".plan", ".waypoints", ".txt", ".geojson"):
        raise InputError(f"--export {args.export}: expected a .plan, .waypoints or .geojson file name")
    if args.run_log is not None and args.run_log.suffix.lower() != ".mcap":
        raise InputError(f"--run-log {args.run_log}: expected a .mcap file name")
    bbox = parse_bbox(args.bbox) if args.bbox else None
    progress = not args.quiet
    say = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    t0 = time.perf_counter()
    maps = load_or_build_maps(args.city, bbox=bbox, towers=args.towers, settings=settings,
                              cache_dir=args.cache_dir, progress=progress)
    t_maps = time.perf_counter() - t0
    ends = resolve_endpoints(maps, start=args.start, goal=args.goal, city=args.city)
    with contextlib.ExitStack() as stack:
        log = None
        if not args.no_run_log:
            from missionplanner.runlog import RunLogWriter, default_run_log_path

            log_path = args.run_log or default_run_log_path(ends.name or "custom")
            log = stack.enter_context(RunLogWriter(log_path, frame=maps.frame))
            log.log_settings(settings, city=str(args.city), start=ends.start_geodetic, goal=ends.goal_geodetic,
                             algorithm=settings.algorithm, seed=settings.random_seed, bbox=bbox, name=ends.name,
                             select=str(rule), standard=bool(args.standard))
            log.log_maps(maps)
        result = plan_path(maps, start=ends.start, goal=ends.goal, settings=settings, algorithm=settings.algorithm,
                           standard=args.standard, progress=progress,
                           callback=None if log is None else log.log_history)
        result.timings["maps"] = t_maps
        chosen = select(result.F, rule, feasible=result.feasible)
        if log is not None:
            log.log_plan_result(result)
            log.log_selection(method=rule.kind, index=chosen, weights=rule.named_weights)
        exported = None
        if args.export is not None:
            from missionplanner.mission.builder import build_mission
            from missionplanner.mission.files import write_mission_file

            build = build_mission(result.points[chosen], maps=maps, start_alt=float(ends.start[2]),
                                  vehicle=args.vehicle, firmware=args.firmware, profile=args.profile,
                                  settings=settings)
            for warning in build.report.warnings:
                say(f"  mission warning: {warning}")
            for flag in build.report.px4_flags:
                say(f"  PX4 would reject or ignore: {flag}")
            exported = write_mission_file(build.plan, args.export)
            if log is not None:
                log.log_mission(build.plan)
    run_log = None if log is None else log_path
    if args.plot is not None:
        plot_plan(result, maps, args.plot, selected=chosen,
                  title=f"{Path(str(args.city)).stem}: {ends.name or 'custom pair'}")
    if args.json:
        doc = result.as_dict(selected=chosen)
        doc["selection"] = str(rule)
        doc["endpoints"] = {"name": ends.name, "start": list(ends.start_geodetic), "goal": list(ends.goal_geodetic)}
        doc["plot"] = str(args.plot) if args.plot is not None else None
        doc["export"] = str(exported) if exported is not None else None
        doc["run_log"] = str(run_log) if run_log is not None else None
        print(json.dumps(doc, allow_nan=False, default=float))
        return 0
    say(summarize_plan(result, chosen, rule=str(rule), name=ends.name))
    if args.plot is not None:
        say(f"  picture: {args.plot}")
    if exported is not None:
        say(f"  mission: {exported}")
    if run_log is not None:
        say(f"  run log: {run_log}")
    return 0


def table_rows(F: Any, feasible: Any, chosen: int, *, limit: int = 12) -> list[int]:
    """Which Pareto paths the text table shows: all of a small set; of a large one the chosen path,
    the best feasible path in each objective, then evenly spread others, up to ``limit``."""
    n = len(F)
    if n <= limit:
        return list(range(n))
    import numpy as np

    pool = np.flatnonzero(feasible) if np.any(feasible) else np.arange(n)
    keep = {int(chosen), *(int(pool[np.argmin(F[pool, k])]) for k in range(F.shape[1]))}
    for i in np.linspace(0, n - 1, limit).astype(int):
        if len(keep) >= limit:
            break
        keep.add(int(i))
    return sorted(keep)


def summarize_plan(result: object, chosen: int, *, rule: str, name: str | None = None) -> str:
    """The Pareto set as a small table (a large set: the chosen path, each objective's best and a
    spread of others), the selection marked."""
    r = result  # a PlanResult; typed loosely to keep the CLI import-light
    F, feas, sm = r.F, r.feasible, r.summary  # type: ignore[attr-defined]
    t = r.timings  # type: ignore[attr-defined]
    nich = r.niching  # type: ignore[attr-defined]
    lines = [f"{'standard' if r.standard else 'hybrid'} {r.algorithm}{f' on {name}' if name else ''}: "  # type: ignore[attr-defined]
             f"{len(F)} Pareto paths ({int(feas.sum())} feasible), n_p = {r.n_control}, "  # type: ignore[attr-defined]
             f"{r.evaluations} evaluations in {t.get('total', 0):.2f} s "  # type: ignore[attr-defined]
             f"(seeds {t.get('grid', 0) + t.get('seeds', 0):.2f}, ANCP {t.get('ancp', 0):.2f}, "
             f"evolution {t.get('evolution', 0):.2f} s)"]
    if nich.get("still_niched"):
        lines.append("  WARNING: the run ended still niched: some seed's niche never became feasible")
    if nich.get("forced"):
        lines.append(f"  note: one niche stayed infeasible; the niches were merged anyway after "
                     f"{nich.get('merged_at')} evaluations (niche_stall_generations)")
    lines.append(f"  {'#':>3} {'risk':>10} {'radio':>10} {'energy J':>10} {'Wh':>6} {'min':>5} {'noise':>10} feasible")
    rows = table_rows(F, feas, chosen)
    for i in rows:
        mark = "*" if i == chosen else " "
        lines.append(f"{mark} {i:>3} {F[i, 0]:>10.4g} {F[i, 1]:>10.4g} {F[i, 2]:>10.4g} "
                     f"{sm['energy_wh'][i]:>6.2f} {sm['flight_time_s'][i] / 60:>5.1f} {F[i, 3]:>10.4g} "
                     f"{'yes' if feas[i] else 'NO'}")
    if len(rows) < len(F):
        lines.append(f"  ({len(rows)} of {len(F)} shown: the chosen path, the best in each objective and a "
                     "spread of the others; --json or --run-log for all)")
    lines.append(f"  selected #{chosen} by {rule}")
    return "\n".join(lines)


# --- the command --------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """The ``missionplanner`` parser with one subparser per subcommand (``add_<name>_parser``)."""
    parser = argparse.ArgumentParser(prog="missionplanner",
                                     description="Many-objective urban drone path planning (Hohmann et al. 2023).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_maps_parser(sub)
    add_plan_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "run", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.run(args))
    except MissionPlannerError as exc:
        print(f"missionplanner {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("missionplanner: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
