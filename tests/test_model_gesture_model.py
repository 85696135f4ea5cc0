"""GestureModel: offline prediction, streaming == offline, one checkpoint file, the default model."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import soundfile
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gesture_robot.audio import RECIPES, context_windows, extract_features
from gesture_robot.errors import CheckpointError
from gesture_robot.model import GestureModel, Skeleton, load_model
from gesture_robot.model import gesture_model as gesture_model_module
from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
from gesture_robot.model.checkpoint import FORMAT_VERSION, HEADER_MEMBER
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
from gesture_robot.model.streaming import load_streamer

RECIPE = RECIPES["mfcc"]  # 26 features per frame
JOINTS = ("Hips", "Head", "RightHand", "LeftHand")
SKELETON = Skeleton(name="tiny4", joint_names=JOINTS, units="cm", up_axis="+y", facing="-z")


def randomise(module: torch.nn.Module, seed: int) -> None:
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for tensor in module.parameters():
            tensor.copy_(torch.randn(tensor.shape, generator=generator) * 0.3)
        for submodule in module.modules():
            if isinstance(submodule, torch.nn.BatchNorm1d):
                submodule.running_mean.normal_(0.0, 0.5, generator=generator)
                submodule.running_var.uniform_(0.5, 2.0, generator=generator)


def tiny_model(
    kind: str = "speech_e+motion_d",
    flavour: str = "keras_reset_before",
    past: int = 4,
    future: int = 3,
    hidden_width: int | None = None,
    seed: int = 0,
) -> GestureModel:
    """A small real model with random weights (every layer non-trivial)."""
    n_pose = 3 * len(JOINTS)
    normalisation = PoseNormalisation(np.linspace(-5, 5, n_pose), np.linspace(1, 20, n_pose))
    output_size = 6 if kind == "speech_e+motion_d" else 2 * n_pose
    encoder = SpeechEncoder(
        SpeechEncoderConfig(
            n_features=RECIPE.n_features,
            frame_widths=(16, 12),
            gru_units=8,
            gru_flavour=flavour,
            output_size=output_size,
        )
    )
    autoencoder = None
    if kind == "speech_e+motion_d":
        autoencoder = MotionAutoencoder(MotionAutoencoderConfig(n_pose, 6, hidden_width), normalisation)
    model = GestureModel(
        encoder,
        recipe=RECIPE,
        skeleton=SKELETON,
        past_frames=past,
        future_frames=future,
        pad_frame=np.linspace(-1, 1, RECIPE.n_features),
        motion_autoencoder=autoencoder,
        normalisation=normalisation if autoencoder is None else None,
    )
    randomise(model, seed)
    return model.eval()


def features(frames: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((frames, RECIPE.n_features)).astype(np.float32)


def windows_of(model: GestureModel, feats: np.ndarray) -> np.ndarray:
    """The contract's context windows (gesture_robot.audio), padded with the model's pad frame."""
    return context_windows(feats, model.past_frames, model.future_frames, model.pad_frame)


# ------------------------------------------------------------------------------- offline
@pytest.mark.parametrize("flavour", ["torch", "keras_reset_before"])
def test_offline_prediction_equals_window_by_window_prediction(flavour: str):
    model = tiny_model(flavour=flavour)
    feats = features(25)
    offline = model.predict_features(feats)
    assert offline.shape == (25, len(JOINTS), 3) and offline.dtype == np.float32
    assert np.abs(offline - model.predict_windows(windows_of(model, feats))).max() < 1e-4


def test_first_window_is_padded_with_the_pad_frame():
    model = tiny_model(past=4, future=3)
    windows = windows_of(model, features(5))
    assert np.array_equal(windows[0, :4], np.repeat(model.pad_frame[None], 4, 0))
    assert np.array_equal(windows[-1, -3:], np.repeat(model.pad_frame[None], 3, 0))


def test_baseline_positions_are_the_denormalised_first_pose_values():
    model = tiny_model(kind="baseline")
    assert model.kind == "baseline"
    feats = features(6)
    outputs = model.predict_encoder_outputs(feats)
    assert outputs.shape == (6, 2 * 3 * len(JOINTS))  # pose + velocities
    norm = model.normalisation
    expected = outputs[:, :12] * (norm.max_val.numpy() + 1e-15) + norm.mean.numpy()
    assert np.abs(model.predict_features(feats).reshape(6, -1) - expected).max() < 1e-4


def test_prediction_rejects_wrong_shapes_and_non_finite_features():
    model = tiny_model()
    with pytest.raises(ValueError, match=r"\(frames, 26\)"):
        model.predict_features(np.zeros((5, 3)))
    bad = features(5)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model.predict_features(bad)


def test_empty_features_give_no_poses():
    assert tiny_model().predict_features(np.zeros((0, RECIPE.n_features))).shape == (0, len(JOINTS), 3)


def test_model_rejects_inconsistent_parts():
    n_pose = 3 * len(JOINTS)
    normalisation = PoseNormalisation(np.zeros(n_pose), np.ones(n_pose))
    encoder = SpeechEncoder(
        SpeechEncoderConfig(n_features=RECIPE.n_features, frame_widths=(8,), gru_units=4, output_size=5)
    )
    autoencoder = MotionAutoencoder(MotionAutoencoderConfig(n_pose, 6), normalisation)
    windows = dict(recipe=RECIPE, skeleton=SKELETON, past_frames=2, future_frames=2)
    with pytest.raises(ValueError, match="SpeechE outputs 5 values, MotionD reads 6"):
        GestureModel(encoder, **windows, pad_frame=np.zeros(RECIPE.n_features), motion_autoencoder=autoencoder)
    with pytest.raises(ValueError, match="pad_frame"):
        GestureModel(encoder, **windows, pad_frame=np.zeros(3), normalisation=normalisation)


def test_generate_runs_the_models_recipe_on_audio():
    model = tiny_model()
    sample_rate = RECIPE.sample_rate
    t = np.arange(int(1.5 * sample_rate)) / sample_rate
    samples = (0.3 * np.sin(2 * np.pi * 220 * t) * (1 + np.sin(2 * np.pi * 3 * t))).astype(np.float32)
    positions = model.generate(samples, sample_rate)
    expected = model.predict_features(extract_features(samples, sample_rate, RECIPE))
    assert positions.shape == expected.shape and positions.shape[0] == pytest.approx(1.5 * RECIPE.fps, abs=2)
    assert np.array_equal(positions, expected)


# ------------------------------------------------------------------------------- streaming
@pytest.mark.parametrize("flavour", ["torch", "keras_reset_before"])
@pytest.mark.parametrize("block", [1, 4, 40])
def test_streaming_equals_offline(flavour: str, block: int):
    model = tiny_model(flavour=flavour, past=5, future=3)
    feats = features(40, seed=3)
    streamer = model.streamer()
    poses = [streamer.push(feats[i : i + block]) for i in range(0, len(feats), block)] + [streamer.finish()]
    streamed = np.concatenate(poses)
    assert streamed.shape == (40, len(JOINTS), 3)
    assert np.abs(streamed - model.predict_features(feats)).max() < 1e-4


@pytest.mark.parametrize(("past", "future"), [(0, 0), (0, 3), (3, 0), (6, 6)])
def test_streaming_equals_offline_for_any_context(past: int, future: int):
    model = tiny_model(past=past, future=future, hidden_width=10)
    feats = features(12, seed=4)
    streamer = model.streamer()
    streamed = np.concatenate([streamer.push(feats[i : i + 1]) for i in range(12)] + [streamer.finish()])
    assert np.abs(streamed - model.predict_features(feats)).max() < 1e-4


def test_streamer_lags_future_frames_and_finish_returns_the_rest():
    model = tiny_model(past=4, future=3)
    streamer = model.streamer()
    counts = [streamer.push(row[None]).shape[0] for row in features(6)]
    assert counts == [0, 0, 0, 1, 1, 1]  # first pose once future + 1 frames are in
    assert streamer.lag_frames == 3
    assert streamer.finish().shape[0] == 3


def test_utterance_shorter_than_the_lookahead_still_gets_every_pose():
    model = tiny_model(past=4, future=6)
    feats = features(2)
    streamer = model.streamer()
    assert streamer.push(feats).shape[0] == 0
    tail = streamer.finish()
    assert np.abs(tail - model.predict_features(feats)).max() < 1e-4


def test_streamer_computes_each_frames_layers_once(monkeypatch: pytest.MonkeyPatch):
    model = tiny_model(past=4, future=3)
    streamer = model.streamer()
    encoder = streamer._encoder
    rows_seen: list[int] = []
    real_per_frame = encoder.per_frame
    monkeypatch.setattr(encoder, "per_frame", lambda frames: rows_seen.append(len(frames)) or real_per_frame(frames))
    for row in features(20):
        streamer.push(row[None])
    assert sum(rows_seen) == 20  # 20 frames in, 20 rows of FC layers, not 20 x 8


def test_streamer_is_a_snapshot_of_the_weights_and_reset_starts_over():
    model = tiny_model()
    feats = features(10)
    streamer = model.streamer()
    first = np.concatenate([streamer.push(feats), streamer.finish()])
    with torch.no_grad():
        model.speech_encoder.output.bias.add_(5.0)
    second = np.concatenate([streamer.push(feats), streamer.finish()])  # finish() reset it
    assert np.array_equal(first, second)


def test_streamer_rejects_bad_frames():
    streamer = tiny_model().streamer()
    with pytest.raises(ValueError, match=r"\(n, 26\)"):
        streamer.push(np.zeros((1, 4)))
    with pytest.raises(ValueError, match="NaN"):
        streamer.push(np.full((1, 26), np.inf))


# ------------------------------------------------------------------------------- checkpoint
@pytest.mark.parametrize("kind", ["speech_e+motion_d", "baseline"])
@pytest.mark.parametrize("flavour", ["torch", "keras_reset_before"])
def test_checkpoint_round_trip_keeps_everything(tmp_path: Path, kind: str, flavour: str):
    model = tiny_model(kind=kind, flavour=flavour, hidden_width=9 if kind != "baseline" else None)
    path = model.save(tmp_path / "model.pt")
    loaded = GestureModel.load(path)
    feats = features(15)
    assert np.array_equal(loaded.predict_features(feats), model.predict_features(feats))
    assert (loaded.kind, loaded.joint_names, loaded.skeleton) == (kind, JOINTS, SKELETON)
    assert (loaded.past_frames, loaded.future_frames, loaded.fps) == (4, 3, 20.0)
    assert loaded.recipe == RECIPE
    assert np.array_equal(loaded.pad_frame, model.pad_frame)
    assert not loaded.training


def test_save_is_atomic_and_leaves_no_temporary_file(tmp_path: Path):
    path = tmp_path / "model.pt"
    tiny_model(seed=1).save(path)
    before = path.read_bytes()
    model = tiny_model(seed=2)
    model.metadata = lambda: {"unserialisable": object()}  # make the write fail halfway
    with pytest.raises(TypeError):
        model.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]


def test_checkpoint_holds_metadata_as_json_and_no_pickles(tmp_path: Path):
    path = tiny_model().save(tmp_path / "model.pt")
    with zipfile.ZipFile(path) as archive:
        header = json.loads(archive.read(HEADER_MEMBER))
        names = archive.namelist()
    assert header["format_version"] == FORMAT_VERSION
    assert header["metadata"]["skeleton"]["joint_names"] == list(JOINTS)
    assert all(name == HEADER_MEMBER or name.endswith(".npy") for name in names)


def _rewrite_header(path: Path, change) -> None:
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    header = json.loads(members[HEADER_MEMBER])
    change(header)
    members[HEADER_MEMBER] = json.dumps(header).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def test_newer_format_version_is_refused_with_a_clear_message(tmp_path: Path):
    path = tiny_model().save(tmp_path / "model.pt")
    _rewrite_header(path, lambda header: header.update(format_version=FORMAT_VERSION + 1))
    with pytest.raises(CheckpointError, match=f"format version {FORMAT_VERSION + 1} is newer.*upgrade"):
        GestureModel.load(path)


def test_truncated_checkpoint_is_refused(tmp_path: Path):
    path = tiny_model().save(tmp_path / "model.pt")
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        GestureModel.load(path)


def test_flipped_byte_in_a_weight_is_refused(tmp_path: Path):
    path = tiny_model().save(tmp_path / "model.pt")
    data = bytearray(path.read_bytes())
    position = data.find(b"speech_encoder.output.weight.npy") + 200  # inside that member's array data
    data[position] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupt"):
        GestureModel.load(path)


def test_changed_metadata_fails_the_checksum(tmp_path: Path):
    path = tiny_model().save(tmp_path / "model.pt")
    _rewrite_header(path, lambda header: header["metadata"].update(future_frames=0))
    with pytest.raises(CheckpointError, match="checksum mismatch"):
        GestureModel.load(path)


def test_other_files_are_refused(tmp_path: Path):
    text = tmp_path / "notes.pt"
    text.write_text("not a model")
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        GestureModel.load(text)
    with pytest.raises(CheckpointError, match="no such model file"):
        GestureModel.load(tmp_path / "missing.pt")
    plain_zip = tmp_path / "plain.pt"
    with zipfile.ZipFile(plain_zip, "w") as archive:
        archive.writestr("hello.txt", "hi")
    with pytest.raises(CheckpointError, match="not a gesture-robot model checkpoint"):
        GestureModel.load(plain_zip)


def test_load_streamer_needs_no_torch_and_matches_the_model(tmp_path: Path):
    model = tiny_model()
    path = model.save(tmp_path / "model.pt")
    feats = features(9)
    streamer = load_streamer(path)
    streamed = np.concatenate([streamer.push(feats), streamer.finish()])
    assert np.abs(streamed - model.predict_features(feats)).max() < 1e-4
    assert streamer.joint_names == JOINTS and streamer.recipe == RECIPE
    script = (
        f"import sys; from gesture_robot.model.streaming import load_streamer; "
        f"s = load_streamer({str(path)!r}); print('torch' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, check=True)
    assert result.stdout.strip() == "False"


# ------------------------------------------------------------------------------- default model
def test_missing_default_model_says_how_to_get_one(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    import gesture_robot.paths

    monkeypatch.setattr(gesture_robot.paths, "PACKAGE_DATA_DIR", tmp_path)
    with pytest.raises(CheckpointError) as raised:
        load_model()
    message = str(raised.value)
    assert "demo_model: no such model file and no shipped model of that name" in message
    assert "gesture-robot import-iva19" in message and "gesture-robot train" in message


def test_default_model_is_loaded_from_the_package_data_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    import gesture_robot.paths

    tiny_model(seed=5).save(tmp_path / "demo_model.pt")
    monkeypatch.setattr(gesture_robot.paths, "PACKAGE_DATA_DIR", tmp_path)
    feats = features(4)
    # load_model runs the checkpoint in numpy, the torch model in torch: the same to float32 rounding
    np.testing.assert_allclose(
        load_model().predict_features(feats), tiny_model(seed=5).predict_features(feats), rtol=1e-5, atol=1e-5
    )


def test_default_model_path_is_the_fixed_demo_model_name():
    assert gesture_model_module.DEFAULT_MODEL_PATH.parts[-3:] == ("gesture_robot", "data", "demo_model.pt")


@pytest.mark.slow
def test_generate_cli_writes_positions_names_fps_and_a_plot(tmp_path: Path):
    from gesture_robot.cli import main

    model_path = tiny_model().save(tmp_path / "model.pt")
    sample_rate = 22050
    t = np.arange(int(2.0 * sample_rate)) / sample_rate
    soundfile.write(
        tmp_path / "speech.wav",
        (0.4 * np.sin(2 * np.pi * 180 * t) * np.sin(2 * np.pi * 1.3 * t)),
        sample_rate,
        subtype="PCM_16",
    )
    out, png = tmp_path / "out.npz", tmp_path / "out.png"
    assert (
        main(["generate", str(tmp_path / "speech.wav"), "--model", str(model_path), "-o", str(out), "--plot", str(png)])
        == 0
    )
    data = np.load(out)
    assert data["positions"].dtype == np.float32 and data["positions"].shape[1:] == (len(JOINTS), 3)
    assert data["positions"].shape[0] == pytest.approx(2.0 * 20, abs=2)
    assert tuple(data["joint_names"]) == JOINTS and float(data["fps"]) == 20.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_generate_cli_without_a_model_explains_and_exits_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
):
    import gesture_robot.paths
    from gesture_robot.cli import main

    monkeypatch.setattr(gesture_robot.paths, "PACKAGE_DATA_DIR", tmp_path)
    soundfile.write(tmp_path / "a.wav", np.zeros(16000), 16000)
    assert main(["generate", str(tmp_path / "a.wav"), "-o", str(tmp_path / "o.npz")]) == 2
    assert "import-iva19" in capsys.readouterr().err


def test_skeleton_rejects_duplicate_names_and_unknown_axes():
    with pytest.raises(ValueError, match="unique joint names"):
        Skeleton(name="bad", joint_names=("Hips", "Hips"))
    with pytest.raises(ValueError, match="up_axis"):
        Skeleton(name="bad", joint_names=("Hips",), up_axis="up")
    with pytest.raises(ValueError, match="must differ"):
        Skeleton(name="bad", joint_names=("Hips",), up_axis="+y", facing="-y")


def test_checkpoint_with_a_bad_recipe_or_missing_weight_is_refused(tmp_path: Path):
    from gesture_robot.model.checkpoint import read_checkpoint, write_checkpoint

    metadata, arrays = read_checkpoint(tiny_model().save(tmp_path / "model.pt"))
    write_checkpoint(tmp_path / "recipe.pt", {**metadata, "recipe": {**metadata["recipe"], "colour": "red"}}, arrays)
    with pytest.raises(CheckpointError, match="recipe stored in the checkpoint is invalid"):
        GestureModel.load(tmp_path / "recipe.pt")
    del arrays["speech_encoder.output.weight"]
    write_checkpoint(tmp_path / "weights.pt", metadata, arrays)
    with pytest.raises(CheckpointError, match="does not describe a valid model"):
        GestureModel.load(tmp_path / "weights.pt")
    with pytest.raises(CheckpointError, match="does not describe a valid model"):
        load_streamer(tmp_path / "weights.pt")


@settings(max_examples=25, deadline=None)
@given(frames=st.integers(0, 30), blocks=st.lists(st.integers(0, 9), min_size=1, max_size=12))
def test_streaming_equals_offline_for_any_split_of_the_frames(frames: int, blocks: list[int]):
    model = _PROPERTY_MODEL
    feats = features(frames, seed=frames)
    streamer = model.streamer()
    poses, start, i = [], 0, 0
    while start < frames:
        size = blocks[i % len(blocks)]
        poses.append(streamer.push(feats[start : start + size]))
        start, i = start + size, i + 1
        if i > 200:  # only zero-sized blocks drawn: push the rest
            poses.append(streamer.push(feats[start:]))
            start = frames
    poses.append(streamer.finish())
    streamed = np.concatenate(poses)
    assert streamed.shape == (frames, len(JOINTS), 3)
    assert np.abs(streamed - model.predict_features(feats)).max(initial=0.0) < 1e-4


_PROPERTY_MODEL = tiny_model(past=3, future=4, seed=11)
