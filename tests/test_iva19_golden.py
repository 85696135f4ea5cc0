"""The authors' published model, imported, reproduces what their own code computed (golden file).

Skips (saying why) where ../shared/reference/iva19_trinity is absent: see tests/conftest.py.
Golden: `features` (159 x 30, the centre frame of each window), `z` (159 x 112, SpeechE output),
`positions` (159 x 138, decoded joints, ~cm).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from gesture_robot.audio import load_audio
from gesture_robot.cli import main
from gesture_robot.model.gesture_model import GestureModel
from gesture_robot.model.iva19 import load_dae
from gesture_robot.model.streaming import load_streamer
from gesture_robot.retarget import TRINITY46_JOINT_NAMES

#: Float32 precision of z (|z| <= 0.5): what one float32 network evaluation can differ by.
Z_TOLERANCE = 1e-5
#: The issue's bound for positions, in the skeleton's ~cm units.
POSITION_TOLERANCE_CM = 0.01


@pytest.fixture(scope="module")
def golden(iva19_dir: Path) -> dict[str, np.ndarray]:
    with np.load(iva19_dir / "golden" / "golden_synthetic_voice_44k.npz") as data:
        return {key: data[key] for key in data.files}


@pytest.fixture(scope="module")
def imported_path(iva19_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The model as `gesture-robot import-iva19 DIR -o MODEL` writes it."""
    path = tmp_path_factory.mktemp("iva19") / "iva19.pt"
    assert main(["import-iva19", str(iva19_dir), "-o", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def model(imported_path: Path) -> GestureModel:
    return GestureModel.load(imported_path)


def test_imported_model_describes_itself_as_the_readme_says(model: GestureModel):
    assert model.kind == "speech_e+motion_d"
    assert model.recipe.name == "iva19_trinity" and model.n_features == 30 and model.fps == 20.0
    assert (model.past_frames, model.future_frames, model.window_frames) == (30, 30, 61)
    assert model.joint_names == TRINITY46_JOINT_NAMES and len(model.joint_names) == 46
    assert model.joint_names[9:12] == ("RightArm", "RightForeArm", "RightHand")
    assert (model.skeleton.units, model.skeleton.up_axis, model.skeleton.facing) == ("cm", "+y", "-z")
    config = model.speech_encoder.config
    assert (config.frame_widths, config.gru_units, config.output_size) == ((256, 256), 128, 112)
    assert config.gru_flavour == "keras_reset_before" and config.batchnorm_epsilon == pytest.approx(0.001)


def test_pad_frame_is_the_first_mfcc_frame_of_silence_then_four_zeros(model: GestureModel, iva19_dir: Path):
    """Checked against python_speech_features itself, the library the authors used."""
    python_speech_features = pytest.importorskip("python_speech_features")
    from scipy.io import wavfile

    sample_rate, signal = wavfile.read(iva19_dir / "silence.wav")
    signal = signal.mean(axis=1) if signal.ndim > 1 else signal
    first = python_speech_features.mfcc(
        signal, samplerate=sample_rate, winlen=0.06666666666, winstep=0.0166666666, numcep=26
    )[0]
    assert np.abs(model.pad_frame[:26] - first).max() < 1e-4 * np.abs(first).max()
    assert np.array_equal(model.pad_frame[26:], np.zeros(4, dtype=np.float32))


def test_motion_d_decodes_golden_z_to_golden_positions(iva19_dir: Path, golden: dict[str, np.ndarray]):
    autoencoder = load_dae(
        iva19_dir / "DAE_checkpoints" / "chkpt-final",
        np.load(iva19_dir / "mean_pose.npy"),
        np.load(iva19_dir / "max_val.npy"),
    )
    with torch.no_grad():
        positions = autoencoder.decode(torch.from_numpy(golden["z"])).numpy()
    assert np.abs(positions - golden["positions"]).max() < POSITION_TOLERANCE_CM


def test_motion_e_then_motion_d_reconstructs_decoded_poses(iva19_dir: Path, golden: dict[str, np.ndarray]):
    """MotionE (matrix1 / bias1) is read right: poses MotionD made come back close through the pair."""
    autoencoder = load_dae(
        iva19_dir / "DAE_checkpoints" / "chkpt-final",
        np.load(iva19_dir / "mean_pose.npy"),
        np.load(iva19_dir / "max_val.npy"),
    )
    with torch.no_grad():
        poses = torch.from_numpy(golden["positions"].astype(np.float32))
        reconstructed = autoencoder(poses).numpy()
    error_cm = np.abs(reconstructed - golden["positions"]).mean()
    spread_cm = np.abs(golden["positions"] - golden["positions"].mean(axis=0)).mean()
    assert error_cm < 0.25 * spread_cm


def test_z_and_positions_from_golden_features_match_to_float32_precision(
    model: GestureModel, golden: dict[str, np.ndarray]
):
    z = model.predict_encoder_outputs(golden["features"])
    positions = model.predict_features(golden["features"])
    assert z.shape == golden["z"].shape == (159, 112)
    assert np.abs(z - golden["z"]).max() < Z_TOLERANCE
    assert positions.shape == (159, 46, 3)
    assert np.abs(positions.reshape(159, -1) - golden["positions"]).max() < POSITION_TOLERANCE_CM


def test_plain_windows_path_matches_golden_too(model: GestureModel, golden: dict[str, np.ndarray]):
    """The per-window network (the one training uses) on the authors' 61-frame windows."""
    padded = model.padded_features(golden["features"])
    windows = np.stack([padded[i : i + 61] for i in range(159)])
    assert tuple(golden["windows_shape"]) == windows.shape
    positions = model.predict_windows(windows)
    assert np.abs(positions.reshape(159, -1) - golden["positions"]).max() < POSITION_TOLERANCE_CM


def test_streaming_from_golden_features_matches_golden_positions(imported_path: Path, golden: dict[str, np.ndarray]):
    streamer = load_streamer(imported_path)
    poses = [streamer.push(frame[None]) for frame in golden["features"]] + [streamer.finish()]
    positions = np.concatenate(poses)
    assert positions.shape == (159, 46, 3)
    assert np.abs(positions.reshape(159, -1) - golden["positions"]).max() < POSITION_TOLERANCE_CM


def test_end_to_end_from_the_wav_matches_golden(model: GestureModel, iva19_dir: Path, golden: dict[str, np.ndarray]):
    samples, sample_rate = load_audio(iva19_dir / "golden" / "synthetic_voice_44k.wav")
    from gesture_robot.audio import extract_features

    features = extract_features(samples, sample_rate, model.recipe)
    z = model.predict_encoder_outputs(features)
    positions = model.generate(samples, sample_rate, analysis_phases=1)  # --exact: the authors' pipeline
    assert features.shape == golden["features"].shape
    feature_range = golden["features"].max(axis=0) - golden["features"].min(axis=0)
    assert (np.abs(features - golden["features"]).max(axis=0) <= 1e-4 * np.maximum(feature_range, 1e-6)).all()
    assert np.abs(z - golden["z"]).max() < Z_TOLERANCE
    assert np.abs(positions.reshape(159, -1) - golden["positions"]).max() < POSITION_TOLERANCE_CM


def test_generate_command_on_the_golden_wav_writes_golden_positions(
    imported_path: Path, iva19_dir: Path, golden: dict[str, np.ndarray], tmp_path: Path
):
    out = tmp_path / "golden.npz"
    assert (
        main(
            [
                "generate",
                str(iva19_dir / "golden" / "synthetic_voice_44k.wav"),
                "--model",
                str(imported_path),
                "--exact",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    data = np.load(out)
    assert data["positions"].shape == (159, 46, 3) and float(data["fps"]) == 20.0
    assert tuple(data["joint_names"]) == TRINITY46_JOINT_NAMES
    assert np.abs(data["positions"].reshape(159, -1) - golden["positions"]).max() < POSITION_TOLERANCE_CM


def test_import_of_an_incomplete_folder_names_what_is_missing(
    iva19_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    (tmp_path / "Model_MFCC_Pros_Best.hdf5").symlink_to(iva19_dir / "Model_MFCC_Pros_Best.hdf5")
    assert main(["import-iva19", str(tmp_path), "-o", str(tmp_path / "m.pt")]) == 2
    assert "mean_pose.npy: missing" in capsys.readouterr().err
    assert not (tmp_path / "m.pt").exists()
