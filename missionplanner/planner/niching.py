"""Initial populations and the niching loop (paper IV-C) up to the end of the evaluation budget.

The hybrid's initial paths are the Dijkstra seeds (and, with ``hybrid_straight_line``, the straight
line). Each gets a niche of population / paths members: itself and perturbed copies. All niches
evolve separately, every generation of all of them evaluated in one vectorised call, until every
niche holds a feasible path (or, with ``niche_stall_generations``, once a single niche has stayed
infeasible that long); then they are merged into one population that evolves to the end of the
budget. A standard run (V-B1) starts from the straight line and perturbed copies of it instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.objectives import CONSTRAINTS, OBJECTIVES
from missionplanner.planner.algorithms import make_algorithm
from missionplanner.planner.budget import EvaluationBudget
from missionplanner.settings import Settings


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
    fixed point after them (the locked points above start and goal, or start and goal).

    Examples
    --------
    The straight line between the fixed points around three free control points, and copies of it
    perturbed by 1 m and clipped to the bounds:

    >>> import numpy as np
    >>> template = np.array([[0.0, 0, 0], [0, 0, 50], [0, 0, 0], [0, 0, 0], [0, 0, 0], [40, 0, 50], [40, 0, 0]])
    >>> line = straight_line(template, np.array([2, 3, 4]))
    >>> line.reshape(-1, 3).tolist()
    [[10.0, 0.0, 50.0], [20.0, 0.0, 50.0], [30.0, 0.0, 50.0]]
    >>> copies = perturbed_copies(line, 2, xl=np.zeros(9), xu=np.full(9, 100.0), sigma=np.ones(9),
    ...                           rng=np.random.default_rng(0), min_z=50.0)
    >>> copies.shape, bool((copies[:, 2::3] >= 50).all())
    ((2, 9), True)
    """
    n = layout_template.shape[0]
    a = int(free.min()) - 1
    b = int(free.max()) + 1
    t = (np.asarray(free) - a) / (b - a)
    pts = layout_template[a][None, :] * (1 - t[:, None]) + layout_template[b][None, :] * t[:, None]
    assert 0 <= a < b < n
    return pts.reshape(-1)


def _truncate(pop: Any, n: int) -> Any:
    return pop if pop is None or len(pop) <= n else pop[:n]


def _has_feasible(pop: Any) -> bool:
    return bool(np.any(pop.get("raw_feasible")))


@dataclass
class Evolution:
    """What the evolution left.

    Parameters
    ----------
    main
        The merged (or standard) pymoo algorithm, None when the budget ran out still niched.
    niches
        The niches' algorithms (empty without niching).
    history
        One entry per generation: ``generation``, ``evaluations``, ``niched``, ``F``, ``feasible``,
        ``n_feasible``.
    niching
        ``enabled``, ``generations``, ``merged_at``, ``still_niched``, ``niches``, ``forced``.
    seed_F, seed_G
        The seeds' raw objectives and violations as their niches evaluated them (NaN where a seed
        was not evaluated: standard runs, or no niches).
    """

    main: Any
    niches: list[Any]
    seed_F: NDArray[np.float64]
    seed_G: NDArray[np.float64]
    history: list[dict[str, Any]] = field(default_factory=list)
    niching: dict[str, Any] = field(default_factory=dict)

    def final_population(self) -> Any:
        """The main population, or the niches' populations merged when the run ended niched."""
        from pymoo.core.population import Population

        return self.main.pop if self.main is not None else Population.merge(*[a.pop for a in self.niches])


