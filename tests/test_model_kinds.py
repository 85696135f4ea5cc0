"""A model kind is a plug-in: a class that satisfies `PoseModel`, registered by its checkpoint's `kind`.

The kind here lives in this test file alone (no package file knows it): a linear map of each
feature frame onto a rest pose, with a lookahead of its own. `generate`, `render` and the
daemon's `--fast` run load it by its stored kind and run it through the protocol.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import imageio_ffmpeg
import numpy as np
import pytest
import soundfile
from cli_helpers import cli_flags

from gesture_robot.audio import RECIPES, FeatureRecipe
from gesture_robot.cli import main
from gesture_robot.errors import CheckpointError
from gesture_robot.model import DEFAULT_MODEL_PATH, MODEL_KINDS, PoseModel, load_model, register_model_kind
from gesture_robot.model.checkpoint import read_checkpoint, write_checkpoint
from gesture_robot.model.generation import PoseGeneration
from gesture_robot.model.skeleton import Skeleton
from gesture_robot.runtime.recorder import load_record

TINY_KIND = "test_linear_lookahead"
RATE = 16000


class TinyStream:
    """Each frame's pose leaves once `lag_frames` later frames are in (the model's lookahead)."""

    def __init__(self, model: "TinyModel"):
        self._model = model
        self.lag_frames = model.future_frames
        self.reset()

    def reset(self) -> None:
        self._held = np.zeros((0, self._model.n_features), np.float32)

    def push(self, feature_frames: np.ndarray) -> np.ndarray:
        self._held = np.concatenate([self._held, np.asarray(feature_frames, np.float32)])
        ready = max(0, self._held.shape[0] - self.lag_frames)
        poses, self._held = self._model.predict_features(self._held[:ready]), self._held[ready:]
        return poses

    def finish(self) -> np.ndarray:
        poses = self._model.predict_features(self._held)
        self.reset()
        return poses


class TinyModel(PoseGeneration):
    """pose_t = rest + 3 cm * tanh(features_t @ gain): a new architecture in thirty lines."""

    kind = TINY_KIND

    def __init__(self, metadata: dict[str, Any], arrays: dict[str, np.ndarray], name: str):
        self.recipe = FeatureRecipe.from_dict(metadata["recipe"])
        self.skeleton = Skeleton.from_dict(metadata["skeleton"])
        self.past_frames, self.future_frames = int(metadata["past_frames"]), int(metadata["future_frames"])
        self.fps = float(metadata["fps"])
        self.name, self.sampling, self.recorded_audio_band_hz = name, None, None
        self.provenance = dict(metadata.get("provenance") or {})
        self._rest, self._gain = arrays["rest_pose"], arrays["gain"]

    @classmethod
    def from_checkpoint(
        cls, metadata: dict[str, Any], arrays: dict[str, np.ndarray], *, path: Path, sampling: Any
    ) -> "TinyModel":
        return cls(metadata, arrays, Path(path).stem)

    has_sampler = False
    n_features = property(lambda self: self._gain.shape[0])
    pad_frame = property(lambda self: np.zeros(self.n_features, np.float32))
    mean_pose = property(lambda self: self._rest.copy())

    def predict_features(self, features: np.ndarray) -> np.ndarray:
        offsets = 3.0 * np.tanh(np.asarray(features, np.float32) @ self._gain)
        return (self._rest[None] + offsets.reshape(-1, self.n_joints, 3)).astype(np.float32)

    def streamer(self) -> TinyStream:
        return TinyStream(self)


@pytest.fixture(scope="module")
def tiny_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A checkpoint of the tiny kind on the demo model's skeleton (so the robot can follow it)."""
    register_model_kind(TINY_KIND, __name__, "TinyModel", "a test's own linear model")
    demo_metadata, _ = read_checkpoint(DEFAULT_MODEL_PATH)
    recipe = RECIPES["mfcc"]
    joints = len(demo_metadata["skeleton"]["joint_names"])
    metadata = {
        "kind": TINY_KIND,
        "recipe": recipe.to_dict(),
        "skeleton": demo_metadata["skeleton"],
        "past_frames": 0,
        "future_frames": 3,
        "fps": recipe.fps,
        "provenance": {"made_by": __name__},
    }
    gain = np.random.default_rng(0).standard_normal((recipe.n_features, 3 * joints)).astype(np.float32) * 0.02
    arrays = {"rest_pose": load_model(DEFAULT_MODEL_PATH, None).mean_pose, "gain": gain}
    return write_checkpoint(tmp_path_factory.mktemp("tiny") / "tiny.pt", metadata, arrays)


