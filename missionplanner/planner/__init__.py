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

import time
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from missionplanner.archive import ParetoArchive
from missionplanner.errors import InputError
from missionplanner.fileio import save_figure
from missionplanner.grids import MapSet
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
    "plot_plan",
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
    t0 = time.perf_counter()
    grid = dijkstra_grid(maps, objectives=[o for o in OBJECTIVES if o != "energy"], settings=settings)
    timings["grid"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    seeds = seed_paths(maps, start=start, goal=goal, objectives=OBJECTIVES, grid=grid, settings=settings)
    timings["seeds"] = time.perf_counter() - t0
    del grid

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
