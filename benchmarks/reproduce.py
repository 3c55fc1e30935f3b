"""Reproduce the paper's section V on a real city: Table 2, Fig. 6/8/9 and Table 3, with a report.

Per scenario (a street-level start/goal pair outside buildings) the script runs

* Table 2 / Fig. 6 — NSGA-III, RVEA and SMS-EMOA, hybrid (Dijkstra seeds, ANCP, niching) and standard
  (straight-line initialisation at the same n_p), ``--evaluations`` each;
* Fig. 8 — H-NSGA-III at the ANCP n_p + (−10, −5, +5, +10) control points (counts below the minimum
  are skipped), the n_p + 0 run being Table 2's H-NSGA-III;
* Fig. 9 — H-NSGA-III without niching (the run with niching is Table 2's H-NSGA-III);

and writes ``REPORT.md`` (tables beside the paper's values, acceptance checks, wall times), PNG plots,
``results.json`` and ``SUMMARY.md`` under ``--out`` (default ``benchmarks/results``).

Metric bookkeeping (paper V-A4, V-B1): a run's front is the non-dominated set of its *feasible* final
members; a run without a feasible member has an empty front, HV 0 and no GD/IGD (ranked worst in the
Mann–Whitney test). Objectives are normalised per scenario by the ideal and nadir of the union of the
compared fronts, HV uses the reference point 1.1 in every objective, and HVs are then scaled to the
worst (0) and best (1) of the compared runs. GD and IGD use the front with the highest HV as the
reference set.

Runs go to a process pool (``--workers``, each worker loads the cached maps once); every finished
run is stored under ``OUT/runs/`` keyed by its inputs and the planner's source, so an interrupted
benchmark resumes where it stopped (``--fresh`` ignores stored runs).

Usage::

    python benchmarks/reproduce.py --quick                     # 2 scenarios, smoke run (to results/quick/)
    python benchmarks/reproduce.py --map sf --scenarios 10     # the default full run
    python benchmarks/reproduce.py --map helsinki --scenario-file ../shared/maps/scenarios.json
    python benchmarks/reproduce.py --map paris --bbox 2.291197,48.855852,2.298011,48.860349 \
        --towers ../shared/maps/paris_vias/paris_test_oLon_2_291_oLat_48_860_x_500_y_500.csv \
        --set min_flight_height=60 --scenarios 30 --out benchmarks/results/paris30   # the authors' scenario
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import pickle
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))

from missionplanner.errors import InputError, MissionPlannerError  # noqa: E402
from missionplanner.fileio import save_figure, write_atomic  # noqa: E402
from missionplanner.metrics import (  # noqa: E402
    REFERENCE_POINT,
    generational_distance,
    hypervolume,
    inverted_generational_distance,
    non_dominated,
)
from missionplanner.objectives import OBJECTIVES  # noqa: E402
from missionplanner.problem import is_feasible  # noqa: E402
from missionplanner.settings import parse_overrides  # noqa: E402

SHARED_MAPS = Path(os.environ.get("MISSIONPLANNER_SHARED_MAPS", REPO.parent / "shared" / "maps"))
MAP_ALIASES = {"sf": "sf_downtown", "sf_downtown": "sf_downtown", "helsinki": "helsinki", "paris": "paris"}
#: start–goal distance of generated scenarios per map key (issue 8; Paris: issue 19, its box is 500 m)
MIN_DISTANCE = {"sf_downtown": 1000.0, "helsinki": 500.0, "paris": 200.0}
#: the authors' Paris extract (NikHoh/VIAS test scenario) and its scenario description
PARIS_DIR = SHARED_MAPS / "paris_vias"
PARIS_OSM = "paris_test_oLon_2_291_oLat_48_860_x_500_y_500.osm"
MIN_CLEARANCE = 12.0
INNER_FRACTION = 0.8

ALGORITHMS = (("nsga3", "NSGA-III"), ("rvea", "RVEA"), ("smsemoa", "SMS-EMOA"))
SOLVERS = tuple(n for _, label in ALGORITHMS for n in (f"H-{label}", label))
ANCP_OFFSETS = (-10, -5, 5, 10)
FIG8_CHECKPOINTS = (1000, 2500, 5000)  # evaluations at which Fig. 8's runs are also compared
NO_NICHE = "H-NSGA-III (no niching)"

# --- the paper's numbers (Hohmann et al. 2023, section V) -------------------------------------------
PAPER_TABLE2 = {  # normalised HV mean, sd; GD mean, sd; IGD mean, sd
    "H-NSGA-III": (0.99, 0.00, 0.034, 0.00, 0.046, 0.10),
    "NSGA-III": (0.23, 0.17, 2.641, 25.10, 2.77, 25.13),
    "H-RVEA": (0.96, 0.10, 0.075, 0.00, 0.109, 0.00),
    "RVEA": (0.05, 0.14, 0.132, 0.00, 0.244, 0.14),
    "H-SMS-EMOA": (0.98, 0.10, 0.031, 0.00, 0.027, 0.00),
    "SMS-EMOA": (0.17, 0.14, 2.628, 25.09, 2.773, 25.12),
}
PAPER_FIG8 = "max 0.96 at offset 0; +10 control points: −4.2 %; −10 control points: −10.4 %"
PAPER_FIG9 = ("niching ends 0.19 higher in mean normalised HV after 5000 evaluations (29 % better) and "
              "needs 2300 fewer evaluations to reach the same HV")
TABLE3_ORDER = ("radio", "risk", "energy", "noise")  # the paper's column order
PAPER_TABLE3 = {  # rows: best radio, risk, energy, noise solution, knee point; columns TABLE3_ORDER, %
    "radio": (0, 212, 32, 22), "risk": (204, 0, 20, 2143), "energy": (210, 0, 0, 3094),
    "noise": (349, 920, 512, 0), "knee": (11, 103, 35, 17),
}

# planner sources whose change invalidates stored runs. A name that does not exist adds nothing to
# the hash, so the package layouts that replace a module (planner/ for planner.py, seeding/, fit.py
# and ancp.py split out of seeding.py) are listed after the originals: the hash of a tree without
# them stays what it was, and the stored runs keep matching.
CODE_FILES = ("planner.py", "seeding.py", "evaluation.py", "problem.py", "curve.py", "grids.py",
              "settings.py", "objectives", "planner", "seeding", "fit.py", "ancp.py")


class ScenarioError(InputError):
    """A scenario file or generated scenario that cannot be used (what, where, why)."""


# ==================================================================================================
# scenarios
# ==================================================================================================

@dataclass(frozen=True)
class Scenario:
    """One start/goal pair: local metres (z above ground) and geodetic (lat, lon, alt)."""

    name: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    start_geodetic: tuple[float, float, float]
    goal_geodetic: tuple[float, float, float]
    clearance: tuple[float, float]
    seed: int

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(np.subtract(self.start[:2], self.goal[:2])))

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["distance_m"] = round(self.distance, 1)
        return d


def clearance_map(buildings: NDArray[np.bool_], resolution: Sequence[float]) -> NDArray[np.float64]:
    """Metres from every node to the nearest building footprint (0 inside).

    The mask is node-centred, so a footprint edge lies half a cell before the nearest building node:
    the distance between nodes minus half the (larger) cell size is a lower bound of the clearance.
    """
    from scipy.ndimage import distance_transform_edt

    b = np.asarray(buildings, dtype=bool)
    if not b.any():
        return np.full(b.shape, np.inf)
    d = distance_transform_edt(~b, sampling=tuple(float(r) for r in resolution[:2]))
    return np.where(b, 0.0, np.maximum(d - 0.5 * max(resolution[:2]), 0.0))


def generate_pairs(buildings: NDArray[np.bool_], *, resolution: Sequence[float], n: int,
                   min_distance: float, min_clearance: float = MIN_CLEARANCE,
                   inner: float = INNER_FRACTION, seed: int = 0, max_tries: int = 1000
                   ) -> list[tuple[NDArray[np.float64], NDArray[np.float64], float, float]]:
    """``n`` random start/goal pairs at street level (z = 0) on grid nodes.

    Both points lie in the inner ``inner`` fraction of the box (centred), at least ``min_clearance``
    metres from every building footprint, and at least ``min_distance`` metres apart (horizontally).

    Returns
    -------
    list
        ``(start, goal, start_clearance, goal_clearance)``, local metres.

    Raises
    ------
    ScenarioError
        When no such pair exists (or ``max_tries`` draws found none).
    """
    if n < 1:
        raise ScenarioError(f"the number of scenarios must be at least 1, got {n}")
    if not 0 < inner <= 1:
        raise ScenarioError(f"the inner fraction of the box must lie in (0, 1], got {inner}")
    res = np.asarray(resolution[:2], dtype=float)
    clear = clearance_map(buildings, res)
    nx, ny = clear.shape
    size = (np.array([nx, ny]) - 1) * res
    lo, hi = 0.5 * (1 - inner) * size, 0.5 * (1 + inner) * size
    ii, jj = np.nonzero(clear >= min_clearance)
    xy = np.column_stack([ii, jj]) * res
    keep = np.all((xy >= lo) & (xy <= hi), axis=1)
    xy, cl = xy[keep], clear[ii[keep], jj[keep]]
    if len(xy) < 2:
        raise ScenarioError(f"no street-level point at least {min_clearance:g} m from buildings in the inner "
                            f"{inner:.0%} of the {size[0]:g} x {size[1]:g} m box")
    rng = np.random.default_rng(seed)
    pairs: list[tuple[NDArray[np.float64], NDArray[np.float64], float, float]] = []
    seen: set[tuple[int, int]] = set()
    tries = 0
    while len(pairs) < n:
        tries += 1
        if tries > max_tries * n:
            raise ScenarioError(f"found only {len(pairs)} of {n} start/goal pairs ≥ {min_distance:g} m apart "
                                f"with {min_clearance:g} m clearance in the inner {inner:.0%} of the box")
        a = int(rng.integers(len(xy)))
        far = np.flatnonzero(np.linalg.norm(xy - xy[a], axis=1) >= min_distance)
        if not len(far):
            continue
        b = int(far[rng.integers(len(far))])
        if (a, b) in seen:
            continue
        seen.add((a, b))
        pairs.append((np.array([*xy[a], 0.0]), np.array([*xy[b], 0.0]), float(cl[a]), float(cl[b])))
    return pairs


def generated_scenarios(maps: Any, *, n: int, min_distance: float, seed: int) -> list[Scenario]:
    """`generate_pairs` on a map set, with geodetic coordinates and one planner seed per scenario."""
    pairs = generate_pairs(maps.buildings, resolution=maps.spec.resolution, n=n, min_distance=min_distance,
                           seed=seed)
    out = []
    for k, (s, g, cs, cg) in enumerate(pairs):
        out.append(Scenario(name=f"s{k:02d}", start=tuple(map(float, s)), goal=tuple(map(float, g)),
                            start_geodetic=_geodetic(maps, s), goal_geodetic=_geodetic(maps, g),
                            clearance=(round(cs, 1), round(cg, 1)), seed=1000 * seed + k))
    return out


def _geodetic(maps: Any, p: NDArray[np.float64]) -> tuple[float, float, float]:
    lat, lon, alt = maps.frame.to_geodetic(p[0], p[1], p[2])
    return float(np.round(lat, 7)), float(np.round(lon, 7)), float(alt)


def read_scenario_file(path: Path, *, map_key: str) -> list[dict[str, Any]]:
    """The pairs of a JSON scenario file: ``{"pairs": [...]}`` or ``{MAP: {"pairs": [...]}, ...}`` as in
    ``../shared/maps/scenarios.json``; each pair has ``start`` and ``goal`` = [lat, lon(, alt)] and an
    optional ``name``.

    Raises
    ------
    ScenarioError
        Missing or unreadable file, invalid JSON, no pairs for the map, a malformed pair.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario file {path} cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"scenario file {path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {path}: expected a JSON object with 'pairs' or per-map entries")
    block = data if "pairs" in data else data.get(map_key)
    if not isinstance(block, dict) or "pairs" not in block:
        maps_named = sorted(k for k, v in data.items() if isinstance(v, dict) and "pairs" in v)
        raise ScenarioError(f"scenario file {path} has no pairs for map {map_key!r} "
                            f"(it has: {', '.join(maps_named) or 'none'})")
    pairs = block["pairs"]
    if not isinstance(pairs, list) or not pairs:
        raise ScenarioError(f"scenario file {path}: 'pairs' of {map_key!r} must be a non-empty list")
    out = []
    for i, p in enumerate(pairs):
        where = f"scenario file {path}, {map_key} pair {i}"
        if not isinstance(p, dict) or "start" not in p or "goal" not in p:
            raise ScenarioError(f"{where}: expected an object with 'start' and 'goal'")
        pts = []
        for key in ("start", "goal"):
            v = p[key]
            if (not isinstance(v, list) or len(v) not in (2, 3)
                    or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
                raise ScenarioError(f"{where}: {key} must be [lat, lon] or [lat, lon, alt], got {v!r}")
            if not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180) or (len(v) == 3 and v[2] < 0):
                raise ScenarioError(f"{where}: {key} {v!r} is not a latitude, longitude(, altitude ≥ 0)")
            pts.append((float(v[0]), float(v[1]), float(v[2]) if len(v) == 3 else 0.0))
        out.append({"name": str(p.get("name", f"pair{i}")), "start": pts[0], "goal": pts[1]})
    return out


