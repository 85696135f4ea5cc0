"""K shifted frame streams computed from one signal (`gesture_robot.audio.framing.ShiftedFrameStreams`)."""

from __future__ import annotations

import numpy as np
import pytest

from gesture_robot.audio import RECIPES
from gesture_robot.audio.extract import FeaturePipeline
from gesture_robot.audio.framing import FrameStream, ShiftedFrameStreams
from gesture_robot.bench.features import voice_like
from gesture_robot.model.steadied import shifted, split_recipe


def frame_stream(recipe_name: str) -> FrameStream:
    (stream,) = FeaturePipeline(split_recipe(RECIPES[recipe_name])[0]).streams
    assert isinstance(stream, FrameStream)
    return stream


def signal(sample_rate: int, seconds: float) -> np.ndarray:
    """Voice-like audio with a stretch of digital silence in it (where cepstra cancel to near zero)."""
    samples = voice_like(seconds, sample_rate, seed=4).astype(np.float64)
    samples[int(0.3 * samples.size) : int(0.45 * samples.size)] = 0.0
    return samples


@pytest.mark.parametrize(
    "recipe_name, sample_rate, seconds, shifts",
    [
        ("iva19_trinity", 44100, 2.0, [-965, -689, -138, 0, 138, 965]),  # MFCC, pre-emphasis, every 3rd frame
        ("mfcc", 16000, 1.5, [-350, -50, 50, 350]),  # the paper's MFCC
        ("spectrogram", 16000, 1.5, [-350, 1, 350]),  # no pre-emphasis, blocks of frames averaged
        ("iva19_trinity", 44100, 0.01, [-965, -100, 300, 965]),  # shorter than a frame, and than the shifts
    ],
)
def test_each_phase_is_a_frame_stream_of_the_shifted_signal(recipe_name, sample_rate, seconds, shifts):
    samples = signal(sample_rate, seconds)
    blocks = np.split(samples, np.cumsum(np.random.default_rng(1).integers(1, 1500, 200)).clip(0, samples.size))
    together = ShiftedFrameStreams(frame_stream(recipe_name), shifts)
    rows: list[list[np.ndarray]] = [[] for _ in shifts]
    for block in [*blocks, None]:
        for k, phase_rows in enumerate(together.push(block) if block is not None else together.flush()):
            rows[k].append(phase_rows)
    for k, shift in enumerate(shifts):
        alone = frame_stream(recipe_name)
        expected = np.concatenate([alone.push(shifted(samples, shift)), alone.flush()])
        got = np.concatenate(rows[k])
        assert got.shape == expected.shape, f"shift {shift}"
        # The same samples reach each frame; one product over all phases' frames rounds its sums apart.
        assert np.abs(got - expected).max(initial=0.0) <= 1e-12 * max(1.0, np.abs(expected).max(initial=0.0))


def test_a_phase_gets_each_frame_once_its_samples_have_arrived_and_not_before():
    """A positive shift reads later audio: its frames come out later, as its own stream's would."""
    sample_rate, shifts = 44100, [-965, 965]
    samples = signal(sample_rate, 1.0)
    together = ShiftedFrameStreams(frame_stream("iva19_trinity"), shifts)
    alone = [frame_stream("iva19_trinity") for _ in shifts]
    from gesture_robot.model.steadied import StreamingShift

    moves = [StreamingShift(shift) for shift in shifts]
    for first in range(0, samples.size, 441):
        block = samples[first : first + 441]
        counts = [rows.shape[0] for rows in together.push(block)]
        assert counts == [stream.push(move.push(block)).shape[0] for stream, move in zip(alone, moves)]
