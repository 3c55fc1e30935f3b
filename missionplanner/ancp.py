"""The adaptive number of control points (ANCP, paper IV-B): the common n_p of all seeds' fits.

Units of the adjusted Chamfer distance (eq. 13): Dijkstra-grid cells (coordinates divided by the
Dijkstra resolution per axis), so τ = 7 means "7 squared cells summed over the path", independent of
metres, as in the paper, whose τ is stated for its 10 m Dijkstra grid. The curve points are "as many
as the seed has nodes", one per node: ``C(u_k)`` at the fit's parameter of flight node k and, on the
vertical legs, the curve point at the node's distance from start or goal (equidistant points would be
charged for the sampling phase against 10/14/17 m grid steps, up to ~0.5 cell² per node).

How the error is compared with a threshold is the setting ``ancp_normalisation``:

- ``"none"`` (default) is eq. 13 as printed: the sum over the seed's nodes of squared distances in
  Dijkstra cells², both directions, the larger of the two, against τ = 7. Every node can add error,
  so n_p grows with path length (SF, 1.1–2 km seeds: n_p about 30–55, above the paper's Fig. 8
  range of 5–30). This is the reading with which the reproduction matched Table 2 (commit 29e148d).
- ``"vias"`` is the criterion of the authors' released code (VIAS ``Preprocessor.get_optimal_num_cp``),
  ported: the fitted curve sampled at points ``0.5 × min(resolution)`` apart in arc length (VIAS's
  ``waypoint_resolution``, from the map resolution), the larger of the two directed sums of
  *unsquared* nearest-neighbour distances in metres between those points and the smoothed seed's
  nodes, accepted when ``≤ ancp_vias_threshold × length`` of the smoothed seed (threshold 1.0, so a
  mean deviation of about ``0.5 × min(resolution)``), with VIAS's own search (`vias_control_points`).
- ``"length"`` divides eq. 13, taken in metres², by the reference polyline's length in metres and
  compares that with τ. It mixes the two (squared distances as the paper, per metre as VIAS) and is
  neither; it was the default between commits e493c89 and this one and is kept to compare with.

What eq. 13 is measured against is the setting ``ancp_reference``: ``"smoothed"`` (default) uses the
seed's nodes after the paper's smoothing, the polyline the fit approximates; ``"grid"`` uses the raw
Dijkstra nodes. The raw nodes put a floor under eq. 13 that no number of control points removes (the
three [1 2 1]/4 passes themselves move staircase nodes by ~0.3 cells, ~0.1 cell² per node), so with
τ = 7 they cap ANCP for any seed longer than ~70 nodes (SF soma-to-embarcadero: 144–172 nodes).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from missionplanner.errors import PlanningError
from missionplanner.fit import ControlLayout, ancp_error, fit_curve, vias_error
from missionplanner.seeding import Seed
from missionplanner.settings import DEFAULT, Settings


@dataclass
class AncpResult:
    """Outcome of ANCP (IV-B): the common number of control points and the search trace.

    ``per_seed`` holds each seed's own smallest count meeting τ; for the seeds named in ``bounded``
    it is an upper bound (they met τ at the running maximum, so were not scanned below it).
    ``reached`` is False when some seed missed τ up to ``ancp_max_points`` (with the VIAS search:
    when its threshold had to rise; ``threshold`` is then the one finally met).
    """

    n_control: int
    per_seed: dict[str, int]
    trace: list[dict[str, Any]] = field(default_factory=list)
    reached: bool = True
    bounded: list[str] = field(default_factory=list)
    threshold: float | None = None


class _NoSuitableApproximation(Exception):
    """A VIAS search passed its largest control-point count without meeting the threshold."""


def max_without_outliers(counts: Sequence[int], *, z: float = 3.0) -> int:
    """The largest count whose z-score (population standard deviation) is below ``z``, as VIAS
    chooses n_p over the seeds (``max_without_outliers_zscore``).

    With all counts equal the z-scores are undefined (0 / 0, which makes VIAS's filter empty and its
    ``np.max`` fail); the common count is returned. With fewer than 11 seeds no |z| reaches 3, so the
    filter only acts on larger seed sets.
    """
    c = np.asarray(counts, dtype=float)
    if c.size == 0:
        raise PlanningError("no control-point counts to choose from")
    sd = c.std()
    if sd == 0:
        return int(c[0])
    return int(c[np.abs((c - c.mean()) / sd) < z].max())


def vias_control_points(seeds: Sequence[Seed], *, layout_for: Any, min_n_control: int,
                        settings: Settings = DEFAULT, min_height: float | None = None
                        ) -> AncpResult:
    """ANCP as the authors' code searches it (VIAS ``Preprocessor.get_optimal_num_cp``), on our fits.

    Per seed: start at the smallest count, step up by 5 until `vias_error` ≤ threshold, then down by
    1 while it still holds (stopping when it fails, when the smallest count is passed, or when the
    count below the next one was already tried, as VIAS does); the seed's count is the smallest
    tried one with error < threshold. n_p is `max_without_outliers` of the seeds' counts. When a
    seed passes the largest count without meeting the threshold, the threshold rises by 0.1 and all
    seeds are searched again.

    The largest count is VIAS's ``2.5 × max(box size) / min(resolution)``, lowered per seed to the
    count our least-squares fit can determine (free points ≤ target points; VIAS densifies the
    polyline instead).

    Parameters
    ----------
    seeds, layout_for, min_n_control, min_height
        As for `adaptive_control_points`.
    settings
        ``ancp_vias_threshold``, ``resolution``, ``top`` and ``ancp_reference``.

    Returns
    -------
    AncpResult
        ``trace`` also records the threshold of each try; ``reached`` is False when the threshold
        had to rise.
    """
    layouts: dict[int, ControlLayout] = {}

    def layout(n: int) -> ControlLayout:
        if n not in layouts:
            layouts[n] = layout_for(n)
        return layouts[n]

    n_fixed = layout(min_n_control).fixed.size
    size = np.asarray(layout(min_n_control).upper, dtype=float)
    vias_cap = int(2.5 * float(size.max()) / float(min(settings.resolution)))
    trace: list[dict[str, Any]] = []
    threshold = float(settings.ancp_vias_threshold)
    errors: dict[tuple[int, int], float] = {}   # (seed, n) -> error: the fits do not depend on the threshold

    def error_at(i: int, seed: Seed, n: int) -> float:
        if (i, n) not in errors:
            lay = layout(n)
            errors[i, n] = vias_error(seed, fit_curve(seed.smoothed, lay, min_height=min_height),
                                      lay.weights, settings=settings)
        trace.append({"seed": i, "objective": seed.objective, "n_control": n, "chamfer": errors[i, n],
                      "threshold": threshold})
        return errors[i, n]

    def search(i: int, seed: Seed) -> int:
        cap = min(vias_cap, max(min_n_control, len(seed.smoothed) + n_fixed - 2))
        tried: dict[int, float] = {}
        filling = False
        n = min_n_control
        while True:
            tried[n] = error_at(i, seed, n)
            if tried[n] <= threshold:
                filling = True
                n -= 1
                if n < min_n_control or n - 1 in tried:
                    break
            else:
                if filling:
                    break
                n += 5
            if n > cap:
                raise _NoSuitableApproximation
        ok = sorted(k for k, e in tried.items() if e < threshold)
        if not ok:
            raise _NoSuitableApproximation
        return ok[0]

    for _ in range(1000):
        try:
            counts = [search(i, seed) for i, seed in enumerate(seeds)]
            break
        except _NoSuitableApproximation:
            threshold = round(threshold + 0.1, 10)
    else:
        raise PlanningError(f"VIAS ANCP found no approximation up to threshold {threshold:g}")
    per_seed = {f"{i}:{seed.objective}": c for i, (seed, c) in enumerate(zip(seeds, counts, strict=True))}
    for seed, c in zip(seeds, counts, strict=True):
        seed.own_n_control = c
    n_p = max_without_outliers(counts)
    lay = layout(n_p)
    for seed in seeds:
        fit = fit_curve(seed.smoothed, lay, min_height=min_height)
        seed.control = fit.control
        seed.chamfer = vias_error(seed, fit, lay.weights, settings=settings)
    return AncpResult(n_control=int(n_p), per_seed=per_seed, trace=trace,
                      reached=threshold == float(settings.ancp_vias_threshold), threshold=threshold)


def adaptive_control_points(seeds: Sequence[Seed], *, layout_for: Any, min_n_control: int,
                            settings: Settings = DEFAULT, min_height: float | None = None
                            ) -> AncpResult:
    """ANCP (IV-B): per seed the smallest control-point count whose fit meets τ, common n_p = the
    maximum over seeds; every seed is then fitted with n_p (stored in ``seed.control``).

    Parameters
    ----------
    seeds
        Seeds from `seed_paths`.
    layout_for
        ``n_control -> ControlLayout`` (the planner passes the evaluator's layout).
    min_n_control
        Smallest count that leaves at least one free control point.
    settings
        ``ancp_tau``, ``ancp_max_points``, ``ancp_normalisation``, ``ancp_reference``,
        ``dijkstra_resolution``.
    min_height
        Lower bound of the free control points' z (eq. 9).

    Examples
    --------
    The four seeds between two ground points of the two-building block (`missionplanner.samples`):
    three meet τ = 7 with 7 control points, the noise seed needs 10, so every seed is fitted with 10:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.fit import control_layout, min_control_points
    >>> from missionplanner.samples import block_maps
    >>> from missionplanner.seeding import seed_paths
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> start, goal, zmin = np.array([10.0, 10, 0]), np.array([210.0, 210, 0]), maps.min_flight_height
    >>> seeds = seed_paths(maps, start=start, goal=goal)
    >>> def layout(n):
    ...     return control_layout(start=start, goal=goal, n_control=n, size=maps.spec.extent, min_height=zmin)
    >>> anc = adaptive_control_points(seeds, layout_for=layout, min_height=zmin,
    ...                               min_n_control=min_control_points(start=start, goal=goal, min_height=zmin))
    >>> anc.n_control, anc.per_seed, anc.reached
    (10, {'0:risk': 7, '1:radio': 7, '2:energy': 7, '3:noise': 10}, True)
    >>> [s.control.shape for s in seeds] == [(10, 3)] * 4
    True
    >>> tmp.cleanup()
    """
    if not seeds:
        raise PlanningError("ANCP needs at least one seed")
    if settings.ancp_normalisation == "vias":
        return vias_control_points(seeds, layout_for=layout_for, min_n_control=min_n_control,
                                   settings=settings, min_height=min_height)
    tau, cap = settings.ancp_tau, max(settings.ancp_max_points, min_n_control)
    layouts: dict[int, ControlLayout] = {}

    def layout(n: int) -> ControlLayout:
        if n not in layouts:
            layouts[n] = layout_for(n)
        return layouts[n]

    trace: list[dict[str, Any]] = []
    per_seed: dict[str, int] = {}
    bounded: list[str] = []
    reached = True
    n_p = min_n_control
    n_fixed = layout(min_n_control).fixed.size

    def error_at(i: int, seed: Seed, n: int) -> float:
        lay = layout(n)
        err = ancp_error(seed, fit_curve(seed.smoothed, lay, min_height=min_height), lay.weights,
                         settings=settings)
        trace.append({"seed": i, "objective": seed.objective, "n_control": n, "chamfer": err})
        return err

    for i, seed in enumerate(seeds):
        key = f"{i}:{seed.objective}"
        # more free points than target points would make the fit underdetermined
        seed_cap = max(min_n_control, min(cap, len(seed.smoothed) + n_fixed - 2))
        first = min_n_control
        if i > 0 and n_p > min_n_control:
            # n_p is a maximum: a seed that meets τ at the current n_p has its own count ≤ n_p and
            # cannot raise it, so only seeds that fail there are scanned further (from n_p + 1)
            if error_at(i, seed, n_p) < tau:
                seed.own_n_control = n_p
                per_seed[key] = n_p
                bounded.append(key)
                continue
            first = n_p + 1
        best: tuple[float, int] | None = None
        n = first
        for n in range(first, max(first, seed_cap) + 1):
            err = error_at(i, seed, n)
            if best is None or err < best[0]:
                best = (err, n)
            if err < tau:
                break
        assert best is not None
        if best[0] >= tau:
            # τ out of reach below the cap: the best fit found stands
            reached = False
        seed.own_n_control = n if best[0] < tau else best[1]
        per_seed[key] = seed.own_n_control
        n_p = max(n_p, seed.own_n_control)
    lay = layout(n_p)
    for seed in seeds:
        fit = fit_curve(seed.smoothed, lay, min_height=min_height)
        seed.control = fit.control
        seed.chamfer = ancp_error(seed, fit, lay.weights, settings=settings)
    return AncpResult(n_control=int(n_p), per_seed=per_seed, trace=trace, reached=reached, bounded=bounded)
