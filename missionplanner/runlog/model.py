"""What a log holds once read: the decoded messages by topic, and the `RunLog` and `FlightTrack` built
from them."""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Message, Schema

from missionplanner.errors import DataError
from missionplanner.mission.items import MissionPlan
from missionplanner.runlog.encoding import _plan_from_dict
from missionplanner.runlog.schemas import TOPICS

__all__ = ["MavlinkFrame", "FlightTrack", "RunLog", "RunLogError"]


@dataclass(frozen=True)
class MavlinkFrame:
    """One logged MAVLink frame."""

    t: float
    direction: str
    msg: str
    data: bytes
    msgid: int = -1


@dataclass
class FlightTrack:
    """A flown track: times (s, epoch), positions (deg), altitude AMSL (m), home (lat, lon, alt AMSL).

    Examples
    --------
    >>> track = FlightTrack(t=np.array([0.0, 10.0]), lat=np.array([60.17, 60.171]),
    ...                     lon=np.array([24.94, 24.94]), alt=np.array([20.0, 70.0]), home=(60.17, 24.94, 20.0))
    >>> track.relative_alt.tolist(), track.duration
    ([0.0, 50.0], 10.0)
    """

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    home: tuple[float, float, float] | None = None
    current: list[tuple[float, int]] = field(default_factory=list)
    reached: list[tuple[float, int]] = field(default_factory=list)
    mission: MissionPlan | None = None

    @property
    def relative_alt(self) -> np.ndarray:
        """Altitude above home, metres (home = the first fix when the log has no home)."""
        base = self.home[2] if self.home is not None else (float(self.alt[0]) if len(self.alt) else 0.0)
        return self.alt - base

    @property
    def duration(self) -> float:
        """Seconds from the first to the last fix."""
        return float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0


@dataclass
class RunLog:
    """What a run log holds, decoded. Absent channels are None / empty."""

    path: Path
    settings: dict[str, Any] = field(default_factory=dict)
    scenario: dict[str, Any] = field(default_factory=dict)
    maps: dict[str, Any] | None = None
    seeds: list[dict[str, Any]] = field(default_factory=list)
    generations: list[dict[str, Any]] = field(default_factory=list)
    pareto: dict[str, Any] | None = None
    selection: dict[str, Any] | None = None
    mission: MissionPlan | None = None
    mavlink: list[MavlinkFrame] = field(default_factory=list)
    track: FlightTrack | None = None
    status: dict[str, Any] | None = None
    topics: dict[str, int] = field(default_factory=dict)
    #: the city of the box (``/geo/city``): a GeoJSON FeatureCollection in lon/lat; None for older logs
    city: dict[str, Any] | None = None

    @property
    def chosen_index(self) -> int | None:
        return None if self.selection is None else int(self.selection["index"])

    @property
    def chosen_objectives(self) -> dict[str, float] | None:
        """The chosen member's objective values by name."""
        if self.pareto is None or self.chosen_index is None:
            return None
        return dict(zip(self.pareto["objectives"], self.pareto["F"][self.chosen_index], strict=False))

    @property
    def chosen_path(self) -> np.ndarray | None:
        """The chosen member's sampled path, (M, 3) local metres."""
        if self.pareto is None or self.chosen_index is None:
            return None
        return np.asarray(self.pareto["paths"][self.chosen_index], dtype=float)


class RunLogError(DataError):
    """An MCAP log that is truncated or corrupt. ``recovered`` holds what could be read (a `RunLog`,
    channels present as far as they were readable) and ``counts`` the messages per topic."""

    def __init__(self, message: str, *, recovered: RunLog | None = None,
                 counts: dict[str, int] | None = None) -> None:
        super().__init__(message)
        self.recovered = recovered
        self.counts = counts or {}


_Decoded = dict[str, list[tuple[int, Any]]]


class _NotOurs(ValueError):
    """An intact file whose channels are not what this project writes (not damage)."""


