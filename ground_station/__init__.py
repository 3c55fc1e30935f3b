"""Everything that talks MAVLink: mission protocol client, simulated vehicle, links, replay, CLI.

The vehicle-facing API: `upload`, `download` and `verify` (`ground_station.transfer`), each imported on
first use, as `missionplanner`'s, so that importing one submodule (`ground_station.replay`) does not
load the MAVLink stack.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from missionplanner.lazy import lazy_api

# Public name → the module that defines it, imported on first access (PEP 562).
_API = {
    "download": "ground_station.transfer",
    "upload": "ground_station.transfer",
    "verify": "ground_station.transfer",
}

__all__ = ["download", "upload", "verify"]  # the names of _API

if TYPE_CHECKING:
    from ground_station.transfer import download, upload, verify


__getattr__, __dir__ = lazy_api(globals(), _API)
