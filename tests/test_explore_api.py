"""The explorer's JSON API without a browser (issue 17): every endpoint's shape on a small embedded
Helsinki run, exports byte-equal to `write_mission_file`, the security checks (token, Host, Origin,
body size, indices, export names), an upload with verify to the simulated vehicle, the real uvicorn
server on a free port and the command's first stdout line."""

from __future__ import annotations

import json
import re
import select
import socket
import subprocess
import sys
import urllib.request
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("httpx")

with warnings.catch_warnings():  # Starlette's test client asks for httpx2; httpx is what the project installs
    warnings.filterwarnings("ignore", message=".*httpx2")
    from starlette.testclient import TestClient  # noqa: E402

from ground_station import cli as gs_cli  # noqa: E402
from ground_station.explore.app import ExplorerServer, explore_app, plotly_js  # noqa: E402
from ground_station.explore.security import MAX_BODY, SessionToken  # noqa: E402
from ground_station.explore.session import ExploreSession  # noqa: E402
from missionplanner import cli as mp_cli  # noqa: E402
from missionplanner.errors import InputError  # noqa: E402
from missionplanner.mission.files import write_mission_file  # noqa: E402
from missionplanner.runlog import RunLogWriter, read_run_log  # noqa: E402
from missionplanner.runlog.members import maps_from_run_log, mission_for_member  # noqa: E402

# ~500 × 900 m of the embedded city around its default pair, a small budget: the API is tested, not the optimiser
SMALL = ["--city", "helsinki", "--bbox", "24.945,60.169,24.954,60.177", "--evaluations", "300",
         "--population", "20", "--seed", "3", "--quiet", "--json"]
TOKEN = "test-token"
BASE = "http://127.0.0.1:8050"
AUTH = {"X-Explore-Token": TOKEN}


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("explore")
    log = root / "run.mcap"
    code = mp_cli.main(["plan", *SMALL, "--cache-dir", str(root / "cache"), "--run-log", str(log),
                        "--export", str(root / "chosen.plan")])
    assert code == 0
    return log


@pytest.fixture(scope="module")
def session(run_log: Path, tmp_path_factory: pytest.TempPathFactory) -> ExploreSession:
    return ExploreSession.open(run_log, cache_dir=run_log.parent / "cache",
                               uploads_dir=tmp_path_factory.mktemp("uploads"))


@pytest.fixture(scope="module")
def client(session: ExploreSession) -> TestClient:
    return TestClient(explore_app(session, token=SessionToken(TOKEN), port=8050), base_url=BASE)


def _other(session: ExploreSession) -> int:
    """A member the run did not choose (its mission is built here, not read from the log)."""
    return next(k for k in range(len(session.F)) if k != session.selected and session.feasible[k])


def test_run_describes_the_pareto_set(client: TestClient, run_log: Path) -> None:
    doc = client.get("/api/run").json()
    run = read_run_log(run_log)
    F = np.asarray(run.pareto["F"])
    feasible = np.asarray(run.pareto["feasible"])
    assert doc["objectives"] == ["risk", "radio", "energy", "noise"]
    assert doc["units"] == ["cells·m", "m (shifted D)", "J", "cells·m"]  # the README's objective table
    assert [m["index"] for m in doc["pareto"]] == list(range(len(F)))
    np.testing.assert_array_equal([m["F"] for m in doc["pareto"]], F)
    assert sum(m["knee"] for m in doc["pareto"]) == 1
    assert doc["selected"] == run.chosen_index
    np.testing.assert_array_equal(doc["best"], F[feasible].min(axis=0))
    assert doc["weights"] == [1.0] * 4 and doc["firmware"] == "ardupilot"
    assert doc["vehicle"] is False and doc["missions"] is True and doc["missions_problem"] is None
    assert doc["name"] == "north-to-south-east"
    # start and goal are where the paths begin and end (the same point in the local frame)
    paths = run.pareto["paths"]
    np.testing.assert_allclose(doc["start"][:2], paths[0][0][:2], atol=0.5)
    np.testing.assert_allclose(doc["goal"][:2], paths[0][-1][:2], atol=0.5)


