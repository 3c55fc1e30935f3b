"""Metric bookkeeping (paper V-A4, V-B1) and the analysis behind every table of the report."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from missionplanner.metrics import (
    REFERENCE_POINT,
    generational_distance,
    hypervolume,
    inverted_generational_distance,
    non_dominated,
)
from missionplanner.objectives import OBJECTIVES
from missionplanner.problem import is_feasible

from .pairs import Scenario
from .paper import ALGORITHMS, ANCP_OFFSETS, FIG8_CHECKPOINTS, NO_NICHE, SOLVERS


def feasible_front(F: NDArray[np.floating], feasible: NDArray[np.bool_]) -> NDArray[np.float64]:
    """The non-dominated feasible members of a final set (empty ``(0, E)`` when none is feasible)."""
    ok = np.asarray(feasible, dtype=bool).reshape(-1)
    F = np.asarray(F, dtype=float).reshape(len(ok), -1) if len(ok) else np.empty((0, len(OBJECTIVES)))
    G = F[ok]
    return G[non_dominated(G)] if len(G) else G


def scenario_metrics(fronts: dict[str, NDArray[np.floating]]) -> dict[str, Any]:
    """Table 2's numbers for the runs of one scenario.

    Parameters
    ----------
    fronts
        run name → feasible front (``(M, E)``, possibly empty).

    Returns
    -------
    dict
        ``runs``: name → ``{"hv", "hv_norm", "gd", "igd", "size"}`` (GD/IGD NaN for an empty front;
        ``hv_norm`` NaN for every run when no front is non-empty), ``best`` (name of the reference
        front, or None), ``ideal``, ``nadir`` (lists, or None).
    """
    names = list(fronts)
    sets = {n: np.asarray(fronts[n], dtype=float) for n in names}
    nonempty = [sets[n] for n in names if len(sets[n])]
    out: dict[str, Any] = {"runs": {}, "best": None, "ideal": None, "nadir": None}
    if not nonempty:
        for n in names:
            out["runs"][n] = {"hv": 0.0, "hv_norm": math.nan, "gd": math.nan, "igd": math.nan, "size": 0}
        return out
    stack = np.vstack(nonempty)
    ideal, nadir = stack.min(axis=0), stack.max(axis=0)
    hv = {n: (hypervolume(sets[n], ideal=ideal, nadir=nadir, reference=REFERENCE_POINT)
              if len(sets[n]) else 0.0) for n in names}
    lo, hi = min(hv.values()), max(hv.values())
    best = max(names, key=lambda n: hv[n])
    ref = sets[best]
    for n in names:
        F = sets[n]
        out["runs"][n] = {
            "hv": hv[n],
            "hv_norm": (hv[n] - lo) / (hi - lo) if hi > lo else 1.0,
            "gd": generational_distance(F, ref, ideal=ideal, nadir=nadir) if len(F) else math.nan,
            "igd": inverted_generational_distance(F, ref, ideal=ideal, nadir=nadir) if len(F) else math.nan,
            "size": int(len(F)),
        }
    out.update(best=best, ideal=ideal.tolist(), nadir=nadir.tolist())
    return out


def hv_trace(history: Sequence[dict[str, Any]], *, ideal: Sequence[float], nadir: Sequence[float]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Evaluations and HV of every generation's feasible non-dominated members (0 without any), on a
    fixed normalisation; points beyond the reference point add nothing."""
    ev = np.array([h["evaluations"] for h in history], dtype=float)
    hv = np.zeros(len(history))
    for i, h in enumerate(history):
        front = feasible_front(np.asarray(h["F"]), np.asarray(h["feasible"], dtype=bool))
        if len(front):
            hv[i] = hypervolume(front, ideal=ideal, nadir=nadir, reference=REFERENCE_POINT)
    return ev, hv


def step_on_grid(ev: NDArray[np.floating], values: NDArray[np.floating], grid: NDArray[np.floating]
                 ) -> NDArray[np.float64]:
    """A per-generation trace read at ``grid`` evaluations: the last value reached by then (0 before
    the first generation)."""
    idx = np.searchsorted(np.asarray(ev), np.asarray(grid), side="right") - 1
    v = np.asarray(values, dtype=float)
    return np.where(idx >= 0, v[np.clip(idx, 0, len(v) - 1)], 0.0)


