"""The local HTTP control API against a real running daemon (file speech in real time, MuJoCo)."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import threading
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import soundfile
from e2e_helpers import wait_for
from test_daemon import model_path  # noqa: F401  (session fixture: the real model)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.config import load_config
from gesture_robot.runtime.daemon import Daemon
from gesture_robot.runtime.daemon_options import DaemonOptions
from gesture_robot.runtime.scheduler import HELPER_PRIORITY, MODEL_PRIORITY

#: The module's daemon runs this long at most (its tests stop it earlier).
RUN_S = 60.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: A /speak answer may take as long as the daemon gives a preparation (`ModelProcess.prepare_speech`'s
#: 120 s) on a slow machine: the client waits longer than that, not a guess at the machine's speed.
SPEAK_ANSWER_S = 150.0


def call(port: int, method: str, path: str, body: object | None = None, raw: bytes | None = None) -> tuple[int, dict]:
    data = raw if raw is not None else (json.dumps(body).encode() if body is not None else None)
    request = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}", data=data, method=method, headers={"Content-Type": "application/json"}
    )
    try:
        with urllib.request.urlopen(request, timeout=SPEAK_ANSWER_S if path == "/speak" else 10.0) as reply:
            return reply.status, json.loads(reply.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


@pytest.fixture(scope="module")
def running(model_path, tmp_path_factory):  # noqa: F811
    port = _free_port()
    folder = tmp_path_factory.mktemp("api")
    # Speech for longer than the run: the daemon must not stop at the end of its input while a
    # slow machine is still working through this module's requests.
    speech = speech_with_pauses(RUN_S + 10.0, folder / "speech.wav")
    record = folder / "api.npz"
    speak_dir = folder / "utterances"
    speak_dir.mkdir()
    config = load_config(
        overrides={
            "audio.source": str(speech),
            "model.path": str(model_path),
            "api.port": port,
            "api.speak_dirs": [str(speak_dir)],
        }
    )
    daemon = Daemon(DaemonOptions(config=config, sim=True, viewer=False, record_path=record, duration_s=RUN_S))
    result: dict[str, int] = {}
    thread = threading.Thread(target=lambda: result.setdefault("status", daemon.run()), daemon=True)
    thread.start()
    assert wait_for(lambda: daemon.api_server is not None and daemon.control is not None, 60), "daemon did not start"
    yield daemon, port, thread, result, record
    daemon.shutdown.request("test teardown")
    thread.join(timeout=20)
    # A daemon still stopping would run on into the next test module (its native threads too).
    assert not thread.is_alive(), "the daemon did not stop within 20 s of the teardown request"


def test_status_reports_robot_bus_and_state(running):
    daemon, port, *_ = running
    status, body = call(port, "GET", "/status")
    assert status == 200
    assert body["robot"] == daemon.robot.name and body["bus"] == "MujocoBus"
    assert body["gestures_enabled"] is True and body["amplitude"] == 1.0


def test_stats_count_control_cycles_as_they_run(running):
    _, port, *_ = running
    first = call(port, "GET", "/stats")[1]["cycles"]
    # Counted as they run, however fast the machine runs them: 20 more cycles show up (within 15 s).
    assert wait_for(lambda: call(port, "GET", "/stats")[1]["cycles"] - first >= 20, 15.0)
    second = call(port, "GET", "/stats")[1]
    assert second["lookahead_ms"] > 0 and "jitter_p99_ms" in second


def test_stop_gestures_blends_to_rest_and_start_resumes(running):
    daemon, port, *_ = running
    rest = daemon.robot.rest_pose
    assert wait_for(lambda: np.abs(daemon.control.last_commanded - rest).max() > 0.05, 15.0), "never gestured"
    assert call(port, "POST", "/gestures/stop")[0] == 200
    cycles_before = daemon.stats.snapshot().cycles
    assert wait_for(lambda: np.abs(daemon.control.last_commanded - rest).max() < 0.01, 5.0)
    # Counted in control time (cycles run x period), which a loaded machine does not stretch.
    blend_s = (daemon.stats.snapshot().cycles - cycles_before) * daemon.control_period_s
    assert blend_s < 2.0, f"took {blend_s:.2f} s of control time to reach rest"  # 0.5 s blend + the ramp
    assert wait_for(lambda: call(port, "GET", "/status")[1]["resting_reason"] == "gestures stopped (API)", 10.0)
    assert call(port, "GET", "/status")[1]["gestures_enabled"] is False
    assert call(port, "POST", "/gestures/start")[1] == {"gestures_enabled": True}
    assert wait_for(lambda: call(port, "GET", "/status")[1]["resting_reason"] != "gestures stopped (API)", 10.0)


def test_amplitude_is_set_and_out_of_range_is_refused(running):
    daemon, port, *_ = running
    assert call(port, "POST", "/amplitude", {"amplitude": 0.5}) == (200, {"amplitude": 0.5})
    assert daemon.controller.amplitude == 0.5
    status, body = call(port, "POST", "/amplitude", {"amplitude": 3})
    assert status == 400 and "outside 0.0..1.5" in body["error"]
    assert daemon.controller.amplitude == 0.5
    assert call(port, "POST", "/amplitude", {"amplitude": 1.0})[0] == 200


def test_bad_requests_get_clear_errors(running):
    daemon, port, *_ = running
    status, body = call(port, "POST", "/amplitude", raw=b"{not json")
    assert status == 400 and "not JSON" in body["error"]
    status, body = call(port, "GET", "/nothing")
    assert status == 404 and "GET /status" in body["error"]
    status, body = call(port, "GET", "/amplitude")
    assert status == 405 and "POST /amplitude" in body["error"]
    status, body = call(port, "POST", "/speak", {"path": "/no/such/file.wav"})
    assert status == 403 and "speak_dirs" in body["error"]
    speak_dir = Path(daemon.config.api.speak_dirs[0])
    status, body = call(port, "POST", "/speak", {"path": str(speak_dir / "file.wav")})
    assert status == 409 and "file.wav" in body["error"]


def _stage_is_up(daemon) -> bool:
    process = daemon.model_process
    return process.error is None and "model" not in daemon.stats.resting_reason


def test_no_speak_request_takes_the_model_stage_down(running):
    daemon, port, *_ = running
    speak_dir = Path(daemon.config.api.speak_dirs[0])
    soundfile.write(speak_dir / "one_hz.wav", np.zeros(30, np.float32), 1)
    (speak_dir / "garbage.wav").write_bytes(b"RIFF\x00\x01not audio at all" * 10)
    soundfile.write(speak_dir / "short.wav", np.zeros(100, np.float32), 16000)
    undecodable_name = speak_dir / os.fsdecode(b"voice_\xff\xfe.wav")
    soundfile.write(speak_dir / "voice.wav", 0.1 * np.sin(np.arange(16000) / 5.0).astype(np.float32), 16000)
    os.rename(speak_dir / "voice.wav", undecodable_name)
    restarts = daemon.model_process.restarts
    for name in ("one_hz.wav", "garbage.wav", "short.wav", undecodable_name.name, "missing.wav"):
        status, body = call(port, "POST", "/speak", {"path": str(speak_dir / name)})
        assert status in (200, 409), (name, status, body)
        assert "Traceback" not in body.get("error", "")
        assert _stage_is_up(daemon), name
    assert daemon.model_process.restarts == restarts
    assert "sample rate 1 Hz" in call(port, "POST", "/speak", {"path": str(speak_dir / "one_hz.wav")})[1]["error"]


def test_a_killed_model_process_restarts_itself_with_a_log_line(running, caplog):
    daemon, port, *_ = running
    caplog.set_level(logging.INFO, logger="gesture_robot")
    old_pid = daemon.model_process.pid
    os.kill(old_pid, signal.SIGKILL)
    assert wait_for(lambda: daemon.model_process.error is not None, 5.0), "the failure went unnoticed"
    assert wait_for(lambda: daemon.model_process.restarts >= 1 and _stage_is_up(daemon), 60.0), "never restarted"
    assert daemon.model_process.pid != old_pid
    assert any("features/model stage restarted" in r.getMessage() for r in caplog.records)
    assert any("the features/model process ended" in r.getMessage() for r in caplog.records)
    assert call(port, "GET", "/status")[0] == 200


def test_the_model_process_serves_live_audio_at_a_real_time_priority_below_the_daemons(running):
    daemon, *_ = running
    if not daemon.control.realtime:
        pytest.skip("no real-time scheduling allowed here (needs root or an rtprio limit)")
    pid = daemon.model_process.pid  # its main thread: the one that computes poses
    assert wait_for(lambda: os.sched_getscheduler(pid) == os.SCHED_FIFO, 30.0)
    assert os.sched_getparam(pid).sched_priority == MODEL_PRIORITY < HELPER_PRIORITY


def test_shutdown_ends_at_rest_with_exit_status_zero(running):
    daemon, port, thread, result, record = running
    assert call(port, "POST", "/shutdown")[1] == {"stopping": True}
    thread.join(timeout=20)
    assert not thread.is_alive() and result["status"] == 0
    with np.load(record) as data:
        assert np.abs(data["commanded"][-1] - daemon.robot.rest_pose).max() < 0.01
