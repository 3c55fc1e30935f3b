"""Table 3 under both readings of eq. 6 (issue 19, item 3): Δz in metres (``noise_decay_length`` 1,
the default) and in the maps' 10 m layers (``noise_decay_length`` 10), with the Pareto paths above
the 120 m legal ceiling under each.

One hybrid NSGA-III run per scenario and reading: the first ``--scenarios`` generated SF pairs of
``--seed`` (the same pairs and planner seeds as the first ones of ``reproduce.py --scenarios 100``),
5000 evaluations. The runs are stored under ``OUT/runs/`` keyed like reproduce.py's (inputs, planner
source, settings), so an interrupted run resumes and ``--report-only`` rebuilds the tables from the
stored runs alone. Writes ``OUT/SUMMARY.md`` (default ``benchmarks/results/table3``).

Run: ``python benchmarks/noise_readings.py --scenarios 20 --workers 2``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from missionplanner.maps import load_or_build_maps  # noqa: E402
from missionplanner.settings import DEFAULT  # noqa: E402

ROWS = ("radio", "risk", "energy", "noise", "knee")


def reading_name(length: float) -> str:
    """How a ``noise_decay_length`` reads Δz, for the tables."""
    if length == 1.0:
        return "Δz in metres (noise_decay_length 1, default)" if DEFAULT.noise_decay_length == 1.0 else \
            "Δz in metres (noise_decay_length 1)"
    return f"Δz in units of {length:g} m (noise_decay_length {length:g})"


def summary(readings: Sequence[tuple[float, dict[str, Any]]], *, meta: dict[str, Any]) -> str:
    """SUMMARY.md: per reading, Table 3's median rows beside the paper's and the ceiling count."""
    import reproduce as rp

    from missionplanner.objectives import OBJECTIVES

    idx = [OBJECTIVES.index(o) for o in rp.TABLE3_ORDER]
    L = [f"# Table 3 under both readings of eq. 6 — sf_downtown, {meta['scenarios']} scenarios, "
         f"{meta['evaluations']} evaluations\n",
         f"{meta['date']}, commit `{meta['commit']}`, planner-source hash `{meta['code']}`; one hybrid NSGA-III run "
         f"per scenario and reading (the first {meta['scenarios']} pairs of seed {meta['seed']}, as in "
         f"`reproduce.py --scenarios 100`). Regenerate with `{meta['command']}`.\n",
         "Rows: the front's extreme point of each objective and its knee point; value = (f − f_best) / f_best "
         "over the same front, median over scenarios; the paper's value (one scenario) in brackets.\n"]
    for length, a in readings:
        L.append(f"## {reading_name(length)}\n")
        if not a.get("table3"):
            L.append("No finished run.\n")
            continue
        L.append(f"{a['table3_n']} runs.\n")
        L.append("| solution | " + " | ".join(rp.TABLE3_ORDER) + " |")
        L.append("|---|" + "---:|" * len(rp.TABLE3_ORDER))
        for row in ROWS:
            if row in a["table3"]:
                med = a["table3"][row]["median"]
                L.append(f"| {'knee point' if row == 'knee' else 'best ' + row} | " + " | ".join(
                    f"{med[i]:.0f} % ({rp.PAPER_TABLE3[row][c]} %)" for c, i in enumerate(idx)) + " |")
        L.append("\n" + rp.ceiling_line(a["ceiling"]) + "\n")
    return "\n".join(L)


def main(argv: Sequence[str] | None = None) -> int:
    import time

    import reproduce as rp

    from missionplanner.fileio import write_atomic

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--lengths", default="1,10", help="noise_decay_length values, m (default 1,10)")
    ap.add_argument("--scenarios", type=int, default=20, help="generated SF scenarios (default 20)")
    ap.add_argument("--seed", type=int, default=1, help="scenario and planner seed (default 1)")
    ap.add_argument("--evaluations", type=int, default=5000, help="evaluation budget of every run")
    ap.add_argument("--workers", type=int, default=2, help="process pool size (1 = in this process)")
    ap.add_argument("--out", type=Path, default=rp.RESULTS / "table3", help="output folder")
    ap.add_argument("--cache-dir", type=Path, default=REPO / "maps" / "cache", help="map cache folder")
    ap.add_argument("--report-only", action="store_true", help="run nothing: tables from the stored runs")
    args = ap.parse_args(argv)
    try:
        lengths = [float(v) for v in str(args.lengths).split(",")]
    except ValueError:
        ap.error(f"--lengths {args.lengths!r}: give comma-separated numbers of metres")
    if any(not v > 0 for v in lengths) or args.scenarios < 1 or args.workers < 1:
        ap.error("--lengths must be positive, --scenarios and --workers at least 1")
    key, source = rp.resolve_map("sf")
    readings = []
    code = ""
    for length in lengths:
        # the default stays an empty override, so its runs share reproduce.py's key scheme
        overrides: dict[str, Any] = ({} if length == DEFAULT.noise_decay_length
                                     else {"noise_decay_length": length})
        maps = load_or_build_maps(source, cache_dir=args.cache_dir, progress=False, **rp.map_options(overrides))
        cache = maps.metadata.get("cache", "")
        scenarios = rp.generated_scenarios(maps, n=args.scenarios, min_distance=rp.MIN_DISTANCE[key],
                                           seed=args.seed)
        runner = rp.Runner(source=source, cache_dir=args.cache_dir, store=args.out / "runs" / key,
                           evaluations=args.evaluations, workers=args.workers, execute=not args.report_only,
                           log=lambda m: print(m, flush=True),
                           map_id=Path(str(cache).split()[-1]).name if cache else key,
                           overrides=overrides, only=("H-NSGA-III",))
        code = runner.code.split("-")[0]
        results = runner.run(scenarios)
        a = rp.analyse(scenarios, results, evaluations=args.evaluations, min_flight_height=float(maps.min_flight_height),
                       legal_ceiling=float(DEFAULT.legal_ceiling))
        readings.append((length, a))
    meta = {"scenarios": args.scenarios, "evaluations": args.evaluations, "seed": args.seed, "code": code,
            "commit": rp._commit(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "command": " ".join(["python benchmarks/noise_readings.py",
                                 *(argv if argv is not None else sys.argv[1:])])}
    text = summary(readings, meta=meta)
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out / "SUMMARY.md", text.encode())
    write_atomic(args.out / "results.json", json.dumps(rp._jsonable(
        {"meta": meta, "readings": {str(k): {"table3": a["table3"], "ceiling": a["ceiling"]}
                                    for k, a in readings}}), indent=1).encode())
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
