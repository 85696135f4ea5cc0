"""Frame-based features computed incrementally: one code path for offline and streaming use.

A `FrameStream` turns samples (pushed in blocks of any size) into fixed-rate analysis frames,
applies a per-frame kernel (MFCC, mel spectrogram) and decimates the frames to the model rate
(keep every k-th, or average blocks of k). It only emits a frame once no later sample can change
it, and `flush()` emits what the end of the signal completes (zero-padded frames with
python_speech_features' `pad_end` framing). Offline extraction is `push(all) + flush()`, so the
streaming output equals the offline one by construction, for every block size.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from gesture_robot.audio.mfcc import gather_frames, pad_end_frame_count, preemphasis, valid_frame_count


@dataclass(frozen=True)
class FrameLayout:
    """Where frames lie in the signal, in samples at the recipe's rate.

    `window_samples`: nominal frame length (decides how many frames exist); `used_samples`: how
    many samples of each frame the kernel reads (shorter where an FFT truncates the frame);
    `framing`: "pad_end" (python_speech_features: frames may run past the end, zero-padded) or
    "valid" (only frames that fit). `decimation`: "pick" (frames 0, k, 2k, ...) or "mean"
    (average of each complete block of k frames).
    """

    window_samples: int
    hop_samples: int
    used_samples: int
    framing: str
    decimation: str
    decimation_factor: int

    def frames_existing(self, n_samples: int) -> int:
        if self.framing == "pad_end":
            return pad_end_frame_count(n_samples, self.window_samples, self.hop_samples)
        return valid_frame_count(n_samples, self.window_samples, self.hop_samples)

    def frames_complete(self, n_samples: int) -> int:
        """Frames that exist whatever comes later and whose used samples have all arrived."""
        if n_samples < self.used_samples:
            return 0
        readable = (n_samples - self.used_samples) // self.hop_samples + 1
        return min(self.frames_existing(n_samples), readable)

    def outputs_for(self, n_frames: int) -> int:
        """Decimated frames computable from the first `n_frames` analysis frames."""
        k = self.decimation_factor
        if self.decimation == "pick":
            return -(-n_frames // k)
        return n_frames // k

    def frame_starts(self, outputs: np.ndarray) -> np.ndarray:
        """First sample of each analysis frame the decimated frames `outputs` are made of, in order:
        frame k*o for "pick", frames k*o .. k*o + k - 1 for "mean"."""
        k = self.decimation_factor
        if self.decimation == "pick":
            frame_index = outputs * k
        else:
            frame_index = (outputs[:, None] * k + np.arange(k)[None, :]).reshape(-1)
        return frame_index * self.hop_samples

    def decimate(self, features: np.ndarray, n_outputs: int) -> np.ndarray:
        """The kernel's rows for `frame_starts` of `n_outputs` frames -> one row per output."""
        if self.decimation == "mean":
            return features.reshape(n_outputs, self.decimation_factor, -1).mean(axis=1)
        return features


