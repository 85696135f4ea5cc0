"""The main job end to end: `gesture-robot --sim --input FILE [--fast] --record OUT.npz`.

Real parts throughout: espeak-ng speech, the feature extractor, the model (the shipped demo
model, else the authors' published one imported from the reference folder), the retargeter, the
safety layer and the MuJoCo robot. Every limit is checked from the --record file alone.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile
from cli_helpers import cli_flags

from gesture_robot.audio import load_audio
from gesture_robot.config import load_config
from gesture_robot.runtime.recorder import limit_ratios, load_record  # noqa: F401  (load_record: used by other tests too)

SPEECH_RATE = 16000
SENTENCE = "When I talk about the robot, I move my hands to show how big it is."


@pytest.fixture(scope="session")
def model_path(tmp_path_factory, request) -> Path:
    """The shipped demo model, else the authors' model imported once per session."""
    from gesture_robot.model import DEFAULT_MODEL_PATH

    if DEFAULT_MODEL_PATH.exists():
        return DEFAULT_MODEL_PATH
    return request.getfixturevalue("iva19_model_path")


def espeak(text: str, path: Path) -> np.ndarray:
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng not installed (apt-get install espeak-ng)")
    subprocess.run(["espeak-ng", "-w", str(path), text], check=True, capture_output=True)
    samples, _ = load_audio(path, SPEECH_RATE)
    loud = np.flatnonzero(np.abs(samples) > 0.01)
    return samples[loud[0] : loud[-1] + 1]


@pytest.fixture(scope="session")
def speech_wav(tmp_path_factory) -> tuple[Path, list[tuple[float, float]]]:
    """1 s silence, a sentence, 3 s silence, the sentence again, 1 s silence; and the spans
    (start_s, end_s) where speech is."""
    folder = tmp_path_factory.mktemp("speech")
    sentence = espeak(SENTENCE, folder / "sentence.wav")
    silence = lambda s: np.zeros(int(s * SPEECH_RATE), dtype=np.float32)  # noqa: E731
    parts = [silence(1.0), sentence, silence(3.0), sentence, silence(1.0)]
    spans, t = [], 0.0
    for part in parts:
        if part.any():
            spans.append((t, t + part.size / SPEECH_RATE))
        t += part.size / SPEECH_RATE
    path = folder / "speech_pauses.wav"
    soundfile.write(path, np.concatenate(parts), SPEECH_RATE)
    return path, spans


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gesture_robot", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**__import__("os").environ, "MUJOCO_GL": "egl"},
    )


def assert_limits_held(record: dict, tolerance: float = 1e-6) -> None:
    """Position, velocity, acceleration and jerk of every command that left within the recorded
    limits, at the times the limiter bounded them for (`recorder.limit_ratios`)."""
    assert np.all(np.isfinite(record["commanded"]))
    ratios = limit_ratios(record)
    assert ratios["position"] <= tolerance, ratios
    for key in ("velocity", "acceleration", "jerk"):
        assert ratios[key] <= 1 + 1e-3, f"{key}: reached {ratios[key]:.4f} of the limit"


@pytest.fixture(scope="module")
def fast_record(tmp_path_factory, model_path, speech_wav) -> tuple[dict, list[tuple[float, float]], str]:
    wav, spans = speech_wav
    out = tmp_path_factory.mktemp("run") / "fast.npz"
    done = run_cli("-v", *cli_flags(sim=True, input=wav, fast=True, model=model_path, record=out, api_port=0))
    assert done.returncode == 0, done.stderr[-3000:]
    return load_record(out), spans, done.stderr


