"""The hybrid planner on the synthetic city at a fixed seed: Pareto set, feasibility, niching, budget,
hybrid vs standard, determinism, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from planner_city import GOAL, START, synthetic_maps

from missionplanner import metrics, planner
from missionplanner.errors import InputError, PlanningError
from missionplanner.evaluation import PathEvaluator
from missionplanner.settings import DEFAULT

SMALL = DEFAULT.replace(population=40, evaluations=800, random_seed=3)


@pytest.fixture(scope="module")
def maps():
    return synthetic_maps()


@pytest.fixture(scope="module")
def hybrid(maps):
    return planner.plan_path(maps, start=START, goal=GOAL, settings=SMALL)


@pytest.fixture(scope="module")
def standard(maps):
    return planner.plan_path(maps, start=START, goal=GOAL, settings=SMALL, standard=True)


def _dominates(a, b):
    return bool(np.all(a <= b) and np.any(a < b))


def test_pareto_members_are_non_dominated_and_flagged(maps, hybrid):
    r = hybrid
    assert len(r) >= 2
    assert r.feasible.any()
    np.testing.assert_array_equal(r.feasible, ~(r.G > 1e-9).any(axis=1))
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


def test_budget_niches_and_history(hybrid):
    r = hybrid
    assert r.evaluations == SMALL.evaluations
    assert r.history[-1]["evaluations"] == SMALL.evaluations
    assert r.niching["enabled"] and r.niching["niches"] == 4
    assert r.niching["merged_at"] is not None and not r.niching["still_niched"]
    assert r.n_control == r.ancp.n_control == r.control.shape[1]
    assert set(r.timings) >= {"seeds", "ancp", "evolution", "evaluation", "total"}
    assert len(r.seeds) == 4 and np.isfinite(r.seed_F).all()


def test_pareto_front_reaches_the_seeds(maps):
    # the Dijkstra seeds are near the extreme points: the front is at least as good in every objective.
    # The printed eq. 13 fits the seeds tightly enough to keep all four feasible in this city.
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=SMALL.replace(ancp_normalisation="none"))
    seeds_ok = (r.seed_G <= 1e-9).all(axis=1)
    assert seeds_ok.all()
    best = r.F[r.feasible].min(axis=0)
    assert (best <= r.seed_F.min(axis=0) * 1.01).all()


def test_archive_keeps_what_the_population_dropped(maps, hybrid):
    # RVEA keeps about one member per active reference vector; the archive keeps every trade-off
    s = SMALL.replace(evaluations=600)
    alone = planner.plan_path(maps, start=START, goal=GOAL, settings=s.replace(pareto_archive=False),
                              algorithm="rvea")
    kept = planner.plan_path(maps, start=START, goal=GOAL, settings=s, algorithm="rvea")
    assert len(kept) > len(alone)
    ideal, nadir = metrics.common_bounds([alone.F[alone.feasible], kept.F[kept.feasible]])
    assert metrics.hypervolume(kept.F[kept.feasible], ideal=ideal, nadir=nadir) >= metrics.hypervolume(
        alone.F[alone.feasible], ideal=ideal, nadir=nadir)


def test_hybrid_hypervolume_exceeds_standard(hybrid, standard):
    assert standard.n_control == hybrid.n_control
    h = hybrid.F[hybrid.feasible]
    s = standard.F[standard.feasible]
    ideal, nadir = metrics.common_bounds([h] + ([s] if len(s) else []))
    hv_h = metrics.hypervolume(h, ideal=ideal, nadir=nadir)
    hv_s = metrics.hypervolume(s, ideal=ideal, nadir=nadir) if len(s) else 0.0
    assert hv_h > hv_s


def test_same_seed_same_result(maps):
    s = DEFAULT.replace(population=20, evaluations=200, random_seed=11)
    a = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    b = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    np.testing.assert_array_equal(a.F, b.F)
    np.testing.assert_array_equal(a.control, b.control)
    c = planner.plan_path(maps, start=START, goal=GOAL, settings=s.replace(random_seed=12))
    assert a.F.shape != c.F.shape or not np.array_equal(a.F, c.F)


@pytest.mark.parametrize("algorithm", ["rvea", "smsemoa"])
def test_other_algorithms_run(maps, algorithm):
    s = DEFAULT.replace(population=20, evaluations=240, random_seed=2)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s, algorithm=algorithm)
    assert r.algorithm == algorithm and r.evaluations == 240 and r.feasible.any()


def test_raw_constraint_handling(maps):
    s = DEFAULT.replace(population=20, evaluations=200, soft_constraints=False)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert r.feasible.any()


def test_run_still_niched_says_so(maps, monkeypatch):
    real = planner.adaptive_control_points

    def spoiled(seeds, **kw):
        out = real(seeds, **kw)
        # pull one control point of the risk seed into the tower block: its niche starts infeasible
        mid = len(seeds[0].control) // 2
        seeds[0].control[mid] = [200.0, 160.0, 135.0]
        return out

    monkeypatch.setattr(planner, "adaptive_control_points", spoiled)
    # the printed eq. 13 keeps the other three fitted seeds feasible here: only the spoiled one is not
    s = DEFAULT.replace(population=40, evaluations=40, seed_mutation_sigma=0.1, ancp_normalisation="none")
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert (r.seed_G[0] > 0).any()
    assert r.niching["still_niched"] and r.niching["merged_at"] is None
    assert r.evaluations == 40
    # with budget the niche repairs its seed, then the niches merge (their evaluations counted)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s.replace(evaluations=1000,
                                                                            seed_mutation_sigma=1.0))
    assert not r.niching["still_niched"]
    assert r.niching["generations"] >= 1 and r.niching["merged_at"] > 40
    assert r.evaluations == 1000


def test_a_stalled_niche_stops_holding_up_the_others(maps, monkeypatch):
    real = planner.adaptive_control_points

    def spoiled(seeds, **kw):
        out = real(seeds, **kw)
        seeds[0].control[len(seeds[0].control) // 2] = [200.0, 160.0, 135.0]  # inside the tower block
        return out

    monkeypatch.setattr(planner, "adaptive_control_points", spoiled)
    s = DEFAULT.replace(population=40, evaluations=600, seed_mutation_sigma=0.1, ancp_normalisation="none",
                        niche_stall_generations=2)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert r.niching["forced"] and not r.niching["still_niched"]
    # the niches of 10 ran 2 generations with only the spoiled one infeasible, then merged
    assert r.niching["generations"] == 2 and r.niching["merged_at"] == 40 + 2 * 40
    assert r.evaluations == 600 and r.feasible.any()
    waited = planner.plan_path(maps, start=START, goal=GOAL, settings=s.replace(niche_stall_generations=0))
    assert not waited.niching["forced"] and waited.niching["generations"] > 2


def test_hybrid_can_start_from_the_straight_line_too(maps):
    s = SMALL.replace(hybrid_straight_line=True, evaluations=200)
    r = planner.plan_path(maps, start=START, goal=GOAL, settings=s)
    assert r.niching["niches"] == len(r.seeds) + 1 == 5 and r.evaluations == 200
    ev = PathEvaluator(maps, start=START, goal=GOAL, n_control=r.n_control, settings=s)
    line = planner.straight_line(ev.control_points(np.zeros((1, ev.n_var)))[0], ev.free)
    f_line, _ = ev.evaluate(line[None])
    # each initial niche starts with its path unperturbed (values within a population's sampling, 1 %)
    assert np.isclose(r.history[0]["F"], f_line, rtol=0.01).all(axis=1).any()
    assert not np.isclose(planner.plan_path(maps, start=START, goal=GOAL, settings=s.replace(
        hybrid_straight_line=False)).history[0]["F"], f_line, rtol=0.01).all(axis=1).any()


def test_as_dict_is_json(hybrid):
    import json

    d = hybrid.as_dict(selected=0)
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    assert back["objectives"] == ["risk", "radio", "energy", "noise"]
    assert len(back["pareto"]) == len(hybrid) and back["n_p"] == hybrid.n_control


def test_plot(hybrid, maps, tmp_path):
    out = planner.plot_plan(hybrid, maps, tmp_path / "run.png", selected=0)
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
