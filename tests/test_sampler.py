"""The sampling model: a mixture density model over MotionE's representation."""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from train_helpers import run_train, train_small_mfcc_model

from gesture_robot.audio import RECIPES
from gesture_robot.cli import main
from gesture_robot.model import DEFAULT_MODEL_PATH, GestureModel, Skeleton, load_model
from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
from gesture_robot.model.checkpoint import FORMAT_VERSION, HEADER_MEMBER, read_checkpoint
from gesture_robot.model.evaluate import sampled_and_regression
from gesture_robot.model.sampler import GestureSampler, negative_log_likelihood
from gesture_robot.model.sampling import PERSISTENCE_MIN_WEIGHT, FrozenSampler, SamplerConfig, SamplingOptions
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
from gesture_robot.model.streaming import load_streamer

RECIPE = RECIPES["mfcc"]
JOINTS = ("Hips", "LeftForeArm", "LeftHand", "RightForeArm", "RightHand")
SKELETON = Skeleton(name="tiny5", joint_names=JOINTS, units="cm", up_axis="+y", facing="-z")
BOTTLENECK, UNITS = 6, 8


def randomised(module: torch.nn.Module, seed: int, scale: float = 0.3) -> torch.nn.Module:
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for tensor in module.parameters():
            tensor.copy_(torch.randn(tensor.shape, generator=generator) * scale)
        for submodule in module.modules():
            if isinstance(submodule, torch.nn.BatchNorm1d):
                submodule.running_var.uniform_(0.5, 2.0, generator=generator)
    return module


#: How the test models draw (the config's defaults are passed in where a model is loaded, never read by it).
SAMPLING = SamplingOptions(seed=0, temperature=1.0)


def sampler_model(components: int = 3, seed: int = 0) -> GestureModel:
    n_pose = 3 * len(JOINTS)
    normalisation = PoseNormalisation(np.linspace(-5, 5, n_pose), np.linspace(1, 20, n_pose))
    encoder = SpeechEncoder(
        SpeechEncoderConfig(n_features=RECIPE.n_features, frame_widths=(12,), gru_units=UNITS, output_size=BOTTLENECK)
    )
    autoencoder = MotionAutoencoder(MotionAutoencoderConfig(n_pose, BOTTLENECK), normalisation)
    sampler = GestureSampler(SamplerConfig(UNITS, BOTTLENECK, (16,), components))
    model = GestureModel(
        encoder,
        recipe=RECIPE,
        skeleton=SKELETON,
        past_frames=3,
        future_frames=2,
        pad_frame=np.linspace(-1, 1, RECIPE.n_features),
        motion_autoencoder=autoencoder,
        sampler=sampler,
        sampling=SAMPLING,
    )
    randomised(model, seed)
    randomised(model.sampler, seed + 1, scale=0.15)
    return model.eval()


