"""`/speak` with a transcript: its alignment runs on a thread of its own from the moment the
request comes, beside the poses' preparation (it used to start after them, on the request's own
thread), and its words' gestures are laid over the poses; a transcript of another text leaves
the poses exactly the model's."""

from __future__ import annotations

import logging
import threading

import numpy as np
import soundfile

from gesture_robot.runtime.say import DaemonWords

TEXT = "The train leaves at nine, so you should hurry now."
OTHER = "Nobody here knows the weather of tomorrow morning."


def _aligning_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("transcript-align")]


def test_the_transcript_is_aligned_beside_the_preparation_and_its_gestures_laid_over(default_model, tmp_path, caplog):
    from gesture_robot.audio.vad import speech_per_frame
    from gesture_robot.words.tts import synthesize

    utterance = synthesize(TEXT, "espeak-ng:en-us")
    wav = tmp_path / "said.wav"
    soundfile.write(wav, utterance.samples, utterance.sample_rate)
    words = DaemonWords(None, tuple(default_model.joint_names), default_model.fps)
    try:
        before = set(_aligning_threads())
        layer = words.transcript_layer(wav, TEXT, "said.wav")
        other = words.transcript_layer(wav, OTHER, "said.wav")
        # The alignment is under way on a thread of its own before any pose exists.
        assert set(_aligning_threads()) - before
        samples, rate = soundfile.read(wav, dtype="float32")
        positions = default_model.generate(samples, rate)
        speaking = speech_per_frame(samples, rate, positions.shape[0], default_model.fps)
        with caplog.at_level(logging.INFO, logger="gesture_robot.words.plan"):
            laid, _ = layer(positions, speaking, samples, rate)
            unchanged, _ = other(positions, speaking, samples, rate)
    finally:
        words.close()
    assert "open_hand_to_listener on 'you'" in caplog.text
    assert not np.allclose(laid, positions)  # the words' gestures are in the poses
    assert "the transcript does not match said.wav" in caplog.text
    np.testing.assert_array_equal(unchanged, positions)
