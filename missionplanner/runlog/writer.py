"""Writing the logs: a JSON MCAP writer, and the run and flight writers on top of it."""

from __future__ import annotations

import base64
import json
import re
import sys
import time
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer

from missionplanner.errors import InputError
from missionplanner.mission.items import MissionPlan
from missionplanner.objectives import OBJECTIVES
from missionplanner.runlog.encoding import _dumps, _plan_dict, _points3, _sig, _stamp
from missionplanner.runlog.foxglove import (
    _AMSL_FRAMES,
    _PALETTE,
    _entity,
    _feature,
    _fence_features,
    _fix,
    _geojson,
    _item_has_position,
    _line,
)
from missionplanner.runlog.framing import _mavlink_header, _mavlink_name, _split_frames
from missionplanner.runlog.schemas import SCHEMAS, TOPICS

__all__ = ["RUNS_DIR", "FLIGHTS_DIR", "RunLogWriter", "FlightLogWriter", "default_run_log_path",
           "default_flight_log_path"]

RUNS_DIR = Path("sim_logs") / "runs"
FLIGHTS_DIR = Path("sim_logs") / "flights"
# Small chunks: a damaged chunk loses only its own messages, the reader recovers the others.
CHUNK_SIZE = 64 * 1024
# Chunk compression: LZ4, for speed; benchmarks/bench_runlog.py measures it, the package docstring says why.
COMPRESSION = CompressionType.LZ4


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "run"


def _utc_stamp(now: datetime | None = None) -> str:
    now = now or datetime.now(UTC)
    return now.strftime("%Y%m%dT%H%M%S") + f"{now.microsecond // 1000:03d}Z"


def default_run_log_path(scenario: str = "run", *, root: str | Path = RUNS_DIR,
                         now: datetime | None = None) -> Path:
    """``root/<UTC timestamp>_<scenario>.mcap``, e.g. ``sim_logs/runs/20261213T194604123Z_helsinki.mcap``."""
    return Path(root) / f"{_utc_stamp(now)}_{_slug(scenario)}.mcap"


def default_flight_log_path(name: str = "flight", *, root: str | Path = FLIGHTS_DIR,
                            now: datetime | None = None) -> Path:
    """``root/<UTC timestamp>_<name>.mcap``."""
    return Path(root) / f"{_utc_stamp(now)}_{_slug(name)}.mcap"


def _version() -> str:
    """This package's version. Read from the package root when asked, not imported with this module: the
    root's TYPE_CHECKING block imports the run log for the public API, and an import of the root here
    would close a cycle a reader (and tests/test_import_graph.py) follows."""
    from missionplanner import __version__

    return __version__


