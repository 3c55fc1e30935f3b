"""Urban many-objective 3-D path planning (Hohmann et al., IEEE OJ-ITS 2023) to MAVLink missions."""

__version__ = "0.1.0"
