"""Seeds (grid Dijkstra per objective), smoothing, NURBS fit, eq. 13 and ANCP on the synthetic city."""

from __future__ import annotations

import numpy as np
import pytest
from planner_city import GOAL, START, synthetic_maps

from missionplanner import ancp, seeding
from missionplanner import fit as fitting
from missionplanner.errors import InputError, PlanningError
from missionplanner.evaluation import PathEvaluator
from missionplanner.settings import DEFAULT


@pytest.fixture(scope="module")
def maps():
    return synthetic_maps()


@pytest.fixture(scope="module")
def seeds(maps):
    return seeding.seed_paths(maps, start=START, goal=GOAL)


def _layout(maps, n):
    return fitting.control_layout(start=START, goal=GOAL, n_control=n, size=maps.spec.extent,
                                  min_height=maps.min_flight_height)


def _eq5_length(p):
    d = np.diff(p, axis=0)
    dz = d[:, 2]
    return (np.linalg.norm(d[:, :2], axis=1).sum() + DEFAULT.climb_factor * dz[dz > 0].sum()
            - DEFAULT.descent_factor * dz[dz < 0].sum())


def test_one_seed_per_objective_from_start_to_goal(seeds):
    assert [s.objective for s in seeds] == ["risk", "radio", "energy", "noise"]
    for s in seeds:
        np.testing.assert_allclose(s.nodes[0], START)
        np.testing.assert_allclose(s.nodes[-1], GOAL)
        # vertical legs straight above start and goal up to the minimum flight height
        np.testing.assert_allclose(s.nodes[:s.head + 1, :2], np.tile(START[:2], (s.head + 1, 1)))
        assert s.nodes[s.head, 2] == pytest.approx(50.0)
        assert len(s.smoothed) == len(s.body)
        np.testing.assert_allclose(s.smoothed[[0, -1]], s.body[[0, -1]])


def test_seed_grid_paths_are_feasible(maps, seeds):
    for s in seeds:
        body = s.body
        assert body[:, 2].min() >= maps.min_flight_height - 1e-9
        # every node and every edge midpoint clears the buildings
        mids = np.vstack([body, 0.5 * (body[1:] + body[:-1])])
        assert (mids[:, 2] > maps.height.sample(mids[:, :2])).all(), s.objective
        # consecutive nodes are 26-neighbours on the 10 m grid (up to the exact end points)
        steps = np.abs(np.diff(body[1:-1], axis=0)) / 10.0
        assert steps.max() <= 1.0 + 1e-9


def test_tightly_fitted_seeds_are_feasible(maps, seeds):
    # eq. 13 as printed (a sum over nodes, the default) fits closely enough to keep the seeds out of
    # the buildings; the mixed per-metre reading may not, which is what niching (IV-C) is there for
    anc = ancp.adaptive_control_points(seeds, layout_for=lambda n: _layout(maps, n), min_n_control=5,
                                          min_height=maps.min_flight_height)
    ev = PathEvaluator(maps, start=START, goal=GOAL, n_control=anc.n_control)
    F, G = ev.evaluate(ev.decision_vector(np.stack([s.control for s in seeds])))
    assert np.isfinite(F).all()
    assert (G < 1e-9).all(), G


def test_energy_seed_minimises_eq5(seeds):
    by = {s.objective: _eq5_length(s.nodes) for s in seeds}
    assert by["energy"] <= min(by.values()) + 1e-6
    energy = next(s for s in seeds if s.objective == "energy")
    # its grid cost is eq. 5's weighted length of the flight part (climb = descent between equal heights)
    assert energy.grid_cost == pytest.approx(_eq5_length(energy.body), rel=0.05)


@pytest.mark.parametrize("large", [False, True], ids=["small-grid", "large-grid"])
def test_cut_off_start_and_goal_raise_planning_error(monkeypatch, large):
    from missionplanner import grids

    if large:
        # the first grid objective's search runs beside the energy search: the error all the same
        monkeypatch.setattr(grids, "WORKERS", 2)
        monkeypatch.setattr(seeding, "_PAIR_BOUND_MIN_NODES", 0)
    walled = synthetic_maps(wall=True)
    with pytest.raises(PlanningError, match="cut off"):
        seeding.seed_paths(walled, start=START, goal=GOAL)


