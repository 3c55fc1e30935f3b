"""Run-log speed (issue 16): logging a Pareto set, and what the log adds to ``missionplanner plan``.

1. In process: a realistic Pareto set is built here (136 members, as the SF Financial District gives:
   42 control points and 1019 sampled points per path, F, G, weights, seven summary figures, the four
   Dijkstra seeds, 50 generations of 100 × 4 objective values) and logged with `RunLogWriter` the way
   ``plan`` logs it (seeds, Pareto set with its GeoJSON and 3-D scene views, selection). The same set is
   then logged through the old conversion, kept below as a reference and swapped in for the run: every
   value through the recursive ``_plain`` copy and the standard library's ``json.dumps``. Both files
   must hold the same messages with the same JSON content, or the benchmark stops.
2. The chunk compressions the mcap writer offers (zstd at its fixed level 3, LZ4, none) on the same set:
   CPU of logging it, file size, reading it back, and the mcap library's own reader opening each file.
3. ``plan --json`` on the SF extract (``soma-to-embarcadero``, 5000 evaluations) in a child process,
   with its run log and with ``--no-run-log``: wall and CPU seconds against the planner's own total
   (``timings.total`` of the JSON), imports and map loading included (cached maps); and the CPU of the
   plan path's imports alone, with and without geopandas. An untimed run first fills what a user's
   second run finds: the maps and the city layer beside them, numba's kernels, and the bytecode of the
   project's modules (in a private cache: an environment with ``PYTHONDONTWRITEBYTECODE`` would compile
   every module from source on every run, 0.13–0.26 s of CPU on SF at load 5, which an installed copy
   does not pay; ``--no-bytecode`` measures that way). The CPU child also names the heavy modules
   already imported when the planner starts and those its run imports itself; with the whole process's
   CPU beside the split, a module moved from one side to the other shows as what it is: a new split,
   the same total.

    python benchmarks/bench_runlog.py [--repeat 5] [--members 136] [--no-plan] [--plan-only] [--no-bytecode]

Targets: logging the 136-path set ≤ 0.3 s; ``plan`` wall ≤ the planner's total + 1 s. The machine is
shared, so CPU seconds (``process_time``) and the new/old ratio within one process are the figures to
trust; wall seconds are printed beside them.
"""

from __future__ import annotations

import argparse
import base64
import dataclasses
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from missionplanner.curve import evaluate_curves, resample_equidistant
from missionplanner.geo import LocalFrame
from missionplanner.runlog import RunLogWriter, encoding, read_messages, writer

REPO = Path(__file__).resolve().parents[1]
SF = REPO.parent / "shared" / "maps" / "sf_downtown" / "sf_downtown.osm"


def sf_frame() -> LocalFrame:
    """The SF Financial District box of the extract, roughly: 1.85 × 2.0 km."""
    return LocalFrame.from_bbox(west=-122.4105, south=37.7825, east=-122.3895, north=37.8005, top=300.0)


# --------------------------------------------------------------------------------------------------
# The old conversion (runlog.py before the orjson writer of issue 16), the reference only.


def _old_plain(obj: Any) -> Any:
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, Enum):
        return _old_plain(obj.value)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f" and bool(np.isfinite(obj).all()):
            return obj.tolist()
        return _old_plain(obj.tolist())
    if isinstance(obj, Mapping):
        return {str(k): _old_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [_old_plain(v) for v in obj]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _old_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.name.startswith("_")}
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (bytes, bytearray)):
        return base64.b64encode(bytes(obj)).decode("ascii")
    if hasattr(obj, "as_dict"):
        return _old_plain(obj.as_dict())
    return str(obj)


def _old_dumps(obj: Any) -> bytes:
    return json.dumps(_old_plain(obj), separators=(",", ":"), allow_nan=False).encode()


def _old_sig(values: Any, digits: int = 6) -> list[Any]:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    flat = [float(f"{v:.{digits}g}") if math.isfinite(v) else None for v in arr.ravel().tolist()]
    return np.array(flat, dtype=object).reshape(arr.shape).tolist()


