"""`gesture-robot synth-corpus`: real WAV + BVH files whose motion follows the speech."""

from __future__ import annotations

import filecmp
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from cli_helpers import cli_flags
from corpus_helpers import read_corpus_info, speech_mask

from gesture_robot.audio import RECIPES
from gesture_robot.cli import main
from gesture_robot.errors import AudioError, ConfigError
from gesture_robot.motion.bvh import parse_bvh
from gesture_robot.motion.dataset import discover_pairs, load_motion, load_takes
from gesture_robot.motion.speech_events import SpeechEvents, speech_events
from gesture_robot.motion.synth_corpus import write_corpus
from gesture_robot.motion.synth_gestures import GestureStyle, gesture_frames
from gesture_robot.motion.synth_voice import engine_available, synth_speech
from gesture_robot.motion.trinity_skeleton import TRINITY_JOINT_NAMES, channel_columns, trinity_joints

SECONDS = 12.0
FPS = 20.0
WRISTS = ("RightHand", "LeftHand")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("corpus")
    write_corpus(folder, takes=2, seconds=SECONDS, seed=0, voice="synthetic", progress=False)
    return folder


@pytest.fixture(scope="module")
def motions(corpus: Path) -> dict[str, np.ndarray]:
    """Per take (T, 46, 3) positions at 20 fps."""
    return {p.name: load_motion(p.bvh_path, FPS)[0] for p in discover_pairs(corpus)}


def _joint(name: str) -> int:
    return TRINITY_JOINT_NAMES.index(name)


def _distance_to_speech(intervals: list[list[float]], times_s: np.ndarray) -> np.ndarray:
    gaps = [np.maximum(np.maximum(start - times_s, times_s - end), 0.0) for start, end in intervals]
    return np.min(gaps, axis=0)


def _rest_frames(take, times_s: np.ndarray) -> np.ndarray:
    """Frames of pauses longer than the speaker's gesture-unit gap, after the longest retraction
    (0.15 + 0.6 x tempo s) and before the earliest preparation (0.35 x tempo s; synth_phases)."""
    style = take.gesture_style
    rest = np.zeros(len(times_s), dtype=bool)
    for (_, end), (start, _) in zip(take.speech_intervals_s, take.speech_intervals_s[1:]):
        if start - end > style["unit_gap_s"]:
            rest |= (times_s > end + 0.15 + 0.6 * style["tempo"]) & (times_s < start - 0.35 * style["tempo"])
    return rest


def _wrist_speed_cm_s(positions: np.ndarray) -> np.ndarray:
    """(T - 1,) mean speed of the two wrists between consecutive 20 fps frames."""
    wrists = positions[:, [_joint(w) for w in WRISTS]]
    return np.linalg.norm(np.diff(wrists, axis=0), axis=2).mean(axis=1) * FPS


def test_corpus_is_wav_and_bvh_pairs_on_the_trinity_skeleton(corpus: Path) -> None:
    pairs = discover_pairs(corpus)
    assert [p.name for p in pairs] == ["synth_000", "synth_001"]
    for pair in pairs:
        info = sf.info(pair.audio_path)
        bvh = parse_bvh(pair.bvh_path)
        assert (info.samplerate, info.channels, info.subtype) == (22050, 1, "PCM_16")
        assert bvh.joint_names == TRINITY_JOINT_NAMES and bvh.fps == pytest.approx(60.0)
        assert info.duration == pytest.approx(SECONDS) and bvh.duration_s == pytest.approx(SECONDS, abs=1 / 60)
    assert (corpus / "manifest.csv").read_text().splitlines()[1] == "synth_000,synth_000.wav,synth_000.bvh"
    assert [p.name for p in discover_pairs(corpus / "manifest.csv")] == ["synth_000", "synth_001"]


def test_same_seed_gives_identical_files_independent_of_take_count(corpus: Path, tmp_path: Path) -> None:
    write_corpus(tmp_path / "again", takes=1, seconds=SECONDS, seed=0, voice="synthetic", progress=False)
    write_corpus(tmp_path / "other", takes=1, seconds=SECONDS, seed=1, voice="synthetic", progress=False)
    for suffix in (".wav", ".bvh"):
        assert filecmp.cmp(corpus / f"synth_000{suffix}", tmp_path / "again" / f"synth_000{suffix}", shallow=False)
        assert not filecmp.cmp(corpus / f"synth_000{suffix}", tmp_path / "other" / f"synth_000{suffix}", shallow=False)


