"""City scale (issue 20): plan stages on a synthetic grid city of 2, 5 and 10 km.

The city, drawn from a seeded generator and written as an OSM XML file into a temporary directory:
100 m blocks with 20 m ``highway=residential`` streets between them, four buildings per block with a
``height`` of 12–160 m (1 % of them 220 m), 15 % empty lots; LTE towers about every 800 m as an
OpenCelliD-style CSV. The pair is diagonal, from the street crossing nearest 11 % of the side to the
one nearest 89 % (11 km apart at 10 km, as in the issue).

    python benchmarks/bench_scale.py [--sizes 2,5,10] [--evaluations 5000] [--repeat 3]

Each size runs in its own process (peak memory per size): maps built cold (cache in a temporary
directory), the load of the seed search's compiled kernels (numba compiles them in the first process
after an install or a change of `missionplanner.gridsearch`, later ones load them from its cache), the
seed search of the old method (one ``MCP_Geometric`` pass over the whole grid per objective, stopping
at the goal) and of `missionplanner.seeding.seed_paths` on the same Dijkstra grid, then ``plan_path``
(seeds, ANCP, evolution). A second process per size then plans from the cached maps, as a run on a
city whose maps were built before does: its imports, the memory-mapped load, ``plan_path``; its wall
time is taken by the parent from spawn to exit. Each stage gets CPU seconds of the process (all threads)
and wall seconds: the map steps run on two threads (issue 20), so their wall time is what they save, and
CPU time is what stays comparable on a shared machine; the old/new seed ratio is measured in one
process; ``plan_path``'s own stage table is wall seconds. Per stage it prints the peak RSS reached during that stage (``VmHWM`` after resetting
it through ``/proc/self/clear_refs``; where that is refused, the process's peak so far) and, over the
sizes, the growth exponent of the stage's time against the area (least-squares slope in log-log).

10 km needs about 6.3 GB and minutes on the 2-core machine: run it alone, not on a loaded machine.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

LAT0, LON0 = 47.3700, 8.5400        # south-west corner of the synthetic city
BLOCK = 100.0                       # m, street centre line to street centre line
STREET = 20.0                       # m
GAP = 4.0                           # m between the four buildings of a block
M_PER_DEG_LAT = 111_320.0


def _deg(x: float, y: float) -> tuple[float, float]:
    """Local metres east/north of the south-west corner → (lat, lon), equirectangular (the city is
    drawn, not surveyed: the planner's own frame reads it back)."""
    lat = LAT0 + y / M_PER_DEG_LAT
    lon = LON0 + x / (M_PER_DEG_LAT * math.cos(math.radians(LAT0)))
    return lat, lon


def write_city(size_km: float, directory: Path, *, seed: int = 20) -> tuple[Path, Path, dict[str, int]]:
    """Write the grid city of ``size_km`` × ``size_km`` as ``city.osm`` and its towers as ``towers.csv``.

    Returns
    -------
    osm, towers
        The two files.
    counts
        Buildings, streets and towers written.
    """
    if not size_km > 0:
        raise ValueError(f"city size must be positive, got {size_km} km")
    rng = np.random.default_rng(seed)
    side = size_km * 1000.0
    n_blocks = int(round(side / BLOCK))
    lines: list[str] = []
    node_id = 0

    def node(x: float, y: float) -> int:
        nonlocal node_id
        node_id += 1
        lat, lon = _deg(x, y)
        lines.append(f'<node id="{node_id}" lat="{lat:.7f}" lon="{lon:.7f}"/>')
        return node_id

    south, west = _deg(0.0, 0.0)
    north, east = _deg(side, side)
    ways: list[str] = []
    way_id = 0
    buildings = 0
    half = 0.5 * (BLOCK - STREET - GAP)          # side of one building
    for bi in range(n_blocks):
        for bj in range(n_blocks):
            x0, y0 = bi * BLOCK + 0.5 * STREET, bj * BLOCK + 0.5 * STREET
            for qi in range(2):
                for qj in range(2):
                    if rng.random() < 0.15:    # empty lot
                        continue
                    h = 220.0 if rng.random() < 0.01 else float(rng.uniform(12.0, 160.0))
                    xa, ya = x0 + qi * (half + GAP), y0 + qj * (half + GAP)
                    ring = [node(xa, ya), node(xa + half, ya), node(xa + half, ya + half), node(xa, ya + half)]
                    way_id += 1
                    refs = "".join(f'<nd ref="{r}"/>' for r in [*ring, ring[0]])
                    ways.append(f'<way id="{way_id}">{refs}<tag k="building" v="yes"/>'
                                f'<tag k="height" v={quoteattr(f"{h:.1f}")}/></way>')
                    buildings += 1
    streets = 0
    for k in range(n_blocks + 1):
        c = k * BLOCK
        for a, b in (((c, 0.0), (c, side)), ((0.0, c), (side, c))):
            ends = node(*a), node(*b)
            way_id += 1
            ways.append(f'<way id="{way_id}"><nd ref="{ends[0]}"/><nd ref="{ends[1]}"/>'
                        '<tag k="highway" v="residential"/></way>')
            streets += 1
    osm = directory / "city.osm"
    osm.write_text("\n".join(['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6">',
                              f'<bounds minlat="{south:.7f}" minlon="{west:.7f}" maxlat="{north:.7f}" '
                              f'maxlon="{east:.7f}"/>', *lines, *ways, "</osm>"]) + "\n")

    towers = directory / "towers.csv"
    rows = ["radio,mcc,net,area,cell,unit,lon,lat,range,samples,changeable,created,updated,averageSignal"]
    spacing = 800.0
    n_t = max(1, int(round(side / spacing)))
    cell = 0
    for i in range(n_t):
        for j in range(n_t):
            x = (i + 0.5) * side / n_t + rng.uniform(-100.0, 100.0)
            y = (j + 0.5) * side / n_t + rng.uniform(-100.0, 100.0)
            lat, lon = _deg(x, y)
            cell += 1
            rows.append(f"LTE,228,1,{100 + i},{cell},0,{lon:.6f},{lat:.6f},1000,"
                        f"{int(rng.integers(50, 500))},1,1600000000,1700000000,0")
    towers.write_text("\n".join(rows) + "\n")
    return osm, towers, {"buildings": buildings, "streets": streets, "towers": cell}


def diagonal_pair(size_km: float) -> tuple[str, str]:
    """Start and goal as ``LAT,LON,0`` at the street crossings nearest 11 % and 89 % of the side."""
    side = size_km * 1000.0
    a = round(0.11 * side / BLOCK) * BLOCK
    b = round(0.89 * side / BLOCK) * BLOCK
    (la, oa), (lb, ob) = _deg(a, a), _deg(b, b)
    return f"{la:.7f},{oa:.7f},0", f"{lb:.7f},{ob:.7f},0"


class _Stages:
    """CPU and wall seconds and peak RSS per stage of one process."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = {}
        self.wall: dict[str, float] = {}
        self.peak_mib: dict[str, float] = {}
        self.per_stage_peak = self._reset_peak()

    @staticmethod
    def _reset_peak() -> bool:
        # "5" resets the RSS high-water mark (Linux ≥ 4.0); refused, the peaks are cumulative
        try:
            Path("/proc/self/clear_refs").write_text("5")
            return True
        except OSError:
            return False

    @staticmethod
    def _hwm_mib() -> float:
        try:
            for line in Path("/proc/self/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
        except OSError:
            pass
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    def run(self, name: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        self._reset_peak()
        t0, w0 = time.process_time(), time.perf_counter()
        out = fn(*args, **kwargs)
        self.cpu[name] = time.process_time() - t0
        self.wall[name] = time.perf_counter() - w0
        self.peak_mib[name] = self._hwm_mib()
        # as it happens, on stderr: a long size interrupted still shows the stages it finished
        print(f"    [{name}: CPU {self.cpu[name]:.2f} s, wall {self.wall[name]:.2f} s, "
              f"peak {self.peak_mib[name] / 1024:.2f} GB]", file=sys.stderr, flush=True)
        return out


def _full_grid_seed_costs(maps: Any, grid: Any, start: np.ndarray, goal: np.ndarray,
                          settings: Any) -> dict[str, float]:
    """The seed search as it was before issue 20: one ``MCP_Geometric`` search over the whole grid per
    objective (26-neighbourhood; energy: 8 + up/down, z stretched), stopping at the goal."""
    from missionplanner import seeding
    from missionplanner.objectives import OBJECTIVES

    zmin = maps.min_flight_height
    ns = seeding._free_node(grid, np.array([start[0], start[1], max(start[2], zmin)]), "start")
    ng = seeding._free_node(grid, np.array([goal[0], goal[1], max(goal[2], zmin)]), "goal")
    out: dict[str, float] = {}
    for name in OBJECTIVES:
        if name == "energy":
            unit = np.where(grid.blocked, np.inf, 1.0)
            stretch = 0.5 * (settings.climb_factor + settings.descent_factor)
            sampling = (*grid.spec.resolution[:2], grid.spec.resolution[2] * stretch)
            out[name] = seeding.grid_path(unit, ns, ng, sampling=sampling, offsets=seeding._ENERGY_OFFSETS,
                                          bound=math.inf)[1]
        else:
            out[name] = seeding.grid_path(grid.costs[name], ns, ng, sampling=grid.spec.resolution,
                                          bound=math.inf)[1]
    return out


def _load_seed_kernel() -> None:
    """One tiny search, so that every kernel the seeds use is compiled or loaded from numba's cache."""
    from missionplanner import gridsearch

    costs = np.ones((3, 3, 2))
    column = gridsearch.column_minima(costs)
    gridsearch.distances(column, (2, 2, 0), offsets=gridsearch.neighbourhood(10)[:8], sampling=(10.0, 10.0, 1.0))
    gridsearch.astar(costs, (0, 0, 0), (2, 2, 1), offsets=gridsearch.neighbourhood(26), sampling=(10.0, 10.0, 10.0),
                     column=column[..., 0], c_min=1.0)


def one_size(size_km: float, evaluations: int, out: Path, repeat: int = 1, full_grid: bool = True,
             work: Path | None = None) -> None:
    """Child process: one city size, every stage, results as JSON in ``out``; the city and the maps'
    cache in ``work`` (a temporary directory when ``None``)."""
    from missionplanner import planner
    from missionplanner.maps import load_or_build_maps
    from missionplanner.objectives import OBJECTIVES
    from missionplanner.scenario import resolve_endpoints
    from missionplanner.seeding import dijkstra_grid, seed_paths
    from missionplanner.settings import DEFAULT

    settings = DEFAULT.replace(evaluations=evaluations)
    st = _Stages()
    with tempfile.TemporaryDirectory(prefix="bench_scale_") as tmp:
        d = Path(tmp) if work is None else work
        osm, towers, counts = st.run("city", lambda: write_city(size_km, d))
        maps = st.run("maps", lambda: load_or_build_maps(osm, towers=towers, cache_dir=d / "cache",
                                                         settings=settings))
    start_text, goal_text = diagonal_pair(size_km)
    ends = resolve_endpoints(maps, start=start_text, goal=goal_text)
    # numba compiles the seed search on its first call in a fresh install, else loads it from its cache:
    # shown apart, so the seed stage is the search alone
    st.run("seed_kernel_load", _load_seed_kernel)
    grid = st.run("dijkstra_grid", dijkstra_grid, maps,
                  objectives=[o for o in OBJECTIVES if o != "energy"], settings=settings)
    # alternated and the fastest of each kept: on a shared machine a neighbour's burst lands on one run
    old_cpu, new_cpu, old_wall, new_wall = [], [], [], []
    for _ in range(repeat):
        if full_grid:
            old = st.run("seeds_full_grid", _full_grid_seed_costs, maps, grid, ends.start, ends.goal, settings)
            old_cpu.append(st.cpu["seeds_full_grid"])
            old_wall.append(st.wall["seeds_full_grid"])
        seeds = st.run("seeds", seed_paths, maps, start=ends.start, goal=ends.goal, grid=grid, settings=settings)
        new_cpu.append(st.cpu["seeds"])
        new_wall.append(st.wall["seeds"])
    st.cpu["seeds"], st.wall["seeds"] = min(new_cpu), min(new_wall)
    rel = float("nan")
    if full_grid:
        st.cpu["seeds_full_grid"], st.wall["seeds_full_grid"] = min(old_cpu), min(old_wall)
        new = {s.objective: s.grid_cost for s in seeds}
        rel = max(abs(new[k] - old[k]) / max(abs(old[k]), 1e-300) for k in old)
    del grid, seeds

    # plan_path's own stage table is wall seconds (perf_counter), the stages' wall time with the threads
    result = st.run("plan", lambda: planner.plan_path(maps, start=ends.start, goal=ends.goal,
                                                      settings=settings))
    out.write_text(json.dumps({
        "size_km": size_km, "area_km2": size_km ** 2, "counts": counts, "grid_shape": list(maps.spec.shape),
        "distance_m": float(np.linalg.norm(ends.goal[:2] - ends.start[:2])),
        "cpu": st.cpu, "wall": st.wall, "peak_mib": st.peak_mib, "per_stage_peak": st.per_stage_peak,
        "plan_stages": {k: float(v) for k, v in result.timings.items()},
        "seed_costs_rel_diff": rel, "ru_maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "evaluations": int(result.evaluations), "n_p": int(result.n_control)}))


def cached_plan(size_km: float, evaluations: int, work: Path, out: Path) -> None:
    """Child process: plan from the maps ``one_size`` cached in ``work``, as a later run on that city
    does (imports, the memory-mapped load, ``plan_path``); results as JSON in ``out``."""
    c0 = time.process_time()
    from missionplanner import planner
    from missionplanner.maps import load_or_build_maps
    from missionplanner.scenario import resolve_endpoints
    from missionplanner.settings import DEFAULT

    settings = DEFAULT.replace(evaluations=evaluations)
    imports = time.process_time() - c0
    w0 = time.perf_counter()
    maps = load_or_build_maps(work / "city.osm", towers=work / "towers.csv", cache_dir=work / "cache",
                              settings=settings)
    load = time.perf_counter() - w0
    start_text, goal_text = diagonal_pair(size_km)
    ends = resolve_endpoints(maps, start=start_text, goal=goal_text)
    result = planner.plan_path(maps, start=ends.start, goal=ends.goal, settings=settings)
    out.write_text(json.dumps({"imports_cpu": imports, "load_wall": load, "cpu": time.process_time() - c0,
                               "plan_stages": {k: float(v) for k, v in result.timings.items()},
                               "ru_maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}))
    # ends as `missionplanner plan` does (`missionplanner.cli.console_exit`): no final collection
    gc.freeze()


def growth_exponent(areas: list[float], times: list[float]) -> float:
    """Least-squares slope of log(time) against log(area); ``nan`` with fewer than two usable sizes."""
    pts = [(math.log(a), math.log(t)) for a, t in zip(areas, times, strict=True) if a > 0 and t > 0]
    if len(pts) < 2 or len({p[0] for p in pts}) < 2:
        return float("nan")
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _sizes(text: str) -> list[float]:
    try:
        sizes = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--sizes takes km separated by commas, got {text!r}") from None
    if not sizes or any(not s > 0 for s in sizes):
        raise argparse.ArgumentTypeError(f"--sizes needs positive km, got {text!r}")
    return sizes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=_sizes, default=[2.0, 5.0, 10.0], help="km, comma-separated")
    ap.add_argument("--evaluations", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each seed search (fastest kept)")
    ap.add_argument("--out", type=Path, help="also write every size's results as one JSON file")
    ap.add_argument("--full-grid-max", type=float, default=float("inf"), metavar="KM",
                    help="skip the old full-grid seed search above this size (it takes minutes at 10 km)")
    ap.add_argument("--no-cached", action="store_true", help="skip the plan from the cached maps")
    ap.add_argument("--child", nargs=6, metavar=("KM", "EVALS", "OUT", "REPEAT", "FULL", "WORK"),
                    help=argparse.SUPPRESS)
    ap.add_argument("--cached-child", nargs=4, metavar=("KM", "EVALS", "WORK", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        one_size(float(args.child[0]), int(args.child[1]), Path(args.child[2]), int(args.child[3]),
                 args.child[4] == "1", Path(args.child[5]))
        return
    if args.cached_child:
        cached_plan(float(args.cached_child[0]), int(args.cached_child[1]), Path(args.cached_child[2]),
                    Path(args.cached_child[3]))
        return
    if args.evaluations < 1 or args.repeat < 1:
        ap.error(f"--evaluations and --repeat must be positive, got {args.evaluations} and {args.repeat}")
    results = []
    with tempfile.TemporaryDirectory(prefix="bench_scale_out_") as tmp:
        for km in args.sizes:
            out = Path(tmp) / f"{km:g}.json"
            work = Path(tmp) / f"{km:g}"
            work.mkdir()
            proc = subprocess.run([sys.executable, __file__, "--child", str(km), str(args.evaluations), str(out),
                                   str(args.repeat), "1" if km <= args.full_grid_max else "0", str(work)],
                                  check=False)
            if proc.returncode != 0:
                sys.exit(f"{km:g} km: the child process failed (exit {proc.returncode})")
            r = json.loads(out.read_text())
            if not args.no_cached:
                cached_out = Path(tmp) / f"{km:g}-cached.json"
                w0 = time.perf_counter()
                proc = subprocess.run([sys.executable, __file__, "--cached-child", str(km), str(args.evaluations),
                                       str(work), str(cached_out)], check=False)
                if proc.returncode != 0:
                    sys.exit(f"{km:g} km: the cached-maps child failed (exit {proc.returncode})")
                r["cached"] = {**json.loads(cached_out.read_text()), "process_wall": time.perf_counter() - w0}
            shutil.rmtree(work, ignore_errors=True)
            results.append(r)
            c = r["counts"]
            print(f"\n{km:g} km × {km:g} km: {c['buildings']} buildings, {c['streets']} streets, "
                  f"{c['towers']} towers; EA grid {r['grid_shape']}; pair {r['distance_m'] / 1000:.2f} km apart; "
                  f"n_p {r['n_p']}, {r['evaluations']} evaluations")
            peak_note = "peak RSS in the stage" if r["per_stage_peak"] else "peak RSS so far (no per-stage reset)"
            print(f"  {'stage':<22}{'CPU s':>9}{'wall s':>9}{peak_note:>40}")
            for name, t in r["cpu"].items():
                print(f"  {name:<22}{t:9.2f}{r['wall'][name]:9.2f}{r['peak_mib'][name] / 1024:37.2f} GB")
            ps = r["plan_stages"]
            print("  plan_path stages (wall s): " + ", ".join(
                f"{k} {ps[k]:.2f}" for k in ("grid", "seeds", "ancp", "evolution", "total") if k in ps))
            if "seeds_full_grid" in r["cpu"]:
                ratio = r["cpu"]["seeds_full_grid"] / max(r["cpu"]["seeds"], 1e-9)
                print(f"  seed search, full grid / bounded (same process, CPU, fastest of {args.repeat}): "
                      f"{ratio:.2f}×; seed costs differ "
                      f"by at most {r['seed_costs_rel_diff']:.1e} (relative)")
            print(f"  process peak RSS {r['ru_maxrss_mib'] / 1024:.2f} GB")
            if "cached" in r:
                c = r["cached"]
                cs = c["plan_stages"]
                print(f"  from cached maps (new process): {c['process_wall']:.2f} s wall from spawn to exit, "
                      f"{c['cpu']:.2f} s CPU (imports {c['imports_cpu']:.2f}), maps load {c['load_wall']:.2f} s, "
                      "plan_path " + ", ".join(f"{k} {cs[k]:.2f}" for k in ("grid", "seeds", "ancp", "evolution",
                                                                           "total") if k in cs)
                      + f" s wall; peak RSS {c['ru_maxrss_mib'] / 1024:.2f} GB")
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=1))
    if len(results) >= 2:
        areas = [r["area_km2"] for r in results]
        print("\ngrowth exponent of time against area (log-log slope; 1 = linear in area; CPU time, "
              "plan:* wall time):")
        stages = {**{k: [r["cpu"].get(k, 0.0) for r in results] for k in ("maps", "dijkstra_grid",
                                                                            "seeds_full_grid", "seeds")},
                  **{f"plan:{k}": [r["plan_stages"].get(k, 0.0) for r in results]
                     for k in ("ancp", "evolution", "total")}}
        for name, times in stages.items():
            print(f"  {name:<22}{growth_exponent(areas, times):6.2f}")
        print(f"  {'peak RSS':<22}{growth_exponent(areas, [r['ru_maxrss_mib'] for r in results]):6.2f}")


if __name__ == "__main__":
    main()
