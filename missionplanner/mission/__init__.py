"""Missions: the `MissionItem` type, its files (.plan, QGC WPL 110, GeoJSON) and the path → items builder.

Every public name is importable from ``missionplanner.mission`` and is imported on first use: the
builder pulls in the map code and pyproj, which reading, writing or uploading a mission file (the
ground station's commands, ``ground-station --version``) does not need (issue 16).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from missionplanner.lazy import lazy_api

if TYPE_CHECKING:
    from missionplanner.mission.builder import (
        MissionBuild,
        MissionReport,
        build_mission,
        check_rate_limits,
        px4_feasibility,
    )
    from missionplanner.mission.files import (
        export_mission,
        read_geojson_file,
        read_mission_file,
        read_plan_file,
        read_waypoints_file,
        write_geojson_file,
        write_mission_file,
        write_plan_file,
        write_waypoints_file,
    )
    from missionplanner.mission.items import MissionItem, MissionPlan
    from missionplanner.mission.profiles import PROFILES, VehicleProfile, vehicle_profile

# Public name → the module that defines it, imported on first access (PEP 562).
_MODULES = {
    "missionplanner.mission.builder": ("MissionBuild", "MissionReport", "build_mission", "check_rate_limits",
                                       "px4_feasibility"),
    "missionplanner.mission.files": ("export_mission", "read_geojson_file", "read_mission_file", "read_plan_file",
                                     "read_waypoints_file", "write_geojson_file", "write_mission_file",
                                     "write_plan_file", "write_waypoints_file"),
    "missionplanner.mission.items": ("MissionItem", "MissionPlan"),
    "missionplanner.mission.profiles": ("PROFILES", "VehicleProfile", "vehicle_profile"),
}
_API = {name: module for module, names in _MODULES.items() for name in names}

__all__ = [
    "PROFILES",
    "MissionBuild",
    "MissionItem",
    "MissionPlan",
    "MissionReport",
    "VehicleProfile",
    "build_mission",
    "check_rate_limits",
    "px4_feasibility",
    "vehicle_profile",
    "export_mission",
    "read_geojson_file",
    "read_mission_file",
    "read_plan_file",
    "read_waypoints_file",
    "write_geojson_file",
    "write_mission_file",
    "write_plan_file",
    "write_waypoints_file",
]


__getattr__, __dir__ = lazy_api(globals(), _API)
