"""Missions: the `MissionItem` type, its files (.plan, QGC WPL 110, GeoJSON) and the path → items builder."""

from missionplanner.mission.items import MissionItem, MissionPlan

__all__ = ["MissionItem", "MissionPlan"]
