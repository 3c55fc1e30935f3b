"""The evaluation budget: one counter shared by the niches and the main population.

`EvaluationBudget` evaluates several pymoo populations in one vectorised call of the
`missionplanner.problem.PathProblem`, stores their objectives and constraint values on them, feeds
the Pareto archive, times the evaluation and moves the progress bar.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from missionplanner.archive import ParetoArchive
from missionplanner.progress import progress_bar


class EvaluationBudget:
    """Evaluation counter shared by the niches and the main population, with timing and progress.

    Parameters
    ----------
    problem
        A `missionplanner.problem.PathProblem` (anything with its ``evaluate_population``).
    total
        Evaluations allowed.
    progress
        Show a bar on stderr.
    archive
        Receives every evaluated batch when given.
    clock
        Times the evaluations (`seconds`).

    Examples
    --------
    A budget of 10 over a stand-in problem that scores each path by the sum of its variables; two
    populations of two paths go through in one call:

    >>> import numpy as np
    >>> from pymoo.core.population import Population
    >>> class Sums:
    ...     def evaluate_population(self, X):
    ...         F = X.sum(axis=1, keepdims=True)
    ...         return {"F": F, "raw_F": F, "raw_G": np.zeros((len(X), 0)), "feasible": np.ones(len(X), bool)}
    >>> budget = EvaluationBudget(Sums(), total=10)
    >>> a, b = Population.new("X", np.eye(2)), Population.new("X", np.full((2, 2), 2.0))
    >>> budget.evaluate([a, b])
    >>> budget.used, budget.left, b.get("F").ravel().tolist()
    (4, 6, [4.0, 4.0])
    >>> budget.close()
    """

    def __init__(self, problem: Any, total: int, progress: bool = False,
                 archive: ParetoArchive | None = None, *,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.problem, self.total, self.archive, self.clock = problem, total, archive, clock
        self.used = 0
        self.seconds = 0.0
        self.bar = progress_bar(total=total, desc="evolution", unit="eval", enabled=progress)

    @property
    def left(self) -> int:
        return self.total - self.used

    def evaluate(self, pops: Sequence[Any]) -> None:
        """Evaluate several pymoo populations in one vectorised call and store F (and G) on them."""
        sizes = [len(p) for p in pops]
        if sum(sizes) == 0:
            return
        X = np.vstack([p.get("X") for p in pops if len(p)])
        t0 = self.clock()
        out = self.problem.evaluate_population(X)
        self.seconds += self.clock() - t0
        self.used += X.shape[0]
        if self.archive is not None:
            self.archive.add(X, out["raw_F"], out["feasible"])
        self.bar.update(X.shape[0])
        at = 0
        for p, k in zip(pops, sizes, strict=True):
            if not k:
                continue
            sl = slice(at, at + k)
            at += k
            G = out["G"][sl] if "G" in out else np.zeros((k, 0))
            p.set("F", out["F"][sl], "G", G, "raw_F", out["raw_F"][sl], "raw_G", out["raw_G"][sl],
                  "raw_feasible", out["feasible"][sl])
            for ind in p:
                ind.evaluated.update(("F", "G", "H"))
                ind._CV = None  # pymoo caches CV; recompute from the G just set

    def close(self) -> None:
        self.bar.close()
