"""`gesture-robot evaluate`: the paper's Table 1 rows and Figure 5 histograms on a real test split."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from model_helpers import random_gesture_model
from train_helpers import run_train, train_small_mfcc_model

from gesture_robot.audio import RECIPES
from gesture_robot.cli import main
from gesture_robot.errors import GestureRobotError
from gesture_robot.model.evaluate import GROUND_TRUTH, STATIC_MEAN_POSE, evaluate_models, joint_group
from gesture_robot.model.gesture_model import GestureModel, Skeleton
from gesture_robot.model.metrics import average_position_error
from gesture_robot.motion import discover_pairs, load_take
from gesture_robot.motion.synth_corpus import write_corpus
from gesture_robot.motion.trinity_skeleton import TRINITY_JOINT_NAMES

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("synth")
    write_corpus(folder, takes=6, seconds=8, seed=5, voice="synthetic", progress=False)  # no TTS: any speech does
    return folder


@pytest.fixture(scope="module")
def model_path(corpus: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    output = tmp_path_factory.mktemp("model") / "tiny.pt"
    train_small_mfcc_model(
        corpus, output, bottleneck=12, frame_widths=(24,), gru_units=16, dae_epochs=3, speech_epochs=3, split=(4, 1, 1)
    )
    return output


def _csv_rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="") as handle:
        return {row["model"]: row for row in csv.DictReader(handle)}


def test_cli_prints_the_table_and_saves_csv_with_reference_rows(
    corpus: Path, model_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    table = tmp_path / "table.csv"
    assert main(["-q", "evaluate", str(corpus), "--model", str(model_path), "-o", str(table)]) == 0
    printed = capsys.readouterr().out
    assert "APE (cm)" in printed and "static mean pose" in printed and "ground truth" in printed
    rows = _csv_rows(table)
    assert list(rows) == ["tiny", STATIC_MEAN_POSE, GROUND_TRUTH]
    assert float(rows[GROUND_TRUTH]["ape_mean"]) == 0.0
    assert float(rows[STATIC_MEAN_POSE]["acceleration_mean"]) == pytest.approx(0.0, abs=1e-9)
    truth = rows[GROUND_TRUTH]
    assert float(truth["acceleration_mean"]) > 0.0
    # per second = per frame x fps^2 (acceleration) and x fps^3 (jerk), at 20 fps
    assert float(truth["acceleration_per_s2_mean"]) == pytest.approx(400 * float(truth["acceleration_mean"]))
    assert float(truth["jerk_per_s3_std"]) == pytest.approx(8000 * float(truth["jerk_std"]))
    assert rows["tiny"]["files"] == "1" and rows["tiny"]["units"] == "cm"


def test_static_mean_pose_row_is_the_training_mean_held_still(corpus: Path, model_path: Path) -> None:
    model = GestureModel.load(model_path)
    evaluation = evaluate_models(corpus, {"tiny": model})
    test_name = model.provenance["split"]["test"][0]
    assert evaluation.test_files == [test_name]  # the split the model was trained with
    take = load_take(next(p for p in discover_pairs(corpus) if p.name == test_name), model.recipe)
    mean_pose = model.mean_pose
    expected = average_position_error(np.broadcast_to(mean_pose, take.positions.shape), take.positions)
    static = next(s for s in evaluation.summaries if s.name == STATIC_MEAN_POSE)
    assert static.ape_mean == pytest.approx(expected, rel=1e-6)
    assert static.ape_std == 0.0 and static.n_files == 1


def test_histograms_are_drawn_for_all_joints_shoulders_and_hands(
    corpus: Path, model_path: Path, tmp_path: Path
) -> None:
    picture = tmp_path / "fig5.png"
    assert main(["-q", "evaluate", str(corpus), "--model", str(model_path), "--histograms", str(picture)]) == 0
    height, width = matplotlib.image.imread(picture).shape[:2]
    assert width > 2.5 * height  # three panels side by side
    assert picture.stat().st_size > 20_000


def test_two_models_get_one_row_each(corpus: Path, model_path: Path, tmp_path: Path) -> None:
    copy = tmp_path / "again.pt"
    copy.write_bytes(model_path.read_bytes())
    table = tmp_path / "two.csv"
    assert (
        main(["-q", "evaluate", str(corpus), "--model", str(model_path), "--model", str(copy), "-o", str(table)]) == 0
    )
    rows = _csv_rows(table)
    assert list(rows)[:2] == ["tiny", "again"]
    assert rows["tiny"]["ape_mean"] == rows["again"]["ape_mean"]


def test_joint_groups_follow_bvh_naming() -> None:
    names = TRINITY_JOINT_NAMES
    assert [names[i] for i in joint_group(names, "shoulders")] == ["RightArm", "LeftArm"]
    assert [names[i] for i in joint_group(names, "hands")] == ["RightHand", "LeftHand"]
    other = ("pelvis", "l_shoulder", "l_elbow", "l_wrist", "l_index1", "r_shoulder", "r_wrist")
    assert joint_group(other, "shoulders") == [1, 5] and joint_group(other, "hands") == [3, 6]


def test_a_model_for_another_skeleton_is_refused(corpus: Path) -> None:
    two_joints = random_gesture_model(RECIPES["mfcc"], Skeleton("two", ("a", "b")))
    with pytest.raises(GestureRobotError, match="2 joints .* 46"):
        evaluate_models(corpus, {"two": two_joints}, split=(4, 1, 1))


@pytest.fixture(scope="module")
def fgd_embedder_path(corpus: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    output = tmp_path_factory.mktemp("fgd") / "corpus.fgd.pt"
    assert run_train(corpus, output, stage="fgd-embedder", split=(4, 1, 1), epochs=4, threads=1, progress=False) == 0
    return output


def test_the_fgd_embedders_numpy_convolution_is_torchs() -> None:
    import torch

    from gesture_robot.model.fgd_embedder import KERNEL, PADDING, STRIDE, _conv1d

    torch.manual_seed(0)
    layer = torch.nn.Conv1d(5, 7, KERNEL, STRIDE, PADDING).double()
    x = torch.randn(3, 5, 32, dtype=torch.float64)
    expected = layer(x).detach().numpy()
    got = _conv1d(x.numpy(), layer.weight.detach().numpy(), layer.bias.detach().numpy())
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_fgd_grows_with_how_far_motion_is_from_the_datasets(corpus: Path, fgd_embedder_path: Path) -> None:
    from gesture_robot.model.fgd_embedder import FgdEmbedder, fgd

    embedder = FgdEmbedder.load(fgd_embedder_path)
    real = [take.positions for take in (load_take(p, RECIPES["mfcc"]) for p in discover_pairs(corpus))]
    centre = [r.mean(axis=0) for r in real]
    exaggerated = [[c + scale * (r - c) for r, c in zip(real, centre)] for scale in (1.0, 1.2, 2.0, 4.0)]
    distances = [fgd(embedder, motion, real) for motion in exaggerated]
    assert distances[0] == pytest.approx(0.0, abs=1e-4)  # -2 x 32 x 1e-6: the reference's epsilon
    assert distances[1] < distances[2] < distances[3]
    still = [np.broadcast_to(c, r.shape) for r, c in zip(real, centre)]
    assert fgd(embedder, still, real) > distances[1]


def test_evaluate_adds_each_rows_fgd_to_the_test_motion(
    corpus: Path, model_path: Path, fgd_embedder_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "table.csv"
    assert (
        main(
            [
                "-q",
                "evaluate",
                str(corpus),
                "--model",
                str(model_path),
                "--no-gestures",
                "-o",
                str(out),
                "--fgd-embedder",
                str(fgd_embedder_path),
            ]
        )
        == 0
    )
    assert "FGD" in capsys.readouterr().out
    rows = _csv_rows(out)
    assert float(rows[GROUND_TRUTH]["fgd"]) == 0.0
    assert float(rows["tiny"]["fgd"]) > 0 and float(rows[STATIC_MEAN_POSE]["fgd"]) > 0


def test_an_fgd_embedder_of_another_skeleton_is_refused(
    corpus: Path, model_path: Path, fgd_embedder_path: Path, tmp_path: Path
) -> None:
    from gesture_robot.model.fgd_embedder import FgdEmbedder

    embedder = FgdEmbedder.load(fgd_embedder_path)
    embedder.joint_names = embedder.joint_names[:-1]
    with pytest.raises(GestureRobotError, match="trained on a skeleton of"):
        evaluate_models(
            corpus, {"tiny": GestureModel.load(model_path)}, gesture_statistics=False, fgd_embedder=embedder
        )
    not_an_embedder = tmp_path / "model_as_embedder.pt"
    not_an_embedder.write_bytes(model_path.read_bytes())
    assert (
        main(["-q", "evaluate", str(corpus), "--model", str(model_path), "--fgd-embedder", str(not_an_embedder)]) == 2
    )
