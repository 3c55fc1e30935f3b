"""The pymoo problem of the planner: decision vector = the free inner control points (eq. 1), one
vectorised `PathEvaluator.evaluate` call per population.

With ``soft_constraints=True`` (the paper's eq. 8, default) pymoo sees four penalised objectives and
no constraints; with ``False`` it sees the raw objectives and the three violation columns as
inequality constraints (G ≤ 0 feasible) and applies its own feasibility-first rules.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymoo.core.problem import Problem

from missionplanner.objectives import CONSTRAINTS, OBJECTIVES

# Violations below this count as satisfied: a sample exactly on the ground or a roof can come out of
# the curve evaluation 1e-13 m too low.
FEASIBILITY_TOLERANCE = 1e-9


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
    """

    def __init__(self, evaluator: Any, *, soft_constraints: bool = True) -> None:
        self.path_evaluator = evaluator
        self.soft_constraints = bool(soft_constraints)
        super().__init__(n_var=int(evaluator.n_var), n_obj=len(OBJECTIVES),
                         n_ieq_constr=0 if soft_constraints else len(CONSTRAINTS),
                         xl=np.asarray(evaluator.xl, dtype=float), xu=np.asarray(evaluator.xu, dtype=float))

    @property
    def n_evaluations(self) -> int:
        return int(self.path_evaluator.n_evaluations)

    def evaluate_population(self, X: NDArray[np.floating]) -> dict[str, NDArray[np.float64]]:
        """Evaluate a population once.

        Returns
        -------
        dict
            ``F`` and (raw mode) ``G`` as pymoo should see them, plus ``raw_F``, ``raw_G`` and
            ``feasible`` (all violations zero).
        """
        F, G = self.path_evaluator.evaluate(np.asarray(X, dtype=float))
        out = {"raw_F": F, "raw_G": G, "feasible": is_feasible(G)}
        if self.soft_constraints:
            out["F"] = self.path_evaluator.penalised(F, G)
        else:
            out["F"] = F
            out["G"] = G
        return out

    def _evaluate(self, X: NDArray[np.floating], out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        res = self.evaluate_population(X)
        out["F"] = res["F"]
        if not self.soft_constraints:
            out["G"] = res["G"]


def is_feasible(G: NDArray[np.floating]) -> NDArray[np.bool_]:
    """Rows of violations that are all (numerically) zero."""
    return ~(np.asarray(G) > FEASIBILITY_TOLERANCE).any(axis=1)