def _decode(schema: Schema | None, channel: Channel, message: Message, out: _Decoded) -> None:
    expected = TOPICS.get(channel.topic)
    if expected is not None and (schema is None or schema.name != expected):
        got = None if schema is None else schema.name
        raise _NotOurs(f"topic {channel.topic} has schema {got}, expected {expected}")
    if channel.message_encoding != "json":
        raise _NotOurs(f"topic {channel.topic} has message encoding {channel.message_encoding!r}, not json")
    out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))


def _bad(path: Path, topic: str, exc: Exception) -> DataError:
    return DataError(f"{path}: message on {topic} is malformed ({type(exc).__name__}: {exc})")


def _track(path: Path, msgs: _Decoded, strict: bool) -> FlightTrack | None:
    fixes = msgs.get("/vehicle/location", [])
    if not fixes:
        return None
    try:
        arr = np.array([[ns * 1e-9, m["latitude"], m["longitude"], m["altitude"]] for ns, m in fixes], dtype=float)
        home_msgs = msgs.get("/vehicle/home", [])
        home = None
        if home_msgs:
            h = home_msgs[-1][1]
            home = (float(h["latitude"]), float(h["longitude"]), float(h["altitude"]))
        events: dict[str, list[tuple[float, int]]] = {"current": [], "reached": []}
        for ns, m in msgs.get("/vehicle/mission", []):
            events[m["event"]].append((ns * 1e-9, int(m["seq"])))
        plans = msgs.get("/vehicle/mission_plan")
        plan = _plan_from_dict(plans[-1][1]) if plans else None
    except (KeyError, TypeError, ValueError) as exc:
        if strict:
            raise _bad(path, "/vehicle/...", exc) from exc
        return None
    return FlightTrack(t=arr[:, 0], lat=arr[:, 1], lon=arr[:, 2], alt=arr[:, 3], home=home,
                       current=events["current"], reached=events["reached"], mission=plan)


def _build_run_log(path: Path, msgs: _Decoded, *, strict: bool = True) -> RunLog:
    log = RunLog(path=path, topics={t: len(m) for t, m in msgs.items()})

    def last(topic: str) -> Any:
        got = msgs.get(topic)
        return got[-1][1] if got else None

    def guarded(topic: str, fn: Any) -> None:
        try:
            fn()
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            if strict:
                raise _bad(path, topic, exc) from exc

    def settings() -> None:
        s = last("/run/settings")
        if s is not None:
            log.settings, log.scenario = dict(s["settings"]), dict(s["scenario"])

    def mission() -> None:
        m = last("/run/mission")
        if m is not None:
            log.mission = _plan_from_dict(m)

    def mavlink() -> None:
        log.mavlink = [MavlinkFrame(t=ns * 1e-9, direction=m["direction"], msg=m["msg"],
                                    data=base64.b64decode(m["data"]), msgid=int(m.get("msgid", -1)))
                       for ns, m in msgs.get("/mavlink", [])]

    def selection() -> None:
        log.selection = last("/run/selection")
        if log.selection is not None and log.pareto is not None:
            if not 0 <= int(log.selection["index"]) < len(log.pareto["F"]):
                raise ValueError(f"selected index {log.selection['index']} outside the Pareto set")

    guarded("/run/settings", settings)
    log.maps = last("/run/maps")
    guarded("/run/seeds", lambda: setattr(log, "seeds", list(last("/run/seeds")["seeds"]) if last("/run/seeds") else []))
    log.generations = [m for _, m in msgs.get("/run/generations", [])]
    log.pareto = last("/run/pareto")
    guarded("/run/selection", selection)
    guarded("/run/mission", mission)

    def city() -> None:
        c = last("/geo/city")
        if c is not None:
            log.city = json.loads(c["geojson"])
            if not isinstance(log.city, dict) or log.city.get("type") != "FeatureCollection":
                raise ValueError("not a GeoJSON FeatureCollection")

    guarded("/geo/city", city)
    guarded("/mavlink", mavlink)
    log.status = last("/run/status")
    log.track = _track(path, msgs, strict)
    return log