def test_paths_are_downsampled_and_keep_their_ends(client: TestClient, run_log: Path) -> None:
    doc = client.get("/api/paths").json()
    paths = read_run_log(run_log).pareto["paths"]
    assert [p["index"] for p in doc["paths"]] == list(range(len(paths)))
    for got, full in zip(doc["paths"], paths, strict=True):
        assert len(got["x"]) == len(got["y"]) == len(got["z"]) == min(200, len(full))
        for end in (0, -1):
            np.testing.assert_allclose([got["x"][end], got["y"][end], got["z"][end]], full[end], atol=0.01)
    assert doc["seeds"] and all(len(s["x"]) <= 200 and s["name"] for s in doc["seeds"])


def test_city_is_one_mesh_and_lines(client: TestClient, session: ExploreSession) -> None:
    doc = client.get("/api/city").json()
    assert set(doc) == {"extent", "buildings", "streets", "water", "parks"}
    x0, y0, x1, y1, zmax = doc["extent"]
    assert (x0, y0) == (0.0, 0.0) and (x1, y1) == pytest.approx(session.frame.size[:2])
    mesh = doc["buildings"]
    n = len(mesh["x"])
    assert len(mesh["y"]) == len(mesh["z"]) == n and len(mesh["i"]) == len(mesh["j"]) == len(mesh["k"])
    if mesh["i"]:
        assert 0 <= min(mesh["i"] + mesh["j"] + mesh["k"]) and max(mesh["i"] + mesh["j"] + mesh["k"]) < n
        assert zmax >= max(mesh["z"])
    for kind in ("streets", "water", "parks"):
        assert len(doc[kind]["x"]) == len(doc[kind]["y"])
    if getattr(session.run, "city", None):  # the log holds the city: buildings and streets are drawn
        assert mesh["i"] and doc["streets"]["x"].count(None) >= 1


def test_path_detail(client: TestClient, session: ExploreSession) -> None:
    k = _other(session)
    doc = client.get(f"/api/path/{k}").json()
    F, best = np.asarray(doc["F"]), session.best
    assert doc["index"] == k and doc["feasible"] is True
    np.testing.assert_allclose(doc["deviation_pct"], 100 * (F - best) / np.abs(best))
    assert min(doc["deviation_pct"]) >= 0
    n = len(session.paths[k])
    assert len(doc["geodetic"]) == len(doc["local"]["x"]) == len(doc["profile"]["s"]) == n
    lat, lon, alt = doc["geodetic"][0]
    assert 60.169 < lat < 60.177 and 24.945 < lon < 24.954 and alt == pytest.approx(session.paths[k][0][2], abs=0.01)
    assert doc["profile"]["s"][0] == 0 and np.all(np.diff(doc["profile"]["s"]) >= 0)
    assert doc["limits"] == {"climb_mps": 2.0, "descent_mps": 1.0, "speed_mps": 14.0}
    mission = doc["mission"]
    assert doc["mission_problem"] is None and mission["items"][0]["name"] == "NAV_TAKEOFF"
    assert mission["items"][-1]["name"] == "NAV_LAND"
    assert {"seq", "command", "name", "frame", "lat", "lon", "alt", "params"} <= set(mission["items"][0])
    assert mission["flight_time_s"] > 0 and mission["energy_wh"] > 0


@pytest.mark.parametrize("fmt", ["plan", "waypoints", "geojson", "kml"])
def test_exports_are_what_write_mission_file_writes(client: TestClient, session: ExploreSession, run_log: Path,
                                                    tmp_path: Path, fmt: str) -> None:
    run = read_run_log(run_log)
    k = _other(session)
    built = mission_for_member(run, k, maps=maps_from_run_log(run, cache_dir=run_log.parent / "cache"))
    for index, plan in ((run.chosen_index, run.mission), (k, built.plan)):
        response = client.get(f"/api/export/{index}.{fmt}")
        assert response.status_code == 200
        assert response.content == write_mission_file(plan, tmp_path / f"m{index}.{fmt}").read_bytes()
        assert response.headers["content-disposition"] == f'attachment; filename="north-to-south-east-{index}.{fmt}"'


