"""Mel-frequency cepstral coefficients, written to reproduce python_speech_features 0.6 exactly.

The published IVA'19 model was trained on `python_speech_features.mfcc` output, so its quirks are
part of the feature definition and are kept on purpose:

- the signal is pre-emphasised as a whole (`y[n] = x[n] - a x[n-1]`, `y[0] = x[0]`) before framing;
- frames start every `hop` samples; with `pad_end` framing (the library's) the frame count is
  `1 + ceil((N - win) / hop)` and the last frames are zero-padded;
- the power spectrum is `|rfft(frame, n_fft)|^2 / n_fft`, so a frame longer than `n_fft`
  is *truncated* to its first `n_fft` samples (the library warns and does this);
- triangular mel filters on FFT bins `floor((n_fft + 1) * mel2hz(m) / sample_rate)`;
- DCT-II (orthonormal) of the log filter energies, sinusoidal liftering, and coefficient 0
  replaced by the log frame energy (`appendEnergy`).

Every function here works on explicit frame start indices, so that the offline extractor and
the streaming one compute the very same frames with the very same code.
"""

from __future__ import annotations

from dataclasses import dataclass
from decimal import ROUND_HALF_UP, Decimal

import numpy as np

FLOAT_EPS = float(np.finfo(np.float64).eps)


def round_half_up(value: float) -> int:
    """Round like python_speech_features does (0.5 always up), used for window and hop sizes."""
    return int(Decimal(repr(value)).quantize(Decimal("1"), rounding=ROUND_HALF_UP))


def hz_to_mel(frequency_hz: np.ndarray | float) -> np.ndarray:
    """HTK mel scale (2595 log10(1 + f / 700)), as in python_speech_features."""
    return 2595.0 * np.log10(1.0 + np.asarray(frequency_hz, dtype=np.float64) / 700.0)


def mel_to_hz(mel: np.ndarray | float) -> np.ndarray:
    return 700.0 * (10.0 ** (np.asarray(mel, dtype=np.float64) / 2595.0) - 1.0)


