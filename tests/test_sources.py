"""Speech sources without a sound card: the real-time file source, the --delay-audio delay line,
and the messages a missing or misnamed device gives."""

from __future__ import annotations

import time
import tracemalloc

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


def _read_to_the_end(source: FileSource) -> list:
    """Every chunk the source delivers until it is finished (20 s at most: the file lasts 1.1 s)."""
    chunks, deadline = [], time.monotonic() + 20.0
    while not source.finished and time.monotonic() < deadline:
        chunk = source.read(timeout_s=0.05)
        if chunk.samples.size:
            chunks.append((chunk, time.monotonic()))
    return chunks


def test_file_source_delivers_samples_at_the_pace_of_real_time_with_fresh_timestamps(tone_wav):
    """Never ahead of real time, each chunk stamped with its last sample's capture instant on one
    time line (stamp differences are sample counts), whatever the machine's speed."""
    source = FileSource(tone_wav, block_seconds=0.01)
    source.start()
    try:
        chunks = _read_to_the_end(source)
    finally:
        source.stop()
    stamps = np.array([chunk.newest_sample_time_s for chunk, _ in chunks])
    sizes = np.array([chunk.samples.size for chunk, _ in chunks])
    read_at = np.array([when for _, when in chunks])
    assert source.finished and sizes.sum() == source.samples_played == 9600
    assert np.all(stamps <= read_at)  # nothing before its time
    np.testing.assert_allclose(np.diff(stamps), sizes[1:] / source.sample_rate, atol=1e-9)
    started_s = stamps[0] - sizes[0] / source.sample_rate
    assert np.all(read_at - started_s >= np.cumsum(sizes) / source.sample_rate)  # real-time pace, never faster


def test_file_source_writes_blocks_no_reader_waits_for_together_with_the_one_it_waits_for(tone_wav):
    """A reader waiting for five blocks at a time (as the live model stage waits for its next
    pose's samples) gets the same samples, stamped on the same time line, while the source writes
    its ring at most twice for every five blocks instead of once a block."""
    source = FileSource(tone_wav, block_seconds=0.01)
    writes = []
    write = source.ring.write

    def counted_write(samples: np.ndarray, newest_sample_time_s: float) -> bool:
        writes.append(samples.size)
        return write(samples, newest_sample_time_s)

    source.ring.write = counted_write
    source.start()
    chunks, deadline = [], time.monotonic() + 20.0
    try:
        while not source.finished and time.monotonic() < deadline:
            chunk = source.read(timeout_s=1.0, at_least=5 * source.block_samples)
            if chunk.samples.size:
                chunks.append(chunk)
    finally:
        source.stop()
    sizes = np.array([chunk.samples.size for chunk in chunks])
    stamps = np.array([chunk.newest_sample_time_s for chunk in chunks])
    assert sizes.sum() == sum(writes) == 9600 and set(sizes) == {800}  # 12 reads of five blocks
    np.testing.assert_allclose(np.diff(stamps), sizes[1:] / source.sample_rate, atol=1e-9)
    assert len(writes) <= 2 * len(chunks) < 60  # 60 blocks of 160 samples, written one by one before


def test_file_source_appends_the_trailing_silence_it_is_asked_for(tone_wav):
    source = FileSource(tone_wav, block_seconds=0.1, trailing_silence_s=0.5)
    blocks = list(source._blocks())
    samples = np.concatenate(blocks)
    assert samples.size == 9600 + 8000 and not samples[-8000:].any() and samples[:9600].any()
    assert max(block.size for block in blocks) == 1600


def test_file_source_reads_the_file_as_it_plays_not_whole(tmp_path):
    """A long --input takes the memory of a short one: the file is read a block at a time (as
    `generate` reads it), from where a restarted stage resumes. 60 s of 16 kHz audio is 3.8 MB as
    float32; opening it and taking its first blocks allocates its ring buffer (`RING_SECONDS` of
    audio) and a few blocks: a quarter of that at most."""
    rate, seconds = 16000, 60
    path = tmp_path / "long.wav"
    soundfile.write(path, (0.1 * np.sin(np.arange(rate * seconds) * 0.05)).astype(np.float32), rate, subtype="PCM_16")
    tracemalloc.start()
    try:
        source = FileSource(path, block_seconds=0.01, skip_seconds=0.5)
        blocks = source._blocks()
        first = [next(blocks) for _ in range(10)]
        peak_bytes = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak_bytes < 0.25 * rate * seconds * 4, peak_bytes
    assert all(block.size == source.block_samples for block in first)
    assert sum(block.size for block in blocks) + 10 * source.block_samples == rate * (seconds - 0.5)


def test_an_empty_file_is_a_clear_audio_error(tmp_path):
    path = tmp_path / "empty.wav"
    soundfile.write(path, np.zeros(0, np.float32), 16000)
    with pytest.raises(AudioError, match="empty.wav"):
        FileSource(path)


def test_delay_line_plays_the_input_back_exactly_delay_samples_later():
    line = DelayLine(delay_s=0.1, sample_rate=1000)  # 100 samples
    signal = np.arange(1, 501, dtype=np.float32)
    out = np.zeros(50, dtype=np.float32)
    played = []
    for start in range(0, 500, 50):
        line.write(signal[start : start + 50])
        line.read_into(out)
        played.append(out.copy())
    played = np.concatenate(played)
    assert not played[:100].any()  # the first 0.1 s: silence
    np.testing.assert_array_equal(played[100:], signal[:400])
    assert line.resyncs == 0


def test_delay_line_resynchronises_when_the_two_device_clocks_drift_apart():
    line = DelayLine(delay_s=0.1, sample_rate=1000, resync_s=0.02)
    out = np.zeros(10, dtype=np.float32)
    for _ in range(20):
        line.write(np.ones(13, dtype=np.float32))  # the microphone runs 30 % fast
        line.read_into(out)
    assert line.resyncs >= 1
    assert abs((line._written - line._read) - line.delay_samples) <= 0.02 * 1000 + 13


def test_an_unknown_microphone_name_lists_what_is_there():
    with pytest.raises(AudioError) as caught:
        resolve_device("no-such-microphone-xyz", "input")
    message = str(caught.value)
    assert "no-such-microphone-xyz" in message or "no input sound device found" in message
    assert "\n" in message  # followed by the device list


def test_an_index_that_is_not_an_input_device_is_refused_with_the_list():
    with pytest.raises(AudioError, match="index 999|no input sound device"):
        resolve_device("999", "input")
