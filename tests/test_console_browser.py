"""The lab console in a real headless Chromium against a real daemon: MuJoCo with file speech
(`--sim --input`) for the page, its plots, the slider, records and a foreign page; emulated
Dynamixel servos on a pty (with the API token set) for "stop" checked at the servos and a servo
that stops answering."""

from __future__ import annotations

import http.server
import json
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import soundfile
from browser_helpers import chromium, free_port, running_daemon
from e2e_helpers import wait_for
from fault_helpers import as_hardware
from test_daemon import model_path  # noqa: F401  (session fixture: the real model)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.description import load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.sim.emulator import ServoEmulator

TOKEN = "console-test-token-7f3a"
EMULATED_ROBOT = "nao_dynamixel"
#: The daemons here run their loop at 50 Hz, not the default 100: what the page shows and what
#: these tests check (plots, records, stop at the servos, health, a lost bus) does not depend on
#: the rate (the record test counts rows by the daemon's own period), and half the cycles halve
#: the in-process emulator's and loop's CPU (7.1 -> 3.7 CPU-s per 20 s measured) and the rows
#: the page draws, which is most of what this module costs.
CONTROL_RATE_HZ = 50.0


def api(port: int, method: str, path: str, body: object | None = None, token: str = "") -> tuple[int, dict]:
    headers = {"Content-Type": "application/json"}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    data = json.dumps(body).encode() if body is not None else (b"{}" if method == "POST" else None)
    request = urllib.request.Request(f"http://127.0.0.1:{port}{path}", data=data, method=method, headers=headers)
    try:
        with urllib.request.urlopen(request, timeout=10) as reply:
            return reply.status, json.loads(reply.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def fact(browser, name: str) -> str | None:
    return browser.execute_script(
        f"const n = document.querySelector('[data-fact=\"{name}\"]');return n ? n.textContent : null;"
    )


@pytest.fixture(scope="module")
def speech(tmp_path_factory) -> Path:
    return speech_with_pauses(240.0, tmp_path_factory.mktemp("speech") / "speech.wav")


@pytest.fixture(scope="module")
def sim(model_path, speech, tmp_path_factory):  # noqa: F811
    """A daemon on --sim --input with speak_dirs and record_dir, and a browser on its page."""
    folder = tmp_path_factory.mktemp("console")
    utterances, records = folder / "utterances", folder / "records"
    utterances.mkdir()
    samples, rate = soundfile.read(speech, dtype="float32")
    soundfile.write(utterances / "hello.wav", samples[: int(4.0 * rate)], rate)  # a short utterance
    overrides = {
        "audio.source": str(speech),
        "model.path": str(model_path),
        "api.speak_dirs": [str(utterances)],
        "api.record_dir": str(records),
        "control.rate_hz": CONTROL_RATE_HZ,
    }
    with running_daemon(overrides, sim=True, duration_s=300) as daemon:
        browser = chromium()
        try:
            browser.get(f"http://127.0.0.1:{daemon.api_server.port}/")
            yield daemon, browser, records
        finally:
            browser.quit()


def test_the_page_loads_and_names_the_robot_the_model_and_the_state(sim):
    daemon, browser, _ = sim
    assert wait_for(lambda: fact(browser, "Model") == daemon.model_process.model_name, 20)
    assert daemon.robot.name in browser.find_element("id", "identity").text
    assert browser.find_element("id", "state").get_attribute("data-state") in ("gesturing", "resting")
    assert fact(browser, "Lookahead") == f"{daemon.model_process.lookahead_s * 1000:.0f} ms"
    joints = browser.execute_script("return [...document.querySelectorAll('.joint')].map(n => n.dataset.joint)")
    assert joints == list(daemon.robot.joint_names)
    rows = browser.execute_script("return document.querySelectorAll('#health tbody tr').length")
    assert rows == len(daemon.robot.joints)
    # An optional control shows exactly where the daemon has its route.
    has_say = "POST /say" in api(daemon.api_server.port, "GET", "/routes")[1]["routes"]
    assert browser.find_element("id", "say-control").is_displayed() == has_say


def _arm_readouts(browser) -> list[str]:
    return browser.execute_script("return [...document.querySelectorAll('.joint .value')].map(n => n.textContent)")


def _pixels(browser, selector: str) -> str:
    return browser.execute_script(f"return document.querySelector('{selector}').toDataURL()")


def test_the_plots_move_while_speech_plays(sim):
    daemon, browser, _ = sim
    assert wait_for(lambda: daemon.control.speaking, 30), "the speech never started"
    readouts, joint_plot, audio_plot = (
        _arm_readouts(browser),
        _pixels(browser, ".joint canvas"),
        _pixels(browser, "#audio-plot"),
    )
    # Each changes at one of the page's next polls (console.js: every(...)), not after a set time.
    assert wait_for(lambda: _arm_readouts(browser) != readouts, 10)
    assert wait_for(lambda: _pixels(browser, ".joint canvas") != joint_plot, 10)
    assert wait_for(lambda: _pixels(browser, "#audio-plot") != audio_plot, 10)
    # The plotted rows are the loop's own: the page's newest time is one the ring holds (read after it).
    page_newest = browser.execute_script("return ui.cycles.last(0)")
    ring = daemon.control.telemetry.cycles
    held_t = ring.since(0)[2]["t"][:, 0]
    assert held_t[0] <= page_newest <= held_t[-1] and np.any(held_t == np.float32(page_newest))


def test_the_slider_changes_the_amplitude_that_status_reports(sim):
    daemon, browser, _ = sim
    port = daemon.api_server.port
    from selenium.webdriver.common.keys import Keys

    slider = browser.find_element("id", "amplitude")
    start = api(port, "GET", "/status")[1]["amplitude"]
    slider.send_keys(*([Keys.ARROW_LEFT] * 6))  # step 0.05: a change event per key
    expected = round(start - 6 * 0.05, 2)
    assert wait_for(lambda: abs(api(port, "GET", "/status")[1]["amplitude"] - expected) < 1e-6, 10)
    assert daemon.controller.amplitude == pytest.approx(expected)
    slider.send_keys(*([Keys.ARROW_RIGHT] * 6))
    assert wait_for(lambda: abs(api(port, "GET", "/status")[1]["amplitude"] - start) < 1e-6, 10)


def test_a_record_started_and_stopped_on_the_page_holds_the_commands_and_downloads(sim):
    daemon, browser, records = sim
    name = browser.find_element("id", "record-name")
    name.clear()
    name.send_keys("trial-7")
    browser.find_element("id", "record-start").click()
    assert wait_for(lambda: fact(browser, "Recording") == "trial-7", 10)
    time.sleep(1.0)
    browser.find_element("id", "record-stop").click()
    assert wait_for(lambda: (records / "trial-7.npz").exists() and fact(browser, "Recording") == "—", 15)
    with np.load(records / "trial-7.npz") as record:
        assert record["commanded"].shape[1] == len(daemon.robot.joints)
        assert record["t"].size >= 0.5 / daemon.control_period_s
        assert np.all(np.diff(record["t"]) > 0)
    size = browser.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "call('GET', '/records/file?name=trial-7').then(r => r.arrayBuffer()).then(b => done(b.byteLength));"
    )
    assert size == (records / "trial-7.npz").stat().st_size


