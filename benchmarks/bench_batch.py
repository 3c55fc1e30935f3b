"""`missionplanner batch` on Dask (issue 18): throughput with 1 and 2 workers, overhead against a plain loop.

20 generated Helsinki pairs (the reproduction's generator: street level, ≥ 500 m apart, seed 0) at
1000 evaluations each, planned three times with the same settings and the same work per pair (plan and
run log, `missionplanner.batch.runner.plan_one`):

1. a plain sequential loop in this process (no Dask);
2. `plan_batch` on a LocalCluster of 1 worker process;
3. `plan_batch` on a LocalCluster of 2 worker processes.

Reported: cluster start-up, worker warm-up (imports) and map transfer (scatter) apart from the planning
time; throughput 2 workers / 1 worker (target ≥ 1.7×); the 1-worker overhead against the loop (target
≤ 10 %); each worker's peak RSS; how many copies of the maps each worker holds while it plans (target
one), and the map size with the estimated cluster size at which sending the maps outweighs planning.

    python benchmarks/bench_batch.py [--pairs 20] [--evaluations 1000] [--json FILE] [--side-by-side]

The machine's load average is printed with the times: other work on a shared 2-core machine slows
both workers, and the ratios are what to read; the CPU seconds are the part load does not stretch.
``--side-by-side`` also runs the loop and a 1-worker cluster at the same time on the same pairs, so
that their wall times see the same load.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from missionplanner.batch import check_pairs, generate_pairs, tasks_for  # noqa: E402
from missionplanner.batch.runner import (  # noqa: E402
    LOCAL_CLUSTER_CONFIG,
    map_bytes,
    map_hash,
    plan_batch,
    plan_one,
    planner_code_version,
    task_key,
)
from missionplanner.maps import load_or_build_maps  # noqa: E402
from missionplanner.settings import DEFAULT  # noqa: E402

CACHE = REPO / "maps" / "cache"


def _maps_held(dask_worker: Any) -> int:
    """Run on a worker: how many map sets its memory holds."""
    return sum(type(v).__name__ == "MapSet" for v in dask_worker.data.values())


def on_cluster(tasks: list[Any], *, maps: Any, settings: Any, workers: int, out: Path) -> dict[str, Any]:
    """`plan_batch` on a fresh LocalCluster of ``workers`` processes; start-up timed apart."""
    import dask
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    # as `missionplanner.batch.runner.connect` starts its local cluster
    with dask.config.set(LOCAL_CLUSTER_CONFIG), \
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        startup = time.perf_counter() - t0
        held: list[dict[str, int]] = []

        def look(row: dict[str, Any]) -> None:
            if not held:  # while the maps are scattered and the pairs run
                held.append(client.run(_maps_held))

        before = _tree_cpu(client)
        run = plan_batch(tasks, maps=maps, out=out, settings=settings, client=client, resume=False,
                         on_result=look)
        after = _tree_cpu(client)
    peaks: dict[str, float] = {}
    for r in run.rows:
        peaks[r["worker"]] = max(peaks.get(r["worker"], 0.0), float(r["worker_peak_mb"] or 0.0))
    return {"workers": workers, "startup_s": startup, **{f"{k}_s": v for k, v in run.timings.items()},
            "statuses": run.counts(), "pairs_per_s": len(tasks) / run.timings["plan"],
            "worker_peak_mb": peaks, "maps_held_per_worker": held[0] if held else {},
            "maps_held_by": run.cluster.get("maps_held_by"),
            "per_pair_s": [r["wall_s"] for r in run.rows], "cpu_s": sum(float(r["cpu_s"] or 0) for r in run.rows),
            "cpu_by_process_s": {k: round(after.get(k, 0.0) - before.get(k, 0.0), 2) for k in after}}


def _tree_cpu(client: Any) -> dict[str, float]:
    """CPU seconds so far of this process (the client, and the LocalCluster's scheduler and nannies in
    its threads) and of the worker processes (Linux ``/proc``): where the CPU goes besides planning."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    out = {"client+scheduler+nannies": me.ru_utime + me.ru_stime, "workers": 0.0}
    tick = os.sysconf("SC_CLK_TCK")
    for pid in client.run(os.getpid).values():
        with contextlib.suppress(OSError):  # a worker that is gone
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            out["workers"] += (int(fields[11]) + int(fields[12])) / tick
    return out