def _old_points3(arr: Any, decimals: int = 3) -> list[list[float]]:
    return np.round(np.asarray(arr, dtype=float), decimals).tolist()


def _old_geojson(features: list[dict[str, Any]]) -> dict[str, Any]:
    features = [{**f, "properties": _old_plain(f["properties"])} for f in features]
    return {"geojson": json.dumps({"type": "FeatureCollection", "features": features},
                                  separators=(",", ":"), allow_nan=False)}


def _old_line(points: Any, color: tuple[float, float, float], *, thickness: float = 2.0, alpha: float = 1.0,
              line_type: int = 0) -> dict[str, Any]:
    pts = np.round(np.asarray(points, dtype=float), 3)
    return {"type": line_type, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "thickness": thickness, "scale_invariant": True,
            "points": [{"x": p[0], "y": p[1], "z": p[2]} for p in pts.tolist()],
            "color": {"r": color[0], "g": color[1], "b": color[2], "a": alpha}, "colors": [], "indices": []}


def _old_geodetic(self: RunLogWriter, points: np.ndarray) -> list[list[float]] | None:
    if self.frame is None:
        return None
    lat, lon, _ = self.frame.to_geodetic(points[:, 0], points[:, 1], points[:, 2])
    return np.column_stack([np.round(lon, 8), np.round(lat, 8), np.round(points[:, 2], 3)]).tolist()


@contextmanager
def old_conversion() -> Iterator[None]:
    """The writer as it converted before issue 16, for the duration of the block."""
    # the names as the writer module holds them (it imports them from encoding and foxglove)
    swaps: list[tuple[Any, str, Any]] = [(writer, "_dumps", _old_dumps), (writer, "_sig", _old_sig),
                                         (writer, "_points3", _old_points3), (writer, "_geojson", _old_geojson),
                                         (writer, "_line", _old_line), (RunLogWriter, "_geodetic", _old_geodetic)]
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in swaps]
    try:
        for owner, name, value in swaps:
            setattr(owner, name, value)
        yield
    finally:
        for owner, name, value in saved:
            setattr(owner, name, value)


# --------------------------------------------------------------------------------------------------
# A realistic Pareto set


@dataclasses.dataclass
class ParetoSet:
    """What `RunLogWriter.log_plan_result` logs, as arrays."""

    seeds: dict[str, np.ndarray]
    control: np.ndarray
    weights: np.ndarray
    paths: np.ndarray
    F: np.ndarray
    G: np.ndarray
    feasible: np.ndarray
    summary: dict[str, np.ndarray]
    generations: list[np.ndarray]


