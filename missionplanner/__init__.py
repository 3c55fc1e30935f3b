"""Urban many-objective 3-D path planning (Hohmann et al., IEEE OJ-ITS 2023) to MAVLink missions.

The public API: `maps_from_osm` (a city → its maps), `plan` (maps and two points → the Pareto set),
`select` (one path of it), `mission_from_path` (that path → a MAVLink mission) and `read_run_log`
(a run's MCAP log read back); `ground_station.upload` puts the mission on a vehicle.
Each is imported on first use, so that ``import missionplanner`` (and every CLI start) stays quick.

Examples
--------
On the maps of a two-building block (`missionplanner.samples.block_osm`), a small run (40
evaluations), its knee point and that path as an ArduPilot mission:

>>> import tempfile
>>> import missionplanner as mp
>>> from missionplanner.samples import block_osm
>>> from missionplanner.settings import DEFAULT
>>> tmp = tempfile.TemporaryDirectory()
>>> maps = mp.maps_from_osm(block_osm(tmp.name), cache_dir=f"{tmp.name}/cache")
>>> result = mp.plan(maps, start="60.1701,24.9402", goal="60.1719,24.9438",
...                  settings=DEFAULT.replace(population=8, evaluations=40))
>>> chosen = mp.select(result, rule="knee")
>>> build = mp.mission_from_path(result.points[chosen], maps=maps, firmware="ardupilot")
>>> build.plan.mission[0].command.name, build.plan.mission[-1].command.name
('NAV_TAKEOFF', 'NAV_LAND')
>>> tmp.cleanup()
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from missionplanner.lazy import lazy_api

__version__ = "0.1.0"

# Public name → the module that defines it, imported on first access (PEP 562): the planner alone
# pulls in scipy, pymoo and the map code, which `missionplanner --version` does not need.
_API = {
    "maps_from_osm": "missionplanner.maps",
    "mission_from_path": "missionplanner.mission.builder",
    "plan": "missionplanner.planner",
    "read_run_log": "missionplanner.runlog",
    "select": "missionplanner.selection",
}

__all__ = ["__version__", "maps_from_osm", "mission_from_path", "plan", "read_run_log", "select"]  # the names of _API

if TYPE_CHECKING:
    from missionplanner.maps import maps_from_osm
    from missionplanner.mission.builder import mission_from_path
    from missionplanner.planner import plan
    from missionplanner.runlog import read_run_log
    from missionplanner.selection import select


__getattr__, __dir__ = lazy_api(globals(), _API)
