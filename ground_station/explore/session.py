"""One explorer session: a loaded run log, the missions of its Pareto members, their exports and uploads.

`ExploreSession` holds what the page asks for, each piece built once and kept: the run (objectives,
Pareto set, knee, best values, downsampled paths), the city scene (`ground_station.explore.scene`),
the run's maps (rebuilt through the map cache by `missionplanner.runlog.members.maps_from_run_log`,
in the background, on first need) and the mission of each member it is asked about. The member the run
chose keeps the mission the run logged, so it exports and uploads even when the maps are gone.

Exports are the bytes `missionplanner.mission.files.write_mission_file` writes. Uploads go through
`ground_station.transfer.upload`, the function ``ground-station upload`` calls, with verify; each
writes a log (MCAP, the run-log format: the run's settings, the choice, the mission and every MAVLink
frame of the upload) under ``sim_logs/uploads/``. Their progress is an `UploadProgress`, safe to read
from any thread.
"""

from __future__ import annotations

import json
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ground_station.explore.scene import CityScene, city_scene
from missionplanner.errors import DataError, InputError, MissionPlannerError
from missionplanner.geo import LocalFrame
from missionplanner.mission.files import has_location, write_mission_file
from missionplanner.mission.items import MAV_CMD, MissionPlan
from missionplanner.objectives import OBJECTIVES
from missionplanner.runlog import RunLog, RunLogWriter, default_run_log_path, read_run_log
from missionplanner.selection import select
from missionplanner.settings import Settings

if TYPE_CHECKING:
    from ground_station.link import Link
    from missionplanner.grids import MapSet

__all__ = ["EXPORT_FORMATS", "UNITS", "UPLOADS_DIR", "ExploreSession", "NoVehicle", "UploadBusy",
           "UploadProgress", "downsample"]


def _units() -> dict[str, str]:
    """Each objective's unit, from the objective table (`missionplanner.objectives.registry`)."""
    from missionplanner.objectives.registry import OBJECTIVE_TERMS

    return {t.name: t.unit for t in OBJECTIVE_TERMS}


#: The units of the objectives by name.
UNITS = _units()
#: File formats the page exports, by the suffix `write_mission_file` picks the writer by.
EXPORT_FORMATS = ("plan", "waypoints", "geojson", "kml")
#: Where upload logs go (relative to the working directory, as the run and flight logs).
UPLOADS_DIR = Path("sim_logs") / "uploads"
# Points per path sent to the page: enough for a smooth curve, few enough for 200 paths to draw fast.
_PATH_POINTS = 200


class NoVehicle(InputError):
    """An upload without a vehicle to upload to (no ``--connect``)."""


class UploadBusy(InputError):
    """An upload while another one is still running."""


def downsample(points: NDArray[np.floating], limit: int = _PATH_POINTS) -> NDArray[np.float64]:
    """At most ``limit`` points of a polyline, evenly spread over its samples, first and last kept.

    Examples
    --------
    >>> import numpy as np
    >>> downsample(np.arange(1000.0).reshape(-1, 1), 5).ravel().tolist()
    [0.0, 250.0, 500.0, 749.0, 999.0]
    >>> len(downsample(np.zeros((3, 3))))
    3
    """
    p = np.asarray(points, dtype=float)
    if len(p) <= limit:
        return p
    return p[np.unique(np.round(np.linspace(0, len(p) - 1, limit)).astype(int))]


def _xyz(points: NDArray[np.floating], decimals: int = 2) -> dict[str, list[float]]:
    p = np.round(np.asarray(points, dtype=float).reshape(-1, 3), decimals) + 0.0
    return {"x": p[:, 0].tolist(), "y": p[:, 1].tolist(), "z": p[:, 2].tolist()}


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


class UploadProgress:
    """The state of the session's upload, written by the upload's thread and read by the page's polls.

    Examples
    --------
    >>> p = UploadProgress()
    >>> p.start("upload mission")
    >>> p.update("upload mission", 3, 10)
    >>> p.snapshot()
    {'state': 'running', 'done': 3, 'total': 10, 'message': 'upload mission'}
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._state = {"state": "idle", "done": 0, "total": 0, "message": ""}

    def start(self, message: str) -> None:
        with self._lock:
            self._state = {"state": "running", "done": 0, "total": 0, "message": message}

    def update(self, message: str, done: int, total: int) -> None:
        with self._lock:
            self._state.update(done=int(done), total=int(total), message=str(message))

    def finish(self, *, ok: bool, message: str) -> None:
        with self._lock:
            self._state.update(state="done" if ok else "failed", message=message)

    def snapshot(self) -> dict[str, Any]:
        """``state`` (idle, running, done, failed), ``done`` and ``total`` items, ``message``."""
        with self._lock:
            return dict(self._state)


@dataclass
class _Mission:
    """One member's mission as the page shows it."""

    plan: MissionPlan
    warnings: list[str] = field(default_factory=list)
    profile: tuple[float, float, float] | None = None  # cruise, climb, descent m/s of the build


