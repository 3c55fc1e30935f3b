"""The exact A*'s prefetch (issue 20): one seed search on the synthetic grid city of `bench_scale`, with
and without prefetching the columns of the queue's next nodes, alternated in one process.

The search (`missionplanner.gridsearch._search`, as `seeding.grid_path` calls it for the seed, with
the column-pair bound) is memory-bound on a large grid: each settled node reads 9 columns in each of
three node arrays, and the x neighbours lie a plane apart, beyond the hardware prefetchers. With
``look`` = 5 (the default, `gridsearch.LOOK_AHEAD`) the search asks for the columns of the queue's top
and its four children while it relaxes the current node's moves; with 0 it prefetches nothing. Both
must settle the same nodes in the same order and find the same path (checked), so the ratio is the
prefetch alone.

    python benchmarks/bench_astar.py [--size 10] [--objective risk] [--repeat 3] [--work DIR]

``--work`` keeps the city and its map cache between runs (the 10 km maps take ~25 s to build).
Prints the CPU seconds of each run, the nodes settled and the ratio without / with.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

import bench_scale  # noqa: E402

from missionplanner import gridsearch, seeding  # noqa: E402
from missionplanner.maps import load_or_build_maps  # noqa: E402
from missionplanner.scenario import resolve_endpoints  # noqa: E402
from missionplanner.settings import DEFAULT  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=float, default=10.0, help="side of the city, km")
    ap.add_argument("--objective", default="risk", choices=["risk", "radio", "noise"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--work", type=Path, help="folder for the city and its map cache (default: a temporary one)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_astar_") as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        city, towers = work / "city.osm", work / "towers.csv"
        if not city.is_file():
            bench_scale.write_city(args.size, work)
        maps = load_or_build_maps(city, towers=towers, cache_dir=work / "cache", settings=DEFAULT)
        start_text, goal_text = bench_scale.diagonal_pair(args.size)
        ends = resolve_endpoints(maps, start=start_text, goal=goal_text)
        grid = seeding.dijkstra_grid(maps, objectives=[args.objective])
        zmin = maps.min_flight_height
        ns = seeding._free_node(grid, np.array([*ends.start[:2], max(ends.start[2], zmin)]), "start")
        ng = seeding._free_node(grid, np.array([*ends.goal[:2], max(ends.goal[2], zmin)]), "goal")
        h = np.asarray(grid.spec.resolution, dtype=np.float64)
        moves = gridsearch.neighbourhood(26)
        costs = gridsearch._as_grid(grid.costs[args.objective])
        col = gridsearch.column_minima(costs)
        c_min = float(col[np.isfinite(col)].min())
        column = gridsearch.column_bounds(costs, ng, offsets=moves, sampling=tuple(h))
        search = (costs, np.array(ns), np.array(ng), moves, h, seeding._metric(moves, h),
                  np.ascontiguousarray(column, dtype=np.float64), c_min, np.inf)
        print(f"{args.size:g} km grid city, Dijkstra grid {costs.shape}, {args.objective} seed from {ns} to {ng}",
              flush=True)
        gridsearch._search(*search[:2], search[1], *search[3:], 0)      # compile or load both variants
        gridsearch._search(*search[:2], search[1], *search[3:], gridsearch.LOOK_AHEAD)
        ratios = []
        for _ in range(args.repeat):
            times, results = {}, {}
            for look in (0, gridsearch.LOOK_AHEAD):
                c0 = time.process_time()
                results[look] = gridsearch._search(*search, look)
                times[look] = time.process_time() - c0
            plain, fetched = results[0], results[gridsearch.LOOK_AHEAD]
            same = plain[2] == fetched[2] and plain[3] == fetched[3] and bool((plain[1] == fetched[1]).all())
            if not same:
                sys.exit("the searches with and without prefetch differ: a bug")
            ratios.append(times[0] / times[gridsearch.LOOK_AHEAD])
            print(f"  no prefetch {times[0]:.2f} s CPU, look-ahead {gridsearch.LOOK_AHEAD}: "
                  f"{times[gridsearch.LOOK_AHEAD]:.2f} s CPU ({ratios[-1]:.2f}x); {plain[3]} nodes settled, "
                  f"cost {plain[2]:.1f}, the same path", flush=True)
        print(f"prefetch speed-up, without / with: median {float(np.median(ratios)):.2f}x over {args.repeat} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
