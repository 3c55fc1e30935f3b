"""Speed of one population evaluation (paper size) against the obvious reference, in one run.

One population of 100 paths × 15 control points on maps of 501 × 501 × 31 nodes at 4 × 4 × 10 m:
the real San Francisco maps (`missionplanner.maps.load_or_build_maps`) when they build, else
synthetic random maps of the same shape (the output says which). The reference evaluator does it
the obvious way: one geomdl curve per path, evaluated at the same sample parameters, and
`scipy.interpolate.RegularGridInterpolator` per map on the same points, then the same sums.

Run: ``python benchmarks/bench_eval.py [--repeat 20] [--population 100] [--control 15]
[--synthetic] [--spread 0.05] [--recorded EVALUATIONS]``. Prints the time of the first call (it loads
the compiled kernels of `missionplanner.objectives.kernels`, or compiles them in the first process
after an install), both times, the ratio and the largest relative difference of F (and the largest
absolute difference of G), and, in the same process and interleaved, the CPU time of the evaluator's
numpy pipeline (``kernels.ENABLED = False``, the code before the kernels) and of the previous
whole-population formulation (`previous_evaluate`, the code before issue 19's chunked pipeline, also
with the kernels off), each with its ratio and the F/G differences against it. Target (issue 19):
≤ 50 ms per population at ``--control 56``.

The random population (control points jittered by ``--spread`` × the box) makes paths 3–5 times as long
as the planner's (at n_p 56: 5.7–8 km on the 1.4 km soma-to-embarcadero pair). ``--recorded N`` times
a population the planner really evaluated instead: the last one of a hybrid NSGA-III run of N
evaluations at n_p = ``--control`` (whole population, and as the planner's problem evaluates it, in
groups of similar length).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from missionplanner.evaluation import PathEvaluator  # noqa: E402
from missionplanner.grids import GridMap, GridSpec, MapSet  # noqa: E402
from missionplanner.objectives import OBJECTIVES, kernels  # noqa: E402
from missionplanner.settings import DEFAULT, Settings  # noqa: E402

SF_OSM = REPO.parent / "shared" / "maps" / "sf_downtown" / "sf_downtown.osm"
SCENARIOS = REPO.parent / "shared" / "maps" / "scenarios.json"


def synthetic_maps(*, shape: tuple[int, int, int] = (501, 501, 31), seed: int = 0) -> MapSet:
    """Random maps of the paper's size with a few random blocks as buildings."""
    from scipy import ndimage

    from missionplanner.geo import LocalFrame
    rng = np.random.default_rng(seed)
    spec = GridSpec(resolution=DEFAULT.resolution, shape=shape)
    objectives = {n: GridMap(name=n, spec=spec, data=1.0 + 50.0 * rng.random(shape, dtype=np.float32))
                  for n in ("risk", "radio", "noise")}
    height = np.zeros(shape[:2], dtype=np.float32)
    for _ in range(400):
        x, y = rng.integers(0, shape[0] - 20, 2)
        w, d = rng.integers(3, 20, 2)
        height[x:x + w, y:y + d] = np.maximum(height[x:x + w, y:y + d], rng.uniform(10, 200))
    buildings = height > 0
    frame = LocalFrame.from_bbox(west=-122.4117, south=37.7832, east=-122.3890, north=37.8014,
                                 multiple_of=(4.0, 4.0))
    return MapSet(frame=frame, spec=spec, objectives=objectives,
                  height=GridMap(name="height", spec=spec, data=height),
                  obstacle=GridMap(name="obstacle", spec=spec,
                                   data=ndimage.distance_transform_edt(buildings).astype(np.float32)),
                  buildings=buildings, min_flight_height=DEFAULT.min_flight_height,
                  metadata={"source": "synthetic random maps"})


def load_maps(*, synthetic: bool) -> tuple[MapSet, str]:
    if not synthetic:
        try:
            from missionplanner.maps import load_or_build_maps
            t0 = time.perf_counter()
            maps = load_or_build_maps(SF_OSM, cache_dir=REPO / "maps" / "cache")
            return maps, f"real SF maps ({SF_OSM.name}, {time.perf_counter() - t0:.1f} s to load/build)"
        except Exception as exc:  # noqa: BLE001  any failure of the other module → synthetic fallback
            print(f"# real maps unavailable ({type(exc).__name__}: {exc}); using synthetic maps")
    return synthetic_maps(), "synthetic random maps"