def normalised_traces(traces: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
                      ) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Scale HV traces to the worst (0) and best (1) HV over all generations of all given runs."""
    allv = np.concatenate([v for _, v in traces.values()]) if traces else np.zeros(1)
    lo, hi = float(allv.min()), float(allv.max())
    span = hi - lo if hi > lo else 1.0
    return {k: (e, (v - lo) / span) for k, (e, v) in traces.items()}


def first_feasible(history: Sequence[dict[str, Any]], *, generation: bool = False) -> float:
    """Evaluations spent when the population first held a feasible path, or with ``generation`` the
    index of that generation (0 = the initial population; NaN: never). Generations are the fair
    comparison: duplicate elimination can make one run's first population a few paths smaller."""
    for i, h in enumerate(history):
        if np.any(h["feasible"]):
            return float(i) if generation else float(h["evaluations"])
    return math.nan


def evaluations_saved(on: NDArray[np.floating], off: NDArray[np.floating], grid: NDArray[np.floating]
                      ) -> float:
    """Evaluations the first curve saves to reach the second one's final value (the paper's "2300
    fewer evaluations", Fig. 9). Negative when the second curve ends higher: then minus what the
    second saves to reach the first's final value. Curves are read at ``grid`` evaluations."""
    on, off, grid = np.asarray(on, dtype=float), np.asarray(off, dtype=float), np.asarray(grid, dtype=float)
    if not len(grid):
        return math.nan

    def reach(curve: NDArray[np.float64], target: float) -> float:
        hit = np.flatnonzero(curve >= target - 1e-12)
        return float(grid[hit[0]]) if len(hit) else math.nan

    if on[-1] >= off[-1]:
        return float(grid[-1] - reach(on, off[-1]))
    return -float(grid[-1] - reach(off, on[-1]))


