"""The hybrid planner on the synthetic city: Pareto set, feasibility, niching, budget, determinism,
bad input.

Every assertion here holds for any run, whatever the random draws: structure and bookkeeping
(budget, history, flags), the Pareto set's own rules, and niching outcomes made deterministic by
construction, with seeds of known feasibility (`planner_city.ROUTES`, `planner_city.THROUGH_THE_TOWER`)
or with the merge rule's input scripted (`NicheFeasibility`). Whether the hybrid beats the standard
run is a comparison of algorithms, not a property: `benchmarks/reproduce.py` measures it (Table 2,
over scenarios and seeds, with a Mann–Whitney test).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from planner_city import GOAL, ROUTES, START, THROUGH_THE_TOWER, routes_as_seeds, synthetic_maps

from missionplanner import metrics, planner, plotting
from missionplanner.errors import InputError, PlanningError
from missionplanner.evaluation import PathEvaluator
from missionplanner.grids import MapSet
from missionplanner.problem import FEASIBILITY_TOLERANCE
from missionplanner.settings import DEFAULT

SMALL = DEFAULT.replace(population=40, evaluations=800, random_seed=3)
# Values of one path evaluated alone and inside a population differ a little (the population is sampled
# with one K, set by its longest member): this relative slack covers that, nothing else (measured on the
# routes: at most 0.2 % beside 35 copies perturbed by 60 m).
BATCH_RTOL = 0.01


@pytest.fixture(scope="module")
def maps() -> MapSet:
    return synthetic_maps()


@pytest.fixture(scope="module")
def hybrid(maps: MapSet) -> planner.PlanResult:
    return planner.plan_path(maps, start=START, goal=GOAL, settings=SMALL)


@pytest.fixture
def routes(monkeypatch: pytest.MonkeyPatch) -> None:
    """The four seeds are the feasible `ROUTES` at 10 control points instead of their ANCP fits."""
    monkeypatch.setattr(planner, "adaptive_control_points", routes_as_seeds(ROUTES))


@pytest.fixture
def tower_first(monkeypatch: pytest.MonkeyPatch) -> None:
    """Like `routes`, but the first seed flies through the tower block, so its niche starts infeasible."""
    monkeypatch.setattr(planner, "adaptive_control_points", routes_as_seeds((THROUGH_THE_TOWER, *ROUTES[1:])))


def _dominates(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(a <= b) and np.any(a < b))


def _covered(f: np.ndarray, front: np.ndarray, rtol: float = 0.0) -> bool:
    """Some member of ``front`` is at least as good as ``f`` in every objective (up to ``rtol``)."""
    return bool(np.any(np.all(front <= f * (1 + rtol), axis=1)))


def _feasible(G: np.ndarray) -> np.ndarray:
    return ~(np.asarray(G) > FEASIBILITY_TOLERANCE).any(axis=1)


class NicheFeasibility:
    """Scripts the planner's merge rule: niche i counts as holding a feasible path from niche generation
    ``feasible_from[i]`` on (0 = its initial population, ``math.inf`` = never), whatever the evaluation
    says. The planner's own feasibility test is replaced; everything else runs for real.

    Parameters
    ----------
    monkeypatch
        Undoes both patches after the test.
    feasible_from
        One generation per niche, in the niches' order (the seeds' order).
    """

    def __init__(self, monkeypatch: pytest.MonkeyPatch, feasible_from: Sequence[float]) -> None:
        self.feasible_from = tuple(feasible_from)
        self.algorithms: list[Any] = []
        self.generation = -1
        real = planner.make_algorithm

        def recording(*args: Any, **kwargs: Any) -> Any:
            alg = real(*args, **kwargs)
            self.algorithms.append(alg)  # the niches are made first, in order; the merged population last
            return alg

        # patched where the niching loop looks them up
        monkeypatch.setattr(planner.niching, "make_algorithm", recording)
        monkeypatch.setattr(planner.niching, "_has_feasible", self.has_feasible)

    def callback(self, entry: dict[str, Any]) -> None:
        """Pass as ``plan_path(callback=...)``: the planner records a generation before it checks it."""
        self.generation = int(entry["generation"])

    def has_feasible(self, pop: Any) -> bool:
        niche = next(i for i, a in enumerate(self.algorithms[:len(self.feasible_from)]) if a.pop is pop)
        return self.generation >= self.feasible_from[niche]


def test_pareto_members_are_non_dominated_and_flagged(maps: MapSet, hybrid: planner.PlanResult) -> None:
    r = hybrid
    assert len(r) >= 1
    np.testing.assert_array_equal(r.feasible, _feasible(r.G))
    # infeasible paths are reported only when no path was feasible
    assert r.feasible.all() or not r.feasible.any()
    feas = np.flatnonzero(r.feasible)
    for i in feas:
        for j in feas:
            assert not _dominates(r.F[j], r.F[i]), (i, j)
    # the reported values are those of the reported paths, each evaluated alone
    ev = PathEvaluator(maps, start=START, goal=GOAL, n_control=r.n_control)
    X = ev.decision_vector(r.control)
    for i in range(len(r)):
        F, G = ev.evaluate(X[i:i + 1])
        np.testing.assert_allclose(F[0], r.F[i], rtol=1e-9)
        np.testing.assert_allclose(G[0], r.G[i], rtol=1e-9, atol=1e-9)
    assert r.points.shape[0] == r.geodetic.shape[0] == len(r)
    lat, lon, _ = maps.frame.to_geodetic(r.points[0, :, 0], r.points[0, :, 1])
    np.testing.assert_allclose(r.geodetic[0, :, 0], lat)
    np.testing.assert_allclose(r.geodetic[0, :, 1], lon)


def test_budget_niches_and_history(hybrid: planner.PlanResult) -> None:
    r = hybrid
    assert r.evaluations == SMALL.evaluations
    assert r.history[-1]["evaluations"] == SMALL.evaluations
    used = [h["evaluations"] for h in r.history]
    assert used == sorted(set(used)) and [h["generation"] for h in r.history] == list(range(len(r.history)))
    assert r.niching["enabled"] and r.niching["niches"] == len(r.seeds) == 4
    # merged or still niched, never both; when merged, at the end of its last niche generation
    n = r.niching
    assert (n["merged_at"] is None) == n["still_niched"]
    niched = [h["niched"] for h in r.history]
    if n["still_niched"]:
        assert all(niched) and n["generations"] == len(r.history) - 1
    else:
        assert n["merged_at"] == r.history[n["generations"]]["evaluations"]
        assert niched == [True] * (n["generations"] + 1) + [False] * (len(r.history) - n["generations"] - 1)
    assert r.n_control == r.ancp.n_control == r.control.shape[1]
    assert set(r.timings) >= {"seeds", "ancp", "evolution", "evaluation", "total"}
    assert np.isfinite(r.seed_F).all()


def test_feasible_seeds_merge_at_once_and_bound_the_front(maps: MapSet, routes: None) -> None:
    s = DEFAULT.replace(population=40, evaluations=200, random_seed=3)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert _feasible(r.seed_G).all()  # the routes, evaluated inside the first population
    # every niche holds its feasible seed from the start: they merge after the first evaluation
    assert r.niching["merged_at"] == s.population and r.niching["generations"] == 0
    assert not r.niching["still_niched"] and not r.niching["forced"]
    assert r.history[0]["niched"] and not any(h["niched"] for h in r.history[1:])
    assert r.evaluations == s.evaluations
    # the archive keeps every feasible trade-off evaluated, the seeds' included: the front is feasible,
    # as good as the best seed in every objective, and no seed dominates a reported path
    assert len(r) >= 1 and r.feasible.all()
    assert (r.F.min(axis=0) <= r.seed_F.min(axis=0) * (1 + BATCH_RTOL)).all()
    for f in r.seed_F:
        assert _covered(f, r.F, BATCH_RTOL)


def test_a_niche_that_cannot_get_feasible_keeps_the_run_niched(maps: MapSet, tower_first: None) -> None:
    # the first niche is its seed through the tower block and copies a tenth of a cell from it (all
    # inside the block); a budget of one population leaves no generation that could move them out
    s = DEFAULT.replace(population=40, evaluations=40, seed_mutation_sigma=0.1)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert not _feasible(r.seed_G[:1]).any() and _feasible(r.seed_G[1:]).all()
    assert r.history[0]["n_feasible"] >= 3 and not r.history[0]["feasible"][:10].any()
    assert r.niching["still_niched"] and r.niching["merged_at"] is None and r.niching["generations"] == 0
    assert r.evaluations == 40 and len(r.history) == 1
    # the other niches' feasible seeds are still reported
    assert r.feasible.any()
    for f in r.seed_F[1:]:
        assert _covered(f, r.F[r.feasible], BATCH_RTOL)


@pytest.mark.parametrize("feasible_from, stall, generations, forced", [
    ((0, 0, 0, 0), 0, 0, False),                 # all feasible at once
    ((0, 3, 1, 0), 0, 3, False),                 # the last one to get there decides
    ((math.inf, 0, 0, 0), 2, 2, True),           # one holds up the others: merged after 2 generations
    ((math.inf, 3, 0, 0), 2, 4, True),           # two infeasible do not count as a stall: 3, then 2 more
    ((math.inf, 0, 0, 0), 0, None, False),       # waiting (the paper): niched until the budget is spent
])
def test_merge_rule(maps: MapSet, routes: None, monkeypatch: pytest.MonkeyPatch,
                    feasible_from: tuple[float, ...], stall: int, generations: int | None, forced: bool) -> None:
    script = NicheFeasibility(monkeypatch, feasible_from)
    s = DEFAULT.replace(population=20, evaluations=200, niche_stall_generations=stall)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s, callback=script.callback)
    n = r.niching
    assert n["forced"] is forced and r.evaluations == 200
    niched = [h["niched"] for h in r.history]
    if generations is None:
        assert n["still_niched"] and n["merged_at"] is None and all(niched)
        assert n["generations"] == len(r.history) - 1 >= 5
    else:
        assert not n["still_niched"] and n["generations"] == generations
        assert n["merged_at"] == r.history[generations]["evaluations"]
        assert niched == [True] * (generations + 1) + [False] * (len(r.history) - generations - 1)


def test_archive_keeps_what_the_population_dropped(maps: MapSet, routes: None) -> None:
    # RVEA keeps about one member per active reference vector; the archive keeps every trade-off
    s = SMALL.replace(evaluations=400)
    alone = planner.plan_path(maps, start=START, goal=GOAL, settings=s.replace(pareto_archive=False),
                              algorithm="rvea")
    kept = planner.plan_path(maps, start=START, goal=GOAL, settings=s, algorithm="rvea")
    # the archive only watches: the search is the same, generation for generation
    assert len(alone.history) == len(kept.history)
    for a, b in zip(alone.history, kept.history, strict=True):
        np.testing.assert_array_equal(a["F"], b["F"])
    # so every feasible path the final population reports is in the archive or beaten by a member of it
    assert kept.feasible.any()
    for f in alone.F[alone.feasible]:
        assert _covered(f, kept.F[kept.feasible])
    if alone.feasible.any():
        ideal, nadir = metrics.common_bounds([alone.F[alone.feasible], kept.F[kept.feasible]])
        assert metrics.hypervolume(kept.F[kept.feasible], ideal=ideal, nadir=nadir) >= metrics.hypervolume(
            alone.F[alone.feasible], ideal=ideal, nadir=nadir) - 1e-12


def test_standard_run_starts_from_the_straight_line(maps: MapSet, hybrid: planner.PlanResult) -> None:
    # one population's worth of budget: the standard run's initial paths, and nothing else
    s = SMALL.replace(evaluations=20, population=20)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s, standard=True)
    assert r.standard and not r.niching["enabled"] and r.evaluations == 20
    assert r.n_control == hybrid.n_control  # ANCP from the same seeds, as the paper compares them
    ev = PathEvaluator(maps, start=START, goal=GOAL, n_control=r.n_control, settings=s)
    line = planner.straight_line(ev.control_points(np.zeros((1, ev.n_var)))[0], ev.free)
    f_line, _ = ev.evaluate(line[None])
    assert np.isclose(r.history[0]["F"], f_line, rtol=BATCH_RTOL).all(axis=1).any()
    # the seeds are not in the population, yet their values are reported for reference
    assert np.isfinite(r.seed_F).all()


def test_same_seed_same_result(maps: MapSet) -> None:
    s = DEFAULT.replace(population=20, evaluations=200, random_seed=11)
    a = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    b = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    np.testing.assert_array_equal(a.F, b.F)
    np.testing.assert_array_equal(a.control, b.control)
    # another seed draws other perturbed copies around the same seeds: the first population differs
    c = planner.plan_path(maps, start=START, goal=GOAL, settings=s.replace(random_seed=12, evaluations=20))
    assert a.history[0]["F"].shape == c.history[0]["F"].shape
    assert not np.array_equal(a.history[0]["F"], c.history[0]["F"])


@pytest.mark.parametrize("algorithm", ["rvea", "smsemoa"])
def test_other_algorithms_run(maps: MapSet, routes: None, algorithm: str) -> None:
    s = DEFAULT.replace(population=20, evaluations=240, random_seed=2)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s, algorithm=algorithm)
    assert r.algorithm == algorithm and r.evaluations == 240 and r.history[-1]["evaluations"] == 240
    # feasible seeds: the archive holds feasible paths whatever the algorithm kept
    assert r.feasible.all() and len(r) >= 1


def test_raw_constraint_handling(maps: MapSet, routes: None) -> None:
    # pymoo ranks by the raw objectives and G; the feasible seeds merge at once, so the merged population
    # evolves under pymoo's own feasibility-first rules, and the archive keeps the feasible paths
    s = DEFAULT.replace(population=20, evaluations=200, soft_constraints=False)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert r.niching["merged_at"] == 20 and r.evaluations == 200
    assert len(r) >= 1 and r.feasible.all()


def test_hybrid_can_start_from_the_straight_line_too(maps: MapSet, routes: None) -> None:
    s = SMALL.replace(hybrid_straight_line=True, evaluations=200)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert r.niching["niches"] == len(r.seeds) + 1 == 5 and r.evaluations == 200
    ev = PathEvaluator(maps, start=START, goal=GOAL, n_control=r.n_control, settings=s)
    line = planner.straight_line(ev.control_points(np.zeros((1, ev.n_var)))[0], ev.free)
    f_line, _ = ev.evaluate(line[None])
    # each initial niche starts with its path unperturbed
    assert np.isclose(r.history[0]["F"], f_line, rtol=BATCH_RTOL).all(axis=1).any()
    # without it, nothing in the first population is near the line: the routes fly 100-130 m high and
    # at least a third longer, and their copies stay within a few metres of them
    without = planner.plan_path(maps, start=START, goal=GOAL, settings=s.replace(hybrid_straight_line=False))
    assert not np.isclose(without.history[0]["F"], f_line, rtol=BATCH_RTOL).all(axis=1).any()


def test_as_dict_is_json(hybrid):
    import json

    d = hybrid.as_dict(selected=0)
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    assert back["objectives"] == ["risk", "radio", "energy", "noise"]
    assert len(back["pareto"]) == len(hybrid) and back["n_p"] == hybrid.n_control


def test_plot(hybrid, maps, tmp_path):
    out = plotting.plot_plan(hybrid, maps, tmp_path / "run.png", selected=0)
    assert out.stat().st_size > 10_000
    assert not list(tmp_path.glob(".*tmp*"))


@pytest.mark.parametrize("change, match", [
    ({"algorithm": "moead"}, "unknown algorithm"),
    ({"evaluations": 0}, "at least 1"),
    ({"population": 1}, "at least 2"),
])
def test_bad_settings(maps, change, match):
    with pytest.raises(InputError, match=match):
        planner.plan_path(maps, start=START, goal=GOAL, settings=DEFAULT.replace(**change))


def test_bad_algorithm_argument(maps):
    with pytest.raises(InputError, match="unknown algorithm"):
        planner.plan_path(maps, start=START, goal=GOAL, algorithm="nsga2")


def test_bad_points(maps):
    with pytest.raises(InputError, match="same point"):
        planner.plan_path(maps, start=START, goal=START.copy(), settings=SMALL)
    with pytest.raises(InputError, match="outside the box"):
        planner.plan_path(maps, start=np.array([-5.0, 10, 0]), goal=GOAL, settings=SMALL)


def test_cut_off_raises_planning_error():
    with pytest.raises(PlanningError, match="cut off"):
        planner.plan_path(synthetic_maps(wall=True), start=START, goal=GOAL, settings=SMALL)


def test_reference_directions():
    assert planner.reference_directions(4, 100).shape == (84, 4)
    assert planner.reference_directions(4, 25).shape == (20, 4)


def test_without_niching_and_with_callback(maps):
    seen = []
    s = DEFAULT.replace(population=20, evaluations=100, niching=False)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s, callback=seen.append)
    assert not r.niching["enabled"] and r.evaluations == 100
    assert len(seen) == len(r.history) >= 2
    assert seen[-1]["evaluations"] == 100 and seen[0]["F"].shape[1] == 4


def test_fixed_control_point_count(maps):
    s = DEFAULT.replace(population=20, evaluations=100)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s, n_control=9)
    assert r.n_control == 9 and r.control.shape[1] == 9
    with pytest.raises(InputError, match="no free control point"):
        planner.plan_path(maps, start=START, goal=GOAL, settings=s, n_control=4)


@pytest.mark.parametrize("population,evaluations", [(6, 60), (20, 3)])
def test_every_seed_is_reported_when_the_population_cannot_hold_them(maps, population, evaluations):
    # too small for niches (or a budget smaller than the seeds): the seeds' own values are still reported
    s = DEFAULT.replace(population=population, evaluations=evaluations)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert not r.niching["enabled"] and r.evaluations == evaluations
    assert np.isfinite(r.seed_F).all() and np.isfinite(r.seed_G).all()


def test_a_large_cached_lattice_has_its_map_stack_built_beside_the_seeds(tmp_path, monkeypatch):
    # the threshold lowered so that the block's 56 x 56 x 31 lattice counts as large: from its cache
    # (memory-mapped) the stack is built on a thread during the seed search, from maps in memory not;
    # the plans are the same either way
    from missionplanner import evaluation, planner
    from missionplanner.grids import memmap_mode
    from missionplanner.samples import block_maps

    calls: list[int] = []
    real = evaluation.prepare_stacks

    def counted(maps):
        calls.append(id(maps))
        real(maps)

    monkeypatch.setattr(evaluation, "prepare_stacks", counted)
    monkeypatch.setattr(planner, "_EARLY_STACK_NODES", 0)
    settings = DEFAULT.replace(population=8, evaluations=40)
    ends = dict(start=np.array([10.0, 10, 0]), goal=np.array([210.0, 210, 0]))
    block_maps(tmp_path)                                  # builds and caches
    cached = block_maps(tmp_path)                         # read back, memory-mapped
    assert memmap_mode(cached.objectives["risk"].data) == "r"
    early = planner.plan_path(cached, settings=settings, **ends)
    assert calls == [id(cached)]
    in_memory = copy.deepcopy(cached)
    for m in in_memory.objectives.values():
        m.data = np.array(m.data)
    assert memmap_mode(in_memory.objectives["risk"].data) is None
    late = planner.plan_path(in_memory, settings=settings, **ends)
    assert calls == [id(cached)]                          # not started for maps in memory
    np.testing.assert_array_equal(early.F, late.F)
    np.testing.assert_array_equal(early.points, late.points)


def test_the_early_stack_build_is_waited_for_when_the_seeds_fail(tmp_path, monkeypatch):
    # a process that reports the error and exits must not leave the build running in compiled code
    import threading

    from missionplanner import evaluation, planner
    from missionplanner.samples import block_maps

    failed, finished = threading.Event(), []

    def build(maps):            # the build goes on past the seeds' failure
        failed.wait()
        finished.append(True)

    def cut_off(*args, **kwargs):
        failed.set()
        raise PlanningError("start and goal are cut off (a test)")

    monkeypatch.setattr(evaluation, "prepare_stacks", build)
    monkeypatch.setattr(planner, "_EARLY_STACK_NODES", 0)
    monkeypatch.setattr(planner, "seed_paths", cut_off)
    block_maps(tmp_path)
    cached = block_maps(tmp_path)
    with pytest.raises(PlanningError, match="a test"):
        planner.plan_path(cached, start=np.array([10.0, 10, 0]), goal=np.array([210.0, 210, 0]),
                          settings=DEFAULT.replace(population=8, evaluations=40))
    assert finished == [True]
    assert not [t for t in threading.enumerate() if t.name == "map-stack"]
