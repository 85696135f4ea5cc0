"""Log mel spectrogram (the paper's "spectrogram" input: 64 bands, 5 ms frames, 20 Hz to 8 kHz).

Each 5 ms frame is Hann-tapered and zero-padded to `n_fft` (a 5 ms window alone has 200 Hz
resolution, too coarse for 64 mel bands), its power spectrum is projected on librosa's
(Slaney) mel filterbank, the power is averaged over blocks of frames to reach 20 fps, and the
log is taken last (`log(power + 1e-10)`, as in the authors' `calculate_spectrogram`).
"""

from __future__ import annotations

from dataclasses import dataclass

import librosa
import numpy as np
import scipy.signal


@dataclass(frozen=True)
class MelKernel:
    """Constants of one mel configuration: taper (window_samples,), filterbank (n_mels, n_fft//2+1)."""

    n_fft: int
    taper: np.ndarray
    filterbank: np.ndarray
    log_floor: float

    def band_power(self, frames: np.ndarray) -> np.ndarray:
        """(n, window_samples) frames -> (n, n_mels) mel band power (linear)."""
        spectrum = np.fft.rfft(frames * self.taper, n=self.n_fft, axis=1)
        power = spectrum.real ** 2 + spectrum.imag ** 2
        return power @ self.filterbank.T

    def log(self, band_power: np.ndarray) -> np.ndarray:
        """Natural log with the authors' floor: (n, n_mels) -> (n, n_mels)."""
        return np.log(np.abs(band_power) + self.log_floor)


def make_mel_kernel(sample_rate: int, window_samples: int, n_fft: int, n_mels: int,
                    fmin_hz: float, fmax_hz: float, log_floor: float = 1e-10) -> MelKernel:
    taper = scipy.signal.get_window("hann", window_samples, fftbins=True)
    bank = librosa.filters.mel(sr=sample_rate, n_fft=n_fft, n_mels=n_mels, fmin=fmin_hz, fmax=fmax_hz)
    return MelKernel(n_fft=n_fft, taper=taper, filterbank=bank.astype(np.float64), log_floor=log_floor)
