"""Headless Chromium for the explorer's browser tests and benchmark (issue 17).

The browser is Debian's ``chromium`` with its ``chromium-driver``, driven by Selenium and pointed at
``/usr/bin/chromium`` and ``/usr/bin/chromedriver`` explicitly: Selenium Manager's own browser and
driver downloads fail offline. Without the packages the tests skip with a reason naming them.

Flags (`FLAGS`): ``--headless=new`` (the real browser without a window), ``--no-sandbox`` (CI runs as
root in a container, where Chromium's sandbox cannot start), ``--disable-gpu`` (no GPU to probe),
``--disable-dev-shm-usage`` (a container's small /dev/shm crashes renderers), and ``--no-first-run
--disable-background-networking --disable-component-update --disable-sync --disable-default-apps`` so
that it contacts nothing and does no start-up work of its own. Each browser gets a fresh
``--user-data-dir``.

WebGL (the page's 3-D view needs it) comes from SwiftShader, Chromium's software
renderer. Measured with Chromium 150: without a flag, Chromium still falls back to SwiftShader but logs
"Automatic fallback to software WebGL has been deprecated" (a console message the tests would have to
ignore, and a fallback announced to go); ``--enable-unsafe-swiftshader`` opts in and silences it;
``--use-angle=swiftshader`` names the backend instead of relying on the fallback. Both are used;
`start_chromium` checks that a WebGL context really opens.

Examples
--------
>>> "--enable-unsafe-swiftshader" in FLAGS and "--headless=new" in FLAGS
True
>>> CHROMIUM_PACKAGES
'chromium and chromium-driver'
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
CHROMIUM_PACKAGES = "chromium and chromium-driver"

FLAGS = (
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-default-apps",
    # software WebGL, see the module docstring
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
)
WINDOW = (1400, 1000)

_WEBGL_PROBE = """
const gl = document.createElement('canvas').getContext('webgl');
if (!gl) return null;
const info = gl.getExtension('WEBGL_debug_renderer_info');
return info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : 'webgl';
"""


def missing_chromium() -> str | None:
    """Why the browser cannot run here (a reason naming the Debian packages), or None."""
    absent = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.is_file()]
    if absent:
        return (f"headless Chromium is not installed ({', '.join(absent)} absent): install the Debian "
                f"packages {CHROMIUM_PACKAGES} (apt-get install chromium chromium-driver)")
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (it is in the test extra)"
    return None


class Browser:
    """A Selenium Chrome driver with the helpers the explorer's tests share.

    Attributes
    ----------
    driver
        The ``selenium.webdriver.Chrome`` instance.
    downloads
        The folder the browser saves downloads to.
    profile
        Its ``--user-data-dir`` (which also tells its processes from other browsers').
    """

    def __init__(self, driver: Any, downloads: Path, profile: Path | None = None) -> None:
        self.driver = driver
        self.downloads = downloads
        self.profile = profile

    def cpu_seconds(self) -> float:
        """CPU time (user + system) used so far by this browser's processes (Linux /proc): a measure
        that other work on a shared machine disturbs less than wall time does."""
        import os

        if self.profile is None:
            return float("nan")
        tick = os.sysconf("SC_CLK_TCK")
        total = 0.0
        for proc in Path("/proc").glob("[0-9]*"):
            try:
                if str(self.profile) not in (proc / "cmdline").read_bytes().decode(errors="replace"):
                    continue
                fields = (proc / "stat").read_text().rsplit(")", 1)[1].split()
                total += (int(fields[11]) + int(fields[12])) / tick
            except OSError:
                continue
        return total

    def console(self) -> list[dict[str, Any]]:
        """The browser console's entries since the last call (Chrome's log is drained by reading it)."""
        return list(self.driver.get_log("browser"))

    def console_errors(self) -> list[str]:
        """Messages of the console's errors (level SEVERE) since the last `console` call."""
        return [entry["message"] for entry in self.console() if entry.get("level") == "SEVERE"]

    def js(self, script: str, *args: Any) -> Any:
        """Run ``script`` as a function body in the page; its ``return`` value comes back."""
        return self.driver.execute_script(script, *args)

    def js_async(self, script: str, *args: Any) -> Any:
        """Run an async ``script``: it ends by calling ``arguments[arguments.length - 1](value)``."""
        return self.driver.execute_async_script(script, *args)

    def wait(self, condition: Callable[[Any], Any], *, timeout: float = 30.0, what: str = "the page") -> Any:
        """Wait (polling, no fixed sleep) until ``condition(driver)`` is truthy; its value comes back."""
        from selenium.common.exceptions import TimeoutException
        from selenium.webdriver.support.ui import WebDriverWait

        try:
            return WebDriverWait(self.driver, timeout, poll_frequency=0.05).until(condition)
        except TimeoutException:
            marks = self.js("return JSON.stringify(document.body ? document.body.dataset : {})")
            raise AssertionError(f"timed out after {timeout} s waiting for {what}; body data: {marks}; "
                                 f"console: {json.dumps(self.console())[:2000]}") from None

    def brush_axis(self, axis: int, *, top: float, bottom: float, steps: int = 6) -> None:
        """Press on the parallel coordinates' axis number ``axis`` (in drawing order) at ``top`` (a
        fraction of its height, from its top), drag to ``bottom`` and release: a user's brush, done with
        real mouse events (ActionChains), so that the page sees what it sees from a hand."""
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By

        target = self.driver.find_elements(By.CSS_SELECTOR, "#parcoords .pc-brush-area")[axis]
        self.js("arguments[0].scrollIntoView({block: 'center'})", target)
        height = target.size["height"]
        start = int(height * (top - 0.5))  # offsets are from the element's centre
        chain = ActionChains(self.driver).move_to_element_with_offset(target, 0, start).click_and_hold()
        for _ in range(steps):
            chain.move_by_offset(0, int(height * (bottom - top) / steps))
        chain.release().perform()

    def wait_data(self, name: str, predicate: Callable[[str], bool] = bool, *, timeout: float = 30.0) -> str:
        """Wait until ``document.body.dataset[name]`` satisfies ``predicate``; a page error ends it early."""
        def check(driver: Any) -> str | None:
            data = driver.execute_script("return Object.assign({}, document.body.dataset)")
            if data.get("error"):
                raise AssertionError(f"the page reports an error: {data['error']}")
            value = data.get(name)
            return value if value is not None and predicate(value) else None
        return str(self.wait(check, timeout=timeout, what=f"data-{name}"))


