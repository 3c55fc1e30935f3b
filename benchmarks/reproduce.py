"""Reproduce the paper's section V on a real city: Table 2, Fig. 6/8/9 and Table 3, with a report.

Per scenario (a street-level start/goal pair outside buildings) the script runs

* Table 2 / Fig. 6 — NSGA-III, RVEA and SMS-EMOA, hybrid (Dijkstra seeds, ANCP, niching) and standard
  (straight-line initialisation at the same n_p), ``--evaluations`` each;
* Fig. 8 — H-NSGA-III at the ANCP n_p + (−10, −5, +5, +10) control points (counts below the minimum
  are skipped), the n_p + 0 run being Table 2's H-NSGA-III;
* Fig. 9 — H-NSGA-III without niching (the run with niching is Table 2's H-NSGA-III);

and writes ``REPORT.md`` (tables beside the paper's values, acceptance checks, wall times), PNG plots,
``results.json`` and ``SUMMARY.md`` under ``--out`` (default ``benchmarks/results``).

Metric bookkeeping (paper V-A4, V-B1): a run's front is the non-dominated set of its *feasible* final
members; a run without a feasible member has an empty front, HV 0 and no GD/IGD (ranked worst in the
Mann–Whitney test). Objectives are normalised per scenario by the ideal and nadir of the union of the
compared fronts, HV uses the reference point 1.1 in every objective, and HVs are then scaled to the
worst (0) and best (1) of the compared runs. GD and IGD use the front with the highest HV as the
reference set.

Runs go to `missionplanner.batch.plan_batch`: a local Dask cluster of ``--workers`` processes (or the
cluster at ``--scheduler``), the maps sent to each worker once. Every run's log is stored as
``OUT/runs/MAP/runs/SCENARIO-SOLVER.mcap``, keyed by its pair, settings, maps and the planner's source,
so an interrupted benchmark resumes where it stopped (``--fresh`` plans everything again), and
``--report-only`` reports what is stored. The code is the package ``benchmarks/repro/`` (``pairs``,
``runs``, ``stats``, ``report``); this file is its command.

Usage::

    python benchmarks/reproduce.py --quick                     # 2 scenarios, smoke run (to results/quick/)
    python benchmarks/reproduce.py --map sf --scenarios 10     # the default full run
    python benchmarks/reproduce.py --map helsinki --scenario-file ../shared/maps/scenarios.json
    python benchmarks/reproduce.py --map paris --bbox 2.291197,48.855852,2.298011,48.860349 \
        --towers ../shared/maps/paris_vias/paris_test_oLon_2_291_oLat_48_860_x_500_y_500.csv \
        --set min_flight_height=60 --scenarios 30 --out benchmarks/results/paris30   # the authors' scenario
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

REPO = Path(__file__).resolve().parents[1]
for _p in (REPO, REPO / "benchmarks"):  # run as a script from anywhere; `repro` lives beside this file
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import repro.pairs  # noqa: E402
import repro.paper  # noqa: E402
import repro.report  # noqa: E402
import repro.runs  # noqa: E402
import repro.stats  # noqa: E402
from repro.pairs import (  # noqa: E402
    INNER_FRACTION,
    MIN_CLEARANCE,
    MIN_DISTANCE,
    file_scenarios,
    generated_scenarios,
    map_options,
    read_scenario_file,
    resolve_map,
)
from repro.paper import SOLVERS  # noqa: E402
from repro.report import (  # noqa: E402
    _display,
    _jsonable,
    blas_counts,
    plots,
    report,
)
from repro.runs import Runner  # noqa: E402
from repro.stats import analyse, ancp_counts, line_max_height, map_spread  # noqa: E402

from missionplanner.errors import InputError, MissionPlannerError  # noqa: E402
from missionplanner.fileio import write_atomic  # noqa: E402
from missionplanner.settings import parse_overrides  # noqa: E402

_MODULES: tuple[ModuleType, ...] = (repro.pairs, repro.runs, repro.stats, repro.report, repro.paper)


def __getattr__(name: str) -> Any:
    """The reproduction's other names, as before its split into `repro` (the other benchmark scripts
    and the tests import them from here)."""
    for module in _MODULES:
        if hasattr(module, name):
            return getattr(module, name)
    raise AttributeError(f"module 'reproduce' has no attribute {name!r}")


RESULTS = REPO / "benchmarks" / "results"  # the committed SUMMARY.md lives here; smoke runs go to quick/


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--map", default="sf", help="sf (default), helsinki, or an OSM/PBF file")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--scenarios", type=int, default=None, help="number of generated scenarios (default 10)")
    g.add_argument("--scenario-file", type=Path, default=None, help="JSON start/goal pairs (scenarios.json form)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the scenarios and the planner runs")
    ap.add_argument("--quick", action="store_true", help="2 scenarios: a smoke run, too few for significance")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the local Dask cluster")
    ap.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                    help="plan on this Dask cluster instead (its workers need this checkout's missionplanner)")
    ap.add_argument("--evaluations", type=int, default=5000, help="evaluation budget of every run")
    ap.add_argument("--min-distance", type=float, default=None,
                    help="start-goal distance of generated scenarios, m (default 1000 SF, 500 Helsinki)")
    ap.add_argument("--out", type=Path, default=None,
                    help="output folder (default benchmarks/results; with --quick benchmarks/results/quick, "
                         "so a smoke run never replaces the committed SUMMARY.md)")
    ap.add_argument("--bbox", default=None, metavar="W,S,E,N",
                    help="planning box in degrees (default: the map file's declared bounds), e.g. the "
                         "authors' Paris scenario box")
    ap.add_argument("--towers", type=Path, default=None, metavar="CSV",
                    help="OpenCelliD tower export for the radio map (default: the map's own towers)")
    ap.add_argument("--cache-dir", type=Path, default=REPO / "maps" / "cache", help="map cache folder")
    ap.add_argument("--fresh", action="store_true", help="ignore runs stored by earlier invocations")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="overrides",
                    help="a planner setting for every run, e.g. ancp_normalisation=none (repeatable; "
                         "the report names it, stored runs are kept apart)")
    ap.add_argument("--note", default="", help="a sentence for SUMMARY.md beside the planner commit, e.g. what "
                    "later commits changed")
    ap.add_argument("--report-only", action="store_true",
                    help="run nothing: report the stored runs (a partial benchmark is labelled PARTIAL)")
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error("--workers must be at least 1")
    if args.evaluations < 100:
        ap.error("--evaluations must be at least one population (100)")
    if args.scenarios is not None and args.scenarios < 1:
        ap.error("--scenarios must be at least 1")
    if args.fresh and args.report_only:
        ap.error("--fresh and --report-only exclude each other")
    if args.quick and args.scenario_file is None and args.scenarios is None:
        args.scenarios = 2
    if args.out is None:
        args.out = RESULTS / "quick" if args.quick else RESULTS
    if args.scenarios is None and args.scenario_file is None:
        args.scenarios = 10
    try:
        args.overrides = parse_overrides(args.overrides)
    except InputError as exc:
        ap.error(str(exc))
    if args.bbox is not None:
        try:
            box = tuple(float(v) for v in str(args.bbox).split(","))
        except ValueError:
            box = ()
        if len(box) != 4 or not (box[0] < box[2] and box[1] < box[3]):
            ap.error(f"--bbox {args.bbox!r}: give W,S,E,N in degrees, west < east and south < north")
        args.bbox = box
    if args.towers is not None and not args.towers.is_file():
        ap.error(f"--towers {args.towers}: no such file")
    return args


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        return _main(args, argv)
    except MissionPlannerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code


def _main(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    from missionplanner.maps import load_or_build_maps

    t_start = time.perf_counter()
    key, source = resolve_map(args.map)
    pairs = read_scenario_file(args.scenario_file, map_key=key) if args.scenario_file else None
    if args.quick and pairs is not None:
        pairs = pairs[:2]
    # worker processes each use one core; BLAS threads on top would oversubscribe the machine
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    maps = load_or_build_maps(source, cache_dir=args.cache_dir, progress=False,
                              **map_options(args.overrides, bbox=args.bbox, towers=args.towers))
    cache = maps.metadata.get("cache", "")
    if pairs is not None:
        scenarios = file_scenarios(maps, pairs, seed=args.seed, where=f"scenario file {args.scenario_file}")
        origin = f"from {args.scenario_file}"
    else:
        dmin = args.min_distance if args.min_distance is not None else MIN_DISTANCE.get(key, 1000.0)
        scenarios = generated_scenarios(maps, n=args.scenarios, min_distance=dmin, seed=args.seed)
        origin = (f"generated with seed {args.seed}: street level, ≥ {MIN_CLEARANCE:g} m from buildings, "
                  f"inner {INNER_FRACTION:.0%} of the box, ≥ {dmin:g} m apart")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / f"scenarios_{key}.json",
                  json.dumps([s.as_dict() for s in scenarios], indent=1).encode())
    print(f"{len(scenarios)} scenarios on {key} ({origin}); {args.evaluations} evaluations per run; "
          f"{args.workers} workers; maps {cache}", flush=True)
    # the cache file's name, for the report; the stored runs' keys hash the maps themselves
    map_id = Path(str(cache).split()[-1]).name if cache else key
    runner = Runner(source=source, cache_dir=args.cache_dir, store=out / "runs" / key, maps=maps,
                    evaluations=args.evaluations, workers=args.workers, fresh=args.fresh, scheduler=args.scheduler,
                    execute=not args.report_only,
                    log=lambda m: print(m, flush=True), map_id=map_id, overrides=args.overrides,
                    bbox=args.bbox, towers=None if args.towers is None else str(args.towers))
    results = runner.run(scenarios)
    if args.report_only and not results:
        # a summary of nothing would replace a committed one (those folders hold summaries, not runs)
        print(f"error: --report-only found no stored run under {_display(runner.store / 'runs')} for these "
              f"scenarios, settings, maps and planner code {runner.code}; nothing written (run without "
              "--report-only to plan them)", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t_start
    from missionplanner.settings import DEFAULT

    a = analyse(scenarios, results, evaluations=args.evaluations,
                line_heights={s.name: line_max_height(maps, s) for s in scenarios},
                min_flight_height=float(maps.min_flight_height),
                spread=float(DEFAULT.seed_mutation_sigma * DEFAULT.dijkstra_resolution[0]),
                map_spread=map_spread(maps), legal_ceiling=float(DEFAULT.legal_ceiling))
    expected = len(scenarios) * (len(SOLVERS) + 1) + sum(
        len(ancp_counts(v["n_p"], n_min=v["n_min"])) for v in a["fig8_scenarios"].values())
    finished = sum(1 for r in results if not r.get("error"))
    files = plots(a, out)
    w, s_, e, n = maps.frame.bbox
    meta = {"map": key, "source": source, "box": f"W,S,E,N {w:.5f},{s_:.5f},{e:.5f},{n:.5f}, "
                                                 f"{maps.spec.extent[0]:g} x {maps.spec.extent[1]:g} x "
                                                 f"{maps.spec.extent[2]:g} m",
            "cache": runner.map_id, "evaluations": args.evaluations, "workers": args.workers,
            "quick": args.quick, "wall": wall, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "commit": _commit(), "machine": f"{os.cpu_count()} cores, {platform.platform(terse=True)}",
            "command": " ".join(["python benchmarks/reproduce.py",
                                 *(argv if argv is not None else sys.argv[1:])]),
            "scenario_origin": origin, "finished": finished, "expected": expected,
            "overrides": dict(args.overrides), "code": runner.code, "note": args.note,
            "requested_bbox": None if args.bbox is None else ",".join(f"{v:.6f}" for v in args.bbox),
            "towers": None if args.towers is None else _display(args.towers),
            "report": _display(out / "REPORT.md"),
            "stored": sum(1 for r in results if r.get("cached")),
            "blas": blas_counts(results),
            "complete": finished == expected and not a["errors"]}
    fresh_file = out / "runs" / key / "last_full_run.json"
    if meta["complete"] and meta["stored"] == 0:
        write_atomic(fresh_file, json.dumps({k: meta[k] for k in ("wall", "date", "commit", "workers",
                                                                   "command", "expected")}).encode())
    if fresh_file.is_file():
        meta["last_full_run"] = json.loads(fresh_file.read_text())
    a["map"] = key
    used = DEFAULT.replace(**args.overrides)
    a["settings"] = {"pareto_archive": used.pareto_archive, "ancp_normalisation": used.ancp_normalisation,
                     "ancp_tau": used.ancp_tau, "hybrid_straight_line": used.hybrid_straight_line,
                     "niche_stall_generations": used.niche_stall_generations}
    text, summary = report(a, scenarios=scenarios, meta=meta, files=files)
    write_atomic(out / "REPORT.md", text.encode())
    write_atomic(out / "SUMMARY.md", summary.encode())
    write_atomic(out / "results.json", json.dumps(_jsonable({"meta": meta, "analysis": a}), indent=1).encode())
    print(summary)
    print(f"wall {wall / 60:.1f} min; report {out / 'REPORT.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