def file_scenarios(maps: Any, pairs: Sequence[dict[str, Any]], *, seed: int, where: str) -> list[Scenario]:
    """Scenarios from `read_scenario_file` pairs, each point checked against the box and buildings."""
    from missionplanner.scenario import check_point

    clear = clearance_map(maps.buildings, maps.spec.resolution)
    res = np.asarray(maps.spec.resolution[:2])
    out = []
    for k, p in enumerate(pairs):
        try:
            s = check_point(maps, p["start"], what=f"{where} {p['name']} start")
            g = check_point(maps, p["goal"], what=f"{where} {p['name']} goal")
        except InputError as exc:
            raise ScenarioError(str(exc)) from None
        if np.linalg.norm(s - g) < 1.0:
            raise ScenarioError(f"{where} {p['name']}: start and goal are the same point")
        cl = []
        for q in (s, g):
            i, j = np.clip(np.rint(q[:2] / res).astype(int), 0, np.array(clear.shape) - 1)
            cl.append(round(float(clear[i, j]), 1))
        out.append(Scenario(name=p["name"], start=tuple(map(float, s)), goal=tuple(map(float, g)),
                            start_geodetic=p["start"], goal_geodetic=p["goal"], clearance=(cl[0], cl[1]),
                            seed=1000 * seed + k))
    return out


# ==================================================================================================
# metric bookkeeping
# ==================================================================================================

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


# ==================================================================================================
# runs
# ==================================================================================================

@dataclass(frozen=True)
class RunTask:
    """One planner run of one scenario."""

    scenario: Scenario
    label: str
    algorithm: str
    standard: bool = False
    niching: bool = True
    n_control: int | None = None
    offset: int | None = None  # Fig. 8: control points relative to the ANCP count

    def key(self, *, evaluations: int, map_id: str, code: str) -> str:
        payload = {"start": self.scenario.start, "goal": self.scenario.goal, "seed": self.scenario.seed,
                   "algorithm": self.algorithm, "standard": self.standard, "niching": self.niching,
                   "n_control": self.n_control, "evaluations": evaluations, "map": map_id, "code": code}
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


_WORKER: dict[str, Any] = {}


def map_options(overrides: dict[str, Any], *, bbox: Sequence[float] | None = None,
                towers: str | Path | None = None) -> dict[str, Any]:
    """Keyword arguments of `load_or_build_maps` for a run: the box, the tower file and the map
    settings among the ``--set`` overrides (e.g. ``min_flight_height=60`` for the Paris scenario)."""
    from missionplanner.maps import MAP_SETTINGS
    from missionplanner.settings import DEFAULT

    return {"bbox": None if bbox is None else tuple(float(v) for v in bbox),
            "towers": None if towers is None else Path(towers),
            "settings": DEFAULT.replace(**{k: v for k, v in overrides.items() if k in MAP_SETTINGS})}


def _init_worker(source: str, cache_dir: str, overrides: dict[str, Any] | None = None,
                 bbox: Sequence[float] | None = None, towers: str | None = None) -> None:
    """Pool initialiser: load the cached maps once per worker process; keep the settings overrides."""
    from missionplanner.maps import load_or_build_maps

    _WORKER["maps"] = load_or_build_maps(source, cache_dir=Path(cache_dir),
                                         **map_options(dict(overrides or {}), bbox=bbox, towers=towers))
    _WORKER["overrides"] = dict(overrides or {})


