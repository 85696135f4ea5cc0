"""The bandwidth guard: measured input band against the band a model learned from; one warning."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
import soundfile

from gesture_robot.audio.bandwidth import BandwidthGuard, effective_bandwidth_hz
from gesture_robot.cli import main
from gesture_robot.model import load_model
from gesture_robot.runtime.pipeline import GesturePipeline

RATE = 44100


def speechlike(seconds: float, rate: int, seed: int = 0) -> np.ndarray:
    """Voiced syllables (a sawtooth: harmonics up to Nyquist falling 6 dB/octave), noise fricatives, a
    faint noise floor: a full-band signal, as speech recorded at `rate` is."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate)) / rate
    phase = np.cumsum(140 + 40 * np.sin(2 * np.pi * 0.6 * t)) / rate
    syllables = np.clip(np.sin(2 * np.pi * 2.5 * t), 0, None) ** 2 * (np.sin(2 * np.pi * 0.3 * t) > -0.6)
    fricatives = (np.sin(2 * np.pi * 2.5 * t + 2.0) > 0.85) * rng.standard_normal(t.size)
    signal = 0.3 * (2 * (phase % 1.0) - 1) * syllables + 0.05 * fricatives + 1e-4 * rng.standard_normal(t.size)
    return (signal / np.abs(signal).max() * 0.8).astype(np.float32)


def lowpassed(samples: np.ndarray, cutoff_hz: float, rate: int) -> np.ndarray:
    spectrum = np.fft.rfft(samples)
    spectrum[np.fft.rfftfreq(samples.size, 1.0 / rate) > cutoff_hz] = 0
    return np.fft.irfft(spectrum, samples.size).astype(np.float32)


def warnings_of(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and "kHz" in r.getMessage()]


def _generate_with_the_published_model(wav: Path, out: Path) -> int:
    """`gesture-robot generate WAV --model iva19_trinity --exact -o OUT` in this process."""
    return main(["generate", str(wav), "--model", "iva19_trinity", "--exact", "-o", str(out)])


def test_models_record_the_band_they_learned_from():
    published, demo = load_model("iva19_trinity"), load_model("demo_model")
    assert published.trained_audio_band_hz == 22050.0 and published.needed_audio_band_hz == pytest.approx(19845.0)
    assert demo.trained_audio_band_hz == 8000.0  # no record: its 16 kHz recipe's Nyquist


def test_measured_band_is_the_whole_band_for_full_band_speech_and_the_cut_for_band_limited():
    full = speechlike(4.0, RATE)
    assert effective_bandwidth_hz(full, RATE) == RATE / 2
    assert 7000 <= effective_bandwidth_hz(lowpassed(full, 8000, RATE), RATE) <= 8500
    at_16k = scipy.signal.resample_poly(full, 160, 441)
    assert effective_bandwidth_hz(at_16k, 16000) == 8000
    back_up = scipy.signal.resample_poly(at_16k, 441, 160)  # resampling up does not restore it
    assert 7500 <= effective_bandwidth_hz(back_up, RATE) <= 9000
    assert effective_bandwidth_hz(np.zeros(RATE, np.float32), RATE) is None


def test_generate_warns_once_on_an_8_khz_lowpassed_wav_and_says_what_to_do(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
):
    soundfile.write(tmp_path / "narrow.wav", lowpassed(speechlike(3.0, RATE), 8000, RATE), RATE)
    with caplog.at_level(logging.WARNING):
        assert _generate_with_the_published_model(tmp_path / "narrow.wav", tmp_path / "g.npz") == 0
    (message,) = warnings_of(caplog)
    assert "narrow.wav holds audio up to 7." in message and "'iva19_trinity'" in message
    assert "44.1 or 48 kHz microphone" in message and "another model" in message


def test_guard_is_quiet_on_full_band_input(tmp_path: Path, caplog: pytest.LogCaptureFixture):
    soundfile.write(tmp_path / "full.wav", speechlike(3.0, RATE), RATE)
    with caplog.at_level(logging.WARNING):
        assert _generate_with_the_published_model(tmp_path / "full.wav", tmp_path / "g.npz") == 0
    assert warnings_of(caplog) == []


def test_a_16_khz_resampled_wav_fires_for_the_published_model_but_not_for_the_16_khz_demo_model(
    caplog: pytest.LogCaptureFixture,
):
    at_16k = scipy.signal.resample_poly(speechlike(3.0, RATE), 160, 441).astype(np.float32)
    with caplog.at_level(logging.WARNING):
        load_model("demo_model").bandwidth_guard().check(at_16k, 16000, "speech16k.wav")
        assert warnings_of(caplog) == []
        load_model("iva19_trinity").bandwidth_guard().check(at_16k, 16000, "speech16k.wav")
    assert len(warnings_of(caplog)) == 1


def test_live_stream_at_16_khz_fires_at_once(caplog: pytest.LogCaptureFixture):
    with caplog.at_level(logging.WARNING):
        pipeline = GesturePipeline(load_model("iva19_trinity"), 16000)
    assert pipeline.bandwidth.warned
    (message,) = warnings_of(caplog)
    assert "the 16 kHz input stream holds audio up to 8.0 kHz" in message


@pytest.mark.parametrize(("cutoff_hz", "fires"), [(8000, True), (None, False)])
def test_live_stream_is_measured_from_its_blocks(
    cutoff_hz: float | None, fires: bool, caplog: pytest.LogCaptureFixture
):
    samples = speechlike(8.0, RATE, seed=1)
    if cutoff_hz is not None:
        samples = lowpassed(samples, cutoff_hz, RATE)
    guard = BandwidthGuard(19845.0, 22050.0, "iva19_trinity", stream_rate=RATE)
    with caplog.at_level(logging.WARNING):
        for begin in range(0, samples.size, 441):  # 10 ms blocks, as a microphone
            guard.push(samples[begin : begin + 441])
    assert guard.measured_hz is not None and guard.warned is fires
    assert len(warnings_of(caplog)) == int(fires)
