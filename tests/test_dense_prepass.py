"""The evaluator's local arc-length pre-pass and its chunked sampling equal the dense formulation.

The reference below is the evaluator as it was before issue 19's speed-up: points and tangents of
every path at the dense parameters from the full (M × n_control) rational basis, their chords and
speeds, then the public `curve.resample_parameters` and `curve.evaluate_curves_at` on the whole
population at once. The pre-pass now multiplies only the three live basis functions per parameter,
span by span, and samples the population chunk by chunk; only rounding may differ.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from planner_city import synthetic_maps

from missionplanner import curve
from missionplanner import evaluation as evaluation_mod
from missionplanner.evaluation import PathEvaluator


def _dense_reference(ev: PathEvaluator, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative chord length and speed (P, M) from the dense rational-basis products."""
    r = curve.rational_basis(ev.n_control, ev.u_dense, ev.weights)
    dr = curve.rational_basis_derivative(ev.n_control, ev.u_dense, ev.weights)
    dense = np.einsum("mi,pic->pmc", r, control)
    tangent = np.einsum("mi,pic->pmc", dr, control)
    cum = curve.polyline_cumulative_length(dense)
    return cum, np.linalg.norm(tangent, axis=2)


def _sample_reference(ev: PathEvaluator, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parameters and points (P, K[, 3]) as the dense evaluator computed them."""
    cum, speed = _dense_reference(ev, control)
    k = ev.n_samples(float(cum[:, -1].max()))
    u = curve.resample_parameters(ev.u_dense, cum, k, speed=speed)
    points = curve.evaluate_curves_at(control, ev.weights, u)
    for _ in range(3):
        worst = float(np.linalg.norm(np.diff(points, axis=1), axis=2).max())
        if worst <= ev.spacing:
            break
        k = int(math.ceil((k - 1) * worst / ev.spacing * (1.0 + evaluation_mod._LENGTH_MARGIN))) + 1
        u = curve.resample_parameters(ev.u_dense, cum, k, speed=speed)
        points = curve.evaluate_curves_at(control, ev.weights, u)
    return u, points


@pytest.fixture(scope="module")
def maps():
    return synthetic_maps()


def _population(ev: PathEvaluator, rng: np.random.Generator, size: int) -> np.ndarray:
    X = rng.uniform(ev.xl, ev.xu, (size, ev.n_var))
    free = X.reshape(size, -1, 3)
    free[1] = free[1, :1]                     # every free point the same: repeated control points
    free[2, 1::2] = free[2, 0::2][: free[2, 1::2].shape[0]]      # pairs of coincident control points
    free[3] = ev.start + (ev.goal - ev.start) * np.linspace(0, 1, free.shape[1])[:, None]   # a straight line
    return free.reshape(size, -1)


@pytest.mark.parametrize(("n", "z0"), [(5, 0.0), (5, 60.0), (23, 0.0), (56, 60.0), (80, 0.0)])
def test_local_prepass_equals_the_dense_basis_product(maps, n, z0):
    ext = np.array(maps.spec.extent)
    # z0 = 0 locks both ends (weight 100 next to start and goal: clamped, heavy ends); 60 m locks neither
    ev = PathEvaluator(maps, start=ext * [0.1, 0.1, 0] + [0, 0, z0], goal=ext * [0.9, 0.8, 0] + [0, 0, z0],
                       n_control=n)
    control = ev.control_points(_population(ev, np.random.default_rng(n), 7))
    cum, speed = ev._arc_lengths(control)
    want_cum, want_speed = _dense_reference(ev, control)
    assert cum.shape == want_cum.shape == (7, ev.u_dense.size)
    assert (cum[:, 0] == 0).all() and (np.diff(cum, axis=1) >= 0).all()
    np.testing.assert_allclose(cum, want_cum, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(speed, want_speed, rtol=1e-10, atol=1e-9 * want_speed.max())


@pytest.mark.parametrize(("n", "z0"), [(5, 0.0), (23, 60.0), (56, 0.0), (80, 60.0)])
def test_chunked_sampling_equals_the_dense_formulation(maps, n, z0, monkeypatch):
    ext = np.array(maps.spec.extent)
    ev = PathEvaluator(maps, start=ext * [0.1, 0.1, 0] + [0, 0, z0], goal=ext * [0.9, 0.8, 0] + [0, 0, z0],
                       n_control=n)
    control = ev.control_points(_population(ev, np.random.default_rng(100 + n), 9))
    monkeypatch.setattr(evaluation_mod, "_CHUNK_SAMPLES", 1000)   # several chunks, one path each
    _, u, points, seg = ev._sample(control)
    want_u, want_points = _sample_reference(ev, control)
    assert u.shape == want_u.shape and points.shape == want_points.shape
    np.testing.assert_allclose(u, want_u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(points, want_points, rtol=0, atol=1e-9 * ext.max())
    np.testing.assert_allclose(seg, np.linalg.norm(np.diff(want_points, axis=1), axis=2), rtol=1e-9, atol=1e-9)


def test_a_zero_length_path_samples_as_before(maps):
    ext = np.array(maps.spec.extent)
    here = ext * [0.5, 0.5, 0] + [0, 0, 60.0]
    ev = PathEvaluator(maps, start=here, goal=here, n_control=6)
    X = np.tile(here, (2, ev.free.size))
    X[1, :3] += [30.0, 0, 0]                                        # one path with a loop
    control = ev.control_points(X)
    _, u, points, _ = ev._sample(control)
    want_u, want_points = _sample_reference(ev, control)
    np.testing.assert_allclose(u, want_u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(points, want_points, rtol=0, atol=1e-9)


def test_evaluation_by_chunks_equals_one_batch(maps, monkeypatch):
    """The terms are per path: F and G do not depend on how the population is chunked."""
    ext = np.array(maps.spec.extent)
    ev = PathEvaluator(maps, start=ext * [0.1, 0.1, 0], goal=ext * [0.9, 0.8, 0], n_control=12)
    X = np.random.default_rng(7).uniform(ev.xl, ev.xu, (11, ev.n_var))
    F, G = ev.evaluate(X)
    monkeypatch.setattr(evaluation_mod, "_CHUNK_SAMPLES", 1)
    F1, G1 = ev.evaluate(X)
    monkeypatch.setattr(evaluation_mod, "_CHUNK_SAMPLES", 10 ** 9)
    F2, G2 = ev.evaluate(X)
    for f, g in ((F1, G1), (F2, G2)):
        np.testing.assert_allclose(f, F, rtol=1e-13)
        np.testing.assert_allclose(g, G, rtol=1e-13, atol=1e-9)
        assert np.array_equal(g > 0, G > 0)


def test_prepass_blocks_cover_every_dense_parameter(maps):
    ext = np.array(maps.spec.extent)
    ev = PathEvaluator(maps, start=ext * [0.1, 0.1, 0], goal=ext * [0.9, 0.8, 0], n_control=40)
    b = ev._span_bounds
    assert b[0] == 0 and b[-1] == ev.u_dense.size and (np.diff(b) >= 0).all()
