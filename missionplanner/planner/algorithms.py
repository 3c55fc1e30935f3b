"""The algorithm factory: NSGA-III, RVEA and SMS-EMOA (pymoo) with the paper's operators (Table 1).

SBX crossover (η, p) and polynomial mutation (η, 1 / n_var) by default; ``settings.mutation =
"grid_gaussian"`` swaps in the authors' code's Gaussian step of one map cell. NSGA-III and RVEA get
Das–Dennis reference directions sized to the population.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import InputError
from missionplanner.objectives import OBJECTIVES
from missionplanner.settings import DEFAULT, Settings

ALGORITHMS = ("nsga3", "rvea", "smsemoa")


def algorithm_key(name: str) -> str:
    """The `ALGORITHMS` key of a name as users type it (``NSGA-3`` → ``nsga3``, ``sms_emoa`` → ``smsemoa``).

    Raises
    ------
    InputError
        For an unknown algorithm name.
    """
    key = name.lower().replace("-", "").replace("_", "")
    if key not in ALGORITHMS:
        raise InputError(f"unknown algorithm {name!r}: choose one of {', '.join(ALGORITHMS)}")
    return key


def reference_directions(n_obj: int, pop_size: int) -> NDArray[np.float64]:
    """Das–Dennis directions with the largest partition count whose number of directions does not
    exceed the population (4 objectives, population 100: 6 partitions, 84 directions)."""
    return _reference_directions(n_obj, pop_size).copy()


@lru_cache(maxsize=16)
def _reference_directions(n_obj: int, pop_size: int) -> NDArray[np.float64]:
    from pymoo.util.ref_dirs import get_reference_directions

    p = 1
    while math.comb(p + 1 + n_obj - 1, n_obj - 1) <= pop_size:
        p += 1
    return get_reference_directions("das-dennis", n_obj, n_partitions=p)


def grid_gaussian_mutation(cell: Sequence[float], *, prob_var: float) -> Any:
    """The authors' code's mutation (VIAS ``mutGaussian``): each variable, with probability
    ``prob_var``, moves by a Gaussian step of σ = one map cell of its axis (x, y, z of every free
    control point in turn), clipped to the bounds. pymoo's bounded polynomial mutation scales its step
    to the variable's whole range instead (≈ 90 m on a 2 km box against 20–30 m street canyons).

    Parameters
    ----------
    cell
        σ per axis, metres (``settings.resolution``).
    prob_var
        Probability that one variable is mutated (Table 1: 1 / n_var).
    """
    from pymoo.core.mutation import Mutation
    from pymoo.operators.repair.to_bound import set_to_bounds_if_outside

    sigma_axis = np.asarray(cell, dtype=float).reshape(3)

    class GridGaussianMutation(Mutation):
        def _do(self, problem: Any, X: Any, *args: Any, random_state: Any = None, **kwargs: Any) -> Any:
            rng = random_state if random_state is not None else np.random.default_rng()
            x = np.asarray(X, dtype=float)
            sigma = np.tile(sigma_axis, x.shape[1] // 3)
            hit = rng.random(x.shape) < prob_var
            step = rng.normal(size=x.shape) * sigma[None, :]
            return set_to_bounds_if_outside(np.where(hit, x + step, x), problem.xl, problem.xu)

    return GridGaussianMutation(prob=1.0, prob_var=prob_var)


def make_algorithm(name: str, *, pop_size: int, n_var: int, settings: Settings = DEFAULT,
                   sampling: Any = None) -> Any:
    """A pymoo algorithm with the paper's operators: SBX (η, p) and polynomial mutation (η, 1/n_var).

    Parameters
    ----------
    name
        An `ALGORITHMS` name as users type it (see `algorithm_key`).
    pop_size
        Population size (NSGA-III and RVEA get Das–Dennis directions of at most that many).
    n_var
        Decision variables (polynomial mutation's default probability is 1 / n_var).
    settings
        ``sbx_eta``, ``sbx_prob``, ``pm_eta``, ``pm_prob``, ``mutation``, ``resolution``.
    sampling
        Initial population (array or pymoo population); pymoo's random sampling when None.

    Returns
    -------
    pymoo.core.algorithm.Algorithm
        Not set up yet (``setup`` takes the problem, termination and seed).

    Raises
    ------
    InputError
        For an unknown algorithm name.

    Examples
    --------
    >>> from missionplanner.settings import DEFAULT
    >>> alg = make_algorithm("NSGA-3", pop_size=8, n_var=12, settings=DEFAULT)
    >>> type(alg).__name__, alg.pop_size, len(alg.ref_dirs)
    ('NSGA3', 8, 4)
    >>> algorithm_key("sms_emoa")
    'smsemoa'
    """
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM

    key = algorithm_key(name)
    prob_var = settings.pm_prob if settings.pm_prob is not None else 1.0 / n_var
    if settings.mutation == "grid_gaussian":
        mutation: Any = grid_gaussian_mutation(settings.resolution, prob_var=prob_var)
    else:
        mutation = PM(eta=settings.pm_eta, prob=1.0, prob_var=prob_var)
    kw: dict[str, Any] = {
        "pop_size": pop_size,
        "crossover": SBX(eta=settings.sbx_eta, prob=settings.sbx_prob),
        "mutation": mutation,
        "eliminate_duplicates": True,
    }
    if sampling is not None:
        kw["sampling"] = sampling
    if key == "nsga3":
        import contextlib
        import io

        from pymoo.algorithms.moo.nsga3 import NSGA3

        # pymoo prints a warning on stdout when a (niche) population is smaller than the 4 unit
        # directions. Small niches are by design (population / seeds), and stdout is the CLI's JSON
        # channel: the warning is swallowed (the CLI says itself when the budget is below the population)
        with contextlib.redirect_stdout(io.StringIO()):
            return NSGA3(ref_dirs=reference_directions(len(OBJECTIVES), pop_size), **kw)
    if key == "rvea":
        from pymoo.algorithms.moo.rvea import RVEA

        return RVEA(ref_dirs=reference_directions(len(OBJECTIVES), pop_size), **kw)
    from pymoo.algorithms.moo.sms import SMSEMOA

    return SMSEMOA(**kw)
