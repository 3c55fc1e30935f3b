"""Missions: the `MissionItem` type, its files (.plan, QGC WPL 110, GeoJSON) and the path → items builder."""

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
