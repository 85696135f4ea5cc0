"""A lock-protected ring buffer of mono float32 samples between an audio callback and a reader.

Why: PortAudio calls the capture callback on its own real-time thread; the callback must never
block or allocate much, and the features thread must be able to take "everything new" with the
time of the newest sample. The buffer keeps a running count of samples written, so a reader that
falls more than `capacity` samples behind learns how many it lost (an overrun) instead of reading
stale audio silently.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AudioChunk:
    """Samples taken from the buffer.

    samples: (n,) float32 in [-1, 1] at the buffer's sample rate.
    newest_sample_time_s: host monotonic time (`time.monotonic()` base) at which the last of
        these samples was captured, as stamped by the writer from the stream clock; NaN when
        `samples` is empty.
    dropped_samples: samples overwritten before this reader got to them (0 normally).
    """

    samples: np.ndarray
    newest_sample_time_s: float
    dropped_samples: int


class SampleRingBuffer:
    """Single writer, single reader ring of `capacity` samples (mono float32)."""

    def __init__(self, capacity_samples: int, sample_rate: int):
        if capacity_samples <= 0:
            raise ValueError(f"capacity_samples must be positive, got {capacity_samples}")
        self.sample_rate = int(sample_rate)
        self._data = np.zeros(int(capacity_samples), dtype=np.float32)
        self._written = 0  # total samples ever written
        self._read = 0  # total samples ever consumed by the reader
        self._newest_time_s = float("nan")
        self._lock = threading.Lock()
        self._has_data = threading.Condition(self._lock)
        self._wanted = 1  # the waiting reader's `at_least`: a write wakes it only once that many are in
        self._wait_ends_s: float | None = None  # when the waiting reader's wait times out (monotonic s)

    @property
    def capacity(self) -> int:
        return self._data.size

    def write(self, samples: np.ndarray, newest_sample_time_s: float) -> bool:
        """Append (n,) samples; `newest_sample_time_s` is the capture time of the last one. True
        when a reader waiting in `read_all` has what it waits for now (it wakes)."""
        block = np.asarray(samples, dtype=np.float32).reshape(-1)
        if block.size > self.capacity:
            block = block[-self.capacity :]
        with self._lock:
            start = self._written % self.capacity
            first = min(block.size, self.capacity - start)
            self._data[start : start + first] = block[:first]
            self._data[: block.size - first] = block[first:]
            self._written += block.size
            self._newest_time_s = float(newest_sample_time_s)
            if self._written - self._read < self._wanted:
                return False
            self._has_data.notify_all()
            return self._wait_ends_s is not None

    def waiting_reader(self) -> tuple[int, float] | None:
        """(how many more samples the reader waiting in `read_all` needs before it wakes, when its
        wait times out (time.monotonic s)), or None when no reader waits. A writer that holds
        samples back until that many are due (`FileSource`) wakes it at the same moment with the
        same samples, and itself less often."""
        with self._lock:
            if self._wait_ends_s is None:
                return None
            return max(0, self._wanted - (self._written - self._read)), self._wait_ends_s

    def available(self) -> int:
        with self._lock:
            return min(self._written - self._read, self.capacity)

    def read_all(self, timeout_s: float = 0.0, at_least: int = 1) -> AudioChunk:
        """Everything written since the last read, waiting up to `timeout_s` until at least
        `at_least` samples are in (the live model stage waits for its next pose's samples: one
        wake-up per pose, not one per block; the writer wakes it only then)."""
        with self._lock:
            if self._written - self._read < at_least and timeout_s > 0:
                self._wanted = max(1, int(at_least))
                self._wait_ends_s = time.monotonic() + timeout_s
                self._has_data.wait_for(lambda: self._written - self._read >= self._wanted, timeout_s)
                self._wanted, self._wait_ends_s = 1, None
            pending = self._written - self._read
            dropped = max(0, pending - self.capacity)
            count = pending - dropped
            start = (self._read + dropped) % self.capacity
            first = min(count, self.capacity - start)
            out = np.empty(count, dtype=np.float32)
            out[:first] = self._data[start : start + first]
            out[first:] = self._data[: count - first]
            self._read = self._written
            newest = self._newest_time_s if count else float("nan")
        return AudioChunk(out, newest, dropped)
