"""The explorer's web application and its server: a small Starlette app over an `ExploreSession`.

Routes (JSON unless a file; the API is documented in the README's *Pareto explorer* section):

====================================  ==========================================================
``GET /``                             the page (``static/index.html``)
``GET /static/plotly.min.js``         plotly.js from the installed plotly wheel (nothing from a CDN)
``GET /static/<file>``                the page's own files
``GET /api/run``                      objectives, units, Pareto set, knee, choice, best values
``GET /api/paths``                    every member's path (≤ 200 points) and the seeds
``GET /api/city``                     the building mesh and street, water, park lines
``GET /api/path/K``                   one member: values, deviation, path, profile, mission
``GET /api/export/K.FMT``             the mission file (plan, waypoints, geojson, kml)
``POST /api/upload``                  ``{"index": K}``: upload with verify, the result
``GET /api/upload/progress``          the running upload's progress
====================================  ==========================================================

Every request passes `ground_station.explore.security.Guard` (Host, token, Origin, body size).
`ExplorerServer` runs the app under uvicorn on a thread, so that a command can block on it until
Ctrl-C and a test can start and stop it, each waiting on the server's own start-up, not on a sleep.
"""

from __future__ import annotations

import asyncio
import json
import socket
import threading
from importlib.resources import files
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from ground_station.explore.security import (
    BadRequest,
    BodyTooLarge,
    Guard,
    NotFound,
    SessionToken,
    parse_export_name,
    parse_index,
)
from ground_station.explore.session import ExploreSession, NoVehicle, UploadBusy
from missionplanner.errors import InputError, MissionPlannerError

__all__ = ["STATIC", "ExplorerServer", "ServerError", "explore_app", "plotly_js", "serve_explorer"]

#: The page's own files (index.html, explore.js, explore.css).
STATIC = Path(__file__).with_name("static")
_MEDIA = {"plan": "application/json", "waypoints": "text/plain; charset=utf-8",
          "geojson": "application/geo+json", "kml": "application/vnd.google-earth.kml+xml"}


class ServerError(MissionPlannerError):
    """The explorer's server cannot listen where it was asked to (port in use, address not ours)."""

    exit_code = 10  # as a link that cannot be opened


def plotly_js() -> Path:
    """plotly.min.js as the installed plotly wheel ships it.

    Examples
    --------
    >>> plotly_js().name, plotly_js().stat().st_size > 1_000_000
    ('plotly.min.js', True)
    """
    return Path(str(files("plotly") / "package_data" / "plotly.min.js"))


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message, "status": status}, status_code=status,
                        headers={"cache-control": "no-store"})


def _json(doc: Any) -> Response:
    return JSONResponse(doc, headers={"cache-control": "no-store"})