def pareto_set(members: int, *, n_p: int = 42, samples: int = 1019, seed: int = 1) -> ParetoSet:
    """Smooth NURBS paths from a start to a goal 1.5 km apart, climbing to 50–200 m, with the start and
    goal control points locked above them (weight 100), as the planner returns them."""
    rng = np.random.default_rng(seed)
    start, goal = np.array([1503.0, 241.4, 0.0]), np.array([310.0, 1570.0, 0.0])
    s = np.linspace(0.0, 1.0, n_p)
    base = start + s[:, None] * (goal - start)
    control = np.repeat(base[None], members, axis=0)
    bend = np.sin(np.pi * s)[None, :, None] * rng.normal(0.0, 1.0, (members, 1, 3)) * [300.0, 300.0, 0.0]
    wiggle = rng.normal(0.0, 25.0, (members, n_p, 3)) * [1.0, 1.0, 0.0]
    height = 50.0 + 150.0 * rng.random((members, 1))
    control = control + bend + wiggle * s[None, :, None] * (1 - s[None, :, None]) * 4
    control[:, 1:-1, 2] = height + rng.normal(0.0, 10.0, (members, n_p - 2))
    control[:, 0], control[:, -1] = start, goal
    control[:, 1], control[:, -2] = start + [0, 0, 50.0], goal + [0, 0, 50.0]
    weights = np.ones(n_p)
    weights[[1, -2]] = 100.0
    dense = evaluate_curves(control, weights, np.linspace(0.0, 1.0, 4 * samples))
    paths = resample_equidistant(dense, samples)
    length = np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1)
    F = np.column_stack([8000 + 2000 * rng.random(members), 3000 + 800 * rng.random(members),
                         30.0 * length, 7000 + 900 * rng.random(members)])
    G = np.where(rng.random((members, 3)) < 0.05, rng.random((members, 3)), 0.0)
    climb = np.clip(np.diff(paths[:, :, 2], axis=1), 0, None).sum(axis=1)
    summary = {"length_m": length, "horizontal_m": length * 0.93, "climb_m": climb, "descent_m": climb,
               "energy_j": F[:, 2], "energy_wh": F[:, 2] / 3600.0, "flight_time_s": length / 14.0 + 80.0}
    seeds = {name: paths[k, ::7] for k, name in enumerate(("risk", "radio", "energy", "noise"))}
    generations = [rng.random((100, 4)) * F.max(axis=0) for _ in range(50)]
    return ParetoSet(seeds=seeds, control=control, weights=np.repeat(weights[None], members, axis=0),
                     paths=paths, F=F, G=G, feasible=np.asarray(~(G > 0).any(axis=1)), summary=summary,
                     generations=generations)


# --------------------------------------------------------------------------------------------------
# Timing


@dataclasses.dataclass
class Timing:
    cpu: float
    wall: float


def _timed(fn: Callable[[], None]) -> Timing:
    c0, w0 = time.process_time(), time.perf_counter()
    fn()
    return Timing(time.process_time() - c0, time.perf_counter() - w0)


def log_once(path: Path, ps: ParetoSet, frame: LocalFrame, t0: float = 1_800_000_000.0) -> dict[str, Timing]:
    """Log the set as ``plan`` does; the CPU and wall seconds of the generations and of the Pareto
    part (seeds, Pareto set and its views, selection, closing the file)."""
    log = RunLogWriter(path, frame=frame)

    def generations() -> None:
        for g, F in enumerate(ps.generations):
            log.log_generation(g, 100 * (g + 1), F, n_feasible=90, niched=g < 9, t=t0 + g)

    out = {"generations": _timed(generations)}

    def pareto() -> None:
        log.log_seeds(ps.seeds, t=t0 + 60)
        log.log_pareto(control_points=ps.control, paths=ps.paths, F=ps.F, G=ps.G, feasible=ps.feasible,
                       n_p=ps.control.shape[1], weights=ps.weights, summary=ps.summary, t=t0 + 61)
        log.log_selection(method="knee", index=int(np.argmin(ps.F[:, 0])), t=t0 + 62)
        log.close()  # the status message, the summary and the indexes

    out["pareto"] = _timed(pareto)
    return out


def same_messages(a: Path, b: Path) -> int:
    """The number of messages, after checking that both files hold the same topics, log times and JSON
    content (GeoJSON strings parsed too; the transform and the status carry the clock of their writing,
    so their time is left out)."""
    ma, mb = read_messages(a), read_messages(b)
    if ma.keys() != mb.keys():
        raise SystemExit(f"topics differ: {sorted(ma)} vs {sorted(mb)}")
    n = 0
    for topic in ma:
        for (ta, xa), (tb, xb) in zip(ma[topic], mb[topic], strict=True):
            if "geojson" in xa:
                xa, xb = json.loads(xa["geojson"]), json.loads(xb["geojson"])
            if topic in ("/tf", "/run/status"):
                ta, tb = 0, 0
                xa, xb = ({k: v for k, v in x.items() if k != "timestamp"} for x in (xa, xb))
            if ta != tb or xa != xb:
                raise SystemExit(f"{topic}: a message differs between the new and the old writer")
            n += 1
    return n


