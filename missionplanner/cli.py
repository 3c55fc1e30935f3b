"""The ``missionplanner`` command.

    missionplanner maps --city helsinki|FILE [--bbox W,S,E,N] [--top 300] [--resolution 4,4,10]
                        [--towers CSV] [--plot FILE.png] [--cache-dir maps/cache] [--no-cache]
    missionplanner plan --city helsinki|FILE [--start LAT,LON[,ALT] --goal LAT,LON[,ALT]]
                        [--algorithm nsga3|rvea|smsemoa] [--standard] [--evaluations N] [--seed N]
                        [--select knee|weights:NAME=W,...|index:K] [--plot FILE.png] [--json]
                        [--export FILE.plan|.waypoints|.geojson|.kml]
    missionplanner batch PAIRS|--generate N --city CITY [--workers N | --scheduler tcp://HOST:8786]
                        [--out DIR] [--evaluations N] [--algorithm ...] [--select ...] [--set NAME=VALUE]

Each subcommand has one ``add_<name>_parser`` function that declares its options and one
``run_<name>`` function that does the work; `build_parser` collects them. Errors the user can fix are
`missionplanner.errors.MissionPlannerError`s: printed as one line on stderr, exit code ≠ 0 (`EXIT_CODES`);
with ``--json`` stdout holds exactly one JSON object, the result or an error object, as ``ground-station``'s.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import re
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from missionplanner import __version__
from missionplanner.errors import InputError, MissionPlannerError, PlanningError
from missionplanner.progress import EtaWarning  # the ETA warning is the library's; the name stays here too
from missionplanner.settings import DEFAULT, Settings, parse_overrides

if TYPE_CHECKING:  # for the annotations only: the CLI imports the planner's modules when a command runs
    from missionplanner.city import CityModel
    from missionplanner.grids import MapSet
    from missionplanner.planner import PlanResult

# The subset of ``ground-station``'s exit codes this command can end with (same numbers, same meaning).
EXIT_CODES = {
    0: "success",
    1: "other error",
    2: "bad command line or input (option, file name, coordinate, --set)",
    3: "map, towers or mission data corrupt or unusable",
    4: "planning failed (no seed path between start and goal, no feasible path, mission cannot be built)",
    130: "interrupted (Ctrl-C); logs written so far are finished, not left half-written",
    141: "stdout closed early (its reader, such as head, exited first)",
    143: "terminated (SIGTERM), as Ctrl-C",
}

# Mission builder choices, spelled out so that --help needs no import of the (slow to import) builder;
# tests/test_cli_polish.py checks them against missionplanner.mission.
VEHICLES = ("copter", "vtol")
FIRMWARES = ("ardupilot", "px4")
PROFILES = ("paper", "arducopter", "px4")


def exit_codes_epilog(codes: dict[int, str]) -> str:
    """The ``exit codes:`` block of a ``--help`` text."""
    return "exit codes:\n" + "\n".join(f"  {k:>3}  {v}" for k, v in codes.items())


def plain_help(text: str) -> str:
    """A docstring as ``--help`` text: reStructuredText literals (````x````) and roles (`x`) without
    their markup, which a terminal shows raw."""
    return re.sub(r"`([^`\n]+)`", r"\1", re.sub(r"``([^`\n]+)``", r"\1", text))


class DeprecatedFlag(argparse.Action):
    """A renamed flag that keeps working for one release: it sets the new flag's value and warns on
    stderr (see CHANGELOG.md)."""

    def __init__(self, option_strings: Sequence[str], dest: str, *, replacement: str, **kwargs: Any) -> None:
        self.replacement = replacement
        super().__init__(option_strings, dest, nargs=0, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        print(f"{parser.prog}: warning: {option_string} is deprecated and will be removed in the next "
              f"release; use {self.replacement}", file=sys.stderr)
        setattr(namespace, self.dest, True)


def add_quiet_option(p: argparse.ArgumentParser, what: str = "no progress bar on stderr") -> None:
    """``--quiet`` (every command has it under this name) and its deprecated alias ``--no-progress``."""
    p.add_argument("--quiet", "-q", action="store_true", help=what)
    p.add_argument("--no-progress", dest="quiet", action=DeprecatedFlag, replacement="--quiet",
                   help="deprecated alias of --quiet (removed in the next release)")


def add_json_option(p: argparse.ArgumentParser) -> None:
    """``--json``: one JSON object on stdout, the result or, on failure, an error object."""
    p.add_argument("--json", action="store_true",
                   help="print exactly one JSON object on stdout: the result, or on failure an error object "
                        "(ok false, error, message, exit_code)")


class UsageExit(SystemExit):
    """A command-line usage error (exit code 2) that remembers its message, so that ``--json`` can
    report it as an error object."""

    def __init__(self, message: str) -> None:
        super().__init__(2)
        self.message = message


class Parser(argparse.ArgumentParser):
    """`argparse.ArgumentParser` whose usage errors raise `UsageExit` (its subparsers inherit it)."""

    def error(self, message: str) -> Any:
        self.print_usage(sys.stderr)
        text = f"{self.prog}: error: {message}"
        print(text, file=sys.stderr)
        raise UsageExit(text)


def error_object(exc: BaseException, code: int, command: str | None = None) -> dict[str, Any]:
    """The ``--json`` object of a failure (the same keys ``ground-station`` prints)."""
    doc: dict[str, Any] = {"ok": False, "error": type(exc).__name__,
                           "message": getattr(exc, "message", None) or str(exc), "exit_code": code}
    if command is not None:
        doc["command"] = command
    return doc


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
    x, y, z = vals
    return x, y, z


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
                                   "obstacle maps of a box, cache them under maps/cache, print a summary.",
                       epilog=exit_codes_epilog(EXIT_CODES), formatter_class=argparse.RawDescriptionHelpFormatter)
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
    add_json_option(p)
    add_quiet_option(p)
    p.set_defaults(run=run_maps)
    return p


def run_maps(args: argparse.Namespace) -> int:
    """``missionplanner maps``: build or load the maps, print the summary (or ``--json``), optionally plot."""
    from missionplanner.city import load_city
    from missionplanner.maps import build_maps, load_or_build_maps
    from missionplanner.plotting import plot_maps

    settings = resolved_settings(args, top=args.top, resolution=args.resolution)
    bbox = parse_bbox(args.bbox) if args.bbox else None
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise InputError(f"--plot {args.plot}: expected a .png file name")
    progress = not args.quiet
    # with --json, stdout carries only the JSON object: the text goes to stderr
    say = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    t0 = time.perf_counter()
    if args.no_cache:
        city = load_city(args.city, bbox=bbox, towers=args.towers, settings=settings, progress=progress)
        say(city_summary(city))
        maps = build_maps(city, bbox=bbox, settings=settings, progress=progress)
        maps.metadata["cache"] = "off"
    else:
        maps = load_or_build_maps(args.city, bbox=bbox, towers=args.towers, settings=settings,
                                  cache_dir=args.cache_dir, progress=progress,
                                  on_city=lambda c: say(city_summary(c)))
    elapsed = time.perf_counter() - t0
    if args.plot is not None:
        plot_maps(maps, args.plot)
    if args.json:
        print(json.dumps(maps_document(maps, seconds=elapsed, plot=args.plot), allow_nan=False, default=float))
        return 0
    print(summarize_maps(maps))
    print(f"  {elapsed:.2f} s ({maps.metadata.get('cache', '')})")
    if args.plot is not None:
        print(f"  picture: {args.plot}")
    return 0


def city_summary(city: CityModel) -> str:
    """`CityModel.summary`, said to be about the whole file: the maps summary counts what is in the box."""
    text = city.summary()
    return text.replace(" areas ()", " areas") + "\n  (the whole file; the box's own counts follow)"


def maps_document(maps: MapSet, *, seconds: float, plot: Path | None = None) -> dict[str, Any]:
    """The ``maps --json`` object: box, grid, counts in the box, the file's counts, each map's range."""
    m = maps
    meta = m.metadata
    return {"ok": True, "command": "maps", "city": meta.get("city"), "bbox": list(m.frame.bbox),
            "size_m": list(m.frame.size), "resolution_m": list(m.spec.resolution),
            "shape": list(m.spec.shape), "min_flight_height": m.min_flight_height,
            "counts": dict(meta.get("counts", {})), "city_report": meta.get("city_report", {}),
            "objectives": {name: {"min": float(g.data.min()), "max": float(g.data.max()),
                                  "shift": float(g.metadata.get("shift", 0))}
                           for name, g in m.objectives.items()},
            "height_max_m": float(m.height.data.max()),
            "obstacle_max_cells": float(m.obstacle.data.max()),
            "warnings": maps_warnings(m), "cache": meta.get("cache"), "seconds": seconds,
            "plot": None if plot is None else str(plot)}


def maps_warnings(maps: MapSet) -> list[str]:
    """What about a box the user should know before planning in it."""
    m = maps
    top = float(m.frame.size[2])
    tallest = float(m.metadata.get("counts", {}).get("max_height", 0.0))
    out = []
    if tallest > top:
        out.append(f"the tallest obstacle in the box ({tallest:.0f} m) is higher than the box top ({top:g} m): "
                   f"no path can pass over it; raise --top above {tallest:.0f} m to allow that")
    if top <= m.min_flight_height:
        out.append(f"the box top ({top:g} m) is not above the minimum flight height "
                   f"({m.min_flight_height:g} m): no path can cruise in it")
    return out


def summarize_maps(maps: MapSet) -> str:
    """A few lines about a `MapSet`: what is in the box, each map's range, and warnings."""
    m = maps
    spec, frame, meta = m.spec, m.frame, m.metadata
    c = meta.get("counts", {})
    cr = meta.get("city_report", {})
    w, s, e, n = frame.bbox

    def of_file(key: str) -> str:
        total = cr.get(key)
        return f" of {total}" if total is not None and total != c.get(key, 0) else ""

    lines = [f"maps of {meta.get('city', '?')}: box W,S,E,N = {w:.6f},{s:.6f},{e:.6f},{n:.6f}",
             f"  {frame.size[0]:.0f} × {frame.size[1]:.0f} × {frame.size[2]:.0f} m, cells "
             f"{' × '.join(f'{r:g}' for r in spec.resolution)} m, nodes {' × '.join(map(str, spec.shape))}",
             f"  in the box: {c.get('buildings', 0)}{of_file('buildings')} buildings "
             f"({c.get('sensitive_buildings', 0)} sensitive), {c.get('obstacles', 0)}{of_file('obstacles')} tall "
             f"obstacles, {c.get('streets', 0)} streets, tallest {c.get('max_height', 0):.0f} m; "
             f"{c.get('towers', 0)} radio towers ({c.get('towers_inside', 0)} inside)"]
    if cr:
        rules = ", ".join(f"{k} {v}" for k, v in cr.get("height_rules", {}).items())
        lines.append(f"  city data: {cr.get('buildings', 0)} buildings (height rule: {rules}), "
                     f"{cr.get('sensitive', 0)} sensitive; towers from {cr.get('tower_source', '?')}")
    for name, g in m.objectives.items():
        lines.append(f"  {name:6s} F̃ in [{float(g.data.min()):.3g}, {float(g.data.max()):.3g}] "
                     f"(shift {g.metadata.get('shift', 0):.3g})")
    lines.append(f"  height F_H max {float(m.height.data.max()):.0f} m, obstacle F_O max "
                 f"{float(m.obstacle.data.max()):.1f} cells, min flight height {m.min_flight_height:g} m")
    lines += [f"  WARNING: {w}" for w in maps_warnings(m)]
    return "\n".join(lines)