def test_smoothing_kernel_and_fixed_ends():
    p = np.array([[0.0, 0, 0], [1, 0, 0], [2, 4, 0], [3, 0, 0], [4, 0, 0]])
    once = seeding.smooth_path(p, passes=1)
    np.testing.assert_allclose(once[2], 0.25 * p[1] + 0.5 * p[2] + 0.25 * p[3])
    three = seeding.smooth_path(p, passes=3)
    np.testing.assert_allclose(three[[0, -1]], p[[0, -1]])
    assert three[2, 1] < once[2, 1] < p[2, 1]


def test_chamfer_distance_eq13():
    a = np.array([[0.0, 0, 0], [1, 0, 0]])
    b = np.array([[0.0, 0, 0], [1, 0, 0], [3, 0, 0]])
    # a→b: 0 + 0; b→a: 0 + 0 + 2² = 4; the maximum of the two sums
    assert fitting.chamfer_distance(a, b) == pytest.approx(4.0)
    assert fitting.chamfer_distance(b, a) == pytest.approx(4.0)


def test_fit_recovers_a_nurbs_curve(maps):
    from scipy.spatial import cKDTree

    from missionplanner.curve import evaluate_curves

    # rooftop start and goal (no locked points): the fit must reproduce a curve of its own family
    start, goal = START + [0, 0, 60], GOAL + [0, 0, 70]
    lay = fitting.control_layout(start=start, goal=goal, n_control=7, size=maps.spec.extent, min_height=50.0)
    ctrl = lay.template.copy()
    ctrl[lay.free] = [[60, 60, 80], [150, 90, 100], [240, 150, 90], [320, 230, 75], [370, 270, 72]]
    u = np.linspace(0.0, 1.0, 4000)
    dense = evaluate_curves(ctrl[None], lay.weights, u)[0]
    fit = fitting.fit_curve(dense[::50], lay, min_height=50.0, iterations=6)
    again = evaluate_curves(fit.control[None], lay.weights, u)[0]
    # within 1.5 m everywhere on a 500 m curve (foot-point parameter correction, not exact)
    assert cKDTree(dense).query(again)[0].max() < 1.5
    assert cKDTree(again).query(dense)[0].max() < 1.5
    assert (fit.control[lay.free, 2] >= 50.0).all()


def test_control_layout_matches_the_evaluator(maps):
    for start, goal in ((START, GOAL), (START + [0, 0, 60], GOAL), (START, GOAL + [0, 0, 70])):
        for n in (6, 9):
            ours = _layout_for(maps, start, goal, n)
            ev = fitting.layout_from_evaluator(PathEvaluator(maps, start=start, goal=goal, n_control=n))
            np.testing.assert_array_equal(ours.free, ev.free)
            np.testing.assert_allclose(ours.weights, ev.weights)
            np.testing.assert_allclose(ours.template, ev.template)


def _layout_for(maps, start, goal, n):
    return fitting.control_layout(start=start, goal=goal, n_control=n, size=maps.spec.extent,
                                  min_height=maps.min_flight_height)


def test_ancp_picks_the_smallest_count_meeting_tau(maps):
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL)
    anc = ancp.adaptive_control_points(seeds, layout_for=lambda n: _layout(maps, n), min_n_control=5,
                                          min_height=maps.min_flight_height)
    tau = DEFAULT.ancp_tau
    assert anc.reached
    assert anc.n_control == max(anc.per_seed.values())

    def err(seed, n):
        lay = _layout(maps, n)
        fit = fitting.fit_curve(seed.smoothed, lay, min_height=maps.min_flight_height)
        return fitting.ancp_error(seed, fit, lay.weights)

    # the seed that sets n_p meets τ there and at no smaller count
    decisive = [s for s in seeds if s.own_n_control == anc.n_control and f"{seeds.index(s)}:{s.objective}"
                not in anc.bounded]
    assert decisive
    for s in decisive:
        assert err(s, anc.n_control) < tau
        assert all(err(s, n) >= tau for n in range(5, anc.n_control))
    # every seed meets τ at or below n_p
    for s in seeds:
        assert min(err(s, n) for n in range(5, anc.n_control + 1)) < tau
    assert all(s.control is not None and s.control.shape == (anc.n_control, 3) for s in seeds)