def explore_app(session: ExploreSession, *, token: SessionToken, host: str = "127.0.0.1",
                port: int = 0) -> Guard:
    """The explorer's ASGI application for one session, wrapped in its `Guard`.

    Parameters
    ----------
    session
        The run being explored.
    token
        The session's token (`SessionToken.new`).
    host, port
        The address it will be served at; the guard accepts requests for it only (``port`` may be set
        on the returned guard once the server has bound port 0).

    Examples
    --------
    Served in-process with Starlette's test client (the run is the sample block's, see
    `ExploreSession`):

    >>> import pathlib, tempfile
    >>> from starlette.testclient import TestClient
    >>> from missionplanner.samples import block_maps
    >>> from missionplanner.runlog import RunLogWriter, read_run_log
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> maps = block_maps(tmp)
    >>> with RunLogWriter(tmp / "run.mcap", frame=maps.frame) as log:
    ...     log.log_maps(maps)
    ...     log.log_pareto(control_points=[[[0.0, 0, 0]]] * 2, paths=[[[10.0, 10, 0], [200, 200, 0]]] * 2,
    ...                    F=[[1, 2, 3, 4], [2, 1, 3, 4]], G=[[0, 0, 0]] * 2, feasible=[True, True])
    >>> session = ExploreSession(read_run_log(tmp / "run.mcap"), maps=maps)
    >>> client = TestClient(explore_app(session, token=SessionToken("s3cret"), port=8050),
    ...                     base_url="http://127.0.0.1:8050")
    >>> [m["F"][0] for m in client.get("/api/run").json()["pareto"]]
    [1.0, 2.0]
    >>> client.post("/api/upload", json={"index": 0}).status_code   # no token
    403
    >>> client.post("/api/upload", json={"index": 0}, headers={"X-Explore-Token": "s3cret"}).json()["error"]
    'no vehicle to upload to: start the explorer with --connect URL'
    >>> client.get("/api/export/..%2F0.plan").status_code, client.get("/api/path/7").status_code
    (400, 404)
    """
    size = len(session.F)

    def index(request: Request) -> Response:
        page = STATIC / "index.html"
        if not page.is_file():
            return _error(404, "the explorer page is not installed (ground_station/explore/static/index.html)")
        return FileResponse(page, headers={"cache-control": "no-store"})

    def plotly(request: Request) -> Response:
        return FileResponse(plotly_js(), media_type="text/javascript")

    def run(request: Request) -> Response:
        return _json(session.run_doc())

    def paths(request: Request) -> Response:
        return Response(session.encoded("paths"), media_type="application/json", headers={"cache-control": "no-store"})

    def city(request: Request) -> Response:
        return Response(session.encoded("city"), media_type="application/json", headers={"cache-control": "no-store"})

    def path(request: Request) -> Response:
        return _json(session.path_doc(parse_index(request.path_params["k"], size)))

    def export(request: Request) -> Response:
        k, fmt = parse_export_name(request.path_params["name"], size)
        try:
            body = session.export(k, fmt)
        except MissionPlannerError as exc:
            return _error(409, f"the mission of path {k} is not available: {exc}")
        return Response(body, media_type=_MEDIA[fmt],
                        headers={"content-disposition": f'attachment; filename="{session.export_name(k, fmt)}"',
                                 "cache-control": "no-store"})

    async def upload(request: Request) -> Response:
        try:
            body = await request.body()
        except BodyTooLarge as exc:
            return _error(413, str(exc))
        try:
            doc = json.loads(body or b"null")
        except (UnicodeDecodeError, ValueError):
            return _error(400, "the body must be JSON: {\"index\": K}")
        k = doc.get("index") if isinstance(doc, dict) else None
        if isinstance(k, bool) or not isinstance(k, int):
            return _error(400, "the body must be {\"index\": K} with K an integer")
        if not 0 <= k < size:
            return _error(404, f"Pareto member {k} does not exist: the run has {size} (0..{size - 1})")
        try:
            result = await asyncio.to_thread(session.upload, k)
        except (NoVehicle, UploadBusy) as exc:
            return _error(409, str(exc))
        return _json(result)

    def progress(request: Request) -> Response:
        return _json(session.progress.snapshot())

    async def refused(request: Request, exc: Exception) -> Response:
        status = 404 if isinstance(exc, NotFound) else 400
        return _error(status, str(exc))

    async def not_found(request: Request, exc: Exception) -> Response:
        return _error(404, f"no such resource: {request.url.path}")

    routes = [
        Route("/", index),
        Route("/static/plotly.min.js", plotly),
        Mount("/static", app=StaticFiles(directory=STATIC, check_dir=False), name="static"),
        Route("/api/run", run),
        Route("/api/paths", paths),
        Route("/api/city", city),
        Route("/api/path/{k:path}", path),
        Route("/api/export/{name:path}", export),
        Route("/api/upload", upload, methods=["POST"]),
        Route("/api/upload/progress", progress),
    ]
    app = Starlette(routes=routes, exception_handlers={BadRequest: refused, InputError: refused, 404: not_found})
    return Guard(app=app, token=token, host=host, port=port)


