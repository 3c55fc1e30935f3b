"""NURBS curves against geomdl, the reference implementation."""

from __future__ import annotations

import numpy as np
import pytest
from geomdl import NURBS, utilities

from missionplanner import curve
from missionplanner.errors import InputError


def _geomdl_points(control: np.ndarray, weights: np.ndarray, u: np.ndarray) -> np.ndarray:
    c = NURBS.Curve()
    c.degree = 2
    c.ctrlpts = control.tolist()
    c.weights = weights.tolist()
    c.knotvector = utilities.generate_knot_vector(2, len(control))
    return np.array(c.evaluate_list(u.tolist()))


def _random_weights(rng: np.random.Generator, n: int) -> np.ndarray:
    w = rng.uniform(0.5, 3.0, n)
    w[rng.random(n) < 0.3] = 100.0
    return w


@pytest.mark.parametrize("n", [3, 4, 5, 9, 15, 30])
def test_knots_match_geomdl(n: int) -> None:
    np.testing.assert_allclose(curve.clamped_uniform_knots(n), utilities.generate_knot_vector(2, n), atol=1e-15)


@pytest.mark.parametrize("n", [3, 6, 15])
def test_basis_is_a_partition_of_unity_and_matches_geomdl(n: int) -> None:
    from geomdl import helpers
    u = np.concatenate([[0.0, 1.0], np.random.default_rng(n).random(40)])
    N = curve.basis_matrix(n, u)
    assert N.shape == (u.size, n)
    np.testing.assert_allclose(N.sum(axis=1), 1.0, atol=1e-14)
    knots = utilities.generate_knot_vector(2, n)
    for k, uk in enumerate(u):
        span = helpers.find_span_linear(2, knots, n, uk)
        ref = np.zeros(n)
        ref[span - 2: span + 1] = helpers.basis_function(2, knots, span, uk)
        np.testing.assert_allclose(N[k], ref, atol=1e-14)


@pytest.mark.parametrize("n", [3, 4, 7, 15, 25])
def test_population_evaluation_matches_geomdl_incl_weight_100(n: int) -> None:
    rng = np.random.default_rng(n)
    control = rng.uniform(0.0, 2000.0, (6, n, 3))
    weights = _random_weights(rng, n)
    u = np.sort(np.concatenate([[0.0, 1.0], rng.random(200)]))
    shared = curve.evaluate_curves(control, weights, u)
    own_u = curve.evaluate_curves_at(control, weights, np.tile(u, (6, 1)))
    per_curve_w = curve.evaluate_curves(control, np.tile(weights, (6, 1)), u)
    for p in range(6):
        ref = _geomdl_points(control[p], weights, u)
        assert np.abs(shared[p] - ref).max() < 1e-9
        assert np.abs(own_u[p] - ref).max() < 1e-9
        assert np.abs(per_curve_w[p] - ref).max() < 1e-9


def test_per_curve_weights_and_parameters_match_geomdl() -> None:
    rng = np.random.default_rng(7)
    control = rng.uniform(-50.0, 50.0, (4, 8, 3))
    weights = np.stack([_random_weights(rng, 8) for _ in range(4)])
    u = rng.random((4, 30))
    pts = curve.evaluate_curves_at(control, weights, u)
    for p in range(4):
        assert np.abs(pts[p] - _geomdl_points(control[p], weights[p], u[p])).max() < 1e-9


def test_curve_is_clamped_to_end_points_and_single_curve_shape() -> None:
    control = np.array([[0.0, 0, 0], [5, 9, 1], [7, -3, 2], [10, 1, 4]])
    pts = curve.evaluate_curves(control, np.array([1, 100, 1, 1.0]), np.array([0.0, 1.0]))
    assert pts.shape == (2, 3)
    np.testing.assert_allclose(pts, control[[0, -1]], atol=1e-12)


def test_rational_basis_rows_sum_to_one() -> None:
    w = np.array([1.0, 100.0, 1.0, 1.0, 100.0, 1.0])
    R = curve.rational_basis(6, np.linspace(0, 1, 101), w)
    np.testing.assert_allclose(R.sum(axis=1), 1.0, atol=1e-14)
    assert (R >= 0).all()


def test_resample_equidistant_on_a_straight_polyline_is_exact() -> None:
    # Uneven vertices along a line: equidistant output is just linspace between the ends.
    t = np.array([0.0, 0.1, 0.15, 0.6, 1.0])
    line = np.stack([t * 30.0, t * 40.0, t * 0.0], axis=1)[None].repeat(2, axis=0)
    line[1] *= 2.0
    out = curve.resample_equidistant(line, 11)
    assert out.shape == (2, 11, 3)
    np.testing.assert_allclose(out[0], np.linspace([0, 0, 0], [30, 40, 0], 11), atol=1e-12)
    np.testing.assert_allclose(out[1], np.linspace([0, 0, 0], [60, 80, 0], 11), atol=1e-12)


