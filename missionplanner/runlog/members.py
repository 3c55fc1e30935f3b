"""Another Pareto member of a logged run, without planning again: its index by a selection rule, the
run's maps rebuilt through the map cache, and the mission that member becomes.

A run log holds every Pareto path, so choosing another one needs no planning; building its mission needs
the maps (heights, building mask, frame), which the log does not hold. `maps_from_run_log` gets them
back from what the log records: the map cache entry of the run (found by the source's hash, box and
map settings, even when the city file itself has gone since), else the city source rebuilt through
`missionplanner.maps.load_or_build_maps`. When neither is there, a `DataError` says what is gone and
what still works without the maps: viewing the run and exporting the mission it logged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from missionplanner.errors import DataError, InputError, MissionPlannerError
from missionplanner.objectives import OBJECTIVES
from missionplanner.runlog.model import RunLog
from missionplanner.selection import parse_selection, select
from missionplanner.settings import DEFAULT, Settings, parse_overrides

if TYPE_CHECKING:
    from missionplanner.grids import MapSet
    from missionplanner.mission.builder import MissionBuild

__all__ = ["member_index", "maps_from_run_log", "mission_for_member", "settings_from_run_log",
           "STILL_WORKS"]

#: what works on a run log without its maps, for the messages that say the maps are gone
STILL_WORKS = ("viewing the run (its Pareto paths, objectives and city) and exporting the mission it logged "
               "(ground-station replay RUN.mcap --export FILE, without --select) still work")

_DEFAULT_CACHE = Path("maps/cache")


def _pareto(run: RunLog) -> dict[str, Any]:
    if run.pareto is None or not run.pareto.get("F"):
        raise DataError(f"{run.path}: the run log holds no Pareto set (/run/pareto), so there is no other "
                        "path to choose; the run failed or stopped before planning ended")
    return run.pareto


def member_index(run: RunLog, rule: str) -> int:
    """The Pareto member of a logged run that a selection rule picks.

    Parameters
    ----------
    run
        A run log (`missionplanner.runlog.read_run_log`).
    rule
        ``"knee"``, ``"weights:risk=2,noise=1"`` or ``"weights:2,0,0,1"`` (one per objective, in
        order), or ``"index:K"``: the syntax of ``--select``. Knee and weights choose among the
        feasible members when there are any, as at planning time.

    Returns
    -------
    int
        Index into ``run.pareto["F"]`` (and ``["paths"]``).

    Raises
    ------
    InputError
        A bad rule, or an index outside the Pareto set (the message gives its size).
    DataError
        The log holds no Pareto set.
    """
    pareto = _pareto(run)
    F = np.asarray(pareto["F"], dtype=float)
    feasible = np.asarray(pareto.get("feasible", [True] * len(F)), dtype=bool)
    names = list(pareto.get("objectives") or [])
    sel = parse_selection(str(rule), objectives=names if len(names) == F.shape[1] else OBJECTIVES)
    return select(F, sel, feasible=feasible)


def settings_from_run_log(run: RunLog) -> Settings:
    """The `Settings` a run was planned with (``/run/settings``); settings unknown to this version are
    left out, settings the log lacks take their defaults.

    Raises
    ------
    DataError
        A logged value that is not a valid setting any more.
    """
    known = {f.name for f in dataclasses.fields(Settings)}
    items = [f"{k}={json.dumps(v)}" for k, v in (run.settings or {}).items() if k in known]
    try:
        return DEFAULT.replace(**parse_overrides(items))
    except (InputError, TypeError) as exc:
        raise DataError(f"{run.path}: the logged settings are not valid here: {exc}") from exc


def _logged_maps_meta(run: RunLog) -> dict[str, Any]:
    return dict((run.maps or {}).get("metadata") or {})


def _cache_dirs(run: RunLog, cache_dir: str | Path | None) -> list[Path]:
    dirs = [Path(cache_dir)] if cache_dir is not None else []
    recorded = run.scenario.get("cache_dir")
    if recorded:
        dirs.append(Path(recorded))
    entry = _logged_maps_meta(run).get("cache_file")
    if entry:  # where the run's maps were saved (relative to the folder the run was started in)
        dirs.append(Path(str(entry)).parent)
    dirs.append(_DEFAULT_CACHE)
    return list(dict.fromkeys(dirs))


def _cached_entry(run: RunLog, settings: Settings, dirs: list[Path]) -> MapSet | None:
    """The run's own map cache entry, found by the hash, box and settings the log records (needs
    neither the city file nor geopandas)."""
    from missionplanner.maps import cache_key, load_maps

    meta = _logged_maps_meta(run)
    source_hash = meta.get("source_hash")
    if not source_hash:
        return None
    names: list[str] = []
    if meta.get("cache_file"):
        names.append(Path(str(meta["cache_file"])).name)
    city = str(run.scenario.get("city_file") or run.scenario.get("city") or "")
    try:
        key = cache_key(source_hash=str(source_hash), bbox=meta.get("requested_bbox"), settings=settings)
    except InputError:
        key = None
    if key is not None and city:
        stem = Path(city).name.split(".")[0]
        if city.lower() == "helsinki":
            from missionplanner.city import resolve_source

            try:
                stem = Path(str(resolve_source(city)[1])).name.split(".")[0]
            except MissionPlannerError:
                pass
        names.append(f"{stem}-{key}")
    for folder in dirs:
        for name in dict.fromkeys(names):
            for entry in (folder / name, folder / f"{name}.npz"):
                if not entry.exists():
                    continue
                try:
                    maps = load_maps(entry)
                except DataError:
                    continue
                if maps.metadata.get("source_hash") == source_hash:
                    maps.metadata["cache"] = f"hit {entry}"
                    return maps
    return None


def _source(run: RunLog) -> tuple[str, Path | None]:
    """The city source to rebuild from and, for a file, the file; DataError when it is gone."""
    from missionplanner.city import resolve_source

    city = run.scenario.get("city")
    if not city:
        raise DataError(f"{run.path}: the run log records no city source, so its maps cannot be rebuilt; "
                        + STILL_WORKS)
    candidates = [str(city)]
    if run.scenario.get("city_file"):
        candidates.append(str(run.scenario["city_file"]))
    for source in candidates:
        try:
            kind, path = resolve_source(source)
        except InputError:
            continue
        return source, (path if kind == "file" else None)
    where = " or ".join(dict.fromkeys(candidates))
    raise DataError(f"{run.path}: the run's city file {where} is gone (moved or deleted) and its maps are "
                    "not in the map cache, so missions for other Pareto members cannot be built; give the "
                    f"cache folder (cache_dir) if the maps are elsewhere. {STILL_WORKS[0].upper()}{STILL_WORKS[1:]}")


def _file_digest(path: Path, towers: Path | None) -> str:
    from missionplanner.city import file_hash

    digest = file_hash(path)
    if towers is not None:
        digest = hashlib.sha256((digest + file_hash(towers)).encode()).hexdigest()
    return digest


def _check_same(run: RunLog, maps: MapSet) -> None:
    logged = run.maps or {}
    frame, spec = logged.get("frame"), logged.get("spec")
    same_frame = frame is None or np.allclose(
        [frame["lat0"], frame["lon0"], frame["x_offset"], frame["y_offset"], *frame["size"]],
        [maps.frame.lat0, maps.frame.lon0, maps.frame.x_offset, maps.frame.y_offset, *maps.frame.size],
        rtol=0, atol=1e-6)
    same_shape = spec is None or list(spec.get("shape", [])) == list(maps.spec.shape)
    if not (same_frame and same_shape):
        raise DataError(f"{run.path}: the maps rebuilt from {run.scenario.get('city')} are not the run's (box "
                        f"{list(maps.spec.shape)} instead of {None if spec is None else spec.get('shape')}): the "
                        f"city data changed since the run; {STILL_WORKS}")


def maps_from_run_log(run: RunLog, *, cache_dir: str | Path | None = None, progress: bool = False) -> MapSet:
    """The maps a logged run planned on: its map cache entry, else rebuilt from the city source it records.

    Parameters
    ----------
    run
        A run log (`missionplanner.runlog.read_run_log`).
    cache_dir
        The map cache folder to look in (and to cache a rebuild in) first; then the folder the log
        records, then ``maps/cache``.
    progress
        A progress bar on stderr while maps are rebuilt.

    Returns
    -------
    MapSet
        Maps with the run's frame and grid (checked against the log's map summary).

    Raises
    ------
    DataError
        The source is gone (a city file moved or deleted, an online source without network), the file
        changed since the run, or the log records no source; the message says what is gone and that
        viewing the run and exporting its logged mission still work (`STILL_WORKS`).
    """
    from missionplanner.maps import load_or_build_maps

    settings = settings_from_run_log(run)
    dirs = _cache_dirs(run, cache_dir)
    cached = _cached_entry(run, settings, dirs)
    if cached is not None:
        _check_same(run, cached)
        return cached
    source, path = _source(run)
    meta = _logged_maps_meta(run)
    towers = run.scenario.get("towers")
    towers_path = None if towers is None else Path(str(towers))
    if towers_path is not None and not towers_path.is_file():
        raise DataError(f"{run.path}: the run's towers file {towers_path} is gone, so its radio map cannot be "
                        f"rebuilt; {STILL_WORKS}")
    logged_hash = meta.get("source_hash")
    if path is not None and logged_hash and _file_digest(path, towers_path) != logged_hash:
        raise DataError(f"{run.path}: the city file {path} changed since the run (its hash differs from the "
                        f"logged one), or the run used a towers file the log does not name: maps rebuilt from "
                        f"it would not be the run's; {STILL_WORKS}")
    bbox = meta.get("requested_bbox", run.scenario.get("bbox"))
    try:
        maps = load_or_build_maps(source, bbox=bbox, towers=towers_path, settings=settings,
                                  cache_dir=dirs[0], progress=progress)
    except MissionPlannerError as exc:
        if path is not None:
            raise
        raise DataError(f"{run.path}: the run's maps came from the online source {source!r}, which cannot be "
                        f"read now ({exc}); {STILL_WORKS}") from exc
    except OSError as exc:  # the network, for an online source
        raise DataError(f"{run.path}: the run's city source {source!r} cannot be read now ({exc}); "
                        f"{STILL_WORKS}") from exc
    if meta.get("pair_margin") is not None:
        maps.metadata["pair_margin"] = meta["pair_margin"]
    _check_same(run, maps)
    return maps


def _option(run: RunLog, name: str, default: str) -> str:
    value = run.scenario.get(name)
    if value is None and run.mission is not None and name in ("firmware", "vehicle"):
        value = getattr(run.mission, name)
    return str(default if value is None else value)


def mission_for_member(run: RunLog, index: int, *, maps: MapSet, firmware: str | None = None,
                       settings: Settings | None = None) -> MissionBuild:
    """The mission one Pareto member of a logged run becomes, built as the run built its own.

    Parameters
    ----------
    run
        A run log.
    index
        The member (`member_index`).
    maps
        The run's maps (`maps_from_run_log`).
    firmware
        ``"ardupilot"`` or ``"px4"``; default the run's (its ``firmware`` setting or its logged mission's,
        else ArduPilot). Vehicle and speed profile are the run's (default copter, paper).
    settings
        Mission settings; default the run's (`settings_from_run_log`).

    Returns
    -------
    MissionBuild
        As `missionplanner.mission.builder.mission_from_path`.

    Raises
    ------
    InputError
        An index outside the Pareto set, an unknown firmware.
    DataError
        The log holds no Pareto set.
    PlanningError
        The member's path cannot be flown as a mission (the builder says why).

    Examples
    --------
    A run log over the sample block with two paths (up, across at 60 or 80 m, down); the second, chosen
    by index, becomes a PX4 mission on the run's maps, found again from the log:

    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from missionplanner.runlog import RunLogWriter, read_run_log
    >>> from missionplanner.samples import block_maps, block_osm
    >>> from missionplanner.settings import DEFAULT
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> maps = block_maps(tmp)
    >>> def path(z):  # up, across at z, down
    ...     return np.vstack([np.linspace([10.0, 10, 0], [10, 10, z], 61), np.linspace([10.0, 10, z], [210, 210, z], 284),
    ...                       np.linspace([210.0, 210, z], [210, 210, 0], 61)])
    >>> paths = [path(60.0), path(80.0)]
    >>> with RunLogWriter(tmp / "run.mcap", frame=maps.frame) as log:
    ...     log.log_settings(DEFAULT, city=str(block_osm(tmp)), start=(60.1701, 24.9402), goal=(60.1718, 24.9437),
    ...                      algorithm="nsga3", seed=1, cache_dir=str(tmp))
    ...     log.log_maps(maps)
    ...     log.log_pareto(control_points=[p[::40] for p in paths], paths=paths, F=[[1, 2, 3, 4], [2, 1, 3, 4]],
    ...                    G=[[0, 0, 0]] * 2, feasible=[True, True])
    ...     log.log_selection(method="knee", index=0)
    >>> run = read_run_log(tmp / "run.mcap")
    >>> member_index(run, "index:1"), member_index(run, "weights:risk=1"), member_index(run, "weights:0,1,0,0")
    (1, 0, 1)
    >>> again = maps_from_run_log(run)
    >>> again.metadata["cache"].split()[0], again.frame.as_dict() == maps.frame.as_dict()
    ('hit', True)
    >>> build = mission_for_member(run, 1, maps=again, firmware="px4")
    >>> build.plan.firmware, [item.command.name for item in build.plan.mission][0]
    ('px4', 'NAV_TAKEOFF')
    >>> import shutil; shutil.rmtree(tmp)
    """
    from missionplanner.mission.builder import mission_from_path

    pareto = _pareto(run)
    n = len(pareto["F"])
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= int(index) < n:
        raise InputError(f"Pareto member {index!r} does not exist: the run's Pareto set has {n} members "
                         f"(0..{n - 1})")
    path = np.asarray(pareto["paths"][int(index)], dtype=float)
    return mission_from_path(path, maps=maps, vehicle=_option(run, "vehicle", "copter"),
                             firmware=firmware if firmware is not None else _option(run, "firmware", "ardupilot"),
                             profile=_option(run, "profile", "paper"),
                             altitude_frame=_option(run, "altitude_frame", "relative"),
                             settings=settings if settings is not None else settings_from_run_log(run))
