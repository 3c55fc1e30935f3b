"""The Pareto explorer's page in a real browser (issue 17): headless Chromium (tests/browser.py) on the
real server (`ground_station.explore.ExplorerServer`) over a small real planning run of the embedded
Helsinki city, with a simulated ArduPilot vehicle on UDP loopback for the uploads.

The page is loaded once per module (loading plotly.js and compiling its WebGL shaders in software
takes seconds) and each test works on that page, waiting on the page's own data-* markers, never on a
fixed sleep. Brushing is a real mouse drag on a parallel-coordinates axis (Selenium ActionChains).
Without Debian's chromium and chromium-driver every test here skips with a reason naming them.
"""

from __future__ import annotations

import json
import os
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from browser import Browser, browser  # noqa: F401  (the fixture)

pytest.importorskip("starlette")
pytest.importorskip("selenium")

from ground_station import cli as gs_cli  # noqa: E402
from ground_station.explore.app import ExplorerServer  # noqa: E402
from ground_station.explore.session import ExploreSession  # noqa: E402
from ground_station.link import open_link  # noqa: E402
from ground_station.vehicle import SimVehicle  # noqa: E402
from missionplanner import cli as mp_cli  # noqa: E402
from missionplanner.runlog import read_run_log  # noqa: E402
from missionplanner.selection import select  # noqa: E402
from missionplanner.settings import DEFAULT  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore::DeprecationWarning")]

REPO = Path(__file__).resolve().parents[1]
# ~500 × 900 m of the embedded city around its default pair and a small budget: the page is tested here
SMALL = ["--city", "helsinki", "--bbox", "24.945,60.169,24.954,60.177", "--evaluations", "300",
         "--population", "20", "--seed", "3", "--quiet", "--json"]
FAST = DEFAULT.replace(item_timeout=0.05, transfer_timeout=0.5, heartbeat_timeout=3.0)
TIMING = ["--item-timeout", "0.05", "--transfer-timeout", "0.5", "--heartbeat-timeout", "3", "--no-progress"]


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("explore-run")
    log = root / "run.mcap"
    assert mp_cli.main(["plan", *SMALL, "--cache-dir", str(root / "cache"), "--run-log", str(log)]) == 0
    return log


@pytest.fixture(scope="module")
def vehicle() -> Iterator[Any]:
    link = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
    veh = SimVehicle(link, firmware="ardupilot", settings=FAST, home=(60.17, 24.95, 10.0), log=False).start()
    veh.url = f"udpout:127.0.0.1:{link.local_address[1]}"
    yield veh
    veh.stop()
    link.close()


def _serve(run_log: Path, uploads: Path, connect: str | None) -> ExplorerServer:
    session = ExploreSession.open(run_log, connect=connect, cache_dir=run_log.parent / "cache",
                                  uploads_dir=uploads, settings=FAST if connect else None)
    session.load_maps_in_background()
    server = ExplorerServer(session, port=0)
    server.start()
    return server


@pytest.fixture(scope="module")
def server(run_log: Path, vehicle: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ExplorerServer]:
    srv = _serve(run_log, tmp_path_factory.mktemp("uploads"), vehicle.url)
    yield srv
    srv.stop()


def _load(b: Browser, url: str) -> None:
    b.driver.get(url)
    b.wait_data("ready", lambda v: v == "1", timeout=60)
    b.wait_data("selected", timeout=60)


@pytest.fixture(scope="module")
def page(browser: Browser, server: ExplorerServer) -> Browser:  # noqa: F811
    """The explorer's page, loaded and with its first path selected; the console errors of the load are
    kept as ``load_errors``."""
    browser.console()  # only this load's messages count
    _load(browser, server.url)
    browser.load_errors = browser.console_errors()  # type: ignore[attr-defined]
    return browser


@pytest.fixture(autouse=True)
def no_console_errors(request: pytest.FixtureRequest) -> Iterator[None]:
    """Every test that uses the page ends with a clean console (tests that cause errors drain it)."""
    yield
    if "page" in request.fixturenames:
        errors = request.getfixturevalue("page").console_errors()
        assert errors == [], errors


def _api(server: ExplorerServer, path: str) -> Any:
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}{path}", timeout=30) as response:
        body = response.read()
    return json.loads(body) if path.startswith("/api/") and "/export/" not in path else body


