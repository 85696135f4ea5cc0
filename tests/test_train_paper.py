"""Training as the authors' code does it: each setting against a number from their code or files.

Sources (GestureGeneration/Speech_driven_gesture_generation_with_autoencoder): train.py,
motion_repr_learning/ae/{DAE.py, train.py, config.yaml, utils/flags.py, utils/utils.py},
data_processing/{add_noisy_data.sh, bvh2features.py}, helpers/remove_velocity.py; and the
published files in ../shared/reference/iva19_trinity (max_val.npy, mean_pose.npy).
Every corpus here is a handful of takes built in the test (random features, moving joints).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io.wavfile
import torch

from gesture_robot.audio import RECIPES, extract_features, silence_pad_frame
from gesture_robot.audio.windows import room_noise_pad_frame
from gesture_robot.errors import GestureRobotError
from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
from gesture_robot.model.gesture_model import GestureModel
from gesture_robot.model.pose_layout import position_columns
from gesture_robot.model.streaming import load_streamer
from gesture_robot.model.train import DenoisingNetwork, _stage_settings, dae_loss, dae_noise_std, train
from gesture_robot.model.train_data import PreparedDataset, dae_values, mix_white_noise, noisy_copies, raw_motion
from gesture_robot.model.train_loop import EpochRecord, StageSettings, TrainingState
from gesture_robot.model.train_loop import _update_state as update_state
from gesture_robot.model.train_options import PRESETS, TrainOptions
from gesture_robot.motion import Pair, Split, Take
from gesture_robot.motion.features import motion_features
from gesture_robot.motion.resample import resample_positions

JOINTS = ("Hips", "Spine", "RightHand", "LeftHand")


def _take(name: str, seed: int, n_frames: int = 60, n_features: int = 26) -> Take:
    rng = np.random.default_rng(seed)
    times_s = np.arange(n_frames) / 20.0
    positions = np.zeros((n_frames, len(JOINTS), 3), dtype=np.float32)
    positions[:, 1, 1] = 39.2 + np.sin(times_s)  # a spine ~39 cm up, 1 cm of sway
    positions[:, 2] = 30.0 * np.sin(2.0 * times_s + seed)[:, None]  # hands sweep +-30 cm
    positions[:, 3] = 25.0 * np.cos(1.5 * times_s + seed)[:, None]
    features = rng.normal(size=(n_frames, n_features)).astype(np.float32)
    return Take(name=name, features=features, positions=positions, joint_names=JOINTS, fps=20.0)


def _dataset(tmp_path: Path) -> PreparedDataset:
    train_takes, validation = [_take(f"t{i}", i) for i in range(3)], [_take("v0", 10)]
    return PreparedDataset(
        source=tmp_path,
        recipe=RECIPES["mfcc"],
        split=Split((), (), ()),
        train=train_takes,
        validation=validation,
        test=[],
        joint_names=JOINTS,
    )


TINY = dict(
    recipe="mfcc",
    past_frames=2,
    future_frames=2,
    frame_widths=(8,),
    gru_units=6,
    dae_epochs=2,
    speech_epochs=2,
    speech_batch=64,
    dae_batch=32,
    threads=1,
    progress=False,
    augment=False,
)


# 1 ------------------------------------------------------------------------------- normalisation
def test_max_val_is_max_abs_y_uncentred_as_the_published_spine3() -> None:
    """A spine joint at 39.2 cm with 1 cm of sway: the authors' max_val is max|Y| = 40.2 (as in
    the published max_val.npy), not the centred max|Y - mean| = 1 that would stretch it like a wrist."""
    times_s = np.arange(2000) / 20.0
    spine_y = (39.2 + np.sin(times_s))[:, None]
    normalisation = PoseNormalisation.fit([spine_y])
    assert float(normalisation.max_val[0]) == pytest.approx(40.2, abs=1e-3)
    assert float(normalisation.mean[0]) == pytest.approx(39.2, abs=0.01)
    assert float(normalisation.normalise(torch.tensor([[40.2]]))[0, 0]) == pytest.approx(1.0 / 40.2, abs=1e-3)


def test_published_statistics_have_max_val_of_at_least_the_mean_everywhere(iva19_dir: Path) -> None:
    max_val, mean_pose = np.load(iva19_dir / "max_val.npy"), np.load(iva19_dir / "mean_pose.npy")
    assert np.all(max_val >= np.abs(mean_pose))  # true of max|Y|, not of max|Y - mean|
    spine3_y = 4 * 3 + 1
    assert (mean_pose[spine3_y], max_val[spine3_y]) == pytest.approx((39.17, 40.20), abs=0.01)


def test_a_joint_pinned_at_the_origin_normalises_to_zero_and_decodes_back() -> None:
    normalisation = PoseNormalisation.fit([np.array([[0.0, 2.0], [0.0, -4.0]])])
    assert normalisation.max_val.tolist() == [0.0, 4.0]
    normalised = normalisation.normalise(torch.tensor([[0.0, 3.0]]))
    assert normalised[0].tolist() == pytest.approx([0.0, (3.0 + 1.0) / 4.0])
    assert normalisation.denormalise(normalised)[0].tolist() == pytest.approx([0.0, 3.0])


# 2 ---------------------------------------------------------------------------------- DAE loss
def test_dae_loss_is_the_max_val_rescaled_mse_plus_l2_weight_decay() -> None:
    torch.manual_seed(0)
    autoencoder = MotionAutoencoder(
        MotionAutoencoderConfig(n_pose_values=3, representation_size=2),
        PoseNormalisation(np.zeros(3), np.array([10.0, 2.0, 0.5])),
    )
    network = DenoisingNetwork(autoencoder, keep_probability=1.0).eval()
    clean = torch.rand(16, 3) * 2 - 1
    with torch.no_grad():
        error = (network(clean) - clean) * torch.tensor([10.0, 2.0, 0.5])
        l2 = sum(float((m.weight**2).sum()) for m in (autoencoder.motion_e[0], autoencoder.motion_d[0])) / 2
        got = float(dae_loss(1e-15, autoencoder.normalisation.max_val, 0.01)(network, (clean,), False))
    assert got == pytest.approx(float((error**2).mean()) + 0.01 * l2, rel=1e-5)


# 3 --------------------------------------------------------------------------------- DAE noise
def test_dae_noise_is_5_percent_of_one_global_std() -> None:
    values = torch.tensor([[0.0, 10.0], [2.0, -10.0], [4.0, 10.0], [6.0, -10.0]])
    everything = values.numpy().astype(np.float64).reshape(-1)
    assert dae_noise_std(values, 0.05) == pytest.approx(0.05 * everything.std(), rel=1e-9)
    assert TrainOptions(Path("d"), Path("m.pt")).noise_fraction == 0.05  # config.yaml noise_variance


# 4 ------------------------------------------------------------------------------- DAE dropout
def test_dae_drops_a_tenth_of_every_layer_input_while_training_and_none_in_eval() -> None:
    assert TrainOptions(Path("d"), Path("m.pt")).dae_keep_probability == 0.9  # config.yaml dropout_keep_prob
    torch.manual_seed(1)
    autoencoder = MotionAutoencoder(
        MotionAutoencoderConfig(n_pose_values=300, representation_size=200), PoseNormalisation.identity(300)
    )
    network = DenoisingNetwork(autoencoder, 0.9)
    seen: list[torch.Tensor] = []
    for layer in (autoencoder.motion_e[0], autoencoder.motion_d[0]):
        layer.register_forward_pre_hook(lambda module, inputs: seen.append(inputs[0].detach()))
    values = torch.ones(64, 300)
    network.train()(values)
    for inputs in seen:  # the input itself, then the representation
        assert (inputs == 0).float().mean().item() == pytest.approx(0.1, abs=0.015)
    assert torch.allclose(seen[0][seen[0] != 0], torch.tensor(1 / 0.9))
    with torch.no_grad():
        assert torch.equal(network.eval()(values), autoencoder.motion_d(autoencoder.motion_e(values)))


def test_dae_starts_from_the_authors_initialisation() -> None:
    from gesture_robot.model.train import build_autoencoder

    options = TrainOptions(Path("d"), Path("m.pt"), bottleneck=100).with_preset()
    autoencoder = build_autoencoder(options, PoseNormalisation.identity(6 * 50), 50)
    encoder, decoder = autoencoder.motion_e[0], autoencoder.motion_d[0]
    limit = 2.0 * np.sqrt(6.0 / (300 + 100))  # DAE.py: 2 sqrt(6 / (fan_in + fan_out))
    for layer in (encoder, decoder):
        weights = layer.weight.detach().numpy()
        assert np.abs(weights).max() <= limit and np.abs(weights).max() > 0.99 * limit
        assert weights.std() == pytest.approx(limit / np.sqrt(3), rel=0.02)  # uniform, not torch's default
        assert np.all(layer.bias.detach().numpy() == 0.0)


# 5 ---------------------------------------------------------------------- bottleneck and input
def test_paper_input_is_positions_and_velocities_interleaved_per_joint() -> None:
    take = _take("a", 0)
    values = dae_values([take], with_velocities=True)
    assert values.shape == (60, len(JOINTS) * 6)
    # helpers/remove_velocity.py: the positions are the first 3 of every 6 columns
    kept = np.hstack([values[:, i : i + 3] for i in range(0, values.shape[1], 6)])
    np.testing.assert_array_equal(kept, take.positions.reshape(60, -1))
    np.testing.assert_array_equal(values[:, position_columns(len(JOINTS), True)], kept)
    np.testing.assert_allclose(values[:, 3:6], motion_features(take.positions, 20.0)[:, 12:15], atol=1e-5)


def test_default_bottleneck_is_the_papers_325_of_384_and_a_wider_one_is_an_error() -> None:
    options = TrainOptions(Path("d"), Path("m.pt")).with_preset()
    assert options.dae_velocities and options.resolved_bottleneck(64) == 325  # 64 nodes x 6 = 384
    with pytest.raises(GestureRobotError, match=r"--bottleneck 325 is not narrower than the DAE input .* 276"):
        TrainOptions(Path("d"), Path("m.pt"), bottleneck=325).with_preset().resolved_bottleneck(46)
    positions_only = TrainOptions(Path("d"), Path("m.pt"), dae_velocities=False, bottleneck=138).with_preset()
    with pytest.raises(GestureRobotError, match="below 138"):
        positions_only.resolved_bottleneck(46)


# 6 ------------------------------------------------------------------------------------ presets
def test_paper_preset_is_the_authors_train_py_and_the_default() -> None:
    options = TrainOptions(Path("d"), Path("m.pt")).with_preset()
    assert options.preset == "paper"
    assert (options.frame_widths, options.gru_units) == ((256, 256, 256), 256)  # N_HIDDEN = 256, 3 x Dense
    overridden = TrainOptions(Path("d"), Path("m.pt"), gru_units=64).with_preset()
    assert (overridden.frame_widths, overridden.gru_units) == ((256, 256, 256), 64)


def test_published_preset_has_the_shape_of_the_imported_model(iva19_dir: Path, tmp_path: Path) -> None:
    from gesture_robot.model.iva19 import import_iva19

    imported = import_iva19(iva19_dir)
    preset = PRESETS["published"]
    assert tuple(imported.speech_encoder.config.frame_widths) == preset.frame_widths
    assert imported.speech_encoder.config.gru_units == preset.gru_units
    assert imported.motion_autoencoder.config.representation_size == preset.bottleneck
    assert imported.motion_autoencoder.config.with_velocities == preset.dae_velocities


@pytest.mark.parametrize("gru_flavour", ["torch", "keras_reset_before"])
def test_speech_encoder_starts_from_keras_defaults(gru_flavour: str) -> None:
    """train.py ran Keras 2.2.4: Dense / GRU kernels glorot_uniform, recurrent kernel orthogonal, biases 0."""
    from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
    from gesture_robot.model.train import initialise_speech_encoder

    encoder = SpeechEncoder(
        SpeechEncoderConfig(n_features=30, frame_widths=(64,), gru_units=32, output_size=20, gru_flavour=gru_flavour)
    )
    initialise_speech_encoder(encoder)
    named = {n: p.detach() for n, p in encoder.named_parameters()}
    dense = named["frame_layers.0.dense.weight"].numpy()
    assert np.abs(dense).max() <= np.sqrt(6 / (30 + 64)) and dense.std() == pytest.approx(np.sqrt(2 / 94), rel=0.06)
    recurrent = next(p for n, p in named.items() if "recurrent" in n or "weight_hh" in n).numpy()
    gram = recurrent @ recurrent.T if recurrent.shape[0] < recurrent.shape[1] else recurrent.T @ recurrent
    np.testing.assert_allclose(gram, np.eye(32), atol=1e-5)  # orthogonal
    assert all(float(p.abs().max()) == 0.0 for n, p in named.items() if p.ndim == 1 and "batch_norm" not in n)
    assert all(float(p.min()) == 1.0 for n, p in named.items() if n.endswith("batch_norm.weight"))


# 7 ------------------------------------------------------------------------------ DAE optimiser
def test_dae_stage_is_adam_1e4_batch_128_20_epochs_without_patience() -> None:
    settings = _stage_settings(TrainOptions(Path("d"), Path("m.pt")), "dae")
    assert (settings.learning_rate, settings.batch_size, settings.epochs) == (1e-4, 128, 20)
    assert (settings.patience, settings.stop_above_best) == (None, 0.5)


def test_dae_stops_once_validation_is_50_percent_above_the_best_and_keeps_the_best() -> None:
    settings = StageSettings("dae", epochs=20, batch_size=128, patience=None, stop_above_best=0.5)
    state, network = TrainingState("dae", {}), torch.nn.Linear(1, 1)
    optimizer = torch.optim.Adam(network.parameters())
    for epoch, val_loss in enumerate([2.0, 1.0, 1.3, 1.2, 1.49, 1.5], start=1):
        with torch.no_grad():
            network.weight.fill_(epoch)
        update_state(state, network, optimizer, EpochRecord(epoch, 0.0, val_loss, 0.0), settings)
        assert not state.finished
    update_state(state, network, optimizer, EpochRecord(7, 0.0, 1.51, 0.0), settings)
    assert state.finished and state.best_epoch == 2 and float(state.best_state["weight"]) == 2.0


# 8 ----------------------------------------------------------------------------------- baseline
def test_baseline_regresses_raw_pose_and_velocity(tmp_path: Path) -> None:
    data = _dataset(tmp_path)
    targets = raw_motion(data.train)
    n_pose = 3 * len(JOINTS)
    assert targets[:, 6:9].max() == pytest.approx(30.0, abs=0.1)  # the right hand, cm
    assert targets[:, n_pose:].max() == pytest.approx(60.0, abs=0.5)  # 30 cm x 2 rad/s
    result = train(TrainOptions(tmp_path, tmp_path / "base.pt", stage="baseline", **{**TINY, "chunk_frames": 1}), data)
    model = GestureModel.load(result.model_path)
    assert model.kind == "baseline" and model.normalisation.mean.abs().max() == 0.0
    assert torch.equal(model.normalisation.max_val, torch.ones(3 * len(JOINTS)))
    training_mean = np.concatenate([t.positions for t in data.train]).mean(axis=0)
    np.testing.assert_allclose(model.mean_pose, training_mean, atol=1e-5)  # evaluate's mean-pose row


# 9 ---------------------------------------------------------------------------------- pad frame
def test_pad_frame_is_room_noise_not_digital_silence() -> None:
    """Digital silence gives MFCC c0 = -36; rooms at -90..-50 dBFS give -15..-6."""
    recipe = RECIPES["mfcc+prosody"]
    pad = room_noise_pad_frame(recipe)
    assert -15.0 < pad[0] < -6.0 and silence_pad_frame(recipe)[0] < -35.0
    assert np.all(pad[recipe.column_slices()["prosody"]] == 0.0)  # the authors' prosody pad
    np.testing.assert_array_equal(pad, room_noise_pad_frame(recipe))  # seeded: the same every time


# 10 ------------------------------------------------------------------------------ augmentation
def test_white_noise_is_sox_vol_001_mixed_at_half_gain() -> None:
    speech = np.zeros(200_000, dtype=np.float32)
    noise = 2.0 * mix_white_noise(speech, seed=1)  # undo sox -m's 1/2 per input
    assert np.abs(noise).max() <= 0.01 and np.abs(noise).max() > 0.0099
    assert noise.std() == pytest.approx(0.01 / np.sqrt(3), rel=0.01)  # uniform white noise
    tone = np.full(10, 0.5, dtype=np.float32)
    assert np.allclose(mix_white_noise(tone, 2), 0.25, atol=0.005)
    assert TrainOptions(Path("d"), Path("m.pt")).augment  # on by default, as theirs


def test_noisy_copies_keep_the_motion_and_raise_the_silent_floor(tmp_path: Path) -> None:
    recipe = RECIPES["mfcc"]
    samples = np.zeros(3 * recipe.sample_rate, dtype=np.float32)
    samples[recipe.sample_rate : 2 * recipe.sample_rate] = 0.3 * np.sin(np.arange(recipe.sample_rate) * 0.2)
    scipy.io.wavfile.write(tmp_path / "a.wav", recipe.sample_rate, samples)
    features = extract_features(samples, recipe.sample_rate, recipe)
    take = Take(
        name="a", features=features, positions=np.ones((len(features), 1, 3), np.float32), joint_names=("Hips",)
    )
    (copy,) = noisy_copies([take], [Pair("a", tmp_path / "a.wav", tmp_path / "a.bvh")], recipe, seed=0, progress=False)
    assert copy.name == "a+noise" and np.array_equal(copy.positions, take.positions)
    assert features[5, 0] < -30.0 and -10.0 < copy.features[5, 0] < 0.0  # silence now has a noise floor


# 11 ---------------------------------------------------------------------------------- frame rate
def test_whole_ratio_frame_rates_are_decimated_others_interpolated() -> None:
    source = np.random.default_rng(0).normal(size=(301, 2, 3))
    np.testing.assert_array_equal(resample_positions(source, 60.0, 20.0), source[::3])
    np.testing.assert_array_equal(resample_positions(source, 100.0, 20.0), source[::5])
    at_25 = resample_positions(source, 25.0, 20.0)
    assert len(at_25) == 241 and not np.array_equal(at_25[1], source[1])


# end to end -------------------------------------------------------------------------------
def test_paper_dae_with_velocities_trains_saves_and_streams_positions(tmp_path: Path) -> None:
    data = _dataset(tmp_path)
    result = train(TrainOptions(tmp_path, tmp_path / "vel.pt", bottleneck=10, **TINY), data)
    model = GestureModel.load(result.model_path)
    assert model.motion_autoencoder.config.with_velocities
    assert model.motion_autoencoder.normalisation.n_values == 6 * len(JOINTS)
    np.testing.assert_array_equal(model.pad_frame, room_noise_pad_frame(RECIPES["mfcc"]))
    features = data.validation[0].features
    offline = model.predict_features(features)
    assert offline.shape == (60, len(JOINTS), 3)
    streamer = load_streamer(result.model_path)
    streamed = np.concatenate([streamer.push(features), streamer.finish()])
    np.testing.assert_allclose(streamed, offline, atol=1e-4)


# 12 --------------------------------------------------------------------------- Table 1's joints
def _paper_skeleton_bvh(n_frames: int, seed: int) -> str:
    """A BVH with the paper's (Takeuchi) hierarchy: 51 joints + 13 End Sites = 64 nodes, 20 fps."""
    rng = np.random.default_rng(seed)
    lines: list[str] = ["HIERARCHY"]
    channels: list[int] = []

    def joint(name: str, children: list, depth: int, root: bool = False) -> None:
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if root else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET 0 {0 if root else 5} 1")
        count = 6 if root else 3
        pos = "Xposition Yposition Zposition " if root else ""
        lines.append(f"{pad}  CHANNELS {count} {pos}Zrotation Xrotation Yrotation")
        channels.append(count)
        if not children:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 3 0", f"{pad}  }}"])
        for child_name, grandchildren in children:
            joint(child_name, grandchildren, depth + 1)
        lines.append(f"{pad}}}")

    def chain(names: list[str]) -> list:
        return [(names[0], chain(names[1:]))] if names else []

    def arm(side: str) -> tuple:
        fingers = [
            chain([f"{side}Hand{f}{k}" for k in (1, 2, 3)])[0] for f in ("Thumb", "Index", "Middle", "Ring", "Pinky")
        ]
        return (f"{side}Shoulder", [(f"{side}Arm", [(f"{side}ForeArm", [(f"{side}Hand", fingers)])])])

    spine1 = [("Neck", [("Head", [])]), arm("Left"), arm("Right")]
    legs = [chain([f"{s}UpLeg", f"{s}Leg", f"{s}Foot", f"{s}ToeBase"])[0] for s in ("Left", "Right")]
    joint("Hips", [("Spine", [("Spine1", spine1)]), *legs], 0, root=True)
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.05"]
    for _ in range(n_frames):
        lines.append(" ".join(f"{v:.4f}" for v in rng.normal(0.0, 10.0, sum(channels))))
    return "\n".join(lines) + "\n"