def test_static_files_and_plotly_come_from_the_machine(client: TestClient) -> None:
    response = client.get("/static/plotly.min.js")
    assert response.status_code == 200 and response.content == plotly_js().read_bytes()
    page = client.get("/?token=x")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert page.headers["x-frame-options"] == "DENY" and page.headers["referrer-policy"] == "no-referrer"
    assert client.get("/static/explore.js").status_code == 200
    assert client.get("/static/../app.py").status_code == 404
    assert client.get("/static/%2e%2e/app.py").status_code == 404


def test_post_needs_the_token(client: TestClient) -> None:
    assert client.post("/api/upload", json={"index": 0}).status_code == 403
    assert client.post("/api/upload", json={"index": 0}, headers={"X-Explore-Token": "wrong"}).status_code == 403
    assert client.post("/api/upload?token=wrong", json={"index": 0}).status_code == 403
    # right token, no vehicle: the request got through the guard
    assert client.post(f"/api/upload?token={TOKEN}", json={"index": 0}).status_code == 409


def test_foreign_origin_and_host_are_refused(client: TestClient) -> None:
    evil = {**AUTH, "Origin": "http://evil.example"}
    assert client.post("/api/upload", json={"index": 0}, headers=evil).status_code == 403
    assert client.post("/api/upload", json={"index": 0}, headers={**AUTH, "Origin": "null"}).status_code == 403
    assert client.post("/api/upload", json={"index": 0},
                       headers={**AUTH, "Sec-Fetch-Site": "cross-site"}).status_code == 403
    ours = {**AUTH, "Origin": "http://localhost:8050"}
    assert client.post("/api/upload", json={"index": 0}, headers=ours).status_code == 409
    # DNS rebinding: the attacker's name resolves to 127.0.0.1, the Host header still says its name
    for host in ("evil.example:8050", "127.0.0.1:8051", "127.0.0.1"):
        response = client.get("/api/run", headers={"Host": host})
        assert response.status_code == 403, host
        assert "Host" in response.json()["error"]
    assert client.get("/api/run", headers={"Host": "localhost:8050"}).status_code == 200