def features(frames: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((frames, RECIPE.n_features)).astype(np.float32)


def test_numpy_sampler_computes_the_torch_networks_mixture() -> None:
    config = SamplerConfig(encoding_size=5, representation_size=4, hidden_widths=(7, 6), components=3)
    network = randomised(GestureSampler(config), 3)
    frozen = FrozenSampler(config.to_dict(), network, SamplingOptions(seed=0, temperature=1.0))
    inputs = np.random.default_rng(0).standard_normal((9, config.input_size)).astype(np.float32)
    with torch.no_grad():
        expected = network(torch.from_numpy(inputs)).numpy()
    np.testing.assert_allclose(frozen._outputs(inputs), expected, rtol=1e-5, atol=1e-5)


def test_one_component_nll_is_the_gaussian_closed_form() -> None:
    config = SamplerConfig(encoding_size=1, representation_size=2, hidden_widths=(3,), components=1)
    # outputs = [logit, delta (2), log sigma (2)]
    outputs = torch.tensor([[0.3, 0.1, -0.2, math.log(0.5), math.log(0.8)]])
    previous, target = torch.tensor([[1.0, 0.0]]), torch.tensor([[1.6, -1.2]])
    z = np.array([(1.6 - 1.1) / 0.5, (-1.2 + 0.2) / 0.8])
    expected = 0.5 * (z**2).sum() + math.log(0.5) + math.log(0.8) + math.log(2 * math.pi)
    assert float(negative_log_likelihood(outputs, previous, target, config)) == pytest.approx(expected, rel=1e-6)


def test_a_second_component_lowers_the_nll_of_two_modes() -> None:
    config = SamplerConfig(encoding_size=1, representation_size=1, hidden_widths=(3,), components=2)
    previous = torch.zeros(2, 1)
    target = torch.tensor([[0.5], [-0.5]])  # half the frames go up, half down
    one_mode = torch.tensor([[0.0, -1e9, 0.0, 0.0, math.log(0.5), 0.0]] * 2)  # one N(0, 0.5²) used
    two_modes = torch.tensor([[0.0, 0.0, 0.5, -0.5, math.log(0.05), math.log(0.05)]] * 2)
    assert (
        negative_log_likelihood(two_modes, previous, target, config)
        < negative_log_likelihood(one_mode, previous, target, config) - 1.0
    )


def test_the_same_seed_gives_the_same_gestures_and_another_seed_others() -> None:
    model = sampler_model()
    feats = features(60)
    first = model.predict_features(feats)
    assert np.array_equal(first, model.predict_features(feats))  # reproducible
    other = model.with_sampling(SamplingOptions(seed=1, temperature=1.0)).predict_features(feats)
    assert np.abs(other - first).max() > 1e-3
    assert first.shape == (60, len(JOINTS), 3) and np.isfinite(first).all()


def test_temperature_zero_is_the_deterministic_mixture_mean_whatever_the_seed() -> None:
    model = sampler_model()
    feats = features(40)
    mean_a = model.with_sampling(SamplingOptions(seed=0, temperature=0.0)).predict_features(feats)
    mean_b = model.with_sampling(SamplingOptions(seed=9, temperature=0.0)).predict_features(feats)
    assert np.array_equal(mean_a, mean_b)
    spread = [
        np.std(model.with_sampling(SamplingOptions(seed=s, temperature=t)).predict_features(feats)[:, 4], axis=0)
        for s, t in ((0, 0.0), (0, 2.0))
    ]
    assert spread[1].sum() > spread[0].sum()


def test_draws_stay_in_motion_e_range_at_any_temperature() -> None:
    model = sampler_model()
    streamer = model.with_sampling(SamplingOptions(seed=3, temperature=3.0)).streamer()
    sampler = streamer._sampler
    for _ in range(50):
        z = sampler.step(np.full(UNITS, 5.0, np.float32), np.full(BOTTLENECK, 3.0, np.float32))
        assert np.abs(z).max() <= 1.0


def test_streaming_in_any_chunks_equals_offline_and_restarts_each_utterance() -> None:
    model = sampler_model()
    feats = features(45)
    offline = model.predict_features(feats)
    streamer = model.streamer()
    for _ in range(2):  # finish() resets: the second utterance repeats
        chunks = [streamer.push(feats[a:b]) for a, b in ((0, 1), (1, 8), (8, 20), (20, 45))]
        # float32 layers over chunks of other lengths take other BLAS kernels on some CPUs (seen on an
        # AMD EPYC: 2.4e-6 on values of 16): equal to float32 rounding, not bit for bit.
        np.testing.assert_allclose(np.concatenate([*chunks, streamer.finish()]), offline, rtol=1e-4, atol=1e-5)


def test_checkpoint_round_trip_keeps_the_sampler_and_load_streamer_samples_without_torch_model(tmp_path: Path) -> None:
    model = sampler_model()
    path = model.save(tmp_path / "sampler.pt")
    metadata, arrays = read_checkpoint(path)
    assert metadata["sampler"]["components"] == 3 and any(name.startswith("sampler.") for name in arrays)
    loaded = GestureModel.load(path, SAMPLING)
    feats = features(30)
    np.testing.assert_array_equal(loaded.predict_features(feats), model.predict_features(feats))
    streamer = load_streamer(path, SamplingOptions(seed=0, temperature=1.0))
    streamed = np.concatenate([streamer.push(feats), streamer.finish()])
    np.testing.assert_allclose(streamed, model.predict_features(feats), atol=1e-4)
    regression = load_streamer(path, use_sampler=False)
    np.testing.assert_allclose(
        np.concatenate([regression.push(feats), regression.finish()]),
        model.with_sampling(None).predict_features(feats),
        atol=1e-4,
    )


def test_format_version_two_is_written_and_version_one_files_still_load(tmp_path: Path) -> None:
    assert FORMAT_VERSION == 2
    written = GestureModel.load(DEFAULT_MODEL_PATH)
    written.sampler = None  # what a version-1 file could hold
    path = written.save(tmp_path / "v2.pt")
    old = tmp_path / "v1.pt"
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(old, "w") as target:
        for member in source.namelist():
            data = source.read(member)
            if member == HEADER_MEMBER:
                header = json.loads(data)
                assert header["format_version"] == 2
                header["metadata"].pop("sampler")  # version 1 had no such key
                header["format_version"] = 1
                from gesture_robot.model.checkpoint import _digest

                header["sha256"] = _digest(json.dumps(header["metadata"], sort_keys=True), read_checkpoint(path)[1])
                data = json.dumps(header).encode()
            target.writestr(member, data)
    model = GestureModel.load(old)
    assert model.sampler is None and not model.samples


def test_evaluate_rows_compare_a_samplers_draws_with_its_regression() -> None:
    model, plain = sampler_model(), load_model("iva19_trinity")  # the published model has no sampler
    rows = sampled_and_regression({"s": model, "iva19": plain}, SamplingOptions(seed=2, temperature=0.5))
    assert list(rows) == ["s sampled (T=0.5, seed 2)", "s regression", "iva19"]
    assert rows["s sampled (T=0.5, seed 2)"].samples and not rows["s regression"].samples
    assert rows["iva19"] is plain


def test_sampler_stage_without_a_trained_model_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", str(tmp_path), "-o", str(tmp_path / "none.pt"), "--stage", "sampler"]) == 2
    error = capsys.readouterr().err
    assert "needs a trained SpeechE + MotionD model" in error and "Traceback" not in error


def test_generate_refuses_a_temperature_outside_its_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["generate", str(tmp_path / "a.wav"), "-o", str(tmp_path / "a.npz"), "--temperature", "5"]) == 2
    assert "--temperature" in capsys.readouterr().err