def _versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for dist in ("numpy", "scipy", "pymoo", "scikit-image", "numba", "pyproj", "osmium", "pymavlink", "mcap"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = None
    out["blas"] = blas_kernels()
    return out


def blas_kernels() -> str | None:
    """The BLAS that numpy calls and the kernels it chose for this CPU, e.g. ``"openblas 0.3.31 SkylakeX"``;
    ``None`` when no BLAS is loaded.

    OpenBLAS picks its kernels by CPU family when it loads, and their products differ in the last bits
    between families. One random seed then gives one result per family, not per machine, which is what a
    reader comparing two logs needs to know (``OPENBLAS_CORETYPE`` forces a family).
    """
    from threadpoolctl import threadpool_info

    for lib in threadpool_info():
        if lib.get("user_api") == "blas":
            return " ".join(str(lib[key]) for key in ("internal_api", "version", "architecture") if lib.get(key))
    return None


class _JsonMcapWriter:
    """An MCAP file of JSON messages: schemas and channels registered on first use, ``.part`` until
    closed."""

    kind = "log"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise InputError(f"log file {self.path}: the name must end in .mcap")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._part = self.path.with_name(self.path.name + ".part")
        self._file = open(self._part, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=COMPRESSION,
                              enable_data_crcs=True)
        self._writer.start(profile="", library=f"missionplanner {_version()}")
        self._writer.add_metadata("missionplanner", {"kind": self.kind, "version": _version(),
                                                     "created": datetime.now(UTC).isoformat()})
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence: dict[str, int] = {}
        self._closed = False
        self.messages = 0

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is not None:
            self.close(error=f"{type(exc).__name__}: {exc}")
        else:
            self.close()

    def write(self, topic: str, schema_name: str, obj: Any, t: float | None = None, *,
              schema: Mapping[str, Any] | None = None) -> None:
        """Log one JSON message.

        Parameters
        ----------
        topic
            Channel topic; a topic keeps the schema of its first message.
        schema_name
            A name in `SCHEMAS`, or a new name given with ``schema``.
        obj
            Message: dicts, lists, numpy arrays and scalars, dataclasses, enums (written as JSON;
            NaN becomes null).
        t
            Log time, seconds since the Unix epoch; default now.
        schema
            JSON schema for a ``schema_name`` not in `SCHEMAS`.

        Raises
        ------
        InputError
            The topic carries another schema, the schema is unknown, or ``obj`` cannot be JSON (see
            `_dumps`).
        """
        if self._closed:
            raise RuntimeError(f"{self.path}: log already closed")
        if t is None:
            t = time.time()
        if topic in self._channels:
            channel_id, known = self._channels[topic]
            if known != schema_name:
                raise InputError(f"topic {topic} carries {known}, not {schema_name}")
        else:
            expected = TOPICS.get(topic)
            if expected is not None and expected != schema_name:
                raise InputError(f"topic {topic} carries {expected}, not {schema_name}")
            if schema_name not in self._schema_ids:
                body = schema if schema is not None else SCHEMAS.get(schema_name)
                if body is None:
                    raise InputError(f"unknown schema {schema_name!r} for topic {topic}: pass schema=")
                self._schema_ids[schema_name] = self._writer.register_schema(
                    name=schema_name, encoding="jsonschema", data=json.dumps(body).encode())
            channel_id = self._writer.register_channel(topic=topic, message_encoding="json",
                                                       schema_id=self._schema_ids[schema_name])
            self._channels[topic] = (channel_id, schema_name)
        data = _dumps(obj)
        ns = int(round(t * 1e9))
        seq = self._sequence.get(topic, 0)
        self._sequence[topic] = seq + 1
        self._writer.add_message(channel_id=channel_id, log_time=ns, publish_time=ns, data=data, sequence=seq)
        self.messages += 1

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        """An MCAP metadata record (string key-value pairs)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def log_mission(self, plan: MissionPlan, t: float | None = None, *, topic: str = "/run/mission") -> None:
        """The mission plan (all item types, home, firmware)."""
        t = time.time() if t is None else t
        self.write(topic, "missionplanner.Mission", _plan_dict(plan, t), t)

    def log_mavlink(self, raw: bytes, direction: str, t: float | None = None, *,
                    name: str | None = None) -> None:
        """Raw MAVLink bytes as they went over the link (``direction`` "tx" sent, "rx" received), one
        message per frame (a UDP datagram may carry several). Fits `ground_station.link.Link.add_tap`:
        ``link.add_tap(lambda d, raw, t: log.log_mavlink(raw, d, t))``."""
        if direction not in ("tx", "rx"):
            raise InputError(f"MAVLink direction must be 'tx' or 'rx', got {direction!r}")
        t = time.time() if t is None else t
        for frame in _split_frames(bytes(raw)):
            msgid, sysid, compid = _mavlink_header(frame)
            self.write("/mavlink", "missionplanner.MavlinkFrame",
                       {"timestamp": _stamp(t), "direction": direction,
                        "msg": name or _mavlink_name(msgid), "msgid": msgid, "sysid": sysid, "compid": compid,
                        "data": base64.b64encode(frame).decode("ascii")}, t)

    def close(self, *, error: str | None = None) -> Path:
        """Finish the file (summary, indexes, statistics) and move it to its final name."""
        if self._closed:
            return self.path
        try:
            self._before_close(error)
            self._writer.finish()
        finally:
            self._file.close()
            self._closed = True
        self._part.replace(self.path)
        return self.path

    def _before_close(self, error: str | None) -> None:
        pass


class RunLogWriter(_JsonMcapWriter):
    """The MCAP log of one planning run (see the module docstring for topics and schemas).

    Use as a context manager: the file is finished (summary, indexes) and renamed from ``.part`` on exit,
    with a ``/run/status`` message saying "ok", or "failed" and the error when the block raised.

    Parameters
    ----------
    path
        Output file (``.mcap``); default `default_run_log_path` (``scenario``) under ``root``.
    scenario
        Name used in the default file name.
    frame
        The run's `LocalFrame`, needed for the geodetic (GeoJSON) views of local paths; `log_maps`
        sets it too.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from missionplanner.runlog import read_run_log
    >>> tmp = tempfile.TemporaryDirectory()
    >>> p = pathlib.Path(tmp.name) / "r.mcap"
    >>> with RunLogWriter(p) as log:
    ...     _ = log.log_selection(method="knee", index=2)
    >>> read_run_log(p).selection["index"]
    2
    >>> tmp.cleanup()
    """

    kind = "run"

    def __init__(self, path: str | Path | None = None, *, scenario: str = "run", root: str | Path = RUNS_DIR,
                 frame: Any = None) -> None:
        super().__init__(default_run_log_path(scenario, root=root) if path is None else path)
        self.frame = frame
        self._pareto_paths: list[np.ndarray] | None = None
        self._pareto_F: np.ndarray | None = None
        self._objectives: list[str] = list(OBJECTIVES)
        if frame is not None:
            self._log_transform(time.time())

    def _log_transform(self, t: float) -> None:
        self.write("/tf", "foxglove.FrameTransform", {
            "timestamp": _stamp(t), "parent_frame_id": "world", "child_frame_id": "local",
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}, t)

    def _geodetic(self, points: np.ndarray) -> np.ndarray | None:
        if self.frame is None:
            return None
        lat, lon, _ = self.frame.to_geodetic(points[:, 0], points[:, 1], points[:, 2])
        return np.column_stack([np.round(lon, 8), np.round(lat, 8), np.round(points[:, 2], 3)])

    def log_settings(self, settings: Any, *, city: str, start: Sequence[float], goal: Sequence[float],
                     algorithm: str, seed: int | None, bbox: Sequence[float] | None = None,
                     name: str | None = None, t: float | None = None, **extra: Any) -> None:
        """Every setting and the scenario.

        Parameters
        ----------
        settings
            A `Settings` (or a dict of values).
        city
            The city source: embedded name, file path or "online".
        start, goal
            (lat, lon[, alt]) degrees and metres above ground (alt default 0).
        algorithm, seed
            Planner algorithm name and random seed.
        bbox
            (W, S, E, N) degrees, if given.
        name
            Scenario name (e.g. a ``scenarios.json`` key).
        extra
            More scenario fields (select method, standard run, ...). What rebuilding the run's maps and
            missions reads (`missionplanner.runlog.members`): ``towers`` and ``cache_dir`` (written as
            absolute paths), ``vehicle``, ``firmware``, ``profile``, ``altitude_frame``. A city given as a
            file is also recorded as ``city_file``, its absolute path, so that a log read from another
            folder still finds it.
        """
        t = time.time() if t is None else t

        def point(p: Sequence[float], what: str) -> list[float]:
            if len(p) not in (2, 3):
                raise InputError(f"{what} must be (lat, lon[, alt]), got {p!r}")
            return [float(p[0]), float(p[1]), float(p[2]) if len(p) == 3 else 0.0]

        s, g = point(start, "start"), point(goal, "goal")
        scenario = {"name": name or "", "city": str(city), "bbox": None if bbox is None else [float(v) for v in bbox],
                    "start": s, "goal": g, "algorithm": str(algorithm), "seed": None if seed is None else int(seed),
                    **extra}
        if Path(str(city)).is_file():
            scenario["city_file"] = str(Path(str(city)).resolve())
        for key in ("towers", "cache_dir"):
            if scenario.get(key) is not None:
                scenario[key] = str(Path(str(scenario[key])).resolve())
        values = settings.as_dict() if hasattr(settings, "as_dict") else dict(settings)
        self.write("/run/settings", "missionplanner.RunSettings",
                   {"timestamp": _stamp(t), "version": _version(), "versions": _versions(), "settings": values,
                    "scenario": scenario}, t)
        for fid, p in (("start", s), ("goal", g)):
            self.write("/geo/endpoints", "foxglove.LocationFix", _fix(p[0], p[1], p[2], t, fid), t)

    def log_maps(self, maps: Any, t: float | None = None) -> None:
        """The map summary of a `MapSet` (frame, spec, value ranges, counts), or a ready dict."""
        t = time.time() if t is None else t
        if isinstance(maps, Mapping):
            body = dict(maps)
        else:
            grids = {name: m.data for name, m in maps.objectives.items()}
            grids["height"] = maps.height.data
            grids["obstacle"] = maps.obstacle.data
            ranges = {name: {"min": float(np.min(d)), "max": float(np.max(d)), "mean": float(np.mean(d))}
                      for name, d in grids.items()}
            body = {"frame": maps.frame.as_dict() if hasattr(maps.frame, "as_dict") else None,
                    "spec": maps.spec.as_dict(), "min_flight_height": float(maps.min_flight_height),
                    "maps": ranges,
                    "counts": {"nodes": int(np.prod(maps.spec.shape)),
                               "building_cells": int(np.count_nonzero(maps.buildings)),
                               "footprint_cells": int(np.size(maps.buildings))},
                    "metadata": maps.metadata}
            if self.frame is None:
                self.frame = maps.frame
                self._log_transform(t)
        body.setdefault("maps", {})
        body.setdefault("counts", {})
        body.setdefault("frame", None)
        body.setdefault("spec", None)
        self.write("/run/maps", "missionplanner.MapSummary", {"timestamp": _stamp(t), **body}, t)
        if self.frame is not None:
            lx, ly, top = self.frame.size
            corners = np.array([[0, 0, 0], [lx, 0, 0], [lx, ly, 0], [0, ly, 0]], dtype=float)
            box = [_line(corners, (0.6, 0.6, 0.6), line_type=1),
                   _line(corners + [0, 0, top], (0.6, 0.6, 0.6), line_type=1, alpha=0.4)]
            self.write("/scene/paths", "foxglove.SceneUpdate",
                       {"deletions": [], "entities": [_entity("box", box, t, {"size_m": f"{lx:.0f}x{ly:.0f}x{top:.0f}"})]},
                       t)

    def log_city(self, city: Any, t: float | None = None) -> None:
        """The city of the box on ``/geo/city``: a FeatureCollection (`missionplanner.runlog.city`), its
        JSON text (bytes, as `missionplanner.runlog.city.city_layer_json` gives it: logged as it is), or a
        `CityModel`, cut to the box of the run's frame (``frame`` or `log_maps` sets it).

        Raises
        ------
        InputError
            A city model before the frame is known, or something that is not a FeatureCollection.
        """
        t = time.time() if t is None else t
        if isinstance(city, (bytes, bytearray)):
            from missionplanner.runlog.city import is_layer_json

            if is_layer_json(bytes(city)):
                # the layer's text as written: parsing 1.7 MB (SF) to encode it again would cost ~0.05 s
                self.write("/geo/city", "foxglove.GeoJSON", {"geojson": bytes(city).decode()}, t)
                return
            try:
                city = orjson.loads(city)
            except orjson.JSONDecodeError as exc:
                raise InputError(f"log_city: the text is not JSON ({exc})") from exc
            if not isinstance(city, Mapping):
                raise InputError("log_city expects a GeoJSON FeatureCollection or a city model")
        if not isinstance(city, Mapping):
            if self.frame is None:
                raise InputError("log_city of a city model needs the run's frame: give frame= or log_maps first")
            from missionplanner.runlog.city import city_features

            city = city_features(city, self.frame)
        if city.get("type") != "FeatureCollection" or not isinstance(city.get("features"), list):
            raise InputError("log_city expects a GeoJSON FeatureCollection or a city model")
        self.write("/geo/city", "foxglove.GeoJSON", {"geojson": _dumps(city).decode()}, t)

    def log_seeds(self, seeds: Mapping[str, Any] | Sequence[Any], t: float | None = None) -> None:
        """The Dijkstra seed paths: name → (N, 3) local points, or a list of arrays."""
        t = time.time() if t is None else t
        items = list(seeds.items()) if isinstance(seeds, Mapping) else [(f"seed{k}", s) for k, s in enumerate(seeds)]
        self.write("/run/seeds", "missionplanner.Seeds",
                   {"timestamp": _stamp(t), "frame_id": "local",
                    "seeds": [{"name": str(n), "points": _points3(p)} for n, p in items]}, t)
        entities = [_entity(f"seed/{n}", [_line(p, _PALETTE[k % len(_PALETTE)], thickness=1.5, alpha=0.6)], t)
                    for k, (n, p) in enumerate(items)]
        self.write("/scene/paths", "foxglove.SceneUpdate", {"deletions": [], "entities": entities}, t)

    def log_generation(self, generation: int, evaluations: int, F: Any, *, n_feasible: int | None = None,
                       niched: bool | None = None, t: float | None = None) -> None:
        """One generation's population objective values (rounded to 6 significant digits)."""
        t = time.time() if t is None else t
        Fa = np.atleast_2d(np.asarray(F, dtype=float))
        self.write("/run/generations", "missionplanner.Generation",
                   {"timestamp": _stamp(t), "generation": int(generation), "evaluations": int(evaluations),
                    "objectives": self._objectives[:Fa.shape[1]], "F": _sig(Fa),
                    "n_feasible": None if n_feasible is None else int(n_feasible), "niched": niched}, t)

    def log_history(self, entry: Mapping[str, Any]) -> None:
        """One planner history entry (`plan_path`'s ``callback`` argument) as a generation."""
        feas = entry.get("feasible")
        self.log_generation(int(entry["generation"]), int(entry["evaluations"]), entry["F"],
                            n_feasible=None if feas is None else int(np.count_nonzero(feas)),
                            niched=entry.get("niched"))

    def log_plan_result(self, result: Any) -> None:
        """The seeds and the Pareto set of a `missionplanner.planner.PlanResult`."""
        self.log_seeds({s.objective: s.nodes for s in result.seeds})
        self.log_pareto(control_points=result.control, paths=result.points, F=result.F, G=result.G,
                        feasible=result.feasible, objectives=OBJECTIVES, n_p=result.n_control,
                        weights=[result.weights] * len(result.F), summary=result.summary)

    def log_pareto(self, *, control_points: Any, paths: Any, F: Any, G: Any, feasible: Any,
                   objectives: Sequence[str] = OBJECTIVES, weights: Any = None, n_p: int | None = None,
                   summary: Mapping[str, Any] | None = None, t: float | None = None) -> None:
        """The final Pareto set, and its GeoJSON and 3-D scene views.

        Parameters
        ----------
        control_points
            Per member, (n_p, 3) local control points (an (P, n_p, 3) array or a list).
        paths
            Per member, (M, 3) sampled local points.
        F, G
            (P, n_obj) objective values, (P, n_con) constraint values (G ≤ 0 feasible).
        feasible
            (P,) booleans.
        weights, n_p
            NURBS weights per member, control points per path.
        summary
            Per-member figures by name, each (P,) (length, energy in Wh, flight time, ...).
        """
        t = time.time() if t is None else t
        cps = [np.asarray(c, dtype=float) for c in control_points]
        pts = [np.asarray(p, dtype=float) for p in paths]
        Fa = np.atleast_2d(np.asarray(F, dtype=float))
        Ga = np.asarray(G, dtype=float).reshape(len(Fa), -1)
        fe = np.asarray(feasible, dtype=bool).reshape(-1)
        if not (len(cps) == len(pts) == len(Fa) == len(fe)):
            raise InputError(f"Pareto set sizes differ: {len(cps)} control point sets, {len(pts)} paths, "
                             f"{len(Fa)} rows of F, {len(fe)} feasibility flags")
        self._objectives = list(objectives)
        self._pareto_paths, self._pareto_F = pts, Fa
        self.write("/run/pareto", "missionplanner.ParetoSet", {
            "timestamp": _stamp(t), "frame_id": "local", "objectives": list(objectives),
            "n_p": None if n_p is None else int(n_p), "control_points": [_points3(c, 4) for c in cps],
            "weights": None if weights is None else [np.asarray(w, dtype=float) for w in weights],
            "paths": [_points3(p) for p in pts], "F": Fa, "G": Ga, "feasible": fe.tolist(),
            "summary": None if summary is None else {str(k): np.asarray(v, dtype=float).reshape(-1)
                                                     for k, v in summary.items()}}, t)
        entities = [_entity(f"pareto/{k}", [_line(p, _PALETTE[k % len(_PALETTE)], thickness=1.0, alpha=0.5)], t,
                            {"feasible": bool(fe[k]), **dict(zip(objectives, np.round(Fa[k], 4).tolist(), strict=False))})
                    for k, p in enumerate(pts)]
        self.write("/scene/paths", "foxglove.SceneUpdate", {"deletions": [], "entities": entities}, t)
        if self.frame is not None:
            feats = [_feature({"type": "LineString", "coordinates": self._geodetic(p)}, index=k, feasible=bool(fe[k]),
                              **dict(zip(objectives, Fa[k].tolist(), strict=False)))
                     for k, p in enumerate(pts)]
            self.write("/geo/pareto", "foxglove.GeoJSON", _geojson(feats), t)

    def log_selection(self, *, method: str, index: int, weights: Mapping[str, float] | None = None,
                      t: float | None = None) -> None:
        """The operator's choice: method ("knee", "weights", "index") and the Pareto index."""
        t = time.time() if t is None else t
        index = int(index)
        if index < 0 or (self._pareto_F is not None and index >= len(self._pareto_F)):
            raise InputError(f"selected index {index} is outside the Pareto set "
                             f"of {0 if self._pareto_F is None else len(self._pareto_F)}")
        F = None if self._pareto_F is None else self._pareto_F[index]
        self.write("/run/selection", "missionplanner.Selection",
                   {"timestamp": _stamp(t), "method": str(method), "index": index,
                    "weights": None if weights is None else {str(k): float(v) for k, v in weights.items()},
                    "F": F}, t)
        if self._pareto_paths is not None and F is not None:
            path = self._pareto_paths[index]
            self.write("/scene/paths", "foxglove.SceneUpdate",
                       {"deletions": [], "entities": [_entity("chosen", [_line(path, (0.9, 0.1, 0.1), thickness=4.0)],
                                                              t, {"index": index, "method": method})]}, t)
            if self.frame is not None:
                feat = _feature({"type": "LineString", "coordinates": self._geodetic(path)}, index=index,
                                method=method, **dict(zip(self._objectives, F.tolist(), strict=False)))
                self.write("/geo/chosen", "foxglove.GeoJSON", _geojson([feat]), t)

    def log_mission(self, plan: MissionPlan, t: float | None = None, *, topic: str = "/run/mission") -> None:
        """The mission plan, plus its waypoints (LocationFix), legs and fence (GeoJSON)."""
        t = time.time() if t is None else t
        super().log_mission(plan, t, topic=topic)
        home_alt = plan.home[2] if plan.home is not None else 0.0
        coords = []
        for it in plan.mission:
            if not _item_has_position(it):
                continue
            alt = it.alt if int(it.frame) in _AMSL_FRAMES else it.alt + home_alt
            self.write("/geo/waypoints", "foxglove.LocationFix", _fix(it.lat, it.lon, alt, t, f"item{it.seq}"), t)
            coords.append([it.lon, it.lat, it.alt])
        feats = [_feature({"type": "Point", "coordinates": c}, seq=k) for k, c in enumerate(coords)]
        if len(coords) >= 2:
            feats.insert(0, _feature({"type": "LineString", "coordinates": coords}, kind="mission"))
        self.write("/geo/mission", "foxglove.GeoJSON", _geojson(feats), t)
        fence = _fence_features(plan)
        if fence:
            self.write("/geo/fence", "foxglove.GeoJSON", _geojson(fence), t)

    def _before_close(self, error: str | None) -> None:
        t = time.time()
        self.write("/run/status", "missionplanner.RunStatus",
                   {"timestamp": _stamp(t), "status": "failed" if error else "ok", "error": error}, t)


class FlightLogWriter(_JsonMcapWriter):
    """The MCAP log of one (simulated) flight: home and fixes as ``foxglove.LocationFix``, mission
    current/reached events, optionally the stored mission and the MAVLink traffic.

    Parameters
    ----------
    path
        Output file; default `default_flight_log_path` (``name``) under ``root``.
    """

    kind = "flight"

    def __init__(self, path: str | Path | None = None, *, name: str = "flight",
                 root: str | Path = FLIGHTS_DIR) -> None:
        super().__init__(default_flight_log_path(name, root=root) if path is None else path)

    def log_home(self, lat: float, lon: float, alt: float, t: float | None = None) -> None:
        """Home position: degrees, altitude AMSL metres."""
        t = time.time() if t is None else t
        self.write("/vehicle/home", "foxglove.LocationFix", _fix(lat, lon, alt, t, "home"), t)

    def log_fix(self, lat: float, lon: float, alt: float, t: float | None = None) -> None:
        """One position of the vehicle: degrees, altitude AMSL metres (GLOBAL_POSITION_INT.alt)."""
        t = time.time() if t is None else t
        self.write("/vehicle/location", "foxglove.LocationFix", _fix(lat, lon, alt, t, "wgs84"), t)

    def log_mission_current(self, seq: int, t: float | None = None) -> None:
        """The vehicle's current mission item changed (MISSION_CURRENT)."""
        t = time.time() if t is None else t
        self.write("/vehicle/mission", "missionplanner.MissionEvent",
                   {"timestamp": _stamp(t), "event": "current", "seq": int(seq)}, t)

    def log_mission_reached(self, seq: int, t: float | None = None) -> None:
        """The vehicle reached a mission item (MISSION_ITEM_REACHED)."""
        t = time.time() if t is None else t
        self.write("/vehicle/mission", "missionplanner.MissionEvent",
                   {"timestamp": _stamp(t), "event": "reached", "seq": int(seq)}, t)

    def log_mission(self, plan: MissionPlan, t: float | None = None, *, topic: str = "/vehicle/mission_plan") -> None:
        """The mission the vehicle holds."""
        super().log_mission(plan, t, topic=topic)