class ExplorerServer:
    """The explorer served by uvicorn on a thread of its own.

    Parameters
    ----------
    session
        The run being explored.
    host, port
        Where to listen; port 0 = a free port the OS picks (see `port` after `start`).
    token
        The session's token; default a new one.

    Raises
    ------
    ServerError
        The port is in use or the address cannot be bound (from `start`).

    Examples
    --------
    >>> import pathlib, tempfile, urllib.request, json
    >>> from missionplanner.samples import block_maps
    >>> from missionplanner.runlog import RunLogWriter, read_run_log
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> maps = block_maps(tmp)
    >>> with RunLogWriter(tmp / "run.mcap", frame=maps.frame) as log:
    ...     log.log_maps(maps)
    ...     log.log_pareto(control_points=[[[0.0, 0, 0]]], paths=[[[10.0, 10, 0], [200, 200, 0]]],
    ...                    F=[[1, 2, 3, 4]], G=[[0, 0, 0]], feasible=[True])
    >>> server = ExplorerServer(ExploreSession(read_run_log(tmp / "run.mcap"), maps=maps), port=0)
    >>> url = server.start()
    >>> url.startswith("http://127.0.0.1:") and "/?token=" in url
    True
    >>> with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/api/run") as response:
    ...     json.load(response)["selected"]
    0
    >>> server.stop()
    """

    def __init__(self, session: ExploreSession, *, host: str = "127.0.0.1", port: int = 0,
                 token: SessionToken | None = None) -> None:
        self.session = session
        self.host = host
        self.port = int(port)
        self.token = token or SessionToken.new()
        self.app = explore_app(session, token=self.token, host=host, port=self.port)
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._warm_thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        """The page's address with the token, as the command prints it."""
        host = self.host if self.host not in ("0.0.0.0", "::") else socket.gethostname()
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}/?token={self.token.value}"

    def _bind(self) -> socket.socket:
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            what = "is in use (another explorer? try --port 0 for any free port)" if self.port else "cannot be bound"
            raise ServerError(f"{self.host}:{self.port} {what}: {exc.strerror or exc}") from None
        sock.listen(128)
        return sock

    def start(self) -> str:
        """Bind, start serving on a thread, wait until uvicorn has started; returns `url`."""
        import uvicorn

        sock = self._bind()
        self.port = int(sock.getsockname()[1])
        self.app.port = self.port
        started = threading.Event()

        class _Server(uvicorn.Server):
            async def startup(self, sockets: list[socket.socket] | None = None) -> None:
                try:
                    await super().startup(sockets=sockets)
                finally:
                    started.set()  # also when start-up failed: `started` below tells which

        config = uvicorn.Config(self.app, log_level="warning", access_log=False, log_config=None,
                                lifespan="off", timeout_graceful_shutdown=2)
        self._server = _Server(config)
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [sock]},
                                        name="explore-server", daemon=True)
        self._thread.start()
        started.wait(timeout=30.0)
        if not self._server.started:
            self.stop()
            sock.close()
            raise ServerError(f"the explorer's server did not start on {self.host}:{self.port}")
        # The city and path documents (0.5 s of CPU on SF) and the maps (/api/run waits for them) are
        # built while the browser starts, not when the page first asks for them.
        self._warm_thread = threading.Thread(target=self._warm, name="explore-warm", daemon=True)
        self._warm_thread.start()
        return self.url

    def _warm(self) -> None:
        self.session.maps()  # starts the maps' rebuild and waits for it (stop() waits for this thread)
        try:
            self.session.encoded("city")
            self.session.encoded("paths")
        except Exception:  # noqa: BLE001 - the request for it reports it
            pass

    def wait(self) -> None:
        """Block until the server stops (Ctrl-C in the main thread raises KeyboardInterrupt here)."""
        if self._thread is not None:
            while self._thread.is_alive():
                self._thread.join(timeout=0.5)

    def stop(self) -> None:
        """Ask uvicorn to stop, and wait for its thread."""
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        # a process that exits while the warm-up is inside native code aborts ("terminate called
        # without an active exception", exit -6 under load): let the warm-up finish first
        if self._warm_thread is not None:
            self._warm_thread.join(timeout=60.0)


def serve_explorer(run_log: str | Path, *, connect: str | None = None, firmware: str | None = None,
                   host: str = "127.0.0.1", port: int = 8050, allow_remote: bool = False,
                   cache_dir: str | Path | None = None, baud: int = 57600,
                   signing: bytes | None = None) -> ExplorerServer:
    """Open a run log and serve its explorer; returns the started server (`ExplorerServer.url`,
    `ExplorerServer.wait`, `ExplorerServer.stop`). ``ground-station explore`` is this call.

    Parameters
    ----------
    run_log
        A run log written by ``missionplanner plan``, ``ground-station run`` or the batch runner.
    connect
        The vehicle's connection string, for uploads; None = no uploads.
    firmware
        Mission dialect of the missions built for other members; default the run's.
    host, port
        Where to listen; port 0 = any free port. A non-loopback ``host`` needs ``allow_remote``.
    cache_dir
        A map cache folder to look in first for the run's maps.
    baud, signing
        Serial baud rate and MAVLink 2 signing key of the vehicle link.

    Raises
    ------
    InputError
        No such file, not an ``.mcap``, a non-loopback host without ``allow_remote``.
    DataError
        Not a run log, or one without a Pareto set.
    ServerError
        The port is in use.

    Examples
    --------
    >>> serve_explorer("no-such-run.mcap")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: no-such-run.mcap: no such run log
    >>> serve_explorer("run.mcap", host="0.0.0.0")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: --host 0.0.0.0 is not a loopback address: ...
    """
    from ground_station.explore.security import check_bind

    check_bind(host, allow_remote=allow_remote)
    session = ExploreSession.open(run_log, connect=connect, firmware=firmware, cache_dir=cache_dir, baud=baud,
                                  signing=signing)
    session.load_maps_in_background()
    server = ExplorerServer(session, host=host, port=port)
    server.start()
    return server
