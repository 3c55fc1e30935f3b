"""The pymoo problem of the planner: decision vector = the free inner control points (eq. 1), one
vectorised `PathEvaluator.evaluate` call per population.

With ``soft_constraints=True`` (the paper's eq. 8, default) pymoo sees four penalised objectives and
no constraints; with ``False`` it sees the raw objectives and the three violation columns as
inequality constraints (G ≤ 0 feasible) and applies its own feasibility-first rules.
"""

from __future__ import annotations

from typing import Any, NotRequired, TypedDict

import numpy as np
from numpy.typing import NDArray
from pymoo.core.problem import Problem

from missionplanner.objectives import CONSTRAINTS, OBJECTIVES

# Violations below this count as satisfied: a sample exactly on the ground or a roof can come out of
# the curve evaluation 1e-13 m too low.
FEASIBILITY_TOLERANCE = 1e-9


class PopulationValues(TypedDict):
    """What `PathProblem.evaluate_population` returns, one row per individual."""

    F: NDArray[np.float64]
    """The objectives pymoo ranks by: penalised (eq. 8) in soft mode, raw otherwise."""
    G: NotRequired[NDArray[np.float64]]
    """The violations pymoo sees as constraints; raw mode only."""
    raw_F: NDArray[np.float64]
    raw_G: NDArray[np.float64]
    feasible: NDArray[np.bool_]


class PathProblem(Problem):
    """Many-objective path problem over a `missionplanner.evaluation.PathEvaluator`.

    Parameters
    ----------
    evaluator
        Evaluates whole populations; its bounds ``xl``/``xu`` are the problem's bounds.
    soft_constraints
        Optimise eq. 8 (penalised objectives, no pymoo constraints) or raw F with G.

    Notes
    -----
    Every evaluation also keeps the raw F and G, so `evaluate_population` gives the planner both the
    values pymoo ranks by and the ones reported to the user.

    Examples
    --------
    The evaluator of `missionplanner.evaluation.PathEvaluator`'s example (a two-building block), one
    feasible path and one whose free control point is 30 m below the minimum flight height:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> from missionplanner.evaluation import PathEvaluator
    >>> ev = PathEvaluator(maps, start=np.array([10.0, 10, 0]), goal=np.array([210.0, 210, 0]), n_control=5)
    >>> problem = PathProblem(ev)
    >>> problem.n_var, problem.n_obj, problem.n_ieq_constr        # eq. 8: no pymoo constraints
    (3, 4, 0)
    >>> out = problem.evaluate_population(np.array([[110.0, 150, 100], [56, 100, 20]]))
    >>> out["feasible"].tolist(), (out["F"] - out["raw_F"])[:, 0].tolist()   # ξ = 1e6 times g1 = 30 m
    ([True, False], [0.0, 30000000.0])
    >>> PathProblem(ev, soft_constraints=False).n_ieq_constr
    3
    >>> tmp.cleanup()
    """

    def __init__(self, evaluator: Any, *, soft_constraints: bool = True, max_groups: int = 3) -> None:
        self.path_evaluator = evaluator
        self.soft_constraints = bool(soft_constraints)
        self.max_groups = int(max_groups)
        super().__init__(n_var=int(evaluator.n_var), n_obj=len(OBJECTIVES),
                         n_ieq_constr=0 if soft_constraints else len(CONSTRAINTS),
                         xl=np.asarray(evaluator.xl, dtype=float), xu=np.asarray(evaluator.xu, dtype=float))

    @property
    def n_evaluations(self) -> int:
        return int(self.path_evaluator.n_evaluations)

    def evaluate_population(self, X: NDArray[np.floating]) -> PopulationValues:
        """Evaluate a population once.

        Returns
        -------
        PopulationValues
            ``F`` and (raw mode) ``G`` as pymoo should see them, plus ``raw_F``, ``raw_G`` and
            ``feasible`` (all violations zero).
        """
        X = np.asarray(X, dtype=float)
        F = np.empty((len(X), len(OBJECTIVES)))
        G = np.empty((len(X), len(CONSTRAINTS)))
        for rows in self.length_groups(X):
            F[rows], G[rows] = self.path_evaluator.evaluate(X[rows])
        out: PopulationValues = {"F": self.path_evaluator.penalised(F, G) if self.soft_constraints else F,
                                 "raw_F": F, "raw_G": G, "feasible": is_feasible(G)}
        if not self.soft_constraints:
            out["G"] = G
        return out

    def length_groups(self, X: NDArray[np.floating]) -> list[NDArray[np.int64]]:
        """Split a population into at most ``max_groups`` groups of similar control-polygon length.

        The evaluator samples a whole batch with one K, set by its longest path; one long, wiggly
        offspring (SF: 5 km against a median of 2 km) would multiply everybody's samples. Sorting by
        the control polygon's length (an upper bound of the curve's) and cutting where
        Σ size × longest is smallest halves the samples of a typical generation; each group is still
        one vectorised call.
        """
        n = len(X)
        if n < 8 or self.max_groups < 2:
            return [np.arange(n)]
        c = self.path_evaluator.control_points(X)
        length = np.linalg.norm(np.diff(c, axis=1), axis=2).sum(axis=1)
        order = np.argsort(length, kind="stable")
        L = length[order]
        # a call has a fixed cost; count it as this many paths of median length
        overhead = 0.1 * n * float(np.median(L))
        best_cost, best_cuts = n * L[-1], []
        i = np.arange(1, n)
        one = i * L[i - 1] + (n - i) * L[-1] + overhead
        k = int(np.argmin(one))
        if one[k] < best_cost:
            best_cost, best_cuts = float(one[k]), [int(i[k])]
        if self.max_groups >= 3:
            a, b = np.meshgrid(i, i, indexing="ij")
            ok = a < b
            two = np.where(ok, a * L[a - 1] + (b - a) * L[b - 1] + (n - b) * L[-1] + 2 * overhead, np.inf)
            k2 = np.unravel_index(int(np.argmin(two)), two.shape)
            if two[k2] < best_cost:
                best_cuts = [int(a[k2]), int(b[k2])]
        return [order[lo:hi] for lo, hi in zip([0, *best_cuts], [*best_cuts, n], strict=True)]

    def _evaluate(self, X: NDArray[np.floating], out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        res = self.evaluate_population(X)
        out["F"] = res["F"]
        if not self.soft_constraints:
            out["G"] = res["G"]


def is_feasible(G: NDArray[np.floating]) -> NDArray[np.bool_]:
    """Rows of violations that are all (numerically) zero."""
    return np.asarray(~(np.asarray(G) > FEASIBILITY_TOLERANCE).any(axis=1))
