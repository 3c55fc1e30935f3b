"""The Pareto explorer's speed in a real browser (issue 17): ready time and brush time on the SF extract.

The run is a real planning run on ``../shared/maps/sf_downtown/sf_downtown.osm`` (all its 2,096
buildings in the run log's city) with a budget large enough for the Pareto archive to hold at least
``--min-paths`` nondominated members (30,000 evaluations and a population of 200 give about 270). It is
planned once and kept under ``benchmarks/results/explore/`` (git-ignored); ``--replan`` plans again.

Measured in headless Chromium (tests/browser.py: Debian's chromium, SwiftShader WebGL), against the
real server (`ground_station.explore.ExplorerServer`):

- **ready**: navigation start → the page's ``explore-ready`` performance mark (3-D view and parallel
  coordinates drawn), target ≤ 3 s. The first load in a fresh browser (cold: every script parsed and
  every WebGL shader compiled for the first time) and the median of ``--loads`` reloads (warm) are
  reported, with the page's marks of its parts (data fetched, 3-D view drawn, parallel coordinates).
- **brush**: the page's ``brush`` performance measure, from the pointer release that ends a brush on a
  parallel-coordinates axis to the 3-D view's update having been painted, target ≤ 200 ms; the median
  over ``--brushes`` real mouse drags (Selenium ActionChains) on different axes and ranges.
- **frame** and **pick**: the 3-D view redrawn after a camera turn (to the frame painted), and one
  hover pick (the id pass at one pixel and its read-back), medians over ``--frames`` of each.

Software WebGL makes every figure here slower than on a machine with a GPU; the load average is
printed with them, since the other sessions on a shared machine take the same cores.

    python benchmarks/bench_explore.py                  # plan once (minutes), then measure
    python benchmarks/bench_explore.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # tests/browser.py: the tests' Chromium, flags and helpers

from browser import Browser, missing_chromium, start_chromium  # noqa: E402

from ground_station.explore.app import ExplorerServer  # noqa: E402
from ground_station.explore.session import ExploreSession  # noqa: E402
from missionplanner import cli as mp_cli  # noqa: E402
from missionplanner.runlog import read_run_log  # noqa: E402

SF = REPO.parent / "shared" / "maps" / "sf_downtown" / "sf_downtown.osm"
RESULTS = REPO / "benchmarks" / "results" / "explore"

# Brushes as (axis, top, bottom) fractions of the axis height: each axis, narrow and wide bands.
BRUSHES = [(0, 0.1, 0.6), (1, 0.3, 0.9), (2, 0.05, 0.5), (3, 0.4, 0.95), (0, 0.5, 0.9),
           (1, 0.0, 0.4), (2, 0.35, 0.8), (3, 0.1, 0.45), (0, 0.2, 0.35), (2, 0.6, 0.98)]


def planned_run(*, osm: Path, evaluations: int, population: int, seed: int, min_paths: int,
                replan: bool) -> Path:
    """The run log of the benchmark's planning run, planned now unless kept from an earlier run."""
    log = RESULTS / f"sf_e{evaluations}_p{population}_s{seed}.mcap"
    if log.is_file() and not replan:
        return log
    RESULTS.mkdir(parents=True, exist_ok=True)
    print(f"planning on {osm.name}: {evaluations} evaluations, population {population} (once; kept as {log})",
          flush=True)
    t0 = time.perf_counter()
    code = mp_cli.main(["plan", "--city", str(osm), "--evaluations", str(evaluations), "--population",
                        str(population), "--seed", str(seed), "--quiet", "--run-log", str(log),
                        "--cache-dir", str(RESULTS / "cache")])
    if code != 0:
        raise SystemExit(f"planning failed (exit {code})")
    members = len(read_run_log(log).pareto["F"])
    print(f"planned in {time.perf_counter() - t0:.0f} s: {members} Pareto members", flush=True)
    if members < min_paths:
        raise SystemExit(f"the Pareto set holds {members} < {min_paths} paths: plan with more --evaluations")
    return log


def load_page(b: Browser, url: str) -> tuple[float, float]:
    """Navigate to the page and wait for its first path's detail; the ready time in ms and the CPU
    time (ms) the browser used up to the detail."""
    cpu = b.cpu_seconds()
    b.driver.get(url)
    b.wait_data("ready", lambda v: v == "1", timeout=120)
    b.wait_data("selected", timeout=120)
    return float(b.js("return performance.getEntriesByName('explore-ready')[0].startTime")), 1000 * (b.cpu_seconds() - cpu)


def parts(b: Browser) -> dict[str, float]:
    """The page's own marks (data fetched, 3-D view drawn, parallel coordinates drawn, ready), in ms."""
    return {m["name"]: round(m["startTime"]) for m in b.js("return performance.getEntriesByType('mark')"
                                                           ".filter(m => m.name.startsWith('explore-'))"
                                                           ".map(m => ({name: m.name, startTime: m.startTime}))")}