def _count(b: Browser, selector: str) -> int:
    return int(b.js(f"return document.querySelectorAll({json.dumps(selector)}).length"))


def test_the_page_loads_with_no_console_errors(page: Browser) -> None:
    assert page.load_errors == []  # type: ignore[attr-defined]
    assert page.js("return performance.getEntriesByName('explore-ready').length") == 1
    # both plots drew into WebGL canvases
    assert _count(page, "#view3d canvas") >= 1 and _count(page, "#parcoords canvas") >= 1


def test_one_entry_per_pareto_member(page: Browser, server: ExplorerServer, run_log: Path) -> None:
    members = len(read_run_log(run_log).pareto["F"])
    assert _count(page, "#pareto-table tbody tr[data-index]") == members
    indices = page.js("return [...document.querySelectorAll('#pareto-table tbody tr')].map(r => +r.dataset.index)")
    assert sorted(indices) == list(range(members))
    assert page.js("return document.body.dataset.shown") == str(members)
    assert page.js("return document.querySelector('#shown-count').textContent") == f"{members} of {members} paths shown"
    # the 3-D view draws every member's path
    assert sorted(page.js("return document.querySelector('#view3d').view.shownPaths()")) == list(range(members))
    # the weight sliders, one per objective, and the export links
    assert page.js("return [...document.querySelectorAll('#weights input[type=range]')].map(s => s.dataset.objective)") \
        == ["risk", "radio", "energy", "noise"]
    assert page.js("return [...document.querySelectorAll('#exports a')].map(a => a.dataset.format)") \
        == ["plan", "waypoints", "geojson", "kml"]


def _brushes(b: Browser) -> int:
    return int(b.js("return performance.getEntriesByName('brush').length"))


def test_brushing_an_axis_filters_the_3d_view(page: Browser, server: ExplorerServer) -> None:
    run = _api(server, "/api/run")
    F = np.array([m["F"] for m in run["pareto"]])
    before = _brushes(page)
    page.brush_axis(0, top=0.15, bottom=0.6)  # the member highest on the axis is left out
    page.wait(lambda d: _brushes(page) > before, what="the brush measure")
    shown = int(page.js("return document.body.dataset.shown"))
    ranges = page.js("return document.querySelector('#parcoords').pc.ranges()[0]")
    assert len(ranges) == 1
    inside = [k for k in range(len(F)) if any(lo <= F[k, 0] <= hi for lo, hi in ranges)]
    assert shown == len(inside) < len(F)
    # the 3-D view draws exactly those members, and the table shows their rows
    assert sorted(page.js("return document.querySelector('#view3d').view.shownPaths()")) == inside
    visible = page.js("return [...document.querySelectorAll('#pareto-table tbody tr')].filter(r => !r.hidden)"
                      ".map(r => +r.dataset.index)")
    assert sorted(visible) == inside
    assert page.js("return document.querySelector('#shown-count').textContent") == f"{shown} of {len(F)} paths shown"
    assert page.js("return performance.getEntriesByName('brush').slice(-1)[0].duration") > 0
    # clearing the filters brings every member back
    page.driver.find_element("css selector", "#clear-brush").click()
    page.wait_data("shown", lambda v: v == str(len(F)))


def test_a_frame_from_the_cached_city_is_the_frame_drawn_in_full(page: Browser) -> None:
    """Without a camera move the 3-D view copies the city's image and depth from its cache and draws
    only the paths over it: the pixels must be those of drawing everything."""
    view = "document.querySelector('#view3d').view"
    page.wait(lambda d: page.js(f"const v = {view}; return v.cache === false || (v.cache && v.cache.key === v.staticKey())"),
              what="the city's cache")
    if page.js(f"return {view}.cache === false"):
        pytest.skip("this browser's WebGL lacks WEBGL_depth_texture or EXT_frag_depth: no cache")
    canvas = page.driver.find_element("css selector", "#view3d canvas")
    page.js_async(f"const done = arguments[0]; const v = {view}; v.render(); v.frame().then(() => done(1))")
    cached = canvas.screenshot_as_png
    # a stale key: this frame draws the city in full (and the cache is not rebuilt meanwhile)
    page.js_async(f"""const done = arguments[0]; const v = {view}; v.cache.key = 'stale';
        v.render(); v.frame().then(() => {{ clearTimeout(v.cacheTimer); done(1); }});""")
    full = canvas.screenshot_as_png
    assert cached == full
    page.js(f"{view}.buildCache()")