def run_task(task: RunTask, evaluations: int) -> dict[str, Any]:
    """Run one task in this process (the maps come from `_init_worker`); errors are returned, not
    raised, so one failing run does not stop the benchmark."""
    from missionplanner.fit import min_control_points
    from missionplanner.planner import plan_path
    from missionplanner.settings import DEFAULT

    maps = _WORKER["maps"]
    s = task.scenario
    settings = DEFAULT.replace(**_WORKER.get("overrides", {})).replace(
        evaluations=int(evaluations), random_seed=int(s.seed), niching=task.niching)
    t0 = time.perf_counter()
    base = {"scenario": s.name, "label": task.label, "algorithm": task.algorithm, "standard": task.standard,
            "niching": task.niching, "offset": task.offset, "pid": os.getpid()}
    try:
        r = plan_path(maps, start=np.array(s.start), goal=np.array(s.goal), settings=settings,
                      algorithm=task.algorithm, standard=task.standard, n_control=task.n_control)
    except MissionPlannerError as exc:
        return dict(base, error=f"{type(exc).__name__}: {exc}", wall=time.perf_counter() - t0)
    except Exception as exc:  # a planner bug in one run is reported with the others, not fatal
        import traceback

        where = traceback.extract_tb(exc.__traceback__)[-1]
        return dict(base, error=f"{type(exc).__name__} (bug?) at {Path(where.filename).name}:{where.lineno}: {exc}",
                    wall=time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    history = [{"evaluations": int(h["evaluations"]), "niched": bool(h["niched"]),
                "F": np.asarray(h["F"], dtype=np.float64), "feasible": np.asarray(h["feasible"], dtype=bool)}
               for h in r.history]
    return dict(base, error=None, wall=wall, F=np.asarray(r.F, dtype=float),
                feasible=np.asarray(r.feasible, dtype=bool), n_control=int(r.n_control),
                n_min=int(min_control_points(start=np.array(s.start), goal=np.array(s.goal),
                                             min_height=float(maps.min_flight_height))),
                evaluations=int(r.evaluations), niching_info=dict(r.niching), timings=dict(r.timings),
                history=history, seed_F=np.asarray(r.seed_F, dtype=float),
                seed_G=np.asarray(r.seed_G, dtype=float), ancp_reached=bool(r.ancp.reached),
                # highest sample of each Pareto path, m above ground (the legal-ceiling count)
                top=np.asarray(r.points[..., 2].max(axis=1), dtype=float))


def _pool_run(task: RunTask, evaluations: int) -> dict[str, Any]:
    return run_task(task, evaluations)


def code_version() -> str:
    """Hash of the planner sources (a change makes stored runs stale)."""
    h = hashlib.sha256()
    root = REPO / "missionplanner"
    for name in CODE_FILES:
        p = root / name
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            if f.is_file():
                h.update(f.name.encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def table2_tasks(s: Scenario) -> list[RunTask]:
    tasks = []
    for alg, label in ALGORITHMS:
        tasks.append(RunTask(s, f"H-{label}", alg))
        tasks.append(RunTask(s, label, alg, standard=True))
    return tasks


def fig8_tasks(s: Scenario, *, n_p: int, n_min: int) -> list[RunTask]:
    return [RunTask(s, f"n_p{d:+d}", "nsga3", n_control=n, offset=d)
            for d, n in ancp_counts(n_p, n_min=n_min).items()]


@dataclass
class Runner:
    """Runs tasks in a process pool (or in-process with one worker), storing every finished run."""

    source: str
    cache_dir: Path
    store: Path
    evaluations: int
    workers: int
    fresh: bool = False
    execute: bool = True  # False: only collect stored runs (``--report-only``)
    log: Callable[[str], None] = print
    code: str = field(default_factory=code_version)
    map_id: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)
    bbox: tuple[float, float, float, float] | None = None
    towers: str | None = None
    only: tuple[str, ...] | None = None  # run only these labels (no Fig. 8 offsets), e.g. Table 3's

    def __post_init__(self) -> None:
        if self.overrides:  # runs with other settings are other runs
            self.code += "-" + hashlib.sha256(json.dumps(self.overrides, sort_keys=True).encode()).hexdigest()[:8]

    def path(self, task: RunTask) -> Path:
        return self.store / f"{task.scenario.name}-{task.label.replace(' ', '_')}-" \
                            f"{task.key(evaluations=self.evaluations, map_id=self.map_id, code=self.code)}.pkl"

    def stored(self, task: RunTask) -> dict[str, Any] | None:
        p = self.path(task)
        if self.fresh or not p.is_file():
            return None
        try:
            out = pickle.loads(p.read_bytes())
        except Exception:  # a damaged file is re-run, not trusted
            return None
        out["cached"] = True
        return out

    def run(self, scenarios: Sequence[Scenario]) -> list[dict[str, Any]]:
        """Table 2 and Fig. 9 runs, then each scenario's Fig. 8 runs once its H-NSGA-III run has
        told the ANCP count."""
        results: list[dict[str, Any]] = []
        queue: list[RunTask] = []
        for s in scenarios:
            queue.extend(table2_tasks(s))
        for s in scenarios:
            queue.append(RunTask(s, NO_NICHE, "nsga3", niching=False))
        if self.only is not None:
            queue = [t for t in queue if t.label in self.only]
        total = len(queue) + (len(scenarios) * len(ANCP_OFFSETS) if self.only is None else 0)
        t0 = time.perf_counter()

        def done(task: RunTask, res: dict[str, Any]) -> list[RunTask]:
            if not res.get("cached") and not res["error"]:  # failures are retried next time
                write_atomic(self.path(task), pickle.dumps(res))
            results.append(res)
            tag = "stored" if res.get("cached") else f"{res['wall']:6.1f} s"
            state = (res["error"] if res["error"] else
                     f"n_p {res['n_control']:2d}, front {int(np.sum(res['feasible']))} feasible / "
                     f"{len(res['feasible'])}, first feasible at {first_feasible(res['history']):.0f}")
            self.log(f"[{len(results):3d}/{total:3d} {time.perf_counter() - t0:7.0f} s] {task.scenario.name} "
                     f"{task.label:<24} {tag}  {state}")
            if task.label == "H-NSGA-III" and not res["error"] and self.only is None:
                return fig8_tasks(task.scenario, n_p=res["n_control"], n_min=res["n_min"])
            return []

        if not self.execute:
            todo = list(queue)
            while todo:
                t = todo.pop(0)
                r = self.stored(t)
                if r is not None:
                    todo.extend(done(t, r))
            return results
        if self.workers <= 1:
            _init_worker(self.source, str(self.cache_dir), self.overrides, self.bbox, self.towers)
            todo = list(queue)
            while todo:
                t = todo.pop(0)
                r = self.stored(t) or run_task(t, self.evaluations)
                todo.extend(done(t, r))
            return results
        with ProcessPoolExecutor(max_workers=self.workers, initializer=_init_worker,
                                 initargs=(self.source, str(self.cache_dir), self.overrides, self.bbox,
                                           self.towers),
                                 mp_context=_mp_context()) as pool:
            pending: dict[Future[dict[str, Any]], RunTask] = {}

            def launch(t: RunTask) -> None:
                r = self.stored(t)
                if r is None:
                    pending[pool.submit(_pool_run, t, self.evaluations)] = t
                else:
                    for nxt in done(t, r):
                        launch(nxt)

            for t in queue:
                launch(t)
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    t = pending.pop(f)
                    for nxt in done(t, f.result()):
                        launch(nxt)
        return results


def _mp_context() -> Any:
    import multiprocessing as mp

    return mp.get_context("spawn")


# ==================================================================================================
# analysis
# ==================================================================================================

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


# ==================================================================================================
# plots and report
# ==================================================================================================

def plots(a: dict[str, Any], out: Path) -> dict[str, Path]:
    """The PNGs of the report (written to temp names, then renamed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files: dict[str, Path] = {}

    def save(fig: Any, name: str) -> None:
        path = out / name
        fig.tight_layout()
        files[name] = save_figure(fig, path)

    colours = {"H": "#1f77b4", "S": "#d62728"}
    fig, ax = plt.subplots(figsize=(7.5, 4))
    data = [np.nan_to_num(a["table2"][n]["values"]["hv_norm"], nan=0.0) for n in SOLVERS]
    bp = ax.boxplot(data, patch_artist=True, widths=0.6, showfliers=False)  # every point is drawn below
    ax.set_xticks(range(1, len(SOLVERS) + 1), SOLVERS, rotation=15)
    for patch, n in zip(bp["boxes"], SOLVERS, strict=True):
        patch.set_facecolor(colours["H" if n.startswith("H-") else "S"])
        patch.set_alpha(0.6)
    for i, d in enumerate(data, start=1):
        ax.plot(np.full(len(d), i) + np.linspace(-0.12, 0.12, len(d)), d, "k.", ms=4)
    ax.set_ylabel("normalised HV (per scenario)")
    ax.set_title(f"Table 2: final HV, {len(a['usable'])} scenarios")
    ax.set_ylim(-0.05, 1.05)
    save(fig, "hv_boxplot.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    xs = sorted(d for d, v in a["fig8"].items() if v[2])
    mu = [a["fig8"][d][0] for d in xs]
    sd = [a["fig8"][d][1] for d in xs]
    ax.errorbar(xs, mu, yerr=sd, fmt="o-", capsize=4)
    for d in xs:
        vals = a["fig8_values"][d]
        ax.plot(np.full(len(vals), d) + np.linspace(-0.4, 0.4, len(vals)), vals, "k.", ms=3, alpha=0.5)
    ax.set_xlabel("n_p − n_p(ANCP)")
    ax.set_ylabel("normalised HV (H-NSGA-III)")
    ax.set_title("Fig. 8: number of control points")
    ax.set_ylim(-0.05, 1.05)
    save(fig, "ancp_hv.png")

    grid = np.asarray(a["grid"])
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for k, label, c in (("on", "H-NSGA-III with niching", "#1f77b4"), ("off", "without niching", "#ff7f0e")):
        if a["fig9_curves"][k]:
            m, s = np.asarray(a["fig9_curves"][k]), np.asarray(a["fig9_sd"][k])
            ax.plot(grid, m, label=label, color=c)
            ax.fill_between(grid, np.clip(m - s, 0, 1), np.clip(m + s, 0, 1), color=c, alpha=0.15)
    for k, c in (("first_on", "#1f77b4"), ("first_off", "#ff7f0e")):
        v = a["fig9"][k][0]
        if not math.isnan(v):
            ax.axvline(v, color=c, ls=":", lw=1)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("mean normalised HV")
    ax.set_title("Fig. 9: niching (dotted: mean first feasible population)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right")
    ax.set_ylim(-0.05, 1.05)
    save(fig, "niching_convergence.png")

    fig, ax = plt.subplots(figsize=(6.5, 4))
    for n in SOLVERS:
        if a["fig6"][n]:
            ax.plot(grid, a["fig6"][n], label=n, ls="-" if n.startswith("H-") else "--")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("mean normalised HV")
    ax.set_title("Fig. 6: hybrid vs standard over the run")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, ncol=2)
    ax.set_ylim(-0.05, 1.05)
    save(fig, "convergence.png")
    return files


def _f(x: float | None, nd: int = 3) -> str:
    """A number with ``nd`` decimals, "n/a" for None/NaN, never "-0"."""
    if x is None or math.isnan(float(x)):
        return "n/a"
    v = round(float(x), nd)
    return f"{(v if v != 0 else 0.0):.{nd}f}"


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.0f} %"


def _p(p: float) -> str:
    return "n/a" if math.isnan(p) else (f"{p:.1e}" if p < 1e-3 else f"{p:.3f}")


def checks(a: dict[str, Any]) -> list[tuple[str, bool | None, str]]:
    """The issue's acceptance criteria: (what, passed, evidence); None = not measurable."""
    out: list[tuple[str, bool | None, str]] = []
    t2, tests = a["table2"], a["tests"]
    for _, label in ALGORITHMS:
        h, s = t2[f"H-{label}"]["hv_norm"][0], t2[label]["hv_norm"][0]
        p = tests[label]["hv_norm"]["p"]
        ok = None if math.isnan(p) else bool(h > s and p < 0.05)
        out.append((f"H-{label} beats {label} (normalised HV, Mann–Whitney p < 0.05)", ok,
                    f"{_f(h, 2)} vs {_f(s, 2)}, p = {_p(p)}"))
    n_ok, n_all = sum(a.get("seeds_feasible", {}).values()), sum(a.get("n_seeds", {}).values())
    if n_all:
        out.append(("fitted seeds feasible before evolution (issue 19: expected ≥ 75 %)",
                    bool(n_ok >= 0.75 * n_all), f"{n_ok}/{n_all} ({100 * n_ok / n_all:.0f} %)"))
    f8 = a["fig8"]
    for d in ANCP_OFFSETS:
        if f8[d][2]:
            ok = bool(f8[0][0] > f8[d][0])
            out.append((f"ANCP n_p beats n_p{d:+d} (paper: lower HV off the ANCP count)", ok,
                        f"{_f(f8[0][0], 2)} vs {_f(f8[d][0], 2)} (n = {f8[d][2]})"))
        else:
            out.append((f"ANCP n_p beats n_p{d:+d}", None, "no finished run (or the count is below the minimum)"))
    f9 = a["fig9"]
    if f9["final_on"][2]:
        p9 = f9.get("test", {}).get("p", math.nan)
        out.append(("niching ends with higher normalised HV (paper: +0.19; sign checked)",
                    bool(f9["final_on"][0] > f9["final_off"][0]),
                    f"{_f(f9['final_on'][0], 2)} vs {_f(f9['final_off'][0], 2)}, p = {_p(p9)}"
                    + (" — not significant" if not math.isnan(p9) and p9 >= 0.05 else "")))
        fo, ff = f9["first_gen_on"][0], f9["first_gen_off"][0]
        out.append(("niching reaches a feasible population no later (generations; paper: 2300 evaluations "
                    "fewer to the same HV)",
                    None if math.isnan(fo) or math.isnan(ff) else bool(fo <= ff),
                    f"generation {_f(fo, 1)} vs {_f(ff, 1)} ({_f(f9['first_on'][0], 0)} vs "
                    f"{_f(f9['first_off'][0], 0)} evaluations); evaluations saved to the same HV "
                    f"{_f(f9.get('saved_mean_curve', math.nan), 0)}"))
    return out


def discussion(a: dict[str, Any]) -> list[str]:
    """Evidence-backed notes on every result that departs from the paper (generated from the numbers,
    so a re-run states what it measured, not what an earlier run found)."""
    L: list[str] = []
    if not a["usable"]:  # a --report-only before any scenario finished: nothing to explain yet
        return ["- No scenario has all its Table 2 runs yet."]
    t2 = a["table2"]
    for _, label in ALGORITHMS:
        h, st = t2[f"H-{label}"], t2[label]
        ph, ps = PAPER_TABLE2[f"H-{label}"][0], PAPER_TABLE2[label][0]
        if abs(h["hv_norm"][0] - ph) > 0.1 or abs(st["hv_norm"][0] - ps) > 0.1:
            note = (f"- **Table 2, {label}**: H-{label} {_pct(h['hv_norm'][0])} / {label} {_pct(st['hv_norm'][0])} "
                    f"against the paper's {ph:.0%} / {ps:.0%}.")
            fp = a["final_pop"][f"H-{label}"][0]
            archived = a.get("settings", {}).get("pareto_archive", False)
            if label == "RVEA" and not math.isnan(fp) and fp < 50 and not archived:
                note += (f" pymoo's RVEA ends with about {fp:.0f} members (one per occupied reference vector, "
                         f"NSGA-III/SMS-EMOA keep 100), so its front holds few paths and a smaller HV than the "
                         f"other hybrids on the shared normalisation; the paper's H-RVEA is also its weakest hybrid.")
                curve = a["fig6"].get(f"H-{label}") or []
                if len(curve) > 1 and curve[-1] < curve[0]:
                    note += (f" Its mean normalised HV even falls during the run ({curve[0]:.2f} after the first "
                             f"generation, {curve[-1]:.2f} at the end, Fig. 6 analogue): the planner returns the "
                             f"final population's front, and RVEA's survival drops non-dominated paths that an "
                             f"archive would keep.")
            never = sum(math.isnan(x) for x in a["first_feasible"][label])
            if never:
                lh = list(a["line_heights"].values())
                zf = a["min_flight_height"]
                note += (f" {label} (straight-line start) found no feasible path in {never} of "
                         f"{len(a['first_feasible'][label])} scenarios within the budget (HV 0 there).")
                if lh:
                    note += (f" The straight line runs at the minimum flight height {zf:g} m, and in "
                             f"{sum(h > zf for h in lh)} of {len(lh)} scenarios a building under it is taller "
                             f"(tallest {max(lh):.0f} m, median {np.median(lh):.0f} m); its copies start within "
                             f"σ = {a['spread']:g} m of it, and where a feasible path appeared at all it took "
                             f"{_f(mean_sd(a['first_feasible'][label])[0], 0)} evaluations on average.")
            L.append(note)
    lh = list(a.get("line_heights", {}).values())
    zf = a.get("min_flight_height", 50.0)
    lost = [label for _, label in ALGORITHMS
            if not t2[f"H-{label}"]["hv_norm"][0] > t2[label]["hv_norm"][0]
            or not a["tests"][label]["hv_norm"]["p"] < 0.05]
    if lost:
        ev = a["table2_evidence"][lost[0]]
        sv = ev["seed_vs_standard"]
        clear = sum(h <= zf for h in lh)
        txt = (f"- **Table 2, hybrid not significantly better ({', '.join(lost)})**: ")
        if lh and clear:
            txt += (f"in {clear} of {len(lh)} scenarios every building under the straight start–goal line is "
                    f"lower than the minimum flight height {zf:g} m (median tallest {np.median(lh):.0f} m), so the "
                    f"standard runs start feasible and next to the shortest path. ")
        if lh and clear < len(lh):
            ff = mean_sd(a["first_feasible"][lost[0]])[0]
            txt += (f"{'Elsewhere the' if clear else 'Every'} straight start–goal line crosses a building taller than "
                    f"the minimum flight height {zf:g} m (median tallest {np.median(lh):.0f} m), yet the "
                    f"straight-line {lost[0]} runs find a feasible path after {_f(ff, 0)} evaluations on average "
                    f"and then converge: with ANCP's {min(a['n_p'].values())}…{max(a['n_p'].values())} control "
                    f"points the search space is small enough for that. ")
        if a.get("settings", {}).get("ancp_normalisation") == "length" and a.get("map") == "sf_downtown":
            txt += ("Under eq. 13 as printed (`--set ancp_normalisation=none`, n_p about 2.5 × larger) the hybrid "
                    "won clearly on the 10 default scenarios, but because the standard runs then fail, not "
                    "because the hybrid gets better (every solver, the hybrids included, scores higher with the "
                    "per-metre reading on a shared normalisation): `benchmarks/compare_settings.py` puts both "
                    "benchmarks on one normalisation (`SETTINGS_COMPARISON.md`). ")
        if sv is not None:
            worse = [o for o, v in zip(OBJECTIVES, sv, strict=True) if v > 1]
            txt += ("The Dijkstra seeds are not the extreme points the paper relies on for every objective: each "
                    f"seed's own objective relative to the best value of the {lost[0]} straight-line front is "
                    + ", ".join(f"{o} {v:.2f}" for o, v in zip(OBJECTIVES, sv, strict=True))
                    + f" (median of {ev['n']} scenarios; > 1 = the straight-line run found a better value"
                    + (f", here {', '.join(worse)}" if worse else "") + "). ")
            if "energy" in worse:
                txt += ("A 10 m-grid path is longer than the straight line it approximates (grid metrication), "
                        "which the smoothing and the NURBS fit do not fully remove, so when the straight line is "
                        "feasible it beats the energy seed. ")
            if "radio" in worse and a.get("map_spread", {}).get("radio", 10) < 1.5:
                txt += ("The radio map has almost no contrast (95th/5th percentile "
                        f"{a['map_spread']['radio']:.2f}), so radio too is minimised by the shortest path. ")
        dm = ev["hybrid_dominated"]
        if dm[2]:
            txt += (f"On average {100 * dm[0]:.0f} % of the H-{lost[0]} front is dominated by the {lost[0]} front.")
        L.append(txt)
    f8, ev = a["fig8"], a.get("fig8_evidence", {})
    worse_low = [d for d in ANCP_OFFSETS if d < 0 and f8[d][2] and f8[d][0] >= f8[0][0]]
    if worse_low and ev:
        nps = list(a["n_p"].values())
        e0, em = ev[0], ev[min(worse_low)]
        L.append(
            f"- **Fig. 8, fewer control points**: n_p{min(worse_low):+d} scores {_f(f8[min(worse_low)][0], 2)} against "
            f"{_f(f8[0][0], 2)} at ANCP's count, the paper's sign reversed. The paper's mechanism is present at the "
            f"start: with fewer points the NURBS fit loses seed quality (seed objective ratio "
            f"{_f(em['seed_ratio'][0], 3)}) and the initial population's HV is {_f(em['gen0'][0], 3)} against "
            f"{_f(e0['gen0'][0], 3)}. But ANCP here picks n_p = {min(nps)}…{max(nps)} ("
            + ("eq. 13 with τ = 7 is a sum over all seed nodes, so long seeds need many points: Spearman "
               f"ρ(n_p, start–goal distance) = {_f(a['np_distance_corr'], 2)}; above the paper's whole scanned "
               "range 5…30"
               if a.get("settings", {}).get("ancp_normalisation") == "none" else
               "eq. 13 per metre of path, as VIAS; within the paper's scanned range 5…30, Spearman "
               f"ρ(n_p, start–goal distance) = {_f(a['np_distance_corr'], 2)}")
            + f"), i.e. {_f(e0['n_var'][0], 0)} decision variables against {_f(em['n_var'][0], 0)}; within 5000 evaluations "
            f"the smaller vector converges further (final-generation HV {_f(em['end'][0], 3)} against "
            f"{_f(e0['end'][0], 3)}). The paper's other side holds: more points than ANCP's count lose HV.")
        fr = a.get("fig8_readings", {})
        row = fr.get("per_offset", {}).get(min(worse_low))
        if row and row["n"]:
            n = row["n"]
            cps = fr["checkpoints"]
            thirds = {k: v for k, v in fr.get("by_stratum", {}).items() if "third" in k and v["n"]}
            L.append(
                f"- **Fig. 8, is it the normalisation, the lengths or the budget?** n_p{min(worse_low):+d} scores above "
                f"ANCP's count in {row['shared_wins']} of {n} scenarios on the figure's shared normalisation, in "
                f"{row['raw_wins']} of {n} on the same ideal/nadir without the best/worst scaling (median HV ratio "
                f"{_f(row['raw_ratio'], 3)}) and in {row['pair_wins']} of {n} when only those two fronts set the "
                f"normalisation (median ratio {_f(row['pair_ratio'], 3)}, Wilcoxon p = {_p(row['pair_p'])}); "
                "at equal evaluations its population is ahead in "
                + ", ".join(f"{row['at'][c]} of {n} at {c}" for c in cps)
                + f" (both spend {_f(row['evaluations'][0], 0)} evaluations)."
                + (" By length: " + "; ".join(
                    f"{k} (n_p median {v['n_p'][2]:g}) {_f(v[min(worse_low)][0], 2)} against {_f(v[0][0], 2)}"
                    for k, v in thirds.items() if v["n_p"]) + "." if thirds else ""))
    f9 = a["fig9"]
    if f9["final_on"][2]:
        merged = f9["merged"]
        p9 = f9.get("test", {}).get("p", math.nan)
        weak = f9["final_on"][0] <= f9["final_off"][0] or math.isnan(p9) or p9 >= 0.05
        n_ok, n_all = sum(a["seeds_feasible"].values()), sum(a["n_seeds"].values())
        mv = f9.get("merged_values", [])
        if weak and n_all and n_ok < 0.75 * n_all:
            per = a["fig9_scenarios"].values()
            off_better = sum(1 for v in per if v["final_off"] > v["final_on"] + 1e-9)
            L.append(
                f"- **Fig. 9, niching**: with niching {_f(f9['final_on'][0], 2)} vs {_f(f9['final_off'][0], 2)} without "
                f"(p = {_p(p9)}), against the paper's +0.19. The paper's premise is present: after the NURBS fit "
                f"only {n_ok} of {n_all} seeds are feasible on the EA maps. But the niches need "
                f"{_f(merged[0], 0)} evaluations on average to all hold a feasible path (at most "
                f"{max(mv) if mv else 'n/a'}), and in {f9['still_niched']} of {len(a['fig9_scenarios'])} scenarios "
                f"one niche never gets there within the budget (the paper's warning: the run stays "
                f"{len(OBJECTIVES)} single-objective searches). Without niches all seeds' copies share one "
                f"population from the start, so the evaluations go to the whole front instead of to repairing "
                f"single seeds, and the run ends higher in {off_better} of {len(a['fig9_scenarios'])} scenarios.")
        elif merged[2] and weak:
            first = sum(v <= 100 for v in mv)
            L.append(
                f"- **Fig. 9, niching**: with niching {_f(f9['final_on'][0], 2)} vs {_f(f9['final_off'][0], 2)} without "
                f"(p = {_p(p9)}), against the paper's +0.19: no measurable effect. The niches merged after "
                f"{_f(merged[0], 0)} evaluations on average (at most {max(mv) if mv else 'n/a'}; {first} of "
                f"{len(mv)} runs right after the initial population): "
                f"{sum(a['seeds_feasible'].values())} of {sum(a['n_seeds'].values())} seeds are feasible on the EA "
                f"maps already and the perturbed copies of the others soon are, so niching ends before it can "
                f"protect anything and both runs evolve almost the same population (identical final fronts in "
                f"{f9['identical']} of {len(a['fig9_scenarios'])} scenarios; in the others the first generation "
                f"holds the same paths, reordered by the niches' survival, which changes the random mating). "
                f"The paper's premise — seeds that violate constraints in the second stage and are lost without "
                f"niching — rarely arises on these maps.")
    t3 = a.get("table3", {})
    if t3:
        radio_col = [t3[r]["median"][OBJECTIVES.index("radio")] for r in ("risk", "energy", "noise") if r in t3]
        if radio_col and max(radio_col) < 50:
            spread = a.get("map_spread", {})
            ev = ("" if not spread else " Between the minimum flight height and 150 m the shifted maps span a "
                  "95th/5th-percentile ratio of " + ", ".join(f"{k} {v:.1f}" for k, v in spread.items()) + ".")
            L.append(
                f"- **Table 3, radio**: the other extremes deviate only {max(radio_col):.0f} % at most in radio "
                f"(paper 204–349 %): the radio objective hardly differs between paths.{ev}" + (
                    " On the SF extract the radio map comes from six OSM communication masts that all stand "
                    "0.8–1.5 km south of the box (no OpenCelliD data), so it is a gentle gradient without strong "
                    "minima." if a.get("map") == "sf_downtown" else
                    " The map's radio towers give it little contrast inside the box."))
    if not L:
        L.append("- No result departs from the paper by more than the tolerances checked here.")
    return L


def report(a: dict[str, Any], *, scenarios: Sequence[Scenario], meta: dict[str, Any], files: dict[str, Path]
           ) -> tuple[str, str]:
    """REPORT.md and SUMMARY.md texts."""
    n_use = len(a["usable"])
    quick = meta["quick"] or n_use < 5
    L: list[str] = []
    L.append(f"# Reproducing Hohmann et al. 2023, section V — {meta['map']}\n")
    state = "complete" if meta["complete"] else "**PARTIAL** (not every run finished; see the run counts)"
    L.append(f"Generated {meta['date']} by `benchmarks/reproduce.py` at commit `{meta['commit']}`; run state: "
             f"{state}.\n")
    reused = (f" ({meta['stored']} of the runs were reused from the store, so this is not the time of a "
              f"full run; run with `--fresh` to measure one)" if meta["stored"] else "")
    last = meta.get("last_full_run")
    if meta["stored"] and last:
        reused += (f"; the last run of all {last['expected']} runs in one invocation took "
                   f"**{last['wall'] / 60:.1f} min** with {last['workers']} workers ({last['date']}, commit "
                   f"`{last['commit']}`, `{last['command']}`)")
    L.append(f"Command: `{meta['command']}`  \nWall time of this invocation: **{meta['wall'] / 60:.1f} min** "
             f"with {meta['workers']} worker process(es) on {meta['machine']}{reused}.\n")
    if quick:
        L.append(f"> **{n_use} scenario(s) only: far too few for significance** (with 2 scenarios per group "
                 "the exact two-sided Mann–Whitney p cannot go below 0.33; with ties scipy's normal "
                 "approximation reports about 0.2). Use the default 10 or more.\n")
    L.append("## Setup\n")
    L.append(f"- Map: {meta['source']} (box {meta['box']}), maps from the cache `{meta['cache']}`.")
    L.append(f"- {len(scenarios)} scenarios ({meta['scenario_origin']}); the paper used 100 on a 2 × 2 km "
             "San Francisco box.")
    L.append(f"- Every run: {meta['evaluations']} evaluations, population 100, the settings table's operators; "
             "planner random seed = 1000 × `--seed` + scenario index, the same for all runs of a scenario.")
    used = a["settings"]
    L.append("- Planner settings: the defaults of `missionplanner.settings`"
             + (" with " + ", ".join(f"`{k}={v!r}`" for k, v in meta["overrides"].items())
                if meta.get("overrides") else "")
             + f"; ANCP error `ancp_normalisation={used['ancp_normalisation']!r}` "
             + ("(eq. 13 in m² divided by the seed's length in m, as the authors' VIAS code; τ = "
                f"{used['ancp_tau']:g} m²/m)" if used["ancp_normalisation"] == "length" else
                f"(eq. 13 as printed: a sum over the seed's nodes in Dijkstra cells², τ = {used['ancp_tau']:g})")
             + ".")
    L.append("- Fronts: the planner's Pareto set, "
             + ("every feasible non-dominated path evaluated during the run (`pareto_archive`)"
                if used["pareto_archive"] else "the feasible non-dominated members of the final population")
             + ". A run with no feasible member has an empty "
             "front: HV 0 (normalised 0 unless every run is empty), GD/IGD undefined — left out of the means "
             "(the *infeasible* column counts them) and ranked worst in the Mann–Whitney tests.")
    L.append("- HV: objectives normalised by the ideal and nadir of the union of the compared fronts, "
             "reference point 1.1 in each objective (pymoo/moocore), scaled to the worst (0) and best (1) run "
             "of the scenario. GD/IGD: pymoo, on the same normalisation, reference set = the front with the "
             "highest HV (so that front scores 0).")
    L.append("- Mann–Whitney U: `scipy.stats.mannwhitneyu`, two-sided (the p in the checks), hybrid vs "
             "standard per algorithm over scenarios; the one-sided p (alternative: the hybrid is better) is "
             "given beside it in the summary and the strata.")
    if meta.get("requested_bbox") or meta.get("towers"):
        L.append(f"- Box requested with `--bbox` W,S,E,N {meta.get('requested_bbox')}; radio towers from "
                 f"`{meta.get('towers') or 'the map file'}`; minimum flight height {a['min_flight_height']:g} m.")
    L.append("")
    L.append("### Scenarios\n")
    L.append("| name | start lat, lon | goal lat, lon | distance (m) | clearance (m) | ANCP n_p | "
             "tallest under the straight line (m) |")
    L.append("|---|---|---|---:|---:|---:|---:|")
    for s in scenarios:
        L.append(f"| {s.name} | {s.start_geodetic[0]:.5f}, {s.start_geodetic[1]:.5f} | "
                 f"{s.goal_geodetic[0]:.5f}, {s.goal_geodetic[1]:.5f} | {s.distance:.0f} | "
                 f"{s.clearance[0]:.0f} / {s.clearance[1]:.0f} | {a['n_p'].get(s.name, 'n/a')} | "
                 f"{_f(a['line_heights'].get(s.name, math.nan), 0)} |")
    L.append("")

    L.append("## Acceptance checks\n")
    L.append("| check | result | evidence |")
    L.append("|---|---|---|")
    for what, ok, ev in checks(a):
        L.append(f"| {what} | {'n/a' if ok is None else ('PASS' if ok else '**FAIL**')} | {ev} |")
    L.append("")

    L.append(f"## Table 2 — hybrid vs standard ({n_use} scenarios)\n")
    L.append("| optimizer | norm. HV μ ± σ | paper | GD μ ± σ | paper | IGD μ ± σ | paper | infeasible | "
             "first feasible (evals, mean; never) | wall s/run |")
    L.append("|---|---|---|---|---|---|---|---:|---:|---:|")
    for n in SOLVERS:
        t = a["table2"][n]
        pp = PAPER_TABLE2[n]
        L.append(f"| {n} | {_pct(t['hv_norm'][0])} ± {_f(t['hv_norm'][1], 2)} | {pp[0]:.0%} ± {pp[1]:.2f} | "
                 f"{_f(t['gd'][0])} ± {_f(t['gd'][1])} | {pp[2]:.3f} ± {pp[3]:.2f} | "
                 f"{_f(t['igd'][0])} ± {_f(t['igd'][1])} | {pp[4]:.3f} ± {pp[5]:.2f} | {t['infeasible']}/{n_use} | "
                 f"{_f(mean_sd(a['first_feasible'][n])[0], 0)}; "
                 f"{sum(math.isnan(x) for x in a['first_feasible'][n])} | {_f(t['wall'][0], 1)} |")
    L.append("\nFinal population size (mean; NSGA-III and SMS-EMOA keep 100, pymoo's RVEA keeps at most one "
             "member per reference vector): " + ", ".join(
        f"{n} {_f(a['final_pop'][n][0], 0)}" for n in SOLVERS) + ".")
    if a.get("strata"):
        L.append("\nBy stratum (normalised HV μ on each scenario's Table 2 normalisation; p: hybrid vs "
                 "standard, Mann–Whitney, two-sided / one-sided hybrid better):\n")
        L.extend(strata_table(a["strata"]))
    if a.get("distance_quartiles"):
        q = a["distance_quartiles"]
        L.append("\nScenario distances (min / quartiles / max): " + " / ".join(f"{v:.0f}" for v in q) + " m.")
    if a.get("n_p_quartiles"):
        q = a["n_p_quartiles"]
        L.append("ANCP n_p (min / quartiles / max): " + " / ".join(f"{v:g}" for v in q) + ".")
    if a.get("ended_niched"):
        L.append("Hybrid runs that ended still niched: " + ", ".join(
            f"{n} {k}" for n, k in a["ended_niched"].items()) + ".")
    L.append("\nMann–Whitney U (two-sided; the paper reports p < 0.05 for all three metrics):\n")
    L.append("| pair | HV U | HV p | GD p | IGD p |")
    L.append("|---|---:|---:|---:|---:|")
    for _, label in ALGORITHMS:
        t = a["tests"][label]
        L.append(f"| H-{label} vs {label} | {_f(t['hv_norm']['U'], 1)} | {_p(t['hv_norm']['p'])} | "
                 f"{_p(t['gd']['p'])} | {_p(t['igd']['p'])} |")
    L.append("\nFeasible members in the final front per scenario (0 = no feasible path after the budget):\n")
    L.append("| run | " + " | ".join(s.name for s in scenarios) + " |")
    L.append("|---|" + "---:|" * len(scenarios))
    for n, v in a["feasible_counts"].items():
        L.append(f"| {n} | " + " | ".join("err" if x is None else str(x) for x in v) + " |")
    L.append("")
    if "hv_boxplot.png" in files:
        L.append("![HV box plots](hv_boxplot.png)\n")
    if "convergence.png" in files:
        L.append("Fig. 6 analogue (per scenario, HV of each generation's feasible front on the scenario's "
                 "Table 2 normalisation, scaled to the worst/best generation of all six runs):\n")
        L.append("![convergence](convergence.png)\n")

    L.append("## Fig. 8 — adaptive number of control points (H-NSGA-III)\n")
    L.append(f"Paper: {PAPER_FIG8}. Ours (HV normalised per scenario among its n_p runs):\n")
    L.append("ANCP counts per scenario: " + ", ".join(
        f"{k} {v}{'' if a['ancp_reached'].get(k, True) else ' (τ not reached)'}" for k, v in a["n_p"].items())
        + " (the paper's runs span n_p = 5…30).\n")
    L.append("| n_p − n_p(ANCP) | mean norm. HV | σ | scenarios | change vs 0 |")
    L.append("|---:|---:|---:|---:|---:|")
    base = a["fig8"][0][0]
    for d in sorted(a["fig8"]):
        m, sd, k = a["fig8"][d]
        ch = "—" if d == 0 or math.isnan(m) or not base else f"{100 * (m - base) / base:+.1f} %"
        L.append(f"| {d:+d} | {_f(m, 3)} | {_f(sd, 2)} | {k} | {ch} |")
    L.append("\nWhy (evidence from the same runs): HV of the *initial* population and of the last generation "
             "on the scenario's Fig. 8 normalisation (scaled over all generations of its n_p runs), the seeds' own "
             "objective after the NURBS fit relative to the fit at ANCP's count (median over the four seeds; "
             "> 1 = the fit lost quality), and the decision-vector size 3 × (free control points):\n")
    L.append("| n_p − n_p(ANCP) | HV gen 0 | HV final | seed objective ratio | decision variables |")
    L.append("|---:|---:|---:|---:|---:|")
    for d in sorted(a["fig8_evidence"]):
        e = a["fig8_evidence"][d]
        L.append(f"| {d:+d} | {_f(e['gen0'][0], 3)} | {_f(e['end'][0], 3)} | {_f(e['seed_ratio'][0], 3)} | "
                 f"{_f(e['n_var'][0], 0)} |")
    L.append("\nThe tension at eq. 13 (fewer points scoring higher) read four ways (issue 19, item 1): on the "
             "figure's shared per-scenario normalisation; on the same ideal/nadir without the best/worst "
             "scaling; each offset against n_p + 0 alone, normalised on those two fronts; and the populations "
             "compared at equal evaluation counts (HV of the feasible non-dominated members, shared "
             "ideal/nadir). Counts: scenarios where the offset scores above n_p + 0.\n")
    L.extend(fig8_readings_lines(a.get("fig8_readings", {})))
    L.append("\n![HV vs n_p](ancp_hv.png)\n")

    f9 = a["fig9"]
    L.append("## Fig. 9 — niching (H-NSGA-III with vs without)\n")
    L.append(f"Paper: {PAPER_FIG9}. Ours:\n")
    L.append("| measure | with niching | without |")
    L.append("|---|---:|---:|")
    L.append(f"| final normalised HV (mean ± σ) | {_f(f9['final_on'][0], 2)} ± {_f(f9['final_on'][1], 2)} | "
             f"{_f(f9['final_off'][0], 2)} ± {_f(f9['final_off'][1], 2)} |")
    L.append(f"| evaluations to the first population with a feasible path | {_f(f9['first_on'][0], 0)} | "
             f"{_f(f9['first_off'][0], 0)} |")
    L.append(f"| evaluations niching saves to reach the other run's final HV (mean curves; negative: "
             f"the run without niching is ahead) | {_f(f9['saved_mean_curve'], 0)} | — |")
    L.append(f"| the same per scenario, mean ± σ | {_f(f9['saved'][0], 0)} ± {_f(f9['saved'][1], 0)} | — |")
    L.append(f"| niches merged after, mean evaluations | {_f(f9['merged'][0], 0)} "
             f"({f9['merged'][2]} runs) | — |")
    forced = f9.get("forced", 0)
    L.append(f"| runs whose niches never all became feasible | {f9['still_niched'] + forced} / "
             f"{len(a['fig9_scenarios'])}"
             + (f" ({forced} merged anyway after {a['settings'].get('niche_stall_generations')} stalled "
                "generations)" if forced else "") + " | — |")
    L.append(f"| seeds feasible on the EA maps before any evolution (all scenarios) | "
             f"{sum(a['seeds_feasible'].values())} / {sum(a['n_seeds'].values())} | — |")
    if "test" in f9:
        L.append(f"\nMann–Whitney on the final normalised HV: p = {_p(f9['test']['p'])}.")
    L.append("\nThe HV traces of a scenario are normalised as in the paper: objectives by the ideal/nadir of "
             "the two final fronts, HV scaled to the worst and best HV over all generations of both runs.")
    L.append("\nPer scenario: " + "; ".join(
        f"{k} {_f(v['final_on'], 2)}/{_f(v['final_off'], 2)} (first feasible {_f(v['first_feasible_on'], 0)}/"
        f"{_f(v['first_feasible_off'], 0)}, merged {v['merged_at']})" for k, v in a["fig9_scenarios"].items()))
    L.append("\n![niching](niching_convergence.png)\n")

    L.append(f"## Table 3 — deviation from the best value found (H-NSGA-III front, {a['table3_n']} scenarios)\n")
    L.append("Rows: the front's extreme point of each objective and its knee point (min-max normalised "
             "distance to the ideal, `missionplanner.selection.knee_point`); columns in the paper's order; "
             "value = (f − f_best) / f_best over the same front. Median over scenarios, paper in brackets "
             "(one example scenario there).\n")
    L.append("| solution | " + " | ".join(TABLE3_ORDER) + " |")
    L.append("|---|" + "---:|" * len(TABLE3_ORDER))
    idx = [OBJECTIVES.index(o) for o in TABLE3_ORDER]
    for row in (*TABLE3_ORDER, "knee"):
        if row not in a["table3"]:
            continue
        med = a["table3"][row]["median"]
        title = "knee point" if row == "knee" else f"best {row}"
        L.append(f"| {title} | " + " | ".join(f"{med[i]:.0f} % ({PAPER_TABLE3[row][c]} %)"
                                             for c, i in enumerate(idx)) + " |")
    if a.get("ceiling") is not None:
        L.append("\n" + ceiling_line(a["ceiling"]))
    if a["table3_example"]:
        name, dev, size = a["table3_example"]
        L.append(f"\nExample scenario {name} (front of {size}): knee point " + ", ".join(
            f"{TABLE3_ORDER[c]} {dev['knee'][i]:.0f} %" for c, i in enumerate(idx)) + ".")
    L.append("")

    L.append("## Wall time per run\n")
    L.append("| run | mean s | σ | runs | total s | of it Dijkstra seeds + ANCP, mean s |")
    L.append("|---|---:|---:|---:|---:|---:|")
    for k, (m, sd, n, tot, pre) in sorted(a["walls"].items()):
        L.append(f"| {k} | {m:.1f} | {sd:.1f} | {n} | {tot:.0f} | {pre:.1f} |")
    L.append(f"\nRuns finished: {meta['finished']} of {meta['expected']} "
             f"({meta['stored']} reused from the store; their wall times are from when they ran). "
             f"Wall time per run includes its own Dijkstra seeds and ANCP.")
    if a["errors"]:
        L.append("\nFailed runs:\n")
        L.extend(f"- {e}" for e in a["errors"])
    L.append("")
    L.append("## Where the results differ from the paper, and why\n")
    L.extend(discussion(a))
    L.append("")
    L.append("## Known differences from the paper's setup\n")
    L.append("- 10 scenarios by default instead of 100.")
    if meta["map"] == "sf_downtown":
        L.append("- The SF extract has no landuse/park/water polygons and no OpenCelliD cells (6 OSM communication "
                 "masts south of the box instead), so the noise and radio maps differ from the paper's Figs. 4–5.")
    elif meta["map"] == "paris":
        L.append(f"- Paris is not the paper's city but the authors' released test scenario (VIAS, "
                 f"`{_display(PARIS_DIR)}`): box {meta['box']}, computed from its `scenario_info.json` (NW origin, "
                 "500 × 500 m) by `box_from_nw_origin`. Their own square lies in a transverse Mercator on the 0° "
                 "meridian, turned about 1.7° against north, so its corners lie up to 15 m from this "
                 "north-aligned box's. Their grid is 5 × 5 × 10 m; the runs here keep Table 1's resolution.")
    else:
        L.append(f"- {meta['map']} is not the paper's city; its box is {meta['box']}.")
    L.append("- The paper does not say how it treats fronts without feasible members; here they score HV 0.")
    L.append("- Fig. 8 in the paper scans n_p = 5…30 absolutely; here ANCP's count ± 5 and ± 10.")
    L.append("- Table 3 in the paper is one scenario; here the median over scenarios (and one example).")
    L.append("- The authors' released code (NikHoh/VIAS 0.1, 2024, after the paper) is not the paper's setup: "
             "DEAP NSGA-III with one-point crossover and Gaussian mutation, 84 weighted Dijkstra seeds, τ = 0.3 "
             "m/m, and the straight line among the hybrid's initial paths with a forced merge of a stalled niche. "
             "The planner follows the paper; the last two are the settings `hybrid_straight_line` and "
             "`niche_stall_generations` (off by default), measured against the defaults in "
             "`benchmarks/results/SETTINGS_COMPARISON_*.md` (`benchmarks/compare_settings.py`).")
    text = "\n".join(L) + "\n"

    S: list[str] = []
    S.append(f"# Paper reproduction summary — {meta['map']}, {n_use} scenarios, {meta['evaluations']} evaluations\n")
    last = meta.get("last_full_run")
    S.append(f"{meta['date']}, commit `{meta['commit']}`, {state}; wall {meta['wall'] / 60:.1f} min with "
             f"{meta['workers']} workers" + (f" ({meta['stored']} runs reused from the store" + (
                 f"; last full run {last['wall'] / 60:.1f} min, {last['date']}" if last else "") + ")"
                 if meta["stored"] else "") + f". Full report: `{meta['report']}` (regenerate with "
             f"`{meta['command']}`).")
    S.append(f"\nPlanner code: commit `{meta['commit']}`, planner-source hash `{meta.get('code', '?')}` (the "
             "stored runs are keyed by it, so a report regenerated later reads exactly these runs)."
             + (f" {meta['note']}" if meta.get("note") else "")
             + (f" Settings: {', '.join(f'`{k}={v!r}`' for k, v in meta['overrides'].items())}."
                if meta.get("overrides") else " Settings: the defaults.")
             + (f" Box W,S,E,N {meta['requested_bbox']} (`--bbox`), towers `{meta['towers']}`."
                if meta.get("requested_bbox") or meta.get("towers") else ""))
    if quick:
        S.append("\n**Too few scenarios for significance.**")
    S.append("\n| optimizer | norm. HV (ours) | paper | GD (ours) | IGD (ours) | infeasible | MWU p (HV), "
             "two-sided | one-sided (hybrid better) |")
    S.append("|---|---:|---:|---:|---:|---:|---:|---:|")
    for n in SOLVERS:
        t = a["table2"][n]
        p = a["tests"][n]["hv_norm"]["p"] if n in a["tests"] else None
        p1 = a["tests"][n].get("hv_norm_1s", {}).get("p", math.nan) if n in a["tests"] else None
        S.append(f"| {n} | {_pct(t['hv_norm'][0])} ± {_f(t['hv_norm'][1], 2)} | {PAPER_TABLE2[n][0]:.0%} | "
                 f"{_f(t['gd'][0])} | {_f(t['igd'][0])} | {t['infeasible']}/{n_use} | "
                 f"{'' if p is None else _p(p)} | {'' if p1 is None else _p(p1)} |")
    S.append("\n| check | result | evidence |")
    S.append("|---|---|---|")
    for what, ok, ev in checks(a):
        S.append(f"| {what} | {'n/a' if ok is None else ('PASS' if ok else 'FAIL')} | {ev} |")
    S.extend(summary_details(a))
    return text, "\n".join(S) + "\n"


def summary_details(a: dict[str, Any]) -> list[str]:
    """SUMMARY.md's sections after the checks: strata, distributions, Fig. 8 readings, Fig. 9,
    Table 3 (issue 19's acceptance, every number from the stored runs)."""
    S: list[str] = []
    if a.get("strata"):
        S.append("\n### Table 2 by stratum\n")
        S.append("Normalised HV μ per solver; p: hybrid vs standard, Mann–Whitney two-sided / one-sided.\n")
        S.extend(strata_table(a["strata"]))
    dq, nq = a.get("distance_quartiles"), a.get("n_p_quartiles")
    if dq:
        S.append("\nStart–goal distance min / quartiles / max: " + " / ".join(f"{v:.0f}" for v in dq) + " m.")
    if nq:
        S.append("ANCP n_p min / quartiles / max: " + " / ".join(f"{v:g}" for v in nq)
                 + f"; Spearman ρ(n_p, distance) = {_f(a.get('np_distance_corr', math.nan), 2)}.")
    f8 = a["fig8"]
    S.append("\n### Fig. 8\n")
    S.append("Mean normalised HV by offset: " + ", ".join(
        f"{d:+d}: {_f(f8[d][0], 2)} (n = {f8[d][2]})" for d in sorted(f8)) + ".\n")
    S.extend(fig8_readings_lines(a.get("fig8_readings", {})))
    f9 = a["fig9"]
    S.append("\n### Fig. 9\n")
    S.append(f"Final normalised HV with / without niching {_f(f9['final_on'][0], 2)} / {_f(f9['final_off'][0], 2)} "
             f"(p = {_p(f9.get('test', {}).get('p', math.nan))}, two-sided, {len(a.get('fig9_scenarios', {}))} "
             f"scenarios); niches merged after {_f(f9['merged'][0], 0)} evaluations on average "
             f"({f9['merged'][2]} runs); H-NSGA-III runs still niched at the end: {f9['still_niched']}"
             + (f" (+{f9['forced']} force-merged)" if f9.get("forced") else "") + "; all hybrids still niched "
             "at the end: " + ", ".join(f"{n} {k}" for n, k in a.get("ended_niched", {}).items()) + ".")
    t3 = a.get("table3", {})
    if t3:
        idx = [OBJECTIVES.index(o) for o in TABLE3_ORDER]
        S.append(f"\n### Table 3 (H-NSGA-III fronts, median of {a['table3_n']} scenarios; paper in brackets)\n")
        S.append("| solution | " + " | ".join(TABLE3_ORDER) + " |")
        S.append("|---|" + "---:|" * len(TABLE3_ORDER))
        for row in (*TABLE3_ORDER, "knee"):
            if row in t3:
                med = t3[row]["median"]
                S.append(f"| {'knee point' if row == 'knee' else 'best ' + row} | " + " | ".join(
                    f"{med[i]:.0f} % ({PAPER_TABLE3[row][c]} %)" for c, i in enumerate(idx)) + " |")
        if a.get("ceiling") is not None:
            S.append("\n" + ceiling_line(a["ceiling"]))
    return S


def strata_table(strata: dict[str, Any]) -> list[str]:
    """Markdown rows of Table 2 by stratum (`table2_by_stratum`)."""
    L = ["| stratum | n | " + " | ".join(SOLVERS) + " | " + " | ".join(f"p {lb}" for _, lb in ALGORITHMS) + " |",
         "|---|---:|" + "---:|" * (len(SOLVERS) + len(ALGORITHMS))]
    for name, row in strata.items():
        L.append(f"| {name} | {row['n']} | " + " | ".join(_pct(row[n][0]) for n in SOLVERS) + " | "
                 + " | ".join(f"{_p(row[f'p {lb}'])} / {_p(row.get(f'p1 {lb}', math.nan))}"
                              for _, lb in ALGORITHMS) + " |")
    return L


def fig8_readings_lines(r: dict[str, Any]) -> list[str]:
    """Markdown of `fig8_readings`: the comparison of each offset with n_p + 0 under each reading."""
    if not r.get("offsets"):
        return ["No Fig. 8 runs to compare."]
    cps = r["checkpoints"]
    L = ["| n_p − n_p(ANCP) | scenarios | above n_p+0: shared norm. (the figure) | shared, unscaled HV | "
         "pair-normalised HV (median ratio HV_d/HV_0; Wilcoxon p) | "
         + " | ".join(f"population HV at {c} evaluations" for c in cps) + " | evaluations spent |",
         "|---:|---:|---:|---:|---:|" + "---:|" * len(cps) + "---:|"]
    for d in r["offsets"]:
        row = r["per_offset"][d]
        n = row["n"]
        L.append(f"| {d:+d} | {n} | {row['shared_wins']}/{n} | {row['raw_wins']}/{n} (ratio "
                 f"{_f(row['raw_ratio'], 3)}) | {row['pair_wins']}/{n} ({_f(row['pair_ratio'], 3)}; "
                 f"p = {_p(row['pair_p'])}) | " + " | ".join(f"{row['at'][c]}/{n}" for c in cps)
                 + f" | {_f(row['evaluations'][0], 0)} |")
    L.append(f"\nn_p + 0 spent {_f(r['evaluations_0'][0], 0)} evaluations on average.")
    if r.get("by_stratum"):
        offs = [0, *r["offsets"]]
        L.append("\nFig. 8 by stratum (mean normalised HV per offset, shared normalisation; n_p quartiles):\n")
        L.append("| stratum | scenarios | n_p min / median / max | " + " | ".join(f"{d:+d}" for d in offs) + " |")
        L.append("|---|---:|---|" + "---:|" * len(offs))
        for name, row in r["by_stratum"].items():
            q = row["n_p"]
            L.append(f"| {name} | {row['n']} | " + (f"{q[0]:g} / {q[2]:g} / {q[4]:g}" if q else "n/a") + " | "
                     + " | ".join(_f(row[d][0], 2) for d in offs) + " |")
    return L


def ceiling_line(c: dict[str, Any]) -> str:
    """One sentence: Pareto paths above the legal ceiling (issue 19, item 3)."""
    if not c.get("runs"):
        return "Pareto paths above the legal ceiling: not recorded in these runs (stored before the heights were kept)."
    q, hq = c["noise_optimum_top"], c["highest"]
    return (f"Pareto paths above the {c['limit']:g} m legal ceiling (H-NSGA-III): {c['above']} of {c['paths']} "
            f"({_pct(c['above'] / c['paths']) if c['paths'] else 'n/a'}), in {c['runs_above']} of {c['runs']} runs; "
            f"highest point of the noise-optimal path min / median / max {q[0]:.0f} / {q[2]:.0f} / {q[4]:.0f} m; "
            f"highest point of each front {hq[0]:.0f} / {hq[2]:.0f} / {hq[4]:.0f} m.")


def _jsonable(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.floating, float)):
        return None if math.isnan(float(o)) else float(o)
    if isinstance(o, np.integer):
        return int(o)
    return o