def in_process(members: int, repeat: int) -> None:
    frame = sf_frame()
    ps = pareto_set(members)
    pts = ps.paths.shape[0] * ps.paths.shape[1]
    print(f"Pareto set: {members} members, {ps.control.shape[1]} control points and {ps.paths.shape[1]} points "
          f"per path ({pts} points), {len(ps.generations)} generations of 100 x 4")
    rows: dict[str, list[dict[str, Timing]]] = {"new": [], "old": []}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"new": Path(tmp) / "new.mcap", "old": Path(tmp) / "old.mcap"}
        for _ in range(repeat):  # interleaved, so that a burst of load elsewhere hits both
            rows["new"].append(log_once(paths["new"], ps, frame))
            with old_conversion():
                rows["old"].append(log_once(paths["old"], ps, frame))
        n = same_messages(paths["new"], paths["old"])
        size = paths["new"].stat().st_size / 1e6
        raw = sum(len(encoding._dumps(m)) for msgs in read_messages(paths["new"]).values() for _, m in msgs) / 1e6
    print(f"both files: {n} messages with the same JSON content; {size:.1f} MB on disk, {raw:.1f} MB of JSON")
    print(f"\nbest of {repeat} (CPU s, wall s in brackets)")
    print(f"{'part':<34}{'new':>16}{'old _plain':>16}{'old / new':>11}")
    best: dict[str, dict[str, Timing]] = {}
    for part, label in (("pareto", "seeds + Pareto set + selection"), ("generations", "50 generations")):
        best[part] = {k: min((r[part] for r in v), key=lambda x: x.cpu) for k, v in rows.items()}
        new, old = best[part]["new"], best[part]["old"]
        print(f"{label:<34}{new.cpu:>8.3f} ({new.wall:.3f}){old.cpu:>8.3f} ({old.wall:.3f})"
              f"{old.cpu / max(new.cpu, 1e-9):>10.1f}x")
    new = best["pareto"]["new"]
    print(f"\ntarget: logging the {members}-path set <= 0.3 s: {new.cpu:.3f} s CPU "
          f"{'OK' if new.cpu <= 0.3 else 'MISSED'} ({new.wall:.3f} s wall)")


def compressions(members: int, repeat: int) -> None:
    """The chunk compressions the mcap writer offers, on the same set: CPU of the Pareto part, file size,
    and a check that the mcap library's own seeking reader opens each file and reads every message."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType

    frame, ps = sf_frame(), pareto_set(members)
    kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    rows: dict[str, list[Timing]] = {k: [] for k in kinds}
    sizes: dict[str, float] = {}
    saved = writer.COMPRESSION
    with tempfile.TemporaryDirectory() as tmp:
        try:
            for _ in range(repeat):  # interleaved, as above
                for name, kind in kinds.items():
                    writer.COMPRESSION = kind
                    path = Path(tmp) / f"{name}.mcap"
                    rows[name].append(log_once(path, ps, frame)["pareto"])
                    sizes[name] = path.stat().st_size / 1e6
        finally:
            writer.COMPRESSION = saved
        counts = {}
        for name in kinds:
            with open(Path(tmp) / f"{name}.mcap", "rb") as fh:
                counts[name] = sum(1 for _ in make_reader(fh).iter_messages())
        read: dict[str, Timing] = {}
        for name in kinds:
            c0, w0 = time.process_time(), time.perf_counter()
            read_messages(Path(tmp) / f"{name}.mcap")
            read[name] = Timing(time.process_time() - c0, time.perf_counter() - w0)
    print(f"\nchunk compression, the same {members}-path set, best of {repeat} (CPU s, wall s in brackets)")
    print(f"{'compression':<14}{'seeds + Pareto + selection':>28}{'file MB':>9}{'read back':>18}{'messages':>10}")
    for name in kinds:
        best = min(rows[name], key=lambda x: x.cpu)
        print(f"{name:<14}{best.cpu:>18.3f} ({best.wall:.3f}){sizes[name]:>9.2f}"
              f"{read[name].cpu:>10.3f} ({read[name].wall:.3f}){counts[name]:>10}")
    print(f"in use: {saved.name.lower()} (missionplanner.runlog.writer.COMPRESSION)")


# --------------------------------------------------------------------------------------------------
# plan --json on the SF extract


def child_env(pycache: Path | None) -> dict[str, str]:
    """The children's environment: bytecode written to and read from ``pycache`` (None: as inherited)."""
    env = dict(os.environ)
    if pycache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(pycache)
    return env


