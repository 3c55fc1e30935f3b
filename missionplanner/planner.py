"""The hybrid many-objective planner (paper IV): Dijkstra seeds → ANCP → niched MOEA → Pareto set.

`plan_path` runs the whole pipeline on a `MapSet` between local start and goal points:

1. one grid Dijkstra seed per objective (`missionplanner.seeding`), smoothed and fitted with NURBS;
2. ANCP picks the common number of control points n_p;
3. niching (IV-C): one niche per seed, each filled with its seed and perturbed copies
   (population / seeds each), evolved separately — every generation of all niches is evaluated in
   one vectorised call — until every niche holds a feasible path, then merged into one population
   (``hybrid_straight_line`` adds the straight line as one more initial path with its own niche, and
   ``niche_stall_generations`` merges anyway once a single niche has stayed infeasible that long,
   both as the authors' VIAS code; off by default, as in the paper);
4. NSGA-III, RVEA or SMS-EMOA (pymoo, ask-and-tell so that the niching, the evaluation budget and the
   per-generation history stay under our control) until the budget is spent;
5. the Pareto set: every non-dominated feasible path evaluated during the run (`ParetoArchive`;
   with ``pareto_archive=False`` only the final population's), each re-evaluated alone; when no
   path was feasible, the final population's non-dominated members by the penalised objectives,
   flagged infeasible.

``standard=True`` is the paper's comparison baseline (V-B1): no seeds in the population, which
starts from straight lines between start and goal with small perturbations, at the same n_p.

Every random choice derives from ``settings.random_seed``: the same seed gives the same result.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from missionplanner.archive import ParetoArchive
from missionplanner.errors import InputError
from missionplanner.fileio import save_figure
from missionplanner.grids import MapSet
from missionplanner.objectives import CONSTRAINTS, OBJECTIVES
from missionplanner.problem import PathProblem, is_feasible
from missionplanner.seeding import (
    AncpResult,
    Seed,
    adaptive_control_points,
    ancp_error,
    control_layout,
    dijkstra_grid,
    fit_curve,
    min_control_points,
    seed_paths,
)
from missionplanner.settings import DEFAULT, Settings

ALGORITHMS = ("nsga3", "rvea", "smsemoa")


@dataclass
class PlanResult:
    """Everything a planning run produced.

    Parameters
    ----------
    control
        ``(M, n_p, 3)`` control points of the M Pareto paths, local metres.
    points
        ``(M, K, 3)`` equidistant samples of each path, local metres.
    geodetic
        ``(M, K, 3)`` the samples as latitude, longitude (degrees), metres above ground.
    F
        ``(M, 4)`` objectives in `OBJECTIVES` order (energy in J), without penalty.
    G
        ``(M, 3)`` constraint violations in `CONSTRAINTS` order (0 = satisfied).
    feasible
        ``(M,)`` all three constraints satisfied.
    summary
        Per-path length, climb, descent (m), energy (J, Wh), flight time (s), arrays ``(M,)``.
    n_control
        n_p of every path.
    weights
        ``(n_p,)`` NURBS weights (100 on locked take-off/landing points).
    seeds
        The Dijkstra seeds with their fitted control points (used as population seeds unless
        ``standard``); ``seed_F``/``seed_G`` hold their evaluated objectives and violations.
    ancp
        The ANCP outcome and search trace.
    evaluations
        Path evaluations spent (niche evaluations included).
    timings
        Wall seconds per stage: ``grid``, ``seeds``, ``ancp``, ``evolution``, ``evaluation`` (part of
        evolution), ``total``.
    niching
        ``enabled``, ``generations`` (niche generations), ``merged_at`` (evaluations when merged, or
        None), ``still_niched`` (the budget ran out first), ``forced`` (merged by
        ``niche_stall_generations`` with one niche still infeasible), ``niches``.
    history
        One entry per generation: ``generation``, ``evaluations``, ``niched``, ``F`` (raw objectives of
        the population), ``feasible``.
    """

    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    algorithm: str
    standard: bool
    control: NDArray[np.float64]
    points: NDArray[np.float64]
    geodetic: NDArray[np.float64]
    F: NDArray[np.float64]
    G: NDArray[np.float64]
    feasible: NDArray[np.bool_]
    summary: dict[str, NDArray[np.float64]]
    n_control: int
    weights: NDArray[np.float64]
    seeds: list[Seed]
    seed_F: NDArray[np.float64]
    seed_G: NDArray[np.float64]
    ancp: AncpResult
    evaluations: int
    timings: dict[str, float]
    settings: Settings
    random_seed: int
    niching: dict[str, Any]
    history: list[dict[str, Any]] = field(default_factory=list)
    frame: Any = None

    @property
    def objectives(self) -> tuple[str, ...]:
        return OBJECTIVES

    def __len__(self) -> int:
        return int(self.F.shape[0])

    def as_dict(self, *, selected: int | None = None, include_points: bool = False,
                include_history: bool = False) -> dict[str, Any]:
        """Plain JSON-ready values (the CLI's ``--json`` object)."""
        pareto = []
        for i in range(len(self)):
            item: dict[str, Any] = {
                "F": self.F[i].tolist(), "G": self.G[i].tolist(), "feasible": bool(self.feasible[i]),
                "energy_wh": float(self.summary["energy_wh"][i]),
                "flight_time_s": float(self.summary["flight_time_s"][i]),
                "length_m": float(self.summary["length_m"][i]),
                "control": self.control[i].tolist()}
            if include_points:
                item["points"] = self.points[i].tolist()
                item["geodetic"] = self.geodetic[i].tolist()
            pareto.append(item)
        out: dict[str, Any] = {
            "objectives": list(OBJECTIVES), "constraints": list(CONSTRAINTS), "pareto": pareto,
            "selected": selected, "n_p": self.n_control, "weights": self.weights.tolist(),
            "evaluations": self.evaluations, "timings": dict(self.timings), "algorithm": self.algorithm,
            "standard": self.standard, "random_seed": self.random_seed, "niching": dict(self.niching),
            "start": self.start.tolist(), "goal": self.goal.tolist(),
            "seeds": [dict(s.as_dict(), F=self.seed_F[i].tolist(), G=self.seed_G[i].tolist())
                      for i, s in enumerate(self.seeds)],
            "ancp": {"n_control": self.ancp.n_control, "per_seed": self.ancp.per_seed,
                     "reached": self.ancp.reached, "tau": self.settings.ancp_tau,
                     "criterion": self.settings.ancp_normalisation, "vias_threshold": self.ancp.threshold},
            "settings": _jsonable(self.settings.as_dict()),
        }
        if include_history:
            out["history"] = [dict(h, F=np.asarray(h["F"]).tolist(),
                                   feasible=np.asarray(h["feasible"]).tolist()) for h in self.history]
        return out


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def reference_directions(n_obj: int, pop_size: int) -> NDArray[np.float64]:
    """Das–Dennis directions with the largest partition count whose number of directions does not
    exceed the population (4 objectives, population 100: 6 partitions, 84 directions)."""
    return _reference_directions(n_obj, pop_size).copy()


@lru_cache(maxsize=16)
def _reference_directions(n_obj: int, pop_size: int) -> NDArray[np.float64]:
    from pymoo.util.ref_dirs import get_reference_directions

    p = 1
    while math.comb(p + 1 + n_obj - 1, n_obj - 1) <= pop_size:
        p += 1
    return get_reference_directions("das-dennis", n_obj, n_partitions=p)


def grid_gaussian_mutation(cell: Sequence[float], *, prob_var: float) -> Any:
    """The authors' code's mutation (VIAS ``mutGaussian``): each variable, with probability
    ``prob_var``, moves by a Gaussian step of σ = one map cell of its axis (x, y, z of every free
    control point in turn), clipped to the bounds. pymoo's bounded polynomial mutation scales its step
    to the variable's whole range instead (≈ 90 m on a 2 km box against 20–30 m street canyons).

    Parameters
    ----------
    cell
        σ per axis, metres (``settings.resolution``).
    prob_var
        Probability that one variable is mutated (Table 1: 1 / n_var).
    """
    from pymoo.core.mutation import Mutation
    from pymoo.operators.repair.to_bound import set_to_bounds_if_outside

    sigma_axis = np.asarray(cell, dtype=float).reshape(3)

    class GridGaussianMutation(Mutation):
        def _do(self, problem: Any, X: Any, *args: Any, random_state: Any = None, **kwargs: Any) -> Any:
            rng = random_state if random_state is not None else np.random.default_rng()
            x = np.asarray(X, dtype=float)
            sigma = np.tile(sigma_axis, x.shape[1] // 3)
            hit = rng.random(x.shape) < prob_var
            step = rng.normal(size=x.shape) * sigma[None, :]
            return set_to_bounds_if_outside(np.where(hit, x + step, x), problem.xl, problem.xu)

    return GridGaussianMutation(prob=1.0, prob_var=prob_var)


def make_algorithm(name: str, *, pop_size: int, n_var: int, settings: Settings = DEFAULT,
                   sampling: Any = None) -> Any:
    """A pymoo algorithm with the paper's operators: SBX (η, p) and polynomial mutation (η, 1/n_var).

    Raises
    ------
    InputError
        For an unknown algorithm name.
    """
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM

    key = name.lower().replace("-", "").replace("_", "")
    if key not in ALGORITHMS:
        raise InputError(f"unknown algorithm {name!r}: choose one of {', '.join(ALGORITHMS)}")
    prob_var = settings.pm_prob if settings.pm_prob is not None else 1.0 / n_var
    if settings.mutation == "grid_gaussian":
        mutation: Any = grid_gaussian_mutation(settings.resolution, prob_var=prob_var)
    else:
        mutation = PM(eta=settings.pm_eta, prob=1.0, prob_var=prob_var)
    kw: dict[str, Any] = {
        "pop_size": pop_size,
        "crossover": SBX(eta=settings.sbx_eta, prob=settings.sbx_prob),
        "mutation": mutation,
        "eliminate_duplicates": True,
    }
    if sampling is not None:
        kw["sampling"] = sampling
    if key == "nsga3":
        import contextlib
        import io

        from pymoo.algorithms.moo.nsga3 import NSGA3

        # pymoo prints a warning on stdout when a (niche) population is smaller than the 4 unit
        # directions. Small niches are by design (population / seeds), and stdout is the CLI's JSON
        # channel: the warning is swallowed (the CLI says itself when the budget is below the population)
        with contextlib.redirect_stdout(io.StringIO()):
            return NSGA3(ref_dirs=reference_directions(len(OBJECTIVES), pop_size), **kw)
    if key == "rvea":
        from pymoo.algorithms.moo.rvea import RVEA

        return RVEA(ref_dirs=reference_directions(len(OBJECTIVES), pop_size), **kw)
    from pymoo.algorithms.moo.sms import SMSEMOA

    return SMSEMOA(**kw)


def perturbed_copies(x: NDArray[np.floating], n: int, *, xl: NDArray[np.floating],
                     xu: NDArray[np.floating], sigma: NDArray[np.floating],
                     rng: np.random.Generator, min_z: float | None = None) -> NDArray[np.float64]:
    """``n`` Gaussian perturbations of one decision vector, clipped to the bounds (and the free
    points' z to ``min_z``, so eq. 9 is not broken by the perturbation itself)."""
    x = np.asarray(x, dtype=float)
    out = x[None, :] + rng.normal(size=(n, x.size)) * np.asarray(sigma, dtype=float)[None, :]
    lo = np.asarray(xl, dtype=float).copy()
    if min_z is not None:
        lo[2::3] = np.maximum(lo[2::3], min_z)
    return np.clip(out, lo, xu)


def straight_line(layout_template: NDArray[np.floating], free: NDArray[np.int64]) -> NDArray[np.float64]:
    """Free control points evenly on the segment between the last fixed point before and the first
    fixed point after them (the locked points above start and goal, or start and goal)."""
    n = layout_template.shape[0]
    a = int(free.min()) - 1
    b = int(free.max()) + 1
    t = (np.asarray(free) - a) / (b - a)
    pts = layout_template[a][None, :] * (1 - t[:, None]) + layout_template[b][None, :] * t[:, None]
    assert 0 <= a < b < n
    return pts.reshape(-1)


class _Budget:
    """Evaluation counter shared by the niches and the main population, with timing and progress."""

    def __init__(self, problem: PathProblem, total: int, progress: bool,
                 archive: ParetoArchive | None = None) -> None:
        self.problem, self.total, self.archive = problem, total, archive
        self.used = 0
        self.seconds = 0.0
        self.bar = None
        if progress:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="eval", file=sys.stderr, desc="evolution", leave=False)

    @property
    def left(self) -> int:
        return self.total - self.used

    def evaluate(self, pops: Sequence[Any]) -> None:
        """Evaluate several pymoo populations in one vectorised call and store F (and G) on them."""
        sizes = [len(p) for p in pops]
        if sum(sizes) == 0:
            return
        X = np.vstack([p.get("X") for p in pops if len(p)])
        t0 = time.perf_counter()
        out = self.problem.evaluate_population(X)
        self.seconds += time.perf_counter() - t0
        self.used += X.shape[0]
        if self.archive is not None:
            self.archive.add(X, out["raw_F"], out["feasible"])
        if self.bar is not None:
            self.bar.update(X.shape[0])
        at = 0
        for p, k in zip(pops, sizes, strict=True):
            if not k:
                continue
            sl = slice(at, at + k)
            at += k
            G = out["G"][sl] if "G" in out else np.zeros((k, 0))
            p.set("F", out["F"][sl], "G", G, "raw_F", out["raw_F"][sl], "raw_G", out["raw_G"][sl],
                  "raw_feasible", out["feasible"][sl])
            for ind in p:
                ind.evaluated.update(("F", "G", "H"))
                ind._CV = None  # pymoo caches CV; recompute from the G just set

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _truncate(pop: Any, n: int) -> Any:
    return pop if pop is None or len(pop) <= n else pop[:n]


def _has_feasible(pop: Any) -> bool:
    return bool(np.any(pop.get("raw_feasible")))


def plan_path(maps: MapSet, *, start: NDArray[np.floating], goal: NDArray[np.floating],
              settings: Settings = DEFAULT, algorithm: str | None = None, standard: bool = False,
              progress: bool = False, callback: Callable[[dict[str, Any]], None] | None = None,
              n_control: int | None = None) -> PlanResult:
    """Plan a Pareto set of 3-D paths between two local points.

    Parameters
    ----------
    maps
        Objective and constraint maps of the box.
    start, goal
        Local (x, y, z) metres, z above ground.
    settings
        Population, evaluation budget, operators, niching, ANCP, random seed, ... (`Settings`).
    algorithm
        ``"nsga3"``, ``"rvea"`` or ``"smsemoa"`` (default ``settings.algorithm``).
    standard
        The paper's baseline: no seeds, straight-line initial paths, the same n_p.
    progress
        Show a tqdm bar on stderr.
    callback
        Called after every generation with that generation's history entry.
    n_control
        A fixed n_p instead of ANCP's (the paper's Fig. 8 experiment); the seeds are fitted with it.

    Returns
    -------
    PlanResult

    Raises
    ------
    InputError
        Unknown algorithm, a budget below one evaluation, a population below two, points outside the box.
    PlanningError
        Start and goal cut off from each other (no seed path).

    Examples
    --------
    A small run (8 paths, 40 evaluations; the paper's is 100 and 5000) on the maps of a two-building block
    (`missionplanner.samples.block_osm`), between ground points near two corners of the
    box, 283 m apart:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> from missionplanner.settings import DEFAULT
    >>> settings = DEFAULT.replace(population=8, evaluations=40)
    >>> result = plan_path(maps, start=np.array([10.0, 10, 0]), goal=np.array([210.0, 210, 0]), settings=settings)
    >>> result.algorithm, result.evaluations, result.F.shape[1], bool(result.feasible.all())
    ('nsga3', 40, 4, True)
    >>> result.niching["niches"], result.niching["still_niched"]   # one niche per seed, merged once all feasible
    (4, False)
    >>> bool((result.summary["length_m"] > 283).all()), result.control.shape[1] == result.n_control
    (True, True)
    >>> tmp.cleanup()
    """
    from pymoo.core.population import Population

    from missionplanner.evaluation import PathEvaluator, path_summary

    name = (algorithm or settings.algorithm).lower().replace("-", "").replace("_", "")
    if name not in ALGORITHMS:
        raise InputError(f"unknown algorithm {algorithm!r}: choose one of {', '.join(ALGORITHMS)}")
    budget_total = int(settings.evaluations)
    if budget_total < 1:
        raise InputError(f"the evaluation budget must be at least 1, got {settings.evaluations}")
    if int(settings.population) < 2:
        raise InputError(f"the population must hold at least 2 paths, got {settings.population}")
    start = np.asarray(start, dtype=np.float64).reshape(3)
    goal = np.asarray(goal, dtype=np.float64).reshape(3)
    if np.linalg.norm(start - goal) < 1e-6:
        raise InputError(f"start and goal are the same point {start.tolist()}")
    extent = np.array(maps.spec.extent)
    for what, p in (("start", start), ("goal", goal)):
        if (p < -1e-9).any() or (p > extent + 1e-9).any():
            raise InputError(f"{what} {np.round(p, 1).tolist()} m lies outside the box "
                             f"[0, {extent[0]:g}] x [0, {extent[1]:g}] x [0, {extent[2]:g}] m")
    rng = np.random.default_rng(settings.random_seed)
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    # --- seeds (IV-A) -----------------------------------------------------------------------------
    t0 = time.perf_counter()
    grid = dijkstra_grid(maps, objectives=[o for o in OBJECTIVES if o != "energy"], settings=settings)
    timings["grid"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    seeds = seed_paths(maps, start=start, goal=goal, objectives=OBJECTIVES, grid=grid, settings=settings)
    timings["seeds"] = time.perf_counter() - t0
    del grid

    # --- ANCP (IV-B) -------------------------------------------------------------------------------
    t0 = time.perf_counter()
    zmin = float(maps.min_flight_height)
    n_min = min_control_points(start=start, goal=goal, min_height=zmin)
    if n_control is None:
        ancp = adaptive_control_points(
            seeds, min_n_control=n_min, settings=settings, min_height=zmin,
            layout_for=lambda n: control_layout(start=start, goal=goal, n_control=n, size=extent,
                                                min_height=zmin, settings=settings))
    else:
        if int(n_control) < n_min:
            raise InputError(f"n_control={n_control} leaves no free control point (need at least {n_min})")
        lay = control_layout(start=start, goal=goal, n_control=int(n_control), size=extent,
                             min_height=zmin, settings=settings)
        for s in seeds:
            fit = fit_curve(s.smoothed, lay, min_height=zmin)
            s.control = fit.control
            s.chamfer = ancp_error(s, fit, lay.weights, settings=settings)
        ancp = AncpResult(n_control=int(n_control), per_seed={}, reached=True)
    n_p = ancp.n_control
    evaluator = PathEvaluator(maps, start=start, goal=goal, n_control=n_p, settings=settings)
    problem = PathProblem(evaluator, soft_constraints=settings.soft_constraints)
    # ANCP (or the fixed-n_control branch above) has fitted every seed, so none is None here
    seed_X = evaluator.decision_vector(np.stack([cast(NDArray[np.float64], s.control) for s in seeds]))
    timings["ancp"] = time.perf_counter() - t0

    # --- initial populations ---------------------------------------------------------------------
    t_evo = time.perf_counter()
    pop_size = min(int(settings.population), budget_total)
    # one Dijkstra cell by default: copies stay in the seed's corridor (a 2 %-of-the-box spread made
    # every copy of a seed that grazes a building collide more, so its niche never got feasible)
    sigma = settings.seed_mutation_sigma * np.tile(np.asarray(settings.dijkstra_resolution, dtype=float),
                                                   evaluator.free.size)
    xl, xu = evaluator.xl, evaluator.xu
    template = evaluator.control_points(np.zeros((1, evaluator.n_var)))[0]
    archive = ParetoArchive() if settings.pareto_archive else None
    budget = _Budget(problem, budget_total, progress, archive)
    history: list[dict[str, Any]] = []
    niche_info: dict[str, Any] = {"enabled": False, "generations": 0, "merged_at": None,
                                  "still_niched": False, "niches": 0, "forced": False}
    n_gen_est = max(1, math.ceil(budget_total / pop_size))

    def record(pops: Sequence[Any], niched: bool) -> None:
        F = np.vstack([p.get("raw_F") for p in pops])
        feas = np.concatenate([p.get("raw_feasible") for p in pops]).astype(bool)
        entry = {"generation": len(history), "evaluations": budget.used, "niched": niched,
                 "F": F, "feasible": feas, "n_feasible": int(feas.sum())}
        history.append(entry)
        if callback is not None:
            callback(entry)

    def setup(alg: Any, seed_offset: int) -> Any:
        alg.setup(problem, termination=("n_gen", n_gen_est + 1), seed=int(settings.random_seed) + seed_offset,
                  verbose=False)
        return alg

    line = straight_line(template, evaluator.free)
    # the hybrid's initial paths: one per seed, plus (as the authors' code does) the straight line
    initial_X = np.vstack([seed_X, line]) if settings.hybrid_straight_line else seed_X
    use_niches = (not standard) and settings.niching and pop_size // len(initial_X) >= 2
    if standard:
        X0 = np.vstack([line, perturbed_copies(line, pop_size - 1, xl=xl, xu=xu, sigma=sigma, rng=rng,
                                               min_z=zmin)])
        main = setup(make_algorithm(name, pop_size=pop_size, n_var=evaluator.n_var, settings=settings,
                                    sampling=X0), 0)
        niches: list[Any] = []
    else:
        sizes = [len(a) for a in np.array_split(np.arange(pop_size), len(initial_X))]
        blocks = []
        for x, k in zip(initial_X, sizes, strict=True):
            if k:
                blocks.append(np.vstack([x, perturbed_copies(x, k - 1, xl=xl, xu=xu, sigma=sigma, rng=rng,
                                                             min_z=zmin)]))
        if use_niches:
            niches = [setup(make_algorithm(name, pop_size=len(b), n_var=evaluator.n_var, settings=settings,
                                           sampling=b), i + 1) for i, b in enumerate(blocks)]
            main = None
            niche_info.update(enabled=True, niches=len(niches))
        else:
            niches = []
            main = setup(make_algorithm(name, pop_size=pop_size, n_var=evaluator.n_var, settings=settings,
                                        sampling=np.vstack(blocks)), 0)

    seed_F = np.full((len(seeds), len(OBJECTIVES)), np.nan)
    seed_G = np.full((len(seeds), len(CONSTRAINTS)), np.nan)
    try:
        # --- niches (IV-C) ---------------------------------------------------------------------------
        if niches:
            pops = [_truncate(a.ask(), max(budget.left, 0)) for a in niches]
            budget.evaluate(pops)
            for a, p in zip(niches, pops, strict=True):
                a.tell(infills=p)
            for i, p in enumerate(pops[:len(seeds)]):  # the first member of each seed's niche is the seed
                seed_F[i], seed_G[i] = p[0].get("raw_F"), p[0].get("raw_G")
            record([a.pop for a in niches], True)
            stalled = 0  # generations in a row with exactly one niche still infeasible
            while not all(_has_feasible(a.pop) for a in niches) and budget.left > 0:
                offs = []
                left = budget.left
                for a in niches:
                    off = a.ask()
                    off = _truncate(off, left) if off is not None else Population.empty()
                    left -= len(off)
                    offs.append(off)
                if sum(len(o) for o in offs) == 0:
                    break
                budget.evaluate(offs)
                for a, o in zip(niches, offs, strict=True):
                    if len(o):
                        a.tell(infills=o)
                niche_info["generations"] += 1
                record([a.pop for a in niches], True)
                stalled = stalled + 1 if sum(not _has_feasible(a.pop) for a in niches) == 1 else 0
                if 0 < settings.niche_stall_generations <= stalled:
                    niche_info["forced"] = True  # one niche that does not get feasible holds up all others
                    break
            if all(_has_feasible(a.pop) for a in niches) or niche_info.get("forced"):
                merged = Population.merge(*[a.pop for a in niches])
                niche_info["merged_at"] = budget.used
                main = setup(make_algorithm(name, pop_size=pop_size, n_var=evaluator.n_var,
                                            settings=settings, sampling=merged), 0)
                p0 = main.ask()
                todo = [i for i in range(len(p0)) if "F" not in p0[i].evaluated]
                if todo:
                    budget.evaluate([p0[todo]])
                main.tell(infills=p0)
            else:
                niche_info["still_niched"] = True
        else:
            assert main is not None
            p0 = _truncate(main.ask(), budget.left)
            budget.evaluate([p0])
            main.tell(infills=p0)
            record([main.pop], False)

        # --- one population -----------------------------------------------------------------------
        if main is not None:
            while budget.left > 0:
                off = main.ask()
                if off is None or len(off) == 0:
                    break
                off = _truncate(off, budget.left)
                budget.evaluate([off])
                main.tell(infills=off)
                record([main.pop], False)
    finally:
        budget.close()
    missing = np.isnan(seed_F).any(axis=1)
    if missing.any():
        # standard runs use the seeds only for n_p, and a population without niches may have lost a
        # seed to pymoo's duplicate elimination or the budget: evaluate those once for reference
        # (not counted, like the final re-evaluation below)
        sf, sg = evaluator.evaluate(seed_X[missing])
        evaluator.n_evaluations -= int(missing.sum())
        seed_F[missing], seed_G[missing] = sf, sg
    timings["evolution"] = time.perf_counter() - t_evo
    timings["evaluation"] = budget.seconds

    # --- Pareto set --------------------------------------------------------------------------------
    if archive is not None and len(archive):
        X = archive.X  # already the non-dominated feasible set of every evaluation
    else:
        final = main.pop if main is not None else Population.merge(*[a.pop for a in niches])
        X = final.get("X")
        idx = _pareto_indices(final.get("raw_F"), final.get("F"), final.get("raw_feasible").astype(bool))
        X = X[idx]
    # Report each path's own values: the evaluator samples a population with one K (set by its
    # longest path), so values from inside a population depend slightly on the other members.
    # Each Pareto path is re-evaluated alone (not counted in the budget) and the set is filtered
    # again on those values, so F, G, the flags and the points all describe the same sampling.
    t0 = time.perf_counter()
    own = [evaluator.evaluate(X[i:i + 1]) for i in range(len(X))]
    evaluator.n_evaluations -= len(X)
    F = np.vstack([f for f, _ in own])
    G = np.vstack([g for _, g in own])
    feas = is_feasible(G)
    keep = _pareto_indices(F, evaluator.penalised(F, G) if settings.soft_constraints else F, feas)
    X, F, G, feas = X[keep], F[keep], G[keep], feas[keep]
    order = np.lexsort(F.T[::-1])  # deterministic order: by risk, then radio, ...
    X, F, G, feas = X[order], F[order], G[order], feas[order]
    control = evaluator.control_points(X)
    # one K for the set (its longest path at the evaluator's spacing): points exactly on the curves
    points = evaluator.sample(X)
    timings["final_evaluation"] = time.perf_counter() - t0
    lat, lon, alt = maps.frame.to_geodetic(points[..., 0], points[..., 1], points[..., 2])
    geodetic = np.stack([lat, lon, alt], axis=-1)
    summary = path_summary(points, settings=settings)
    timings["total"] = time.perf_counter() - t_all
    return PlanResult(
        start=start, goal=goal, algorithm=name, standard=bool(standard), control=control, points=points,
        geodetic=geodetic, F=F, G=G, feasible=feas, summary=summary, n_control=n_p,
        weights=evaluator.weights.copy(), seeds=seeds, seed_F=seed_F, seed_G=seed_G, ancp=ancp,
        evaluations=budget.used, timings=timings, settings=settings,
        random_seed=int(settings.random_seed), niching=niche_info, history=history, frame=maps.frame)


def _pareto_indices(raw_F: NDArray[np.float64], opt_F: NDArray[np.float64],
                    feasible: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Non-dominated feasible members by raw objectives; with none feasible, non-dominated by the
    values the algorithm ranked (penalised under eq. 8). Exact duplicates are kept once."""
    from missionplanner.metrics import non_dominated

    pool = np.flatnonzero(feasible) if feasible.any() else np.arange(len(raw_F))
    F = raw_F[pool] if feasible.any() else opt_F[pool]
    nd = pool[non_dominated(F)]
    _, first = np.unique(np.round(raw_F[nd], 9), axis=0, return_index=True)
    return np.sort(nd[first])


def plot_plan(result: PlanResult, maps: MapSet, path: Any, *, selected: int | None = None,
              title: str | None = None) -> Any:
    """Picture of a run: the Pareto front as parallel coordinates in the objectives' units (seeds and
    selection drawn on top), the paths over buildings, streets and water with latitude/longitude (top
    view), the altitude profiles over the share of the horizontal distance flown, and the selection's
    figures. Written to a temporary name, then renamed.

    Returns
    -------
    pathlib.Path
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as mpatches
    import matplotlib.patheffects as pe
    import matplotlib.pyplot as plt
    from matplotlib.colors import LinearSegmentedColormap, Normalize

    from missionplanner.maps import STREET_RGB, WATER_RGB, add_geodetic_axes, underlay, underlay_image
    from missionplanner.objectives.registry import OBJECTIVE_TERMS

    out = Path(path)
    units = {t.name: t.unit for t in OBJECTIVE_TERMS}
    seed_colors = {"risk": "tab:purple", "radio": "tab:green", "energy": "tab:orange", "noise": "tab:brown"}
    halo = [pe.Stroke(linewidth=3.2, foreground="white"), pe.Normal()]
    M = len(result)
    sel = selected if selected is not None and 0 <= selected < M else None
    # hundreds of Pareto lines: the fainter the more there are, so seeds and selection stay readable
    alpha = float(np.clip(12.0 / max(M, 1), 0.05, 0.4))
    ex, ey, _top = maps.spec.extent

    # the top view fills the right column; its width follows the box's aspect ratio
    right = float(np.clip(1.5 * ex / ey, 0.6, 1.3))
    fig = plt.figure(figsize=(8.5 + 8.5 * right, 10), layout="constrained")
    gs = fig.add_gridspec(3, 2, width_ratios=[1.0, right], height_ratios=[1.0, 0.8, 0.3])
    ax_pc = fig.add_subplot(gs[0, 0])
    ax_prof = fig.add_subplot(gs[1, 0])
    ax_txt = fig.add_subplot(gs[2, 0])
    ax_top = fig.add_subplot(gs[:, 1])
    if title:
        fig.suptitle(title, fontsize=13)

    # --- parallel coordinates over the Pareto set (+ seeds), min-max per objective ---------------------
    allF = np.vstack([result.F, result.seed_F]) if not result.standard else result.F
    allF = allF[np.all(np.isfinite(allF), axis=1)]
    lo, hi = (allF.min(axis=0), allF.max(axis=0)) if len(allF) else (np.zeros(4), np.ones(4))
    span = np.where(hi > lo, hi - lo, 1.0)
    xs = np.arange(len(OBJECTIVES))
    for i in range(M):
        ax_pc.plot(xs, (result.F[i] - lo) / span, color="tab:blue" if result.feasible[i] else "tab:orange",
                   alpha=alpha, lw=0.8, zorder=1)
    if not result.standard:
        for s, f in zip(result.seeds, result.seed_F, strict=False):
            if np.all(np.isfinite(f)):
                ax_pc.plot(xs, (f - lo) / span, color=seed_colors.get(s.objective, "k"), ls="--", lw=1.8,
                           zorder=5, path_effects=halo, label=f"seed: best {s.objective}")
    if sel is not None:
        ax_pc.plot(xs, (result.F[sel] - lo) / span, color="crimson", lw=3, zorder=6, path_effects=halo,
                   label=f"selected #{sel}")
    ax_pc.plot([], [], color="tab:blue", lw=0.8, label=f"Pareto paths ({int(result.feasible.sum())} feasible)")
    if not result.feasible.all():
        ax_pc.plot([], [], color="tab:orange", lw=0.8, label="infeasible")
    ax_pc.set_xticks(xs, [f"{n} ({units.get(n, '')})\n{lo[i]:.4g} … {hi[i]:.4g}" for i, n in enumerate(OBJECTIVES)],
                     fontsize=8)
    ax_pc.set_xlim(-0.1, len(OBJECTIVES) - 0.9)
    ax_pc.set_ylabel("objective, 0 = best shown, 1 = worst")
    ax_pc.set_title(f"Pareto set: {M} paths ({int(result.feasible.sum())} feasible); axis ranges below")
    ax_pc.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=8, frameon=False)

    # --- top view: buildings (grey by height), streets, water; paths; lat/lon on the opposite axes -----
    masks = underlay(maps.metadata)
    height = maps.height.data[:, :] if maps.height.data.ndim == 2 else maps.height.data[:, :, 0]
    hmax = max(float(height.max()), 1.0)
    ax_top.imshow(underlay_image(masks, height, vmax=hmax), origin="lower", extent=(0, ex, 0, ey),
                  interpolation="nearest")
    greys = LinearSegmentedColormap.from_list("roofs", [(0.82,) * 3, (0.20,) * 3])
    fig.colorbar(plt.cm.ScalarMappable(norm=Normalize(0, hmax), cmap=greys), ax=ax_top, shrink=0.6,
                 location="bottom", aspect=40, label="building height (m)")
    for i in range(M):
        ax_top.plot(result.points[i, :, 0], result.points[i, :, 1], color="tab:blue", alpha=alpha, lw=0.8)
    for s in result.seeds:
        ax_top.plot(s.nodes[:, 0], s.nodes[:, 1], ls="--", lw=1.6, color=seed_colors.get(s.objective, "k"),
                    path_effects=halo, label=f"seed: best {s.objective}")
    if sel is not None:
        p = result.points[sel]
        ax_top.plot(p[:, 0], p[:, 1], color="crimson", lw=2.5, path_effects=halo, label=f"selected #{sel}")
    ax_top.plot(*result.start[:2], "^", color="tab:green", mec="k", ms=11, label="start")
    ax_top.plot(*result.goal[:2], "v", color="tab:red", mec="k", ms=11, label="goal")
    handles, _ = ax_top.get_legend_handles_labels()
    if "streets" in masks:
        handles.append(mpatches.Patch(color=STREET_RGB, label="streets (motor traffic)"))
    if "water" in masks and masks["water"].any():
        handles.append(mpatches.Patch(color=WATER_RGB, label="water"))
    ax_top.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.85)
    ax_top.set_xlim(0, ex)
    ax_top.set_ylim(0, ey)
    ax_top.set_aspect("equal")
    ax_top.set_xlabel("x east of the box's south-west corner (m)")
    ax_top.set_ylabel("y north (m)")
    if maps.frame is not None:
        add_geodetic_axes(ax_top, maps.frame)
    ax_top.set_title("top view (© OpenStreetMap contributors)", fontsize=10)

    # --- altitude profiles over the share of each path's horizontal length ----------------------------
    # In metres every path would land at its own distance, and the vertical landings of hundreds of
    # paths drew a barcode; as a share of its own length each path takes off at 0 and lands at 1.
    def share(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))])
        return d / (d[-1] if d[-1] > 0 else 1.0), float(d[-1])

    for i in range(M):
        if i != sel:
            u, _ = share(result.points[i])
            ax_prof.plot(u, result.points[i, :, 2], color="tab:blue", alpha=alpha, lw=0.8)
    ax_prof.axhline(maps.min_flight_height, color="k", ls=":", lw=1, label="min flight height")
    if sel is not None:
        p = result.points[sel]
        u, length = share(p)
        ax_prof.fill_between(u, 0, maps.height.sample(p[:, :2]), color="0.55", step="mid",
                             label="buildings under the selection")
        ax_prof.plot(u, p[:, 2], color="crimson", lw=2.5, label=f"selected #{sel}")
        if length > 0:
            top_axis = ax_prof.secondary_xaxis("top", functions=(lambda f: np.multiply(f, length),
                                                                 lambda m: np.divide(m, length)))
            top_axis.set_xlabel("horizontal distance along the selection (m)", fontsize=8)
    ax_prof.plot([], [], color="tab:blue", lw=0.8, label="other Pareto paths")
    ax_prof.set_xlim(0, 1)
    ax_prof.set_ylim(bottom=0)
    ax_prof.set_xlabel("share of the path's horizontal length (0 = start, 1 = goal)")
    ax_prof.set_ylabel("height above ground (m)")
    ax_prof.legend(loc="upper right", fontsize=8, framealpha=0.85)

    # --- the run and the selection, in two columns ------------------------------------------------------
    ax_txt.axis("off")
    t = result.timings
    run = [f"algorithm {result.algorithm} ({'standard' if result.standard else 'hybrid'})",
           f"n_p = {result.n_control} control points",
           f"{result.evaluations} evaluations, {t.get('total', 0.0):.1f} s",
           f"niching: {result.niching.get('generations', 0)} niche generations"
           + (", still niched" if result.niching.get("still_niched") else ""),
           f"seeds {t.get('grid', 0) + t.get('seeds', 0):.1f} s, ANCP {t.get('ancp', 0):.1f} s, "
           f"evolution {t.get('evolution', 0):.1f} s"]
    chosen: list[str] = []
    if sel is not None:
        f, sm = result.F[sel], result.summary
        chosen = [f"selected #{sel} ({'feasible' if result.feasible[sel] else 'INFEASIBLE'})",
                  f"risk   {f[0]:.4g} {units.get('risk', '')}", f"radio  {f[1]:.4g} {units.get('radio', '')}",
                  f"energy {f[2]:.4g} J = {sm['energy_wh'][sel]:.2f} Wh", f"noise  {f[3]:.4g} {units.get('noise', '')}",
                  f"{sm['length_m'][sel]:.0f} m long, climb {sm['climb_m'][sel]:.0f} m, "
                  f"≈ {sm['flight_time_s'][sel] / 60:.1f} min"]
        if not result.feasible[sel]:
            chosen.append("violations G = " + ", ".join(f"{v:.3g}" for v in result.G[sel]))
    ax_txt.text(0.0, 1.0, "\n".join(run), va="top", family="monospace", fontsize=9, transform=ax_txt.transAxes)
    ax_txt.text(0.52, 1.0, "\n".join(chosen), va="top", family="monospace", fontsize=9,
                transform=ax_txt.transAxes)
    return save_figure(fig, out)
