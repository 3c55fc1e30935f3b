"""The evaluator's local arc-length pre-pass: points and tangents at the dense parameters from the
three live basis functions per parameter equal the full rational-basis products."""

from __future__ import annotations

import numpy as np
import pytest
from planner_city import synthetic_maps

from missionplanner import curve
from missionplanner.evaluation import PathEvaluator


@pytest.fixture(scope="module")
def maps():
    return synthetic_maps()


@pytest.mark.parametrize(("n", "z0"), [(5, 0.0), (23, 0.0), (56, 60.0)])
def test_local_prepass_equals_the_dense_basis_product(maps, n, z0):
    ext = np.array(maps.spec.extent)
    # z0 = 0 locks both ends (weight 100 next to start and goal); 60 m locks neither
    ev = PathEvaluator(maps, start=ext * [0.1, 0.1, 0] + [0, 0, z0], goal=ext * [0.9, 0.8, 0] + [0, 0, z0],
                       n_control=n)
    rng = np.random.default_rng(n)
    X = rng.uniform(ev.xl, ev.xu, (7, ev.n_var))
    control = ev.control_points(X)
    dense, tangent = ev._dense_points(control)
    r = curve.rational_basis(n, ev.u_dense, ev.weights)
    dr = curve.rational_basis_derivative(n, ev.u_dense, ev.weights)
    want = np.einsum("mi,pic->mpc", r, control)
    want_t = np.einsum("mi,pic->mpc", dr, control)
    np.testing.assert_allclose(dense, want, rtol=0, atol=1e-9 * ext.max())
    np.testing.assert_allclose(tangent, want_t, rtol=1e-12, atol=1e-9 * np.abs(want_t).max())


def test_prepass_blocks_cover_every_dense_parameter(maps):
    ext = np.array(maps.spec.extent)
    ev = PathEvaluator(maps, start=ext * [0.1, 0.1, 0], goal=ext * [0.9, 0.8, 0], n_control=40)
    b = ev._span_bounds
    assert b[0] == 0 and b[-1] == ev.u_dense.size and (np.diff(b) >= 0).all()