def plan_run(run_log: Path | None, cache: Path, env: dict[str, str] | None = None,
             extra: tuple[str, ...] = ()) -> dict[str, float]:
    """One ``missionplanner plan --json`` in a child process: wall, child CPU, the planner's total."""
    cmd = [sys.executable, "-m", "missionplanner.cli", "plan", "--city", str(SF), "--json", "--quiet",
           "--cache-dir", str(cache), *extra]
    cmd += ["--no-run-log"] if run_log is None else ["--run-log", str(run_log)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    done = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=REPO, env=env)
    wall = time.perf_counter() - w0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    doc = json.loads(done.stdout)
    return {"wall": wall, "cpu": cpu, "total": float(doc["timings"]["total"]), "pareto": len(doc["pareto"]),
            "size": 0.0 if run_log is None else run_log.stat().st_size / 1e6}


PLAN_IMPORTS = ("missionplanner.cli", "missionplanner.maps", "missionplanner.planner", "missionplanner.selection",
                "missionplanner.mission", "missionplanner.runlog")


def import_cpu(repeat: int = 3, env: dict[str, str] | None = None) -> dict[str, float]:
    """CPU seconds of importing what ``plan`` imports, in a fresh child process (best of ``repeat``), and
    with geopandas imported too (what it cost before a plan from cached maps stopped importing it)."""
    out: dict[str, float] = {}
    for name, extra in (("plan imports", ()), ("... + geopandas", ("geopandas",))):
        code = "import " + ", ".join((*extra, *PLAN_IMPORTS))
        best = math.inf
        for _ in range(repeat):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO, env=env)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            best = min(best, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
        out[name] = best
    return out


# A child process running ``missionplanner plan`` through its entry point, with the planner's calls timed
# in CPU seconds: on a loaded machine wall seconds include the waits for a core, CPU seconds do not.
_CPU_CHILD = """
import contextlib, io, json, sys, time
import missionplanner.planner as planner
HEAVY = ("scipy", "scipy.linalg", "scipy.special", "scipy.spatial", "numba", "pymoo", "pyproj", "mcap")
depth, spent, at_start = [0], [0.0], []
def timed(fn):
    def call(*args, **kwargs):
        depth[0] += 1
        if depth[0] == 1 and not at_start:
            at_start.append([m for m in HEAVY if m in sys.modules])
        c0 = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            depth[0] -= 1
            if depth[0] == 0:
                spent[0] += time.process_time() - c0
    return call
for name in ("plan", "plan_path"):
    if hasattr(planner, name):
        setattr(planner, name, timed(getattr(planner, name)))
from missionplanner.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    code = main(sys.argv[1:])
before = at_start[0] if at_start else []
print(json.dumps({"cpu": time.process_time(), "planner_cpu": spent[0], "code": code, "before": before,
                  "inside": [m for m in HEAVY if m in sys.modules and m not in before]}))
"""


def plan_cpu(run_log: Path | None, cache: Path, env: dict[str, str] | None = None) -> dict[str, Any]:
    """CPU seconds of one ``plan`` process (interpreter start and imports included) and of its planner,
    and which heavy modules were loaded before the planner started and which during its run."""
    args = ["plan", "--city", str(SF), "--json", "--quiet", "--cache-dir", str(cache)]
    args += ["--no-run-log"] if run_log is None else ["--run-log", str(run_log)]
    done = subprocess.run([sys.executable, "-c", _CPU_CHILD, *args], check=True, capture_output=True, text=True,
                          cwd=REPO, env=env)
    out: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return out


def plan_wall(*, bytecode: bool = True) -> None:
    if not SF.exists():
        print(f"\nplan: the SF extract {SF} is absent, skipped")
        return
    from missionplanner.maps import load_or_build_maps

    with tempfile.TemporaryDirectory(prefix="bench_runlog_") as tmp:
        # a cache of its own, in the current format (a folder memory-mapped on load), built outside the
        # timed runs: an older .npz entry would be decompressed on every load (0.9 s CPU on SF)
        cache = Path(tmp) / "cache"
        load_or_build_maps(SF, cache_dir=cache, progress=False)
        env = child_env(Path(tmp) / "pycache" if bytecode else None)
        # untimed: the city layer beside the maps, numba's kernels and the modules' bytecode, as a second run finds them
        plan_run(Path(tmp) / "warm.mcap", cache, env, ("--evaluations", "200", "--population", "20"))
        runs = {"with run log": plan_run(Path(tmp) / "run.mcap", cache, env), "--no-run-log": plan_run(None, cache, env)}
        cpus = {"with run log": plan_cpu(Path(tmp) / "run2.mcap", cache, env),
                "--no-run-log": plan_cpu(None, cache, env)}
        cpu = import_cpu(env=env)
    how = ("bytecode cached as installed" if bytecode else
           f"PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', '(unset)')} as inherited")
    print(f"\nmissionplanner plan --json, SF soma-to-embarcadero, 5000 evaluations (child process, cached maps, {how})")
    print(f"{'run':<16}{'wall':>8}{'CPU':>8}{'planner':>9}{'wall - planner':>16}{'Pareto':>8}{'log MB':>8}")
    for name, r in runs.items():
        print(f"{name:<16}{r['wall']:>8.2f}{r['cpu']:>8.2f}{r['total']:>9.2f}{r['wall'] - r['total']:>16.2f}"
              f"{r['pareto']:>8}{r['size']:>8.1f}")
    r = runs["with run log"]
    print(f"target: plan wall <= planner total + 1 s: {r['wall']:.2f} <= {r['total'] + 1:.2f} "
          f"{'OK' if r['wall'] <= r['total'] + 1 else 'MISSED'} (wall seconds: on a loaded machine the "
          "waiting for a core counts too, read the CPU lines)")
    print("in CPU seconds (a second run of each, the planner's calls timed inside the process):")
    for name, c in cpus.items():
        print(f"  {name:<14} {c['cpu']:.2f} s in all, the planner {c['planner_cpu']:.2f} s, "
              f"outside it {c['cpu'] - c['planner_cpu']:.2f} s (target <= 1 s)")
    outside = {name: c["cpu"] - c["planner_cpu"] for name, c in cpus.items()}
    print(f"  the run log's cost outside the planner: {outside['with run log'] - outside['--no-run-log']:.2f} s")
    print(f"  of that, the plan path's imports: {cpu['plan imports']:.2f} s (with geopandas, as before: "
          f"{cpu['... + geopandas']:.2f} s); fresh child processes, best of 3")
    c = cpus["with run log"]
    print(f"  heavy modules loaded before the planner started: {', '.join(c['before']) or 'none'}; "
          f"by its run: {', '.join(c['inside']) or 'none'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=136)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-plan", action="store_true", help="skip the plan --json runs on the SF extract")
    ap.add_argument("--plan-only", action="store_true", help="only the plan --json runs on the SF extract")
    ap.add_argument("--no-bytecode", action="store_true",
                    help="plan runs with the inherited bytecode setting (PYTHONDONTWRITEBYTECODE compiles every "
                         "module from source on every run) instead of a private, warmed bytecode cache")
    args = ap.parse_args()
    if not args.plan_only:
        in_process(args.members, args.repeat)
        compressions(args.members, args.repeat)
    if not args.no_plan:
        plan_wall(bytecode=not args.no_bytecode)


if __name__ == "__main__":
    main()