def chromium_options(user_data_dir: Path, downloads: Path) -> Any:
    """Chrome options for Debian's Chromium: `FLAGS`, a fresh profile, downloads into ``downloads``
    without asking, and the console kept (``goog:loggingPrefs``)."""
    from selenium import webdriver

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (*FLAGS, f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--user-data-dir={user_data_dir}"):
        options.add_argument(flag)
    options.add_experimental_option("prefs", {
        "download.default_directory": str(downloads), "download.prompt_for_download": False,
    })
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return options


@contextmanager
def start_chromium(folder: Path | None = None) -> Iterator[Browser]:
    """Start headless Chromium (profile and downloads under ``folder``, default a temporary one), check
    that WebGL works, and quit it on exit.

    Raises
    ------
    RuntimeError
        The browser has no WebGL (the SwiftShader flags did not take).
    """
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    with tempfile.TemporaryDirectory(prefix="chromium-") as scratch:
        root = Path(folder) if folder is not None else Path(scratch)
        profile, downloads = root / "profile", root / "downloads"
        profile.mkdir(parents=True, exist_ok=True)
        downloads.mkdir(parents=True, exist_ok=True)
        driver = webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)),
                                  options=chromium_options(profile, downloads))
        try:
            driver.set_script_timeout(30)
            if not driver.execute_script(_WEBGL_PROBE):
                raise RuntimeError(f"Chromium opened no WebGL context with {' '.join(FLAGS)}")
            driver.get_log("browser")  # start the tests with an empty console
            yield Browser(driver, downloads, profile)
        finally:
            driver.quit()


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Browser]:
    """One headless Chromium per test module (starting one takes seconds); skips without the packages."""
    reason = missing_chromium()
    if reason:
        pytest.skip(reason)
    with start_chromium(tmp_path_factory.mktemp("chromium")) as b:
        yield b
