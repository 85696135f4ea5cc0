"""Say starts its sound from the first part of the utterance: those poses are the whole
utterance's first frames (the model looks no further), the rest joins while it plays, and a rest
that comes late is never played late (the robot holds, then goes on from what is heard)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile
from test_live_audio import pulse_env, skip_unless_pulse_output_here  # noqa: F401  (pulse_env: a module fixture)

from gesture_robot.runtime.model_process import ModelSpec
from gesture_robot.runtime.speech_prep import FIRST_PART_S, first_part_of

TEXT = "The train leaves at nine, so you should hurry now, because nobody will wait for us there."


@pytest.fixture(scope="module")
def utterance():
    from gesture_robot.words.tts import synthesize

    return synthesize(TEXT)


def test_the_first_part_is_the_whole_utterances_first_frames(default_model, utterance):
    from gesture_robot.audio.vad import speech_per_frame_with

    spec = ModelSpec(None)
    samples, rate = utterance.samples, utterance.sample_rate
    whole = default_model.generate(samples, rate, spec.analysis_phases)
    whole_speaking = speech_per_frame_with(spec, samples, rate, whole.shape[0], default_model.fps)
    kind, positions, speaking, _, _ = first_part_of(default_model, spec, samples, rate, FIRST_PART_S, "test")
    n = round(FIRST_PART_S * default_model.fps)
    assert kind == "speech_first" and positions.shape[0] == n < whole.shape[0]
    # Equal up to float32 rounding (the matrix products over a shorter signal sum in another order).
    np.testing.assert_allclose(positions, whole[:n], rtol=1e-5, atol=1e-4 * np.abs(whole).max())
    np.testing.assert_array_equal(speaking, whole_speaking[:n])


def test_an_utterance_shorter_than_the_first_part_and_its_lookahead_is_all_first_part(default_model, utterance):
    short = utterance.samples[: int(1.0 * utterance.sample_rate)]
    kind, positions, _, samples, _ = first_part_of(
        default_model, ModelSpec(None), short, utterance.sample_rate, 1.5, "t"
    )
    assert kind == "speech" and positions.shape[0] == default_model.generate(short, utterance.sample_rate).shape[0]
    assert samples.size == short.size


def _tone_on_pulse(tmp_path: Path, seconds: float, rate: int = 16000) -> Path:
    """A tone of `seconds` to say through the null sink; skips where this process's PortAudio has
    no 'pulse' device to play it on."""
    skip_unless_pulse_output_here()
    wav = tmp_path / "tone.wav"
    soundfile.write(wav, (0.1 * np.sin(np.arange(int(seconds * rate)) * 0.1)).astype(np.float32), rate)
    return wav


def _numbered_frames(frames: int) -> np.ndarray:
    """(frames, 1, 3) poses, each carrying its frame's index in its first coordinate through the
    retargeting (the tests' retargeters keep it as the angle)."""
    positions = np.zeros((frames, 1, 3))
    positions[:, 0, 0] = np.arange(frames)
    return positions


class _Targets:
    """What `SpeakMode.feed` hands poses to: each offered frame's index (its angle) and heard time."""

    t0_s = None
    telemetry = None

    def __init__(self):
        self.offered: list[tuple[int, float, float]] = []  # (frame, heard at, offered at)

    def offer_target(self, angles, speaking, captured_s, heard_s) -> None:
        self.offered.append((int(angles[0]), heard_s, time.monotonic()))


def test_a_late_rest_is_never_played_late_and_the_utterance_goes_on_from_what_is_heard(pulse_env, tmp_path):  # noqa: F811
    from gesture_robot.runtime.speak import SpeakMode

    fps, seconds, first_frames = 20.0, 3.0, 10
    wav = _tone_on_pulse(tmp_path, seconds)
    frames = int(seconds * fps)
    positions = _numbered_frames(frames)
    release = threading.Event()

    def prepare_in_parts(path, first_part_s):
        samples, got_rate = soundfile.read(path, dtype="float32")

        def rest():
            release.wait(10.0)  # the test decides when the rest comes: after the first part ran out
            return positions, np.ones(frames, bool)

        return (positions[:first_frames], np.ones(first_frames, bool), samples, got_rate), rest

    speaker = SpeakMode(
        None, lambda p: p[:, :, 0].copy(), fps, "pulse", recorder=None, prepare_in_parts=prepare_in_parts
    )
    targets = _Targets()
    request = speaker.start(wav, first_part_s=first_frames / fps)
    assert request.duration_s == pytest.approx(seconds)
    released_at = {}

    def fed() -> bool:
        owns = speaker.feed(time.monotonic(), targets)
        heard = request.player.position_s(time.monotonic())
        if heard is not None and heard > first_frames / fps + 0.3 and not release.is_set():
            released_at["heard_s"] = heard
            release.set()
        return not owns

    end = time.monotonic() + 15.0
    while not fed() and time.monotonic() < end:
        time.sleep(0.005)  # a control cycle's pace
    assert time.monotonic() < end, "the utterance never finished"
    order = [k for k, _, _ in targets.offered]
    assert order[:first_frames] == list(range(first_frames))
    assert order == sorted(order) and len(set(order)) == len(order)  # in order, none twice
    resumed = order[first_frames]
    # The rest came while frame ~ released_at was heard: what was heard meanwhile is skipped...
    assert resumed >= int(released_at["heard_s"] * fps) - 1, (resumed, released_at)
    # ...and from there on every frame is played, to the end.
    assert order[first_frames:] == list(range(resumed, frames))
    assert request.complete and request.angles_rad.shape[0] == frames


def test_the_sound_starts_before_its_gestures_are_computed_and_every_frame_follows_in_order(pulse_env, tmp_path):  # noqa: F811
    """Say's sound starts before its first part's poses are prepared and retargeted (no frame is
    offered before the output clock has settled); they, then the rest, follow while it plays, on
    from the retargeter's last frame, and every frame reaches the control loop once, in order."""
    from gesture_robot.runtime.speak import SpeakMode

    fps, seconds, first_frames = 20.0, 2.5, 30
    wav = _tone_on_pulse(tmp_path, seconds)
    frames = int(seconds * fps)
    positions = _numbered_frames(frames)
    calls: list[tuple[int, ...]] = []  # the frames of each retargeting call, in call order
    held = threading.Event()  # the first part's poses wait until the sound has started

    def retarget(p):
        calls.append(tuple(int(k) for k in p[:, 0, 0]))
        return p[:, :, 0].copy()

    def prepare_in_parts(path, first_part_s):
        held.wait(10.0)
        samples, got_rate = soundfile.read(path, dtype="float32")
        return (positions[:first_frames], np.ones(first_frames, bool), samples, got_rate), lambda: (
            positions,
            np.ones(frames, bool),
        )

    speaker = SpeakMode(None, retarget, fps, "pulse", recorder=None, prepare_in_parts=prepare_in_parts)
    request = speaker.start(wav, first_part_s=first_frames / fps)
    # The sound is started (start returned, its stream running) with no pose computed yet.
    assert speaker.current is request and calls == [] and request.angles_rad.shape[0] == 0
    assert not request.complete
    held.set()
    targets = _Targets()
    end = time.monotonic() + 15.0
    while speaker.feed(time.monotonic(), targets) and time.monotonic() < end:
        time.sleep(0.005)
    assert time.monotonic() < end, "the utterance never finished"
    assert [k for call in calls for k in call] == list(range(frames))  # on from the last frame, each once
    # Nothing held back, skipped or twice (the last frames may go unoffered where the player
    # finishes first: its callbacks run ahead of what is heard, the more so the busier the machine).
    order = [k for k, _, _ in targets.offered]
    assert order == list(range(len(order))) and len(order) > first_frames, order
    assert request.complete and not request.starved


def test_a_newer_utterance_stops_the_retargeting_of_the_one_it_replaces(pulse_env, tmp_path):  # noqa: F811
    """The retargeter goes on from its last frame, so once a newer say has started, no frame of
    the utterance it replaced is retargeted any more."""
    from gesture_robot.runtime.speak import SpeakMode

    fps, seconds, first_frames = 20.0, 2.0, 10
    wav = _tone_on_pulse(tmp_path, seconds)
    frames = int(seconds * fps)
    calls: list[set[int]] = []  # which utterances each retargeting call had frames of
    in_rest, released = threading.Event(), threading.Event()  # the first utterance's rest
    utterances = iter((1, 2))

    def retarget(p):
        calls.append(set(p[:, 0, 1].astype(int)))
        return p[:, :, 0].copy()

    def prepare_in_parts(path, first_part_s):
        samples, got_rate = soundfile.read(path, dtype="float32")
        number = next(utterances)
        positions = _numbered_frames(frames)
        positions[:, 0, 1] = number

        def rest():
            if number == 1:
                in_rest.set()
                released.wait(10.0)
            return positions, np.ones(frames, bool)

        return (positions[:first_frames], np.ones(first_frames, bool), samples, got_rate), rest

    speaker = SpeakMode(None, retarget, fps, "pulse", recorder=None, prepare_in_parts=prepare_in_parts)
    first = speaker.start(wav, first_part_s=first_frames / fps)
    assert in_rest.wait(10.0)  # the first part retargeted, the rest being computed
    second = speaker.start(wav, first_part_s=first_frames / fps)
    released.set()
    end = time.monotonic() + 10.0
    while not (first.complete and second.complete) and time.monotonic() < end:
        time.sleep(0.01)
    speaker.stop()
    assert first.complete and second.complete
    assert calls[0] == {1} and all(call == {2} for call in calls[1:]), calls  # the first: its first part alone
    assert first.angles_rad.shape[0] == first_frames and second.angles_rad.shape[0] == frames