def test_fast_run_records_every_key_the_issue_names(fast_record):
    record, spans, _ = fast_record
    for key in (
        "t",
        "joint_names",
        "commanded",
        "sent",
        "sent_t",
        "limited_t",
        "present",
        "present_t",
        "pos_min",
        "pos_max",
        "vel_max",
        "acc_max",
        "jerk_max",
        "reseed",
    ):
        assert key in record, key
    assert record["sent"].all() and np.isfinite(record["sent_t"]).all()
    n = record["commanded"].shape[1]
    assert record["joint_names"].shape == (n,) and record["present"].shape == record["commanded"].shape
    # One row a control period for the whole file (speech + 2 s flush) plus the final blend to rest.
    assert np.allclose(np.diff(record["t"]), load_config().control.control_period_s)
    assert record["t"][-1] >= spans[-1][1]
    assert np.isfinite(record["present"]).mean() > 0.99  # the simulated bus reports every cycle


def test_fast_run_holds_every_limit(fast_record):
    assert_limits_held(fast_record[0])


def _edges(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    change = np.diff(flags.astype(int))
    return np.flatnonzero(change == 1) + 1, np.flatnonzero(change == -1) + 1


def test_speech_activity_follows_the_audio_one_lookahead_late(fast_record):
    record, spans, _ = fast_record
    t, speaking = record["t"], record["speaking"]
    onsets, offsets = _edges(speaking)
    assert len(onsets) == len(spans) == 2, f"speech switched on at {t[onsets]} s for spans {spans}"
    delays = t[onsets] - np.array([s for s, _ in spans])
    # Each pose carries the speech activity of its own frame, and leaves the model one lookahead
    # (1.5 s for the published model) plus the feature extractor's latency after its audio.
    assert np.all(delays > 0) and np.all(delays < 3.5), delays
    durations = t[offsets] - t[onsets]
    # On for the sentence (+ the 0.6 s hang-over), within 0.5 s.
    expected = np.array([e - s for s, e in spans]) + 0.6
    assert np.all(np.abs(durations - expected) < 0.5), (durations, expected)


def test_arms_move_during_speech_and_rest_in_the_pause(fast_record):
    record, spans, _ = fast_record
    q, speaking = record["commanded"], record["speaking"]
    names = list(record["joint_names"])
    arms = [names.index(j) for j in ("LShoulderPitch", "RShoulderPitch", "LElbowRoll", "RElbowRoll")]
    from gesture_robot.description import load_robot

    rest = load_robot("nao_sim").rest_pose
    onsets, offsets = _edges(speaking)
    during = np.zeros_like(speaking)
    during[onsets[0] + 50 : offsets[0]] = True  # after the 0.5 s blend into gestures
    pause = np.zeros_like(speaking)
    pause[offsets[0] + 100 : onsets[1]] = True  # 1 s after speech ended: blended to rest
    motion_during = np.ptp(q[during][:, arms], axis=0).max()
    offset_in_pause = np.abs(q[pause][:, arms] - rest[arms]).max()
    assert pause.sum() > 100, "the test file must have a pause of more than 1 s"
    assert motion_during > 0.1, f"arms moved only {motion_during:.3f} rad during speech"
    assert offset_in_pause < 0.01, f"arms {offset_in_pause:.3f} rad from rest in the pause"
    assert np.abs(q[-1] - rest).max() < 0.01  # ends at rest


def test_idle_breathe_sways_gently_in_silence_within_every_limit(tmp_path, model_path, speech_wav):
    out = tmp_path / "idle.npz"
    done = run_cli(
        *cli_flags(sim=True, input=speech_wav[0], fast=True, model=model_path, record=out, api_port=0, idle="breathe")
    )
    assert done.returncode == 0, done.stderr[-3000:]
    record = load_record(out)
    assert_limits_held(record)
    from gesture_robot.description import load_robot

    rest = load_robot("nao_sim").rest_pose
    speaking = record["speaking"]
    onsets, offsets = _edges(speaking)
    pause = slice(offsets[0] + 100, onsets[1])  # silence after the first sentence
    sway = np.abs(record["commanded"][pause] - rest).max(axis=0)
    assert 0.01 < sway.max() <= 0.045, sway  # visible, but a few hundredths of a radian
