"""Steadied inference: the output averaged over K sub-frame shifts of the feature analysis."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gesture_robot.audio import RECIPES, FeatureRecipe, extract_features, load_audio
from gesture_robot.bench.features import voice_like
from gesture_robot.bench.steadied import delayed, median_correlation
from gesture_robot.errors import ConfigError
from gesture_robot.model import load_model
from gesture_robot.model.steadied import (
    SteadiedPoseStream,
    StreamingShift,
    analysis_shifts_samples,
    shifted,
    steadied_positions,
)

RATE = 16000


def test_shifts_are_centred_within_one_frame_and_one_phase_is_no_shift():
    assert analysis_shifts_samples(1, 20.0, 44100) == [0]
    shifts = analysis_shifts_samples(4, 20.0, 44100)
    assert shifts == [-827, -276, 276, 827]  # (k + 0.5) / 4 - 0.5 of 2205 samples
    assert sum(shifts) == 0 and max(shifts) - min(shifts) < 44100 / 20


@pytest.mark.parametrize("shift", [-37, 0, 29, 500])
def test_streaming_shift_equals_the_offline_shift_for_any_blocks_and_keeps_the_length(shift: int):
    rng = np.random.default_rng(1)
    samples = rng.standard_normal(1000)
    stream = StreamingShift(shift)
    cuts = np.sort(rng.choice(np.arange(1, 1000), 12, replace=False))
    pieces = [stream.push(block) for block in np.split(samples, cuts)] + [stream.flush()]
    streamed = np.concatenate(pieces)
    expected = shifted(samples, shift)
    assert streamed.size == samples.size and np.array_equal(streamed, expected)
    if shift > 0:
        assert np.array_equal(expected[:-shift], samples[shift:]) and not expected[-shift:].any()
    elif shift < 0:
        assert np.array_equal(expected[-shift:], samples[:shift]) and not expected[:-shift].any()


def _demo_with_phases(phases: int):
    model = load_model("demo_model")
    model.recipe = dataclasses.replace(model.recipe, analysis_phases=phases)
    return model


def test_one_phase_is_exactly_the_plain_analysis():
    model = _demo_with_phases(1)
    samples = voice_like(2.0, RATE)
    plain = model.predict_features(extract_features(samples, RATE, model.recipe))
    assert np.array_equal(model.generate(samples, RATE), plain)
    assert np.array_equal(steadied_positions(_demo_with_phases(3), samples, RATE, phases=1), plain)


def _mfcc_prosody_model(phases: int):
    """A small real model (random weights) on the paper's `mfcc+prosody` recipe, which streams exactly."""
    import torch
    from model_helpers import random_gesture_model

    from gesture_robot.model.skeleton import Skeleton

    torch.manual_seed(0)
    recipe = dataclasses.replace(RECIPES["mfcc+prosody"], analysis_phases=phases)
    skeleton = Skeleton("three", ("Hips", "Spine", "RightHand"))
    return random_gesture_model(
        recipe, skeleton, 3, 2, frame_widths=(16,), gru_units=8, gru_flavour="keras_reset_before", bottleneck=5
    )


def test_phases_stepped_together_give_each_phase_its_own_streams_poses():
    """`PhasePoseStreamer`: K streams in one array, each phase's poses those of its own `PoseStreamer`
    (to float32 rounding: BLAS blocks K x 61 rows differently from 61), pushed in any pieces."""
    model = _mfcc_prosody_model(3)
    frames = np.random.default_rng(5).standard_normal((3, 40, model.recipe.n_features)).astype(np.float32)
    together = model.streamer().phases(3)
    pieces = [together.push(frames[:, a:b]) for a, b in ((0, 1), (1, 9), (9, 9), (9, 40))]
    poses = np.concatenate([*pieces, together.finish()])
    assert poses.shape == (40, 3, 3, 3)
    for k in range(3):
        alone = model.streamer()
        own = np.concatenate([alone.push(frames[k]), alone.finish()])
        assert np.abs(poses[:, k] - own).max() <= 1e-6 * np.abs(own).max(), f"phase {k}"
        assert not np.array_equal(poses[:, k], poses[:, (k + 1) % 3])  # the phases' own frames, not one's
    with pytest.raises(ValueError, match="sampler"):
        load_model("demo_model").streamer().phases(2)  # its draws are per stream