@pytest.mark.slow
def test_sampler_stage_trains_on_a_corpus_and_evaluate_compares_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gesture_robot.motion.synth_corpus import write_corpus

    corpus = tmp_path / "corpus"
    write_corpus(corpus, takes=4, seconds=8, seed=3, voice="synthetic", progress=False)
    output = tmp_path / "model.pt"
    train_small_mfcc_model(
        corpus, output, bottleneck=8, frame_widths=(16,), gru_units=8, dae_epochs=2, speech_epochs=2, split=(2, 1, 1)
    )
    code = run_train(corpus, output, stage="sampler", mixtures=2, epochs=3, split=(2, 1, 1), threads=1, progress=False)
    assert code == 0
    assert "best validation NLL" in capsys.readouterr().out
    model = GestureModel.load(output, SAMPLING)
    assert model.samples and model.sampler.config.components == 2
    assert model.provenance["sampler"]["epochs"] == 3 and model.provenance["sampler"]["train_frames"] > 100
    assert main(["-q", "evaluate", str(corpus), "--model", str(output), "--temperature", "0.5"]) == 0
    printed = capsys.readouterr().out
    assert "model sampled (T=0.5, seed 0)" in printed and "model regression" in printed and "ground truth" in printed


def test_smoothing_low_passes_what_motion_d_gets_but_not_the_draws_history() -> None:
    import dataclasses

    model = sampler_model()
    streamer = model.streamer()
    raw = streamer._sampler
    smoothed = FrozenSampler(
        dataclasses.replace(model.sampler.config, smoothing=0.5).to_dict(), model.sampler, raw.options
    )
    rng = np.random.default_rng(4)
    output = None
    for _ in range(30):
        encoding, regression = (
            rng.standard_normal(UNITS).astype(np.float32),
            rng.standard_normal(BOTTLENECK).astype(np.float32),
        )
        draw, y = raw.step(encoding, regression), smoothed.step(encoding, regression)
        output = draw if output is None else output + 0.5 * (draw - output)  # the same draws, low-passed
        np.testing.assert_allclose(y, output, atol=1e-6)
    with pytest.raises(ValueError, match="smoothing"):
        SamplerConfig(4, 4, smoothing=1.0)


