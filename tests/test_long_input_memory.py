"""A long input costs the memory of a short one: `run --fast --input` reads the file a block at a
time, as `generate` and a live run's file source do, and speak mode (which prepares and plays an
utterance from memory) refuses a file past `UTTERANCE_MAX_SECONDS` from its header, in one line
naming the file and the fix, before reading it. Measured as the peak resident memory of a fresh
process (`resource.getrusage`), against the same command on a 10 s file; the hour-long file is a
sparse WAV (its samples a hole in the file: zeros, no disk)."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import pytest

from gesture_robot.errors import AudioError
from gesture_robot.model import load_model
from gesture_robot.runtime import speech_prep
from gesture_robot.runtime.model_process import ModelSpec
from gesture_robot.runtime.speech_prep import UTTERANCE_MAX_SECONDS, read_utterance, speech_reply
from gesture_robot.runtime.stage_messages import SpeechError

RATE = 16000
#: How much more a fresh process may hold at its peak for the hour-long file than for the 10 s one
#: (MB): read whole, the hour's samples alone are 230 MB of float32 (115 MB as 16-bit PCM).
EXTRA_MB_ALLOWED = 40

#: Runs the command line in this process, then prints its peak resident memory (ru_maxrss, KiB on Linux).
PEAK_RSS = """
import resource, sys
from gesture_robot.cli import main
status = main(sys.argv[1:])
print("peak_kib", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
sys.exit(status)
"""


def sparse_wav(path: Path, seconds: float) -> Path:
    """A mono 16-bit WAV of `seconds` of silence whose samples are a hole in the file (no disk used)."""
    data_bytes = int(seconds * RATE) * 2
    header = b"RIFF" + struct.pack("<I", 36 + data_bytes) + b"WAVE"
    header += b"fmt " + struct.pack("<IHHIIHH", 16, 1, 1, RATE, RATE * 2, 2, 16)
    header += b"data" + struct.pack("<I", data_bytes)
    with open(path, "wb") as out:
        out.write(header)
        out.truncate(len(header) + data_bytes)
    return path


def peak_mb(*args: str) -> float:
    done = subprocess.run(
        [sys.executable, "-c", PEAK_RSS, *args], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return int(done.stdout.split("peak_kib")[-1]) / 1024


@pytest.mark.slow
def test_a_fast_run_of_an_hour_long_input_holds_what_a_short_one_does(tmp_path: Path) -> None:
    run = ("--sim", "--fast", "--duration", "1", "--api-port", "0", "--input")
    short = peak_mb(*run, str(sparse_wav(tmp_path / "short.wav", 10.0)))
    long = peak_mb(*run, str(sparse_wav(tmp_path / "long.wav", 3600.0)))
    assert long - short < EXTRA_MB_ALLOWED, f"{long:.0f} MB at its peak for an hour, {short:.0f} MB for 10 s"


def test_the_speech_preparer_answers_a_file_past_the_utterance_limit_with_one_line(tmp_path: Path) -> None:
    hour = sparse_wav(tmp_path / "hour.wav", 3600.0)
    answer = speech_reply(load_model("demo_model"), ModelSpec(None), 7, str(hour))
    assert isinstance(answer, SpeechError) and answer.request == 7, answer
    message = answer.message
    assert "\n" not in message and "hour.wav" in message and "run --input" in message, message
    assert f"{UTTERANCE_MAX_SECONDS / 60:.0f} min" in message and "60.0 min long" in message, message


def test_a_speak_file_inside_the_limit_is_read_whole(tmp_path: Path) -> None:
    samples, rate = read_utterance(sparse_wav(tmp_path / "short.wav", 3.0))
    assert rate == RATE and samples.size == 3 * RATE and not samples.any()


def test_a_speak_file_without_a_length_in_its_header_is_refused_once_read_past_the_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An AAC file (decoded by ffmpeg, whose stream gives no length) is counted as it is read."""
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    monkeypatch.setattr(speech_prep, "UTTERANCE_MAX_SECONDS", 2.0)
    path = tmp_path / "tone.m4a"
    subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-f", "lavfi", "-i", "sine=frequency=220:duration=12"]
        + ["-c:a", "aac", str(path)],
        check=True,
        timeout=60,
    )
    with pytest.raises(AudioError) as refused:
        read_utterance(path)
    assert "\n" not in str(refused.value) and "tone.m4a" in str(refused.value) and "longer than" in str(refused.value)