def test_record_calls_refuse_a_bad_name_a_second_stop_and_a_missing_file_in_one_line(sim):
    daemon, _, records = sim
    port = daemon.api_server.port
    status, body = api(port, "POST", "/records/start", {"name": "../outside"})
    assert status == 400 and "record name" in body["error"] and "letters, digits" in body["error"]
    assert not list(records.parent.glob("outside*"))
    status, body = api(port, "POST", "/records/stop")
    assert status == 409 and body["error"] == "no record is running; start one first"
    status, body = api(port, "GET", "/records/file?name=never-made")
    assert status == 404 and "never-made" in body["error"]
    status, body = api(port, "GET", "/telemetry?cycles=-1")
    assert status == 400 and "row count" in body["error"]


class _ForeignPage(http.server.BaseHTTPRequestHandler):
    html = b""

    def do_GET(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.end_headers()
        self.wfile.write(self.html)

    def log_message(self, *args) -> None:
        pass


FOREIGN_PAGE = """<!doctype html><html><body>
<iframe id="framed" src="http://127.0.0.1:{port}/" width="600" height="300"></iframe>
<iframe name="sink" id="sink"></iframe>
<form id="form" method="POST" action="http://127.0.0.1:{port}/gestures/stop" target="sink"
      enctype="text/plain"><input name='{{"x":' value='1}}'></form>
<pre id="log"></pre>
<script>
const target = "http://127.0.0.1:{port}";
const log = (t) => document.getElementById("log").textContent += t + "\\n";
async function attack() {{
  for (const [path, body] of [["/gestures/stop", {{}}], ["/amplitude", {{amplitude: 0.1}}],
                              ["/records/start", {{name: "stolen"}}], ["/shutdown", {{}}]]) {{
    try {{
      const r = await fetch(target + path, {{method: "POST", headers: {{"Content-Type": "application/json"}},
                                             body: JSON.stringify(body)}});
      log("json " + path + " " + r.status);
    }} catch (e) {{ log("json " + path + " blocked"); }}
    try {{
      await fetch(target + path, {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}},
                                   body: JSON.stringify(body)}});
      log("no-cors " + path + " sent");
    }} catch (e) {{ log("no-cors " + path + " blocked"); }}
  }}
  try {{
    const r = await fetch(target + "/status");
    log("read status " + r.status);
  }} catch (e) {{ log("read status blocked"); }}
  document.getElementById("form").submit();
  log("done");
}}
attack();
</script></body></html>"""


def test_a_page_from_another_origin_cannot_press_anything(sim):
    daemon, browser, records = sim
    port = daemon.api_server.port
    before = api(port, "GET", "/status")[1]
    _ForeignPage.html = FOREIGN_PAGE.format(port=port).encode()
    foreign = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), _ForeignPage)
    threading.Thread(target=foreign.serve_forever, daemon=True).start()
    try:
        browser.get(f"http://127.0.0.1:{foreign.server_address[1]}/")
        assert wait_for(lambda: "done" in browser.find_element("id", "log").text, 20)
        log = browser.find_element("id", "log").text
        time.sleep(1.0)  # the form's POST and any late request have arrived
        # The framed console is refused (frame-ancestors 'none'): inside the frame is no page of ours.
        browser.switch_to.frame(browser.find_element("id", "framed"))
        framed_controls = browser.find_elements("id", "gestures-stop")
        browser.switch_to.default_content()
    finally:
        foreign.shutdown()
        browser.get(f"http://127.0.0.1:{port}/")
    assert framed_controls == []
    assert "json /gestures/stop blocked" in log and "read status blocked" in log
    after = api(port, "GET", "/status")[1]
    assert after["gestures_enabled"] is True and after["amplitude"] == before["amplitude"]
    assert after["recording"] is None and not (records / "stolen.npz").exists()
    assert not daemon.shutdown.event.is_set()


