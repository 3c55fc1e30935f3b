"""Eq. 6 with Δz in metres (``noise_decay_length`` 1) and in 10 m layers (10): Table 3's rows and the
Pareto paths above the 120 m legal ceiling, one hybrid NSGA-III run per shared SF pair (5000
evaluations, the pair's planner seed). Few runs: an indication, not the paper's 100 scenarios.

Run: ``python benchmarks/noise_readings.py [--lengths 1,10]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from missionplanner.maps import load_or_build_maps  # noqa: E402
from missionplanner.objectives import OBJECTIVES  # noqa: E402
from missionplanner.planner import plan_path  # noqa: E402
from missionplanner.settings import DEFAULT  # noqa: E402

COLUMNS = ("radio", "risk", "energy", "noise")   # Table 3's order


def main(argv: list[str] | None = None) -> int:
    import reproduce as rp

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lengths", default="1,10", help="noise_decay_length values, m")
    args = ap.parse_args(argv)
    _, source = rp.resolve_map("sf")
    pairs = rp.read_scenario_file(REPO.parent / "shared" / "maps" / "scenarios.json", map_key="sf_downtown")
    cols = [OBJECTIVES.index(o) for o in COLUMNS]
    for length in (float(v) for v in args.lengths.split(",")):
        s = DEFAULT.replace(noise_decay_length=length)
        maps = load_or_build_maps(source, cache_dir=REPO / "maps" / "cache", settings=s)
        rows: dict[str, list[np.ndarray]] = {}
        for sc in rp.file_scenarios(maps, pairs, seed=1, where="scenarios.json"):
            t0 = time.perf_counter()
            r = plan_path(maps, start=np.array(sc.start), goal=np.array(sc.goal), settings=s.replace(random_seed=sc.seed))
            top = r.points[..., 2].max(axis=1)
            dev = rp.knee_deviations(r.F)
            for k, v in dev.items():
                rows.setdefault(k, []).append(v)
            best_noise = int(np.argmin(r.F[:, OBJECTIVES.index("noise")]))
            print(f"noise_decay_length {length:g} m, {sc.name}: n_p {r.n_control}, {len(r.F)} Pareto paths, "
                  f"{int((top > DEFAULT.legal_ceiling).sum())} above {DEFAULT.legal_ceiling:g} m (highest "
                  f"{top.max():.0f} m); noise-optimal path up to {top[best_noise]:.0f} m, its row "
                  f"{np.round(dev['noise'][cols]).tolist()} %; {time.perf_counter() - t0:.0f} s", flush=True)
        for k, v in rows.items():
            med = np.median(np.array(v), axis=0)
            print(f"noise_decay_length {length:g} m, median row {k}: "
                  + ", ".join(f"{o} {med[c]:.0f} %" for o, c in zip(COLUMNS, cols, strict=True)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