def test_oversized_and_malformed_bodies(client: TestClient) -> None:
    big = json.dumps({"index": 0, "pad": "x" * MAX_BODY})
    assert client.post("/api/upload", content=big, headers=AUTH).status_code == 413

    def chunks():
        for _ in range(MAX_BODY // 1024 + 2):
            yield b" " * 1024
    assert client.post("/api/upload", content=chunks(), headers=AUTH).status_code == 413
    assert client.post("/api/upload", content=b"{not json", headers=AUTH).status_code == 400
    assert client.post("/api/upload", json={"index": "1"}, headers=AUTH).status_code == 400
    assert client.post("/api/upload", json={"index": True}, headers=AUTH).status_code == 400
    assert client.post("/api/upload", json=[1], headers=AUTH).status_code == 400
    assert client.post("/api/upload", json={"index": 10 ** 30}, headers=AUTH).status_code == 404
    assert client.post("/api/upload", json={"index": -1}, headers=AUTH).status_code == 404


@pytest.mark.parametrize("path, status", [
    ("/api/path/999", 404), ("/api/path/-1", 404), ("/api/path/99999999999999999999", 404),
    ("/api/path/one", 400), ("/api/path/1.5", 400), ("/api/path/1%2F2", 400),
    ("/api/export/999.plan", 404), ("/api/export/0.exe", 400), ("/api/export/0.plan.exe", 400),
    ("/api/export/x.plan", 400), ("/api/export/..%2Fx.plan", 400), ("/api/export/%2e%2e%2f0.plan", 400),
    ("/api/export/%2e%2e", 400), ("/api/export/0.PLAN", 400), ("/api/export/a/0.plan", 400),
    ("/api/nothing", 404),
])
def test_bad_indices_and_export_names(client: TestClient, path: str, status: int) -> None:
    response = client.get(path)
    assert response.status_code == status, response.text
    assert response.json()["status"] == status


def test_traversal_that_the_client_does_not_normalise(client: TestClient) -> None:
    # httpx removes dot segments from a URL it is given; the raw target still reaches no file
    with client.stream("GET", "/api/export/../x.plan") as response:
        assert response.status_code in (400, 404)


def test_upload_to_the_simulated_vehicle_verifies_and_logs(run_log: Path, session: ExploreSession,
                                                           tmp_path: Path) -> None:
    from ground_station.link import open_link
    from ground_station.vehicle import SimVehicle

    vehicle_end = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    url = f"udpout:127.0.0.1:{vehicle_end.local_address[1]}"
    up = ExploreSession.open(run_log, connect=url, cache_dir=run_log.parent / "cache", uploads_dir=tmp_path)
    client = TestClient(explore_app(up, token=SessionToken(TOKEN), port=8050), base_url=BASE)
    assert client.get("/api/run").json()["vehicle"] is True
    assert client.get("/api/upload/progress").json() == {"state": "idle", "done": 0, "total": 0, "message": ""}
    k = _other(session)
    try:
        with SimVehicle(vehicle_end, firmware="ardupilot", log=False) as vehicle:
            doc = client.post("/api/upload", json={"index": k}, headers=AUTH).json()
            stored = vehicle.stored()
    finally:
        vehicle_end.close()
    assert doc["ok"] is True and doc["verified"] is True and doc["error"] is None
    plan = up.mission(k)
    assert doc["items"] == len(plan.mission) + 1  # ArduPilot keeps home at seq 0
    assert [i.command for i in stored][1:] == [i.command for i in plan.mission]
    progress = client.get("/api/upload/progress").json()
    assert progress["state"] == "done" and progress["done"] == progress["total"] > 0
    assert "verified" in progress["message"]
    log = read_run_log(doc["log"])
    assert Path(doc["log"]).parent == tmp_path and log.status["status"] == "ok"
    assert log.mission.mission == plan.mission and log.selection["index"] == k
    assert {f.direction for f in log.mavlink} == {"tx", "rx"}
    assert log.scenario["explored_run"] == str(run_log)


def test_a_failed_upload_says_why(run_log: Path, tmp_path: Path) -> None:
    from missionplanner.settings import DEFAULT

    # nobody listens there: no heartbeat within the (short) timeout
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    up = ExploreSession.open(run_log, connect=f"udpout:127.0.0.1:{port}", cache_dir=run_log.parent / "cache",
                             uploads_dir=tmp_path, settings=DEFAULT.replace(heartbeat_timeout=0.3))
    doc = up.upload(up.selected)
    assert doc["ok"] is False and doc["verified"] is False and doc["error"]  # no heartbeat (or refused)
    assert up.progress.snapshot()["state"] == "failed"
    assert read_run_log(doc["log"]).status["status"] == "failed"


def test_no_vehicle_is_409(client: TestClient) -> None:
    response = client.post("/api/upload", json={"index": 0}, headers=AUTH)
    assert response.status_code == 409 and "--connect" in response.json()["error"]


def test_a_second_upload_while_one_runs_is_409(run_log: Path, tmp_path: Path) -> None:
    up = ExploreSession.open(run_log, connect="udpout:127.0.0.1:9", cache_dir=run_log.parent / "cache",
                             uploads_dir=tmp_path)
    client = TestClient(explore_app(up, token=SessionToken(TOKEN), port=8050), base_url=BASE)
    with up._upload_lock:  # what a running upload holds
        response = client.post("/api/upload", json={"index": 0}, headers=AUTH)
    assert response.status_code == 409 and "already running" in response.json()["error"]


def test_firmware_option_builds_every_mission_for_it(run_log: Path, tmp_path: Path) -> None:
    run = read_run_log(run_log)
    px4 = ExploreSession(run, firmware="px4", cache_dir=run_log.parent / "cache", uploads_dir=tmp_path)
    client = TestClient(explore_app(px4, token=SessionToken(TOKEN), port=8050), base_url=BASE)
    assert client.get("/api/run").json()["firmware"] == "px4"
    # the logged mission is ArduPilot's: the chosen member is built again for PX4
    built = mission_for_member(run, run.chosen_index, maps=px4.maps(), firmware="px4")
    got = client.get(f"/api/export/{run.chosen_index}.plan")
    assert got.content == write_mission_file(built.plan, tmp_path / "px4.plan").read_bytes()
    assert json.loads(got.content)["mission"]["firmwareType"] == 12  # MAV_AUTOPILOT_PX4
    with pytest.raises(InputError, match="firmware"):
        ExploreSession(run, firmware="inav")


def test_missions_when_the_maps_are_gone(run_log: Path, tmp_path: Path) -> None:
    run = read_run_log(run_log)
    run.scenario["city"] = str(tmp_path / "gone.osm")  # the city file is gone and so is the cache
    run.maps["metadata"]["source_hash"] = "0" * 64
    gone = ExploreSession(run, cache_dir=tmp_path / "empty-cache", uploads_dir=tmp_path)
    client = TestClient(explore_app(gone, token=SessionToken(TOKEN), port=8050), base_url=BASE)
    doc = client.get("/api/run").json()
    assert doc["missions"] is False and "gone" in doc["missions_problem"]
    other = _other(gone)
    detail = client.get(f"/api/path/{other}").json()
    assert detail["mission"] is None and "still work" in detail["mission_problem"]
    assert client.get(f"/api/export/{other}.plan").status_code == 409
    # the logged mission of the chosen member still exports
    chosen = client.get(f"/api/export/{gone.selected}.plan")
    assert chosen.status_code == 200
    assert chosen.content == write_mission_file(run.mission, tmp_path / "c.plan").read_bytes()


def test_the_real_server_on_a_free_port(session: ExploreSession) -> None:
    server = ExplorerServer(session, port=0)
    url = server.start()
    try:
        assert re.fullmatch(rf"http://127\.0\.0\.1:{server.port}/\?token=[\w-]{{40,}}", url)
        with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/api/run", timeout=30) as response:
            assert json.load(response)["selected"] == session.selected
        request = urllib.request.Request(f"http://127.0.0.1:{server.port}/api/upload", data=b'{"index": 0}',
                                         method="POST")
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(request, timeout=30)
        assert refused.value.code == 403
    finally:
        server.stop()
    assert server._thread is not None and not server._thread.is_alive()
    with pytest.raises(OSError):
        urllib.request.urlopen(f"http://127.0.0.1:{server.port}/api/run", timeout=5)


def test_port_in_use_and_other_command_errors(run_log: Path, tmp_path: Path, capsys) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        code = gs_cli.main(["explore", str(run_log), "--port", str(port), "--no-browser", "--quiet"])
    assert code == 10 and "in use" in capsys.readouterr().err
    (tmp_path / "notes.mcap").write_text("not an MCAP file")
    with RunLogWriter(tmp_path / "empty.mcap") as log:
        log.log_selection(method="knee", index=0)
    for argv, want, message in (
            ([str(tmp_path / "missing.mcap")], 2, "no such run log"),
            ([str(tmp_path / "run.plan")], 2, "no such run log"),
            ([str(tmp_path / "notes.mcap")], 3, "notes.mcap"),
            ([str(tmp_path / "empty.mcap")], 3, "no Pareto set"),
            ([str(run_log), "--host", "0.0.0.0"], 2, "--allow-remote"),
            ([str(run_log), "--port", "70000"], 2, "--port")):
        code = gs_cli.main(["explore", *argv, "--no-browser", "--quiet"])
        assert code == want, argv
        assert message in capsys.readouterr().err, argv
    code = gs_cli.main(["explore", str(tmp_path / "missing.mcap"), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 2 and doc["ok"] is False and doc["exit_code"] == 2


def _first_line(proc: subprocess.Popen, timeout: float = 180.0) -> str:
    """The process's first stdout line; a process that prints nothing fails the test instead of hanging it."""
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    assert ready, f"no line on stdout within {timeout} s"
    return proc.stdout.readline()


@pytest.mark.parametrize("extra", [[], ["--json"]])
def test_the_command_prints_the_url_first(run_log: Path, extra: list[str]) -> None:
    cmd = [sys.executable, "-m", "ground_station.cli", "explore", str(run_log), "--port", "0", "--no-browser",
           "--cache-dir", str(run_log.parent / "cache"), *extra]
    code = "import sys; from ground_station.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", code, *cmd[3:]], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        first = _first_line(proc).strip()
        url = json.loads(first)["url"] if extra else first
        match = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/\?token=([\w-]+)", url)
        assert match, (first, proc.stderr.read() if proc.poll() is not None else "")
        with urllib.request.urlopen(f"http://127.0.0.1:{match.group(1)}/api/run", timeout=60) as response:
            assert json.load(response)["name"] == "north-to-south-east"
    finally:
        proc.terminate()  # SIGTERM is Ctrl-C for ground-station: the server stops, exit 0
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert out == "" and "explorer stopped" in err


def test_run_explore_opens_the_explorer_on_the_run_it_wrote(run_log: Path, tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    argv = ["run", "--city", "helsinki", "--bbox", "24.945,60.169,24.954,60.177", "--evaluations", "300",
            "--population", "20", "--seed", "3", "--cache-dir", str(run_log.parent / "cache"), "--run-log", str(log),
            "--plot", str(tmp_path / "run.png"), "--dry-run", "--explore", "--no-browser", "--json"]
    code = "import sys; from ground_station.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", code, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path)
    try:
        doc = json.loads(_first_line(proc))
        assert doc["ok"] is True and doc["files"]["run_log"] == str(log)
        match = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/\?token=([\w-]+)", doc["explore_url"])
        assert match
        base = f"http://127.0.0.1:{match.group(1)}"
        with urllib.request.urlopen(f"{base}/api/run", timeout=60) as response:
            run = json.load(response)
        assert run["vehicle"] is True and run["selected"] == doc["selected"]
        # the page's upload goes to the simulated vehicle started for the explorer, and verifies
        request = urllib.request.Request(f"{base}/api/upload", data=json.dumps({"index": run["selected"]}).encode(),
                                         headers={"X-Explore-Token": match.group(2)}, method="POST")
        with urllib.request.urlopen(request, timeout=120) as response:
            result = json.load(response)
        assert result["ok"] is True and result["verified"] is True, result
        assert Path(result["log"]).is_absolute() or (tmp_path / result["log"]).is_file()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert out == ""  # --json: the one object above and nothing else


def _mesh_roof_area(mesh: dict) -> float:
    x, y, z = (np.asarray(mesh[c], dtype=float) for c in "xyz")
    f = np.stack([mesh["i"], mesh["j"], mesh["k"]], axis=1)
    roof = f[(z[f] > 0).all(axis=1)]
    (ax, bx, cx), (ay, by, cy) = x[roof].T, y[roof].T
    return float(0.5 * np.abs((bx - ax) * (cy - ay) - (cx - ax) * (by - ay)).sum())


def test_scene_roofs_cover_concave_and_holed_footprints() -> None:
    from ground_station.explore.scene import city_scene
    from missionplanner.geo import LocalFrame

    frame = LocalFrame.from_bbox(west=24.940, south=60.170, east=24.945, north=60.173)

    def ring(xy):
        lat, lon, _ = frame.to_geodetic(*zip(*xy, strict=True))
        return [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]

    def feature(kind, kind_geometry, coordinates, **props):
        return {"type": "Feature", "geometry": {"type": kind_geometry, "coordinates": coordinates},
                "properties": {"kind": kind, **props}}

    courtyard = [ring([(100, 100), (160, 100), (160, 160), (100, 160), (100, 100)]),
                 ring([(120, 120), (120, 140), (140, 140), (140, 120), (120, 120)])]           # 3600 - 400 m²
    ell = [ring([(10, 10), (50, 10), (50, 20), (20, 20), (20, 50), (10, 50), (10, 10)])]         # 700 m²
    bowtie = [ring([(200, 10), (220, 30), (220, 10), (200, 30), (200, 10)])]                      # self-crossing
    city = {"type": "FeatureCollection", "features": [
        feature("building", "Polygon", courtyard, height=20.0),
        feature("building", "MultiPolygon", [ell], height=None),                                 # default height
        feature("building", "Polygon", bowtie, height=5.0),
        feature("water", "Polygon", [ring([(0, 200), (50, 200), (50, 250), (0, 200)])]),
        feature("park", "Polygon", [ring([(60, 200), (90, 200), (90, 230), (60, 200)])]),
        feature("street", "MultiLineString", [ring([(0, 90), (300, 90)]), ring([(0, 95), (10, 95)])], **{"class": "primary"}),
        feature("tree", "Point", ring([(5, 5)])[0])]}
    scene = city_scene(city, frame=frame)
    assert _mesh_roof_area(scene.buildings) == pytest.approx(3200 + 700 + 200, abs=2)  # the bowtie: two 100 m² halves
    assert sorted(set(scene.buildings["z"])) == [0.0, 5.0, 10.0, 20.0]
    assert scene.streets["x"].count(None) == 1 and len(scene.streets["x"]) == 5
    assert scene.water["x"][0] == pytest.approx(0, abs=0.05) and len(scene.water["x"]) == 4
    assert len(scene.parks["y"]) == 4 and None not in scene.parks["y"]
    # under the courtyard's roof, in the courtyard, inside the L, on open ground
    np.testing.assert_allclose(scene.roof_below([110, 130, 15, 300], [110, 130, 40, 300]), [20, 0, 10, 0])
    assert city_scene(None, frame=frame).as_dict()["buildings"]["i"] == []


def test_scene_faces_are_wound_to_face_outwards() -> None:
    """Every face counter-clockwise seen from outside (the page culls back faces): roofs face up, walls
    away from the building, into the courtyard for a hole's, whichever way the OSM rings go."""
    import shapely

    from ground_station.explore.scene import city_scene
    from missionplanner.geo import LocalFrame

    frame = LocalFrame.from_bbox(west=24.940, south=60.170, east=24.945, north=60.173)

    def ring(xy):
        lat, lon, _ = frame.to_geodetic(*zip(*xy, strict=True))
        return [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]

    shell = [(100, 100), (160, 100), (160, 160), (100, 160), (100, 100)]  # counter-clockwise
    hole = [(120, 120), (120, 140), (140, 140), (140, 120), (120, 120)]   # clockwise
    ell = [(10, 10), (50, 10), (50, 20), (20, 20), (20, 50), (10, 50), (10, 10)]
    moved = lambda xy, dx: [(x + dx, y) for x, y in xy]  # noqa: E731
    polygons = [[ring(shell), ring(hole)],                                     # as GeoJSON orders them
                [ring(moved(shell, 100)[::-1]), ring(moved(hole, 100)[::-1])],  # both the other way
                [ring(ell)], [ring(moved(ell, 200)[::-1])]]
    city = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": p},
         "properties": {"kind": "building", "height": 12.0}} for p in polygons]}
    scene = city_scene(city, frame=frame)
    b = scene.buildings
    P = np.column_stack([b["x"], b["y"], b["z"]])
    F = np.column_stack([b["i"], b["j"], b["k"]])
    normal = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    roof = np.abs(normal[:, 2]) > 1e-6
    assert roof.sum() > 0 and (normal[roof, 2] > 0).all()
    wall = ~roof
    mid = P[F[wall]].mean(axis=1)[:, :2]
    out = normal[wall, :2] / np.linalg.norm(normal[wall, :2], axis=1, keepdims=True)
    solid = shapely.union_all(scene.footprints)
    assert not shapely.contains_xy(solid, *(mid + 0.5 * out).T).any()  # in front of every wall: open air
    assert shapely.contains_xy(solid, *(mid - 0.5 * out).T).all()      # behind it: the building
    assert wall.sum() == 2 * (8 + 8 + 6 + 6)


def test_the_browser_opens_only_where_there_is_a_display(monkeypatch, capsys) -> None:
    from ground_station.cli import explore

    opened: list[str] = []
    monkeypatch.setattr(explore.webbrowser, "open", lambda url: opened.append(url) or True)
    monkeypatch.setattr(explore.sys, "platform", "linux")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("DISPLAY", ":0")
    explore._open_browser("http://127.0.0.1:1/?token=t", quiet=False)
    assert opened == ["http://127.0.0.1:1/?token=t"]
    monkeypatch.delenv("DISPLAY")
    explore._open_browser("http://127.0.0.1:2/?token=t", quiet=False)  # a text browser would take the terminal
    assert len(opened) == 1 and "no display" in capsys.readouterr().err
