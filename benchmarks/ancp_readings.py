"""n_p and fitted-seed feasibility under each ANCP reading (``ancp_normalisation``), on a few scenarios.

For every scenario the four Dijkstra seeds are computed once; then per reading ANCP runs, the seeds
are fitted at its n_p and evaluated (before any evolution): how many fitted seeds are feasible
(G = 0: no collision, above the minimum flight height), the largest distance of a fitted curve from
its smoothed seed, and the ANCP wall time. This is the README's "How it plans" table.

Run: ``python benchmarks/ancp_readings.py [--scenarios 6] [--seed 1] [--min-distance 1000]``
(the scenarios of ``benchmarks/reproduce.py`` at the same seed and distance).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from missionplanner.ancp import adaptive_control_points  # noqa: E402
from missionplanner.evaluation import PathEvaluator  # noqa: E402
from missionplanner.fit import control_layout, min_control_points  # noqa: E402
from missionplanner.maps import load_or_build_maps  # noqa: E402
from missionplanner.objectives import OBJECTIVES  # noqa: E402
from missionplanner.seeding import dijkstra_grid, seed_paths  # noqa: E402
from missionplanner.settings import DEFAULT  # noqa: E402

READINGS = ("none", "vias", "length")


def measure(maps, start: np.ndarray, goal: np.ndarray, grid, reading: str) -> dict[str, float]:
    """ANCP under one reading on one scenario: n_p, feasible fitted seeds, largest deviation, time."""
    settings = DEFAULT.replace(ancp_normalisation=reading)
    zmin = float(maps.min_flight_height)
    extent = np.array(maps.spec.extent)
    seeds = seed_paths(maps, start=start, goal=goal, objectives=OBJECTIVES, grid=grid, settings=settings)
    n_min = min_control_points(start=start, goal=goal, min_height=zmin)
    t0 = time.perf_counter()
    anc = adaptive_control_points(
        seeds, min_n_control=n_min, settings=settings, min_height=zmin,
        layout_for=lambda n: control_layout(start=start, goal=goal, n_control=n, size=extent,
                                            min_height=zmin, settings=settings))
    t_ancp = time.perf_counter() - t0
    ev = PathEvaluator(maps, start=start, goal=goal, n_control=anc.n_control, settings=settings)
    X = ev.decision_vector(np.stack([s.control for s in seeds]))
    _, G = ev.evaluate(X)
    pts = ev.sample(X)
    dev = [float(cKDTree(s.smoothed).query(p[p[:, 2] >= zmin - 1e-6])[0].max())
           for s, p in zip(seeds, pts, strict=True)]
    return {"n_p": anc.n_control, "feasible": int((G.sum(axis=1) <= 0).sum()), "seeds": len(seeds),
            "deviation": max(dev), "time": t_ancp,
            "threshold": anc.threshold if anc.threshold is not None else float("nan"),
            "reached": bool(anc.reached)}


def main(argv: list[str] | None = None) -> int:
    import reproduce as rp

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=6)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--min-distance", type=float, default=1000.0)
    args = ap.parse_args(argv)
    _, source = rp.resolve_map("sf")
    maps = load_or_build_maps(source, cache_dir=REPO / "maps" / "cache")
    scenarios = rp.generated_scenarios(maps, n=args.scenarios, min_distance=args.min_distance, seed=args.seed)
    grid = dijkstra_grid(maps, objectives=[o for o in OBJECTIVES if o != "energy"], settings=DEFAULT)
    rows: dict[str, list[dict[str, float]]] = {r: [] for r in READINGS}
    print("| scenario | length m | " + " | ".join(f"{r}: n_p, feasible, dev m" for r in READINGS) + " |")
    print("|---|---|" + "---|" * len(READINGS))
    for sc in scenarios:
        start, goal = np.array(sc.start), np.array(sc.goal)
        cells = []
        for r in READINGS:
            m = measure(maps, start, goal, copy.deepcopy(grid), r)
            rows[r].append(m)
            extra = f" (thr {m['threshold']:.1f})" if r == "vias" and not m["reached"] else ""
            cells.append(f"{m['n_p']}, {m['feasible']}/{m['seeds']}, {m['deviation']:.0f}{extra}")
        print(f"| {sc.name} | {sc.distance:.0f} | " + " | ".join(cells) + " |", flush=True)
    print()
    for r in READINGS:
        ms = rows[r]
        nps = [m["n_p"] for m in ms]
        print(f"{r}: n_p {min(nps)}–{max(nps)} (median {statistics.median(nps):g}); feasible fitted seeds "
              f"{sum(m['feasible'] for m in ms)}/{sum(m['seeds'] for m in ms)}; largest deviation median "
              f"{statistics.median(m['deviation'] for m in ms):.0f} m; ANCP {sum(m['time'] for m in ms):.1f} s "
              f"in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