def test_ancp_error_readings(maps):
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL)
    seed = seeds[0]
    lay = _layout(maps, 8)
    fit = fitting.fit_curve(seed.smoothed, lay, min_height=maps.min_flight_height)
    ref = seed.reference(DEFAULT.ancp_reference)
    length = np.linalg.norm(np.diff(ref, axis=0), axis=1).sum()
    in_m2 = fitting.fit_error(seed, fit, lay.weights, cell=(1.0, 1.0, 1.0))
    mixed = DEFAULT.replace(ancp_normalisation="length")
    assert fitting.ancp_error(seed, fit, lay.weights, settings=mixed) == pytest.approx(in_m2 / length)
    # the default is eq. 13 as printed: the sum in Dijkstra cells²
    assert DEFAULT.ancp_normalisation == "none"
    assert fitting.ancp_error(seed, fit, lay.weights) == pytest.approx(
        fitting.fit_error(seed, fit, lay.weights, cell=DEFAULT.dijkstra_resolution))
    assert fitting.ancp_error(seed, fit, lay.weights, settings=DEFAULT.replace(ancp_normalisation="vias")) \
        == pytest.approx(fitting.vias_error(seed, fit, lay.weights))
    with pytest.raises(ValueError, match="ancp_normalisation"):
        fitting.ancp_error(seed, fit, lay.weights, settings=DEFAULT.replace(ancp_normalisation="mean"))


def test_plain_eq13_needs_more_points_than_per_metre(maps):
    # on the city's seeds a sum over nodes in cells² is stricter than the per-metre reading
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL)
    a = ancp.adaptive_control_points(seeds, layout_for=lambda n: _layout(maps, n), min_n_control=5,
                                        min_height=maps.min_flight_height)
    b = ancp.adaptive_control_points(seeds, layout_for=lambda n: _layout(maps, n), min_n_control=5,
                                        min_height=maps.min_flight_height,
                                        settings=DEFAULT.replace(ancp_normalisation="length"))
    assert a.n_control > b.n_control


def _s_shaped_seed(length: float, *, step: float = 10.0) -> seeding.Seed:
    """A seed whose flight part is one S-bend at 50 m, a sine period of amplitude 0.15 × ``length``,
    with nodes ``step`` metres apart as on the Dijkstra grid and vertical legs: one shape at any length."""
    t = np.linspace(0.0, 1.0, 20001)
    xy = np.column_stack([100.0 + length * t, 1000.0 + 0.15 * length * np.sin(2 * np.pi * t)])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    at = np.linspace(0.0, arc[-1], int(round(arc[-1] / step)) + 1)
    body = np.column_stack([np.interp(at, arc, xy[:, 0]), np.interp(at, arc, xy[:, 1]), np.full(at.size, 50.0)])
    up = np.column_stack([np.tile(body[0, :2], (5, 1)), np.arange(0.0, 50.0, 10.0)])
    down = np.column_stack([np.tile(body[-1, :2], (5, 1)), np.arange(40.0, -1.0, -10.0)])
    return seeding.Seed("risk", nodes=np.vstack([up, body, down]), smoothed=seeding.smooth_path(body),
                        grid_cost=0.0, head=5, tail=5)


def test_plain_eq13_grows_n_p_with_path_length():
    # the printed eq. 13 sums over nodes, so τ is met later on a longer seed of the same shape
    plain = DEFAULT.replace(ancp_normalisation="none", ancp_reference="smoothed", ancp_tau=7.0,
                            dijkstra_resolution=(10.0, 10.0, 10.0))
    counts = []
    for length in (200.0, 400.0, 800.0):
        seed = _s_shaped_seed(length)
        start, goal = seed.nodes[0], seed.nodes[-1]
        r = ancp.adaptive_control_points(
            [seed], min_n_control=5, min_height=50.0, settings=plain,
            layout_for=lambda n, s=start, g=goal: fitting.control_layout(
                start=s, goal=g, n_control=n, size=(2000.0, 2000.0, 300.0), min_height=50.0))
        assert r.reached
        counts.append(r.n_control)
    assert counts[0] < counts[1] < counts[2], counts


def test_ancp_tau_controls_the_count(maps):
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL)
    loose = ancp.adaptive_control_points(seeds, layout_for=lambda n: _layout(maps, n), min_n_control=5,
                                            settings=DEFAULT.replace(ancp_tau=200.0), min_height=50.0)
    tight = ancp.adaptive_control_points(seeds, layout_for=lambda n: _layout(maps, n), min_n_control=5,
                                            settings=DEFAULT.replace(ancp_tau=2.0), min_height=50.0)
    assert loose.n_control < tight.n_control


def test_max_without_outliers_as_vias_chooses_n_p():
    assert ancp.max_without_outliers([12, 12, 12]) == 12          # z undefined: the common count
    assert ancp.max_without_outliers([10, 14, 30, 20]) == 30      # 4 seeds: no |z| can reach 3
    counts = [20] * 11 + [60]
    assert ancp.max_without_outliers(counts) == 20                # |z| of 60 is 3.3: dropped
    with pytest.raises(PlanningError):
        ancp.max_without_outliers([])