# For each candidate path, a screen point (CSS px in the 3-D canvas) on one of its points where the
# page's own pick pass finds that path (not hidden there by a building or another path), or null.
_PICKABLE = """
const view = document.querySelector('#view3d').view;
const [paths, wanted, most] = arguments;
const out = {};
for (const k of wanted) {
  const p = paths[k];
  out[k] = null;
  // each pick shades one pixel but still runs every vertex through software WebGL (~10-40 ms): a
  // filtered-out path is tried at up to `most` points spread along it, not at every point
  const step = Math.max(1, Math.floor((p.x.length - 2) / most));
  for (let n = 1; n + 1 < p.x.length && out[k] === null; n += step) {
    const s = view.project([p.x[n], p.y[n], p.z[n]]);
    if (!s || s[0] < 5 || s[1] < 5 || s[0] > view.cssWidth - 60 || s[1] > view.cssHeight - 5) continue;
    if (view.pick(s[0], s[1]) === k) out[k] = s;
  }
}
return out;
"""


def test_hover_and_click_on_the_3d_view_after_a_brush(page: Browser, server: ExplorerServer) -> None:
    """Real mouse events on the WebGL canvas: the page picks what is under the pointer with its own id
    pass (view.pick), and the screen point is chosen with that same function, so the test does not
    depend on where SwiftShader happens to put a pixel."""
    from selenium.webdriver.common.action_chains import ActionChains

    paths = {p["index"]: p for p in _api(server, "/api/paths")["paths"]}
    before = _brushes(page)
    page.brush_axis(1, top=0.3, bottom=0.9)
    page.wait(lambda d: _brushes(page) > before, what="the brush measure")
    shown = set(page.js("return document.querySelector('#view3d').view.shownPaths()"))
    selected = int(page.js("return +document.body.dataset.selected"))
    hidden = sorted(set(paths) - shown - {selected})
    assert shown and hidden
    # a filtered-out path is never picked, at any of its points that are on screen
    for k in hidden:  # one script per path: each stays well inside the driver's script timeout
        point = page.js(_PICKABLE, {str(k): paths[k]}, [k], 12)[str(k)]
        assert point is None, f"path {k} is filtered out but picked at {point}"
    # the first shown path with an on-screen point that picks it (one script per path, as above)
    k, (x, y) = next((k, p) for k in sorted(shown - {selected})
                     if (p := page.js(_PICKABLE, {str(k): paths[k]}, [k], 40)[str(k)]) is not None)
    canvas = page.driver.find_element("css selector", "#view3d canvas")
    page.js("arguments[0].scrollIntoView({block: 'center'})", canvas)
    size = canvas.size
    # Selenium 4 offsets are from the element's centre
    ActionChains(page.driver).move_to_element_with_offset(
        canvas, int(x - size["width"] / 2), int(y - size["height"] / 2)).perform()
    label = page.wait(lambda d: page.js("const l = document.querySelector('#view3d .hover-label');"
                                        "return l && !l.hidden && l.textContent"), what="the hover label")
    assert label.startswith(f"path {k}") and "risk" in label and "noise" in label
    ActionChains(page.driver).click().perform()
    page.wait_data("selected", lambda v: v == str(k))
    assert page.js("return document.querySelector('#detail-title').textContent") == f"Path {k}"
    page.driver.find_element("css selector", "#clear-brush").click()
    page.wait_data("shown", lambda v: v == str(len(paths)))


