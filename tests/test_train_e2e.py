"""`gesture-robot train` end to end on a small synthetic corpus (real WAV + BVH files).

A tiny model (a few thousand weights, short windows) is trained through the real pipeline:
dataset discovery, split, feature extraction, BVH forward kinematics, the DAE, SpeechE,
checkpoint and loss plot. The figures asserted are the issue's: the model beats the static
mean pose on APE, moves during speech and rests in pauses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from corpus_helpers import read_corpus_info
from train_helpers import run_train, train_args

from gesture_robot.cli import main
from gesture_robot.model.evaluate import evaluate_models, joint_group
from gesture_robot.model.gesture_model import GestureModel
from gesture_robot.model.metrics import speech_pause_motion
from gesture_robot.model.train_loop import load_state, state_path_for
from gesture_robot.motion import discover_pairs, load_take
from gesture_robot.motion.synth_corpus import write_corpus

pytestmark = pytest.mark.slow

#: A model small enough to train in seconds on 2 busy cores, but the paper's structure. The DAE
#: learns at 1e-3, not the paper's 1e-4: 20 epochs of this corpus are ~540 steps, the paper's ~32,000.
TINY = dict(
    recipe="mfcc",
    past_frames=6,
    future_frames=4,
    bottleneck=24,
    dae_learning_rate="1e-3",
    frame_widths=(48, 48),
    gru_units=32,
    dae_batch=64,
    speech_batch=128,
    split=(6, 1, 1),
    threads=1,
    progress=False,
)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("synth")
    write_corpus(folder, takes=8, seconds=12, seed=3, voice="synthetic", progress=False)  # no TTS: any speech trains
    return folder


@pytest.fixture(scope="module")
def trained(corpus: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    output = tmp_path_factory.mktemp("model") / "tiny.pt"
    assert run_train(corpus, output, **TINY, dae_epochs=20, speech_epochs=25) == 0
    return output


def test_training_writes_a_model_with_its_settings_and_a_loss_plot(trained: Path) -> None:
    model = GestureModel.load(trained)
    assert model.kind == "speech_e+motion_d"
    assert (model.past_frames, model.future_frames) == (6, 4)
    assert model.recipe.name == "mfcc" and len(model.joint_names) == 46
    assert model.provenance["split"]["test"] and model.provenance["stages"]["speech"]["epochs"] >= 1
    plot = trained.with_name("tiny.losses.png")
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 10_000


def test_trained_model_beats_the_static_mean_pose_on_ape(trained: Path, corpus: Path) -> None:
    evaluation = evaluate_models(corpus, {"tiny": GestureModel.load(trained)})
    by_name = {s.name: s for s in evaluation.summaries}
    assert by_name["tiny"].ape_mean < 0.9 * by_name["static mean pose"].ape_mean
    assert by_name["tiny"].acceleration_mean > 0.0


def test_trained_model_moves_during_speech_and_rests_in_pauses(trained: Path, corpus: Path) -> None:
    model = GestureModel.load(trained)
    info = read_corpus_info(corpus)
    test_name = model.provenance["split"]["test"][0]
    pair = next(p for p in discover_pairs(corpus) if p.name == test_name)
    take = load_take(pair, model.recipe)
    positions = model.predict_features(take.features)
    intervals = next(t.speech_intervals_s for t in info.takes if t.name == test_name)
    hands = joint_group(model.joint_names, "hands")
    truth = speech_pause_motion(take.positions, intervals, model.fps, hands)
    rest = model.predict_features(np.repeat(model.pad_frame[None], 40, axis=0))[-1]  # its pose in silence
    predicted = speech_pause_motion(positions, intervals, model.fps, hands, rest_pose=rest)
    assert truth.excursion_ratio > 3.0  # the corpus itself gestures only with speech
    assert predicted.excursion_ratio > 3.0  # and so does the trained model: hands out, then back
    assert predicted.speech_speed > 0.15 * truth.speech_speed  # it moves while speech is heard


def test_stage_dae_then_stage_speech_give_a_model(corpus: Path, tmp_path: Path) -> None:
    output = tmp_path / "two_step.pt"
    assert run_train(corpus, output, **TINY, stage="dae", dae_epochs=2) == 0
    assert not output.exists() and load_state(state_path_for(output, "dae")).finished
    assert run_train(corpus, output, **TINY, stage="speech", speech_epochs=2, chunk_frames=16) == 0
    assert GestureModel.load(output).kind == "speech_e+motion_d"


def test_stage_speech_without_a_trained_dae_is_refused_clearly(
    corpus: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(train_args(corpus, tmp_path / "m.pt", **TINY, stage="speech"))
    assert code == 2
    assert "needs a trained DAE" in capsys.readouterr().err


def test_baseline_stage_predicts_pose_and_velocity(corpus: Path, tmp_path: Path) -> None:
    output = tmp_path / "baseline.pt"
    # chunks of one frame: independent windows
    assert run_train(corpus, output, **TINY, stage="baseline", speech_epochs=3, chunk_frames=1) == 0
    model = GestureModel.load(output)
    assert model.kind == "baseline"
    assert model.speech_encoder.config.output_size == 2 * 46 * 3  # pose + velocity
    assert model.predict_features(np.zeros((30, model.n_features), np.float32)).shape == (30, 46, 3)