def _two_opposite_steps(persistence: float, up_weight: float = 0.5, min_weight: float = 0.02) -> FrozenSampler:
    """Two components, one step up (weighted `up_weight`) and one down (every dimension), almost no spread."""
    import dataclasses

    config = SamplerConfig(encoding_size=2, representation_size=3, hidden_widths=(4,), components=2)
    network = GestureSampler(config)
    logits = [float(np.log(up_weight)), float(np.log(1.0 - up_weight))]
    with torch.no_grad():
        last = network.mlp[-1]
        last.weight.zero_()
        last.bias.copy_(torch.tensor(logits + [0.002] * 3 + [-0.002] * 3 + [-7.0] * 6))
    return FrozenSampler(
        dataclasses.replace(config, persistence=persistence, persistence_min_weight=min_weight).to_dict(),
        network,
        SamplingOptions(seed=0, temperature=1.0),
    )


def _mean_run_of_one_direction(sampler: FrozenSampler, frames: int = 400) -> float:
    encoding, regression = np.zeros(2, np.float32), np.zeros(3, np.float32)
    draws = np.array([sampler.step(encoding, regression)[0] for _ in range(frames)])
    ups = np.diff(draws) > 0
    changes = np.count_nonzero(ups[1:] != ups[:-1])
    return len(ups) / (changes + 1)


def test_persistence_keeps_a_component_for_several_frames_and_zero_draws_as_before() -> None:
    fresh = _mean_run_of_one_direction(_two_opposite_steps(0.0))
    persistent = _mean_run_of_one_direction(_two_opposite_steps(0.9))
    assert fresh < 3.0  # a new choice every frame: runs of about 2 frames
    assert persistent > 3 * fresh  # keeping it with p = 0.9: runs of about 1 / (1 - p) / (1 - p / 2) frames
    model = sampler_model()
    older = {k: v for k, v in model.sampler.config.to_dict().items() if k != "persistence"}  # a file from before
    rng = np.random.default_rng(8)
    without = FrozenSampler(older, model.sampler, SamplingOptions(seed=0, temperature=1.0))
    with_zero = FrozenSampler(model.sampler.config.to_dict(), model.sampler, SamplingOptions(seed=0, temperature=1.0))
    for _ in range(20):
        encoding = rng.standard_normal(UNITS).astype(np.float32)
        regression = rng.standard_normal(BOTTLENECK).astype(np.float32)
        np.testing.assert_array_equal(without.step(encoding, regression), with_zero.step(encoding, regression))
    with pytest.raises(ValueError, match="persistence"):
        SamplerConfig(4, 4, persistence=1.0)