def test_colour_by_and_seeds_redraw_the_3d_view(page: Browser, server: ExplorerServer) -> None:
    frames = int(page.js("return document.querySelector('#view3d').view.frames"))
    colours = page.js("return document.querySelector('#parcoords').pc.colours.slice()")
    page.js("const s = document.querySelector('#color-by'); s.value = '2'; s.dispatchEvent(new Event('change'))")
    page.wait(lambda d: page.js("return document.querySelector('#colorbar .colorbar-title').textContent") == "energy [J]",
              what="the colour bar's title")
    energy = [m["F"][2] for m in _api(server, "/api/run")["pareto"]]
    top = float(page.js("return document.querySelector('#colorbar .colorbar-max').textContent").replace(",", ""))
    assert top == pytest.approx(max(energy), rel=1e-3)  # shown to 4 significant digits
    assert page.js("return document.querySelector('#parcoords').pc.colours") != colours
    seeds = page.js("return document.querySelector('#view3d').view.seeds !== null")
    assert page.js("return document.querySelector('#show-seeds').disabled") is (not seeds)
    if seeds:
        page.driver.find_element("css selector", "#show-seeds").click()
        page.wait(lambda d: page.js("return document.querySelector('#view3d').view.showSeeds"), what="the seeds")
        page.driver.find_element("css selector", "#show-seeds").click()
    page.wait(lambda d: int(page.js("return document.querySelector('#view3d').view.frames")) > frames,
              what="a new frame of the 3-D view")
    page.js("const s = document.querySelector('#color-by'); s.value = '0'; s.dispatchEvent(new Event('change'))")


def test_when_the_maps_are_gone_the_page_says_what_still_works(page: Browser, run_log: Path, tmp_path: Path) -> None:
    run = read_run_log(run_log)
    run.scenario["city"] = str(tmp_path / "gone.osm")  # the city file is gone and so is the map cache
    run.maps["metadata"]["source_hash"] = "0" * 64
    gone = ExploreSession(run, cache_dir=tmp_path / "empty-cache", uploads_dir=tmp_path)
    srv = ExplorerServer(gone, port=0)
    srv.start()
    module_tab = page.driver.current_window_handle
    page.driver.switch_to.new_window("tab")
    try:
        _load(page, srv.url)
        banner = page.js("return document.querySelector('#msg-missions').textContent")
        problem = gone.maps_problem
        assert problem and banner == f"Missions cannot be built for other paths: {problem}."
        assert page.js("return document.querySelector('#msg-missions').classList.contains('warning')")
        # the rest of the page works: the table, and a member's detail, which says why it has no mission
        other = next(k for k in range(len(gone.F)) if k != gone.selected)
        _select_row(page, other)
        summary = page.js("return document.querySelector('#mission-summary').textContent")
        assert summary.startswith("No mission for this path: ") and "still work" in summary
        assert page.js("return document.querySelector('#exports a[data-format=plan]').hasAttribute('href')") is False
        assert page.js("return document.querySelector('#upload').disabled") is True
    finally:
        page.driver.close()
        page.driver.switch_to.window(module_tab)
        srv.stop()


def _select_row(b: Browser, k: int) -> None:
    row = b.driver.find_element("css selector", f"#pareto-table tbody tr[data-index='{k}']")
    b.js("arguments[0].scrollIntoView({block: 'center'})", row)  # clear of the table's sticky header
    row.click()
    b.wait_data("selected", lambda v: v == str(k))


def test_clicking_a_row_selects_it_and_shows_its_mission(page: Browser, server: ExplorerServer) -> None:
    run = _api(server, "/api/run")
    k = next(m["index"] for m in run["pareto"] if m["index"] != run["selected"] and m["feasible"])
    _select_row(page, k)
    detail = _api(server, f"/api/path/{k}")
    assert detail["mission"] is not None, detail["mission_problem"]
    assert page.js("return document.querySelector('#detail-title').textContent") == f"Path {k}"
    assert page.js("return document.querySelector('#pareto-table tr.selected').dataset.index") == str(k)
    rows = page.js("return [...document.querySelectorAll('#mission-table tbody tr')].map(r => r.cells[1].textContent)")
    assert rows == [item["name"] for item in detail["mission"]["items"]]
    assert rows[0] == "NAV_TAKEOFF" and "NAV_LAND" in rows[-1]
    summary = page.js("return document.querySelector('#mission-summary').textContent")
    assert summary.startswith(f"{len(rows)} items · flight time ")
    assert page.js("return document.querySelectorAll('#objective-table tbody tr').length") == 4
    assert page.js("return document.querySelector('#profile').data.length") >= 2  # the profile is drawn
    href = page.js("return document.querySelector('#exports a[data-format=plan]').getAttribute('href')")
    assert href.startswith(f"/api/export/{k}.plan?token=")