# --- plan ---------------------------------------------------------------------------------------------

def pair_box_options(city: Any, start: str | None, goal: str | None, margin: float | None) -> dict[str, Any]:
    """The ``pair`` and ``pair_margin`` arguments of `missionplanner.maps.load_or_build_maps` for
    ``--pair-margin`` (none without it): the points of ``--start``/``--goal``, else the city's pair.

    Raises
    ------
    InputError
        Only one of start and goal, a malformed point, no default pair, or a bad margin.
    """
    if margin is None:
        return {}
    from missionplanner.scenario import default_pair, parse_point

    if start is None and goal is None:
        _, s, g = default_pair(city)
    elif start is None or goal is None:
        raise InputError("give both --start and --goal, or neither for the city's default pair")
    else:
        s, g = parse_point(start, what="start"), parse_point(goal, what="goal")
    return {"pair": (s, g), "pair_margin": margin}


def add_plan_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``missionplanner plan``."""
    p = sub.add_parser("plan", help="plan a Pareto set of 3-D paths between two points and pick one",
                       description="Hybrid many-objective planning (Dijkstra seeds, ANCP, niching, NSGA-III/"
                                   "RVEA/SMS-EMOA) over the maps of a city; prints the Pareto set and the "
                                   "selected path, optionally as JSON, a picture or a mission file. "
                                   "Exits 4 when no feasible path is found.",
                       epilog=exit_codes_epilog(EXIT_CODES), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--city", required=True, metavar="helsinki|FILE|place:NAME",
                   help="'helsinki' (embedded sample), an .osm/.xml/.pbf file, or place:NAME (online)")
    p.add_argument("--bbox", metavar="W,S,E,N", help="planning box in degrees (default: the file's bounds)")
    p.add_argument("--top", type=float, metavar="M", help=f"box height in metres (default {DEFAULT.top:g})")
    p.add_argument("--resolution", metavar="X,Y,Z", help=f"map cell size in metres (default {_RESOLUTION})")
    p.add_argument("--towers", type=Path, metavar="CSV", help="OpenCelliD CSV of radio towers")
    p.add_argument("--cache-dir", type=Path, default=Path("maps/cache"), help="map cache folder")
    p.add_argument("--pair-margin", type=float, metavar="M",
                   help="build the maps only for the box around start and goal, grown by M metres (inside "
                        "--bbox or the file's bounds): faster on a big city, but it gives up every path that "
                        "would leave that box, and its risk, noise and obstacle maps near the edge see only "
                        "what is inside; the paper's method assumes the whole box (the default)")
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
    add_json_option(p)
    p.add_argument("--export", type=Path, metavar="FILE.plan|.waypoints|.geojson|.kml",
                   help="write the selected path as a mission file (.kml for viewing in Google Earth)")
    p.add_argument("--vehicle", default="copter", choices=VEHICLES,
                   help="mission vehicle type for --export (default %(default)s)")
    p.add_argument("--firmware", default="ardupilot", choices=FIRMWARES,
                   help="mission dialect for --export (default %(default)s)")
    p.add_argument("--profile", default="paper", choices=PROFILES,
                   help="speed/climb/descent preset for --export: paper 14/2/1 m/s, arducopter 10/2.5/1.5, "
                        "px4 5/3/1.5 (default %(default)s)")
    p.add_argument("--run-log", type=Path, metavar="FILE.mcap",
                   help="MCAP log of the run (default: sim_logs/runs/<UTC time>_<scenario>.mcap)")
    p.add_argument("--no-run-log", action="store_true", help="do not write the MCAP run log")
    add_quiet_option(p)
    p.set_defaults(run=run_plan)
    return p


def run_plan(args: argparse.Namespace) -> int:
    """``missionplanner plan``: maps → endpoints → plan → select → report (text or JSON), plot, export.

    Raises
    ------
    PlanningError
        No feasible path (exit code 4; the run log and the picture are still written).
    """
    from missionplanner.maps import load_or_build_maps
    from missionplanner.planner import ALGORITHMS, plan_path
    from missionplanner.planner.result import infeasible_reason
    from missionplanner.plotting import plot_plan
    from missionplanner.scenario import check_flight_height, resolve_endpoints
    from missionplanner.selection import check_selection_index, parse_selection, select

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
    check_flight_height(settings)
    rule = parse_selection(args.select)
    check_selection_index(rule, settings)
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise InputError(f"--plot {args.plot}: expected a .png file name")
    if args.export is not None and args.export.suffix.lower() not in (".plan", ".waypoints", ".txt", ".geojson", ".kml"):
        raise InputError(f"--export {args.export}: expected a .plan, .waypoints, .geojson or .kml file name")
    if args.run_log is not None and args.run_log.suffix.lower() != ".mcap":
        raise InputError(f"--run-log {args.run_log}: expected a .mcap file name")
    bbox = parse_bbox(args.bbox) if args.bbox else None
    progress = not args.quiet
    say = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    if settings.evaluations < settings.population:
        say(f"  note: --evaluations {settings.evaluations} is below the population ({settings.population}): "
            "the run evaluates only part of its initial paths and does not evolve them")
    t0 = time.perf_counter()
    loaded: list[CityModel] = []  # the city, when the maps had to be built: the run log draws it
    maps = load_or_build_maps(args.city, bbox=bbox, towers=args.towers, settings=settings,
                              cache_dir=args.cache_dir, progress=progress, on_city=loaded.append,
                              **pair_box_options(args.city, args.start, args.goal, args.pair_margin))
    t_maps = time.perf_counter() - t0
    ends = resolve_endpoints(maps, start=args.start, goal=args.goal, city=args.city)
    title = f"{Path(str(args.city)).stem}: {ends.name or 'custom pair'}"
    with contextlib.ExitStack() as stack:
        log = None
        if not args.no_run_log:
            from missionplanner.runlog import RunLogWriter, default_run_log_path

            log_path = args.run_log or default_run_log_path(ends.name or "custom")
            log = stack.enter_context(RunLogWriter(log_path, frame=maps.frame))
            log.log_settings(settings, city=str(args.city), start=ends.start_geodetic, goal=ends.goal_geodetic,
                             algorithm=settings.algorithm, seed=settings.random_seed, bbox=bbox, name=ends.name,
                             select=str(rule), standard=bool(args.standard), towers=args.towers,
                             cache_dir=args.cache_dir, vehicle=args.vehicle, firmware=args.firmware,
                             profile=args.profile)
            log.log_maps(maps)
            from missionplanner.runlog.city import city_layer_json

            layer = city_layer_json(args.city, maps=maps, city=loaded[-1] if loaded else None, settings=settings)
            if layer is not None:
                log.log_city(layer)
        # the endpoints are resolved above (the log and the title need them): plan_path between the
        # local points, rather than `plan` resolving the geodetic ones a second time
        result = plan_path(maps, start=ends.start, goal=ends.goal, settings=settings,
                           algorithm=settings.algorithm, standard=args.standard, progress=progress,
                           callback=EtaWarning(settings.evaluations, None if log is None else log.log_history))
        result.timings["maps"] = t_maps
        chosen = select(result, rule=rule)
        if log is not None:
            log.log_plan_result(result)
            log.log_selection(method=rule.kind, index=chosen, weights=rule.named_weights)
        if not result.feasible.any():
            # the library returns the infeasible set (the reproduction counts such runs); the command
            # fails, as --export and `ground-station run` would, after keeping the log and the picture
            if args.plot is not None:
                plot_plan(result, maps, args.plot, selected=chosen, title=title + " (no feasible path)")
            raise PlanningError(infeasible_reason(result))
        exported = None
        if args.export is not None:
            from missionplanner.mission.builder import mission_from_path
            from missionplanner.mission.files import write_mission_file

            build = mission_from_path(result.points[chosen], maps=maps, start_alt=float(ends.start[2]),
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
        plot_plan(result, maps, args.plot, selected=chosen, title=title)
    if args.json:
        doc = {"ok": True, "command": "plan", **result.as_dict(selected=chosen)}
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


def summarize_plan(result: PlanResult, chosen: int, *, rule: str, name: str | None = None) -> str:
    """The Pareto set as a small table (a large set: the chosen path, each objective's best and a
    spread of others), the selection marked."""
    r = result
    F, feas, sm = r.F, r.feasible, r.summary
    t = r.timings
    nich = r.niching
    lines = [f"{'standard' if r.standard else 'hybrid'} {r.algorithm}{f' on {name}' if name else ''}: "
             f"{len(F)} Pareto paths ({int(feas.sum())} feasible), n_p = {r.n_control}, "
             f"{r.evaluations} evaluations in {t.get('total', 0):.2f} s "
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


# --- batch --------------------------------------------------------------------------------------------

# --min-distance default per city, as the reproduction draws its scenarios
BATCH_MIN_DISTANCE = {"helsinki": 500.0, "sf_downtown": 1000.0}


def add_batch_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``missionplanner batch``."""
    p = sub.add_parser("batch", help="plan many start/goal pairs over one city on a Dask cluster",
                       description="Plan every pair of PAIRS (or --generate N random ones) over one city's maps, "
                                   "on a local Dask cluster (--workers N) or an existing one (--scheduler "
                                   "tcp://HOST:8786). Writes OUT/runs/NAME.mcap (the run log that plan writes), "
                                   "OUT/summary.csv and OUT/corridors.png. Running it again plans only the pairs "
                                   "without a matching log. Exit 0 when every pair was tried (failed pairs are "
                                   "rows of the summary), 2 for bad pairs (all listed, nothing planned).",
                       epilog=exit_codes_epilog(EXIT_CODES), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("pairs", nargs="?", type=Path, metavar="PAIRS",
                   help="JSON list of {name, start: [lat, lon(, alt)], goal}, a scenarios.json, or a CSV "
                        "name,start_lat,start_lon[,start_alt],goal_lat,goal_lon[,goal_alt]")
    p.add_argument("--city", required=True, metavar="helsinki|FILE|place:NAME",
                   help="'helsinki' (embedded sample), an .osm/.xml/.pbf file, or place:NAME (online)")
    p.add_argument("--pairs-key", metavar="MAP", help="the scenarios.json entry to take (default: the city's)")
    p.add_argument("--generate", type=int, metavar="N", help="draw N random street-level pairs instead of PAIRS")
    p.add_argument("--min-distance", type=float, metavar="M",
                   help="--generate: metres between start and goal (default 500; sf_downtown 1000)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="--generate: the generator's seed (default 0; the planner's is --set random_seed=N)")
    p.add_argument("--bbox", metavar="W,S,E,N", help="planning box in degrees (default: the file's bounds)")
    p.add_argument("--top", type=float, metavar="M", help=f"box height in metres (default {DEFAULT.top:g})")
    p.add_argument("--resolution", metavar="X,Y,Z", help=f"map cell size in metres (default {_RESOLUTION})")
    p.add_argument("--towers", type=Path, metavar="CSV", help="OpenCelliD CSV of radio towers")
    p.add_argument("--cache-dir", type=Path, default=Path("maps/cache"), help="map cache folder")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="a local cluster of N worker processes on loopback (default: one per core)")
    where.add_argument("--scheduler", metavar="tcp://HOST:8786", help="an existing Dask cluster's scheduler")
    p.add_argument("--out", type=Path, default=Path("batch"), metavar="DIR", help="output folder (default %(default)s)")
    p.add_argument("--evaluations", type=int, metavar="N", help=f"evaluations per pair (default {DEFAULT.evaluations})")
    p.add_argument("--algorithm", metavar="nsga3|rvea|smsemoa",
                   help=f"many-objective algorithm (default {DEFAULT.algorithm})")
    p.add_argument("--standard", action="store_true", help="the paper's baseline: no seeds, straight lines")
    p.add_argument("--select", default="knee", metavar="knee|weights:NAME=W,...|index:K",
                   help="which Pareto path each pair's row and picture take (default knee)")
    add_set_option(p)
    p.add_argument("--no-resume", action="store_true", help="plan every pair again, even those with a matching log")
    add_json_option(p)
    add_quiet_option(p)
    p.set_defaults(run=run_batch)
    return p


