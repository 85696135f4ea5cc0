"""Feature recipes and offline extraction: the golden case, an independent MFCC, the paper's recipes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import soundfile

from gesture_robot.audio import RECIPES, FeatureRecipe, extract_features, load_audio
from gesture_robot.audio.recipes import IVA19_MFCC
from gesture_robot.bench.features import voice_like as synthetic_voice
from gesture_robot.errors import AudioError, ConfigError


def test_iva19_features_of_golden_wav_equal_the_authors_to_float32_precision(iva19_dir):
    golden = np.load(iva19_dir / "golden" / "golden_synthetic_voice_44k.npz")["features"]
    samples, rate = load_audio(iva19_dir / "golden" / "synthetic_voice_44k.wav")
    features = extract_features(samples, rate, RECIPES["iva19_trinity"])
    assert features.shape == golden.shape == (159, 30)
    assert features.dtype == np.float32
    # float32 rounding of values up to ~48 is ~3e-6; we reach ~2e-6 (4e-14 before the cast).
    np.testing.assert_allclose(features, golden, rtol=1e-6, atol=1e-5)


def test_iva19_mfcc_equals_python_speech_features_on_raw_int16(tmp_path):
    psf = pytest.importorskip("python_speech_features")
    rate = 44100
    samples = synthetic_voice(2.0, rate, seed=3)
    int16 = np.round(samples * 32767).astype(np.int16)
    wav = tmp_path / "voice.wav"
    soundfile.write(wav, int16, rate, subtype="PCM_16")
    loaded, loaded_rate = load_audio(wav)
    ours = extract_features(loaded, loaded_rate, RECIPES["iva19_trinity"])[:, :26]
    theirs = psf.mfcc(
        int16.astype(np.float64),
        samplerate=rate,
        winlen=IVA19_MFCC.window_seconds,
        winstep=IVA19_MFCC.hop_seconds,
        numcep=26,
    )[0::3]
    n = ours.shape[0]
    assert theirs.shape[0] >= n >= theirs.shape[0] - 1  # cut to the prosody's length
    np.testing.assert_allclose(ours, theirs[:n], rtol=1e-5, atol=1e-4)


def test_paper_mfcc_equals_python_speech_features_averaged_over_five():
    psf = pytest.importorskip("python_speech_features")
    rate = 16000
    samples = synthetic_voice(1.5, rate, seed=4).astype(np.float64)
    ours = extract_features(samples, rate, RECIPES["mfcc"])
    frames = psf.mfcc(samples, samplerate=rate, winlen=0.02, winstep=0.01, numcep=26)
    n_valid = 1 + (samples.size - 320) // 160  # frames that fit without padding
    expected = frames[: n_valid // 5 * 5].reshape(-1, 5, 26).mean(axis=1)
    assert ours.shape == expected.shape == (29, 26)
    np.testing.assert_allclose(ours, expected, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("name", sorted(RECIPES))
def test_recipe_round_trips_through_json(name):
    recipe = RECIPES[name]
    restored = FeatureRecipe.from_dict(json.loads(json.dumps(recipe.to_dict())))
    assert restored == recipe
    assert restored.n_features == recipe.n_features


def test_recipe_widths_and_rates_match_the_paper():
    widths = {name: r.n_features for name, r in RECIPES.items()}
    assert widths == {
        "mfcc": 26,
        "spectrogram": 64,
        "prosody": 4,
        "mfcc+prosody": 30,
        "spectrogram+prosody": 68,
        "iva19_trinity": 30,
    }
    assert all(r.fps == 20 for r in RECIPES.values())
    assert RECIPES["iva19_trinity"].sample_rate == 44100


def test_recipe_from_dict_names_an_unknown_key():
    data = RECIPES["mfcc"].to_dict()
    data["mfcc"]["hop_secs"] = 0.01
    with pytest.raises(ConfigError, match=r"recipe\.mfcc\.hop_secs.*unknown parameter"):
        FeatureRecipe.from_dict(data, source="model.pt")


def test_recipe_with_inconsistent_rate_is_refused():
    with pytest.raises(ConfigError, match=r"recipe\.mfcc\.hop_seconds.*fps"):
        dataclasses.replace(RECIPES["mfcc"], mfcc=dataclasses.replace(RECIPES["mfcc"].mfcc, hop_seconds=0.02))


def test_extract_refuses_non_finite_samples():
    samples = synthetic_voice(0.5, 16000).copy()  # the bench's signals are cached and read-only
    samples[100] = np.nan
    with pytest.raises(AudioError, match="NaN or infinite"):
        extract_features(samples, 16000, RECIPES["mfcc"])


def test_spectrogram_band_power_equals_librosa_melspectrogram():
    librosa = pytest.importorskip("librosa")
    recipe = RECIPES["spectrogram"]
    rate, hop, window, n_fft = recipe.sample_rate, 80, 80, recipe.spectrogram.n_fft
    samples = synthetic_voice(1.0, rate, seed=6).astype(np.float64)
    # librosa centres an 80-sample window in each 512-sample frame: shift the signal so that
    # librosa's window i starts where our frame i starts (power spectra ignore the zero-padding).
    shifted = np.concatenate([np.zeros((n_fft - window) // 2), samples, np.zeros(n_fft)])
    power = librosa.feature.melspectrogram(
        y=shifted,
        sr=rate,
        n_fft=n_fft,
        hop_length=hop,
        win_length=window,
        window="hann",
        center=False,
        power=2.0,
        n_mels=64,
        fmin=20.0,
        fmax=8000.0,
    ).T
    n_frames = 1 + (samples.size - window) // hop
    expected = np.log(power[: n_frames // 10 * 10].reshape(-1, 10, 64).mean(axis=1) + 1e-10)
    ours = extract_features(samples, rate, recipe)
    assert ours.shape == expected.shape == (20, 64)
    np.testing.assert_allclose(ours, expected, rtol=1e-5, atol=1e-4)


def harmonic_voice(f0_hz: float, amplitude: float, seconds: float, rate: int) -> np.ndarray:
    t = np.arange(int(seconds * rate)) / rate
    return (amplitude * sum(np.sin(2 * np.pi * k * f0_hz * t) / k for k in range(1, 8))).astype(np.float32)


@pytest.mark.parametrize("f0_hz", [110.0, 220.0])
def test_prosody_log_f0_reads_the_pitch_of_a_steady_voice(f0_hz):
    recipe = RECIPES["prosody"]
    features = extract_features(harmonic_voice(f0_hz, 0.3, 2.0, 16000), 16000, recipe)
    inner = features[4:-4]  # away from the edges of the sound
    np.testing.assert_allclose(inner[:, 2], np.log(f0_hz + 1) - 4, atol=0.01)  # log(F0 + 1) - 4
    np.testing.assert_allclose(inner[:, 3], 0.0, atol=1e-3)  # steady: dF0 = 0


def test_prosody_energy_grows_with_loudness_and_silence_reads_zero():
    recipe = RECIPES["prosody"]
    quiet, loud = harmonic_voice(150.0, 0.05, 1.0, 16000), harmonic_voice(150.0, 0.5, 1.0, 16000)
    silence = np.zeros(16000, dtype=np.float32)
    features = extract_features(np.concatenate([quiet, loud, silence]), 16000, recipe)
    energy = features[:, 0]
    assert energy[25:35].mean() > energy[5:15].mean() + 0.05  # +20 dB is about +0.2 in log(dB)
    np.testing.assert_array_equal(features[44:56], 0.0)  # E, dE, P, dP all 0 in silence
    assert features[:, 1].max() > 0 > features[:, 1].min()  # dE rises at the onset, falls after


def test_resampled_input_gives_the_features_of_the_resampled_signal():
    recipe = RECIPES["mfcc"]
    samples = synthetic_voice(1.0, 48000, seed=8)
    from gesture_robot.audio import resample

    direct = extract_features(resample(samples, 48000, 16000), 16000, recipe)
    np.testing.assert_array_equal(extract_features(samples, 48000, recipe), direct)


@pytest.mark.parametrize(
    "rate, n_fft, n_mels, fmin, fmax", [(16000, 512, 64, 20.0, 8000.0), (44100, 2048, 40, 0.0, 22050.0)]
)
def test_mel_filterbank_equals_librosa(rate, n_fft, n_mels, fmin, fmax):
    librosa = pytest.importorskip("librosa")
    from gesture_robot.audio.spectrogram import slaney_mel_filterbank

    ours = slaney_mel_filterbank(rate, n_fft, n_mels, fmin, fmax)
    theirs = librosa.filters.mel(sr=rate, n_fft=n_fft, n_mels=n_mels, fmin=fmin, fmax=fmax)
    np.testing.assert_allclose(ours, theirs, atol=1e-7)  # librosa rounds to float32


def test_dct_matrix_equals_scipy_orthonormal_dct():
    from scipy.fft import dct

    from gesture_robot.audio.mfcc import dct_ortho_matrix

    values = np.random.default_rng(2).standard_normal((7, 26))
    np.testing.assert_allclose(
        values @ dct_ortho_matrix(26, 13).T, dct(values, type=2, norm="ortho")[:, :13], atol=1e-12
    )


def test_importing_the_audio_package_leaves_scipy_signal_and_librosa_unloaded():
    import subprocess
    import sys

    code = "import sys, gesture_robot.audio; print('scipy.signal' in sys.modules, 'librosa' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]  # each costs seconds at daemon start on a busy CPU


@pytest.mark.parametrize("name", sorted(RECIPES))
def test_features_are_finite_for_digital_silence_and_speech(name):
    recipe = RECIPES[name]
    samples = np.concatenate([np.zeros(8000, dtype=np.float32), synthetic_voice(1.0, 16000, seed=9)])
    features = extract_features(samples, 16000, recipe)
    assert features.shape[1] == recipe.n_features and abs(features.shape[0] - 30) <= 1  # 1.5 s at 20 fps
    assert np.isfinite(features).all()


def test_every_feature_component_has_one_stream_builder_and_its_own_column_count():
    from gesture_robot.audio.extract import STREAM_BUILDERS
    from gesture_robot.audio.recipes import COMPONENTS

    assert set(STREAM_BUILDERS) == set(COMPONENTS.values())
    for name, recipe in RECIPES.items():
        widths = {component: getattr(recipe, component).n_columns for component in recipe.components}
        assert (
            sum(widths.values())
            == recipe.n_features
            == extract_features(synthetic_voice(0.5, recipe.sample_rate), recipe.sample_rate, recipe).shape[1]
        ), name
