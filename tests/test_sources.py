"""Speech sources without a sound card: the real-time file source, the --delay-audio delay line,
and the messages a missing or misnamed device gives."""

from __future__ import annotations

import time

import numpy as np
import pytest
import soundfile

from gesture_robot.audio.devices import resolve_device
from gesture_robot.audio.sources import DelayLine, FileSource
from gesture_robot.errors import AudioError


@pytest.fixture()
def tone_wav(tmp_path):
    rate = 16000
    t = np.arange(int(0.6 * rate)) / rate
    path = tmp_path / "tone.wav"
    soundfile.write(path, (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), rate)
    return path


def test_file_source_delivers_samples_at_the_pace_of_real_time_with_fresh_timestamps(tone_wav):
    source = FileSource(tone_wav, block_seconds=0.01)
    source.start()
    try:
        time.sleep(0.3)
        chunk = source.read(timeout_s=0.1)
        now = time.monotonic()
        heard_s = chunk.samples.size / source.sample_rate
        assert 0.22 <= heard_s <= 0.38, heard_s               # 0.3 s of real time, give or take a block
        assert 0.0 <= now - chunk.newest_sample_time_s < 0.05
        total = chunk.samples.size
        deadline = time.monotonic() + 3.0
        while not source.finished and time.monotonic() < deadline:
            total += source.read(timeout_s=0.05).samples.size
        assert source.finished and total == source.samples.size
    finally:
        source.stop()


def test_file_source_appends_the_trailing_silence_it_is_asked_for(tone_wav):
    source = FileSource(tone_wav, trailing_silence_s=0.5)
    assert source.duration_s == pytest.approx(1.1)
    assert not source.samples[-8000:].any()


def test_an_empty_file_is_a_clear_audio_error(tmp_path):
    path = tmp_path / "empty.wav"
    soundfile.write(path, np.zeros(0, np.float32), 16000)
    with pytest.raises(AudioError, match="empty.wav"):
        FileSource(path)


def test_delay_line_plays_the_input_back_exactly_delay_samples_later():
    line = DelayLine(delay_s=0.1, sample_rate=1000)          # 100 samples
    signal = np.arange(1, 501, dtype=np.float32)
    out = np.zeros(50, dtype=np.float32)
    played = []
    for start in range(0, 500, 50):
        line.write(signal[start:start + 50])
        line.read_into(out)
        played.append(out.copy())
    played = np.concatenate(played)
    assert not played[:100].any()                             # the first 0.1 s: silence
    np.testing.assert_array_equal(played[100:], signal[:400])
    assert line.resyncs == 0


def test_delay_line_resynchronises_when_the_two_device_clocks_drift_apart():
    line = DelayLine(delay_s=0.1, sample_rate=1000, resync_s=0.02)
    out = np.zeros(10, dtype=np.float32)
    for _ in range(20):
        line.write(np.ones(13, dtype=np.float32))             # the microphone runs 30 % fast
        line.read_into(out)
    assert line.resyncs >= 1
    assert abs((line._written - line._read) - line.delay_samples) <= 0.02 * 1000 + 13


def test_an_unknown_microphone_name_lists_what_is_there():
    with pytest.raises(AudioError) as caught:
        resolve_device("no-such-microphone-xyz", "input")
    message = str(caught.value)
    assert "no-such-microphone-xyz" in message or "no input sound device found" in message
    assert "\n" in message                                    # followed by the device list


def test_an_index_that_is_not_an_input_device_is_refused_with_the_list():
    with pytest.raises(AudioError, match="index 999|no input sound device"):
        resolve_device("999", "input")