def brush_times(b: Browser, count: int, members: int) -> tuple[list[float], list[float], list[int]]:
    """``count`` real brushes, each cleared before the next; their ``brush`` durations (ms), the
    browser's CPU time (ms) from the drag to the measure, and the number of paths each left shown."""
    durations, cpu, shown = [], [], []
    for axis, top, bottom in (BRUSHES * (count // len(BRUSHES) + 1))[:count]:
        b.js("document.querySelector('#clear-brush').click()")
        b.wait_data("shown", lambda v: v == str(members))
        before = int(b.js("return performance.getEntriesByName('brush').length"))
        start = b.cpu_seconds()
        b.brush_axis(axis, top=top, bottom=bottom)
        b.wait(lambda d, n=before: int(b.js("return performance.getEntriesByName('brush').length")) > n,
               timeout=60, what="the brush measure")
        cpu.append(1000 * (b.cpu_seconds() - start))
        durations.append(float(b.js("return performance.getEntriesByName('brush').slice(-1)[0].duration")))
        shown.append(int(b.js("return +document.body.dataset.shown")))
    return durations, cpu, shown


_FRAMES = """
const done = arguments[arguments.length - 1];
const count = arguments[0];
(async () => {
  const view = document.querySelector('#view3d').view;
  const out = {frame: [], pick: []};
  for (let n = 0; n < count; n++) {
    view.camera.azimuth += 0.05;
    const t = performance.now();
    await view.frame();
    out.frame.push(performance.now() - t);
  }
  for (let n = 0; n < count; n++) {
    const t = performance.now();
    view.pick(view.cssWidth * (0.3 + 0.4 * n / count), view.cssHeight / 2);
    out.pick.push(performance.now() - t);
  }
  done(out);
})().catch((e) => done({error: String(e)}));
"""


def frame_times(b: Browser, count: int) -> dict[str, Any]:
    """The 3-D view's redraw after a camera turn (to the next painted frame) and one hover pick, in ms."""
    b.driver.set_script_timeout(600)
    out = b.js_async(_FRAMES, count)
    if "error" in out:
        raise RuntimeError(out["error"])
    return {k: {"median_ms": round(statistics.median(v), 1), "all_ms": [round(x, 1) for x in v]} for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--osm", type=Path, default=SF, help="the city file (default the SF extract)")
    ap.add_argument("--evaluations", type=int, default=60000)
    ap.add_argument("--population", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--min-paths", type=int, default=200, help="the Pareto set must hold at least this many")
    ap.add_argument("--replan", action="store_true", help="plan again instead of using the kept run log")
    ap.add_argument("--loads", type=int, default=3, help="warm reloads after the cold first load")
    ap.add_argument("--brushes", type=int, default=10)
    ap.add_argument("--frames", type=int, default=10, help="camera turns and picks timed (0: none)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of lines")
    args = ap.parse_args()

    reason = missing_chromium()
    if reason:
        raise SystemExit(reason)
    if not args.osm.is_file():
        raise SystemExit(f"{args.osm}: no such city file (the SF extract is in ../shared/maps)")
    log = planned_run(osm=args.osm, evaluations=args.evaluations, population=args.population, seed=args.seed,
                      min_paths=args.min_paths, replan=args.replan)
    session = ExploreSession.open(log, cache_dir=RESULTS / "cache", uploads_dir=RESULTS / "uploads")
    members = len(session.F)
    buildings = sum(1 for f in (session.run.city or {}).get("features", []) if f["properties"].get("kind") == "building")
    server = ExplorerServer(session, port=0)
    server.start()
    load_before = os.getloadavg()
    try:
        with start_chromium() as b:
            cold, cold_cpu = load_page(b, server.url)
            cold_parts = parts(b)
            warm_loads = [load_page(b, server.url) for _ in range(args.loads)]
            warm, warm_cpu = [w for w, _ in warm_loads], [c for _, c in warm_loads]
            warm_parts = parts(b)
            durations, brush_cpu, shown = brush_times(b, args.brushes, members)
            frames = frame_times(b, args.frames) if args.frames else None
    finally:
        server.stop()
    result = {
        "run_log": str(log), "pareto_paths": members, "buildings": buildings,
        "city_json_bytes": len(json.dumps(session.city_doc(), separators=(",", ":"))),
        "ready_cold_ms": round(cold), "ready_warm_ms": [round(w) for w in warm],
        "load_cpu_cold_ms": round(cold_cpu), "load_cpu_warm_ms": [round(c) for c in warm_cpu],
        "brush_cpu_ms": [round(c) for c in brush_cpu],
        "brush_cpu_median_ms": round(statistics.median(brush_cpu)) if brush_cpu else None,
        "ready_warm_median_ms": round(statistics.median(warm)) if warm else None,
        "marks_cold_ms": cold_parts, "marks_warm_ms": warm_parts,
        "brush_median_ms": round(statistics.median(durations), 1), "brush_ms": [round(d, 1) for d in durations],
        "brush_shown": shown, "view": frames,
        "loadavg_before": [round(v, 2) for v in load_before], "loadavg_after": [round(v, 2) for v in os.getloadavg()],
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"SF extract: {buildings} buildings ({result['city_json_bytes'] / 1e6:.1f} MB of /api/city), "
          f"{members} Pareto paths")
    print(f"ready: cold {result['ready_cold_ms']} ms, warm median {result['ready_warm_median_ms']} ms "
          f"{result['ready_warm_ms']} (target <= 3000 ms)")
    print(f"  cold marks {cold_parts}")
    print(f"  warm marks {warm_parts}")
    print(f"  browser CPU per load (all its processes, to the first detail): cold {result['load_cpu_cold_ms']} ms, "
          f"warm {result['load_cpu_warm_ms']} ms")
    print(f"brush: median {result['brush_median_ms']} ms over {len(durations)} (target <= 200 ms), "
          f"all {result['brush_ms']}, paths shown {shown}")
    print(f"  browser CPU per brush: median {result['brush_cpu_median_ms']} ms, all {result['brush_cpu_ms']}")
    if frames:
        print(f"3-D view: a frame after a camera turn median {frames['frame']['median_ms']} ms, "
              f"a hover pick median {frames['pick']['median_ms']} ms")
    print(f"load average: before {result['loadavg_before']}, after {result['loadavg_after']}")


if __name__ == "__main__":
    main()