def run_batch(args: argparse.Namespace) -> int:
    """``missionplanner batch``: pairs → maps (once) → every pair checked → cluster → logs, summary, picture."""
    from missionplanner.batch import generate_pairs, read_pairs
    from missionplanner.batch import run_batch as plan_all
    from missionplanner.maps import load_or_build_maps
    from missionplanner.planner import ALGORITHMS
    from missionplanner.scenario import check_flight_height, city_key
    from missionplanner.selection import check_selection_index, parse_selection

    # cheap checks first: nothing is loaded, started or planned for a typo
    algorithm = None if args.algorithm is None else str(args.algorithm).lower().replace("-", "").replace("_", "")
    settings = resolved_settings(args, top=args.top, resolution=args.resolution, evaluations=args.evaluations,
                                 algorithm=algorithm)
    if settings.algorithm not in ALGORITHMS:
        raise InputError(f"--algorithm {settings.algorithm!r}: choose one of {', '.join(ALGORITHMS)}")
    if settings.evaluations < 1:
        raise InputError(f"--evaluations {settings.evaluations}: the budget must be at least 1 evaluation")
    check_flight_height(settings)
    check_selection_index(parse_selection(args.select), settings)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: need at least one worker")
    if (args.pairs is None) == (args.generate is None):
        raise InputError("give a PAIRS file or --generate N (one of them)")
    if args.generate is None and args.min_distance is not None:
        raise InputError("--min-distance goes with --generate")
    pairs = read_pairs(args.pairs, city=args.city, pairs_key=args.pairs_key) if args.pairs is not None else None
    bbox = parse_bbox(args.bbox) if args.bbox else None
    progress = not args.quiet
    say = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    t0 = time.perf_counter()
    maps = load_or_build_maps(args.city, bbox=bbox, towers=args.towers, settings=settings,
                              cache_dir=args.cache_dir, progress=progress)
    t_maps = time.perf_counter() - t0
    if pairs is None:
        dmin = args.min_distance if args.min_distance is not None \
            else BATCH_MIN_DISTANCE.get(city_key(args.city), 500.0)
        pairs = generate_pairs(maps, n=args.generate, min_distance=dmin, seed=args.seed)

    def started(cluster: dict[str, Any]) -> None:
        # stderr: the dashboard is for the person watching, stdout stays the result
        print(f"cluster: {cluster['address']}, {cluster['workers']} workers; maps "
              f"{cluster['map_bytes'] / 1e6:.1f} MB on each"
              + (f"; dashboard {cluster['dashboard']}" if cluster.get("dashboard") else ""), file=sys.stderr)

    run = plan_all(pairs, maps=maps, out=args.out, settings=settings, select=args.select, standard=args.standard,
                   city=str(args.city), workers=args.workers, scheduler=args.scheduler, resume=not args.no_resume,
                   progress=progress, on_start=started)
    counts = run.counts()
    if args.json:
        print(json.dumps({"ok": True, "command": "batch", "out": str(args.out), "pairs": len(run.rows),
                          "counts": counts, "rows": run.rows, "files": run.files, "cluster": run.cluster,
                          "timings": dict(run.timings, maps=t_maps)}, allow_nan=False, default=float))
        return 0
    t = run.timings
    say(f"batch of {len(run.rows)} pairs on {args.city}: ok {counts['ok']}, infeasible {counts['infeasible']}, "
        f"failed {counts['failed']}, error {counts['error']}; {counts['resumed']} from existing logs")
    say(f"  maps {t_maps:.1f} s, cluster {t['connect']:.1f} s, maps to workers {t['scatter']:.2f} s "
        f"({run.cluster['map_bytes'] / 1e6:.1f} MB each), planning {t['plan']:.1f} s")
    for r in run.rows:
        what = (f"{r['length_m']:.0f} m, n_p {r['n_p']}, {r['pareto_size']} Pareto paths, {r['wall_s']:.1f} s"
                if r.get("length_m") is not None else str(r.get("error")))
        say(f"  {r['name']:<20} {r['status']:<10} {what}{' (resumed)' if r.get('resumed') else ''}")
    say(f"  logs: {Path(args.out) / 'runs'}\n  summary: {run.files['summary']}\n  corridors: {run.files['corridors']}")
    return 0


