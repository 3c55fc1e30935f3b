"""Reading the logs: an intact file after checking its CRCs, a damaged one through the salvage reader."""

from __future__ import annotations

import io
import zlib
from pathlib import Path
from typing import Any

from mcap.records import Channel, DataEnd, Footer, Message, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap.writer import MCAP0_MAGIC as _MAGIC

from missionplanner.errors import DataError, InputError
from missionplanner.mission.items import MissionPlan
from missionplanner.runlog.model import (
    FlightTrack,
    RunLog,
    RunLogError,
    _build_run_log,
    _decode,
    _Decoded,
    _NotOurs,
    _track,
)
from missionplanner.runlog.salvage import _read_salvage

__all__ = ["read_messages", "read_run_log", "read_flight_log", "mission_plan_from_log"]

_FOOTER_SIZE = 29  # opcode 1, length 8, summary start 8, summary offset start 8, CRC 4


def _read_clean(data: bytes) -> _Decoded:
    """All messages of an intact file, after checking every CRC it carries.

    The library's stream reader checks the data-section CRC (in DataEnd) and each chunk's CRC; it reads
    the footer but does not check the summary section's CRC (mcap 1.6, and its seeking reader checks
    neither), so that one is ours. A file without DataEnd would skip the data-section check silently, so
    its absence is damage too.
    """
    if len(data) < 2 * len(_MAGIC) + _FOOTER_SIZE or not data.startswith(_MAGIC):
        raise ValueError("not an MCAP file (bad magic at the start)")
    if not data.endswith(_MAGIC):
        raise ValueError("no MCAP magic at the end: the file is truncated (not finished)")
    out: _Decoded = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    statistics: Statistics | None = None
    footer: Footer | None = None
    data_end = False
    n = 0
    for rec in StreamReader(io.BytesIO(data), validate_crcs=True).records:
        if isinstance(rec, Message):
            _decode(schemas.get(channels[rec.channel_id].schema_id), channels[rec.channel_id], rec, out)
            n += 1
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, DataEnd):
            data_end = True
        elif isinstance(rec, Statistics):
            statistics = rec
        elif isinstance(rec, Footer):
            footer = rec
    if not data_end:
        raise ValueError("no DataEnd record: the data section CRC cannot be checked")
    if footer is None or footer.summary_start == 0:
        raise ValueError("no summary section: the file is not seekable")
    # the summary CRC covers the summary section and the footer up to (not including) the CRC itself
    if footer.summary_crc and zlib.crc32(data[footer.summary_start:len(data) - len(_MAGIC) - 4]) != footer.summary_crc:
        raise ValueError("summary section CRC mismatch")
    if statistics is not None and statistics.message_count != n:
        raise ValueError(f"statistics say {statistics.message_count} messages, read {n}")
    return out


def read_messages(path: str | Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of a JSON MCAP log by topic, as (log_time ns, decoded JSON), in file order.

    Raises
    ------
    InputError
        The file does not exist.
    RunLogError
        The file is truncated or corrupt; the message says what was recovered.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such log file")
    data = path.read_bytes()
    try:
        return _read_clean(data)
    except _NotOurs as exc:
        raise DataError(f"{path}: not a log of this project's format: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - every failure of the clean path is reported below
        reason = str(exc) or type(exc).__name__
    salvaged, problems, expected = _read_salvage(data)
    counts = {topic: len(msgs) for topic, msgs in salvaged.items()}
    recovered = ", ".join(f"{topic} ×{n}" for topic, n in sorted(counts.items())) or "nothing"
    damage = list(dict.fromkeys([reason, *problems]))[:4]
    text = (f"{path}: MCAP log is truncated or corrupt: {'; '.join(damage)}. "
            f"Recovered {sum(counts.values())} messages: {recovered}.")
    if expected is not None:
        lost = {t: n - counts.get(t, 0) for t, n in expected.items() if n > counts.get(t, 0)}
        if lost:
            text += " Lost: " + ", ".join(f"{t} ×{n}" for t, n in sorted(lost.items())) + "."
    err = RunLogError(text, counts=counts)
    err.recovered = _build_run_log(path, salvaged, strict=False)
    raise err


def read_run_log(path: str | Path) -> RunLog:
    """Read a run (or flight) log written by `RunLogWriter` / `FlightLogWriter` (``missionplanner plan``
    and ``ground-station run`` write them).

    Parameters
    ----------
    path
        The ``.mcap`` file.

    Returns
    -------
    RunLog
        Settings and scenario, map summary, seeds, generations, the Pareto set, the selection, the
        mission, the MAVLink frames, the flown track of a flight log and the closing status; a channel
        the file does not hold is None or empty. ``topics`` counts the messages per topic.

    Raises
    ------
    InputError
        The file does not exist.
    RunLogError
        (a `DataError`) The file is truncated or corrupt: the message names the damage and the messages
        recovered per topic; ``err.recovered`` is a `RunLog` of what could be read.
    DataError
        A message does not have the fields its schema promises.

    Examples
    --------
    A run log of two straight paths over the sample block, the second chosen:

    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from missionplanner.runlog import RunLogWriter
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> path = pathlib.Path(tmp.name) / "run.mcap"
    >>> line = np.linspace([10.0, 10.0, 40.0], [200.0, 150.0, 40.0], 20)
    >>> with RunLogWriter(path) as log:
    ...     log.log_maps(maps)
    ...     log.log_pareto(control_points=[line[::4], line[::4] + [0, 5, 0]], paths=[line, line + [0, 5, 0]],
    ...                    F=[[1, 2, 3, 4], [2, 1, 3, 4]], G=[[0, 0, 0], [0, 0, 0]], feasible=[True, True])
    ...     log.log_selection(method="knee", index=1)
    >>> run = read_run_log(path)
    >>> run.status["status"], len(run.pareto["paths"]), run.chosen_index
    ('ok', 2, 1)
    >>> run.chosen_objectives
    {'risk': 2.0, 'radio': 1.0, 'energy': 3.0, 'noise': 4.0}
    >>> run.chosen_path[-1].tolist()
    [200.0, 155.0, 40.0]
    >>> run.topics["/geo/pareto"], run.maps["spec"]["shape"]
    (1, [56, 56, 31])
    >>> tmp.cleanup()
    """
    path = Path(path)
    return _build_run_log(path, read_messages(path))


def read_flight_log(path: str | Path) -> FlightTrack:
    """The track of a flight log (``/vehicle/location`` etc.); `DataError` if it holds no fixes."""
    path = Path(path)
    track = _track(path, read_messages(path), strict=True)
    if track is None:
        raise DataError(f"{path}: no /vehicle/location messages: not a flight log")
    return track


def mission_plan_from_log(path: str | Path) -> MissionPlan:
    """The chosen mission of a run log (``/run/mission``), or the vehicle's mission of a flight log
    (``/vehicle/mission_plan``),
    e.g. for re-upload; `DataError` if it has none."""
    log = read_run_log(path)
    if log.mission is not None:
        return log.mission
    if log.track is not None and log.track.mission is not None:
        return log.track.mission
    raise DataError(f"{path}: the log holds no mission (/run/mission or /vehicle/mission_plan)")