class FrameStream:
    """Incremental framed features: `push(samples) -> (n, F)`, `flush() -> (m, F)`.

    `kernel(frames (n, used_samples) float64) -> (n, F)` computes one feature vector per frame;
    `finish(decimated (n, F)) -> (n, F)` runs after decimation (e.g. a log of averaged power).
    Samples are multiplied by `sample_scale` and pre-emphasised with `preemphasis_coefficient`
    (None: no pre-emphasis) before framing.
    """

    def __init__(
        self,
        layout: FrameLayout,
        kernel: Callable[[np.ndarray], np.ndarray],
        n_features: int,
        sample_scale: float = 1.0,
        preemphasis_coefficient: float | None = None,
        finish: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        self.layout = layout
        self.kernel = kernel
        self.n_features = n_features
        self.sample_scale = sample_scale
        self.preemphasis_coefficient = preemphasis_coefficient
        self.finish = finish
        self._buffer = np.zeros(0)  # processed samples from absolute index _buffer_start
        self._buffer_start = 0
        self._n_seen = 0
        self._last_raw: float | None = None  # last scaled input sample, continues the pre-emphasis
        self._next_output = 0
        self._flushed = False

    def push(self, samples: np.ndarray) -> np.ndarray:
        """Add samples (1-D float, recipe rate); return the decimated frames now complete."""
        self._append(samples)
        done = self.layout.frames_complete(self._n_seen)
        return self._emit(self.layout.outputs_for(done))

    def flush(self) -> np.ndarray:
        """The end of the signal: emit the frames it completes (padded past the end if the layout says so)."""
        if self._flushed:
            return np.zeros((0, self.n_features))
        self._flushed = True
        total = self.layout.frames_existing(self._n_seen)
        return self._emit(self.layout.outputs_for(total))

    def _append(self, samples: np.ndarray) -> None:
        scaled = np.asarray(samples, dtype=np.float64).reshape(-1) * self.sample_scale
        if scaled.size == 0:
            return
        if self.preemphasis_coefficient is not None:
            processed = preemphasis(scaled, self.preemphasis_coefficient, self._last_raw)
        else:
            processed = scaled
        self._last_raw = float(scaled[-1])
        # `processed` is ours (made above): an empty buffer takes it as it is, not a copy (offline: the whole signal)
        self._buffer = processed if not self._buffer.size else np.concatenate([self._buffer, processed])
        self._n_seen += scaled.size

    def _emit(self, ready: int) -> np.ndarray:
        if ready <= self._next_output:
            return np.zeros((0, self.n_features))
        outputs = np.arange(self._next_output, ready)
        starts = self.layout.frame_starts(outputs)
        frames = gather_frames(self._buffer, self._buffer_start, starts, self.layout.used_samples)
        features = self.layout.decimate(self.kernel(frames), len(outputs))
        if self.finish is not None:
            features = self.finish(features)
        self._next_output = ready
        self._trim()
        return features

    def _trim(self) -> None:
        """Drop samples no future frame reads."""
        k = self.layout.decimation_factor
        next_start = self._next_output * k * self.layout.hop_samples
        drop = min(next_start - self._buffer_start, self._buffer.size)
        if drop > 0:
            self._buffer = self._buffer[drop:].copy()  # a view would keep the whole block alive
            self._buffer_start += drop


class ShiftedFrameStreams:
    """K `FrameStream`s of one kind, phase k fed the signal shifted by `shifts[k]` samples, from one signal.

    Phase k's signal is y_k[n] = x[n + s_k] for 0 <= n < N (zeros outside x; the same length N
    as x: `model.steadied.shifted`). Steadied inference fed K copies of the signal, each through a
    `StreamingShift` and a whole `FrameStream`: K pre-emphasis passes, buffers, gathers and
    kernel calls per block. Pre-emphasis commutes with the shift: y_k's pre-emphasised sample n is
    x's at n + s_k (x's continued past its end with zeros: -c x[N-1] at N, then 0), except y_k's
    first sample, which the filter keeps as is (x[s_k] for a positive shift). So one
    pre-emphasised buffer of x serves every phase, and each block's new frames of all phases are
    gathered and go through the kernel together. `push(x block) -> [rows of phase k]`, `flush()`
    likewise. Each phase's rows equal its own `FrameStream`'s to the rounding of the kernel's matrix
    products (BLAS sums K phases' rows in one product in another order than one phase's: 1.3e-13
    at most on alsa-utils' speech, in the near-zero cepstra of digital silence; the samples each
    frame reads are the same bit for bit; tests/test_framing_phases.py).
    """

    def __init__(self, template: FrameStream, shifts: list[int]):
        self.layout, self.kernel, self.finish = template.layout, template.kernel, template.finish
        self.n_features = template.n_features
        self.sample_scale = template.sample_scale
        self.coefficient = template.preemphasis_coefficient
        self.shifts = [int(s) for s in shifts]
        self._buffer = np.zeros(0)  # x pre-emphasised, from absolute sample _buffer_start
        self._buffer_start = 0
        self._n_seen = 0
        self._last_raw: float | None = None
        self._first_raw = {s: 0.0 for s in self.shifts if s > 0}  # x[s] scaled: y_k[0] for a positive shift
        self._next_output = [0] * len(self.shifts)
        self._flushed = False

    def push(self, samples: np.ndarray) -> list[np.ndarray]:
        """x's next samples -> each phase's decimated frames now complete."""
        self._append(np.asarray(samples, dtype=np.float64).reshape(-1) * self.sample_scale)
        seen = [max(0, self._n_seen - s) if s > 0 else self._n_seen for s in self.shifts]
        return self._emit([self.layout.outputs_for(self.layout.frames_complete(n)) for n in seen], final=False)

    def flush(self) -> list[np.ndarray]:
        """The end of x: each phase's last frames (its signal is as long as x)."""
        if self._flushed:
            return [np.zeros((0, self.n_features)) for _ in self.shifts]
        self._flushed = True
        if self.coefficient is not None and self._last_raw is not None:
            self._extend(np.array([0.0 - self.coefficient * self._last_raw]))  # y_k's filter past x's end
        total = self.layout.outputs_for(self.layout.frames_existing(self._n_seen))
        return self._emit([total] * len(self.shifts), final=True)

    def _append(self, scaled: np.ndarray) -> None:
        if scaled.size == 0:
            return
        for s in self._first_raw:
            if self._n_seen <= s < self._n_seen + scaled.size:
                self._first_raw[s] = float(scaled[s - self._n_seen])
        if self.coefficient is not None:
            processed = preemphasis(scaled, self.coefficient, self._last_raw)
        else:
            processed = scaled
        self._last_raw = float(scaled[-1])
        self._n_seen += scaled.size
        self._extend(processed)

    def _extend(self, processed: np.ndarray) -> None:
        self._buffer = np.concatenate([self._buffer, processed])

    def _emit(self, ready: list[int], final: bool) -> list[np.ndarray]:
        """Gather every phase's new frames (x's buffer at each frame's start + shift) and run the kernel once."""
        per_phase: list[np.ndarray] = []
        starts: list[np.ndarray] = []
        for phase in range(len(self.shifts)):
            outputs = np.arange(self._next_output[phase], max(ready[phase], self._next_output[phase]))
            per_phase.append(outputs)
            starts.append(self.layout.frame_starts(outputs))
        counts = [s.size for s in starts]
        if not sum(counts):
            return [np.zeros((0, self.n_features)) for _ in self.shifts]
        frames = self._gather(starts, final)
        features = self.kernel(frames)
        out = []
        for phase, rows in enumerate(np.split(features, np.cumsum(counts)[:-1])):
            n_outputs = per_phase[phase].size
            if n_outputs == 0:
                rows = np.zeros((0, self.n_features))
            else:
                rows = self.layout.decimate(rows, n_outputs)
            if self.finish is not None and n_outputs:
                rows = self.finish(rows)
            out.append(rows)
            self._next_output[phase] = max(self._next_output[phase], ready[phase])
        self._trim()
        return out

    def _gather(self, starts: list[np.ndarray], final: bool) -> np.ndarray:
        """(sum of frames, used_samples): phase k's frame at phase sample b is x's buffer at b + s_k,
        with y_k's first sample as y_k has it and, at the end, zeros past y_k's last sample (n >= N)."""
        shifts = np.repeat(np.array(self.shifts), [phase_starts.size for phase_starts in starts])
        phase_index = np.concatenate(starts)[:, None] + np.arange(self.layout.used_samples)[None, :]
        index = phase_index + (shifts - self._buffer_start)[:, None]
        low = min(0, int(index.min()))
        high = max(0, int(index.max()) + 1 - self._buffer.size)
        frames = np.concatenate([np.zeros(-low), self._buffer, np.zeros(high)])[index - low]
        for row in np.flatnonzero((phase_index[:, 0] == 0) & (shifts > 0)):
            frames[row, 0] = self._first_raw[int(shifts[row])]
        if final:
            frames[phase_index >= self._n_seen] = 0.0  # pad_end: zeros past the phase's own end
        return frames

    def _trim(self) -> None:
        """Drop samples no phase's future frame reads."""
        k = self.layout.decimation_factor
        next_start = min(
            self._next_output[phase] * k * self.layout.hop_samples + shift for phase, shift in enumerate(self.shifts)
        )
        drop = min(next_start - self._buffer_start, self._buffer.size)
        if drop > 0:
            self._buffer = self._buffer[drop:].copy()
            self._buffer_start += drop