@pytest.fixture(scope="module")
def speech(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s of a voice-like signal: a pitched tone whose loudness comes and goes."""
    t = np.arange(3 * RATE) / RATE
    signal = 0.3 * np.sin(2 * np.pi * 140 * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 1.5 * t))
    path = tmp_path_factory.mktemp("audio") / "speech.wav"
    soundfile.write(path, signal.astype(np.float32), RATE)
    return path


def test_the_shipped_kinds_are_the_papers_two(tiny_path: Path) -> None:
    assert {"speech_e+motion_d", "baseline"} <= set(MODEL_KINDS)
    assert MODEL_KINDS[TINY_KIND].module == __name__


def test_load_model_builds_the_kind_the_checkpoint_names_and_it_is_a_pose_model(tiny_path: Path) -> None:
    model = load_model(tiny_path)
    assert isinstance(model, TinyModel) and isinstance(model, PoseModel)
    features = np.random.default_rng(1).standard_normal((17, model.n_features)).astype(np.float32)
    stream = model.streamer()
    streamed = np.concatenate([stream.push(features[:5]), stream.push(features[5:]), stream.finish()])
    # float32 products over other row counts round differently: equal to float32 precision
    np.testing.assert_allclose(streamed, model.predict_features(features), rtol=1e-5, atol=1e-5)


def test_an_unknown_kind_is_a_one_line_error_naming_the_file_and_the_known_kinds(tmp_path: Path) -> None:
    metadata, arrays = read_checkpoint(DEFAULT_MODEL_PATH)
    path = write_checkpoint(tmp_path / "future.pt", {**metadata, "kind": "flow_matching_v9"}, arrays)
    with pytest.raises(CheckpointError, match=r"future.pt: unknown model kind 'flow_matching_v9' \(known: .*baseline"):
        load_model(path)


def test_generate_runs_the_plugged_in_kind(tiny_path: Path, speech: Path, tmp_path: Path) -> None:
    out = tmp_path / "poses.npz"
    assert main(["-q", "generate", str(speech), "--model", str(tiny_path), "-o", str(out)]) == 0
    with np.load(out) as data:
        positions = data["positions"]
    model = load_model(tiny_path)
    assert positions.shape == (59, model.n_joints, 3)  # 3 s at 20 fps: the mfcc recipe's frames
    np.testing.assert_allclose(positions, model.generate(*_audio(speech), analysis_phases=None), atol=1e-6)
    assert np.abs(positions - model.mean_pose).max() > 0.1  # it moves with the speech


def test_render_runs_the_plugged_in_kind(tiny_path: Path, speech: Path, tmp_path: Path) -> None:
    out = tmp_path / "tiny.mp4"
    flags = cli_flags(model=tiny_path, output=out, fps=20, size="160x120", skeleton=True)
    assert main(["-q", "render", str(speech), *flags]) == 0
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 60 and seconds == pytest.approx(3.0, abs=0.05)  # every frame of the 3 s
    decoded = [np.frombuffer(f, np.uint8).reshape(120, 160, 3) for f in list(imageio_ffmpeg.read_frames(str(out)))[1:]]
    motion = np.abs(np.diff(np.stack(decoded).astype(np.int16), axis=0)).mean(axis=(1, 2, 3))
    assert motion.max() > 0.1  # robot and skeleton move


def test_the_daemons_fast_path_runs_the_plugged_in_kind(tiny_path: Path, speech: Path, tmp_path: Path) -> None:
    record = tmp_path / "run.npz"
    flags = cli_flags(sim=True, viewer=False, input=speech, fast=True, model=tiny_path, api_port=0, record=record)
    assert main(["-q", *flags]) == 0
    commanded = load_record(record)["commanded"]
    assert commanded.shape[0] > 100 and np.isfinite(commanded).all()
    assert np.ptp(commanded, axis=0).max() > 1e-3  # the robot followed the model


def _audio(path: Path) -> tuple[np.ndarray, int]:
    from gesture_robot.audio import load_audio

    return load_audio(path)


@pytest.mark.parametrize("name", ["iva19_trinity", "demo_model"])
def test_a_shipped_model_loads_and_generates_without_importing_torch(name: str) -> None:
    import subprocess
    import sys

    script = (
        f"import sys, numpy as np; from gesture_robot.model import load_model; m = load_model({name!r}); "
        "voice = 0.3 * np.sin(np.arange(2 * m.recipe.sample_rate) * 0.05).astype(np.float32); "
        "p = m.generate(voice, m.recipe.sample_rate); s = m.streamer(); s.push(np.zeros((40, m.n_features))); "
        "print(p.shape[0], 'torch' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    frames, torch_imported = done.stdout.split()
    assert int(frames) > 30 and torch_imported == "False"


def test_loading_the_published_model_imports_neither_praat_nor_the_config_nor_scipy_signal() -> None:
    """It has no sampler, so no seed or temperature is read; Praat waits for the first prosody frame."""
    import subprocess
    import sys

    heavy = ("torch", "scipy.signal", "parselmouth", "pydantic")
    script = (
        "import sys; from gesture_robot.model import load_model; m = load_model('iva19_trinity'); "
        f"print(m.sampling, [name for name in {heavy!r} if name in sys.modules])"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.split(None, 1) == ["None", "[]\n"], done.stdout + done.stderr


def test_loading_a_sampling_model_still_draws_with_the_config_seed_and_temperature() -> None:
    from gesture_robot.config import default_sampling
    from gesture_robot.model import load_model

    assert load_model("demo_model").sampling == default_sampling()


def test_the_generate_command_on_a_shipped_model_imports_no_torch(speech: Path, tmp_path: Path) -> None:
    import subprocess
    import sys

    script = (
        "import sys; from gesture_robot.cli import main; "
        f"code = main(['-q', 'generate', {str(speech)!r}, '-o', {str(tmp_path / 'g.npz')!r}, '--threads', '1']); "
        "print(code, 'torch' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.split()[-2:] == ["0", "False"], done.stdout + done.stderr
