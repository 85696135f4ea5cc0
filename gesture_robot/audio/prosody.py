"""Prosodic features from Praat (through praat-parselmouth): energy, dE, log F0, dF0.

The series follow the authors' feature code (IVA'19, `extract_prosodic_features`): Praat's pitch
(`To Pitch`, autocorrelation) and intensity (`To Intensity`) sampled every `step` seconds at
`t = arange(0, duration - step, step)`; NaN (unvoiced / outside) -> 0; intensity clipped below at
machine epsilon; `energy = max(log(I) - 3, 0)`, `pitch = max(log(F0 + 1) - 4, 0)`; derivatives are
first differences divided by the step in milliseconds, the first one set to 0; each series is
averaged over complete blocks of `average_frames` -> 20 fps. Columns: [E, dE, P, dP].

Praat's pitch tracker normalises by the *global* peak of the sound it is given and picks the
voiced path with a Viterbi search over *all* frames, so its value at one time depends on the
whole file. Two analysis scopes are therefore offered:

- `"whole"`: one Praat analysis of the whole signal. This is what the authors did; it cannot be
  computed incrementally, so a stream of a whole-scope recipe runs its segmented twin. Praat
  holds the whole sound (8 bytes a sample, a copy of ours), so a signal longer than
  `WHOLE_SCOPE_MAX_SECONDS` is analysed in pieces of that length, each with
  `WHOLE_SCOPE_MARGIN_SECONDS` of context on both sides (the segmented analysis below, with long
  segments): memory then stays that of one piece, whatever the length; shorter signals (every
  ordinary speech file) are analysed whole, exactly as before.
- `"segments"`: the signal is cut on a fixed grid of `segment_seconds`; each segment is analysed
  by Praat together with `margin_seconds` of audio on both sides (the margins give the pitch
  window, the peak normalisation and the Viterbi search local context), and only the samples
  whose times fall inside the segment are kept. The samples handed to Praat depend only on the
  absolute stream position, never on how the audio was blocked, so a stream equals the offline
  extraction exactly. Latency: `segment_seconds + margin_seconds`. Neighbouring segments' pieces
  overlap (by 2 margins); each pitch frame is analysed by Praat once and shared between them
  (`praat_pitch.PiecePitch`, the same values as `To Pitch` of each piece).
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from gesture_robot.audio.praat_settings import PraatSettings

if TYPE_CHECKING:
    from gesture_robot.audio.praat_pitch import PiecePitch
    from gesture_robot.audio.recipes import ProsodyParams

log = logging.getLogger(__name__)

FLOAT_EPS = float(np.finfo(np.float64).eps)
#: Longest signal a whole-scope analysis takes at once (10 minutes, which measured 1.1 GB peak
#: for `generate` with the published model): beyond it, pieces this long.
WHOLE_SCOPE_MAX_SECONDS = 600.0
#: Context Praat sees on each side of a piece of a long whole-scope signal: its pitch search and
#: peak normalisation then have 30 s of speech around every kept time, 60 times the margin the
#: segmented streaming twin of the published recipe uses (1 s).
WHOLE_SCOPE_MARGIN_SECONDS = 30.0


def grid_count(n_samples: int, sample_rate: int, step_seconds: float, duration_seconds: float | None = None) -> int:
    """len(np.arange(0, duration - step, step)): how many sampling times the signal has."""
    duration = n_samples / sample_rate if duration_seconds is None else duration_seconds
    return max(0, math.ceil((duration - step_seconds) / step_seconds))


def praat_raw_values(
    samples: np.ndarray,
    sample_rate: int,
    start_sample: int,
    times_s: np.ndarray,
    settings: PraatSettings,
    pieces: "PiecePitch | None" = None,
    sound: "Any | None" = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Pitch (Hz, NaN unvoiced) and intensity (dB, NaN undefined) of `samples` at absolute times.

    `samples[0]` is absolute sample `start_sample`. A sound too short for Praat's analysis
    windows gives NaN everywhere (the features then read as silence), rather than an error.
    `pieces`: the pitch of overlapping pieces of one signal, in order, each pitch frame analysed
    once (`praat_pitch.PiecePitch`: the same values as `To Pitch` of each piece); the intensity
    then from the frames `times_s` read alone (`praat_intensity`: the same values too).
    `sound`: these samples as a parselmouth.Sound already made (from `start_sample`), not made again.
    """
    import parselmouth  # here, not at import: loading a model or any other recipe needs no Praat

    pitch_hz = np.full(times_s.shape, np.nan)
    intensity_db = np.full(times_s.shape, np.nan)
    if times_s.size == 0 or samples.size == 0:
        return pitch_hz, intensity_db
    if sound is None:
        sound = parselmouth.Sound(
            np.asarray(samples, dtype=np.float64), sampling_frequency=sample_rate, start_time=start_sample / sample_rate
        )
    try:
        if pieces is not None:
            pitch_hz = pieces.values(sound, np.asarray(samples, dtype=np.float64), start_sample, times_s)
        else:
            pitch = sound.to_pitch(
                time_step=settings.step_seconds,
                pitch_floor=settings.pitch_floor_hz,
                pitch_ceiling=settings.pitch_ceiling_hz,
            )
            pitch_hz = np.array([pitch.get_value_at_time(t) for t in times_s], dtype=np.float64)
    except parselmouth.PraatError as exc:
        log.debug("Praat pitch skipped on %d samples: %s", samples.size, exc)
    try:
        if pieces is not None:
            from gesture_robot.audio.praat_intensity import piece_intensity

            values = np.asarray(samples, dtype=np.float64)
            intensity_db = piece_intensity(sound, values, sample_rate, start_sample, times_s, settings)
        else:
            intensity = sound.to_intensity(
                minimum_pitch=settings.intensity_min_pitch_hz, time_step=settings.step_seconds
            )
            intensity_db = np.array([intensity.get_value(t) for t in times_s], dtype=np.float64)
    except parselmouth.PraatError as exc:
        log.debug("Praat intensity skipped on %d samples: %s", samples.size, exc)
    return pitch_hz, intensity_db


