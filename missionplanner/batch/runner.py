"""Plan many start/goal pairs over one city on a Dask cluster: `plan_batch`.

The maps are built or loaded once, by the caller, and **scattered** to the workers once per worker
(``Client.scatter(..., broadcast=True)``); each task names the scattered maps, so a worker holds one
copy whatever its number of tasks, and a worker that joins later copies them from a peer. Scatter was
chosen over memory-mapping the map cache because it works the same on a multi-machine cluster whose
workers share no disk (and no cache) with the client, and for maps built without a cache; a worker's
maps cost one copy of their in-memory size (`map_bytes`). On one machine, reading a memory-mapped cache
would share the pages between workers instead: not done yet.

Each pair is planned by `missionplanner.planner.plan_path` on a worker, which writes the pair's run
log with the same `missionplanner.runlog.RunLogWriter` calls as ``missionplanner plan`` (settings,
maps, generations, Pareto set, selection, status) into its own temporary folder and sends the finished
file back. The client alone writes ``OUT/runs/NAME.mcap``, atomically (`missionplanner.fileio`), as
each result arrives: no shared disk is needed, two writers never race for one name, and a pair that
was interrupted leaves no file under its name.

A worker writes into a folder of its own, ``missionplanner-batch-PID-*`` in its temporary directory
(`tempfile.gettempdir`); one killed mid-pair leaves it behind, and the next pair planned on that host,
or the end of the batch on every worker, removes each such folder whose process is gone
(`remove_orphans`).

A caller that needs more of a run than its row (the reproduction: every generation, the seeds) gives
``collect``, called on the worker with the planner's result; what it returns is kept in the log as one
JSON message on `EXTRA_TOPIC` and comes back in `BatchRun.extras`, for resumed pairs too.

Resume: every log carries the pair's key in an MCAP metadata record ``batch`` (pair, settings, map
hash, planner code version, selection rule). A pair whose log exists with the same key is not planned
again; its row is read back from that record.

Faults: a pair whose planning fails (no seed path, a bug, …) is a row with its error and a log that
says so; the other pairs go on. A worker that dies mid-pair is noticed by the scheduler, which runs the
pair again on another worker (Dask's ``allowed-failures``); only after that many deaths is the pair
a row with status ``error``. Results are collected once per task, so none is lost or duplicated.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import os
import resource
import socket
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.batch.pairs import Pair
from missionplanner.errors import InputError, MissionPlannerError
from missionplanner.settings import DEFAULT, Settings

if TYPE_CHECKING:
    from distributed import Client

    from missionplanner.grids import MapSet

__all__ = ["BatchTask", "BatchRun", "plan_batch", "connect", "map_hash", "map_bytes", "planner_code_version",
           "task_key", "read_log_record", "read_extra", "stored_runs", "remove_orphans", "STATUSES", "ROW_FIELDS",
           "LOCAL_CLUSTER_CONFIG", "EXTRA_TOPIC"]

# ok: planned, a feasible path selected; infeasible: planned, no Pareto path feasible (the row holds the
# least bad one); failed: the planner refused (MissionPlannerError); error: a bug or a worker that kept
# dying. A log with ok, infeasible or failed is final; an error is tried again by the next run.
STATUSES = ("ok", "infeasible", "failed", "error")
# every row has these keys (None where a failed pair has no value); summary.csv's columns
ROW_FIELDS = ("name", "status", "length_m", "n_p", "pareto_size", "n_feasible", "selected", "risk", "radio",
              "energy", "noise", "energy_wh", "flight_time_s", "evaluations", "wall_s", "cpu_s", "worker",
              "worker_peak_mb", "resumed", "log", "error")
FINAL = ("ok", "infeasible", "failed")
# scatters of the maps before the pairs still unplanned are given up: the maps go only with the last
# worker that holds them, so this is the number of times every worker can die and the batch go on
MAX_SCATTERS = 3

# How `connect` starts its local cluster, so that a worker plans at the speed of a plain process
# (bench_batch.py: +62 % CPU per pair before, measured per thread and in page faults):
LOCAL_CLUSTER_CONFIG: dict[str, Any] = {
    # no statistical profiler: it sampled the planner's deep Python stacks every 10 ms and cost 20-30 %
    "distributed.worker.profile.enabled": False,
    # glibc's own malloc, not Dask's MALLOC_TRIM_THRESHOLD_=65536: setting any malloc threshold turns off
    # glibc's dynamic mmap threshold, so every numpy temporary above 128 KiB became a fresh mmap,
    # page-faulted in and unmapped again (20-30x the page faults, +40-60 % CPU per pair as system time)
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    # the event loop's housekeeping less often: each wake-up takes the GIL from the pair being planned,
    # and at the defaults (20 ms tick, 100 ms memory check, 500 ms system monitor) it cost ~2 % of a core
    # per second of wall time, which a loaded machine stretches into 10 % of a pair's CPU; with these 0.5 %
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}
# glibc's mallopt parameters (malloc.h), and the values its dynamic thresholds settle at on 64-bit Linux
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_MAX = 32 << 20
_malloc_checked = False

# Planner sources whose change makes a stored log or a stored reproduction run stale (with the
# selection, which picks the row's path). The package layouts that replace a module are listed too; a
# name that does not exist adds nothing, so the version stays what it was until a file really changes.
CODE_FILES = ("planner.py", "planner", "seeding.py", "seeding", "gridsearch.py", "fit.py", "ancp.py",
              "evaluation.py", "problem.py", "curve.py", "grids.py", "settings.py", "objectives",
              "selection.py", "archive.py", "metrics.py")
# the `collect` record of a log: one JSON message, any object (its caller knows its fields)
EXTRA_TOPIC = "/batch/extra"
_EXTRA_SCHEMA = {"type": "object", "description": "what a batch caller's collect function returned for this run"}
# a worker's temporary log folders: the PID says whether the worker that made one is still alive
_TMP_PREFIX = "missionplanner-batch-"


@dataclass(frozen=True)
class BatchTask:
    """One pair to plan, with its own settings overrides.

    Parameters
    ----------
    pair
        Name and geodetic start/goal; the name is the log's file name.
    start, goal
        The pair's local points (`missionplanner.batch.pairs.check_pairs`), metres.
    overrides
        Settings changed for this task only (``niching=False``, ``random_seed=7``, …); the map settings
        belong to the maps and cannot change per task.
    standard
        The paper's baseline (no seeds, straight-line initial paths).
    n_control
        A fixed n_p instead of ANCP's.
    select
        Selection rule (``knee``, ``weights:risk=1,…``, ``index:K``).
    """

    pair: Pair
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    overrides: Mapping[str, Any] = field(default_factory=dict)
    standard: bool = False
    n_control: int | None = None
    select: str = "knee"

    @property
    def name(self) -> str:
        return self.pair.name

    def settings(self, base: Settings) -> Settings:
        """``base`` with this task's overrides.

        Raises
        ------
        InputError
            An unknown setting, or a map setting (they belong to the maps).
        """
        from missionplanner.maps import MAP_SETTINGS

        bad = sorted(k for k in self.overrides if k in MAP_SETTINGS)
        if bad:
            raise InputError(f"pair {self.name}: {', '.join(bad)} are map settings; they apply to the whole "
                             "batch (--set), not to one task")
        try:
            return base.replace(**dict(self.overrides))
        except TypeError as exc:
            raise InputError(f"pair {self.name}: unknown setting in {sorted(self.overrides)} ({exc})") from None


@dataclass
class BatchRun:
    """What `plan_batch` did: one row per task (in task order) and how the cluster was used.

    ``rows`` are dicts with ``name``, ``status`` (`STATUSES`), ``error``, ``length_m``, ``n_p``,
    ``pareto_size``, ``n_feasible``, ``selected``, the selected path's objective values by name,
    ``energy_wh``, ``flight_time_s``, ``evaluations``, ``wall_s``, ``cpu_s`` (the worker's CPU seconds for
    the pair), ``worker``, ``worker_peak_mb``,
    ``resumed`` (read back from an existing log) and ``log`` (its path, None when none was written).
    ``paths`` holds each planned pair's selected path, (K, 3) local metres, by name.
    ``timings``: ``connect`` (cluster start-up or connection), ``warmup`` (the planner imported on
    every worker), ``scatter`` (maps to every worker),
    ``plan`` (first submit to last result), seconds. ``cluster``: ``address``, ``dashboard``,
    ``workers``, ``map_bytes``, ``maps_held_by`` (workers holding the maps, one copy each). ``files``: what `missionplanner.batch.run_batch` wrote beside the logs.
    ``extras``: by name, what ``collect`` returned for each planned or resumed pair (with ``collect`` only).
    """

    rows: list[dict[str, Any]]
    paths: dict[str, NDArray[np.float64]]
    timings: dict[str, float]
    cluster: dict[str, Any]
    files: dict[str, str] = field(default_factory=dict)
    extras: dict[str, dict[str, Any]] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        """How many rows have each status, and how many were resumed."""
        out = {s: sum(r["status"] == s for r in self.rows) for s in STATUSES}
        out["resumed"] = sum(bool(r.get("resumed")) for r in self.rows)
        return out


def map_hash(maps: MapSet) -> str:
    """A digest of the maps' content (frame, grid, every array): two map sets with the same hash plan
    the same. Hashing the arrays, not the cache file's name, also covers maps built without a cache.

    Examples
    --------
    >>> from missionplanner.samples import block_maps
    >>> import tempfile
    >>> maps = block_maps(tempfile.mkdtemp())
    >>> len(map_hash(maps)), map_hash(maps) == map_hash(maps)
    (20, True)
    """
    h = hashlib.sha256()
    h.update(json.dumps({"frame": maps.frame.as_dict(), "spec": maps.spec.as_dict(),
                         "min_flight_height": float(maps.min_flight_height)}, sort_keys=True).encode())
    for a in _arrays(maps):
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:20]


def map_bytes(maps: MapSet) -> int:
    """Bytes of the maps' arrays: what scattering them costs per worker, and what each worker holds."""
    return int(sum(np.asarray(a).nbytes for a in _arrays(maps)))


