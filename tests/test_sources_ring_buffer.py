"""The capture ring buffer: order, wrap-around, overrun accounting, timestamps."""

from __future__ import annotations

import threading

import numpy as np

from gesture_robot.audio.ring_buffer import SampleRingBuffer


def test_reads_back_everything_written_in_order_across_the_wrap():
    ring = SampleRingBuffer(capacity_samples=100, sample_rate=16000)
    written = np.arange(250, dtype=np.float32)
    got = []
    for start in range(0, 250, 30):
        ring.write(written[start : start + 30], newest_sample_time_s=float(start))
        got.append(ring.read_all().samples)
    np.testing.assert_array_equal(np.concatenate(got), written)


def test_overrun_reports_dropped_samples_and_keeps_the_newest():
    ring = SampleRingBuffer(capacity_samples=100, sample_rate=16000)
    ring.write(np.arange(70, dtype=np.float32), 1.0)
    ring.write(np.arange(70, 140, dtype=np.float32), 2.0)
    chunk = ring.read_all()
    assert chunk.dropped_samples == 40
    np.testing.assert_array_equal(chunk.samples, np.arange(40, 140, dtype=np.float32))
    assert chunk.newest_sample_time_s == 2.0


def test_empty_read_has_no_timestamp_and_waits_for_the_writer():
    ring = SampleRingBuffer(capacity_samples=10, sample_rate=16000)
    assert np.isnan(ring.read_all().newest_sample_time_s)
    timer = threading.Timer(0.05, ring.write, args=(np.ones(3, dtype=np.float32), 5.0))
    timer.start()
    chunk = ring.read_all(timeout_s=2.0)
    timer.join()
    assert chunk.samples.size == 3 and chunk.newest_sample_time_s == 5.0


def test_a_reader_asking_for_at_least_n_samples_is_woken_once_they_are_in():
    """The live model stage waits for its next pose's samples: blocks written before that do not
    end the wait, the block that completes it does, and a timeout still returns what is there."""
    ring = SampleRingBuffer(capacity_samples=1000, sample_rate=16000)
    woke = []

    def reader() -> None:
        woke.append(ring.read_all(timeout_s=30.0, at_least=50))

    thread = threading.Thread(target=reader)
    thread.start()
    for k in range(4):  # 40 samples: not yet enough
        ring.write(np.full(10, k, dtype=np.float32), float(k))
    thread.join(timeout=0.2)
    assert thread.is_alive() and woke == []
    ring.write(np.full(10, 4, dtype=np.float32), 4.0)
    thread.join(timeout=30.0)
    assert [chunk.samples.size for chunk in woke] == [50] and woke[0].newest_sample_time_s == 4.0
    ring.write(np.ones(3, dtype=np.float32), 5.0)
    assert ring.read_all(timeout_s=0.01, at_least=50).samples.size == 3  # the timeout: what is in
