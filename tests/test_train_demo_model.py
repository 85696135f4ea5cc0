"""The shipped default model (gesture_robot/data/demo_model.pt): small, live-friendly, it samples
varied gestures, uses the two arms differently with voices it never heard, and rests in pauses;
its regression output (the paper's model) stays available."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gesture_robot.audio import load_audio
from gesture_robot.model import DEFAULT_MODEL_PATH, GestureModel, load_model
from gesture_robot.model.gesture_stats import arm_joints, generator_stats, overall
from gesture_robot.model.metrics import average_position_error
from gesture_robot.model.sampling import SamplingOptions
from gesture_robot.motion import discover_pairs, load_take
from gesture_robot.motion.synth_corpus import write_corpus

pytestmark = pytest.mark.slow

#: The voices tools/make_demo_model.sh holds out of the model's training corpus (HELD_OUT in tools/heldout_speech.sh).
HELD_OUT_SPEAKERS = ["flite:slt", "festival:cmu_us_slt_arctic_hts", "espeak-ng:en-gb-x-gbcwmd+*", "espeak-ng:*+f5"]


def test_demo_model_is_small_samples_and_looks_half_a_second_ahead() -> None:
    assert DEFAULT_MODEL_PATH.stat().st_size < 3 * 1024 * 1024  # "a few MB at most"
    model = GestureModel.load(DEFAULT_MODEL_PATH, load_model().sampling)
    assert model.kind == "speech_e+motion_d" and model.n_joints == 46
    assert model.future_frames == 10 and model.fps == 20.0  # 0.5 s lookahead for live use
    assert model.samples and model.sampler.config.components == 4
    assert model.sampler.config.persistence == 0.85  # a component is kept for ~7 frames
    assert model.provenance["made_by"].endswith("train")
    assert model.provenance["sampler"]["made_by"] == "gesture-robot train --stage sampler"
    assert Path(__file__).resolve().parents[1].joinpath("tools", "make_demo_model.sh").exists()


@pytest.fixture(scope="module")
def unheard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two takes spoken only by voices the default model never heard (seed 12345; it saw seed 0)."""
    folder = tmp_path_factory.mktemp("unheard")
    write_corpus(folder, takes=2, seconds=24, seed=12345, speakers=HELD_OUT_SPEAKERS, progress=False)
    return folder


def test_demo_model_uses_the_arms_differently_with_unheard_voices_and_rests_in_pauses(unheard: Path) -> None:
    model = load_model()
    arm = arm_joints(model.joint_names)
    rows = [
        generator_stats(pair.name, model, *load_audio(pair.audio_path), arm, band_limit=False)
        for pair in discover_pairs(unheard)
    ]
    drawn = overall("default", rows)
    assert drawn.arm_variance > 200.0  # cm²: the arms move a lot (the old demo: 91 on real speech)
    assert drawn.mirror_correlation < 0.6  # and not as mirror images of each other
    assert drawn.speed_ratio > 2.0  # the hands move in speech and rest in pauses
    assert drawn.jerk < 1.5  # cm/frame³: smooth


def test_demo_models_regression_output_beats_the_mean_pose_and_draws_are_reproducible(unheard: Path) -> None:
    model = load_model()
    regression = model.with_sampling(None)
    for pair in discover_pairs(unheard):
        take = load_take(pair, model.recipe)
        positions = regression.predict_features(take.features)
        still = np.broadcast_to(model.mean_pose, take.positions.shape)
        assert average_position_error(positions, take.positions) < 0.9 * average_position_error(still, take.positions)
        first = model.with_sampling(SamplingOptions(seed=5, temperature=1.0)).predict_features(take.features)
        assert np.array_equal(
            first, model.with_sampling(SamplingOptions(seed=5, temperature=1.0)).predict_features(take.features)
        )


@pytest.fixture(scope="module")
def recorded_speech_stats(tmp_path_factory: pytest.TempPathFactory):
    """The default model's draws on alsa-utils' voice prompts (a human voice at 48 kHz) joined with
    3 s pauses and a talk's pauses, each of digital zeros, the int16 floor and the room tone."""
    from gesture_robot.audio.recorded_speech import alsa_prompts, write_recorded_speech_set

    source = alsa_prompts()
    if source is None:
        pytest.skip("no recorded human speech: install Debian's alsa-utils (tools/setup.sh does) for its voice prompts")
    model = load_model()
    arm = arm_joints(model.joint_names)
    paths = write_recorded_speech_set(tmp_path_factory.mktemp("recorded"), [source])
    return overall("default", [generator_stats(p.stem, model, *load_audio(p), arm) for p in paths])


def test_demo_model_on_recorded_human_speech_meets_the_goals_of_movement_smoothness_and_band(
    recorded_speech_stats,
) -> None:
    from gesture_robot.model.gesture_stats import meets_goal

    for figure in ("arm_variance", "participation_ratio", "mirror_correlation", "jerk", "band_shift"):
        assert meets_goal(figure, getattr(recorded_speech_stats, figure)), (figure, recorded_speech_stats)


@pytest.mark.xfail(
    strict=True,
    reason="known miss (card, 'On recorded human speech'): the hands keep moving in real pauses, speed ratio 2.0",
)
def test_demo_model_rests_in_the_pauses_of_recorded_human_speech(recorded_speech_stats) -> None:
    assert recorded_speech_stats.speed_ratio >= 3.0