@pytest.mark.parametrize("recipe_name", ["mfcc", "mfcc+prosody"])
def test_streaming_steadied_output_is_the_offline_one_for_the_same_k(recipe_name: str):
    """Per phase, the stream's features equal offline extraction of the shifted signal (the shared
    prosody: of the signal itself) bit for bit (exactly streaming recipes); the averaged poses do
    not depend on block sizes and match the offline (torch) average, both to float32 rounding."""
    from gesture_robot.model.steadied import join_columns, split_recipe

    model = _demo_with_phases(3) if recipe_name == "mfcc" else _mfcc_prosody_model(3)
    samples = voice_like(3.0, RATE, seed=2)
    cuts = np.cumsum(np.random.default_rng(3).integers(1, 700, 200))
    blocks = np.split(samples, cuts[cuts < samples.size])
    stream = SteadiedPoseStream(model, RATE)
    streamed_features = [[] for _ in range(3)]
    phase_features = stream.phase_features

    def recording(step):
        def recorded(*block):
            rows = step(*block)
            for k, phase_rows in enumerate(rows):
                streamed_features[k].append(phase_rows)
            return rows

        return recorded

    phase_features.push, phase_features.flush = recording(phase_features.push), recording(phase_features.flush)
    pushed = [stream.push(block) for block in blocks]
    poses = np.concatenate([p for _, p in pushed] + [stream.finish()])
    shifted_recipe, shared_recipe = split_recipe(model.recipe)
    assert (shared_recipe is None) == (recipe_name == "mfcc")
    for k, shift in enumerate(stream.shifts_samples):
        offline = extract_features(shifted(samples.astype(np.float64), shift), RATE, shifted_recipe)
        assert np.array_equal(np.concatenate(streamed_features[k]), offline), f"phase {k}"
    if shared_recipe is not None:
        whole = extract_features(samples, RATE, model.recipe)
        shared = extract_features(samples, RATE, shared_recipe)
        n = min(whole.shape[0], shared.shape[0])
        unshifted = extract_features(samples, RATE, shifted_recipe)[:n]
        assert np.array_equal(join_columns(model.recipe, unshifted, shared[:n]), whole[:n])
    one_push = SteadiedPoseStream(model, RATE)
    whole = np.concatenate([one_push.push(samples)[1], one_push.finish()])
    # The pose streamer's per-frame layers run as one matrix product per push: BLAS rounds a batch
    # of frames differently from single frames, by float32 rounding only.
    assert np.abs(poses - whole).max() <= 1e-6 * np.abs(whole).max()
    offline_poses = steadied_positions(model, samples, RATE)
    assert poses.shape == offline_poses.shape
    assert np.abs(poses - offline_poses).max() < 1e-4 * np.abs(offline_poses).max()
    # All frames but those the extractors' latency (and the latest phase's shift) holds until the end.
    extractors = [stream.phase_features] + ([stream.shared_extractor] if stream.shared_extractor else [])
    held_frames = int(
        np.ceil((max(e.latency_bound_seconds for e in extractors) + stream.extra_latency_seconds) * model.fps)
    )
    frames_reported = sum(n for n, _ in pushed)
    assert offline_poses.shape[0] - held_frames <= frames_reported <= offline_poses.shape[0]


def test_recipe_phase_count_round_trips_and_is_validated():
    recipe = RECIPES["iva19_trinity"]
    assert recipe.analysis_phases == 8
    assert FeatureRecipe.from_dict(recipe.to_dict()) == recipe
    older = {k: v for k, v in recipe.to_dict().items() if k != "analysis_phases"}
    assert FeatureRecipe.from_dict(older).analysis_phases == 1  # checkpoints from before: one phase
    with pytest.raises(ConfigError, match="recipe.analysis_phases"):
        dataclasses.replace(recipe, analysis_phases=0)


@pytest.mark.slow
def test_steadied_output_on_the_golden_case_agrees_better_with_its_time_shifted_versions(iva19_dir: Path):
    """Delaying the audio by a few ms (less than a frame) should not change the motion."""
    model = load_model("iva19_trinity")
    samples, rate = load_audio(iva19_dir / "golden" / "synthetic_voice_44k.wav")

    def agreement(phases: int) -> float:
        reference = steadied_positions(model, samples, rate, phases)
        delays = (44, 101)  # 1 and 2.3 ms at 44.1 kHz
        return float(
            np.mean(
                [
                    median_correlation(
                        reference,
                        steadied_positions(
                            model, np.concatenate([np.zeros(d, np.float32), samples])[: samples.size], rate, phases
                        ),
                    )
                    for d in delays
                ]
            )
        )

    single, steadied = agreement(1), agreement(model.recipe.analysis_phases)
    assert steadied > single + 0.02


@pytest.mark.slow
def test_bench_gives_cost_and_steadiness_rows_for_each_phase_count():
    from gesture_robot.bench import BENCH_MODULES, BenchOptions
    from gesture_robot.bench import steadied as steadied_bench

    assert "steadied" in BENCH_MODULES
    rows = steadied_bench.run(BenchOptions(quick=True))
    figures = {row.figure: row for row in rows}
    phases = RECIPES["iva19_trinity"].analysis_phases  # the published recipe's own phase count
    cost = figures[f"K={phases}: streaming cost per pose, mean CPU"]
    assert cost.unit == "ms" and 0.0 < cost.value
    assert cost.goal == "<= 2 ms" and cost.met == (cost.value <= 2.0)
    for delay in steadied_bench.QUICK_DELAYS_SECONDS:
        assert -1.0 <= figures[f"K={phases}: self-agreement under a {delay * 1000:g} ms delay"].value <= 1.0
    worst = figures[f"K={phases}: self-agreement, worst of {len(steadied_bench.QUICK_DELAYS_SECONDS)} delays"]
    assert worst.goal == ">= 0.95" and worst.met == (worst.value >= 0.95)
    assert figures[f"K={phases}: jerk"].value > 0
    assert len(rows) == 5 + len(steadied_bench.QUICK_DELAYS_SECONDS)


@pytest.mark.slow
def test_the_published_model_moves_the_same_under_sub_frame_delays_of_recorded_speech():
    """Self-agreement >= 0.95 at the recipe's phase count, on recorded human speech (alsa-utils'
    voice prompts, 48 kHz resampled to 44.1: full band) delayed by 2.3 and 10 ms (the worst delays
    of the measured table in audio/recipes.py); the single analysis falls far below."""
    from gesture_robot.bench.steadied import recorded_speech

    rate = 44100
    samples = recorded_speech(rate)
    if samples is None:
        pytest.skip("no recorded speech in /usr/share/sounds/alsa: install Debian's alsa-utils (tools/setup.sh)")
    model = load_model("iva19_trinity")

    def agreements(phases: int) -> list[float]:
        reference = steadied_positions(model, samples, rate, phases)
        return [
            median_correlation(reference, steadied_positions(model, delayed(samples, delay_s, rate), rate, phases))
            for delay_s in (0.0023, 0.010)
        ]

    assert min(agreements(model.recipe.analysis_phases)) >= 0.95
    assert max(agreements(1)) < 0.9
