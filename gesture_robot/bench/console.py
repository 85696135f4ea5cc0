"""`bench` rows for the browser console: control-loop jitter and daemon CPU with the page closed
and open (issue 25: the page refreshes 10 times a second without loading the control loop).

Two live runs of the same speech on the simulated robot, one after the other: the first with no
client, the second with the console open in a headless Chromium (Debian's `chromium` with
`chromium-driver`, driven by Selenium, as the console's tests do), polling telemetry at 10 Hz,
status at 4 Hz and health once a second. The daemon's CPU is the whole daemon (every thread
and the model process); the browser's own CPU is not in it. Without the browser the "open"
rows read n/a and say why. In a quick run after the runtime area, the "page closed" rows are
that area's live run (the same daemon, speech and robot, no client), so only the page-open run
is made here.
"""

from __future__ import annotations

import shutil
import tempfile
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from gesture_robot.bench import BenchOptions, BenchRow
from gesture_robot.bench.runtime import JITTER_P99_GOAL, MISSES_GOAL

if TYPE_CHECKING:
    from selenium.webdriver.remote.webdriver import WebDriver

    from gesture_robot.bench.runtime import LiveRun
    from gesture_robot.runtime.latency import StatsSnapshot

AREA = "console"
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: Live seconds per run (with the page open: after it has loaded): 2,000 cycles at 100 Hz; quick,
#: 200 (a rough p99).
QUICK_SECONDS, FULL_SECONDS = 2.0, 20.0
#: How much longer a page-open run may run live while the browser starts and the page loads: a
#: cap only, the bench stops the run `duration_s` after the page has loaded (starting and loading
#: took 2-17 s at load 1-18).
PAGE_LOAD_ALLOWANCE_S = 60.0


def _browser_missing() -> str:
    """Why no headless Chromium can be driven here ("" where it can)."""
    chromium = shutil.which("chromium") or CHROMIUM
    driver = shutil.which("chromedriver") or CHROMEDRIVER
    if not (Path(chromium).exists() and Path(driver).exists()):
        return "chromium / chromium-driver not installed (tools/setup.sh)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium not installed (pip install selenium)"
    return ""


def _browser() -> WebDriver:
    """A headless Chromium (where `_browser_missing` says one can be driven)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium") or CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1400,1600",
    ):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(shutil.which("chromedriver") or CHROMEDRIVER), options=options)


class _BrowserStart(threading.Thread):
    """Chromium launched beside the daemon's set-up (its model process loading, MuJoCo opening)
    instead of before it: 1.5-3 s each; the page-open time counts from the page's load anyway."""

    def __init__(self) -> None:
        super().__init__(name="bench-browser", daemon=True)
        self.browser: WebDriver | None = None
        self.error: Exception | None = None

    def run(self) -> None:
        try:
            self.browser = _browser()
        except Exception as exc:  # handed to the bench's thread, which raises it
            self.error = exc

    def ready(self) -> WebDriver:
        self.join()
        if self.browser is None:
            raise self.error or RuntimeError("the browser did not start")
        return self.browser


