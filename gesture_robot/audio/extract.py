"""Offline feature extraction: `extract_features(samples, sample_rate, recipe) -> (T, F) float32`.

Every recipe is computed by a `FeaturePipeline`: one incremental stream per component (MFCC,
spectrogram, prosody) whose rows are joined column-wise and cut to the shortest component (the
authors' `shorten`). Offline extraction pushes the whole signal (in blocks) followed by `flush()`;
the live `StreamingExtractor` pushes blocks through the same pipeline, which is why both agree.
`OfflineExtractor` is offline extraction taking its signal a block at a time (a long file read
block-wise): the pipeline sees the same 30 s blocks either way, so the features are the same bit
for bit, and memory stays bounded by the block, whatever the file's length.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Protocol

import numpy as np

from gesture_robot.audio.framing import FrameLayout, FrameStream
from gesture_robot.audio.mfcc import make_mfcc_kernel, round_half_up
from gesture_robot.audio.prosody import ProsodyStream
from gesture_robot.audio.recipes import FeatureRecipe, MfccParams, ProsodyParams, SpectrogramParams
from gesture_robot.audio.resample import StreamingResampler
from gesture_robot.audio.spectrogram import make_mel_kernel
from gesture_robot.errors import AudioError

log = logging.getLogger(__name__)

#: Offline extraction pushes the signal in blocks this long: intermediate arrays (frames, FFTs)
#: then take a few hundred MB at most, whatever the file's length.
OFFLINE_BLOCK_SECONDS = 30.0


def mfcc_stream(params: MfccParams, sample_rate: int) -> FrameStream:
    window = round_half_up(params.window_seconds * sample_rate)
    hop = round_half_up(params.hop_seconds * sample_rate)
    kernel = make_mfcc_kernel(
        sample_rate,
        window,
        params.n_fft,
        params.n_filters,
        params.n_ceps,
        params.ceplifter,
        params.append_energy,
        params.window,
    )
    layout = FrameLayout(
        window_samples=window,
        hop_samples=hop,
        used_samples=kernel.used_samples,
        framing=params.framing,
        decimation=params.decimation,
        decimation_factor=params.decimation_factor,
    )
    return FrameStream(
        layout,
        kernel.coefficients,
        params.n_ceps,
        sample_scale=params.sample_scale,
        preemphasis_coefficient=params.preemphasis if params.preemphasis else None,
    )


def spectrogram_stream(params: SpectrogramParams, sample_rate: int) -> FrameStream:
    window = round_half_up(params.window_seconds * sample_rate)
    hop = round_half_up(params.hop_seconds * sample_rate)
    kernel = make_mel_kernel(
        sample_rate, window, params.n_fft, params.n_mels, params.fmin_hz, params.fmax_hz, params.log_floor
    )
    layout = FrameLayout(
        window_samples=window,
        hop_samples=hop,
        used_samples=window,
        framing="valid",
        decimation="mean",
        decimation_factor=params.average_frames,
    )
    return FrameStream(layout, kernel.band_power, params.n_mels, finish=kernel.log)


def prosody_stream(params: ProsodyParams, sample_rate: int) -> ProsodyStream:
    return ProsodyStream(params, sample_rate)


class ComponentStream(Protocol):
    """What the pipeline asks of a component's stream (`FrameStream`, `ProsodyStream`)."""

    n_features: int

    def push(self, samples: np.ndarray) -> np.ndarray: ...

    def flush(self) -> np.ndarray: ...


#: How each component's parameters become its stream (one entry per `recipes.COMPONENTS` entry).
#: The builder under a key takes parameters of that class; a dict cannot say so to mypy, hence `...`.
STREAM_BUILDERS: dict[type, Callable[..., ComponentStream]] = {
    MfccParams: mfcc_stream,
    SpectrogramParams: spectrogram_stream,
    ProsodyParams: prosody_stream,
}


class FeaturePipeline:
    """All components of a recipe, fed the same samples at the recipe's rate.

    `push(samples) -> (n, F) float64` rows every component has finished; `flush()` ends the
    signal and returns the remaining rows, cut to the shortest component.
    """

    def __init__(self, recipe: FeatureRecipe):
        self.recipe = recipe
        params = [getattr(recipe, name) for name in recipe.components]
        self.streams = [STREAM_BUILDERS[type(p)](p, recipe.sample_rate) for p in params]
        self._queues = [np.zeros((0, s.n_features)) for s in self.streams]

    def push(self, samples: np.ndarray) -> np.ndarray:
        for i, stream in enumerate(self.streams):
            rows = stream.push(samples)
            if rows.shape[0]:
                self._queues[i] = np.concatenate([self._queues[i], rows])
        return self._take(min(q.shape[0] for q in self._queues))

    def flush(self) -> np.ndarray:
        for i, stream in enumerate(self.streams):
            rows = stream.flush()
            if rows.shape[0]:
                self._queues[i] = np.concatenate([self._queues[i], rows])
        out = self._take(min(q.shape[0] for q in self._queues))
        self._queues = [q[:0] for q in self._queues]  # the longer components' tails are cut
        return out

    def _take(self, n: int) -> np.ndarray:
        rows = np.concatenate([q[:n] for q in self._queues], axis=1)
        self._queues = [q[n:] for q in self._queues]
        return rows


