"""The Pareto archive: every non-dominated feasible path a run has evaluated.

A many-objective algorithm's final population is not the best it has seen: RVEA keeps one member per
active reference vector (about 20 of 100 with four objectives here), and NSGA-III and SMS-EMOA may drop
a non-dominated path to keep the population spread. The operator wants every trade-off found, so the
planner offers the union of all feasible non-dominated evaluations (setting ``pareto_archive``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from missionplanner.metrics import non_dominated


class ParetoArchive:
    """Non-dominated feasible decision vectors and their raw objectives, updated per evaluation batch.

    Exact duplicates (same objectives to 1e-9) are kept once. Infeasible paths are never archived.

    Examples
    --------
    Two batches; the second path dominates both of the first:

    >>> import numpy as np
    >>> a = ParetoArchive()
    >>> a.add(np.array([[0.0], [1.0]]), np.array([[1.0, 2.0], [2.0, 1.0]]), np.array([True, True]))
    >>> a.add(np.array([[2.0]]), np.array([[0.5, 0.5]]), np.array([True]))
    >>> a.F.tolist()
    [[0.5, 0.5]]
    """

    def __init__(self) -> None:
        self.X: NDArray[np.float64] = np.empty((0, 0))
        self.F: NDArray[np.float64] = np.empty((0, 0))

    def __len__(self) -> int:
        return int(self.F.shape[0])

    def add(self, X: NDArray[np.floating], F: NDArray[np.floating], feasible: NDArray[np.bool_]) -> None:
        """Merge one evaluated batch.

        Parameters
        ----------
        X
            ``(n, n_var)`` decision vectors.
        F
            ``(n, n_obj)`` raw objectives.
        feasible
            ``(n,)`` whether each path meets every constraint.
        """
        keep = np.asarray(feasible, dtype=bool)
        if not keep.any():
            return
        xs = np.asarray(X, dtype=np.float64)[keep]
        fs = np.asarray(F, dtype=np.float64)[keep]
        if len(self):
            xs = np.vstack([self.X, xs])
            fs = np.vstack([self.F, fs])
        nd = non_dominated(fs)
        _, first = np.unique(np.round(fs[nd], 9), axis=0, return_index=True)
        nd = np.sort(nd[first])
        self.X, self.F = xs[nd], fs[nd]