def test_hands_move_during_speech_and_rest_in_pauses(corpus: Path, motions: dict[str, np.ndarray]) -> None:
    info = read_corpus_info(corpus)
    speaking_speeds, resting_speeds = [], []
    for take in info.takes:
        positions = motions[take.name]
        times_s = np.arange(len(positions) - 1) / FPS + 0.5 / FPS
        speed = _wrist_speed_cm_s(positions)
        speaking_speeds.append(speed[speech_mask(info, take.name, times_s)])
        resting_speeds.append(speed[_rest_frames(take, times_s)])
    speaking, resting = np.concatenate(speaking_speeds), np.concatenate(resting_speeds)
    assert len(resting) >= 10, "the corpus must hold pauses long enough to rest in"
    assert speaking.mean() > 8.0  # cm/s while speaking
    assert resting.mean() < 0.5  # at rest in pauses
    assert speaking.mean() > 30 * resting.mean()


def test_rest_pose_has_arms_down_by_the_sides(motions: dict[str, np.ndarray]) -> None:
    rest = motions["synth_000"][0]  # every take starts in silence
    for side, sign in (("Right", 1.0), ("Left", -1.0)):
        shoulder, elbow, wrist = (rest[_joint(f"{side}{part}")] for part in ("Arm", "ForeArm", "Hand"))
        assert shoulder[1] - elbow[1] > 25 and shoulder[1] - wrist[1] > 45  # hanging down
        assert 12 < sign * wrist[0] < 35  # beside the hips
    np.testing.assert_allclose(rest[_joint("RightHand")] * [-1, 1, 1], rest[_joint("LeftHand")], atol=1e-3)


def test_speech_raises_both_hands_forward_into_gesture_space(corpus: Path, motions: dict[str, np.ndarray]) -> None:
    info = read_corpus_info(corpus)
    for wrist in WRISTS:
        lifts, forwards = [], []
        for take in info.takes:
            positions = motions[take.name]
            speaking = speech_mask(info, take.name, np.arange(len(positions)) / FPS)
            track = positions[:, _joint(wrist)]
            lifts.append(track[speaking, 1].max() - track[0, 1])
            forwards.append(track[0, 2] - track[speaking, 2].min())  # the body faces -Z
        assert max(lifts) > 15 and max(forwards) > 15, wrist


def test_beats_put_fast_strokes_on_stressed_syllables(corpus: Path, motions: dict[str, np.ndarray]) -> None:
    info = read_corpus_info(corpus)
    ratios = []
    for take in info.takes:
        positions = motions[take.name]
        vertical = np.abs(np.gradient(positions[:, [_joint(w) for w in WRISTS], 1], axis=0)).max(axis=1) * FPS
        times_s = np.arange(len(positions)) / FPS
        speaking = speech_mask(info, take.name, times_s)
        at_beats = vertical[np.round(np.array(take.beat_times_s) * FPS).astype(int)]
        ratios.append(at_beats.mean() / np.median(vertical[speaking]))
        assert len(take.beat_times_s) >= 4
    assert min(ratios) > 1.3


def test_head_nods_on_beats(corpus: Path) -> None:
    bvh = parse_bvh(corpus / "synth_000.bvh")
    info = read_corpus_info(corpus).takes[0]
    head_pitch = bvh.frames[:, channel_columns(bvh.joints)["Head"] + 1]  # ZXY: X is the second channel
    beat_frames = np.round(np.array(info.beat_times_s) * bvh.fps).astype(int) + 2
    assert head_pitch[beat_frames].mean() < head_pitch.mean() - 1.5  # nodding down (negative X) at beats
    assert head_pitch.min() < -3.0
    # The nod shows in the 46 joint positions too: the Head joint moves forward (-Z) of the Neck.
    positions = bvh.global_positions()
    head_forward = positions[:, _joint("Neck"), 2] - positions[:, _joint("Head"), 2]
    assert head_forward[beat_frames].mean() > np.median(head_forward) + 0.4  # cm