# --- the command --------------------------------------------------------------------------------------

class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that every open log is finished and renamed
    (no ``*.mcap.part`` is left behind) before the command exits."""


@contextlib.contextmanager
def sigterm_as_interrupt() -> Any:
    """Turn SIGTERM into `Terminated` while the block runs (main thread only; elsewhere a no-op)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def stdout_gone() -> int:
    """Exit code 141 when stdout's reader has gone (``| head``): nothing is wrong with the run, so no
    traceback; stdout is pointed at /dev/null so that Python's own flush at exit stays silent too."""
    import os

    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 141


def interrupted_code(exc: KeyboardInterrupt) -> int:
    """130 for Ctrl-C, 143 (128 + 15) for SIGTERM, as shells report them."""
    return 143 if isinstance(exc, Terminated) else 130


def report_interrupt(exc: KeyboardInterrupt, *, prog: str, command: str, as_json: bool) -> int:
    """Say on stderr (and as the ``--json`` object) that ``prog command`` was interrupted or terminated,
    and return the shell's exit code for it (`interrupted_code`)."""
    code = interrupted_code(exc)
    if as_json:
        print(json.dumps(error_object(exc, code, command) | {"message": "interrupted"}))
    print(f"{prog} {command}: {'terminated' if code == 143 else 'interrupted'}", file=sys.stderr)
    return code


