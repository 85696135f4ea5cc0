"""The model watchdog with the authors' bursty model (iva19_trinity: one Praat call per 0.5 s
segment, holding the GIL): live from a file in real time it must never rest the robot while the
child is healthy, and a child that stops (SIGSTOP: truly stuck) must still trip it."""

from __future__ import annotations

import queue
import time

import numpy as np
import pytest
import soundfile
from e2e_helpers import holds_while_stopped, wait_for

from gesture_robot.paths import resolve_model
from gesture_robot.runtime.clocks import MonotonicClock
from gesture_robot.runtime.model_process import ModelProcess, ModelSpec, SourceSpec, model_stall_limit_s
from gesture_robot.runtime.watchdog import Watchdog
from tests.test_daemon import espeak, model_path, run_cli  # noqa: F401  (session fixture)

pytestmark = pytest.mark.slow
MARGIN_S = 0.2  # config/default.toml [watchdog] model_stall_seconds


@pytest.fixture(scope="module")
def speech_file(tmp_path_factory) -> str:
    """About 4 s of continuous espeak-ng speech (no pause: speech is present throughout)."""
    folder = tmp_path_factory.mktemp("speech")
    sentence = espeak("When I talk about the robot, I move my hands to show how big it is.", folder / "s.wav")
    path = folder / "continuous.wav"
    soundfile.write(path, np.concatenate([sentence, sentence]), 16000)
    return str(path)


def test_iva19_limit_is_the_recipe_segment_plus_the_margin():
    from gesture_robot.model import load_model

    recipe = load_model("iva19_trinity").recipe
    assert recipe.streaming_twin().work_period_seconds == recipe.prosody.segment_seconds == 0.5
    assert model_stall_limit_s(MARGIN_S, recipe.streaming_twin().work_period_seconds) == pytest.approx(0.7)


def test_the_stages_silence_before_go_is_not_a_stall(model_path, speech_file):  # noqa: F811
    """Between "ready" and Go the child sends nothing: it waits for the daemon, which sets up its
    bus and control loop meanwhile (0.36-0.41 s at load 7-11, where every start of
    test_speak_during_live's API daemon logged "model stalled" at the control loop's first
    cycle, 3 runs of 7). The stage is watched from Go: here Go comes later than the limit after
    "ready" (an injected wait), and the watchdog sees no stall at it (before: "model")."""
    watchdog = Watchdog(MonotonicClock(), {})
    poses: queue.Queue = queue.Queue(maxsize=20000)
    process = ModelProcess(
        ModelSpec(str(model_path)), SourceSpec(input_path=speech_file), poses, watchdog, stall_margin_s=MARGIN_S
    )
    process.start()
    try:
        time.sleep(process.stall_limit_s + 0.1)  # the daemon's set-up, longer than the limit
        process.go()
        assert watchdog.stalled() == []
    finally:
        process.stop()


def test_live_iva19_run_never_rests_for_a_model_stall(speech_file):
    done = run_cli(
        "--sim",
        "--no-viewer",
        "--input",
        speech_file,
        "--model",
        "iva19_trinity",
        "--duration",
        "5",
        "--api-port",
        "0",
        timeout=180,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "model stalled" not in done.stderr, done.stderr[-3000:]


def test_a_stopped_model_child_trips_the_watchdog(speech_file):
    watchdog = Watchdog(MonotonicClock(), {})
    process = ModelProcess(
        ModelSpec(str(resolve_model("iva19_trinity"))),
        SourceSpec(input_path=speech_file, trailing_silence_s=0.0),
        queue.Queue(maxsize=400),
        watchdog,
        stall_margin_s=MARGIN_S,
    )
    process.start()
    try:
        assert process.stall_limit_s == pytest.approx(0.7)
        process.go()
        time.sleep(1.0)
        # Beating (a loaded machine may hold the stage up a moment after it starts; it recovers).
        assert wait_for(lambda: watchdog.stalled() == [], 30.0)
        assert holds_while_stopped(process.pid, lambda: watchdog.stalled() == ["model"], 3.0)
    finally:
        process.stop()
