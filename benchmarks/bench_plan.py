"""Planner speed and quality at the paper's scale (issue 4).

San Francisco Financial District (``../shared/maps/sf_downtown/sf_downtown.osm``), EA maps at
4 × 4 × 10 m (cached under ``maps/cache``), Dijkstra at 10 m, the ``soma-to-embarcadero`` pair,
4 objectives, 5000 evaluations. Runs hybrid NSGA-III (niched), hybrid RVEA and hybrid SMS-EMOA, and the
standard NSGA-III (straight-line start, same n_p) as the in-process reference, each in its own
process so that peak memory is per run.

    python benchmarks/bench_plan.py [--evaluations 5000] [--runs nsga3,rvea,smsemoa,standard]

(``standard`` is the standard NSGA-III; ``standard-rvea`` and ``standard-smsemoa`` work too.)

Prints wall and CPU seconds, the stage breakdown (seeds, ANCP, evolution, the evaluation share of
evolution), evaluations per second, peak RSS, the Pareto-set size, and HV/GD/IGD of all runs on one
shared normalisation (feasible members only), with each run's HV as a ratio of the standard run's.
Targets: hybrid NSGA-III ≤ 10 s wall and ≤ 1.5 GB peak.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SF = REPO.parent / "shared" / "maps" / "sf_downtown" / "sf_downtown.osm"
CACHE = REPO / "maps" / "cache"


def one_run(kind: str, evaluations: int, out: Path) -> None:
    """Child process: load the cached maps, plan once, dump figures and the Pareto F as JSON."""
    from missionplanner.maps import load_or_build_maps
    from missionplanner.planner import plan_path
    from missionplanner.scenario import resolve_endpoints
    from missionplanner.settings import DEFAULT

    t0 = time.perf_counter()
    maps = load_or_build_maps(SF, cache_dir=CACHE)
    t_maps = time.perf_counter() - t0
    ends = resolve_endpoints(maps, start=None, goal=None, city=SF)
    standard = kind.startswith("standard")
    algorithm = kind.partition("-")[2] or "nsga3" if standard else kind
    settings = DEFAULT.replace(evaluations=evaluations)
    c0, w0 = time.process_time(), time.perf_counter()
    r = plan_path(maps, start=ends.start, goal=ends.goal, settings=settings, algorithm=algorithm,
                  standard=standard)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB -> MiB on Linux
    out.write_text(json.dumps({
        "kind": kind, "wall": wall, "cpu": cpu, "maps_load": t_maps, "peak_mib": peak,
        "timings": r.timings, "evaluations": r.evaluations, "n_p": r.n_control,
        "ancp": r.ancp.per_seed, "ancp_reached": r.ancp.reached, "niching": r.niching,
        "pareto": len(r), "feasible": int(r.feasible.sum()), "F": r.F.tolist(),
        "feasible_mask": r.feasible.tolist(), "seed_F": r.seed_F.tolist(),
        "generations": len(r.history)}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evaluations", type=int, default=5000)
    ap.add_argument("--runs", default="nsga3,rvea,smsemoa,standard")
    ap.add_argument("--child", nargs=2, metavar=("KIND", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        one_run(args.child[0], args.evaluations, Path(args.child[1]))
        return
    if not SF.exists():
        sys.exit(f"SF extract {SF} is absent")
    # build the map cache once, outside the timed runs
    from missionplanner.maps import load_or_build_maps

    t0 = time.perf_counter()
    maps = load_or_build_maps(SF, cache_dir=CACHE)
    print(f"maps: {maps.metadata.get('cache', '')} in {time.perf_counter() - t0:.2f} s, "
          f"{' x '.join(map(str, maps.spec.shape))} nodes at {maps.spec.resolution} m")
    del maps
    results = {}
    for kind in args.runs.split(","):
        out = Path(f"/tmp/bench_plan_{kind}.json")
        subprocess.run([sys.executable, __file__, "--evaluations", str(args.evaluations), "--child", kind,
                        str(out)], check=True)
        results[kind] = json.loads(out.read_text())
        out.unlink()

    print(f"\nplanning soma-to-embarcadero, {args.evaluations} evaluations, population 100 "
          "(wall s; CPU s in brackets; the machine has 2 cores)")
    head = (f"{'run':<16}{'wall':>7}{'(cpu)':>8}{'seeds':>7}{'ANCP':>6}{'evol':>7}{'eval%':>6}"
            f"{'eval/s':>8}{'peak MiB':>9}{'n_p':>5}{'Pareto':>7}{'feas':>5}  niching")
    print(head)
    for kind, d in results.items():
        t = d["timings"]
        seeds = t.get("grid", 0) + t.get("seeds", 0)
        share = 100.0 * t["evaluation"] / max(t["evolution"], 1e-9)
        eps = d["evaluations"] / max(t["evolution"], 1e-9)
        n = d["niching"]
        niche = ("off" if not n["enabled"] else
                 f"{n['generations']} gen, merged at {n['merged_at']}" if not n["still_niched"] else "STILL NICHED")
        name = kind if kind.startswith("standard") else f"hybrid {kind}"
        print(f"{name:<16}{d['wall']:>7.2f}{'(' + format(d['cpu'], '.2f') + ')':>8}{seeds:>7.2f}"
              f"{t['ancp']:>6.2f}{t['evolution']:>7.2f}{share:>5.0f}%{eps:>8.0f}{d['peak_mib']:>9.0f}"
              f"{d['n_p']:>5}{d['pareto']:>7}{d['feasible']:>5}  {niche}")
    first = next(iter(results.values()))
    print(f"\nANCP per seed: {first['ancp']} (tau reached: {first['ancp_reached']}; seeds that met tau at "
          "the running maximum show that maximum)")

    from missionplanner.metrics import compare_fronts

    fronts = {k: np.asarray(d["F"])[np.asarray(d["feasible_mask"], dtype=bool)] for k, d in results.items()}
    fronts = {k: f for k, f in fronts.items() if len(f)}
    if fronts:
        q = compare_fronts(fronts)
        ref_name = "standard" if "standard" in q else next(iter(q))
        ref = q[ref_name]["hv"]
        print("\nquality on one normalisation (feasible members; reference set = non-dominated union)")
        print(f"{'run':<16}{'HV':>8}{'HV norm':>9}{'GD':>8}{'IGD':>8}{'HV / ' + ref_name:>15}")
        for k, m in q.items():
            ratio = f"{m['hv'] / ref:.2f}x" if ref else "-"
            print(f"{k:<16}{m['hv']:>8.4f}{m['hv_normalised']:>9.2f}{m['gd']:>8.4f}{m['igd']:>8.4f}{ratio:>15}")
        missing = [k for k in results if k not in fronts]
        for k in missing:
            best = np.asarray(results[k]["F"]).min(axis=0)
            print(f"{k}: no feasible member (HV 0); its best infeasible F = {np.round(best, 0).tolist()}")
    target = results.get("nsga3")
    if target:
        ok_t = target["wall"] <= 10.0
        ok_m = target["peak_mib"] <= 1536
        print(f"\ntarget hybrid NSGA-III: {target['wall']:.2f} s wall {'OK' if ok_t else 'MISSED'} (<= 10 s), "
              f"{target['peak_mib']:.0f} MiB peak {'OK' if ok_m else 'MISSED'} (<= 1536 MiB)")


if __name__ == "__main__":
    main()
