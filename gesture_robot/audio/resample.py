"""Rational-ratio polyphase resampling, offline and streaming with the same arithmetic.

The filter is the one `scipy.signal.resample_poly` designs (Kaiser window, beta 5.0, cut-off at
the lower Nyquist, half length 10 x max(up, down) taps of the upsampled rate), applied so that
output sample n sits at input time n * down / up (the filter is centred, zero phase), with zeros
assumed outside the signal; the output has ceil(N * up / down) samples, as resample_poly gives.
Both the offline function and the stream compute each output sample from the same taps in the
same order, so a stream's concatenated output equals the offline result for any block size.
"""

from __future__ import annotations

from math import gcd

import numpy as np
import scipy.signal

#: resample_poly's default window; its half length is 10 zero crossings of the upsampled filter.
KAISER_BETA = 5.0
HALF_LENGTH_PER_RATE = 10
CHUNK_OUTPUTS = 32768   # bounds the (outputs x taps) gather matrix, ~a few MB


class PolyphaseFilter:
    """Low-pass polyphase bank for up/down: `phases[r, j]` multiplies input `i_max - j`."""

    def __init__(self, input_rate: int, output_rate: int):
        common = gcd(int(input_rate), int(output_rate))
        self.up = int(output_rate) // common
        self.down = int(input_rate) // common
        self.half_length = HALF_LENGTH_PER_RATE * max(self.up, self.down)
        if self.identity:   # no filter: samples pass through unchanged
            self.n_taps, self.phases = 1, np.ones((1, 1))
            return
        taps = scipy.signal.firwin(2 * self.half_length + 1, 1.0 / max(self.up, self.down),
                                   window=("kaiser", KAISER_BETA)) * self.up
        self.n_taps = -(-taps.size // self.up)
        padded = np.zeros(self.n_taps * self.up)
        padded[: taps.size] = taps
        self.phases = padded.reshape(self.n_taps, self.up).T.copy()   # (up, n_taps)

    @property
    def identity(self) -> bool:
        return self.up == self.down == 1

    def output_count(self, n_input: int) -> int:
        return -(-n_input * self.up // self.down)

    def newest_input(self, output_index: np.ndarray) -> np.ndarray:
        """The latest input sample each output depends on."""
        return (output_index * self.down + self.half_length) // self.up

    def outputs_available(self, n_input: int) -> int:
        """Outputs whose every input sample has arrived (inputs before 0 are zeros)."""
        if n_input <= 0:
            return 0
        # newest_input(n) <= n_input - 1  <=>  n * down + half <= n_input * up - 1
        limit = (n_input * self.up - 1 - self.half_length)
        return 0 if limit < 0 else limit // self.down + 1

    def compute(self, signal: np.ndarray, signal_offset: int, first: int, stop: int) -> np.ndarray:
        """Outputs [first, stop); `signal[0]` is input sample `signal_offset`; zeros outside it."""
        pieces = []
        for chunk_start in range(first, stop, CHUNK_OUTPUTS):
            n = np.arange(chunk_start, min(stop, chunk_start + CHUNK_OUTPUTS))
            newest = self.newest_input(n)
            phase = n * self.down + self.half_length - newest * self.up
            index = newest[:, None] - np.arange(self.n_taps)[None, :] - signal_offset
            valid = (index >= 0) & (index < signal.size)
            gathered = np.where(valid, signal[np.clip(index, 0, max(signal.size - 1, 0))] if signal.size
                                else 0.0, 0.0)
            pieces.append(np.sum(self.phases[phase] * gathered, axis=1))
        return np.concatenate(pieces) if pieces else np.zeros(0)


def resample(samples: np.ndarray, input_rate: int, output_rate: int) -> np.ndarray:
    """Resample a 1-D signal (float64 out); the identity when the rates are equal."""
    samples = np.asarray(samples, dtype=np.float64).reshape(-1)
    bank = PolyphaseFilter(input_rate, output_rate)
    if bank.identity:
        return samples.copy()
    return bank.compute(samples, 0, 0, bank.output_count(samples.size))


class StreamingResampler:
    """`push(block) -> resampled samples now final`; `flush()` -> the tail (zeros past the end)."""

    def __init__(self, input_rate: int, output_rate: int):
        self.bank = PolyphaseFilter(input_rate, output_rate)
        self._buffer = np.zeros(0)
        self._buffer_start = 0
        self._n_input = 0
        self._next_output = 0

    def push(self, samples: np.ndarray) -> np.ndarray:
        samples = np.asarray(samples, dtype=np.float64).reshape(-1)
        if self.bank.identity:
            self._n_input += samples.size
            return samples.copy()
        self._buffer = np.concatenate([self._buffer, samples])
        self._n_input += samples.size
        return self._emit(self.bank.outputs_available(self._n_input))

    def flush(self) -> np.ndarray:
        if self.bank.identity:
            return np.zeros(0)
        return self._emit(self.bank.output_count(self._n_input))

    def _emit(self, stop: int) -> np.ndarray:
        if stop <= self._next_output:
            return np.zeros(0)
        out = self.bank.compute(self._buffer, self._buffer_start, self._next_output, stop)
        self._next_output = stop
        oldest_needed = int(self.bank.newest_input(np.array([stop]))[0]) - self.bank.n_taps + 1
        drop = min(max(0, oldest_needed - self._buffer_start), self._buffer.size)
        if drop:
            self._buffer = self._buffer[drop:]
            self._buffer_start += drop
        return out
