"""The reproduction's planner runs, on `missionplanner.batch.plan_batch`: one batch task per (scenario,
solver), each run's log in ``STORE/runs/NAME.mcap``.

Per scenario: Table 2's six solvers (hybrid and ``standard``), Fig. 9's H-NSGA-III without niching,
then Fig. 8's n_p offsets once the scenario's H-NSGA-III run has told its ANCP count (a second batch).
What the analysis reads beyond the log's row (every generation's population and feasibility, the
seeds' objectives and constraints, the niching record, stage timings) is collected on the worker by
`collect` and kept in the log too (`missionplanner.batch.runner.EXTRA_TOPIC`), so a finished run
is read back, not planned again: the resume key is the batch's (pair, settings, maps, planner code).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from missionplanner.batch.runner import planner_code_version
from missionplanner.objectives import OBJECTIVES

from .pairs import Scenario, map_options
from .paper import ALGORITHMS, ANCP_OFFSETS, NO_NICHE, SOLVERS
from .stats import ancp_counts

#: a run's stored result fields that the analysis reads (besides scenario, label, error, wall)
RESULT_FIELDS = ("F", "feasible", "n_control", "n_min", "evaluations", "niching_info", "timings", "history",
                 "seed_F", "seed_G", "ancp_reached", "top")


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

    @property
    def name(self) -> str:
        """The run's log name: scenario and solver, in the characters a batch name may hold."""
        return re.sub(r"[^A-Za-z0-9._-]+", "_", f"{self.scenario.name}-{label_slug(self.label)}")[:100]

    def overrides(self) -> dict[str, Any]:
        """The settings this run changes from the reproduction's (its solver, seed and niching)."""
        return {"algorithm": self.algorithm, "random_seed": int(self.scenario.seed), "niching": self.niching}


def label_slug(label: str) -> str:
    """A solver label as it ends a run's log name (``n_p+5`` → ``n_p_plus5``)."""
    return label.replace("+", "_plus").replace(" (no niching)", "_no-niching")


def stored_fronts(store: str | Path) -> dict[tuple[str, str], np.ndarray]:
    """The feasible final members of every run log under ``store/runs`` by (scenario, label), read from
    the logs' `collect` records (runs without a result are left out): what
    ``benchmarks/compare_settings.py`` compares."""
    from missionplanner.batch.runner import read_extra

    labels = [*SOLVERS, NO_NICHE, *(f"n_p{d:+d}" for d in ANCP_OFFSETS)]
    slugs = sorted(((label_slug(lb), lb) for lb in labels), key=lambda x: -len(x[0]))  # H-X before X
    out: dict[tuple[str, str], np.ndarray] = {}
    for f in sorted((Path(store) / "runs").glob("*.mcap")):
        slug, label = next(((sl, lb) for sl, lb in slugs if f.stem.endswith("-" + sl)), ("", ""))
        extra = read_extra(f) if slug else None
        if extra is not None:
            F = _rows(extra["F"], len(OBJECTIVES))
            out[(f.stem[:-len(slug) - 1], label)] = F[np.asarray(extra["feasible"], dtype=bool).reshape(-1)]
    return out


def table2_tasks(s: Scenario) -> list[RunTask]:
    tasks = []
    for alg, label in ALGORITHMS:
        tasks.append(RunTask(s, f"H-{label}", alg))
        tasks.append(RunTask(s, label, alg, standard=True))
    return tasks


def fig8_tasks(s: Scenario, *, n_p: int, n_min: int) -> list[RunTask]:
    return [RunTask(s, f"n_p{d:+d}", "nsga3", n_control=n, offset=d)
            for d, n in ancp_counts(n_p, n_min=n_min).items()]