def log_energy(intensity_db: np.ndarray, offset: float) -> np.ndarray:
    """max(log(I) - offset, 0) with NaN -> 0 and I clipped below at machine epsilon."""
    intensity = np.maximum(np.nan_to_num(intensity_db, nan=0.0), FLOAT_EPS)
    return np.maximum(np.log(intensity) - offset, 0.0)


def log_pitch(pitch_hz: np.ndarray, offset: float) -> np.ndarray:
    """max(log(F0 + 1) - offset, 0) with NaN (unvoiced) -> 0."""
    return np.maximum(np.log(np.nan_to_num(pitch_hz, nan=0.0) + 1.0) - offset, 0.0)


class ProsodyStream:
    """Incremental [E, dE, P, dP] at the model rate: `push(samples) -> (n, 4)`, `flush() -> (m, 4)`."""

    n_features = 4

    def __init__(self, params: ProsodyParams, sample_rate: int):
        if params.scope not in ("whole", "segments"):
            raise ValueError(f"prosody scope must be 'whole' or 'segments', not '{params.scope}'")
        self.settings = params.praat
        self.sample_rate = sample_rate
        self.average_frames = params.average_frames
        self.scope = params.scope
        segment_seconds, margin_seconds = params.segment_seconds, params.margin_seconds
        if params.scope == "whole":  # used only once a signal outgrows one whole analysis
            segment_seconds, margin_seconds = WHOLE_SCOPE_MAX_SECONDS, WHOLE_SCOPE_MARGIN_SECONDS
        self.segment_samples = max(1, round(segment_seconds * sample_rate))
        self.margin_samples = max(0, round(margin_seconds * sample_rate))
        self.energy_offset = params.energy_offset
        self.pitch_offset = params.pitch_offset
        self.step_ms = self.settings.step_seconds * 1000.0
        self._chunks: list[np.ndarray] = []
        self._buffer = np.zeros(0)
        self._buffer_start = 0
        self._n_seen = 0
        self._next_grid = 0
        self._next_segment = 0
        self._previous: tuple[float, float] | None = None  # (E, P) of the last grid point
        self._pending = np.zeros((0, 4))  # rows not yet in a complete block
        self._flushed = False
        self._pieces: PiecePitch | None = None  # the segments' pitch frames, each analysed once

    def push(self, samples: np.ndarray) -> np.ndarray:
        samples = np.array(samples, dtype=np.float64).reshape(-1)  # owned: a view would keep its base alive
        if samples.size:
            self._chunks.append(samples)
            self._n_seen += samples.size
        if self.scope == "whole" and self._n_seen < self.segment_samples + self.margin_samples:
            return np.zeros((0, 4))  # may still be one whole analysis: wait for the end
        rows = []
        while (self._next_segment + 1) * self.segment_samples + self.margin_samples <= self._n_seen:
            rows.append(self._analyse_segment(self._next_segment, final=False))
            self._next_segment += 1
        return self._average(rows)

    def flush(self) -> np.ndarray:
        if self._flushed:
            return np.zeros((0, 4))
        self._flushed = True
        if self.scope == "whole" and self._next_segment == 0 and self._n_seen <= self.segment_samples:
            return self._average([self._analyse_whole()])
        rows = []
        total = grid_count(self._n_seen, self.sample_rate, self.settings.step_seconds)
        while self._next_grid < total:
            rows.append(self._analyse_segment(self._next_segment, final=True))
            self._next_segment += 1
        return self._average(rows)

    def _collect(self) -> None:
        """Join the pushed chunks to the buffer, letting each go once copied (not twice the audio)."""
        if not self._chunks:
            return
        if not self._buffer.size and len(self._chunks) == 1:  # one chunk (a whole file): it is ours, no copy
            self._buffer = self._chunks.pop()
            return
        joined = np.empty(self._buffer.size + sum(chunk.size for chunk in self._chunks))
        joined[: self._buffer.size] = self._buffer
        filled = self._buffer.size
        self._buffer = joined
        self._chunks.reverse()
        while self._chunks:
            chunk = self._chunks.pop()
            joined[filled : filled + chunk.size] = chunk
            filled += chunk.size

    def _segment_of(self, grid_index: int) -> int:
        return int(grid_index * self.settings.step_seconds * self.sample_rate // self.segment_samples)

    def _analyse_segment(self, segment: int, final: bool) -> np.ndarray:
        """Rows [E, dE, P, dP] for the grid times inside `segment`, Praat run on it plus margins."""
        self._collect()
        limit = grid_count(self._n_seen, self.sample_rate, self.settings.step_seconds)
        first = self._next_grid
        last = first
        while last < limit and self._segment_of(last) == segment:
            last += 1
        start = max(0, segment * self.segment_samples - self.margin_samples)
        stop = min(self._n_seen, (segment + 1) * self.segment_samples + self.margin_samples)
        audio = self._buffer[start - self._buffer_start : stop - self._buffer_start]
        times = np.arange(first, last) * self.settings.step_seconds
        if self._pieces is None:
            from gesture_robot.audio.praat_pitch import PiecePitch

            self._pieces = PiecePitch(self.settings, self.sample_rate)
        pitch_hz, intensity_db = praat_raw_values(audio, self.sample_rate, start, times, self.settings, self._pieces)
        self._next_grid = last
        keep_from = max(0, (segment + 1) * self.segment_samples - self.margin_samples)
        if keep_from > self._buffer_start:
            self._buffer = self._buffer[keep_from - self._buffer_start :].copy()  # let the analysed audio go
            self._buffer_start = keep_from
        return self._rows(pitch_hz, intensity_db)

    def _analyse_whole(self) -> np.ndarray:
        self._collect()
        sound_duration = self._n_seen / self.sample_rate
        sound = None
        if self._n_seen:
            import parselmouth

            # The one Praat Sound of the signal: its duration here, its analyses in praat_raw_values.
            sound = parselmouth.Sound(self._buffer, sampling_frequency=self.sample_rate)
            sound_duration = sound.get_total_duration()
        total = grid_count(self._n_seen, self.sample_rate, self.settings.step_seconds, sound_duration)
        times = np.arange(total) * self.settings.step_seconds
        pitch_hz, intensity_db = praat_raw_values(self._buffer, self.sample_rate, 0, times, self.settings, sound=sound)
        self._next_grid = total
        return self._rows(pitch_hz, intensity_db)

    def _rows(self, pitch_hz: np.ndarray, intensity_db: np.ndarray) -> np.ndarray:
        """Transform and differentiate, continuing the derivative from the previous call."""
        energy = log_energy(intensity_db, self.energy_offset)
        pitch = log_pitch(pitch_hz, self.pitch_offset)
        if energy.size == 0:
            return np.zeros((0, 4))
        if self._previous is None:
            previous_energy, previous_pitch = energy[0], pitch[0]  # first derivative is 0
        else:
            previous_energy, previous_pitch = self._previous
        d_energy = np.diff(energy, prepend=previous_energy) / self.step_ms
        d_pitch = np.diff(pitch, prepend=previous_pitch) / self.step_ms
        self._previous = (float(energy[-1]), float(pitch[-1]))
        return np.stack([energy, d_energy, pitch, d_pitch], axis=1)

    def _average(self, row_blocks: list[np.ndarray]) -> np.ndarray:
        """Mean over each complete block of `average_frames` rows; the rest waits for more."""
        rows = np.concatenate([self._pending, *row_blocks]) if row_blocks else self._pending
        complete = rows.shape[0] // self.average_frames * self.average_frames
        self._pending = rows[complete:]
        if complete == 0:
            return np.zeros((0, 4))
        return rows[:complete].reshape(-1, self.average_frames, 4).mean(axis=1)
