"""Everything that talks MAVLink: mission protocol client, simulated vehicle, links, replay, CLI.

The vehicle-facing API: `upload`, `download` and `verify` (`ground_station.transfer`).
"""

from ground_station.transfer import download, upload, verify

__all__ = ["download", "upload", "verify"]
