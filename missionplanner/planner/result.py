"""`PlanResult`, and the Pareto set a run reports: every path re-evaluated alone, filtered and sorted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.ancp import AncpResult
from missionplanner.objectives import CONSTRAINTS, OBJECTIVES
from missionplanner.problem import is_feasible
from missionplanner.seeding import Seed
from missionplanner.settings import Settings


@dataclass
class PlanResult:
    """Everything a planning run produced.

    Parameters
    ----------
    control
        ``(M, n_p, 3)`` control points of the M Pareto paths, local metres.
    points
        ``(M, K, 3)`` equidistant samples of each path, local metres.
    geodetic
        ``(M, K, 3)`` the samples as latitude, longitude (degrees), metres above ground.
    F
        ``(M, 4)`` objectives in `OBJECTIVES` order (energy in J), without penalty.
    G
        ``(M, 3)`` constraint violations in `CONSTRAINTS` order (0 = satisfied).
    feasible
        ``(M,)`` all three constraints satisfied.
    summary
        Per-path length, climb, descent (m), energy (J, Wh), flight time (s), arrays ``(M,)``.
    n_control
        n_p of every path.
    weights
        ``(n_p,)`` NURBS weights (100 on locked take-off/landing points).
    seeds
        The Dijkstra seeds with their fitted control points (used as population seeds unless
        ``standard``); ``seed_F``/``seed_G`` hold their evaluated objectives and violations.
    ancp
        The ANCP outcome and search trace.
    evaluations
        Path evaluations spent (niche evaluations included).
    timings
        Wall seconds per stage: ``grid``, ``seeds``, ``ancp``, ``evolution``, ``evaluation`` (part of
        evolution), ``total``.
    niching
        ``enabled``, ``generations`` (niche generations), ``merged_at`` (evaluations when merged, or
        None), ``still_niched`` (the budget ran out first), ``forced`` (merged by
        ``niche_stall_generations`` with one niche still infeasible), ``niches``.
    history
        One entry per generation: ``generation``, ``evaluations``, ``niched``, ``F`` (raw objectives of
        the population), ``feasible``.
    """

    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    algorithm: str
    standard: bool
    control: NDArray[np.float64]
    points: NDArray[np.float64]
    geodetic: NDArray[np.float64]
    F: NDArray[np.float64]
    G: NDArray[np.float64]
    feasible: NDArray[np.bool_]
    summary: dict[str, NDArray[np.float64]]
    n_control: int
    weights: NDArray[np.float64]
    seeds: list[Seed]
    seed_F: NDArray[np.float64]
    seed_G: NDArray[np.float64]
    ancp: AncpResult
    evaluations: int
    timings: dict[str, float]
    settings: Settings
    random_seed: int
    niching: dict[str, Any]
    history: list[dict[str, Any]] = field(default_factory=list)
    frame: Any = None

    @property
    def objectives(self) -> tuple[str, ...]:
        return OBJECTIVES

    def __len__(self) -> int:
        return int(self.F.shape[0])

    def as_dict(self, *, selected: int | None = None, include_points: bool = False,
                include_history: bool = False) -> dict[str, Any]:
        """Plain JSON-ready values (the CLI's ``--json`` object)."""
        pareto = []
        for i in range(len(self)):
            item: dict[str, Any] = {
                "F": self.F[i].tolist(), "G": self.G[i].tolist(), "feasible": bool(self.feasible[i]),
                "energy_wh": float(self.summary["energy_wh"][i]),
                "flight_time_s": float(self.summary["flight_time_s"][i]),
                "length_m": float(self.summary["length_m"][i]),
                "control": self.control[i].tolist()}
            if include_points:
                item["points"] = self.points[i].tolist()
                item["geodetic"] = self.geodetic[i].tolist()
            pareto.append(item)
        out: dict[str, Any] = {
            "objectives": list(OBJECTIVES), "constraints": list(CONSTRAINTS), "pareto": pareto,
            "selected": selected, "n_p": self.n_control, "weights": self.weights.tolist(),
            "evaluations": self.evaluations, "timings": dict(self.timings), "algorithm": self.algorithm,
            "standard": self.standard, "random_seed": self.random_seed, "niching": dict(self.niching),
            "start": self.start.tolist(), "goal": self.goal.tolist(),
            "seeds": [dict(s.as_dict(), F=self.seed_F[i].tolist(), G=self.seed_G[i].tolist())
                      for i, s in enumerate(self.seeds)],
            "ancp": {"n_control": self.ancp.n_control, "per_seed": self.ancp.per_seed,
                     "reached": self.ancp.reached, "tau": self.settings.ancp_tau,
                     "criterion": self.settings.ancp_normalisation, "vias_threshold": self.ancp.threshold},
            "settings": _jsonable(self.settings.as_dict()),
        }
        if include_history:
            out["history"] = [dict(h, F=np.asarray(h["F"]).tolist(),
                                   feasible=np.asarray(h["feasible"]).tolist()) for h in self.history]
        return out


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def _pareto_indices(raw_F: NDArray[np.float64], opt_F: NDArray[np.float64],
                    feasible: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Non-dominated feasible members by raw objectives; with none feasible, non-dominated by the
    values the algorithm ranked (penalised under eq. 8). Exact duplicates are kept once.

    Examples
    --------
    Of three feasible members the dominated one drops out; the exact duplicate is kept once:

    >>> import numpy as np
    >>> F = np.array([[1.0, 2.0], [2.0, 1.0], [3.0, 3.0], [1.0, 2.0]])
    >>> _pareto_indices(F, F, np.ones(4, dtype=bool)).tolist()
    [0, 1]
    """
    from missionplanner.metrics import non_dominated

    pool = np.flatnonzero(feasible) if feasible.any() else np.arange(len(raw_F))
    F = raw_F[pool] if feasible.any() else opt_F[pool]
    nd = pool[non_dominated(F)]
    _, first = np.unique(np.round(raw_F[nd], 9), axis=0, return_index=True)
    return np.sort(nd[first])


def fill_seed_values(evaluator: Any, seed_X: NDArray[np.float64], seed_F: NDArray[np.float64],
                     seed_G: NDArray[np.float64]) -> None:
    """Evaluate, in place, the seeds the run did not evaluate (NaN rows), outside the budget."""
    missing = np.isnan(seed_F).any(axis=1)
    if missing.any():
        # standard runs use the seeds only for n_p, and a population without niches may have lost a
        # seed to pymoo's duplicate elimination or the budget: evaluate those once for reference
        # (not counted, like the final re-evaluation of the Pareto set)
        sf, sg = evaluator.evaluate(seed_X[missing])
        evaluator.n_evaluations -= int(missing.sum())
        seed_F[missing], seed_G[missing] = sf, sg


def pareto_set(evaluator: Any, X: NDArray[np.float64], *, soft_constraints: bool
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Candidates ``X`` re-evaluated one by one, filtered again and sorted: ``X, F, G, feasible``.

    The evaluator samples a population with one K (set by its longest path), so values from inside a
    population depend slightly on the other members. Each path is re-evaluated alone (not counted
    in the budget) and the set is filtered again on those values, so F, G, the flags and the points
    all describe the same sampling.
    """
    own = [evaluator.evaluate(X[i:i + 1]) for i in range(len(X))]
    evaluator.n_evaluations -= len(X)
    F = np.vstack([f for f, _ in own])
    G = np.vstack([g for _, g in own])
    feas = is_feasible(G)
    keep = _pareto_indices(F, evaluator.penalised(F, G) if soft_constraints else F, feas)
    X, F, G, feas = X[keep], F[keep], G[keep], feas[keep]
    order = np.lexsort(F.T[::-1])  # deterministic order: by risk, then radio, ...
    return X[order], F[order], G[order], feas[order]


def infeasible_reason(result: PlanResult) -> str:
    """Why no Pareto path is feasible, from the least violating path's constraint values."""
    G = np.asarray(result.G, dtype=float)
    best = int(np.argmin(np.clip(G, 0, None).sum(axis=1)))
    broken = [f"{name} by {G[best, k]:.3g}" for k, name in enumerate(CONSTRAINTS) if G[best, k] > 0]
    what = {"min_height": "dips below the minimum flight height", "height_map": "passes below a roof",
            "obstacle_map": "drifts into a building"}
    hints = ", ".join(what.get(name, name) for k, name in enumerate(CONSTRAINTS) if G[best, k] > 0)
    return (f"no feasible path: all {len(G)} Pareto paths break a constraint; the least violating "
            f"(#{best}) {hints} ({', '.join(broken)}). A goal or start walled in by buildings taller than the "
            "box top cannot be reached: raise --top, move the point, or give more --evaluations")
