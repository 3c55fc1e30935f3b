"""Torture benchmark: seeded uploads with verify against the firmware-true simulated vehicles.

Each transfer runs the real client (`ground_station.protocol.MissionClient`) against the simulated
vehicle (`ground_station.vehicle.SimVehicle`) in ArduPilot mode and in PX4 mode, with each firmware's
own rules and timings as read from its sources (ArduPilot: 1 s re-requests, gives up after 8 s, writes
items through, answers a re-sent last item with MAV_MISSION_ERROR; PX4: 0.25 s re-requests, gives up
after 5 s, double-buffered, aborts a download on an unexpected request). The vehicle's end of the link
drops 20 % of all frames in both directions, duplicates 10 % and holds 10 % back until a later frame
overtakes them (at most 50 ms), with a one-way latency of 30 ms. Every vehicle starts with an older
mission, so a failed upload shows whether the vehicle was left with it, a partial one, or the new one.

Outcome of each transfer (upload, then a verifying download), judged against what the vehicle really
holds afterwards (its own storage, read by the benchmark, not through the protocol):

* **verified** — the client reported success and the vehicle holds the upload;
* **clearly failed** — the client raised a `ProtocolError` (its message tells PX4's "keeps its previous
  mission" from ArduPilot's "may now be partial"), and on PX4 the vehicle holds its old mission intact;
* **silently wrong** — the client reported success but the vehicle holds something else, or a PX4
  vehicle holds neither the old nor the new mission after a failure. Must be 0.

Time: both ends run on one `ground_station.link.VirtualClock` per transfer — the whole exchange in one
thread, virtual time jumping to the next event whenever both ends wait — so the firmware timeouts cost
no wall time, both ends scale together, and a seed gives the same outcome on any machine. Transfers run
in parallel worker processes (``--jobs``). The defaults (>= 1,000 uploads) take about 10 minutes of wall
time on 2 cores.

    python benchmarks/bench_torture.py                 # the acceptance run
    python benchmarks/bench_torture.py --runs 20 --runs-700 4 --jobs 2   # a quick look
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor

from ground_station.link import FaultyLink, VirtualClock, memory_pair
from ground_station.protocol import MissionClient, ProtocolError, compare_items
from ground_station.vehicle import FIRMWARE_SOURCES, SimVehicle
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.settings import DEFAULT

HOME = (47.397742, 8.545594, 488.0)
DROP, DUP, REORDER, REORDER_S = 0.2, 0.1, 0.1, 0.05


def mission(n: int, *, offset: float = 0.0) -> list[MissionItem]:
    """``n`` items as the mission builder makes them: take-off, waypoints (param4 NaN, altitudes that are
    not whole centimetres), a speed change, landing."""
    if n == 1:
        return [MissionItem(seq=0, command=16, params=(0, 0, 0, math.nan, HOME[0] + offset, HOME[1], 42.317))]
    items = [MissionItem(seq=0, command=22, params=(0, 0, 0, math.nan, 0, 0, 30))]
    items += [MissionItem(seq=k, command=16, params=(0, 0, 0, math.nan, HOME[0] + offset + k * 2e-5,
                                                     HOME[1] + (k % 7) * 3e-5, 30 + (k % 11) * 1.37 + 0.0113))
              for k in range(1, max(n - 2, 1))]
    if n >= 3:
        items.append(MissionItem(seq=n - 2, command=178, frame=2, params=(1, 8.5, -1, 0, 0, 0, 0)))
        items.append(MissionItem(seq=n - 1, command=21, params=(0, 0, 0, math.nan, 0, 0, 0)))
    return items[:n]


def one(task: tuple[str, int, int]) -> dict[str, object]:
    """Upload ``size`` items to a fresh ``firmware`` vehicle over a lossy link seeded ``seed``."""
    firmware, size, seed = task
    clock = VirtualClock()
    gcs, vend = memory_pair(clock=clock, latency=DEFAULT.link_latency)
    lossy = FaultyLink(vend, drop=DROP, duplicate=DUP, reorder=REORDER, reorder_s=REORDER_S, seed=seed)
    veh = SimVehicle(lossy, firmware=firmware, home=HOME, log=False)
    old = MissionPlan(mission=mission(max(size // 2, 3), offset=0.01), home=HOME, firmware=firmware).wire_items(0)
    veh.preload(0, old)
    before = veh.stored(0)
    veh.start()
    new = MissionPlan(mission=mission(size), home=HOME, firmware=firmware).wire_items(0)
    client = MissionClient(gcs)
    t_wall = time.perf_counter()
    skip_home = firmware == "ardupilot"
    out: dict[str, object] = {"firmware": firmware, "size": size, "seed": seed}
    try:
        client.wait_heartbeat(timeout=30)
        report = client.upload(new)
        out["upload_s"] = clock.monotonic()
        out["attempts"] = report.attempts
        out["unknown"] = report.unknown_outcomes
        client.verify(new)
        holds_new = not compare_items(new, veh.stored(0), skip_home=skip_home, firmware=firmware)
        out["outcome"] = "verified" if holds_new else "silently wrong"
    except ProtocolError as exc:
        held = veh.stored(0)
        intact = held == before
        holds_new = not compare_items(new, held, skip_home=skip_home, firmware=firmware)
        out["error"] = f"{type(exc).__name__}: {str(exc)[:160]}"
        # PX4 is atomic: after a failure it must hold its old mission (or, if only the verify failed,
        # the new one); ArduPilot may hold a partial one, and says so
        ok = intact or holds_new or (firmware == "ardupilot" and "may now be partial" in str(exc))
        out["outcome"] = "clearly failed" if ok else "silently wrong"
    out["virtual_s"] = clock.monotonic()
    out["wall_s"] = time.perf_counter() - t_wall
    out["frames_dropped"] = lossy.counts["rx_drop"] + lossy.counts["tx_drop"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=160, help="seeds per firmware for 1, 50 and 200 items")
    ap.add_argument("--runs-700", type=int, default=25, help="seeds per firmware for 700 items")
    ap.add_argument("--sizes", default="1,50,200,700")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--firmware", choices=("ardupilot", "px4", "both"), default="both")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    firmwares = ("ardupilot", "px4") if args.firmware == "both" else (args.firmware,)
    tasks = [(fw, size, seed) for fw in firmwares for size in sizes
             for seed in range(args.runs_700 if size >= 700 else args.runs)]
    tasks.sort(key=lambda t: -t[1])  # the long ones first, so the pool ends together
    print(f"{len(tasks)} seeded uploads with verify; drop {DROP:.0%}, duplicate {DUP:.0%}, reorder {REORDER:.0%} "
          f"(held <= {REORDER_S * 1e3:.0f} ms), latency {DEFAULT.link_latency * 1e3:.0f} ms one way; "
          f"virtual clock, {args.jobs} worker processes")
    for fw in firmwares:
        print(f"  {fw} model read from: " + "; ".join(FIRMWARE_SOURCES[fw]))
    t0 = time.perf_counter()
    results: list[dict[str, object]] = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for k, r in enumerate(pool.map(one, tasks, chunksize=1), 1):
            results.append(r)
            if k % 50 == 0:
                print(f"  … {k}/{len(tasks)} in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    by: dict[tuple[str, int], list[dict[str, object]]] = defaultdict(list)
    for r in results:
        by[(str(r["firmware"]), int(r["size"]))].append(r)  # type: ignore[arg-type]
    print(f"\n{'firmware':<10} {'items':>5} {'runs':>5} {'verified':>9} {'clearly failed':>15} {'silently wrong':>15}"
          f" {'median s':>9} {'max s':>7} {'restarts':>8} {'ACK lost':>8}")
    failed_ok = True
    for (fw, size), rs in sorted(by.items()):
        c = Counter(str(r["outcome"]) for r in rs)
        times = [float(r["upload_s"]) for r in rs if "upload_s" in r]  # type: ignore[arg-type]
        restarts = sum(int(r.get("attempts", 1)) - 1 for r in rs)  # type: ignore[arg-type]
        unknown = sum(int(r.get("unknown", 0)) for r in rs)  # type: ignore[arg-type]
        med = f"{statistics.median(times):9.1f}" if times else f"{'-':>9}"
        mx = f"{max(times):7.1f}" if times else f"{'-':>7}"
        print(f"{fw:<10} {size:>5} {len(rs):>5} {c['verified']:>9} {c['clearly failed']:>15} "
              f"{c['silently wrong']:>15} {med} {mx} {restarts:>8} {unknown:>8}")
        if c["silently wrong"]:
            failed_ok = False
    print(f"\n{len(results)} transfers, {sum(1 for r in results if r['outcome'] == 'verified')} verified, "
          f"{sum(1 for r in results if r['outcome'] == 'silently wrong')} silently wrong; wall {wall:.0f} s "
          f"(virtual seconds of upload: median / max per size above)")
    errors = Counter(str(r["error"]).split(":")[0] for r in results if "error" in r)
    if errors:
        print("failures: " + ", ".join(f"{k} × {v}" for k, v in errors.most_common()))
        for r in results:
            if "error" in r:
                print(f"  {r['firmware']} {r['size']} seed {r['seed']}: {r['error']}")
                break
    return 0 if failed_ok else 1


if __name__ == "__main__":
    sys.exit(main())