def _pair_hv(a: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[float, float]:
    """HV of two fronts normalised by the ideal and nadir of those two alone (0 for an empty one)."""
    m = scenario_metrics({"a": a, "b": b})
    return float(m["runs"]["a"]["hv"]), float(m["runs"]["b"]["hv"])


def fig8_readings(fig8_scen: dict[str, Any], strata: dict[str, list[str]]) -> dict[str, Any]:
    """Fig. 8 under the readings that could explain its tension (issue 19, item 1), per offset d.

    ``shared``: mean normalised HV (the figure as reported) and the scenarios where n_p + d scores
    above n_p + 0; ``raw``: the same comparison on the shared ideal/nadir before the best/worst scaling
    (median ratio HV_d / HV_0); ``pair``: HV_d against HV_0 normalised on those two fronts only, with
    a paired two-sided Wilcoxon p; ``at``: checkpoint → scenarios where the population's HV at that
    evaluation count is higher at n_p + d; ``by_stratum``: stratum → (mean normalised HV at d, at 0,
    scenarios); ``evaluations``: mean evaluations spent.
    """
    from scipy.stats import wilcoxon

    offsets = sorted({d for v in fig8_scen.values() for d in v["hv_norm"] if d != 0})
    out: dict[str, Any] = {"offsets": offsets, "checkpoints": list(FIG8_CHECKPOINTS), "per_offset": {},
                           "by_stratum": {}}
    for d in offsets:
        rows = [v for v in fig8_scen.values() if d in v["hv_norm"] and 0 in v["hv_norm"]]
        row: dict[str, Any] = {"n": len(rows)}
        row["shared_wins"] = sum(v["hv_norm"][d] > v["hv_norm"][0] for v in rows)
        ratios = [v["hv_raw"][d] / v["hv_raw"][0] for v in rows if "hv_raw" in v and v["hv_raw"][0] > 0]
        row["raw_ratio"] = float(np.median(ratios)) if ratios else math.nan
        row["raw_wins"] = sum(v["hv_raw"][d] > v["hv_raw"][0] for v in rows if "hv_raw" in v)
        pairs = [v["hv_pair"][d] for v in rows if d in v.get("hv_pair", {})]
        x, y = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
        row["pair_wins"] = int((x > y).sum())
        row["pair_ratio"] = float(np.median(x[y > 0] / y[y > 0])) if (y > 0).any() else math.nan
        row["pair_p"] = float(wilcoxon(x, y).pvalue) if len(x) and np.any(x != y) else math.nan
        row["at"] = {c: sum(v["hv_at"][d][i] > v["hv_at"][0][i] for v in rows if "hv_at" in v)
                     for i, c in enumerate(FIG8_CHECKPOINTS)}
        row["evaluations"] = mean_sd(float(v["evaluations"][d]) for v in rows if "evaluations" in v)
        out["per_offset"][d] = row
    out["evaluations_0"] = mean_sd(float(v["evaluations"][0]) for v in fig8_scen.values() if "evaluations" in v)
    for name, members in strata.items():
        vals = [fig8_scen[k] for k in members if k in fig8_scen]
        out["by_stratum"][name] = {
            "n": len(vals), "n_p": quartiles(v["n_p"] for v in vals),
            **{d: mean_sd(v["hv_norm"][d] for v in vals if d in v["hv_norm"]) for d in [0, *offsets]}}
    return out


def ancp_counts(n_p: int, *, n_min: int, offsets: Sequence[int] = ANCP_OFFSETS) -> dict[int, int]:
    """offset → control-point count of Fig. 8's runs, without counts below the minimum ``n_min``."""
    return {d: n_p + d for d in offsets if n_p + d >= n_min}


def knee_deviations(F: NDArray[np.floating]) -> dict[str, NDArray[np.float64]]:
    """Table 3 for one front: relative deviation (%) of each extreme point and the knee point from the
    best value in each objective (rows ``OBJECTIVES`` + ``"knee"``, columns in `OBJECTIVES` order).

    The objectives are positive (shifted maps, energy in J), so the deviation is (f − f*) / f*.
    """
    from missionplanner.selection import knee_point

    F = np.asarray(F, dtype=float)
    if len(F) == 0:
        raise ValueError("Table 3 needs a non-empty front")
    best = F.min(axis=0)
    scale = np.where(np.abs(best) > 0, np.abs(best), 1.0)
    rows = {name: 100.0 * (F[int(np.argmin(F[:, j]))] - best) / scale for j, name in enumerate(OBJECTIVES)}
    rows["knee"] = 100.0 * (F[knee_point(F)] - best) / scale
    return rows


def mann_whitney(a: Sequence[float], b: Sequence[float], *, higher_is_better: bool,
                 alternative: Literal["two-sided", "greater"] = "two-sided") -> dict[str, float]:
    """Mann–Whitney U (`scipy.stats.mannwhitneyu`) of two samples, two-sided by default;
    ``alternative="greater"``: one-sided, the first sample better (higher, or lower when not
    ``higher_is_better``).

    NaN entries (runs without a feasible front) count as worse than every real value; the test is
    rank-based, so it runs on the joint ranks, where that ordering is exact.
    """
    from scipy.stats import mannwhitneyu, rankdata

    worst = -np.inf if higher_is_better else np.inf  # NaN: no feasible front, the worst value
    x = np.where(np.isnan(np.asarray(a, dtype=float)), worst, np.asarray(a, dtype=float))
    y = np.where(np.isnan(np.asarray(b, dtype=float)), worst, np.asarray(b, dtype=float))
    if len(x) == 0 or len(y) == 0:
        return {"U": math.nan, "p": math.nan, "n1": len(x), "n2": len(y)}
    if alternative not in ("two-sided", "greater"):
        raise ValueError(f"alternative must be 'two-sided' or 'greater', got {alternative!r}")
    r = rankdata(np.concatenate([x, y]))
    if np.all(r == r[0]):
        return {"U": len(x) * len(y) / 2, "p": 1.0, "n1": len(x), "n2": len(y)}
    # better = lower ranks when lower is better; U stays the statistic of the raw ranks
    side: Literal["two-sided", "greater", "less"] = (
        "less" if alternative == "greater" and not higher_is_better else alternative)
    res = mannwhitneyu(r[:len(x)], r[len(x):], alternative=side)
    return {"U": float(res.statistic), "p": float(res.pvalue), "n1": len(x), "n2": len(y)}


def mean_sd(values: Iterable[float]) -> tuple[float, float, int]:
    """Mean, sample standard deviation (ddof 0 for one value) and count of the non-NaN values."""
    v = np.asarray([x for x in values if not math.isnan(x)], dtype=float)
    if not len(v):
        return math.nan, math.nan, 0
    return float(v.mean()), float(v.std(ddof=1) if len(v) > 1 else 0.0), len(v)



def line_max_height(maps: Any, s: Scenario, *, step: float = 2.0) -> float:
    """Tallest obstacle (F_H, m) under the straight segment from start to goal: what the standard
    runs' initial straight line at the minimum flight height has to clear."""
    a, b = np.asarray(s.start, dtype=float), np.asarray(s.goal, dtype=float)
    n = max(2, int(np.ceil(np.linalg.norm(b[:2] - a[:2]) / step)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = a[None, :] * (1 - t) + b[None, :] * t
    res = np.asarray(maps.height.spec.resolution[:2], dtype=float)
    ij = np.clip(np.rint(pts[:, :2] / res).astype(int), 0, np.array(maps.height.data.shape) - 1)
    return float(np.max(maps.height.data[ij[:, 0], ij[:, 1]]))


def map_spread(maps: Any, *, top: float = 150.0) -> dict[str, float]:
    """95th / 5th percentile of each (shifted, positive) objective map between the minimum flight
    height and ``top``: how much the objective can differ between paths at all."""
    z = maps.spec.axis(2)
    layers = (z >= maps.min_flight_height) & (z <= top)
    out = {}
    for k, g in maps.objectives.items():
        d = np.asarray(g.data[:, :, layers] if layers.any() else g.data, dtype=float)
        lo = float(np.percentile(d, 5))
        out[k] = float(np.percentile(d, 95)) / lo if lo > 0 else math.inf
    return out


def strata_of(scenarios: Sequence[Scenario], *, line_heights: dict[str, float],
              min_flight_height: float) -> dict[str, list[str]]:
    """Scenario names by stratum (issue 19, item 4): the straight line blocked or free at the minimum
    flight height (something under it reaches z_f,min), and the shortest, middle and longest third by
    start–goal distance (terciles by rank, so ties cannot empty a third; each label gives its range)."""
    names = [s.name for s in scenarios]
    out = {"line blocked at z_min": [n for n in names if line_heights.get(n, math.nan) >= min_flight_height],
           "line free at z_min": [n for n in names if line_heights.get(n, math.nan) < min_flight_height]}
    out.update(length_terciles(scenarios))
    return out


def length_terciles(scenarios: Sequence[Scenario]) -> dict[str, list[str]]:
    """Scenario names in the shortest, middle and longest third by distance (labels with the range,
    m; scenario order kept inside each third; fewer than three scenarios give fewer thirds)."""
    order = sorted(scenarios, key=lambda s: (s.distance, s.name))
    out: dict[str, list[str]] = {}
    for which, part in zip(("shortest", "middle", "longest"), np.array_split(np.arange(len(order)), 3),
                           strict=True):
        if not len(part):
            continue
        members = {order[i].name for i in part}
        lo, hi = order[int(part[0])].distance, order[int(part[-1])].distance
        out[f"{which} third ({lo:.0f}–{hi:.0f} m)"] = [s.name for s in scenarios if s.name in members]
    return out


def table2_by_stratum(per_scenario: dict[str, Any], strata: dict[str, list[str]]) -> dict[str, Any]:
    """Normalised HV per solver and the hybrid-vs-standard Mann–Whitney p inside each stratum."""
    out: dict[str, Any] = {}
    for name, members in strata.items():
        use = [k for k in members if k in per_scenario and per_scenario[k]["best"] is not None]
        row: dict[str, Any] = {"n": len(use)}
        for n in SOLVERS:
            row[n] = mean_sd(per_scenario[k]["runs"][n]["hv_norm"] for k in use)
        for _, label in ALGORITHMS:
            h = [per_scenario[k]["runs"][f"H-{label}"]["hv_norm"] for k in use]
            st = [per_scenario[k]["runs"][label]["hv_norm"] for k in use]
            row[f"p {label}"] = mann_whitney(h, st, higher_is_better=True)["p"]
            row[f"p1 {label}"] = mann_whitney(h, st, higher_is_better=True, alternative="greater")["p"]
        out[name] = row
    return out


def quartiles(values: Iterable[float]) -> list[float]:
    """Minimum, quartiles and maximum (``[]`` for no values)."""
    v = np.asarray(list(values), dtype=float)
    return [] if v.size == 0 else np.percentile(v, [0, 25, 50, 75, 100]).tolist()


def analyse(scenarios: Sequence[Scenario], results: Sequence[dict[str, Any]], *, evaluations: int,
            line_heights: dict[str, float] | None = None, min_flight_height: float = 50.0,
            spread: float = math.nan, map_spread: dict[str, float] | None = None,
            legal_ceiling: float = 120.0) -> dict[str, Any]:
    """All tables of the report from the runs (``line_heights``: `line_max_height` per scenario;
    ``spread``: the standard runs' initial spread, m)."""
    by: dict[str, dict[str, dict[str, Any]]] = {s.name: {} for s in scenarios}
    for r in results:
        by[r["scenario"]][r["label"]] = r
    strata = strata_of(scenarios, line_heights=dict(line_heights or {}), min_flight_height=min_flight_height)
    errors = [f"{r['scenario']} {r['label']}: {r['error']}" for r in results if r.get("error")]

    def ok(r: dict[str, Any] | None) -> bool:
        return r is not None and not r.get("error")

    def front(r: dict[str, Any]) -> NDArray[np.float64]:
        return feasible_front(r["F"], r["feasible"])

    # --- Table 2 / Fig. 6 ------------------------------------------------------------------------
    per_scenario: dict[str, Any] = {}
    grid = np.arange(100, evaluations + 1, 100, dtype=float)
    fig6: dict[str, list[NDArray[np.float64]]] = {n: [] for n in SOLVERS}
    for s in scenarios:
        runs = by[s.name]
        if not all(ok(runs.get(n)) for n in SOLVERS):
            continue
        m = scenario_metrics({n: front(runs[n]) for n in SOLVERS})
        if m["best"] is None:
            per_scenario[s.name] = m
            continue
        traces = {n: hv_trace(runs[n]["history"], ideal=m["ideal"], nadir=m["nadir"]) for n in SOLVERS}
        for n, (e, v) in normalised_traces(traces).items():
            fig6[n].append(step_on_grid(e, v, grid))
        per_scenario[s.name] = m
    usable = [k for k, m in per_scenario.items() if m["best"] is not None]
    table2: dict[str, Any] = {}
    for n in SOLVERS:
        vals = {k: [per_scenario[sc]["runs"][n][k] for sc in usable] for k in ("hv_norm", "gd", "igd")}
        table2[n] = {k: mean_sd(v) for k, v in vals.items()}
        table2[n]["values"] = vals
        table2[n]["infeasible"] = sum(per_scenario[sc]["runs"][n]["size"] == 0 for sc in usable)
        walls = [by[sc][n]["wall"] for sc in by if ok(by[sc].get(n))]
        table2[n]["wall"] = mean_sd(walls)
    tests: dict[str, Any] = {}
    for _, label in ALGORITHMS:
        h, st = table2[f"H-{label}"]["values"], table2[label]["values"]
        tests[label] = {"hv_norm": mann_whitney(h["hv_norm"], st["hv_norm"], higher_is_better=True),
                        "hv_norm_1s": mann_whitney(h["hv_norm"], st["hv_norm"], higher_is_better=True,
                                                   alternative="greater"),
                        "gd": mann_whitney(h["gd"], st["gd"], higher_is_better=False),
                        "igd": mann_whitney(h["igd"], st["igd"], higher_is_better=False)}

    # evidence for Table 2: how good the seeds are per objective against the straight-line run's best
    # value, and which front dominates members of the other
    seed_vs_std: dict[str, list[NDArray[np.float64]]] = {label: [] for _, label in ALGORITHMS}
    dominated: dict[str, list[float]] = {label: [] for _, label in ALGORITHMS}
    for s in scenarios:
        runs = by[s.name]
        for _, label in ALGORITHMS:
            h, st = runs.get(f"H-{label}"), runs.get(label)
            if not (ok(h) and ok(st)):
                continue
            assert h is not None and st is not None
            fs, fh = front(st), front(h)
            if len(fs) and h["seed_F"].shape[0] == len(OBJECTIVES):
                seed_vs_std[label].append(np.diag(h["seed_F"]) / fs.min(axis=0))
            if len(fs) and len(fh):
                dominated[label].append(float(np.mean([np.any(np.all(fs <= x, axis=1) & np.any(fs < x, axis=1))
                                                       for x in fh])))
    table2_evidence = {label: {"seed_vs_standard": (np.median(seed_vs_std[label], axis=0).tolist()
                                                    if seed_vs_std[label] else None),
                               "n": len(seed_vs_std[label]),
                               "hybrid_dominated": mean_sd(dominated[label])} for _, label in ALGORITHMS}

    # --- Fig. 8 ----------------------------------------------------------------------------------
    fig8_rows: dict[int, list[float]] = {0: [], **{d: [] for d in ANCP_OFFSETS}}
    fig8_scen: dict[str, Any] = {}
    # evidence for the why: the initial population's HV (same normalisation, scaled over all
    # generations of the scenario's n_p runs) and each seed's own objective relative to its ANCP fit
    fig8_gen0: dict[int, list[float]] = {d: [] for d in fig8_rows}
    fig8_end: dict[int, list[float]] = {d: [] for d in fig8_rows}
    fig8_seed: dict[int, list[float]] = {d: [] for d in fig8_rows}
    for s in scenarios:
        runs = by[s.name]
        base = runs.get("H-NSGA-III")
        if not ok(base):
            continue
        assert base is not None
        group = {0: base}
        for d in ANCP_OFFSETS:
            r = runs.get(f"n_p{d:+d}")
            if ok(r):
                group[d] = r
        if len(group) < 2:
            continue
        m = scenario_metrics({str(d): front(r) for d, r in group.items()})
        if m["best"] is None:
            continue
        raw_tr = {d: hv_trace(r["history"], ideal=m["ideal"], nadir=m["nadir"]) for d, r in group.items()}
        fig8_scen[s.name] = {
            "n_p": base["n_control"], "n_min": base["n_min"], "distance": s.distance,
            "hv_norm": {d: m["runs"][str(d)]["hv_norm"] for d in group},
            # the readings of issue 19 item 1: HV on the shared normalisation before the best/worst
            # scaling, HV of each offset against n_p + 0 alone (the pair's own normalisation), the
            # population's HV at equal evaluation counts, and the evaluations each run spent
            "hv_raw": {d: m["runs"][str(d)]["hv"] for d in group},
            "hv_pair": {d: _pair_hv(front(r), front(base)) for d, r in group.items() if d != 0},
            "hv_at": {d: step_on_grid(e, v, np.asarray(FIG8_CHECKPOINTS, dtype=float)).tolist()
                      for d, (e, v) in raw_tr.items()},
            "evaluations": {d: int(r["evaluations"]) for d, r in group.items()}}
        tr = normalised_traces(raw_tr)
        own = np.diag(base["seed_F"]) if base["seed_F"].shape[0] == len(OBJECTIVES) else None
        for d in group:
            fig8_rows[d].append(m["runs"][str(d)]["hv_norm"])
            fig8_gen0[d].append(float(tr[d][1][0]))
            fig8_end[d].append(float(tr[d][1][-1]))
            if own is not None and group[d]["seed_F"].shape == base["seed_F"].shape:
                # seed k minimises objective k: its own objective, relative to the ANCP count's fit
                fig8_seed[d].append(float(np.median(np.diag(group[d]["seed_F"]) / own)))
    fig8 = {d: mean_sd(v) for d, v in fig8_rows.items()}
    fig8_evidence = {d: {"gen0": mean_sd(fig8_gen0[d]), "end": mean_sd(fig8_end[d]),
                         "seed_ratio": mean_sd(fig8_seed[d]),
                         "n_var": mean_sd(3.0 * (v["n_p"] + d - v["n_min"] + 1) for v in fig8_scen.values())}
                     for d in fig8_rows}

    # --- Fig. 9 ----------------------------------------------------------------------------------
    fig9_curves: dict[str, list[NDArray[np.float64]]] = {"on": [], "off": []}
    fig9_scen: dict[str, Any] = {}
    identical = 0
    for s in scenarios:
        on, off = by[s.name].get("H-NSGA-III"), by[s.name].get(NO_NICHE)
        if not (ok(on) and ok(off)):
            continue
        assert on is not None and off is not None
        m = scenario_metrics({"on": front(on), "off": front(off)})
        if m["best"] is None:
            continue
        fa, fb = front(on), front(off)
        identical += int(fa.shape == fb.shape and np.allclose(np.sort(fa, axis=0), np.sort(fb, axis=0)))
        tr = normalised_traces({k: hv_trace(r["history"], ideal=m["ideal"], nadir=m["nadir"])
                                for k, r in (("on", on), ("off", off))})
        curves = {k: step_on_grid(e, v, grid) for k, (e, v) in tr.items()}
        for k in curves:
            fig9_curves[k].append(curves[k])
        fig9_scen[s.name] = {
            "final_on": float(curves["on"][-1]), "final_off": float(curves["off"][-1]),
            "hv_norm_on": m["runs"]["on"]["hv_norm"], "hv_norm_off": m["runs"]["off"]["hv_norm"],
            "first_feasible_on": first_feasible(on["history"]), "first_feasible_off": first_feasible(off["history"]),
            "first_gen_on": first_feasible(on["history"], generation=True),
            "first_gen_off": first_feasible(off["history"], generation=True),
            "merged_at": on["niching_info"].get("merged_at"), "still_niched": on["niching_info"].get("still_niched"),
            "forced": bool(on["niching_info"].get("forced")),
            "saved": evaluations_saved(curves["on"], curves["off"], grid)}
    fig9 = {
        "final_on": mean_sd(v["final_on"] for v in fig9_scen.values()),
        "final_off": mean_sd(v["final_off"] for v in fig9_scen.values()),
        "first_on": mean_sd(v["first_feasible_on"] for v in fig9_scen.values()),
        "first_off": mean_sd(v["first_feasible_off"] for v in fig9_scen.values()),
        "first_gen_on": mean_sd(v["first_gen_on"] for v in fig9_scen.values()),
        "first_gen_off": mean_sd(v["first_gen_off"] for v in fig9_scen.values()),
        "saved": mean_sd(v["saved"] for v in fig9_scen.values()),
        "saved_mean_curve": (evaluations_saved(np.mean(fig9_curves["on"], axis=0),
                                               np.mean(fig9_curves["off"], axis=0), grid)
                             if fig9_curves["on"] else math.nan),
        "still_niched": sum(bool(v["still_niched"]) for v in fig9_scen.values()),
        "forced": sum(bool(v.get("forced")) for v in fig9_scen.values()),
        "identical": identical,
        "merged": mean_sd(float(v["merged_at"]) for v in fig9_scen.values() if v["merged_at"] is not None),
        "merged_values": [int(v["merged_at"]) for v in fig9_scen.values() if v["merged_at"] is not None],
    }
    if fig9_scen:
        on_v = [v["final_on"] for v in fig9_scen.values()]
        off_v = [v["final_off"] for v in fig9_scen.values()]
        fig9["test"] = mann_whitney(on_v, off_v, higher_is_better=True)

    # --- Table 3 ---------------------------------------------------------------------------------
    t3: dict[str, list[NDArray[np.float64]]] = {k: [] for k in (*OBJECTIVES, "knee")}
    t3_first = None
    for s in scenarios:
        r = by[s.name].get("H-NSGA-III")
        if not ok(r):
            continue
        assert r is not None
        F = front(r)
        if len(F) == 0:
            continue
        dev = knee_deviations(F)
        if t3_first is None:
            t3_first = (s.name, dev, len(F))
        for k, v in dev.items():
            t3[k].append(v)
    table3 = {k: {"median": np.median(np.array(v), axis=0).tolist(), "mean": np.mean(np.array(v), axis=0).tolist()}
              for k, v in t3.items() if v}
    # Pareto paths of H-NSGA-III above the legal ceiling (runs stored before "top" was kept have none)
    tops: list[tuple[NDArray[np.float64], float]] = []
    for s in scenarios:
        hn = by[s.name].get("H-NSGA-III")
        if hn is None or not ok(hn) or "top" not in hn or not np.any(hn["feasible"]):
            continue
        feas = np.asarray(hn["feasible"], dtype=bool)
        noise = np.where(feas, np.asarray(hn["F"])[:, OBJECTIVES.index("noise")], np.inf)
        tops.append((np.asarray(hn["top"])[feas], float(hn["top"][int(np.argmin(noise))])))
    ceiling = {"runs": len(tops), "limit": legal_ceiling,
               "paths": int(sum(len(t) for t, _ in tops)),
               "above": int(sum(int((t > legal_ceiling).sum()) for t, _ in tops)),
               "runs_above": int(sum(bool((t > legal_ceiling).any()) for t, _ in tops)),
               "noise_optimum_top": quartiles(float(n) for _, n in tops),
               "highest": quartiles(float(t.max()) for t, _ in tops)}

    walls: dict[str, list[float]] = {}
    prep: dict[str, list[float]] = {}
    for r in results:
        if ok(r):
            kind = "Fig. 8" if r["label"].startswith("n_p") else r["label"]
            walls.setdefault(kind, []).append(r["wall"])
            prep.setdefault(kind, []).append(sum(r["timings"].get(k, 0.0) for k in ("grid", "seeds", "ancp")))
    return {
        "errors": errors, "per_scenario": per_scenario, "usable": usable, "table2": table2, "tests": tests,
        "table2_evidence": table2_evidence,
        "fig6": {n: (np.mean(v, axis=0).tolist() if v else []) for n, v in fig6.items()}, "grid": grid.tolist(),
        "fig8": fig8, "fig8_scenarios": fig8_scen, "fig8_values": fig8_rows, "fig8_evidence": fig8_evidence,
        "final_pop": {n: mean_sd(float(len(by[s.name][n]["history"][-1]["F"])) for s in scenarios
                                 if ok(by[s.name].get(n)) and by[s.name][n]["history"]) for n in (*SOLVERS, NO_NICHE)},
        "fig9": fig9, "fig9_scenarios": fig9_scen,
        "fig9_curves": {k: (np.mean(v, axis=0).tolist() if v else []) for k, v in fig9_curves.items()},
        "fig9_sd": {k: (np.std(v, axis=0).tolist() if v else []) for k, v in fig9_curves.items()},
        "table3": table3, "table3_example": t3_first, "table3_n": len(t3["knee"]),
        "walls": {k: mean_sd(v) + (float(np.sum(v)), mean_sd(prep[k])[0]) for k, v in walls.items()},
        "n_p": {s.name: by[s.name]["H-NSGA-III"]["n_control"] for s in scenarios if ok(by[s.name].get("H-NSGA-III"))},
        "first_feasible": {n: [first_feasible(by[s.name][n]["history"]) if ok(by[s.name].get(n)) else math.nan
                               for s in scenarios] for n in (*SOLVERS, NO_NICHE)},
        # seeds that satisfy every constraint as evaluated on the EA maps (niching protects the others)
        "seeds_feasible": {s.name: int(np.sum(is_feasible(by[s.name]["H-NSGA-III"]["seed_G"])))
                           for s in scenarios if ok(by[s.name].get("H-NSGA-III"))},
        "n_seeds": {s.name: len(by[s.name]["H-NSGA-III"]["seed_G"])
                    for s in scenarios if ok(by[s.name].get("H-NSGA-III"))},
        "line_heights": dict(line_heights or {}), "min_flight_height": min_flight_height, "spread": spread,
        "map_spread": dict(map_spread or {}),
        "np_distance_corr": _corr([s.distance for s in scenarios if ok(by[s.name].get("H-NSGA-III"))],
                                  [by[s.name]["H-NSGA-III"]["n_control"] for s in scenarios
                                   if ok(by[s.name].get("H-NSGA-III"))]),
        "ancp_reached": {s.name: by[s.name]["H-NSGA-III"]["ancp_reached"]
                         for s in scenarios if ok(by[s.name].get("H-NSGA-III"))},
        "feasible_counts": {n: [int(np.sum(by[s.name][n]["feasible"])) if ok(by[s.name].get(n)) else None
                                for s in scenarios] for n in (*SOLVERS, NO_NICHE)},
        "strata": table2_by_stratum(per_scenario, strata),
        "fig8_readings": fig8_readings(fig8_scen, strata),
        "ceiling": ceiling,
        "distance_quartiles": quartiles(s.distance for s in scenarios),
        "n_p_quartiles": quartiles(by[s.name]["H-NSGA-III"]["n_control"] for s in scenarios
                                   if ok(by[s.name].get("H-NSGA-III"))),
        # hybrid runs whose last generation was still niched (a seed's niche never became feasible)
        "ended_niched": {n: sum(bool(by[s.name][n]["history"] and by[s.name][n]["history"][-1]["niched"])
                                for s in scenarios if ok(by[s.name].get(n)))
                         for n in SOLVERS if n.startswith("H-")},
    }


def _corr(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman rank correlation (NaN for fewer than 3 pairs or a constant sample)."""
    from scipy.stats import spearmanr

    if len(x) < 3 or len(set(x)) < 2 or len(set(y)) < 2:
        return math.nan
    return float(spearmanr(x, y).statistic)

