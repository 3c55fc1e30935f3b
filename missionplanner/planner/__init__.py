"""The hybrid many-objective planner (paper IV): Dijkstra seeds → ANCP → niched MOEA → Pareto set.

`plan_path` runs the whole pipeline on a `MapSet` between local start and goal points:

1. one grid Dijkstra seed per objective (`missionplanner.seeding`), smoothed and fitted with NURBS
   (`missionplanner.fit`, the number of control points by `missionplanner.ancp`);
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

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from missionplanner.ancp import AncpResult, adaptive_control_points
from missionplanner.archive import ParetoArchive
from missionplanner.errors import InputError
from missionplanner.fit import ancp_error, control_layout, fit_curve, min_control_points
from missionplanner.grids import MapSet, memmap_mode
from missionplanner.objectives import OBJECTIVES
from missionplanner.planner.algorithms import (
    ALGORITHMS,
    algorithm_key,
    grid_gaussian_mutation,
    make_algorithm,
    reference_directions,
)
from missionplanner.planner.algorithms import _reference_directions as _reference_directions
from missionplanner.planner.budget import EvaluationBudget
from missionplanner.planner.niching import Evolution, evolve, perturbed_copies, straight_line
from missionplanner.planner.niching import _has_feasible as _has_feasible
from missionplanner.planner.niching import _truncate as _truncate
from missionplanner.planner.result import PlanResult, _pareto_indices, fill_seed_values, pareto_set
from missionplanner.planner.result import _jsonable as _jsonable
from missionplanner.problem import PathProblem
from missionplanner.seeding import Seed, dijkstra_grid, seed_paths
from missionplanner.settings import DEFAULT, Settings

# Private names (_has_feasible, ...) are imported "as" themselves: code written against the one-file
# planner reaches them here still.
__all__ = [
    "ALGORITHMS",
    "AncpResult",
    "EvaluationBudget",
    "Evolution",
    "PlanResult",
    "Seed",
    "evolve",
    "grid_gaussian_mutation",
    "make_algorithm",
    "perturbed_copies",
    "plan",
    "plan_path",
    "reference_directions",
    "straight_line",
]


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
        Show a progress bar on stderr.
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
    from missionplanner.evaluation import PathEvaluator, path_summary

    name = algorithm_key(algorithm or settings.algorithm)
    budget_total = int(settings.evaluations)
    if budget_total < 1:
        raise InputError(f"the evaluation budget must be at least 1, got {settings.evaluations}")
    if int(settings.population) < 2:
        raise InputError(f"the population must hold at least 2 paths, got {settings.population}")
    start, goal = _check_endpoints(maps, start, goal)
    rng = np.random.default_rng(settings.random_seed)
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    # --- seeds (IV-A) -----------------------------------------------------------------------------
    stack_build = _early_stack_build(maps)
    try:
        t0 = time.perf_counter()
        grid = dijkstra_grid(maps, objectives=[o for o in OBJECTIVES if o != "energy"], settings=settings)
        timings["grid"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        seeds = seed_paths(maps, start=start, goal=goal, objectives=OBJECTIVES, grid=grid, settings=settings)
        timings["seeds"] = time.perf_counter() - t0
        del grid
    finally:
        # also when the seeds fail: a process must not exit while the build is in compiled code
        if stack_build is not None:
            stack_build.join()

    # --- ANCP (IV-B) -------------------------------------------------------------------------------
    t0 = time.perf_counter()
    ancp = _control_points(maps, seeds, start=start, goal=goal, settings=settings, n_control=n_control)
    n_p = ancp.n_control
    evaluator = PathEvaluator(maps, start=start, goal=goal, n_control=n_p, settings=settings)
    problem = PathProblem(evaluator, soft_constraints=settings.soft_constraints)
    # ANCP (or the fixed-n_control branch) has fitted every seed, so none is None here
    seed_X = evaluator.decision_vector(np.stack([cast(NDArray[np.float64], s.control) for s in seeds]))
    timings["ancp"] = time.perf_counter() - t0

    # --- evolution: niches (IV-C), then one population -------------------------------------------------
    t_evo = time.perf_counter()
    archive = ParetoArchive() if settings.pareto_archive else None
    # the clock looked up here: a benchmark that swaps this module's `time` times the evaluation too
    budget = EvaluationBudget(problem, budget_total, progress, archive, clock=time.perf_counter)
    try:
        evo = evolve(problem, evaluator, seed_X=seed_X, name=name, settings=settings, budget=budget, rng=rng,
                     min_z=float(maps.min_flight_height), standard=standard, callback=callback)
    finally:
        budget.close()
    fill_seed_values(evaluator, seed_X, evo.seed_F, evo.seed_G)
    timings["evolution"] = time.perf_counter() - t_evo
    timings["evaluation"] = budget.seconds

    # --- Pareto set --------------------------------------------------------------------------------
    if archive is not None and len(archive):
        X = archive.X  # already the non-dominated feasible set of every evaluation
    else:
        final = evo.final_population()
        X = final.get("X")[_pareto_indices(final.get("raw_F"), final.get("F"),
                                            final.get("raw_feasible").astype(bool))]
    t0 = time.perf_counter()
    X, F, G, feas = pareto_set(evaluator, X, soft_constraints=settings.soft_constraints)
    control = evaluator.control_points(X)
    # one K for the set (its longest path at the evaluator's spacing): points exactly on the curves
    points = evaluator.sample(X)
    timings["final_evaluation"] = time.perf_counter() - t0
    lat, lon, alt = maps.frame.to_geodetic(points[..., 0], points[..., 1], points[..., 2])
    summary = path_summary(points, settings=settings)
    timings["total"] = time.perf_counter() - t_all
    return PlanResult(
        start=start, goal=goal, algorithm=name, standard=bool(standard), control=control, points=points,
        geodetic=np.stack([lat, lon, alt], axis=-1), F=F, G=G, feasible=feas, summary=summary, n_control=n_p,
        weights=evaluator.weights.copy(), seeds=seeds, seed_F=evo.seed_F, seed_G=evo.seed_G, ancp=ancp,
        evaluations=budget.used, timings=timings, settings=settings,
        random_seed=int(settings.random_seed), niching=evo.niching, history=evo.history, frame=maps.frame)


def plan(maps: MapSet, *, start: str | Sequence[float], goal: str | Sequence[float],
         settings: Settings = DEFAULT, algorithm: str | None = None, standard: bool = False,
         progress: bool = False, callback: Callable[[dict[str, Any]], None] | None = None) -> PlanResult:
    """Plan a Pareto set of 3-D paths between two geodetic points: the public entry point.

    The points are checked as the CLI checks ``--start`` and ``--goal`` (inside the box, not inside a
    building below its roof, apart), then `plan_path` runs the pipeline in the maps' local frame.

    Parameters
    ----------
    maps
        Objective and constraint maps of the box (`missionplanner.maps.load_or_build_maps`).
    start, goal
        ``"LAT,LON"`` or ``"LAT,LON,ALT"`` text, or a (lat, lon) or (lat, lon, alt) sequence: degrees,
        and metres above ground (0 by default; a roof's height to start or land on a roof).
    settings
        Population, evaluation budget, operators, niching, ANCP, random seed, ... (`Settings`).
    algorithm
        ``"nsga3"``, ``"rvea"`` or ``"smsemoa"`` (default ``settings.algorithm``).
    standard
        The paper's baseline: no seeds, straight-line initial paths, the same n_p.
    progress
        Show a progress bar on stderr.
    callback
        Called after every generation with that generation's history entry.

    Returns
    -------
    PlanResult
        The Pareto set; pick one path with `missionplanner.select`.

    Raises
    ------
    InputError
        A malformed or misplaced point, an unknown algorithm, a budget below one evaluation.
    PlanningError
        Start and goal cut off from each other.

    See Also
    --------
    plan_path : the same between local points (x, y, z metres), with a fixed n_p option.

    Examples
    --------
    40 evaluations (the paper's run has 5000) on the maps of a two-building block
    (`missionplanner.samples.block_osm`), across the block between two ground points given as
    text and as a tuple:

    >>> import tempfile
    >>> from missionplanner.samples import block_maps
    >>> from missionplanner.settings import DEFAULT
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> result = plan(maps, start="60.1701,24.9402", goal=(60.1719, 24.9438),
    ...               settings=DEFAULT.replace(population=8, evaluations=40))
    >>> result.evaluations, result.start.round().tolist(), result.goal.round().tolist()
    (40, [10.0, 10.0, 0.0], [210.0, 210.0, 0.0])
    >>> bool(result.feasible.all()), result.F.shape[1]
    (True, 4)
    >>> tmp.cleanup()
    """
    from missionplanner.scenario import resolve_endpoints

    ends = resolve_endpoints(maps, start=start, goal=goal)
    return plan_path(maps, start=ends.start, goal=ends.goal, settings=settings, algorithm=algorithm,
                     standard=standard, progress=progress, callback=callback)


def _check_endpoints(maps: MapSet, start: NDArray[np.floating], goal: NDArray[np.floating]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Start and goal as float (3,) arrays, distinct and inside the box."""
    start = np.asarray(start, dtype=np.float64).reshape(3)
    goal = np.asarray(goal, dtype=np.float64).reshape(3)
    if np.linalg.norm(start - goal) < 1e-6:
        raise InputError(f"start and goal are the same point {start.tolist()}")
    extent = np.array(maps.spec.extent)
    for what, p in (("start", start), ("goal", goal)):
        if (p < -1e-9).any() or (p > extent + 1e-9).any():
            raise InputError(f"{what} {np.round(p, 1).tolist()} m lies outside the box "
                             f"[0, {extent[0]:g}] x [0, {extent[1]:g}] x [0, {extent[2]:g}] m")
    return start, goal


# Evolution lattices from this many nodes up have their evaluator's map stack built beside the seeds
# (10 km: 187 M nodes, a 3 GB stack built in 3-4 s); smaller ones build it when the evaluator asks
_EARLY_STACK_NODES = 32_000_000


def _early_stack_build(maps: MapSet) -> threading.Thread | None:
    """On a large lattice whose maps are memory-mapped from the cache, a started thread that builds the
    evaluator's map stack (`missionplanner.evaluation.prepare_stacks`) while the seeds are searched:
    the risk seed leaves a core idle for most of its search. With the maps in memory it is not
    started: the 3 GB stack would then sit beside the maps, the Dijkstra grid and the searches, above
    the 6 GB of a 10 km run; from the cache the build drops the maps' pages as it copies them."""
    if int(np.prod(maps.spec.shape)) < _EARLY_STACK_NODES:
        return None
    # read-only mappings, as the cache gives them: only their pages are dropped as the stack is built
    if not all(memmap_mode(m.data) == "r" for m in maps.objectives.values()):
        return None
    from missionplanner.evaluation import prepare_stacks

    def build() -> None:
        try:
            prepare_stacks(maps)
        except Exception:  # noqa: BLE001 - the evaluator builds the stack itself and raises what it hits
            pass

    thread = threading.Thread(target=build, name="map-stack", daemon=True)
    thread.start()
    return thread


def _control_points(maps: MapSet, seeds: list[Seed], *, start: NDArray[np.float64], goal: NDArray[np.float64],
                    settings: Settings, n_control: int | None) -> AncpResult:
    """ANCP's n_p for the seeds (IV-B), or the fixed ``n_control`` with every seed fitted at it."""
    extent = np.array(maps.spec.extent)
    zmin = float(maps.min_flight_height)
    n_min = min_control_points(start=start, goal=goal, min_height=zmin)
    if n_control is None:
        return adaptive_control_points(
            seeds, min_n_control=n_min, settings=settings, min_height=zmin,
            layout_for=lambda n: control_layout(start=start, goal=goal, n_control=n, size=extent,
                                                min_height=zmin, settings=settings))
    if int(n_control) < n_min:
        raise InputError(f"n_control={n_control} leaves no free control point (need at least {n_min})")
    lay = control_layout(start=start, goal=goal, n_control=int(n_control), size=extent,
                         min_height=zmin, settings=settings)
    for s in seeds:
        fit = fit_curve(s.smoothed, lay, min_height=zmin)
        s.control = fit.control
        s.chamfer = ancp_error(s, fit, lay.weights, settings=settings)
    return AncpResult(n_control=int(n_control), per_seed={}, reached=True)


def __getattr__(name: str) -> Any:
    # plot_plan moved to missionplanner.plotting (issue 16); the old name still works for one release,
    # with a DeprecationWarning
    from missionplanner.plotting import moved_attribute

    return moved_attribute(__name__, name)