def test_weight_sliders_choose_as_the_selection_rule_does(page: Browser, server: ExplorerServer) -> None:
    run = _api(server, "/api/run")
    F = np.array([m["F"] for m in run["pareto"]])
    feasible = np.array([m["feasible"] for m in run["pareto"]])
    for weights in ([1, 0, 0, 0], [0, 0, 0, 1], [0.3, 0.7, 0.2, 0.5]):
        expected = select(F, f"weights:{','.join(map(str, weights))}", feasible=feasible)
        page.js("""const values = arguments[0];
            document.querySelectorAll('#weights input').forEach((s, j) => {
                s.value = String(values[j]); s.dispatchEvent(new Event('input', {bubbles: true})); });""", weights)
        page.wait_data("selected", lambda v, e=expected: v == str(e))
        assert f"→ path {expected}" in page.js("return document.querySelector('#weights-rule').textContent")


def test_the_exported_plan_uploads_with_ground_station_upload(page: Browser, server: ExplorerServer, vehicle: Any,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    k = int(page.js("return +document.body.dataset.selected"))
    page.driver.find_element("css selector", "#exports a[data-format=plan]").click()
    saved = page.wait(lambda d: [p for p in page.downloads.glob("*.plan")], what="the downloaded .plan")[0]
    page.wait(lambda d: saved.stat().st_size > 0 and not list(page.downloads.glob("*.crdownload")),
              what="the download to finish")
    assert saved.read_bytes() == _api(server, f"/api/export/{k}.plan")
    capsys.readouterr()
    code = gs_cli.main(["upload", str(saved), "--connect", vehicle.url, "--verify", *TIMING, "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and out["verified"] is True


def test_an_upload_from_the_page_verifies(page: Browser, server: ExplorerServer, vehicle: Any) -> None:
    run = _api(server, "/api/run")
    k = next(m["index"] for m in run["pareto"] if m["feasible"])
    _select_row(page, k)
    page.wait(lambda d: page.js("return !document.querySelector('#upload').disabled"), what="the upload button")
    page.driver.find_element("css selector", "#upload").click()
    outcome = page.wait_data("upload", lambda v: v != "running", timeout=60)
    status = page.js("return document.querySelector('#upload-status').textContent")
    assert outcome == "verified", status
    assert status.startswith(f"Path {k}: ") and "uploaded and verified" in status
    log = Path(status.split("Log: ", 1)[1])
    assert log.is_file() and log.suffix == ".mcap"
    items = [i for i in vehicle.stored(0)]
    assert len(items) >= len(_api(server, f"/api/path/{k}")["mission"]["items"])


def test_a_post_without_the_token_gets_403(page: Browser) -> None:
    statuses = page.js_async("""const done = arguments[arguments.length - 1];
        const post = (headers) => fetch('/api/upload', {method: 'POST', body: JSON.stringify({index: 0}),
            headers: {'Content-Type': 'application/json', ...headers}}).then(r => r.status);
        Promise.all([post({}), post({'X-Explore-Token': 'not-the-token'})]).then(done, e => done(String(e)));""")
    assert statuses == [403, 403]
    errors = page.console_errors()  # the browser logs each refused request
    assert len(errors) == 2 and all("403" in e for e in errors), errors


def test_without_a_vehicle_the_page_says_so(page: Browser, run_log: Path, tmp_path: Path) -> None:
    srv = _serve(run_log, tmp_path, None)
    module_tab = page.driver.current_window_handle
    page.driver.switch_to.new_window("tab")  # the module's page stays as it is in its own tab
    try:
        _load(page, srv.url)
        message = page.js("return document.querySelector('#msg-vehicle').textContent")
        assert message.startswith("No vehicle connected") and "--connect" in message
        assert page.js("return document.querySelector('#upload').disabled") is True
    finally:
        page.driver.close()
        page.driver.switch_to.window(module_tab)
        srv.stop()


def test_a_screenshot_is_written_for_ci(page: Browser) -> None:
    folder = Path(os.environ.get("CI_ARTIFACTS") or REPO / "sim_logs" / "artifacts")
    folder.mkdir(parents=True, exist_ok=True)
    shot = folder / "explore.png"
    page.driver.execute_script("window.scrollTo(0, 0)")
    assert page.driver.save_screenshot(str(shot))
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