def test_a_kept_component_the_network_weights_below_the_minimum_weight_gives_way() -> None:
    """The up step weighted 0.1: kept at persistence 0.9 while 0.1 counts (stationary share of up
    steps 0.01 / (0.01 + 0.09) = 0.1), given up at once when the minimum weight is 0.15 (0.01 / 0.91)."""
    frames = 2000
    encoding, regression = np.zeros(2, np.float32), np.zeros(3, np.float32)
    shares = {}
    for min_weight in (0.02, 0.15):
        sampler = _two_opposite_steps(0.9, up_weight=0.1, min_weight=min_weight)
        draws = np.array([sampler.step(encoding, regression)[0] for _ in range(frames)])
        shares[min_weight] = float(np.mean(np.diff(draws) > 0))
    assert 0.05 < shares[0.02] < 0.2
    assert shares[0.15] < 0.03
    older = {k: v for k, v in SamplerConfig(4, 4).to_dict().items() if k != "persistence_min_weight"}
    assert SamplerConfig.from_dict(older).persistence_min_weight == PERSISTENCE_MIN_WEIGHT  # files from before
    with pytest.raises(ValueError, match="persistence_min_weight"):
        SamplerConfig(4, 4, persistence_min_weight=1.0)


@pytest.mark.parametrize("flag, value", [("--persistence-min-weight", "1"), ("--persistence-min-weight", "-0.1")])
def test_a_drawing_setting_outside_its_range_is_one_line_naming_the_flag_and_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str
) -> None:
    """Checked before any model or data is read, so the line is about the flag, not a missing file."""
    for extra in ([], ["--keep-weights"]):
        args = ["train", str(tmp_path), "-o", str(tmp_path / "none.pt"), "--stage", "sampler", flag, value, *extra]
        assert main(args) == 2
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and f"{flag} {value}" in error and "0..1 (1 excluded)" in error, error


def test_keep_weights_writes_the_same_sampler_with_only_the_given_drawing_settings_changed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import dataclasses

    model = sampler_model()
    model.sampler.config = dataclasses.replace(model.sampler.config, smoothing=0.5, persistence=0.85)
    model.provenance = {"sampler": {"made_by": "gesture-robot train --stage sampler", "epochs": 7}}
    base = model.save(tmp_path / "base.pt")
    output = tmp_path / "changed.pt"
    command = ["train", str(tmp_path / "no_data"), "-o", str(output), "--stage", "sampler", "--base-model", str(base)]
    assert main([*command, "--keep-weights", "--persistence-min-weight", "0.15"]) == 0
    assert "set: persistence_min_weight" in capsys.readouterr().out
    changed = GestureModel.load(output, SAMPLING)
    expected = dataclasses.replace(model.sampler.config, persistence_min_weight=0.15)
    assert changed.sampler.config == expected  # smoothing 0.5 and persistence 0.85 as the file had them
    _, before = read_checkpoint(base)
    _, after = read_checkpoint(output)
    assert before.keys() == after.keys() and all(np.array_equal(before[k], after[k]) for k in before)
    record = changed.provenance["sampler"]
    assert (record["epochs"], record["persistence_min_weight"]) == (7, 0.15)
    assert record["settings_set_after_training"] == ["persistence_min_weight"]
    assert main([*command, "--keep-weights"]) == 2  # nothing to set
    assert "give at least one of --smoothing" in capsys.readouterr().err
    assert main(["train", str(tmp_path), "-o", str(output), "--keep-weights", "--persistence", "0.5"]) == 2
    assert "use it with --stage sampler" in capsys.readouterr().err


def test_base_model_takes_a_shipped_models_name_as_model_does(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gesture_robot.paths import DEFAULT_MODEL_NAME, shipped_model_path

    output = tmp_path / "changed.pt"
    command = ["train", str(tmp_path / "no_data"), "-o", str(output), "--stage", "sampler", "--keep-weights"]
    assert main([*command, "--base-model", DEFAULT_MODEL_NAME, "--persistence-min-weight", "0.1"]) == 0
    _, before = read_checkpoint(shipped_model_path(DEFAULT_MODEL_NAME))
    _, after = read_checkpoint(output)
    assert before.keys() == after.keys() and all(np.array_equal(before[k], after[k]) for k in before)
    assert GestureModel.load(output, SAMPLING).sampler.config.persistence_min_weight == 0.1
    capsys.readouterr()
    assert main([*command, "--base-model", "no_such_model", "--persistence-min-weight", "0.1"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "no_such_model" in error and DEFAULT_MODEL_NAME in error, error
