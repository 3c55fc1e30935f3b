"""Map building at the paper's scale: the San Francisco Financial District at 4 × 4 × 10 m.

    python benchmarks/bench_maps.py [--city ../shared/maps/sf_downtown/sf_downtown.osm] [--towers N]

Prints: OSM parse time; all maps from the loaded city (time and peak traced memory, target ≤ 15 s and
≤ 2 GB); the time of each map; a cached reload (target ≤ 1 s) and the cache's speed-up over parse +
build; and the radio map against a plain per-tower 3-D loop on the same grid with N synthetic towers
(ratio in the same process).
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from missionplanner.city import load_city
from missionplanner.grids import GridSpec
from missionplanner.maps import build_maps, load_or_build_maps
from missionplanner.objectives.radio import radio_raw
from missionplanner.settings import DEFAULT

REPO = Path(__file__).resolve().parents[1]
SF = REPO.parent / "shared" / "maps" / "sf_downtown" / "sf_downtown.osm"


def radio_reference(towers: np.ndarray, spec: GridSpec) -> np.ndarray:
    """The obvious implementation: one full 3-D distance grid per tower, running minimum of eq. 7."""
    x, y, z = (a.astype(np.float32) for a in np.meshgrid(spec.axis(0), spec.axis(1), spec.axis(2), indexing="ij"))
    best = np.full(spec.shape, np.inf, dtype=np.float32)
    for t in towers:
        r = np.sqrt((x - t[0]) ** 2 + (y - t[1]) ** 2 + (z - t[2]) ** 2)
        best = np.minimum(best, DEFAULT.radio_d0 / (DEFAULT.radio_mu * r + 1.0) ** 2)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--city", type=Path, default=SF)
    ap.add_argument("--towers", type=int, default=200, help="synthetic towers for the radio comparison")
    args = ap.parse_args(argv)
    if not args.city.exists():
        print(f"benchmark data {args.city} is absent", file=sys.stderr)
        return 2
    settings = DEFAULT
    print(f"city {args.city.name}, resolution {settings.resolution} m, top {settings.top} m")

    t0 = time.perf_counter()
    city = load_city(args.city, settings=settings)
    t_parse = time.perf_counter() - t0
    print(f"OSM parse (pyosmium, one pass)      {t_parse:8.2f} s   ({len(city.buildings)} buildings, "
          f"{len(city.streets)} streets, {len(city.towers)} towers)")

    tracemalloc.start()
    t0 = time.perf_counter()
    maps = build_maps(city, settings=settings)
    t_build = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    nodes = "×".join(map(str, maps.spec.shape))
    ok = "ok" if t_build <= 15 and peak <= 2e9 else "OVER TARGET"
    print(f"all maps from the loaded city        {t_build:8.2f} s   peak traced {peak / 1e6:7.0f} MB   "
          f"nodes {nodes}   [target ≤ 15 s, ≤ 2 GB: {ok}]")
    for name, t in maps.metadata["timings"].items():
        print(f"    {name:14s} {t:8.3f} s")

    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp)
        t0 = time.perf_counter()
        load_or_build_maps(args.city, settings=settings, cache_dir=cache)
        t_first = time.perf_counter() - t0
        # a cache entry is a folder of .npy files (issue 20; before, one compressed .npz)
        size = sum(p.stat().st_size for p in cache.rglob("*") if p.is_file())
        t0 = time.perf_counter()
        again = load_or_build_maps(args.city, settings=settings, cache_dir=cache)
        t_cached = time.perf_counter() - t0
        assert again.metadata["cache"].startswith("hit")
    ok = "ok" if t_cached <= 1.0 else "OVER TARGET"
    print(f"first run (parse + build + save)     {t_first:8.2f} s   cache entry {size / 1e6:.1f} MB")
    print(f"cached reload                        {t_cached:8.2f} s   [target ≤ 1 s: {ok}]")
    print(f"cache speed-up                       {t_first / t_cached:8.1f} ×")

    rng = np.random.default_rng(1)
    spec = GridSpec.from_size(size=(2000.0, 2000.0, 300.0), resolution=settings.resolution)
    towers = np.column_stack([rng.uniform(-1000, 3000, args.towers), rng.uniform(-1000, 3000, args.towers),
                              np.full(args.towers, settings.radio_tower_height)])
    t0 = time.perf_counter()
    radio_raw(towers, spec, settings=settings)
    t_ours = time.perf_counter() - t0
    n_ref = min(args.towers, 20)
    t0 = time.perf_counter()
    ref = radio_reference(towers[:n_ref], spec)
    t_ref = (time.perf_counter() - t0) * args.towers / n_ref
    np.testing.assert_allclose(radio_raw(towers[:n_ref], spec, settings=settings), ref, rtol=1e-4, atol=1e-5)
    print(f"radio map, {args.towers} towers on {'×'.join(map(str, spec.shape))} nodes  {t_ours:8.2f} s   "
          f"per-tower 3-D loop ≈ {t_ref:.1f} s (timed on {n_ref}, scaled)   speed-up {t_ref / t_ours:.1f} ×")
    print(f"process peak RSS                     {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3:8.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