def as_mono_samples(samples: np.ndarray, where: str = "audio") -> np.ndarray:
    """(N,) or (N, channels) float/int samples -> (N,) float64; AudioError for NaN/inf."""
    samples = np.asarray(samples)
    if samples.ndim == 2:
        samples = samples.mean(axis=1, dtype=np.float64)
    elif samples.ndim != 1:
        raise AudioError(f"{where}: samples must be (N,) or (N, channels), got shape {samples.shape}")
    if samples.dtype.kind in "iu":
        raise AudioError(f"{where}: integer samples given; pass float samples in [-1, 1] (load_audio does the scaling)")
    samples = samples.astype(np.float64, copy=False)
    if not np.isfinite(samples).all():  # counted only when some are bad: this runs on every live block
        bad = int(np.count_nonzero(~np.isfinite(samples)))
        raise AudioError(f"{where}: {bad} of {samples.size} samples are NaN or infinite")
    return samples


def extract_features(samples: np.ndarray, sample_rate: int, recipe: FeatureRecipe) -> np.ndarray:
    """Features of a whole signal: (frames, recipe.n_features) float32 at recipe.fps.

    `samples`: mono float in [-1, 1] (stereo (N, 2) is averaged) at `sample_rate` Hz; resampled
    to the recipe's rate first when they differ.
    """
    samples = as_mono_samples(samples)
    if samples.size == 0:
        raise AudioError("audio: no samples to extract features from")
    extractor = OfflineExtractor(recipe, sample_rate)
    block = int(OFFLINE_BLOCK_SECONDS * sample_rate)
    rows = [extractor.push(samples[first : first + block]) for first in range(0, samples.size, block)]
    rows.append(extractor.flush())
    return np.concatenate(rows)


class OfflineExtractor:
    """`extract_features` of a signal that arrives in blocks of any size: `push(block) -> (n, F)`
    float32 rows, `flush()` the rest; the rows joined are `extract_features` of the whole signal.

    The signal is resampled to the recipe's rate as it comes (`StreamingResampler`, bit for bit
    `resample`) and handed to the pipeline in `OFFLINE_BLOCK_SECONDS` blocks counted from the
    start, whatever blocks came in: the pipeline's matrix products may round differently for
    other block sizes, and offline features must not depend on how a file was read.
    """

    def __init__(self, recipe: FeatureRecipe, input_sample_rate: int):
        self.pipeline = FeaturePipeline(recipe)
        self._resampler = StreamingResampler(int(input_sample_rate), recipe.sample_rate)
        self._block_samples = int(OFFLINE_BLOCK_SECONDS * recipe.sample_rate)
        self._held: list[np.ndarray] = []  # resampled samples short of one pipeline block
        self._held_samples = 0
        self.samples_pushed = 0

    def push(self, block: np.ndarray) -> np.ndarray:
        samples = as_mono_samples(block)
        self.samples_pushed += samples.size
        return self._feed(self._resampler.push(samples), final=False)

    def flush(self) -> np.ndarray:
        """End of the signal: the last rows (an `AudioError` if no sample came at all)."""
        if self.samples_pushed == 0:
            raise AudioError("audio: no samples to extract features from")
        rows = self._feed(self._resampler.flush(), final=True)
        return np.concatenate([rows, self.pipeline.flush().astype(np.float32)])

    def _feed(self, resampled: np.ndarray, final: bool) -> np.ndarray:
        """Push every complete pipeline block (and, at the end, the short last one)."""
        self._held.append(resampled)
        self._held_samples += resampled.size
        rows = []
        while self._held_samples >= self._block_samples or (final and self._held_samples):
            joined = self._held[0] if len(self._held) == 1 else np.concatenate(self._held)
            # Copies where a view would keep the whole joined array alive (a whole-file stage keeps blocks).
            block = joined if joined.size <= self._block_samples else joined[: self._block_samples].copy()
            rest = joined[self._block_samples :].copy()
            self._held, self._held_samples = [rest], rest.size
            rows.append(self.pipeline.push(block))
        n_features = self.pipeline.recipe.n_features
        return np.concatenate([np.zeros((0, n_features)), *rows]).astype(np.float32)