def test_speak_sends_the_listed_file_and_shows_the_daemons_answer(sim):
    """Where the machine has speakers the file is said; here (no sound device) the daemon's one-line
    refusal must reach the page just as a script would get it."""
    daemon, browser, _ = sim
    assert wait_for(
        lambda: browser.execute_script("return document.getElementById('speak-file').value").endswith("hello.wav"), 10
    )
    path = browser.execute_script("return document.getElementById('speak-file').value")
    browser.find_element("id", "speak-button").click()
    assert wait_for(lambda: browser.find_element("id", "message").is_displayed(), 60)
    shown = browser.find_element("id", "message").text
    status, body = api(daemon.api_server.port, "POST", "/speak", {"path": path})
    if status == 200:
        assert shown.startswith(f"speaking {path}")
    else:
        assert shown == body["error"]


# ------------------------------------------------------------------- emulated servos, token set --
@pytest.fixture(scope="module")
def servos(model_path, speech, tmp_path_factory):  # noqa: F811
    """A daemon driving emulated Dynamixel servos over a pty, the API token set, and a browser."""
    folder = tmp_path_factory.mktemp("console_servos")
    robot = load_robot(EMULATED_ROBOT)
    with ServoEmulator(robot, link_path=folder / "ttyEMU0") as emulator:
        as_hardware(emulator)
        overrides = {
            "robot.file": EMULATED_ROBOT,
            "audio.source": str(speech),
            "model.path": str(model_path),
            "api.token": TOKEN,
            "control.rate_hz": CONTROL_RATE_HZ,
        }
        with running_daemon(overrides, port=emulator.device_path, duration_s=300) as daemon:
            browser = chromium()
            try:
                browser.get(f"http://127.0.0.1:{daemon.api_server.port}/")
                yield daemon, browser, emulator, robot
            finally:
                browser.quit()


def test_the_page_asks_for_the_token_and_keeps_it_in_the_tab_only(servos):
    _, browser, *_ = servos
    assert wait_for(lambda: browser.find_element("id", "token-box").is_displayed(), 15)
    browser.find_element("id", "token").send_keys(TOKEN + "\n")
    assert wait_for(lambda: fact(browser, "Robot") is not None, 15)
    assert TOKEN not in browser.current_url
    assert browser.execute_script("return sessionStorage.getItem('gesture-robot-token')") == TOKEN
    assert browser.execute_script("return localStorage.length") == 0