def _live_run(
    wav: Path, duration_s: float, control_period_s: float, with_page: bool
) -> tuple[tuple[StatsSnapshot, float] | None, str]:
    """((stats snapshot, CPU fraction), note) of one live run (None without a browser for the
    page); with `with_page`, the console open for `duration_s` once it has loaded (the run is
    live from just before the page loads)."""
    from gesture_robot.config import load_config
    from gesture_robot.runtime.daemon import Daemon
    from gesture_robot.runtime.daemon_options import DaemonOptions
    from gesture_robot.runtime.daemon_parts import built

    missing = _browser_missing() if with_page else ""
    if missing:
        return None, missing
    config = load_config(
        overrides={"audio.source": str(wav), "api.port": _free_port(), "control.rate_hz": 1.0 / control_period_s}
    )
    cap_s = duration_s + (PAGE_LOAD_ALLOWANCE_S if with_page else 0.0)
    daemon = Daemon(DaemonOptions(config=config, sim=True, duration_s=cap_s, viewer=False))
    launch = _BrowserStart() if with_page else None
    if launch is not None:
        launch.start()
    result: dict[str, int] = {}
    thread = threading.Thread(target=lambda: result.setdefault("status", daemon.run()), daemon=True)
    thread.start()
    browser = None
    try:
        browser = launch.ready() if launch is not None else None
        while daemon.api_server is None and thread.is_alive():
            time.sleep(0.05)
        if browser is not None and daemon.api_server is not None:
            browser.get(f"http://127.0.0.1:{daemon.api_server.port}/")
            loaded_s = time.monotonic()
            thread.join(timeout=duration_s)  # the page open `duration_s`, however long it took to load
            daemon.shutdown.request(f"bench: the page was open {time.monotonic() - loaded_s:.1f} s")
        thread.join()
        polls = browser.execute_script("return ui.cyclesFrom") if browser is not None else 0
    finally:
        if thread.is_alive():  # the browser failed: stop the run instead of waiting out its cap
            daemon.shutdown.request("bench: no browser")
            thread.join()
        if launch is not None and launch.browser is not None:
            launch.browser.quit()
    note = f"exit {result.get('status')}" if result.get("status") != 0 else ""
    if browser is not None:
        note = f"page open: {polls} cycles fetched by the page" + (f"; {note}" if note else "")
    return (built(daemon.stats, "stats").snapshot(), daemon.live_cpu_fraction), note


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _shared_closed_run(options: BenchOptions) -> LiveRun | None:
    """A quick run's "page closed" run: the runtime area's, where it ran before in this bench
    (the same daemon, speech and robot with no client; one live run fewer)."""
    from gesture_robot.bench.runtime import LIVE_RUN_KEY, LiveRun

    shared = options.shared.get(LIVE_RUN_KEY) if options.quick else None
    return shared if isinstance(shared, LiveRun) else None


def run(options: BenchOptions) -> list[BenchRow]:
    from gesture_robot.bench.runtime import speech_with_pauses

    duration_s = QUICK_SECONDS if options.quick else FULL_SECONDS
    rows: list[BenchRow] = []
    shared = _shared_closed_run(options)
    with tempfile.TemporaryDirectory() as tmp:
        wav = speech_with_pauses(duration_s + PAGE_LOAD_ALLOWANCE_S + 3.0, Path(tmp) / "speech.wav")
        for label, with_page in (("page closed", False), ("page open", True)):
            measured: tuple[StatsSnapshot, float] | None
            if not with_page and shared is not None:
                measured, note, seconds = (
                    (shared.snapshot, shared.cpu_fraction),
                    "the runtime area's run",
                    shared.seconds,
                )
            else:
                measured, note = _live_run(wav, duration_s, options.control_period_s, with_page)
                seconds = duration_s
            head = f"{seconds:.0f} s live, {1.0 / options.control_period_s:g} Hz, MuJoCo"
            if measured is None:
                nan = float("nan")
                rows += [
                    BenchRow(AREA, f"control jitter p99, {label}", nan, "ms", note=note),
                    BenchRow(AREA, f"daemon CPU, {label}", nan, "% of one core", note=note),
                ]
                continue
            snap, cpu_fraction = measured
            rows += [
                BenchRow.judged(
                    AREA,
                    f"control jitter p99, {label}",
                    snap.jitter_p99_ms,
                    "ms",
                    JITTER_P99_GOAL,
                    note=f"{head}; {note}" if note else head,
                ),
                BenchRow(AREA, f"control jitter max, {label}", snap.jitter_max_ms, "ms"),
                BenchRow.judged(
                    AREA,
                    f"deadline misses, {label}",
                    100.0 * snap.miss_fraction,
                    "%",
                    MISSES_GOAL,
                    note=f"{snap.missed_deadlines} of {snap.cycles + snap.missed_deadlines}",
                ),
                BenchRow(
                    AREA,
                    f"daemon CPU, {label}",
                    100.0 * cpu_fraction,
                    "% of one core",
                    note="whole daemon and its model process; not the browser",
                ),
            ]
    return rows
