"""--delay-audio through a real sound server: the microphone comes back out of the speakers one
lookahead later (a beep played into the PulseAudio null sink, heard again after the delay).

Known limit: on ALSA through PulseAudio the capture callbacks come in bursts, and now and then
the copy of a short sound is lost (the delay line re-synchronises across it); the test gives
the beep up to three tries and reports every try when none is copied."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile
from test_daemon import model_path  # noqa: F401  (session fixture)
from test_live_audio import Daemon, start_private_server, stop_private_server


def _onsets_s(samples: np.ndarray, rate: int, threshold: float = 0.1) -> list[float]:
    """Start times of bursts louder than `threshold`, at least 0.2 s apart."""
    loud = np.flatnonzero(np.abs(samples) > threshold)
    onsets: list[float] = []
    for index in loud:
        if not onsets or index / rate - onsets[-1] > 0.2:
            onsets.append(index / rate)
    return onsets


def _heard(raw: Path) -> np.ndarray:
    """What the recorder has written so far (16-bit little-endian, mono), as floats."""
    data = raw.read_bytes()
    return np.frombuffer(data[: len(data) // 2 * 2], dtype="<i2").astype(np.float32) / 32768.0


def _wait_for_the_copy(raw: Path, rate: int, within_s: float) -> None:
    """Until the recording holds the beep and its copy (two onsets) and 0.1 s after the copy began,
    or `within_s` has passed (a lost copy: the caller tries again)."""
    end = time.monotonic() + within_s
    while time.monotonic() < end:
        heard = _heard(raw)
        onsets = _onsets_s(heard, rate)
        if len(onsets) >= 2 and heard.size / rate > onsets[1] + 0.1:
            return
        time.sleep(0.05)


@pytest.mark.slow
def test_delay_audio_replays_the_microphone_one_lookahead_later(model_path, tmp_path):  # noqa: F811
    env = start_private_server(tmp_path / "state")  # our own sink: the daemon's output feeds back into it
    try:
        daemon = Daemon(env, "--model", str(model_path), "--delay-audio", "--duration", "30")
        assert daemon.wait_for_line("running: microphone 'pulse'", 60), "\n".join(daemon.lines[-30:])
        assert daemon.wait_for_line("delivering audio", 10), "\n".join(daemon.lines[-30:])
        delay_line = next(line for line in daemon.lines if "--delay-audio" in line)
        delay_s = float(delay_line.split("delayed by")[1].split("ms")[0]) / 1e3
        rate = 16000
        beep = np.zeros(int(0.1 * rate), np.float32)
        beep[:800] = 0.5 * np.sin(2 * np.pi * 1000 * np.arange(800) / rate)
        beep_wav = tmp_path / "beep.wav"
        soundfile.write(beep_wav, beep, rate)
        attempts = []
        for attempt in range(3):
            # A sound already copied keeps echoing (the monitor hears the speakers), so only a
            # lost copy leads to another attempt; see the module docstring.
            raw = tmp_path / f"heard{attempt}.raw"
            with open(raw, "wb") as sink_out:
                recorder = subprocess.Popen(
                    [
                        "parec",
                        "--device=vsink.monitor",
                        "--rate=16000",
                        "--channels=1",
                        "--format=s16le",
                        "--latency-msec=10",
                    ],
                    env=env,
                    stdout=sink_out,
                )
                time.sleep(0.5)
                subprocess.run(["paplay", "--device=vsink", str(beep_wav)], env=env, check=True, timeout=10)
                _wait_for_the_copy(raw, rate, within_s=delay_s + 2.0)
                recorder.terminate()
                recorder.wait(timeout=5)
            attempts.append(_onsets_s(_heard(raw), rate))
            if len(attempts[-1]) >= 2:
                break
        daemon.process.send_signal(signal.SIGTERM)
        assert daemon.finish(30) == 0, "\n".join(daemon.lines[-30:])
    finally:
        stop_private_server(env)
    onsets = attempts[-1]
    assert len(onsets) >= 2, attempts
    # The beep itself, then its copy from the speakers one lookahead later. The delay line counts
    # samples between two callbacks that the ALSA "pulse" device runs in bursts, so the copy
    # lands within its re-sync window (0.2 s) of the lookahead: 0.42 to 0.575 s measured for
    # 0.5 s. Without the delay it would come back after the streams' buffering alone (< 0.1 s).
    assert abs((onsets[1] - onsets[0]) - delay_s) <= 0.2, (onsets, delay_s)
