"""A speak request while a live source runs: preparing it (seconds for a long file) happens in
its own process, so the live stage keeps listening and beating and the watchdog never rests the
robot for it; a live stage that really stops still trips the watchdog, and a preparation that
never ends is answered with an error without holding up later requests."""

from __future__ import annotations

import json
import os
import platform
import queue
import signal
import socket
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import soundfile
from e2e_helpers import holds_while_stopped, reaped
from test_daemon import SENTENCE, SPEECH_RATE, espeak, model_path  # noqa: F401  (session fixture)
from test_live_audio import Daemon, pulse_env  # noqa: F401  (module fixture: a running null sink)

from gesture_robot.errors import AudioError
from gesture_robot.runtime.clocks import MonotonicClock
from gesture_robot.runtime.model_process import ModelProcess, ModelSpec, SourceSpec
from gesture_robot.runtime.speech_prep import PREPARER_NICENESS
from gesture_robot.runtime.watchdog import Watchdog

pytestmark = pytest.mark.slow
MARGIN_S = 0.2  # config/default.toml [watchdog] model_stall_seconds
#: Long enough that preparing it in the live stage's loop stalled it: 62 s of speech took 1.4 s
#: with the demo model (limit 0.25 s), measured before the preparer had its own process.
LONG_SPEECH_S = 60.0


@pytest.fixture(scope="module")
def sentence(tmp_path_factory) -> np.ndarray:
    return espeak(SENTENCE, tmp_path_factory.mktemp("sentence") / "sentence.wav")


