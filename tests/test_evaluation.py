"""PathEvaluator: objectives (eqs. 3, 5), constraints (eqs. 9–12), locking (III-D1), bad input."""

from __future__ import annotations

import numpy as np
import pytest
from geomdl import NURBS, utilities

from missionplanner.errors import DataError, InputError
from missionplanner.evaluation import PathEvaluator, path_summary
from missionplanner.geo import LocalFrame
from missionplanner.grids import GridMap, GridSpec, MapSet
from missionplanner.objectives import CONSTRAINTS, OBJECTIVES, registry
from missionplanner.objectives.line_integral import GridStack
from missionplanner.settings import DEFAULT

RES = (4.0, 4.0, 10.0)
SHAPE = (51, 41, 11)          # 200 x 160 x 100 m
KINETIC = 0.5 * DEFAULT.mass * DEFAULT.cruise_speed ** 2
CE = DEFAULT.energy_per_metre


def make_maps(*, objective=None, height=None, obstacle=None, min_flight_height: float = 50.0) -> MapSet:
    """A tiny synthetic map set: ``objective(x, y, z)`` metres → value for all three grid maps."""
    spec = GridSpec(resolution=RES, shape=SHAPE)
    x, y, z = np.meshgrid(*(spec.axis(i) for i in range(3)), indexing="ij")
    vals = np.ones(SHAPE) if objective is None else objective(x, y, z)
    objectives = {n: GridMap(name=n, spec=spec, data=vals * (k + 1)) for k, n in enumerate(("risk", "radio", "noise"))}
    h = np.zeros(SHAPE[:2]) if height is None else height
    o = np.zeros(SHAPE[:2]) if obstacle is None else obstacle
    frame = LocalFrame.from_bbox(west=-122.40, south=37.79, east=-122.3977, north=37.7914)
    return MapSet(frame=frame, spec=spec, objectives=objectives, height=GridMap(name="height", spec=spec, data=h),
                  obstacle=GridMap(name="obstacle", spec=spec, data=o), buildings=h > 0,
                  min_flight_height=min_flight_height)


def line_decision(ev: PathEvaluator, a, b) -> np.ndarray:
    """Control points evenly on the segment a→b (so the curve is that segment), as a decision row."""
    pts = np.linspace(a, b, ev.n_control)
    return pts[ev.free].reshape(1, -1)


def building_maps() -> MapSet:
    # One 40 x 40 m, 80 m tall block in the middle (x 80..120, y 60..100).
    b = np.zeros(SHAPE[:2], dtype=bool)
    b[20:31, 15:26] = True
    from scipy import ndimage
    obstacle = ndimage.distance_transform_edt(b).astype(np.float32)
    return make_maps(height=np.where(b, 80.0, 0.0), obstacle=obstacle)


def test_registry_order_is_the_shared_order() -> None:
    assert tuple(t.name for t in registry.OBJECTIVE_TERMS) == OBJECTIVES
    assert tuple(t.name for t in registry.CONSTRAINT_TERMS) == CONSTRAINTS
    assert registry.grid_maps() == ("risk", "radio", "noise")
    assert "energy" in registry.table()


def test_straight_line_through_constant_map_is_value_times_length() -> None:
    ev = PathEvaluator(make_maps(objective=lambda x, y, z: np.full(x.shape, 3.5)),
                       start=np.array([20.0, 20, 60]), goal=np.array([180.0, 140, 90]), n_control=7)
    assert ev.locked.size == 0 and ev.n_var == 15
    F, G = ev.evaluate(line_decision(ev, ev.start, ev.goal))
    length = np.linalg.norm(ev.goal - ev.start)
    np.testing.assert_allclose(F[0, [0, 1, 3]], 3.5 * length * np.array([1, 2, 3]), rtol=1e-9)
    np.testing.assert_allclose(F[0, 2], KINETIC + CE * (np.hypot(160, 120) + 10 * 30), rtol=1e-9)
    np.testing.assert_array_equal(G, 0.0)


