"""Objectives and constraints: one module each, registered in one table (see `registry`)."""

OBJECTIVES = ("risk", "radio", "energy", "noise")
CONSTRAINTS = ("min_height", "height_map", "obstacle_map")