def evolve(problem: Any, evaluator: Any, *, seed_X: NDArray[np.float64], name: str, settings: Settings,
           budget: EvaluationBudget, rng: np.random.Generator, min_z: float, standard: bool = False,
           callback: Callable[[dict[str, Any]], None] | None = None) -> Evolution:
    """Build the initial populations and evolve them until the budget is spent.

    Parameters
    ----------
    problem
        The `missionplanner.problem.PathProblem` the algorithms are set up on.
    evaluator
        Its `missionplanner.evaluation.PathEvaluator` (bounds, free points, layout).
    seed_X
        ``(n_seeds, n_var)`` decision vectors of the seeds.
    name
        An `ALGORITHMS` key.
    settings
        Population, niching, seed perturbation, random seed.
    budget
        Counts every evaluation; the loop stops when it is spent.
    rng
        Draws the perturbed copies.
    min_z
        The minimum flight height: perturbed copies keep their free points' z above it.
    standard
        The paper's baseline: straight-line initial paths, no niches.
    callback
        Called with every generation's history entry.

    Returns
    -------
    Evolution
    """
    pop_size = min(int(settings.population), budget.total)
    # one Dijkstra cell by default: copies stay in the seed's corridor (a 2 %-of-the-box spread made
    # every copy of a seed that grazes a building collide more, so its niche never got feasible)
    sigma = settings.seed_mutation_sigma * np.tile(np.asarray(settings.dijkstra_resolution, dtype=float),
                                                   evaluator.free.size)
    xl, xu = evaluator.xl, evaluator.xu
    template = evaluator.control_points(np.zeros((1, evaluator.n_var)))[0]
    evo = Evolution(main=None, niches=[], seed_F=np.full((len(seed_X), len(OBJECTIVES)), np.nan),
                    seed_G=np.full((len(seed_X), len(CONSTRAINTS)), np.nan),
                    niching={"enabled": False, "generations": 0, "merged_at": None, "still_niched": False,
                             "niches": 0, "forced": False})
    n_gen_est = max(1, math.ceil(budget.total / pop_size))

    def record(pops: Sequence[Any], niched: bool) -> None:
        F = np.vstack([p.get("raw_F") for p in pops])
        feas = np.concatenate([p.get("raw_feasible") for p in pops]).astype(bool)
        entry = {"generation": len(evo.history), "evaluations": budget.used, "niched": niched,
                 "F": F, "feasible": feas, "n_feasible": int(feas.sum())}
        evo.history.append(entry)
        if callback is not None:
            callback(entry)

    def setup(sampling: Any, size: int, seed_offset: int) -> Any:
        alg = make_algorithm(name, pop_size=size, n_var=evaluator.n_var, settings=settings, sampling=sampling)
        alg.setup(problem, termination=("n_gen", n_gen_est + 1), seed=int(settings.random_seed) + seed_offset,
                  verbose=False)
        return alg

    line = straight_line(template, evaluator.free)
    # the hybrid's initial paths: one per seed, plus (as the authors' code does) the straight line
    initial_X = np.vstack([seed_X, line]) if settings.hybrid_straight_line else seed_X
    use_niches = (not standard) and settings.niching and pop_size // len(initial_X) >= 2
    if standard:
        X0 = np.vstack([line, perturbed_copies(line, pop_size - 1, xl=xl, xu=xu, sigma=sigma, rng=rng,
                                               min_z=min_z)])
        evo.main = setup(X0, pop_size, 0)
    else:
        sizes = [len(a) for a in np.array_split(np.arange(pop_size), len(initial_X))]
        blocks = [np.vstack([x, perturbed_copies(x, k - 1, xl=xl, xu=xu, sigma=sigma, rng=rng, min_z=min_z)])
                  for x, k in zip(initial_X, sizes, strict=True) if k]
        if use_niches:
            evo.niches = [setup(b, len(b), i + 1) for i, b in enumerate(blocks)]
            evo.niching.update(enabled=True, niches=len(evo.niches))
        else:
            evo.main = setup(np.vstack(blocks), pop_size, 0)

    if evo.niches:
        _run_niches(evo, budget, record, lambda merged: setup(merged, pop_size, 0), settings)
    else:
        assert evo.main is not None
        p0 = _truncate(evo.main.ask(), budget.left)
        budget.evaluate([p0])
        evo.main.tell(infills=p0)
        record([evo.main.pop], False)

    # --- one population ----------------------------------------------------------------------------
    main = evo.main
    if main is not None:
        while budget.left > 0:
            off = main.ask()
            if off is None or len(off) == 0:
                break
            off = _truncate(off, budget.left)
            budget.evaluate([off])
            main.tell(infills=off)
            record([main.pop], False)
    return evo


def _run_niches(evo: Evolution, budget: EvaluationBudget, record: Callable[[Sequence[Any], bool], None],
                merge_setup: Callable[[Any], Any], settings: Settings) -> None:
    """The niches' first evaluation and their generations until the merge rule holds (or the budget
    is spent); then the merged population, set up by ``merge_setup``, becomes ``evo.main``."""
    from pymoo.core.population import Population

    niches = evo.niches
    pops = [_truncate(a.ask(), max(budget.left, 0)) for a in niches]
    budget.evaluate(pops)
    for a, p in zip(niches, pops, strict=True):
        a.tell(infills=p)
    for i, p in enumerate(pops[:len(evo.seed_F)]):  # the first member of each seed's niche is the seed
        evo.seed_F[i], evo.seed_G[i] = p[0].get("raw_F"), p[0].get("raw_G")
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
        evo.niching["generations"] += 1
        record([a.pop for a in niches], True)
        stalled = stalled + 1 if sum(not _has_feasible(a.pop) for a in niches) == 1 else 0
        if 0 < settings.niche_stall_generations <= stalled:
            evo.niching["forced"] = True  # one niche that does not get feasible holds up all others
            break
    if all(_has_feasible(a.pop) for a in niches) or evo.niching.get("forced"):
        _merge(evo, budget, merge_setup)
    else:
        evo.niching["still_niched"] = True


def _merge(evo: Evolution, budget: EvaluationBudget, merge_setup: Callable[[Any], Any]) -> None:
    """The niches' populations as the initial population of one algorithm, which becomes ``evo.main``
    (members pymoo did not carry over with their values are evaluated)."""
    from pymoo.core.population import Population

    merged = Population.merge(*[a.pop for a in evo.niches])
    evo.niching["merged_at"] = budget.used
    main = merge_setup(merged)
    p0 = main.ask()
    todo = [i for i in range(len(p0)) if "F" not in p0[i].evaluated]
    if todo:
        budget.evaluate([p0[todo]])
    main.tell(infills=p0)
    evo.main = main