def test_linear_map_against_its_exact_integral() -> None:
    f = lambda x, y, z: 1.0 + 0.02 * x + 0.05 * y + 0.1 * z  # noqa: E731  trilinear interpolation is exact for it
    ev = PathEvaluator(make_maps(objective=f), start=np.array([10.0, 150, 95]), goal=np.array([190.0, 10, 55]),
                       n_control=9)
    F, _ = ev.evaluate(line_decision(ev, ev.start, ev.goal))
    exact = np.linalg.norm(ev.goal - ev.start) * f(*(ev.start + ev.goal) / 2)   # linear: mean = midpoint value
    np.testing.assert_allclose(F[0, 0], exact, rtol=1e-7)   # float32 maps
    # A curved path: compare with a fine quadrature of the same curve (geomdl, 20 001 points); eq. 3
    # on 2 m chords of a tight random curve is that close, not closer (chords cut the bends).
    rng = np.random.default_rng(5)
    X = rng.uniform(ev.xl, ev.xu, (1, ev.n_var))
    X[0, 2::3] = rng.uniform(55, 95, ev.n_var // 3)
    F, _ = ev.evaluate(X)
    c = NURBS.Curve()
    c.degree, c.ctrlpts = 2, ev.control_points(X)[0].tolist()
    c.weights, c.knotvector = ev.weights.tolist(), utilities.generate_knot_vector(2, ev.n_control)
    pts = np.array(c.evaluate_list(np.linspace(0, 1, 20001).tolist()))
    v = f(*pts.T)
    ref = np.sum((v[1:] + v[:-1]) / 2 * np.linalg.norm(np.diff(pts, axis=0), axis=1))
    np.testing.assert_allclose(F[0, 0], ref, rtol=1e-3)


def test_energy_of_a_climb_cruise_descent_path() -> None:
    ev = PathEvaluator(make_maps(), start=np.array([20.0, 20, 0]), goal=np.array([180.0, 20, 0]), n_control=9)
    cruise = np.linspace([20.0, 20, 50], [180.0, 20, 50], 7)      # P1 .. P7, P1 and P7 locked
    X = cruise[1:-1].reshape(1, -1)
    F, G = ev.evaluate(X)
    # Monotone control coordinates → monotone curve: 160 m level, 50 m up, 50 m down exactly.
    np.testing.assert_allclose(F[0, 2], KINETIC + CE * (160 + 10 * 50 + 15 * 50), rtol=1e-10)
    np.testing.assert_allclose(F[0, 2], 12976.8, rtol=1e-10)
    np.testing.assert_array_equal(G, 0.0)
    s = ev.summary(X)
    np.testing.assert_allclose(s["energy_wh"], F[:, 2] / 3600)
    np.testing.assert_allclose(s["climb_m"], 50)
    np.testing.assert_allclose(s["descent_m"], 50)
    # 25 s up at 2 m/s, 160 m at 14 m/s, 50 s down at 1 m/s (the corners are rounded a little)
    np.testing.assert_allclose(s["flight_time_s"], 25 + 160 / 14 + 50, rtol=0.01)


def test_vertical_legs_are_locked_each_side_on_its_own() -> None:
    maps = make_maps()
    both = PathEvaluator(maps, start=np.array([20.0, 30, 0]), goal=np.array([180.0, 130, 10]), n_control=8)
    assert both.locked.tolist() == [1, 6] and both.free.tolist() == [2, 3, 4, 5] and both.n_var == 12
    np.testing.assert_array_equal(both.weights, [1, 100, 1, 1, 1, 1, 100, 1])
    X = np.full((2, both.n_var), 70.0)
    c = both.control_points(X)
    np.testing.assert_array_equal(c[:, 1], [[20, 30, 50]] * 2)
    np.testing.assert_array_equal(c[:, 6], [[180, 130, 50]] * 2)
    np.testing.assert_array_equal(both.decision_vector(c), X)
    # The legs are vertical: every sample below 0.9 z_min lies within 0.5 m of the start/goal column.
    pts = both.sample(X)
    low = pts[..., 2] < 45
    near_start = np.hypot(pts[..., 0] - 20, pts[..., 1] - 30)
    near_goal = np.hypot(pts[..., 0] - 180, pts[..., 1] - 130)
    assert low.any() and (np.minimum(near_start, near_goal)[low] < 0.5).all()

    only_goal = PathEvaluator(maps, start=np.array([20.0, 30, 60]), goal=np.array([180.0, 130, 0]), n_control=8)
    assert only_goal.locked.tolist() == [6] and only_goal.n_var == 15
    assert only_goal.weights[1] == 1 and only_goal.weights[6] == 100
    neither = PathEvaluator(maps, start=np.array([20.0, 30, 50]), goal=np.array([180.0, 130, 80]), n_control=8)
    assert neither.locked.size == 0 and neither.n_var == 18 and (neither.weights == 1).all()
    np.testing.assert_array_equal(neither.xu, np.tile([200, 160, 100], 6))
    np.testing.assert_array_equal(neither.xl, 0)


def test_inner_control_points_below_min_height_violate_g1() -> None:
    ev = PathEvaluator(make_maps(), start=np.array([20.0, 20, 0]), goal=np.array([180.0, 20, 0]), n_control=7)
    X = np.linspace([20.0, 20, 50], [180.0, 20, 50], 5)[1:-1].reshape(1, -1).repeat(3, axis=0)
    X[1, 2] = 30.0                      # one free point 20 m too low
    X[2, 2], X[2, 5] = 45.0, 10.0       # two: 5 + 40 m
    _, G = ev.evaluate(X)
    np.testing.assert_allclose(G[:, 0], [0.0, 20.0, 45.0])


def test_path_through_a_building_violates_g2_and_g3_one_around_it_does_not() -> None:
    ev = PathEvaluator(building_maps(), start=np.array([10.0, 80, 60]), goal=np.array([190.0, 80, 60]), n_control=9)
    through = line_decision(ev, ev.start, ev.goal)
    # Around: the same height, but the middle control points swing to y = 140 (40 m clear of the block).
    around = np.array([[10, 80, 60], [40, 100, 60], [60, 140, 60], [90, 150, 60], [110, 150, 60],
                       [140, 140, 60], [160, 100, 60], [175, 85, 60], [190, 80, 60]], dtype=float)
    over = line_decision(ev, ev.start + [0, 0, 40], ev.goal + [0, 0, 40])
    population = np.vstack([through, around[ev.free].reshape(1, -1), over])
    F, G = ev.evaluate(population)
    assert G[0, 1] > 0 and G[0, 2] > 0
    # Straight through at 60 m: the height map is read at the nearest node, so every sample whose
    # nearest node is in the block (x in [78, 122) m) is 20 m deep, and no other sample is.
    x = ev.sample(population)[0, :, 0]           # one sample count K for the population
    assert G[0, 1] == pytest.approx(20.0 * ((x >= 78.0) & (x < 122.0)).sum())
    np.testing.assert_array_equal(G[1], 0.0)
    assert G[2, 1] == 0 and G[2, 2] == 0 and G[2, 0] == 0
    assert np.isfinite(F).all()


def test_samples_lie_on_the_curve_and_are_equidistant() -> None:
    ev = PathEvaluator(make_maps(), start=np.array([12.0, 8, 0]), goal=np.array([170.0, 150, 0]), n_control=10)
    rng = np.random.default_rng(2)
    X = rng.uniform(ev.xl, ev.xu, (6, ev.n_var))
    X[:, 2::3] = rng.uniform(50, 100, (6, ev.n_var // 3))
    u = ev.sample_parameters(X)
    pts = ev.sample(X)
    assert u.shape == pts.shape[:2]
    control = ev.control_points(X)
    for p in range(6):
        c = NURBS.Curve()
        c.degree, c.ctrlpts = 2, control[p].tolist()
        c.weights, c.knotvector = ev.weights.tolist(), utilities.generate_knot_vector(2, ev.n_control)
        assert np.abs(np.array(c.evaluate_list(u[p].tolist())) - pts[p]).max() < 1e-9
    chords = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    assert chords.max() <= ev.spacing
    # one K for the population, set by the longest path
    lengths = chords.sum(axis=1)
    assert pts.shape[1] == ev.n_samples(lengths.max()) or abs(pts.shape[1] - ev.n_samples(lengths.max())) <= 1


def test_penalised_objectives_follow_eq_8() -> None:
    ev = PathEvaluator(make_maps(), start=np.array([20.0, 20, 0]), goal=np.array([180.0, 20, 0]), n_control=7)
    F = np.arange(8.0).reshape(2, 4)
    G = np.array([[0.0, 0, 0], [1.0, 2, 0.5]])
    np.testing.assert_allclose(ev.penalised(F, G), F + DEFAULT.penalty_xi * np.array([[0.0], [3.5]]))
    with pytest.raises(InputError):
        ev.penalised(F, G[:, :2])


def test_evaluation_counter_counts_rows() -> None:
    ev = PathEvaluator(make_maps(), start=np.array([20.0, 20, 60]), goal=np.array([180.0, 20, 60]), n_control=5)
    ev.evaluate(np.full((4, ev.n_var), 60.0))
    ev.evaluate(np.full(ev.n_var, 60.0))
    assert ev.n_evaluations == 5


@pytest.mark.parametrize("n_maps", [1, 2, 3, 5])
def test_grid_stack_matches_grid_map_sample(n_maps: int) -> None:
    rng = np.random.default_rng(n_maps)
    spec = GridSpec(resolution=RES, shape=SHAPE)
    maps = [GridMap(name=f"m{k}", spec=spec, data=rng.random(SHAPE)) for k in range(n_maps)]
    pts = rng.uniform([-10, -10, -10], [210, 170, 110], (500, 3))   # some outside: clamped
    got = GridStack(maps).sample(pts)
    assert got.shape == (500, n_maps)
    for k, m in enumerate(maps):
        np.testing.assert_allclose(got[:, k], m.sample(pts), rtol=1e-5, atol=1e-6)
    flat = [GridMap(name=f"f{k}", spec=spec, data=rng.random(SHAPE[:2])) for k in range(2)]
    got2 = GridStack(flat).sample(pts)
    for k, m in enumerate(flat):
        np.testing.assert_allclose(got2[:, k], m.sample(pts), rtol=1e-5, atol=1e-6)


def test_path_summary_of_a_known_polyline() -> None:
    pts = np.array([[[0.0, 0, 0], [0, 0, 50], [30, 40, 50], [30, 40, 0]]])
    s = path_summary(pts)
    np.testing.assert_allclose(s["length_m"], 150)
    np.testing.assert_allclose(s["horizontal_m"], 50)
    np.testing.assert_allclose(s["flight_time_s"], 25 + 50 / 14 + 50)
    np.testing.assert_allclose(s["energy_j"], KINETIC + CE * (50 + 500 + 750))


@pytest.mark.parametrize("X", [
    np.zeros((3, 14)),                      # wrong width (n_var = 15)
    np.zeros((3, 16)),
    np.zeros((2, 3, 5)),
    np.array([[np.nan] * 15]),
    np.vstack([np.full(15, 60.0), np.r_[np.full(14, 60.0), np.inf]]),
    [["a"] * 15],
])
def test_bad_decision_matrix_raises(X) -> None:
    ev = PathEvaluator(make_maps(), start=np.array([20.0, 20, 60]), goal=np.array([180.0, 20, 60]), n_control=7)
    with pytest.raises(InputError, match="decision matrix"):
        ev.evaluate(X)


@pytest.mark.parametrize("kwargs, match", [
    ({"start": np.array([20.0, 20]), "goal": np.array([180.0, 20, 0]), "n_control": 7}, "start"),
    ({"start": np.array([20.0, 20, 0]), "goal": np.array([180.0, 220, 0]), "n_control": 7}, "outside the box"),
    ({"start": np.array([np.nan, 20, 0]), "goal": np.array([180.0, 20, 0]), "n_control": 7}, "NaN"),
    ({"start": np.array([20.0, 20, 0]), "goal": np.array([180.0, 20, 0]), "n_control": 4}, "no free control"),
    ({"start": np.array([20.0, 20, 60]), "goal": np.array([180.0, 20, 0]), "n_control": 3}, "no free control"),
    ({"start": np.array([20.0, 20, 60]), "goal": np.array([180.0, 20, 0]), "n_control": 7.0}, "integer"),
])
def test_bad_evaluator_arguments_raise(kwargs, match) -> None:
    with pytest.raises(InputError, match=match):
        PathEvaluator(make_maps(), **kwargs)


def test_map_set_without_an_objective_map_raises() -> None:
    maps = make_maps()
    del maps.objectives["radio"]
    with pytest.raises(DataError, match="radio"):
        PathEvaluator(maps, start=np.array([20.0, 20, 60]), goal=np.array([180.0, 20, 60]), n_control=5)


def test_a_new_term_is_one_registry_row(monkeypatch: pytest.MonkeyPatch) -> None:
    # A fifth objective (path length) and a fourth constraint (ceiling at 90 m) as rows only.
    length = registry.Term("length", lambda b: b.components["length"], "m", "test")
    ceiling = registry.Term("ceiling", lambda b: np.clip(b.points[..., 2] - 90.0, 0, None).sum(axis=1), "m", "test")
    monkeypatch.setattr(registry, "OBJECTIVE_TERMS", registry.OBJECTIVE_TERMS + (length,))
    monkeypatch.setattr(registry, "CONSTRAINT_TERMS", registry.CONSTRAINT_TERMS + (ceiling,))
    ev = PathEvaluator(make_maps(), start=np.array([20.0, 20, 60]), goal=np.array([180.0, 20, 100]), n_control=5)
    F, G = ev.evaluate(line_decision(ev, ev.start, ev.goal))
    assert F.shape == (1, 5) and G.shape == (1, 4)
    np.testing.assert_allclose(F[0, 4], np.hypot(160, 40), rtol=1e-9)
    assert G[0, 3] > 0 and ev.penalised(F, G).shape == (1, 5)


def test_empty_population_gives_empty_results() -> None:
    ev = PathEvaluator(make_maps(), start=np.array([20.0, 20, 0]), goal=np.array([180.0, 20, 0]), n_control=7)
    F, G = ev.evaluate(np.zeros((0, ev.n_var)))
    assert F.shape == (0, 4) and G.shape == (0, 3) and ev.n_evaluations == 0


def test_evaluators_of_one_map_set_share_the_map_copies() -> None:
    import gc

    from missionplanner import evaluation
    maps = make_maps()
    a = PathEvaluator(maps, start=np.array([20.0, 20, 0]), goal=np.array([180.0, 20, 0]), n_control=7)
    b = PathEvaluator(maps, start=np.array([20.0, 20, 0]), goal=np.array([180.0, 20, 0]), n_control=12)
    assert a._grid_stack is b._grid_stack and a._surface_stack is b._surface_stack
    keys = [k for k, v in evaluation._STACKS.items() if v[0]() is maps]
    assert len(keys) == 1
    del a, b, maps
    gc.collect()
    assert keys[0] not in evaluation._STACKS
