"""Quality of Pareto sets (paper V-A4): hypervolume, GD and IGD through pymoo's indicators, on one
shared normalisation so that runs of the same scenario are comparable.

The paper normalises per scenario: objectives are scaled to [0, 1] by the ideal and nadir points of
all sets being compared (``common_bounds``), the HV reference point sits just beyond the nadir
(1.1 in every objective), and HV values are then reported relative to the best and worst run
(``normalised_hv``). GD and IGD use the best set (highest HV) as the reference set.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

REFERENCE_POINT = 1.1


def non_dominated(F: NDArray[np.floating]) -> NDArray[np.int64]:
    """Indices of the non-dominated rows of ``F`` (minimisation)."""
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    F = np.asarray(F, dtype=float)
    if len(F) == 0:
        return np.empty(0, dtype=np.int64)
    return np.asarray(NonDominatedSorting().do(F, only_non_dominated_front=True), dtype=np.int64)


def common_bounds(fronts: Sequence[NDArray[np.floating]]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ideal and nadir over all given sets (their union), the shared normalisation of a scenario."""
    stack = np.vstack([np.asarray(f, dtype=float) for f in fronts if len(f)])
    return stack.min(axis=0), stack.max(axis=0)


def normalise(F: NDArray[np.floating], ideal: NDArray[np.floating], nadir: NDArray[np.floating]
              ) -> NDArray[np.float64]:
    """Scale objectives so the ideal maps to 0 and the nadir to 1 (constant objectives to 0)."""
    ideal, nadir = np.asarray(ideal, dtype=float), np.asarray(nadir, dtype=float)
    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    return (np.asarray(F, dtype=float) - ideal) / span


def hypervolume(F: NDArray[np.floating], *, ideal: NDArray[np.floating], nadir: NDArray[np.floating],
                reference: float = REFERENCE_POINT) -> float:
    """HV of a set after `normalise`, reference point ``reference`` in every objective."""
    from pymoo.indicators.hv import HV

    N = normalise(F, ideal, nadir)
    if len(N) == 0:
        return 0.0
    return float(HV(ref_point=np.full(N.shape[1], reference))(N))


def generational_distance(F: NDArray[np.floating], reference_set: NDArray[np.floating], *,
                          ideal: NDArray[np.floating], nadir: NDArray[np.floating]) -> float:
    """GD of a set to a reference set, both normalised the same way."""
    from pymoo.indicators.gd import GD

    return float(GD(normalise(reference_set, ideal, nadir))(normalise(F, ideal, nadir)))


def inverted_generational_distance(F: NDArray[np.floating], reference_set: NDArray[np.floating], *,
                                   ideal: NDArray[np.floating], nadir: NDArray[np.floating]) -> float:
    """IGD of a set to a reference set, both normalised the same way."""
    from pymoo.indicators.igd import IGD

    return float(IGD(normalise(reference_set, ideal, nadir))(normalise(F, ideal, nadir)))


def normalised_hv(values: Sequence[float]) -> NDArray[np.float64]:
    """HVs scaled to the worst (0) and best (1) of the compared runs, as in the paper's Fig. 6/Table 2."""
    v = np.asarray(values, dtype=float)
    lo, hi = v.min(), v.max()
    # all runs equal (or a single run): each is the best
    return np.ones_like(v) if hi <= lo else (v - lo) / (hi - lo)


def compare_fronts(fronts: dict[str, NDArray[np.floating]]) -> dict[str, dict[str, float]]:
    """HV, GD and IGD of several runs of one scenario on a shared normalisation.

    Returns
    -------
    dict
        run name → ``{"hv", "hv_normalised", "gd", "igd"}``; the reference set of GD/IGD is the
        non-dominated union of all sets (which contains the best set's members).

    Examples
    --------
    Two runs of one scenario; the second is dominated by the first, so its HV is the lowest and its GD
    and IGD are positive:

    >>> import numpy as np
    >>> hybrid = np.array([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]])
    >>> standard = np.array([[0.0, 1.0], [1.0, 1.0]])
    >>> for run, m in compare_fronts({"hybrid": hybrid, "standard": standard}).items():
    ...     print(run, {k: round(v, 3) for k, v in m.items()})
    hybrid {'hv': 0.46, 'hv_normalised': 1.0, 'gd': 0.0, 'igd': 0.0}
    standard {'hv': 0.11, 'hv_normalised': 0.0, 'gd': 0.354, 'igd': 0.427}
    """
    names = list(fronts)
    ideal, nadir = common_bounds([fronts[n] for n in names])
    hvs = [hypervolume(fronts[n], ideal=ideal, nadir=nadir) for n in names]
    union = np.vstack([np.asarray(fronts[n], dtype=float) for n in names])
    ref = union[non_dominated(union)]
    norm = normalised_hv(hvs)
    out: dict[str, dict[str, float]] = {}
    for i, n in enumerate(names):
        out[n] = {"hv": hvs[i], "hv_normalised": float(norm[i]),
                  "gd": generational_distance(fronts[n], ref, ideal=ideal, nadir=nadir),
                  "igd": inverted_generational_distance(fronts[n], ref, ideal=ideal, nadir=nadir)}
    return out