def test_paper64_is_the_authors_64_nodes_with_end_sites(tmp_path: Path) -> None:
    from gesture_robot.model.evaluate import PAPER64_JOINTS, select_joints
    from gesture_robot.motion.bvh import parse_bvh

    (tmp_path / "a.bvh").write_text(_paper_skeleton_bvh(5, 0))
    names = parse_bvh(tmp_path / "a.bvh").names(include_end_sites=True)
    assert len(PAPER64_JOINTS) == 64 and sum(n.endswith("_End") for n in PAPER64_JOINTS) == 13
    assert sorted(names) == sorted(PAPER64_JOINTS)
    selection = select_joints(names, "paper64")
    assert [names[i] for i in selection.indices] == list(PAPER64_JOINTS)
    assert "64 nodes incl. 13 End Sites" in selection.description
    hands = select_joints(names, "paper64", ["RightHand", "LeftHand"])
    assert sorted(names[i] for i in hands.indices) == ["LeftHand", "RightHand"]
    with pytest.raises(GestureRobotError, match="paper64 needs the paper's 64 nodes"):
        select_joints(JOINTS, "paper64")
    assert select_joints(JOINTS).description == "all 4 joints of the model (0 End Sites)"


@pytest.mark.slow
def test_evaluate_says_which_joints_it_averaged_over(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from train_helpers import run_train

    from gesture_robot.cli import main

    corpus = tmp_path / "corpus"
    corpus.mkdir()
    rng = np.random.default_rng(0)
    for i in range(4):
        (corpus / f"take{i}.bvh").write_text(_paper_skeleton_bvh(60, i))
        scipy.io.wavfile.write(corpus / f"take{i}.wav", 16000, (0.1 * rng.normal(size=48000)).astype(np.float32))
    model = tmp_path / "m.pt"
    network = dict(recipe="mfcc", past_frames=2, future_frames=2, frame_widths=(8,), gru_units=6, bottleneck=20)
    run = dict(epochs=1, split=(2, 1, 1), threads=1, progress=False, augment=False)
    assert run_train(corpus, model, end_sites=True, **network, **run) == 0
    assert len(GestureModel.load(model).joint_names) == 64
    assert main(["-q", "evaluate", str(corpus), "--model", str(model), "--no-gestures", "--joints", "paper64"]) == 0
    assert "joints: the paper's 64 nodes incl. 13 End Sites (Table 1)" in capsys.readouterr().out
    assert main(["-q", "evaluate", str(corpus), "--model", str(model), "--no-gestures", "-s", "RightHand"]) == 0
    assert "joints: 1 selected joints (RightHand)" in capsys.readouterr().out


def test_positions_only_config_writes_the_metadata_it_wrote_before_velocities_existed() -> None:
    assert MotionAutoencoderConfig(138, 112).to_dict() == {
        "n_pose_values": 138,
        "representation_size": 112,
        "hidden_width": None,
    }
    with_velocities = MotionAutoencoderConfig(138, 112, with_velocities=True)
    assert MotionAutoencoderConfig.from_dict(with_velocities.to_dict()) == with_velocities