def _arrays(maps: MapSet) -> list[Any]:
    """The arrays that make a map set what it is, objectives in name order."""
    return [*(maps.objectives[k].data for k in sorted(maps.objectives)), maps.height.data, maps.obstacle.data,
            maps.buildings]


def planner_code_version(*, root: str | Path | None = None) -> str:
    """A digest of the planner's sources (`CODE_FILES` under ``root``, default this package), each by
    its path relative to ``root`` and its bytes: a change to them makes stored logs and stored
    reproduction runs stale. One version for the batch command and ``benchmarks/reproduce.py``.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> root = pathlib.Path(tempfile.mkdtemp())
    >>> (root / "planner.py").write_text("a = 1")
    5
    >>> before = planner_code_version(root=root)
    >>> (root / "fit.py").write_text("b = 2")
    5
    >>> before == planner_code_version(root=root), len(before)
    (False, 16)
    """
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    h = hashlib.sha256()
    for name in CODE_FILES:
        p = root / name
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            if f.is_file():
                h.update(str(f.relative_to(root)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def task_key(task: BatchTask, *, settings: Settings, maps_id: str, code: str) -> str:
    """The resume key of a task: its pair, the settings it runs with, the maps and the planner code."""
    payload = {"pair": task.pair.as_dict(), "settings": settings.as_dict(), "standard": task.standard,
               "n_control": task.n_control, "select": str(task.select), "maps": maps_id, "code": code}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:24]


def read_log_record(path: Path) -> dict[str, Any] | None:
    """The ``batch`` metadata record of a finished log (``key`` and ``row``), or None when the file is
    missing, unreadable or not a batch log."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            for record in make_reader(f).iter_metadata():
                if record.name == "batch":
                    return {"key": record.metadata.get("key"), "row": json.loads(record.metadata.get("row", "{}"))}
    except Exception:  # a damaged or foreign file is planned again, never trusted
        return None
    return None


def read_extra(path: Path) -> dict[str, Any] | None:
    """The `EXTRA_TOPIC` record of a finished log (what ``collect`` returned), or None."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            for _, _, message in make_reader(f).iter_messages(topics=[EXTRA_TOPIC]):
                out = json.loads(message.data)
                return out if isinstance(out, dict) else None
    except Exception:  # a damaged or foreign file: no record
        return None
    return None


def stored_runs(tasks: Sequence[BatchTask], *, maps: MapSet, out: str | Path, settings: Settings = DEFAULT,
                extras: bool = False) -> list[tuple[dict[str, Any], dict[str, Any] | None] | None]:
    """For each task, its finished log's (row, extra record) when ``OUT/runs/NAME.mcap`` exists with
    the task's key (pair, settings, maps, planner code) and a final status, else None: what `plan_batch`
    would not plan again. ``extras``: also read the `EXTRA_TOPIC` record (else None in its place)."""
    runs = Path(out) / "runs"
    maps_id, code = map_hash(maps), planner_code_version()
    found: list[tuple[dict[str, Any], dict[str, Any] | None] | None] = []
    for t in tasks:
        log = runs / f"{t.name}.mcap"
        record = read_log_record(log) if log.is_file() else None
        key = task_key(t, settings=t.settings(settings), maps_id=maps_id, code=code)
        if record is None or record["key"] != key or record["row"].get("status") not in FINAL:
            found.append(None)
            continue
        found.append((_row(t.name, record["row"], resumed=True, log=str(log)), read_extra(log) if extras else None))
    return found


# --- on a worker ----------------------------------------------------------------------------------------

def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host still runs (a zombie does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive, and not ours to clean
        return True
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):  # no /proc (not Linux): kill(0) said enough
        return True


def remove_orphans(folder: str | Path | None = None) -> int:
    """Remove the temporary log folders (``missionplanner-batch-PID-*`` in ``folder``, default the
    temporary directory) of workers that died mid-pair; the number removed. Runs on a worker (or
    anywhere: a live process's folder is never touched)."""
    import shutil

    base = Path(tempfile.gettempdir() if folder is None else folder)
    removed = 0
    for d in base.glob(f"{_TMP_PREFIX}*"):
        pid = d.name[len(_TMP_PREFIX):].split("-", 1)[0]
        if d.is_dir() and pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)
            removed += not d.exists()
    return removed


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except ValueError:  # not inside a Dask worker (the sequential baseline of the benchmark)
        return f"{socket.gethostname()}:{os.getpid()}"