def triangular_mel_filterbank(
    n_filters: int, n_fft: int, sample_rate: int, low_hz: float = 0.0, high_hz: float | None = None
) -> np.ndarray:
    """(n_filters, n_fft // 2 + 1) triangular filters on integer FFT bins (the library's design)."""
    high_hz = sample_rate / 2 if high_hz is None else high_hz
    mel_points = np.linspace(hz_to_mel(low_hz), hz_to_mel(high_hz), n_filters + 2)
    bins = np.floor((n_fft + 1) * mel_to_hz(mel_points) / sample_rate)
    bank = np.zeros((n_filters, n_fft // 2 + 1))
    for j in range(n_filters):
        left, centre, right = int(bins[j]), int(bins[j + 1]), int(bins[j + 2])
        for i in range(left, centre):
            bank[j, i] = (i - bins[j]) / (bins[j + 1] - bins[j])
        for i in range(centre, right):
            bank[j, i] = (bins[j + 2] - i) / (bins[j + 2] - bins[j + 1])
    return bank


def dct_ortho_matrix(n_inputs: int, n_outputs: int) -> np.ndarray:
    """(n_outputs, n_inputs) orthonormal DCT-II, scipy's `dct(type=2, norm="ortho")` as a matrix.

    A 26 x 26 product is cheaper than the FFT-based transform and needs no scipy import at start.
    """
    k = np.arange(n_outputs)[:, None]
    n = np.arange(n_inputs)[None, :]
    matrix = np.sqrt(2.0 / n_inputs) * np.cos(np.pi * k * (2 * n + 1) / (2 * n_inputs))
    matrix[0] /= np.sqrt(2.0)
    return matrix


def preemphasis(samples: np.ndarray, coefficient: float, previous_sample: float | None = None) -> np.ndarray:
    """`y[n] = x[n] - c x[n-1]`; the first sample is kept as is unless the one before it is given.

    `previous_sample` lets a stream continue the filter across block boundaries exactly.
    """
    samples = np.asarray(samples, dtype=np.float64)
    out = np.empty_like(samples)
    if not samples.size:
        return out
    np.multiply(samples[:-1], coefficient, out=out[1:])  # c x[n-1] where y[n] goes: no temporary
    np.subtract(samples[1:], out[1:], out=out[1:])
    out[0] = samples[0] if previous_sample is None else samples[0] - coefficient * previous_sample
    return out


def pad_end_frame_count(n_samples: int, window_samples: int, hop_samples: int) -> int:
    """Frames python_speech_features makes: 1 for short input, else 1 + ceil((N - win) / hop)."""
    if n_samples <= 0:
        return 0
    if n_samples <= window_samples:
        return 1
    return 1 + -(-(n_samples - window_samples) // hop_samples)


def valid_frame_count(n_samples: int, window_samples: int, hop_samples: int) -> int:
    """Frames that fit entirely in the signal (no padding): what a causal stream can finish."""
    if n_samples < window_samples:
        return 0
    return 1 + (n_samples - window_samples) // hop_samples


@dataclass(frozen=True)
class MfccKernel:
    """Precomputed constants of one MFCC configuration (filterbank, lifter), shared by all frames."""

    n_fft: int
    n_ceps: int
    window: np.ndarray  # (used_samples,) taper applied to the used part of each frame
    filterbank: np.ndarray  # (n_filters, n_fft // 2 + 1)
    dct: np.ndarray  # (n_ceps, n_filters)
    lifter: np.ndarray  # (n_ceps,)
    append_energy: bool

    @property
    def used_samples(self) -> int:
        """Samples of each frame that reach the FFT (the rest is truncated away)."""
        return self.window.shape[0]

    def coefficients(self, frames: np.ndarray) -> np.ndarray:
        """(n, used_samples) pre-emphasised frames -> (n, n_ceps) float64 MFCCs."""
        spectrum = np.fft.rfft(frames * self.window, n=self.n_fft, axis=1)
        power = (spectrum.real**2 + spectrum.imag**2) / self.n_fft
        energy = power.sum(axis=1)
        energy = np.where(energy == 0.0, FLOAT_EPS, energy)
        filtered = power @ self.filterbank.T
        filtered = np.where(filtered == 0.0, FLOAT_EPS, filtered)
        cepstra = (np.log(filtered) @ self.dct.T) * self.lifter
        if self.append_energy:
            cepstra[:, 0] = np.log(energy)
        return cepstra


def make_mfcc_kernel(
    sample_rate: int,
    window_samples: int,
    n_fft: int,
    n_filters: int,
    n_ceps: int,
    ceplifter: float,
    append_energy: bool,
    window: str = "rectangular",
    low_hz: float = 0.0,
    high_hz: float | None = None,
) -> MfccKernel:
    """Build the constants once; `window` is "rectangular" (the library default) or "hamming"."""
    used = min(window_samples, n_fft)
    if window == "rectangular":
        taper = np.ones(used)
    elif window == "hamming":
        taper = np.hamming(window_samples)[:used]
    else:
        raise ValueError(f"unknown MFCC window '{window}' (use 'rectangular' or 'hamming')")
    n = np.arange(n_ceps)
    lifter = 1.0 + (ceplifter / 2.0) * np.sin(np.pi * n / ceplifter) if ceplifter > 0 else np.ones(n_ceps)
    bank = triangular_mel_filterbank(n_filters, n_fft, sample_rate, low_hz, high_hz)
    return MfccKernel(
        n_fft=n_fft,
        n_ceps=n_ceps,
        window=taper,
        filterbank=bank,
        dct=dct_ortho_matrix(n_filters, n_ceps),
        lifter=lifter,
        append_energy=append_energy,
    )


def gather_frames(signal: np.ndarray, signal_offset: int, frame_starts: np.ndarray, length: int) -> np.ndarray:
    """(n, length) slices of `signal` starting at absolute sample `frame_starts`; zeros past its end.

    `signal[0]` is absolute sample `signal_offset` (a stream keeps only a tail of the signal).
    """
    index = frame_starts[:, None] - signal_offset + np.arange(length)[None, :]
    if not index.size:
        return np.zeros((0, length))
    past_end = int(index.max()) + 1 - signal.size
    if past_end <= 0:  # no frame runs past the end: no padded copy of the signal (20 s offline: 7 MB)
        return signal[index]
    return np.concatenate([signal, np.zeros(past_end)])[index]