def side_by_side(tasks: list[Any], *, maps: Any, settings: Any) -> dict[str, float]:
    """The plain loop in this process and `plan_one` on a 1-worker LocalCluster over the same pairs, at
    the same time: on a shared machine each sees the same background load, so their wall times compare
    (each has one of the 2 cores; both are warmed up first)."""
    import threading

    import dask
    from distributed import Client, LocalCluster

    from missionplanner.batch.runner import _warm_up

    maps_id, code = map_hash(maps), planner_code_version()
    keys = [task_key(t, settings=settings, maps_id=maps_id, code=code) for t in tasks]
    warm = settings.replace(evaluations=100)
    with dask.config.set(LOCAL_CLUSTER_CONFIG), \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client, tempfile.TemporaryDirectory() as tmp:
        client.run(_warm_up)
        [maps_future] = client.scatter([maps], broadcast=True, hash=False)
        client.submit(plan_one, maps_future, tasks[0], warm, resume_key=keys[0], city="", pure=False).result()
        plan_one(maps, tasks[0], warm, resume_key=keys[0], city="", log_dir=tmp)
        t0 = time.perf_counter()
        futures = [client.submit(plan_one, maps_future, t, settings, resume_key=k, city="", pure=False)
                   for t, k in zip(tasks, keys, strict=True)]
        worker: dict[str, Any] = {}

        def gather() -> None:
            worker["rows"] = [f.result()["row"] for f in futures]
            worker["wall"] = time.perf_counter() - t0

        waiter = threading.Thread(target=gather)
        waiter.start()
        loop = [plan_one(maps, t, settings, resume_key=k, city="", log_dir=tmp)["row"]
                for t, k in zip(tasks, keys, strict=True)]
        loop_wall = time.perf_counter() - t0
        waiter.join()
    return {"loop_wall_s": loop_wall, "loop_cpu_s": sum(float(r["cpu_s"]) for r in loop),
            "worker_wall_s": float(worker["wall"]), "worker_cpu_s": sum(float(r["cpu_s"]) for r in worker["rows"])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--evaluations", type=int, default=1000)
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    ap.add_argument("--side-by-side", action="store_true",
                    help="also run the plain loop and a 1-worker cluster at the same time, on the same pairs: "
                         "their wall times then see the same load")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    maps = load_or_build_maps("helsinki", cache_dir=CACHE)
    pairs = generate_pairs(maps, n=args.pairs, min_distance=500, seed=0)
    tasks = tasks_for(pairs, check_pairs(maps, pairs))
    settings = DEFAULT.replace(evaluations=args.evaluations)
    size = map_bytes(maps)
    print(f"Helsinki maps {maps.spec.shape}, {size / 1e6:.1f} MB; {len(tasks)} pairs at {args.evaluations} "
          f"evaluations; load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}", flush=True)

    # 1. the plain loop: the same per-pair work (plan and run log) without Dask
    maps_id, code = map_hash(maps), planner_code_version()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        seq = [plan_one(maps, t, settings, resume_key=task_key(t, settings=settings, maps_id=maps_id, code=code),
                        city="helsinki", log_dir=tmp) for t in tasks]
        t_seq = time.perf_counter() - t0
    cpu_seq = sum(float(r["row"]["cpu_s"]) for r in seq)
    print(f"sequential loop: {t_seq:.1f} s, {cpu_seq:.1f} CPU s ({len(tasks) / t_seq:.3f} pairs/s), statuses "
          f"{sorted({r['row']['status'] for r in seq})}, load {os.getloadavg()[0]:.2f}", flush=True)

    side = side_by_side(tasks, maps=maps, settings=settings) if args.side_by_side else None
    if side is not None:
        print(f"side by side, same pairs, same load: loop {side['loop_wall_s']:.1f} s / {side['loop_cpu_s']:.1f} CPU s, "
              f"1 worker {side['worker_wall_s']:.1f} s / {side['worker_cpu_s']:.1f} CPU s: "
              f"{(side['worker_wall_s'] / side['loop_wall_s'] - 1) * 100:+.1f} % wall, "
              f"{(side['worker_cpu_s'] / side['loop_cpu_s'] - 1) * 100:+.1f} % CPU; load {os.getloadavg()[0]:.2f}",
              flush=True)
    results = {}
    for n in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            r = on_cluster(tasks, maps=maps, settings=settings, workers=n, out=Path(tmp))
        results[n] = r
        print(f"{n} worker{'s' if n > 1 else ''}: planning {r['plan_s']:.1f} s, {r['cpu_s']:.1f} CPU s in the workers "
              f"({r['pairs_per_s']:.3f} pairs/s); "
              f"cluster start-up {r['startup_s']:.1f} s, warm-up {r['warmup_s']:.1f} s, maps to workers "
              f"{r['scatter_s']:.2f} s; peak RSS per worker {sorted(r['worker_peak_mb'].values())} MB; "
              f"maps held per worker {sorted(r['maps_held_per_worker'].values())}; CPU s by process "
              f"{r['cpu_by_process_s']}; load {os.getloadavg()[0]:.2f}", flush=True)
    speedup = results[2]["pairs_per_s"] / results[1]["pairs_per_s"]
    overhead = results[1]["plan_s"] / t_seq - 1
    # per-pair time from the loop's CPU seconds: on a shared machine its wall time is mostly waiting
    per_pair = cpu_seq / len(tasks)
    # Sending the maps from one client costs W × S / B for W workers; the pairs cost n × P / W. The maps
    # outweigh the planning from W* = sqrt(n × P × B / S): estimated for a 1 Gbit/s link (125 MB/s) and for
    # the loopback rate measured here.
    loopback = size * 2 / max(results[2]["scatter_s"], 1e-9)
    star = {name: math.sqrt(len(tasks) * per_pair * rate / size)
            for name, rate in (("1 Gbit/s", 125e6), ("loopback", loopback))}
    # What the CPU seconds predict for an idle 2-core machine, which load does not bend: one worker plans a
    # pair in c1 CPU seconds (the client, scheduler and nannies fit on the other core); two workers share
    # the 2 cores with that housekeeping, o2 CPU seconds per pair, so 2 / (c2 + o2) pairs per second.
    c1 = results[1]["cpu_by_process_s"]["workers"] / len(tasks)
    c2 = results[2]["cpu_by_process_s"]["workers"] / len(tasks)
    o2 = results[2]["cpu_by_process_s"]["client+scheduler+nannies"] / len(tasks)
    cpu_speedup = min(2.0, 2 * c1 / (c2 + o2))
    print(f"throughput 2 vs 1 worker: {speedup:.2f}x wall (target >= 1.7x); from the CPU seconds on an idle "
          f"2-core machine {cpu_speedup:.2f}x (worker CPU per pair {c1:.2f} s with 1 worker, {c2:.2f} s with 2, "
          f"client+scheduler+nannies {o2:.2f} s per pair)")
    cpu_overhead = results[1]["cpu_s"] / cpu_seq - 1
    print(f"1-worker overhead against the loop: {overhead * 100:+.1f} % wall (target <= 10 %), "
          f"{cpu_overhead * 100:+.1f} % CPU per pair (the part that load does not change)")
    print(f"per pair {per_pair:.2f} CPU s, maps {size / 1e6:.1f} MB; the map transfer outweighs planning "
          f"{len(tasks)} pairs from about " + ", ".join(f"{v:.0f} workers at {k}" for k, v in star.items())
          + f"; per 1000 pairs from {math.sqrt(1000 * per_pair * 125e6 / size):.0f} at 1 Gbit/s")
    load1 = os.getloadavg()
    print(f"load average at the end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    if args.json:
        args.json.write_text(json.dumps({"sequential_s": t_seq, "clusters": results, "speedup": speedup,
                                         "cpu_speedup": cpu_speedup, "side_by_side": side, "overhead": overhead, "cpu_overhead": cpu_overhead, "sequential_cpu_s": cpu_seq, "map_bytes": size, "per_pair_s": per_pair,
                                         "transfer_dominates_at_workers": star, "load_start": load0,
                                         "load_end": load1}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
