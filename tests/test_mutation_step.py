"""The grid-scaled mutation step (``mutation="grid_gaussian"``, the authors' code) against Table 1's
polynomial mutation, the default."""

from __future__ import annotations

import numpy as np
import pytest
from pymoo.core.problem import Problem
from pymoo.operators.mutation.pm import PM

from missionplanner.planner import grid_gaussian_mutation, make_algorithm
from missionplanner.settings import DEFAULT


class _Box(Problem):
    def __init__(self, n_points: int) -> None:
        super().__init__(n_var=3 * n_points, n_obj=1, xl=0.0, xu=np.tile([2000.0, 2000.0, 300.0], n_points))


def test_steps_are_one_map_cell_per_axis():
    problem = _Box(20)
    x = np.tile([1000.0, 1000.0, 150.0], 20)[None].repeat(2000, axis=0)
    op = grid_gaussian_mutation((4.0, 4.0, 10.0), prob_var=1.0)
    step = op._do(problem, x, random_state=np.random.default_rng(0)) - x
    sd = step.reshape(-1, 3).std(axis=0)
    np.testing.assert_allclose(sd, [4.0, 4.0, 10.0], rtol=0.02)     # 40,000 draws per axis: ±1 %


def test_only_a_share_prob_var_of_the_variables_moves_and_bounds_hold():
    problem = _Box(10)
    x = np.zeros((5000, 30))                                           # on the lower bound
    op = grid_gaussian_mutation((4.0, 4.0, 10.0), prob_var=0.1)
    out = op._do(problem, x, random_state=np.random.default_rng(1))
    assert (out >= 0).all()
    # a variable moves with probability 0.1; half of those moves point into the box (the rest are clipped)
    assert (out > 0).mean() == pytest.approx(0.05, abs=0.005)


def test_table_1_operators_stay_the_default():
    assert DEFAULT.mutation == "pm"
    assert isinstance(make_algorithm("nsga3", pop_size=20, n_var=9).mating.mutation, PM)
    alg = make_algorithm("rvea", pop_size=20, n_var=9, settings=DEFAULT.replace(mutation="grid_gaussian"))
    assert type(alg.mating.mutation).__name__ == "GridGaussianMutation"
    with pytest.raises(ValueError, match="mutation"):
        DEFAULT.replace(mutation="gauss")


def test_a_plan_runs_with_the_grid_step():
    from planner_city import GOAL, START, synthetic_maps

    from missionplanner.planner import plan_path

    s = DEFAULT.replace(population=20, evaluations=80, mutation="grid_gaussian")
    r = plan_path(synthetic_maps(), start=START, goal=GOAL, settings=s)
    assert r.settings.mutation == "grid_gaussian"
    assert r.history and r.history[-1]["evaluations"] == r.evaluations <= 80