def test_resample_equidistant_spacing_along_a_random_polyline() -> None:
    rng = np.random.default_rng(3)
    poly = np.cumsum(rng.normal(size=(5, 50, 3)), axis=1)
    out = curve.resample_equidistant(poly, 200)
    cum = curve.polyline_cumulative_length(poly)
    # Arc position of every output point along its own polyline, from the segment it falls in.
    for p in range(5):
        seg, frac = curve.arc_length_positions(cum[p:p + 1], 200)
        s = cum[p, seg[0]] + frac[0] * (cum[p, seg[0] + 1] - cum[p, seg[0]])
        np.testing.assert_allclose(np.diff(s), cum[p, -1] / 199, rtol=1e-9)
        np.testing.assert_allclose(out[p, [0, -1]], poly[p, [0, -1]], atol=1e-12)


def test_resample_parameters_put_points_on_the_curve() -> None:
    rng = np.random.default_rng(11)
    control = rng.uniform(0.0, 500.0, (3, 10, 3))
    weights = _random_weights(rng, 10)
    u_dense = curve.dense_parameters(10, weights, 4000)
    dense = curve.evaluate_curves(control, weights, u_dense)
    cum = curve.polyline_cumulative_length(dense)
    u = curve.resample_parameters(u_dense, cum, 300)
    assert np.all(np.diff(u, axis=1) >= 0)
    pts = curve.evaluate_curves_at(control, weights, u)
    for p in range(3):
        assert np.abs(pts[p] - _geomdl_points(control[p], weights, u[p])).max() < 1e-9
    chords = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    np.testing.assert_allclose(chords.max(axis=1), cum[:, -1] / 299, rtol=0.05)


def test_zero_length_curve_resamples_without_nan() -> None:
    out = curve.resample_equidistant(np.ones((1, 5, 3)), 4)
    np.testing.assert_allclose(out, 1.0)


@pytest.mark.parametrize("bad", [
    lambda: curve.basis_matrix(5, np.array([0.2, 1.5])),
    lambda: curve.basis_matrix(2, np.array([0.5])),
    lambda: curve.evaluate_curves(np.ones((2, 5, 2)), np.ones(5), np.array([0.5])),
    lambda: curve.evaluate_curves(np.ones((2, 5, 3)), np.ones(4), np.array([0.5])),
    lambda: curve.evaluate_curves(np.full((2, 5, 3), np.nan), np.ones(5), np.array([0.5])),
    lambda: curve.evaluate_curves(np.ones((2, 5, 3)), -np.ones(5), np.array([0.5])),
    lambda: curve.evaluate_curves(np.ones((2, 5, 3)), np.ones(5), np.array([np.nan])),
    lambda: curve.resample_equidistant(np.ones((2, 5, 3)), 1),
    lambda: curve.resample_equidistant(np.ones((5, 3)), 4),
])
def test_bad_input_raises_input_error(bad) -> None:
    with pytest.raises(InputError):
        bad()


def test_derivatives_match_geomdl_incl_weight_100() -> None:
    rng = np.random.default_rng(4)
    n = 9
    control = rng.uniform(0.0, 300.0, (n, 3))
    weights = _random_weights(rng, n)
    u = np.concatenate([[0.0, 1.0], rng.random(30)])
    c = NURBS.Curve()
    c.degree, c.ctrlpts = 2, control.tolist()
    c.weights, c.knotvector = weights.tolist(), utilities.generate_knot_vector(2, n)
    ref = np.array([c.derivatives(x, 1)[1] for x in u])
    got = curve.rational_basis_derivative(n, u, weights) @ control
    assert np.abs(got - ref).max() < 1e-9 * max(1.0, np.abs(ref).max())
    np.testing.assert_allclose(curve.basis_derivative_matrix(n, u).sum(axis=1), 0.0, atol=1e-12)


def test_hermite_parameters_space_samples_more_evenly_than_linear() -> None:
    # A take-off corner with weight 100 and a coarse dense grid: the speed changes 10x per interval.
    control = np.array([[[0.0, 0, 0], [0, 0, 50], [40, 0, 55], [80, 30, 60], [120, 30, 50], [160, 0, 50]]])
    w = np.array([1.0, 100, 1, 1, 1, 1])
    u_dense = curve.dense_parameters(6, w, 400)
    dense = curve.evaluate_curves(control, w, u_dense)
    cum = curve.polyline_cumulative_length(dense)
    speed = np.linalg.norm(curve.rational_basis_derivative(6, u_dense, w) @ control[0], axis=1)[None]
    spread = {}
    for name, kw in (("linear", {}), ("hermite", {"speed": speed})):
        u = curve.resample_parameters(u_dense, cum, 120, **kw)
        chords = np.linalg.norm(np.diff(curve.evaluate_curves_at(control, w, u), axis=1), axis=2)
        spread[name] = chords.max() / chords.mean() - 1.0
    assert spread["hermite"] < spread["linear"] and spread["hermite"] < 2e-3


def test_arc_length_positions_any_offset_and_repeated_vertices() -> None:
    cum = np.array([[5.0, 5.0, 6.0, 8.0, 8.0, 9.0]])       # starts at 5, two zero-length segments
    seg, frac = curve.arc_length_positions(cum, 5)
    s = cum[0, seg[0]] + frac[0] * (cum[0, seg[0] + 1] - cum[0, seg[0]])
    np.testing.assert_allclose(s, [5.0, 6.0, 7.0, 8.0, 9.0])
    with pytest.raises(InputError, match="non-decreasing"):
        curve.arc_length_positions(np.array([[0.0, 2.0, 1.0]]), 3)