def collect(result: Any, *, maps: Any, task: Any) -> dict[str, Any]:
    """On the worker, after a run: what the analysis needs that the log's row does not hold.

    Self-contained (only `missionplanner` imports), because the cluster may import nothing of this
    folder: the function travels by value.
    """
    from missionplanner.fit import min_control_points
    from missionplanner.runlog.writer import blas_kernels

    start, goal = np.array(task.start, dtype=float), np.array(task.goal, dtype=float)
    return {
        "wall": float(result.timings.get("total", math.nan)),
        "F": np.asarray(result.F, dtype=float), "feasible": np.asarray(result.feasible, dtype=bool),
        "n_min": int(min_control_points(start=start, goal=goal, min_height=float(maps.min_flight_height))),
        "niching_info": dict(result.niching), "timings": {k: float(v) for k, v in result.timings.items()},
        "history": [{"evaluations": int(h["evaluations"]), "niched": bool(h["niched"]),
                     "F": np.asarray(h["F"], dtype=float), "feasible": np.asarray(h["feasible"], dtype=bool)}
                    for h in result.history],
        "seed_F": np.asarray(result.seed_F, dtype=float), "seed_G": np.asarray(result.seed_G, dtype=float),
        "ancp_reached": bool(result.ancp.reached),
        # highest sample of each Pareto path, m above ground (the legal-ceiling count)
        "top": np.asarray(result.points[..., 2].max(axis=1), dtype=float),
        # one seed gives one result per CPU family (README, "Reproducibility"): the report counts them
        "blas": blas_kernels(),
    }


def _rows(values: Any, width: int) -> np.ndarray:
    """A (K, width) float array from stored JSON (null → NaN), (0, width) when empty."""
    a = np.asarray(values if values is not None else [], dtype=float)
    return a.reshape(-1, width) if a.size else np.empty((0, width))


def result_of(task: RunTask, row: Mapping[str, Any], extra: Mapping[str, Any] | None) -> dict[str, Any]:
    """The analysis's view of one finished batch row and its `collect` record."""
    base = {"scenario": task.scenario.name, "label": task.label, "algorithm": task.algorithm,
            "standard": task.standard, "niching": task.niching, "offset": task.offset,
            "worker": row.get("worker"), "cached": bool(row.get("resumed")), "log": row.get("log")}
    if row.get("status") not in ("ok", "infeasible") or extra is None:
        return dict(base, error=row.get("error") or f"no result ({row.get('status')})",
                    wall=float(row.get("wall_s") or math.nan))
    n_obj = len(OBJECTIVES)
    seed_F = _rows(extra["seed_F"], n_obj)
    seed_G = np.asarray(extra["seed_G"] if extra["seed_G"] is not None else [], dtype=float)
    seed_G = seed_G.reshape(len(seed_F), -1) if seed_G.size else np.empty((len(seed_F), 0))
    return dict(base, error=None, wall=float(extra["wall"]), F=_rows(extra["F"], n_obj),
                feasible=np.asarray(extra["feasible"], dtype=bool).reshape(-1), n_control=int(row["n_p"]),
                n_min=int(extra["n_min"]), evaluations=int(row["evaluations"]),
                niching_info=dict(extra["niching_info"]), timings=dict(extra["timings"]),
                history=[{"evaluations": int(h["evaluations"]), "niched": bool(h["niched"]),
                          "F": _rows(h["F"], n_obj), "feasible": np.asarray(h["feasible"], dtype=bool).reshape(-1)}
                         for h in extra["history"]],
                seed_F=seed_F, seed_G=seed_G, ancp_reached=bool(extra["ancp_reached"]),
                top=np.asarray(extra["top"], dtype=float).reshape(-1), blas=extra.get("blas"))