def console_exit(main: Callable[[], int]) -> NoReturn:
    """Run a console script's ``main`` and exit the process with its code.

    Before the interpreter shuts down, every object still alive is moved out of the garbage
    collector's reach (`gc.freeze`): its final full collection walked the millions of objects that
    numba, scipy and pymoo leave behind, ~0.5 s of wall time at the end of every ``plan`` (issue 16).
    Nothing is lost by it: the commands close their files and logs before ``main`` returns, and
    ``atexit`` handlers, ``weakref.finalize`` callbacks (temporary directories) and the flush of the
    standard streams still run. Only the console scripts and ``python -m`` call this; ``main`` itself,
    as a library function or in tests, leaves the collector alone.
    """
    import gc

    code = main()
    gc.freeze()
    sys.exit(code)


def build_parser() -> argparse.ArgumentParser:
    """The ``missionplanner`` parser with one subparser per subcommand (``add_<name>_parser``)."""
    parser = Parser(prog="missionplanner",
                    description="Many-objective urban drone path planning (Hohmann et al. 2023).\n\nEvery "
                                "command has --help, --json (one JSON object on stdout, also on failure)\n"
                                "and --quiet (no progress bar).",
                    epilog=exit_codes_epilog(EXIT_CODES), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_maps_parser(sub)
    add_plan_parser(sub)
    add_batch_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code.

    Examples
    --------
    ``missionplanner maps --json`` on a two-building block written to a temporary file
    (`missionplanner.samples.block_osm`), then a city file that does not exist (exit code 2,
    `InputError`):

    >>> import pathlib, tempfile
    >>> import contextlib, io, json
    >>> tmp = tempfile.TemporaryDirectory()
    >>> from missionplanner.samples import block_osm
    >>> osm = block_osm(tmp.name)
    >>> cache = str(pathlib.Path(tmp.name) / "cache")
    >>> with contextlib.redirect_stdout(io.StringIO()) as out:
    ...     code = main(["maps", "--city", str(osm), "--cache-dir", cache, "--json", "--quiet"])
    >>> doc = json.loads(out.getvalue())
    >>> code, doc["ok"], doc["shape"], doc["size_m"]
    (0, True, [56, 56, 31], [220.0, 220.0, 300.0])
    >>> main(["maps", "--city", str(pathlib.Path(tmp.name) / "nowhere.osm"), "--quiet"])  # message on stderr
    2
    >>> tmp.cleanup()
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageExit as exc:  # the message is on stderr already
        if "--json" in argv:
            print(json.dumps(error_object(exc, 2, argv[0] if argv and not argv[0].startswith("-") else None)))
        return 2
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0)
    if getattr(args, "run", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        with sigterm_as_interrupt():
            return int(args.run(args))
    except BrokenPipeError:
        return stdout_gone()
    except MissionPlannerError as exc:
        if getattr(args, "json", False):
            print(json.dumps(error_object(exc, exc.exit_code, args.command), default=str))
        print(f"missionplanner {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        return report_interrupt(exc, prog="missionplanner", command=args.command,
                                as_json=getattr(args, "json", False))


def console_main() -> NoReturn:
    """The ``missionplanner`` console script: `main` with `console_exit`."""
    console_exit(main)


if __name__ == "__main__":
    console_main()