class ExploreSession:
    """A run log opened for exploring: what the API serves, built on first use and kept.

    Parameters
    ----------
    run
        The run log (`missionplanner.runlog.read_run_log`); it must hold a Pareto set.
    connect
        Where the vehicle is, for uploads: a pymavlink connection string or an open `Link` (left open);
        None = no vehicle (uploads are refused).
    firmware
        ``"ardupilot"`` or ``"px4"`` for the missions built here; default the run's.
    cache_dir
        A map cache folder to look in first for the run's maps.
    settings
        Mission and protocol settings; default the run's (`settings_from_run_log`).
    uploads_dir
        Where each upload's log is written.
    maps
        The run's maps, when the caller has them (skips `maps_from_run_log`).
    baud, signing
        Serial baud rate and MAVLink 2 signing key of the links opened to ``connect``.

    Raises
    ------
    DataError
        The log holds no Pareto set, or no local frame (``/run/maps``).

    Examples
    --------
    A run of two straight paths over the sample block, logged and opened (the maps are rebuilt from
    the city file the log names):

    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps, block_osm
    >>> from missionplanner.settings import DEFAULT
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> maps = block_maps(tmp)
    >>> def path(z):
    ...     return np.vstack([np.linspace([10.0, 10, 0], [10, 10, z], 61),
    ...                       np.linspace([10.0, 10, z], [210, 210, z], 284), np.linspace([210.0, 210, z], [210, 210, 0], 61)])
    >>> with RunLogWriter(tmp / "run.mcap", frame=maps.frame) as log:
    ...     log.log_settings(DEFAULT, city=str(block_osm(tmp)), start=(60.1701, 24.9402), goal=(60.1718, 24.9437),
    ...                      algorithm="nsga3", seed=1, cache_dir=str(tmp))
    ...     log.log_maps(maps)
    ...     log.log_pareto(control_points=[path(z)[::40] for z in (60, 80)], paths=[path(60), path(80)],
    ...                    F=[[1, 2, 3, 4], [2, 1, 3, 4]], G=[[0, 0, 0]] * 2, feasible=[True, True])
    ...     log.log_selection(method="knee", index=0)
    >>> session = ExploreSession.open(tmp / "run.mcap", uploads_dir=tmp / "uploads")
    >>> doc = session.run_doc()
    >>> doc["selected"], doc["best"], [m["knee"] for m in doc["pareto"]], doc["missions"]
    (0, [1.0, 1.0, 3.0, 4.0], [True, False], True)
    >>> session.path_doc(1)["mission"]["items"][0]["name"]
    'NAV_TAKEOFF'
    >>> session.export(1, "plan")[:1]
    b'{'
    >>> session.upload(1)
    Traceback (most recent call last):
        ...
    ground_station.explore.session.NoVehicle: no vehicle to upload to: start the explorer with --connect URL
    """

    def __init__(self, run: RunLog, *, connect: str | Link | None = None, firmware: str | None = None,
                 cache_dir: str | Path | None = None, settings: Settings | None = None,
                 uploads_dir: str | Path = UPLOADS_DIR, maps: MapSet | None = None, baud: int = 57600,
                 signing: bytes | None = None) -> None:
        from missionplanner.runlog.members import settings_from_run_log

        if run.pareto is None or not run.pareto.get("F"):
            raise DataError(f"{run.path}: the run log holds no Pareto set (/run/pareto): nothing to explore "
                            "(the run failed or stopped before planning ended)")
        frame = (run.maps or {}).get("frame")
        if not frame:
            raise DataError(f"{run.path}: the run log holds no local frame (/run/maps), so its paths cannot "
                            "be placed on the map")
        if firmware is not None and firmware not in ("ardupilot", "px4"):
            raise InputError(f"firmware {firmware!r}: use ardupilot or px4")
        self.run = run
        self.frame = LocalFrame.from_dict(frame)
        self.connect = connect
        self._link_options: dict[str, Any] = {"baud": int(baud), "signing": signing}
        self.cache_dir = cache_dir
        self.settings = settings if settings is not None else settings_from_run_log(run)
        self.uploads_dir = Path(uploads_dir)
        pareto = run.pareto
        self.objectives = list(pareto.get("objectives") or OBJECTIVES)
        self.F = np.asarray(pareto["F"], dtype=float)
        n = len(self.F)
        self.feasible = np.asarray(pareto.get("feasible") or [True] * n, dtype=bool)
        self.paths = [np.asarray(p, dtype=float).reshape(-1, 3) for p in pareto["paths"]]
        self.knee = select(self.F, "knee", feasible=self.feasible)
        pool = self.F[self.feasible] if self.feasible.any() else self.F
        self.best = pool.min(axis=0)
        chosen = run.chosen_index
        self.selected = int(chosen) if chosen is not None and 0 <= chosen < n else self.knee
        logged = run.mission
        self.firmware = firmware or str(run.scenario.get("firmware") or (logged.firmware if logged else "ardupilot"))
        self._missions: dict[int, _Mission | MissionPlannerError] = {}
        if logged is not None and logged.firmware == self.firmware and chosen is not None:
            self._missions[int(chosen)] = _Mission(plan=logged)
        self._maps: MapSet | None = maps
        self._maps_problem: str | None = None
        self._maps_done = threading.Event()
        if maps is not None:
            self._maps_done.set()
        self._maps_thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._scene: CityScene | None = None
        self._path_docs: dict[int, dict[str, Any]] = {}
        self._encoded: dict[str, bytes] = {}
        self._encoded_lock = threading.Lock()
        self._upload_lock = threading.Lock()
        self.progress = UploadProgress()
        self._tap_target: Callable[[bytes, str, float], None] | None = None
        self._tapped: set[int] = set()

    @classmethod
    def open(cls, path: str | Path, **kwargs: Any) -> ExploreSession:
        """Read a run log and open a session on it (keyword arguments as the constructor's).

        Raises
        ------
        InputError
            No such file, or not an ``.mcap`` file.
        DataError
            Not a run log, a damaged one, or one without a Pareto set.
        """
        p = Path(path)
        if not p.is_file():
            raise InputError(f"{p}: no such run log")
        if p.suffix.lower() != ".mcap":
            raise InputError(f"{p}: not a run log (explore takes the .mcap file that plan, run or batch write)")
        return cls(read_run_log(p), **kwargs)

    # -- maps -------------------------------------------------------------------------------------

    def load_maps_in_background(self) -> None:
        """Start rebuilding the run's maps on a thread, so that they are ready when a mission is asked for."""
        with self._lock:
            if self._maps_done.is_set() or self._maps_thread is not None:
                return
            self._maps_thread = threading.Thread(target=self._load_maps, name="explore-maps", daemon=True)
            self._maps_thread.start()

    def _load_maps(self) -> None:
        from missionplanner.runlog.members import maps_from_run_log

        try:
            self._maps = maps_from_run_log(self.run, cache_dir=self.cache_dir)
        except MissionPlannerError as exc:
            self._maps_problem = str(exc)
        except Exception as exc:  # a bug must not leave the page waiting forever
            self._maps_problem = f"the run's maps could not be rebuilt: {type(exc).__name__}: {exc}"
        finally:
            self._maps_done.set()

    def maps(self) -> MapSet | None:
        """The run's maps (rebuilt on first call and kept), or None when they cannot be had
        (`maps_problem` says why)."""
        self.load_maps_in_background()
        self._maps_done.wait()
        return self._maps

    @property
    def maps_problem(self) -> str | None:
        """Why the maps are not available, or None (also None while they are still loading)."""
        return self._maps_problem

    # -- members ----------------------------------------------------------------------------------

    def check_index(self, index: int) -> int:
        """``index`` as a member of the Pareto set; InputError (the API's 404) otherwise."""
        if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= int(index) < len(self.F):
            raise InputError(f"Pareto member {index!r} does not exist: the run's Pareto set has {len(self.F)} "
                             f"members (0..{len(self.F) - 1})")
        return int(index)

    def mission(self, index: int) -> MissionPlan:
        """The mission member ``index`` becomes (built once, kept).

        Raises
        ------
        InputError
            No such member.
        MissionPlannerError
            It cannot be built: the maps are gone (DataError, with what still works) or the path cannot
            be flown (PlanningError).
        """
        return self._mission(self.check_index(index)).plan

    def _kept(self, store: dict[int, Any], key: int, build: Callable[[int], Any]) -> Any:
        """``store[key]``, built on first use outside the lock (a build takes up to a second and must not
        block the other requests); when two requests race, the first one stored wins."""
        with self._lock:
            got = store.get(key)
        if got is None:
            got = build(key)
            with self._lock:
                got = store.setdefault(key, got)
        return got

    def _mission(self, index: int) -> _Mission:
        got = self._kept(self._missions, index, self._build)
        if isinstance(got, MissionPlannerError):
            raise got
        return got

    def _build(self, index: int) -> _Mission | MissionPlannerError:
        from missionplanner.runlog.members import mission_for_member

        maps = self.maps()
        if maps is None:
            return DataError(self._maps_problem or "the run's maps are not available")
        try:
            build = mission_for_member(self.run, index, maps=maps, firmware=self.firmware, settings=self.settings)
        except MissionPlannerError as exc:
            return exc
        p = build.report.profile
        return _Mission(plan=build.plan, warnings=list(build.report.warnings),
                        profile=(p.cruise_speed, p.climb_rate, p.descent_rate))

    def _limits(self, mission: _Mission | None) -> tuple[float, float, float]:
        if mission is not None and mission.profile is not None:
            return mission.profile
        s = self.settings
        return (mission.plan.cruise_speed if mission is not None else s.cruise_speed), s.climb_speed, s.descent_speed

    def _flown(self, plan: MissionPlan) -> NDArray[np.float64]:
        """The mission's positional items in order, local metres (altitude relative to home = above the
        start's ground, the frame's z)."""
        items = [it for it in plan.mission if has_location(it.command) and np.isfinite(it.lat) and it.lat != 0]
        if not items:
            return np.empty((0, 3))
        x, y, _ = self.frame.to_local([it.lat for it in items], [it.lon for it in items])
        return np.column_stack([x, y, [it.alt for it in items]])

    def _mission_doc(self, mission: _Mission) -> dict[str, Any]:
        from missionplanner.objectives.energy import flight_time, joules_to_wh, path_energy

        plan = mission.plan
        items = [{"seq": it.seq, "command": int(it.command),
                  "name": MAV_CMD(it.command).name if it.command in MAV_CMD._value2member_map_ else str(it.command),
                  "frame": int(it.frame), "lat": _finite(it.lat), "lon": _finite(it.lon), "alt": _finite(it.alt),
                  "params": [_finite(v) for v in it.params[:4]]} for it in plan.mission]
        flown = self._flown(plan)
        cruise, climb, descent = self._limits(mission)
        time_s = energy_wh = None
        if len(flown) >= 2:
            speeds = self.settings.replace(cruise_speed=cruise, climb_speed=climb, descent_speed=descent)
            time_s = float(flight_time(flown[None], settings=speeds)[0])
            energy_wh = float(joules_to_wh(path_energy(flown[None], settings=self.settings)[0]))
        return {"items": items, "flight_time_s": time_s, "energy_wh": energy_wh, "warnings": mission.warnings}

    # -- the API's documents ----------------------------------------------------------------------

    @property
    def name(self) -> str:
        """The run's scenario name, else its file name."""
        return str(self.run.scenario.get("name") or self.run.path.stem)

    def _endpoint(self, which: str) -> list[float]:
        point = self.run.scenario.get(which)
        if point and len(point) >= 2:
            x, y, z = self.frame.to_local(point[0], point[1], point[2] if len(point) > 2 else 0.0)
            return [round(float(x), 2), round(float(y), 2), round(float(z), 2)]
        ends = self.paths[self.selected]
        return [round(float(v), 2) for v in ends[0 if which == "start" else -1]]

    def run_doc(self, *, vehicle: bool | None = None) -> dict[str, Any]:
        """``GET /api/run``: objectives, units, the Pareto set, the choice, weights, best values, ends."""
        weights = (self.run.selection or {}).get("weights")
        w = [float(weights.get(n, 0.0)) for n in self.objectives] if weights else [1.0] * len(self.objectives)
        self.maps()
        return {"objectives": self.objectives, "units": [UNITS.get(n, "") for n in self.objectives],
                "pareto": [{"index": k, "F": [_finite(v) for v in self.F[k]], "feasible": bool(self.feasible[k]),
                            "knee": k == self.knee} for k in range(len(self.F))],
                "selected": self.selected, "weights": w, "best": [_finite(v) for v in self.best],
                "start": self._endpoint("start"), "goal": self._endpoint("goal"), "firmware": self.firmware,
                "vehicle": self.connect is not None if vehicle is None else vehicle,
                "missions": self._maps is not None, "missions_problem": self._maps_problem, "name": self.name}

    def paths_doc(self) -> dict[str, Any]:
        """``GET /api/paths``: every member's path and the seeds, at most 200 points each."""
        seeds = []
        for seed in self.run.seeds:
            pts = np.asarray(seed.get("points") or [], dtype=float).reshape(-1, 3)
            if len(pts):
                seeds.append({"name": str(seed.get("name", "")), **_xyz(downsample(pts))})
        return {"paths": [{"index": k, **_xyz(downsample(p))} for k, p in enumerate(self.paths)], "seeds": seeds}

    def scene(self) -> CityScene:
        """The city scene of the run (built once)."""
        with self._lock:
            if self._scene is None:
                self._scene = city_scene(getattr(self.run, "city", None), frame=self.frame)
            return self._scene

    def city_doc(self) -> dict[str, Any]:
        """``GET /api/city``: the extent and the city scene."""
        scene = self.scene()
        top = max([scene.zmax, *(float(p[:, 2].max()) for p in self.paths if len(p))])
        sx, sy, _ = self.frame.size
        return {"extent": [0.0, 0.0, float(sx), float(sy), round(top, 1)], **scene.as_dict()}

    def encoded(self, name: str) -> bytes:
        """``paths_doc`` (name ``"paths"``) or ``city_doc`` (``"city"``) as compact JSON, encoded once:
        neither changes, and they are the two largest documents (1.4 and 1.9 MB on SF).

        Examples
        --------
        >>> import json, pathlib, tempfile
        >>> from missionplanner.samples import block_maps
        >>> from missionplanner.runlog import RunLogWriter, read_run_log
        >>> tmp = pathlib.Path(tempfile.mkdtemp())
        >>> maps = block_maps(tmp)
        >>> with RunLogWriter(tmp / "run.mcap", frame=maps.frame) as log:
        ...     log.log_maps(maps)
        ...     log.log_pareto(control_points=[[[0.0, 0, 0]]], paths=[[[10.0, 10, 0], [200, 200, 0]]],
        ...                    F=[[1, 2, 3, 4]], G=[[0, 0, 0]], feasible=[True])
        >>> session = ExploreSession(read_run_log(tmp / "run.mcap"), maps=maps)
        >>> json.loads(session.encoded("paths"))["paths"][0]["x"]
        [10.0, 200.0]
        >>> session.encoded("paths") is session.encoded("paths")
        True
        """
        build = {"paths": self.paths_doc, "city": self.city_doc}[name]
        with self._encoded_lock:
            if name not in self._encoded:
                self._encoded[name] = json.dumps(build(), separators=(",", ":")).encode()
            return self._encoded[name]

    def path_doc(self, index: int) -> dict[str, Any]:
        """``GET /api/path/K``: the member's values, deviation from the best, path, profile and mission
        (kept once built)."""
        k = self.check_index(index)
        return self._kept(self._path_docs, k, self._path_doc)

    def _path_doc(self, k: int) -> dict[str, Any]:
        F = self.F[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            dev = 100.0 * (F - self.best) / np.abs(self.best)
        dev = np.where(F == self.best, 0.0, dev)
        p = self.paths[k]
        lat, lon, alt = self.frame.to_geodetic(p[:, 0], p[:, 1], p[:, 2])
        geodetic = np.column_stack([np.round(lat, 8), np.round(lon, 8), np.round(alt, 2)]).tolist()
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        has_city = getattr(self.run, "city", None) is not None
        ground: list[float] | None = None
        if has_city:
            ground = (np.round(self.scene().roof_below(p[:, 0], p[:, 1]), 1) + 0.0).tolist()
        mission: _Mission | None = None
        problem = None
        try:
            mission = self._mission(k)
        except MissionPlannerError as exc:
            problem = str(exc)
        cruise, climb, descent = self._limits(mission)
        return {"index": k, "F": [_finite(v) for v in F], "deviation_pct": [_finite(v) for v in dev],
                "feasible": bool(self.feasible[k]), "geodetic": geodetic, "local": _xyz(p),
                "profile": {"s": np.round(s, 1).tolist(), "z": np.round(p[:, 2], 2).tolist(), "ground": ground},
                "limits": {"climb_mps": climb, "descent_mps": descent, "speed_mps": cruise},
                "mission": None if mission is None else self._mission_doc(mission), "mission_problem": problem}

    def export(self, index: int, fmt: str) -> bytes:
        """Member ``index``'s mission as a ``.plan``, ``.waypoints``, ``.geojson`` or ``.kml`` file's bytes,
        exactly what `write_mission_file` writes.

        Raises
        ------
        InputError
            No such member or format.
        MissionPlannerError
            The mission cannot be built (see `mission`).
        """
        if fmt not in EXPORT_FORMATS:
            raise InputError(f"export format {fmt!r}: use one of {', '.join(EXPORT_FORMATS)}")
        plan = self.mission(index)
        with tempfile.TemporaryDirectory(prefix="explore-") as tmp:
            return write_mission_file(plan, Path(tmp) / f"mission.{fmt}").read_bytes()

    def export_name(self, index: int, fmt: str) -> str:
        """The file name offered for an export: ``<scenario>-<K>.<fmt>``."""
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in self.name) or "run"
        return f"{safe}-{int(index)}.{fmt}"

    # -- upload -----------------------------------------------------------------------------------

    def _tap(self, direction: str, raw: bytes, t: float) -> None:
        target = self._tap_target
        if target is not None:
            target(raw, direction, t)

    def upload(self, index: int) -> dict[str, Any]:
        """Upload member ``index``'s mission with verify, as ``ground-station upload --verify`` does, and
        log it; the result as ``POST /api/upload`` returns it.

        Raises
        ------
        NoVehicle
            The session has no vehicle (``connect`` None).
        UploadBusy
            Another upload is running.
        InputError
            No such member.
        """
        if self.connect is None:
            raise NoVehicle("no vehicle to upload to: start the explorer with --connect URL")
        k = self.check_index(index)
        if not self._upload_lock.acquire(blocking=False):
            raise UploadBusy("an upload is already running; wait for its result")
        try:
            return self._upload(k)
        finally:
            self._upload_lock.release()

    def _upload(self, k: int) -> dict[str, Any]:
        from ground_station.link import Link, open_link
        from ground_station.transfer import upload

        self.progress.start(f"preparing the mission of path {k}")
        log_path: Path | None = None
        try:
            plan = self.mission(k)
            scenario = self.run.scenario
            log_path = default_run_log_path(f"{self.name}-upload-{k}", root=self.uploads_dir)
            log_path.parent.mkdir(parents=True, exist_ok=True)
            with RunLogWriter(log_path, frame=self.frame) as log:
                log.log_settings(self.run.settings or {}, city=str(scenario.get("city", "")),
                                 start=scenario.get("start") or (0.0, 0.0), goal=scenario.get("goal") or (0.0, 0.0),
                                 algorithm=str(scenario.get("algorithm", "")), seed=scenario.get("seed"),
                                 name=self.name, explored_run=str(self.run.path), firmware=self.firmware,
                                 select=f"index:{k}")
                log.log_selection(method="index", index=k)
                log.log_mission(plan)
                link = self.connect if isinstance(self.connect, Link) else open_link(str(self.connect), **self._link_options)
                try:
                    if id(link) not in self._tapped:
                        link.add_tap(self._tap)
                        self._tapped.add(id(link))
                    self._tap_target = lambda raw, direction, t: log.log_mavlink(raw, direction, t)
                    result = upload(plan, connect=link, verify=True, settings=self.settings,
                                    on_progress=self.progress.update)
                finally:
                    self._tap_target = None
                    if link is not self.connect:
                        link.close()
                        self._tapped.discard(id(link))
        except MissionPlannerError as exc:
            self.progress.finish(ok=False, message=str(exc))
            return {"ok": False, "verified": False, "items": 0, "log": None if log_path is None else str(log_path),
                    "error": str(exc)}
        count = sum(r.count for r in result.transfers.values() if r.mission_type == 0)
        self.progress.finish(ok=True, message=result.summary)
        return {"ok": True, "verified": bool(result.verified), "items": int(count), "log": str(log_path),
                "error": None}
