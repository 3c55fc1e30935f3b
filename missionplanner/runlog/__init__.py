"""MCAP logs of planning runs and simulated flights: JSON messages with JSON schemas, Foxglove-compatible.

One file per planning run (default ``sim_logs/runs/<UTC>_<scenario>.mcap``) and one per simulated
flight (``sim_logs/flights/<UTC>_<name>.mcap``). Files are chunked (LZ4), carry message and chunk
indexes, statistics and the summary section, so any MCAP reader can seek; the data-section CRC is
written too, so a reader can tell a damaged file from a good one. Read one back with `read_run_log`.

Topics of a run log (schema name in brackets; ``missionplanner.*`` schemas are this project's):

=====================  ================================  ===============================================
topic                  schema                            content
=====================  ================================  ===============================================
``/run/settings``      missionplanner.RunSettings        every `Settings` value and the scenario (city
                                                         source, bbox, start/goal, algorithm, seed)
``/run/maps``          missionplanner.MapSummary         local frame, grid spec, per-map value ranges,
                                                         counts
``/run/seeds``         missionplanner.Seeds              the Dijkstra seed paths, local metres
``/run/generations``   missionplanner.Generation         one per generation: index, evaluations so far,
                                                         F (6 significant digits)
``/run/pareto``        missionplanner.ParetoSet          control points, sampled paths, F, G, feasible
``/run/selection``     missionplanner.Selection          method, index (and weights, F of the choice)
``/run/mission``       missionplanner.Mission            mission, fence and rally items, home, firmware
``/run/status``        missionplanner.RunStatus          "ok" or "failed" with the error, written last
``/mavlink``           missionplanner.MavlinkFrame       raw frames (base64), direction tx/rx, msg name
``/geo/endpoints``     foxglove.LocationFix              start, then goal (frame_id "start"/"goal")
``/geo/waypoints``     foxglove.LocationFix              the mission's positional items, in order
``/geo/pareto``        foxglove.GeoJSON                  every Pareto path as a 3-D LineString
``/geo/chosen``        foxglove.GeoJSON                  the chosen path
``/geo/mission``       foxglove.GeoJSON                  mission legs and waypoints
``/geo/fence``         foxglove.GeoJSON                  fence polygons/circles and rally points
``/geo/city``          foxglove.GeoJSON                  the box's buildings (footprint, height), streets,
                                                         water and parks (`city`; degrees to 1e-6)
``/scene/paths``       foxglove.SceneUpdate              box, seeds, Pareto and chosen paths as
                                                         LINE_STRIPs in frame ``local``
``/tf``                foxglove.FrameTransform           ``world`` → ``local`` (identity: ``local`` is
                                                         the planning box's frame, SW ground corner 0)
=====================  ================================  ===============================================

A flight log has ``/vehicle/home`` and ``/vehicle/location`` (foxglove.LocationFix, altitude AMSL as
GLOBAL_POSITION_INT gives it), ``/vehicle/mission`` (missionplanner.MissionEvent: "current" and
"reached" with the item's seq), and optionally ``/vehicle/mission_plan`` (missionplanner.Mission) and
``/mavlink``.

Altitudes: GeoJSON path coordinates are [lon, lat, z] with z the local frame's height above the
ground at the start; mission items keep their own frame (3 = relative to home); LocationFix messages of
waypoints give the item's altitude relative to home (plus home AMSL when home is known).

Files are written under ``NAME.part`` and renamed when finished, so a crash never leaves a truncated
file under the final name.

Chunks are LZ4-compressed, for speed: a 136-path Pareto set is 14.4 MB of JSON, and compressing it
takes 0.05 s of CPU with LZ4 against 0.20 s with zstd, for a file of 8.3 MB instead of 5.2 MB
(uncompressed 14.4 MB; ``benchmarks/bench_runlog.py``, same process). zstd at level 1 would be as fast
and smaller, but the mcap writer (1.6) always compresses zstd at level 3. The mcap library, its CLI and
Foxglove read LZ4 and zstd chunks alike.

Modules: `schemas` (the JSON schemas and the schema of each topic), `encoding` (JSON of messages
without a per-number Python step), `foxglove` (Foxglove message builders), `framing` (MAVLink frames
of the raw traffic), `writer` (`RunLogWriter`, `FlightLogWriter`), `model` (`RunLog`, `FlightTrack`),
`reader` (`read_run_log` and the CRC-checked read of an intact file), `salvage` (what a damaged
file still holds), `city` (the ``/geo/city`` layer) and `members` (another Pareto member of a logged
run: its maps and mission).
"""

from missionplanner.runlog.model import FlightTrack, MavlinkFrame, RunLog, RunLogError
from missionplanner.runlog.reader import mission_plan_from_log, read_flight_log, read_messages, read_run_log
from missionplanner.runlog.schemas import SCHEMAS, TOPICS
from missionplanner.runlog.writer import (
    CHUNK_SIZE,
    FLIGHTS_DIR,
    RUNS_DIR,
    FlightLogWriter,
    RunLogWriter,
    default_flight_log_path,
    default_run_log_path,
)

__all__ = [
    "TOPICS", "SCHEMAS", "RunLogWriter", "FlightLogWriter", "RunLog", "FlightTrack", "MavlinkFrame",
    "RunLogError", "read_run_log", "read_flight_log", "read_messages", "mission_plan_from_log",
    "default_run_log_path", "default_flight_log_path", "RUNS_DIR", "FLIGHTS_DIR", "CHUNK_SIZE",
]