def endpoints(maps: MapSet) -> tuple[np.ndarray, np.ndarray, str]:
    ext = np.array(maps.spec.extent)
    try:
        pair = json.loads(SCENARIOS.read_text())["sf_downtown"]["pairs"][0]
        (sx, sy, _), (gx, gy, _) = (maps.frame.to_local(*pair[k]) for k in ("start", "goal"))
        start, goal = np.array([float(sx), float(sy), 0.0]), np.array([float(gx), float(gy), 0.0])
        if ((start >= 0) & (start <= ext)).all() and ((goal >= 0) & (goal <= ext)).all():
            return start, goal, pair["name"]
    except (OSError, KeyError, ValueError):
        pass
    return ext * [0.1, 0.15, 0.0], ext * [0.85, 0.8, 0.0], "synthetic diagonal"


def population(ev: PathEvaluator, *, size: int, spread: float, seed: int) -> np.ndarray:
    """Paths around the straight line at 60–150 m, control points jittered by ``spread`` × box."""
    rng = np.random.default_rng(seed)
    line = np.linspace(ev.start, ev.goal, ev.n_control)[ev.free]
    line[:, 2] = 0.0
    base = line[None] + rng.normal(0.0, spread, (size, ev.free.size, 3)) * ev.extent
    base[..., 2] = rng.uniform(60.0, 150.0, (size, ev.free.size))
    return np.clip(base.reshape(size, -1), ev.xl, ev.xu)


def recorded_population(maps: MapSet, start: np.ndarray, goal: np.ndarray, *, n_control: int,
                        evaluations: int) -> tuple[PathEvaluator, np.ndarray, object]:
    """The last population a short hybrid NSGA-III run evaluated, its evaluator and its problem."""
    from missionplanner import problem as problem_mod
    from missionplanner.planner import plan_path

    seen: dict[str, tuple[object, np.ndarray]] = {}
    original = problem_mod.PathProblem.evaluate_population

    def spy(self, X):  # noqa: ANN001, ANN202  records, then evaluates as before
        X = np.asarray(X, dtype=float)
        if len(X) >= 50:
            seen["last"] = (self, X.copy())
        return original(self, X)

    problem_mod.PathProblem.evaluate_population = spy
    try:
        plan_path(maps, start=start, goal=goal, settings=DEFAULT.replace(evaluations=evaluations),
                  n_control=n_control)
    finally:
        problem_mod.PathProblem.evaluate_population = original
    prob, X = seen["last"]
    return prob.path_evaluator, X, prob