# ==================================================================================================
# command line
# ==================================================================================================

def resolve_map(name: str) -> tuple[str, str]:
    """``--map`` → (key, source for `load_or_build_maps`).

    Raises
    ------
    InputError
        An unknown name that is no existing file.
    """
    key = MAP_ALIASES.get(name.lower())
    if key == "sf_downtown":
        return key, str(SHARED_MAPS / "sf_downtown" / "sf_downtown.osm")
    if key == "helsinki":
        return key, "helsinki"
    if key == "paris":
        return key, str(PARIS_DIR / PARIS_OSM)
    p = Path(name)
    if p.is_file():
        return p.name.split(".")[0].lower(), str(p)
    raise InputError(f"--map {name!r}: use sf, helsinki, paris or the path of an OSM/PBF file")


def box_from_nw_origin(*, lon: float, lat: float, x_length: float, y_length: float, decimals: int = 6
                       ) -> tuple[float, float, float, float]:
    """W, S, E, N (degrees) of the box whose north-west corner is (``lon``, ``lat``) and whose local
    frame (`LocalFrame.from_bbox`: width along the centre parallel, depth along the centre meridian)
    measures ``x_length`` × ``y_length`` metres; E and S are rounded outwards to ``decimals``, so the
    frame is never smaller (the map grid then trims it to whole cells).

    The authors' scenario files give the box this way (``map_NW_origin_lon/lat``, ``x_length``,
    ``y_length``); their own square lies in a transverse Mercator on the 0° meridian, so it is turned
    by that projection's meridian convergence (about 1.7° in Paris) against this north-aligned one.

    Examples
    --------
    >>> box_from_nw_origin(lon=2.291197, lat=48.860349, x_length=500, y_length=500)
    (2.291197, 48.855852, 2.298011, 48.860349)
    """
    from missionplanner.geo import LocalFrame

    if x_length <= 0 or y_length <= 0:
        raise InputError(f"the box must have a positive size, got {x_length} x {y_length} m")
    east, south = lon + x_length / (111320.0 * math.cos(math.radians(lat))), lat - y_length / 111200.0
    for _ in range(50):  # Newton-like steps on the frame's own measure; converges to < 1e-6 m
        lx, ly, _ = LocalFrame.from_bbox(west=lon, south=south, east=east, north=lat).size
        east += (x_length - lx) / (111320.0 * math.cos(math.radians(0.5 * (south + lat))))
        south -= (y_length - ly) / 111200.0
        if abs(lx - x_length) < 1e-6 and abs(ly - y_length) < 1e-6:
            break
    k = 10.0 ** decimals
    return (lon, math.floor(south * k) / k, math.ceil(east * k) / k, lat)