def _vias_with(maps, seeds, monkeypatch, error_of_n, threshold=1.0):
    monkeypatch.setattr(ancp, "vias_error",
                        lambda seed, fit, weights, settings=DEFAULT: error_of_n(fit.control.shape[0]))
    s = DEFAULT.replace(ancp_normalisation="vias", ancp_vias_threshold=threshold)
    return ancp.adaptive_control_points(seeds[:1], layout_for=lambda n: _layout(maps, n), min_n_control=5,
                                           min_height=maps.min_flight_height, settings=s)


def test_vias_search_steps_up_by_five_and_back_by_one(maps, monkeypatch):
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL)
    r = _vias_with(maps, seeds, monkeypatch, lambda n: 0.5 if n >= 8 else 2.0)
    assert [t["n_control"] for t in r.trace] == [5, 10, 9, 8, 7]
    assert r.n_control == 8 and r.reached and r.threshold == 1.0
    # VIAS stops stepping down once the count below the next one was tried: 6 is never fitted
    r = _vias_with(maps, seeds, monkeypatch, lambda n: 0.5 if n >= 6 else 2.0)
    assert [t["n_control"] for t in r.trace] == [5, 10, 9, 8, 7]
    assert r.n_control == 7


def test_vias_search_raises_its_threshold_when_nothing_meets_it(maps, monkeypatch):
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL)
    r = _vias_with(maps, seeds, monkeypatch, lambda n: 1.25)
    assert r.threshold == pytest.approx(1.3) and not r.reached
    assert r.n_control == 5
    assert {t["threshold"] for t in r.trace} >= {1.0, 1.1, 1.2, 1.3}


def test_vias_ancp_meets_its_threshold_on_the_city(maps):
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL)
    s = DEFAULT.replace(ancp_normalisation="vias")
    r = ancp.adaptive_control_points(seeds, layout_for=lambda n: _layout(maps, n), min_n_control=5,
                                        min_height=maps.min_flight_height, settings=s)
    assert r.n_control == max(r.per_seed.values())
    for seed in seeds:
        lay = _layout(maps, seed.own_n_control)
        fit = fitting.fit_curve(seed.smoothed, lay, min_height=maps.min_flight_height)
        assert fitting.vias_error(seed, fit, lay.weights, settings=s) < r.threshold


def test_vias_error_grows_with_the_deviation(maps):
    # a curve lifted by 30 m lies about 30 m from every node: with one sample per 2 m that is ~15 m per metre
    seeds = seeding.seed_paths(maps, start=START, goal=GOAL)
    seed = seeds[0]
    lay = _layout(maps, 12)
    fit = fitting.fit_curve(seed.smoothed, lay, min_height=maps.min_flight_height)
    e0 = fitting.vias_error(seed, fit, lay.weights)
    moved = fitting.CurveFit(control=fit.control + np.array([0.0, 0.0, 30.0]), u=fit.u)
    assert fitting.vias_error(seed, moved, lay.weights) > e0 + 5.0


def test_names_moved_to_fit_and_ancp_still_work_from_seeding_with_a_warning():
    with pytest.warns(DeprecationWarning, match="missionplanner.fit.fit_curve"):
        assert seeding.fit_curve is fitting.fit_curve
    with pytest.warns(DeprecationWarning, match="missionplanner.ancp.AncpResult"):
        assert seeding.AncpResult is ancp.AncpResult
    with pytest.raises(AttributeError, match="fit_curv"):
        _ = seeding.fit_curv


@pytest.mark.parametrize("size", [(1, 1), (3, 1), (1, 5), (5, 5), (3, 7)])
def test_max_filter_is_scipys_maximum_filter_bit_for_bit(size):
    from scipy import ndimage

    rng = np.random.default_rng(7)
    for shape in ((1, 1), (4, 9), (23, 17)):
        data = rng.choice([0.0, 12.5, 40.0, 160.0], size=shape).astype(np.float32)  # ties, as roofs have
        data += rng.normal(scale=0.01, size=shape).astype(np.float32) * (rng.random(shape) < 0.3)
        want = ndimage.maximum_filter(data, size=size, mode="nearest")
        got = seeding.max_filter(data, size=size)
        assert got.dtype == want.dtype and np.array_equal(got, want)


def test_max_filter_refuses_even_windows():
    with pytest.raises(InputError, match="odd"):
        seeding.max_filter(np.zeros((3, 3)), size=(2, 3))
