"""Upload speed and reliability of the ground-station client against the simulated vehicles.

1. Clean UDP loopback: a 100-item mission uploaded ``--clean-runs`` times per firmware; time from
   MISSION_COUNT to the final ACK, measured after the vehicle's heartbeat has been seen (target ≤ 1 s),
   and with a verifying download.
2. Lossy UDP loopback: the vehicle's end drops ``--drop`` of all frames in both directions (plus
   optional duplicates and reordering); ``--runs`` seeded uploads + verify per firmware; success rate,
   median and worst time, and the ratio of the lossy median to the clean median.

    python benchmarks/bench_upload.py                       # spec timeouts (item 0.25 s), 50 runs
    python benchmarks/bench_upload.py --item-timeout 0.05   # a loopback-sized timeout, faster

The vehicles play their firmware's own timings (ArduPilot re-requests every 1 s, PX4 every 0.25 s), so
lossy runs here take real seconds per stall; the reliability acceptance (>= 1,000 seeded transfers on a
virtual clock, verified / clearly failed / silently wrong) is `benchmarks/bench_torture.py`.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import Counter

from ground_station.link import FaultyLink, open_link
from ground_station.protocol import MissionClient, ProtocolError
from ground_station.vehicle import SimVehicle
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.settings import DEFAULT, Settings

HOME = (47.397742, 8.545594, 488.0)


def mission(n: int) -> list[MissionItem]:
    return [MissionItem(seq=k, command=16, params=(0, 0, 0, float("nan"), HOME[0] + k * 1e-4,
                                                   HOME[1] + (k % 5) * 1e-4, 30 + k % 11)) for k in range(n)]


def one_run(firmware: str, items: list[MissionItem], settings: Settings, *, drop: float = 0.0, dup: float = 0.0,
            reorder: float = 0.0, seed: int = 0) -> tuple[str, float, float, int]:
    """(outcome, upload seconds, upload+verify seconds, attempts) of one upload on a fresh UDP pair."""
    vlink = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    glink = open_link(f"udpout:127.0.0.1:{vlink.local_address[1]}")
    vend = FaultyLink(vlink, drop=drop, duplicate=dup, reorder=reorder, seed=seed) if (drop or dup or reorder) else vlink
    veh = SimVehicle(vend, firmware=firmware, settings=settings, home=HOME, log=False).start()
    try:
        client = MissionClient(glink, settings=settings)
        client.wait_heartbeat(timeout=30)
        wire = MissionPlan(mission=items, home=HOME, firmware=firmware).wire_items(0)
        t0 = time.perf_counter()
        try:
            report = client.upload(wire)
            t1 = time.perf_counter()
            client.verify(wire)
            t2 = time.perf_counter()
            return "verified", t1 - t0, t2 - t0, report.attempts
        except ProtocolError as exc:
            return type(exc).__name__, time.perf_counter() - t0, float("nan"), 0
    finally:
        veh.stop()
        glink.close()
        vlink.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--items", type=int, default=100)
    ap.add_argument("--clean-runs", type=int, default=20)
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--drop", type=float, default=0.2)
    ap.add_argument("--dup", type=float, default=0.0)
    ap.add_argument("--reorder", type=float, default=0.0)
    ap.add_argument("--item-timeout", type=float, default=DEFAULT.item_timeout)
    ap.add_argument("--retries", type=int, default=DEFAULT.max_retries)
    ap.add_argument("--firmware", choices=("ardupilot", "px4", "both"), default="both")
    args = ap.parse_args()
    settings = DEFAULT.replace(item_timeout=args.item_timeout, max_retries=args.retries,
                               transfer_timeout=max(DEFAULT.transfer_timeout, 6 * args.item_timeout),
                               heartbeat_timeout=30.0)
    items = mission(args.items)
    firmwares = ("ardupilot", "px4") if args.firmware == "both" else (args.firmware,)
    print(f"{args.items} items, UDP loopback, item_timeout {settings.item_timeout} s, "
          f"max_retries {settings.max_retries}, transfer_attempts {settings.transfer_attempts}")
    for fw in firmwares:
        clean = [one_run(fw, items, settings) for _ in range(args.clean_runs)]
        up = [c[1] for c in clean]
        ver = [c[2] for c in clean]
        ok = sum(c[0] == "verified" for c in clean)
        print(f"[{fw}] clean: {ok}/{len(clean)} verified; upload median {statistics.median(up) * 1e3:.1f} ms, "
              f"max {max(up) * 1e3:.1f} ms (target ≤ 1000 ms); upload+verify median "
              f"{statistics.median(ver) * 1e3:.1f} ms")
        lossy = []
        t_all = time.perf_counter()
        for seed in range(args.runs):
            lossy.append(one_run(fw, items, settings, drop=args.drop, dup=args.dup, reorder=args.reorder, seed=seed))
        wall = time.perf_counter() - t_all
        good = [r for r in lossy if r[0] == "verified"]
        outcomes = Counter(r[0] for r in lossy)
        attempts = Counter(r[3] for r in good)
        if good:
            med = statistics.median(r[1] for r in good)
            print(f"[{fw}] drop {args.drop:.0%} dup {args.dup:.0%} reorder {args.reorder:.0%}: "
                  f"{len(good)}/{len(lossy)} verified ({len(good) / len(lossy):.0%}); upload median {med:.2f} s, "
                  f"max {max(r[1] for r in good):.2f} s; upload+verify median "
                  f"{statistics.median(r[2] for r in good):.2f} s; lossy/clean median ratio "
                  f"{med / statistics.median(up):.0f}×; attempts {dict(sorted(attempts.items()))}; "
                  f"outcomes {dict(outcomes)}; wall {wall:.0f} s")
        else:
            print(f"[{fw}] lossy: no run succeeded: {dict(outcomes)}")


if __name__ == "__main__":
    main()