def _undo_malloc_trim() -> None:
    """On a worker whose nanny set Dask's ``MALLOC_TRIM_THRESHOLD_`` (any ``dask worker`` at its
    defaults), set glibc's mmap and trim thresholds where its dynamic ones would have settled (32 and
    64 MiB): the fixed 64 KiB made each pair's numpy temporaries a fresh mmap each (see
    `LOCAL_CLUSTER_CONFIG`). Once per process; nothing elsewhere (another libc, no variable)."""
    global _malloc_checked
    if _malloc_checked:
        return
    _malloc_checked = True
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ or not sys.platform.startswith("linux"):
        return
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):  # musl or no glibc: it never read the variable
        return
    mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX)
    mallopt(_M_TRIM_THRESHOLD, 2 * _MMAP_THRESHOLD_MAX)


def _peak_mb() -> float:
    # ru_maxrss is KiB on Linux, bytes on macOS
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(peak / (2**20 if sys.platform == "darwin" else 2**10), 1)


def _row(name: str, values: Mapping[str, Any] | None = None, **more: Any) -> dict[str, Any]:
    """A row with every `ROW_FIELDS` key: ``values``, then ``more``, None for the rest."""
    return {**dict.fromkeys(ROW_FIELDS), **(values or {}), **more, "name": name}