@pytest.fixture(scope="module")
def long_speech(sentence, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("speak") / "long.wav"
    soundfile.write(path, np.tile(sentence, int(LONG_SPEECH_S * SPEECH_RATE / sentence.size) + 1), SPEECH_RATE)
    return path


@pytest.fixture(scope="module")
def live_stage(model_path, sentence, tmp_path_factory):  # noqa: F811
    """The live features/model stage on the demo model, its file source running in real time."""
    live = tmp_path_factory.mktemp("live") / "live.wav"
    soundfile.write(live, np.tile(sentence, int(600 * SPEECH_RATE / sentence.size)), SPEECH_RATE)
    watchdog = Watchdog(MonotonicClock(), {})
    process = ModelProcess(
        ModelSpec(str(model_path)),
        SourceSpec(input_path=str(live)),
        queue.Queue(maxsize=20000),
        watchdog,
        stall_margin_s=MARGIN_S,
    )
    process.start()
    process.go()
    yield process, watchdog
    process.stop()


def _prepare_in_background(
    process: ModelProcess, path: Path, timeout_s: float = 300.0
) -> tuple[threading.Thread, dict]:
    answer: dict = {}

    def prepare() -> None:
        try:
            answer["speech"] = process.prepare_speech(path, timeout_s=timeout_s)
        except Exception as exc:  # the test reports it
            answer["error"] = exc

    thread = threading.Thread(target=prepare, daemon=True)
    thread.start()
    return thread, answer


def _stalled_polls_while(thread: threading.Thread, watchdog: Watchdog) -> int:
    stalled = 0
    while thread.is_alive():
        stalled += bool(watchdog.stalled())
        time.sleep(0.01)
    return stalled


def test_a_long_speak_request_during_a_live_run_never_trips_the_watchdog(live_stage, long_speech):
    process, watchdog = live_stage
    poses_before = process.poses.qsize()
    thread, answer = _prepare_in_background(process, long_speech)
    assert _stalled_polls_while(thread, watchdog) == 0
    assert "error" not in answer, answer.get("error")
    positions, speaking, samples, rate = answer["speech"]
    assert positions.shape[0] == pytest.approx(samples.size / rate * process.fps, abs=2)  # the whole file
    assert process.poses.qsize() > poses_before  # the live source went on meanwhile


def _preparer_pid(process: ModelProcess, within_s: float = 120.0) -> int:
    """The speech preparer's pid: the live stage's child (started by its main thread)."""
    end = time.monotonic() + within_s
    while time.monotonic() < end:
        children = Path(f"/proc/{process.pid}/task/{process.pid}/children").read_text().split()
        if children:
            return int(children[0])
        time.sleep(0.05)
    raise AssertionError("no speech preparer started")


def test_the_preparer_runs_time_shared_below_the_live_stage(live_stage, long_speech):
    process, _ = live_stage
    process.prepare_speech(long_speech, timeout_s=300.0)
    preparer = _preparer_pid(process)
    assert os.sched_getscheduler(preparer) == os.SCHED_OTHER  # never the live stage's real-time policy
    live_niceness = os.getpriority(os.PRIO_PROCESS, process.pid)
    # Niceness stops at 19: a suite run under `nice -n 10` has the live stage at 10, its preparer at 19.
    assert os.getpriority(os.PRIO_PROCESS, preparer) == min(19, live_niceness + PREPARER_NICENESS)


def test_a_preparer_that_stops_answering_is_replaced_and_the_next_request_is_served(live_stage, long_speech):
    process, watchdog = live_stage
    # 1 s: the preparer is stopped as soon as its pid is found, so whatever the timeout, the
    # preparation never ends; the stop, not the timeout's length, makes the case.
    thread, answer = _prepare_in_background(process, long_speech, timeout_s=1.0)
    stuck = _preparer_pid(process)
    os.kill(stuck, signal.SIGSTOP)  # a preparation that never ends
    assert _stalled_polls_while(thread, watchdog) == 0
    assert isinstance(answer.get("error"), AudioError), answer
    assert "took longer than 1 s" in str(answer["error"])
    assert not Path(f"/proc/{stuck}").exists() or "Z" in Path(f"/proc/{stuck}/stat").read_text().split()[2]
    positions, *_ = process.prepare_speech(long_speech, timeout_s=300.0)
    assert positions.shape[0] > 0


#: The write(2) system call's number (/proc/PID/syscall), on the machines the suite runs on.
WRITE_SYSCALL = {"x86_64": 1, "aarch64": 64}.get(platform.machine(), 1)
#: How long the preparer stays stopped in the middle of its answer (s): four watchdog limits.
STOPPED_S = 1.0


def _stop_in_its_answer(pid: int, within_s: float = 240.0) -> None:
    """SIGSTOP the preparer `pid` while it is inside the write(2) of an answer to its socket (the
    descriptor its command line names): a minute of speech is megabytes, more than the socket
    holds, so it writes for as long as the live stage takes them."""
    socket_fd = int(Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[3])
    end = time.monotonic() + within_s
    while time.monotonic() < end:
        call = Path(f"/proc/{pid}/syscall").read_text().split()
        if call[0] == str(WRITE_SYSCALL) and int(call[1], 16) == socket_fd:
            os.kill(pid, signal.SIGSTOP)
            return
        time.sleep(0.0005)
    raise AssertionError("the speech preparer never wrote an answer")


def test_a_preparer_stopped_in_the_middle_of_its_answer_does_not_stop_the_live_stage(live_stage, long_speech):
    """The preparer, a time-shared process far below the live stage, stopped while it writes a
    minute of speech (4.5 MB) to the live stage: the live stage's loop goes on (its poses keep
    coming) and takes the answer once the preparer goes on. Judged by the poses, not by how
    long anything took. Before, the loop read each answer whole (`Connection.recv`) and waited
    inside it for as long as the preparer was stopped (no pose for the whole stop)."""
    process, _ = live_stage
    thread, answer = _prepare_in_background(process, long_speech)
    preparer = _preparer_pid(process)
    try:
        _stop_in_its_answer(preparer)
        poses_before = process.poses.qsize()
        time.sleep(STOPPED_S)
        poses_while_stopped = process.poses.qsize() - poses_before
        answered_while_stopped = not thread.is_alive()
    finally:
        os.kill(preparer, signal.SIGCONT)
    thread.join(timeout=300)
    assert not answered_while_stopped  # stopped in the middle of its answer
    assert poses_while_stopped > 0
    assert "speech" in answer, answer.get("error")
    positions, speaking, samples, rate = answer["speech"]
    assert positions.shape[0] == pytest.approx(samples.size / rate * process.fps, abs=2)  # the whole file


def test_a_stopped_live_stage_still_trips_the_watchdog_while_a_speak_request_is_prepared(live_stage, long_speech):
    process, watchdog = live_stage
    thread, answer = _prepare_in_background(process, long_speech)
    preparer = _preparer_pid(process)
    os.kill(preparer, signal.SIGSTOP)  # the request stays in preparation throughout
    try:
        time.sleep(0.5)
        assert watchdog.stalled() == []
        assert holds_while_stopped(process.pid, lambda: watchdog.stalled() == ["model"], 3.0)
    finally:
        os.kill(preparer, signal.SIGCONT)
    thread.join(timeout=300)
    assert "speech" in answer, answer.get("error")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _post(port: int, path: str, body: dict, timeout_s: float) -> tuple[int, dict]:
    request = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}",
        data=json.dumps(body).encode(),
        method="POST",
        headers={"Content-Type": "application/json"},
    )
    try:
        with urllib.request.urlopen(request, timeout=timeout_s) as reply:
            return reply.status, json.loads(reply.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def test_a_long_speak_request_through_the_api_never_rests_a_live_microphone_run(
    pulse_env,
    model_path,  # noqa: F811
    long_speech,
    tmp_path,
):
    port = _free_port()
    config = tmp_path / "speak.toml"
    config.write_text(f"[api]\nspeak_dirs = [{json.dumps(str(long_speech.parent))}]\n")
    daemon = Daemon(
        pulse_env, "--model", str(model_path), "--config", str(config), "--api-port", str(port), "--duration", "300"
    )
    with reaped(daemon.process):
        assert daemon.wait_for_line("running: microphone 'pulse'", 60), "\n".join(daemon.lines[-30:])
        time.sleep(1.0)
        status, body = _post(port, "/speak", {"path": str(long_speech)}, timeout_s=240)
        assert status == 200, body
        assert body["duration_s"] == pytest.approx(soundfile.info(long_speech).duration, abs=0.1)
        time.sleep(1.0)
        assert not [line for line in daemon.lines if "model stalled" in line], "\n".join(daemon.lines[-30:])
        assert _post(port, "/shutdown", {}, timeout_s=10)[0] == 200
        assert daemon.finish(60) == 0, "\n".join(daemon.lines[-30:])