RESULTS = REPO / "benchmarks" / "results"  # the committed SUMMARY.md lives here; smoke runs go to quick/


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--map", default="sf", help="sf (default), helsinki, or an OSM/PBF file")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--scenarios", type=int, default=None, help="number of generated scenarios (default 10)")
    g.add_argument("--scenario-file", type=Path, default=None, help="JSON start/goal pairs (scenarios.json form)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the scenarios and the planner runs")
    ap.add_argument("--quick", action="store_true", help="2 scenarios: a smoke run, too few for significance")
    ap.add_argument("--workers", type=int, default=2, help="process pool size (1 = in this process)")
    ap.add_argument("--evaluations", type=int, default=5000, help="evaluation budget of every run")
    ap.add_argument("--min-distance", type=float, default=None,
                    help="start-goal distance of generated scenarios, m (default 1000 SF, 500 Helsinki)")
    ap.add_argument("--out", type=Path, default=None,
                    help="output folder (default benchmarks/results; with --quick benchmarks/results/quick, "
                         "so a smoke run never replaces the committed SUMMARY.md)")
    ap.add_argument("--bbox", default=None, metavar="W,S,E,N",
                    help="planning box in degrees (default: the map file's declared bounds), e.g. the "
                         "authors' Paris scenario box")
    ap.add_argument("--towers", type=Path, default=None, metavar="CSV",
                    help="OpenCelliD tower export for the radio map (default: the map's own towers)")
    ap.add_argument("--cache-dir", type=Path, default=REPO / "maps" / "cache", help="map cache folder")
    ap.add_argument("--fresh", action="store_true", help="ignore runs stored by earlier invocations")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="overrides",
                    help="a planner setting for every run, e.g. ancp_normalisation=none (repeatable; "
                         "the report names it, stored runs are kept apart)")
    ap.add_argument("--note", default="", help="a sentence for SUMMARY.md beside the planner commit, e.g. what "
                    "later commits changed")
    ap.add_argument("--report-only", action="store_true",
                    help="run nothing: report the stored runs (a partial benchmark is labelled PARTIAL)")
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error("--workers must be at least 1")
    if args.evaluations < 100:
        ap.error("--evaluations must be at least one population (100)")
    if args.scenarios is not None and args.scenarios < 1:
        ap.error("--scenarios must be at least 1")
    if args.fresh and args.report_only:
        ap.error("--fresh and --report-only exclude each other")
    if args.quick and args.scenario_file is None and args.scenarios is None:
        args.scenarios = 2
    if args.out is None:
        args.out = RESULTS / "quick" if args.quick else RESULTS
    if args.scenarios is None and args.scenario_file is None:
        args.scenarios = 10
    try:
        args.overrides = parse_overrides(args.overrides)
    except InputError as exc:
        ap.error(str(exc))
    if args.bbox is not None:
        try:
            box = tuple(float(v) for v in str(args.bbox).split(","))
        except ValueError:
            box = ()
        if len(box) != 4 or not (box[0] < box[2] and box[1] < box[3]):
            ap.error(f"--bbox {args.bbox!r}: give W,S,E,N in degrees, west < east and south < north")
        args.bbox = box
    if args.towers is not None and not args.towers.is_file():
        ap.error(f"--towers {args.towers}: no such file")
    return args