@dataclass
class Runner:
    """Runs the reproduction's tasks with `missionplanner.batch.plan_batch` (a local cluster of
    ``workers`` processes, or the cluster at ``scheduler``) and reads back the stored ones.

    ``store`` is the folder of the map's runs: logs go to ``store/runs``. ``maps`` default to the cached
    maps of ``source`` (``overrides``' map settings, ``bbox``, ``towers``).
    """

    source: str
    cache_dir: Path
    store: Path
    evaluations: int
    workers: int
    fresh: bool = False
    execute: bool = True  # False: only collect stored runs (``--report-only``)
    log: Callable[[str], None] = print
    code: str = field(default_factory=planner_code_version)
    map_id: str = ""  # the map cache's name, for the report (the resume key hashes the maps themselves)
    overrides: dict[str, Any] = field(default_factory=dict)
    bbox: tuple[float, float, float, float] | None = None
    towers: str | None = None
    only: tuple[str, ...] | None = None  # run only these labels (no Fig. 8 offsets), e.g. Table 3's
    maps: Any = None
    scheduler: str | None = None
    client: Any = None

    def __post_init__(self) -> None:
        if self.overrides:  # runs with other settings are other runs (the report names the code so)
            self.code += "-" + hashlib.sha256(json.dumps(self.overrides, sort_keys=True).encode()).hexdigest()[:8]

    def _maps(self) -> Any:
        if self.maps is None:
            from missionplanner.maps import load_or_build_maps

            self.maps = load_or_build_maps(self.source, cache_dir=self.cache_dir, progress=False,
                                           **map_options(dict(self.overrides), bbox=self.bbox, towers=self.towers))
        return self.maps

    def run(self, scenarios: Sequence[Scenario]) -> list[dict[str, Any]]:
        """Table 2 and Fig. 9 runs, then each scenario's Fig. 8 runs once its H-NSGA-III run has
        told the ANCP count; stored runs are read back (all of them, and only them, with
        ``execute=False``)."""
        from missionplanner.batch.runner import BatchTask, connect
        from missionplanner.settings import DEFAULT

        maps = self._maps()
        settings = DEFAULT.replace(**self.overrides).replace(evaluations=int(self.evaluations))
        queue = [t for s in scenarios for t in table2_tasks(s)]
        queue += [RunTask(s, NO_NICHE, "nsga3", niching=False) for s in scenarios]
        if self.only is not None:
            queue = [t for t in queue if t.label in self.only]
        total = len(queue) + (len(scenarios) * len(ANCP_OFFSETS) if self.only is None else 0)
        results: list[dict[str, Any]] = []

        def batch_tasks(tasks: Sequence[RunTask]) -> list[BatchTask]:
            from missionplanner.batch.pairs import Pair

            return [BatchTask(Pair(t.name, t.scenario.start_geodetic, t.scenario.goal_geodetic),
                              t.scenario.start, t.scenario.goal, overrides=t.overrides(), standard=t.standard,
                              n_control=t.n_control) for t in tasks]

        def done(task: RunTask, res: dict[str, Any]) -> None:
            results.append(res)
            tag = "stored" if res.get("cached") else f"{res['wall']:6.1f} s"
            state = (res["error"] if res["error"] else
                     f"n_p {res['n_control']:2d}, front {int(np.sum(res['feasible']))} feasible / "
                     f"{len(res['feasible'])}")
            self.log(f"[{len(results):3d}/{total:3d}] {task.scenario.name} {task.label:<24} {tag}  {state}")

        workers = None if self.scheduler else self.workers
        with contextlib.ExitStack() as stack:
            client = self.client

            def phase(tasks: list[RunTask]) -> list[dict[str, Any] | None]:
                """Each task's result, None for one that is not stored (``execute=False``)."""
                nonlocal client
                from missionplanner.batch.runner import plan_batch, stored_runs

                jobs = batch_tasks(tasks)
                if not jobs:
                    return []
                if not self.execute:
                    got = stored_runs(jobs, maps=maps, out=self.store, settings=settings, extras=True)
                    out = [None if g is None else result_of(t, *g) for t, g in zip(tasks, got, strict=True)]
                else:
                    if client is None and (self.fresh or not all(stored_runs(jobs, maps=maps, out=self.store,
                                                                             settings=settings))):
                        # one cluster for both batches, and none when everything is stored
                        client = stack.enter_context(connect(workers=workers, scheduler=self.scheduler))
                    _pickle_by_value()
                    run = plan_batch(jobs, maps=maps, out=self.store, settings=settings, city=self.source,
                                     client=client, workers=workers, scheduler=None if client else self.scheduler,
                                     resume=not self.fresh, collect=collect)
                    out = [result_of(t, row, run.extras.get(t.name)) for t, row in zip(tasks, run.rows, strict=True)]
                for t, r in zip(tasks, out, strict=True):
                    if r is not None:
                        done(t, r)
                return out

            first = phase(queue)
            if self.only is None:
                phase([nxt for t, r in zip(queue, first, strict=True)
                       if t.label == "H-NSGA-III" and r is not None and not r["error"]
                       for nxt in fig8_tasks(t.scenario, n_p=r["n_control"], n_min=r["n_min"])])
        return results


def _pickle_by_value() -> None:
    """`collect` goes to the workers as code, not as a reference to this folder, which a remote
    worker does not have."""
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
