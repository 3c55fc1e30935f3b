"""The Pareto explorer: a local web page to choose a path of a logged run by looking at it.

``ground-station explore RUN.mcap`` (`ground_station.cli.explore`) serves it: `session` (the run,
missions per member, exports, uploads), `scene` (the city as a 3-D mesh and lines), `security`
(token, Host and Origin checks, limits), `app` (the Starlette routes and the uvicorn server) and
``static/`` (the page). `explore_app` and `serve_explorer` are imported on first use, so that importing
the package loads neither Starlette nor the planner.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from missionplanner.lazy import lazy_api

# Public name → the module that defines it, imported on first access (PEP 562).
_API = {
    "ExploreSession": "ground_station.explore.session",
    "ExplorerServer": "ground_station.explore.app",
    "explore_app": "ground_station.explore.app",
    "serve_explorer": "ground_station.explore.app",
}

__all__ = ["ExploreSession", "ExplorerServer", "explore_app", "serve_explorer"]  # the names of _API

if TYPE_CHECKING:
    from ground_station.explore.app import ExplorerServer, explore_app, serve_explorer
    from ground_station.explore.session import ExploreSession


__getattr__, __dir__ = lazy_api(globals(), _API)
