"""Missions: the `MissionItem` type, its files (.plan, QGC WPL 110, GeoJSON) and the path → items builder."""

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

__all__ = [
    "MissionItem",
    "MissionPlan",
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