def _past_token(browser) -> bool:
    """Give the page the token if it still asks (each test may run alone); True once it shows the robot."""
    if (
        wait_for(lambda: browser.find_element("id", "token-box").is_displayed() or fact(browser, "Robot"), 15)
        and browser.find_element("id", "token-box").is_displayed()
    ):
        browser.find_element("id", "token").send_keys(TOKEN + "\n")
    return wait_for(lambda: fact(browser, "Robot") is not None, 15)


def _present_rad(emulator: ServoEmulator, robot) -> np.ndarray:
    ticks = emulator.present_ticks()
    return TickMap.from_robot(robot).ticks_to_angles(np.array([ticks[j.servo.id] for j in robot.joints]))


def test_stop_brings_the_robot_to_rest_at_the_servos(servos):
    daemon, browser, emulator, robot = servos
    assert _past_token(browser), "the page is not past its token box"
    rest = robot.rest_pose
    assert wait_for(lambda: np.abs(_present_rad(emulator, robot) - rest).max() > 0.05, 40), "never gestured"
    assert wait_for(lambda: browser.find_element("id", "gestures-stop").is_enabled(), 5)
    browser.find_element("id", "gestures-stop").click()
    assert wait_for(lambda: np.abs(_present_rad(emulator, robot) - rest).max() < 0.02, 10), (
        f"servos not at rest: {np.abs(_present_rad(emulator, robot) - rest).max():.3f} rad off"
    )
    held = []
    for _ in range(20):  # 1 s of speech while stopped: the servos stay at rest
        time.sleep(0.05)
        held.append(np.abs(_present_rad(emulator, robot) - rest).max())
    assert max(held) < 0.02, "the servos left rest while gestures were stopped"
    assert wait_for(lambda: fact(browser, "Why") == "stopped from the API", 5)
    browser.find_element("id", "gestures-start").click()
    assert wait_for(lambda: api(daemon.api_server.port, "GET", "/status", token=TOKEN)[1]["gestures_enabled"], 5)


def _row(browser, joint: str) -> dict:
    return browser.execute_script(
        f"const r = document.querySelector('#health tr[data-joint=\"{joint}\"]');"
        "return r ? {level: r.dataset.level, state: r.querySelector('.state').textContent,"
        " background: getComputedStyle(r.querySelector('td')).backgroundColor} : null;"
    )


def test_the_health_table_turns_a_servo_red_when_it_stops_answering(servos):
    _, browser, emulator, robot = servos
    joint = "LShoulderPitch"
    assert _past_token(browser), "the page is not past its token box"
    assert wait_for(lambda: (_row(browser, joint) or {}).get("level") == "ok", 15)
    healthy = _row(browser, joint)["background"]
    emulator.faults.silent_ids.add(robot.joint(joint).servo.id)
    try:
        assert wait_for(lambda: (_row(browser, joint) or {}).get("level") == "fault", 15)
        row = _row(browser, joint)
        assert row["state"] == "NOT ANSWERING"
        red, green, blue = (int(v) for v in row["background"].removeprefix("rgb(").rstrip(")").split(",")[:3])
        assert red > green + 20 and red > blue + 20 and row["background"] != healthy
        levels = browser.execute_script(  # every row in one call (a call waits for the page's busy main thread)
            "return Object.fromEntries([...document.querySelectorAll('#health tr[data-joint]')]"
            ".map(r => [r.dataset.joint, r.dataset.level]));"
        )
        others = [levels[j.name] for j in robot.joints if j.name != joint]
        assert "fault" not in others
    finally:
        emulator.faults.silent_ids.clear()
    assert wait_for(lambda: _row(browser, joint)["level"] == "ok", 20)


def test_a_lost_bus_shows_as_resting_for_that_reason_and_clears(servos):
    _, browser, emulator, _ = servos
    assert _past_token(browser), "the page is not past its token box"
    emulator.close_port()
    try:
        assert wait_for(lambda: "bus stalled" in browser.find_element("id", "reason").text, 15)
        pill = browser.find_element("id", "state")
        assert pill.get_attribute("data-state") == "resting" and "fault" in pill.get_attribute("class").split()
    finally:
        emulator.reopen_port()
    assert wait_for(lambda: "bus stalled" not in browser.find_element("id", "reason").text, 20)
