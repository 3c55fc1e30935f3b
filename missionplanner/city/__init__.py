"""The city: OpenStreetMap data read into a `CityModel` (split into modules in the next step)."""

from missionplanner.city.classify import *  # noqa: F403
from missionplanner.city.classify import _Collector, _load_online  # noqa: F401