class ReferenceEvaluator:
    """The obvious way: geomdl per path, RegularGridInterpolator per map, Python sums per path."""

    def __init__(self, maps: MapSet, ev: PathEvaluator, settings: Settings = DEFAULT) -> None:
        from geomdl import utilities
        from scipy.interpolate import RegularGridInterpolator
        spec = maps.spec
        axes3 = tuple(spec.axis(i) for i in range(3))
        self.interp = {n: RegularGridInterpolator(axes3, maps.objectives[n].data.astype(np.float64))
                       for n in ("risk", "radio", "noise")}
        axes2 = axes3[:2]
        # g2 reads the height map at the nearest node (settings.height_sampling)
        self.height = RegularGridInterpolator(axes2, maps.height.data.astype(np.float64),
                                              method="nearest" if settings.height_sampling == "nearest"
                                              else "linear")
        self.obstacle = RegularGridInterpolator(axes2, maps.obstacle.data.astype(np.float64))
        self.hi = np.array(spec.extent)
        self.ev, self.settings = ev, settings
        self.knots = utilities.generate_knot_vector(2, ev.n_control)

    def evaluate(self, X: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from geomdl import NURBS
        s, ev = self.settings, self.ev
        control = ev.control_points(X)
        F = np.zeros((len(X), 4))
        G = np.zeros((len(X), 3))
        for p in range(len(X)):
            c = NURBS.Curve()
            c.degree = 2
            c.ctrlpts = control[p].tolist()
            c.weights = ev.weights.tolist()
            c.knotvector = self.knots
            pts = np.array(c.evaluate_list(u[p].tolist()))
            q = np.clip(pts, 0.0, self.hi)
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            for j, name in enumerate(OBJECTIVES):
                if name == "energy":
                    d = np.diff(pts, axis=0)
                    dz = d[:, 2]
                    F[p, j] = (0.5 * s.mass * s.cruise_speed ** 2 + s.energy_per_metre * (
                        np.hypot(d[:, 0], d[:, 1]).sum() + s.climb_factor * dz[dz > 0].sum()
                        - s.descent_factor * dz[dz < 0].sum()))
                else:
                    v = self.interp[name](q)
                    F[p, j] = np.sum((v[1:] + v[:-1]) / 2 * seg)
            G[p, 0] = np.clip(ev.maps.min_flight_height - control[p, ev.free, 2], 0, None).sum()
            h = self.height(q[:, :2])
            unsafe = pts[:, 2] < h
            G[p, 1] = (h - pts[:, 2])[unsafe].sum()
            G[p, 2] = self.obstacle(q[:, :2])[unsafe].sum()
        return F, G


def previous_evaluate(ev: PathEvaluator, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The evaluator as it was before issue 19's chunked pipeline (commit fd8022e^), for the ratio.

    Whole-population passes: points and tangents of all paths at the dense parameters (per knot
    span, the three live basis functions, stored as (M, P, 3) arrays), their chords, cumulative
    lengths and speeds, the public `curve.resample_parameters` and `curve.evaluate_curves_at` on
    the population, then every term on one batch of the whole population. It calls today's library
    functions, so their own speed-ups (gathers without bounds checks, no ``np.hypot``) count for it:
    the ratio understates the gain over the code as it was. The caller switches the kernels off.
    """
    from missionplanner import curve
    from missionplanner.objectives import registry
    from missionplanner.objectives.batch import PathBatch, segment_lengths

    control = ev.control_points(X)
    p, n = control.shape[0], ev.n_control
    r, dr = ev._dense_r, ev._dense_dr         # the live basis functions, precomputed as they were
    by_point = np.ascontiguousarray(control.transpose(1, 0, 2)).reshape(n, 3 * p)
    dense = np.empty((ev.u_dense.size, 3 * p))
    tangent = np.empty_like(dense)
    b = ev._span_bounds
    for s in range(n - curve.DEGREE):
        lo, hi = int(b[s]), int(b[s + 1])
        window = by_point[s:s + curve.DEGREE + 1]
        np.einsum("kj,jq->kq", r[lo:hi], window, out=dense[lo:hi])
        np.einsum("kj,jq->kq", dr[lo:hi], window, out=tangent[lo:hi])
    dense, tangent = dense.reshape(-1, p, 3), tangent.reshape(-1, p, 3)
    d = np.diff(dense, axis=0)
    cum = np.zeros((p, ev.u_dense.size))
    np.cumsum(np.sqrt(np.einsum("mpc,mpc->pm", d, d)), axis=1, out=cum[:, 1:])
    k = ev.n_samples(float(cum[:, -1].max()))
    speed = np.sqrt(np.einsum("mpc,mpc->pm", tangent, tangent))
    u = curve.resample_parameters(ev.u_dense, cum, k, speed=speed)
    poly = curve.span_polynomials(control, ev.weights)
    points = curve.evaluate_curves_at(control, ev.weights, u, polynomials=poly)
    for _ in range(3):
        seg = segment_lengths(points)
        worst = float(seg.max())
        if worst <= ev.spacing:
            break
        k = int(np.ceil((k - 1) * worst / ev.spacing * 1.005)) + 1
        u = curve.resample_parameters(ev.u_dense, cum, k, speed=speed)
        points = curve.evaluate_curves_at(control, ev.weights, u, polynomials=poly)
    else:
        seg = segment_lengths(points)
    batch = PathBatch(control=control, free=ev.free, points=points, maps=ev.maps, settings=ev.settings,
                      grid_stack=ev._grid_stack, surface_stack=ev._surface_stack, _cache={"seg": seg})
    return (np.column_stack([t.evaluate(batch) for t in registry.OBJECTIVE_TERMS]),
            np.column_stack([t.evaluate(batch) for t in registry.CONSTRAINT_TERMS]))


def timed(fn, repeat: int) -> tuple[float, float, float, object]:
    """Median and best wall time and best CPU time (all threads) of ``repeat`` calls after a warm-up."""
    out = fn()
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), min(wall), min(cpu), out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="timed repetitions of the fast evaluator")
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--control", type=int, default=15)
    ap.add_argument("--spread", type=float, default=0.05, help="control-point jitter, fraction of the box")
    ap.add_argument("--synthetic", action="store_true", help="skip the real maps")
    ap.add_argument("--recorded", type=int, metavar="EVALUATIONS",
                    help="time the last population of a hybrid NSGA-III run of this many evaluations")
    args = ap.parse_args(argv)

    maps, source = load_maps(synthetic=args.synthetic)
    start, goal, pair = endpoints(maps)
    print(f"maps: {source}; grid {maps.spec.shape} at {maps.spec.resolution} m")
    print(f"scenario: {pair}, start {np.round(start, 1).tolist()} → goal {np.round(goal, 1).tolist()} m")
    if args.recorded:
        t0 = time.perf_counter()
        ev, X, prob = recorded_population(maps, start, goal, n_control=args.control, evaluations=args.recorded)
        t_grouped, _, t_grouped_cpu, _ = timed(lambda: prob.evaluate_population(X), args.repeat)
        print(f"recorded: the last population of a {args.recorded}-evaluation hybrid NSGA-III run "
              f"({time.perf_counter() - t0:.0f} s); as the planner evaluates it (length groups): "
              f"{t_grouped * 1e3:.1f} ms median, best CPU {t_grouped_cpu * 1e3:.1f} ms")
    else:
        ev = PathEvaluator(maps, start=start, goal=goal, n_control=args.control)
        X = population(ev, size=args.population, spread=args.spread, seed=1)
    if not args.recorded:
        c0 = time.process_time()
        ev.evaluate(X)
        print(f"first call: {(time.process_time() - c0) * 1e3:.0f} ms CPU (loads the compiled kernels, or "
              f"compiles them in the first process after an install)")

    t_sample, _, _, pts = timed(lambda: ev.sample(X), args.repeat)
    t_fast, t_best, t_cpu, (F, G) = timed(lambda: ev.evaluate(X), args.repeat)
    k = pts.shape[1]
    lengths = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1)
    print(f"population: {len(X)} paths x {ev.n_control} control points (n_var {ev.n_var}), "
          f"K = {k} samples per path ({len(X) * k:,} points), path length {lengths.min():.0f}–{lengths.max():.0f} m, "
          f"{int((G.sum(axis=1) == 0).sum())} feasible")
    chords = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    print(f"sample spacing: largest {chords.max():.3f} m (limit {ev.spacing:g} m), "
          f"largest/mean per path {(chords.max(axis=1) / chords.mean(axis=1)).max():.4f}")

    # same process, same population: the numpy pipeline (kernels off) and the previous
    # whole-population formulation, interleaved with the current one so that all see the same load
    def kernels_off(fn):  # noqa: ANN001, ANN202  fn() with the numpy formulation
        def run():  # noqa: ANN202
            kernels.ENABLED = False
            try:
                return fn()
            finally:
                kernels.ENABLED = True
        return run

    numpy_now = kernels_off(lambda: ev.evaluate(X))
    previous = kernels_off(lambda: previous_evaluate(ev, X))
    t_numpy, t_prev, t_now = [], [], []
    for _ in range(max(5, args.repeat // 2)):
        for fn, out in ((numpy_now, t_numpy), (previous, t_prev), (lambda: ev.evaluate(X), t_now)):
            c0 = time.process_time()
            fn()
            out.append(time.process_time() - c0)
    for label, t_ref_cpu, (F_o, G_o) in (
            ("numpy pipeline (kernels off)", t_numpy, numpy_now()),
            ("previous formulation (whole population per pass, kernels off)", t_prev, previous())):
        rel_o = np.abs(F - F_o) / np.maximum(np.abs(F_o), 1e-300)
        print(f"{label}: best CPU {min(t_ref_cpu) * 1e3:.1f} ms against {min(t_now) * 1e3:.1f} ms now: "
              f"{min(t_ref_cpu) / min(t_now):.2f}x")
        print(f"  against it: largest relative difference of F {rel_o.max():.1e} (per objective "
              + ", ".join(f"{n} {r:.1e}" for n, r in zip(OBJECTIVES, rel_o.max(axis=0), strict=True))
              + f"), of G {np.abs(G - G_o).max():.1e} absolute, feasibility flags "
              + ("identical" if np.array_equal(G > 0, G_o > 0) else "DIFFERENT"))

    ref = ReferenceEvaluator(maps, ev)
    u = ev.sample_parameters(X)
    t0 = time.perf_counter()
    F_ref, G_ref = ref.evaluate(X, u)
    t_ref = time.perf_counter() - t0

    rel = np.abs(F - F_ref) / np.maximum(np.abs(F_ref), 1e-300)
    print(f"fast evaluator:      {t_fast * 1e3:8.1f} ms per population (median of {args.repeat}; best "
          f"{t_best * 1e3:.1f} ms, best CPU {t_cpu * 1e3:.1f} ms; sampling alone {t_sample * 1e3:.1f} ms)")
    print(f"reference evaluator: {t_ref * 1e3:8.1f} ms per population (geomdl + RegularGridInterpolator)")
    print(f"speed-up: {t_ref / t_fast:.1f}x")
    print(f"largest relative difference of F: {rel.max():.2e} (per objective "
          + ", ".join(f"{n} {r:.1e}" for n, r in zip(OBJECTIVES, rel.max(axis=0), strict=True)) + ")")
    print(f"largest absolute difference of G: {np.abs(G - G_ref).max():.2e} "
          f"(G max {G_ref.max(axis=0).round(2).tolist()})")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (other work inflates wall times)")
    ok = t_fast <= 0.05 and t_ref / t_fast >= 10 and rel.max() <= 1e-4
    print("targets (<= 50 ms per population, >= 10x the reference, F within 1e-4 of it):",
          "met" if ok else "NOT met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
