"""The Pareto archive: non-dominated, feasible only, duplicates once, order of batches irrelevant."""

from __future__ import annotations

import numpy as np

from missionplanner.archive import ParetoArchive
from missionplanner.metrics import non_dominated


def test_archive_equals_the_non_dominated_set_of_all_feasible_batches():
    rng = np.random.default_rng(4)
    X = rng.random((300, 5))
    F = rng.random((300, 4))
    feas = rng.random(300) > 0.3
    a = ParetoArchive()
    for sl in np.array_split(np.arange(300), 7):
        a.add(X[sl], F[sl], feas[sl])
    pool = np.flatnonzero(feas)
    expect = pool[non_dominated(F[pool])]
    assert sorted(map(tuple, a.F)) == sorted(map(tuple, F[expect]))
    # each archived X belongs to its F
    rows = {tuple(F[i]): tuple(X[i]) for i in expect}
    assert all(rows[tuple(f)] == tuple(x) for f, x in zip(a.F, a.X, strict=True))


def test_infeasible_and_duplicates_stay_out():
    a = ParetoArchive()
    a.add(np.zeros((2, 1)), np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([False, True]))
    a.add(np.ones((1, 1)), np.array([[1.0, 1.0]]), np.array([True]))
    a.add(np.zeros((0, 1)), np.zeros((0, 2)), np.zeros(0, dtype=bool))
    assert len(a) == 1 and a.F.tolist() == [[1.0, 1.0]]

