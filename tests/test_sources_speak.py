"""Speak mode through a real output stream (PulseAudio null sink): gestures computed with full
lookahead and played on the output stream's clock, so they start with the voice, not a
lookahead later."""

from __future__ import annotations

import base64
import subprocess
import time

import numpy as np
import pytest
import soundfile
from cli_helpers import gesture_robot_command
from test_daemon import SENTENCE, SPEECH_RATE, assert_limits_held, espeak, load_record, model_path  # noqa: F401
from test_live_audio import pulse_env, skip_unless_pulse_output_here  # noqa: F401  (pulse_env: a module fixture)

LEAD_SILENCE_S = 1.0


@pytest.mark.slow
def test_speak_mode_gestures_start_with_the_heard_voice(pulse_env, model_path, tmp_path):  # noqa: F811
    speech = espeak(SENTENCE, tmp_path / "sentence.wav")
    wav = tmp_path / "say.wav"
    soundfile.write(
        wav,
        np.concatenate(
            [np.zeros(int(LEAD_SILENCE_S * SPEECH_RATE), np.float32), speech, np.zeros(SPEECH_RATE, np.float32)]
        ),
        SPEECH_RATE,
    )
    record = tmp_path / "speak.npz"
    done = subprocess.run(
        gesture_robot_command("-v", sim=True, speak=wav, model=model_path, record=record, api_port=0, viewer=False),
        env={**pulse_env, "MUJOCO_GL": "egl"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "finished speaking" in done.stderr
    data = load_record(record)
    assert data["utterance_start_t"].size == 1
    onset_t = data["t"][np.flatnonzero(data["speaking"])[0]] - data["utterance_start_t"][0]
    # The voice starts LEAD_SILENCE_S into the file; the VAD needs 90 ms of it to switch on.
    assert LEAD_SILENCE_S - 0.05 <= onset_t <= LEAD_SILENCE_S + 0.3, onset_t
    speaking_s = data["speaking"].sum() * float(data["control_period_s"])
    assert abs(speaking_s - (speech.size / SPEECH_RATE + 0.6)) < 0.4  # + the 0.6 s hang-over
    assert np.ptp(data["commanded"][data["speaking"]], axis=0).max() > 0.1
    assert_limits_held(data)


class _Targets:
    """What `SpeakMode.feed` hands poses to (the control loop's `offer_target`, its `t0_s` and
    console `telemetry`), the poses kept as a list."""

    t0_s = None
    telemetry = None

    def __init__(self):
        self.offered: list[bool] = []

    def offer_target(self, angles, speaking, captured_s, heard_s) -> None:
        self.offered.append(speaking)


def test_a_finished_utterance_closes_its_speaker_stream(pulse_env, tmp_path):  # noqa: F811
    """A stream left running once its player is dropped calls back into freed memory (an abort
    in PortAudio's callback thread at a later garbage collection): finishing closes it."""
    from e2e_helpers import wait_for

    from gesture_robot.runtime.speak import SpeakMode

    skip_unless_pulse_output_here()
    # 1 s, not 0.3: a test thread descheduled for longer than the utterance (seen at load 15-19)
    # polled it first after it had ended, and no pose had been offered.
    fps, seconds = 20.0, 1.0
    wav = tmp_path / "short.wav"
    soundfile.write(wav, np.zeros(int(seconds * SPEECH_RATE), np.float32), SPEECH_RATE)
    frames = int(seconds * fps)
    prepare = lambda path: (None, np.ones(frames, bool), *soundfile.read(path, dtype="float32"))  # noqa: E731
    speaker = SpeakMode(prepare, lambda positions: np.zeros((frames, 14)), fps, "pulse", recorder=None)
    request = speaker.start(wav)
    targets = _Targets()
    assert wait_for(lambda: not speaker.feed(0.0, targets), 10.0), "the utterance never finished"
    assert targets.offered, "no pose was offered while it played"
    assert wait_for(lambda: request.player._stream is None, 5.0), "the finished speaker stream is still open"


def test_a_said_file_shows_its_hands_and_level_on_the_console(pulse_env, tmp_path):  # noqa: F811
    """The console's pose ring gets the said utterance's skeleton and audio level, frame by frame,
    as live poses do (the hands' plot used to pause while a file was said)."""
    from e2e_helpers import wait_for

    from gesture_robot.runtime.speak import SpeakMode
    from gesture_robot.runtime.telemetry import Telemetry

    skip_unless_pulse_output_here()
    fps, seconds = 20.0, 0.5
    frames = int(seconds * fps)
    tone = 0.1 * np.sin(2 * np.pi * 220 * np.arange(int(seconds * SPEECH_RATE)) / SPEECH_RATE)
    wav = tmp_path / "tone.wav"
    soundfile.write(wav, tone.astype(np.float32), SPEECH_RATE)
    # joints: left hand, right hand, hips, spine; the hands rise 1 per frame (left) and stay at 2 (right)
    positions = np.zeros((frames, 4, 3), np.float32)
    positions[:, 0, 2] = np.arange(frames)
    positions[:, 1, 2] = 2.0
    positions[:, 3, 2] = 1.0
    prepare = lambda path: (positions, np.ones(frames, bool), *soundfile.read(path, dtype="float32"))  # noqa: E731
    speaker = SpeakMode(prepare, lambda p: np.zeros((frames, 2)), fps, "pulse", recorder=None)
    targets = _Targets()
    targets.t0_s = 0.0
    targets.telemetry = Telemetry(n_joints=2, control_period_s=0.01, frame_fps=fps, hand_rows=(0, 1, 2, 3))
    speaker.start(wav)
    assert wait_for(lambda: not speaker.feed(time.monotonic(), targets), 10.0), "the utterance never finished"
    block = targets.telemetry.read(0, 0)["poses"]
    assert block["rows"] == frames
    heights = np.frombuffer(base64.b64decode(block["hand_height"]), dtype="<f4").reshape(-1, 2)
    np.testing.assert_allclose(heights, np.stack([np.arange(frames), np.full(frames, 2.0)], axis=1))
    levels = np.frombuffer(base64.b64decode(block["audio_level_db"]), dtype="<f4")
    np.testing.assert_allclose(levels, 20 * np.log10(0.1 / np.sqrt(2)), atol=0.5)  # a 0.1 sine: -23 dBFS