def _display(path: Path) -> str:
    """A path relative to the repository when it lies inside it (as the summary shows it)."""
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        return _main(args, argv)
    except MissionPlannerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code


def _main(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    from missionplanner.maps import load_or_build_maps

    t_start = time.perf_counter()
    key, source = resolve_map(args.map)
    pairs = read_scenario_file(args.scenario_file, map_key=key) if args.scenario_file else None
    if args.quick and pairs is not None:
        pairs = pairs[:2]
    # worker processes each use one core; BLAS threads on top would oversubscribe the machine
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    maps = load_or_build_maps(source, cache_dir=args.cache_dir, progress=False,
                              **map_options(args.overrides, bbox=args.bbox, towers=args.towers))
    cache = maps.metadata.get("cache", "")
    if pairs is not None:
        scenarios = file_scenarios(maps, pairs, seed=args.seed, where=f"scenario file {args.scenario_file}")
        origin = f"from {args.scenario_file}"
    else:
        dmin = args.min_distance if args.min_distance is not None else MIN_DISTANCE.get(key, 1000.0)
        scenarios = generated_scenarios(maps, n=args.scenarios, min_distance=dmin, seed=args.seed)
        origin = (f"generated with seed {args.seed}: street level, ≥ {MIN_CLEARANCE:g} m from buildings, "
                  f"inner {INNER_FRACTION:.0%} of the box, ≥ {dmin:g} m apart")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / f"scenarios_{key}.json",
                  json.dumps([s.as_dict() for s in scenarios], indent=1).encode())
    print(f"{len(scenarios)} scenarios on {key} ({origin}); {args.evaluations} evaluations per run; "
          f"{args.workers} workers; maps {cache}", flush=True)
    # the cache file name holds the hash of the map inputs and settings: stored runs follow the maps
    map_id = Path(str(cache).split()[-1]).name if cache else key
    runner = Runner(source=source, cache_dir=args.cache_dir, store=out / "runs" / key,
                    evaluations=args.evaluations, workers=args.workers, fresh=args.fresh,
                    execute=not args.report_only,
                    log=lambda m: print(m, flush=True), map_id=map_id, overrides=args.overrides,
                    bbox=args.bbox, towers=None if args.towers is None else str(args.towers))
    results = runner.run(scenarios)
    wall = time.perf_counter() - t_start
    from missionplanner.settings import DEFAULT

    a = analyse(scenarios, results, evaluations=args.evaluations,
                line_heights={s.name: line_max_height(maps, s) for s in scenarios},
                min_flight_height=float(maps.min_flight_height),
                spread=float(DEFAULT.seed_mutation_sigma * DEFAULT.dijkstra_resolution[0]),
                map_spread=map_spread(maps), legal_ceiling=float(DEFAULT.legal_ceiling))
    expected = len(scenarios) * (len(SOLVERS) + 1) + sum(
        len(ancp_counts(v["n_p"], n_min=v["n_min"])) for v in a["fig8_scenarios"].values())
    finished = sum(1 for r in results if not r.get("error"))
    files = plots(a, out)
    w, s_, e, n = maps.frame.bbox
    meta = {"map": key, "source": source, "box": f"W,S,E,N {w:.5f},{s_:.5f},{e:.5f},{n:.5f}, "
                                                 f"{maps.spec.extent[0]:g} x {maps.spec.extent[1]:g} x "
                                                 f"{maps.spec.extent[2]:g} m",
            "cache": runner.map_id, "evaluations": args.evaluations, "workers": args.workers,
            "quick": args.quick, "wall": wall, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "commit": _commit(), "machine": f"{os.cpu_count()} cores, {platform.platform(terse=True)}",
            "command": " ".join(["python benchmarks/reproduce.py",
                                 *(argv if argv is not None else sys.argv[1:])]),
            "scenario_origin": origin, "finished": finished, "expected": expected,
            "overrides": dict(args.overrides), "code": runner.code, "note": args.note,
            "requested_bbox": None if args.bbox is None else ",".join(f"{v:.6f}" for v in args.bbox),
            "towers": None if args.towers is None else _display(args.towers),
            "report": _display(out / "REPORT.md"),
            "stored": sum(1 for r in results if r.get("cached")),
            "complete": finished == expected and not a["errors"]}
    fresh_file = out / "runs" / key / "last_full_run.json"
    if meta["complete"] and meta["stored"] == 0:
        write_atomic(fresh_file, json.dumps({k: meta[k] for k in ("wall", "date", "commit", "workers",
                                                                   "command", "expected")}).encode())
    if fresh_file.is_file():
        meta["last_full_run"] = json.loads(fresh_file.read_text())
    a["map"] = key
    used = DEFAULT.replace(**args.overrides)
    a["settings"] = {"pareto_archive": used.pareto_archive, "ancp_normalisation": used.ancp_normalisation,
                     "ancp_tau": used.ancp_tau, "hybrid_straight_line": used.hybrid_straight_line,
                     "niche_stall_generations": used.niche_stall_generations}
    text, summary = report(a, scenarios=scenarios, meta=meta, files=files)
    write_atomic(out / "REPORT.md", text.encode())
    write_atomic(out / "SUMMARY.md", summary.encode())
    write_atomic(out / "results.json", json.dumps(_jsonable({"meta": meta, "analysis": a}), indent=1).encode())
    print(summary)
    print(f"wall {wall / 60:.1f} min; report {out / 'REPORT.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
