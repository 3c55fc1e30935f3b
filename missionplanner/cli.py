"""The ``missionplanner`` command.

    missionplanner maps --city helsinki|FILE [--bbox W,S,E,N] [--top 300] [--resolution 4,4,10]
                        [--towers CSV] [--plot FILE.png] [--cache-dir maps/cache] [--no-cache]

Each subcommand has one ``add_<name>_parser`` function that declares its options and one
``run_<name>`` function that does the work; `build_parser` collects them. Errors the user can fix are
`missionplanner.errors.MissionPlannerError`s: printed as one line on stderr, exit code ≠ 0.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from missionplanner.errors import InputError, MissionPlannerError
from missionplanner.settings import DEFAULT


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


# --- maps ---------------------------------------------------------------------------------------------

def add_maps_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``missionplanner maps``."""
    p = sub.add_parser("maps", help="build (or load from the cache) the objective and constraint maps of a city",
                       description="Build the paper's risk, noise and radio-disturbance maps and the height and "
                                   "obstacle maps of a box, cache them under maps/cache, print a summary.")
    p.add_argument("--city", required=True, metavar="helsinki|FILE|place:NAME",
                   help="'helsinki' (embedded sample), an .osm/.xml/.pbf file, or place:NAME (online)")
    p.add_argument("--bbox", metavar="W,S,E,N", help="planning box in degrees (default: the file's bounds)")
    p.add_argument("--top", type=float, default=DEFAULT.top, metavar="M",
                   help=f"box height in metres (default {DEFAULT.top:g})")
    p.add_argument("--resolution", default=",".join(f"{r:g}" for r in DEFAULT.resolution), metavar="X,Y,Z",
                   help="cell size in metres (default %(default)s)")
    p.add_argument("--towers", type=Path, metavar="CSV", help="OpenCelliD CSV of radio towers")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="write a picture of the maps")
    p.add_argument("--cache-dir", type=Path, default=Path("maps/cache"), help="cache folder (default %(default)s)")
    p.add_argument("--no-cache", action="store_true", help="build even if cached, and do not write the cache")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run_maps)
    return p


def run_maps(args: argparse.Namespace) -> int:
    """``missionplanner maps``: build or load the maps, print the summary, optionally plot."""
    from missionplanner.city import load_city
    from missionplanner.maps import build_maps, load_or_build_maps, plot_maps, settings_with

    if args.top <= 0 or args.top != args.top:
        raise InputError(f"--top {args.top}: the box height must be a positive number of metres")
    settings = settings_with(DEFAULT, top=float(args.top), resolution=parse_resolution(args.resolution))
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
    for name, g in m.objectives.items():  # type: ignore[attr-defined]
        lines.append(f"  {name:6s} F̃ in [{float(g.data.min()):.3g}, {float(g.data.max()):.3g}] "
                     f"(shift {g.metadata.get('shift', 0):.3g})")
    lines.append(f"  height F_H max {float(m.height.data.max()):.0f} m, obstacle F_O max "  # type: ignore[attr-defined]
                 f"{float(m.obstacle.data.max()):.1f} cells, min flight height {m.min_flight_height:g} m")  # type: ignore[attr-defined]
    return "\n".join(lines)


# --- the command --------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """The ``missionplanner`` parser with one subparser per subcommand (``add_<name>_parser``)."""
    parser = argparse.ArgumentParser(prog="missionplanner",
                                     description="Many-objective urban drone path planning (Hohmann et al. 2023).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_maps_parser(sub)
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
