"""Praat pitch of overlapping pieces, each frame analysed once (`gesture_robot.audio.praat_pitch`)."""

from __future__ import annotations

import numpy as np
import parselmouth
import pytest

from gesture_robot.audio import load_audio
from gesture_robot.audio.praat_intensity import piece_intensity
from gesture_robot.audio.praat_pitch import PiecePitch, pitch_grid
from gesture_robot.audio.praat_settings import PraatSettings
from gesture_robot.audio.prosody import grid_count, praat_raw_values
from gesture_robot.audio.recipes import IVA19_PROSODY
from tests.conftest import ALSA_SPEECH

SETTINGS = PraatSettings(step_seconds=IVA19_PROSODY.step_seconds)


def recorded_speech(sample_rate: int) -> np.ndarray:
    if not ALSA_SPEECH:
        pytest.skip("no recorded speech (alsa-utils' /usr/share/sounds/alsa)")
    return np.concatenate([load_audio(path, sample_rate)[0] for path in ALSA_SPEECH]).astype(np.float64)


def clicks_and_silence(sample_rate: int) -> np.ndarray:
    """A voiced hum with a loud click (a frame louder than a later piece's global peak) and 3 s of zeros."""
    rng = np.random.default_rng(3)
    t = np.arange(int(3.0 * sample_rate)) / sample_rate
    hum = 0.2 * np.sin(2 * np.pi * (120 + 40 * np.sin(2 * np.pi * 0.7 * t)) * t) + 0.01 * rng.standard_normal(t.size)
    hum[int(1.3 * sample_rate)] = 0.9
    return np.concatenate([hum, np.zeros(3 * sample_rate), hum[::-1]])


def segment_pieces(n_samples: int, sample_rate: int, segment_seconds: float = 0.5, margin_seconds: float = 1.0):
    """(start, stop, times) of each piece `ProsodyStream` hands Praat (the published recipe's twin)."""
    segment, margin = round(segment_seconds * sample_rate), round(margin_seconds * sample_rate)
    total = grid_count(n_samples, sample_rate, SETTINGS.step_seconds)
    grid = np.arange(total)
    owner = (grid * SETTINGS.step_seconds * sample_rate // segment).astype(int)
    for index in range(int(owner.max()) + 1):
        times = grid[owner == index] * SETTINGS.step_seconds
        yield max(0, index * segment - margin), min(n_samples, (index + 1) * segment + margin), times


@pytest.mark.parametrize(
    "signal, sample_rate", [(recorded_speech, 44100), (clicks_and_silence, 44100), (clicks_and_silence, 16000)]
)
def test_pieces_get_to_pitch_s_own_values(signal, sample_rate: int):
    """Bit for bit what `To Pitch` of each whole piece gives, also where a piece must be analysed whole
    (silence, a click louder than a later piece's peak, steps that are not whole samples at 16 kHz)."""
    samples = signal(sample_rate)
    pieces = PiecePitch(SETTINGS, sample_rate)
    plain_frames = 0
    for start, stop, times in segment_pieces(samples.size, sample_rate):
        piece = samples[start:stop]
        plain, _ = praat_raw_values(piece, sample_rate, start, times, SETTINGS)
        shared, _ = praat_raw_values(piece, sample_rate, start, times, SETTINGS, pieces)
        np.testing.assert_array_equal(shared, plain, err_msg=f"piece from sample {start}")
        plain_frames += pitch_grid(start, piece.size, sample_rate, SETTINGS).n_frames
    if sample_rate == 44100:  # a step is 245.0 samples there: neighbouring pieces share their frames
        assert pieces.frames_analysed < 0.4 * plain_frames


@pytest.mark.parametrize("start, n_samples", [(0, 66150), (22050, 110250), (507150, 100962), (12345, 4000)])
def test_the_grid_is_the_one_praat_puts_on_the_sound(start: int, n_samples: int):
    samples = np.random.default_rng(start).standard_normal(n_samples)
    sound = parselmouth.Sound(samples, sampling_frequency=44100, start_time=start / 44100)
    pitch = sound.to_pitch(time_step=SETTINGS.step_seconds, pitch_floor=75.0, pitch_ceiling=600.0)
    grid = pitch_grid(start, n_samples, 44100, SETTINGS)
    assert (grid.n_frames, grid.first_time) == (pitch.nx, pitch.x1)
    np.testing.assert_array_equal(grid.first_time + np.arange(grid.n_frames) * SETTINGS.step_seconds, pitch.xs())


def test_an_intensity_clipped_against_a_smaller_peak_is_analysed_again_not_guessed():
    """Praat clips a frame's intensity (local peak / the sound's peak) at 1: the local peak is then
    unknown, so a later piece with a larger peak must analyse the frame anew."""
    sample_rate = 44100
    t = np.arange(int(2.5 * sample_rate)) / sample_rate
    samples = 0.1 * np.sin(2 * np.pi * 140 * t)
    samples[t < 0.6] -= 0.5  # the local mean far from the piece's mean
    samples[int(0.3 * sample_rate)] = 0.9  # a click whose local peak (about 1.4) is beyond the piece's peak
    samples[int(2.2 * sample_rate)] = 3.0  # later, a louder one: the next piece's peak
    pieces = PiecePitch(SETTINGS, sample_rate)
    times = np.arange(20, 60) * SETTINGS.step_seconds
    for stop in (int(1.5 * sample_rate), samples.size):
        before = pieces.frames_analysed
        shared, _ = praat_raw_values(samples[:stop], sample_rate, 0, times, SETTINGS, pieces)
        plain, _ = praat_raw_values(samples[:stop], sample_rate, 0, times, SETTINGS)
        np.testing.assert_array_equal(shared, plain)
    assert pieces.frames_analysed - before >= pitch_grid(0, samples.size, sample_rate, SETTINGS).n_frames


@pytest.mark.parametrize(
    "signal, sample_rate", [(recorded_speech, 44100), (clicks_and_silence, 44100), (clicks_and_silence, 16000)]
)
def test_intensity_from_the_frames_the_times_read_is_to_intensity_s_own(signal, sample_rate: int):
    """`praat_intensity.piece_intensity`: Praat analyses the segment and a few frames around it, not
    the 2 s of margins; bit for bit `To Intensity` of the whole piece, then `get_value`."""
    samples = signal(sample_rate)
    for start, stop, times in segment_pieces(samples.size, sample_rate):
        sound = parselmouth.Sound(samples[start:stop], sampling_frequency=sample_rate, start_time=start / sample_rate)
        whole = sound.to_intensity(minimum_pitch=SETTINGS.intensity_min_pitch_hz, time_step=SETTINGS.step_seconds)
        plain = np.array([whole.get_value(t) for t in times])
        part = piece_intensity(sound, samples[start:stop], sample_rate, start, times, SETTINGS)
        np.testing.assert_array_equal(part, plain, err_msg=f"piece from sample {start}")