def _result_row(result: Any, chosen: int) -> dict[str, Any]:
    from missionplanner.objectives import OBJECTIVES

    feasible = bool(result.feasible[chosen])
    row: dict[str, Any] = {
        "status": "ok" if feasible else "infeasible",
        "error": None if feasible else (f"no feasible path: all {len(result.F)} Pareto paths break a "
                                        "constraint; the row is the least violating one"),
        "length_m": float(result.summary["length_m"][chosen]), "n_p": int(result.n_control),
        "pareto_size": len(result.F), "n_feasible": int(np.count_nonzero(result.feasible)),
        "selected": int(chosen), "energy_wh": float(result.summary["energy_wh"][chosen]),
        "flight_time_s": float(result.summary["flight_time_s"][chosen]), "evaluations": int(result.evaluations)}
    row.update({name: float(result.F[chosen, k]) for k, name in enumerate(OBJECTIVES)})
    return row


def plan_one(maps: MapSet, task: BatchTask, settings: Settings, *, resume_key: str, city: str,
             log_dir: str | Path | None = None, city_layer: Mapping[str, Any] | None = None,
             collect: Callable[..., Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """Plan one task and write its run log; the dict holds ``row``, ``path`` (the selected path's
    points, or None), ``log`` (the finished log's bytes) and ``extra`` (what ``collect`` returned, or
    None). Runs on a worker; errors become rows.

    The log is written first into a folder of its own in ``log_dir`` (default the temporary
    directory), removed after reading it back; ``city_layer`` is the city's ``/geo/city`` layer
    (`missionplanner.runlog.city.city_layer`); ``collect(result, maps=, task=)`` runs after planning,
    and its dict goes into the log (`EXTRA_TOPIC`).
    """
    from missionplanner.planner import plan_path
    from missionplanner.runlog import RunLogWriter
    from missionplanner.selection import parse_selection, select

    _undo_malloc_trim()
    remove_orphans(log_dir)  # a worker that died here before left its folder
    t0, c0 = time.perf_counter(), time.process_time()
    row = _row(task.name, status="error")
    path_points = None
    extra: dict[str, Any] | None = None
    with tempfile.TemporaryDirectory(prefix=f"{_TMP_PREFIX}{os.getpid()}-", dir=log_dir) as tmp:
        log_path = Path(tmp) / f"{task.name}.mcap"
        try:
            with RunLogWriter(log_path, frame=maps.frame) as log:
                try:
                    rule = parse_selection(task.select)
                    log.log_settings(settings, city=city, start=task.pair.start, goal=task.pair.goal,
                                     algorithm=settings.algorithm, seed=settings.random_seed, name=task.name,
                                     select=str(rule), standard=bool(task.standard), batch_key=resume_key)
                    log.log_maps(maps)
                    if city_layer is not None:
                        log.log_city(city_layer)
                    result = plan_path(maps, start=np.array(task.start), goal=np.array(task.goal),
                                       settings=settings, algorithm=settings.algorithm, standard=task.standard,
                                       n_control=task.n_control, callback=log.log_history)
                    chosen = select(result.F, rule, feasible=result.feasible)
                    log.log_plan_result(result)
                    log.log_selection(method=rule.kind, index=chosen, weights=rule.named_weights)
                    row.update(_result_row(result, chosen))
                    path_points = np.asarray(result.points[chosen], dtype=float)
                    if collect is not None:
                        extra = dict(collect(result, maps=maps, task=task))
                        log.write(EXTRA_TOPIC, "missionplanner.BatchExtra", extra, schema=_EXTRA_SCHEMA)
                except MissionPlannerError as exc:
                    row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
                    raise
                except Exception as exc:  # a planner bug in one pair is its row, not the batch's end
                    import traceback

                    where = traceback.extract_tb(exc.__traceback__)[-1]
                    row.update(status="error", error=f"{type(exc).__name__} (bug?) at "
                               f"{Path(where.filename).name}:{where.lineno}: {exc}")
                    raise
                finally:
                    row.update(wall_s=round(time.perf_counter() - t0, 3), cpu_s=round(time.process_time() - c0, 3),
                               worker=_worker_name(),
                               worker_peak_mb=_peak_mb())
                    log.metadata("batch", {"key": resume_key, "row": json.dumps(row, default=float)})
        except Exception:  # the row says what happened; the log is finished with status "failed"
            pass
        data = log_path.read_bytes() if log_path.is_file() else None
    return {"row": row, "path": path_points, "log": data, "extra": extra}


def _warm_up() -> str:
    """Import the planner on a worker before the maps arrive, so that the scatter's time is the
    transfer's alone and the first pair does not pay for the imports."""
    import missionplanner.planner
    import missionplanner.runlog  # noqa: F401

    return missionplanner.planner.__name__


# --- on the client --------------------------------------------------------------------------------------

@contextlib.contextmanager
def connect(*, workers: int | None = None, scheduler: str | None = None,
            client: Client | None = None) -> Iterator[Client]:
    """A Dask client: the one given, one connected to ``scheduler`` (``tcp://HOST:8786``), or a new
    local cluster of ``workers`` single-threaded worker processes (default: one per core) listening on
    loopback only. A cluster started here is closed on exit.

    Raises
    ------
    InputError
        Both ``workers`` and ``scheduler``, ``workers`` < 1, or a scheduler that cannot be reached.
    """
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster

    if workers is not None and scheduler is not None:
        raise InputError("give --workers (a local cluster) or --scheduler (an existing one), not both")
    if scheduler is not None:
        try:
            c = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({exc})") from None
        with c:
            yield c
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise InputError(f"--workers {n}: need at least one worker")
    import logging

    import dask

    # loopback only: a batch's workers are nobody else's business; the dashboard too (port chosen free).
    # The workers' settings are LOCAL_CLUSTER_CONFIG's (malloc, profiler, housekeeping intervals).
    with dask.config.set(LOCAL_CLUSTER_CONFIG), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as c:
        yield c


def dashboard_address(client: Client) -> str | None:
    """The dashboard's URL when the scheduler serves one (it needs bokeh), else None."""
    try:
        services = client.scheduler_info().get("services", {})
    except Exception:
        return None
    if "dashboard" not in services:
        return None
    return str(client.dashboard_link)


def _scatter_everywhere(client: Client, maps: MapSet) -> Any:
    """The maps scattered to every worker (one copy each), checked: a broadcast that reached only some
    workers is completed with `Client.replicate`, so that no single worker's death loses them."""
    [future] = client.scatter([maps], broadcast=True, hash=False)
    n = len(client.scheduler_info().get("workers", {}))
    if len(client.who_has(future).get(future.key, ())) < n:
        client.replicate([future], n=n)
    return future


def _stale_temporaries(runs: Path) -> None:
    # `write_atomic` leaves ".NAME.mcap.*" only when the client itself was killed mid-write
    for f in runs.glob(".*.mcap"):
        f.unlink(missing_ok=True)


def plan_batch(tasks: Sequence[BatchTask], *, maps: MapSet, out: str | Path, settings: Settings = DEFAULT,
               city: str = "", workers: int | None = None, scheduler: str | None = None,
               client: Client | None = None, resume: bool = True, progress: bool = False,
               on_start: Callable[[dict[str, Any]], None] | None = None,
               on_result: Callable[[dict[str, Any]], None] | None = None,
               collect: Callable[..., Mapping[str, Any]] | None = None) -> BatchRun:
    """Plan every task on a Dask cluster, one run log per task in ``OUT/runs/NAME.mcap``.

    Parameters
    ----------
    tasks
        The pairs with their overrides; names must be unique.
    maps
        The city's maps, loaded once; scattered to every worker once.
    out
        Output folder; the logs go to ``out/runs``.
    settings
        The batch's settings; each task's overrides apply on top.
    city
        The city source, recorded in each log.
    workers, scheduler, client
        A local cluster of ``workers`` processes (default: one per core), an existing cluster's
        scheduler address, or a connected `distributed.Client` (see `connect`).
    resume
        Skip the tasks whose log exists with the same key (pair, settings, maps, planner code).
    progress
        A bar over the pairs on stderr.
    on_start
        Called once the cluster is ready and the maps are on the workers, with ``BatchRun.cluster`` (the
        CLI prints the dashboard address from it).
    on_result
        Called with each new row as it is written (not for resumed rows).
    collect
        ``collect(result, maps=, task=)`` on the worker after planning (a
        `missionplanner.planner.PlanResult`); its dict of JSON values and numpy arrays is kept in the log
        (`EXTRA_TOPIC`) and returned in `BatchRun.extras`, read back from the logs of resumed pairs.
        A function the workers can import, or one pickled by value.

    Returns
    -------
    BatchRun

    Raises
    ------
    InputError
        Repeated task names, bad overrides, an unreachable scheduler.
    KeyboardInterrupt
        Passed on after the cluster's work is cancelled; every log written so far is complete, so the
        same call again resumes.

    Examples
    --------
    Two pairs on the maps of a two-building block, 300 evaluations each, on an in-process cluster of
    one worker (a real run would use ``workers=N``); the second call finds both logs and plans nothing:

    >>> import pathlib, tempfile
    >>> from distributed import Client
    >>> from missionplanner.samples import block_maps
    >>> from missionplanner.batch.pairs import Pair, check_pairs
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> maps = block_maps(tmp)
    >>> pairs = [Pair("a", (60.1701, 24.9402, 0), (60.1716, 24.9437, 0)),
    ...          Pair("b", (60.1718, 24.9402, 0), (60.1701, 24.9437, 0))]
    >>> tasks = [BatchTask(p, tuple(s), tuple(g)) for p, (s, g) in zip(pairs, check_pairs(maps, pairs))]
    >>> settings = DEFAULT.replace(evaluations=300)
    >>> with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address="127.0.0.1:0") as client:
    ...     run = plan_batch(tasks, maps=maps, out=tmp / "out", settings=settings, client=client)
    ...     again = plan_batch(tasks, maps=maps, out=tmp / "out", settings=settings, client=client)
    >>> [(r["name"], r["status"], r["n_p"] > 0) for r in run.rows]
    [('a', 'ok', True), ('b', 'ok', True)]
    >>> sorted(p.name for p in (tmp / "out" / "runs").iterdir())
    ['a.mcap', 'b.mcap']
    >>> again.counts()["resumed"], again.rows[0]["length_m"] == run.rows[0]["length_m"]
    (2, True)
    """
    from missionplanner.fileio import write_atomic

    names = [t.name for t in tasks]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise InputError(f"pair names repeat: {', '.join(repeated)} (each pair has its own log)")
    runs = Path(out) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    _stale_temporaries(runs)
    per_task = [t.settings(settings) for t in tasks]
    maps_id, code = map_hash(maps), planner_code_version()
    keys = [task_key(t, settings=s, maps_id=maps_id, code=code) for t, s in zip(tasks, per_task, strict=True)]
    rows: list[dict[str, Any] | None] = [None] * len(tasks)
    paths: dict[str, NDArray[np.float64]] = {}
    extras: dict[str, dict[str, Any]] = {}
    todo = []
    stored = (stored_runs(tasks, maps=maps, out=out, settings=settings, extras=collect is not None) if resume
              else [None] * len(tasks))
    for i, (t, got) in enumerate(zip(tasks, stored, strict=True)):
        if got is None:
            todo.append(i)
            continue
        rows[i] = got[0]
        if got[1] is not None:
            extras[t.name] = got[1]
    timings = {"connect": 0.0, "warmup": 0.0, "scatter": 0.0, "plan": 0.0}
    layer = None
    if todo and city:  # the city's layer for every log, made (or read from beside the map cache) once
        from missionplanner.runlog.city import city_layer

        layer = city_layer(city, maps=maps, settings=settings)
    cluster: dict[str, Any] = {"address": None, "dashboard": None, "workers": 0, "map_bytes": map_bytes(maps)}
    if todo:
        from distributed import as_completed
        from distributed.client import FutureCancelledError

        from missionplanner.progress import progress_bar

        t0 = time.perf_counter()
        with connect(workers=workers, scheduler=scheduler, client=client) as c:
            timings["connect"] = time.perf_counter() - t0
            info = c.scheduler_info()
            cluster.update(address=str(info.get("address")), dashboard=dashboard_address(c),
                           workers=len(info.get("workers", {})))
            t1 = time.perf_counter()
            c.run(_warm_up)
            timings["warmup"] = time.perf_counter() - t1
            run_id = uuid.uuid4().hex[:8]  # keys unique on a shared scheduler, across runs
            left = list(todo)
            t2 = time.perf_counter()
            with progress_bar(total=len(todo), desc="pairs", unit="pair", enabled=progress) as bar:
                for attempt in range(MAX_SCATTERS):
                    if not left:
                        break
                    t1 = time.perf_counter()
                    maps_future = _scatter_everywhere(c, maps)
                    layer_future = None if layer is None else c.scatter(layer, broadcast=True, hash=False)
                    timings["scatter"] += time.perf_counter() - t1
                    cluster["maps_held_by"] = len(c.who_has(maps_future).get(maps_future.key, ()))
                    if attempt == 0 and on_start is not None:
                        on_start(dict(cluster))
                    futures = {c.submit(plan_one, maps_future, tasks[i], per_task[i], resume_key=keys[i],
                                        city=city, city_layer=layer_future, collect=collect, pure=False, key=f"batch-{run_id}-{attempt}-{i}-{tasks[i].name}"): i
                               for i in left}
                    lost: list[int] = []
                    try:
                        for fut in as_completed(futures):
                            i = futures[fut]
                            if rows[i] is not None:  # each task's row is taken once, whatever the cluster does
                                continue
                            try:
                                res = fut.result()
                            except FutureCancelledError:
                                # the maps went with the last worker that held them: scatter again, retry
                                lost.append(i)
                                continue
                            except Exception as exc:  # KilledWorker: the pair's workers kept dying
                                res = {"row": _row(tasks[i].name, status="error",
                                                   error=f"{type(exc).__name__}: {exc}"), "path": None, "log": None,
                                       "extra": None}
                            row = dict(res["row"], resumed=False, log=None)
                            if res["log"] is not None:
                                log_path = runs / f"{tasks[i].name}.mcap"
                                write_atomic(log_path, res["log"])
                                row["log"] = str(log_path)
                            if res["path"] is not None:
                                paths[tasks[i].name] = res["path"]
                            if res.get("extra") is not None:
                                extras[tasks[i].name] = res["extra"]
                            rows[i] = row
                            bar.update(1)
                            if on_result is not None:
                                on_result(dict(row))
                    finally:
                        pending = [f for f in futures if not f.done()]
                        if pending:
                            c.cancel(pending)
                        c.cancel([maps_future] if layer_future is None else [maps_future, layer_future])
                        timings["plan"] = time.perf_counter() - t2 - timings["scatter"]
                    left = sorted(lost)
            with contextlib.suppress(Exception):  # a best effort: a worker gone now cleans up next time
                c.run(remove_orphans)
            for i in left:  # the maps were lost MAX_SCATTERS times
                rows[i] = _row(tasks[i].name, status="error", resumed=False,
                               error=f"the cluster lost the maps {MAX_SCATTERS} times (workers dying?)")
    for i, t in enumerate(tasks):
        done_row = rows[i]
        if done_row is not None and done_row.get("resumed") and done_row.get("status") in ("ok", "infeasible"):
            from missionplanner.runlog import read_run_log

            with contextlib.suppress(MissionPlannerError):
                chosen = read_run_log(Path(done_row["log"])).chosen_path
                if chosen is not None:
                    paths[t.name] = chosen
    return BatchRun(rows=[r for r in rows if r is not None], paths=paths, timings=timings, cluster=cluster,
                    extras=extras)


def tasks_for(pairs: Sequence[Pair], ends: Sequence[tuple[Any, Any]], *, select: str = "knee",
              overrides: Mapping[str, Any] | None = None, standard: bool = False) -> list[BatchTask]:
    """One `BatchTask` per checked pair (``ends`` from `missionplanner.batch.pairs.check_pairs`).

    Examples
    --------
    >>> p = Pair("a", (60.17, 24.94, 0.0), (60.171, 24.941, 0.0))
    >>> tasks_for([p], [((1.0, 2.0, 0.0), (50.0, 60.0, 0.0))], select="knee")[0].goal
    (50.0, 60.0, 0.0)
    """
    def point(v: Any) -> tuple[float, float, float]:
        x, y, z = (float(c) for c in v)
        return x, y, z

    return [BatchTask(p, point(s), point(g), overrides=dict(overrides or {}), standard=standard, select=select)
            for p, (s, g) in zip(pairs, ends, strict=True)]