def test_beat_amplitude_follows_syllable_energy() -> None:
    joints = trinity_joints()
    elbow = channel_columns(joints)["RightForeArm"] + 2

    def elbow_track(strength: float) -> np.ndarray:
        events = SpeechEvents(
            speech_intervals_s=np.array([[1.0, 3.0]]),
            beat_times_s=np.array([2.0]),
            beat_strengths=np.array([strength]),
            envelope_db=np.full(400, -20.0),
            duration_s=4.0,
        )
        return gesture_frames(joints, events, 240, 60.0, np.random.default_rng(4), GestureStyle(structure="beats"))[
            :, elbow
        ]

    no_beat = elbow_track(0.0)
    strong, weak = np.abs(elbow_track(1.0) - no_beat).max(), np.abs(elbow_track(0.5) - no_beat).max()
    assert strong > 10.0
    assert strong / weak == pytest.approx(2.0, rel=1e-6)


def test_speech_events_find_the_phrases_of_the_synthetic_voice() -> None:
    audio = synth_speech(SECONDS, np.random.default_rng(9), voice="synthetic")
    events = speech_events(audio.clean, audio.sample_rate)  # the gestures follow the clean speech
    assert len(events.speech_intervals_s) == len(audio.phrase_intervals_s) >= 3
    for (start, end), (found_start, found_end) in zip(audio.phrase_intervals_s, events.speech_intervals_s):
        assert abs(found_start - start) < 0.05 and abs(found_end - end) < 0.1


@pytest.mark.skipif(not engine_available("espeak-ng"), reason="espeak-ng is not installed")
def test_espeak_voice_speaks_phrases_deterministically() -> None:
    first = synth_speech(8.0, np.random.default_rng(2), voice="espeak-ng")
    second = synth_speech(8.0, np.random.default_rng(2), voice="espeak-ng")
    assert first.voice == "espeak-ng" and len(first.phrase_intervals_s) >= 2
    np.testing.assert_array_equal(first.samples, second.samples)
    events = speech_events(first.samples, first.sample_rate)
    assert len(events.speech_intervals_s) >= len(first.phrase_intervals_s) and len(events.beat_times_s) >= 3


def test_corpus_loads_as_a_dataset(corpus: Path) -> None:
    loaded = load_takes(discover_pairs(corpus), RECIPES["mfcc"], progress=False)
    assert not loaded.rejected and len(loaded.takes) == 2
    for take in loaded.takes:
        assert take.positions.shape[1:] == (46, 3) and abs(take.n_frames - SECONDS * FPS) <= 2


def test_cli_writes_a_corpus_and_refuses_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    flags = cli_flags(takes=1, seconds=5, voice="synthetic", seed=3)
    assert main(["-q", "synth-corpus", str(tmp_path / "c"), *flags]) == 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == [
        "corpus.json",
        "manifest.csv",
        "synth_000.bvh",
        "synth_000.wav",
    ]
    assert "wrote 1 takes" in capsys.readouterr().out
    assert main(["synth-corpus", str(tmp_path / "d"), "--takes", "0"]) == 2
    assert "'--takes': must be at least 1" in capsys.readouterr().err


@pytest.mark.skipif(
    not (engine_available("espeak-ng") and engine_available("flite")), reason="needs espeak-ng and flite"
)
def test_cli_names_only_the_engines_the_speaker_patterns_leave(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    flags = cli_flags(takes=1, seconds=5, speakers="flite:*", augment=False)
    assert main(["-q", "synth-corpus", str(tmp_path / "c"), *flags]) == 0
    last_line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "voice flite)" in last_line and "espeak-ng" not in last_line, last_line
    assert read_corpus_info(tmp_path / "c").voice == "flite"


def test_unusable_output_folder_and_unknown_voice_are_clear_errors(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    with pytest.raises(ConfigError, match="cannot create the corpus folder"):
        write_corpus(blocker / "corpus", takes=1, seconds=5, voice="synthetic", progress=False)
    with pytest.raises(AudioError, match="unknown voice 'robot'"):
        write_corpus(tmp_path / "c", takes=1, seconds=5, voice="robot", progress=False)
